//! Interval evaluation of compiled programs (docs/theory.md section 9): [`Scalar`] for
//! `formation_core::interval::Interval`, and rigorous enclosures of paths and ω₀.
//!
//! Constants enter as enclosures ([`crate::graph::Const`]): `pi` is
//! `[PI, next_up(PI)]`, and a literal like `0.1` that no f64 represents exactly is
//! `[next_down(0.1), next_up(0.1)]`, so results contain the true real values.
//!
//! **Smoothness.** The outputs of order k + 1 enclose the *formula* of the derivative
//! of order k; they enclose the derivative only where the function is differentiable.
//! The checked evaluations ([`Code::eval_interval`], [`Program::eval_interval_checked`],
//! [`Program::eval_omega0_interval_checked`]) also return whether every instruction
//! they ran is a primitive analytic on the enclosure of its operands
//! ([`formation_core::smoothness`]: `atan2` off its branch cut, `sqrt`/`ln` above 0,
//! `asin`/`acos` inside (−1, 1), `tan` off its poles, no divisor or negative-power
//! base containing 0, real powers of positive bases). Orders are prefixes of one
//! instruction list, so the flag of orders `0..=k` covers every primitive of the
//! expression itself, also one that simplification removed from a derivative (the
//! graph turns `d/ds atan2(sin s, cos s)` into 1, but the `atan2` of order 0 still
//! runs and is checked).

use formation_core::interval::Interval;
use formation_core::smoothness::{self, Smoothness};

use crate::code::{Code, Op};
use crate::graph::Const;
use crate::program::Program;
use crate::scalar::Scalar;

impl Scalar for Interval {
    fn from_f64(x: f64) -> Self {
        Interval::point(x)
    }
    fn from_const(c: &Const) -> Self {
        Interval::new(c.lo, c.hi)
    }
    fn powi(self, n: i32) -> Self {
        Interval::powi(self, n)
    }
    fn powf(self, y: Self) -> Self {
        Interval::powf(self, y)
    }
    fn sqrt(self) -> Self {
        Interval::sqrt(self)
    }
    fn exp(self) -> Self {
        Interval::exp(self)
    }
    fn ln(self) -> Self {
        Interval::ln(self)
    }
    fn sin(self) -> Self {
        Interval::sin(self)
    }
    fn cos(self) -> Self {
        Interval::cos(self)
    }
    fn tan(self) -> Self {
        Interval::tan(self)
    }
    fn asin(self) -> Self {
        Interval::asin(self)
    }
    fn acos(self) -> Self {
        Interval::acos(self)
    }
    fn atan(self) -> Self {
        Interval::atan(self)
    }
    fn atan2(self, x: Self) -> Self {
        Interval::atan2(self, x)
    }
    fn sinh(self) -> Self {
        Interval::sinh(self)
    }
    fn cosh(self) -> Self {
        Interval::cosh(self)
    }
    fn tanh(self) -> Self {
        Interval::tanh(self)
    }
}

/// Whether the primitive of `op` is analytic on the enclosures of its operands `r[..]`.
pub(crate) fn op_smoothness(op: Op, r: &[Interval]) -> Smoothness {
    let g = |a: u32| r[a as usize];
    match op {
        Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) => smoothness::entire(&[g(a), g(b)]),
        Op::Div(a, b) => smoothness::div(g(a), g(b)),
        Op::Powi(a, n) => smoothness::powi(g(a), n),
        Op::Pow(a, b) => smoothness::powf(g(a), g(b)),
        Op::Tan(a) => smoothness::tan(g(a)),
        Op::Asin(a) => smoothness::asin(g(a)),
        Op::Acos(a) => smoothness::acos(g(a)),
        Op::Ln(a) => smoothness::ln(g(a)),
        Op::Sqrt(a) => smoothness::sqrt(g(a)),
        Op::Atan2(y, x) => smoothness::atan2(g(y), g(x)),
        Op::Neg(a)
        | Op::Sin(a)
        | Op::Cos(a)
        | Op::Atan(a)
        | Op::Sinh(a)
        | Op::Cosh(a)
        | Op::Tanh(a)
        | Op::Exp(a)
        | Op::SinCos(a) => smoothness::entire(&[g(a)]),
        Op::Nop => Smoothness::Smooth,
    }
}

impl Op {
    /// Whether the primitive is analytic on all of ℝ (or ℝ²): it is singular only
    /// on a NaI operand. (An operator missing here is checked as it runs: slower,
    /// never wrong.)
    pub(crate) fn is_entire(self) -> bool {
        matches!(
            self,
            Op::Add(..)
                | Op::Sub(..)
                | Op::Mul(..)
                | Op::Neg(_)
                | Op::Sin(_)
                | Op::Cos(_)
                | Op::Atan(_)
                | Op::Sinh(_)
                | Op::Cosh(_)
                | Op::Tanh(_)
                | Op::Exp(_)
                | Op::SinCos(_)
                | Op::Nop
        )
    }
}

impl Code {
    formation_core::wide_twin! {
        /// Enclosures of the outputs of groups `0..=group` over every x in `x`, and
        /// whether the code is C^∞ on `x`: [`Smoothness::Smooth`] when every instruction
        /// run (all of groups `0..=group`) is analytic on its operands' enclosures, so
        /// that group k + 1 encloses the derivative of group k where the groups are
        /// successive derivatives; otherwise the first primitive that may not be.
        ///
        /// The branch and bound's hot loop: built for FMA and AVX2 where the CPU has
        /// them ([`formation_core::wide`]; the same floats).
        pub fn eval_interval(&self, x: Interval, group: usize) -> (Vec<Vec<Interval>>, Smoothness) =
            eval_interval_wide / eval_interval_body
    }

    /// [`Code::eval_interval`]'s body, inlined into both of its builds.
    #[inline(always)]
    fn eval_interval_body(&self, x: Interval, group: usize) -> (Vec<Vec<Interval>>, Smoothness) {
        let mut regs = vec![x; self.registers_for(group)];
        // Primitives with a singular set are checked as they run. An entire one fails
        // only on a NaI operand, so it is looked for afterwards, and only when some
        // register is NaI: the registers are SSA (every one written, none
        // overwritten), so each still holds what its readers read. The flag is the
        // first failure in instruction order, as if every instruction were checked as
        // it ran (the same as `eval_interval_checking_each`, tested below).
        let mut first: Option<(usize, Smoothness)> = None;
        let mut at = 0;
        self.run_observed(x, group, &mut regs, |op, r| {
            if first.is_none() && !op.is_entire() {
                let f = op_smoothness(op, r);
                if !f.is_smooth() {
                    first = Some((at, f));
                }
            }
            at += 1;
        });
        if regs.iter().any(|r| r.is_nai()) {
            let end = first.map_or(at, |(k, _)| k);
            let entire = self.ops_for(group)[..end].iter().enumerate().filter(|(_, op)| op.is_entire());
            if let Some(found) =
                entire.map(|(k, &op)| (k, op_smoothness(op, &regs))).find(|(_, f)| !f.is_smooth())
            {
                first = Some(found);
            }
        }
        let flag = first.map_or(Smoothness::Smooth, |(_, f)| f);
        let out = (0..=group).map(|g| self.outputs(g).iter().map(|&r| regs[r as usize]).collect()).collect();
        // An output register that is the input or a constant runs no instruction.
        (out, flag.and(smoothness::entire(&[x])))
    }

    /// [`Code::eval_interval`] checking every instruction as it runs: the definition
    /// the faster check is tested against.
    #[cfg(test)]
    fn eval_interval_checking_each(&self, x: Interval, group: usize) -> (Vec<Vec<Interval>>, Smoothness) {
        let mut regs = vec![x; self.registers_for(group)];
        let mut flag = Smoothness::Smooth;
        self.run_observed(x, group, &mut regs, |op, r| {
            if flag.is_smooth() {
                flag = op_smoothness(op, r);
            }
        });
        let out = (0..=group).map(|g| self.outputs(g).iter().map(|&r| regs[r as usize]).collect()).collect();
        (out, flag.and(smoothness::entire(&[x])))
    }
}

impl Program {
    /// Enclosures of `[x⁽ᵏ⁾, y⁽ᵏ⁾]`, `k = 0 ..= order`, of robot `robot`'s path for
    /// every `s` in the interval `s`. The outputs of order ≥ 1 enclose the derivative
    /// formulas; [`Program::eval_interval_checked`] says whether they are derivatives.
    pub fn eval_interval(&self, robot: usize, s: Interval, order: usize) -> Vec<[Interval; 2]> {
        self.eval_path(robot, s, order)
    }

    /// [`Program::eval_interval`] (the same enclosures) with the path's smoothness on
    /// `s`: `Smooth` means the path is C^∞ on `s`, so `out[k + 1]` encloses the
    /// derivative of `out[k]`.
    pub fn eval_interval_checked(
        &self,
        robot: usize,
        s: Interval,
        order: usize,
    ) -> (Vec<[Interval; 2]>, Smoothness) {
        let (groups, flag) = self.path_code(robot).eval_interval(s, order);
        let mut out: Vec<[Interval; 2]> = groups.into_iter().map(|g| [g[0], g[1]]).collect();
        // The same operation, operand order aside, as the `c + base` node peeled off
        // (see `Program::eval_path`); a sum is analytic.
        for (v, c) in out[0].iter_mut().zip(self.path_offset(robot)) {
            if let Some(c) = c {
                *v = Interval::from_const(&c) + *v;
            }
        }
        (out, flag)
    }

    /// Enclosures of `ω₀⁽ᵏ⁾`, `k = 0 ..= order` (≤ 2), for every `t` in `t`.
    pub fn eval_omega0_interval(&self, t: Interval, order: usize) -> Vec<Interval> {
        self.eval_omega0(t, order)
    }

    /// [`Program::eval_omega0_interval`] with ω₀'s smoothness on `t` (`Smooth`: ω₀ is
    /// C^∞ on `t`, so entry k + 1 encloses the derivative of entry k).
    pub fn eval_omega0_interval_checked(&self, t: Interval, order: usize) -> (Vec<Interval>, Smoothness) {
        let (groups, flag) = self.omega0_code().eval_interval(t, order);
        (groups.into_iter().map(|g| g[0]).collect(), flag)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Func, Graph, NodeId, Var};
    use formation_core::smoothness::Singularity;
    use proptest::prelude::*;

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval::new(lo, hi)
    }

    /// Code for `root` and its first derivative (groups 0 and 1).
    fn with_derivative(g: &mut Graph, root: NodeId) -> Code {
        let d = g.derivative(root, Var::S);
        Code::new(g, Var::S, &[vec![root], vec![d]])
    }

    fn flag(code: &Code, s: Interval) -> Smoothness {
        code.eval_interval(s, 1).1
    }

    /// The graph simplifies d/ds atan2(sin s, cos s) to 1, so the derivative's own
    /// code runs no atan2; the flag of orders 0..=1 still covers the atan2 of order 0.
    #[test]
    fn the_flag_covers_primitives_simplified_out_of_the_derivative() {
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let (sn, cs) = (g.call(Func::Sin, s), g.call(Func::Cos, s));
        let a = g.atan2(sn, cs);
        let d = g.derivative(a, Var::S);
        assert_eq!(g.as_const(d).map(|c| c.value), Some(1.0), "d/ds atan2(sin s, cos s) simplifies to 1");
        let code = Code::new(&g, Var::S, &[vec![a], vec![d]]);
        // Across s = π: the derivative group alone would claim [1, 1].
        let (out, f) = code.eval_interval(iv(3.0, 3.3), 1);
        assert_eq!(out[1][0], Interval::ONE);
        assert_eq!(f, Smoothness::NotSmooth(Singularity::Atan2Cut));
        // Away from the cut it is smooth, and the sawtooth equals s there.
        let (out, f) = code.eval_interval(iv(0.5, 1.0), 1);
        assert!(f.is_smooth() && out[0][0].contains(0.75));
        // A derivative-only code (group 0 = the derivative) has no atan2 to check: the
        // prefix property is what makes the check above complete.
        let only = Code::new(&g, Var::S, &[vec![d]]);
        assert!(only.eval_interval(iv(3.0, 3.3), 0).1.is_smooth());
    }

    /// Each function and operator of the language at a box touching its singularity,
    /// and away from it.
    #[test]
    fn every_primitive_is_flagged_at_its_singularity() {
        use Singularity::*;
        let cases: [(Func, Option<Singularity>, Interval, Interval); 12] = [
            (Func::Sin, None, Interval::ENTIRE, iv(0.0, 1.0)),
            (Func::Cos, None, Interval::ENTIRE, iv(0.0, 1.0)),
            (Func::Tan, Some(TanPole), iv(1.5, 1.6), iv(-1.5, 1.5)),
            (Func::Asin, Some(Asin), iv(0.5, 1.0), iv(-0.5, 0.5)),
            (Func::Acos, Some(Acos), iv(-1.0, 0.0), iv(-0.5, 0.5)),
            (Func::Atan, None, Interval::ENTIRE, iv(0.0, 1.0)),
            (Func::Sinh, None, iv(-700.0, 700.0), iv(0.0, 1.0)),
            (Func::Cosh, None, iv(-700.0, 700.0), iv(0.0, 1.0)),
            (Func::Tanh, None, Interval::ENTIRE, iv(0.0, 1.0)),
            (Func::Exp, None, iv(-700.0, 700.0), iv(0.0, 1.0)),
            (Func::Ln, Some(Ln), iv(0.0, 1.0), iv(0.5, 1.0)),
            (Func::Sqrt, Some(Sqrt), iv(0.0, 1.0), iv(1e-300, 1.0)),
        ];
        for (f, why, at, away) in cases {
            let mut g = Graph::default();
            let s = g.var(Var::S);
            let root = g.call(f, s);
            let code = with_derivative(&mut g, root);
            let expected = why.map_or(Smoothness::Smooth, Smoothness::NotSmooth);
            assert_eq!(flag(&code, at), expected, "{} at {at}", f.name());
            assert!(flag(&code, away).is_smooth(), "{} at {away}", f.name());
        }
        // Operators: 1/s, s^-2, s^1.5 (non-integer), s^s (variable exponent), s^3.
        let mut g = Graph::default();
        let s = g.var(Var::S);
        let one = g.one();
        let recip = g.div(one, s);
        let inv2 = g.powi(s, -2);
        let c = g.constant(crate::graph::Const::exact(1.5));
        let p15 = g.pow(s, c);
        let pss = g.pow(s, s);
        let cube = g.powi(s, 3);
        for (root, why) in [
            (recip, Some(DivisionByZero)),
            (inv2, Some(NegativePowerAtZero)),
            (p15, Some(PowerBase)),
            (pss, Some(PowerBase)),
            (cube, None),
        ] {
            let code = with_derivative(&mut g, root);
            let expected = why.map_or(Smoothness::Smooth, Smoothness::NotSmooth);
            assert_eq!(flag(&code, iv(0.0, 1.0)), expected, "{why:?}");
            assert!(flag(&code, iv(0.5, 1.0)).is_smooth(), "{why:?}");
        }
        // atan2 on either side of the cut and across it.
        let (y, x) = (g.call(Func::Sin, s), g.call(Func::Cos, s));
        let a = g.atan2(y, x);
        let code = with_derivative(&mut g, a);
        assert_eq!(flag(&code, iv(3.0, 3.2)), Smoothness::NotSmooth(Atan2Cut));
        assert!(flag(&code, iv(3.15, 4.0)).is_smooth() && flag(&code, iv(2.0, 3.1)).is_smooth());
    }

    /// An expression of s: the language's functions and operators over s and constants.
    #[derive(Clone, Debug)]
    enum Tree {
        S,
        Num(f64),
        Call(Func, Box<Tree>),
        /// `+ − × / ^` by index.
        Bin(u8, Box<Tree>, Box<Tree>),
        Powi(Box<Tree>, i32),
        Atan2(Box<Tree>, Box<Tree>),
    }

    fn build(g: &mut Graph, t: &Tree) -> NodeId {
        match t {
            Tree::S => g.var(Var::S),
            Tree::Num(v) => g.num(*v),
            Tree::Call(f, a) => {
                let a = build(g, a);
                g.call(*f, a)
            }
            Tree::Bin(op, a, b) => {
                let (a, b) = (build(g, a), build(g, b));
                match op {
                    0 => g.add(a, b),
                    1 => g.sub(a, b),
                    2 => g.mul(a, b),
                    3 => g.div(a, b),
                    _ => g.pow(a, b),
                }
            }
            Tree::Powi(a, n) => {
                let a = build(g, a);
                g.powi(a, *n)
            }
            Tree::Atan2(y, x) => {
                let (y, x) = (build(g, y), build(g, x));
                g.atan2(y, x)
            }
        }
    }

    /// Expressions of up to four levels, every primitive among them.
    fn expression() -> impl Strategy<Value = Tree> {
        let leaf = prop_oneof![Just(Tree::S), (-3.0..3.0f64).prop_map(Tree::Num)];
        leaf.prop_recursive(4, 24, 2, |inner| {
            prop_oneof![
                (0..Func::ALL.len(), inner.clone())
                    .prop_map(|(k, a)| Tree::Call(Func::ALL[k].1, Box::new(a))),
                (0..5u8, inner.clone(), inner.clone()).prop_map(|(op, a, b)| Tree::Bin(
                    op,
                    Box::new(a),
                    Box::new(b)
                )),
                (inner.clone(), -3..4i32).prop_map(|(a, n)| Tree::Powi(Box::new(a), n)),
                (inner.clone(), inner).prop_map(|(y, x)| Tree::Atan2(Box::new(y), Box::new(x))),
            ]
        })
    }

    /// Boxes of s, narrow to wide, across the singularities near 0; now and then ENTIRE
    /// or NaI.
    fn s_box() -> impl Strategy<Value = Interval> {
        prop_oneof![
            8 => (-4.0..4.0f64, 0.0..3.0f64).prop_map(|(lo, w)| iv(lo, lo + w)),
            1 => Just(Interval::ENTIRE),
            1 => Just(Interval::NAI),
        ]
    }

    /// The same bits, NaI equal to NaI.
    fn same(a: Interval, b: Interval) -> bool {
        (a.is_nai() && b.is_nai())
            || (a.lo().to_bits() == b.lo().to_bits() && a.hi().to_bits() == b.hi().to_bits())
    }

    /// The code of `e` and its first two derivatives (groups 0–2), unless the graph
    /// overflowed.
    fn three_groups(e: &Tree) -> Option<Code> {
        let mut g = Graph::default();
        let root = build(&mut g, e);
        let d1 = g.derivative(root, Var::S);
        let d2 = g.derivative(d1, Var::S);
        (!g.overflowed()).then(|| Code::new(&g, Var::S, &[vec![root], vec![d1], vec![d2]]))
    }

    type Evaluation = (Vec<Vec<Interval>>, Smoothness);

    /// `eval_interval` on every group against `want`: the same flag, the same bits.
    fn agrees_on_every_group(
        code: &Code,
        s: Interval,
        want: impl Fn(&Code, Interval, usize) -> Evaluation,
    ) -> Result<(), TestCaseError> {
        for group in 0..3 {
            let (out, flag) = code.eval_interval(s, group);
            let (expected, expected_flag) = want(code, s, group);
            prop_assert_eq!(flag, expected_flag, "group {} on {}", group, s);
            for (o, w) in out.iter().flatten().zip(expected.iter().flatten()) {
                prop_assert!(same(*o, *w), "{} against {}", o, w);
            }
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]
        /// The check of entire primitives after the run gives the enclosures and the
        /// flag (the first singular primitive in instruction order) of checking every
        /// instruction as it runs.
        #[test]
        fn checking_entire_primitives_afterwards_gives_the_flag_of_checking_each(e in expression(), s in s_box()) {
            let code = three_groups(&e);
            prop_assume!(code.is_some());
            agrees_on_every_group(&code.unwrap(), s, Code::eval_interval_checking_each)?;
        }

        /// The build for FMA and AVX2 (taken on a CPU that has them) gives the baseline
        /// build's enclosures and flag, bit for bit.
        #[test]
        fn the_wide_build_evaluates_as_the_baseline(e in expression(), s in s_box()) {
            let code = three_groups(&e);
            prop_assume!(code.is_some());
            agrees_on_every_group(&code.unwrap(), s, Code::eval_interval_body)?;
        }
    }

    /// The checked path evaluation returns the same enclosures as the unchecked one
    /// (offsets included), and the flag of the compiled file.
    #[test]
    fn checked_path_evaluation_agrees_and_flags() {
        let text = "formation \"t\"\npath p(s) = (sqrt(s) + 1, s)\nrobot r1 { path = p + world(0, 2); start = (1, 2, 0) }\n\
                    controller kinematic { k1 = 2; k2 = 1; gamma = 1 }\n\
                    sync { eps_omega = 0.5\n omega0(t) = 5 + sqrt(t)\n kappa1 = 0.5; kappa2 = 2; kappa3 = 0.5\n s_start = 1 }\n";
        let c = crate::compile("t.formation", text).unwrap_or_else(|e| panic!("{e:?}"));
        let p = &c.program;
        for s in [iv(0.0, 1.0), iv(1.0, 2.0)] {
            let (checked, f) = p.eval_interval_checked(0, s, 2);
            assert_eq!(checked, p.eval_interval(0, s, 2));
            assert_eq!(f.is_smooth(), s.lo() > 0.0, "{s}");
        }
        let (w, f) = p.eval_omega0_interval_checked(iv(0.0, 1.0), 1);
        assert_eq!(w, p.eval_omega0_interval(iv(0.0, 1.0), 1));
        assert_eq!(f, Smoothness::NotSmooth(Singularity::Sqrt));
        assert!(p.eval_omega0_interval_checked(iv(1.0, 2.0), 1).1.is_smooth());
    }
}
