//! Cancelling and watching whole runs (`simulate_with`, `simulate_plant_with`) on
//! the paper's Fig. 4 loop: every method stops at the step after the cancel, with
//! `Cancelled` (never a numerical failure), and a watched run that is not cancelled
//! is the plain run bit for bit.

mod common;

use common::fig4;
use formation_core::plant::{simulate_plant, simulate_plant_with, PlantOptions, SampledControl};
use formation_core::simulate::{simulate_to_vec, simulate_with, Sample, SimulationError};
use formation_core::{Cancel, Method, RunControl, SimulationSettings};

fn settings(method: Method) -> SimulationSettings {
    SimulationSettings { method, ..SimulationSettings::default() }
}

#[test]
fn every_method_stops_at_the_step_after_the_cancel() {
    let f = fig4(150.0, 70.0, 0.12);
    // Auto cancelled after its handover to Radau IIA.
    let (_, auto) = simulate_to_vec(&f, &settings(Method::Auto)).unwrap();
    let handover = auto.probe.expect("the printed gains need the probe").steps.accepted as usize;
    assert!(auto.switched_at.is_some() && auto.steps.accepted as usize > handover + 10);
    for (method, k) in [(Method::Explicit, 40), (Method::Implicit, 40), (Method::Auto, handover + 10)] {
        let cancel = Cancel::new();
        let mut times = Vec::new();
        let mut progress = |t: f64| {
            times.push(t);
            if times.len() == k {
                cancel.cancel();
            }
        };
        let control = RunControl::new().with_cancel(cancel.clone()).with_progress(&mut progress);
        let mut last_sample = 0.0;
        let r = simulate_with(&f, &settings(method), control, |s: &Sample| {
            last_sample = s.t;
            Ok(())
        });
        assert_eq!(times.len(), k, "{method:?}");
        match r {
            Err(SimulationError::Cancelled { t }) => assert_eq!(t, times[k - 1], "{method:?}"),
            other => panic!("{method:?}: {other:?}"),
        }
        assert!(last_sample <= times[k - 1], "{method:?}");
    }
}

#[test]
fn a_watched_run_is_the_plain_run_bit_for_bit() {
    let f = fig4(150.0, 70.0, 0.12);
    for method in [Method::Explicit, Method::Implicit, Method::Auto] {
        let (plain, plain_stats) = simulate_to_vec(&f, &settings(method)).unwrap();
        let mut accepted = 0u64;
        let mut progress = |_t: f64| accepted += 1;
        let control = RunControl::new().with_cancel(Cancel::new()).with_progress(&mut progress);
        let mut watched = Vec::new();
        let stats = simulate_with(&f, &settings(method), control, |s| {
            watched.push(s.clone());
            Ok(())
        })
        .unwrap();
        assert_eq!(watched, plain, "{method:?}");
        assert_eq!(stats, plain_stats, "{method:?}");
        assert_eq!(accepted, stats.steps.accepted, "{method:?}");
    }
}

#[test]
fn the_plant_stops_at_the_step_after_the_cancel() {
    let f = fig4(2.0, 1.0, 0.5);
    let s = SimulationSettings::default();
    let sampled = SampledControl { period: 0.05, delay: 0.02, noise: Some((0.01, 0.01)), seed: 7 };
    for options in [
        PlantOptions { saturate: true, sampled: None },
        PlantOptions { saturate: true, sampled: Some(sampled) },
    ] {
        let plain = simulate_plant(&f, None, &s, &options, |_| Ok(())).unwrap();
        let mut accepted = 0u64;
        let mut progress = |_t: f64| accepted += 1;
        let control = RunControl::new().with_cancel(Cancel::new()).with_progress(&mut progress);
        let watched = simulate_plant_with(&f, None, &s, &options, control, |_| Ok(())).unwrap();
        assert_eq!(watched, plain, "{options:?}");
        assert_eq!(accepted, plain.run.steps.accepted, "{options:?}");
    }
    let options = PlantOptions { saturate: true, sampled: None };

    let cancel = Cancel::new();
    let mut times = Vec::new();
    let mut progress = |t: f64| {
        times.push(t);
        if times.len() == 10 {
            cancel.cancel();
        }
    };
    let control = RunControl::new().with_cancel(cancel.clone()).with_progress(&mut progress);
    let r = simulate_plant_with(&f, None, &s, &options, control, |_| Ok(()));
    assert_eq!(times.len(), 10);
    assert!(matches!(r, Err(SimulationError::Cancelled { t }) if t == times[9]), "{r:?}");
}
