//! End-to-end tests of certificate G for the dynamic controller (docs/theory.md section 8):
//! `formation verify` and `formation tune` on `examples/etsro-limits.formation`
//! (EtsRo robots, tau_max = 1.5 N·m per wheel, v_max = 1 m/s, ω_max = 6 rad/s).

use std::path::PathBuf;
use std::process::{Command, Output};

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .output()
        .expect("run formation")
}

const FILE: &str = "examples/etsro-limits.formation";

fn gains_claim(doc: &serde_json::Value) -> &serde_json::Value {
    doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == "cert.gains").unwrap()
}

#[test]
fn verify_proves_the_torque_limit_and_follows_the_schema() {
    let o = formation(&["verify", FILE, "--json", "--samples", "500"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(formation_verify::schema::validate_report(&doc).is_empty());
    let g = gains_claim(&doc);
    assert_eq!(g["status"], "proved");
    assert_eq!(g["evidence"]["controller"], "dynamic");
    assert_eq!(g["evidence"]["robots"][0]["chosen_K1"][0], 4.68);
}

#[test]
fn an_infeasible_tau_max_exits_1_with_the_explanation() {
    let dir = std::env::temp_dir().join(format!("formation-dyn-g-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(FILE).unwrap().replace("tau_max = 1.5", "tau_max = 0.5");
    let file = dir.join("low.formation");
    std::fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    let o = formation(&["verify", f, "--only", "cert.bounds,cert.gains"]);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("inconclusive") && out.contains("cert.gains"), "{out}");
    assert!(out.contains("tau_max = 0.5 N·m on each wheel of r1 is below the 0.6149 N·m"), "{out}");
    let text = std::fs::read_to_string(FILE).unwrap().replace("tau_max = 1.5", "tau_max = 0.3");
    std::fs::write(&file, text).unwrap();
    let o = formation(&["tune", f]);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("// formation tune: no gains meet the limits"), "{out}");
    assert!(out.contains("feed-forward Φ Θ̂ term of (34)"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tune_chooses_k1_and_writes_only_its_value() {
    let dir = std::env::temp_dir().join(format!("formation-dyn-tune-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_file = dir.join("tuned.formation");
    let o = formation(&["tune", FILE, "--write", out_file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("k1 = 0.08376; k2 = 0.1701\nK1 = diag(6.326, 6.326)\n"), "{text}");
    assert!(text.contains("caps min diag(K1) at 6.3267"), "{text}");
    let original = std::fs::read_to_string(FILE).unwrap();
    let written = std::fs::read_to_string(&out_file).unwrap();
    let want = original
        .replace("k1 = 0.5; k2 = 1;", "k1 = 0.08376; k2 = 0.1701;")
        .replace("K1 = diag(2, 2)", "K1 = diag(6.326, 6.326)")
        .replace("eps_omega = 0.1", "eps_omega = 0.1393");
    assert_eq!(written, want);
    // The written file verifies with G proved for its new K1.
    let o = formation(&["verify", out_file.to_str().unwrap(), "--json", "--only", "cert.gains"]);
    assert_eq!(o.status.code(), Some(0));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(gains_claim(&doc)["status"], "proved");
    let o = formation(&["tune", FILE, "--json"]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["controller"], "dynamic");
    assert_eq!(doc["K1"][0], 6.326);
    assert_eq!(doc["kinematic_tuned"], true);
    std::fs::remove_dir_all(&dir).ok();
}
