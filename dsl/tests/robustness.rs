//! Bad input never panics, hangs or grows without bound.

mod common;
use common::minimal;

use formation_dsl::compile;
use proptest::prelude::*;

const FIG4: &str = include_str!("fig4.formation");

/// Characters the grammar cares about, plus a few it does not.
fn source_char() -> impl Strategy<Value = char> {
    proptest::sample::select(
        "abcdefghijklmnopqrstuvwxyz_0123456789.e+-*/^(){},;=\"\n\t /Γ#!".chars().collect::<Vec<_>>(),
    )
}

/// Random text.
fn random_source() -> impl Strategy<Value = String> {
    proptest::collection::vec(source_char(), 0..200).prop_map(|v| v.into_iter().collect())
}

/// A dynamic file with every form of the dynamic syntax.
const DYNAMIC: &str = include_str!("dynamic.formation");

/// `base` with a few characters inserted, deleted or replaced.
fn mutated(base: &'static str) -> impl Strategy<Value = String> {
    proptest::collection::vec((0usize..base.len(), 0u8..3, source_char()), 1..6).prop_map(move |edits| {
        let mut chars: Vec<char> = base.chars().collect();
        for (at, kind, ch) in edits {
            let at = at % (chars.len() + 1);
            match kind {
                0 => chars.insert(at, ch),
                1 if at < chars.len() => {
                    chars.remove(at);
                }
                _ if at < chars.len() => chars[at] = ch,
                _ => {}
            }
        }
        chars.into_iter().collect()
    })
}

/// The Fig. 4 file with a few characters inserted, deleted or replaced.
fn mutated_fig4() -> impl Strategy<Value = String> {
    mutated(FIG4)
}

/// Pieces of the dynamic syntax, right and wrong.
const SNIPPETS: [&str; 24] = [
    "controller dynamic { k1 = 1; k2 = 1 }",
    "K1 = diag(25, 35)",
    "K1 = diag(0, 1)",
    "model = etsro",
    "model = etsr",
    "model { r = 0.04; d11 = 0.06 }",
    "model { r = -1; I_W = 2 }",
    "nu0 = (0.1, 0)",
    "nu0 = (1, 2, 3)",
    "adapt { gain = diag(1, 1, 1, 1, 1, 1); layer = 0.1; true_within = relative(0.5); initial = nominal }",
    "adapt { gain = matrix((1, 2), (3)) }",
    "gain = matrix((1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0), (0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, -1))",
    "gain = diag(1e308, 1e308, 1e308, 1e308, 1e308, 1e308)",
    "layer = (0.1, 0.1, 0.1, 0.1, 0.1, 0)",
    "true_within = relative(-1)",
    "true_within = absolute((0, 1), (0, 1), (0, 1), (0, 1), (0, 1), (0, 1))",
    "true_within = relative(1e308)",
    "initial = nominal * 1e308",
    "initial = nominal * 0",
    "initial = (1, 2, 3, 4, 5, 6)",
    "initial = nominal + nominal",
    "tau_max = 2",
    "adapt = 1",
    "model(t) = 1",
];

/// `base` with a few snippets spliced in at random places.
fn spliced(base: &'static str) -> impl Strategy<Value = String> {
    proptest::collection::vec((0usize..base.len(), 0usize..SNIPPETS.len(), 0u8..3), 1..5).prop_map(
        move |edits| {
            let mut text = base.to_string();
            for (at, which, sep) in edits {
                let mut at = at % (text.len() + 1);
                while !text.is_char_boundary(at) {
                    at -= 1;
                }
                let sep = ["\n", "; ", " "][sep as usize];
                text.insert_str(at, &format!("{sep}{}{sep}", SNIPPETS[which]));
            }
            text
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn random_text_is_answered_not_panicked_on(src in random_source()) {
        if let Err(d) = compile("fuzz.formation", &src) {
            let text = d.render_plain();
            prop_assert!(text.contains("fuzz.formation") || text.contains("×"));
        }
    }

    #[test]
    fn mutated_files_are_answered_not_panicked_on(
        src in prop_oneof![mutated_fig4(), mutated(DYNAMIC), spliced(FIG4), spliced(DYNAMIC)]
    ) {
        match compile("fuzz.formation", &src) {
            Ok(c) => {
                prop_assert!(!c.scenario().formation().robots.is_empty());
                if let Some(d) = c.scenario().dynamics() {
                    prop_assert_eq!(d.len(), c.scenario().formation().robots.len());
                    for r in d {
                        for (j, b) in r.bounds.iter().enumerate() {
                            prop_assert!(b.contains_estimate(r.initial_estimate[j]));
                            prop_assert!(b.contains_true(r.plant.theta()[j]));
                            prop_assert!(b.layer > 0.0 && b.radius >= 0.0);
                        }
                        prop_assert!(r.gain.cholesky().is_some());
                        prop_assert!(r.k1[(0, 0)] > 0.0 && r.k1[(1, 1)] > 0.0);
                    }
                }
            }
            Err(d) => {
                let text = d.render_plain();
                prop_assert!(!text.contains("Rule::"), "raw rule names leaked:\n{}", text);
            }
        }
    }
}

/// Runs on a thread with the 2 MiB stack of a test thread (explicitly).
fn on_small_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new().stack_size(2 << 20).spawn(f).unwrap().join().unwrap();
}

#[test]
fn deep_parentheses_are_an_error_not_a_stack_overflow() {
    on_small_stack(|| {
        let src = minimal(&format!("const a = {}1{}\n", "(".repeat(100_000), ")".repeat(100_000)));
        let e = compile("t", &src).unwrap_err().render_plain();
        assert!(e.contains("nesting is too deep"), "{e}");
        let src = minimal(&format!("const a = {}1{}\n", "sin(".repeat(5_000), ")".repeat(5_000)));
        assert!(compile("t", &src).is_err());
    });
}

#[test]
fn long_operator_chains_are_an_error_or_fine_never_a_crash() {
    on_small_stack(|| {
        let src = minimal(&format!("const a = {}1\n", "-".repeat(100_000)));
        let e = compile("t", &src).unwrap_err().render_plain();
        assert!(e.contains("too deeply nested"), "{e}");
        let src = minimal(&format!("const a = 1{}\n", " + 1".repeat(100_000)));
        assert!(compile("t", &src).is_err());
        let src = minimal(&format!("const a = 2{}\n", "^1".repeat(100_000)));
        assert!(compile("t", &src).is_err());
        // Moderate chains are fine.
        let src = minimal(&format!("const a = 1{}\nsimulate {{ t_end = a }}\n", " + 1".repeat(500)));
        assert_eq!(compile("t", &src).unwrap().scenario().simulation().t_end, 501.0);
    });
}

#[test]
fn exponential_growth_hits_the_graph_limit() {
    on_small_stack(|| {
        // Each fn doubles the expression; distinct arguments defeat sharing.
        let mut fns = String::from("fn f0(x) = sin(x)\n");
        for i in 1..40 {
            fns.push_str(&format!("fn f{i}(x) = f{}(sin(x)) * f{}(cos(x))\n", i - 1, i - 1));
        }
        let src = minimal("").replace("path p(s) = (s, 0)", &format!("{fns}path p(s) = (f39(s), 0)"));
        let start = std::time::Instant::now();
        let Err(e) = compile("t", &src) else { panic!("compiled a 2^39-leaf expression") };
        let e = e.render_plain();
        assert!(e.contains("the expressions are too large"), "{e}");
        assert!(start.elapsed().as_secs() < 60);
    });
}

#[test]
fn empty_and_blank_files() {
    for src in ["", "\n\n", "// only a comment", "formation", "formation \"x"] {
        let e = compile("t", src).unwrap_err().render_plain();
        assert!(!e.is_empty());
    }
}
