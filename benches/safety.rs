//! Issue 18: the safety filter's cost per right-hand side against the unfiltered loop,
//! for N = 3, 100 and 1,000 robots in a line abreast whose lanes are 1.05 R apart,
//! starting 1.2 R apart (so the filter acts while they close ranks), and the inactive
//! case (lanes and starts 5 R apart: the barriers never bind).
//!
//! The states are the filtered run's own output samples (101 of them over 10 s for
//! N ≤ 100; for N = 1,000 the run is too long for a bench, so the states are the
//! start and the start moved 30 % of the way onto the lanes). For each state one
//! evaluation of each vector field is timed; the run's statistics (how often the
//! filter acted, the largest component) are printed as `safety ...` lines.
//!
//! `cargo bench --bench safety` (the numbers are in docs/performance.md).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use formation_core::closed_loop::ClosedLoop;
use formation_core::integrator::OdeSystem;
use formation_core::safety::FilteredLoop;
use formation_core::scenario::RunOptions;
use formation_core::Scenario;

/// R = r + 2λ for r = 0.5 and the default λ = r/4.
const OUTER: f64 = 0.75;

/// `n` robots abreast (centred on y = 0), lanes `lane` apart, starting `start` apart,
/// driving along x at 2 m/s; g = 0.3 and k2 = 5, so that the closing line keeps the
/// filter acting for about a third of the run (N = 3: 34 % of the samples).
fn abreast(n: usize, lane: f64, start: f64) -> Scenario {
    use std::fmt::Write as _;
    let mut s = String::from("formation \"abreast\"\npath line(s) = (2*s, 0)\n");
    for j in 0..n {
        let c = j as f64 - 0.5 * (n as f64 - 1.0);
        let _ = writeln!(
            s,
            "robot r{j} {{ path = line + world(0, {}); start = (0, {}, 0) }}",
            lane * c,
            start * c
        );
    }
    s.push_str(
        "controller kinematic { k1 = 1; k2 = 5; gamma = 1 }\n\
         sync { eps_omega = 0.2; omega0(t) = 1; s_start = 0 }\n\
         limits { v_max = 20; omega_max = 20 }\n\
         safety { radius = 0.5; gain = 0.3 }\n\
         simulate { t_end = 10; output_step = 0.1 }\n",
    );
    formation_dsl::compile("abreast.formation", &s).expect("compiles").scenario().clone()
}

/// States to evaluate at, and what the filter did on them.
fn states(scenario: &Scenario, n: usize) -> Vec<Vec<f64>> {
    if n <= 100 {
        let (samples, run) = scenario.simulate_to_vec(&RunOptions::default()).expect("runs");
        let st = run.safety.expect("filtered");
        println!(
            "safety N = {n}: run of {} evaluations, active in {:.0} %, largest component {} robots, {} QP solves, {} fallbacks",
            st.evaluations,
            100.0 * st.active as f64 / st.evaluations.max(1) as f64,
            st.largest_component,
            st.solves,
            st.fallbacks
        );
        return samples
            .iter()
            .map(|s| {
                let mut y: Vec<f64> = s.robots.iter().flat_map(|r| [r.x, r.y, r.theta, r.s]).collect();
                y.push(s.s0);
                y
            })
            .collect();
    }
    let f = scenario.formation();
    let start: Vec<f64> = f
        .robots
        .iter()
        .flat_map(|r| [r.start.x, r.start.y, r.start.theta, r.s_start])
        .chain([f.sync.s0_start])
        .collect();
    let mut closer = start.clone();
    for (j, r) in f.robots.iter().enumerate() {
        let lane = r.path.derivatives(0.0, 0)[0].y;
        closer[4 * j + 1] += 0.3 * (lane - r.start.y);
    }
    vec![start, closer]
}

fn bench_safety(c: &mut Criterion) {
    let mut g = c.benchmark_group("safety_rhs");
    g.sample_size(10).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_millis(500));
    for n in [3usize, 100, 1000] {
        for (case, lane, start) in
            [("closing", 1.05 * OUTER, 1.2 * OUTER), ("inactive", 5.0 * OUTER, 5.0 * OUTER)]
        {
            let scenario = abreast(n, lane, start);
            let ys = states(&scenario, if case == "inactive" { 1000 } else { n });
            let f = scenario.formation();
            let spec = scenario.safety().expect("a filter");
            let mut dy = vec![0.0; ys[0].len()];
            let mut plain = ClosedLoop::new(f);
            g.bench_with_input(BenchmarkId::new(format!("unfiltered-{case}"), n), &ys, |b, ys| {
                b.iter(|| {
                    for y in ys {
                        plain.rhs(0.0, y, &mut dy).unwrap();
                    }
                    black_box(&dy);
                })
            });
            let mut filtered = FilteredLoop::new(f, spec).expect("a filter");
            g.bench_with_input(BenchmarkId::new(format!("filtered-{case}"), n), &ys, |b, ys| {
                b.iter(|| {
                    for y in ys {
                        filtered.rhs(0.0, y, &mut dy).unwrap();
                    }
                    black_box(&dy);
                })
            });
            let st = filtered.filter_stats();
            println!(
                "safety N = {n} {case}: {} states, {} evaluations, active in {:.0} %, largest component {} robots",
                ys.len(),
                st.evaluations,
                100.0 * st.active as f64 / st.evaluations.max(1) as f64,
                st.largest_component
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench_safety);
criterion_main!(benches);
