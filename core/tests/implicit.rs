//! The implicit method (Radau IIA, `method = implicit`) on the paper's Fig. 4 loop,
//! against the explicit Dormand–Prince solution, and what `method = auto` chooses.

mod common;

use std::sync::Arc;

use approx::assert_relative_eq;
use common::fig4;
use formation_core::closed_loop::ClosedLoop;
use formation_core::dynamic_loop::DynamicLoop;
use formation_core::path::Path;
use formation_core::reference::fig4_paths;
use formation_core::simulate::{choose_method, simulate_to_vec, SimulatedLoop, SimulationError};
use formation_core::{CoreError, Method, NumericalFailure, SimulationSettings};
use nalgebra::Vector2;

fn settings(method: Method) -> SimulationSettings {
    SimulationSettings { method, ..SimulationSettings::default() }
}

#[test]
fn implicit_reproduces_erratum_8_in_far_fewer_steps() {
    let f = fig4(150.0, 70.0, 0.12);
    let (imp, is) = simulate_to_vec(&f, &settings(Method::Implicit)).unwrap();
    let (exp, es) = simulate_to_vec(&f, &settings(Method::Explicit)).unwrap();
    assert_eq!(is.method, Method::Implicit);
    assert_eq!(es.method, Method::Explicit);
    // Same grid, last sample exactly at t_end.
    assert_eq!(imp.len(), 3001);
    assert_eq!(imp.last().unwrap().t, 30.0);
    for (a, b) in imp.iter().zip(&exp) {
        assert_eq!(a.t, b.t);
    }
    let last = imp.last().unwrap();
    assert_relative_eq!(last.robots[0].ye, 1.4774, epsilon = 2e-3);
    assert_relative_eq!(last.robots[1].ye, -0.297, epsilon = 2e-3);
    assert_relative_eq!(last.robots[2].ye, -0.687, epsilon = 2e-3);
    // The two methods agree along the whole trajectory (dense output included).
    let mut max_diff: f64 = 0.0;
    for (a, b) in imp.iter().zip(&exp) {
        for (ra, rb) in a.robots.iter().zip(&b.robots) {
            for (x, y) in [(ra.x, rb.x), (ra.y, rb.y), (ra.theta, rb.theta), (ra.s, rb.s), (ra.ye, rb.ye)] {
                max_diff = max_diff.max((x - y).abs());
            }
        }
    }
    assert!(max_diff < 1e-5, "implicit and explicit differ by {max_diff}");
    assert!(is.max_v_increase < 1e-6, "V increased by {}", is.max_v_increase);
    // Stability no longer limits the step: far fewer steps, and fewer right-hand sides.
    assert!(is.steps.accepted * 5 < es.steps.accepted, "implicit {:?}, explicit {:?}", is.steps, es.steps);
    assert!(is.steps.rhs_evaluations < es.steps.rhs_evaluations, "{:?} vs {:?}", is.steps, es.steps);
    println!("implicit {:?} {:?}\nexplicit {:?}", is.steps, is.implicit, es.steps);
}

#[test]
fn implicit_tuned_gains_converge() {
    let (samples, stats) = simulate_to_vec(&fig4(2.0, 1.0, 0.5), &settings(Method::Implicit)).unwrap();
    let last = samples.last().unwrap();
    for r in &last.robots {
        for e in [r.xe, r.ye, r.thetae] {
            assert!(e.abs() < 1e-4, "error {e} at t = 30");
        }
    }
    assert_eq!(stats.method, Method::Implicit);
}

#[test]
fn auto_picks_implicit_for_the_printed_gains_and_explicit_for_the_tuned() {
    let printed = fig4(150.0, 70.0, 0.12);
    let (_, s) = simulate_to_vec(&printed, &settings(Method::Auto)).unwrap();
    assert_eq!(s.method, Method::Implicit, "{:?}", s.probe);
    let probe = s.probe.expect("the printed gains need the probe");
    assert!(probe.stiff && probe.steps.accepted <= 150, "{probe:?}");
    // The probe is not thrown away: Radau IIA continues from where it fired.
    let switched = s.switched_at.expect("auto hands over to Radau IIA");
    assert_eq!(switched, probe.t);
    assert!(switched > 0.0 && switched < 30.0, "{switched}");
    let (imp, is) = simulate_to_vec(&printed, &settings(Method::Implicit)).unwrap();
    assert!(
        s.steps.rhs_evaluations < is.steps.rhs_evaluations + probe.steps.rhs_evaluations,
        "auto {:?} vs implicit {:?} plus probe {:?}",
        s.steps,
        is.steps,
        probe.steps
    );
    // Same trajectory, on the same grid, across the handover.
    let (auto, _) = simulate_to_vec(&printed, &settings(Method::Auto)).unwrap();
    assert_eq!(auto.len(), imp.len());
    let mut max_diff: f64 = 0.0;
    for (a, b) in auto.iter().zip(&imp) {
        assert_eq!(a.t, b.t);
        for (ra, rb) in a.robots.iter().zip(&b.robots) {
            for (x, y) in [(ra.x, rb.x), (ra.y, rb.y), (ra.theta, rb.theta), (ra.s, rb.s), (ra.ye, rb.ye)] {
                max_diff = max_diff.max((x - y).abs());
            }
        }
    }
    assert!(max_diff < 1e-4, "auto and implicit differ by {max_diff}");
    assert!(s.max_v_increase < 1e-6, "V increased by {} across the handover", s.max_v_increase);

    let tuned = fig4(2.0, 1.0, 0.5);
    let mut lp = ClosedLoop::new(&tuned);
    let y0 = SimulatedLoop::initial_state(&lp);
    let mut nw = lp.newton_solver();
    let choice = choose_method(&mut lp, nw.as_deref_mut(), &y0, &settings(Method::Auto)).unwrap();
    assert_eq!(choice.method, Method::Explicit);
    // ρ t_end / 3.3 is small: no probe needed.
    assert!(choice.probe.is_none() && choice.spectral_radius.unwrap() < 11.0, "{choice:?}");
    let (_, s) = simulate_to_vec(&tuned, &settings(Method::Auto)).unwrap();
    assert_eq!(s.method, Method::Explicit);
    assert_eq!(s.switched_at, None);
}

/// Fig. 4's centre path, poisoned beyond s = 20: a NaN position.
#[derive(Debug)]
struct Poisoned;
impl Path for Poisoned {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        fig4_paths()[0].eval_into(s, out);
        if s > 20.0 {
            out[0].x = f64::NAN;
        }
    }
}

#[test]
fn implicit_failure_names_robot_time_and_quantity() {
    let mut f = fig4(150.0, 70.0, 0.12);
    f.robots[1].path = Arc::new(Poisoned);
    let err = simulate_to_vec(&f, &settings(Method::Implicit)).unwrap_err();
    match err {
        SimulationError::Core(CoreError::Numerical(NumericalFailure::NonFinite { robot, t, quantity })) => {
            assert_eq!(robot, "r2");
            assert!(quantity.contains("ξ"), "{quantity}");
            // s₂ passes 20 about (20 − 2)/ṡ seconds in, ṡ between 1.1 and 5.
            assert!(t > 3.0 && t < 17.0, "t = {t}");
        }
        other => panic!("{other:?}"),
    }
}

/// The largest difference between two runs on the same grid.
fn max_difference(a: &[formation_core::simulate::Sample], b: &[formation_core::simulate::Sample]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mut worst: f64 = 0.0;
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.t, y.t);
        for (p, q) in x.loop_state().iter().zip(y.loop_state()) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// The dynamic loop (EtsRo torque loop, K1 = 35 on M̄22 ≈ 0.09) under Radau IIA with
/// its structured Newton solver, against Dormand–Prince at rtol 1e-12: as accurate
/// as Dormand–Prince at the default tolerances once asked for the same accuracy, at a
/// fraction of the work (right-hand sides, the Jacobians' included).
#[test]
fn implicit_runs_the_dynamic_loop_at_a_fraction_of_the_explicit_cost() {
    let s = formation_core::reference::etsro();
    let d = s.dynamics().expect("dynamic").to_vec();
    let f = s.formation();
    let run = |method, rtol: f64, atol: f64| {
        let settings = SimulationSettings { method, rtol, atol, ..*s.simulation() };
        formation_core::simulate::simulate_loop_to_vec(DynamicLoop::new(f, &d), &settings).unwrap()
    };
    let (reference, _) = run(Method::Explicit, 1e-12, 1e-14);
    let (explicit, es) = run(Method::Explicit, 1e-8, 1e-10);
    let (implicit, is) = run(Method::Implicit, 1e-8, 1e-10);
    let (tight, ts) = run(Method::Implicit, 1e-11, 1e-13);
    assert_eq!(is.method, Method::Implicit);
    assert!(is.implicit.jacobians > 0 && is.implicit.factorisations >= is.implicit.jacobians);
    let (e_exp, e_imp, e_tight) = (
        max_difference(&explicit, &reference),
        max_difference(&implicit, &reference),
        max_difference(&tight, &reference),
    );
    println!(
        "explicit {:?} error {e_exp:.3e}\nimplicit {:?} {:?} error {e_imp:.3e}\ntight {:?} {:?} error {e_tight:.3e}",
        es.steps, is.steps, is.implicit, ts.steps, ts.implicit
    );
    // Each method within a few hundred of its tolerance along the whole run.
    assert!(e_imp < 1e-5 && e_exp < 1e-5, "{e_imp} {e_exp}");
    // At equal or better accuracy, at most a third of the explicit work.
    assert!(e_tight <= e_exp, "implicit at rtol 1e-11: {e_tight} vs explicit {e_exp}");
    assert!(3 * ts.steps.rhs_evaluations <= es.steps.rhs_evaluations, "{:?} vs {:?}", ts.steps, es.steps);
    assert!(5 * is.steps.rhs_evaluations <= es.steps.rhs_evaluations, "{:?} vs {:?}", is.steps, es.steps);
    // Same Lyapunov behaviour: V₂ (33) non-increasing between samples up to rounding.
    assert!(is.max_v_increase < 1e-6, "V₂ increased by {}", is.max_v_increase);
    // auto sees the stiff torque loop and hands over, continuing the same grid.
    let (auto, au) = run(Method::Auto, 1e-8, 1e-10);
    assert_eq!(au.method, Method::Implicit, "{:?}", au.probe);
    // (Measured: at t = 10.7, once the transient's accuracy-limited steps have grown
    // onto Dormand–Prince's stability boundary.)
    assert!(au.switched_at.is_some_and(|t| t > 0.0 && t < 20.0), "{:?}", au.switched_at);
    assert!(max_difference(&auto, &reference) < 1e-5);
    println!("auto {:?} {:?} from t = {:?}", au.steps, au.implicit, au.switched_at);
    assert!(au.steps.rhs_evaluations < es.steps.rhs_evaluations, "{:?} vs {:?}", au.steps, es.steps);
}
