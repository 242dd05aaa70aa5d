//! An implicit, stiffly accurate integrator: the three-stage Radau IIA method of
//! order 5 with its embedded error estimate and cubic dense output, as in Hairer and
//! Wanner's code RADAU5 (*Solving ODEs II*, IV.8, "Implementation of Implicit
//! Runge–Kutta Methods"), for problems `y' = f(t, y)` (mass matrix I).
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
//! The formation's solver ([`crate::stiffness::FormationNewton`]) exploits the
//! block-diagonal-plus-rank-two structure of J; [`DenseNewton`] is a dense reference
//! for small systems and tests.

// Index loops mirror the published algorithms (radau5.f, LU by rows) entry by entry.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

use crate::errors::NumericalFailure;
use crate::integrator::{OdeSystem, StepStats, Tolerances};

/// The linear algebra of the simplified Newton iteration: a Jacobian `J ≈ ∂f/∂y` at
/// the start of a step and the factorisations of the two shifted matrices.
pub trait NewtonSolver<S: ?Sized> {
    /// Forms J at `(t, y)`, where `fy = f(t, y)`; returns the right-hand-side
    /// evaluations it spent.
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], fy: &[f64]) -> Result<u64, NumericalFailure>;
    /// Factorises `γ I − J`; `false` if it is singular.
    fn factor_real(&mut self, gamma: f64) -> bool;
    /// Factorises `(α + iβ) I − J`; `false` if it is singular.
    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool;
    /// Solves `(γ I − J) x = b` in place.
    fn solve_real(&mut self, b: &mut [f64]);
    /// Solves `((α + iβ) I − J) (x_re + i x_im) = b_re + i b_im` in place.
    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]);
    /// An estimate of the spectral radius of the last Jacobian (for `method = auto`).
    fn spectral_radius(&self) -> f64;
}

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

/// Radau IIA (order 5) nodes: `c₁,₂ = (4 ∓ √6)/10`, `c₃ = 1` (IV.5, Table 5.6).
fn nodes() -> [f64; 3] {
    let sq6 = 6f64.sqrt();
    [(4.0 - sq6) / 10.0, (4.0 + sq6) / 10.0, 1.0]
}

/// The Radau IIA coefficient matrix A (IV.5, Table 5.6).
pub fn radau_iia_matrix() -> [[f64; 3]; 3] {
    let sq6 = 6f64.sqrt();
    [
        [(88.0 - 7.0 * sq6) / 360.0, (296.0 - 169.0 * sq6) / 1800.0, (-2.0 + 3.0 * sq6) / 225.0],
        [(296.0 + 169.0 * sq6) / 1800.0, (88.0 + 7.0 * sq6) / 360.0, (-2.0 - 3.0 * sq6) / 225.0],
        [(16.0 - sq6) / 36.0, (16.0 + sq6) / 36.0, 1.0 / 9.0],
    ]
}

/// RADAU5's transformation T (columns: real eigenvector of A⁻¹, then the real and
/// imaginary parts of a complex one), so that `T⁻¹ A⁻¹ T = [[γ,0,0],[0,α,−β],[0,β,α]]`.
#[allow(clippy::excessive_precision)] // RADAU5's constants, digits as published
pub const T: [[f64; 3]; 3] = [
    [9.123_239_487_089_294_279_2e-2, -0.141_255_295_020_954_208_43, -3.002_919_410_514_742_449_2e-2],
    [0.241_717_932_707_107_018_96, 0.204_129_352_293_799_931_99, 0.382_942_112_757_261_937_79],
    [0.966_048_182_615_092_936_19, 1.0, 0.0],
];

/// T⁻¹ (RADAU5's TI).
#[allow(clippy::excessive_precision)] // RADAU5's constants, digits as published
pub const T_INV: [[f64; 3]; 3] = [
    [4.325_579_890_063_155_351, 0.339_199_251_815_809_869_54, 0.541_770_539_935_874_871_19],
    [-4.178_718_591_551_904_727_3, -0.327_682_820_761_062_387_08, 0.476_623_554_500_550_451_96],
    [-0.502_872_634_945_786_875_95, 2.571_926_949_855_605_429_2, -0.596_039_204_828_224_924_97],
];

/// The eigenvalues of A⁻¹: `γ` (real) and `α ± iβ` (RADAU5's U1, ALPH, BETA after
/// inversion), from the closed forms of the eigenvalues of A.
pub fn eigenvalues_of_a_inverse() -> (f64, f64, f64) {
    let c81 = 81f64.cbrt();
    let c9 = 9f64.cbrt();
    let u1 = (6.0 + c81 - c9) / 30.0;
    let alph = (12.0 - c81 + c9) / 60.0;
    let beta = (c81 + c9) * 3f64.sqrt() / 60.0;
    let cno = alph * alph + beta * beta;
    (1.0 / u1, alph / cno, beta / cno)
}

/// The dense reference solver: J by forward differences (n evaluations), LU
/// factorisations of the full matrices (nalgebra). O(n³) per factorisation and it
/// allocates: for small systems and for testing the structured solvers.
#[derive(Clone, Debug)]
pub struct DenseNewton {
    jac: DMatrix<f64>,
    real: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    complex: Option<nalgebra::LU<Complex<f64>, nalgebra::Dyn, nalgebra::Dyn>>,
    y_pert: Vec<f64>,
    f_pert: Vec<f64>,
}

impl DenseNewton {
    /// A solver for systems of dimension `n`.
    pub fn new(n: usize) -> Self {
        DenseNewton {
            jac: DMatrix::zeros(n, n),
            real: None,
            complex: None,
            y_pert: vec![0.0; n],
            f_pert: vec![0.0; n],
        }
    }

    /// The last Jacobian.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.jac
    }

    /// Sets the Jacobian directly (for systems with a known one).
    pub fn set_matrix(&mut self, jac: DMatrix<f64>) {
        self.jac = jac;
    }
}

/// The forward-difference increment of RADAU5: `√(u · max(1e-5, |y|))`.
#[inline]
pub(crate) fn fd_increment(y: f64) -> f64 {
    (f64::EPSILON * y.abs().max(1e-5)).sqrt()
}

impl<S: OdeSystem + ?Sized> NewtonSolver<S> for DenseNewton {
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], fy: &[f64]) -> Result<u64, NumericalFailure> {
        let n = y.len();
        self.y_pert.copy_from_slice(y);
        for j in 0..n {
            let d = fd_increment(y[j]);
            self.y_pert[j] = y[j] + d;
            sys.rhs(t, &self.y_pert, &mut self.f_pert)?;
            self.y_pert[j] = y[j];
            for i in 0..n {
                self.jac[(i, j)] = (self.f_pert[i] - fy[i]) / d;
            }
        }
        Ok(n as u64)
    }

    fn factor_real(&mut self, gamma: f64) -> bool {
        let n = self.jac.nrows();
        let m = DMatrix::identity(n, n) * gamma - &self.jac;
        let lu = m.lu();
        let ok = lu.is_invertible();
        self.real = Some(lu);
        ok
    }

    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool {
        let n = self.jac.nrows();
        let shift = Complex::new(alpha, beta);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j { shift } else { Complex::new(0.0, 0.0) };
            d - Complex::new(self.jac[(i, j)], 0.0)
        });
        let lu = m.lu();
        let ok = lu.is_invertible();
        self.complex = Some(lu);
        ok
    }

    fn solve_real(&mut self, b: &mut [f64]) {
        let lu = self.real.as_ref().expect("factor_real before solve_real");
        let mut v = DVector::from_column_slice(b);
        lu.solve_mut(&mut v);
        b.copy_from_slice(v.as_slice());
    }

    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]) {
        let lu = self.complex.as_ref().expect("factor_complex before solve_complex");
        let mut v = DVector::from_fn(re.len(), |i, _| Complex::new(re[i], im[i]));
        lu.solve_mut(&mut v);
        for (i, z) in v.iter().enumerate() {
            re[i] = z.re;
            im[i] = z.im;
        }
    }

    fn spectral_radius(&self) -> f64 {
        // The ∞-norm bounds every eigenvalue's modulus.
        self.jac.row_iter().map(|r| r.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max)
    }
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

    /// Integrates from `(t0, y0)` to `t_end` like [`crate::integrator::Dopri5::integrate`]:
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
        mut on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<(Vec<f64>, StepStats, ImplicitStats), E>
    where
        S: OdeSystem,
        N: NewtonSolver<S> + ?Sized,
        E: From<NumericalFailure>,
    {
        let n = y0.len();
        let mut stats = StepStats::default();
        let mut istats = ImplicitStats::default();
        let mut outputs = outputs.into_iter().peekable();
        self.y.copy_from_slice(y0);
        let mut t = t0;
        while let Some(&to) = outputs.peek() {
            if to > t0 {
                break;
            }
            on_output(sys, to, &self.y)?;
            outputs.next();
        }
        if t_end <= t0 {
            return Ok((self.y.clone(), stats, istats));
        }
        // RADAU5's tolerance transformation: its error estimate is of order 3, so the
        // user's tolerance is mapped to `0.1 rtol^(2/3)` (radau5.f, "EXPM").
        let rtol = 0.1 * tol.rtol.powf(2.0 / 3.0);
        let atol = rtol * (tol.atol / tol.rtol);
        let fnewt = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        let [c1, c2, _] = nodes();
        let (c1m1, c2m1, c1mc2) = (c1 - 1.0, c2 - 1.0, c1 - c2);
        let sq6 = 6f64.sqrt();
        let (dd1, dd2, dd3) = (-(13.0 + 7.0 * sq6) / 3.0, (-13.0 + 7.0 * sq6) / 3.0, -1.0 / 3.0);
        let (u1, alph, beta) = eigenvalues_of_a_inverse();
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
            if need_jacobian {
                stats.rhs_evaluations += newton.jacobian(sys, t, &self.y, &self.f0)?;
                istats.jacobians += 1;
                need_jacobian = false;
                jac_fresh = true;
                need_factor = true;
            }
            if stats.accepted + stats.rejected >= tol.max_steps as u64 {
                return Err(NumericalFailure::TooManySteps { t, max_steps: tol.max_steps }.into());
            }
            if crate::integrator::step_too_small(h, t, t_end - t0) {
                return Err(NumericalFailure::StepUnderflow { t, h }.into());
            }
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
                        self.w[k][i] = T_INV[k][0] * z1 + T_INV[k][1] * z2 + T_INV[k][2] * z3;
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
                for (k, &ck) in nodes().iter().enumerate() {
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
                        let r1 = T_INV[0][0] * a1 + T_INV[0][1] * a2 + T_INV[0][2] * a3;
                        let r2 = T_INV[1][0] * a1 + T_INV[1][1] * a2 + T_INV[1][2] * a3;
                        let r3 = T_INV[2][0] * a1 + T_INV[2][1] * a2 + T_INV[2][2] * a3;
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
                    self.z[0][i] = T[0][0] * w1 + T[0][1] * w2 + T[0][2] * w3;
                    self.z[1][i] = T[1][0] * w1 + T[1][1] * w2 + T[1][2] * w3;
                    self.z[2][i] = T[2][0] * w1 + w2;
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
                while let Some(&to) = outputs.peek() {
                    if to > t_new {
                        break;
                    }
                    if to >= t_end {
                        on_output(sys, t_end, &self.y)?;
                    } else {
                        self.interpolate((to - t_new) / h, c1m1, c2m1);
                        on_output(sys, to, &self.dense)?;
                    }
                    outputs.next();
                }
                t = t_new;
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

    /// The collocation polynomial at `s = (t − t_new)/h ∈ [−1, 0]` (radau5.f, CONTR5).
    fn interpolate(&mut self, s: f64, c1m1: f64, c2m1: f64) {
        let [c0, c1, c2, c3] = &self.cont;
        for (i, d) in self.dense.iter_mut().enumerate() {
            *d = c0[i] + s * (c1[i] + (s - c2m1) * (c2[i] + (s - c1m1) * c3[i]));
        }
    }
}

fn scaled_rms(e: &[f64], scal: &[f64]) -> f64 {
    let sum: f64 = e.iter().zip(scal).map(|(e, s)| (e / s).powi(2)).sum();
    (sum / e.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::Dopri5;
    use nalgebra::Matrix3;

    fn m3(a: [[f64; 3]; 3]) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| a[i][j])
    }

    #[test]
    fn transformation_block_diagonalises_a_inverse() {
        let a = m3(radau_iia_matrix());
        let t = m3(T);
        let ti = m3(T_INV);
        assert!((t * ti - Matrix3::identity()).abs().max() < 1e-14);
        let lam = ti * a.try_inverse().unwrap() * t;
        let (g, al, be) = eigenvalues_of_a_inverse();
        let expect = Matrix3::new(g, 0.0, 0.0, 0.0, al, -be, 0.0, be, al);
        assert!((lam - expect).abs().max() < 1e-12, "{lam}");
        // The nodes are A's row sums (consistency), c₃ = 1 (stiffly accurate).
        let c = nodes();
        for i in 0..3 {
            assert!((a.row(i).sum() - c[i]).abs() < 1e-15);
        }
    }

    /// Prothero–Robinson: `y' = λ (y − g(t)) + g'(t)`, `g = sin t`, solution `y = sin t`.
    struct ProtheroRobinson(f64);
    impl OdeSystem for ProtheroRobinson {
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = self.0 * (y[0] - t.sin()) + t.cos();
            Ok(())
        }
    }

    /// `y' = cos(t) y`, `y = exp(sin t)`.
    struct Exponential;
    impl OdeSystem for Exponential {
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = t.cos() * y[0];
            Ok(())
        }
    }

    /// A stiff linear system with eigenvalues −1 and −10⁴:
    /// `y = (e^{−t} + e^{−10⁴ t}, e^{−t} − e^{−10⁴ t})` after the rotation by 45°.
    struct StiffLinear;
    impl OdeSystem for StiffLinear {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            let (a, b) = (-1.0, -1e4);
            dy[0] = 0.5 * (a + b) * y[0] + 0.5 * (a - b) * y[1];
            dy[1] = 0.5 * (a - b) * y[0] + 0.5 * (a + b) * y[1];
            Ok(())
        }
    }

    fn run<S: OdeSystem>(
        sys: &mut S,
        y0: &[f64],
        t_end: f64,
        tol: Tolerances,
        w: Radau5,
    ) -> (Vec<f64>, StepStats) {
        let mut w = w;
        let mut nw = DenseNewton::new(y0.len());
        let (y, s, _) = w
            .integrate(sys, &mut nw, 0.0, y0, t_end, &tol, [], |_, _, _| Ok::<(), NumericalFailure>(()))
            .unwrap();
        (y, s)
    }

    #[test]
    fn fifth_order_at_the_step_ends() {
        // Fixed steps h, h/2, h/4: the error at t = 2 falls by 2⁵ per halving.
        let tol = Tolerances::new(1e-13, 1e-13);
        let errs: Vec<f64> = [0.2, 0.1, 0.05]
            .iter()
            .map(|&h| {
                let (y, _) = run(&mut Exponential, &[1.0], 2.0, tol, Radau5::new(1).with_fixed_step(h));
                (y[0] - 2f64.sin().exp()).abs()
            })
            .collect();
        for k in 0..2 {
            let order = (errs[k] / errs[k + 1]).log2();
            assert!((4.6..5.6).contains(&order), "observed order {order}, errors {errs:?}");
        }
    }

    #[test]
    fn stiff_prothero_robinson_is_accurate_in_few_steps() {
        let lambda = -1e6;
        for &rtol in &[1e-4, 1e-6, 1e-8] {
            let tol = Tolerances::new(rtol, rtol);
            let (y, s) = run(&mut ProtheroRobinson(lambda), &[0.0], 10.0, tol, Radau5::new(1));
            // RADAU5 controls its local error at 0.1 rtol^(2/3) (its tolerance transformation).
            let err = (y[0] - 10f64.sin()).abs();
            assert!(err < rtol.powf(2.0 / 3.0), "rtol {rtol}: error {err}");
            // An explicit method would need |λ| t / 3.3 ≈ 3·10⁶ steps.
            assert!(s.accepted < 400, "{s:?}");
        }
    }

    #[test]
    fn stiff_linear_matches_closed_form_with_dense_output() {
        let mut w = Radau5::new(2);
        let mut nw = DenseNewton::new(2);
        let grid: Vec<f64> = (0..=50).map(|k| k as f64 * 0.1).collect();
        let mut max_err: f64 = 0.0;
        let mut count = 0;
        let (y, stats, _) = w
            .integrate(
                &mut StiffLinear,
                &mut nw,
                0.0,
                &[2.0, 0.0],
                5.0,
                &Tolerances::new(1e-9, 1e-12),
                grid,
                |_, t, y| {
                    let (f, s) = ((-t).exp(), (-1e4 * t).exp());
                    max_err = max_err.max((y[0] - f - s).abs()).max((y[1] - f + s).abs());
                    count += 1;
                    Ok::<(), NumericalFailure>(())
                },
            )
            .unwrap();
        assert_eq!(count, 51);
        assert!(max_err < 1e-7, "dense output error {max_err}");
        assert!((y[0] - (-5f64).exp()).abs() < 1e-9);
        // Dormand–Prince needs about 10⁴ · 5 / 3.3 steps here.
        let mut dp = Dopri5::new(2);
        let (_, dps) = dp
            .integrate(
                &mut StiffLinear,
                0.0,
                &[2.0, 0.0],
                5.0,
                &Tolerances::new(1e-9, 1e-12),
                [],
                |_, _, _| Ok::<(), NumericalFailure>(()),
            )
            .unwrap();
        assert!(stats.accepted * 20 < dps.accepted, "radau {stats:?}, dopri {dps:?}");
    }

    struct Blowup;
    impl OdeSystem for Blowup {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = y[0] * y[0];
            Ok(())
        }
    }

    #[test]
    fn blow_up_is_a_failure_not_a_hang() {
        let mut w = Radau5::new(1);
        let mut nw = DenseNewton::new(1);
        let r = w.integrate(
            &mut Blowup,
            &mut nw,
            0.0,
            &[1.0],
            2.0,
            &Tolerances::new(1e-8, 1e-10),
            [],
            |_, _, _| Ok::<(), NumericalFailure>(()),
        );
        assert!(
            matches!(r, Err(NumericalFailure::StepUnderflow { t, .. }) | Err(NumericalFailure::TooManySteps { t, .. }) if (t - 1.0).abs() < 1e-2),
            "{r:?}"
        );
    }
}
