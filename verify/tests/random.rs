//! Property tests over random formations: random smooth regular paths (sinusoids
//! about random lines, world- and body-frame offsets), random gains satisfying (21);
//! the Lyapunov identity (19) and the rate bound (22) must hold on every case.

use std::sync::Arc;

use formation_core::path::{BodyOffsetPath, ConstantFunction, LinePath, WorldOffsetPath};
use formation_core::{
    ActuatorLimits, Formation, KinematicGains, Path, Pose, Robot, Scenario, ScenarioSpec, SimulationSettings,
    SyncLaw, Weights,
};
use formation_verify::fixtures::{Trig, TrigPath};
use formation_verify::{verify_problem, Problem, Status, VerifyOptions};
use nalgebra::Vector2;
use proptest::prelude::*;

/// A [`TrigPath`] rotated by `angle` (so paths head in every direction).
#[derive(Debug)]
struct Rotated {
    inner: TrigPath,
    angle: f64,
}

impl Path for Rotated {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        self.inner.eval_into(s, out);
        let (sn, cs) = self.angle.sin_cos();
        for v in out.iter_mut() {
            *v = Vector2::new(cs * v.x - sn * v.y, sn * v.x + cs * v.y);
        }
    }
}

/// A regular path: x' = a − w(c sin + ...) ≥ a/2 > 0 because |c w| + |d w| ≤ a/2.
fn regular_path() -> impl Strategy<Value = Rotated> {
    (
        0.05f64..2.0,
        -5.0f64..5.0,
        0.0f64..1.0,
        0.0f64..1.0,
        0.01f64..1.0,
        -3.0f64..3.0,
        -3.0f64..3.0,
        0.01f64..1.0,
        -3.2f64..3.2,
    )
        .prop_map(|(a, b, fc, fd, w, cy, dy, wy, angle)| {
            let amp = a / (2.0 * w);
            Rotated {
                inner: TrigPath {
                    x: Trig { a, b, c: amp * fc * 0.5, d: amp * fd * 0.5, w },
                    y: Trig { a: 0.0, b: 0.0, c: cy, d: dy, w: wy },
                },
                angle,
            }
        })
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Explicit,
    World(f64, f64),
    Body(f64, f64),
}

fn kind() -> impl Strategy<Value = Kind> {
    prop_oneof![
        Just(Kind::Explicit),
        (-3.0f64..3.0, -3.0f64..3.0).prop_map(|(x, y)| Kind::World(x, y)),
        (-3.0f64..3.0, -3.0f64..3.0).prop_map(|(x, y)| Kind::Body(x, y)),
    ]
}

fn gains() -> impl Strategy<Value = KinematicGains> {
    (0.05f64..200.0, 0.05f64..200.0, 0.05f64..10.0).prop_map(|(k1, k2, gamma)| KinematicGains {
        k1,
        k2,
        gamma,
    })
}

/// ω₀ constant, κ's in range and ε_ω a fraction u of the (21) limit.
fn sync() -> impl Strategy<Value = (f64, SyncLaw)> {
    (
        0.2f64..10.0,
        0.0f64..0.95,
        0.0f64..5.0,
        0.0f64..0.95,
        0.01f64..0.99,
        (0.0f64..3.0, 0.0f64..3.0, 0.0f64..3.0),
    )
        .prop_map(|(w0, k1, k2, k3, u, (gx, gy, gt))| {
            let limit = w0 * (1.0 - k1) * (1.0 - k3);
            let law = SyncLaw {
                eps_omega: u * limit,
                omega0: Arc::new(ConstantFunction(w0)),
                kappa1: k1,
                kappa2: k2,
                kappa3: k3,
                weights: Weights { gx, gy, gtheta: gt },
                s0_start: 0.0,
            };
            (w0, law)
        })
}

fn robot(i: usize, path: Rotated, kind: Kind, gains: KinematicGains, s_start: f64) -> Robot {
    let path: Arc<dyn Path> = match kind {
        Kind::Explicit => Arc::new(path),
        Kind::World(x, y) => Arc::new(WorldOffsetPath {
            centre: path,
            offset: LinePath { origin: Vector2::new(x, y), direction: Vector2::zeros() },
        }),
        Kind::Body(x, y) => Arc::new(BodyOffsetPath {
            centre: path,
            offset: LinePath { origin: Vector2::new(x, y), direction: Vector2::zeros() },
        }),
    };
    let p0 = path.derivatives(s_start, 0)[0];
    Robot {
        name: format!("r{i}"),
        path,
        start: Pose { x: p0.x + 1.0, y: p0.y - 0.5, theta: 0.3 * i as f64 },
        s_start,
        gains,
        limits: ActuatorLimits::default(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn lyapunov_identity_and_rate_bound_hold(
        robots in prop::collection::vec((regular_path(), kind(), gains(), 0.0f64..5.0), 1..5),
        (_w0, law) in sync(),
        t_end in 1.0f64..40.0,
        seed in any::<u64>(),
    ) {
        let robots: Vec<Robot> = robots
            .into_iter()
            .enumerate()
            .map(|(i, (p, k, g, s))| robot(i, p, k, g, s))
            .collect();
        let mut law = law;
        law.s0_start = robots.iter().map(|r| r.s_start).fold(f64::INFINITY, f64::min);
        let f = Formation { name: "random".into(), robots, sync: law, safety_radius: None };
        let spec = ScenarioSpec {
            formation: f,
            simulation: SimulationSettings { t_end, ..SimulationSettings::default() },
            ..ScenarioSpec::default()
        };
        // The constant ω₀ carries its own enclosure.
        let p = Problem::from_scenario(&Scenario::new(spec).expect("the strategies stay in range"));
        let options = VerifyOptions {
            file: "random".into(),
            samples: Some(400),
            seed: Some(seed),
            only: Some(vec!["eq19.lyapunov".into(), "eq22.s_rate".into()]),
            margins: false,
        };
        let r = verify_problem(&p, &options).unwrap();
        for c in &r.claims {
            prop_assert_eq!(c.status, Status::Held, "{}", r.render_human());
        }
    }
}
