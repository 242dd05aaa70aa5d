//! A compiled `.formation` file as a verify [`Problem`]: the language's interval
//! evaluation of its instruction lists (constants enclosed) plugged in as the path
//! and ω₀ enclosures.

use std::sync::Arc;

use formation_core::interval::Interval;
use formation_dsl::{Compiled, Program};

use crate::problem::{IntervalFunction, IntervalPath, Problem, Singularity, Smoothness};

/// Robot `robot`'s compiled path, evaluated over intervals.
#[derive(Debug)]
struct CompiledIntervalPath {
    program: Arc<Program>,
    robot: usize,
}

impl IntervalPath for CompiledIntervalPath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let Some(order) = out.len().checked_sub(1) else {
            return Smoothness::Smooth;
        };
        // The language's flag: every instruction of orders 0..=order analytic on its operands.
        let (v, flag) = self.program.eval_interval_checked(self.robot, s, order);
        for (o, x) in out.iter_mut().zip(v.iter().chain(std::iter::repeat(&[Interval::NAI; 2]))) {
            *o = *x;
        }
        // Orders beyond the compiled ones are NaI, never derivatives.
        if v.len() < out.len() {
            return flag.and(Smoothness::NotSmooth(Singularity::Undefined));
        }
        flag
    }
}

/// The compiled ω₀(t), evaluated over intervals.
#[derive(Debug)]
struct CompiledOmega0 {
    program: Arc<Program>,
}

impl IntervalFunction for CompiledOmega0 {
    fn eval_interval(&self, t: Interval) -> Interval {
        self.program.eval_omega0_interval(t, 0).first().copied().unwrap_or(Interval::NAI)
    }

    fn eval_derivative_interval(&self, t: Interval, order: usize) -> Option<(Interval, Smoothness)> {
        if order > formation_dsl::OMEGA0_ORDER {
            return None;
        }
        let (v, flag) = self.program.eval_omega0_interval_checked(t, order);
        v.get(order).map(|&e| (e, flag))
    }
}

impl Problem {
    /// The problem of a compiled file: its formation (with the `limits { safety_radius }`),
    /// `simulate` and `verify` settings, and interval enclosures of every path and of ω₀.
    pub fn from_compiled(c: &Compiled) -> Problem {
        let mut formation = c.formation.clone();
        formation.safety_radius = formation.safety_radius.or(c.limits.safety_radius);
        let paths: Vec<Arc<dyn IntervalPath>> = (0..formation.robots.len())
            .map(|robot| {
                Arc::new(CompiledIntervalPath { program: c.program.clone(), robot }) as Arc<dyn IntervalPath>
            })
            .collect();
        let omega0 = Arc::new(CompiledOmega0 { program: c.program.clone() });
        let mut p = Problem::new(formation, c.simulate).with_intervals(paths, omega0);
        p.settings = c.verify.clone();
        // The dynamic controller of the file, if any (issue 4).
        p.dynamics = c.dynamics.clone();
        // The certificates' inputs (issue 8).
        p.start_boxes = c.start_boxes.clone();
        p.tune = c.tune;
        p
    }
}
