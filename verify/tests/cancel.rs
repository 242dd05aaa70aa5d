//! Cancelling `verify` and `tune` through [`Control`]: a flag set inside a claim
//! (by a planted vector field, or a planted path enclosure, on its N-th call) stops
//! that claim at once — far fewer calls than the claim makes in full, counted by the
//! same plant on an uncancelled run — and `verify` returns `Cancelled` naming it, with
//! no report; a flag set before any work does no work; `tune` stops at the step after
//! the progress callback that cancels it; a watched run is the plain run.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use formation_core::closed_loop::ClosedLoop;
use formation_core::interval::Interval;
use formation_core::path::Path;
use formation_core::smoothness::Smoothness;
use formation_core::{Cancel, IntervalPath, NumericalFailure};
use formation_verify::fixtures::{fig4, fig4_paths, fig4_problem};
use formation_verify::sampling::with_threads;
use formation_verify::{
    tune, tune_with, verify_problem, verify_problem_with, verify_with, Control, ImplementedField, Problem,
    TuneError, VectorField, VerifyError, VerifyOptions,
};
use nalgebra::Vector2;

mod common;
use common::strip;

/// Counts its calls and sets `cancel` on call `at` (never if `at` is 0).
#[derive(Debug)]
struct Trip {
    calls: AtomicU64,
    at: u64,
    cancel: Cancel,
}

impl Trip {
    fn new(at: u64) -> Arc<Trip> {
        Arc::new(Trip { calls: AtomicU64::new(0), at, cancel: Cancel::new() })
    }
    fn call(&self) {
        if self.calls.fetch_add(1, Ordering::SeqCst) + 1 == self.at {
            self.cancel.cancel();
        }
    }
    fn calls(&self) -> u64 {
        self.calls.load(Ordering::SeqCst)
    }
}

/// The toolkit's own field, tripping the flag.
#[derive(Debug)]
struct TripField(Arc<Trip>);

impl VectorField for TripField {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.0.call();
        ImplementedField.rhs(lp, t, y, dy)
    }
}

/// A Fig. 4 path whose own enclosure trips the flag.
#[derive(Debug)]
struct TripPath(formation_core::reference::TrigPath, Arc<Trip>);

impl IntervalPath for TripPath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        self.1.call();
        self.0.eval_interval(s, out)
    }
}

impl Path for TripPath {
    fn max_order(&self) -> usize {
        self.0.max_order()
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        self.0.eval_into(s, out)
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

fn only(id: &str, samples: u64) -> VerifyOptions {
    VerifyOptions {
        file: "test.formation".into(),
        samples: Some(samples),
        seed: None,
        only: Some(vec![id.into()]),
        margins: false,
    }
}

fn controlled<'a>(trip: &Trip) -> Control<'a> {
    Control::new().with_cancel(trip.cancel.clone())
}

#[test]
fn a_flag_set_inside_a_sampled_claim_stops_it_there() {
    let samples = 40_000;
    // Uncancelled, the claim calls the field once per case.
    let full = Trip::new(0);
    let p = fig4_problem().with_field(Arc::new(TripField(full.clone())));
    let r = verify_problem_with(&p, &only("eq19.lyapunov", samples), controlled(&full)).expect("a report");
    assert_eq!(r.claims[0].status, formation_verify::Status::Held);
    assert_eq!(full.calls(), samples);
    // Tripped on the 300th call: every thread stops at its next case.
    let trip = Trip::new(300);
    let p = fig4_problem().with_field(Arc::new(TripField(trip.clone())));
    let e = with_threads(2, || verify_problem_with(&p, &only("eq19.lyapunov", samples), controlled(&trip)))
        .expect_err("cancelled");
    assert_eq!(e, VerifyError::Cancelled { claim: "eq19.lyapunov".into() });
    assert_eq!(e.to_string(), "cancelled at claim `eq19.lyapunov`: no report");
    assert!(trip.calls() >= 300 && trip.calls() <= 302, "{} calls", trip.calls());
}

/// The claims run side by side: a flag set inside one stops every claim running, and
/// `verify` names the first claim, in report order, that did not finish; the progress
/// callback has seen exactly the claims before it, in order.
#[test]
fn a_flag_set_while_claims_run_side_by_side_names_the_first_unfinished() {
    let options = VerifyOptions { samples: Some(20_000), ..VerifyOptions::default() };
    let full = Trip::new(0);
    let p = fig4_problem().with_field(Arc::new(TripField(full.clone())));
    with_threads(3, || verify_problem_with(&p, &options, controlled(&full))).expect("a report");
    let all = full.calls();
    // At least one call per case of eq19.lyapunov and of eq22.s_rate.
    assert!(all >= 40_000, "{all}");
    let trip = Trip::new(300);
    let p = fig4_problem().with_field(Arc::new(TripField(trip.clone())));
    let mut seen = Vec::new();
    let mut progress = |done: usize, _: usize, id: &str| seen.push((done, id.to_string()));
    let control = controlled(&trip).with_progress(&mut progress);
    let e = with_threads(3, || verify_problem_with(&p, &options, control)).expect_err("cancelled");
    let VerifyError::Cancelled { claim } = &e else { panic!("{e:?}") };
    assert_eq!(e.to_string(), format!("cancelled at claim `{claim}`: no report"));
    let ids = formation_verify::claim_ids();
    let at = ids.iter().position(|id| id == claim).expect("a claim of the report");
    let before: Vec<(usize, String)> =
        ids[..at].iter().enumerate().map(|(k, id)| (k + 1, id.to_string())).collect();
    assert_eq!(seen, before);
    // Each claim that calls the field stops at its next case.
    assert!(trip.calls() < 400, "{} of {all} calls", trip.calls());
}

#[test]
fn a_flag_set_inside_a_branch_and_bound_stops_it_there() {
    // The Fig. 4 scenario with its paths carrying the tripping enclosure.
    let problem = |trip: &Arc<Trip>| {
        let scenario = fig4()
            .modify(|spec| {
                for (robot, path) in spec.formation.robots.iter_mut().zip(fig4_paths()) {
                    robot.path = Arc::new(TripPath(path, trip.clone()));
                }
            })
            .expect("the same scenario");
        Problem::from_scenario(&scenario)
    };
    // The closest approach of each pair of desired positions (formation.sanity).
    let full = Trip::new(0);
    let r = verify_problem(&problem(&full), &only("formation.sanity", 100)).expect("a report");
    assert_eq!(r.claims[0].status, formation_verify::Status::Proved);
    let all = full.calls();
    // The Taylor forms and the robots' shared enclosures make it short; still well
    // beyond the 500th enclosure below.
    assert!(all > 1_000, "{all}");
    // Tripped on the 500th enclosure: the search stops before its next box, and
    // the other pairs' searches do not start.
    let trip = Trip::new(500);
    let e = verify_problem_with(&problem(&trip), &only("formation.sanity", 100), controlled(&trip))
        .expect_err("cancelled");
    assert_eq!(e, VerifyError::Cancelled { claim: "formation.sanity".into() });
    assert!(trip.calls() <= 510, "{} of {all} calls", trip.calls());
}

#[test]
fn a_flag_set_before_any_work_does_none() {
    let trip = Trip::new(0);
    trip.cancel.cancel();
    let p = fig4_problem().with_field(Arc::new(TripField(trip.clone())));
    let mut reported = 0;
    let mut progress = |_: usize, _: usize, _: &str| reported += 1;
    let control = controlled(&trip).with_progress(&mut progress);
    let e = verify_problem_with(&p, &VerifyOptions::default(), control).expect_err("cancelled");
    assert_eq!(e.to_string(), "cancelled at claim `assumption1.regular`: no report");
    assert_eq!((trip.calls(), reported), (0, 0));
    let e = tune_with(&fig4(), Control::new().with_cancel(trip.cancel.clone())).expect_err("cancelled");
    assert_eq!(e.to_string(), "cancelled while bounding the paths (B): no gains");
}

#[test]
fn a_watched_verify_is_the_plain_verify() {
    let options = VerifyOptions { samples: Some(500), ..VerifyOptions::default() };
    let plain = formation_verify::verify(&fig4(), &options).expect("a report");
    let mut seen = Vec::new();
    let mut progress = |done: usize, total: usize, id: &str| seen.push((done, total, id.to_string()));
    let control = Control::new().with_cancel(Cancel::new()).with_progress(&mut progress);
    let watched = verify_with(&fig4(), &options, control).expect("a report");
    assert_eq!(strip(&watched), strip(&plain));
    let ids: Vec<(usize, usize, String)> =
        plain.claims.iter().enumerate().map(|(k, c)| (k + 1, plain.claims.len(), c.id.clone())).collect();
    assert_eq!(seen, ids);
}

#[test]
fn tune_stops_at_the_step_after_the_callback_that_cancels() {
    let plain = tune(&fig4()).expect("gains");
    let mut steps = Vec::new();
    let mut progress = |done: usize, total: usize, what: &str| steps.push((done, total, what.to_string()));
    let watched = tune_with(&fig4(), Control::new().with_cancel(Cancel::new()).with_progress(&mut progress));
    assert_eq!(watched.expect("gains"), plain);
    let last = steps.last().expect("steps").clone();
    assert!(steps.len() >= 6 && last.0 == last.1 && last.0 == steps.len(), "{steps:?}");
    assert_eq!(steps[0].2, "bounding the paths (B)");
    assert!(steps[3].2.starts_with("certifying candidate 1 of "), "{steps:?}");
    // Cancelled from the callback after the first certified candidate.
    let cancel = Cancel::new();
    let mut calls = 0;
    let mut progress = |_: usize, _: usize, _: &str| {
        calls += 1;
        if calls == 4 {
            cancel.cancel();
        }
    };
    let e = tune_with(&fig4(), Control::new().with_cancel(cancel.clone()).with_progress(&mut progress))
        .expect_err("cancelled");
    assert!(
        matches!(&e, TuneError::Cancelled { step } if step.starts_with("certifying candidate 2 of ")),
        "{e}"
    );
    assert!(e.to_string().starts_with("cancelled while certifying candidate 2 of "), "{e}");
    assert!(e.to_string().ends_with(" (U): no gains"), "{e}");
    assert_eq!(calls, 4);
}
