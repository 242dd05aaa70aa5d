//! `cert.sampled` (docs/theory.md section 10) on real files: proved on the kinematic
//! sampled example, not applicable without `sample_period`, inconclusive (with the
//! reason) on a dynamic file; and the sampled nonlinear loop started near the
//! formation decays as the certificate says.

use std::path::PathBuf;

use formation_core::scenario::RunOptions;
use formation_core::{Pose, Scenario};
use formation_verify::{verify, Report, Status, VerifyOptions};

const SAMPLED: &str = "cert.sampled";

fn scenario(rel: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    formation_dsl::compile(rel, &text).unwrap_or_else(|e| panic!("{rel}: {e:?}")).scenario().clone()
}

fn run_sampled(rel: &str) -> Report {
    let options = VerifyOptions {
        file: rel.into(),
        samples: Some(200),
        only: Some(vec![SAMPLED.to_string()]),
        ..VerifyOptions::default()
    };
    verify(&scenario(rel), &options).unwrap()
}

fn claim<'r>(r: &'r Report, id: &str) -> &'r formation_verify::ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap()
}

#[test]
fn the_kinematic_sampled_example_is_proved_and_the_others_say_why_not() {
    let r = run_sampled("examples/fig4-tuned-sampled.formation");
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Proved, "{c:?}");
    assert_eq!(c.depends_on, ["assumption1.regular", "eq21.gain_condition"]);
    let e = &c.evidence;
    let alpha = e["alpha_s"].as_f64().unwrap();
    let rho = e["rho"].as_f64().unwrap();
    // The frozen spectral radius (about 0.9967) bounds what any P can prove.
    for robot in e["robots"].as_array().unwrap() {
        assert!(robot["rho"].as_f64().unwrap() >= robot["frozen_radius"].as_f64().unwrap());
        assert_eq!(robot["rechecked"], true);
    }
    assert!(rho < 1.0 && rho > 0.9966, "{rho}");
    assert!(alpha > 0.06 && alpha <= 0.0669872981, "{alpha}");
    assert_eq!((e["T"].as_f64(), e["D"].as_f64(), e["ell"].as_u64()), (Some(0.05), Some(0.01), Some(0)));
    assert!(e["max_delay"].is_null() && e["max_sample_period"].is_null());
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());

    let r = run_sampled("examples/fig4-tuned.formation");
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::NotApplicable);
    assert_eq!(c.reason.as_deref(), Some("no `sample_period` in `simulate { }`: the loop is not sampled"));

    // The dynamic example: proved for the file's model (near the frozen cap), and the
    // `true_within` box refuted at M̄22 low with an enclosed eigenvalue.
    let r = run_sampled("examples/etsro-sampled.formation");
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Proved, "{c:?}");
    let e = &c.evidence;
    assert_eq!(e["model"], "file");
    let alpha = e["alpha_s"].as_f64().unwrap();
    for robot in e["robots"].as_array().unwrap() {
        let frozen = robot["frozen_radius"].as_f64().unwrap();
        assert!(robot["rho"].as_f64().unwrap() >= frozen && frozen > 0.99998, "{robot}");
    }
    // The cap is −ln(0.9999861)/T ≈ 2.78e-3; the proof starts at 0.7 of the candidate.
    assert!(alpha > 1.5e-3 && alpha < 2.8e-3, "{alpha}");
    let robust = &c.evidence["robust"][0];
    assert_eq!(robust["model"], "true_within");
    assert_eq!(robust["verdict"], "refuted", "{robust}");
    let w = &robust["witness"];
    assert_eq!(w["rechecked"], true);
    let lambda = w["lambda"].as_array().unwrap();
    assert!(lambda[1].as_f64().unwrap() < -1.0, "{w}");
    // M̄22 at the bottom of its box (half the nominal 0.0905).
    let m22 = w["theta"][2].as_f64().unwrap();
    assert!(m22 == robust["theta_box"][2][0].as_f64().unwrap() && m22 < 0.05, "{w}");
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());
}

/// Section 10's simulation oracle. The nonlinear sampled loop (`simulate`'s semantics:
/// measured at t_k − D, held on [t_k, t_k+1)), noise off, runs from the formation and
/// from 1 mm beside it for 5/α_S. On the curved path neither run reaches zero error
/// (the held feed-forward leaves a floor), but their difference obeys the linearised
/// sampled loop to first order — the loop S certifies — so it must decay like
/// `sqrt(cond P) e^{−α_S t}`, up to second-order terms.
#[test]
fn the_sampled_nonlinear_loop_decays_near_the_formation() {
    let rel = "examples/fig4-tuned-sampled.formation";
    let r = run_sampled(rel);
    let e = &claim(&r, SAMPLED).evidence;
    let alpha = e["alpha_s"].as_f64().unwrap();
    let cond = e["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|robot| {
            let rows: Vec<Vec<f64>> = serde_json::from_value(robot["p"].clone()).unwrap();
            let n = rows.len();
            let p = nalgebra::DMatrix::from_fn(n, n, |i, j| rows[i][j]);
            let ev = p.symmetric_eigen().eigenvalues;
            ev.max() / ev.min()
        })
        .fold(0.0f64, f64::max);
    let base = scenario(rel);
    let t_end = 5.0 / alpha;
    let run = |offset: f64| {
        let near = base
            .modify(|s| {
                s.simulation.t_end = t_end;
                s.simulation.output_step = 0.5;
                let s0 = s.formation.sync.s0_start;
                for r in &mut s.formation.robots {
                    r.s_start = s0;
                    let d = r.path.derivatives(s0, 1);
                    let t = d[1] / d[1].norm();
                    r.start =
                        Pose { x: d[0].x - offset * t.y, y: d[0].y + offset * t.x, theta: t.y.atan2(t.x) };
                }
            })
            .unwrap();
        let mut z: Vec<(f64, Vec<[f64; 4]>)> = Vec::new();
        near.simulate(&RunOptions::default(), |smp| {
            z.push((smp.t, smp.robots.iter().map(|r| [r.xe, r.ye, r.thetae, r.s - smp.s0]).collect()));
            Ok(())
        })
        .unwrap();
        z
    };
    let (on, beside) = (run(0.0), run(1e-3));
    assert_eq!(on.len(), beside.len());
    let mut worst = 0.0f64;
    for ((t, a), (_, b)) in on.iter().zip(&beside) {
        let diff =
            a.iter().zip(b).flat_map(|(x, y)| (0..4).map(move |k| (x[k] - y[k]).abs())).fold(0.0, f64::max);
        let bound = 1e-3 * cond.sqrt() * (-alpha * t).exp() + 1e-6;
        worst = worst.max(diff / bound);
    }
    let (_, last_a) = on.last().unwrap();
    let (_, last_b) = beside.last().unwrap();
    let final_diff = last_a
        .iter()
        .zip(last_b)
        .flat_map(|(x, y)| (0..4).map(move |k| (x[k] - y[k]).abs()))
        .fold(0.0, f64::max);
    eprintln!("cond P {cond:.3}, worst diff / bound {worst:.3}, final difference {final_diff:e}");
    assert!(worst <= 1.0, "the difference outgrew sqrt(cond P) e^(−α_S t): ratio {worst}");
    assert!(final_diff <= 1e-3 * (-4.0f64).exp(), "{final_diff:e}");
}

/// S linearises the unsaturated loop: with an actuator limit the nominal inputs can
/// reach, the claim is inconclusive and says which; with limits far above them it is
/// proved as without.
#[test]
fn limits_the_nominal_inputs_reach_make_s_inconclusive() {
    let rel = "tests/verify/line-sampled.formation";
    let run = |v_max: f64| {
        let s = scenario(rel)
            .modify(|s| {
                for r in &mut s.formation.robots {
                    r.limits.v_max = Some(v_max);
                }
            })
            .unwrap();
        let options = VerifyOptions {
            file: rel.into(),
            samples: Some(100),
            only: Some(vec![SAMPLED.to_string()]),
            ..VerifyOptions::default()
        };
        verify(&s, &options).unwrap()
    };
    // v̄ϖ reaches 1 · 1 = 1 m/s on the line.
    let r = run(0.9);
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Inconclusive);
    assert_eq!(
        c.reason.as_deref(),
        Some("robot a: the nominal input v̄ϖ reaches 1.000000, not below v_max = 0.9: S linearises the unsaturated loop")
    );
    assert_eq!(claim(&run(5.0), SAMPLED).status, Status::Proved);
}
