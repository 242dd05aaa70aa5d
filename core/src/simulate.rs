//! Simulation of the closed loop: integration with output on a fixed grid, each
//! sample carrying the state, the errors (7), the commands (12), (18) and V (14).

use serde::Serialize;

use crate::cancel::{Cancelled, RunControl};
use crate::closed_loop::{pose, s0_param, s_param, ClosedLoop};
use crate::dynamic_loop::{dynamic_pose, DynamicLoop, DYNAMIC_ROBOT_STATES};
use crate::dynamic_loop_jacobian::DynamicNewton;
use crate::errors::{CoreError, NumericalFailure};
use crate::formation::{Formation, Method, SimulationSettings};
use crate::integrator::{
    BlockRankTwoNewton, Dopri5, ImplicitStats, NewtonSolver, OdeSystem, Radau5, StepMonitor, StepStats,
    StiffnessProbe, StiffnessWatch, Tolerances,
};
use crate::resolution::{MAX_OUTPUT_SAMPLES, MIN_RELATIVE_TOLERANCE};

/// One robot at one output time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RobotSample {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Integrated heading θ (rad), continuous, not wrapped.
    pub theta: f64,
    /// Path parameter sᵢ.
    pub s: f64,
    /// x_e (7).
    pub xe: f64,
    /// y_e (7).
    pub ye: f64,
    /// θ_e (7), wrapped into (−π, π].
    pub thetae: f64,
    /// v (12).
    pub v: f64,
    /// ω (18).
    pub omega: f64,
    /// ṡᵢ (22).
    pub s_dot: f64,
    /// v as commanded (equal to `v` unless the plant saturates or holds it).
    pub v_cmd: f64,
    /// ω as commanded.
    pub omega_cmd: f64,
}

/// The dynamic part of one robot's sample (docs/theory.md section 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DynamicRobotSample {
    /// Right wheel torque τ_R (N m) of (34).
    pub tau_r: f64,
    /// Left wheel torque τ_L (N m).
    pub tau_l: f64,
    /// The estimate Θ̂ of `(m_c a, M̄11, M̄22, D̄11, D̄12, D̄22)`.
    pub theta_hat: [f64; 6],
    /// τ_R as commanded (equal to `tau_r` unless the plant saturates it).
    pub tau_r_cmd: f64,
    /// τ_L as commanded.
    pub tau_l_cmd: f64,
}

/// The formation at one output time.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Time t (s).
    pub t: f64,
    /// Centre parameter s₀.
    pub s0: f64,
    /// ṡ₀ (20).
    pub s0_dot: f64,
    /// V (14).
    #[serde(rename = "V")]
    pub lyapunov: f64,
    /// V₂ (33), dynamic loops only.
    #[serde(rename = "V2", skip_serializing_if = "Option::is_none")]
    pub lyapunov2: Option<f64>,
    /// The robots, in file order.
    pub robots: Vec<RobotSample>,
    /// The robots' torques and estimates, dynamic loops only (else empty).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dynamic: Vec<DynamicRobotSample>,
    /// The safety filter's columns, filtered loops only; the robots' `v_cmd`,
    /// `omega_cmd` then hold the nominal command (v⁰, ω⁰).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<crate::safety::SafetySample>,
}

impl Sample {
    /// `sqrt(Σ (sᵢ − s₀)²)`, the path-parameter error.
    pub fn sync_error(&self) -> f64 {
        self.robots.iter().map(|r| (r.s - self.s0).powi(2)).sum::<f64>().sqrt()
    }

    /// The loop's state at this sample, in the loop's own layout: per robot
    /// `(x, y, θ, s)`, for the dynamic loop then `ν = (v, ω)` and `Θ̂₁ … Θ̂₆`; then s₀
    /// (a run can start from it: [`crate::scenario::RunOptions::starting_at`]).
    pub fn loop_state(&self) -> Vec<f64> {
        let mut y = Vec::new();
        for (i, r) in self.robots.iter().enumerate() {
            y.extend([r.x, r.y, r.theta, r.s]);
            if let Some(d) = self.dynamic.get(i) {
                y.extend([r.v, r.omega]);
                y.extend(d.theta_hat);
            }
        }
        y.push(self.s0);
        y
    }
}

/// The number of points of [`output_grid`], counted arithmetically (never by
/// walking the grid): `⌊(t_end/h)(1 − 1e-12)⌋ + 2` at most, as a float so that a
/// count beyond every integer type (`output_step = 1e-300`) is still compared
/// honestly with [`MAX_OUTPUT_SAMPLES`]. An upper bound: the grid drops the last
/// multiple of `h` when it rounds to `t_end` or above.
pub fn output_count(t_end: f64, step: f64) -> f64 {
    (t_end / step * (1.0 - 1e-12)).floor().max(0.0) + 2.0
}

/// The output times `0, h, 2h, …` below `t_end`, then exactly `t_end`.
pub fn output_grid(t_end: f64, step: f64) -> impl Iterator<Item = f64> {
    let n = (t_end / step * (1.0 - 1e-12)).floor().max(0.0) as u64;
    (0..=n).map(move |k| k as f64 * step).filter(move |&t| t < t_end).chain(std::iter::once(t_end))
}

/// Checks that `t_end / output_step` asks for at most [`MAX_OUTPUT_SAMPLES`] samples.
pub fn check_output_count(t_end: f64, step: f64) -> Result<(), CoreError> {
    let count = output_count(t_end, step);
    if count > MAX_OUTPUT_SAMPLES as f64 {
        return Err(CoreError::TooMuchWork {
            what: "output samples t_end / output_step",
            count,
            cap: MAX_OUTPUT_SAMPLES,
        });
    }
    Ok(())
}

/// A closed loop that can be simulated: a vector field whose evaluations also fill samples.
pub trait SimulatedLoop: OdeSystem {
    /// The initial state.
    fn initial_state(&self) -> Vec<f64>;
    /// Evaluates the loop at `(t, y)` and writes the sample.
    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure>;
    /// The structured Newton solver of this loop for the implicit method, if it has
    /// one; loops without one run explicitly (and reject `method = implicit`).
    fn newton_solver(&self) -> Option<Box<dyn NewtonSolver<Self>>>
    where
        Self: Sized,
    {
        None
    }
}

impl SimulatedLoop for ClosedLoop<'_> {
    fn initial_state(&self) -> Vec<f64> {
        ClosedLoop::initial_state(self)
    }
    fn newton_solver(&self) -> Option<Box<dyn NewtonSolver<Self>>> {
        Some(Box::new(BlockRankTwoNewton::new(self.robots().len())))
    }
    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.evaluate(t, y)?;
        out.t = t;
        out.s0 = s0_param(y);
        out.s0_dot = self.shared().s0_dot;
        out.lyapunov = self.lyapunov();
        out.lyapunov2 = None;
        out.dynamic.clear();
        out.robots.resize(self.robots().len(), RobotSample::default());
        for (i, (r, ev)) in out.robots.iter_mut().zip(self.robots()).enumerate() {
            let p = pose(y, i);
            *r = RobotSample {
                x: p.x,
                y: p.y,
                theta: p.theta,
                s: s_param(y, i),
                xe: ev.error.xe,
                ye: ev.error.ye,
                thetae: ev.error.thetae,
                v: ev.command.v,
                omega: ev.command.omega,
                s_dot: ev.s_dot,
                v_cmd: ev.command.v,
                omega_cmd: ev.command.omega,
            };
        }
        Ok(())
    }
}

impl SimulatedLoop for DynamicLoop<'_> {
    fn initial_state(&self) -> Vec<f64> {
        DynamicLoop::initial_state(self)
    }
    fn newton_solver(&self) -> Option<Box<dyn NewtonSolver<Self>>> {
        Some(Box::new(DynamicNewton::new(self.robots().len())))
    }
    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.evaluate(t, y)?;
        out.t = t;
        out.s0 = y[y.len() - 1];
        out.s0_dot = self.shared().s0_dot;
        out.lyapunov = self.lyapunov();
        out.lyapunov2 = Some(self.lyapunov2());
        let n = self.robots().len();
        out.robots.resize(n, RobotSample::default());
        out.dynamic.resize(n, DynamicRobotSample::default());
        for (i, ((r, d), ev)) in
            out.robots.iter_mut().zip(out.dynamic.iter_mut()).zip(self.robots()).enumerate()
        {
            let p = dynamic_pose(y, i);
            let k = &ev.kinematic;
            *r = RobotSample {
                x: p.x,
                y: p.y,
                theta: p.theta,
                s: y[DYNAMIC_ROBOT_STATES * i + 3],
                xe: k.error.xe,
                ye: k.error.ye,
                thetae: k.error.thetae,
                v: ev.nu.x,
                omega: ev.nu.y,
                s_dot: k.s_dot,
                v_cmd: ev.nu.x,
                omega_cmd: ev.nu.y,
            };
            *d = DynamicRobotSample {
                tau_r: ev.tau.x,
                tau_l: ev.tau.y,
                theta_hat: ev.estimate.into(),
                tau_r_cmd: ev.tau.x,
                tau_l_cmd: ev.tau.y,
            };
        }
        Ok(())
    }
}

/// What a run reports besides its samples.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunStats {
    /// Integrator counters.
    pub steps: StepStats,
    /// Samples written.
    pub samples: u64,
    /// Largest increase of V (V₂ for dynamic loops) between consecutive samples (0 if
    /// it never increased).
    pub max_v_increase: f64,
    /// Smallest ṡᵢ over all robots and samples.
    pub min_s_dot: f64,
    /// The last sample.
    pub last: Sample,
    /// The method that ran (`auto` resolved to `explicit` or `implicit`).
    pub method: Method,
    /// Newton counters of the implicit method (zero for explicit runs).
    pub implicit: ImplicitStats,
    /// The stiffness test `auto` ran on the first Dormand–Prince steps, if it ran
    /// (those steps are part of the run and of `steps`).
    pub probe: Option<StiffnessProbe>,
    /// When `auto` switched from Dormand–Prince to Radau IIA, the time it did.
    pub switched_at: Option<f64>,
}

/// Checks the settings of a run; the language validates them too, this guards the library.
pub fn validate_settings(s: &SimulationSettings) -> Result<(), CoreError> {
    let positive = |name, value: f64| {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(CoreError::InvalidSetting { name, expected: "positive and finite", value })
        }
    };
    positive("t_end", s.t_end)?;
    positive("output_step", s.output_step)?;
    positive("rtol", s.rtol)?;
    positive("atol", s.atol)?;
    if s.rtol < MIN_RELATIVE_TOLERANCE {
        return Err(CoreError::Unresolvable {
            name: "rtol",
            value: s.rtol,
            relation: "below",
            limit: MIN_RELATIVE_TOLERANCE,
            reason: "a Runge–Kutta error estimate is rounded to about 10u|y|, so the step size would shrink until it underflows",
        });
    }
    if s.rtol >= 1.0 {
        return Err(CoreError::InvalidSetting { name: "rtol", expected: "below 1", value: s.rtol });
    }
    check_output_count(s.t_end, s.output_step)
}

/// Why `method = implicit` is refused for a loop without a Newton solver.
const NO_NEWTON_SOLVER: &str = "method = implicit with the safety filter (its QP couples every robot to every other, so the loop has no structured Newton solver; use auto or explicit)";

/// Probe length of `auto`: at most this many Dormand–Prince steps decide stiffness.
pub const STIFFNESS_PROBE_STEPS: u64 = 150;

/// What `method = auto` decided, and from what.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MethodChoice {
    /// `explicit` or `implicit`.
    pub method: Method,
    /// The largest spectral radius ρ of the robots' Jacobian blocks at t = 0
    /// (`None` for loops without a structured Jacobian).
    pub spectral_radius: Option<f64>,
    /// The Dormand–Prince stiffness probe, if it ran.
    pub probe: Option<StiffnessProbe>,
}

/// Resolves `settings.method` for `lp` starting at `y0`.
///
/// `explicit` and `implicit` are taken as given (`implicit` needs a Newton solver).
/// `auto`, in two stages: (1) ρ, the largest spectral radius of the per-robot
/// Jacobian blocks at t = 0; Dormand–Prince's stability interval on the negative
/// axis is about 3.3/h (Hairer–Wanner II, IV.2), so stability can cost it at most
/// ρ t_end / 3.3 steps — if that is below [`STIFFNESS_PROBE_STEPS`] the explicit
/// method is cheap whatever happens; (2) otherwise Hairer's stiffness detection
/// ([`Dopri5::detect_stiffness`]) over at most that many steps decides: stiff if the
/// accepted steps sit near the stability boundary ten times in a row. The
/// probe measures what a static estimate cannot: whether accuracy or stability
/// limits the explicit step at the requested tolerance. (A run under `auto` keeps
/// the test going after those steps, so it can still hand over later:
/// [`simulate_loop_with`].)
pub fn choose_method<L: SimulatedLoop, N: NewtonSolver<L> + ?Sized>(
    lp: &mut L,
    newton: Option<&mut N>,
    y0: &[f64],
    settings: &SimulationSettings,
) -> Result<MethodChoice, CoreError> {
    let explicit = MethodChoice { method: Method::Explicit, spectral_radius: None, probe: None };
    match (settings.method, newton) {
        (Method::Explicit, _) => Ok(explicit),
        (Method::Implicit, Some(_)) => {
            Ok(MethodChoice { method: Method::Implicit, spectral_radius: None, probe: None })
        }
        (Method::Implicit, None) => Err(CoreError::Unsupported { what: NO_NEWTON_SOLVER }),
        (Method::Auto, None) => Ok(explicit),
        (Method::Auto, Some(newton)) => {
            let (rho, cheap) = stability_bound(lp, newton, y0, settings)?;
            let mut choice = MethodChoice { spectral_radius: Some(rho), ..explicit };
            if cheap {
                return Ok(choice);
            }
            let tol = Tolerances::new(settings.rtol, settings.atol);
            let probe = Dopri5::new(y0.len()).detect_stiffness(
                lp,
                0.0,
                y0,
                settings.t_end,
                &tol,
                STIFFNESS_PROBE_STEPS,
            )?;
            choice.probe = Some(probe);
            if probe.stiff {
                choice.method = Method::Implicit;
            }
            Ok(choice)
        }
    }
}

/// How [`integrate_by_method`] integrated a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MethodRun {
    /// Steps and right-hand sides of both methods together.
    pub steps: StepStats,
    /// The method the run ended with.
    pub method: Method,
    /// Radau IIA's Newton counters.
    pub implicit: ImplicitStats,
    /// The stiffness test's record: Dormand–Prince's when it ran, else `choice`'s.
    pub probe: Option<StiffnessProbe>,
    /// Where `auto` handed over to Radau IIA.
    pub switched_at: Option<f64>,
}

/// Integrates `sys` from `(t0, y0)` to `t_end` by `choice.method`, delivering the
/// states at `outputs` to `on_output`: `explicit` is Dormand–Prince; `implicit` is
/// Radau IIA with `newton` from t0; `auto` is Dormand–Prince watched for stiffness on
/// every accepted step, handing over to Radau IIA (from Dormand–Prince's state and
/// step) where the test fires. Without a Newton solver the run is explicit
/// ([`choose_method`] picks nothing else then). `monitor` sees every step of both.
#[allow(clippy::too_many_arguments)] // Dopri5::integrate_watching's problem, plus the method and the solver
pub fn integrate_by_method<S, N, E, I, M>(
    sys: &mut S,
    newton: Option<&mut N>,
    choice: MethodChoice,
    (t0, y0): (f64, &[f64]),
    t_end: f64,
    tol: &Tolerances,
    outputs: &mut std::iter::Peekable<I>,
    monitor: &mut M,
    mut on_output: impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
) -> Result<MethodRun, E>
where
    S: OdeSystem,
    N: NewtonSolver<S> + ?Sized,
    E: From<NumericalFailure>,
    I: Iterator<Item = f64>,
    M: StepMonitor<E> + ?Sized,
{
    // Without a Newton solver only the explicit method can run.
    let method = if newton.is_some() { choice.method } else { Method::Explicit };
    let mut run = MethodRun { method, probe: choice.probe, ..MethodRun::default() };
    let (mut t, mut y) = (t0, y0.to_vec());
    let mut step = None;
    if run.method != Method::Implicit {
        let mut work = Dopri5::new(y.len());
        let watch =
            (run.method == Method::Auto).then_some(StiffnessWatch { steps: u64::MAX, stop_after: false });
        let explicit =
            work.integrate_watching(sys, t, &y, t_end, tol, outputs, watch, monitor, &mut on_output)?;
        (run.steps, run.probe, run.method) = (explicit.stats, explicit.probe, Method::Explicit);
        if !explicit.finished {
            (t, run.method) = (explicit.t, Method::Implicit);
            y.copy_from_slice(work.state());
            (step, run.switched_at) = (Some(explicit.h), Some(explicit.t));
        }
    }
    if let (Method::Implicit, Some(newton)) = (run.method, newton) {
        let mut work = Radau5::new(y.len());
        work.set_initial_step(step);
        let (_, radau, newton_stats) =
            work.integrate_monitored(sys, newton, t, &y, t_end, tol, outputs, monitor, &mut on_output)?;
        run.steps.accepted += radau.accepted;
        run.steps.rejected += radau.rejected;
        run.steps.rhs_evaluations += radau.rhs_evaluations;
        run.implicit = newton_stats;
    }
    Ok(run)
}

/// Stage (1) of `auto` ([`choose_method`]): ρ, the largest spectral radius of the
/// per-robot Jacobian blocks at t = 0, and whether stability can cost
/// Dormand–Prince at most [`STIFFNESS_PROBE_STEPS`] steps (ρ t_end / 3.3 below it).
fn stability_bound<L: SimulatedLoop, N: NewtonSolver<L> + ?Sized>(
    lp: &mut L,
    newton: &mut N,
    y0: &[f64],
    settings: &SimulationSettings,
) -> Result<(f64, bool), CoreError> {
    let mut f0 = vec![0.0; y0.len()];
    lp.rhs(0.0, y0, &mut f0)?;
    newton.jacobian(lp, 0.0, y0, &f0)?;
    let rho = newton.spectral_radius();
    Ok((rho, rho * settings.t_end / 3.3 < STIFFNESS_PROBE_STEPS as f64))
}

/// Runs the kinematic closed loop of `formation` from its initial state to
/// `settings.t_end`, handing every output sample to `sink` (in time order; the sample
/// is reused).
pub fn simulate(
    formation: &Formation,
    settings: &SimulationSettings,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunStats, SimulationError> {
    simulate_with(formation, settings, RunControl::default(), sink)
}

/// [`simulate`] under `control`: cancellable, with progress.
pub fn simulate_with(
    formation: &Formation,
    settings: &SimulationSettings,
    control: RunControl<'_>,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunStats, SimulationError> {
    simulate_loop_with(ClosedLoop::new(formation), settings, control, sink)
}

/// Runs any closed loop (kinematic or dynamic) like [`simulate`].
pub fn simulate_loop<L: SimulatedLoop>(
    lp: L,
    settings: &SimulationSettings,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunStats, SimulationError> {
    simulate_loop_with(lp, settings, RunControl::default(), sink)
}

/// [`simulate_loop`] under `control`: the integrators check its cancel flag before
/// every step (the run then stops with [`SimulationError::Cancelled`]) and report
/// the time of every accepted step to its progress callback. With the default
/// control the run is [`simulate_loop`]'s, bit for bit.
pub fn simulate_loop_with<L: SimulatedLoop>(
    mut lp: L,
    settings: &SimulationSettings,
    mut control: RunControl<'_>,
    mut sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunStats, SimulationError> {
    validate_settings(settings)?;
    let y0 = lp.initial_state();
    let tol = Tolerances::new(settings.rtol, settings.atol);
    let mut newton = lp.newton_solver();
    // `auto` with a Newton solver and a loop stiff enough to matter: Dormand–Prince
    // runs with stiffness detection (stage 2 of `choose_method`) and hands over to
    // Radau IIA where it fires, so the probe's steps are part of the run. The test
    // watches the whole run, as DOPRI5's does: a transient can keep the first steps
    // accuracy-limited (EtsRo experiment 2 becomes stability-limited after ~600).
    let choice = match (settings.method, newton.as_deref_mut()) {
        (Method::Auto, Some(nw)) => {
            let (rho, cheap) = stability_bound(&mut lp, nw, &y0, settings)?;
            let method = if cheap { Method::Explicit } else { Method::Auto };
            MethodChoice { method, spectral_radius: Some(rho), probe: None }
        }
        _ => choose_method(&mut lp, newton.as_deref_mut(), &y0, settings)?,
    };
    let mut sample = Sample::default();
    let mut stats = RunStats { min_s_dot: f64::INFINITY, ..RunStats::default() };
    let mut prev_v: Option<f64> = None;
    let mut on_output = |lp: &mut L, t: f64, y: &[f64]| -> Result<(), SimulationError> {
        lp.sample(t, y, &mut sample)?;
        // The loop's own Lyapunov function: V (14), or V₂ (33) for dynamic loops.
        let v = sample.lyapunov2.unwrap_or(sample.lyapunov);
        if let Some(p) = prev_v {
            stats.max_v_increase = stats.max_v_increase.max(v - p);
        }
        prev_v = Some(v);
        for r in &sample.robots {
            stats.min_s_dot = stats.min_s_dot.min(r.s_dot);
        }
        stats.samples += 1;
        sink(&sample)?;
        Ok(())
    };
    let mut grid = output_grid(settings.t_end, settings.output_step).peekable();
    let run = integrate_by_method(
        &mut lp,
        newton.as_deref_mut(),
        choice,
        (0.0, &y0),
        settings.t_end,
        &tol,
        &mut grid,
        &mut control,
        &mut on_output,
    )?;
    stats.steps = run.steps;
    stats.last = sample;
    stats.method = run.method;
    stats.implicit = run.implicit;
    stats.probe = run.probe;
    stats.switched_at = run.switched_at;
    Ok(stats)
}

impl From<NumericalFailure> for SimulationError {
    fn from(e: NumericalFailure) -> Self {
        SimulationError::Core(CoreError::Numerical(e))
    }
}

/// Why a simulation stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimulationError {
    /// Invalid settings or a numerical failure.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The sample sink failed to write.
    #[error("writing the trajectory failed: {0}")]
    Io(#[from] std::io::Error),
    /// The run's [`crate::cancel::Cancel`] flag was set: stopped on request, not a
    /// numerical failure.
    #[error("the simulation was cancelled at t = {t}")]
    Cancelled {
        /// The time reached.
        t: f64,
    },
    /// The safety filter cannot be built for this loop.
    #[error(transparent)]
    Safety(#[from] crate::safety::filter::SafetyError),
}

impl From<Cancelled> for SimulationError {
    fn from(c: Cancelled) -> Self {
        SimulationError::Cancelled { t: c.t }
    }
}

/// Runs [`simulate`] and keeps every sample.
pub fn simulate_to_vec(
    formation: &Formation,
    settings: &SimulationSettings,
) -> Result<(Vec<Sample>, RunStats), SimulationError> {
    simulate_loop_to_vec(ClosedLoop::new(formation), settings)
}

/// Runs [`simulate_loop`] and keeps every sample.
pub fn simulate_loop_to_vec<L: SimulatedLoop>(
    lp: L,
    settings: &SimulationSettings,
) -> Result<(Vec<Sample>, RunStats), SimulationError> {
    let mut samples = Vec::new();
    let stats = simulate_loop(lp, settings, |s| {
        samples.push(s.clone());
        Ok(())
    })?;
    Ok((samples, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// One run of `integrate_by_method` on a reference problem: its counters and every
    /// output.
    fn by_method<P: crate::integrator::test_models::ReferenceProblem>(
        problem: &mut P,
        method: Method,
        with_newton: bool,
    ) -> (MethodRun, Vec<(f64, Vec<f64>)>) {
        use crate::integrator::{DenseNewton, Unmonitored};
        let (y0, t_end) = (problem.initial_state(), problem.t_end());
        let mut newton = DenseNewton::new(y0.len());
        let mut grid = (0..=50).map(|k| k as f64 * t_end / 50.0).peekable();
        let mut outputs = Vec::new();
        let choice = MethodChoice { method, spectral_radius: None, probe: None };
        let run = integrate_by_method(
            problem,
            with_newton.then_some(&mut newton),
            choice,
            (0.0, &y0),
            t_end,
            &Tolerances::new(1e-9, 1e-12),
            &mut grid,
            &mut Unmonitored,
            |_, t, y| {
                outputs.push((t, y.to_vec()));
                Ok::<(), NumericalFailure>(())
            },
        )
        .unwrap();
        (run, outputs)
    }

    /// `auto` on the stiff linear system: Dormand–Prince's own outputs until the
    /// stiffness test fires, then Radau IIA's, all near the closed form, in a fraction
    /// of Dormand–Prince's steps; `explicit`, `implicit` and `auto` without a Newton
    /// solver are the plain methods; on the non-stiff oscillator `auto` never switches.
    #[test]
    fn auto_hands_the_stiff_run_over_and_keeps_the_explicit_prefix() {
        use crate::integrator::test_models::{Oscillator, ReferenceProblem, StiffLinear};
        let mut stiff = StiffLinear { t_end: 5.0 };
        let (auto, auto_out) = by_method(&mut stiff, Method::Auto, true);
        let (explicit, explicit_out) = by_method(&mut stiff, Method::Explicit, true);
        let (implicit, implicit_out) = by_method(&mut stiff, Method::Implicit, true);
        let switched = auto.switched_at.expect("the stiffness test fires");
        assert_eq!(
            (auto.method, explicit.method, implicit.method),
            (Method::Implicit, Method::Explicit, Method::Implicit)
        );
        assert!(explicit.switched_at.is_none() && implicit.switched_at.is_none());
        assert_eq!(auto_out.len(), 51);
        let before = auto_out.iter().take_while(|(t, _)| *t <= switched).count();
        assert!(before > 0 && before < 51, "{before} outputs before t = {switched}");
        assert_eq!(auto_out[..before], explicit_out[..before], "the explicit prefix, bit for bit");
        for (t, y) in &auto_out {
            let exact = stiff.solution(*t);
            assert!(
                y.iter().zip(&exact).all(|(a, b)| (a - b).abs() < 1e-6),
                "t = {t}: {y:?} against {exact:?}"
            );
        }
        assert!(auto.steps.accepted * 5 < explicit.steps.accepted, "{auto:?} against {explicit:?}");
        assert!(auto.implicit.jacobians > 0 && explicit.implicit.jacobians == 0);
        // Without a Newton solver: explicit, whatever the choice.
        let (alone, alone_out) = by_method(&mut stiff, Method::Auto, false);
        assert_eq!((alone.method, alone.switched_at), (Method::Explicit, None));
        assert_eq!((alone.steps, alone_out), (explicit.steps, explicit_out));
        assert_ne!(implicit_out, auto_out);
        let mut calm = Oscillator { t_end: 10.0 };
        let (auto, auto_out) = by_method(&mut calm, Method::Auto, true);
        let (explicit, explicit_out) = by_method(&mut calm, Method::Explicit, true);
        assert_eq!((auto.method, auto.switched_at, auto.steps), (Method::Explicit, None, explicit.steps));
        assert_eq!(auto_out, explicit_out);
    }

    proptest! {
        /// The arithmetic count bounds the grid's length, and is exact up to the one
        /// multiple of h that may round onto t_end.
        #[test]
        fn output_count_bounds_the_grid(t_end in 1e-3f64..100.0, per in 1.0f64..5000.0) {
            let step = t_end / per;
            let walked = output_grid(t_end, step).count() as f64;
            let counted = output_count(t_end, step);
            prop_assert!(walked <= counted && counted <= walked + 1.0, "{walked} vs {counted}");
        }
    }

    #[test]
    fn settings_past_the_caps_are_refused_without_walking_the_grid() {
        let s = SimulationSettings { output_step: 1e-300, ..SimulationSettings::default() };
        let e = validate_settings(&s).unwrap_err();
        assert_eq!(
            e.to_string(),
            "output samples t_end / output_step: 3.0000e301 exceeds the cap of 10000000"
        );
        let s = SimulationSettings { rtol: 1e-16, ..SimulationSettings::default() };
        assert!(validate_settings(&s).unwrap_err().to_string().starts_with("rtol = 1e-16 is below 1e-14"));
        let s = SimulationSettings { rtol: 1.0, ..SimulationSettings::default() };
        assert_eq!(validate_settings(&s).unwrap_err().to_string(), "rtol must be below 1, got 1");
        assert!(validate_settings(&SimulationSettings::default()).is_ok());
    }
}
