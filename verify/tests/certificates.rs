//! The certificates of issue 8 (docs/theory.md section 8) on real `.formation` files: B and U
//! proved on the Fig. 4 files with docs/theory.md's rates, G against limits (feasible and
//! infeasible, explained), and `tune` giving gains that a simulation confirms.

use std::path::PathBuf;

use formation_core::simulate::simulate_to_vec;
use formation_dsl::edit::{write_gains, GainEdit};
use formation_verify::{tune, verify, ClaimResult, Report, Status, TuneOutcome, TunedGains, VerifyOptions};

/// `--write`'s edit for tuned kinematic gains.
fn edit(g: &TunedGains) -> GainEdit {
    GainEdit { k1: Some(g.k1), k2: Some(g.k2), eps_omega: Some(g.eps_omega), k1_diag: None }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap()
}

fn only(text: &str, ids: &[&str]) -> Report {
    let compiled = formation_dsl::compile("test.formation", text).unwrap_or_else(|e| panic!("{e:?}"));
    let options = VerifyOptions {
        file: "test.formation".into(),
        samples: Some(100),
        only: Some(ids.iter().map(|s| s.to_string()).collect()),
        ..VerifyOptions::default()
    };
    verify(compiled.scenario(), &options).unwrap()
}

fn claim<'a>(r: &'a Report, id: &str) -> &'a ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap()
}

const CERTS: [&str; 4] = ["cert.bounds", "cert.input_bounds", "cert.gains", "cert.local_rate"];

/// Fig. 4 with limits and ω₀ = `omega0` appended.
fn with_limits(omega0: f64, limits: &str) -> String {
    read("examples/fig4.formation").replace("omega0(t) = 5", &format!("omega0(t) = {omega0}"))
        + "\n"
        + limits
        + "\n"
}

#[test]
fn fig4_bounds_and_rates_match_the_spec() {
    // The exact references of spec section 8 U (closed form at w̄ = 0, v̄ϖ = 0.25).
    let exact = [0.000892868531629, 0.0669872981];
    // What the SDD inner approximation certified before U solved its LMIs exactly: no
    // certified rate may fall below it.
    let sdd = [0.0008926821048512449, 0.06686372087723791];
    for (((file, want), exact), sdd) in
        [("examples/fig4.formation", 0.00089), ("examples/fig4-tuned.formation", 0.0669)]
            .into_iter()
            .zip(exact)
            .zip(sdd)
    {
        let r = only(&read(file), &CERTS);
        let b = claim(&r, "cert.bounds");
        assert_eq!(b.status, Status::Proved, "{}", r.render_human());
        let inputs = claim(&r, "cert.input_bounds");
        assert_eq!(inputs.status, Status::Proved, "{}", r.render_human());
        assert!(inputs.evidence["horizon_covers_t_end"].as_bool().unwrap(), "{}", inputs.evidence);
        let c = b.evidence["c"].as_f64().unwrap();
        let xe = b.evidence["robots"][0]["xe"].as_f64().unwrap();
        assert!((xe - (2.0 * c).sqrt()).abs() < 1e-9 * xe);
        assert_eq!(claim(&r, "cert.gains").status, Status::NotApplicable);
        let u = claim(&r, "cert.local_rate");
        assert_eq!(u.status, Status::Proved, "{}", r.render_human());
        let alpha = u.evidence["alpha"].as_f64().unwrap();
        // The exact SDP's value to the certificate's margin (docs/theory.md's values are
        // rounded, and its box uses v̄ ≤ 0.112 where ours is the certified 0.1118), never
        // above the eigenvalue bound, which caps the exact value.
        assert!(alpha <= want * 1.01 && alpha > want * 0.9, "{file}: α = {alpha}");
        assert!(alpha >= sdd, "{file}: α = {alpha} below the SDD value {sdd}");
        // No certified number above the exact value; the cap is the p-box minimum.
        assert!(alpha <= exact * (1.0 + 1e-12), "{file}: certified α = {alpha} above the exact {exact}");
        for rb in u.evidence["robots"].as_array().unwrap() {
            let cap = rb["eigenvalue_cap"].as_f64().unwrap();
            assert!(cap >= exact * (1.0 - 1e-9) && cap <= exact * 1.01, "{file}: cap {cap} vs exact {exact}");
        }
        assert!(!u.summary.contains("candidate") && u.evidence["labels"]["candidate"].is_array());
        for rb in u.evidence["robots"].as_array().unwrap() {
            assert!(rb["alpha"].as_f64().unwrap() <= rb["eigenvalue_cap"].as_f64().unwrap());
            assert!(
                rb["eigenvalue_cap"].as_f64().unwrap() <= rb["eigenvalue_cap_q_vertices"].as_f64().unwrap()
            );
        }
        assert!(u.warnings.iter().any(|w| w.contains("local")));
        for s in u.evidence["sampled_check"]["robots"].as_array().unwrap() {
            assert!(s["held"].as_bool().unwrap(), "{file}: {s}");
        }
        let json: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        assert!(formation_verify::schema::validate_report(&json).is_empty(), "{file}");
    }
}

#[test]
fn start_boxes_raise_the_level() {
    let text = read("examples/fig4.formation").replace(
        "start = (-4, 2, pi/4) }",
        "start = (-4, 2, pi/4); start_box = ((-4.5, -3.5), (1.5, 2.5), (0, 1.5)) }",
    );
    let r = only(&text, &["cert.bounds"]);
    let b = claim(&r, "cert.bounds");
    assert_eq!(b.status, Status::Proved, "{}", r.render_human());
    let (c, c0) = (b.evidence["c"].as_f64().unwrap(), b.evidence["c_start"].as_f64().unwrap());
    assert!(c > c0, "{c} {c0}");
    assert_eq!(b.evidence["c_box"].as_f64(), Some(c));
}

#[test]
fn an_infeasible_speed_limit_is_explained() {
    // V̄W̄ = 0.1118 · 5 = 0.559 > v_max = 0.5.
    let text = with_limits(5.0, "limits { v_max = 0.5; omega_max = 3 }");
    let r = only(&text, &["cert.gains"]);
    let g = claim(&r, "cert.gains");
    assert_eq!(g.status, Status::Inconclusive);
    let reason = g.reason.as_deref().unwrap();
    assert!(reason.contains("v_max = 0.5 is below the feed-forward speed 0.559"), "{reason}");
    assert_eq!(g.evidence["feasible"], serde_json::json!(false));
    let compiled = formation_dsl::compile("t.formation", &text).unwrap();
    let out = tune(compiled.scenario()).unwrap();
    let TuneOutcome::Infeasible(why) = out else { panic!() };
    assert!(why[0].contains("feed-forward speed"), "{why:?}");
}

#[test]
fn tune_with_realistic_limits_keeps_the_commanded_inputs_inside() {
    // v_max = 0.5 m/s, ω_max = 3 rad/s, ω₀ = 2 (feed-forward 0.224 m/s).
    let text = with_limits(2.0, "limits { v_max = 0.5; omega_max = 3 }");
    let compiled = formation_dsl::compile("t.formation", &text).unwrap();
    let r = only(&text, &["cert.gains"]);
    // The printed gains (150, 70) are far outside the certified set.
    assert_eq!(claim(&r, "cert.gains").status, Status::Inconclusive);
    let TuneOutcome::Found(g) = tune(compiled.scenario()).unwrap() else { panic!() };
    assert!(g.alpha > 0.0);
    let tuned = write_gains(&compiled, &text, &edit(&g)).unwrap();
    let c2 = formation_dsl::compile("t.formation", &tuned).unwrap();
    assert_eq!(c2.scenario().formation().robots[0].gains.k1, g.k1);
    let r = only(&tuned, &["cert.gains"]);
    assert_eq!(claim(&r, "cert.gains").status, Status::Proved, "{}", r.render_human());
    let (samples, _) = simulate_to_vec(c2.scenario().formation(), c2.scenario().simulation()).unwrap();
    for s in &samples {
        for rb in &s.robots {
            assert!(
                rb.v.abs() <= 0.5 && rb.omega.abs() <= 3.0,
                "t = {}: v = {}, ω = {}",
                s.t,
                rb.v,
                rb.omega
            );
        }
    }
}

#[test]
fn tune_on_fig4_finds_a_far_larger_rate_that_converges() {
    let text = read("examples/fig4.formation");
    let compiled = formation_dsl::compile("fig4.formation", &text).unwrap();
    let TuneOutcome::Found(g) = tune(compiled.scenario()).unwrap() else { panic!() };
    assert!(g.alpha > 20.0 * 0.00089, "{g:?}");
    assert!(g.alpha_file.unwrap() < 0.00089 * 1.01, "{g:?}");
    let tuned = write_gains(&compiled, &text, &edit(&g)).unwrap();
    // Only the gain values changed.
    assert_eq!(tuned.lines().count(), text.lines().count());
    let changed: Vec<_> = text.lines().zip(tuned.lines()).filter(|(a, b)| a != b).collect();
    assert_eq!(changed.len(), 2, "{changed:?}");
    let c2 = formation_dsl::compile("fig4.formation", &tuned).unwrap();
    let (samples, _) = simulate_to_vec(c2.scenario().formation(), c2.scenario().simulation()).unwrap();
    let last = samples.last().unwrap();
    assert!((last.t - 30.0).abs() < 1e-9);
    for rb in &last.robots {
        let e = rb.xe.abs().max(rb.ye.abs()).max(rb.thetae.abs()).max((rb.s - last.s0).abs());
        assert!(e < 1e-2, "{rb:?} with {g:?}");
    }
    assert!(TuneOutcome::Found(g).fragment(1.0).contains("controller kinematic { k1 = "));
}

/// The dynamic level c₂ covers every pose of a start box (issue 12, found by the
/// soundness harness): ν_e(t₀) = ν₀ − α(t₀) depends on the start pose through (12),
/// (18), so evaluating it at the file's start alone under-estimates V₂(t₀).
#[test]
fn the_dynamic_level_covers_every_pose_of_a_start_box() {
    use formation_core::dynamic_loop::DynamicLoop;
    let text = read("examples/etsro-experiment1.formation").replacen(
        "start = (-4.5, 1.5, 0) }",
        "start = (-4.5, 1.5, 0); start_box = ((-4.9, -4.1), (1.1, 1.9), (-0.6, 0.6)) }",
        1,
    );
    assert!(text.contains("start_box"), "fixture changed");
    let r = only(&text, &["cert.bounds"]);
    let b = claim(&r, "cert.bounds");
    assert_eq!(b.status, Status::Proved, "{}", r.render_human());
    let (bv, bw) = (
        b.evidence["robots"][0]["nu_ev"].as_f64().unwrap(),
        b.evidence["robots"][0]["nu_eomega"].as_f64().unwrap(),
    );
    let compiled = formation_dsl::compile("t.formation", &text).unwrap();
    let dynamics = compiled.scenario().dynamics().unwrap().to_vec();
    let mut worst = [0.0f64; 2];
    for corner in 0..8u32 {
        let mut f = compiled.scenario().formation().clone();
        let pick = |k: u32, lo: f64, hi: f64| if corner >> k & 1 == 1 { hi } else { lo };
        f.robots[0].start.x = pick(0, -4.9, -4.1);
        f.robots[0].start.y = pick(1, 1.1, 1.9);
        f.robots[0].start.theta = pick(2, -0.6, 0.6);
        let mut lp = DynamicLoop::new(&f, &dynamics);
        let y0 = lp.initial_state();
        lp.evaluate(0.0, &y0).unwrap();
        let nu_e = lp.robots()[0].nu_e;
        worst = [worst[0].max(nu_e[0].abs()), worst[1].max(nu_e[1].abs())];
    }
    // The certified |ν_ek| ≤ sqrt(2c₂/M̄_kk) must hold at t₀ for every corner already.
    assert!(worst[0] <= bv && worst[1] <= bw, "ν_e(t₀) up to {worst:?}, bounds ({bv}, {bw})");
}
