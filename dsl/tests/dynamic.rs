//! `controller dynamic`: the EtsRo examples and every form of the dynamic syntax
//! compile to the expected `RobotDynamics`.

mod common;
use common::{dynamic_file, err, minimal, ok};

use approx::assert_relative_eq;
use formation_core::dynamic_loop::RobotDynamics;
use formation_core::dynamics::WheelParameters;
use formation_core::Path;
use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};

fn example(name: &str) -> formation_dsl::Compiled {
    let path = format!("{}/../examples/{name}", env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    formation_dsl::compile(&path, &src).unwrap_or_else(|d| panic!("{}", d.render_plain()))
}

/// Table 1 with d11 = d22 = 0.05 (docs/theory.md section 4).
fn etsro_nominal() -> Vector6<f64> {
    Vector6::new(0.046, 9.86, 0.09052, 62.5, 0.0, 0.625)
}

/// What `model = etsro; K1 = diag(25, 35)` with the examples' `adapt` gives.
fn check_etsro_robot(d: &RobotDynamics, factor: f64) {
    assert_eq!(d.wheel, WheelParameters::ETSRO);
    let m = &d.plant;
    assert_relative_eq!(m.m_bar, Matrix2::new(9.86, 0.0, 0.0, 0.09052), epsilon = 1e-12);
    assert_relative_eq!(m.d_bar, Matrix2::new(62.5, 0.0, 0.0, 0.625), epsilon = 1e-12);
    assert_relative_eq!(m.mca, 0.046, epsilon = 1e-15);
    assert_relative_eq!(d.b_bar, Matrix2::new(25.0, 25.0, 2.5, -2.5), epsilon = 1e-12);
    assert_eq!(d.b_bar, m.b_bar, "r and b are known exactly");
    assert_eq!(d.k1, Matrix2::new(25.0, 0.0, 0.0, 35.0));
    assert_eq!(d.gain, Matrix6::from_diagonal(&Vector6::new(0.5, 100.0, 1.0, 500.0, 5.0, 5.0)));
    let nominal = etsro_nominal();
    let layers = [0.005, 0.5, 0.005, 3.0, 0.05, 0.03];
    for (j, b) in d.bounds.iter().enumerate() {
        assert_relative_eq!(b.centre, nominal[j], epsilon = 1e-12);
        // relative(0.5): ±50 % of the nominal, ±0.5 absolute where the nominal is 0 (D̄12).
        let radius = if j == 4 { 0.5 } else { 0.5 * nominal[j] };
        assert_relative_eq!(b.radius, radius, epsilon = 1e-12);
        assert_eq!(b.layer, layers[j]);
        assert!(b.contains_true(d.plant.theta()[j]));
        assert!(b.contains_estimate(d.initial_estimate[j]));
    }
    assert_relative_eq!(d.initial_estimate, nominal * factor, epsilon = 1e-12);
    assert_eq!(d.nu0, Vector2::zeros());
}

#[test]
fn etsro_experiment1_compiles_to_the_expected_dynamics() {
    let c = example("etsro-experiment1.formation");
    let dynamics = c.scenario().dynamics().expect("a dynamic file");
    assert_eq!(dynamics.len(), 3);
    for (robot, d) in c.scenario().formation().robots.iter().zip(dynamics) {
        check_etsro_robot(d, 0.7);
        assert_eq!((robot.gains.k1, robot.gains.k2, robot.gains.gamma), (0.04, 2.0, 1.0));
    }
    assert!(c.warnings.is_empty());
}

#[test]
fn etsro_experiment2_compiles_to_the_expected_dynamics() {
    let c = example("etsro-experiment2.formation");
    let dynamics = c.scenario().dynamics().expect("a dynamic file");
    assert_eq!(dynamics.len(), 3);
    for d in dynamics {
        check_etsro_robot(d, 1.3);
    }
}

#[test]
fn the_dynamic_controller_gets_third_path_derivatives() {
    // ω̄_d' in α̇ needs ξ''' (docs/theory.md section 4), also through a body-frame offset.
    let c = ok(include_str!("dynamic.formation"));
    for robot in &c.scenario().formation().robots {
        assert!(robot.path.max_order() >= 3, "{}", robot.name);
        let d = robot.path.derivatives(2.0, 3);
        assert!(d[3].x.is_finite() && d[3].y.is_finite());
    }
    // r3 is the centre path itself: y''' = −amp · 0.06³ · cos(0.06 s).
    let d = c.scenario().formation().robots[2].path.derivatives(2.0, 3);
    assert_relative_eq!(d[3].y, -0.3 * 0.06f64.powi(3) * (0.12f64).cos(), epsilon = 1e-15);
}

#[test]
fn every_form_of_the_dynamic_syntax() {
    let c = ok(include_str!("dynamic.formation"));
    let d = c.scenario().dynamics().unwrap();
    assert_eq!(d.len(), 3);
    // The controller's model block spells out Table 1.
    assert_eq!(d[0].wheel, WheelParameters::ETSRO);
    assert_eq!(d[0].nu0, Vector2::new(0.1, -0.2));
    assert_eq!(d[0].k1, Matrix2::new(25.0, 0.0, 0.0, 35.0));
    // r2 overrides two keys of the model and keeps the rest.
    let w = d[1].wheel;
    assert_eq!((w.d11, w.m_c), (0.052, 2.4));
    assert_eq!(
        (w.r, w.b, w.a, w.m_w, w.i_c, w.i_w, w.i_m, w.d22),
        (0.04, 0.1, 0.02, 0.28, 0.01, 0.0056, 0.002, 0.05)
    );
    assert_eq!(d[1].plant, w.body_model());
    assert_relative_eq!(d[1].plant.d_bar[(0, 1)], 0.1 * 0.002 / 0.0016, epsilon = 1e-12);
    assert_eq!(d[1].k1, Matrix2::new(5.0, 0.0, 0.0, 6.0));
    assert_eq!(d[1].nu0, Vector2::zeros());
    assert_eq!(c.scenario().formation().robots[1].gains.k1, 0.5);
    assert_eq!(d[2].wheel, WheelParameters::ETSRO);
    assert_eq!(c.scenario().formation().robots[2].limits.tau_max, Some(2.0));
    // matrix(...) gain, absolute bounds, scalar layer, explicit estimates: shared.
    let mut gain = Matrix6::identity();
    gain.fixed_view_mut::<2, 2>(0, 0).copy_from(&Matrix2::new(2.0, 1.0, 1.0, 2.0));
    let centres = [0.05, 10.0, 0.09, 62.0, 0.0, 0.6];
    let radii = [0.02, 4.0, 0.04, 20.0, 2.0, 0.3];
    for r in d {
        assert_eq!(r.gain, gain);
        for j in 0..6 {
            assert_eq!(
                (r.bounds[j].centre, r.bounds[j].radius, r.bounds[j].layer),
                (centres[j], radii[j], 0.01)
            );
        }
        assert_eq!(r.initial_estimate, Vector6::new(0.04, 9.0, 0.1, 60.0, 0.0, 0.7));
    }
}

#[test]
fn kinematic_files_have_no_dynamics() {
    assert!(ok(&minimal("")).scenario().dynamics().is_none());
    assert!(ok(include_str!("fig4.formation")).scenario().dynamics().is_none());
}

#[test]
fn a_full_model_block_equals_the_preset_and_robot_presets_replace_it() {
    let block = "model { r = 0.04; b = 0.1; a = 0.02; m_c = 2.3; m_w = 0.28; I_c = 0.01; \
                 I_w = 0.0056; I_m = 0.002; d11 = 0.05; d22 = 0.05 }";
    let a = ok(&dynamic_file(&format!("K1 = diag(1, 2); {block}; {ADAPT}"), ""));
    let b = ok(&dynamic_file(&format!("K1 = diag(1, 2); model = etsro; {ADAPT}"), ""));
    assert_eq!(a.scenario().dynamics(), b.scenario().dynamics());
    // A robot's `model = etsro` replaces a different controller model entirely.
    let other = block.replace("m_c = 2.3", "m_c = 2.5");
    let c = ok(&dynamic_file(&format!("K1 = diag(1, 2); {other}; {ADAPT}"), "model = etsro"));
    assert_eq!(c.scenario().dynamics().unwrap()[0].wheel, WheelParameters::ETSRO);
    // and the nominal Θ (bounds, `initial = nominal`) is the controller's model.
    let nominal = WheelParameters { m_c: 2.5, ..WheelParameters::ETSRO }.body_model().theta();
    let d = &c.scenario().dynamics().unwrap()[0];
    assert_relative_eq!(d.initial_estimate, nominal, epsilon = 1e-15);
    assert_eq!(d.bounds[1].centre, nominal[1]);
}

/// An `adapt` block every test file can use.
const ADAPT: &str =
    "adapt { gain = diag(1, 1, 1, 1, 1, 1); layer = 0.1; true_within = relative(0.5); initial = nominal }";

#[test]
fn initial_forms() {
    let with = |init: &str| {
        let a = ADAPT.replace("initial = nominal", init);
        ok(&dynamic_file(&format!("K1 = diag(1, 2); model = etsro; {a}"), "")).scenario().dynamics().unwrap()
            [0]
        .initial_estimate
    };
    let n = etsro_nominal();
    assert_relative_eq!(with("initial = nominal"), n, epsilon = 1e-12);
    assert_relative_eq!(with("initial = nominal * 0.8"), n * 0.8, epsilon = 1e-12);
    assert_relative_eq!(with("initial = 1.2 * nominal"), n * 1.2, epsilon = 1e-12);
    assert_relative_eq!(with("initial = nominal * (1 - 0.1)"), n * 0.9, epsilon = 1e-12);
    assert_eq!(with("initial = (0.05, 9, 0.1, 60, 0, 0.6)"), Vector6::new(0.05, 9.0, 0.1, 60.0, 0.0, 0.6));
}

#[test]
fn k1_in_every_robot_replaces_the_controller_k1() {
    let src = dynamic_file(&format!("model = etsro; {ADAPT}"), "K1 = diag(3, 4)");
    assert_eq!(ok(&src).scenario().dynamics().unwrap()[0].k1, Matrix2::new(3.0, 0.0, 0.0, 4.0));
}

#[test]
fn matrix_gain_must_be_symmetric_positive_definite() {
    let gain = |m: &str| {
        let a = ADAPT.replace("diag(1, 1, 1, 1, 1, 1)", m);
        dynamic_file(&format!("K1 = diag(1, 2); model = etsro; {a}"), "")
    };
    let spd = "matrix((4, 1, 0, 0, 0, 0), (1, 4, 1, 0, 0, 0), (0, 1, 4, 1, 0, 0), \
               (0, 0, 1, 4, 1, 0), (0, 0, 0, 1, 4, 1), (0, 0, 0, 0, 1, 4))";
    let g = ok(&gain(spd)).scenario().dynamics().unwrap()[0].gain;
    assert_eq!(g[(2, 3)], 1.0);
    assert_eq!(g[(3, 2)], 1.0);
    assert_eq!(g[(0, 0)], 4.0);
    assert_eq!(g[(0, 2)], 0.0);
    let e = err(&gain(&spd.replacen("(1, 4, 1, 0, 0, 0)", "(1.5, 4, 1, 0, 0, 0)", 1)));
    assert!(e.contains("not symmetric: entry (1, 2) = 1 but entry (2, 1) = 1.5"), "{e}");
    let e = err(&gain(&spd.replace('4', "1")));
    assert!(e.contains("not positive definite"), "{e}");
    // A diagonal gain with a non-positive entry is caught as a range error.
    let e = err(&gain("diag(1, 1, 0, 1, 1, 1)"));
    assert!(e.contains("the gain for M̄22 must be positive, got 0"), "{e}");
}

#[test]
fn a_robot_model_inside_relative_bounds_is_accepted() {
    // d11 = d22 = 0.07 gives D̄ 1.4× the nominal, inside ±50 %.
    let src =
        dynamic_file(&format!("K1 = diag(1, 2); model = etsro; {ADAPT}"), "model { d11 = 0.07; d22 = 0.07 }");
    let c = ok(&src);
    let d = c.scenario().dynamics().unwrap();
    assert_relative_eq!(d[0].plant.d_bar[(0, 0)], 87.5, epsilon = 1e-9);
}
