//! The dynamic-model claims of issue 4 on a hand-built EtsRo formation: every
//! toolkit claim passes, the intended (37) is refuted by a found counterexample, and
//! planted errors (a non-diagonal Γ, wrong projections, a torque sign error, pose
//! rates from α instead of ν) are caught by the claim they break, and only by it.

use std::sync::Arc;

use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::projection::ProjectionBounds;
use formation_core::{Controller, NumericalFailure};
use formation_verify::fixtures::{etsro, etsro_problem, fig4_problem};
use formation_verify::{
    verify_problem, ClaimResult, DynamicVectorField, Origin, Problem, ProjectionOperator, Report, Status,
    Verdict, VerifyOptions, CLAIMS,
};
use nalgebra::Vector2;
use serde_json::Value;

mod common;
use common::strip;

const DYNAMIC: [&str; 8] = [
    "model.structure",
    "projection.a",
    "projection.b",
    "projection.c",
    "projection.d",
    "eq36.v2_decrease",
    "eq37.printed",
    "eq37.intended",
];

fn options(samples: u64) -> VerifyOptions {
    VerifyOptions {
        file: "etsro.formation".into(),
        samples: Some(samples),
        seed: None,
        only: None,
        margins: false,
    }
}

fn only(samples: u64, ids: &[&str]) -> VerifyOptions {
    VerifyOptions { only: Some(ids.iter().map(|s| s.to_string()).collect()), ..options(samples) }
}

fn claim<'a>(r: &'a Report, id: &str) -> &'a ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap_or_else(|| panic!("no claim {id}"))
}

fn schema_ok(r: &Report) {
    let v: Value = serde_json::from_str(&r.to_json()).unwrap();
    let errs = formation_verify::schema::validate_report(&v);
    assert!(errs.is_empty(), "{errs:#?}");
}

#[test]
fn etsro_toolkit_claims_pass_and_the_intended_eq37_is_refuted() {
    let r = verify_problem(&etsro_problem(), &options(2000)).unwrap();
    assert_eq!(r.claims.len(), CLAIMS.len());
    for c in &r.claims {
        // cert.gains: the dynamic LP over diag(K1) is not implemented (not applicable);
        // cert.sampled: the loop is not sampled; the safety claims: no filter.
        if c.origin == Origin::Toolkit
            && c.id != "cert.gains"
            && c.id != "cert.sampled"
            && !c.id.starts_with("safety.")
        {
            assert!(matches!(c.status, Status::Proved | Status::Held), "{}: {}", c.id, r.render_human());
        }
    }
    assert_eq!(r.verdict(), Verdict::Passed, "{}", r.render_human());
    for (id, s) in [
        ("model.structure", Status::Proved),
        ("projection.a", Status::Proved),
        ("projection.b", Status::Held),
        ("projection.c", Status::Held),
        ("projection.d", Status::Held),
        ("eq36.v2_decrease", Status::Held),
        ("eq19.lyapunov", Status::Held),
        ("eq37.printed", Status::Proved),
        ("eq37.intended", Status::Refuted),
    ] {
        assert_eq!(claim(&r, id).status, s, "{id}: {}", r.render_human());
    }
    assert_eq!(claim(&r, "eq19.lyapunov").evidence["controller"], "dynamic");
    // The scenario runs the dynamic loop: V₂ non-increasing, Θ̂ inside its set (a).
    let sim = &claim(&r, "theorem2.simulation").evidence;
    assert_eq!(sim["lyapunov_function"], "V2");
    assert!(sim["v_final"].as_f64().unwrap() < sim["v_initial"].as_f64().unwrap(), "{sim}");
    assert!(sim["max_estimate_excess"].as_f64().unwrap() < 1e-6, "{sim}");
    assert_eq!(claim(&r, "eq37.printed").origin, Origin::Paper);
    assert!(claim(&r, "eq37.printed").warnings.iter().any(|w| w.contains("vacuous")));
    // The model is the congruence of the wheel-level model (erratum 4).
    let m = claim(&r, "model.structure");
    assert_eq!(m.evidence["robots"][0]["congruence"]["matches"], true);
    assert!(m.evidence["robots"][0]["congruence"]["similarity_skew_defect"].as_f64().unwrap() > 1e-3);
    // (b): the Lipschitz ratio stays below the bound, and comes near it.
    let b = claim(&r, "projection.b").evidence["max_ratio_to_bound"].as_f64().unwrap();
    assert!(b <= 1.0 && b > 0.5, "{b}");
    // (37) as intended: a found state of erratum 5's family, then (38) fails along the run.
    let c = claim(&r, "eq37.intended");
    let ce = c.counterexample.as_ref().unwrap();
    let (v2_dot, rhs) = (ce["judged"]["V2_dot"].as_f64().unwrap(), ce["rhs37"].as_f64().unwrap());
    assert!(v2_dot > rhs, "{ce}");
    assert!(ce["excess"].as_f64().unwrap() > 0.0);
    for rb in ce["robots"].as_array().unwrap() {
        assert_eq!(rb["s_minus_s0"].as_f64(), Some(0.0), "{ce}");
    }
    let shape = &ce["shape"];
    assert!(
        shape["sum_ye2"].as_f64().unwrap()
            > 2.0 * c.evidence["rho"].as_f64().unwrap() / c.evidence["delta"].as_f64().unwrap() * 0.5
    );
    let traj = &c.evidence["trajectory38"];
    assert_eq!(traj["violated"], true, "{traj}");
    assert!(traj["max_violation"].as_f64().unwrap() > 0.0);
    // The free family also finds one, through (sᵢ − s₀)².
    assert!(c.evidence["rounds"][1]["excess"].as_f64().unwrap() > 0.0, "{}", c.evidence["rounds"][1]);
    let text = r.render_human();
    assert!(text.contains("refuted (paper)") && text.contains("the paper's eq37.intended refuted"), "{text}");
    assert_eq!(r.verdict(), Verdict::Passed, "{text}");
    schema_ok(&r);
}

/// (38)'s trajectory runs the file's method: under `auto` it hands over to Radau IIA
/// where the loop turns stiff, and its excess over the bound is Dormand–Prince's alone
/// (`method = explicit`, an independent integration) within the tolerances; the
/// implicit method from the start agrees too.
#[test]
fn the_trajectory_of_eq37_runs_the_files_method_and_agrees_with_dormand_prince() {
    use formation_core::Method;
    let run = |method: Method| {
        let scenario = etsro().modify(|s| s.simulation.method = method).unwrap();
        let r = verify_problem(&Problem::from_scenario(&scenario), &only(400, &["eq37.intended"])).unwrap();
        claim(&r, "eq37.intended").evidence["trajectory38"].clone()
    };
    let (auto, explicit, implicit) = (run(Method::Auto), run(Method::Explicit), run(Method::Implicit));
    assert_eq!(auto["method"], "explicit (Dormand–Prince), then implicit (Radau IIA)", "{auto}");
    assert!(auto["switched_after"].as_f64().unwrap() > 0.0, "{auto}");
    assert_eq!(explicit["method"], "explicit (Dormand–Prince)");
    assert_eq!(explicit["switched_after"], Value::Null);
    assert_eq!(implicit["method"], "implicit (Radau IIA)");
    for other in [&auto, &implicit] {
        assert_eq!(other["violated"], true);
        assert_eq!(other["first_violation_after"], explicit["first_violation_after"]);
        assert_eq!(other["at_elapsed"], explicit["at_elapsed"]);
        for k in ["max_violation", "v2_final"] {
            let (a, b) = (other[k].as_f64().unwrap(), explicit[k].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-6 * b.abs(), "{k}: {a} against {b}");
        }
    }
}

#[test]
fn kinematic_files_mark_the_dynamic_claims_not_applicable() {
    let r = verify_problem(&fig4_problem(), &options(200)).unwrap();
    for id in DYNAMIC {
        let c = claim(&r, id);
        assert_eq!(c.status, Status::NotApplicable, "{id}");
        assert_eq!(c.reason.as_deref(), Some("kinematic controller"));
    }
    assert_eq!(r.verdict(), Verdict::Passed);
    schema_ok(&r);
}

#[test]
fn a_non_diagonal_gain_refutes_projection_a_with_a_found_counterexample() {
    // Γ = 50 I with a symmetric coupling of 10 stays positive definite: a valid scenario.
    let coupled = etsro().modify(|s| {
        let Controller::Dynamic(ds) = &mut s.controller else { unreachable!("etsro is dynamic") };
        for d in ds {
            d.gain[(1, 3)] = 10.0;
            d.gain[(3, 1)] = 10.0;
        }
    });
    let p = Problem::from_scenario(&coupled.expect("Γ ≻ 0"));
    let r = verify_problem(&p, &only(2000, &["projection.a", "projection.b", "eq36.v2_decrease"])).unwrap();
    let c = claim(&r, "projection.a");
    assert_eq!(c.status, Status::Refuted, "{}", r.render_human());
    let ce = c.counterexample.as_ref().unwrap();
    assert!(ce["outward_rate"].as_f64().unwrap() > 0.0, "{ce}");
    let j = ["M̄11", "D̄11"].iter().position(|n| ce["parameter"] == *n).expect("a coupled parameter");
    let idx = [1, 3][j];
    let b = &p.dynamics().unwrap()[0].bounds[idx];
    let on = ce["theta_hat"][idx].as_f64().unwrap();
    assert!(((on - b.centre).abs() - (b.radius + b.layer)).abs() < 1e-12 * (1.0 + b.centre.abs()), "{ce}");
    assert_eq!(r.verdict(), Verdict::Failed);
    assert_eq!(claim(&r, "projection.b").status, Status::Held);
    assert_eq!(claim(&r, "eq36.v2_decrease").status, Status::Held);
    schema_ok(&r);
}

/// Which planted projection.
#[derive(Debug, Clone, Copy)]
enum Planted {
    /// Forgets the `1 − Ξ` factor: proj = π. Breaks (a) only.
    ForgetsFactor,
    /// Cuts outward π to zero in the layer: discontinuous. Breaks (b) only.
    HardCutoff,
    /// Scales inward π by `1 − Ξ` too (the misprint of erratum 7). Breaks (d) only.
    ScalesInward,
    /// Amplifies inward π by `1 + Ξ`. Breaks (c) only.
    AmplifiesInward,
}

impl ProjectionOperator for Planted {
    fn project(&self, b: &ProjectionBounds, pi: f64, est: f64) -> f64 {
        let (xi, outward) = (b.xi(est), b.xi_prime(est) * pi > 0.0);
        if xi <= 0.0 {
            return pi;
        }
        match (self, outward) {
            (Planted::ForgetsFactor, _) => pi,
            (Planted::HardCutoff, true) => 0.0,
            (Planted::ScalesInward, _) | (_, true) => (1.0 - xi) * pi,
            (Planted::AmplifiesInward, false) => (1.0 + xi) * pi,
            (_, false) => pi,
        }
    }
}

#[test]
fn each_planted_projection_breaks_its_own_property() {
    let ids = ["projection.a", "projection.b", "projection.c", "projection.d"];
    for (planted, broken) in [
        (Planted::ForgetsFactor, "projection.a"),
        (Planted::HardCutoff, "projection.b"),
        (Planted::AmplifiesInward, "projection.c"),
        (Planted::ScalesInward, "projection.d"),
    ] {
        let p = etsro_problem().with_projection(Arc::new(planted));
        let r = verify_problem(&p, &only(3000, &ids)).unwrap();
        for id in ids {
            let c = claim(&r, id);
            if id == broken {
                assert_eq!(c.status, Status::Refuted, "{planted:?} should break {id}: {}", r.render_human());
                assert!(c.counterexample.is_some());
            } else {
                assert!(
                    matches!(c.status, Status::Proved | Status::Held),
                    "{planted:?} broke {id}: {}",
                    r.render_human()
                );
            }
        }
        assert_eq!(r.verdict(), Verdict::Failed);
        schema_ok(&r);
    }
    // The forgotten factor lets the estimate leave its set in the adversarial run.
    let p = etsro_problem().with_projection(Arc::new(Planted::ForgetsFactor));
    let r = verify_problem(&p, &only(100, &["projection.a"])).unwrap();
    let ce = r.claims[0].counterexample.as_ref().unwrap();
    assert!(ce["boundary"]["max_outward_over_pi_max"].as_f64().unwrap() > 0.5, "{ce}");
    let sim = &r.claims[0].evidence["parameters"][0]["simulation"][0];
    assert_eq!(sim["held"], false, "{sim}");
}

/// The implemented loop with `+(x_e, θ_e)` instead of `−(x_e, θ_e)` in the torque law (34).
#[derive(Debug)]
struct TorqueSignError;

impl DynamicVectorField for TorqueSignError {
    fn rhs(
        &self,
        lp: &mut DynamicLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)?;
        for (i, (ev, d)) in lp.robots().iter().zip(lp.dynamics()).enumerate() {
            let e = &ev.kinematic.error;
            let rhs = -d.k1 * ev.nu_e - ev.regressor * ev.estimate + Vector2::new(e.xe, e.thetae);
            let tau = d.b_bar.lu().solve(&rhs).unwrap();
            let nu_dot = d.plant.acceleration(ev.nu, tau);
            let b = DYNAMIC_ROBOT_STATES * i;
            dy[b + 4] = nu_dot.x;
            dy[b + 5] = nu_dot.y;
        }
        Ok(())
    }
}

/// The implemented loop with the pose driven by α instead of the measured ν (1).
#[derive(Debug)]
struct PoseFromAlpha;

impl DynamicVectorField for PoseFromAlpha {
    fn rhs(
        &self,
        lp: &mut DynamicLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)?;
        for (i, ev) in lp.robots().iter().enumerate() {
            let b = DYNAMIC_ROBOT_STATES * i;
            let a = &ev.kinematic.command;
            let (sn, cs) = y[b + 2].sin_cos();
            dy[b] = a.v * cs;
            dy[b + 1] = a.v * sn;
            dy[b + 2] = a.omega;
        }
        Ok(())
    }
}

#[test]
fn planted_loop_errors_are_caught_by_the_claim_they_break() {
    let ids = ["eq19.lyapunov", "eq36.v2_decrease"];
    // A torque sign error breaks (36); (19) does not involve τ and still holds.
    let p = etsro_problem().with_dynamic_field(Arc::new(TorqueSignError));
    let r = verify_problem(&p, &only(2000, &ids)).unwrap();
    assert_eq!(claim(&r, "eq36.v2_decrease").status, Status::Refuted, "{}", r.render_human());
    assert_eq!(claim(&r, "eq19.lyapunov").status, Status::Held, "{}", r.render_human());
    let ce = claim(&r, "eq36.v2_decrease").counterexample.as_ref().unwrap();
    assert!(ce["judged"]["V2_dot"].as_f64().unwrap() > ce["judged"]["bound36"].as_f64().unwrap(), "{ce}");
    assert_eq!(ce["state"].as_array().unwrap().len(), 37);
    schema_ok(&r);
    // Pose rates from α drop the coupling terms x_e ν_ev + θ_e ν_eω: (19) fails.
    let p = etsro_problem().with_dynamic_field(Arc::new(PoseFromAlpha));
    let r = verify_problem(&p, &only(2000, &ids)).unwrap();
    let c = claim(&r, "eq19.lyapunov");
    assert_eq!(c.status, Status::Refuted, "{}", r.render_human());
    let ce = c.counterexample.as_ref().unwrap();
    // Shrunk: t = 0 and ν_e is what matters; Θ̃ shrinks to zero.
    assert_eq!(ce["t"].as_f64(), Some(0.0), "{ce}");
    for rb in ce["robots"].as_array().unwrap() {
        assert!(rb["theta_tilde"].as_array().unwrap().iter().all(|v| v.as_f64() == Some(0.0)), "{ce}");
    }
    schema_ok(&r);
}

#[test]
fn same_seed_same_dynamic_report() {
    let mut o = options(1500);
    o.seed = Some(11);
    let p: Problem = etsro_problem();
    let a = verify_problem(&p, &o).unwrap();
    let b = verify_problem(&p, &o).unwrap();
    assert_eq!(strip(&a), strip(&b));
    o.seed = Some(12);
    let c = verify_problem(&p, &o).unwrap();
    let i = CLAIMS.iter().position(|c| c.id == "eq36.v2_decrease").unwrap();
    assert_ne!(strip(&a)["claims"][i]["evidence"], strip(&c)["claims"][i]["evidence"]);
}

#[test]
fn dynamic_reports_do_not_depend_on_the_thread_count() {
    use formation_verify::sampling::{with_threads, BATCH};
    let ids = [
        "eq19.lyapunov",
        "projection.b",
        "projection.c",
        "projection.d",
        "eq36.v2_decrease",
        "eq37.intended",
    ];
    // Four batches, so that 2 and 3 threads really split them.
    let mut o = only(3 * BATCH + 11, &ids);
    o.seed = Some(5);
    let problems = [
        ("etsro", etsro_problem()),
        ("torque sign error", etsro_problem().with_dynamic_field(Arc::new(TorqueSignError))),
        ("hard cutoff", etsro_problem().with_projection(Arc::new(Planted::HardCutoff))),
    ];
    for (what, p) in problems {
        let serial = with_threads(1, || verify_problem(&p, &o).unwrap());
        let refuted = |id| claim(&serial, id).status == Status::Refuted;
        assert!(refuted("eq37.intended"), "{what}: {}", serial.render_human());
        match what {
            "torque sign error" => assert!(refuted("eq36.v2_decrease")),
            "hard cutoff" => assert!(refuted("projection.b")),
            _ => assert!(!refuted("eq36.v2_decrease") && !refuted("projection.b")),
        }
        for threads in [2, 3] {
            let parallel = with_threads(threads, || verify_problem(&p, &o).unwrap());
            assert_eq!(strip(&parallel), strip(&serial), "{what}: {threads} threads");
        }
    }
}

#[test]
fn coincident_start_poses_are_a_model_warning() {
    let p = etsro().modify(|s| s.formation.robots[2].start = s.formation.robots[0].start);
    let p = Problem::from_scenario(&p.expect("coincident starts are a warning, not an error"));
    let r = verify_problem(&p, &only(100, &["model.structure"])).unwrap();
    let c = &r.claims[0];
    assert_eq!(c.status, Status::Proved);
    assert!(
        c.warnings.iter().any(|w| w.contains("erratum 6") && w.contains("r1") && w.contains("r3")),
        "{:?}",
        c.warnings
    );
}

#[test]
#[ignore = "prints reports for a person to read"]
fn print_reports() {
    let r = verify_problem(&etsro_problem(), &options(2000)).unwrap();
    println!("{}", r.render_human());
    for c in &r.claims {
        println!("{} {:.1} ms", c.id, c.elapsed_ms);
    }
}
