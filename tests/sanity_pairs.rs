//! `formation.sanity` on formations large enough for its coarse pre-test (10 robots
//! and more): the pairs it clears before any branch and bound never hide the closest
//! pair, wherever that pair comes in the order of the pairs.

use std::path::PathBuf;
use std::process::Command;

/// Twelve robots on parallel straight lanes: robot j on lane `lanes[j]` (m).
fn lanes_file(lanes: &[f64], safety_radius: f64) -> String {
    let mut text = String::from(
        "formation \"lanes\"\npath center(s) = (0.1*s, 0)\ncontroller kinematic { k1 = 2; k2 = 1; gamma = 1 }\n",
    );
    for (j, y) in lanes.iter().enumerate() {
        text += &format!("robot r{j} {{ path = center + world(0, {y}); start = (-0.5, {}, 0) }}\n", y + 0.05);
    }
    text += &format!(
        "sync {{ eps_omega = 0.1; omega0(t) = 5; kappa1 = 0.5; kappa2 = 2; kappa3 = 0.5; weights = identity; s_start = 0 }}\n\
         limits {{ safety_radius = {safety_radius} }}\nsimulate {{ t_end = 5; output_step = 0.1 }}\n"
    );
    text
}

fn sanity(text: &str, name: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("formation-sanity-pairs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write");
    let o = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["verify", path.to_str().unwrap(), "--only", "formation.sanity", "--json"])
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .output()
        .expect("run formation");
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stderr)));
    doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == "formation.sanity").unwrap().clone()
}

#[test]
fn the_closest_pair_is_found_wherever_it_comes() {
    // Lanes 1 m apart, and the last robot 0.3 m from the first: the first pair sets
    // the cutoff at 1 m, the pairs (r0, r2) … (r0, r10) are cleared coarsely, and
    // (r0, r11) must still be found.
    let mut lanes: Vec<f64> = (0..11).map(f64::from).collect();
    lanes.push(-0.3);
    for (radius, status) in [(0.25, "proved"), (0.35, "refuted")] {
        let c = sanity(&lanes_file(&lanes, radius), &format!("lanes-{radius}.formation"));
        assert_eq!(c["status"], status, "{c}");
        let closest = &c["evidence"]["closest_desired"];
        assert_eq!(closest["robots"], serde_json::json!(["r0", "r11"]), "{c}");
        let (lo, hi) =
            (closest["distance_lower"].as_f64().unwrap(), closest["distance_upper"].as_f64().unwrap());
        assert!(lo <= 0.3 + 1e-12 && hi >= 0.3 - 1e-12 && hi - lo < 1e-4, "[{lo}, {hi}]");
    }
    // The closest pair in the middle of the order: r5 and r6 0.2 m apart.
    let mut lanes: Vec<f64> = (0..12).map(f64::from).collect();
    lanes[6] = 5.2;
    let c = sanity(&lanes_file(&lanes, 0.1), "lanes-middle.formation");
    assert_eq!(c["status"], "proved", "{c}");
    assert_eq!(c["evidence"]["closest_desired"]["robots"], serde_json::json!(["r5", "r6"]), "{c}");
}
