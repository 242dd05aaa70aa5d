//! What [`super::Scenario::new`] checks, in order, and its one error type.

use nalgebra::{Cholesky, Matrix6};
use thiserror::Error;

use super::omega0::{Omega0Bounds, Positivity};
use super::ranges::{check, Range, RangeViolation};
use super::{Controller, ScenarioSpec};
use crate::errors::CoreError;
use crate::formation::{Formation, Robot};
use crate::plant::{check_sampled_work, validate_sampled};
use crate::resolution::MAX_VERIFY_SAMPLES;

/// The most random starts `safety.convergence` runs (`verify { safety_samples }`).
pub const MAX_SAFETY_SAMPLES: u64 = 1000;
use crate::simulate::validate_settings;

/// Why a [`ScenarioSpec`] is not a valid scenario.
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum ValidationError {
    /// A value outside its range in the table [`super::ranges::RANGES`].
    #[error("{}{violation}", robot_prefix(.robot))]
    OutOfRange {
        /// The robot it belongs to, if any.
        robot: Option<String>,
        /// The value, its name and its range.
        violation: RangeViolation,
    },
    /// A value that must be finite.
    #[error("{}{field} must be finite, got {value}", robot_prefix(.robot))]
    NotFinite {
        /// The robot it belongs to, if any.
        robot: Option<String>,
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A formation without robots.
    #[error("the formation has no robots")]
    NoRobots,
    /// Two robots with one name.
    #[error("robot names must be distinct: `{name}` is used twice")]
    DuplicateRobot {
        /// The name.
        name: String,
    },
    /// A path with too few derivatives for the controller.
    #[error("robot `{robot}`: the {controller} controller needs the path's derivatives up to order {needed}, it has {available}")]
    PathOrder {
        /// The robot.
        robot: String,
        /// `kinematic` or `dynamic`.
        controller: &'static str,
        /// The order needed.
        needed: usize,
        /// The path's [`crate::Path::max_order`].
        available: usize,
    },
    /// A list with one entry per robot of the wrong length.
    #[error("{what}: {given} entries for {robots} robots")]
    PerRobotCount {
        /// The list.
        what: &'static str,
        /// Its length.
        given: usize,
        /// The number of robots.
        robots: usize,
    },
    /// An interval `(lo, hi)` that is empty or not finite.
    #[error("{}{field} = ({lo}, {hi}) must be finite with lo ≤ hi", robot_prefix(.robot))]
    InvalidInterval {
        /// The robot it belongs to, if any.
        robot: Option<String>,
        /// The field.
        field: &'static str,
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// A safety filter on the dynamic controller.
    #[error("the safety filter is for the kinematic controller: on the dynamic model the torques have relative degree two, so a barrier on the look-ahead points does not constrain them directly")]
    SafetyOnDynamic,
    /// A start outside the safety filter's safe set.
    #[error("{what}: the start lies outside the safety filter's safe set (h = {h:e} < {floor:e}); the filter's QP need not be feasible there")]
    StartOutsideSafeSet {
        /// The barrier, in words.
        what: String,
        /// Its value at the start.
        h: f64,
        /// The smallest allowed value ε/g of fact 4.
        floor: f64,
    },
    /// A wall whose normal is not a unit vector.
    #[error("obstacle {index}: a wall's normal must be a unit vector, its length is {length}")]
    WallNormal {
        /// The obstacle's index.
        index: usize,
        /// |n|.
        length: f64,
    },
    /// A safety filter that cannot be built.
    #[error(transparent)]
    Safety(#[from] crate::safety::filter::SafetyError),
    /// A start pose outside the robot's start box.
    #[error("robot `{robot}`: the start is outside its start_box")]
    StartOutsideBox {
        /// The robot.
        robot: String,
    },
    /// A given s range that misses a robot's start parameter.
    #[error("s_range = ({lo}, {hi}) does not contain robot `{robot}`'s start parameter {start}")]
    RangeMissesStart {
        /// Lower end of s_range.
        lo: f64,
        /// Upper end of s_range.
        hi: f64,
        /// The robot.
        robot: String,
        /// Its start parameter.
        start: f64,
    },
    /// More cases per sampled claim than [`MAX_VERIFY_SAMPLES`].
    #[error("samples = {samples} is above the cap of {cap} cases per sampled claim")]
    TooManySamples {
        /// The cases asked for.
        samples: u64,
        /// The cap.
        cap: u64,
    },
    /// More random starts for `safety.convergence` than [`MAX_SAFETY_SAMPLES`].
    #[error(
        "safety_samples = {samples} is above the cap of {cap} random starts (each is a whole filtered run)"
    )]
    TooManySafetySamples {
        /// The starts asked for.
        samples: u64,
        /// The cap.
        cap: u64,
    },
    /// An adaptation gain Γ that is not symmetric positive definite.
    #[error("robot `{robot}`: the adaptation gain Γ must be symmetric positive definite")]
    GainNotPositiveDefinite {
        /// The robot.
        robot: String,
    },
    /// ω₀ not finite somewhere on `[0, t_end]`.
    #[error("omega0(t) must be finite on [0, t_end], but omega0({t}) is not")]
    Omega0NotFinite {
        /// Where.
        t: f64,
    },
    /// A re-checked witness of `ω₀(t) ≤ 0` on `[0, t_end]` (the synchronisation needs ω₀ > 0).
    #[error("omega0(t) must be positive on [0, t_end], but omega0({t}) ≤ {upper} (interval bound)")]
    Omega0NotPositive {
        /// The witness.
        t: f64,
        /// The upper end of ω₀'s enclosure there.
        upper: f64,
    },
    /// Simulation or sampled-data settings outside their ranges or above a work cap.
    #[error(transparent)]
    Settings(#[from] CoreError),
}

fn robot_prefix(robot: &Option<String>) -> String {
    robot.as_ref().map_or(String::new(), |r| format!("robot `{r}`: "))
}

/// Checks `value` against the table under `key`, for `robot`.
fn ranged(robot: Option<&str>, key: &str, label: &str, value: f64) -> Result<f64, ValidationError> {
    check(key, label, value)
        .map_err(|violation| ValidationError::OutOfRange { robot: robot.map(str::to_string), violation })
}

fn finite(robot: &Robot, field: &'static str, value: f64) -> Result<(), ValidationError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::NotFinite { robot: Some(robot.name.clone()), field, value })
    }
}

fn interval(robot: Option<&str>, field: &'static str, (lo, hi): (f64, f64)) -> Result<(), ValidationError> {
    if lo.is_finite() && hi.is_finite() && lo <= hi {
        Ok(())
    } else {
        Err(ValidationError::InvalidInterval { robot: robot.map(str::to_string), field, lo, hi })
    }
}

/// The robots: names, gains, limits, starts, path orders.
fn robots(f: &Formation, controller: &Controller) -> Result<(), ValidationError> {
    if f.robots.is_empty() {
        return Err(ValidationError::NoRobots);
    }
    let (kind, needed) = match controller {
        Controller::Kinematic => ("kinematic", 2),
        Controller::Dynamic(_) => ("dynamic", 3),
    };
    for (i, r) in f.robots.iter().enumerate() {
        if f.robots[..i].iter().any(|q| q.name == r.name) {
            return Err(ValidationError::DuplicateRobot { name: r.name.clone() });
        }
        let name = Some(r.name.as_str());
        ranged(name, "k1", "k1", r.gains.k1)?;
        ranged(name, "k2", "k2", r.gains.k2)?;
        ranged(name, "gamma", "gamma", r.gains.gamma)?;
        for (key, v) in
            [("v_max", r.limits.v_max), ("omega_max", r.limits.omega_max), ("tau_max", r.limits.tau_max)]
        {
            if let Some(v) = v {
                ranged(name, key, key, v)?;
            }
        }
        finite(r, "start.x", r.start.x)?;
        finite(r, "start.y", r.start.y)?;
        finite(r, "start.theta", r.start.theta)?;
        finite(r, "s_start", r.s_start)?;
        let available = r.path.max_order();
        if available < needed {
            return Err(ValidationError::PathOrder {
                robot: r.name.clone(),
                controller: kind,
                needed,
                available,
            });
        }
    }
    Ok(())
}

/// The synchronisation law (20), (22) and the safety radius.
fn sync(f: &Formation) -> Result<(), ValidationError> {
    let s = &f.sync;
    ranged(None, "eps_omega", "eps_omega", s.eps_omega)?;
    ranged(None, "kappa1", "kappa1", s.kappa1)?;
    ranged(None, "kappa2", "kappa2", s.kappa2)?;
    ranged(None, "kappa3", "kappa3", s.kappa3)?;
    for v in [s.weights.gx, s.weights.gy, s.weights.gtheta] {
        ranged(None, "weights", "weights", v)?;
    }
    if !s.s0_start.is_finite() {
        return Err(ValidationError::NotFinite { robot: None, field: "s0_start", value: s.s0_start });
    }
    if let Some(r) = f.safety_radius {
        ranged(None, "safety_radius", "safety_radius", r)?;
    }
    Ok(())
}

/// The dynamic controller: one model per robot, K1 ≻ 0, Γ ≻ 0 (34), (35).
fn dynamics(spec: &ScenarioSpec) -> Result<(), ValidationError> {
    let Controller::Dynamic(d) = &spec.controller else {
        return Ok(());
    };
    let robots = &spec.formation.robots;
    if d.len() != robots.len() {
        return Err(ValidationError::PerRobotCount {
            what: "controller dynamic",
            given: d.len(),
            robots: robots.len(),
        });
    }
    for (r, dy) in robots.iter().zip(d) {
        let name = Some(r.name.as_str());
        let w = &dy.wheel;
        for v in [w.r, w.b, w.m_c, w.m_w, w.i_c, w.i_w, w.i_m] {
            ranged(name, "model", "each model parameter", v)?;
        }
        for v in [w.d11, w.d22] {
            ranged(name, "damping", "the damping d11, d22", v)?;
        }
        if !w.a.is_finite() {
            return Err(ValidationError::NotFinite { robot: Some(r.name.clone()), field: "a", value: w.a });
        }
        if dy.k1[(0, 1)] != 0.0 || dy.k1[(1, 0)] != 0.0 {
            return Err(ValidationError::OutOfRange {
                robot: Some(r.name.clone()),
                violation: RangeViolation {
                    key: "the off-diagonal of K1".into(),
                    value: dy.k1[(0, 1)],
                    range: Range::Positive,
                },
            });
        }
        ranged(name, "K1", "each entry of K1", dy.k1[(0, 0)])?;
        ranged(name, "K1", "each entry of K1", dy.k1[(1, 1)])?;
        let g: Matrix6<f64> = dy.gain;
        if !(g.iter().all(|x| x.is_finite()) && g == g.transpose() && Cholesky::new(g).is_some()) {
            return Err(ValidationError::GainNotPositiveDefinite { robot: r.name.clone() });
        }
        for b in &dy.bounds {
            ranged(name, "layer", "the projection layer", b.layer)?;
            ranged(name, "radius", "the projection radius", b.radius)?;
        }
    }
    Ok(())
}

/// `verify`, `tune` and the start boxes.
fn analysis(spec: &ScenarioSpec) -> Result<(), ValidationError> {
    let v = &spec.verify;
    ranged(None, "samples", "samples", v.samples as f64)?;
    if v.samples > MAX_VERIFY_SAMPLES {
        return Err(ValidationError::TooManySamples { samples: v.samples, cap: MAX_VERIFY_SAMPLES });
    }
    if v.safety_samples > MAX_SAFETY_SAMPLES {
        return Err(ValidationError::TooManySafetySamples {
            samples: v.safety_samples,
            cap: MAX_SAFETY_SAMPLES,
        });
    }
    for (name, &t) in &v.tolerances {
        check("tolerance", name, t)
            .map_err(|violation| ValidationError::OutOfRange { robot: None, violation })?;
    }
    let robots = &spec.formation.robots;
    if let Some((lo, hi)) = v.s_range {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(ValidationError::InvalidInterval { robot: None, field: "s_range", lo, hi });
        }
        if let Some(r) = robots.iter().find(|r| !(lo..=hi).contains(&r.s_start)) {
            return Err(ValidationError::RangeMissesStart {
                lo,
                hi,
                robot: r.name.clone(),
                start: r.s_start,
            });
        }
    }
    let t = &spec.tune;
    for (field, b) in [("tune k1", t.k1), ("tune k2", t.k2), ("tune eps_omega", t.eps_omega)] {
        if let Some(b) = b {
            interval(None, field, b)?;
            ranged(None, "search box", field, b.0)?;
        }
    }
    if let Some(m) = t.margin {
        ranged(None, "margin", "margin", m)?;
    }
    let boxes = &spec.start_boxes;
    if !boxes.is_empty() && boxes.len() != robots.len() {
        return Err(ValidationError::PerRobotCount {
            what: "start_boxes",
            given: boxes.len(),
            robots: robots.len(),
        });
    }
    for (r, b) in robots.iter().zip(boxes) {
        let Some(b) = b else { continue };
        let name = Some(r.name.as_str());
        interval(name, "start_box x", b[0])?;
        interval(name, "start_box y", b[1])?;
        interval(name, "start_box theta", b[2])?;
        let inside = |(lo, hi): (f64, f64), v: f64| (lo..=hi).contains(&v);
        if !(inside(b[0], r.start.x) && inside(b[1], r.start.y) && inside(b[2], r.start.theta)) {
            return Err(ValidationError::StartOutsideBox { robot: r.name.clone() });
        }
    }
    Ok(())
}

/// The safety filter: kinematic only, ranges, obstacles, limits for the sampled
/// filter, and the starts inside its safe set.
fn safety(spec: &ScenarioSpec) -> Result<(), ValidationError> {
    use crate::safety::barrier::{violations, BarrierKind, Timing};
    use crate::safety::filter::SafetyFilter;
    use crate::safety::{Obstacle, TOLERANCE};
    let Some(s) = &spec.safety else { return Ok(()) };
    if let Controller::Dynamic(_) = spec.controller {
        return Err(ValidationError::SafetyOnDynamic);
    }
    if !(s.radius.is_finite() && s.radius > 0.0) {
        return Err(ValidationError::OutOfRange {
            robot: None,
            violation: RangeViolation {
                key: "the safety radius".into(),
                value: s.radius,
                range: Range::Positive,
            },
        });
    }
    ranged(None, "lookahead", "lookahead", s.lookahead)?;
    ranged(None, "gain", "the safety gain", s.gain)?;
    ranged(None, "omega_weight", "omega_weight", s.omega_weight)?;
    if let Some(d) = s.sensing {
        ranged(None, "sensing", "sensing", d)?;
    }
    for (index, o) in s.obstacles.iter().enumerate() {
        match *o {
            Obstacle::Circle { centre, radius } => {
                if !(centre.x.is_finite() && centre.y.is_finite()) {
                    return Err(ValidationError::NotFinite {
                        robot: None,
                        field: "obstacle centre",
                        value: centre.norm(),
                    });
                }
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(ValidationError::OutOfRange {
                        robot: None,
                        violation: RangeViolation {
                            key: "an obstacle's radius".into(),
                            value: radius,
                            range: Range::Positive,
                        },
                    });
                }
            }
            Obstacle::Wall { point, normal } => {
                if !(point.x.is_finite() && point.y.is_finite()) {
                    return Err(ValidationError::NotFinite {
                        robot: None,
                        field: "wall point",
                        value: point.norm(),
                    });
                }
                let length = normal.norm();
                if (length - 1.0).abs().partial_cmp(&1e-12).is_none_or(|o| o.is_gt()) {
                    return Err(ValidationError::WallNormal { index, length });
                }
            }
        }
    }
    let robots = &spec.formation.robots;
    let timing = match spec.sampled {
        Some(sc) => Timing::Sampled { period: sc.period },
        None => Timing::Continuous,
    };
    let limits: Vec<_> = robots.iter().map(|r| r.limits).collect();
    let names: Vec<&str> = robots.iter().map(|r| r.name.as_str()).collect();
    SafetyFilter::new(s, timing, &limits, &names)?;
    let poses: Vec<_> = robots.iter().map(|r| r.start).collect();
    if let Some(&(kind, h)) = violations(s, timing, &poses).first() {
        let what = match kind {
            BarrierKind::Pair(i, j) => format!("robots `{}` and `{}`", names[i], names[j]),
            BarrierKind::Obstacle(i, o) => format!("robot `{}` and obstacle {o}", names[i]),
        };
        let floor = TOLERANCE / timing.effective_gain(s.gain);
        return Err(ValidationError::StartOutsideSafeSet { what, h, floor });
    }
    Ok(())
}

/// Every check of [`super::Scenario::new`], in order; returns the ω₀ bracket.
pub(super) fn validate(spec: &ScenarioSpec) -> Result<Omega0Bounds, ValidationError> {
    robots(&spec.formation, &spec.controller)?;
    sync(&spec.formation)?;
    dynamics(spec)?;
    validate_settings(&spec.simulation)?;
    if let Some(s) = &spec.sampled {
        validate_sampled(s)?;
        check_sampled_work(s, spec.simulation.t_end)?;
    }
    analysis(spec)?;
    safety(spec)?;
    let bounds = Omega0Bounds::of(spec.formation.sync.omega0.as_ref(), spec.simulation.t_end);
    if let Some(t) = bounds.non_finite {
        return Err(ValidationError::Omega0NotFinite { t });
    }
    if let Positivity::Refuted { t, upper } = bounds.positive {
        return Err(ValidationError::Omega0NotPositive { t, upper });
    }
    Ok(bounds)
}
