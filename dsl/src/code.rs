//! Flat instruction lists over a register file, evaluated in one pass.
//!
//! A [`Code`] holds the nodes needed by a list of output groups (for a path: the
//! group of order k is `x⁽ᵏ⁾, y⁽ᵏ⁾`), sorted so that the nodes needed by groups
//! `0..=k` form a prefix: evaluating up to order k runs exactly that prefix. Each
//! instruction writes the register with its own index (SSA), so common
//! subexpressions are computed once.
//!
//! The f64 hot path ([`Code::with_f64`], [`crate::CompiledPath`]) runs a second lowering of
//! the same list, `Fast`: constants become immediates (no register loads), the
//! register file is a fixed-size array indexed by masked indices (no bounds checks),
//! and a product used once is fused into the sum that consumes it. Every fast
//! instruction rounds exactly like the generic ones it replaces, so both give the
//! same f64 bits; intervals always run the generic list.

use std::cell::RefCell;
use std::collections::HashMap;

use crate::graph::{Const, Func, Graph, Node, NodeId, Var};
use crate::scalar::Scalar;

/// One instruction of the generic list (operands are register indices).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Powi(u32, i32),
    Pow(u32, u32),
    Sin(u32),
    Cos(u32),
    Tan(u32),
    Asin(u32),
    Acos(u32),
    Atan(u32),
    Sinh(u32),
    Cosh(u32),
    Tanh(u32),
    Exp(u32),
    Ln(u32),
    Sqrt(u32),
    Atan2(u32, u32),
    /// sin and cos of one argument: writes this register and the next.
    SinCos(u32),
    /// The second register of a `SinCos`.
    Nop,
}

#[inline(always)]
fn step<S: Scalar>(op: Op, r: impl Fn(u32) -> S) -> S {
    match op {
        Op::Add(a, b) => r(a) + r(b),
        Op::Sub(a, b) => r(a) - r(b),
        Op::Mul(a, b) => r(a) * r(b),
        Op::Div(a, b) => r(a) / r(b),
        Op::Neg(a) => -r(a),
        Op::Powi(a, k) => r(a).powi(k),
        Op::Pow(a, b) => r(a).powf(r(b)),
        Op::Sin(a) => r(a).sin(),
        Op::Cos(a) => r(a).cos(),
        Op::Tan(a) => r(a).tan(),
        Op::Asin(a) => r(a).asin(),
        Op::Acos(a) => r(a).acos(),
        Op::Atan(a) => r(a).atan(),
        Op::Sinh(a) => r(a).sinh(),
        Op::Cosh(a) => r(a).cosh(),
        Op::Tanh(a) => r(a).tanh(),
        Op::Exp(a) => r(a).exp(),
        Op::Ln(a) => r(a).ln(),
        Op::Sqrt(a) => r(a).sqrt(),
        Op::Atan2(y, x) => r(y).atan2(r(x)),
        Op::SinCos(_) | Op::Nop => unreachable!("handled by the loops"),
    }
}

/// A compiled instruction list with output groups.
///
/// Register layout: `0` is the input, `1 ..= consts` the constants (loaded
/// before the instructions run, so no instruction is spent on them), then one
/// register per instruction.
#[derive(Clone, Debug)]
pub struct Code {
    ops: Vec<Op>,
    consts: Vec<Const>,
    /// `prefix[k]`: instructions to run for groups `0..=k`.
    prefix: Vec<usize>,
    /// Output registers of each group.
    outputs: Vec<Vec<u32>>,
    /// The groups' nodes, as compiled.
    group_nodes: Vec<Vec<NodeId>>,
    /// Per instruction, the node it computes (a `SinCos` its sine, the `Nop` after it
    /// the cosine).
    nodes: Vec<NodeId>,
    input: Var,
    /// The f64 lowering.
    fast: Fast,
}

impl Code {
    /// Compiles `groups` of nodes of `graph`, all functions of the variable `input`
    /// (other variables evaluate as the input too; callers resolve that before).
    pub fn new(graph: &Graph, input: Var, groups: &[Vec<NodeId>]) -> Code {
        let all: Vec<NodeId> = groups.iter().flatten().copied().collect();
        let mut reg: HashMap<NodeId, u32> = HashMap::new();
        let mut consts = Vec::new();
        for id in graph.reachable(&all) {
            match *graph.node(id) {
                Node::Const(c) => {
                    consts.push(c);
                    reg.insert(id, consts.len() as u32);
                }
                Node::Var(_) => {
                    reg.insert(id, 0);
                }
                _ => {}
            }
        }
        let base = 1 + consts.len() as u32;
        let wanted: std::collections::HashSet<NodeId> = graph.reachable(&all).into_iter().collect();
        let mut ops = Vec::new();
        let mut prefix = Vec::new();
        let mut outputs = Vec::new();
        let mut nodes = Vec::new();
        for group in groups {
            let mut needed = graph.reachable(group);
            needed.retain(|id| !reg.contains_key(id));
            for id in needed {
                if reg.contains_key(&id) {
                    continue; // the cosine (or sine) half of a SinCos already emitted
                }
                // sin(a) and cos(a) both needed: one SinCos instruction.
                if let Node::Call(f @ (Func::Sin | Func::Cos), a) = *graph.node(id) {
                    let other = if f == Func::Sin { Func::Cos } else { Func::Sin };
                    if let Some(partner) = graph.find(&Node::Call(other, a)).filter(|p| wanted.contains(p)) {
                        let (sin, cos) = if f == Func::Sin { (id, partner) } else { (partner, id) };
                        reg.insert(sin, base + ops.len() as u32);
                        reg.insert(cos, base + ops.len() as u32 + 1);
                        ops.push(Op::SinCos(reg[&a]));
                        ops.push(Op::Nop);
                        nodes.extend([sin, cos]);
                        continue;
                    }
                }
                let r = |x: NodeId| reg[&x];
                let op = match *graph.node(id) {
                    Node::Const(_) | Node::Var(_) => unreachable!("loaded before the instructions"),
                    Node::Add(a, b) => Op::Add(r(a), r(b)),
                    Node::Sub(a, b) => Op::Sub(r(a), r(b)),
                    Node::Mul(a, b) => Op::Mul(r(a), r(b)),
                    Node::Div(a, b) => Op::Div(r(a), r(b)),
                    Node::Neg(a) => Op::Neg(r(a)),
                    Node::Powi(a, n) => Op::Powi(r(a), n),
                    Node::Pow(a, b) => Op::Pow(r(a), r(b)),
                    Node::Atan2(y, x) => Op::Atan2(r(y), r(x)),
                    Node::Call(f, a) => {
                        let a = r(a);
                        match f {
                            Func::Sin => Op::Sin(a),
                            Func::Cos => Op::Cos(a),
                            Func::Tan => Op::Tan(a),
                            Func::Asin => Op::Asin(a),
                            Func::Acos => Op::Acos(a),
                            Func::Atan => Op::Atan(a),
                            Func::Sinh => Op::Sinh(a),
                            Func::Cosh => Op::Cosh(a),
                            Func::Tanh => Op::Tanh(a),
                            Func::Exp => Op::Exp(a),
                            Func::Ln => Op::Ln(a),
                            Func::Sqrt => Op::Sqrt(a),
                        }
                    }
                };
                reg.insert(id, base + ops.len() as u32);
                ops.push(op);
                nodes.push(id);
            }
            prefix.push(ops.len());
            outputs.push(group.iter().map(|id| reg[id]).collect());
        }
        let const_values: Vec<f64> = consts.iter().map(|c| c.value).collect();
        let fast = Fast::lower(&ops, &const_values, &prefix, &outputs);
        Code { ops, consts, prefix, outputs, group_nodes: groups.to_vec(), nodes, input, fast }
    }

    /// The variable this code is a function of.
    pub fn input(&self) -> Var {
        self.input
    }

    /// Number of output groups.
    pub fn groups(&self) -> usize {
        self.prefix.len()
    }

    /// Number of instructions run for groups `0..=group`.
    pub fn len_for(&self, group: usize) -> usize {
        self.prefix[group]
    }

    /// The instructions run for groups `0..=group`, in order.
    pub(crate) fn ops_for(&self, group: usize) -> &[Op] {
        &self.ops[..self.prefix[group]]
    }

    /// Number of registers used by groups `0..=group`.
    pub fn registers_for(&self, group: usize) -> usize {
        1 + self.consts.len() + self.prefix[group]
    }

    /// Total number of instructions.
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// True if there are no instructions (every output is a constant or the input).
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// The output registers of a group.
    pub fn outputs(&self, group: usize) -> &[u32] {
        &self.outputs[group]
    }

    /// The nodes of a group, as compiled.
    pub(crate) fn group_nodes(&self, group: usize) -> &[NodeId] {
        &self.group_nodes[group]
    }

    /// The instructions in order with the node each computes (a `SinCos` its sine,
    /// the `Nop` after it the cosine).
    pub(crate) fn ops_with_nodes(&self) -> impl Iterator<Item = (Op, NodeId)> + '_ {
        self.ops.iter().copied().zip(self.nodes.iter().copied())
    }

    /// Instruction `i`.
    pub(crate) fn op(&self, i: usize) -> Op {
        self.ops[i]
    }

    /// Runs the instructions for groups `0..=group` with input `x`, writing
    /// registers `regs[..self.registers_for(group)]` (which must be that long).
    pub fn run<S: Scalar>(&self, x: S, group: usize, regs: &mut [S]) {
        self.run_observed(x, group, regs, |_, _| {})
    }

    /// [`Code::run`], calling `observe(op, regs)` before each instruction with the
    /// registers written so far (its operands among them): how interval evaluation
    /// checks that every primitive it runs is smooth on its arguments
    /// ([`crate::interval_eval`]). Every instruction of groups `0..=group` is
    /// observed, including those of lower orders that a derivative no longer reads.
    /// Always inlined, so that the wide build of interval evaluation holds the loop.
    #[inline(always)]
    pub(crate) fn run_observed<S: Scalar>(
        &self,
        x: S,
        group: usize,
        regs: &mut [S],
        mut observe: impl FnMut(Op, &[S]),
    ) {
        let base = 1 + self.consts.len();
        let n = self.prefix[group];
        let regs = &mut regs[..base + n];
        regs[0] = x;
        for (r, c) in regs[1..base].iter_mut().zip(&self.consts) {
            *r = S::from_const(c);
        }
        for (i, &op) in self.ops[..n].iter().enumerate() {
            observe(op, regs);
            match op {
                Op::SinCos(a) => {
                    let (sn, cs) = regs[a as usize].sin_cos();
                    regs[base + i] = sn;
                    regs[base + i + 1] = cs;
                }
                Op::Nop => {}
                _ => regs[base + i] = step(op, |a| regs[a as usize]),
            }
        }
    }

    /// Evaluates groups `0..=group` at `x` and returns their outputs (allocates:
    /// for interval evaluation and tests; the f64 hot path is [`Code::with_f64`]).
    pub fn eval<S: Scalar>(&self, x: S, group: usize) -> Vec<Vec<S>> {
        let mut regs = vec![x; self.registers_for(group)];
        self.run(x, group, &mut regs);
        (0..=group).map(|g| self.outputs[g].iter().map(|&r| regs[r as usize]).collect()).collect()
    }

    /// Runs groups `0..=group` at `x` in f64 without allocating, then hands the
    /// outputs to `f`.
    #[inline]
    pub fn with_f64<R>(&self, x: f64, group: usize, f: impl FnOnce(&Outputs<'_>) -> R) -> R {
        let fast = &self.fast;
        fast.run(x, group, |regs| f(&Outputs { regs, fast }))
    }

    /// Number of f64 instructions ([`Code::with_f64`]) run for groups `0..=group`.
    pub fn fast_len_for(&self, group: usize) -> usize {
        self.fast.prefix[group]
    }

    /// `[out[2k], out[2k + 1]]` = the two outputs of group k, `k = 0 .. out.len()`,
    /// in f64: the evaluation of a path.
    #[inline(always)]
    pub fn eval_pairs(&self, x: f64, out: &mut [nalgebra::Vector2<f64>]) {
        let Some(group) = out.len().checked_sub(1) else {
            return;
        };
        let fast = &self.fast;
        // Panics (out of bounds) if `out` asks for more groups than there are.
        let pairs = &fast.outputs[..2 * out.len()];
        fast.run(x, group, |regs| {
            for (o, p) in out.iter_mut().zip(pairs.chunks_exact(2)) {
                *o = nalgebra::Vector2::new(p[0].read(regs), p[1].read(regs));
            }
        })
    }
}

/// The outputs of one f64 run of a [`Code`].
pub struct Outputs<'a> {
    regs: &'a [f64],
    fast: &'a Fast,
}

impl Outputs<'_> {
    /// Output `j` of group `group`.
    #[inline]
    pub fn get(&self, group: usize, j: usize) -> f64 {
        self.fast.outputs[self.fast.out_start[group] + j].read(self.regs)
    }
}

/// One f64 instruction; it writes register `1 + its index` (register 0 is the input).
#[derive(Clone, Copy, Debug)]
enum F {
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    /// `a + c`; also `a − c` as `a + (−c)`, which rounds the same.
    AddC(u32, f64),
    /// `c − a`.
    CSub(f64, u32),
    /// `c · a`.
    MulC(u32, f64),
    /// `a / c`.
    DivC(u32, f64),
    /// `c / a`.
    CDiv(f64, u32),
    /// `a · b + c`, two roundings like the `Mul` and `Add` it replaces.
    MulAdd(u32, u32, u32),
    /// `a · b − c`.
    MulSub(u32, u32, u32),
    /// `c − a · b`, as `(c, a, b)`.
    SubMul(u32, u32, u32),
    /// `a²` (what `powi(a, 2)` computes).
    Sq(u32),
    Powi(u32, i32),
    Sqrt(u32),
    /// sin a here and cos a in register `c` (one of those after the instructions').
    SinCos(u32, u32),
    Call(u32, fn(f64) -> f64),
    Call2(u32, u32, fn(f64, f64) -> f64),
    /// A constant output.
    Load(f64),
}

impl F {
    /// Applies `f` to every register the instruction reads or writes explicitly.
    fn for_each_reg(&mut self, mut f: impl FnMut(&mut u32)) {
        match self {
            F::Add(a, b)
            | F::Sub(a, b)
            | F::Mul(a, b)
            | F::Div(a, b)
            | F::SinCos(a, b)
            | F::Call2(a, b, _) => {
                f(a);
                f(b)
            }
            F::MulAdd(a, b, c) | F::MulSub(a, b, c) | F::SubMul(a, b, c) => {
                f(a);
                f(b);
                f(c)
            }
            F::Neg(a)
            | F::AddC(a, _)
            | F::CSub(_, a)
            | F::MulC(a, _)
            | F::DivC(a, _)
            | F::CDiv(_, a)
            | F::Sq(a)
            | F::Powi(a, _)
            | F::Sqrt(a)
            | F::Call(a, _) => f(a),
            F::Load(_) => {}
        }
    }
}

/// Where a value of the generic list lives in the f64 lowering.
#[derive(Clone, Copy)]
enum Val {
    Reg(u32),
    Const(f64),
    /// A product used once, not yet emitted: fused into its consumer if possible.
    Prod(u32, u32),
    /// `r · m + a`, only an output, not yet emitted: computed when the output is read.
    Affine(u32, f64, f64),
}

/// An output: `regs[reg] · m + a`. A plain register is `m = 1, a = −0.0` (exact);
/// a product by a constant, a sum with one or a negation whose only use is this
/// output is folded in, with the same rounding, so it costs no instruction.
#[derive(Clone, Copy, Debug)]
struct Out {
    reg: u32,
    m: f64,
    a: f64,
}

impl Out {
    /// `regs.len()` is a power of two ([`Fast::run`]), so the masked index needs no
    /// bounds check.
    #[inline(always)]
    fn read(self, regs: &[f64]) -> f64 {
        regs[self.reg as usize & (regs.len() - 1)] * self.m + self.a
    }
}

/// Placeholder for the zero register (after the instructions' and the cosines'),
/// patched at the end; placeholders of cosine registers count down from it.
const ZERO: u32 = u32::MAX;

/// Placeholders from here up are patched once the instruction count is known.
const PATCHED: u32 = u32::MAX / 2;

/// The f64 lowering of a [`Code`]: same groups and prefixes, its own registers.
#[derive(Clone, Debug)]
struct Fast {
    ops: Vec<F>,
    /// `prefix[k]`: instructions to run for groups `0..=k`.
    prefix: Vec<usize>,
    /// Outputs of every group, flattened; group k starts at `out_start[k]`.
    outputs: Vec<Out>,
    out_start: Vec<usize>,
    /// Registers of a run: the input, one per instruction, one per `SinCos` and a
    /// zero register.
    registers: usize,
    cosines: u32,
    /// Set when the code has the shape of [`Trig`]; `outputs` then index its registers.
    trig: Option<Trig>,
}

/// The common shape of lines, sinusoids and circles, run without the interpreter:
/// at most two `sin_cos` of arguments `c·s + d`, every output `r·m + a` of a
/// register of `[s, arg₁, sin₁, cos₁, arg₂, sin₂, cos₂, 0]`. Same roundings as the
/// instructions it replaces (`c·s` then `+ d`; `d = −0.0` when there is none).
#[derive(Clone, Copy, Debug)]
struct Trig {
    count: usize,
    args: [(f64, f64); 2],
}

impl Trig {
    const ZERO: u32 = 7;

    /// Detects the shape in lowered, patched `ops` and remaps `outputs` to its registers.
    fn detect(ops: &[F], outputs: &mut [Out], zero: u32) -> Option<Trig> {
        // The input itself is `1·s + (−0.0)`, exactly s.
        let mut affine: HashMap<u32, (f64, f64)> = HashMap::from([(0, (1.0, -0.0))]);
        let mut map: HashMap<u32, u32> = HashMap::from([(0, 0), (zero, Trig::ZERO)]);
        let mut trig = Trig { count: 0, args: [(0.0, 0.0); 2] };
        for (i, &op) in ops.iter().enumerate() {
            let dst = i as u32 + 1;
            match op {
                F::MulC(0, c) => {
                    affine.insert(dst, (c, -0.0));
                }
                F::AddC(0, d) => {
                    affine.insert(dst, (1.0, d));
                }
                F::AddC(r, d) => match affine.get(&r) {
                    Some(&(c, z)) if z.to_bits() == (-0.0f64).to_bits() => {
                        affine.insert(dst, (c, d));
                    }
                    _ => return None,
                },
                F::SinCos(a, cos) => {
                    let &arg = affine.get(&a)?;
                    if trig.count == 2 || map.contains_key(&a) {
                        return None;
                    }
                    let base = 1 + 3 * trig.count as u32;
                    map.insert(a, base);
                    map.insert(dst, base + 1);
                    map.insert(cos, base + 2);
                    trig.args[trig.count] = arg;
                    trig.count += 1;
                }
                _ => return None,
            }
        }
        let remapped: Option<Vec<u32>> = outputs.iter().map(|o| map.get(&o.reg).copied()).collect();
        for (o, r) in outputs.iter_mut().zip(remapped?) {
            o.reg = r;
        }
        Some(trig)
    }
}

impl Fast {
    fn lower(ops: &[Op], consts: &[f64], prefix: &[usize], outputs: &[Vec<u32>]) -> Fast {
        let base = 1 + consts.len();
        // Uses of each generic register (outputs count as uses that forbid fusion).
        let mut uses = vec![0u32; base + ops.len()];
        let mut is_output = vec![false; base + ops.len()];
        for &op in ops {
            let (a, b) = operands(op);
            for r in a.into_iter().chain(b) {
                uses[r as usize] += 1;
            }
        }
        for &r in outputs.iter().flatten() {
            is_output[r as usize] = true;
        }
        let mut val: Vec<Val> = Vec::with_capacity(base + ops.len());
        val.push(Val::Reg(0));
        val.extend(consts.iter().map(|&c| Val::Const(c)));
        let mut fast = Fast {
            ops: Vec::new(),
            prefix: Vec::new(),
            outputs: Vec::new(),
            out_start: Vec::new(),
            registers: 0,
            cosines: 0,
            trig: None,
        };
        let mut start = 0;
        for (group, &end) in prefix.iter().enumerate() {
            #[allow(clippy::needless_range_loop)] // `i` also numbers the registers
            for i in start..end {
                let r = base + i;
                if val.len() > r {
                    continue; // the cosine half of a SinCos
                }
                let v = match ops[i] {
                    Op::SinCos(a) => {
                        let a = fast.reg(val[a as usize]);
                        let cos = ZERO - 1 - fast.cosines;
                        fast.cosines += 1;
                        let sin = fast.push(F::SinCos(a, cos));
                        val.push(Val::Reg(sin));
                        Val::Reg(cos)
                    }
                    Op::Nop => unreachable!("follows a SinCos"),
                    Op::Mul(a, b)
                        if uses[r] == 1
                            && !is_output[r]
                            && matches!((val[a as usize], val[b as usize]), (Val::Reg(_), Val::Reg(_))) =>
                    {
                        let (Val::Reg(a), Val::Reg(b)) = (val[a as usize], val[b as usize]) else {
                            unreachable!("matched above")
                        };
                        Val::Prod(a, b)
                    }
                    // A product by a constant used once: kept pending, so that a sum
                    // with a constant consuming it becomes one `r·m + a` output.
                    Op::Mul(..) if uses[r] == 1 && !is_output[r] && affine(ops[i], &val).is_some() => {
                        affine(ops[i], &val).expect("checked")
                    }
                    op if uses[r] == 0 => affine(op, &val).unwrap_or_else(|| fast.emit(op, &val)),
                    op => fast.emit(op, &val),
                };
                val.push(v);
            }
            start = end;
            for &o in &outputs[group] {
                let out = match val[o as usize] {
                    Val::Const(c) => Out { reg: ZERO, m: 1.0, a: c },
                    Val::Affine(reg, m, a) => Out { reg, m, a },
                    v => Out { reg: fast.reg(v), m: 1.0, a: -0.0 },
                };
                fast.outputs.push(out);
            }
            fast.prefix.push(fast.ops.len());
            fast.out_start.push(fast.outputs.len() - outputs[group].len());
        }
        // Cosines after the instructions' registers, then the zero register.
        let first_cos = fast.ops.len() as u32 + 1;
        let zero = first_cos + fast.cosines;
        let patch = |r: &mut u32| {
            if *r == ZERO {
                *r = zero;
            } else if *r >= PATCHED {
                *r = first_cos + (ZERO - 1 - *r);
            }
        };
        for op in &mut fast.ops {
            op.for_each_reg(patch);
        }
        for o in &mut fast.outputs {
            patch(&mut o.reg);
        }
        fast.registers = zero as usize + 1;
        fast.trig = Trig::detect(&fast.ops, &mut fast.outputs, zero);
        fast
    }

    /// Appends an instruction and returns the register it writes.
    fn push(&mut self, op: F) -> u32 {
        self.ops.push(op);
        self.ops.len() as u32
    }

    /// The register holding `v`, emitting it if it is a constant or a pending product.
    fn reg(&mut self, v: Val) -> u32 {
        match v {
            Val::Reg(r) => r,
            Val::Const(c) => self.push(F::Load(c)),
            Val::Prod(a, b) => self.push(F::Mul(a, b)),
            Val::Affine(r, m, a) => {
                // r·1 and x + (−0.0) are exact: skip them.
                let p = if m == 1.0 { r } else { self.push(F::MulC(r, m)) };
                if a.to_bits() == (-0.0f64).to_bits() {
                    p
                } else {
                    self.push(F::AddC(p, a))
                }
            }
        }
    }

    /// Lowers one generic instruction whose operands are `val`.
    fn emit(&mut self, op: Op, val: &[Val]) -> Val {
        use Val::{Const as C, Prod as P, Reg as R};
        let v = |a: u32| val[a as usize];
        let f = match op {
            Op::Add(a, b) => match (v(a), v(b)) {
                (C(c), x) | (x, C(c)) => F::AddC(self.reg(x), c),
                (P(p, q), R(r)) | (R(r), P(p, q)) => F::MulAdd(p, q, r),
                (x, y) => F::Add(self.reg(x), self.reg(y)),
            },
            Op::Sub(a, b) => match (v(a), v(b)) {
                (x, C(c)) => F::AddC(self.reg(x), -c),
                (C(c), y) => F::CSub(c, self.reg(y)),
                (P(p, q), R(r)) => F::MulSub(p, q, r),
                (R(r), P(p, q)) => F::SubMul(r, p, q),
                (x, y) => F::Sub(self.reg(x), self.reg(y)),
            },
            Op::Mul(a, b) => match (v(a), v(b)) {
                (C(c), x) | (x, C(c)) => F::MulC(self.reg(x), c),
                (x, y) => F::Mul(self.reg(x), self.reg(y)),
            },
            Op::Div(a, b) => match (v(a), v(b)) {
                (x, C(c)) => F::DivC(self.reg(x), c),
                (C(c), y) => F::CDiv(c, self.reg(y)),
                (x, y) => F::Div(self.reg(x), self.reg(y)),
            },
            Op::Neg(a) => F::Neg(self.reg(v(a))),
            Op::Powi(a, 2) => F::Sq(self.reg(v(a))),
            Op::Powi(a, n) => F::Powi(self.reg(v(a)), n),
            Op::Pow(a, b) => {
                let (a, b) = (self.reg(v(a)), self.reg(v(b)));
                F::Call2(a, b, <f64 as Scalar>::powf)
            }
            Op::Atan2(y, x) => {
                let (y, x) = (self.reg(v(y)), self.reg(v(x)));
                F::Call2(y, x, <f64 as Scalar>::atan2)
            }
            Op::Sqrt(a) => F::Sqrt(self.reg(v(a))),
            Op::Sin(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::sin),
            Op::Cos(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::cos),
            Op::Tan(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::tan),
            Op::Asin(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::asin),
            Op::Acos(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::acos),
            Op::Atan(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::atan),
            Op::Sinh(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::sinh),
            Op::Cosh(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::cosh),
            Op::Tanh(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::tanh),
            Op::Exp(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::exp),
            Op::Ln(a) => F::Call(self.reg(v(a)), <f64 as Scalar>::ln),
            Op::SinCos(_) | Op::Nop => unreachable!("handled by the caller"),
        };
        R(self.push(f))
    }

    /// Runs groups `0..=group` at `x` and hands the registers to `f`: on the stack
    /// for up to 128 registers, else on a reused thread-local buffer.
    #[inline(always)]
    fn run<R>(&self, x: f64, group: usize, f: impl FnOnce(&[f64]) -> R) -> R {
        if let Some(t) = &self.trig {
            let mut regs = [0.0f64; 8];
            regs[0] = x;
            for (j, &(c, d)) in t.args[..t.count].iter().enumerate() {
                // `+ (−0.0)` is exact: skip it, it sits in front of the sin_cos.
                let a = if d.to_bits() == (-0.0f64).to_bits() { c * x } else { c * x + d };
                let (sn, cs) = a.sin_cos();
                regs[1 + 3 * j] = a;
                regs[2 + 3 * j] = sn;
                regs[3 + 3 * j] = cs;
            }
            return f(&regs);
        }
        self.interpret(x, group, f)
    }

    /// [`Fast::run`] through the interpreter, kept out of line so that the
    /// specialised shapes inline into their callers.
    #[inline(never)]
    fn interpret<R>(&self, x: f64, group: usize, f: impl FnOnce(&[f64]) -> R) -> R {
        let ops = &self.ops[..self.prefix[group]];
        let n = self.registers;
        if n <= 16 {
            let mut regs = [0.0f64; 16];
            exec(ops, x, &mut regs, 15);
            f(&regs)
        } else if n <= 32 {
            let mut regs = [0.0f64; 32];
            exec(ops, x, &mut regs, 31);
            f(&regs)
        } else if n <= 128 {
            let mut regs = [0.0f64; 128];
            exec(ops, x, &mut regs, 127);
            f(&regs)
        } else {
            thread_local! {
                static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
            }
            // A power-of-two length, for the masked reads of the outputs.
            let zero = n - 1;
            let n = n.next_power_of_two();
            let heap = |regs: &mut Vec<f64>| {
                if regs.len() != n {
                    regs.clear();
                    regs.resize(n, 0.0);
                }
                // A reused buffer holds another run's values.
                regs[zero] = 0.0;
                exec(ops, x, regs, n - 1);
            };
            SCRATCH.with(|cell| match cell.try_borrow_mut() {
                Ok(mut regs) => {
                    heap(&mut regs);
                    f(&regs)
                }
                // Re-entered from inside `f`: fall back to a fresh buffer.
                Err(_) => {
                    let mut regs = Vec::new();
                    heap(&mut regs);
                    f(&regs)
                }
            })
        }
    }
}

/// `op` as `r · m + a` if it is a product by a constant, a sum with one, a
/// difference with one or a negation of a register (each rounds the same that way).
fn affine(op: Op, val: &[Val]) -> Option<Val> {
    use Val::{Affine as A, Const as C, Reg as R};
    let v = |a: u32| val[a as usize];
    // A pending `r·m` (no constant added yet) consumed by a sum with a constant.
    let no_add = |a: f64| a.to_bits() == (-0.0f64).to_bits();
    Some(match op {
        Op::Add(a, b) => match (v(a), v(b)) {
            (C(c), R(r)) | (R(r), C(c)) => Val::Affine(r, 1.0, c),
            (C(c), A(r, m, z)) | (A(r, m, z), C(c)) if no_add(z) => Val::Affine(r, m, c),
            _ => return None,
        },
        Op::Sub(a, b) => match (v(a), v(b)) {
            (R(r), C(c)) => Val::Affine(r, 1.0, -c),
            (C(c), R(r)) => Val::Affine(r, -1.0, c),
            (A(r, m, z), C(c)) if no_add(z) => Val::Affine(r, m, -c),
            (C(c), A(r, m, z)) if no_add(z) => Val::Affine(r, -m, c),
            _ => return None,
        },
        Op::Neg(a) => match v(a) {
            R(r) => Val::Affine(r, -1.0, -0.0),
            A(r, m, z) if no_add(z) => Val::Affine(r, -m, -0.0),
            _ => return None,
        },
        Op::Mul(a, b) => match (v(a), v(b)) {
            (C(c), R(r)) | (R(r), C(c)) => Val::Affine(r, c, -0.0),
            _ => return None,
        },
        _ => return None,
    })
}

/// The registers an instruction reads.
fn operands(op: Op) -> (Option<u32>, Option<u32>) {
    match op {
        Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) | Op::Pow(a, b) | Op::Atan2(a, b) => {
            (Some(a), Some(b))
        }
        Op::Neg(a)
        | Op::Powi(a, _)
        | Op::Sin(a)
        | Op::Cos(a)
        | Op::Tan(a)
        | Op::Asin(a)
        | Op::Acos(a)
        | Op::Atan(a)
        | Op::Sinh(a)
        | Op::Cosh(a)
        | Op::Tanh(a)
        | Op::Exp(a)
        | Op::Ln(a)
        | Op::Sqrt(a)
        | Op::SinCos(a) => (Some(a), None),
        Op::Nop => (None, None),
    }
}

/// The f64 interpreter. Register indices are masked with `mask` (the array size
/// minus one, a power of two, when inlined into [`Fast::run`]), so the compiler
/// proves them in range and drops the bounds checks; they are in range anyway.
#[inline(always)]
fn exec(ops: &[F], x: f64, regs: &mut [f64], mask: usize) {
    regs[0] = x;
    for (i, &op) in ops.iter().enumerate() {
        macro_rules! r {
            ($a:expr) => {
                regs[$a as usize & mask]
            };
        }
        let v = match op {
            F::Add(a, b) => r!(a) + r!(b),
            F::Sub(a, b) => r!(a) - r!(b),
            F::Mul(a, b) => r!(a) * r!(b),
            F::Div(a, b) => r!(a) / r!(b),
            F::Neg(a) => -r!(a),
            F::AddC(a, c) => r!(a) + c,
            F::CSub(c, a) => c - r!(a),
            F::MulC(a, c) => c * r!(a),
            F::DivC(a, c) => r!(a) / c,
            F::CDiv(c, a) => c / r!(a),
            F::MulAdd(a, b, c) => r!(a) * r!(b) + r!(c),
            F::MulSub(a, b, c) => r!(a) * r!(b) - r!(c),
            F::SubMul(c, a, b) => r!(c) - r!(a) * r!(b),
            F::Sq(a) => r!(a) * r!(a),
            F::Powi(a, n) => r!(a).powi(n),
            F::Sqrt(a) => r!(a).sqrt(),
            F::SinCos(a, c) => {
                let (sn, cs) = r!(a).sin_cos();
                regs[c as usize & mask] = cs;
                sn
            }
            F::Call(a, f) => f(r!(a)),
            F::Call2(a, b, f) => f(r!(a), r!(b)),
            F::Load(c) => c,
        };
        regs[(i + 1) & mask] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_run_only_what_lower_orders_need() {
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let x0 = g.call(Func::Sin, s);
        let x1 = g.derivative(x0, Var::S);
        let x2 = g.derivative(x1, Var::S);
        let code = Code::new(&g, Var::S, &[vec![x0], vec![x1], vec![x2]]);
        assert!(code.len_for(0) <= code.len_for(1));
        assert!(code.len_for(1) < code.len_for(2));
        let out = code.eval(0.3f64, 2);
        assert!((out[0][0] - 0.3f64.sin()).abs() < 1e-15);
        assert!((out[1][0] - 0.3f64.cos()).abs() < 1e-15);
        assert!((out[2][0] + 0.3f64.sin()).abs() < 1e-15);
        let v = code.with_f64(0.3, 1, |r| r.get(1, 0));
        assert_eq!(v, out[1][0]);
    }

    /// Sinusoids take the [`Trig`] shape (no interpreter), others do not; both give
    /// the generic interpreter's bits.
    #[test]
    fn trig_shape_is_detected_and_exact() {
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let w = g.constant(Const::literal("0.1", 0.1));
        let ws = g.mul(w, s);
        let three = g.num(3.5);
        let x0 = g.sub(ws, three);
        let c = g.call(Func::Cos, ws);
        let half = g.num(0.5);
        let y0 = g.mul(half, c);
        let e = g.call(Func::Exp, s);
        let mut groups = vec![vec![x0, y0]];
        let mut other = vec![vec![x0, e]];
        for k in 1..=4 {
            let (x, y) = (groups[k - 1][0], groups[k - 1][1]);
            let (dx, dy) = (g.derivative(x, Var::S), g.derivative(y, Var::S));
            groups.push(vec![dx, dy]);
            other.push(vec![dx, e]);
        }
        let trig = Code::new(&g, Var::S, &groups);
        let interp = Code::new(&g, Var::S, &other);
        assert!(trig.fast.trig.is_some());
        assert!(interp.fast.trig.is_none());
        for code in [&trig, &interp] {
            for i in 0..50 {
                let x = -20.0 + 0.83 * i as f64;
                let generic = code.eval(x, 4);
                let mut out = [nalgebra::Vector2::zeros(); 5];
                code.eval_pairs(x, &mut out);
                for k in 0..=4 {
                    assert_eq!(out[k].x.to_bits(), generic[k][0].to_bits());
                    assert_eq!(out[k].y.to_bits(), generic[k][1].to_bits());
                }
            }
        }
    }
}
