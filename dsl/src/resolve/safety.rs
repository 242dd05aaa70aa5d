//! `safety { ... }`: the collision-avoidance filter (docs/theory.md section 11) read
//! into a [`SafetySpec`], and the checks that need the whole file, each at the span
//! it is about: the block on a dynamic file, the sampled filter without limits, a
//! start outside the filter's safe set (core's rule,
//! [`formation_core::safety::barrier::violations`]), and the warnings (the sampled
//! gain capped at 1/T, `noise`, a `limits { safety_radius }` above `radius`).

use formation_core::resolution::MIN_SCALE;
use formation_core::safety::barrier::{violations, BarrierKind, LookAhead, Timing};
use formation_core::safety::{Obstacle, SafetySpec, TOLERANCE};
use nalgebra::Vector2;

use crate::ast::{Block, Expr, ExprKind, Span};
use crate::errors::ErrorKind;
use crate::print::number;

use super::items::Items;
use super::names::suggest;
use super::Resolver;

/// The keys of `safety { ... }`.
const KEYS: [&str; 6] = ["radius", "lookahead", "gain", "omega_weight", "obstacles", "sensing"];

/// The obstacle functions of `obstacles = (...)`.
const OBSTACLES: [&str; 2] = ["circle", "wall"];

/// `safety { ... }` as read.
pub(super) struct SafetyDraft {
    /// The block's name.
    pub(super) span: Span,
    /// The filter, with the defaults applied; `None` when a value was in error.
    pub(super) spec: Option<SafetySpec>,
    /// `gain = ...`'s value, if given.
    gain_span: Option<Span>,
    /// Each obstacle's call, in order.
    obstacle_spans: Vec<Span>,
}

impl SafetyDraft {
    /// The filter's radius r, if the block resolved.
    pub(super) fn radius(&self) -> Option<f64> {
        self.spec.as_ref().map(|s| s.radius)
    }
}

/// `h` as the messages print it: four decimals, or scientific when tiny.
fn h_text(h: f64) -> String {
    if h != 0.0 && h.abs() < 1e-4 {
        format!("{h:.3e}")
    } else {
        format!("{h:.4}")
    }
}

/// An obstacle in words: "obstacle 2, the circle round (1, 2) of radius 0.3".
fn obstacle_text(o: usize, obstacle: &Obstacle) -> String {
    match *obstacle {
        Obstacle::Circle { centre, radius } => format!(
            "obstacle {}, the circle round ({}, {}) of radius {}",
            o + 1,
            number(centre.x),
            number(centre.y),
            number(radius)
        ),
        Obstacle::Wall { point, normal } => format!(
            "obstacle {}, the wall through ({}, {}) with normal ({}, {})",
            o + 1,
            number(point.x),
            number(point.y),
            number(normal.x),
            number(normal.y)
        ),
    }
}

impl Resolver {
    /// `safety { ... }`: every value through its range and scale checks, `radius`
    /// required, the defaults λ = r/4, g = 1, w_ω = λ² applied.
    pub(super) fn safety(&mut self, span: Span, block: &Block) -> SafetyDraft {
        let mut failed = false;
        let mut radius_given = false;
        let (mut radius, mut lookahead, mut gain, mut omega_weight, mut sensing) =
            (None, None, None, None, None);
        let mut obstacles = Vec::new();
        let mut obstacle_spans = Vec::new();
        let mut gain_span = None;
        for entry in self.entries(&block.entries, "safety", &KEYS) {
            let key = entry.key.name.as_str();
            radius_given |= key == "radius";
            let Some(e) = self.setting(entry) else {
                failed = true;
                continue;
            };
            if key == "obstacles" {
                match self.obstacles(e) {
                    Some(list) => (obstacles, obstacle_spans) = list.into_iter().unzip(),
                    None => failed = true,
                }
                continue;
            }
            // `radius` is the projection's key in the table of ranges (non-negative
            // there); the filter's radius is positive.
            let v = if key == "radius" { self.positive(key, e) } else { self.ranged(key, e) };
            failed |= v.is_none();
            match key {
                "radius" => radius = v,
                "lookahead" => lookahead = v,
                "gain" => {
                    gain = v;
                    gain_span = Some(e.span);
                }
                "omega_weight" => omega_weight = v,
                _ => sensing = v,
            }
        }
        if !radius_given {
            self.missing_in(span, "safety", "radius", "radius = 0.5");
        }
        let spec = match radius {
            Some(r) if !failed => {
                let mut s = SafetySpec::new(r);
                if let Some(l) = lookahead {
                    s.lookahead = l;
                    s.omega_weight = l * l;
                }
                s.gain = gain.unwrap_or(s.gain);
                s.omega_weight = omega_weight.unwrap_or(s.omega_weight);
                s.obstacles = obstacles;
                s.sensing = sensing;
                Some(s)
            }
            _ => None,
        };
        SafetyDraft { span, spec, gain_span, obstacle_spans }
    }

    /// `obstacles = (circle(x, y, rho), wall((qx, qy), (nx, ny)), ...)`, a single call,
    /// or `()`: each obstacle with its span, or `None` after an error.
    fn obstacles(&mut self, e: &Expr) -> Option<Vec<(Obstacle, Span)>> {
        let calls: &[Expr] = match &e.kind {
            ExprKind::Tuple(items) => items,
            _ => std::slice::from_ref(e),
        };
        let mut out = Some(Vec::with_capacity(calls.len()));
        for call in calls {
            match self.obstacle(call) {
                Some(o) => out.iter_mut().for_each(|v| v.push((o, call.span))),
                None => out = None,
            }
        }
        out
    }

    fn obstacle(&mut self, e: &Expr) -> Option<Obstacle> {
        let ExprKind::Call { func, args } = &e.kind else {
            self.invalid(
                e.span,
                "an obstacle is `circle(x, y, rho)` or `wall((qx, qy), (nx, ny))`",
                "not an obstacle",
                Some("write e.g. `obstacles = (circle(2, 0, 0.5), wall((0, -1), (0, 1)))`".into()),
            );
            return None;
        };
        let name = func.name.as_str();
        let (expected, n) = match name {
            "circle" => ("3 arguments (x, y, rho)", 3),
            "wall" => ("2 arguments ((qx, qy), (nx, ny))", 2),
            _ => {
                self.error(ErrorKind::Unknown {
                    what: "obstacle".into(),
                    context: " in `safety { obstacles }`".into(),
                    name: name.into(),
                    span: func.span.into(),
                    help: suggest(name, OBSTACLES).or_else(|| {
                        Some("the obstacles are `circle(x, y, rho)` and `wall((qx, qy), (nx, ny))`".into())
                    }),
                });
                return None;
            }
        };
        if args.len() != n {
            self.error(ErrorKind::Arity {
                name: name.into(),
                expected: expected.into(),
                got: args.len(),
                span: e.span.into(),
            });
            return None;
        }
        if name == "circle" {
            let x = self.number(&args[0]);
            let y = self.number(&args[1]);
            let rho = self.positive("a circle's radius rho", &args[2]);
            return Some(Obstacle::Circle { centre: Vector2::new(x?, y?), radius: rho? });
        }
        let point = self.pair("point", "(qx, qy)", &args[0]);
        let normal = self.pair("normal", "(nx, ny)", &args[1]);
        let (point, normal) = (point?, normal?);
        let length = normal.x.hypot(normal.y);
        if length == 0.0 {
            self.invalid(
                args[1].span,
                "a wall's normal must not be zero: it points from the wall into the free side",
                "zero normal",
                Some("e.g. `(0, 1)` keeps the robots above a horizontal wall".into()),
            );
            return None;
        }
        if length < MIN_SCALE {
            self.error(ErrorKind::OutOfRange {
                message: format!(
                    "a wall's normal has length {}, below {}, the smallest scale a setting may have: \
                     its direction is not resolved in double precision",
                    number(length),
                    number(MIN_SCALE)
                ),
                span: args[1].span.into(),
            });
            return None;
        }
        Some(Obstacle::Wall { point, normal: normal / length })
    }

    /// A wall's `(a, b)`.
    fn pair(&mut self, what: &str, form: &str, e: &Expr) -> Option<Vector2<f64>> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == 2 => {
                let x = self.number(&items[0]);
                let y = self.number(&items[1]);
                Some(Vector2::new(x?, y?))
            }
            _ => {
                self.invalid(
                    e.span,
                    format!("a wall's {what} must be a pair `{form}`"),
                    "not a pair",
                    Some("write `wall((qx, qy), (nx, ny))`: a point of the wall and its normal".into()),
                );
                None
            }
        }
    }

    /// The checks of the block that need the whole file; returns the warnings.
    pub(super) fn safety_checks(&mut self, items: &Items<'_>) -> Vec<ErrorKind> {
        let mut warnings = Vec::new();
        let Some(draft) = &items.safety else { return warnings };
        if items.controller.as_ref().is_some_and(|c| c.dynamic.is_some()) {
            self.invalid(
                draft.span,
                "the `safety` filter is for `controller kinematic`: under `controller dynamic` the \
                 inputs are wheel torques, which reach the look-ahead points only through their \
                 acceleration (relative degree two), so a barrier on the points' positions does not \
                 constrain them",
                "on a dynamic file",
                Some("remove the `safety` block, or use `controller kinematic { ... }`".into()),
            );
            return warnings;
        }
        let Some(spec) = &draft.spec else { return warnings };
        if let Some((given, span)) = items.safety_radius {
            if given > spec.radius {
                warnings.push(ErrorKind::Suspicious {
                    message: format!(
                        "safety_radius = {} is larger than the safety filter's radius r = {}: the filter \
                         keeps centres only r apart, so approaches it allows are reported as too close",
                        number(given),
                        number(spec.radius)
                    ),
                    span: span.into(),
                    label: "larger than `safety { radius }`".into(),
                    other: None,
                    help: Some(
                        "leave `safety_radius` out (it defaults to the filter's radius), or raise `radius`"
                            .into(),
                    ),
                });
            }
        }
        let sampled = items.simulate.sampled.as_ref();
        let timing = sampled.map_or(Timing::Continuous, |s| Timing::Sampled { period: s.period });
        if let Some(sc) = sampled {
            self.sampled_limits(items, draft.span);
            let g = spec.gain;
            if g * sc.period > 1.0 {
                let span = draft.gain_span.or(items.simulate.sample_period).unwrap_or(draft.span);
                warnings.push(ErrorKind::Suspicious {
                    message: format!(
                        "gain · sample_period = {} · {} = {} is above 1: the sampled filter uses the \
                         gain 1/sample_period = {} 1/s instead (a barrier cannot be restored faster \
                         than in one period)",
                        number(g),
                        number(sc.period),
                        number(g * sc.period),
                        number(1.0 / sc.period)
                    ),
                    span: span.into(),
                    label: "gain capped at 1/sample_period".into(),
                    other: None,
                    help: Some(format!(
                        "choose gain ≤ {} to use the gain as written",
                        number(1.0 / sc.period)
                    )),
                });
            }
            if let (Some(_), Some(span)) = (sc.noise, items.simulate.noise) {
                warnings.push(ErrorKind::Suspicious {
                    message: "with `noise` the safety filter acts on noisy measurements: it runs, but \
                              its guarantee (no robot closer than `radius`, none inside an obstacle) \
                              is not proved"
                        .into(),
                    span: span.into(),
                    label: "the filter sees noisy poses".into(),
                    other: None,
                    help: Some(
                        "compare the run's smallest distance with `radius`, or enlarge `radius`".into(),
                    ),
                });
            }
        }
        self.starts_in_safe_set(items, spec, timing, &draft.obstacle_spans);
        warnings
    }

    /// The sampled filter needs `v_max` and `omega_max` of every robot (its
    /// own or `limits`').
    fn sampled_limits(&mut self, items: &Items<'_>, span: Span) {
        let global = items.limits;
        let lacking: Vec<(&str, Vec<&str>)> = items
            .robots
            .iter()
            .filter_map(|d| {
                let mut missing = Vec::new();
                if d.limits.v_max.or(global.v_max).is_none() {
                    missing.push("v_max");
                }
                if d.limits.omega_max.or(global.omega_max).is_none() {
                    missing.push("omega_max");
                }
                let name = d.name.as_ref().map_or("?", |n| n.name.as_str());
                (!missing.is_empty()).then_some((name, missing))
            })
            .collect();
        let Some((robot, missing)) = lacking.first() else { return };
        let others = match lacking.len() - 1 {
            0 => String::new(),
            1 => " (and 1 other robot)".into(),
            n => format!(" (and {n} other robots)"),
        };
        let what = missing.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(" and ");
        self.invalid(
            span,
            format!(
                "the sampled safety filter needs `v_max` and `omega_max` for every robot, and robot \
                 `{robot}`{others} has no {what}: the filter holds the barriers over a whole sample \
                 period only with a bound on the look-ahead points' speed, sqrt(v_max² + λ² omega_max²)"
            ),
            "sampled filter without limits",
            Some(format!(
                "add `v_max = ...` and `omega_max = ...` to `limits {{ ... }}`, or to robot `{robot}`"
            )),
        );
    }

    /// Every start in the filter's safe set (core's rule: each barrier h ≥ ε/g_eff);
    /// one error per robot, at its `start`.
    fn starts_in_safe_set(&mut self, items: &Items<'_>, spec: &SafetySpec, timing: Timing, spans: &[Span]) {
        let Some(poses) = items.robots.iter().map(|d| d.start).collect::<Option<Vec<_>>>() else { return };
        let Some(starts) = items.robots.iter().map(|d| d.start_span).collect::<Option<Vec<_>>>() else {
            return;
        };
        let name = |i: usize| items.robots[i].name.as_ref().map_or("?", |n| n.name.as_str()).to_string();
        let lambda = spec.lookahead;
        let floor = TOLERANCE / timing.effective_gain(spec.gain);
        let mut reported = vec![false; poses.len()];
        for (kind, h) in violations(spec, timing, &poses) {
            let i = match kind {
                BarrierKind::Pair(i, _) | BarrierKind::Obstacle(i, _) => i,
            };
            if std::mem::replace(&mut reported[i], true) {
                continue;
            }
            let closer = if h < 0.0 { "closer than" } else { "at the limit" };
            let h_part = if h < 0.0 {
                format!("h = {}", h_text(h))
            } else {
                format!("h = {} < ε/g = {}", h_text(h), h_text(floor))
            };
            let here = LookAhead::of(poses[i], lambda).point;
            let centre = Vector2::new(poses[i].x, poses[i].y);
            let prefix = format!("the start of `{}` lies outside the safety filter's safe set", name(i));
            let (message, label, other, other_label, help) = match kind {
                BarrierKind::Pair(_, j) => {
                    let there = LookAhead::of(poses[j], lambda).point;
                    (
                        format!(
                            "{prefix}: its look-ahead point is {} m from `{}`'s, {closer} R = r + 2λ = {} m \
                             ({h_part})",
                            number((here - there).norm()),
                            name(j),
                            number(spec.outer_radius()),
                        ),
                        format!("too close to `{}`", name(j)),
                        starts[j],
                        "the other robot starts here",
                        format!(
                            "a robot's look-ahead point is (x + λ cos θ, y + λ sin θ) with λ = {}; move or \
                             turn the robots so that these points start at least {} m apart",
                            number(lambda),
                            number(spec.outer_radius())
                        ),
                    )
                }
                BarrierKind::Obstacle(_, o) => {
                    let obstacle = &spec.obstacles[o];
                    let what = obstacle_text(o, obstacle);
                    let (message, label) = match *obstacle {
                        Obstacle::Circle { centre: c, radius } => {
                            let keep = radius + spec.radius / 2.0 + lambda;
                            if (centre - c).norm() < radius {
                                (
                                    format!(
                                        "the start of `{}` lies inside {what}: its centre is {} m from the \
                                         circle's centre ({h_part})",
                                        name(i),
                                        number((centre - c).norm())
                                    ),
                                    "inside an obstacle".to_string(),
                                )
                            } else {
                                (
                                    format!(
                                        "{prefix}: its look-ahead point is {} m from the centre of {what}, \
                                         {closer} ρ + r/2 + λ = {} m ({h_part})",
                                        number((here - c).norm()),
                                        number(keep)
                                    ),
                                    "too close to an obstacle".to_string(),
                                )
                            }
                        }
                        Obstacle::Wall { point, normal } => {
                            let keep = spec.radius / 2.0 + lambda;
                            if normal.dot(&(centre - point)) < 0.0 {
                                (
                                    format!(
                                        "the start of `{}` lies behind {what}: its centre is {} m on the \
                                         wall's forbidden side ({h_part})",
                                        name(i),
                                        number(-normal.dot(&(centre - point)))
                                    ),
                                    "behind a wall".to_string(),
                                )
                            } else {
                                let d = normal.dot(&(here - point));
                                let side = if d < 0.0 { "behind" } else { "in front of" };
                                (
                                    format!(
                                        "{prefix}: its look-ahead point is {} m {side} {what}, {closer} \
                                         r/2 + λ = {} m ({h_part})",
                                        number(d.abs()),
                                        number(keep)
                                    ),
                                    "too close to a wall".to_string(),
                                )
                            }
                        }
                    };
                    (
                        message,
                        label,
                        spans[o],
                        "the obstacle",
                        format!(
                            "a robot's look-ahead point is (x + λ cos θ, y + λ sin θ) with λ = {}; move or \
                             turn the robot away from the obstacle",
                            number(lambda)
                        ),
                    )
                }
            };
            self.error(ErrorKind::Unsafe {
                message,
                span: starts[i].into(),
                label,
                other: other.into(),
                other_label,
                help: Some(help),
            });
        }
    }
}
