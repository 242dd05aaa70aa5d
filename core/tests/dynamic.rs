//! The adaptive dynamic controller (docs/theory.md section 4) against independent checks:
//! α̇ against a finite difference along a trajectory, ΦΘ against the model, and the
//! Lyapunov identities of V and V₂ against central differences along the flow.

mod common;

use approx::assert_relative_eq;
use common::fig4;
use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::integrator::{Dopri5, Tolerances};
use formation_core::reference::etsro_dynamics;
use formation_core::simulate::simulate_loop_to_vec;
use formation_core::{NumericalFailure, SimulationSettings};
use nalgebra::Vector2;
use proptest::prelude::*;

/// A state near the Fig. 4 formation, perturbed, with body velocities and estimates set.
fn perturbed_state(lp: &DynamicLoop<'_>, p: &[f64; 6]) -> Vec<f64> {
    let mut y = lp.initial_state();
    let n = lp.formation().robots.len();
    for i in 0..n {
        let b = DYNAMIC_ROBOT_STATES * i;
        y[b] += p[0] * (i as f64 + 1.0);
        y[b + 1] += p[1];
        y[b + 2] += p[2];
        y[b + 3] += p[3] * i as f64;
        y[b + 4] = p[4];
        y[b + 5] = p[5];
        y[b + 6 + i % 6] *= 1.2;
    }
    y
}

fn state_strategy() -> impl Strategy<Value = [f64; 6]> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -0.5f64..0.5, -0.5f64..0.5, -1.0f64..1.0)
        .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f])
}

#[test]
fn alpha_dot_matches_a_finite_difference_along_a_trajectory() {
    let f = fig4(2.0, 1.0, 0.5);
    let dynm = etsro_dynamics(&f, 0.8, 1.0);
    let mut lp = DynamicLoop::new(&f, &dynm);
    let y0 = lp.initial_state();
    let mut work = Dopri5::new(y0.len());
    let h = 1e-4;
    for &t_star in &[0.3, 1.7, 4.0] {
        let mut alphas = Vec::new();
        let mut exact = Vec::new();
        work.integrate(
            &mut lp,
            0.0,
            &y0,
            t_star + h,
            &Tolerances::new(1e-13, 1e-14),
            [t_star - h, t_star, t_star + h],
            |lp: &mut DynamicLoop<'_>, t, y| {
                lp.evaluate(t, y)?;
                alphas.push(
                    lp.robots()
                        .iter()
                        .map(|r| Vector2::new(r.kinematic.command.v, r.kinematic.command.omega))
                        .collect::<Vec<_>>(),
                );
                exact.push(lp.robots().iter().map(|r| r.alpha_dot).collect::<Vec<_>>());
                Ok::<(), NumericalFailure>(())
            },
        )
        .unwrap();
        for i in 0..3 {
            let fd = (alphas[2][i] - alphas[0][i]) / (2.0 * h);
            let a = exact[1][i];
            assert_relative_eq!(fd, a, max_relative = 1e-5, epsilon = 1e-7);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// ΦΘ = −C̄ν − D̄α − M̄α̇ with the true Θ (section 4), so that (32) holds.
    #[test]
    fn regressor_times_theta_is_the_model(p in state_strategy(), t in 0.0f64..10.0) {
        let f = fig4(2.0, 1.0, 0.5);
        let dynm = etsro_dynamics(&f, 0.8, 1.0);
        let mut lp = DynamicLoop::new(&f, &dynm);
        let y = perturbed_state(&lp, &p);
        lp.evaluate(t, &y).unwrap();
        for (ev, d) in lp.robots().iter().zip(&dynm) {
            let m = &d.plant;
            let alpha = Vector2::new(ev.kinematic.command.v, ev.kinematic.command.omega);
            let model = -m.c_bar(ev.nu.y) * ev.nu - m.d_bar * alpha - m.m_bar * ev.alpha_dot;
            assert_relative_eq!(ev.regressor * m.theta(), model, max_relative = 1e-12, epsilon = 1e-12);
        }
    }

    /// V̇ = rhs(19) + x_e ν_ev + θ_e ν_eω, and V̇₂ = bound(36) + Σ Θ̃ᵀ(π − proj π) ≤ bound(36),
    /// both against a central difference along the flow.
    #[test]
    fn lyapunov_identities_along_the_flow(p in state_strategy(), t in 0.0f64..10.0) {
        let f = fig4(2.0, 1.0, 0.5);
        let dynm = etsro_dynamics(&f, 0.8, 1.0);
        let mut lp = DynamicLoop::new(&f, &dynm);
        let y = perturbed_state(&lp, &p);
        let mut dy = vec![0.0; y.len()];
        lp.rhs(t, &y, &mut dy).unwrap();
        let v_rate = lp.lyapunov_rate_kinematic();
        let bound = lp.lyapunov2_rate_bound();
        let mut correction = 0.0;
        for (ev, d) in lp.robots().iter().zip(&dynm) {
            let pi = ev.regressor.transpose() * ev.nu_e;
            let err = d.plant.theta() - ev.estimate;
            correction += err.dot(&(pi - d.project(&pi, &ev.estimate)));
        }
        let h = 1e-6;
        let mut at = |sign: f64| {
            let ys: Vec<f64> = y.iter().zip(&dy).map(|(a, b)| a + sign * h * b).collect();
            lp.evaluate(t + sign * h, &ys).unwrap();
            (lp.lyapunov(), lp.lyapunov2())
        };
        let (vp, v2p) = at(1.0);
        let (vm, v2m) = at(-1.0);
        let scale = 1.0 + v_rate.abs() + bound.abs();
        prop_assert!(((vp - vm) / (2.0 * h) - v_rate).abs() < 1e-5 * scale, "V̇ {} vs {}", (vp - vm) / (2.0 * h), v_rate);
        let v2_rate = (v2p - v2m) / (2.0 * h);
        prop_assert!((v2_rate - (bound + correction)).abs() < 1e-5 * scale, "V̇₂ {} vs {}", v2_rate, bound + correction);
        // Property (d) makes the correction non-positive for true parameters inside the bounds.
        prop_assert!(correction <= 1e-12 * scale);
    }
}

#[test]
fn adaptive_formation_converges_and_v2_never_increases() {
    let f = fig4(2.0, 1.0, 0.5);
    // Estimates 30 % low; Γ = 50 I adapts within tens of seconds (Γ = 0.5 leaves x_e ≈ 0.05 m at t = 80).
    let dynm = etsro_dynamics(&f, 0.7, 50.0);
    let settings = SimulationSettings { t_end: 40.0, output_step: 0.05, ..SimulationSettings::default() };
    let (samples, stats) = simulate_loop_to_vec(DynamicLoop::new(&f, &dynm), &settings).unwrap();
    // The torque loop is stiff (K1 = 35 on M̄22 ≈ 0.09): auto hands over to Radau IIA,
    // whose local tolerance is 0.1 rtol^(2/3) (Hairer's transformation, radau.rs).
    assert_eq!(stats.method, formation_core::Method::Implicit);
    let local_tolerance = 0.1 * settings.rtol.powf(2.0 / 3.0);
    let v2: Vec<f64> = samples.iter().map(|s| s.lyapunov2.unwrap()).collect();
    let worst = v2.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(worst < 1e-6 * (1.0 + v2[0]), "V₂ increased by {worst}");
    let last = samples.last().unwrap();
    for r in &last.robots {
        assert!(r.xe.abs() < 2e-3 && r.ye.abs() < 2e-3 && r.thetae.abs() < 2e-3, "{r:?}");
    }
    // Estimates stay inside the projection set (property (a)), up to the integration
    // error: the projection stops outward motion exactly on the boundary, where Θ̂
    // sits (measured: 1.1e-7 past it, a quarter of the local tolerance).
    for s in &samples {
        for (d, b) in s.dynamic.iter().zip(&dynm) {
            for (j, bj) in b.bounds.iter().enumerate() {
                let excess = (d.theta_hat[j] - bj.centre).abs() - (bj.radius + bj.layer);
                assert!(
                    excess < local_tolerance * bj.centre.abs().max(1.0),
                    "Θ̂{} = {} left its set by {excess}",
                    j + 1,
                    d.theta_hat[j]
                );
            }
        }
    }
}
