//! A run from a start (t₀, y₀) ([`RunOptions::starting_at`]): from a state of a full
//! run at t₀ it follows the full run's tail (the oracle: the full run itself, to a
//! tolerance tied to rtol), for the kinematic and the dynamic loop and every method;
//! its samples' t run from t₀; a start at the formation's own (0, y₀) is the plain
//! run bit for bit; bad starts are refused with their messages.

use formation_core::plant::SampledControl;
use formation_core::reference::{etsro, fig4};
use formation_core::scenario::RunOptions;
use formation_core::simulate::{Sample, SimulationError};
use formation_core::{Cancel, Method, RunControl, Scenario};

/// Every sample of a run.
fn run(s: &Scenario, options: &RunOptions) -> Vec<Sample> {
    s.simulate_to_vec(options).expect("runs").0
}

/// The loop's state at a sample.
fn state(s: &Sample) -> Vec<f64> {
    s.loop_state()
}

fn with(s: &Scenario, method: Method, t_end: f64) -> Scenario {
    s.modify(|spec| {
        spec.simulation.method = method;
        spec.simulation.t_end = t_end;
    })
    .expect("valid")
}

/// Two runs agree to `k · rtol` relative (plus `k · atol`) in every state and in V.
fn assert_close(a: &Sample, b: &Sample, k: f64, rtol: f64, atol: f64, what: &str) {
    let (ya, yb) = (state(a), state(b));
    for (j, (x, y)) in ya.iter().zip(&yb).enumerate() {
        let tol = k * (rtol * x.abs().max(y.abs()) + atol);
        assert!((x - y).abs() <= tol, "{what}: state {j} at t = {}: {x} vs {y} (tol {tol:e})", a.t);
    }
    let tol = k * (rtol * a.lyapunov.abs() + atol);
    assert!((a.lyapunov - b.lyapunov).abs() <= tol, "{what}: V at t = {}", a.t);
}

#[test]
fn a_run_from_a_state_of_a_full_run_follows_its_tail() {
    // Fig. 4's printed gains are stiff, and so is EtsRo's torque loop: auto hands
    // over to Radau IIA on both.
    let cases = [
        (fig4(), Method::Explicit),
        (fig4(), Method::Implicit),
        (fig4(), Method::Auto),
        (etsro(), Method::Explicit),
        (etsro(), Method::Implicit),
        (etsro(), Method::Auto),
    ];
    for (base, method) in cases {
        let (t_end, from) = (12.0, 500);
        let full = run(&with(&base, method, t_end), &RunOptions::ideal());
        let t0 = full[from].t;
        assert_eq!(t0, 5.0);
        let tail_len = t_end - t0;
        let tail = run(
            &with(&base, method, tail_len),
            &RunOptions::ideal().starting_at(t0, Some(state(&full[from]))),
        );
        let what = format!("{} {method:?}", base.formation().name);
        assert_eq!(tail.len(), full.len() - from, "{what}");
        let settings = base.simulation();
        for (k, (a, b)) in tail.iter().zip(&full[from..]).enumerate() {
            // The grid t₀ + kh, not the full run's kh: equal to rounding.
            assert!((a.t - b.t).abs() <= 1e-12 * b.t, "{what}: t {} vs {}", a.t, b.t);
            if k == 0 {
                assert_eq!(state(a), state(b), "{what}: the start is the full run's state");
                assert_eq!(a.t, t0, "{what}");
            }
            // Two integrations of one trajectory on different steps, each controlled
            // to its method's tolerance per step: Dormand–Prince's rtol, Radau IIA's
            // 0.1 rtol^(2/3) (Hairer's transformation of rtol and atol, radau.rs;
            // auto hands over to it on these gains). Within 20 of those (measured: ≤ 5 and ≤ 10.2).
            let scale = match method {
                Method::Explicit => 1.0,
                _ => 0.1 * settings.rtol.powf(2.0 / 3.0) / settings.rtol,
            };
            assert_close(a, b, 20.0, scale * settings.rtol, scale * settings.atol, &what);
        }
        assert_eq!(tail.last().unwrap().t, t0 + tail_len, "{what}");
    }
}

#[test]
fn a_run_from_the_formations_own_start_is_the_plain_run_bit_for_bit() {
    // Through the shifted loop (a start is given), so the shift and its Newton
    // solver are pinned to the unshifted run's.
    let cases = [
        (fig4(), Method::Implicit),
        (fig4(), Method::Auto),
        (etsro(), Method::Implicit),
        (etsro(), Method::Auto),
    ];
    for (base, method) in cases {
        let s = with(&base, method, 3.0);
        let (plain, plain_run) = s.simulate_to_vec(&RunOptions::ideal()).expect("runs");
        let own = state(&plain[0]);
        let (started, started_run) =
            s.simulate_to_vec(&RunOptions::ideal().starting_at(0.0, Some(own))).expect("runs");
        assert_eq!(started, plain, "{method:?}");
        assert_eq!(started_run, plain_run, "{method:?}");
    }
}

#[test]
fn a_later_start_reports_the_runs_own_times() {
    // fig4 with its printed gains under auto: the stiffness probe and the handover.
    let s = with(&fig4(), Method::Auto, 10.0);
    let t0 = 7.5;
    let (samples, r) = s.simulate_to_vec(&RunOptions::ideal().starting_at(t0, None)).expect("runs");
    assert_eq!(samples[0].t, t0);
    assert_eq!(samples[1].t, t0 + 0.01);
    assert_eq!(r.stats.last.t, t0 + 10.0);
    let switched = r.stats.switched_at.expect("auto hands over on the printed gains");
    assert!(switched > t0 && switched < t0 + 10.0, "{switched}");
    assert!(r.stats.probe.expect("the probe ran").t > t0);
    // Progress and the cancellation say the run's time, not the elapsed one.
    let cancel = Cancel::new();
    let mut times = Vec::new();
    let mut progress = |t: f64| {
        times.push(t);
        if times.len() == 20 {
            cancel.cancel();
        }
    };
    let control = RunControl::new().with_cancel(cancel.clone()).with_progress(&mut progress);
    let r = s.simulate_with(&RunOptions::ideal().starting_at(t0, None), control, |_| Ok(()));
    assert_eq!(times.len(), 20);
    assert!(times[0] > t0 && times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    match r {
        Err(SimulationError::Cancelled { t }) => assert_eq!(t, times[19]),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_starts_are_refused_with_their_reasons() {
    let s = with(&fig4(), Method::Auto, 1.0);
    let n = state(&run(&s, &RunOptions::ideal())[0]).len();
    let refused = |options: RunOptions| s.simulate(&options, |_| Ok(())).unwrap_err().to_string();
    assert_eq!(
        refused(RunOptions::ideal().starting_at(f64::NAN, None)),
        "invalid run start: t₀ = NaN is not finite"
    );
    assert_eq!(
        refused(RunOptions::ideal().starting_at(1.0, Some(vec![0.0; n - 1]))),
        format!("invalid run start: y₀ has {} values; the loop's state has {n}", n - 1)
    );
    let mut y0 = vec![0.5; n];
    y0[3] = f64::INFINITY;
    assert_eq!(
        refused(RunOptions::ideal().starting_at(1.0, Some(y0))),
        "invalid run start: y₀[3] = inf is not finite"
    );
    // A realistic plant has no start: refused, not run from 0 nor as the ideal loop.
    let sampled = s
        .modify(|spec| spec.sampled = Some(SampledControl { period: 0.05, delay: 0.0, noise: None, seed: 0 }))
        .expect("valid");
    let e = sampled.simulate(&RunOptions::default().starting_at(1.0, None), |_| Ok(())).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("not supported: a run start (t₀, y₀) with actuator limits or sampled-data control"),
        "{e}"
    );
    // The same plant's ideal loop starts anywhere.
    assert_eq!(run(&sampled, &RunOptions::ideal().starting_at(1.0, None))[0].t, 1.0);
}
