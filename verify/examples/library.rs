//! A formation built in code — no `.formation` file, no language crate — simulated,
//! verified and tuned with the library alone:
//!
//! ```text
//! cargo run -p formation-verify --example library
//! ```
//!
//! Three robots in a line abreast on a circle of radius 10 m: the centre robot on the
//! circle, its neighbours at ±1.5 m in the circle's body frame (docs/theory.md section 1).

use formation_core::prelude::*;
use formation_verify::{tune, verify, TuneOutcome, VerifyOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let circle = CirclePath::new(Vector2::new(0.0, 0.0), 10.0);
    let beside = |lateral: f64| BodyOffsetPath {
        centre: circle,
        offset: LinePath::constant(Vector2::new(0.0, lateral)),
    };
    let gains = KinematicGains::new(1.0, 2.0);
    let scenario = Scenario::builder("line abreast on a circle")
        .robot(Robot::new("left", beside(1.5), Pose { x: 8.0, y: -1.0, theta: 1.2 }, gains))
        .robot(Robot::new("centre", circle, Pose { x: 10.5, y: 0.5, theta: 1.7 }, gains))
        .robot(Robot::new("right", beside(-1.5), Pose { x: 12.0, y: 0.0, theta: 1.5 }, gains))
        // ω₀ = 0.1 rad per unit of s and second: the centre moves at 1 m/s.
        .sync(SyncLaw::new(0.02, ConstantFunction(0.1)))
        .safety_radius(0.5)
        .simulation(SimulationSettings { t_end: 60.0, ..SimulationSettings::default() })
        .verify(VerifySettings { samples: 2_000, ..VerifySettings::default() })
        .build()?;

    let (samples, run) = scenario.simulate_to_vec(&RunOptions::default())?;
    let last = samples.last().expect("the run has samples");
    println!(
        "simulated {} samples to t = {} s in {} steps; largest final error {:.2e}",
        samples.len(),
        last.t,
        run.stats.steps.accepted,
        last.robots.iter().map(|r| r.xe.abs().max(r.ye.abs()).max(r.thetae.abs())).fold(0.0, f64::max)
    );

    let report = verify(&scenario, &VerifyOptions::default())?;
    println!(
        "{}",
        report.render(&formation_verify::render::Style { color: false, width: 100, exit_status: None })
    );

    match tune(&scenario)? {
        TuneOutcome::Found(g) => println!(
            "tune: k1 = {}, k2 = {}, eps_omega = {} (certified local rate α = {:.4})",
            g.k1, g.k2, g.eps_omega, g.alpha
        ),
        other => println!("tune: {other:?}"),
    }
    // The program's convention: 0 when the report passes, 1 when it does not.
    std::process::exit(i32::from(!report.passed()))
}
