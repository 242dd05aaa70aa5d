//! Dormand–Prince 5(4) (Hairer, Nørsett, Wanner, *Solving ODEs I*, II.5, code
//! DOPRI5), with its fourth-order continuous extension and the PI step-size
//! controller. The coefficients are [`DOPRI5`]'s.

use std::iter::Peekable;

use super::stiffness::{StiffnessProbe, StiffnessTest, StiffnessWatch};
use super::tableau::DOPRI5;
use super::{
    check_step, deliver_initial, deliver_step, OdeSystem, StepMonitor, StepStats, Tolerances, Unmonitored,
};
use crate::errors::NumericalFailure;

/// Where [`Dopri5::integrate_watching`] stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WatchedRun {
    /// The time reached (`t_end` when finished).
    pub t: f64,
    /// The next step size the controller proposed there.
    pub h: f64,
    /// Counters.
    pub stats: StepStats,
    /// The stiffness test's record, when watching.
    pub probe: Option<StiffnessProbe>,
    /// Whether `t_end` was reached.
    pub finished: bool,
}

/// Step-size controller constants of DOPRI5.
const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 10.0;
const BETA: f64 = 0.04;

/// The step-size controller's state between attempts.
struct StepControl {
    t: f64,
    h: f64,
    fac_old: f64,
    last_rejected: bool,
    stats: StepStats,
}

/// The outcome of one attempted step.
enum Attempt {
    Rejected,
    /// Accepted with step `h`; `last` if it ends at t_end; `h_lambda` the stiffness
    /// estimate (0 unless measured).
    Accepted {
        h: f64,
        last: bool,
        h_lambda: f64,
    },
}

/// Reusable Dormand–Prince workspace for systems of one dimension.
#[derive(Clone, Debug)]
pub struct Dopri5 {
    k: [Vec<f64>; 7],
    y: Vec<f64>,
    y_stage: Vec<f64>,
    y_new: Vec<f64>,
    cont: [Vec<f64>; 5],
    dense: Vec<f64>,
}

fn err_norm(err: &[f64], y: &[f64], y_new: &[f64], tol: &Tolerances) -> f64 {
    let mut sum = 0.0;
    for ((e, a), b) in err.iter().zip(y).zip(y_new) {
        let sc = tol.atol + tol.rtol * a.abs().max(b.abs());
        let r = e / sc;
        sum += r * r;
    }
    (sum / err.len() as f64).sqrt()
}

impl Dopri5 {
    /// A workspace for systems of dimension `n`.
    pub fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Dopri5 {
            k: [v(), v(), v(), v(), v(), v(), v()],
            y: v(),
            y_stage: v(),
            y_new: v(),
            cont: [v(), v(), v(), v(), v()],
            dense: v(),
        }
    }

    /// The initial step of Hairer's HINIT: an explicit Euler step's error estimate.
    fn initial_step<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        t0: f64,
        t_end: f64,
        tol: &Tolerances,
        stats: &mut StepStats,
    ) -> Result<f64, NumericalFailure> {
        let n = self.y.len() as f64;
        let span = (t_end - t0).abs();
        let sc = |y: f64| tol.atol + tol.rtol * y.abs();
        let (mut dnf, mut dny) = (0.0, 0.0);
        for (y, f) in self.y.iter().zip(&self.k[0]) {
            dnf += (f / sc(*y)).powi(2);
            dny += (y / sc(*y)).powi(2);
        }
        let mut h = if dnf <= 1e-10 || dny <= 1e-10 { 1e-6 } else { 0.01 * (dny / dnf).sqrt() };
        h = h.min(tol.h_max).min(span);
        for ((ys, y), f) in self.y_stage.iter_mut().zip(&self.y).zip(&self.k[0]) {
            *ys = y + h * f;
        }
        sys.rhs(t0 + h, &self.y_stage, &mut self.k[1])?;
        stats.rhs_evaluations += 1;
        let mut der2 = 0.0;
        for ((f1, f0), y) in self.k[1].iter().zip(&self.k[0]).zip(&self.y) {
            der2 += ((f1 - f0) / sc(*y)).powi(2);
        }
        let der2 = (der2 / n).sqrt() / h;
        let der12 = der2.max((dnf / n).sqrt());
        let h1 = if der12 <= 1e-15 { (h * 1e-3).max(1e-6) } else { (0.01 / der12).powf(0.2) };
        Ok((100.0 * h).min(h1).min(tol.h_max).min(span))
    }

    /// Integrates from `(t0, y0)` to `t_end`, calling `on_output(sys, t, y)` at each
    /// time of `outputs` (increasing, inside `[t0, t_end]`) with the dense-output
    /// state; an output at exactly `t_end` receives the final step's end point.
    /// Returns the final state and the step counters.
    /// The callback's own error type `E` stops the run as well.
    #[allow(clippy::too_many_arguments)] // the integration problem, spelled out: no wrapper struct to build
    pub fn integrate<S: OdeSystem, E: From<NumericalFailure>>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: impl IntoIterator<Item = f64>,
        on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<(Vec<f64>, StepStats), E> {
        self.integrate_monitored(sys, t0, y0, t_end, tol, outputs, &mut Unmonitored, on_output)
    }

    /// [`Dopri5::integrate`] under a [`StepMonitor`] (e.g. a
    /// [`crate::cancel::RunControl`]): asked before every attempted step whether to
    /// go on, told the time after every accepted one.
    #[allow(clippy::too_many_arguments)] // Dopri5::integrate plus the monitor
    pub fn integrate_monitored<S: OdeSystem, E: From<NumericalFailure>, M: StepMonitor<E> + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: impl IntoIterator<Item = f64>,
        monitor: &mut M,
        on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<(Vec<f64>, StepStats), E> {
        let mut outputs = outputs.into_iter().peekable();
        let run = self.integrate_watching(sys, t0, y0, t_end, tol, &mut outputs, None, monitor, on_output)?;
        Ok((self.y.clone(), run.stats))
    }

    /// [`Dopri5::integrate_monitored`], watching the first `watch.steps` accepted
    /// steps for stiffness as [`Dopri5::detect_stiffness`] does. When the test fires
    /// the run stops at the end of that step — every output up to it delivered, the
    /// rest left in `outputs` — so that an implicit method can continue from
    /// [`Dopri5::state`] instead of repeating the work (`method = auto`); with
    /// `watch.stop_after` it also stops when the watch ends without firing.
    #[allow(clippy::too_many_arguments)] // Dopri5::integrate plus the watch and the monitor
    pub fn integrate_watching<S, E, I, M>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: &mut Peekable<I>,
        watch: Option<StiffnessWatch>,
        monitor: &mut M,
        mut on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<WatchedRun, E>
    where
        S: OdeSystem,
        E: From<NumericalFailure>,
        I: Iterator<Item = f64>,
        M: StepMonitor<E> + ?Sized,
    {
        self.y.copy_from_slice(y0);
        let mut run = WatchedRun {
            t: t0,
            h: 0.0,
            stats: StepStats::default(),
            probe: watch.map(|_| StiffnessProbe { t: t0, ..StiffnessProbe::default() }),
            finished: true,
        };
        deliver_initial(sys, outputs, t0, &self.y, &mut on_output)?;
        if t_end <= t0 {
            return Ok(run);
        }
        sys.rhs(t0, &self.y, &mut self.k[0])?;
        run.stats.rhs_evaluations += 1;
        let h = self.initial_step(sys, t0, t_end, tol, &mut run.stats)?;
        let mut c = StepControl { t: t0, h, fac_old: 1e-4, last_rejected: false, stats: run.stats };
        let mut test = StiffnessTest::default();
        loop {
            monitor.before_step(c.t)?;
            let watching = watch.filter(|w| c.stats.accepted < w.steps);
            let Attempt::Accepted { h, last, h_lambda } =
                self.attempt(sys, &mut c, t0, t_end, tol, watching.is_some())?
            else {
                continue;
            };
            let t_new = if last { t_end } else { c.t + h };
            // Dense output only for steps that hold an output time.
            if outputs.peek().is_some_and(|&to| to <= t_new) {
                self.prepare_dense(h);
            }
            let t = c.t;
            let Dopri5 { y_new, cont, dense, .. } = self;
            deliver_step(
                sys,
                outputs,
                t_new,
                t_end,
                y_new,
                dense,
                |to, d| interpolate(cont, (to - t) / h, d),
                &mut on_output,
            )?;
            self.advance(&mut c, t_new);
            monitor.after_accepted(c.t);
            let mut stop = last;
            if let (Some(w), Some(probe)) = (watching, run.probe.as_mut()) {
                probe.h_lambda = probe.h_lambda.max(h_lambda);
                probe.stiff |= test.record(h_lambda);
                stop |= probe.stiff || (w.stop_after && c.stats.accepted >= w.steps);
                probe.t = c.t;
                probe.steps = c.stats;
            }
            if stop {
                run.t = c.t;
                run.h = c.h;
                run.stats = c.stats;
                run.finished = last;
                return Ok(run);
            }
        }
    }

    /// Hairer's stiffness detection of DOPRI5 (*Solving ODEs II*, IV.2, "Stiffness
    /// detection"; dopri5.f, NSTIFF): integrates like [`Dopri5::integrate`] without
    /// output for at most `max_accepted` accepted steps, estimating `h|λ|` after each
    /// one by `h ‖k₇ − k₆‖ / ‖y₇ − y₆‖` (the last two stages share t + h). The loop is
    /// stiff when that exceeds [`super::STIFF_H_LAMBDA`] on [`super::STIFF_STEPS`] accepted steps
    /// without 6 non-stiff ones in between. DOPRI5 uses 3.25 and 15, the boundary on
    /// the negative real axis; the formation's fast modes are not all real, and the PI
    /// controller holds the step at h|λ| ≈ 2.9 on Fig. 4 (k1 = 150), ≈ 1.75 on Fig. 5
    /// and ≈ 1.76 on the EtsRo torque loop (K1 = 35 on M̄22 ≈ 0.09), so we test against
    /// 1.5 — an accuracy-limited step resolves its fastest active mode with h|λ| well
    /// below 1 (0.2–0.9 on etsro-limits, whose steps accuracy limits throughout).
    pub fn detect_stiffness<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        max_accepted: u64,
    ) -> Result<StiffnessProbe, NumericalFailure> {
        let watch = StiffnessWatch { steps: max_accepted, stop_after: true };
        let mut none = std::iter::empty().peekable();
        let run = self.integrate_watching(
            sys,
            t0,
            y0,
            t_end,
            tol,
            &mut none,
            Some(watch),
            &mut Unmonitored,
            |_, _, _| Ok::<(), NumericalFailure>(()),
        )?;
        Ok(run.probe.unwrap_or_default())
    }

    /// The current state: after [`Dopri5::integrate_watching`], the state at its `t`.
    pub fn state(&self) -> &[f64] {
        &self.y
    }

    /// One attempted step from `c.t` with `c.h` (Hairer's DOPRI5 step and PI step-size
    /// control): on acceptance `y_new` and the stages hold the step, `c.h` is the next
    /// step size, and the caller reads its outputs before [`Dopri5::advance`]. With
    /// `measure_stiffness`, also `h|λ| ≈ h ‖k₇ − k₆‖ / ‖y₇ − y₆‖`.
    fn attempt<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        c: &mut StepControl,
        t0: f64,
        t_end: f64,
        tol: &Tolerances,
        measure_stiffness: bool,
    ) -> Result<Attempt, NumericalFailure> {
        check_step(&c.stats, tol, c.t, c.h, t_end - t0)?;
        let last = c.t + 1.01 * c.h >= t_end;
        if last {
            c.h = t_end - c.t;
        }
        let h = c.h;
        self.stages(sys, c.t, h)?;
        c.stats.rhs_evaluations += 6;
        let mut h_lambda = 0.0;
        if measure_stiffness {
            // Stages 6 and 7 share t + h: their difference quotient estimates |λ|.
            let (mut num, mut den) = (0.0, 0.0);
            for j in 0..self.y.len() {
                num += (self.k[6][j] - self.k[5][j]).powi(2);
                den += (self.y_new[j] - self.y_stage[j]).powi(2);
            }
            if den > 0.0 {
                h_lambda = h * (num / den).sqrt();
            }
        }
        // Error estimate h Σ eᵢ kᵢ (e₂ = 0), into y_stage (free after the stages).
        let e = &DOPRI5.error;
        for j in 0..self.y.len() {
            let k = &self.k;
            self.y_stage[j] = h
                * (e[0] * k[0][j]
                    + e[2] * k[2][j]
                    + e[3] * k[3][j]
                    + e[4] * k[4][j]
                    + e[5] * k[5][j]
                    + e[6] * k[6][j]);
        }
        let err = err_norm(&self.y_stage, &self.y, &self.y_new, tol);
        if !err.is_finite() {
            // A non-finite estimate from finite stages: retry much smaller.
            c.stats.rejected += 1;
            c.h *= FAC_MIN;
            c.last_rejected = true;
            return Ok(Attempt::Rejected);
        }
        if err <= 1.0 {
            if let Some(factor) = sys.step_limit(c.t, &self.y, c.t + h, &self.y_new) {
                // The system refuses the step (it would leave its set): retry shorter.
                c.stats.rejected += 1;
                c.h *= factor.clamp(FAC_MIN, 0.9);
                c.last_rejected = true;
                return Ok(Attempt::Rejected);
            }
        }
        let fac11 = err.powf(0.2 - BETA * 0.75);
        if err <= 1.0 {
            c.stats.accepted += 1;
            let fac = (fac11 / c.fac_old.powf(BETA) / SAFETY).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
            c.fac_old = err.max(1e-4);
            let mut h_new = (h / fac).min(tol.h_max);
            if c.last_rejected {
                h_new = h_new.min(h);
            }
            c.last_rejected = false;
            c.h = h_new;
            Ok(Attempt::Accepted { h, last, h_lambda })
        } else {
            c.stats.rejected += 1;
            c.h /= (fac11 / SAFETY).min(1.0 / FAC_MIN);
            c.last_rejected = true;
            Ok(Attempt::Rejected)
        }
    }

    /// Completes an accepted step: first same as last (k₇ is f at the new point), the
    /// new state, the new time.
    fn advance(&mut self, c: &mut StepControl, t_new: f64) {
        self.k.swap(0, 6);
        std::mem::swap(&mut self.y, &mut self.y_new);
        c.t = t_new;
    }

    /// Stages 2–7 from k₁ = f(t, y); y_new is the fifth-order solution, k₇ = f(t+h, y_new).
    fn stages<S: OdeSystem>(&mut self, sys: &mut S, t: f64, h: f64) -> Result<(), NumericalFailure> {
        let (c, a) = (&DOPRI5.tableau.c, &DOPRI5.tableau.a);
        let n = self.y.len();
        let Dopri5 { k, y, y_stage, y_new, .. } = self;
        let [k1, k2, k3, k4, k5, k6, k7] = k;
        for j in 0..n {
            y_stage[j] = y[j] + h * a[1][0] * k1[j];
        }
        sys.rhs(t + c[1] * h, y_stage, k2)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (a[2][0] * k1[j] + a[2][1] * k2[j]);
        }
        sys.rhs(t + c[2] * h, y_stage, k3)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (a[3][0] * k1[j] + a[3][1] * k2[j] + a[3][2] * k3[j]);
        }
        sys.rhs(t + c[3] * h, y_stage, k4)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (a[4][0] * k1[j] + a[4][1] * k2[j] + a[4][2] * k3[j] + a[4][3] * k4[j]);
        }
        sys.rhs(t + c[4] * h, y_stage, k5)?;
        for j in 0..n {
            y_stage[j] = y[j]
                + h * (a[5][0] * k1[j]
                    + a[5][1] * k2[j]
                    + a[5][2] * k3[j]
                    + a[5][3] * k4[j]
                    + a[5][4] * k5[j]);
        }
        // c₆ = c₇ = 1; a₇₂ = 0.
        sys.rhs(t + h, y_stage, k6)?;
        for j in 0..n {
            y_new[j] = y[j]
                + h * (a[6][0] * k1[j]
                    + a[6][2] * k3[j]
                    + a[6][3] * k4[j]
                    + a[6][4] * k5[j]
                    + a[6][5] * k6[j]);
        }
        sys.rhs(t + h, y_new, k7)
    }

    /// The coefficients of the continuous extension over the accepted step.
    fn prepare_dense(&mut self, h: f64) {
        let d = &DOPRI5.dense;
        let Dopri5 { k, y, y_new, cont, .. } = self;
        for j in 0..y.len() {
            let ydiff = y_new[j] - y[j];
            let bspl = h * k[0][j] - ydiff;
            cont[0][j] = y[j];
            cont[1][j] = ydiff;
            cont[2][j] = bspl;
            cont[3][j] = ydiff - h * k[6][j] - bspl;
            cont[4][j] = h
                * (d[0] * k[0][j]
                    + d[2] * k[2][j]
                    + d[3] * k[3][j]
                    + d[4] * k[4][j]
                    + d[5] * k[5][j]
                    + d[6] * k[6][j]);
        }
    }
}

/// The dense-output state at fraction θ ∈ [0, 1] of the step, from the coefficients
/// of [`Dopri5::prepare_dense`], into `out`.
fn interpolate(cont: &[Vec<f64>; 5], theta: f64, out: &mut [f64]) {
    let theta1 = 1.0 - theta;
    let [c0, c1, c2, c3, c4] = cont;
    for (j, d) in out.iter_mut().enumerate() {
        *d = c0[j] + theta * (c1[j] + theta1 * (c2[j] + theta * (c3[j] + theta1 * c4[j])));
    }
}
