//! `verify` on real `.formation` files: the examples pass, the files under
//! `tests/verify/` fail with the right claim and counterexample.

use std::path::PathBuf;

use formation_verify::{verify, Report, Status, Verdict, VerifyOptions};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(rel: &str, samples: u64) -> Report {
    let path = root().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let compiled = formation_dsl::compile(rel, &text).unwrap_or_else(|e| panic!("{rel}: {e:?}"));
    let options = VerifyOptions { file: rel.into(), samples: Some(samples), ..VerifyOptions::default() };
    verify(compiled.scenario(), &options).unwrap()
}

fn status(r: &Report, id: &str) -> Status {
    r.claims.iter().find(|c| c.id == id).unwrap().status
}

#[test]
fn the_paper_examples_pass() {
    for f in ["examples/fig4.formation", "examples/fig5.formation", "examples/fig4-tuned.formation"] {
        let r = run(f, 2000);
        assert_eq!(r.claims.len(), formation_verify::CLAIMS.len());
        for c in &r.claims {
            // cert.gains is not applicable without `limits { v_max, omega_max }`,
            // cert.sampled without `sample_period`, the safety claims without a filter.
            let dynamic_only = formation_verify::CLAIMS.iter().any(|i| i.id == c.id && i.dynamic_only)
                || c.id == "cert.gains"
                || c.id == "cert.sampled"
                || c.id.starts_with("safety.");
            let na = dynamic_only && c.status == Status::NotApplicable;
            assert!(matches!(c.status, Status::Proved | Status::Held) || na, "{f}: {}", r.render_human());
        }
        assert_eq!(r.verdict(), Verdict::Passed, "{f}");
        let json: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        assert!(formation_verify::schema::validate_report(&json).is_empty(), "{f}");
    }
}

#[test]
fn the_files_made_to_fail_name_the_right_claim() {
    let r = run("tests/verify/cusp.formation", 500);
    assert_eq!(status(&r, "assumption1.regular"), Status::Refuted);
    let c = r.claims.iter().find(|c| c.id == "assumption1.regular").unwrap();
    assert_eq!(c.counterexample.as_ref().unwrap()["s"].as_f64(), Some(0.0));
    assert_eq!(r.verdict(), Verdict::Failed);

    let r = run("tests/verify/eps-too-large.formation", 2000);
    assert_eq!(status(&r, "eq21.gain_condition"), Status::Refuted);
    assert_eq!(status(&r, "assumption1.regular"), Status::Proved);
    assert_eq!(r.verdict(), Verdict::Failed);

    let r = run("tests/verify/coincident-starts.formation", 500);
    assert_eq!(status(&r, "formation.sanity"), Status::Refuted);
    let c = r.claims.iter().find(|c| c.id == "formation.sanity").unwrap();
    assert_eq!(c.counterexample.as_ref().unwrap()["robots"], serde_json::json!(["r1", "r3"]));

    let r = run("tests/verify/too-close.formation", 500);
    assert_eq!(status(&r, "formation.sanity"), Status::Refuted);
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());
}

/// Runs only the claims `only` on a file.
fn run_only(rel: &str, only: &[&str]) -> Report {
    let path = root().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let compiled = formation_dsl::compile(rel, &text).unwrap_or_else(|e| panic!("{rel}: {e:?}"));
    let options = VerifyOptions {
        file: rel.into(),
        samples: Some(200),
        only: Some(only.iter().map(|s| s.to_string()).collect()),
        ..VerifyOptions::default()
    };
    verify(compiled.scenario(), &options).unwrap()
}

fn claim<'r>(r: &'r Report, id: &str) -> &'r formation_verify::ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap()
}

/// Jumps, kinks, poles and domain edges of the language's functions (issue 12, hole 1
/// and 4): nothing is proved from derivative enclosures across them, nothing refuted
/// without a re-checked witness, and the reason says where and which function.
#[test]
fn singular_functions_in_paths_are_neither_proved_nor_refuted_by_accident() {
    let regular = "assumption1.regular";
    // The path: continuous, |ξ'|² → 0 just after π; used to be proved (ε₁ ≥ 1.03).
    let r = run_only("tests/verify/atan2-kink.formation", &[regular]);
    let c = claim(&r, regular);
    assert_ne!(c.status, Status::Proved, "{}", r.render_human());
    let reason = c.reason.clone().unwrap_or_default();
    assert!(reason.contains("atan2 crosses its branch cut"), "{reason}");
    if c.status == Status::Refuted {
        // The witness lies just after π and re-checks below the floor.
        let s = c.counterexample.as_ref().unwrap()["s"].as_f64().unwrap();
        assert!(s > std::f64::consts::PI && s < std::f64::consts::PI + 1e-5, "{s}");
        assert!(c.counterexample.as_ref().unwrap()["speed2_upper"].as_f64().unwrap() <= 1e-12);
    }

    // A sawtooth: not continuous at π, 3π, …, though its language derivative is 1.
    let r = run_only("tests/verify/sawtooth.formation", &[regular, "cert.bounds", "cert.local_rate"]);
    let c = claim(&r, regular);
    assert_eq!(c.status, Status::Inconclusive, "{}", r.render_human());
    assert!(c.reason.as_ref().unwrap().contains("atan2 crosses its branch cut"), "{:?}", c.reason);
    for id in ["cert.bounds", "cert.local_rate"] {
        let c = claim(&r, id);
        assert_ne!(c.status, Status::Proved, "{id}: {}", r.render_human());
    }
    // The readable report wraps long lines: compare with the whitespace collapsed.
    let human = r.render_human().split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(human.contains("V̄ and Ω̄ are not certified"), "{}", r.render_human());

    // (s, exp s) over (0, 150): |ξ'|² ≥ 1, max ≈ 1e130; used to be refuted at s = 0.
    let r = run_only("tests/verify/exp-long-range.formation", &[regular]);
    assert_eq!(claim(&r, regular).status, Status::Proved, "{}", r.render_human());

    // (s, tan s) with a pole at π/2: used to be refuted at s = 0 as a stationary point.
    let r = run_only("tests/verify/tan-pole.formation", &[regular]);
    let c = claim(&r, regular);
    assert_eq!(c.status, Status::Inconclusive, "{}", r.render_human());
    let reason = c.reason.clone().unwrap();
    assert!(reason.contains("tan may reach a pole") && reason.contains("1.57079"), "{reason}");
    assert!(!reason.contains("stationary"), "{reason}");

    // sqrt at 0, acos at 1, s^1.5 at 0 (the start of s_range): used to be refuted at s = 1.
    let r = run_only("tests/verify/sqrt-edge.formation", &[regular]);
    let c = claim(&r, regular);
    assert_eq!(c.status, Status::Inconclusive, "{}", r.render_human());
    let reason = c.reason.clone().unwrap();
    assert!(reason.contains("s = 0") || reason.contains("s ∈ [0,"), "{reason}");
    assert!(reason.contains("sqrt") || reason.contains("acos") || reason.contains("power"), "{reason}");
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());
}

#[test]
#[ignore = "prints every example's report"]
fn print_examples() {
    let mut files: Vec<_> = std::fs::read_dir(root().join("examples"))
        .unwrap()
        .chain(std::fs::read_dir(root().join("tests/verify")).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "formation"))
        .collect();
    files.sort();
    for f in files {
        let rel = f.strip_prefix(root()).unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(&f).unwrap();
        if formation_dsl::compile(&rel, &text).is_err() {
            println!("{rel}: does not compile (yet)\n");
            continue;
        }
        println!("{}", run(&rel, 10_000).render_human());
    }
}
