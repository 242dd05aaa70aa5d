//! The settings blocks: `sync`, `limits`, `simulate`, `verify` and `tune`.

use std::collections::HashMap;

use formation_core::plant::SampledControl;
use formation_core::{Method, SimulationSettings, Weights};

use crate::ast::{Block, EntryKind, Expr, ExprKind, Span};
use crate::compiled::{Limits, PlotSettings, TuneSettings, VerifySettings};
use crate::errors::ErrorKind;
use crate::graph::NodeId;

use super::names::{suggest, Scope};
use super::robots::RobotDraft;
use super::values::list;
use super::{limits, Resolver};

/// `simulate { ... }` as read.
#[derive(Default)]
pub(super) struct SimulateBlock {
    /// The settings, with defaults.
    pub(super) settings: SimulationSettings,
    /// The sampled-data plant, when `sample_period` is given (`delay` and `seed`
    /// default to 0).
    pub(super) sampled: Option<SampledControl>,
    /// `delay`'s value, if given.
    pub(super) delay: Option<Span>,
    /// `seed`'s value, if given.
    pub(super) seed: Option<Span>,
    /// `sample_period`'s value, if given.
    pub(super) sample_period: Option<Span>,
    /// `noise`'s value, if given.
    pub(super) noise: Option<Span>,
}

#[derive(Default)]
pub(super) struct SyncDraft {
    pub(super) span: Span,
    pub(super) eps_omega: Option<(f64, Span)>,
    pub(super) eps_failed: bool,
    pub(super) omega0: Option<(NodeId, Span)>,
    pub(super) omega0_failed: bool,
    pub(super) kappa1: f64,
    pub(super) kappa2: f64,
    pub(super) kappa3: f64,
    pub(super) weights: Option<Weights>,
    pub(super) s_start: f64,
    pub(super) s_start_span: Option<Span>,
}

impl Resolver {
    pub(super) fn sync(&mut self, span: Span, block: &Block) -> SyncDraft {
        const KEYS: [&str; 7] = ["eps_omega", "omega0", "kappa1", "kappa2", "kappa3", "weights", "s_start"];
        let mut d = SyncDraft { span, ..SyncDraft::default() };
        for entry in self.entries(&block.entries, "sync", &KEYS) {
            let key = entry.key.name.as_str();
            if key == "omega0" {
                match &entry.kind {
                    EntryKind::Function { param, body } => {
                        if param.name != "t" {
                            self.invalid(
                                param.span,
                                format!("omega0's parameter must be `t`, not `{}`", param.name),
                                "write `t` here",
                                None,
                            );
                            d.omega0_failed = true;
                            continue;
                        }
                        match self.expr(body, Scope::Omega0) {
                            Some(n) => d.omega0 = Some((n, body.span)),
                            None => d.omega0_failed = true,
                        }
                    }
                    _ => {
                        self.invalid(
                            entry.span,
                            "omega0 is a function of time: write `omega0(t) = ...`",
                            "not a function",
                            None,
                        );
                        d.omega0_failed = true;
                    }
                }
                continue;
            }
            let Some(e) = self.setting(entry) else { continue };
            match key {
                "eps_omega" => match self.ranged(key, e) {
                    Some(v) => d.eps_omega = Some((v, e.span)),
                    None => d.eps_failed = true,
                },
                "kappa1" => {
                    d.kappa1 = self.ranged(key, e).and_then(|v| self.below_one(key, v, e.span)).unwrap_or(0.0)
                }
                "kappa2" => d.kappa2 = self.ranged(key, e).unwrap_or(0.0),
                "kappa3" => {
                    d.kappa3 = self.ranged(key, e).and_then(|v| self.below_one(key, v, e.span)).unwrap_or(0.0)
                }
                "weights" => d.weights = self.weights(e).and_then(|w| self.weight_ratio(w, e.span)),
                _ => {
                    d.s_start = self.number(e).unwrap_or(0.0);
                    d.s_start_span = Some(e.span);
                }
            }
        }
        d
    }

    pub(super) fn weights(&mut self, e: &Expr) -> Option<Weights> {
        match &e.kind {
            ExprKind::Name(id) if id.name == "identity" => Some(Weights::IDENTITY),
            ExprKind::Call { func, args } if func.name == "diag" => {
                if args.len() != 3 {
                    self.error(ErrorKind::Arity {
                        name: "diag".into(),
                        expected: "3 arguments (gx, gy, gtheta)".into(),
                        got: args.len(),
                        span: e.span.into(),
                    });
                    return None;
                }
                let v: Vec<Option<f64>> = args.iter().map(|a| self.non_negative("weights", a)).collect();
                let v: Vec<f64> = v.into_iter().collect::<Option<_>>()?;
                Some(Weights { gx: v[0], gy: v[1], gtheta: v[2] })
            }
            _ => {
                self.invalid(
                    e.span,
                    "`weights` must be `identity` or `diag(gx, gy, gtheta)`",
                    "not a weight",
                    None,
                );
                None
            }
        }
    }

    /// The global actuator limits and the safety radius with its value's span.
    pub(super) fn limits(&mut self, block: &Block) -> (Limits, Option<(f64, Span)>) {
        let mut l = Limits::default();
        let mut safety_radius = None;
        for entry in
            self.entries(&block.entries, "limits", &["v_max", "omega_max", "tau_max", "safety_radius"])
        {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            let v = self.ranged(key, e);
            match key {
                "v_max" => l.v_max = v,
                "omega_max" => l.omega_max = v,
                "tau_max" => l.tau_max = v,
                _ => safety_radius = v.map(|v| (v, e.span)),
            }
        }
        (l, safety_radius)
    }

    pub(super) fn simulate(&mut self, block: &Block) -> SimulateBlock {
        const KEYS: [&str; 9] =
            ["t_end", "output_step", "rtol", "atol", "method", "sample_period", "delay", "noise", "seed"];
        let mut s = SimulationSettings::default();
        let (mut period, mut delay, mut noise, mut seed) = (None, None, None, None);
        let (mut delay_span, mut delay_value, mut seed_value) = (None, None, None);
        let (mut period_value, mut noise_value) = (None, None);
        let mut spans = limits::SimulateSpans::default();
        for entry in self.entries(&block.entries, "simulate", &KEYS) {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            spans.record(key, e.span);
            match key {
                "t_end" => s.t_end = self.ranged(key, e).unwrap_or(s.t_end),
                "output_step" => s.output_step = self.positive_unscaled(key, e).unwrap_or(s.output_step),
                "rtol" => s.rtol = self.ranged(key, e).unwrap_or(s.rtol),
                "atol" => s.atol = self.ranged(key, e).unwrap_or(s.atol),
                "method" => {
                    let methods = ["auto", "explicit", "implicit"];
                    match &e.kind {
                        ExprKind::Name(id) if methods.contains(&id.name.as_str()) => {
                            s.method = match id.name.as_str() {
                                "auto" => Method::Auto,
                                "explicit" => Method::Explicit,
                                _ => Method::Implicit,
                            }
                        }
                        ExprKind::Name(id) => self.error(ErrorKind::Unknown {
                            what: "method".into(),
                            context: String::new(),
                            name: id.name.clone(),
                            span: id.span.into(),
                            help: suggest(&id.name, methods)
                                .or_else(|| Some("the methods are `auto`, `explicit` and `implicit`".into())),
                        }),
                        _ => self.invalid(
                            e.span,
                            "`method` must be `auto`, `explicit` or `implicit`",
                            "not a method",
                            None,
                        ),
                    }
                }
                "sample_period" => {
                    period_value = Some(e.span);
                    period = self.ranged(key, e);
                }
                "delay" => {
                    delay_span = Some(entry.key.span);
                    delay_value = Some(e.span);
                    delay = self.ranged(key, e);
                }
                "noise" => {
                    noise_value = Some(e.span);
                    if let Some(v) = self.numbers("noise", e, 2, "(sigma_xy, sigma_theta)") {
                        let a = self.check("noise", v[0], e.span, v[0] >= 0.0, "non-negative");
                        let b = self.check("noise", v[1], e.span, v[1] >= 0.0, "non-negative");
                        if let (Some(a), Some(b)) = (a, b) {
                            noise = Some((a, b));
                        }
                    }
                }
                _ => {
                    seed_value = Some(e.span);
                    seed = self.integer(key, e, 0);
                }
            }
        }
        let sampled = period.map(|period| SampledControl {
            period,
            delay: delay.unwrap_or(0.0),
            noise,
            seed: seed.unwrap_or(0),
        });
        self.simulate_limits(&mut s, sampled.as_ref(), &spans);
        if let (Some(span), None) = (delay_span, period) {
            if !self.errors.iter().any(|e| matches!(e, ErrorKind::OutOfRange { message, .. } if message.starts_with("sample_period"))) {
                self.invalid(
                    span,
                    "`delay` needs `sample_period`",
                    "delay without a sample period",
                    Some("add `sample_period = ...` to `simulate`".into()),
                );
            }
        }
        SimulateBlock {
            settings: s,
            sampled,
            delay: delay_value,
            seed: seed_value,
            sample_period: period_value,
            noise: noise_value,
        }
    }

    pub(super) fn verify(&mut self, block: &Block) -> (VerifySettings, Option<Span>) {
        let mut v = VerifySettings::default();
        let mut span = None;
        let known = ["samples", "seed", "s_range", "safety_samples"];
        let mut seen: HashMap<&str, Span> = HashMap::new();
        for entry in &block.entries {
            let key = entry.key.name.as_str();
            if !known.contains(&key) && !limits::TOLERANCE_NAMES.contains(&key) {
                // Any other key is a named tolerance, unless it looks like a typo.
                if let Some(help) = suggest(key, known) {
                    self.error(ErrorKind::Unknown {
                        what: "setting".into(),
                        context: " in `verify`".into(),
                        name: key.into(),
                        span: entry.key.span.into(),
                        help: Some(help),
                    });
                    continue;
                }
            }
            if let Some(&first) = seen.get(key) {
                self.error(ErrorKind::Duplicate {
                    what: "setting".into(),
                    name: key.into(),
                    span: entry.key.span.into(),
                    first: first.into(),
                });
                continue;
            }
            seen.insert(key, entry.key.span);
            let Some(e) = self.setting(entry) else { continue };
            match key {
                "samples" => {
                    v.samples =
                        self.integer(key, e, 1).and_then(|n| self.samples_cap(n, e.span)).unwrap_or(v.samples)
                }
                "seed" => v.seed = self.integer(key, e, 0).unwrap_or(v.seed),
                "safety_samples" => {
                    v.safety_samples = self
                        .integer(key, e, 0)
                        .and_then(|n| self.safety_samples_cap(n, e.span))
                        .unwrap_or(v.safety_samples)
                }
                "s_range" => {
                    v.s_range = self.range(key, e, false).and_then(|r| self.range_resolution(key, r, e.span));
                    span = Some(e.span);
                }
                _ => {
                    if let Some(x) = self.positive(key, e).and_then(|x| self.tolerance(key, x, e.span)) {
                        v.tolerances.insert(key.to_string(), x);
                    }
                }
            }
        }
        (v, span)
    }

    pub(super) fn tune(&mut self, block: &Block) -> TuneSettings {
        let mut t = TuneSettings::default();
        for entry in self.entries(&block.entries, "tune", &["k1", "k2", "eps_omega", "margin"]) {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            if key == "margin" {
                t.margin = self.ranged(key, e);
                continue;
            }
            let r = self.range(key, e, false).and_then(|(lo, hi)| {
                let what = format!("the lower end of `{key}`");
                self.check(&what, lo, e.span, lo > 0.0, "positive")?;
                self.scale(&what, lo, e.span)?;
                self.range_resolution(key, (lo, hi), e.span)
            });
            match key {
                "k1" => t.k1 = r,
                "k2" => t.k2 = r,
                _ => t.eps_omega = r,
            }
        }
        t
    }
}

impl Resolver {
    /// `plot { shape = (NAME, …) }` against the file's robots: each name must be a
    /// robot's, and a shape joins at least two.
    pub(super) fn plot(&mut self, block: Option<&Block>, robots: &[RobotDraft<'_>]) -> PlotSettings {
        let mut settings = PlotSettings::default();
        let Some(block) = block else { return settings };
        for entry in self.entries(&block.entries, "plot", &["shape"]) {
            let Some(e) = self.setting(entry) else { continue };
            settings.shape = self.shape(e, robots);
        }
        settings
    }

    fn shape(&mut self, e: &Expr, robots: &[RobotDraft<'_>]) -> Option<Vec<usize>> {
        let names: &[Expr] = match &e.kind {
            ExprKind::Tuple(items) => items,
            _ => std::slice::from_ref(e),
        };
        let known: Vec<&str> =
            robots.iter().filter_map(|r| r.name.as_ref()).map(|n| n.name.as_str()).collect();
        let mut order = Some(Vec::with_capacity(names.len()));
        for name in names {
            let ExprKind::Name(id) = &name.kind else {
                self.invalid(
                    name.span,
                    "`shape` lists robot names",
                    "not a robot name",
                    Some("write `shape = (r1, r2, r3)`".into()),
                );
                order = None;
                continue;
            };
            match known.iter().position(|k| *k == id.name) {
                Some(i) => order.iter_mut().for_each(|o| o.push(i)),
                None => {
                    self.error(ErrorKind::Unknown {
                        what: "robot".into(),
                        context: " in `plot { shape }`".into(),
                        name: id.name.clone(),
                        span: id.span.into(),
                        help: suggest(&id.name, known.iter().copied())
                            .or_else(|| Some(format!("the robots are {}", list(&known)))),
                    });
                    order = None;
                }
            }
        }
        if names.len() < 2 {
            self.invalid(
                e.span,
                "`shape` needs at least two robot names",
                "one name",
                Some("list the robots in the order to join them, e.g. `shape = (r1, r2, r3, r1)` (repeating the first closes the polygon)".into()),
            );
            return None;
        }
        order
    }
}
