//! `simulate { method = ... }` on every kind of loop, end to end: Radau IIA runs the
//! kinematic and the dynamic loop with their structured Newton solvers (and says what
//! it spent); the safety filter and a realistic plant refuse it, with the reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .output()
        .expect("run formation")
}

/// The example `name` with `method = implicit` in its simulate block, written to a
/// temporary file of its own.
fn implicit_copy(name: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new("examples").join(name)).expect("example");
    assert!(text.contains("simulate {"), "{name}");
    let edited = text.replacen("simulate {", "simulate { method = implicit;", 1);
    let dir = std::env::temp_dir().join(format!("formation-cli-methods-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let path = dir.join(name);
    std::fs::write(&path, edited).expect("write");
    path
}

fn summary(o: &Output) -> serde_json::Value {
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    doc["summary"].clone()
}

#[test]
fn implicit_runs_the_kinematic_and_the_dynamic_loop_and_reports_its_newton_work() {
    for name in ["fig4.formation", "etsro-experiment1.formation"] {
        let path = implicit_copy(name);
        let o = formation(&["simulate", path.to_str().unwrap(), "--t-end", "5", "--format", "json"]);
        let s = summary(&o);
        assert_eq!(s["method"], "implicit", "{name}");
        let newton = &s["newton"];
        let jacobians = newton["jacobians"].as_u64().expect("jacobians");
        assert!(jacobians > 0 && newton["factorisations"].as_u64().unwrap() >= jacobians, "{name}: {newton}");
        assert!(newton["newton_iterations"].as_u64().unwrap() > 0, "{name}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains("method: implicit (Radau IIA); Newton: "), "{name}: {stderr}");
        assert!(stderr.contains(" Jacobians (their right-hand sides counted above), "), "{stderr}");
    }
    // An explicit run has no Newton counters.
    let o = formation(&["simulate", "examples/fig4-tuned.formation", "--t-end", "1", "--format", "json"]);
    let s = summary(&o);
    assert_eq!(s["method"], "explicit");
    assert!(s["newton"].is_null(), "{s}");
}

#[test]
fn auto_hands_the_stiff_torque_loop_over_to_radau() {
    let o = formation(&["simulate", "examples/etsro-experiment1.formation", "--format", "json"]);
    let s = summary(&o);
    assert_eq!(s["method"], "implicit");
    let t = s["switched_at"].as_f64().expect("switched");
    assert!(t > 0.0 && t < 5.0, "{t}");
    // Dormand–Prince alone spends 47,126 right-hand sides on this file (stability
    // holds its step near 0.005 s for the whole 40 s).
    let rhs = s["steps"]["rhs_evaluations"].as_u64().unwrap();
    assert!(rhs < 47_126 / 3, "{rhs}");
}

#[test]
fn the_safety_filter_and_a_realistic_plant_refuse_implicit_with_the_reason() {
    let cases = [
        (
            "fig4-tuned-safe.formation",
            "error: not supported: method = implicit with the safety filter (its QP couples every robot to every \
             other, so the loop has no structured Newton solver; use auto or explicit)",
        ),
        (
            "etsro-limits.formation",
            "error: not supported: method = implicit with actuator limits or sampled-data control (the plant is \
             integrated by Dormand–Prince between the instants where saturation or a held input switches its \
             vector field; use auto or explicit)",
        ),
    ];
    for (name, message) in cases {
        let path = implicit_copy(name);
        let o = formation(&["simulate", path.to_str().unwrap(), "--t-end", "1", "--format", "csv"]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(message), "{name}: {stderr}");
    }
}
