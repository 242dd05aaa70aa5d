//! Robot paths evaluated together over intervals ([`IntervalPaths`]): one
//! instruction list for several robots' paths, so that what they share (a
//! formation's centre path, its tangent and their derivatives) runs once per box.
//!
//! Every member's answer is its own [`CompiledPath`](crate::CompiledPath)'s, bit for
//! bit and flag for flag, by construction. The joint code is compiled from the same
//! graph, so each node is computed by the same primitive from the same operand
//! values (the registers are SSA: none is overwritten). A member's flag is the first
//! failure among its own instructions in its own order, computed as
//! [`Code::eval_interval`] computes it, from the joint registers.

use std::collections::HashMap;

use formation_core::enclosure::{IntervalPaths, Singularity, Smoothness};
use formation_core::interval::Interval;
use formation_core::smoothness;

use crate::code::{Code, Op};
use crate::graph::{Const, Graph, Var};
use crate::interval_eval::op_smoothness;
use crate::scalar::Scalar;

/// Robots at most in one family: the joint code runs whole for a box any member
/// asks for, so a member whose search goes elsewhere pays for the others' part.
pub(crate) const MAX_MEMBERS: usize = 8;

/// One member of a [`PathFamily`].
#[derive(Clone, Debug)]
struct Member {
    /// Per group, the joint registers of `[x⁽ᵏ⁾, y⁽ᵏ⁾]`.
    outputs: Vec<[u32; 2]>,
    /// The constants the member adds at order 0 (peeled off its code).
    offset: [Option<Const>; 2],
    /// Its own instructions in its own order (its `Nop`s left out: they never
    /// fail), as joint instruction indices; a cosine the joint code computes in a
    /// `SinCos` is that `SinCos`, whose check is the cosine's.
    order: Vec<u32>,
    /// Per group g, how many of `order` are of groups `0..=g`.
    prefix: Vec<usize>,
}

/// Several robots' paths as one joint code ([`IntervalPaths`]).
#[derive(Clone, Debug)]
pub struct PathFamily {
    code: Code,
    members: Vec<Member>,
}

impl PathFamily {
    /// The family of the member codes `own` (each `[x⁽ᵏ⁾, y⁽ᵏ⁾]` per group, as a
    /// robot's path code) with their order-0 constants, compiled from `graph`.
    /// `None` unless every code has the same number of groups (at least one), each
    /// of two nodes.
    pub(crate) fn new(graph: &Graph, own: &[(&Code, [Option<Const>; 2])]) -> Option<PathFamily> {
        let groups = own.first()?.0.groups();
        let pairs = |c: &Code| c.groups() == groups && (0..groups).all(|g| c.group_nodes(g).len() == 2);
        if groups == 0 || !own.iter().all(|(c, _)| pairs(c)) {
            return None;
        }
        let joint_groups: Vec<Vec<_>> =
            (0..groups).map(|g| own.iter().flat_map(|(c, _)| c.group_nodes(g).to_vec()).collect()).collect();
        let code = Code::new(graph, Var::S, &joint_groups);
        let index: HashMap<_, usize> = code.ops_with_nodes().enumerate().map(|(i, (_, n))| (n, i)).collect();
        let mut members = Vec::with_capacity(own.len());
        for (k, (c, offset)) in own.iter().enumerate() {
            let outputs = (0..groups)
                .map(|g| {
                    let o = code.outputs(g);
                    [o[2 * k], o[2 * k + 1]]
                })
                .collect();
            let mut order = Vec::new();
            let mut prefix = Vec::with_capacity(groups);
            let mut at = 0;
            for (i, (op, node)) in c.ops_with_nodes().enumerate() {
                while at < groups && c.len_for(at) <= i {
                    prefix.push(order.len());
                    at += 1;
                }
                if op == Op::Nop {
                    continue;
                }
                let j = *index.get(&node)?;
                // The cosine half of a joint SinCos: check the SinCos, on the same operand.
                let j = if code.op(j) == Op::Nop { j.checked_sub(1)? } else { j };
                order.push(j as u32);
            }
            prefix.resize(groups, order.len());
            members.push(Member { outputs, offset: *offset, order, prefix });
        }
        Some(PathFamily { code, members })
    }

    /// Instructions of the joint code.
    pub fn len(&self) -> usize {
        self.code.len()
    }

    /// Whether the joint code has no instructions.
    pub fn is_empty(&self) -> bool {
        self.code.is_empty()
    }

    formation_core::wide_twin! {
        /// Runs the joint code's groups `0..=group` on `x` into `regs` (the interval
        /// interpreter of [`Code::eval_interval`], in the same two builds).
        fn run(&self, x: Interval, group: usize, regs: &mut [Interval]) = run_wide / run_body
    }

    #[inline(always)]
    fn run_body(&self, x: Interval, group: usize, regs: &mut [Interval]) {
        self.code.run_observed(x, group, regs, |_, _| {});
    }

    /// Member `member`'s flag on `x` for groups `0..=group` from the joint registers:
    /// [`Code::eval_interval`]'s rule on the member's own instructions in their
    /// order (the first failure of a primitive with a singular set, or, where a
    /// register is NaI, an earlier entire one that fails).
    fn flag(&self, member: &Member, x: Interval, group: usize, regs: &[Interval], nai: bool) -> Smoothness {
        let ops = &member.order[..member.prefix[group]];
        // The first failure among `ops` of the entire primitives or of the others.
        let first_of = |ops: &[u32], entire: bool| {
            ops.iter()
                .enumerate()
                .map(|(at, &j)| (at, self.code.op(j as usize)))
                .filter(|(_, op)| op.is_entire() == entire)
                .map(|(at, op)| (at, op_smoothness(op, regs)))
                .find(|(_, f)| !f.is_smooth())
        };
        let mut first = first_of(ops, false);
        if nai {
            let end = first.map_or(ops.len(), |(k, _)| k);
            first = first_of(&ops[..end], true).or(first);
        }
        first.map_or(Smoothness::Smooth, |(_, f)| f).and(smoothness::entire(&[x]))
    }
}

impl IntervalPaths for PathFamily {
    fn members(&self) -> usize {
        self.members.len()
    }

    fn eval_interval_all(&self, s: Interval, m: usize, out: &mut [[Interval; 2]], flags: &mut [Smoothness]) {
        let n = self.members.len();
        assert!(
            out.len() == n * m && flags.len() == n,
            "{} entries and {} flags for {n} × {m}",
            out.len(),
            flags.len()
        );
        if m == 0 {
            flags.fill(Smoothness::Smooth);
            return;
        }
        // As `CompiledPath::eval_interval`: orders beyond the compiled ones are NaI.
        let group = (m - 1).min(self.code.groups() - 1);
        let mut regs = vec![s; self.code.registers_for(group)];
        self.run(s, group, &mut regs);
        let nai = regs.iter().any(|r| r.is_nai());
        for ((member, entries), flag) in
            self.members.iter().zip(out.chunks_exact_mut(m)).zip(flags.iter_mut())
        {
            for (g, e) in entries.iter_mut().enumerate() {
                *e = match member.outputs.get(g).filter(|_| g <= group) {
                    Some(&[x, y]) => [regs[x as usize], regs[y as usize]],
                    None => [Interval::NAI; 2],
                };
            }
            // The same operation, operand order aside, as the `c + base` node peeled off.
            for (v, c) in entries[0].iter_mut().zip(&member.offset) {
                if let Some(c) = c {
                    *v = Interval::from_const(c) + *v;
                }
            }
            *flag = self.flag(member, s, group, &regs, nai);
            if group + 1 < m {
                *flag = flag.and(Smoothness::NotSmooth(Singularity::Undefined));
            }
        }
    }
}
