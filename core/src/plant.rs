//! The simulated plant as robots really are: actuator saturation, and sampled-data
//! control with a measurement delay and Gaussian noise on the measured poses.
//!
//! The controller is the same (12)/(18)/(20)/(22) — or (30)–(35) — evaluated on what
//! the robot measures; only the plant differs from the ideal loop. `verify` always
//! analyses the ideal loop. The plant is integrated with Dormand–Prince (restarted at
//! every sampling instant in sampled mode: the held inputs jump there).

use nalgebra::{Vector2, Vector6};
use serde::Serialize;

use crate::cancel::RunControl;
use crate::closed_loop::{ClosedLoop, ROBOT_STATES};
use crate::dynamic_loop::{DynamicLoop, RobotDynamics, DYNAMIC_ROBOT_STATES};
use crate::errors::{CoreError, NumericalFailure};
use crate::formation::{ActuatorLimits, Formation, SimulationSettings};
use crate::integrator::{Dopri5, OdeSystem, StepStats, Tolerances};
use crate::random::Xoshiro256;
use crate::resolution::{MAX_CONTROL_UPDATES, MAX_DELAY_PERIODS};
use crate::safety::arc::advance;
use crate::safety::barrier::Timing;
use crate::safety::filter::{Input, SafetyFilter};
use crate::safety::{FilterStats, SafetySample, SafetySpec};
use crate::simulate::{output_grid, validate_settings, RunStats, Sample, SimulatedLoop, SimulationError};

/// Sampled-data control: the controller runs at `t_k = k T` on the state measured at
/// `t_k − D` (the initial state before t = 0), and its outputs are held on
/// `[t_k, t_{k+1})`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SampledControl {
    /// Sampling period T > 0 (s).
    pub period: f64,
    /// Measurement delay D ≥ 0 (s).
    pub delay: f64,
    /// Standard deviations (σ_xy, σ_θ) of the noise on measured poses, if any.
    pub noise: Option<(f64, f64)>,
    /// Seed of the noise.
    pub seed: u64,
}

/// How the plant departs from the ideal loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PlantOptions {
    /// Clip v, ω (kinematic) or the wheel torques (dynamic) at the robots' limits.
    pub saturate: bool,
    /// Sampled-data control, if any.
    pub sampled: Option<SampledControl>,
}

impl PlantOptions {
    /// Is this the ideal, continuous, unsaturated loop?
    pub fn is_ideal(&self) -> bool {
        !self.saturate && self.sampled.is_none()
    }
}

/// What a realistic run reports besides the ideal loop's statistics.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PlantStats {
    /// The run's statistics (steps summed over all restarts).
    pub run: RunStats,
    /// Per robot: output samples at which an input was saturated.
    pub saturated_samples: Vec<u64>,
    /// Controller evaluations (sampling instants) in sampled mode.
    pub control_updates: u64,
    /// What the sampled safety filter did, when there is one.
    pub safety: Option<FilterStats>,
}

/// One robot's inputs: as the controller commands them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Inputs {
    v: f64,
    omega: f64,
    tau: Vector2<f64>,
    s_dot: f64,
    estimate_dot: Vector6<f64>,
}

/// The controller and its model of the loop, kinematic or dynamic.
enum Law<'a> {
    Kinematic(ClosedLoop<'a>),
    Dynamic(DynamicLoop<'a>),
}

fn clip(x: f64, max: Option<f64>) -> f64 {
    match max {
        Some(m) => x.clamp(-m, m),
        None => x,
    }
}

impl Law<'_> {
    fn stride(&self) -> usize {
        match self {
            Law::Kinematic(_) => ROBOT_STATES,
            Law::Dynamic(_) => DYNAMIC_ROBOT_STATES,
        }
    }

    fn initial_state(&self) -> Vec<f64> {
        match self {
            Law::Kinematic(l) => l.initial_state(),
            Law::Dynamic(l) => l.initial_state(),
        }
    }

    /// Evaluates the controller on `y` (as measured); returns ṡ₀ (20).
    fn control(&mut self, t: f64, y: &[f64], out: &mut [Inputs]) -> Result<f64, NumericalFailure> {
        match self {
            Law::Kinematic(l) => {
                l.evaluate(t, y)?;
                for (o, ev) in out.iter_mut().zip(l.robots()) {
                    *o = Inputs {
                        v: ev.command.v,
                        omega: ev.command.omega,
                        s_dot: ev.s_dot,
                        ..Inputs::default()
                    };
                }
                Ok(l.shared().s0_dot)
            }
            Law::Dynamic(l) => {
                l.evaluate(t, y)?;
                for (o, ev) in out.iter_mut().zip(l.robots()) {
                    *o = Inputs {
                        tau: ev.tau,
                        s_dot: ev.kinematic.s_dot,
                        estimate_dot: ev.estimate_dot,
                        ..Inputs::default()
                    };
                }
                Ok(l.shared().s0_dot)
            }
        }
    }

    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        match self {
            Law::Kinematic(l) => l.sample(t, y, out),
            Law::Dynamic(l) => l.sample(t, y, out),
        }
    }

    fn dynamics(&self) -> Option<&[RobotDynamics]> {
        match self {
            Law::Kinematic(_) => None,
            Law::Dynamic(l) => Some(l.dynamics()),
        }
    }
}

/// The plant's rates under `inputs` (applied after clipping when `limits` are given):
/// (1) for the poses — with ν from the state and (29) for ν̇ in the dynamic case — and
/// the held rates of sᵢ, Θ̂ and s₀.
fn plant_rates(
    law: &Law<'_>,
    limits: Option<&[ActuatorLimits]>,
    y: &[f64],
    inputs: &[Inputs],
    s0_dot: f64,
    dy: &mut [f64],
) {
    let stride = law.stride();
    let dynamics = law.dynamics();
    for (i, u) in inputs.iter().enumerate() {
        let b = stride * i;
        let lim = limits.map(|l| l[i]).unwrap_or_default();
        let (sn, cs) = y[b + 2].sin_cos();
        match dynamics {
            None => {
                let (v, w) = (clip(u.v, lim.v_max), clip(u.omega, lim.omega_max));
                dy[b] = v * cs;
                dy[b + 1] = v * sn;
                dy[b + 2] = w;
                dy[b + 3] = u.s_dot;
            }
            Some(d) => {
                let nu = Vector2::new(y[b + 4], y[b + 5]);
                let tau = Vector2::new(clip(u.tau.x, lim.tau_max), clip(u.tau.y, lim.tau_max));
                let nu_dot = d[i].plant.acceleration(nu, tau); // (29), true parameters
                dy[b] = nu.x * cs;
                dy[b + 1] = nu.x * sn;
                dy[b + 2] = nu.y;
                dy[b + 3] = u.s_dot;
                dy[b + 4] = nu_dot.x;
                dy[b + 5] = nu_dot.y;
                dy[b + 6..b + 12].copy_from_slice(u.estimate_dot.as_slice());
            }
        }
    }
    let last = dy.len() - 1;
    dy[last] = s0_dot;
}

/// Continuous control with saturated actuators.
struct Saturated<'a> {
    law: Law<'a>,
    limits: Vec<ActuatorLimits>,
    inputs: Vec<Inputs>,
}

impl OdeSystem for Saturated<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        let s0_dot = self.law.control(t, y, &mut self.inputs)?;
        plant_rates(&self.law, Some(&self.limits), y, &self.inputs, s0_dot, dy);
        Ok(())
    }
}

/// The plant under held inputs (sampled-data control between two instants).
struct Held<'l, 'a> {
    law: &'l Law<'a>,
    limits: Option<&'l [ActuatorLimits]>,
    inputs: &'l [Inputs],
    s0_dot: f64,
}

impl OdeSystem for Held<'_, '_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        plant_rates(self.law, self.limits, y, self.inputs, self.s0_dot, dy);
        if dy.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(NumericalFailure::NonFinite {
                robot: "formation".into(),
                t,
                quantity: "plant state rate".into(),
            })
        }
    }
}

/// Writes the applied inputs into a sample evaluated at the true state (whose own
/// commands are the ideal ones), keeping the commanded ones; counts saturation.
fn apply_to_sample(
    sample: &mut Sample,
    commanded: &[Inputs],
    limits: Option<&[ActuatorLimits]>,
    dynamic: bool,
    saturated: &mut [u64],
) {
    for (i, u) in commanded.iter().enumerate() {
        let lim = limits.map(|l| l[i]).unwrap_or_default();
        if dynamic {
            let d = &mut sample.dynamic[i];
            d.tau_r_cmd = u.tau.x;
            d.tau_l_cmd = u.tau.y;
            d.tau_r = clip(u.tau.x, lim.tau_max);
            d.tau_l = clip(u.tau.y, lim.tau_max);
            if d.tau_r != d.tau_r_cmd || d.tau_l != d.tau_l_cmd {
                saturated[i] += 1;
            }
        } else {
            let r = &mut sample.robots[i];
            r.v_cmd = u.v;
            r.omega_cmd = u.omega;
            r.v = clip(u.v, lim.v_max);
            r.omega = clip(u.omega, lim.omega_max);
            if r.v != r.v_cmd || r.omega != r.omega_cmd {
                saturated[i] += 1;
            }
        }
        sample.robots[i].s_dot = u.s_dot;
    }
}

/// Statistics over the samples of a run, as [`crate::simulate::simulate_loop`] keeps them.
struct Tracker {
    stats: RunStats,
    prev_v: Option<f64>,
}

impl Tracker {
    fn new() -> Self {
        Tracker { stats: RunStats { min_s_dot: f64::INFINITY, ..RunStats::default() }, prev_v: None }
    }
    fn record(&mut self, s: &Sample) {
        let v = s.lyapunov2.unwrap_or(s.lyapunov);
        if let Some(p) = self.prev_v {
            self.stats.max_v_increase = self.stats.max_v_increase.max(v - p);
        }
        self.prev_v = Some(v);
        for r in &s.robots {
            self.stats.min_s_dot = self.stats.min_s_dot.min(r.s_dot);
        }
        self.stats.samples += 1;
    }
}

fn add_steps(a: &mut StepStats, b: StepStats) {
    a.accepted += b.accepted;
    a.rejected += b.rejected;
    a.rhs_evaluations += b.rhs_evaluations;
}

/// Integration steps allowed within one sampling period.
pub const MAX_STEPS_PER_PERIOD: usize = 100_000;

/// Checks sampled-data settings.
pub fn validate_sampled(s: &SampledControl) -> Result<(), CoreError> {
    if !(s.period.is_finite() && s.period > 0.0) {
        return Err(CoreError::InvalidSetting {
            name: "sample_period",
            expected: "positive and finite",
            value: s.period,
        });
    }
    if !(s.delay.is_finite() && s.delay >= 0.0) {
        return Err(CoreError::InvalidSetting {
            name: "delay",
            expected: "non-negative and finite",
            value: s.delay,
        });
    }
    if let Some((a, b)) = s.noise {
        for v in [a, b] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::InvalidSetting {
                    name: "noise",
                    expected: "non-negative and finite",
                    value: v,
                });
            }
        }
    }
    Ok(())
}

/// Checks that a sampled-data run is bounded work: at most [`MAX_CONTROL_UPDATES`]
/// controller updates `t_end / sample_period` (each restarts the integrator) and a
/// delay of at most [`MAX_DELAY_PERIODS`] periods (the measurements in flight are kept).
pub fn check_sampled_work(s: &SampledControl, t_end: f64) -> Result<(), CoreError> {
    let updates = (t_end / s.period).ceil();
    if updates > MAX_CONTROL_UPDATES as f64 {
        return Err(CoreError::TooMuchWork {
            what: "controller updates t_end / sample_period",
            count: updates,
            cap: MAX_CONTROL_UPDATES,
        });
    }
    let periods = s.delay / s.period;
    if periods > MAX_DELAY_PERIODS as f64 {
        return Err(CoreError::TooMuchWork {
            what: "sampling periods in one delay, delay / sample_period",
            count: periods,
            cap: MAX_DELAY_PERIODS,
        });
    }
    Ok(())
}

/// The measurement instants `j·period − delay` in `(t_k, t_next]` (and > 0) of
/// the updates `j > k`, with their `j`. The scan starts just below
/// `(t_k + delay)/period`, not at `k + 1`, so a long delay costs no work per period
/// (it scanned `delay/period` candidates every period).
fn measurement_instants(
    k: u64,
    t_k: f64,
    t_next: f64,
    period: f64,
    delay: f64,
) -> impl Iterator<Item = (f64, u64)> {
    let first = (k + 1).max((((t_k + delay) / period).floor() as u64).saturating_sub(1));
    let last = ((t_next + delay) / period).ceil() as u64 + 1;
    (first..=last).filter_map(move |j| {
        let tm = j as f64 * period - delay;
        (tm > t_k && tm <= t_next && tm > 0.0).then_some((tm, j))
    })
}

/// Simulates `formation` (dynamic when `dynamics` is given) with the plant of
/// `options`, handing every output sample to `sink`. Samples carry the errors and V
/// at the true state, the applied inputs as `v`, `omega` (or `tau_*`) and the
/// commanded ones as `v_cmd`, `omega_cmd` (or `tau_*_cmd`).
pub fn simulate_plant(
    formation: &Formation,
    dynamics: Option<&[RobotDynamics]>,
    settings: &SimulationSettings,
    options: &PlantOptions,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<PlantStats, SimulationError> {
    simulate_plant_with(formation, dynamics, settings, options, RunControl::default(), sink)
}

/// [`simulate_plant`] under `control`, as [`crate::simulate::simulate_loop_with`]:
/// cancellable before every integration step, progress after every accepted one.
pub fn simulate_plant_with(
    formation: &Formation,
    dynamics: Option<&[RobotDynamics]>,
    settings: &SimulationSettings,
    options: &PlantOptions,
    control: RunControl<'_>,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<PlantStats, SimulationError> {
    simulate_plant_impl(formation, dynamics, settings, options, None, control, sink)
}

/// [`simulate_plant_with`] of a kinematic sampled-data loop with the sampled safety
/// filter (docs/theory.md section 11, fact 3): at each `t_k` the law's command is
/// filtered at the state predicted from the (delayed) measurement with the inputs
/// already held, and the held inputs move the robots on their exact arcs
/// ([`crate::safety::arc`]), so the filter's guarantee holds for the simulated
/// plant up to rounding. Samples carry the nominal command in `v_cmd`, `omega_cmd`
/// and the safety columns of the last instant.
pub fn simulate_sampled_filtered_with(
    formation: &Formation,
    settings: &SimulationSettings,
    options: &PlantOptions,
    safety: &SafetySpec,
    control: RunControl<'_>,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<PlantStats, SimulationError> {
    simulate_plant_impl(formation, None, settings, options, Some(safety), control, sink)
}

/// The kinematic plant under held inputs, exactly: the poses on their arcs, sᵢ and
/// s₀ at their held rates.
fn held_exactly(y: &[f64], inputs: &[Inputs], s0_dot: f64, tau: f64, out: &mut Vec<f64>) {
    out.clear();
    out.extend_from_slice(y);
    for (i, u) in inputs.iter().enumerate() {
        let b = ROBOT_STATES * i;
        let p = advance(crate::formation::Pose { x: y[b], y: y[b + 1], theta: y[b + 2] }, u.v, u.omega, tau);
        out[b] = p.x;
        out[b + 1] = p.y;
        out[b + 2] = p.theta;
        out[b + 3] = y[b + 3] + u.s_dot * tau;
    }
    let last = out.len() - 1;
    out[last] = y[last] + s0_dot * tau;
}

/// The poses at `t_k` predicted from the measurement `y_meas` taken at `t_m` with the
/// inputs held since: `history` holds `(t_j, inputs_j)` of the earlier instants
/// (inputs before t = 0 are zero: the robots rest at their start).
fn predicted_poses(
    y_meas: &[f64],
    t_m: f64,
    t_k: f64,
    history: &std::collections::VecDeque<(f64, Vec<Input>)>,
    period: f64,
    poses: &mut [crate::formation::Pose],
) {
    for (i, p) in poses.iter_mut().enumerate() {
        let b = ROBOT_STATES * i;
        *p = crate::formation::Pose { x: y_meas[b], y: y_meas[b + 1], theta: y_meas[b + 2] };
    }
    let t_m = t_m.max(0.0);
    for (t_j, inputs) in history {
        let (lo, hi) = (t_j.max(t_m), (t_j + period).min(t_k));
        if hi > lo {
            for (p, u) in poses.iter_mut().zip(inputs) {
                *p = advance(*p, u[0], u[1], hi - lo);
            }
        }
    }
}

/// Why `method = implicit` is refused for a realistic plant.
const PLANT_IMPLICIT: &str = "method = implicit with actuator limits or sampled-data control (the plant \
is integrated by Dormand–Prince between the instants where saturation or a held input switches its vector \
field; use auto or explicit)";

fn simulate_plant_impl(
    formation: &Formation,
    dynamics: Option<&[RobotDynamics]>,
    settings: &SimulationSettings,
    options: &PlantOptions,
    safety: Option<&SafetySpec>,
    mut control: RunControl<'_>,
    mut sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<PlantStats, SimulationError> {
    validate_settings(settings)?;
    if settings.method == crate::formation::Method::Implicit {
        return Err(CoreError::Unsupported { what: PLANT_IMPLICIT }.into());
    }
    let law = match dynamics {
        Some(d) => Law::Dynamic(DynamicLoop::new(formation, d)),
        None => Law::Kinematic(ClosedLoop::new(formation)),
    };
    let n = formation.robots.len();
    let limits: Vec<ActuatorLimits> = formation.robots.iter().map(|r| r.limits).collect();
    let lim = options.saturate.then_some(limits.as_slice());
    let dynamic = dynamics.is_some();
    let tol = Tolerances::new(settings.rtol, settings.atol);
    let mut tracker = Tracker::new();
    let mut saturated = vec![0u64; n];
    let mut sample = Sample::default();
    let y0 = law.initial_state();
    let mut steps = StepStats::default();
    let mut updates = 0;
    let mut filter_stats = None;
    match options.sampled {
        None => {
            let mut sys = Saturated { law, limits: limits.clone(), inputs: vec![Inputs::default(); n] };
            let mut commanded = vec![Inputs::default(); n];
            let mut work = Dopri5::new(y0.len());
            let grid = output_grid(settings.t_end, settings.output_step);
            let (_, st) = work.integrate_monitored(
                &mut sys,
                0.0,
                &y0,
                settings.t_end,
                &tol,
                grid,
                &mut control,
                |sys: &mut Saturated<'_>, t, y| -> Result<(), SimulationError> {
                    sys.law.control(t, y, &mut commanded)?;
                    sys.law.sample(t, y, &mut sample)?;
                    apply_to_sample(&mut sample, &commanded, lim, dynamic, &mut saturated);
                    tracker.record(&sample);
                    sink(&sample)?;
                    Ok(())
                },
            )?;
            steps = st;
        }
        Some(sc) => {
            validate_sampled(&sc)?;
            check_sampled_work(&sc, settings.t_end)?;
            let mut filter = match safety {
                Some(spec) if !dynamic => {
                    let names: Vec<&str> = formation.robots.iter().map(|r| r.name.as_str()).collect();
                    Some(SafetyFilter::new(spec, Timing::Sampled { period: sc.period }, &limits, &names)?)
                }
                _ => None,
            };
            let mut history: std::collections::VecDeque<(f64, Vec<Input>)> = Default::default();
            let keep = (sc.delay / sc.period).ceil() as usize + 1;
            let mut poses = vec![crate::formation::Pose { x: 0.0, y: 0.0, theta: 0.0 }; n];
            let (mut nominal, mut applied) = (vec![[0.0; 2]; n], vec![[0.0; 2]; n]);
            let mut nominal_held = vec![Inputs::default(); n];
            let mut safety_sample = SafetySample::default();
            let mut exact_state = Vec::with_capacity(y0.len());
            let mut law = law;
            let mut rng = Xoshiro256::seed_from(sc.seed);
            let stride = law.stride();
            let mut held = vec![Inputs::default(); n];
            let mut y = y0.clone();
            let mut measured: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
            // Walked, never collected: its length is bounded by validate_settings.
            let mut grid = output_grid(settings.t_end, settings.output_step).peekable();
            let mut k: u64 = 0;
            let mut work = Dopri5::new(y0.len());
            // An unstable sampled loop diverges within a few periods; a bounded step
            // budget per period stops it in seconds instead of grinding on.
            let tol = Tolerances { max_steps: MAX_STEPS_PER_PERIOD, ..tol };
            loop {
                let t_k = k as f64 * sc.period;
                if t_k >= settings.t_end && k > 0 {
                    break;
                }
                let t_next = ((k + 1) as f64 * sc.period).min(settings.t_end);
                // The measurement for this instant: the state at t_k − D.
                let mut y_meas = if t_k - sc.delay <= 0.0 {
                    y0.clone()
                } else if sc.delay == 0.0 {
                    y.clone()
                } else {
                    measured.remove(&k).unwrap_or_else(|| y.clone())
                };
                if let Some((sxy, sth)) = sc.noise {
                    for i in 0..n {
                        let b = stride * i;
                        y_meas[b] += sxy * rng.gaussian();
                        y_meas[b + 1] += sxy * rng.gaussian();
                        y_meas[b + 2] += sth * rng.gaussian();
                    }
                }
                let s0_dot = law.control(t_k, &y_meas, &mut held)?;
                updates += 1;
                if let Some(f) = filter.as_mut() {
                    let t_m = t_k - sc.delay;
                    predicted_poses(&y_meas, t_m, t_k, &history, sc.period, &mut poses);
                    for (u0, h) in nominal.iter_mut().zip(&held) {
                        *u0 = [h.v, h.omega];
                    }
                    safety_sample = f.apply(&poses, &nominal, &mut applied);
                    nominal_held.copy_from_slice(&held);
                    for (h, u) in held.iter_mut().zip(&applied) {
                        (h.v, h.omega) = (u[0], u[1]);
                    }
                    history.push_back((t_k, applied.clone()));
                    while history.len() > keep {
                        history.pop_front();
                    }
                }
                // Outputs in (t_k, t_next] (and t = 0), and future measurement instants.
                let mut times: Vec<(f64, Option<u64>)> = Vec::new();
                while let Some(t) = grid.next_if(|&t| t <= t_next) {
                    if t >= t_k {
                        times.push((t, None));
                    }
                }
                if sc.delay > 0.0 {
                    for (tm, j) in measurement_instants(k, t_k, t_next, sc.period, sc.delay) {
                        times.push((tm, Some(j)));
                    }
                }
                times.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut idx = 0;
                let mut sys = Held { law: &law, limits: lim, inputs: &held, s0_dot };
                let mut pending_samples: Vec<(f64, Vec<f64>)> = Vec::new();
                let (y_end, st) = if filter.is_some() {
                    // The filter's guarantee is for the exact arcs: no integration error.
                    for &(t, tag) in &times {
                        held_exactly(&y, &held, s0_dot, t - t_k, &mut exact_state);
                        match tag {
                            Some(j) => {
                                measured.insert(j, exact_state.clone());
                            }
                            None => pending_samples.push((t, exact_state.clone())),
                        }
                    }
                    held_exactly(&y, &held, s0_dot, t_next - t_k, &mut exact_state);
                    (exact_state.clone(), StepStats::default())
                } else {
                    work.integrate_monitored(
                        &mut sys,
                        t_k,
                        &y,
                        t_next,
                        &tol,
                        times.iter().map(|p| p.0).collect::<Vec<_>>(),
                        &mut control,
                        |_: &mut Held<'_, '_>, t, yy| -> Result<(), SimulationError> {
                            let (_, tag) = times[idx];
                            idx += 1;
                            match tag {
                                Some(j) => {
                                    measured.insert(j, yy.to_vec());
                                }
                                None => pending_samples.push((t, yy.to_vec())),
                            }
                            Ok(())
                        },
                    )?
                };
                add_steps(&mut steps, st);
                // Samples: errors and V at the true state, the held inputs applied.
                for (t, yy) in pending_samples {
                    law.sample(t, &yy, &mut sample)?;
                    apply_to_sample(&mut sample, &held, lim, dynamic, &mut saturated);
                    // The rates the loop applies: ṡ₀ held since t_k like the inputs and ṡᵢ.
                    sample.s0_dot = s0_dot;
                    if filter.is_some() {
                        for (r, u0) in sample.robots.iter_mut().zip(&nominal_held) {
                            (r.v_cmd, r.omega_cmd) = (u0.v, u0.omega);
                        }
                        sample.safety = Some(safety_sample);
                    }
                    tracker.record(&sample);
                    sink(&sample)?;
                }
                y = y_end;
                k += 1;
                if t_next >= settings.t_end {
                    break;
                }
            }
            filter_stats = filter.map(|f| f.stats().clone());
        }
    }
    let mut run = tracker.stats;
    run.steps = steps;
    run.last = sample;
    run.method = crate::formation::Method::Explicit;
    Ok(PlantStats { run, saturated_samples: saturated, control_updates: updates, safety: filter_stats })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The scan of every `j` from `k + 1`, as it was: the oracle.
    fn every_candidate(k: u64, t_k: f64, t_next: f64, period: f64, delay: f64) -> Vec<(f64, u64)> {
        let last = ((t_next + delay) / period).ceil() as u64 + 1;
        (k + 1..=last)
            .filter_map(|j| {
                let tm = j as f64 * period - delay;
                (tm > t_k && tm <= t_next && tm > 0.0).then_some((tm, j))
            })
            .collect()
    }

    /// A sampling period, a delay of up to 50 periods and an update index.
    fn case() -> impl Strategy<Value = (u64, f64, f64)> {
        (0u64..2000, 1e-3f64..1.0, 0.0f64..50.0).prop_map(|(k, period, d)| (k, period, d * period))
    }

    proptest! {
        /// Starting the scan near (t_k + delay)/period loses no instant.
        #[test]
        fn measurement_instants_match_the_full_scan((k, period, delay) in case()) {
            let t_k = k as f64 * period;
            let t_next = (k + 1) as f64 * period;
            let fast: Vec<_> = measurement_instants(k, t_k, t_next, period, delay).collect();
            prop_assert_eq!(fast, every_candidate(k, t_k, t_next, period, delay));
        }
    }

    #[test]
    fn a_long_delay_scans_a_few_candidates_per_period() {
        // 10⁵ periods of delay: the scan visits a handful of j, not 10⁵.
        let (period, delay, k) = (1e-3, 100.0, 7);
        let t_k = k as f64 * period;
        let first = (k + 1).max((((t_k + delay) / period).floor() as u64).saturating_sub(1));
        let last = ((t_k + period + delay) / period).ceil() as u64 + 1;
        assert!(last - first <= 4, "{first}..={last}");
        let fast: Vec<_> = measurement_instants(k, t_k, t_k + period, period, delay).collect();
        assert_eq!(fast, every_candidate(k, t_k, t_k + period, period, delay));
        assert!(!fast.is_empty());
    }

    #[test]
    fn sampled_work_is_capped() {
        let sc = SampledControl { period: 1e-9, delay: 0.0, noise: None, seed: 0 };
        let e = check_sampled_work(&sc, 30.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "controller updates t_end / sample_period: 3.0000e10 exceeds the cap of 10000000"
        );
        let sc = SampledControl { period: 1e-3, delay: 1000.0, noise: None, seed: 0 };
        let e = check_sampled_work(&sc, 30.0).unwrap_err();
        assert!(e.to_string().starts_with("sampling periods in one delay"), "{e}");
        let sc = SampledControl { period: 1e-3, delay: 100.0, noise: None, seed: 0 };
        assert!(check_sampled_work(&sc, 30.0).is_ok());
    }
}
