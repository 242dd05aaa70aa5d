//! Adaptive, error-controlled integration with dense output: Dormand–Prince 5(4)
//! (Hairer, Nørsett, Wanner, *Solving ODEs I*, II.5, code DOPRI5), with its
//! fourth-order continuous extension and the PI step-size controller.
//!
//! Why our own and not diffsol: the product needs (a) no allocation per step, so
//! that the cost per robot-step stays flat up to 10,000 robots, (b) a numerical
//! failure that names the robot, the time and the quantity, which only the
//! right-hand side knows, and (c) output exactly on a fixed grid ending at `t_end`.
//! Dormand–Prince is also the reference the performance goals are stated against.

use crate::errors::NumericalFailure;

/// An ODE `dy/dt = f(t, y)` whose evaluation can fail with a named fault.
pub trait OdeSystem {
    /// Writes `f(t, y)` into `dy`.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure>;
}

/// Is step `h` at time `t` too small to go on, over an integration of length `span`?
/// Below 10 ulp of t the time no longer advances; below 1e-12 of the span the run
/// would need more than 10¹² steps — a path that blows up, not a hard problem.
#[inline]
pub fn step_too_small(h: f64, t: f64, span: f64) -> bool {
    h.abs() <= (10.0 * f64::EPSILON * t.abs()).max(1e-12 * span.abs()).max(f64::MIN_POSITIVE)
}

/// Tolerances and limits of one integration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step (default: the whole interval).
    pub h_max: f64,
    /// Step budget.
    pub max_steps: usize,
}

impl Tolerances {
    /// `rtol`, `atol` with no step-size cap and a budget of ten million steps.
    pub fn new(rtol: f64, atol: f64) -> Self {
        Tolerances { rtol, atol, h_max: f64::INFINITY, max_steps: 10_000_000 }
    }
}

/// Counters of one integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StepStats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
}

/// The `h|λ|` above which [`Dopri5::detect_stiffness`] counts a step as stability-limited.
pub const STIFF_H_LAMBDA: f64 = 2.0;
/// Stability-limited steps in a row that make [`Dopri5::detect_stiffness`] report stiffness.
pub const STIFF_STEPS: u32 = 10;

/// The outcome of [`Dopri5::detect_stiffness`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StiffnessProbe {
    /// Whether the stiffness test fired.
    pub stiff: bool,
    /// How far the probe integrated.
    pub t: f64,
    /// The probe's counters.
    pub steps: StepStats,
    /// The largest `h|λ|` estimate seen on an accepted step.
    pub h_lambda: f64,
}

/// How [`Dopri5::integrate_watching`] watches for stiffness.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StiffnessWatch {
    /// Accepted steps watched (the test runs on these only).
    pub steps: u64,
    /// Stop when the watch ends, stiff or not (a probe); else integrate on to
    /// `t_end` unless the test fires. (A probe passes no output times.)
    pub stop_after: bool,
}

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

/// Hairer's stiffness test on successive accepted steps ([`Dopri5::detect_stiffness`]).
#[derive(Default)]
struct StiffnessTest {
    stiff_steps: u32,
    non_stiff_steps: u32,
}

impl StiffnessTest {
    /// Records one accepted step's `h|λ|`; true once [`STIFF_STEPS`] of them exceed
    /// [`STIFF_H_LAMBDA`] without 6 non-stiff ones in between.
    fn record(&mut self, h_lambda: f64) -> bool {
        if h_lambda > STIFF_H_LAMBDA {
            self.non_stiff_steps = 0;
            self.stiff_steps += 1;
        } else {
            self.non_stiff_steps += 1;
            if self.non_stiff_steps >= 6 {
                self.stiff_steps = 0;
            }
        }
        self.stiff_steps >= STIFF_STEPS
    }
}

// Dormand–Prince 5(4) coefficients.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Shampine's fourth-order extension, as in DOPRI5's CONTD5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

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
        let mut outputs = outputs.into_iter().peekable();
        let run = self.integrate_watching(sys, t0, y0, t_end, tol, &mut outputs, None, on_output)?;
        Ok((self.y.clone(), run.stats))
    }

    /// [`Dopri5::integrate`], watching the first `watch.steps` accepted steps for
    /// stiffness as [`Dopri5::detect_stiffness`] does. When the test fires the run
    /// stops at the end of that step — every output up to it delivered, the rest
    /// left in `outputs` — so that an implicit method can continue from
    /// [`Dopri5::state`] instead of repeating the work (`method = auto`); with
    /// `watch.stop_after` it also stops when the watch ends without firing.
    #[allow(clippy::too_many_arguments)] // Dopri5::integrate plus the watch
    pub fn integrate_watching<S: OdeSystem, E: From<NumericalFailure>, I: Iterator<Item = f64>>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        tol: &Tolerances,
        outputs: &mut std::iter::Peekable<I>,
        watch: Option<StiffnessWatch>,
        mut on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
    ) -> Result<WatchedRun, E> {
        self.y.copy_from_slice(y0);
        let mut run = WatchedRun {
            t: t0,
            h: 0.0,
            stats: StepStats::default(),
            probe: watch.map(|_| StiffnessProbe { t: t0, ..StiffnessProbe::default() }),
            finished: true,
        };
        // Outputs at the start need no step.
        while let Some(&to) = outputs.peek() {
            if to > t0 {
                break;
            }
            on_output(sys, to, &self.y)?;
            outputs.next();
        }
        if t_end <= t0 {
            return Ok(run);
        }
        sys.rhs(t0, &self.y, &mut self.k[0])?;
        run.stats.rhs_evaluations += 1;
        let h = self.initial_step(sys, t0, t_end, tol, &mut run.stats)?;
        let mut c = StepControl { t: t0, h, fac_old: 1e-4, last_rejected: false, stats: run.stats };
        let mut test = StiffnessTest::default();
        loop {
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
            while let Some(&to) = outputs.peek() {
                if to > t_new {
                    break;
                }
                if to >= t_end {
                    on_output(sys, t_end, &self.y_new)?;
                } else {
                    self.interpolate((to - c.t) / h);
                    on_output(sys, to, &self.dense)?;
                }
                outputs.next();
            }
            self.advance(&mut c, t_new);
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
        if c.stats.accepted + c.stats.rejected >= tol.max_steps as u64 {
            return Err(NumericalFailure::TooManySteps { t: c.t, max_steps: tol.max_steps });
        }
        if step_too_small(c.h, c.t, t_end - t0) {
            return Err(NumericalFailure::StepUnderflow { t: c.t, h: c.h });
        }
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
        // Error estimate h Σ eᵢ kᵢ, into y_stage (free after the stages).
        for j in 0..self.y.len() {
            let k = &self.k;
            self.y_stage[j] =
                h * (E1 * k[0][j] + E3 * k[2][j] + E4 * k[3][j] + E5 * k[4][j] + E6 * k[5][j] + E7 * k[6][j]);
        }
        let err = err_norm(&self.y_stage, &self.y, &self.y_new, tol);
        if !err.is_finite() {
            // A non-finite estimate from finite stages: retry much smaller.
            c.stats.rejected += 1;
            c.h *= FAC_MIN;
            c.last_rejected = true;
            return Ok(Attempt::Rejected);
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

    /// Hairer's stiffness detection of DOPRI5 (*Solving ODEs II*, IV.2, "Stiffness
    /// detection"; dopri5.f, NSTIFF): integrates like [`Dopri5::integrate`] without
    /// output for at most `max_accepted` accepted steps, estimating `h|λ|` after each
    /// one by `h ‖k₇ − k₆‖ / ‖y₇ − y₆‖` (the last two stages share t + h). The loop is
    /// stiff when that exceeds [`STIFF_H_LAMBDA`] on [`STIFF_STEPS`] accepted steps
    /// without 6 non-stiff ones in between. DOPRI5 uses 3.25 and 15, the boundary on
    /// the negative real axis; the formation's fast modes are complex, and there the
    /// PI controller holds the step at h|λ| ≈ 2.9 (Fig. 4, k1 = 150), so we test
    /// against 2 — an accuracy-limited step resolves its fastest active mode with
    /// h|λ| well below 1.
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
        let run = self.integrate_watching(sys, t0, y0, t_end, tol, &mut none, Some(watch), |_, _, _| {
            Ok::<(), NumericalFailure>(())
        })?;
        Ok(run.probe.unwrap_or_default())
    }

    /// Stages 2–7 from k₁ = f(t, y); y_new is the fifth-order solution, k₇ = f(t+h, y_new).
    fn stages<S: OdeSystem>(&mut self, sys: &mut S, t: f64, h: f64) -> Result<(), NumericalFailure> {
        let n = self.y.len();
        let Dopri5 { k, y, y_stage, y_new, .. } = self;
        let [k1, k2, k3, k4, k5, k6, k7] = k;
        for j in 0..n {
            y_stage[j] = y[j] + h * A21 * k1[j];
        }
        sys.rhs(t + C2 * h, y_stage, k2)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (A31 * k1[j] + A32 * k2[j]);
        }
        sys.rhs(t + C3 * h, y_stage, k3)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (A41 * k1[j] + A42 * k2[j] + A43 * k3[j]);
        }
        sys.rhs(t + C4 * h, y_stage, k4)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j]);
        }
        sys.rhs(t + C5 * h, y_stage, k5)?;
        for j in 0..n {
            y_stage[j] = y[j] + h * (A61 * k1[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j]);
        }
        sys.rhs(t + h, y_stage, k6)?;
        for j in 0..n {
            y_new[j] = y[j] + h * (A71 * k1[j] + A73 * k3[j] + A74 * k4[j] + A75 * k5[j] + A76 * k6[j]);
        }
        sys.rhs(t + h, y_new, k7)
    }

    /// The coefficients of the continuous extension over the accepted step.
    fn prepare_dense(&mut self, h: f64) {
        let Dopri5 { k, y, y_new, cont, .. } = self;
        for j in 0..y.len() {
            let ydiff = y_new[j] - y[j];
            let bspl = h * k[0][j] - ydiff;
            cont[0][j] = y[j];
            cont[1][j] = ydiff;
            cont[2][j] = bspl;
            cont[3][j] = ydiff - h * k[6][j] - bspl;
            cont[4][j] =
                h * (D1 * k[0][j] + D3 * k[2][j] + D4 * k[3][j] + D5 * k[4][j] + D6 * k[5][j] + D7 * k[6][j]);
        }
    }

    /// The dense-output state at fraction θ ∈ [0, 1] of the step, into `dense`.
    fn interpolate(&mut self, theta: f64) {
        let theta1 = 1.0 - theta;
        let [c0, c1, c2, c3, c4] = &self.cont;
        for (j, d) in self.dense.iter_mut().enumerate() {
            *d = c0[j] + theta * (c1[j] + theta1 * (c2[j] + theta * (c3[j] + theta1 * c4[j])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Harmonic oscillator y'' = −y: y = (cos t, −sin t).
    struct Oscillator;
    impl OdeSystem for Oscillator {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = y[1];
            dy[1] = -y[0];
            Ok(())
        }
    }

    /// Exponential growth with a time-dependent rate: y' = cos(t) y, y = exp(sin t).
    struct Exponential;
    impl OdeSystem for Exponential {
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = t.cos() * y[0];
            Ok(())
        }
    }

    struct Blowup;
    impl OdeSystem for Blowup {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = y[0] * y[0]; // y = 1/(1 − t): blows up at t = 1
            Ok(())
        }
    }

    #[test]
    fn oscillator_with_dense_output_matches_closed_form() {
        let mut w = Dopri5::new(2);
        let grid: Vec<f64> = (0..=100).map(|k| k as f64 * 0.1).collect();
        let mut max_err: f64 = 0.0;
        let mut count = 0;
        let (y, stats) = w
            .integrate(
                &mut Oscillator,
                0.0,
                &[1.0, 0.0],
                10.0,
                &Tolerances::new(1e-10, 1e-12),
                grid,
                |_, t, y| {
                    max_err = max_err.max((y[0] - t.cos()).abs()).max((y[1] + t.sin()).abs());
                    count += 1;
                    Ok::<(), NumericalFailure>(())
                },
            )
            .unwrap();
        assert_eq!(count, 101);
        // Dense output is fourth order: a little looser than the step end points.
        assert!(max_err < 1e-8, "dense output error {max_err}");
        assert_relative_eq!(y[0], 10f64.cos(), epsilon = 1e-8);
        assert!(stats.accepted > 10 && stats.rhs_evaluations == 6 * (stats.accepted + stats.rejected) + 2);
    }

    #[test]
    fn error_shrinks_with_tolerance() {
        let mut errors = Vec::new();
        for &rtol in &[1e-4, 1e-7, 1e-10] {
            let mut w = Dopri5::new(1);
            let (y, _) = w
                .integrate(
                    &mut Exponential,
                    0.0,
                    &[1.0],
                    20.0,
                    &Tolerances::new(rtol, rtol * 1e-2),
                    [],
                    |_, _, _| Ok::<(), NumericalFailure>(()),
                )
                .unwrap();
            errors.push((y[0] - 20f64.sin().exp()).abs());
        }
        assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
        assert!(errors[2] < 1e-8);
    }

    #[test]
    fn blow_up_is_a_failure_not_a_hang() {
        let mut w = Dopri5::new(1);
        let r = w.integrate(&mut Blowup, 0.0, &[1.0], 2.0, &Tolerances::new(1e-8, 1e-10), [], |_, _, _| {
            Ok::<(), NumericalFailure>(())
        });
        assert!(
            matches!(r, Err(NumericalFailure::StepUnderflow { t, .. }) if (t - 1.0).abs() < 1e-3),
            "{r:?}"
        );
    }
}
