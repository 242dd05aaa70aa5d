//! Certificate G for the dynamic controller (docs/theory.md section 8, issue 8) on
//! `examples/etsro-limits.formation` (EtsRo robots, tau_max = 1.5 N·m per wheel,
//! v_max = 1 m/s, ω_max = 6 rad/s): proved for the file's K1, the K1 chosen by
//! `tune` keeps the commanded torques of an unsaturated run inside tau_max at every
//! sample, and an infeasible tau_max is explained in words.

use std::path::PathBuf;

use formation_core::plant::{simulate_plant, PlantOptions};
use formation_dsl::edit::{write_gains, GainEdit};
use formation_verify::{tune, verify, ClaimResult, Report, Status, TuneOutcome, VerifyOptions};

fn read(rel: &str) -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)).unwrap()
}

fn compile(text: &str) -> formation_dsl::Compiled {
    formation_dsl::compile("test.formation", text).unwrap_or_else(|e| panic!("{e:?}"))
}

fn gains(text: &str) -> (Report, ClaimResult) {
    let options = VerifyOptions {
        file: "test.formation".into(),
        samples: Some(100),
        only: Some(vec!["cert.bounds".into(), "cert.gains".into()]),
        ..VerifyOptions::default()
    };
    let r = verify(compile(text).scenario(), &options).unwrap();
    let c = r.claims.iter().find(|c| c.id == "cert.gains").unwrap().clone();
    (r, c)
}

const FILE: &str = "examples/etsro-limits.formation";

#[test]
fn the_file_k1_is_certified_within_tau_max() {
    let (r, g) = gains(&read(FILE));
    assert_eq!(g.status, Status::Proved, "{}", r.render_human());
    let e = &g.evidence;
    assert_eq!(e["controller"], "dynamic");
    for rb in e["robots"].as_array().unwrap() {
        assert_eq!(rb["file_K1_feasible"], true);
        let t = rb["largest_min_K1"].as_f64().unwrap();
        let chosen = rb["chosen_K1"][0].as_f64().unwrap();
        assert!(chosen <= t && chosen > 0.999 * t, "{rb}");
        assert!(rb["wheels"][0]["file_torque_bound"].as_f64().unwrap() <= 1.5);
    }
    let json: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());
    // Without limits: not applicable.
    let (_, g) = gains(&read("examples/etsro-experiment1.formation"));
    assert_eq!(g.status, Status::NotApplicable);
}

#[test]
fn tune_k1_keeps_the_commanded_torques_inside_tau_max() {
    let source = read(FILE);
    let compiled = compile(&source);
    let TuneOutcome::Dynamic(k) = tune(compiled.scenario()).unwrap() else { panic!() };
    assert_eq!(k.k1_diag[0], k.k1_diag[1]);
    assert!(k.k1_diag[0] > 2.0, "{k:?}");
    // k1, k2, ε_ω by U on the kinematic part: a far larger local rate than the file's.
    let t = k.tuned.as_ref().expect("kinematic gains tuned");
    assert!(t.alpha > 5.0 * t.alpha_file.unwrap(), "{t:?}");
    let edit =
        GainEdit { k1: Some(t.k1), k2: Some(t.k2), eps_omega: Some(t.eps_omega), k1_diag: Some(k.k1_diag) };
    let written = write_gains(&compiled, &source, &edit).unwrap();
    let want = source
        .replace("k1 = 0.5; k2 = 1;", &format!("k1 = {}; k2 = {};", t.k1, t.k2))
        .replace("K1 = diag(2, 2)", &format!("K1 = diag({}, {})", k.k1_diag[0], k.k1_diag[1]))
        .replace("eps_omega = 0.1", &format!("eps_omega = {}", t.eps_omega));
    assert_eq!(written, want);
    // Simulate with the chosen K1 and no saturation: every commanded torque within tau_max.
    let c = compile(&written);
    let options = PlantOptions { saturate: false, sampled: None };
    let mut worst = 0.0f64;
    let mut samples = 0;
    let mut last = formation_core::simulate::Sample::default();
    simulate_plant(
        c.scenario().formation(),
        c.scenario().dynamics(),
        c.scenario().simulation(),
        &options,
        |s| {
            samples += 1;
            last = s.clone();
            assert_eq!(s.dynamic.len(), 3);
            for r in &s.dynamic {
                worst = worst.max(r.tau_r_cmd.abs()).max(r.tau_l_cmd.abs());
            }
            Ok(())
        },
    )
    .unwrap();
    assert!(samples > 1000);
    assert!(worst > 0.0 && worst <= 1.5, "max commanded torque {worst}");
    // And the formation converges: every error below 1e-2 at t = 40.
    for r in &last.robots {
        assert!(r.xe.abs().max(r.ye.abs()).max(r.thetae.abs()) < 1e-2, "{r:?}");
    }
}

#[test]
fn an_infeasible_tau_max_is_explained() {
    let text = read(FILE).replace("tau_max = 1.5", "tau_max = 0.5");
    let (r, g) = gains(&text);
    assert_eq!(g.status, Status::Inconclusive, "{}", r.render_human());
    assert_eq!(g.evidence["feasible"], false);
    let reason = g.reason.as_deref().unwrap();
    assert!(
        reason.contains(
            "tau_max = 0.5 N·m on each wheel of r1 is below the 0.6149 N·m that the feed-forward Φ Θ̂ term of (34) needs along the run whatever K1, by 0.1149 N·m"
        ),
        "{reason}"
    );
    // `tune` lowers k1, k2 (smaller α̇, so a smaller feed-forward) and finds a K1.
    let TuneOutcome::Dynamic(k) = tune(compile(&text).scenario()).unwrap() else { panic!() };
    assert!(k.tuned.is_some() && k.k1_diag[0] < 2.0, "{k:?}");
    // Below what even those gains need: infeasible, explained for both.
    let text = read(FILE).replace("tau_max = 1.5", "tau_max = 0.3");
    let TuneOutcome::Infeasible(why) = tune(compile(&text).scenario()).unwrap() else { panic!() };
    assert!(why[0].starts_with("tau_max = 0.3 N·m on each wheel of r1 is below the 0.6149 N·m"), "{why:?}");
    assert!(why.last().unwrap().starts_with("with the kinematic gains of the best local rate"), "{why:?}");
    // A speed limit K1 cannot change.
    let (_, g) = gains(&read(FILE).replace("v_max = 1", "v_max = 0.3"));
    assert!(g.reason.as_deref().unwrap().contains("v_max = 0.3 is below the bound 0.3619"), "{:?}", g.reason);
}
