//! The last step: the checked drafts assembled into a [`Compiled`] file, its
//! scenario validated once by core.

use std::sync::Arc;

use formation_core::dynamic_loop::RobotDynamics;
use formation_core::scenario::{Controller, ScenarioSpec};
use formation_core::{ActuatorLimits, Formation, KinematicGains, Robot, SyncLaw, Weights};

use crate::code::Code;
use crate::compiled::{
    Compiled, GainSpans, PlotSettings, RobotSpans, SourceInfo, SymbolicPath, SymbolicScalar,
};
use crate::errors::{Diagnostic, ErrorKind, Source};
use crate::program::{CompiledPath, CompiledScalar, PathNodes, Program};

use super::blocks::SyncDraft;
use super::items::Items;
use super::Resolver;

/// What the checks and derivatives produced, for [`Resolver::assemble`].
pub(super) struct Checked {
    /// Per robot: its kinematic gains.
    pub(super) gains: Vec<KinematicGains>,
    /// Per robot: its start parameter.
    pub(super) starts: Vec<f64>,
    /// Per robot, under `controller dynamic`: its dynamics.
    pub(super) dynamics: Option<Vec<RobotDynamics>>,
    /// Per robot: the nodes of its derivatives.
    pub(super) robot_paths: Vec<SymbolicPath>,
    /// ω₀ and its derivatives.
    pub(super) omega0: SymbolicScalar,
    /// The instruction list of ω₀ and its derivatives.
    pub(super) omega0_code: Code,
    /// Warnings so far.
    pub(super) warnings: Vec<Diagnostic>,
    /// `plot { ... }`.
    pub(super) plot: PlotSettings,
}

impl Resolver {
    /// The [`Compiled`] file: the graph becomes the shared [`Program`], each robot a
    /// [`Robot`] whose limits are its own or the global ones, and the scenario is
    /// validated by [`formation_core::Scenario::new`] (a refusal is an internal error
    /// at the formation's name).
    pub(super) fn assemble(
        &mut self,
        items: Items<'_>,
        sync: SyncDraft,
        c: Checked,
        source: &Source,
    ) -> Result<Compiled, ErrorKind> {
        let path_nodes: Vec<PathNodes> = c
            .robot_paths
            .iter()
            .map(|p| PathNodes {
                x: p.x.to_vec(),
                y: p.y.to_vec(),
                body: self.body_frames.get(&(p.x[0], p.y[0])).copied(),
            })
            .collect();
        let graph = std::mem::take(&mut self.graph);
        let program = Arc::new(Program::new(graph, &path_nodes, c.omega0_code));
        let omega0_fn = Arc::new(CompiledScalar::new(program.clone()));
        let limits = items.limits;
        let mut formation_robots = Vec::new();
        let mut spans = Vec::new();
        let mut start_boxes = Vec::new();
        for (i, d) in items.robots.iter().enumerate() {
            let name = d.name.clone().expect("robot name");
            let own = d.limits;
            formation_robots.push(Robot {
                name: name.name.clone(),
                path: Arc::new(CompiledPath::new(program.clone(), i)),
                start: d.start.expect("checked"),
                s_start: c.starts[i],
                gains: c.gains[i],
                limits: ActuatorLimits {
                    v_max: own.v_max.or(limits.v_max),
                    omega_max: own.omega_max.or(limits.omega_max),
                    tau_max: own.tau_max.or(limits.tau_max),
                },
            });
            spans.push(RobotSpans {
                name: name.span,
                path: d.path_span.unwrap_or(name.span),
                start: d.start_span.unwrap_or(name.span),
                gains: d.gain_spans(),
            });
            start_boxes.push(d.start_box);
        }
        let controller_gains = items.controller.as_ref().map_or_else(GainSpans::default, |c| GainSpans {
            k1: c.gains.get("k1").map(|g| g.1),
            k2: c.gains.get("k2").map(|g| g.1),
            k1_matrix: c.dynamic.as_ref().and_then(|d| d.k1_span()),
        });
        let (eps_omega, eps_span) = sync.eps_omega.expect("checked");
        let (_, omega0_span) = sync.omega0.expect("checked");
        let (name, formation_span) = items.formation.expect("checked");
        let formation = Formation {
            name,
            robots: formation_robots,
            sync: SyncLaw {
                eps_omega,
                omega0: omega0_fn,
                kappa1: sync.kappa1,
                kappa2: sync.kappa2,
                kappa3: sync.kappa3,
                weights: sync.weights.unwrap_or(Weights::IDENTITY),
                s0_start: sync.s_start,
            },
            // With a filter, the reported radius defaults to the filter's.
            safety_radius: items
                .safety_radius
                .map(|(r, _)| r)
                .or_else(|| items.safety.as_ref().and_then(|s| s.radius())),
        };
        let spec = ScenarioSpec {
            formation,
            controller: c.dynamics.map_or(Controller::Kinematic, Controller::Dynamic),
            sampled: items.simulate.sampled,
            simulation: items.simulate.settings,
            verify: items.verify,
            tune: items.tune,
            start_boxes,
            safety: items.safety.and_then(|s| s.spec),
        };
        Ok(Compiled {
            scenario: crate::scenario::validated(spec, formation_span)?,
            limits,
            program,
            robot_paths: c.robot_paths,
            omega0: c.omega0,
            warnings: c.warnings,
            plot: c.plot,
            source: SourceInfo {
                file_name: source.name().to_string(),
                source: source.clone(),
                formation: formation_span,
                robots: spans,
                controller: items.controller.map(|c| c.span),
                controller_gains,
                sync: sync.span,
                eps_omega: eps_span,
                omega0: omega0_span,
                s_range: items.s_range_span,
                delay: items.simulate.delay,
                seed: items.simulate.seed,
            },
        })
    }
}
