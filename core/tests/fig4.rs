//! The paper's Fig. 4 scenario (docs/theory.md section 6, scenario 1), from
//! `formation_core::reference` — independent of the language — checked against the
//! printed closed form and simulated end to end.

mod common;

use approx::assert_relative_eq;
use common::fig4;
use formation_core::closed_loop::ClosedLoop;
use formation_core::interval::Interval;
use formation_core::path::{LinePath, WorldOffsetPath};
use formation_core::reference::fig4_paths;
use formation_core::simulate::simulate_to_vec;
use formation_core::{Path, SimulationSettings};
use nalgebra::Vector2;

/// The oracle, written apart from the reference module: `ξ₀(s) = (0.1 s − 3.5,
/// 0.5 cos(0.1 s))`, derivatives in closed form.
#[derive(Debug)]
struct Fig4Centre;

impl Path for Fig4Centre {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        let (sn, cs) = (0.1 * s).sin_cos();
        for (k, o) in out.iter_mut().enumerate() {
            let x = match k {
                0 => 0.1 * s - 3.5,
                1 => 0.1,
                _ => 0.0,
            };
            // d^k/ds^k 0.5 cos(0.1 s) = 0.5 · 0.1^k · cos(0.1 s + kπ/2)
            let y = 0.5 * 0.1f64.powi(k as i32) * [cs, -sn, -cs, sn][k % 4];
            *o = Vector2::new(x, y);
        }
    }
}

#[test]
fn reference_paths_are_the_printed_centre_with_world_frame_offsets() {
    for (path, ly) in fig4_paths().iter().zip([0.0, -1.0, 1.0]) {
        let oracle =
            WorldOffsetPath { centre: Fig4Centre, offset: LinePath::constant(Vector2::new(0.0, ly)) };
        for &s in &[-3.0, 0.0, 2.0, 17.5, 40.0, 155.0] {
            let (got, want) = (path.derivatives(s, 4), oracle.derivatives(s, 4));
            let mut enc = [[Interval::ZERO; 2]; 5];
            let b = Interval::new(s - 1e-6, s + 1e-6);
            assert!(path.enclosure().expect("an exact enclosure").eval_interval(b, &mut enc).is_smooth());
            for k in 0..=4 {
                assert_relative_eq!(got[k], want[k], epsilon = 1e-14);
                assert!(enc[k][0].contains(want[k].x) && enc[k][1].contains(want[k].y), "order {k} at {s}");
            }
        }
    }
}

#[test]
fn printed_gains_reproduce_erratum_8() {
    let f = fig4(150.0, 70.0, 0.12);
    let settings = SimulationSettings::default();
    let (samples, stats) = simulate_to_vec(&f, &settings).unwrap();
    let last = samples.last().unwrap();
    assert_eq!(last.t, 30.0);
    assert_eq!(samples.len(), 3001);
    for r in &last.robots {
        assert!(r.xe.abs() < 1e-3, "x_e = {}", r.xe);
    }
    assert!(last.sync_error() < 2e-3, "sync error {}", last.sync_error());
    // Erratum 8: robot 1's lateral error is still ≈ 1.4774 m at t = 30; robots 2 and 3 ≈ −0.297, −0.687.
    assert_relative_eq!(last.robots[0].ye, 1.4774, epsilon = 2e-3);
    assert_relative_eq!(last.robots[1].ye, -0.297, epsilon = 2e-3);
    assert_relative_eq!(last.robots[2].ye, -0.687, epsilon = 2e-3);
    assert_relative_eq!(samples[0].robots[0].ye, 1.56, epsilon = 1e-2);
    // V never increases by more than the integration tolerance.
    assert!(stats.max_v_increase < 1e-6, "V increased by {}", stats.max_v_increase);
    // (22): ṡᵢ ≥ ε₂ = 5·0.5·0.5 − 0.12 throughout.
    assert!(stats.min_s_dot >= 1.25 - 0.12, "min ṡ = {}", stats.min_s_dot);
}

#[test]
fn tuned_gains_converge_within_30_s() {
    let f = fig4(2.0, 1.0, 0.5);
    let (samples, _) = simulate_to_vec(&f, &SimulationSettings::default()).unwrap();
    let last = samples.last().unwrap();
    for r in &last.robots {
        for e in [r.xe, r.ye, r.thetae] {
            assert!(e.abs() < 1e-4, "error {e} at t = 30");
        }
    }
    assert!(last.sync_error() < 1e-4);
}

#[test]
fn lyapunov_identity_19_holds_at_the_start() {
    // (19) is exact: V̇ from a central difference of V along the flow matches rhs(19).
    let f = fig4(150.0, 70.0, 0.12);
    let mut lp = ClosedLoop::new(&f);
    let y0 = lp.initial_state();
    let mut dy = vec![0.0; y0.len()];
    lp.rhs(0.3, &y0, &mut dy).unwrap();
    let rhs19 = lp.lyapunov_rate_rhs19();
    let h = 1e-6;
    let mut v_at = |sign: f64| {
        let y: Vec<f64> = y0.iter().zip(&dy).map(|(a, b)| a + sign * h * b).collect();
        lp.evaluate(0.3, &y).unwrap();
        lp.lyapunov()
    };
    let vdot = (v_at(1.0) - v_at(-1.0)) / (2.0 * h);
    assert_relative_eq!(vdot, rhs19, max_relative = 1e-6);
    assert!(rhs19 < 0.0);
}

#[test]
#[ignore]
fn print_final_state() {
    let (samples, stats) = simulate_to_vec(&fig4(150.0, 70.0, 0.12), &SimulationSettings::default()).unwrap();
    println!("{:?}\n{:?}", samples.last().unwrap(), stats.steps);
}
