//! The filter against independent oracles: Clarabel on the formulation of docs/theory.md section 11
//! (one QP over every barrier, with the variables zᵢ ≥ |ωᵢ|), the exact arcs of the
//! held inputs, and whole filtered runs.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::Vector2;
use proptest::prelude::*;

use super::arc::advance;
use super::barrier::{violations, ConditionContext, LookAhead, Timing};
use super::filter::{Input, SafetyFilter};
use super::{Obstacle, SafetySpec, TOLERANCE};
use crate::formation::{ActuatorLimits, Pose};

const LIMITS: ActuatorLimits = ActuatorLimits { v_max: Some(1.5), omega_max: Some(2.5), tau_max: None };

fn spec() -> SafetySpec {
    let mut s = SafetySpec::new(0.5);
    s.gain = 2.0;
    s.obstacles = vec![
        Obstacle::Circle { centre: Vector2::new(0.5, 0.4), radius: 0.2 },
        Obstacle::Wall { point: Vector2::new(0.0, -1.6), normal: Vector2::new(0.0, 1.0) },
    ];
    s
}

/// Up to five robots in a 3 m box, with headings and nominal commands.
fn robots() -> impl Strategy<Value = Vec<(Pose, Input)>> {
    prop::collection::vec(((-1.5f64..1.5, -1.0f64..1.5, -3.2f64..3.2), (-2.0f64..2.0, -3.0f64..3.0)), 2..=5)
        .prop_map(|v| v.into_iter().map(|((x, y, theta), (a, b))| (Pose { x, y, theta }, [a, b])).collect())
}

/// The whole QP of docs/theory.md section 11 over (v, ω, z) with every barrier, by Clarabel.
fn clarabel_filter(
    spec: &SafetySpec,
    timing: Timing,
    limits: &[ActuatorLimits],
    poses: &[Pose],
    nominal: &[Input],
) -> (SolverStatus, Vec<Input>) {
    let n = poses.len();
    let nv = 3 * n; // v, ω per robot, then z per robot
    let s_bar: Vec<f64> = limits
        .iter()
        .map(|l| l.v_max.zip(l.omega_max).map_or(0.0, |(v, w)| v.hypot(spec.lookahead * w)))
        .collect();
    let ctx = ConditionContext { spec, timing, speed_bounds: &s_bar };
    let points: Vec<LookAhead> = poses.iter().map(|p| LookAhead::of(*p, spec.lookahead)).collect();
    let mut conds = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            conds.push(ctx.pair(i, j, &points[i], &points[j]));
        }
        for o in 0..spec.obstacles.len() {
            conds.push(ctx.obstacle(i, o, &points[i]));
        }
    }
    // Rows A x ≥ b.
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for c in &conds {
        let mut r = Vec::new();
        for k in 0..c.count {
            let i = c.robots[k];
            r.push((2 * i, c.a[k][0]));
            r.push((2 * i + 1, c.a[k][1]));
            r.push((2 * n + i, -c.c[k]));
        }
        rows.push((r, c.rhs));
    }
    for (i, l) in limits.iter().enumerate() {
        rows.push((vec![(2 * n + i, 1.0), (2 * i + 1, -1.0)], 0.0));
        rows.push((vec![(2 * n + i, 1.0), (2 * i + 1, 1.0)], 0.0));
        if let Some(m) = l.v_max {
            rows.push((vec![(2 * i, -1.0)], -m));
            rows.push((vec![(2 * i, 1.0)], -m));
        }
        if let Some(m) = l.omega_max {
            rows.push((vec![(2 * i + 1, -1.0)], -m));
            rows.push((vec![(2 * i + 1, 1.0)], -m));
        }
    }
    let w = spec.omega_weight;
    let diag: Vec<usize> = (0..2 * n).collect();
    let pv: Vec<f64> = (0..2 * n).map(|k| if k % 2 == 0 { 2.0 } else { 2.0 * w }).collect();
    let pm = CscMatrix::new_from_triplets(nv, nv, diag.clone(), diag, pv);
    let mut q = vec![0.0; nv];
    for i in 0..n {
        q[2 * i] = -2.0 * nominal[i][0];
        q[2 * i + 1] = -2.0 * w * nominal[i][1];
    }
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for (k, (r, _)) in rows.iter().enumerate() {
        for &(j, a) in r {
            ai.push(k);
            aj.push(j);
            av.push(-a);
        }
    }
    let m = rows.len();
    let a = CscMatrix::new_from_triplets(m, nv, ai, aj, av);
    let b: Vec<f64> = rows.iter().map(|(_, b)| -b).collect();
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 400,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&pm, &q, &a, &b, &[SupportedConeT::NonnegativeConeT(m)], settings).expect("setup");
    solver.solve();
    let x = &solver.solution.x;
    (solver.solution.status, (0..n).map(|i| [x[2 * i], x[2 * i + 1]]).collect())
}

fn filter(spec: &SafetySpec, timing: Timing, limits: &[ActuatorLimits]) -> SafetyFilter {
    let names: Vec<String> = (0..limits.len()).map(|i| format!("r{i}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    SafetyFilter::new(spec, timing, limits, &names).expect("a filter")
}

fn check_against_clarabel(
    case: &[(Pose, Input)],
    timing: Timing,
    limited: bool,
) -> Result<(), TestCaseError> {
    let spec = spec();
    let poses: Vec<Pose> = case.iter().map(|c| c.0).collect();
    let nominal: Vec<Input> = case.iter().map(|c| c.1).collect();
    prop_assume!(violations(&spec, timing, &poses).is_empty());
    let limits = vec![if limited { LIMITS } else { ActuatorLimits::default() }; poses.len()];
    let mut f = filter(&spec, timing, &limits);
    let mut u = vec![[0.0; 2]; poses.len()];
    let sample = f.apply(&poses, &nominal, &mut u);
    prop_assert_eq!(sample.fallback, 0, "the filter fell back on a state in S");
    let (status, oracle) = clarabel_filter(&spec, timing, &limits, &poses, &nominal);
    prop_assert!(matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved), "{:?}", status);
    for (i, (a, b)) in u.iter().zip(&oracle).enumerate() {
        for k in 0..2 {
            prop_assert!(
                (a[k] - b[k]).abs() <= 2e-6 * (1.0 + b[k].abs()),
                "robot {} input {}: filter {} vs Clarabel {}",
                i,
                k,
                a[k],
                b[k]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// The continuous filter (components, lazy additions, warm starts) solves the one
    /// QP over every barrier, with and without limits.
    #[test]
    fn the_continuous_filter_solves_the_whole_qp(case in robots(), limited in any::<bool>()) {
        check_against_clarabel(&case, Timing::Continuous, limited)?;
    }

    /// The sampled filter (z eliminated by the sign split) solves the QP of docs/theory.md section 11 in
    /// (u, z).
    #[test]
    fn the_sampled_filter_solves_the_whole_qp(case in robots()) {
        check_against_clarabel(&case, Timing::Sampled { period: 0.05 }, true)?;
    }
}

/// The smallest h over [0, T] (every barrier, 400 points on the exact arcs) for the
/// held inputs `u` from `poses`.
fn min_h_over_period(spec: &SafetySpec, poses: &[Pose], u: &[Input], period: f64) -> f64 {
    let ctx = ConditionContext { spec, timing: Timing::Continuous, speed_bounds: &[] };
    let mut worst = f64::INFINITY;
    for k in 0..=400 {
        let tau = period * k as f64 / 400.0;
        let moved: Vec<LookAhead> = poses
            .iter()
            .zip(u)
            .map(|(p, u)| LookAhead::of(advance(*p, u[0], u[1], tau), spec.lookahead))
            .collect();
        for i in 0..poses.len() {
            for j in i + 1..poses.len() {
                worst = worst.min(ctx.pair(i, j, &moved[i], &moved[j]).h);
            }
            for o in 0..spec.obstacles.len() {
                worst = worst.min(ctx.obstacle(i, o, &moved[i]).h);
            }
        }
    }
    worst
}

fn between(rng: &mut crate::random::Xoshiro256, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

/// Random sampled cases near contact: the smallest h over the period under the
/// filtered input, for the filter and for the naive one.
fn sampled_cases(seed: u64, cases: usize) -> (f64, f64) {
    let mut spec = spec();
    spec.gain = 50.0;
    let period = 0.05;
    let timing = Timing::Sampled { period };
    let mut rng = crate::random::Xoshiro256::seed_from(seed);
    let (mut proper, mut naive) = (f64::INFINITY, f64::INFINITY);
    let mut done = 0;
    while done < cases {
        // Two robots with look-ahead points just outside R, and a third nearby.
        let n = 3;
        let mut poses = Vec::new();
        let mut nominal = Vec::new();
        for _ in 0..n {
            let x = between(&mut rng, -0.6, 0.6);
            let y = between(&mut rng, -0.2, 0.9);
            poses.push(Pose { x, y, theta: between(&mut rng, -3.2, 3.2) });
            nominal.push([between(&mut rng, -1.5, 1.5), between(&mut rng, -2.5, 2.5)]);
        }
        if !violations(&spec, timing, &poses).is_empty() {
            continue;
        }
        done += 1;
        let limits = vec![LIMITS; n];
        let mut u = vec![[0.0; 2]; n];
        filter(&spec, timing, &limits).apply(&poses, &nominal, &mut u);
        proper = proper.min(min_h_over_period(&spec, &poses, &u, period));
        filter(&spec, timing, &limits).without_sampled_margin().apply(&poses, &nominal, &mut u);
        naive = naive.min(min_h_over_period(&spec, &poses, &u, period));
    }
    (proper, naive)
}

#[test]
fn the_sampled_condition_keeps_every_barrier_between_the_samples() {
    // g = 50 > 1/T: γ = 1, the most aggressive setting.
    let (proper, naive) = sampled_cases(7, 3000);
    assert!(proper >= -1e-12, "the sampled filter let h reach {proper} within a period");
    // The margin matters: the continuous condition held over the period does not keep h ≥ 0.
    assert!(naive < -1e-4, "the naive filter kept h ≥ {naive}: the cases are too easy to test the margin");
}

#[test]
fn a_command_that_satisfies_every_barrier_passes_bit_for_bit() {
    let spec = spec();
    let poses = [Pose { x: -1.4, y: 1.2, theta: 0.3 }, Pose { x: 1.4, y: 1.2, theta: -2.0 }];
    let nominal = [[0.1 + 1e-17, -0.3], [f64::from_bits(0x3fb9_9999_9999_999b), 0.7]];
    for timing in [Timing::Continuous, Timing::Sampled { period: 0.05 }] {
        let mut f = filter(&spec, timing, &[LIMITS; 2]);
        let mut u = [[f64::NAN; 2]; 2];
        let s = f.apply(&poses, &nominal, &mut u);
        assert_eq!(s.active, 0);
        assert_eq!(u.map(|r| r.map(f64::to_bits)), nominal.map(|r| r.map(f64::to_bits)));
        assert_eq!(f.stats().solves, 0);
    }
}

#[test]
fn an_infeasible_state_falls_back_to_stopping() {
    // Inside the pair's barrier (off S): with limits no input can give ḣ ≥ −g h + ε.
    let spec = SafetySpec::new(0.5);
    let poses = [Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x: 0.3, y: 0.0, theta: std::f64::consts::PI }];
    let mut f = filter(&spec, Timing::Continuous, &[LIMITS; 2]);
    let mut u = [[0.0; 2]; 2];
    let s = f.apply(&poses, &[[1.0, 0.0], [1.0, 0.0]], &mut u);
    assert_eq!((s.active, s.fallback), (1, 1));
    assert_eq!(u, [[0.0; 2]; 2]);
    // Off the safe set: counted apart from the fallbacks on it.
    assert_eq!((f.stats().fallbacks, f.stats().outside_safe_set), (0, 1));
    assert!(s.h_min < 0.0);
}

#[test]
fn a_non_finite_command_stops_the_robots_instead_of_panicking() {
    let spec = SafetySpec::new(0.5);
    let poses = [Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x: 1.2, y: 0.0, theta: std::f64::consts::PI }];
    let mut f = filter(&spec, Timing::Continuous, &[ActuatorLimits::default(); 2]);
    let mut u = [[0.0; 2]; 2];
    let s = f.apply(&poses, &[[f64::NAN, 0.0], [1.0, 0.0]], &mut u);
    assert_eq!(s.fallback, 1);
    assert_eq!((f.stats().fallbacks, f.stats().outside_safe_set), (1, 0));
    assert!(u.iter().flatten().all(|x| x.is_finite()));
}

#[test]
fn the_sampled_filter_needs_both_limits() {
    let spec = SafetySpec::new(0.5);
    let partial = ActuatorLimits { v_max: Some(1.0), ..ActuatorLimits::default() };
    let e = SafetyFilter::new(&spec, Timing::Sampled { period: 0.1 }, &[LIMITS, partial], &["a", "b"])
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "robot `b`: the sampled safety filter needs v_max and omega_max (its condition bounds the look-ahead point's speed by sqrt(v_max² + λ² omega_max²))"
    );
    let e = SafetyFilter::new(&spec, Timing::Continuous, &[LIMITS], &["a", "b"]).unwrap_err();
    assert_eq!(e.to_string(), "the safety filter has limits for 1 robots, the formation has 2");
}

#[test]
fn fig4_tuned_with_the_filter_keeps_the_radius() {
    use crate::reference::{fig4_paths, paper_scenario};
    use crate::scenario::RunOptions;
    let base = paper_scenario("fig4-tuned", fig4_paths(), 2.0, 1.0, 0.5)
        .modify(|s| s.simulation.t_end = 20.0)
        .unwrap();
    let closest = |samples: &[crate::simulate::Sample]| {
        samples
            .iter()
            .flat_map(|s| {
                let r = &s.robots;
                (0..r.len()).flat_map(move |i| {
                    (i + 1..r.len()).map(move |j| (r[i].x - r[j].x).hypot(r[i].y - r[j].y))
                })
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (free, _) = base.simulate_to_vec(&RunOptions::default()).unwrap();
    assert!(closest(&free) < 0.4, "the unfiltered run comes within {}", closest(&free));
    let safe = base.modify(|s| s.safety = Some(SafetySpec::new(0.5))).unwrap();
    let (samples, run) = safe.simulate_to_vec(&RunOptions::default()).unwrap();
    let d = closest(&samples);
    assert!(d >= 0.5 - 1e-6, "the filtered run comes within {d}");
    let stats = run.safety.expect("filter statistics");
    assert!(stats.active > 0 && stats.fallbacks == 0, "{stats:?}");
    assert!(samples.iter().all(|s| s.safety.is_some_and(|f| f.h_min >= -TOLERANCE)));
    // Where it never acts, the run is the unfiltered one bit for bit.
    // A small radius with a fast barrier: ḣ ≥ −g h never binds at these distances.
    let small = SafetySpec { gain: 1000.0, ..SafetySpec::new(0.05) };
    let quiet = base.modify(|s| s.safety = Some(small)).unwrap();
    let (quiet_samples, _) = quiet.simulate_to_vec(&RunOptions::default()).unwrap();
    assert!(quiet_samples.iter().all(|s| s.safety.is_some_and(|f| f.active == 0)));
    for (a, b) in quiet_samples.iter().zip(&free) {
        for (ra, rb) in a.robots.iter().zip(&b.robots) {
            assert_eq!(
                (ra.x.to_bits(), ra.y.to_bits(), ra.v.to_bits()),
                (rb.x.to_bits(), rb.y.to_bits(), rb.v.to_bits())
            );
        }
    }
}

/// The smallest h over the samples of a run, from the sampled poses themselves.
fn smallest_h(spec: &SafetySpec, samples: &[crate::simulate::Sample]) -> f64 {
    samples
        .iter()
        .map(|s| {
            let poses: Vec<Pose> = s.robots.iter().map(|r| Pose { x: r.x, y: r.y, theta: r.theta }).collect();
            violations(spec, Timing::Continuous, &poses).iter().map(|v| v.1).fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_sampled_filter_keeps_the_radius_with_and_without_a_delay() {
    use crate::plant::SampledControl;
    use crate::reference::{fig4_paths, paper_scenario};
    use crate::scenario::RunOptions;
    let spec = SafetySpec::new(0.5);
    for delay in [0.0, 0.03] {
        let sampled = SampledControl { period: 0.05, delay, noise: None, seed: 0 };
        let scenario = paper_scenario("fig4-tuned", fig4_paths(), 2.0, 1.0, 0.5)
            .modify(|s| {
                s.simulation.t_end = 15.0;
                s.simulation.output_step = 0.005;
                for r in &mut s.formation.robots {
                    r.limits = ActuatorLimits { v_max: Some(3.0), omega_max: Some(4.0), tau_max: None };
                }
                s.sampled = Some(sampled);
                s.safety = Some(spec.clone());
            })
            .unwrap();
        let (samples, run) = scenario.simulate_to_vec(&RunOptions::default()).unwrap();
        let stats = run.safety.expect("filter statistics");
        assert!(stats.active > 10 && stats.fallbacks == 0 && stats.outside_safe_set == 0, "{stats:?}");
        // Between the samples too: the output step is a tenth of the period.
        let h = smallest_h(&spec, &samples);
        assert!(h >= -1e-12, "delay {delay}: h reached {h}");
        let closest = samples
            .iter()
            .flat_map(|s| {
                let r = &s.robots;
                (0..r.len()).flat_map(move |i| {
                    (i + 1..r.len()).map(move |j| (r[i].x - r[j].x).hypot(r[i].y - r[j].y))
                })
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest >= 0.5 - 1e-12, "delay {delay}: centres {closest} apart");
        let unfiltered = scenario.simulate_to_vec(&RunOptions::default().unfiltered()).unwrap().0;
        assert!(smallest_h(&spec, &unfiltered) < -0.1, "the unfiltered sampled run must break the barrier");
    }
}
