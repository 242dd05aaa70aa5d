//! The property-test kit `formation_verify::testing` (feature `proptest`): its
//! strategies stay in their stated domains, its assertions pass on the toolkit's own
//! loop and operator, and fail — shrunk — on planted defects (a wrong vector field
//! through `Problem::with_field`, a wrong operator), as in `tests/mutations.rs`.

use std::sync::Arc;

use formation_core::closed_loop::{pose, s0_param, s_param, ClosedLoop, ROBOT_STATES};
use formation_core::prelude::*;
use formation_core::projection::ProjectionBounds;
use formation_core::tracking::TrackingError;
use formation_core::NumericalFailure;
use formation_verify::testing::*;
use formation_verify::{Problem, ProjectionOperator, VectorField, VerifyOptions};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestError, TestRunner};

/// Three robots in line on parallel sinusoids (`examples/fig4-tuned.formation`, built in code).
fn scenario() -> Scenario {
    let centre = SinusoidPath {
        origin: Vector2::new(-3.5, 0.0),
        direction: Vector2::new(0.1, 0.0),
        amplitude: 5.0,
        wavenumber: 0.1,
        phase: std::f64::consts::FRAC_PI_2,
    };
    let start = |x, y| Pose { x, y, theta: std::f64::consts::FRAC_PI_4 };
    let robot = |name: &str, dy: f64, p: Pose| {
        let path = WorldOffsetPath { centre, offset: LinePath::constant(Vector2::new(0.0, dy)) };
        Robot::new(name, path, p, KinematicGains::new(2.0, 1.0)).with_s_start(2.0)
    };
    let mut sync = SyncLaw::new(0.5, ConstantFunction(5.0));
    (sync.kappa1, sync.kappa2, sync.kappa3, sync.s0_start) = (0.5, 2.0, 0.5, 2.0);
    Scenario::builder("fig4-tuned in code")
        .robot(robot("r1", 0.0, start(-4.0, 2.0)))
        .robot(robot("r2", -1.0, start(-3.5, -1.0)))
        .robot(robot("r3", 1.0, start(-3.5, 0.5)))
        .sync(sync)
        .start_box(1, [(-3.6, -3.4), (-1.1, -0.9), (0.7, 0.9)])
        .build()
        .expect("a valid scenario")
}

/// Tracking errors (7) of every robot at the state, with sᵢ − s₀.
fn errors(s: &Scenario, state: &State) -> Vec<(TrackingError, f64)> {
    s.formation()
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut d = [Vector2::zeros(); 3];
            r.path.eval_into(s_param(&state.y, i), &mut d);
            let e = TrackingError::new(&pose(&state.y, i), d[0], d[1].y.atan2(d[1].x));
            (e, s_param(&state.y, i) - s0_param(&state.y))
        })
        .collect()
}

proptest! {
    #[test]
    fn states_near_the_formation_stay_within_the_radius(state in states_near_formation(&scenario(), 0.5)) {
        let s = scenario();
        let (lo, hi) = s.s_range();
        prop_assert!((0.0..=s.simulation().t_end).contains(&state.t));
        prop_assert_eq!(state.y.len(), 3 * ROBOT_STATES + 1);
        for (i, (e, sigma)) in errors(&s, &state).into_iter().enumerate() {
            prop_assert!((lo..=hi).contains(&s_param(&state.y, i)));
            let r = 0.5 + 1e-12;
            prop_assert!(e.xe.abs() <= r && e.ye.abs() <= r && e.thetae.abs() <= r && sigma.abs() <= r, "{e:?} {sigma}");
        }
    }

    #[test]
    fn lyapunov_decreases_near_the_formation(state in states_near_formation(&scenario(), 5.0)) {
        assert_lyapunov_decrease(&scenario(), &state)?;
    }

    #[test]
    fn start_box_states_are_in_the_boxes(state in states_in_start_box(&scenario())) {
        let s = scenario();
        prop_assert_eq!(state.t, 0.0);
        for (i, r) in s.formation().robots.iter().enumerate() {
            let p = pose(&state.y, i);
            match s.start_box(i) {
                Some([x, y, th]) => prop_assert!(
                    (x.0..=x.1).contains(&p.x) && (y.0..=y.1).contains(&p.y) && (th.0..=th.1).contains(&p.theta)
                ),
                None => prop_assert_eq!(p, r.start),
            }
            prop_assert_eq!(s_param(&state.y, i), r.s_start);
        }
        prop_assert_eq!(s0_param(&state.y), 2.0);
        assert_lyapunov_decrease(&s, &state)?;
    }

    #[test]
    fn path_parameters_are_in_the_s_range(s in path_parameters(&scenario())) {
        let (lo, hi) = scenario().s_range();
        prop_assert!((lo..=hi).contains(&s));
    }

    #[test]
    fn projection_properties_hold_for_every_parameter(
        (estimate, pi) in {
            let d = &formation_verify::fixtures::etsro_problem().dynamics().unwrap()[0].clone();
            (parameter_estimates(d), proptest::array::uniform6(adaptation_signals()))
        }
    ) {
        let d = &formation_verify::fixtures::etsro_problem().dynamics().unwrap()[0].clone();
        for j in 0..6 {
            prop_assert!(d.bounds[j].contains_estimate(estimate[j]));
            assert_projection_properties(&d.bounds[j], pi[j], estimate[j])?;
        }
    }
}

/// The kinematic loop with (12)'s sign of k1 flipped, `v = +k1 x_e + v̄ ϖ cos θ_e`.
#[derive(Debug)]
struct SignK1;

impl VectorField for SignK1 {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)?;
        for (i, (ev, robot)) in lp.robots().iter().zip(&lp.formation().robots).enumerate() {
            let b = ROBOT_STATES * i;
            let dv = 2.0 * robot.gains.k1 * ev.error.xe;
            let (sn, cs) = y[b + 2].sin_cos();
            dy[b] += dv * cs;
            dy[b + 1] += dv * sn;
        }
        Ok(())
    }
}

#[test]
fn a_wrong_vector_field_fails_and_shrinks() {
    let s = scenario();
    let wrong = Problem::from_scenario(&s).with_field(Arc::new(SignK1));
    let mut runner = TestRunner::new(Config { failure_persistence: None, ..Config::default() });
    let result =
        runner.run(&states_near_formation(&s, 5.0), |state| assert_lyapunov_decrease_of(&wrong, &state));
    let Err(TestError::Fail(reason, minimal)) = result else {
        panic!("the planted defect passed: {result:?}")
    };
    assert!(reason.message().contains("V̇ ≠ rhs(19)"), "{reason}");
    // Shrunk: t = 0, s₀ at the bottom of the s range, and one robot left off the
    // formation, off only along its heading (x_e: what the defect multiplies).
    assert_eq!(minimal.t, 0.0);
    assert_eq!(s0_param(&minimal.y), s.s_range().0);
    let off: Vec<_> = errors(&s, &minimal).into_iter().filter(|(e, _)| e.xe != 0.0).collect();
    assert_eq!(off.len(), 1, "{minimal:?}");
    let (e, sigma) = off[0];
    assert!(e.ye.abs() < 1e-12 && e.thetae.abs() < 1e-12 && sigma == 0.0, "{e:?} {sigma}");
    // The toolkit's own loop passes at the same state.
    assert_lyapunov_decrease(&s, &minimal).unwrap();
}

/// An "operator" that never projects: π unchanged, even outward on the boundary.
#[derive(Debug)]
struct NoProjection;

impl ProjectionOperator for NoProjection {
    fn project(&self, _: &ProjectionBounds, pi: f64, _: f64) -> f64 {
        pi
    }
}

#[test]
fn a_wrong_operator_fails_property_a_and_shrinks() {
    let b = ProjectionBounds::new(2.0, 0.5, 0.1).unwrap();
    let mut runner = TestRunner::new(Config { failure_persistence: None, ..Config::default() });
    let result = runner.run(&projection_inputs(b), |(pi, estimate)| {
        assert_projection_properties_of(&NoProjection, &b, pi, estimate)
    });
    let Err(TestError::Fail(reason, (pi, estimate))) = result else {
        panic!("the planted defect passed: {result:?}")
    };
    assert!(reason.message().contains("(a) fails"), "{reason}");
    // On the boundary, with an outward π.
    assert!(b.xi(estimate) >= 1.0 - 1e-12 && pi * (estimate - 2.0) > 0.0, "{pi} {estimate}");
    assert_projection_properties(&b, pi, estimate).unwrap();
}

#[test]
fn points_outside_the_domain_fail() {
    let b = ProjectionBounds::new(0.0, 1.0, 0.5).unwrap();
    let e = assert_projection_properties(&b, 1.0, 1.6).unwrap_err();
    assert!(e.to_string().contains("outside the domain"), "{e}");
    let e = assert_lyapunov_decrease(&scenario(), &State { t: 0.0, y: vec![0.0; 3] }).unwrap_err();
    assert!(e.to_string().contains("3 robots need 13"), "{e}");
}

#[test]
fn claims_hold_on_the_scenario_and_fail_by_name_when_21_fails() {
    let options = VerifyOptions { samples: Some(500), ..VerifyOptions::default() };
    assert_claims_hold(&scenario(), &options).unwrap();
    // ε_ω = 1.3 > inf ω₀ (1 − κ1)(1 − κ3) = 1.25: (21) is refuted.
    let wide = scenario().modify(|s| s.formation.sync.eps_omega = 1.3).unwrap();
    let e = assert_claims_hold(&wide, &options).unwrap_err().to_string();
    assert!(e.contains("eq21.gain_condition refuted"), "{e}");
    assert!(!e.contains("eq37"), "paper claims do not count: {e}");
}

/// The README's example suite is the user crate's, verbatim.
#[test]
fn the_readme_example_is_the_user_crate_suite() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let suite = std::fs::read_to_string(format!("{root}/examples/user-crate/tests/formation.rs")).unwrap();
    let section = readme.split("## Property tests in your CI").nth(1).expect("the README section");
    let block = section.split("```rust\n").nth(1).and_then(|b| b.split("```").next()).expect("a rust block");
    assert_eq!(block, suite, "README.md and examples/user-crate/tests/formation.rs differ");
}
