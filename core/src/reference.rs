//! Reference problems with known properties, built in code with closed-form paths and
//! exact interval enclosures (as an ODE library ships its test models): the paper's
//! Fig. 4 and Fig. 5 simulations and its EtsRo experiment (docs/theory.md section 6),
//! and a cusp on which Assumption 1 fails. Tests, benchmarks and examples of every
//! crate build on these, so each scenario is written once.
//!
//! What is known of them:
//! - [`fig4`] (k1 = 150, k2 = 70, ε_ω = 0.12): x_e and the synchronisation error go
//!   to zero within the 30 s but y_e does not — robot 1's is still ≈ 1.4774 m at
//!   t = 30 (docs/theory.md section 7, erratum 8); the loop is stiff, so
//!   `method = auto` hands over to Radau IIA. The gain condition (21) holds,
//!   0.12 < 5 · 0.5 · 0.5.
//! - [`paper_scenario`] on [`fig4_paths`] with k1 = 2, k2 = 1, ε_ω = 0.5 (the tuned
//!   gains of `examples/fig4-tuned.formation`) converges within the 30 s, and is not stiff.
//! - [`fig5`]: the printed gains on our reading of Fig. 5's paths.
//! - [`etsro`]: three EtsRo robots (Table 1) under the adaptive torque controller
//!   (30)–(35) on the Fig. 4 paths.
//! - [`cusp`]: one robot on `(s³, s²)`, whose ξ'(0) = 0 (Assumption 1 fails at s = 0
//!   although the path is a polynomial).

use std::sync::Arc;

use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};

use crate::dynamic_loop::RobotDynamics;
use crate::dynamics::WheelParameters;
use crate::enclosure::{IntervalPath, Smoothness};
use crate::formation::{
    ActuatorLimits, Formation, KinematicGains, Pose, Robot, SimulationSettings, SyncLaw, Weights,
};
use crate::interval::Interval;
use crate::path::{ConstantFunction, Path};
use crate::projection::ProjectionBounds;
use crate::scenario::{Controller, Scenario, ScenarioSpec};

pub use crate::paths::{Trig, TrigPath};

/// The paper's synchronisation law (section 6.1) with the given ε_ω and ω₀ = 5.
pub fn paper_sync(eps_omega: f64) -> SyncLaw {
    SyncLaw {
        eps_omega,
        omega0: Arc::new(ConstantFunction(5.0)),
        kappa1: 0.5,
        kappa2: 2.0,
        kappa3: 0.5,
        weights: Weights::IDENTITY,
        s0_start: 2.0,
    }
}

/// A formation of the paper's three robots (section 6.1: starts, sᵢ(0) = 2, γ = 1,
/// [`paper_sync`]) on the given paths with the given gains, not validated.
pub fn paper_formation(name: &str, paths: [TrigPath; 3], k1: f64, k2: f64, eps_omega: f64) -> Formation {
    let starts = [(-4.0, 2.0), (-3.5, -1.0), (-3.5, 0.5)];
    let robots = paths
        .iter()
        .zip(starts)
        .enumerate()
        .map(|(i, (p, (x, y)))| Robot {
            name: format!("r{}", i + 1),
            path: Arc::new(*p),
            start: Pose { x, y, theta: std::f64::consts::FRAC_PI_4 },
            s_start: 2.0,
            gains: KinematicGains { k1, k2, gamma: 1.0 },
            limits: ActuatorLimits::default(),
        })
        .collect();
    Formation { name: name.into(), robots, sync: paper_sync(eps_omega), safety_radius: None }
}

/// [`paper_formation`] as a kinematic scenario with the default settings (30 s).
///
/// # Panics
/// If a gain is out of its range (e.g. `k1 ≤ 0`): these are fixed test problems.
pub fn paper_scenario(name: &str, paths: [TrigPath; 3], k1: f64, k2: f64, eps_omega: f64) -> Scenario {
    let formation = paper_formation(name, paths, k1, k2, eps_omega);
    validated(ScenarioSpec { formation, ..ScenarioSpec::default() })
}

/// The Fig. 4 paths: the centre `(0.1 s − 3.5, 0.5 cos(0.1 s))` with world-frame
/// offsets (0, 0), (0, −1), (0, +1).
pub fn fig4_paths() -> [TrigPath; 3] {
    [0.0, -1.0, 1.0].map(|ly| TrigPath {
        x: Trig { a: 0.1, b: -3.5, c: 0.0, d: 0.0, w: 0.1 },
        y: Trig { a: 0.0, b: ly, c: 0.5, d: 0.0, w: 0.1 },
    })
}

/// The Fig. 5 paths (our reading, docs/theory.md section 6): `(0.1 s − 3.5, 0)` and
/// `(0.1 s − 3.5, ∓(1 + 0.5 sin(0.1 s)))`.
pub fn fig5_paths() -> [TrigPath; 3] {
    [0.0, -1.0, 1.0].map(|sign| TrigPath {
        x: Trig { a: 0.1, b: -3.5, c: 0.0, d: 0.0, w: 0.1 },
        y: Trig { a: 0.0, b: sign, c: 0.0, d: 0.5 * sign, w: 0.1 },
    })
}

/// Fig. 4 with the printed gains (k1, k2, ε_ω) = (150, 70, 0.12).
pub fn fig4() -> Scenario {
    paper_scenario("fig4", fig4_paths(), 150.0, 70.0, 0.12)
}

/// Fig. 5 with the printed gains (150, 70, 0.12).
pub fn fig5() -> Scenario {
    paper_scenario("fig5", fig5_paths(), 150.0, 70.0, 0.12)
}

/// The cusp `ξ(s) = (s³, s²)`: ξ'(0) = 0, so Assumption 1 fails at s = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CuspPath;

impl Path for CuspPath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = match k {
                0 => Vector2::new(s * s * s, s * s),
                1 => Vector2::new(3.0 * s * s, 2.0 * s),
                2 => Vector2::new(6.0 * s, 2.0),
                3 => Vector2::new(6.0, 0.0),
                _ => Vector2::zeros(),
            };
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

impl IntervalPath for CuspPath {
    /// A polynomial: smooth everywhere (the cusp is a stationary point, ξ'(0) = 0,
    /// not a singularity of the parametrisation; the regularity claim, not this
    /// flag, finds it).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        for (k, o) in out.iter_mut().enumerate() {
            *o = match k {
                0 => [s.powi(3), s.sqr()],
                1 => [s.sqr() * 3.0, s * 2.0],
                2 => [s * 6.0, Interval::point(2.0)],
                3 => [Interval::point(6.0), Interval::ZERO],
                _ => [Interval::ZERO, Interval::ZERO],
            };
        }
        crate::smoothness::entire(&[s])
    }
}

/// One robot on [`CuspPath`], starting at s = −2 so that s = 0 is in range, for 1 s.
pub fn cusp() -> Scenario {
    let robot = Robot {
        name: "cusp".into(),
        path: Arc::new(CuspPath),
        start: Pose { x: -8.0, y: 4.0, theta: 0.0 },
        s_start: -2.0,
        gains: KinematicGains { k1: 2.0, k2: 1.0, gamma: 1.0 },
        limits: ActuatorLimits::default(),
    };
    let mut sync = paper_sync(0.5);
    sync.s0_start = -2.0;
    let formation = Formation { name: "cusp".into(), robots: vec![robot], sync, safety_radius: None };
    let simulation = SimulationSettings { t_end: 1.0, ..SimulationSettings::default() };
    validated(ScenarioSpec { formation, simulation, ..ScenarioSpec::default() })
}

/// EtsRo dynamics for each robot of `f`: the true plant of Table 1 (damping
/// 0.05 N m s), the paper's experimental K1 = diag(25, 35), Γ = `gain` · I, true
/// parameters known within ±50 % (±0.5 absolute for the zero D̄12), layer 10 % of the
/// radius, initial estimates at `scale` × true, ν(0) = 0.
pub fn etsro_dynamics(f: &Formation, scale: f64, gain: f64) -> Vec<RobotDynamics> {
    let plant = WheelParameters::ETSRO.body_model();
    let theta = plant.theta();
    let bounds = std::array::from_fn(|j| {
        let radius = if theta[j] == 0.0 { 0.5 } else { 0.5 * theta[j].abs() };
        ProjectionBounds { centre: theta[j], radius, layer: 0.1 * radius }
    });
    f.robots
        .iter()
        .map(|_| RobotDynamics {
            wheel: WheelParameters::ETSRO,
            plant,
            b_bar: plant.b_bar,
            k1: Matrix2::new(25.0, 0.0, 0.0, 35.0),
            gain: Matrix6::from_diagonal(&Vector6::repeat(gain)),
            bounds,
            initial_estimate: theta * scale,
            nu0: Vector2::zeros(),
        })
        .collect()
}

/// Three EtsRo robots on the Fig. 4 paths (three parallel sinusoids, the paper's
/// experiment 1) with the experimental kinematic gains k1 = 0.04, k2 = 2, ε_ω = 0.5,
/// distinct start poses (erratum 6), estimates 20 % low and Γ = 50 I, for 20 s.
pub fn etsro() -> Scenario {
    let formation = paper_formation("etsro", fig4_paths(), 0.04, 2.0, 0.5);
    let controller = Controller::Dynamic(etsro_dynamics(&formation, 0.8, 50.0));
    let simulation = SimulationSettings { t_end: 20.0, ..SimulationSettings::default() };
    validated(ScenarioSpec { formation, controller, simulation, ..ScenarioSpec::default() })
}

/// The reference problems are fixed data: one that does not validate is a bug here.
fn validated(spec: ScenarioSpec) -> Scenario {
    let name = spec.formation.name.clone();
    Scenario::new(spec).unwrap_or_else(|e| panic!("reference scenario {name}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reference_scenario_validates() {
        for s in [fig4(), fig5(), etsro(), cusp()] {
            assert!(s.omega0_bounds().positive.is_proved(), "{}", s.formation().name);
        }
        assert_eq!(etsro().dynamics().map(<[_]>::len), Some(3));
    }

    #[test]
    fn trig_derivatives_and_enclosures_agree() {
        let p = fig5_paths()[1];
        let h = 1e-5;
        for &s in &[0.0, 1.3, 17.0, 150.0] {
            let d = p.derivatives(s, 3);
            let (dp, dm) = (p.derivatives(s + h, 2), p.derivatives(s - h, 2));
            for k in 0..2 {
                let fd = (dp[k] - dm[k]) / (2.0 * h);
                assert!((fd - d[k + 1]).norm() < 1e-8, "order {k} at {s}");
            }
            let mut out = [[Interval::ZERO; 2]; 4];
            assert!(p.eval_interval(Interval::new(s - 0.01, s + 0.01), &mut out).is_smooth());
            for k in 0..4 {
                assert!(out[k][0].contains(d[k].x) && out[k][1].contains(d[k].y), "order {k} at {s}");
            }
        }
    }

    #[test]
    fn the_cusp_is_smooth_but_stationary_at_zero() {
        let mut out = [[Interval::ZERO; 2]; 2];
        assert!(CuspPath.eval_interval(Interval::new(-0.1, 0.1), &mut out).is_smooth());
        assert!(out[1][0].contains(0.0) && out[1][1].contains(0.0));
        assert_eq!(CuspPath.derivatives(0.0, 1)[1], Vector2::zeros());
    }
}
