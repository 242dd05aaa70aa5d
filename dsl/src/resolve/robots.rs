//! Robots and their paths: named paths, world and body offsets, inline pairs, and a
//! robot's own settings; after the pass over the file, each robot's required items
//! and gains (its own or the controller's).

use formation_core::{ActuatorLimits, KinematicGains, Pose};

use crate::ast::{BinOp, Block, Entry, EntryKind, Expr, ExprKind, Ident, Span};
use crate::compiled::GainSpans;
use crate::errors::ErrorKind;
use crate::graph::{Func, NodeId, Var};

use super::items::ControllerDraft;
use super::names::{suggest, Binding, Scope};
use super::{dynamic, Resolver};
use crate::print::number;

#[derive(Default)]
pub(super) struct RobotDraft<'a> {
    pub(super) name: Option<Ident>,
    pub(super) item_span: Span,
    pub(super) path: Option<(NodeId, NodeId)>,
    pub(super) path_span: Option<Span>,
    pub(super) path_failed: bool,
    pub(super) start: Option<Pose>,
    pub(super) start_span: Option<Span>,
    pub(super) s: Option<f64>,
    pub(super) s_span: Option<Span>,
    pub(super) start_box: Option<[(f64, f64); 3]>,
    pub(super) start_box_span: Option<Span>,
    pub(super) k1: Option<f64>,
    /// `k1 = ...`'s value.
    pub(super) k1_span: Option<Span>,
    pub(super) k2: Option<f64>,
    /// `k2 = ...`'s value.
    pub(super) k2_span: Option<Span>,
    pub(super) gamma: Option<f64>,
    pub(super) limits: ActuatorLimits,
    /// `nu0`, `K1`, `model`: resolved once the controller is known.
    pub(super) dynamic_entries: Vec<&'a Entry>,
}

impl RobotDraft<'_> {
    /// The value spans of the gains this robot sets itself.
    pub(super) fn gain_spans(&self) -> GainSpans {
        let k1_matrix =
            self.dynamic_entries.iter().find(|e| e.key.name == "K1").and_then(|e| match &e.kind {
                EntryKind::Setting(v) => Some(v.span),
                _ => None,
            });
        GainSpans { k1: self.k1_span, k2: self.k2_span, k1_matrix }
    }
}

impl Resolver {
    /// `(x, y)` in `s`.
    pub(super) fn pair_expr(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == 2 => {
                let x = self.expr(&items[0], Scope::Path);
                let y = self.expr(&items[1], Scope::Path);
                Some((x?, y?))
            }
            _ => {
                self.invalid(
                    e.span,
                    "a path must be a pair `(x, y)` of expressions in `s`",
                    "not a pair",
                    None,
                );
                None
            }
        }
    }

    pub(super) fn named_path(&mut self, id: &Ident) -> Option<(NodeId, NodeId)> {
        match self.env.get(&id.name) {
            Some(Binding::Path { xy, .. }) => *xy,
            Some(_) => {
                self.invalid(id.span, format!("`{}` is not a path", id.name), "not a path", None);
                None
            }
            None => {
                let paths: Vec<String> = self
                    .env
                    .iter()
                    .filter(|(_, b)| matches!(b, Binding::Path { .. }))
                    .map(|(n, _)| n.clone())
                    .collect();
                let help = suggest(&id.name, paths.iter().map(String::as_str)).or_else(|| {
                    Some("paths must be defined with `path NAME(s) = (x, y)` before the robot".into())
                });
                self.error(ErrorKind::Unknown {
                    what: "path".into(),
                    context: String::new(),
                    name: id.name.clone(),
                    span: id.span.into(),
                    help,
                });
                None
            }
        }
    }

    /// A robot's `path = ...`: a named path, `NAME + world(lx, ly)`,
    /// `NAME + body(lx, ly)` or an inline `(x, y)`.
    pub(super) fn robot_path(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        match &e.kind {
            ExprKind::Tuple(_) => self.pair_expr(e),
            ExprKind::Name(id) => self.named_path(id),
            ExprKind::Binary { op: BinOp::Add, lhs, rhs } => {
                let (ExprKind::Name(id), ExprKind::Call { func, args }) = (&lhs.kind, &rhs.kind) else {
                    return self.bad_robot_path(e);
                };
                let frame = func.name.as_str();
                if frame != "world" && frame != "body" {
                    self.error(ErrorKind::Unknown {
                        what: "offset frame".into(),
                        context: String::new(),
                        name: frame.into(),
                        span: func.span.into(),
                        help: suggest(frame, ["world", "body"])
                            .or_else(|| Some("an offset is `world(lx, ly)` or `body(lx, ly)`".into())),
                    });
                    return None;
                }
                let centre = self.named_path(id);
                if args.len() != 2 {
                    self.error(ErrorKind::Arity {
                        name: frame.into(),
                        expected: "2 arguments".into(),
                        got: args.len(),
                        span: rhs.span.into(),
                    });
                    return None;
                }
                let lx = self.expr(&args[0], Scope::Path);
                let ly = self.expr(&args[1], Scope::Path);
                let ((x0, y0), lx, ly) = (centre?, lx?, ly?);
                let g = &mut self.graph;
                if frame == "world" {
                    Some((g.add(x0, lx), g.add(y0, ly)))
                } else {
                    // R(θ₀) l = (x₀' lx − y₀' ly, y₀' lx + x₀' ly) / |ξ₀'| (docs/theory.md section 1)
                    let dx = g.derivative(x0, Var::S);
                    let dy = g.derivative(y0, Var::S);
                    let dx2 = g.powi(dx, 2);
                    let dy2 = g.powi(dy, 2);
                    let r2 = g.add(dx2, dy2);
                    let norm = g.call(Func::Sqrt, r2);
                    let a = g.mul(dx, lx);
                    let b = g.mul(dy, ly);
                    let rx = g.sub(a, b);
                    let c = g.mul(dy, lx);
                    let d = g.mul(dx, ly);
                    let ry = g.add(c, d);
                    let ox = g.div(rx, norm);
                    let oy = g.div(ry, norm);
                    let xy = (g.add(x0, ox), g.add(y0, oy));
                    self.body_frames.insert(xy, ((x0, y0), (lx, ly)));
                    Some(xy)
                }
            }
            _ => self.bad_robot_path(e),
        }
    }

    pub(super) fn bad_robot_path(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        self.invalid(
            e.span,
            "a robot's `path` must be a path name, `NAME + world(lx, ly)`, `NAME + body(lx, ly)` or `(x, y)`",
            "not a path",
            None,
        );
        None
    }

    pub(super) fn robot<'a>(&mut self, name: &Ident, item_span: Span, block: &'a Block) -> RobotDraft<'a> {
        const KEYS: [&str; 13] = [
            "path",
            "start",
            "s",
            "start_box",
            "k1",
            "k2",
            "gamma",
            "v_max",
            "omega_max",
            "tau_max",
            "nu0",
            "K1",
            "model",
        ];
        let mut d = RobotDraft { name: Some(name.clone()), item_span, ..RobotDraft::default() };
        for entry in self.entries(&block.entries, "robot", &KEYS) {
            let key = entry.key.name.as_str();
            if dynamic::ROBOT_KEYS.contains(&key) {
                d.dynamic_entries.push(entry);
                continue;
            }
            let Some(e) = self.setting(entry) else {
                if key == "path" {
                    d.path_failed = true;
                }
                if key == "start" {
                    d.start_span = Some(entry.span);
                }
                continue;
            };
            match key {
                "path" => {
                    d.path_span = Some(e.span);
                    d.path = self.robot_path(e);
                    d.path_failed = d.path.is_none();
                }
                "start" => {
                    d.start_span = Some(e.span);
                    if let Some(v) = self.numbers("start", e, 3, "(x, y, theta)") {
                        d.start = Some(Pose { x: v[0], y: v[1], theta: v[2] });
                    }
                }
                "s" => {
                    d.s = self.number(e);
                    d.s_span = Some(e.span);
                }
                "start_box" => {
                    if let Some(items) =
                        self.tuple("start_box", e, 3, "((xlo, xhi), (ylo, yhi), (thlo, thhi))")
                    {
                        let r: Vec<Option<(f64, f64)>> =
                            items.iter().map(|x| self.range("start_box", x, true)).collect();
                        if let [Some(a), Some(b), Some(c)] = r[..] {
                            d.start_box = Some([a, b, c]);
                            d.start_box_span = Some(e.span);
                        }
                    }
                }
                "k1" => {
                    d.k1 = self.ranged(key, e);
                    d.k1_span = Some(e.span);
                }
                "k2" => {
                    d.k2 = self.ranged(key, e);
                    d.k2_span = Some(e.span);
                }
                "gamma" => d.gamma = self.ranged(key, e),
                "v_max" => d.limits.v_max = self.ranged(key, e),
                "omega_max" => d.limits.omega_max = self.ranged(key, e),
                _ => d.limits.tau_max = self.ranged(key, e),
            }
        }
        self.check_start_in_box(&d);
        d
    }

    /// The file's own start must lie in its `start_box` (issue 12): the certificates'
    /// level c is the largest V(t₀) over every declared initial state, and a start
    /// outside its box would make the box a wrong description of the run.
    pub(super) fn check_start_in_box(&mut self, d: &RobotDraft<'_>) {
        let (Some(start), Some(b), Some(start_span), Some(box_span)) =
            (d.start, d.start_box, d.start_span, d.start_box_span)
        else {
            return;
        };
        let name = d.name.as_ref().map_or("?", |n| n.name.as_str());
        let coords = [("x", start.x), ("y", start.y), ("theta", start.theta)];
        if let Some(((what, v), (lo, hi))) =
            coords.into_iter().zip(b).find(|&((_, v), (lo, hi))| !(lo..=hi).contains(&v))
        {
            self.error(ErrorKind::OutsideBounds {
                message: format!(
                    "robot `{name}` starts outside its start_box: {what} = {v} is not in [{lo}, {hi}]"
                ),
                span: start_span.into(),
                label: "the start".into(),
                declared: box_span.into(),
                help: Some(
                    "the start must be one of the box's poses: widen the box or move the start".into(),
                ),
            });
        }
    }
}

impl Resolver {
    /// Per robot, after the pass over the file: its `path` and `start` are required,
    /// and its gains are its own or the controller's (`gamma` defaults to 1). A gain
    /// missing from both is reported once per key, at the controller.
    pub(super) fn robot_gains(
        &mut self,
        robots: &[RobotDraft<'_>],
        controller: Option<&ControllerDraft>,
        formation_span: Span,
    ) -> Vec<KinematicGains> {
        let global = controller.map(|c| c.gains.clone()).unwrap_or_default();
        let mut gains = Vec::new();
        let mut reported_no_controller = false;
        let mut reported_keys: Vec<&str> = Vec::new();
        for d in robots {
            self.robot_required(d);
            let mut g = [0.0; 3];
            for (j, (key, own)) in [("k1", d.k1), ("k2", d.k2), ("gamma", d.gamma)].into_iter().enumerate() {
                g[j] = match own.or_else(|| global.get(key).map(|v| v.0)) {
                    Some(v) => v,
                    None if key == "gamma" => 1.0,
                    None => {
                        match controller {
                            None if !reported_no_controller => {
                                reported_no_controller = true;
                                self.error(ErrorKind::Missing {
                                    message: "missing `controller kinematic { ... }` block".into(),
                                    span: formation_span.into(),
                                    label: "this formation has no controller".into(),
                                    help: Some(
                                        "add `controller kinematic { k1 = ...; k2 = ...; gamma = 1 }`".into(),
                                    ),
                                });
                            }
                            Some(c)
                                if c.ok
                                    && !reported_keys.contains(&key)
                                    && !self.suggested.iter().any(|k| k == key) =>
                            {
                                reported_keys.push(key);
                                self.error(ErrorKind::Missing {
                                    message: format!(
                                        "`controller {}` has no `{key}`",
                                        if c.kinematic { "kinematic" } else { "dynamic" }
                                    ),
                                    span: c.span.into(),
                                    label: format!("no `{key} = ...`"),
                                    help: Some(format!(
                                        "add `{key} = ...` (a positive gain), or set it in every robot"
                                    )),
                                });
                            }
                            _ => {}
                        }
                        1.0
                    }
                };
            }
            gains.push(KinematicGains { k1: g[0], k2: g[1], gamma: g[2] });
        }
        gains
    }

    /// A robot's `path` and `start` are required (unless already reported as invalid).
    pub(super) fn robot_required(&mut self, d: &RobotDraft<'_>) {
        let name = d.name.clone().expect("robot name");
        if d.path.is_none() && !d.path_failed {
            self.error(ErrorKind::Missing {
                message: format!("robot `{}` has no `path`", name.name),
                span: name.span.into(),
                label: "no `path = ...`".into(),
                help: Some(
                    "add `path = NAME`, `NAME + world(lx, ly)`, `NAME + body(lx, ly)` or `(x, y)`".into(),
                ),
            });
        }
        if d.start.is_none() && d.start_span.is_none() {
            self.error(ErrorKind::Missing {
                message: format!("robot `{}` has no `start`", name.name),
                span: name.span.into(),
                label: "no `start = (x, y, theta)`".into(),
                help: Some("add `start = (x, y, theta)`".into()),
            });
        }
    }

    /// A given `s_range` must contain every robot's start parameter.
    pub(super) fn s_range_contains_starts(
        &mut self,
        robots: &[RobotDraft<'_>],
        starts: &[f64],
        s_range: Option<(f64, f64)>,
        span: Option<Span>,
    ) {
        let (Some((lo, hi)), Some(span)) = (s_range, span) else { return };
        for (d, &s) in robots.iter().zip(starts) {
            if s < lo || s > hi {
                self.error(ErrorKind::OutOfRange {
                    message: format!(
                        "s_range ({}, {}) does not contain robot `{}`'s start parameter {}",
                        number(lo),
                        number(hi),
                        d.name.as_ref().map(|n| n.name.as_str()).unwrap_or("?"),
                        number(s)
                    ),
                    span: span.into(),
                });
            }
        }
    }
}
