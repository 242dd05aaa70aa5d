//! Symbolic derivatives against forward-mode AD (num-dual) and central
//! differences, on random expression trees; simplification and hash-consing.

mod common;
use common::{file_with_path, ok};

use approx::relative_eq;
use formation_core::Path;
use num_dual::{third_derivative, Dual3_64, DualNum};

type D = Dual3_64;

fn c(v: f64) -> D {
    Dual3_64::from_re(v)
}
use proptest::prelude::*;

/// A random expression in `s`, rendered fully parenthesised and evaluated by AD.
#[derive(Clone, Debug)]
enum E {
    S,
    Num(f64),
    Add(Box<E>, Box<E>),
    Sub(Box<E>, Box<E>),
    Mul(Box<E>, Box<E>),
    /// a / (1.5 + cos b): a quotient whose denominator stays away from 0
    SafeDiv(Box<E>, Box<E>),
    /// a / b, any b (cases near 0 are skipped)
    Div(Box<E>, Box<E>),
    Powi(Box<E>, i32),
    /// (1.2 + sin a)^c: a real exponent of a positive base
    PowReal(Box<E>, f64),
    /// (1 + a^2)^b: a real, varying exponent of a positive base
    PowVar(Box<E>, Box<E>),
    Func(&'static str, Box<E>),
    Atan2(Box<E>, Box<E>),
}

impl E {
    fn src(&self) -> String {
        match self {
            E::S => "s".into(),
            E::Num(v) => format!("({v})"),
            E::Add(a, b) => format!("({} + {})", a.src(), b.src()),
            E::Sub(a, b) => format!("({} - {})", a.src(), b.src()),
            E::Mul(a, b) => format!("({} * {})", a.src(), b.src()),
            E::SafeDiv(a, b) => format!("({} / (1.5 + cos({})))", a.src(), b.src()),
            E::Div(a, b) => format!("({} / {})", a.src(), b.src()),
            E::Powi(a, n) => format!("({}^({n}))", a.src()),
            E::PowReal(a, c) => format!("((1.2 + sin({}))^({c}))", a.src()),
            E::PowVar(a, b) => format!("((1 + {}^2)^({}))", a.src(), b.src()),
            E::Func(f, a) => match *f {
                // Keep the arguments inside the functions' domains.
                "asin" | "acos" => format!("{f}(0.9*tanh({}))", a.src()),
                "ln" | "sqrt" => format!("{f}(1 + {}^2)", a.src()),
                "exp" | "sinh" | "cosh" => format!("{f}(sin({}))", a.src()),
                _ => format!("{f}({})", a.src()),
            },
            E::Atan2(a, b) => format!("atan2({}, {})", a.src(), b.src()),
        }
    }

    /// Does some `tanh` see an argument past ±15, where tanh is 1 to the last bit and
    /// the AD oracle's derivatives lose all relative accuracy (cancellation in
    /// cosh² − sinh²) while the symbolic 1 − tanh² is exact? Such cases are skipped.
    fn saturates_tanh(&self, s: D) -> bool {
        match self {
            E::S | E::Num(_) => false,
            E::Powi(a, _) | E::PowReal(a, _) => a.saturates_tanh(s),
            E::Func(f, a) => {
                (matches!(*f, "tanh" | "asin" | "acos") && a.eval(s).re.abs() > 15.0) || a.saturates_tanh(s)
            }
            E::Add(a, b)
            | E::Sub(a, b)
            | E::Mul(a, b)
            | E::SafeDiv(a, b)
            | E::Div(a, b)
            | E::PowVar(a, b)
            | E::Atan2(a, b) => a.saturates_tanh(s) || b.saturates_tanh(s),
        }
    }

    fn eval(&self, s: D) -> D {
        match self {
            E::S => s,
            E::Num(v) => c(*v),
            E::Add(a, b) => a.eval(s) + b.eval(s),
            E::Sub(a, b) => a.eval(s) - b.eval(s),
            E::Mul(a, b) => a.eval(s) * b.eval(s),
            E::SafeDiv(a, b) => a.eval(s) / (c(1.5) + b.eval(s).cos()),
            E::Div(a, b) => a.eval(s) / b.eval(s),
            E::Powi(a, n) => a.eval(s).powi(*n),
            E::PowReal(a, k) => (c(1.2) + a.eval(s).sin()).powf(*k),
            E::PowVar(a, b) => (c(1.0) + a.eval(s).powi(2)).powd(b.eval(s)),
            E::Func(f, a) => {
                let x = a.eval(s);
                match *f {
                    "sin" => x.sin(),
                    "cos" => x.cos(),
                    "tan" => x.tan(),
                    "atan" => x.atan(),
                    "tanh" => x.tanh(),
                    "asin" => (x.tanh() * c(0.9)).asin(),
                    "acos" => (x.tanh() * c(0.9)).acos(),
                    "ln" => (c(1.0) + x.powi(2)).ln(),
                    "sqrt" => (c(1.0) + x.powi(2)).sqrt(),
                    "exp" => x.sin().exp(),
                    "sinh" => x.sin().sinh(),
                    "cosh" => x.sin().cosh(),
                    other => unreachable!("{other}"),
                }
            }
            E::Atan2(a, b) => a.eval(s).atan2(b.eval(s)),
        }
    }
}

/// Leaves: the parameter or a small constant with one decimal.
fn leaf() -> impl Strategy<Value = E> {
    prop_oneof![
        3 => Just(E::S),
        2 => (-20i32..=20).prop_map(|k| E::Num(k as f64 / 10.0)),
    ]
}

/// Expression trees over every construct of the language, a few levels deep.
fn expression() -> impl Strategy<Value = E> {
    let funcs = ["sin", "cos", "tan", "atan", "tanh", "asin", "acos", "ln", "sqrt", "exp", "sinh", "cosh"];
    leaf().prop_recursive(4, 24, 2, move |inner| {
        let b = |e: E| Box::new(e);
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::Add(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::Sub(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::Mul(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::SafeDiv(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::Div(b(x), b(y))),
            (inner.clone(), -3i32..=4).prop_map(move |(x, n)| E::Powi(b(x), n)),
            (inner.clone(), -25i32..=25).prop_map(move |(x, c)| E::PowReal(b(x), c as f64 / 10.0)),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::PowVar(b(x), b(y))),
            (inner.clone(), proptest::sample::select(funcs.to_vec()))
                .prop_map(move |(x, f)| E::Func(f, b(x))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| E::Atan2(b(x), b(y))),
        ]
    })
}

/// Path parameters where the expressions are evaluated.
fn parameter() -> impl Strategy<Value = f64> {
    -2.0f64..2.0
}

fn compiled_path(x: &E) -> formation_dsl::Compiled {
    ok(&file_with_path(&x.src(), "0"))
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    relative_eq!(a, b, epsilon = tol, max_relative = tol)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn symbolic_derivatives_match_forward_mode_ad(e in expression(), s in parameter()) {
        let (f0, f1, f2, f3) = third_derivative(|x: Dual3_64| e.eval(x), s);
        let ad = [f0, f1, f2, f3];
        // Out of domain, near a pole or too large for a fair comparison: skip.
        prop_assume!(ad.iter().all(|v| v.is_finite() && v.abs() < 1e6));
        prop_assume!(!e.saturates_tanh(Dual3_64::from_re(s)));
        let c = compiled_path(&e);
        let d = c.scenario().formation().robots[0].path.derivatives(s, 3);
        for k in 0..=3 {
            let scale = 1.0 + ad[..=k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            prop_assert!(
                (d[k].x - ad[k]).abs() <= 1e-9 * scale,
                "order {k} of {} at s = {s}: symbolic {} vs AD {}", e.src(), d[k].x, ad[k]
            );
            prop_assert_eq!(d[k].y, 0.0);
        }
    }

    #[test]
    fn each_order_is_the_central_difference_of_the_one_below(e in expression(), s in parameter()) {
        let (f0, f1, f2, f3) = third_derivative(|x: Dual3_64| e.eval(x), s);
        prop_assume!([f0, f1, f2, f3].iter().all(|v| v.is_finite() && v.abs() < 1e3));
        // A central difference needs the function to vary slowly on the scale of h;
        // exponents such as 1/s do not near s = 0 (AD covers those points above).
        prop_assume!(s.abs() > 0.05);
        let c = compiled_path(&e);
        let p = &c.scenario().formation().robots[0].path;
        let h = 1e-4;
        let up = p.derivatives(s + h, 3);
        let down = p.derivatives(s - h, 3);
        prop_assume!(up.iter().chain(&down).all(|v| v.x.is_finite() && v.x.abs() < 1e3));
        let mid = p.derivatives(s, 4);
        for k in 1..=3 {
            let fd = (up[k - 1].x - down[k - 1].x) / (2.0 * h);
            // Error h²/6 f⁽ᵏ⁺²⁾ plus rounding; derivatives up to 1e3 are allowed.
            let tol = 1e-4 * (1.0 + mid[k].x.abs() + mid[k - 1].x.abs() + up[k].x.abs());
            prop_assume!((up[k].x - down[k].x).abs() < 1e3 * h); // smooth enough here
            prop_assert!(close(fd, mid[k].x, tol) || (fd - mid[k].x).abs() <= tol,
                "order {k} of {} at s = {s}: difference {fd} vs symbolic {}", e.src(), mid[k].x);
        }
    }

    /// The f64 hot path (constants as immediates, fused products, outputs folded
    /// into `r·m + a`, a peeled order-0 constant) rounds exactly like the generic
    /// interpreter: the same bits, orders 0 to 4.
    #[test]
    fn fast_f64_evaluation_equals_the_generic_interpreter(e in expression(), f in expression(), s in parameter()) {
        let c = ok(&file_with_path(&e.src(), &format!("{} - 0.5", f.src())));
        let fast = c.scenario().formation().robots[0].path.derivatives(s, 4);
        let generic = c.program.eval_path::<f64>(0, s, 4);
        for k in 0..=4 {
            for (a, b) in [(fast[k].x, generic[k][0]), (fast[k].y, generic[k][1])] {
                prop_assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "order {k} of ({}, {}) at s = {s}: fast {a:e} vs generic {b:e}", e.src(), f.src());
            }
        }
    }

    #[test]
    fn interval_evaluation_encloses_the_f64_values(e in expression(), s in parameter()) {
        use formation_core::interval::Interval;
        let c = compiled_path(&e);
        let d = c.scenario().formation().robots[0].path.derivatives(s, 3);
        prop_assume!(d.iter().all(|v| v.x.is_finite()));
        let iv = c.program.eval_interval(0, Interval::point(s), 3);
        for k in 0..=3 {
            let i = iv[k][0];
            prop_assert!(i.is_nai() || i.contains(d[k].x) || !i.is_finite(),
                "order {k} of {}: {} not in [{}, {}]", e.src(), d[k].x, i.lo(), i.hi());
        }
    }
}

/// A box of s: a point, a narrow box or a wide one (wide boxes straddle the
/// expressions' singularities, so some flags are `NotSmooth`).
fn s_box() -> impl Strategy<Value = (f64, f64)> {
    (parameter(), prop_oneof![Just(0.0), 1e-9f64..1e-3, 1e-3f64..3.0]).prop_map(|(a, w)| (a, a + w))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// What `orders_nest` promises, which `verify` relies on to answer a request for
    /// fewer orders from an evaluation of more: the same bits, and `Smooth` for more
    /// orders only where fewer are `Smooth` too.
    #[test]
    fn interval_evaluations_of_fewer_orders_are_prefixes(e in expression(), f in expression(), (lo, hi) in s_box()) {
        use formation_core::interval::Interval;
        let c = ok(&file_with_path(&e.src(), &f.src()));
        let robot = &c.scenario().formation().robots[0];
        let enclosure = robot.path.enclosure().expect("compiled paths are enclosed");
        prop_assert!(enclosure.orders_nest());
        let s = Interval::new(lo, hi);
        let bits = |v: &[[Interval; 2]]| -> Vec<u64> {
            v.iter().flatten().flat_map(|x| [x.lo().to_bits(), x.hi().to_bits()]).collect()
        };
        let mut all = [[Interval::ZERO; 2]; 4];
        let flag_all = enclosure.eval_interval(s, &mut all);
        for m in 0..4 {
            let mut few = vec![[Interval::ZERO; 2]; m];
            let flag = enclosure.eval_interval(s, &mut few);
            prop_assert_eq!(bits(&few), bits(&all[..m]), "{} entries of ({}, {}) on [{}, {}]", m, e.src(), f.src(), lo, hi);
            prop_assert!(!flag_all.is_smooth() || flag.is_smooth(), "{} entries: {:?} but {:?} for 4", m, flag, flag_all);
        }
    }
}

/// Robots on offsets of one centre path `(e, f)`: body-frame (two constant ones and
/// s-dependent), world-frame, the centre itself, and one on a path of their own
/// (`(g, s)`).
fn file_with_family(e: &E, f: &E, g: &E) -> String {
    format!(
        "formation \"t\"\n\
         path c(s) = ({}, {})\n\
         path o(s) = ({}, s)\n\
         robot a {{ path = c + body(0.5, -0.25); start = (0, 0, 0) }}\n\
         robot d {{ path = c + body(-0.5, 0.25); start = (0, 0, 0) }}\n\
         robot b {{ path = c + body(0, 0.1*s); start = (0, 0, 0) }}\n\
         robot w {{ path = c + world(1, 2); start = (0, 0, 0) }}\n\
         robot z {{ path = c; start = (0, 0, 0) }}\n\
         robot q {{ path = o; start = (0, 0, 0) }}\n\
         controller kinematic {{ k1 = 1; k2 = 1 }}\n\
         sync {{ eps_omega = 0.1; omega0(t) = 1 }}\n",
        e.src(),
        f.src(),
        g.src()
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// A family's evaluation gives each member its own path's entries, bit for bit,
    /// and its flag, for every number of entries, on points, narrow and wide boxes.
    #[test]
    fn family_members_are_evaluated_as_their_own_paths(
        e in expression(), f in expression(), g in expression(), (lo, hi) in s_box(),
    ) {
        let c = ok(&file_with_family(&e, &f, &g));
        let robots = &c.scenario().formation().robots;
        let s = formation_core::interval::Interval::new(lo, hi);
        // Every robot, and each robot with the next (as verify's families would be
        // whatever their sizes), in file order and reversed.
        let n = robots.len();
        let all: Vec<usize> = (0..n).collect();
        let mut groups = vec![all.clone(), all.iter().rev().copied().collect()];
        groups.extend((0..n).map(|r| vec![r, (r + 1) % n]));
        for members in groups {
            let family = c.program.family_of(&members).expect("paths of equal orders");
            prop_assert_eq!(formation_core::IntervalPaths::members(&family), members.len());
            for (k, &r) in members.iter().enumerate() {
                check_member(&family, k, &robots[r], s)?;
                // NaI operands: every instruction on s fails, the entire ones too.
                check_member(&family, k, &robots[r], formation_core::interval::Interval::NAI)?;
            }
        }
    }
}

/// Member `k` of `family` against the robot's own path on `s`.
fn check_member(
    family: &dyn formation_core::IntervalPaths,
    k: usize,
    robot: &formation_core::Robot,
    s: formation_core::interval::Interval,
) -> Result<(), TestCaseError> {
    use formation_core::enclosure::Smoothness;
    use formation_core::interval::Interval;
    let bits = |v: &[[Interval; 2]]| -> Vec<u64> {
        v.iter().flatten().flat_map(|x| [x.lo().to_bits(), x.hi().to_bits()]).collect()
    };
    let own = robot.path.enclosure().expect("compiled paths are enclosed");
    let n = family.members();
    for m in 0..=4 {
        let mut want = vec![[Interval::ZERO; 2]; m];
        let flag = own.eval_interval(s, &mut want);
        let mut all = vec![[Interval::ZERO; 2]; n * m];
        let mut flags = vec![Smoothness::Smooth; n];
        family.eval_interval_all(s, m, &mut all, &mut flags);
        prop_assert_eq!(bits(&all[k * m..(k + 1) * m]), bits(&want), "{} entries of {}", m, robot.name);
        prop_assert_eq!(flags[k], flag, "{} entries of {}", m, robot.name);
    }
    Ok(())
}

#[test]
fn offsets_of_one_centre_are_one_family() {
    let c = ok(&file_with_family(&E::S, &E::Func("sin", Box::new(E::S)), &E::S));
    let program = &c.program;
    let families: Vec<_> = (0..program.robot_count()).map(|r| program.family(r)).collect();
    let (first, _) = families[0].clone().expect("a family");
    for (r, f) in families.iter().enumerate() {
        let (f, k) = f.clone().expect("every robot is a member");
        assert!(std::sync::Arc::ptr_eq(&f, &first));
        assert_eq!(k, r);
    }
    let own: usize = (0..program.robot_count()).map(|r| program.path_code(r).len()).sum();
    assert!(4 * first.len() <= 3 * own, "joint {} against {own}", first.len());
    // A lone robot has none.
    assert!(ok(&file_with_path("s", "sin(s)")).program.family(0).is_none());
}

#[test]
fn simplification_removes_neutral_and_absorbing_elements() {
    let c = ok(&file_with_path("0*s + 1*s", "s^1"));
    assert_eq!(c.derivatives_text(0, 0), ("s".into(), "s".into()));
    assert_eq!(c.derivatives_text(0, 1), ("1".into(), "1".into()));
    assert_eq!(c.derivatives_text(0, 2), ("0".into(), "0".into()));
    let c = ok(&file_with_path("--s + s^0 - (s - s) + 0/s + 2*3", "s*s*s"));
    assert_eq!(c.derivatives_text(0, 0).0, "7 + s");
    assert_eq!(c.derivatives_text(0, 0).1, "s^3");
    assert_eq!(c.derivatives_text(0, 1).1, "3*s^2");
    assert_eq!(c.derivatives_text(0, 3).1, "6");
}

#[test]
fn equal_subexpressions_are_one_node() {
    let c = ok(&file_with_path("sin(s^2) + cos(s)", "cos(s) * sin(s^2)"));
    let g = c.program.graph();
    let x = c.robot_paths[0].x[0];
    let y = c.robot_paths[0].y[0];
    let (a, b) = match (g.node(x), g.node(y)) {
        (formation_dsl::graph::Node::Add(a, b), formation_dsl::graph::Node::Mul(c, d)) => {
            ((*a, *b), (*c, *d))
        }
        other => panic!("unexpected {other:?}"),
    };
    // The same two operand nodes, in the same (normalised) order.
    assert_eq!(a, b);
    // Robots with the same path share every node.
    let src = common::minimal("robot q { path = p; start = (1, 0, 0) }\n");
    let c = ok(&src);
    assert_eq!(c.robot_paths[0], c.robot_paths[1]);
}

#[test]
fn program_runs_only_the_prefix_an_order_needs() {
    let c = ok(&file_with_path("sin(s)*exp(s)", "cos(s)"));
    let code = c.program.path_code(0);
    let lens: Vec<usize> = (0..code.groups()).map(|k| code.len_for(k)).collect();
    assert!(lens.windows(2).all(|w| w[0] <= w[1]), "{lens:?}");
    assert!(lens[0] < lens[3]);
}

#[test]
fn omega0_has_derivatives_in_t() {
    let src = common::minimal("").replace("omega0(t) = 1", "omega0(t) = 2 + sin(t)");
    let c = ok(&src);
    let mut out = [0.0; 3];
    formation_core::ScalarFunction::eval_into(c.scenario().formation().sync.omega0.as_ref(), 0.4, &mut out);
    assert!((out[0] - (2.0 + 0.4f64.sin())).abs() < 1e-15);
    assert!((out[1] - 0.4f64.cos()).abs() < 1e-15);
    assert!((out[2] + 0.4f64.sin()).abs() < 1e-15);
    assert_eq!(c.omega0_text(1), "cos(t)");
    // inf and sup of 2 + sin t on [0, 30] are 1 and 3, bracketed tightly and certified.
    let bounds = c.scenario().omega0_bounds();
    let (inf, sup) = (bounds.inf, bounds.sup);
    assert!(inf.lower <= 1.0 && inf.upper >= 1.0 && inf.upper - inf.lower < 1e-6, "{inf:?}");
    assert!(sup.lower <= 3.0 && sup.upper >= 3.0 && sup.upper - sup.lower < 1e-6, "{sup:?}");
    assert_eq!(bounds.positive, formation_dsl::omega0::Positivity::Proved);
}

#[test]
fn paths_are_evaluated_from_several_threads() {
    let c = ok(&file_with_path("sin(s)", "s^2"));
    let p = c.scenario().formation().robots[0].path.clone();
    let handles: Vec<_> = (0..4)
        .map(|i| {
            let p = p.clone();
            std::thread::spawn(move || {
                let s = i as f64 * 0.3;
                let d = p.derivatives(s, 2);
                (d[0].x - s.sin()).abs() + (d[2].y - 2.0).abs()
            })
        })
        .collect();
    for h in handles {
        assert!(h.join().unwrap() < 1e-15);
    }
}
