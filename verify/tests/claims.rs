//! End-to-end tests of the six claims on hand-built formations (closed-form paths
//! with interval enclosures, independent of the language).

use std::sync::Arc;

use formation_core::closed_loop::{ClosedLoop, ROBOT_STATES};
use formation_core::controller::sinc;
use formation_core::{NumericalFailure, Pose, Scenario, ScenarioSpec};
use formation_verify::fixtures::{
    cusp_problem, fig4, fig4_problem, fig5, fig5_paths, fig5_problem, paper_problem,
};
use formation_verify::{
    verify_problem, Problem, Report, Status, VectorField, Verdict, VerifyError, VerifyOptions,
};
use serde_json::Value;

mod common;
use common::strip;

fn options(samples: u64) -> VerifyOptions {
    VerifyOptions {
        file: "test.formation".into(),
        samples: Some(samples),
        seed: None,
        only: None,
        margins: false,
    }
}

fn claim<'a>(r: &'a Report, id: &str) -> &'a formation_verify::ClaimResult {
    r.claims.iter().find(|c| c.id == id).unwrap_or_else(|| panic!("no claim {id}"))
}

fn assert_all_pass(r: &Report) {
    for c in &r.claims {
        // cert.gains is not applicable without `limits { v_max, omega_max }`, cert.sampled
        // without `sample_period`, the safety claims without `safety { ... }`.
        let dynamic_only = formation_verify::CLAIMS.iter().any(|i| i.id == c.id && i.dynamic_only)
            || c.id == "cert.gains"
            || c.id == "cert.sampled"
            || c.id.starts_with("safety.");
        assert!(
            matches!(c.status, Status::Proved | Status::Held)
                || (dynamic_only && c.status == Status::NotApplicable),
            "{} is {:?}: {:?}\n{}",
            c.id,
            c.status,
            c.reason,
            r.render_human()
        );
    }
    assert_eq!(r.verdict(), Verdict::Passed);
}

#[test]
fn fig4_every_claim_proved_or_held() {
    let r = verify_problem(&fig4_problem(), &options(4000)).unwrap();
    assert_eq!(r.claims.len(), formation_verify::CLAIMS.len());
    assert_all_pass(&r);
    assert_eq!(claim(&r, "assumption1.regular").status, Status::Proved);
    assert_eq!(claim(&r, "eq21.gain_condition").status, Status::Proved);
    assert_eq!(claim(&r, "eq19.lyapunov").status, Status::Held);
    assert_eq!(claim(&r, "eq22.s_rate").status, Status::Held);
    assert_eq!(claim(&r, "formation.sanity").status, Status::Proved);
    // (21): ε₂ = 5 · 0.5 · 0.5 − 0.12 = 1.13, certified from below.
    let eps2 = claim(&r, "eq21.gain_condition").evidence["eps2"].as_f64().unwrap();
    assert!(eps2 <= 1.13 && eps2 > 1.13 - 1e-12, "{eps2}");
    // ε₁ = min |ξ'|² = 0.01 (at s = 10πk).
    let eps1 = claim(&r, "assumption1.regular").evidence["eps1"].as_f64().unwrap();
    assert!(eps1 <= 0.01 && eps1 > 0.0099, "{eps1}");
    // Erratum 8: y_e of robot 1 is still ≈ 1.477 m at t = 30 — a warning, not a refutation.
    let sim = claim(&r, "theorem2.simulation");
    let ye = sim.evidence["final_errors"][0]["ye"].as_f64().unwrap();
    assert!((ye - 1.4774).abs() < 2e-3, "{ye}");
    assert!(sim.warnings.iter().any(|w| w.contains("r1") && w.contains("y_e = 1.47")), "{:?}", sim.warnings);
}

#[test]
fn fig5_every_claim_proved_or_held() {
    let r = verify_problem(&fig5_problem(), &options(4000)).unwrap();
    assert_all_pass(&r);
    let closest = &claim(&r, "formation.sanity").evidence["closest_desired"];
    // Robots 1 and 2 (or 1 and 3) come within 0.5 m of each other at 0.1 s = π/2 + kπ.
    assert!((closest["distance_upper"].as_f64().unwrap() - 0.5).abs() < 1e-4, "{closest}");
    assert!(closest["distance_lower"].as_f64().unwrap() <= 0.5);
}

#[test]
fn tuned_fig4_converges_without_warnings() {
    let p = paper_problem("fig4-tuned", formation_verify::fixtures::fig4_paths(), 2.0, 1.0, 0.5);
    let r = verify_problem(&p, &options(1000)).unwrap();
    assert_all_pass(&r);
    assert!(claim(&r, "theorem2.simulation").warnings.is_empty());
}

#[test]
fn cusp_refutes_assumption1_at_zero() {
    let r = verify_problem(&cusp_problem(), &options(500)).unwrap();
    let c = claim(&r, "assumption1.regular");
    assert_eq!(c.status, Status::Refuted, "{}", r.render_human());
    let ce = c.counterexample.as_ref().unwrap();
    assert_eq!(ce["robot"], "cusp");
    assert_eq!(ce["s"].as_f64(), Some(0.0));
    assert_eq!(r.verdict(), Verdict::Failed);
    assert!(r.render_human().contains("assumption1.regular (refuted)"));
}

#[test]
fn eps_omega_too_large_refutes_21() {
    // 1.3 > 5 · 0.5 · 0.5 = 1.25.
    let p = paper_problem("eps-too-large", formation_verify::fixtures::fig4_paths(), 150.0, 70.0, 1.3);
    let r = verify_problem(&p, &options(4000)).unwrap();
    let c = claim(&r, "eq21.gain_condition");
    assert_eq!(c.status, Status::Refuted);
    assert_eq!(c.counterexample.as_ref().unwrap()["eps_omega"].as_f64(), Some(1.3));
    // With no positive ε₂, (22) cannot hold as stated: ṡᵢ < 0 is reachable at t = 0.
    let rate = claim(&r, "eq22.s_rate");
    assert_eq!(rate.status, Status::Refuted, "{}", r.render_human());
    let ce = rate.counterexample.as_ref().unwrap();
    assert_eq!(ce["t"].as_f64(), Some(0.0), "{ce}");
    assert_eq!(r.verdict(), Verdict::Failed);
}

/// The implemented loop with a sign error planted in (18): `+ y_e v̄ ϖ sinc θ_e`.
#[derive(Debug)]
struct SignError;

impl VectorField for SignError {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.evaluate(t, y)?;
        let varpi = lp.shared().s0_dot;
        let f = lp.formation();
        for (i, (ev, robot)) in lp.robots().iter().zip(&f.robots).enumerate() {
            let b = ROBOT_STATES * i;
            let (e, q) = (&ev.error, &ev.quantities);
            let omega =
                -robot.gains.k2 * e.thetae + e.ye * q.v_bar * varpi * sinc(e.thetae) + q.omega_bar * varpi;
            let (sn, cs) = y[b + 2].sin_cos();
            dy[b] = ev.command.v * cs;
            dy[b + 1] = ev.command.v * sn;
            dy[b + 2] = omega;
            dy[b + 3] = ev.s_dot;
        }
        let last = dy.len() - 1;
        dy[last] = varpi;
        Ok(())
    }
}

#[test]
fn planted_sign_error_is_caught_with_a_shrunk_counterexample() {
    let p = fig4_problem().with_field(Arc::new(SignError));
    let mut o = options(2000);
    o.only = Some(vec!["eq19.lyapunov".into()]);
    let r = verify_problem(&p, &o).unwrap();
    assert_eq!(r.claims.len(), 1);
    let c = &r.claims[0];
    assert_eq!(c.status, Status::Refuted);
    let ce = c.counterexample.as_ref().unwrap();
    // Shrunk: t = 0, every robot at s₀, and the offsets that do not matter set to zero.
    assert_eq!(ce["t"].as_f64(), Some(0.0), "{ce}");
    let mut zeros = 0;
    for rb in ce["robots"].as_array().unwrap() {
        assert_eq!(rb["s_minus_s0"].as_f64(), Some(0.0), "{ce}");
        for k in ["dx", "dy", "dtheta"] {
            let v = rb["offset"][k].as_f64().unwrap();
            // Readable: short decimals.
            assert!(format!("{v}").len() <= 5, "{k} = {v} in {ce}");
            zeros += usize::from(v == 0.0);
        }
    }
    assert!(zeros >= 6, "{ce}");
    // The pasted-back state reproduces the failure.
    assert!(ce["judged"]["badness"].as_f64().unwrap() > 1.0);
    assert_eq!(ce["state"].as_array().unwrap().len(), 13);
    // The implemented loop passes the same check.
    let ok = verify_problem(&fig4_problem(), &o).unwrap();
    assert_eq!(ok.claims[0].status, Status::Held);
}

#[test]
fn same_seed_same_report_apart_from_timings() {
    let mut o = options(5000);
    o.seed = Some(42);
    let a = verify_problem(&fig4_problem(), &o).unwrap();
    let b = verify_problem(&fig4_problem(), &o).unwrap();
    assert_eq!(strip(&a), strip(&b));
    o.seed = Some(43);
    let c = verify_problem(&fig4_problem(), &o).unwrap();
    assert_ne!(strip(&a)["claims"][2]["evidence"], strip(&c)["claims"][2]["evidence"]);
}

/// The implemented loop with an error planted in ω late in the run only (t > 29.97 of
/// Fig. 4's 30 s): a rare failure, so the first one falls in a later batch.
#[derive(Debug)]
struct LateError;

impl VectorField for LateError {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)?;
        if t > 29.97 {
            dy[2] += 1.0;
        }
        Ok(())
    }
}

#[test]
fn reports_do_not_depend_on_the_thread_count() {
    use formation_verify::sampling::{with_threads, BATCH};
    // Four batches, so that 2 and 3 threads really split them.
    let mut o = options(3 * BATCH + 11);
    o.only = Some(vec!["eq19.lyapunov".into(), "eq22.s_rate".into()]);
    o.seed = Some(13);
    let eps_too_large =
        paper_problem("eps-too-large", formation_verify::fixtures::fig4_paths(), 150.0, 70.0, 1.3);
    let problems = [
        ("fig4", fig4_problem()),
        ("late error", fig4_problem().with_field(Arc::new(LateError))),
        ("sign error", fig4_problem().with_field(Arc::new(SignError))),
        ("eps too large", eps_too_large),
    ];
    for (what, p) in problems {
        let serial = with_threads(1, || verify_problem(&p, &o).unwrap());
        let statuses: Vec<Status> = serial.claims.iter().map(|c| c.status).collect();
        match what {
            "fig4" => assert_eq!(statuses, [Status::Held, Status::Held]),
            "eps too large" => assert_eq!(statuses[1], Status::Refuted),
            _ => assert_eq!(statuses[0], Status::Refuted),
        }
        if what == "late error" {
            // The rare failure really is found first in a later batch.
            let ce = serial.claims[0].counterexample.as_ref().unwrap();
            let k = ce["case_index"].as_u64().unwrap();
            assert!(k >= BATCH, "first failure in case {k}");
            assert!(serial.claims[0].evidence["failures"].as_u64().unwrap() >= 3);
        }
        for threads in [2, 3] {
            let parallel = with_threads(threads, || verify_problem(&p, &o).unwrap());
            assert_eq!(strip(&parallel), strip(&serial), "{what}: {threads} threads");
        }
    }
}

/// cert.local_rate certifies its distinct linearisations side by side: the report is
/// the serial one on any thread count (Fig. 4 with three different k1 gives three).
#[test]
fn local_rate_does_not_depend_on_the_thread_count() {
    use formation_verify::sampling::with_threads;
    let mut o = options(64);
    o.only = Some(vec!["cert.local_rate".into()]);
    let scenario = fig4()
        .modify(|s| {
            for (r, k1) in s.formation.robots.iter_mut().zip([150.0, 100.0, 60.0]) {
                r.gains.k1 = k1;
            }
        })
        .unwrap();
    let p = Problem::from_scenario(&scenario);
    let serial = with_threads(1, || verify_problem(&p, &o).unwrap());
    let c = claim(&serial, "cert.local_rate");
    assert_eq!(c.status, Status::Proved, "{c:?}");
    let alphas: Vec<f64> =
        c.evidence["robots"].as_array().unwrap().iter().map(|r| r["alpha"].as_f64().unwrap()).collect();
    assert!(alphas.len() == 3 && alphas[0] != alphas[1] && alphas[1] != alphas[2], "{alphas:?}");
    let parallel = with_threads(2, || verify_problem(&p, &o).unwrap());
    assert_eq!(strip(&parallel), strip(&serial), "2 threads");
}

/// Regularity and the path ranges (cert.bounds, cert.input_bounds) run the robots side
/// by side: the report is the serial one on any thread count, with the robots in
/// order, on Fig. 4's and Fig. 5's distinct paths and on a cusp (a refutation).
#[test]
fn path_searches_do_not_depend_on_the_thread_count() {
    use formation_verify::sampling::with_threads;
    let mut o = options(64);
    o.only = Some(vec!["assumption1.regular".into(), "cert.bounds".into(), "cert.input_bounds".into()]);
    for (what, p) in [("fig4", fig4_problem()), ("cusp", cusp_problem()), ("fig5", fig5_problem())] {
        let serial = with_threads(1, || verify_problem(&p, &o).unwrap());
        let regular = claim(&serial, "assumption1.regular");
        let names: Vec<&str> = regular.evidence["robots"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["robot"].as_str().unwrap())
            .collect();
        assert!(names.len() > 1 || what == "cusp", "{what}: {names:?}");
        for threads in [2, 3] {
            let parallel = with_threads(threads, || verify_problem(&p, &o).unwrap());
            assert_eq!(strip(&parallel), strip(&serial), "{what}: {threads} threads");
        }
    }
}

#[test]
fn report_validates_against_the_schema() {
    for p in [fig4_problem(), cusp_problem()] {
        let r = verify_problem(&p, &options(500)).unwrap();
        let v: Value = serde_json::from_str(&r.to_json()).unwrap();
        let errs = formation_verify::schema::validate_report(&v);
        assert!(errs.is_empty(), "{errs:#?}");
    }
    let planted = fig4_problem().with_field(Arc::new(SignError));
    let r = verify_problem(&planted, &options(300)).unwrap();
    let v = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&v).is_empty());
    // And the validator rejects a broken report.
    let mut broken = v.clone();
    broken["claims"][0]["status"] = "maybe".into();
    broken["claims"][1]["evidence"].as_object_mut().unwrap().remove("eps2");
    let errs = formation_verify::schema::validate_report(&broken);
    assert!(errs.iter().any(|e| e.contains("maybe")) && errs.iter().any(|e| e.contains("eps2")), "{errs:?}");
}

#[test]
fn only_selects_and_rejects_unknown_ids() {
    let mut o = options(100);
    o.only = Some(vec!["formation.sanity".into(), "eq21.gain_condition".into()]);
    let r = verify_problem(&fig4_problem(), &o).unwrap();
    let ids: Vec<&str> = r.claims.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, ["eq21.gain_condition", "formation.sanity"]);
    o.only = Some(vec!["eq99.nothing".into()]);
    match verify_problem(&fig4_problem(), &o) {
        Err(e @ VerifyError::UnknownClaim { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("eq99.nothing") && msg.contains("eq19.lyapunov"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn verdict_counts_toolkit_claims_only() {
    let mut r = verify_problem(&fig4_problem(), &options(100)).unwrap();
    assert_eq!(r.verdict(), Verdict::Passed);
    r.claims[0].origin = formation_verify::Origin::Paper;
    r.claims[0].status = Status::Refuted;
    assert_eq!(r.verdict(), Verdict::Passed, "paper claims never count");
    r.claims[1].status = Status::Inconclusive;
    assert_eq!(r.verdict(), Verdict::Failed);
    r.claims[1].status = Status::NotApplicable;
    assert_eq!(r.verdict(), Verdict::Passed);
    r.claims[2].status = Status::Refuted;
    assert_eq!(r.verdict(), Verdict::Failed);
    r.claims[3].numerical_failure = Some("NaN".into());
    assert_eq!(r.verdict(), Verdict::NumericalFailure);
}

/// `formation.sanity` on `scenario` changed by `edit` (validated again).
fn with_sanity(scenario: Scenario, edit: impl FnOnce(&mut ScenarioSpec)) -> Report {
    let p = Problem::from_scenario(&scenario.modify(edit).expect("a valid change"));
    let mut o = options(100);
    o.only = Some(vec!["formation.sanity".into()]);
    verify_problem(&p, &o).unwrap()
}

#[test]
fn sanity_catches_coincident_starts_and_the_safety_radius() {
    // Spec erratum 6: robots 1 and 3 of the printed experiment start at the same pose.
    let r = with_sanity(fig4(), |p| {
        p.formation.robots[2].start = Pose { x: -4.0, y: 2.0, theta: 0.0 };
    });
    assert_eq!(r.claims[0].status, Status::Refuted);
    assert_eq!(r.claims[0].counterexample.as_ref().unwrap()["robots"], serde_json::json!(["r1", "r3"]));
    // Fig. 4 desired positions are exactly 1 m apart at equal s.
    let r = with_sanity(fig4(), |p| p.formation.safety_radius = Some(1.2));
    assert_eq!(r.claims[0].status, Status::Refuted);
    let r = with_sanity(fig4(), |p| p.formation.safety_radius = Some(0.9));
    assert_eq!(r.claims[0].status, Status::Proved, "{}", r.render_human());
    let lower = r.claims[0].evidence["closest_desired"]["distance_lower"].as_f64().unwrap();
    assert!(lower <= 1.0 && lower > 0.999, "{lower}");
    // Fig. 5: the sinusoids come within 0.5 m of the line.
    let r = with_sanity(fig5(), |p| p.formation.safety_radius = Some(0.6));
    assert_eq!(r.claims[0].status, Status::Refuted);
    let _ = fig5_paths();
}

#[test]
fn human_output_lists_every_claim() {
    let r = verify_problem(&fig4_problem(), &options(200)).unwrap();
    let text = r.render_human();
    for c in &r.claims {
        assert!(text.contains(&c.id), "{text}");
    }
    assert!(text.contains("result: every toolkit claim proved or held"), "{text}");
    assert!(!text.contains("(exit"), "the library decides no exit status: {text}");
    let style = formation_verify::render::Style { exit_status: Some(0), ..Default::default() };
    assert!(r.render(&style).trim_end().ends_with("(exit 0)"), "the caller's status is shown");
}

#[test]
#[ignore = "prints reports for a person to read"]
fn print_reports() {
    let o = options(10_000);
    println!("{}", verify_problem(&fig4_problem(), &o).unwrap().render_human());
    let r = verify_problem(&fig4_problem().with_field(Arc::new(SignError)), &o).unwrap();
    println!("{}", r.render_human());
    println!("{}", verify_problem(&cusp_problem(), &o).unwrap().to_json());
}

/// A vector field that always fails, as a NaN deep in a user's path would.
#[derive(Debug)]
struct AlwaysFails;

impl VectorField for AlwaysFails {
    fn rhs(&self, _: &mut ClosedLoop<'_>, t: f64, _: &[f64], _: &mut [f64]) -> Result<(), NumericalFailure> {
        Err(NumericalFailure::NonFinite { robot: "r1".into(), t, quantity: "ω̄_d".into() })
    }
}

#[test]
fn numerical_failures_are_reported_with_exit_3() {
    let p = fig4_problem().with_field(Arc::new(AlwaysFails));
    let mut o = options(100);
    o.only = Some(vec!["eq19.lyapunov".into(), "eq22.s_rate".into()]);
    let r = verify_problem(&p, &o).unwrap();
    for c in &r.claims {
        assert_eq!(c.status, Status::Inconclusive);
        assert!(c.numerical_failure.as_ref().unwrap().contains("ω̄_d"));
    }
    assert_eq!(r.verdict(), Verdict::NumericalFailure);
    assert!(r.render_human().contains("numerical failure"));
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());
}

#[test]
#[ignore = "throughput of the Lyapunov check (run with --release for the real figure)"]
fn lyapunov_throughput() {
    let mut o = options(1_000_000);
    o.only = Some(vec!["eq19.lyapunov".into()]);
    let r = verify_problem(&fig4_problem(), &o).unwrap();
    let ms = r.claims[0].elapsed_ms;
    println!("1e6 Lyapunov checks on Fig. 4 in {ms:.1} ms: {:.2e} checks/s", 1e9 / ms);
}
