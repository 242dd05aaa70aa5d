//! A patrol of three robots on concentric circles, built in code with
//! `formation_core` (no `.formation` file): the scenario this crate's tests check.

use formation_core::prelude::*;
use formation_core::projection::ProjectionBounds;

/// The patrol's centre path: a circle of radius 5 m about the origin.
pub fn centre() -> CirclePath {
    CirclePath::new(Vector2::new(0.0, 0.0), 5.0)
}

/// Three robots, one on the centre circle and one a metre to either side of it (offsets
/// in the centre's own frame), kinematic gains k1 = 2, k2 = 1, ε_ω = 0.05 against
/// ω₀ = 0.2 ((21) holds: 0.05 < 0.2), 40 s; the first robot's start is a box.
pub fn patrol() -> Scenario {
    let gains = KinematicGains::new(2.0, 1.0);
    let side =
        |dy: f64| BodyOffsetPath { centre: centre(), offset: LinePath::constant(Vector2::new(0.0, dy)) };
    Scenario::builder("patrol")
        .robot(Robot::new("lead", centre(), Pose { x: 5.3, y: -0.2, theta: 1.5 }, gains))
        .robot(Robot::new("inner", side(1.0), Pose { x: 3.8, y: 0.3, theta: 1.6 }, gains))
        .robot(Robot::new("outer", side(-1.0), Pose { x: 6.2, y: -0.4, theta: 1.4 }, gains))
        .sync(SyncLaw::new(0.05, ConstantFunction(0.2)))
        .simulation(SimulationSettings { t_end: 40.0, ..SimulationSettings::default() })
        .start_box(0, [(5.0, 5.5), (-0.5, 0.5), (1.3, 1.8)])
        .build()
        .expect("the patrol is a valid scenario")
}

/// The bounds the patrol's adaptive controller would project its mass estimate onto
/// (docs/theory.md section 5): the true mass is 12 ± 3 kg, with a 0.5 kg layer.
pub fn mass_bounds() -> ProjectionBounds {
    ProjectionBounds::new(12.0, 3.0, 0.5).expect("valid bounds")
}
