//! The compiled paths' and ω₀'s interval enclosures (core's [`IntervalPath`] and
//! [`IntervalFunction`]): the interval evaluation of their instruction lists
//! ([`crate::interval_eval`], constants enclosed), with the smoothness flag of
//! every instruction of the orders asked for.

use std::sync::Arc;

use formation_core::enclosure::{IntervalFunction, IntervalPath, IntervalPaths, Singularity, Smoothness};
use formation_core::interval::Interval;

use crate::compile::OMEGA0_ORDER;
use crate::program::{CompiledPath, CompiledScalar};

impl IntervalPath for CompiledPath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let Some(order) = out.len().checked_sub(1) else {
            return Smoothness::Smooth;
        };
        // The language's flag: every instruction of orders 0..=order analytic on its operands.
        let (v, flag) = self.program().eval_interval_checked(self.robot(), s, order);
        for (o, x) in out.iter_mut().zip(v.iter().chain(std::iter::repeat(&[Interval::NAI; 2]))) {
            *o = *x;
        }
        // Orders beyond the compiled ones are NaI, never derivatives.
        if v.len() < out.len() {
            return flag.and(Smoothness::NotSmooth(Singularity::Undefined));
        }
        flag
    }

    /// The orders are prefixes of one instruction list in SSA form (no register is
    /// overwritten), so the registers of orders `0..=k` hold the same bits whatever
    /// the order asked for; the flag of fewer orders checks a subset of the
    /// instructions (and the missing-orders case only adds `NotSmooth`).
    fn orders_nest(&self) -> bool {
        true
    }

    /// The robots' family ([`Program::family`](crate::Program::family)): its members'
    /// answers are their own paths', bit for bit.
    fn family(&self) -> Option<(Arc<dyn IntervalPaths>, usize)> {
        let (f, k) = self.program().family(self.robot())?;
        Some((f as Arc<dyn IntervalPaths>, k))
    }
}

impl IntervalFunction for CompiledScalar {
    fn eval_interval(&self, t: Interval) -> Interval {
        self.program().eval_omega0_interval(t, 0).first().copied().unwrap_or(Interval::NAI)
    }

    fn eval_derivative_interval(&self, t: Interval, order: usize) -> Option<(Interval, Smoothness)> {
        if order > OMEGA0_ORDER {
            return None;
        }
        let (v, flag) = self.program().eval_omega0_interval_checked(t, order);
        v.get(order).map(|&e| (e, flag))
    }

    fn cost(&self) -> usize {
        self.program().omega0_code().len_for(0)
    }
}
