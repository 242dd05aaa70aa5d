//! End-to-end tests of `formation verify`: claims listed, exit statuses, JSON schema.

use std::path::PathBuf;
use std::process::{Command, Output};

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .output()
        .expect("run formation")
}

const CLAIM_IDS: [&str; 6] = [
    "assumption1.regular",
    "eq21.gain_condition",
    "eq19.lyapunov",
    "eq22.s_rate",
    "theorem2.simulation",
    "formation.sanity",
];

fn json_report(args: &[&str]) -> (Option<i32>, serde_json::Value) {
    let mut all = vec!["verify", "--json"];
    all.extend_from_slice(args);
    let o = formation(&all);
    let doc = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    (o.status.code(), doc)
}

fn status_of<'a>(doc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    let claims = doc["claims"].as_array().expect("claims");
    let c = claims.iter().find(|c| c["id"] == id).unwrap_or_else(|| panic!("no claim {id}"));
    &c["status"]
}

#[test]
fn fig4_passes_with_every_claim_listed() {
    let o = formation(&["verify", "examples/fig4.formation", "--samples", "2000"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for id in CLAIM_IDS {
        assert!(out.contains(id), "{id} missing from\n{out}");
    }
    // Erratum 8 shows as a warning, not a refutation.
    assert!(out.contains("1.4774"), "{out}");
}

/// Removes the timings (`elapsed_ms`) from a JSON report.
fn strip(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("elapsed_ms");
            m.values_mut().for_each(strip);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

#[test]
fn json_report_follows_the_schema_and_is_deterministic() {
    let (code, doc) = json_report(&["examples/fig5.formation", "--samples", "2000", "--seed", "7"]);
    assert_eq!(code, Some(0));
    let errors = formation_verify::schema::validate_report(&doc);
    assert!(errors.is_empty(), "schema violations: {errors:?}");
    assert_eq!(doc["seed"], 7);
    for id in CLAIM_IDS {
        let s = status_of(&doc, id);
        assert!(s == "proved" || s == "held", "{id}: {s}");
    }
    // Same seed, same report apart from elapsed_ms.
    let (_, again) = json_report(&["examples/fig5.formation", "--samples", "2000", "--seed", "7"]);
    let (mut a, mut b) = (doc, again);
    strip(&mut a);
    strip(&mut b);
    assert_eq!(a, b);
}

#[test]
fn files_made_to_fail_exit_1_naming_the_claim_and_counterexample() {
    let (code, doc) = json_report(&["tests/verify/cusp.formation", "--samples", "500"]);
    assert_eq!(code, Some(1));
    assert_eq!(status_of(&doc, "assumption1.regular"), "refuted");
    let c = doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == "assumption1.regular").unwrap();
    assert_eq!(c["counterexample"]["robot"], "r1");
    assert_eq!(c["counterexample"]["s"].as_f64(), Some(0.0));

    let (code, doc) = json_report(&["tests/verify/eps-too-large.formation", "--samples", "500"]);
    assert_eq!(code, Some(1));
    assert_eq!(status_of(&doc, "eq21.gain_condition"), "refuted");

    let (code, doc) = json_report(&["tests/verify/coincident-starts.formation", "--samples", "500"]);
    assert_eq!(code, Some(1));
    assert_eq!(status_of(&doc, "formation.sanity"), "refuted");
}

#[test]
fn only_selects_claims_and_rejects_unknown_ids() {
    let (code, doc) =
        json_report(&["examples/fig4.formation", "--only", "eq21.gain_condition,formation.sanity"]);
    assert_eq!(code, Some(0));
    let ids: Vec<&str> =
        doc["claims"].as_array().unwrap().iter().map(|c| c["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["eq21.gain_condition", "formation.sanity"]);
    let o = formation(&["verify", "examples/fig4.formation", "--only", "eq99.nothing"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown claim `eq99.nothing`"));
}

#[test]
fn input_errors_are_exit_2() {
    let o = formation(&["verify", "tests/inputs/errors/syntax.formation"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected `=` after `k1`"));
}

#[test]
fn etsro_files_pass_with_the_dynamic_claims_and_eq37_refuted() {
    for file in ["examples/etsro-experiment1.formation", "examples/etsro-experiment2.formation"] {
        let (code, doc) = json_report(&[file, "--samples", "1000"]);
        assert_eq!(code, Some(0), "{file}");
        assert!(formation_verify::schema::validate_report(&doc).is_empty());
        for id in [
            "model.structure",
            "projection.a",
            "projection.b",
            "projection.c",
            "projection.d",
            "eq36.v2_decrease",
        ] {
            let s = status_of(&doc, id);
            assert!(s == "proved" || s == "held", "{file} {id}: {s}");
        }
        // The paper's (37): printed, true but vacuous; intended, refuted by a found state.
        assert_eq!(status_of(&doc, "eq37.printed"), "proved");
        assert_eq!(status_of(&doc, "eq37.intended"), "refuted");
        let c = doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == "eq37.intended").unwrap();
        assert!(c["counterexample"]["state"].is_array());
        assert_eq!(c["origin"], "paper");
    }
    // Kinematic files: the dynamic claims do not apply.
    let (_, doc) = json_report(&["examples/fig4.formation", "--samples", "500"]);
    assert_eq!(status_of(&doc, "eq36.v2_decrease"), "not_applicable");
}

#[test]
fn formation_threads_does_not_change_the_report_and_is_validated() {
    let run = |threads: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_formation"))
            .args([
                "verify",
                "--json",
                "tests/verify/eps-too-large.formation",
                "--samples",
                "6200",
                "--seed",
                "3",
            ])
            .args(["--only", "eq19.lyapunov,eq22.s_rate"])
            .env("FORMATION_THREADS", threads)
            .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
            .output()
            .expect("run formation");
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let untimed = |text: &str| {
        let mut v: serde_json::Value = serde_json::from_str(text).expect("JSON report");
        strip(&mut v);
        v
    };
    let (code, serial, _) = run("1");
    assert_eq!(code, Some(1));
    let serial = untimed(&serial);
    assert_eq!(status_of(&serial, "eq22.s_rate"), "refuted");
    for threads in ["2", "3"] {
        let (code, parallel, _) = run(threads);
        assert_eq!(code, Some(1));
        assert_eq!(untimed(&parallel), serial, "FORMATION_THREADS={threads}");
    }
    for bad in ["0", "many"] {
        let (code, _, err) = run(bad);
        assert_eq!(code, Some(2), "FORMATION_THREADS={bad}: {err}");
        assert!(err.contains("FORMATION_THREADS") && err.contains("positive number of threads"), "{err}");
    }
}

/// The builds for FMA and AVX2 (picked where the CPU has them) and the baseline ones
/// (`FORMATION_BASELINE`) give the same report, bit for bit: on the branch-and-bound
/// claims over paths (body-frame circles, whose |ξ'|² is constant; an atan2 kink; a
/// square root at the edge of its domain), and on the certificates whose barrier
/// kernels and vertex test are built twice (`cert.local_rate`, `cert.sampled`).
#[test]
fn the_baseline_build_gives_the_same_report() {
    let run = |file: &str, only: &str, baseline: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_formation"));
        c.args(["verify", file, "--json", "--only", only])
            .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
        if baseline {
            c.env("FORMATION_BASELINE", "1");
        }
        let o = c.output().expect("run formation");
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stderr)));
        strip(&mut v);
        (o.status.code(), v)
    };
    let path_claims = "assumption1.regular,cert.bounds,formation.sanity";
    for (file, only) in [
        ("examples/diamond-circle.formation", path_claims),
        ("tests/verify/atan2-kink.formation", path_claims),
        ("tests/verify/sqrt-edge.formation", path_claims),
        ("examples/fig4-tuned-sampled.formation", "cert.local_rate,cert.sampled"),
    ] {
        let (wide, baseline) = (run(file, only, false), run(file, only, true));
        assert_eq!(wide, baseline, "{file}");
        assert!(wide.1["claims"].as_array().is_some_and(|c| !c.is_empty()), "{file}");
    }
}

/// `--margins` (with `--only`): cert.sampled's delay and period margins in JSON (with
/// their intervals) and as a table after the claim lines; without it, null.
#[test]
fn margins_of_the_sampled_certificate() {
    let file = "tests/verify/line-sampled.formation";
    let (code, doc) = json_report(&[file, "--only", "cert.sampled", "--margins"]);
    assert_eq!(code, Some(0));
    let claim = &doc["claims"][0];
    assert_eq!(claim["id"], "cert.sampled");
    assert_eq!(claim["status"], "proved");
    for key in ["max_delay", "max_sample_period"] {
        let m = &claim["evidence"][key];
        let value = m["value"].as_f64().unwrap_or_else(|| panic!("{key}: {m}"));
        let on = m["proved_on"].as_array().unwrap();
        assert_eq!(on[1].as_f64(), Some(value));
        let intervals = m["intervals"].as_array().unwrap();
        assert!(!intervals.is_empty(), "{key}");
        // Contiguous from the start to the value, each with ρ < 1.
        assert_eq!(intervals[0]["lo"], on[0]);
        for w in intervals.windows(2) {
            assert_eq!(w[0]["hi"], w[1]["lo"]);
        }
        assert_eq!(intervals.last().unwrap()["hi"].as_f64(), Some(value));
        assert!(intervals.iter().all(|i| i["rho"].as_f64().unwrap() < 1.0));
    }
    assert_eq!(claim["evidence"]["max_delay"]["proved_on"][0], 0.0);
    assert_eq!(claim["evidence"]["max_sample_period"]["proved_on"][0], 0.1);
    let o = formation(&["verify", file, "--only", "cert.sampled", "--margins"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("cert.sampled margins (S proved on every value of the range):"), "{text}");
    assert!(
        text.contains("  max_delay          D* = ") && text.contains("  max_sample_period  T* = "),
        "{text}"
    );
    let (_, doc) = json_report(&[file, "--only", "cert.sampled"]);
    assert!(doc["claims"][0]["evidence"]["max_delay"].is_null());
    assert!(!String::from_utf8_lossy(&formation(&["verify", file, "--only", "cert.sampled"]).stdout)
        .contains("margins"));
}

/// Starts on their paths: sqrt(2c) ≈ 6e-162, Clarabel stops on G (NumericalError), and
/// the closed form answers in `verify` and `tune` (both failed before).
#[test]
fn starts_on_their_paths_get_gains_from_the_closed_form() {
    let (code, doc) = json_report(&["tests/verify/on-their-paths.formation"]);
    assert_eq!(code, Some(0), "{doc}");
    assert_eq!(status_of(&doc, "cert.gains"), "proved");
    let claims = doc["claims"].as_array().expect("claims");
    let g = claims.iter().find(|c| c["id"] == "cert.gains").expect("cert.gains");
    assert!(g["evidence"]["radius"].as_f64().unwrap() < 1e-100, "{g}");
    let by = g["evidence"]["answered_by"].as_str().unwrap_or_default();
    assert!(by.starts_with("the closed form (Clarabel: "), "{g}");
    let o = formation(&["tune", "tests/verify/on-their-paths.formation"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("// G answered by its closed form"), "{out}");
}
