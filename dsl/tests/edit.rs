//! `edit::write_gains`: values replaced at their AST spans, every other byte kept,
//! braces and settings inside comments (the language's only comments are `//`)
//! never mistaken for blocks or values.

mod common;

use common::ok;
use formation_dsl::ast::Span;
use formation_dsl::edit::{write_gains, EditError, GainEdit};
use formation_dsl::Compiled;
use proptest::prelude::*;

/// A kinematic file whose comments hold braces and gain settings, in and around the
/// controller block (a text scan that counts braces would stop at the wrong `}`).
const COMMENTED: &str = "\
// { k1 = 3; k2 = 4 } a block in a comment
formation \"commented\"
path p(s) = (0.1*s, 0)   // } closes nothing
robot r1 { path = p; start = (0, 0, 0) } // k1 = 3
robot r2 { path = p + world(0, 1); start = (0, 1, 0) }
controller kinematic { // } eps_omega = 7 {
  // k1 = 3 here is a comment
  k1 = 150 // { k2 = 5
  k2 = 70; gamma = 1 }
sync {
  eps_omega = 0.12   // k1 = 3 }
  omega0(t) = 5
  kappa1 = 0.5; kappa3 = 0.5
}
";

const DYNAMIC: &str = include_str!("dynamic.formation");

fn compile(src: &str) -> Compiled {
    ok(src)
}

fn kinematic(k1: f64, k2: f64, eps: f64) -> GainEdit {
    GainEdit { k1: Some(k1), k2: Some(k2), eps_omega: Some(eps), k1_diag: None }
}

#[test]
fn braces_and_settings_in_comments_are_left_alone() {
    let c = compile(COMMENTED);
    let written = write_gains(&c, COMMENTED, &kinematic(12.5, 0.25, 0.0625)).unwrap();
    let want = COMMENTED
        .replace("  k1 = 150 //", "  k1 = 12.5 //")
        .replace("  k2 = 70;", "  k2 = 0.25;")
        .replace("eps_omega = 0.12 ", "eps_omega = 0.0625 ");
    assert_eq!(written, want);
    let w = compile(&written);
    for r in &w.scenario().formation().robots {
        assert_eq!((r.gains.k1, r.gains.k2), (12.5, 0.25));
    }
    assert_eq!(w.scenario().formation().sync.eps_omega, 0.0625);
}

#[test]
fn an_empty_edit_changes_nothing() {
    let c = compile(COMMENTED);
    assert_eq!(write_gains(&c, COMMENTED, &GainEdit::default()).unwrap(), COMMENTED);
}

#[test]
fn k1_is_written_in_the_controller_and_in_every_robot_that_sets_its_own() {
    let c = compile(DYNAMIC);
    let edit = GainEdit { k1_diag: Some([6.326, 7.5]), ..GainEdit::default() };
    let written = write_gains(&c, DYNAMIC, &edit).unwrap();
    let want = DYNAMIC
        .replace("K1 = diag(25, 35)", "K1 = diag(6.326, 7.5)")
        .replace("K1 = diag(5, 6)", "K1 = diag(6.326, 7.5)");
    assert_eq!(written, want);
    let w = compile(&written);
    for d in w.scenario().dynamics().unwrap() {
        assert_eq!((d.k1[(0, 0)], d.k1[(1, 1)]), (6.326, 7.5));
    }
    // r2's own k1 stays: only the controller's k1 is written.
    let edit = GainEdit { k1: Some(0.08), k2: Some(0.17), eps_omega: Some(0.13), k1_diag: None };
    let written = write_gains(&c, DYNAMIC, &edit).unwrap();
    let want = DYNAMIC
        .replace("k1 = 0.04; k2 = 2;", "k1 = 0.08; k2 = 0.17;")
        .replace("eps_omega = 0.1;", "eps_omega = 0.13;");
    assert_eq!(written, want, "K1 is left alone when not asked for");
    let w = compile(&written);
    let k1: Vec<f64> = w.scenario().formation().robots.iter().map(|r| r.gains.k1).collect();
    assert_eq!(k1, [0.08, 0.5, 0.08]);
}

#[test]
fn a_gain_the_controller_does_not_set_is_an_error() {
    let src = COMMENTED
        .replace("k2 = 70; gamma = 1 }", "gamma = 1 }")
        .replace("start = (0, 0, 0) }", "start = (0, 0, 0); k2 = 2 }");
    let src = src.replace("start = (0, 1, 0) }", "start = (0, 1, 0); k2 = 2 }");
    let c = compile(&src);
    let e = write_gains(&c, &src, &kinematic(1.0, 2.0, 0.1)).unwrap_err();
    assert_eq!(e, EditError::MissingSetting { key: "k2", block: "controller" });
    assert_eq!(e.to_string(), "cannot write the gains: no `k2 = ` in the controller block");
    // Only asked-for gains are looked for.
    let edit = GainEdit { k1: Some(3.0), ..GainEdit::default() };
    assert!(write_gains(&c, &src, &edit).unwrap().contains("k1 = 3 //"));

    // K1 in every robot but not in the controller.
    let src = DYNAMIC
        .replace("  K1 = diag(25, 35)\n", "")
        .replace("nu0 = (0.1, -0.2)", "K1 = diag(1, 2)")
        .replace("model = etsro;", "model = etsro; K1 = diag(3, 4);");
    let c = compile(&src);
    let edit = GainEdit { k1_diag: Some([1.0, 1.0]), ..GainEdit::default() };
    let e = write_gains(&c, &src, &edit).unwrap_err();
    assert_eq!(e, EditError::MissingSetting { key: "K1", block: "controller" });
}

#[test]
fn a_file_without_a_controller_is_an_error_for_controller_gains_only() {
    let src =
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0); k1 = 1; k2 = 1 }\n\
               sync { eps_omega = 0.1; omega0(t) = 1 }\n";
    let c = compile(src);
    let e = write_gains(&c, src, &kinematic(1.0, 2.0, 0.1)).unwrap_err();
    assert_eq!(e, EditError::NoController);
    assert_eq!(e.to_string(), "cannot write the gains: no controller block");
    let edit = GainEdit { eps_omega: Some(0.05), ..GainEdit::default() };
    assert_eq!(write_gains(&c, src, &edit).unwrap(), src.replace("0.1;", "0.05;"));
}

#[test]
fn another_source_text_is_refused() {
    let c = compile(COMMENTED);
    let other = COMMENTED.replace("commented", "other");
    assert_eq!(write_gains(&c, &other, &kinematic(1.0, 1.0, 0.1)), Err(EditError::OtherSource));
}

/// Gains as `tune` writes them: positive, 4 significant digits, over several decades.
fn tuned_gain(lo_exp: i32, hi_exp: i32) -> impl Strategy<Value = f64> {
    (1000u32..10_000, lo_exp..hi_exp).prop_map(|(m, e)| format!("{m}e{}", e - 3).parse().unwrap())
}

/// k1, k2, ε_ω and diag(K1) for one edit.
fn gain_edit() -> impl Strategy<Value = (f64, f64, f64, [f64; 2])> {
    (tuned_gain(-2, 3), tuned_gain(-2, 3), tuned_gain(-3, 0), [tuned_gain(-1, 2), tuned_gain(-1, 2)])
}

/// The written values are at the new file's spans, and the text between spans is
/// the original's between the original spans.
fn assert_only_spans_changed(before: &str, old: &[Span], after: &str, new: &[Span], values: &[String]) {
    let (mut a, mut b) = (0, 0);
    for ((o, n), v) in old.iter().zip(new).zip(values) {
        // The spans are the values alone, never a trailing comment.
        assert!(!before[o.start..o.end].contains("//") && !before[o.start..o.end].ends_with(' '));
        assert_eq!(&before[a..o.start], &after[b..n.start]);
        assert_eq!(&after[n.start..n.end], v);
        (a, b) = (o.end, n.end);
    }
    assert_eq!(&before[a..], &after[b..]);
}

/// The spans `write_gains` edits, in file order, for a kinematic edit.
fn kinematic_spans(c: &Compiled) -> Vec<Span> {
    let g = c.source.controller_gains;
    let mut v: Vec<Span> =
        [g.k1.unwrap(), g.k2.unwrap(), c.source.eps_omega].map(|s| c.source.value_span(s)).to_vec();
    v.sort_by_key(|s| s.start);
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn written_files_compile_to_exactly_the_written_gains((k1, k2, eps, _) in gain_edit()) {
        let c = compile(COMMENTED);
        let written = write_gains(&c, COMMENTED, &kinematic(k1, k2, eps)).unwrap();
        let w = compile(&written);
        for r in &w.scenario().formation().robots {
            prop_assert_eq!((r.gains.k1, r.gains.k2), (k1, k2));
        }
        prop_assert_eq!(w.scenario().formation().sync.eps_omega, eps);
        // File order here: k1, k2 (controller), then eps_omega (sync).
        let values = [k1, k2, eps].map(|x| format!("{x}"));
        assert_only_spans_changed(COMMENTED, &kinematic_spans(&c), &written, &kinematic_spans(&w), &values);
    }

    #[test]
    fn written_k1_compiles_to_exactly_the_written_diagonal((k1, k2, eps, [a, b]) in gain_edit()) {
        let src = DYNAMIC.replace("K1 = diag(25, 35)", "K1 = diag(25, 35)   // } torque { k1 = 3");
        let c = compile(&src);
        let edit = GainEdit { k1: Some(k1), k2: Some(k2), eps_omega: Some(eps), k1_diag: Some([a, b]) };
        let written = write_gains(&c, &src, &edit).unwrap();
        let w = compile(&written);
        for d in w.scenario().dynamics().unwrap() {
            prop_assert_eq!((d.k1[(0, 0)], d.k1[(1, 1)]), (a, b));
        }
        prop_assert_eq!(w.scenario().formation().sync.eps_omega, eps);
        prop_assert_eq!(w.scenario().formation().robots[0].gains.k1, k1);
        prop_assert_eq!(w.scenario().formation().robots[0].gains.k2, k2);
        // In file order: r2's K1, the controller's k1, k2 and K1, then eps_omega.
        let spans = |c: &Compiled| {
            let g = c.source.controller_gains;
            let r2 = c.source.robots[1].gains.k1_matrix.unwrap();
            [r2, g.k1.unwrap(), g.k2.unwrap(), g.k1_matrix.unwrap(), c.source.eps_omega]
                .map(|s| c.source.value_span(s))
        };
        let k = format!("diag({a}, {b})");
        let values = [k.clone(), format!("{k1}"), format!("{k2}"), k, format!("{eps}")];
        assert_only_spans_changed(&src, &spans(&c), &written, &spans(&w), &values);
    }
}
