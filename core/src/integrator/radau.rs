//! An implicit, stiffly accurate integrator: the three-stage Radau IIA method of
//! order 5 with its embedded error estimate and cubic dense output, as in Hairer and
//! Wanner's code RADAU5 (*Solving ODEs II*, IV.8, "Implementation of Implicit
//! Runge–Kutta Methods"), for problems `y' = f(t, y)` (mass matrix I). The
//! coefficients are [`RADAU_IIA`]'s.
//!
//! Why Radau IIA and not a BDF: the closed loop at the paper's k1 = 150 has fast,
//! strongly damped modes (eigenvalues near −150 and −70) next to a slow motion along
//! the path. Radau IIA is L-stable and of order 5, so at the tolerances users run
//! (1e-8) it takes steps set by the slow motion alone, with no order reduction on the
//! smooth part and no stability restriction (BDF orders 3–5 are not A-stable and lose
//! order on start-up and at every step-size change). It is a one-step method, so
//! the dense output on the fixed grid and the exact final sample at `t_end` work as
//! for Dormand–Prince.
//!
//! The linear algebra is supplied by a [`NewtonSolver`]: the simplified Newton
//! iteration on the transformed stage system needs one real system `(γ/h I − J) x = b`
//! and one complex system `((α + iβ)/h I − J) x = b` per iteration (IV.8, (8.15)).
//! The formation's solver ([`super::BlockRankTwoNewton`]) exploits the
//! block-diagonal-plus-rank-two structure of its J; [`super::DenseNewton`] is a dense
//! reference for small systems and tests.

// Index loops mirror the published algorithms (radau5.f) entry by entry.
#![allow(clippy::needless_range_loop)]

use serde::Serialize;

use super::newton::NewtonSolver;
use super::tableau::RADAU_IIA;
use super::{
    check_step, deliver_initial, deliver_step, OdeSystem, StepMonitor, StepStats, Tolerances, Unmonitored,
};
use crate::errors::NumericalFailure;

/// Counters of an implicit integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ImplicitStats {
    /// Jacobian evaluations (their right-hand sides are in `StepStats::rhs_evaluations`).
    pub jacobians: u64,
    /// Pairs of factorisations (one real, one complex).
    pub factorisations: u64,
    /// Simplified Newton iterations (each solves one real and one complex system).
    pub newton_iterations: u64,
}

// Step-size and Newton constants of RADAU5 (its defaults: NIT = 7, SAFE = 0.9,
// FACL = 5, FACR = 1/8, QUOT1 = 1, QUOT2 = 1.2).
const NIT: usize = 7;
const SAFE: f64 = 0.9;
const FAC_LEFT: f64 = 5.0;
const FAC_RIGHT: f64 = 0.125;
const QUOT1: f64 = 1.0;
const QUOT2: f64 = 1.2;
/// Recompute J when the Newton contraction exceeds this (RADAU5's THET); our
/// Jacobian costs five right-hand sides, so it pays to keep it a little longer than
/// RADAU5's 0.001.
const THET: f64 = 0.01;
/// Consecutive failed right-hand sides inside Newton iterations before the failure
/// is reported (they usually mean a step so large that a stage left the domain).
const MAX_STAGE_FAILURES: u32 = 10;

/// Reusable Radau IIA workspace for systems of one dimension: every vector is
/// allocated once, so a step allocates nothing.
#[derive(Clone, Debug)]
pub struct Radau5 {
    y: Vec<f64>,
    f0: Vec<f64>,
    z: [Vec<f64>; 3],
    w: [Vec<f64>; 3],
    stage: Vec<f64>,
    cont: [Vec<f64>; 4],
    scal: Vec<f64>,
    err: Vec<f64>,
    dense: Vec<f64>,
    /// Test hook: a fixed step size, every step accepted (order tests).
    fixed_step: Option<f64>,
    /// The first step to try, when the caller knows a good one (else HINIT's guess).
    initial_step: Option<f64>,
}

impl Radau5 {
    /// A workspace for systems of dimension `n`.
    pub fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Radau5 {
            y: v(),
            f0: v(),
            z: [v(), v(), v()],
            w: [v(), v(), v()],
            stage: v(),
            cont: [v(), v(), v(), v()],
            scal: v(),
            err: v(),
            dense: v(),
            fixed_step: None,
            initial_step: None,
        }
    }

    /// Integrates with constant steps `h` and no error control (for order tests).
    #[doc(hidden)]
    pub fn with_fixed_step(mut self, h: f64) -> Self {
        self.fixed_step = Some(h);
        self
    }

    /// Starts the next [`Radau5::integrate`] with step `h` instead of HINIT's guess
    /// (`method = auto` hands over the step Dormand–Prince had reached).
    pub fn set_initial_step(&mut self, h: Option<f64>) {
        self.initial_step = h.filter(|h| h.is_finite() && *h > 0.0);
    }

    fn update_scale(&mut self, rtol: f64, atol: f64) {
        for (s, y) in self.scal.iter_mut().zip(&self.y) {
            *s = atol + rtol * y.abs();
        }
    }

    /// Integrates from `(t0, y0)` to `t_end` like [`super::Dopri5::integrate`]:
    /// `on_output` at each time of `outputs` with the dense-output state (the
    /// collocation polynomial), the final step's end point at exactly `t_end`.
    /// Returns the final state, the step counters and the Newton counters.
    #[allow(clippy::too_many_arguments)] // the same problem statement as Dopri5::integrate, plus the solver
    pub fn integrate<S, N, E>(
        &mut self,
        sys: &mut S,
        newton: &mut N,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: impl IntoIterator<Item = f64>,
        on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<(Vec<f64>, StepStats, ImplicitStats), E>
    where
        S: OdeSystem,
        N: NewtonSolver<S> + ?Sized,
        E: From<NumericalFailure>,
    {
        self.integrate_monitored(sys, newton, t0, y0, t_end, tol, outputs, &mut Unmonitored, on_output)
    }

    /// [`Radau5::integrate`] under a [`StepMonitor`] (e.g. a
    /// [`crate::cancel::RunControl`]): asked before every attempted step whether to
    /// go on, told the time after every accepted one.
    #[allow(clippy::too_many_arguments)] // Radau5::integrate plus the monitor
    pub fn integrate_monitored<S, N, E, M>(
        &mut self,
        sys: &mut S,
        newton: &mut N,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: impl IntoIterator<Item = f64>,
        monitor: &mut M,
        mut on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<(Vec<f64>, StepStats, ImplicitStats), E>
    where
        S: OdeSystem,
        N: NewtonSolver<S> + ?Sized,
        E: From<NumericalFailure>,
        M: StepMonitor<E> + ?Sized,
    {
        let n = y0.len();
        let mut stats = StepStats::default();
        let mut istats = ImplicitStats::default();
        let mut outputs = outputs.into_iter().peekable();
        self.y.copy_from_slice(y0);
        let mut t = t0;
        deliver_initial(sys, &mut outputs, t0, &self.y, &mut on_output)?;
        if t_end <= t0 {
            return Ok((self.y.clone(), stats, istats));
        }
        // RADAU5's tolerance transformation: its error estimate is of order 3, so the
        // user's tolerance is mapped to `0.1 rtol^(2/3)` (radau5.f, "EXPM").
        let rtol = 0.1 * tol.rtol.powf(2.0 / 3.0);
        let atol = rtol * (tol.atol / tol.rtol);
        let fnewt = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        let nodes = RADAU_IIA.tableau.c;
        let [c1, c2, _] = nodes;
        let (c1m1, c2m1, c1mc2) = (c1 - 1.0, c2 - 1.0, c1 - c2);
        let [dd1, dd2, dd3] = RADAU_IIA.error;
        let (u1, alph, beta) = (RADAU_IIA.gamma, RADAU_IIA.alpha, RADAU_IIA.beta);
        let (t_mat, t_inv) = (&RADAU_IIA.t, &RADAU_IIA.t_inv);
        let span = t_end - t0;
        let h_max = tol.h_max.min(span);

        sys.rhs(t, &self.y, &mut self.f0)?;
        stats.rhs_evaluations += 1;
        self.update_scale(rtol, atol);
        let mut h = match self.fixed_step.or(self.initial_step) {
            Some(h) => h,
            None => {
                // HINIT's first guess, 0.01 ‖y‖/‖f‖ in the scaled norm.
                let (mut dnf, mut dny) = (0.0, 0.0);
                for ((f, y), s) in self.f0.iter().zip(&self.y).zip(&self.scal) {
                    dnf += (f / s).powi(2);
                    dny += (y / s).powi(2);
                }
                if dnf <= 1e-10 || dny <= 1e-10 {
                    1e-6
                } else {
                    (0.01 * (dny / dnf).sqrt()).max(1e-6)
                }
            }
        }
        .min(h_max);
        let mut last = false;
        if t + h * 1.0001 >= t_end {
            h = t_end - t;
            last = true;
        }
        let mut first = true;
        let mut reject = false;
        let mut faccon: f64 = 1.0;
        let mut theta: f64;
        let mut h_old = h;
        let mut h_acc = h;
        let mut err_acc: f64 = 1e-2;
        let mut need_jacobian = true;
        let mut need_factor = true;
        // Whether J was formed at the current (t, y) (RADAU5's CALJAC).
        let mut jac_fresh = false;
        let mut stage_failures = 0u32;
        loop {
            monitor.before_step(t)?;
            if need_jacobian {
                stats.rhs_evaluations += newton.jacobian(sys, t, &self.y, &self.f0)?;
                istats.jacobians += 1;
                need_jacobian = false;
                jac_fresh = true;
                need_factor = true;
            }
            check_step(&stats, tol, t, h, t_end - t0)?;
            if need_factor {
                istats.factorisations += 1;
                let ok = newton.factor_real(u1 / h) && newton.factor_complex(alph / h, beta / h);
                if !ok {
                    // Singular: a smaller step shifts the spectrum away (RADAU5's NSING).
                    stats.rejected += 1;
                    h *= 0.5;
                    last = false;
                    continue;
                }
                need_factor = false;
            }
            let fac1 = u1 / h;
            let (alphn, betan) = (alph / h, beta / h);
            // Starting values: zero on the first step, else the previous collocation
            // polynomial extrapolated (radau5.f, "STARTN").
            if first {
                for k in 0..3 {
                    self.z[k].fill(0.0);
                    self.w[k].fill(0.0);
                }
            } else {
                let c3q = h / h_old;
                let (c1q, c2q) = (c1 * c3q, c2 * c3q);
                for i in 0..n {
                    let (ak1, ak2, ak3) = (self.cont[1][i], self.cont[2][i], self.cont[3][i]);
                    let z1 = c1q * (ak1 + (c1q - c2m1) * (ak2 + (c1q - c1m1) * ak3));
                    let z2 = c2q * (ak1 + (c2q - c2m1) * (ak2 + (c2q - c1m1) * ak3));
                    let z3 = c3q * (ak1 + (c3q - c2m1) * (ak2 + (c3q - c1m1) * ak3));
                    self.z[0][i] = z1;
                    self.z[1][i] = z2;
                    self.z[2][i] = z3;
                    for k in 0..3 {
                        self.w[k][i] = t_inv[k][0] * z1 + t_inv[k][1] * z2 + t_inv[k][2] * z3;
                    }
                }
            }
            // Simplified Newton iteration on the transformed system (IV.8, (8.15)).
            let mut newt = 0;
            faccon = faccon.max(f64::EPSILON).powf(0.8);
            theta = THET;
            let mut dyno_old: f64 = 1.0;
            let mut thq_old: f64 = 1.0;
            // None: converged; Some(factor): abandon the step and retry with h · factor.
            let outcome: Option<f64> = loop {
                if newt >= NIT {
                    break Some(0.5);
                }
                let mut failed = None;
                for (k, &ck) in nodes.iter().enumerate() {
                    for i in 0..n {
                        self.stage[i] = self.y[i] + self.z[k][i];
                    }
                    // z[k] now holds f at the stage.
                    if let Err(e) = sys.rhs(t + ck * h, &self.stage, &mut self.z[k]) {
                        failed = Some(e);
                        break;
                    }
                }
                stats.rhs_evaluations += 3;
                if let Some(e) = failed {
                    stage_failures += 1;
                    if stage_failures > MAX_STAGE_FAILURES {
                        return Err(e.into());
                    }
                    break Some(0.5);
                }
                // Right-hand sides of the transformed systems: T⁻¹F − Λ W.
                {
                    let [z1, z2, z3] = &mut self.z;
                    let [w1, w2, w3] = &self.w;
                    for i in 0..n {
                        let (a1, a2, a3) = (z1[i], z2[i], z3[i]);
                        let r1 = t_inv[0][0] * a1 + t_inv[0][1] * a2 + t_inv[0][2] * a3;
                        let r2 = t_inv[1][0] * a1 + t_inv[1][1] * a2 + t_inv[1][2] * a3;
                        let r3 = t_inv[2][0] * a1 + t_inv[2][1] * a2 + t_inv[2][2] * a3;
                        z1[i] = r1 - fac1 * w1[i];
                        z2[i] = r2 - alphn * w2[i] + betan * w3[i];
                        z3[i] = r3 - alphn * w3[i] - betan * w2[i];
                    }
                }
                newton.solve_real(&mut self.z[0]);
                {
                    let [_, z2, z3] = &mut self.z;
                    newton.solve_complex(z2, z3);
                }
                istats.newton_iterations += 1;
                newt += 1;
                let mut dyno = 0.0;
                for i in 0..n {
                    let s = self.scal[i];
                    dyno +=
                        (self.z[0][i] / s).powi(2) + (self.z[1][i] / s).powi(2) + (self.z[2][i] / s).powi(2);
                }
                let dyno = (dyno / (3 * n) as f64).sqrt();
                if !dyno.is_finite() {
                    break Some(0.5);
                }
                if newt > 1 && newt < NIT {
                    let thq = dyno / dyno_old;
                    theta = if newt == 2 { thq } else { (thq * thq_old).sqrt() };
                    thq_old = thq;
                    if theta < 0.99 {
                        faccon = theta / (1.0 - theta);
                        let dyth = faccon * dyno * theta.powi((NIT - 1 - newt) as i32) / fnewt;
                        if dyth >= 1.0 && self.fixed_step.is_none() {
                            // Convergence too slow for NIT iterations: a smaller step.
                            let qnewt = dyth.clamp(1e-4, 20.0);
                            break Some(0.8 * qnewt.powf(-1.0 / (4.0 + (NIT - 1 - newt) as f64)));
                        }
                    } else {
                        break Some(0.5);
                    }
                }
                dyno_old = dyno.max(f64::EPSILON);
                for i in 0..n {
                    let w1 = self.w[0][i] + self.z[0][i];
                    let w2 = self.w[1][i] + self.z[1][i];
                    let w3 = self.w[2][i] + self.z[2][i];
                    self.w[0][i] = w1;
                    self.w[1][i] = w2;
                    self.w[2][i] = w3;
                    self.z[0][i] = t_mat[0][0] * w1 + t_mat[0][1] * w2 + t_mat[0][2] * w3;
                    self.z[1][i] = t_mat[1][0] * w1 + t_mat[1][1] * w2 + t_mat[1][2] * w3;
                    self.z[2][i] = t_mat[2][0] * w1 + w2;
                }
                if faccon * dyno <= fnewt {
                    break None;
                }
            };
            if let Some(factor) = outcome {
                stats.rejected += 1;
                reject = true;
                last = false;
                h *= factor;
                need_jacobian = !jac_fresh;
                need_factor = true;
                continue;
            }
            stage_failures = 0;
            // Error estimate (radau5.f, ESTRAD; IV.8, (8.19)–(8.20)).
            let err = if self.fixed_step.is_some() {
                0.0
            } else {
                let (hee1, hee2, hee3) = (dd1 / h, dd2 / h, dd3 / h);
                for i in 0..n {
                    let f2 = hee1 * self.z[0][i] + hee2 * self.z[1][i] + hee3 * self.z[2][i];
                    self.stage[i] = f2; // kept for the refined estimate
                    self.err[i] = f2 + self.f0[i];
                }
                newton.solve_real(&mut self.err);
                let mut err = scaled_rms(&self.err, &self.scal).max(1e-10);
                if err >= 1.0 && (first || reject) {
                    // The refined estimate, one more evaluation: (I − hγ₀J)⁻¹ applied twice.
                    for i in 0..n {
                        self.err[i] += self.y[i];
                    }
                    let ok = {
                        let Radau5 { err: e, dense, .. } = self;
                        sys.rhs(t, e, dense).is_ok()
                    };
                    stats.rhs_evaluations += 1;
                    if ok {
                        for i in 0..n {
                            self.err[i] = self.dense[i] + self.stage[i];
                        }
                        newton.solve_real(&mut self.err);
                        err = scaled_rms(&self.err, &self.scal).max(1e-10);
                    } else {
                        err = f64::INFINITY;
                    }
                }
                if err.is_finite() {
                    err
                } else {
                    1e10
                }
            };
            // Step-size prediction with Gustafsson's predictive controller.
            let fac = SAFE.min((1 + 2 * NIT) as f64 * SAFE / (newt + 2 * NIT) as f64);
            let mut quot = FAC_RIGHT.max(FAC_LEFT.min(err.powf(0.25) / fac));
            let mut h_new = h / quot;
            if err < 1.0 {
                stats.accepted += 1;
                if stats.accepted > 1 {
                    let facgus = (h_acc / h) * (err * err / err_acc).powf(0.25) / SAFE;
                    quot = quot.max(FAC_RIGHT.max(FAC_LEFT.min(facgus)));
                    h_new = h / quot;
                }
                h_acc = h;
                err_acc = err.max(1e-2);
                first = false;
                h_old = h;
                let t_new = if last { t_end } else { t + h };
                for i in 0..n {
                    self.y[i] += self.z[2][i];
                    let (z1, z2, z3) = (self.z[0][i], self.z[1][i], self.z[2][i]);
                    self.cont[1][i] = (z2 - z3) / c2m1;
                    let ak = (z1 - z2) / c1mc2;
                    let acont3 = (ak - z1 / c1) / c2;
                    self.cont[2][i] = (ak - self.cont[1][i]) / c1m1;
                    self.cont[3][i] = self.cont[2][i] - acont3;
                    self.cont[0][i] = self.y[i];
                }
                let Radau5 { y, cont, dense, .. } = self;
                deliver_step(
                    sys,
                    &mut outputs,
                    t_new,
                    t_end,
                    y,
                    dense,
                    |to, d| interpolate(cont, (to - t_new) / h, c1m1, c2m1, d),
                    &mut on_output,
                )?;
                t = t_new;
                monitor.after_accepted(t);
                jac_fresh = false;
                self.update_scale(rtol, atol);
                if last {
                    return Ok((self.y.clone(), stats, istats));
                }
                sys.rhs(t, &self.y, &mut self.f0)?;
                stats.rhs_evaluations += 1;
                if let Some(hf) = self.fixed_step {
                    h_new = hf;
                }
                h_new = h_new.min(h_max);
                if reject {
                    h_new = h_new.min(h);
                }
                reject = false;
                if t + 1.0001 * h_new / QUOT1 >= t_end {
                    h = t_end - t;
                    last = true;
                } else {
                    let qt = h_new / h;
                    if theta <= THET && (QUOT1..=QUOT2).contains(&qt) {
                        // Same step, same Jacobian: keep the factorisations.
                        continue;
                    }
                    h = h_new;
                }
                need_factor = true;
                if theta > THET {
                    need_jacobian = true;
                }
            } else {
                stats.rejected += 1;
                reject = true;
                last = false;
                h = if first { h * 0.1 } else { h_new };
                need_jacobian = !jac_fresh;
                need_factor = true;
            }
        }
    }
}

/// The collocation polynomial at `s = (t − t_new)/h ∈ [−1, 0]` (radau5.f, CONTR5),
/// into `out`.
fn interpolate(cont: &[Vec<f64>; 4], s: f64, c1m1: f64, c2m1: f64, out: &mut [f64]) {
    let [c0, c1, c2, c3] = cont;
    for (i, d) in out.iter_mut().enumerate() {
        *d = c0[i] + s * (c1[i] + (s - c2m1) * (c2[i] + (s - c1m1) * c3[i]));
    }
}

fn scaled_rms(e: &[f64], scal: &[f64]) -> f64 {
    let sum: f64 = e.iter().zip(scal).map(|(e, s)| (e / s).powi(2)).sum();
    (sum / e.len() as f64).sqrt()
}
