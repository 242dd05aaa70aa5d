//! End-to-end tests of the safety filter (docs/theory.md section 11): the trajectory's
//! columns, `--no-safety`, the inactive filter passing the run bit for bit, and the
//! claims `verify` reports on the examples.

use std::path::PathBuf;
use std::process::{Command, Output};

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .output()
        .expect("run formation")
}

fn csv(args: &[&str]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut all = vec!["simulate"];
    all.extend_from_slice(args);
    let o = formation(&all);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).expect("utf-8");
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    (header, rows)
}

#[test]
fn a_filter_that_never_acts_leaves_the_trajectory_bit_for_bit() {
    let (fh, filtered) = csv(&["tests/safety/quiet.formation"]);
    let (uh, unfiltered) = csv(&["tests/safety/quiet.formation", "--no-safety"]);
    assert!(!uh.iter().any(|c| c.starts_with("safety.") || c.ends_with("_nom")), "{uh:?}");
    assert_eq!(filtered.len(), unfiltered.len());
    // Every unfiltered column is in the filtered file with the same text, row by row.
    let at: Vec<usize> = uh.iter().map(|c| fh.iter().position(|f| f == c).expect(c)).collect();
    let active = fh.iter().position(|c| c == "safety.active").expect("safety.active");
    for (f, u) in filtered.iter().zip(&unfiltered) {
        assert_eq!(f[active], "0");
        for (k, &j) in at.iter().enumerate() {
            assert_eq!(f[j], u[k], "column {} at t = {}", uh[k], u[0]);
        }
    }
    // The added columns: the nominal command equals the applied one.
    let v = fh.iter().position(|c| c == "r1.v").unwrap();
    let v_nom = fh.iter().position(|c| c == "r1.v_nom").unwrap();
    assert!(filtered.iter().all(|r| r[v] == r[v_nom]));
}

#[test]
fn fig4_tuned_safe_keeps_its_radius_and_reports_the_filter() {
    let o =
        formation(&["simulate", "examples/fig4-tuned-safe.formation", "--t-end", "15", "--format", "json"]);
    assert_eq!(o.status.code(), Some(0));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let s = &doc["summary"];
    let closest = s["min_distances"][0]["distance"].as_f64().unwrap();
    assert!(closest >= 0.5 - 1e-6, "{closest}");
    assert!(s["safety"]["active_fraction"].as_f64().unwrap() > 0.1);
    assert!(s["safety"]["intervention"].as_f64().unwrap() > 0.0);
    assert_eq!(s["safety"]["filter"]["fallbacks"], 0);
    assert!(doc["samples"][500]["safety"]["h_min"].as_f64().is_some());
    // Without the filter the same file comes within 0.38 m.
    let o = formation(&[
        "simulate",
        "examples/fig4-tuned-safe.formation",
        "--t-end",
        "15",
        "--format",
        "json",
        "--no-safety",
    ]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let closest = doc["summary"]["min_distances"][0]["distance"].as_f64().unwrap();
    assert!(closest < 0.38, "{closest}");
    assert!(doc["summary"]["safety"].is_null());
}

fn claims(file: &str) -> serde_json::Value {
    let o = formation(&["verify", "--json", file, "--samples", "500"]);
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stderr)))
}

fn claim<'a>(doc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == id).unwrap_or_else(|| panic!("no {id}"))
}

#[test]
fn the_swap_reports_its_deadlock() {
    let doc = claims("examples/swap.formation");
    assert_eq!(claim(&doc, "safety.formation_safe")["status"], "refuted");
    assert_eq!(claim(&doc, "safety.invariance")["status"], "proved");
    let c = claim(&doc, "safety.convergence");
    assert_eq!(c["status"], "refuted");
    let why = c["summary"].as_str().unwrap();
    assert!(why.starts_with("deadlock: filter active with |u| ≤ 1e-6 for ≥ 1 s at t = "), "{why}");
    assert_eq!(claim(&doc, "theorem2.simulation")["status"], "not_applicable");
    let warnings = claim(&doc, "cert.local_rate")["warnings"].as_array().unwrap();
    assert!(warnings.iter().any(|w| w.as_str().unwrap().starts_with("describes the unfiltered law")));
}

/// The swap's starts lie on their paths, so sqrt(2c) is 1.8e-15 (sin(π)'s rounding):
/// Clarabel stalls on G's SOC (its constant is 1e15), and the closed form answers, in
/// `verify` and in `tune` alike. Both said "Clarabel setup failed" before.
#[test]
fn gains_on_starts_on_their_paths_are_answered_by_the_closed_form() {
    let doc = claims("examples/swap.formation");
    let g = claim(&doc, "cert.gains");
    assert_eq!(g["status"], "proved", "{g}");
    let by = g["evidence"]["answered_by"].as_str().unwrap_or_default();
    assert!(by.starts_with("the closed form (Clarabel: "), "{g}");
    assert_eq!(g["evidence"]["robots"][1]["chosen"], serde_json::json!({ "k1": 1.0, "k2": 2.0 }));
    let o = formation(&["tune", "examples/swap.formation"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("// G answered by its closed form: Clarabel stopped with status "), "{out}");
    assert!(out.contains("controller kinematic { k1 = "), "{out}");
}

#[test]
fn the_corridor_is_verified_with_its_random_starts() {
    let doc = claims("examples/corridor.formation");
    for id in ["safety.formation_safe", "safety.feasible", "safety.invariance"] {
        assert_eq!(claim(&doc, id)["status"], "proved", "{id}");
    }
    let c = claim(&doc, "safety.convergence");
    assert_eq!(c["status"], "held", "{c}");
    assert_eq!(c["evidence"]["random_starts"], 16);
}

/// The corridor's 17 filtered runs go side by side; the claim is the serial one, and a
/// swap's refutation (its first failing start) too.
#[test]
fn safety_convergence_does_not_depend_on_the_thread_count() {
    for file in ["examples/corridor.formation", "examples/swap.formation"] {
        let run = |threads: &str| {
            let o = Command::new(env!("CARGO_BIN_EXE_formation"))
                .args(["verify", "--json", file, "--only", "safety.convergence"])
                .env("FORMATION_THREADS", threads)
                .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
                .output()
                .expect("run formation");
            let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            let mut c = claim(&doc, "safety.convergence").clone();
            c.as_object_mut().unwrap().remove("elapsed_ms");
            c
        };
        let serial = run("1");
        assert!(serial["evidence"]["runs"].as_array().is_some_and(|r| !r.is_empty()), "{serial}");
        assert_eq!(run("2"), serial, "{file}");
        assert_eq!(run("3"), serial, "{file}");
    }
}

#[test]
fn files_without_a_filter_have_the_safety_claims_not_applicable() {
    let doc = claims("examples/fig4-tuned.formation");
    for id in ["safety.formation_safe", "safety.feasible", "safety.invariance", "safety.convergence"] {
        let c = claim(&doc, id);
        assert_eq!(c["status"], "not_applicable", "{id}");
        assert_eq!(c["reason"], "the file has no `safety { ... }` block");
    }
}

#[test]
fn plot_draws_the_obstacles_and_shades_where_the_filter_acted() {
    let dir = std::env::temp_dir().join(format!("formation-safety-plot-{}", std::process::id()));
    for (extra, obstacles, shaded) in [(None, 4, true), (Some("--no-safety"), 0, false)] {
        let _ = std::fs::remove_dir_all(&dir);
        let mut args =
            vec!["plot", "examples/corridor.formation", "--out", dir.to_str().unwrap(), "--format", "svg"];
        args.extend(extra);
        let o = formation(&args);
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        let paths = std::fs::read_to_string(dir.join("corridor-a-paths.svg")).unwrap();
        assert_eq!(paths.matches("class=\"obstacle\"").count(), obstacles, "{extra:?}");
        assert_eq!(paths.matches("data-kind=\"wall\"").count(), obstacles / 2);
        let ye = std::fs::read_to_string(dir.join("corridor-c-ye.svg")).unwrap();
        assert_eq!(ye.contains("fill=\"#E8E8E8\""), shaded, "{extra:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_summarises_the_filter() {
    let o = formation(&["check", "examples/corridor.formation"]);
    assert_eq!(o.status.code(), Some(0));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("safety filter: radius r = 0.5 m (R = r + 2λ = 0.75 m between look-ahead points), lookahead λ = 0.125 m, gain g = 1 1/s, omega_weight = 0.015625 m², 4 obstacles"),
        "{out}"
    );
    let o = formation(&["check", "--json", "examples/corridor.formation"]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        doc["safety"]["obstacles"][0],
        serde_json::json!({ "kind": "wall", "point": [0.0, 2.0], "normal": [0.0, -1.0] })
    );
    let o = formation(&["check", "examples/fig4.formation"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("safety filter: off"));
}

/// The clearance of every pair and robot–obstacle at the centres (not the look-ahead
/// points): the radius the filter promises, minus what it must keep.
fn clearances(spec: &formation_core::safety::SafetySpec, s: &formation_core::simulate::Sample) -> f64 {
    use formation_core::safety::Obstacle;
    let r = &s.robots;
    let mut worst = f64::INFINITY;
    for i in 0..r.len() {
        for j in i + 1..r.len() {
            worst = worst.min((r[i].x - r[j].x).hypot(r[i].y - r[j].y) - spec.radius);
        }
        for o in &spec.obstacles {
            let c = match *o {
                Obstacle::Circle { centre, radius } => {
                    (r[i].x - centre.x).hypot(r[i].y - centre.y) - radius - spec.radius / 2.0
                }
                Obstacle::Wall { point, normal } => {
                    normal.x * (r[i].x - point.x) + normal.y * (r[i].y - point.y) - spec.radius / 2.0
                }
            };
            worst = worst.min(c);
        }
    }
    worst
}

#[test]
fn every_example_with_a_filter_keeps_its_radius() {
    let mut seen = 0;
    for e in std::fs::read_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples")).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "formation") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if !text.contains("\nsafety {") {
            continue;
        }
        seen += 1;
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let compiled = formation_dsl::compile(&name, &text).expect("compiles");
        let scenario = compiled.scenario();
        let spec = scenario.safety().expect("a filter");
        let (samples, _) =
            scenario.simulate_to_vec(&formation_core::scenario::RunOptions::default()).unwrap();
        let worst = samples.iter().map(|s| clearances(spec, s)).fold(f64::INFINITY, f64::min);
        // Continuous filters: up to the integration error (rtol 1e-8 on metres).
        assert!(worst >= -1e-6, "{name}: a clearance of {worst} m");
    }
    assert!(seen >= 3, "only {seen} examples have a filter");
}

#[test]
fn a_local_filter_is_held_at_best() {
    let doc = claims("tests/safety/local.formation");
    let c = claim(&doc, "safety.invariance");
    assert_eq!(c["status"], "held", "{c}");
    assert!(c["warnings"][0].as_str().unwrap().starts_with("sensing = 1 is below the proved distance"));
    assert_eq!(c["evidence"]["exact_filter"], false);
    let d = c["evidence"]["sensing_distance"].as_f64().unwrap();
    assert_eq!(d, 1.0);
}
