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

/// Every robot's ultimate bound is no looser than `before` (the bounds of the SDD
/// search's P, rounded up), and every component proved with a P of its own names that
/// P's ρ below 1 and its bound.
fn ultimate_no_looser(e: &serde_json::Value, before: &[f64]) {
    const NAMES: [&str; 6] = ["xe", "ye", "thetae", "s_minus_s0", "ve", "omegae"];
    for robot in e["robots"].as_array().unwrap() {
        let u = &robot["ultimate_bound_per_unit_d"];
        for (name, b) in NAMES.iter().zip(before) {
            let v = u[*name].as_f64().unwrap();
            assert!(v <= *b, "{name}: {v} > {b}");
        }
        for own in u["own_p"].as_array().unwrap() {
            let name = own["component"].as_str().unwrap();
            assert_eq!(own["bound"], u[name], "{own}");
            assert!(own["rho"].as_f64().unwrap() < 1.0, "{own}");
        }
    }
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
    assert!((0.066515..=0.0669872981).contains(&alpha), "{alpha}");
    ultimate_no_looser(e, &[15.88, 17.93, 22.92, 18.10]);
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
    // The cap is −ln(0.9999861)/T ≈ 2.78e-3; the proof, in the basis of each sub-box's
    // centre, holds at 0.995 of the candidate (2.777e-3). The SDD search's 2.638e-3 is a
    // lower bound for the exact one.
    assert!((2.638e-3..2.78e-3).contains(&alpha), "{alpha}");
    ultimate_no_looser(e, &[9625.0, 9446.0, 12729.0, 12472.0, 2556.0, 4281.0]);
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

/// Section 10's simulation oracle at the file's T and D, with the certified rate and
/// the worst condition number over robots.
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
    assert_decays_near_the_formation(&scenario(rel), alpha, cond);
}

/// The same oracle at the ends of the margins: at (T_file, D*) and at (T*, D_file),
/// with the rate and the condition number of the interval that proves each.
#[test]
fn the_sampled_loop_decays_at_the_ends_of_its_margins() {
    let rel = "examples/fig4-tuned-sampled.formation";
    let options = VerifyOptions {
        file: rel.into(),
        samples: Some(200),
        only: Some(vec![SAMPLED.to_string()]),
        margins: true,
        ..VerifyOptions::default()
    };
    let base = scenario(rel);
    let r = verify(&base, &options).unwrap();
    let e = &claim(&r, SAMPLED).evidence;
    let file = base.plant().sampled.unwrap();
    for key in ["max_delay", "max_sample_period"] {
        let m = &e[key];
        let value = m["value"].as_f64().unwrap_or_else(|| panic!("{key}: {m}"));
        let last = m["intervals"].as_array().unwrap().last().unwrap_or_else(|| panic!("{key}: {m}"));
        let (rho, cond) = (last["rho"].as_f64().unwrap(), last["cond_p"].as_f64().unwrap());
        // Just inside the interval's top (an end at a multiple of T leaves ℓ undecided).
        let at = value - 1e-9 * file.period;
        let (period, delay) = if key == "max_delay" { (file.period, at) } else { (at, file.delay) };
        let alpha = -rho.ln() / period;
        eprintln!("{key}: T = {period}, D = {delay}, α_S = {alpha}, cond P = {cond}");
        let near = base
            .modify(|s| s.sampled = Some(formation_core::plant::SampledControl { period, delay, ..file }))
            .unwrap();
        assert_decays_near_the_formation(&near, alpha, cond);
    }
}

/// Section 10's simulation oracle. The nonlinear sampled loop (`simulate`'s semantics:
/// measured at t_k − D, held on [t_k, t_k+1)), noise off, runs from the formation and
/// from 1 mm beside it for 5/α_S. On the curved path neither run reaches zero error
/// (the held feed-forward leaves a floor), but their difference obeys the linearised
/// sampled loop to first order — the loop S certifies — so it must decay like
/// `sqrt(cond P) e^{−α_S t}`, up to second-order terms.
fn assert_decays_near_the_formation(base: &Scenario, alpha: f64, cond: f64) {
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

/// The file's own loop refuted: fig4-tuned held for 1.25 s (k1 T = 2.5) has, at the p
/// the ideal run visits, a real eigenvalue beyond −1, enclosed by Krawczyk's operator;
/// the witness names the robot, the time, its p inside the p-box and λ. With high
/// gains and a delay beyond a period the loop oscillates: a complex pair.
#[test]
fn too_slow_or_too_late_sampling_is_refuted_at_a_p_the_run_visits() {
    let rel = "examples/fig4-tuned-sampled.formation";
    let slow = scenario(rel)
        .modify(|s| {
            let held = s.sampled.expect("the example is sampled");
            s.sampled = Some(formation_core::plant::SampledControl { period: 1.25, delay: 0.0, ..held });
        })
        .unwrap();
    let options =
        VerifyOptions { file: rel.into(), only: Some(vec![SAMPLED.to_string()]), ..VerifyOptions::default() };
    let r = verify(&slow, &options).unwrap();
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Refuted, "{c:?}");
    let w = c.counterexample.as_ref().unwrap();
    assert_eq!(w["rechecked"], true);
    let lambda: [f64; 2] = serde_json::from_value(w["lambda"].clone()).unwrap();
    assert!(lambda[0] <= lambda[1] && lambda[1] < -1.0, "{w}");
    let t = w["t"].as_f64().unwrap();
    assert!((0.0..=30.0).contains(&t), "{w}");
    let robot = c.evidence["robots"].as_array().unwrap().iter().find(|x| x["robot"] == w["robot"]).unwrap();
    let p: [f64; 3] = serde_json::from_value(w["p"].clone()).unwrap();
    let p_box: Vec<[f64; 2]> = serde_json::from_value(robot["p_box"].clone()).unwrap();
    for (x, [lo, hi]) in p.iter().zip(&p_box) {
        assert!(lo <= x && x <= hi, "{p:?} outside {p_box:?}");
    }
    assert!(c.summary.contains("|λ| > 1"), "{}", c.summary);
    assert!(w["lambda_im"].is_null(), "{w}");
    let json = serde_json::to_value(&r).unwrap();
    assert!(formation_verify::schema::validate_report(&json).is_empty());

    // High gains with a delay beyond a period: an oscillation, refuted by an enclosed
    // complex pair; the nonlinear sampled loop (`simulate`) indeed runs away.
    let shaky = scenario(rel)
        .modify(|s| {
            let held = s.sampled.expect("the example is sampled");
            s.sampled = Some(formation_core::plant::SampledControl { period: 0.1, delay: 0.12, ..held });
            for r in &mut s.formation.robots {
                r.gains.k1 = 12.0;
                r.gains.k2 = 6.0;
            }
        })
        .unwrap();
    let r = verify(&shaky, &options).unwrap();
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Refuted, "{c:?}");
    let w = c.counterexample.as_ref().unwrap();
    let im: [f64; 2] = serde_json::from_value(w["lambda_im"].clone()).unwrap();
    assert!(im[0] > 0.0 && w["modulus_lower"].as_f64().unwrap() > 1.0, "{w}");
    let mut worst = 0.0f64;
    shaky
        .simulate(&RunOptions::default(), |smp| {
            worst = smp.robots.iter().fold(worst, |m, r| m.max(r.xe.abs()).max(r.ye.abs()));
            Ok(())
        })
        .unwrap();
    assert!(worst > 100.0, "the refuted loop stayed near its paths: {worst}");
}

/// `tune` on a sampled file maximises S's α_S at the file's T and D: the tuned gains
/// beat the file's, and `verify` proves cert.sampled with them at the rate `tune`
/// reports (the winner re-proved by an independent run of the claim).
#[test]
fn tune_on_a_sampled_file_maximises_alpha_s_and_verify_proves_it() {
    use formation_verify::{tune, TuneOutcome};
    let rel = "examples/fig4-tuned-sampled.formation";
    let base = scenario(rel);
    let TuneOutcome::Found(g) = tune(&base).unwrap() else { panic!("no gains") };
    // Its first proofs run side by side: the answer is the serial one.
    let serial = formation_core::parallel::with_threads(1, || tune(&base).unwrap());
    assert_eq!(
        serial,
        TuneOutcome::Found(g.clone()),
        "one thread against {}",
        formation_core::parallel::thread_count(3)
    );
    assert_eq!(g.sampled, Some((0.05, 0.01)), "{g:?}");
    let file = g.alpha_file.expect("the file's gains are proved");
    // The SDD search's 0.066515 is a lower bound for the exact one; the cap is U's.
    assert!((0.066515..=0.0669872981).contains(&file), "{g:?}");
    assert!(g.alpha > file && g.alpha <= g.alpha_best, "{g:?}");
    let json = TuneOutcome::Found(g.clone()).to_json();
    assert_eq!((json["rate"].as_str(), json["sample_period"].as_f64()), (Some("S"), Some(0.05)));
    assert!(TuneOutcome::Found(g.clone()).fragment(1.0).contains("certified sampled rate α_S = "));
    let tuned = base
        .modify(|s| {
            for r in &mut s.formation.robots {
                r.gains.k1 = g.k1;
                r.gains.k2 = g.k2;
            }
            s.formation.sync.eps_omega = g.eps_omega;
        })
        .unwrap();
    let options =
        VerifyOptions { file: rel.into(), only: Some(vec![SAMPLED.to_string()]), ..VerifyOptions::default() };
    let r = verify(&tuned, &options).unwrap();
    let c = claim(&r, SAMPLED);
    assert_eq!(c.status, Status::Proved, "{c:?}");
    let alpha = c.evidence["alpha_s"].as_f64().unwrap();
    assert!(alpha >= g.alpha * (1.0 - 1e-12), "verify proves {alpha}, tune said {}", g.alpha);
    for robot in c.evidence["robots"].as_array().unwrap() {
        let cap = -robot["frozen_radius"].as_f64().unwrap().ln() / 0.05;
        assert!(alpha <= cap, "{alpha} above the frozen cap {cap}");
    }
}

/// With more than one thread the claims run side by side, `cert.sampled` first, and
/// are taken back in report order: the whole report (times aside) is the serial one.
#[test]
fn claims_side_by_side_leave_the_report_as_the_serial_one() {
    let rel = "examples/fig4-tuned-sampled.formation";
    let s = scenario(rel);
    let options = VerifyOptions { file: rel.into(), samples: Some(50), ..VerifyOptions::default() };
    let timeless = |mut r: Report| {
        r.elapsed_ms = 0.0;
        for c in &mut r.claims {
            c.elapsed_ms = 0.0;
        }
        serde_json::to_string(&r).unwrap()
    };
    let serial = formation_core::parallel::with_threads(1, || verify(&s, &options).unwrap());
    assert_eq!(claim(&serial, SAMPLED).status, Status::Proved);
    let serial = timeless(serial);
    for threads in [2, 3] {
        let parallel = formation_core::parallel::with_threads(threads, || verify(&s, &options).unwrap());
        let ids: Vec<&str> = parallel.claims.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, formation_verify::claim_ids(), "the claims in their fixed order");
        assert_eq!(timeless(parallel), serial, "{threads} threads");
    }
}
