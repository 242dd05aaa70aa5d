//! The f64 hot path of compiled robot paths against the symbolic code it replaces:
//! body-frame offsets by Taylor jets, and robots at constant world-frame offsets
//! sharing one code.

mod common;
use common::ok;

use formation_core::interval::Interval;
use formation_core::Path;
use proptest::prelude::*;

/// A centre `(a s + b cos(w s), c sin(w s) + d s)` with `|x₀'| ≥ 0.1` (a regular path).
fn centre() -> impl Strategy<Value = String> {
    (0.5f64..2.0, -0.4f64..0.4, 0.2f64..1.0, -2.0f64..2.0, -1.0f64..1.0).prop_map(|(a, b, w, c, d)| {
        let b = b / w; // |b w| < 0.4 < a
        format!("({a}*s + ({b})*cos({w}*s), ({c})*sin({w}*s) + ({d})*s)")
    })
}

/// A body-frame offset: constant, or varying with s.
fn offset() -> impl Strategy<Value = String> {
    prop_oneof![
        (-2.0f64..2.0, -2.0f64..2.0).prop_map(|(x, y)| format!("({x}), ({y})")),
        (-2.0f64..2.0, -1.0f64..1.0, -0.5f64..0.5)
            .prop_map(|(x, m, n)| format!("({x}) + ({m})*sin(s), 0.3 + ({n})*s")),
    ]
}

fn body_file(centre: &str, offset: &str) -> String {
    format!(
        "formation \"t\"\n\
         path c(s) = {centre}\n\
         robot a {{ path = c + body({offset}); start = (0, 0, 0) }}\n\
         controller kinematic {{ k1 = 1; k2 = 1 }}\n\
         sync {{ eps_omega = 0.1; omega0(t) = 1 }}\n"
    )
}

/// Lines, sinusoids and circles: the shapes the hot path runs without its interpreter.
fn sinusoid() -> impl Strategy<Value = (String, String)> {
    let coef = || -3.0f64..3.0;
    // Without the `a s` term the code is two `sin_cos` of affine arguments and
    // affine outputs (the specialised shape); with it, an interpreted sum.
    (any::<bool>(), coef(), coef(), coef(), 0.05f64..2.0, coef(), coef(), 0.05f64..2.0, coef()).prop_map(
        |(line, a, b, c, w, p, d, w2, e)| {
            let a = if line { format!("({a})*s + ") } else { String::new() };
            (format!("{a}({b}) + ({c})*cos(({w})*s + ({p}))"), format!("({d})*sin(({w2})*s) - ({e})"))
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// The specialised evaluation of those shapes gives the generic interpreter's bits.
    #[test]
    fn sinusoids_evaluate_like_the_interpreter((x, y) in sinusoid(), s in -50.0f64..50.0) {
        let comp = ok(&common::file_with_path(&x, &y));
        let fast = comp.scenario().formation().robots[0].path.derivatives(s, 4);
        let generic = comp.program.eval_path::<f64>(0, s, 4);
        for k in 0..=4 {
            prop_assert_eq!(fast[k].x.to_bits(), generic[k][0].to_bits(), "order {} of ({}, {})", k, &x, &y);
            prop_assert_eq!(fast[k].y.to_bits(), generic[k][1].to_bits(), "order {} of ({}, {})", k, &x, &y);
        }
    }

    /// Jets on the centre's derivatives give the symbolic derivatives of
    /// ξ₀ + R(θ₀) l, orders 0 to 4, to rounding.
    #[test]
    fn body_frame_jets_match_the_symbolic_derivatives(c in centre(), l in offset(), s in -10.0f64..10.0) {
        let comp = ok(&body_file(&c, &l));
        let path = &comp.scenario().formation().robots[0].path;
        prop_assert_eq!(path.max_order(), 4);
        let jets = path.derivatives(s, 4);
        let symbolic = comp.program.eval_path::<f64>(0, s, 4);
        for k in 0..=4 {
            for (a, b) in [(jets[k].x, symbolic[k][0]), (jets[k].y, symbolic[k][1])] {
                prop_assert!((a - b).abs() <= 1e-10 * (1.0 + b.abs()),
                    "order {k} of {c} + body({l}) at s = {s}: jets {a} vs symbolic {b}");
            }
        }
        // Lower orders alone give the same values.
        let two = path.derivatives(s, 2);
        for k in 0..=2 {
            prop_assert_eq!(two[k], jets[k]);
        }
    }

    /// Robots at constant world-frame offsets share one code; each path is that
    /// code plus its offset, bit for bit what the robot's own code gave, and its
    /// interval evaluation still encloses it.
    #[test]
    fn world_offsets_share_one_code(c in centre(), dy in proptest::collection::vec(-3.0f64..3.0, 1..6), s in -10.0f64..10.0) {
        let mut src = format!("formation \"t\"\npath c(s) = {c}\n");
        for (i, d) in dy.iter().enumerate() {
            src += &format!("robot r{i} {{ path = c + world(0.25, {d}); start = (0, 0, 0) }}\n");
        }
        src += "controller kinematic { k1 = 1; k2 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n";
        let comp = ok(&src);
        prop_assert_eq!(comp.program.code_count(), 1);
        for (i, r) in comp.scenario().formation().robots.iter().enumerate() {
            let (base, off) = r.path.split_offset().expect("a constant offset is split");
            let mut d = base.derivatives(s, 3);
            d[0] += off;
            prop_assert_eq!(&d, &r.path.derivatives(s, 3));
            let generic = comp.program.eval_path::<f64>(i, s, 3);
            let iv = comp.program.eval_interval(i, Interval::point(s), 3);
            for k in 0..=3 {
                prop_assert_eq!(d[k].x.to_bits(), generic[k][0].to_bits());
                prop_assert_eq!(d[k].y.to_bits(), generic[k][1].to_bits());
                prop_assert!(iv[k][0].contains(d[k].x) && iv[k][1].contains(d[k].y));
            }
        }
    }
}

#[test]
fn body_frame_path_keeps_its_symbolic_text_and_interval_code() {
    let comp = ok(&body_file("(0.1*s - 3.5, 0.5*cos(0.1*s))", "0, 1"));
    let (x, _) = comp.derivatives_text(0, 0);
    assert!(x.contains("sqrt"), "{x}");
    let iv = comp.program.eval_interval(0, Interval::new(1.0, 1.5), 3);
    let f = comp.scenario().formation().robots[0].path.derivatives(1.25, 3);
    for k in 0..=3 {
        assert!(iv[k][0].contains(f[k].x) && iv[k][1].contains(f[k].y), "order {k}");
    }
}
