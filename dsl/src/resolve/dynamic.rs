//! `controller dynamic { ... }` and the robots' dynamic settings (`nu0`, `K1`,
//! `model`): the true models, the torque-loop gains, the adaptation gain, the
//! projection bounds and the initial estimates, assembled into one
//! [`RobotDynamics`] per robot.
//!
//! A robot's `model { ... }` overrides only the keys it gives; the others come from
//! the controller's `model`. A robot's `model = etsro` replaces it entirely.

use formation_core::dynamic_loop::RobotDynamics;
use formation_core::dynamics::WheelParameters;
use formation_core::projection::ProjectionBounds;
use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};

use super::items::ControllerDraft;
use super::names::suggest;
use super::robots::RobotDraft;
use super::values::list;
use super::{Gains, Resolver};
use crate::ast::{BinOp, Block, Entry, EntryKind, Expr, ExprKind, Span};
use crate::errors::ErrorKind;
use crate::print::number;

/// The wheel-level parameters, in the order of `model { ... }`.
const MODEL_KEYS: [&str; 10] = ["r", "b", "a", "m_c", "m_w", "I_c", "I_w", "I_m", "d11", "d22"];

/// How messages name each parameter of [`MODEL_KEYS`].
const MODEL_NAMES: [&str; 10] = [
    "the wheel radius r",
    "the half axle length b",
    "a",
    "the body mass m_c",
    "the wheel mass m_w",
    "the body inertia I_c",
    "the wheel inertia I_w",
    "the wheel inertia I_m",
    "the damping d11",
    "the damping d22",
];

/// The entries of Θ, for messages.
const THETA: [&str; 6] = ["m_c a", "M̄11", "M̄22", "D̄11", "D̄12", "D̄22"];

/// Θ written out, for messages.
const THETA_TEXT: &str = "Θ = (m_c a, M̄11, M̄22, D̄11, D̄12, D̄22)";

const ADAPT_KEYS: [&str; 4] = ["gain", "layer", "true_within", "initial"];

/// The keys of `controller dynamic { ... }`.
pub(super) const CONTROLLER_KEYS: [&str; 6] = ["k1", "k2", "gamma", "K1", "model", "adapt"];

/// The keys only `controller dynamic` has.
pub(super) const DYNAMIC_ONLY: [&str; 3] = ["K1", "model", "adapt"];

/// Robot keys that only the dynamic controller reads.
pub(super) const ROBOT_KEYS: [&str; 3] = ["nu0", "K1", "model"];

fn field(p: &mut WheelParameters, i: usize) -> &mut f64 {
    match i {
        0 => &mut p.r,
        1 => &mut p.b,
        2 => &mut p.a,
        3 => &mut p.m_c,
        4 => &mut p.m_w,
        5 => &mut p.i_c,
        6 => &mut p.i_w,
        7 => &mut p.i_m,
        8 => &mut p.d11,
        _ => &mut p.d22,
    }
}

/// A `model` as written.
enum ModelSpec {
    /// `model = etsro`.
    Etsro,
    /// `model { ... }`: the valid values given, by index in [`MODEL_KEYS`].
    Values([Option<f64>; 10]),
}

struct ModelDraft {
    spec: ModelSpec,
    /// The `model` key.
    span: Span,
    /// Some entry was invalid or unknown (already reported).
    failed: bool,
}

/// `true_within = ...`.
enum TrueWithin {
    Relative(f64),
    Absolute([(f64, f64); 6]),
}

/// `initial = ...`.
enum Initial {
    Nominal(f64),
    Values([f64; 6]),
}

#[derive(Default)]
struct AdaptDraft {
    gain: Option<Matrix6<f64>>,
    layer: Option<([f64; 6], Span)>,
    true_within: Option<(TrueWithin, Span)>,
    initial: Option<(Initial, Span)>,
}

/// The resolved `adapt { ... }`, shared by every robot.
struct Adapt {
    gain: Matrix6<f64>,
    bounds: [ProjectionBounds; 6],
    initial: Vector6<f64>,
    true_within: Span,
}

/// `controller dynamic { ... }` as far as it resolved.
pub(super) struct DynamicDraft {
    kind: Span,
    k1: Option<Matrix2<f64>>,
    /// `K1 = ...`'s value.
    k1_span: Option<Span>,
    k1_given: bool,
    model: Option<WheelParameters>,
    model_span: Span,
    model_given: bool,
    adapt: Option<Adapt>,
    adapt_given: bool,
}

impl DynamicDraft {
    /// The value span of the controller's `K1 = ...`, if given.
    pub(super) fn k1_span(&self) -> Option<Span> {
        self.k1_span
    }
}

impl Resolver {
    /// The robots' dynamics under `controller dynamic`; under `controller kinematic`,
    /// each dynamic-only robot setting is an error.
    pub(super) fn dynamics(
        &mut self,
        controller: Option<&ControllerDraft>,
        robots: &[RobotDraft],
    ) -> Option<Vec<RobotDynamics>> {
        match controller.and_then(|c| c.dynamic.as_ref()) {
            Some(d) => {
                let r = self.robot_dynamics(d, robots);
                if r.is_none() && self.errors.is_empty() {
                    // Every failure above reports itself; this keeps a dynamic file from
                    // ever compiling without its dynamics.
                    self.invalid(d.kind, "the dynamic controller could not be resolved", "here", None);
                }
                r
            }
            None => {
                if controller.is_some_and(|c| c.kinematic) {
                    self.dynamic_keys_in_kinematic(robots);
                }
                None
            }
        }
    }

    /// `controller dynamic { ... }`: its kinematic gains go into `gains`.
    pub(super) fn dynamic_controller(
        &mut self,
        kind: Span,
        block: &Block,
        gains: &mut Gains,
    ) -> DynamicDraft {
        let mut d = DynamicDraft {
            kind,
            k1: None,
            k1_span: None,
            k1_given: false,
            model: None,
            model_span: kind,
            model_given: false,
            adapt: None,
            adapt_given: false,
        };
        let mut adapt = None;
        for entry in self.entries(&block.entries, "controller dynamic", &CONTROLLER_KEYS) {
            let key = entry.key.name.as_str();
            match key {
                "model" => {
                    d.model_given = true;
                    d.model_span = entry.key.span;
                    if let Some(m) = self.model(entry) {
                        d.model = self.full_model(&m);
                    }
                }
                "adapt" => {
                    d.adapt_given = true;
                    adapt = self.adapt(entry);
                }
                _ => {
                    let Some(e) = self.setting(entry) else {
                        d.k1_given |= key == "K1";
                        continue;
                    };
                    if key == "K1" {
                        d.k1_given = true;
                        d.k1_span = Some(e.span);
                        d.k1 = self.big_k1(e);
                    } else {
                        // A present but invalid gain is reported once, not also as missing.
                        let v = self.positive(key, e).unwrap_or(f64::NAN);
                        gains.insert(key.to_string(), (v, e.span));
                    }
                }
            }
        }
        if let (Some(model), Some(a)) = (d.model, adapt) {
            d.adapt = self.finish_adapt(&model, a);
        }
        d
    }

    /// `model = etsro` or `model { ... }`.
    fn model(&mut self, entry: &Entry) -> Option<ModelDraft> {
        let span = entry.key.span;
        match &entry.kind {
            EntryKind::Setting(e) => match &e.kind {
                ExprKind::Name(id) if id.name == "etsro" => {
                    Some(ModelDraft { spec: ModelSpec::Etsro, span, failed: false })
                }
                ExprKind::Name(id) => {
                    let help = suggest(&id.name, ["etsro"]).unwrap_or_else(|| {
                        "the only named model is `etsro` (the paper's Table 1); \
                         or give the parameters: `model { r = ..; b = ..; ... }`"
                            .into()
                    });
                    self.error(ErrorKind::Unknown {
                        what: "model".into(),
                        context: String::new(),
                        name: id.name.clone(),
                        span: id.span.into(),
                        help: Some(help),
                    });
                    None
                }
                _ => {
                    self.invalid(
                        e.span,
                        "`model` must be `etsro` or a block `model { r = ..; b = ..; ... }`",
                        "not a model",
                        None,
                    );
                    None
                }
            },
            EntryKind::Block(block) => {
                let mut values = [None; 10];
                let entries = self.entries(&block.entries, "model", &MODEL_KEYS);
                let mut failed = entries.len() != block.entries.len();
                for en in entries {
                    let i = MODEL_KEYS.iter().position(|k| *k == en.key.name).unwrap_or(0);
                    let Some(e) = self.setting(en) else {
                        failed = true;
                        continue;
                    };
                    let v = match i {
                        2 => self.number(e),
                        8 | 9 => self.non_negative(MODEL_NAMES[i], e),
                        _ => self.positive(MODEL_NAMES[i], e),
                    };
                    values[i] = v;
                    failed |= v.is_none();
                }
                Some(ModelDraft { spec: ModelSpec::Values(values), span, failed })
            }
            EntryKind::Function { .. } => {
                self.invalid(
                    entry.span,
                    "`model` is `model = etsro` or a block `model { ... }`, not a function",
                    "not a model",
                    None,
                );
                None
            }
        }
    }

    /// The controller's model: every parameter must be given.
    fn full_model(&mut self, m: &ModelDraft) -> Option<WheelParameters> {
        let values = match &m.spec {
            ModelSpec::Etsro => return Some(WheelParameters::ETSRO),
            ModelSpec::Values(v) => v,
        };
        let missing: Vec<&str> =
            MODEL_KEYS.iter().zip(values).filter(|(_, v)| v.is_none()).map(|(k, _)| *k).collect();
        if m.failed {
            return None;
        }
        if !missing.is_empty() {
            self.error(ErrorKind::Missing {
                message: format!("`model` is missing {}", list(&missing)),
                span: m.span.into(),
                label: format!("missing {}", list(&missing)),
                help: Some(format!(
                    "the controller's `model {{ ... }}` gives all of {}, or write `model = etsro`",
                    list(&MODEL_KEYS)
                )),
            });
            return None;
        }
        let mut p = WheelParameters::ETSRO;
        for (i, v) in values.iter().enumerate() {
            *field(&mut p, i) = v.unwrap_or(0.0);
        }
        Some(p)
    }

    /// `K1 = diag(a, b)`, a, b > 0.
    fn big_k1(&mut self, e: &Expr) -> Option<Matrix2<f64>> {
        match &e.kind {
            ExprKind::Call { func, args } if func.name == "diag" => {
                if args.len() != 2 {
                    self.error(ErrorKind::Arity {
                        name: "diag".into(),
                        expected: "2 entries here (`K1 = diag(a, b)`, for v and ω)".into(),
                        got: args.len(),
                        span: e.span.into(),
                    });
                    return None;
                }
                let a = self.positive("each entry of K1", &args[0]);
                let b = self.positive("each entry of K1", &args[1]);
                Some(Matrix2::new(a?, 0.0, 0.0, b?))
            }
            _ => {
                self.invalid(e.span, "`K1` must be `diag(a, b)` with a, b > 0", "not a diagonal gain", None);
                None
            }
        }
    }

    /// A tuple of exactly 6 expressions, one per parameter of Θ.
    fn six<'e>(&mut self, key: &str, e: &'e Expr) -> Option<&'e [Expr]> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == 6 => Some(items),
            ExprKind::Tuple(items) => {
                self.invalid(
                    e.span,
                    format!(
                        "`{key}` needs 6 entries, one per parameter of {THETA_TEXT}, got {}",
                        items.len()
                    ),
                    format!("{} entries", items.len()),
                    None,
                );
                None
            }
            _ => None,
        }
    }

    /// The arguments of `name(...)` if there are exactly 6.
    fn six_args<'e>(&mut self, name: &str, args: &'e [Expr], span: Span, what: &str) -> Option<&'e [Expr]> {
        if args.len() == 6 {
            return Some(args);
        }
        self.error(ErrorKind::Arity {
            name: name.into(),
            expected: format!("6 {what}, one per parameter of {THETA_TEXT}"),
            got: args.len(),
            span: span.into(),
        });
        None
    }

    /// `adapt { ... }`: its values as given.
    fn adapt(&mut self, entry: &Entry) -> Option<AdaptDraft> {
        let EntryKind::Block(block) = &entry.kind else {
            self.invalid(
                entry.span,
                "`adapt` is a block: write `adapt { gain = ..; layer = ..; true_within = ..; initial = .. }`",
                "not a block",
                None,
            );
            return None;
        };
        let mut a = AdaptDraft::default();
        let entries = self.entries(&block.entries, "adapt", &ADAPT_KEYS);
        let mut failed = entries.len() != block.entries.len();
        for en in &entries {
            let Some(e) = self.setting(en) else {
                failed = true;
                continue;
            };
            match en.key.name.as_str() {
                "gain" => a.gain = self.gain(e).and_then(|m| self.gain_condition(&m, e.span).map(|()| m)),
                "layer" => a.layer = self.layer(e).map(|l| (l, e.span)),
                "true_within" => a.true_within = self.true_within(e).map(|t| (t, e.span)),
                _ => a.initial = self.initial(e).map(|i| (i, e.span)),
            }
        }
        let missing: Vec<&str> =
            ADAPT_KEYS.iter().filter(|k| !entries.iter().any(|en| en.key.name == **k)).copied().collect();
        if !missing.is_empty() && !failed {
            let examples = [
                "gain = diag(1, 1, 1, 1, 1, 1)",
                "layer = 0.1",
                "true_within = relative(0.5)",
                "initial = nominal",
            ];
            let help: Vec<&str> = ADAPT_KEYS
                .iter()
                .zip(examples)
                .filter(|(k, _)| missing.contains(k))
                .map(|(_, ex)| ex)
                .collect();
            self.error(ErrorKind::Missing {
                message: format!("`adapt` is missing {}", list(&missing)),
                span: entry.key.span.into(),
                label: format!("missing {}", list(&missing)),
                help: Some(format!(
                    "`adapt` needs all of {}; e.g. add `{}`",
                    list(&ADAPT_KEYS),
                    help.join("; ")
                )),
            });
        }
        Some(a)
    }

    /// `gain = diag(g1, …, g6)` or `gain = matrix((..), …)`, symmetric positive definite.
    fn gain(&mut self, e: &Expr) -> Option<Matrix6<f64>> {
        let ExprKind::Call { func, args } = &e.kind else {
            return self.bad_gain(e);
        };
        match func.name.as_str() {
            "diag" => {
                let args = self.six_args("diag", args, e.span, "diagonal entries in `gain`")?;
                let v: Vec<Option<f64>> = args
                    .iter()
                    .zip(THETA)
                    .map(|(a, name)| self.positive(&format!("the gain for {name}"), a))
                    .collect();
                let v: Vec<f64> = v.into_iter().collect::<Option<_>>()?;
                Some(Matrix6::from_diagonal(&Vector6::from_column_slice(&v)))
            }
            "matrix" => {
                let rows = self.six_args("matrix", args, e.span, "rows in `gain`")?;
                let mut m = Matrix6::zeros();
                let mut ok = true;
                for (i, row) in rows.iter().enumerate() {
                    let items = match &row.kind {
                        ExprKind::Tuple(items) if items.len() == 6 => items,
                        ExprKind::Tuple(items) => {
                            self.invalid(
                                row.span,
                                format!("row {} of `gain` has {} entries; a row needs 6", i + 1, items.len()),
                                format!("{} entries", items.len()),
                                None,
                            );
                            ok = false;
                            continue;
                        }
                        _ => {
                            self.invalid(
                                row.span,
                                format!("row {} of `gain` must be a tuple of 6 numbers", i + 1),
                                "not a row",
                                None,
                            );
                            ok = false;
                            continue;
                        }
                    };
                    for (j, x) in items.iter().enumerate() {
                        match self.number(x) {
                            Some(v) => m[(i, j)] = v,
                            None => ok = false,
                        }
                    }
                }
                if !ok {
                    return None;
                }
                self.symmetric_positive_definite(m, rows)
            }
            _ => self.bad_gain(e),
        }
    }

    fn bad_gain(&mut self, e: &Expr) -> Option<Matrix6<f64>> {
        self.invalid(
            e.span,
            "`gain` must be `diag(g1, …, g6)` or `matrix((g11, …, g16), …, (g61, …, g66))`",
            "not a gain",
            Some(format!(
                "the adaptation gain Γ is a 6×6 symmetric positive definite matrix over {THETA_TEXT}"
            )),
        );
        None
    }

    /// Checks a `matrix(...)` gain: exactly symmetric, then positive definite by Cholesky.
    fn symmetric_positive_definite(&mut self, m: Matrix6<f64>, rows: &[Expr]) -> Option<Matrix6<f64>> {
        for i in 0..6 {
            for j in i + 1..6 {
                if m[(i, j)] != m[(j, i)] {
                    let span = match &rows[j].kind {
                        ExprKind::Tuple(items) => items[i].span,
                        _ => rows[j].span,
                    };
                    self.invalid(
                        span,
                        format!(
                            "the adaptation gain is not symmetric: entry ({}, {}) = {} but entry ({}, {}) = {}",
                            i + 1,
                            j + 1,
                            number(m[(i, j)]),
                            j + 1,
                            i + 1,
                            number(m[(j, i)])
                        ),
                        format!("differs from entry ({}, {})", i + 1, j + 1),
                        Some("Γ must be symmetric positive definite".into()),
                    );
                    return None;
                }
            }
        }
        if let Some(k) = cholesky_failure(&m) {
            let span = rows[0].span.join(rows[5].span);
            self.invalid(
                span,
                format!(
                    "the adaptation gain is symmetric but not positive definite: \
                     its leading {k}×{k} minor is not positive (Cholesky fails at row {k})"
                ),
                "not positive definite",
                Some("Γ must be symmetric positive definite (e.g. diagonally dominant with a positive diagonal)".into()),
            );
            return None;
        }
        Some(m)
    }

    /// `layer = k` or `layer = (k1, …, k6)`, each positive.
    fn layer(&mut self, e: &Expr) -> Option<[f64; 6]> {
        if let ExprKind::Tuple(_) = e.kind {
            let items = self.six("layer", e)?;
            let v: Vec<Option<f64>> = items
                .iter()
                .zip(THETA)
                .map(|(x, name)| self.positive_unscaled(&format!("the layer for {name}"), x))
                .collect();
            let v: Vec<f64> = v.into_iter().collect::<Option<_>>()?;
            return v.try_into().ok();
        }
        self.positive_unscaled("layer", e).map(|k| [k; 6])
    }

    /// `true_within = relative(r)` or `absolute((c1, r1), …, (c6, r6))`.
    fn true_within(&mut self, e: &Expr) -> Option<TrueWithin> {
        match &e.kind {
            ExprKind::Call { func, args } if func.name == "relative" => {
                if args.len() != 1 {
                    self.error(ErrorKind::Arity {
                        name: "relative".into(),
                        expected: "1 argument (the relative radius r)".into(),
                        got: args.len(),
                        span: e.span.into(),
                    });
                    return None;
                }
                self.non_negative("the radius r of `relative(r)`", &args[0]).map(TrueWithin::Relative)
            }
            ExprKind::Call { func, args } if func.name == "absolute" => {
                let args = self.six_args("absolute", args, e.span, "pairs (centre, radius)")?;
                let mut out = [(0.0, 0.0); 6];
                let mut ok = true;
                for (j, a) in args.iter().enumerate() {
                    let pair = match &a.kind {
                        ExprKind::Tuple(items) if items.len() == 2 => items,
                        _ => {
                            self.invalid(
                                a.span,
                                format!("the bound for {} must be a pair (centre, radius)", THETA[j]),
                                "not a pair",
                                None,
                            );
                            ok = false;
                            continue;
                        }
                    };
                    let c = self.number(&pair[0]);
                    let r = self.non_negative(&format!("the radius for {}", THETA[j]), &pair[1]);
                    match (c, r) {
                        (Some(c), Some(r)) => out[j] = (c, r),
                        _ => ok = false,
                    }
                }
                ok.then_some(TrueWithin::Absolute(out))
            }
            _ => {
                self.invalid(
                    e.span,
                    "`true_within` must be `relative(r)` or `absolute((c1, r1), …, (c6, r6))`",
                    "not a bound",
                    Some(format!("the bounds are for {THETA_TEXT}")),
                );
                None
            }
        }
    }

    /// `initial = nominal`, `nominal * f` or `(θ̂1, …, θ̂6)`.
    fn initial(&mut self, e: &Expr) -> Option<Initial> {
        let is_nominal = |x: &Expr| matches!(&x.kind, ExprKind::Name(id) if id.name == "nominal");
        match &e.kind {
            _ if is_nominal(e) => Some(Initial::Nominal(1.0)),
            ExprKind::Binary { op: BinOp::Mul, lhs, rhs } if is_nominal(lhs) || is_nominal(rhs) => {
                let f = if is_nominal(lhs) { rhs } else { lhs };
                self.number(f).map(Initial::Nominal)
            }
            ExprKind::Tuple(_) => {
                let items = self.six("initial", e)?;
                let v: Vec<Option<f64>> = items.iter().map(|x| self.number(x)).collect();
                let v: Vec<f64> = v.into_iter().collect::<Option<_>>()?;
                v.try_into().ok().map(Initial::Values)
            }
            _ => {
                self.invalid(
                    e.span,
                    "`initial` must be `nominal`, `nominal * f` or `(θ̂1, …, θ̂6)`",
                    "not an estimate",
                    Some(format!("`nominal` is {THETA_TEXT} of the controller's `model`")),
                );
                None
            }
        }
    }

    /// The projection bounds and the initial estimate, checked against each other.
    fn finish_adapt(&mut self, model: &WheelParameters, a: AdaptDraft) -> Option<Adapt> {
        let (gain, (layer, layer_span), (within, within_span), (initial, initial_span)) =
            (a.gain?, a.layer?, a.true_within?, a.initial?);
        let nominal = model.body_model().theta();
        let mut bounds = Vec::with_capacity(6);
        for j in 0..6 {
            let (centre, radius) = match &within {
                TrueWithin::Relative(r) if nominal[j] == 0.0 => (0.0, *r),
                TrueWithin::Relative(r) => (nominal[j], r * nominal[j].abs()),
                TrueWithin::Absolute(cr) => cr[j],
            };
            // One error for the layer, not one per parameter.
            bounds.push(self.projection_bounds(THETA[j], centre, radius, layer[j], layer_span)?);
        }
        let bounds: [ProjectionBounds; 6] = bounds.try_into().ok()?;
        let estimate = match initial {
            Initial::Nominal(f) => nominal * f,
            Initial::Values(v) => Vector6::from_column_slice(&v),
        };
        let mut ok = true;
        for (j, b) in bounds.iter().enumerate() {
            if b.contains_estimate(estimate[j]) {
                continue;
            }
            ok = false;
            let reach = b.radius + b.layer;
            self.error(ErrorKind::OutsideBounds {
                message: format!(
                    "the initial estimate of {} = {} is outside the projection set |θ̂ − {}| ≤ {} + {}",
                    THETA[j],
                    number(estimate[j]),
                    number(b.centre),
                    number(b.radius),
                    number(b.layer)
                ),
                span: initial_span.into(),
                label: "outside the projection set".into(),
                declared: within_span.into(),
                help: Some(format!(
                    "start {} in [{}, {}], or widen `true_within` or `layer`",
                    THETA[j],
                    number(b.centre - reach),
                    number(b.centre + reach)
                )),
            });
        }
        ok.then_some(Adapt { gain, bounds, initial: estimate, true_within: within_span })
    }

    /// Reports each parameter of `wheel`'s Θ outside the declared interval; `robot`
    /// names the robot whose own model it is, `None` for the controller's.
    fn check_true_model(
        &mut self,
        robot: Option<&str>,
        wheel: &WheelParameters,
        span: Span,
        adapt: &Adapt,
    ) -> bool {
        let theta = wheel.body_model().theta();
        let mut ok = true;
        for (j, b) in adapt.bounds.iter().enumerate() {
            if b.contains_true(theta[j]) {
                continue;
            }
            ok = false;
            let (value, interval) =
                (number(theta[j]), format!("{} ± {}", number(b.centre), number(b.radius)));
            let message = match robot {
                Some(r) => format!("robot `{r}`'s true {} = {value} is outside the declared interval {interval}", THETA[j]),
                None => format!(
                    "the true {} = {value} of the controller's `model` is outside the declared interval {interval}",
                    THETA[j]
                ),
            };
            self.error(ErrorKind::OutsideBounds {
                message,
                span: span.into(),
                label: "this model".into(),
                declared: adapt.true_within.into(),
                help: Some("widen `true_within`, or correct the model".into()),
            });
        }
        ok
    }

    /// One [`RobotDynamics`] per robot, or `None` after reporting what is wrong.
    fn robot_dynamics(&mut self, d: &DynamicDraft, robots: &[RobotDraft]) -> Option<Vec<RobotDynamics>> {
        let k1_everywhere =
            !robots.is_empty() && robots.iter().all(|r| r.dynamic_entries.iter().any(|e| e.key.name == "K1"));
        let mut missing = Vec::new();
        let mut help = Vec::new();
        if !d.k1_given && !k1_everywhere {
            missing.push("K1");
            help.push("`K1 = diag(25, 35)` (or `K1` in every robot)");
        }
        if !d.model_given {
            missing.push("model");
            help.push("`model = etsro` or `model { r = ..; b = ..; ... }`");
        }
        if !d.adapt_given {
            missing.push("adapt");
            help.push("`adapt { gain = ..; layer = ..; true_within = ..; initial = .. }`");
        }
        if !missing.is_empty() {
            self.error(ErrorKind::Missing {
                message: format!("`controller dynamic` is missing {}", list(&missing)),
                span: d.kind.into(),
                label: format!("needs {}", list(&missing)),
                help: Some(format!("add {}", help.join("; "))),
            });
        }
        let mut out = Vec::new();
        let mut ok = missing.is_empty();
        let mut shared_checked = false;
        for r in robots {
            let name = r.name.as_ref().map(|n| n.name.as_str()).unwrap_or("?");
            let mut nu0 = Some(Vector2::zeros());
            let mut k1 = d.k1;
            let mut own_model = None;
            let mut model_failed = false;
            for entry in &r.dynamic_entries {
                let key = entry.key.name.as_str();
                if key == "model" {
                    own_model = self.model(entry);
                    model_failed = own_model.as_ref().is_none_or(|m| m.failed);
                    continue;
                }
                let Some(e) = self.setting(entry) else {
                    ok = false;
                    continue;
                };
                if key == "nu0" {
                    nu0 = self.numbers("nu0", e, 2, "(v, omega)").map(|v| Vector2::new(v[0], v[1]));
                } else {
                    k1 = self.big_k1(e);
                }
            }
            let wheel = match (&own_model, d.model) {
                _ if model_failed => None,
                (None, base) => base,
                (Some(ModelDraft { spec: ModelSpec::Etsro, .. }), _) => Some(WheelParameters::ETSRO),
                (Some(ModelDraft { spec: ModelSpec::Values(v), .. }), Some(mut base)) => {
                    for (i, x) in v.iter().enumerate() {
                        if let Some(x) = x {
                            *field(&mut base, i) = *x;
                        }
                    }
                    Some(base)
                }
                (Some(_), None) => None,
            };
            let (Some(wheel), Some(k1), Some(nu0), Some(adapt)) = (wheel, k1, nu0, d.adapt.as_ref()) else {
                ok = false;
                continue;
            };
            let plant = wheel.body_model();
            let (m11, m22) = (plant.m_bar[(0, 0)], plant.m_bar[(1, 1)]);
            match &own_model {
                Some(m) => {
                    let who = format!("robot `{name}`'s model");
                    ok &= self.inertia_ratio(&who, m11, m22, wheel.b, m.span);
                    ok &= self.check_true_model(Some(name), &wheel, m.span, adapt);
                }
                None if !shared_checked => {
                    shared_checked = true;
                    ok &= self.inertia_ratio("the controller's model", m11, m22, wheel.b, d.model_span);
                    ok &= self.check_true_model(None, &wheel, d.model_span, adapt);
                }
                None => {}
            }
            out.push(RobotDynamics {
                wheel,
                plant,
                // r and b are known exactly: the controller's B̄ is the true one.
                b_bar: plant.b_bar,
                k1,
                gain: adapt.gain,
                bounds: adapt.bounds,
                initial_estimate: adapt.initial,
                nu0,
            });
        }
        ok.then_some(out)
    }

    /// Dynamic-only settings in a file with `controller kinematic`.
    fn dynamic_keys_in_kinematic(&mut self, robots: &[RobotDraft]) {
        for r in robots {
            for entry in &r.dynamic_entries {
                let key = &entry.key.name;
                self.invalid(
                    entry.key.span,
                    format!("`{key}` belongs to the dynamic controller, but this file uses `controller kinematic`"),
                    "dynamic controller only",
                    Some(format!("remove `{key}`, or use `controller dynamic {{ ... }}`")),
                );
            }
        }
    }
}

/// The size k of the first leading minor at which Cholesky fails, if it does.
fn cholesky_failure(m: &Matrix6<f64>) -> Option<usize> {
    let mut l = Matrix6::<f64>::zeros();
    for k in 0..6 {
        let d = m[(k, k)] - (0..k).map(|j| l[(k, j)] * l[(k, j)]).sum::<f64>();
        // `!(d > 0)` also catches NaN from overflowing entries.
        if !(d > 0.0 && d.is_finite()) {
            return Some(k + 1);
        }
        l[(k, k)] = d.sqrt();
        for i in k + 1..6 {
            let s = m[(i, k)] - (0..k).map(|j| l[(i, j)] * l[(k, j)]).sum::<f64>();
            l[(i, k)] = s / l[(k, k)];
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_finds_the_failing_minor() {
        assert_eq!(cholesky_failure(&Matrix6::identity()), None);
        let mut m = Matrix6::identity();
        m[(0, 1)] = 2.0;
        m[(1, 0)] = 2.0;
        assert_eq!(cholesky_failure(&m), Some(2));
        m = Matrix6::identity();
        m[(5, 5)] = -1.0;
        assert_eq!(cholesky_failure(&m), Some(6));
    }
}
