//! The implicit method (Radau IIA, `method = implicit`) on the paper's Fig. 4 loop,
//! against the explicit Dormand–Prince solution, and what `method = auto` chooses.

mod common;

use std::sync::Arc;

use approx::assert_relative_eq;
use common::fig4;
use formation_core::closed_loop::ClosedLoop;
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
