//! Premises (issue 12): every claim states `depends_on`, and no claim is ever stronger
//! than its weakest premise (proved > held > inconclusive).

use std::path::PathBuf;

use formation_verify::{verify, Report, Status, Verdict, VerifyOptions};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run_text(name: &str, text: &str, only: Option<&[&str]>) -> Report {
    let compiled =
        formation_dsl::compile(name, text).unwrap_or_else(|e| panic!("{name}: {}", e.render_plain()));
    let options = VerifyOptions {
        file: name.into(),
        samples: Some(300),
        only: only.map(|o| o.iter().map(|s| s.to_string()).collect()),
        ..VerifyOptions::default()
    };
    verify(compiled.scenario(), &options).unwrap()
}

fn run(rel: &str) -> Report {
    let text = std::fs::read_to_string(root().join(rel)).unwrap();
    run_text(rel, &text, None)
}

fn claim<'a>(r: &'a Report, id: &str) -> &'a formation_verify::ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap_or_else(|| panic!("no claim {id}"))
}

fn strength(s: Status) -> u8 {
    match s {
        Status::Proved => 2,
        Status::Held => 1,
        _ => 0,
    }
}

/// The invariant, on one report: each claim is at most as strong as each premise that
/// applies, and lists exactly the premises of `formation_verify::premises`.
fn assert_premise_rule(r: &Report, dynamic: bool) {
    for c in &r.claims {
        let info = formation_verify::CLAIMS.iter().find(|i| i.id == c.id).unwrap();
        let want: Vec<String> =
            formation_verify::premises(info, dynamic).into_iter().map(String::from).collect();
        assert_eq!(c.depends_on, want, "{}: depends_on", c.id);
        if c.status == Status::NotApplicable {
            continue;
        }
        for p in &c.depends_on {
            let p = claim(r, p);
            if p.status == Status::NotApplicable {
                continue;
            }
            assert!(
                strength(c.status) <= strength(p.status),
                "{} is {:?} but its premise {} is {:?}",
                c.id,
                c.status,
                p.id,
                p.status
            );
        }
    }
}

#[test]
fn no_claim_is_stronger_than_its_weakest_premise() {
    let mut files: Vec<String> = Vec::new();
    for dir in ["examples", "tests/verify"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "formation") {
                files.push(format!("{dir}/{}", p.file_name().unwrap().to_string_lossy()));
            }
        }
    }
    files.sort();
    assert!(files.len() >= 10, "{files:?}");
    let mut weakened = 0;
    for f in &files {
        let text = std::fs::read_to_string(root().join(f)).unwrap();
        let r = run_text(f, &text, None);
        assert_premise_rule(&r, text.contains("controller dynamic"));
        weakened += r
            .claims
            .iter()
            .filter(|c| c.reason.as_deref().is_some_and(|m| m.starts_with("premise ")))
            .count();
        let json: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(json["schema_version"], 2);
        assert!(formation_verify::schema::validate_report(&json).is_empty(), "{f}");
    }
    // At least the (21) file weakens its dependants: the rule is exercised, not vacuous.
    assert!(weakened >= 3, "only {weakened} claims were weakened by a premise");
}

#[test]
fn a_failed_21_leaves_the_error_bounds_and_withdraws_the_input_bounds() {
    // ε_ω too large: (21) is refuted, so sᵢ may run backwards. V̇ ≤ 0 still holds while
    // the paths are regular, i.e. while every sᵢ stays in s_range: with the default
    // s_range (which starts at the start parameter) that is no time at all, so the
    // error bounds are inconclusive; with room behind the start they are proved for the
    // time the backward motion needs to use it up. The input bounds need (21) anyway.
    let r = run("tests/verify/eps-too-large.formation");
    assert_eq!(claim(&r, "eq21.gain_condition").status, Status::Refuted);
    let b = claim(&r, "cert.bounds");
    assert_eq!(b.status, Status::Inconclusive, "{}", r.render_human());
    assert!(b.reason.as_deref().unwrap().contains("may run backwards"), "{:?}", b.reason);
    let text = std::fs::read_to_string(root().join("tests/verify/eps-too-large.formation")).unwrap()
        + "verify { s_range = (-100, 200) }\n";
    let wide = run_text("wide.formation", &text, Some(&["cert.bounds", "cert.input_bounds"]));
    let b = claim(&wide, "cert.bounds");
    assert_eq!(b.status, Status::Proved, "{}", wide.render_human());
    // T* = (200 − 2)/(5 + 1.3) ≈ 31.43 before the backward limit (2 + 100)/0.05 = 2040.
    let h = b.evidence["horizon"].as_f64().unwrap();
    assert!(h <= 198.0 / 6.3 && h > 198.0 / 6.3 - 1e-9, "{h}");
    assert_eq!(claim(&wide, "cert.input_bounds").status, Status::Inconclusive);
    for id in ["cert.input_bounds", "cert.local_rate"] {
        let c = claim(&r, id);
        assert_eq!(c.status, Status::Inconclusive, "{id}: {}", r.render_human());
        assert_eq!(c.reason.as_deref(), Some("premise eq21.gain_condition is refuted"), "{id}");
        assert_eq!(c.evidence["without_premises"]["status"], "proved", "{id}: own verdict kept");
        assert!(c.counterexample.is_none(), "{id}");
    }
    // A refutation rests on its own witness: (22) is refuted by a state with ṡᵢ < 0.
    assert_eq!(claim(&r, "eq22.s_rate").status, Status::Refuted);
    assert!(!matches!(claim(&r, "theorem2.simulation").status, Status::Proved | Status::Held));
    assert_eq!(r.verdict(), Verdict::Failed);
}

#[test]
fn only_runs_the_premises_too() {
    let text = std::fs::read_to_string(root().join("tests/verify/eps-too-large.formation")).unwrap();
    let r = run_text("eps.formation", &text, Some(&["cert.input_bounds"]));
    assert_eq!(r.claims.len(), 1, "premises are run but not reported");
    assert_eq!(r.claims[0].status, Status::Inconclusive);
    assert_eq!(r.claims[0].depends_on, ["assumption1.regular", "eq21.gain_condition"]);
}

#[test]
fn the_level_is_the_largest_over_every_declared_start() {
    // A start box of r1 that lies beside (not around) the start would be an input error;
    // with the start inside, c covers both, so c ≥ V(t₀) of the start.
    let text = std::fs::read_to_string(root().join("examples/fig4-tuned.formation")).unwrap();
    let boxed = text.replacen(
        "start = (-4, 2, pi/4)",
        "start = (-4, 2, pi/4); start_box = ((-4.1, -3.9), (1.9, 2.1), (0.7, 0.9))",
        1,
    );
    assert_ne!(boxed, text, "fixture changed");
    let r = run_text("boxed.formation", &boxed, Some(&["cert.bounds"]));
    let e = &r.claims[0].evidence;
    let (c, c_start, c_box) =
        (e["c"].as_f64().unwrap(), e["c_start"].as_f64().unwrap(), e["c_box"].as_f64().unwrap());
    assert!(c >= c_start && c >= c_box && (c == c_start || c == c_box), "{e}");
}

#[test]
fn a_cancelled_verify_gives_no_report() {
    let compiled = formation_dsl::compile(
        "fig4.formation",
        &std::fs::read_to_string(root().join("examples/fig4.formation")).unwrap(),
    )
    .unwrap();
    let cancel = formation_core::Cancel::new();
    cancel.cancel();
    let scenario = compiled.scenario();
    let control = formation_verify::Control::new().with_cancel(cancel);
    let r = formation_verify::verify_with(scenario, &VerifyOptions::default(), control);
    assert_eq!(r.unwrap_err().to_string(), "cancelled at claim `assumption1.regular`: no report");
}
