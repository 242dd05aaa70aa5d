//! `Scenario::new` refuses every invalid spec with its own error, and its messages
//! read as the language's.

use formation_core::prelude::*;
use formation_core::scenario::ranges::{check, range_of, Range, RANGES};

fn circle() -> CirclePath {
    CirclePath::new(Vector2::new(0.0, 0.0), 5.0)
}

/// A valid two-robot scenario to break one field at a time.
fn base() -> ScenarioSpec {
    Scenario::builder("two")
        .robot(Robot::new("a", circle(), Pose { x: 5.0, y: 0.0, theta: 1.6 }, KinematicGains::new(1.0, 2.0)))
        .robot(Robot::new("b", circle(), Pose { x: 5.5, y: 0.5, theta: 1.5 }, KinematicGains::new(1.0, 2.0)))
        .sync(SyncLaw::new(0.05, ConstantFunction(0.2)))
        .spec()
}

fn error(change: impl FnOnce(&mut ScenarioSpec)) -> String {
    let mut spec = base();
    change(&mut spec);
    Scenario::new(spec).expect_err("invalid").to_string()
}

#[test]
fn the_base_is_valid_and_its_omega0_is_proved_positive() {
    let s = Scenario::new(base()).expect("valid");
    assert!(s.omega0_bounds().positive.is_proved());
    assert!(s.omega0_bounds().certified);
    assert_eq!(s.omega0_bounds().inf.lower, 0.2);
    // The language's default s range: robots' starts to the largest plus (sup ω₀ + ε_ω) t_end.
    assert_eq!(s.default_s_range(), (0.0, (0.2 + 0.05) * 30.0));
}

#[test]
fn a_zero_weight_is_valid() {
    // Γx, Γy, Γθ ⪰ 0 (docs/theory.md section 3): a zero weight drops its term of (20),
    // as the language allows (`weights = diag(1, 1, 0)`).
    let mut spec = base();
    spec.formation.sync.weights.gtheta = 0.0;
    assert!(Scenario::new(spec).is_ok());
}

#[test]
fn every_error_has_its_message() {
    let cases: Vec<(String, &str)> = vec![
        (error(|s| s.formation.robots.clear()), "the formation has no robots"),
        (
            error(|s| s.formation.robots[1].name = "a".into()),
            "robot names must be distinct: `a` is used twice",
        ),
        (error(|s| s.formation.robots[0].gains.k1 = 0.0), "robot `a`: k1 must be positive, got 0"),
        (error(|s| s.formation.robots[1].gains.gamma = -1.0), "robot `b`: gamma must be positive, got -1"),
        (
            error(|s| s.formation.robots[0].limits.v_max = Some(0.0)),
            "robot `a`: v_max must be positive, got 0",
        ),
        (
            error(|s| s.formation.robots[0].start.theta = f64::NAN),
            "robot `a`: start.theta must be finite, got NaN",
        ),
        (error(|s| s.formation.sync.eps_omega = f64::NAN), "eps_omega must be positive, got NaN"),
        (error(|s| s.formation.sync.kappa1 = 1.0), "kappa1 must be in [0, 1), got 1"),
        (error(|s| s.formation.sync.kappa2 = -0.5), "kappa2 must be non-negative, got -0.5"),
        (error(|s| s.formation.sync.weights.gy = -1.0), "weights must be non-negative, got -1"),
        (error(|s| s.formation.safety_radius = Some(-1.0)), "safety_radius must be positive, got -1"),
        (error(|s| s.simulation.t_end = -1.0), "t_end must be positive and finite, got -1"),
        (error(|s| s.verify.samples = 0), "samples must be a positive integer, got 0"),
        (
            error(|s| s.verify.samples = 20_000_000),
            "samples = 20000000 is above the cap of 10000000 cases per sampled claim",
        ),
        (
            error(|s| s.verify.s_range = Some((1.0, 5.0))),
            "s_range = (1, 5) does not contain robot `a`'s start parameter 0",
        ),
        (error(|s| s.verify.s_range = Some((5.0, 1.0))), "s_range = (5, 1) must be finite with lo ≤ hi"),
        (error(|s| s.start_boxes = vec![None]), "start_boxes: 1 entries for 2 robots"),
        (
            error(|s| s.start_boxes = vec![Some([(0.0, 1.0), (0.0, 1.0), (0.0, 1.0)]), None]),
            "robot `a`: the start is outside its start_box",
        ),
        (error(|s| s.tune.margin = Some(0.0)), "margin must be positive, got 0"),
        (
            error(|s| s.formation.sync = SyncLaw::new(0.05, ConstantFunction(-1.0))),
            "omega0(t) must be positive on [0, t_end], but omega0(0) ≤ -1 (interval bound)",
        ),
        (
            error(|s| s.formation.sync = SyncLaw::new(0.05, ConstantFunction(f64::INFINITY))),
            "omega0(t) must be finite on [0, t_end], but omega0(0) is not",
        ),
        (
            error(|s| s.controller = Controller::Dynamic(Vec::new())),
            "controller dynamic: 0 entries for 2 robots",
        ),
    ];
    for (got, want) in cases {
        assert_eq!(got, want);
    }
}

#[test]
fn a_start_box_with_its_start_inside_is_valid() {
    let mut spec = base();
    spec.start_boxes = vec![Some([(4.0, 6.0), (-1.0, 1.0), (1.0, 2.0)]), None];
    let s = Scenario::new(spec).expect("valid");
    assert_eq!(s.start_box(0), Some([(4.0, 6.0), (-1.0, 1.0), (1.0, 2.0)]));
    assert_eq!(s.start_box(1), None);
    assert_eq!(s.start_boxes().len(), 2);
}

#[test]
fn modify_validates_again() {
    let s = Scenario::new(base()).expect("valid");
    let longer = s.modify(|spec| spec.simulation.t_end = 60.0).expect("valid");
    assert_eq!(longer.simulation().t_end, 60.0);
    assert!(s.modify(|spec| spec.formation.robots[0].gains.k2 = 0.0).is_err());
}

#[test]
fn the_table_is_the_one_the_checks_use() {
    assert_eq!(range_of("kappa3"), Some(Range::Unit));
    assert_eq!(range_of("colour"), None);
    assert!(RANGES.iter().all(|(k, r)| check(k, k, f64::NAN).unwrap_err().range == *r));
}

#[test]
fn a_scenario_simulates_its_loop() {
    let s = Scenario::new(base()).expect("valid");
    let s = s.modify(|spec| spec.simulation.t_end = 2.0).expect("valid");
    let (samples, run) = s.simulate_to_vec(&RunOptions::default()).expect("runs");
    assert_eq!(samples.len(), 201);
    assert!(run.plant.is_ideal());
    assert_eq!(run.stats.last.t, 2.0);
}

#[test]
fn a_cancelled_run_and_sweep_stop_without_a_result() {
    use formation_core::sweep::{Sweep, SweepPlan};
    use formation_core::{Cancel, RunControl};
    let s = Scenario::new(base()).expect("valid");
    let cancel = Cancel::new();
    let mut steps = 0;
    let mut progress = |_t: f64| steps += 1;
    let watched =
        s.simulate_with(&RunOptions::default(), RunControl::new().with_progress(&mut progress), |_| Ok(()));
    let plain = s.simulate(&RunOptions::default(), |_| Ok(())).expect("runs");
    assert_eq!(watched.expect("runs"), plain, "watching changes nothing");
    assert!(steps > 0);
    cancel.cancel();
    let stopped =
        s.simulate_with(&RunOptions::default(), RunControl::new().with_cancel(cancel.clone()), |_| Ok(()));
    assert!(matches!(stopped, Err(SimulationError::Cancelled { .. })), "{stopped:?}");
    let sweep: Sweep = "k1=1,2".parse().expect("a sweep");
    let plan = SweepPlan::new(&s, &[sweep]).expect("valid points");
    assert!(plan.run(0.05, &|| {}, Some(&cancel)).is_err());
    let done = plan.run(0.05, &|| {}, None).expect("not cancelled");
    assert_eq!(done.points.len(), 2);
}

#[test]
fn a_sweep_cancelled_from_its_callback_starts_no_more_points() {
    use formation_core::parallel::with_threads;
    use formation_core::sweep::{Sweep, SweepPlan};
    use formation_core::Cancel;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let s = Scenario::new(base()).expect("valid").modify(|spec| spec.simulation.t_end = 1.0).expect("valid");
    let sweep: Sweep = "k1=1:6:1".parse().expect("a sweep");
    let plan = SweepPlan::new(&s, &[sweep]).expect("valid points");
    let finished = AtomicUsize::new(0);
    let count = || {
        finished.fetch_add(1, Ordering::SeqCst);
    };
    let all = plan.run(0.05, &count, Some(&Cancel::new()));
    assert_eq!((all.expect("not cancelled").points.len(), finished.swap(0, Ordering::SeqCst)), (6, 6));
    // One thread: the second point's callback cancels; the third never starts.
    let cancel = Cancel::new();
    let on_point = || {
        if finished.fetch_add(1, Ordering::SeqCst) + 1 == 2 {
            cancel.cancel();
        }
    };
    let r = with_threads(1, || plan.run(0.05, &on_point, Some(&cancel)));
    assert!(r.is_err(), "{r:?}");
    assert_eq!(finished.load(Ordering::SeqCst), 2);
    // Set before any work: no point runs.
    let r = with_threads(1, || plan.run(0.05, &|| panic!("a point ran"), Some(&cancel)));
    assert_eq!(r.unwrap_err().to_string(), "cancelled at t = 0");
}
