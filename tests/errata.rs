//! Each erratum of docs/theory.md section 7 that applies to the kinematic toolkit, pinned by a
//! test of our reading. (Errata 4–7 concern the dynamic model and the experiments.)

use approx::assert_relative_eq;
use formation_core::closed_loop::ClosedLoop;
use formation_core::quantities::PathQuantities;
use formation_core::simulate::simulate_to_vec;
use formation_core::Path as _;

fn compile(name: &str) -> formation_dsl::Compiled {
    let path = format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(&path).unwrap();
    formation_dsl::compile(&path, &src).unwrap_or_else(|d| panic!("{}", d.render_plain()))
}

/// Erratum 1: the path-parameter rate is `ṡᵢ = s̃̇ᵢ + ϖᵢ` with `s̃̇ᵢ = −ε_ω tanh φᵢ` and
/// `ϖᵢ = ṡ₀` — not the printed `s̃̇ᵢ = ṡᵢ + ϖᵢ`, which would give `ṡᵢ = s̃̇ᵢ − ϖᵢ` and
/// run the robots backwards.
#[test]
fn erratum_1_path_rate_is_correction_plus_centre_rate() {
    let c = compile("fig4.formation");
    let mut lp = ClosedLoop::new(c.scenario().formation());
    let y = lp.initial_state();
    let mut dy = vec![0.0; y.len()];
    lp.rhs(0.5, &y, &mut dy).unwrap();
    let s0_dot = *dy.last().unwrap();
    assert!(s0_dot > 0.0);
    for (i, ev) in lp.robots().iter().enumerate() {
        let correction = -0.12 * ev.phi.tanh();
        assert_relative_eq!(dy[4 * i + 3], correction + s0_dot, epsilon = 1e-15);
        assert!(dy[4 * i + 3] > 0.0, "robots move forward along their paths");
    }
}

/// Erratum 2: ω̄_d is the curvature form `(x' y'' − x'' y') / (x'² + y'²)`, i.e. the
/// s-derivative of θ_d — checked against a central difference of θ_d along the path.
#[test]
fn erratum_2_turn_rate_is_the_derivative_of_the_desired_heading() {
    let c = compile("fig5.formation");
    for robot in &c.scenario().formation().robots {
        for &s in &[0.0, 3.0, 17.5, 40.0] {
            let q = PathQuantities::from_derivatives(&robot.path.derivatives(s, 2));
            let h = 1e-5;
            let th = |s: f64| PathQuantities::from_derivatives(&robot.path.derivatives(s, 2)).theta_d;
            assert_relative_eq!(q.omega_bar, (th(s + h) - th(s - h)) / (2.0 * h), epsilon = 1e-8);
        }
    }
}

/// Erratum 3: the printed "offsets" `(0.1 s − 3.5, 0.5 cos(0.1 s) ∓ 1)` are the desired
/// paths of robots 2 and 3; world-frame offsets (0, ∓1) reproduce them exactly.
#[test]
fn erratum_3_world_offsets_reproduce_the_printed_paths() {
    let c = compile("fig4.formation");
    for (i, dy) in [(1usize, -1.0), (2, 1.0)] {
        for &s in &[2.0, 10.0, 55.5] {
            let p = c.scenario().formation().robots[i].path.derivatives(s, 0)[0];
            assert_relative_eq!(p.x, 0.1 * s - 3.5, epsilon = 1e-14);
            assert_relative_eq!(p.y, 0.5 * (0.1 * s).cos() + dy, epsilon = 1e-14);
        }
    }
}

/// Erratum 8: with the printed gains y_e converges very slowly — robot 1 still has
/// y_e ≈ 1.477 m at t = 30 while x_e and the path-parameter error have converged;
/// θ_e is pinned near −(v̄ϖ/k2) y_e. With k1 = 2, k2 = 1, ε_ω = 0.5 every error is
/// below 1e-4 at t = 30.
#[test]
fn erratum_8_printed_gains_converge_slowly_tuned_gains_fast() {
    let c = compile("fig4.formation");
    let (samples, _) = simulate_to_vec(c.scenario().formation(), c.scenario().simulation()).unwrap();
    let last = samples.last().unwrap();
    assert_relative_eq!(last.robots[0].ye, 1.4774, epsilon = 2e-3);
    assert_relative_eq!(last.robots[1].ye, -0.297, epsilon = 2e-3);
    assert_relative_eq!(last.robots[2].ye, -0.687, epsilon = 2e-3);
    assert!(last.sync_error() < 2e-3);
    // θ_e ≈ −(v̄ ϖ / k2) y_e near the formation.
    let r = &last.robots[0];
    let v_bar = 0.1 * (1.0 + (0.5 * (0.1 * r.s).sin()).powi(2)).sqrt();
    let pinned = -(v_bar * last.s0_dot / 70.0) * r.ye;
    assert_relative_eq!(r.thetae, pinned, max_relative = 0.1);
    // Robots 1 and 3 start on each other's sides of the line, and stay so.
    assert!(samples[0].robots[0].ye > 0.0 && last.robots[0].ye > 0.0);

    let tuned = compile("fig4-tuned.formation");
    let (samples, _) = simulate_to_vec(tuned.scenario().formation(), tuned.scenario().simulation()).unwrap();
    let last = samples.last().unwrap();
    for r in &last.robots {
        for e in [r.xe, r.ye, r.thetae] {
            assert!(e.abs() < 1e-4, "tuned gains: error {e} at t = 30");
        }
    }
}
