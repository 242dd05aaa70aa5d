//! The reference problems of [`super::test_models`] run by one harness over both
//! integrators, and what only one of them promises (Radau IIA's order and
//! stiffness), and cancellation.

use std::sync::mpsc;

use super::test_models::{Blowup, Exponential, Oscillator, ProtheroRobinson, ReferenceProblem, StiffLinear};
use super::*;
use crate::cancel::{Cancel, Cancelled, RunControl};

/// The two integrators, Radau IIA with the dense Newton solver.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Method {
    DormandPrince,
    RadauIia,
}

const BOTH: [Method; 2] = [Method::DormandPrince, Method::RadauIia];

/// Why a test run stopped.
#[derive(Debug, PartialEq)]
enum Stop {
    Numerical(NumericalFailure),
    Cancelled(Cancelled),
}

impl From<NumericalFailure> for Stop {
    fn from(e: NumericalFailure) -> Self {
        Stop::Numerical(e)
    }
}

impl From<Cancelled> for Stop {
    fn from(c: Cancelled) -> Self {
        Stop::Cancelled(c)
    }
}

/// What a run produced: the final state, the counters and every output.
#[derive(Debug, PartialEq)]
struct Run {
    y: Vec<f64>,
    stats: StepStats,
    outputs: Vec<(f64, Vec<f64>)>,
}

#[allow(clippy::too_many_arguments)] // the problem, spelled out
fn integrate<S: OdeSystem, M: StepMonitor<Stop>>(
    method: Method,
    sys: &mut S,
    y0: &[f64],
    t_end: f64,
    tol: &Tolerances,
    grid: &[f64],
    monitor: &mut M,
    outputs: &mut Vec<(f64, Vec<f64>)>,
) -> Result<(Vec<f64>, StepStats), Stop> {
    let n = y0.len();
    let on_output = |_: &mut S, t: f64, y: &[f64]| {
        outputs.push((t, y.to_vec()));
        Ok::<(), Stop>(())
    };
    let grid = grid.iter().copied();
    match method {
        Method::DormandPrince => {
            Dopri5::new(n).integrate_monitored(sys, 0.0, y0, t_end, tol, grid, monitor, on_output)
        }
        Method::RadauIia => {
            let mut newton = DenseNewton::new(n);
            let (y, stats, _) = Radau5::new(n).integrate_monitored(
                sys,
                &mut newton,
                0.0,
                y0,
                t_end,
                tol,
                grid,
                monitor,
                on_output,
            )?;
            Ok((y, stats))
        }
    }
}

/// Runs `problem` with `method` on a grid of `points` + 1 outputs over its interval.
fn solve<P: ReferenceProblem>(method: Method, problem: &mut P, tol: Tolerances, points: usize) -> Run {
    let (t_end, y0) = (problem.t_end(), problem.initial_state());
    let mut outputs = Vec::new();
    let (y, stats) =
        integrate(method, problem, &y0, t_end, &tol, &grid(t_end, points), &mut Unmonitored, &mut outputs)
            .unwrap_or_else(|e| panic!("{method:?} on {}: {e:?}", problem.name()));
    Run { y, stats, outputs }
}

fn grid(t_end: f64, points: usize) -> Vec<f64> {
    (0..=points).map(|k| k as f64 * t_end / points as f64).collect()
}

/// The largest error of the outputs against the closed form.
fn max_error<P: ReferenceProblem>(problem: &P, run: &Run) -> f64 {
    let mut err: f64 = 0.0;
    for (t, y) in &run.outputs {
        for (a, b) in y.iter().zip(problem.solution(*t)) {
            err = err.max((a - b).abs());
        }
    }
    err
}

/// Each problem with each integrator: every output delivered on the grid, the last
/// at exactly `t_end` with the final state, and close to the closed form.
fn check_problem<P: ReferenceProblem>(problem: &mut P) {
    let tol = Tolerances::new(1e-9, 1e-12);
    for method in BOTH {
        let run = solve(method, problem, tol, 50);
        let name = problem.name();
        assert_eq!(run.outputs.len(), 51, "{method:?} on {name}");
        for ((t, _), g) in run.outputs.iter().zip(grid(problem.t_end(), 50)) {
            assert_eq!(*t, g, "{method:?} on {name}");
        }
        let (t_last, y_last) = run.outputs.last().unwrap();
        assert_eq!((*t_last, y_last), (problem.t_end(), &run.y), "{method:?} on {name}");
        // Dense output (fourth order for Dormand–Prince, the collocation polynomial
        // for Radau IIA) a little looser than the step end points.
        let err = max_error(problem, &run);
        assert!(err < 1e-7, "{method:?} on {name}: dense output error {err}");
        let end: f64 = run.y.iter().zip(problem.solution(problem.t_end())).map(|(a, b)| (a - b).abs()).sum();
        assert!(end < 1e-8, "{method:?} on {name}: final error {end}");
        let s = run.stats;
        if method == Method::DormandPrince {
            // Six evaluations per step (first same as last), two to start.
            assert_eq!(s.rhs_evaluations, 6 * (s.accepted + s.rejected) + 2, "{name}: {s:?}");
        }
    }
}

#[test]
fn exponential_matches_its_closed_form() {
    check_problem(&mut Exponential { t_end: 10.0 });
}

#[test]
fn oscillator_matches_its_closed_form() {
    check_problem(&mut Oscillator { t_end: 10.0 });
}

#[test]
fn stiff_linear_matches_its_closed_form() {
    check_problem(&mut StiffLinear { t_end: 5.0 });
}

#[test]
fn mildly_stiff_prothero_robinson_matches_its_closed_form() {
    check_problem(&mut ProtheroRobinson { lambda: -50.0, t_end: 10.0 });
}

#[test]
fn error_shrinks_with_tolerance() {
    for method in BOTH {
        let mut errors = Vec::new();
        for &rtol in &[1e-4, 1e-7, 1e-10] {
            let mut p = Exponential { t_end: 20.0 };
            let run = solve(method, &mut p, Tolerances::new(rtol, rtol * 1e-2), 1);
            errors.push((run.y[0] - p.solution(20.0)[0]).abs());
        }
        assert!(errors[0] > errors[1] && errors[1] > errors[2], "{method:?}: {errors:?}");
        assert!(errors[2] < 1e-8, "{method:?}: {errors:?}");
    }
}

#[test]
fn blow_up_is_a_failure_not_a_hang() {
    for method in BOTH {
        let tol = Tolerances::new(1e-8, 1e-10);
        let r = integrate(method, &mut Blowup, &[1.0], 2.0, &tol, &[], &mut Unmonitored, &mut Vec::new());
        let near = |t: f64, by: f64| (t - Blowup::BLOW_UP).abs() < by;
        match method {
            Method::DormandPrince => assert!(
                matches!(r, Err(Stop::Numerical(NumericalFailure::StepUnderflow { t, .. })) if near(t, 1e-3)),
                "{r:?}"
            ),
            Method::RadauIia => assert!(
                matches!(r, Err(Stop::Numerical(NumericalFailure::StepUnderflow { t, .. }
                    | NumericalFailure::TooManySteps { t, .. })) if near(t, 1e-2)),
                "{r:?}"
            ),
        }
    }
}

#[test]
fn stiffness_costs_dormand_prince_its_steps_not_radau_iia() {
    // Dormand–Prince needs about 10⁴ · 5 / 3.3 steps on the stiff linear system.
    let tol = Tolerances::new(1e-9, 1e-12);
    let mut p = StiffLinear { t_end: 5.0 };
    assert!(p.stiff());
    let radau = solve(Method::RadauIia, &mut p, tol, 1).stats;
    let dopri = solve(Method::DormandPrince, &mut p, tol, 1).stats;
    assert!(radau.accepted * 20 < dopri.accepted, "radau {radau:?}, dopri {dopri:?}");
}

#[test]
fn radau_iia_is_fifth_order_at_the_step_ends() {
    // Fixed steps h, h/2, h/4: the error at t = 2 falls by 2⁵ per halving.
    let tol = Tolerances::new(1e-13, 1e-13);
    let p = Exponential { t_end: 2.0 };
    let errs: Vec<f64> = [0.2, 0.1, 0.05]
        .iter()
        .map(|&h| {
            let mut newton = DenseNewton::new(1);
            let (y, _, _) = Radau5::new(1)
                .with_fixed_step(h)
                .integrate(&mut p.clone(), &mut newton, 0.0, &[1.0], 2.0, &tol, [], |_, _, _| {
                    Ok::<(), NumericalFailure>(())
                })
                .unwrap();
            (y[0] - p.solution(2.0)[0]).abs()
        })
        .collect();
    for k in 0..2 {
        let order = (errs[k] / errs[k + 1]).log2();
        assert!((4.6..5.6).contains(&order), "observed order {order}, errors {errs:?}");
    }
}

#[test]
fn radau_iia_is_accurate_on_very_stiff_prothero_robinson_in_few_steps() {
    for &rtol in &[1e-4, 1e-6, 1e-8] {
        let mut p = ProtheroRobinson { lambda: -1e6, t_end: 10.0 };
        let run = solve(Method::RadauIia, &mut p, Tolerances::new(rtol, rtol), 1);
        // RADAU5 controls its local error at 0.1 rtol^(2/3) (its tolerance transformation).
        let err = (run.y[0] - p.solution(10.0)[0]).abs();
        assert!(err < rtol.powf(2.0 / 3.0), "rtol {rtol}: error {err}");
        // An explicit method would need |λ| t / 3.3 ≈ 3·10⁶ steps.
        assert!(run.stats.accepted < 400, "{:?}", run.stats);
    }
}

#[test]
fn a_watched_run_is_the_unwatched_run_bit_for_bit() {
    let tol = Tolerances::new(1e-9, 1e-12);
    for method in BOTH {
        let mut p = StiffLinear { t_end: 5.0 };
        let plain = solve(method, &mut p, tol, 50);
        let mut times = Vec::new();
        let mut progress = |t: f64| times.push(t);
        let mut control = RunControl::new().with_cancel(Cancel::new()).with_progress(&mut progress);
        let mut outputs = Vec::new();
        let (y, stats) =
            integrate(method, &mut p, &[2.0, 0.0], 5.0, &tol, &grid(5.0, 50), &mut control, &mut outputs)
                .unwrap();
        drop(control);
        assert_eq!(plain, Run { y, stats, outputs }, "{method:?}");
        // One report per accepted step, in time order, the last at t_end.
        assert_eq!(times.len() as u64, stats.accepted, "{method:?}");
        assert!(times.windows(2).all(|w| w[0] < w[1]) && times.last() == Some(&5.0), "{method:?}");
    }
}

#[test]
fn cancelling_from_the_progress_callback_stops_at_the_next_step() {
    let k = 7;
    for method in BOTH {
        let cancel = Cancel::new();
        let mut times = Vec::new();
        let mut progress = |t: f64| {
            times.push(t);
            if times.len() == k {
                cancel.cancel();
            }
        };
        let mut control = RunControl::new().with_cancel(cancel.clone()).with_progress(&mut progress);
        let mut outputs = Vec::new();
        let tol = Tolerances::new(1e-10, 1e-12);
        let r = integrate(
            method,
            &mut Oscillator { t_end: 100.0 },
            &[1.0, 0.0],
            100.0,
            &tol,
            &grid(100.0, 1000),
            &mut control,
            &mut outputs,
        );
        drop(control);
        // No step after the k-th: the run stops where it was cancelled.
        assert_eq!(times.len(), k, "{method:?}");
        assert_eq!(r, Err(Stop::Cancelled(Cancelled { t: times[k - 1] })), "{method:?}");
        assert!(outputs.iter().all(|(t, _)| *t <= times[k - 1]), "{method:?}");
    }
}

#[test]
fn cancelling_from_another_thread_stops_at_the_next_step() {
    let k = 5;
    for method in BOTH {
        let cancel = Cancel::new();
        let (ask, asked) = mpsc::channel::<()>();
        let (done, acknowledged) = mpsc::channel::<()>();
        let other = cancel.clone();
        let canceller = std::thread::spawn(move || {
            asked.recv().unwrap();
            other.cancel();
            done.send(()).unwrap();
        });
        let mut times = Vec::new();
        // The k-th accepted step waits until the other thread has cancelled.
        let mut progress = |t: f64| {
            times.push(t);
            if times.len() == k {
                ask.send(()).unwrap();
                acknowledged.recv().unwrap();
            }
        };
        let mut control = RunControl::new().with_cancel(cancel).with_progress(&mut progress);
        let tol = Tolerances::new(1e-10, 1e-12);
        let r = integrate(
            method,
            &mut Oscillator { t_end: 1e3 },
            &[1.0, 0.0],
            1e3,
            &tol,
            &[],
            &mut control,
            &mut Vec::new(),
        );
        drop(control);
        canceller.join().unwrap();
        assert_eq!(times.len(), k, "{method:?}");
        assert_eq!(r, Err(Stop::Cancelled(Cancelled { t: times[k - 1] })), "{method:?}");
    }
}
