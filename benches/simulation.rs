//! Issue 6, group 2: simulation. Fig. 4 end to end (30 s, the file's output grid,
//! `method = auto`); generated formations of N = 10 … 10,000 robots (world-frame
//! offsets on the Fig. 4 centre path, 10 s, output step = t_end) reporting
//! robot-steps per second and right-hand-side evaluations; and both methods on the
//! printed Fig. 4 gains and on fig4-tuned at N = 3 and N = 1,000; and the dynamic
//! loop of EtsRo experiment 1 (its stiff torque loop) under every method, with each
//! run's error against Dormand–Prince at rtol 1e-12 (`dynamic ...` lines).
//!
//! N = 10,000 runs once per method outside criterion (a run takes seconds); its
//! numbers are printed with the others as `scaling ...` lines.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use formation_core::dynamic_loop::DynamicLoop;
use formation_core::simulate::{simulate, simulate_loop, RunStats};
use formation_core::{Formation, Method, SimulationSettings};

const FIG4: &str = include_str!("../examples/fig4.formation");
const FIG4_TUNED: &str = include_str!("../examples/fig4-tuned.formation");
const ETSRO1: &str = include_str!("../examples/etsro-experiment1.formation");

/// Gains of the printed Fig. 4 (k1, k2, ε_ω) and of fig4-tuned.
const PRINTED: (f64, f64, f64) = (150.0, 70.0, 0.12);
const TUNED: (f64, f64, f64) = (2.0, 1.0, 0.5);

/// A `.formation` file of `n` robots on the Fig. 4 centre path with world-frame
/// offsets (0, l_j) 0.5 m apart, starts scattered deterministically around them.
pub fn generated(n: usize, (k1, k2, eps): (f64, f64, f64)) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "formation \"generated-{n}\"\npath center(s) = (0.1*s - 3.5, 0.5*cos(0.1*s))");
    for j in 0..n {
        let l = 0.5 * (j as f64 - 0.5 * n as f64);
        let (x, y) = (-4.0 + 0.4 * (j as f64 * 0.7).sin(), 0.5 + l + 0.8 * (j as f64 * 1.3).cos());
        let _ = writeln!(s, "robot r{j} {{ path = center + world(0, {l}); start = ({x}, {y}, pi/4) }}");
    }
    let _ = writeln!(
        s,
        "controller kinematic {{ k1 = {k1}; k2 = {k2}; gamma = 1 }}\n\
         sync {{ eps_omega = {eps}; omega0(t) = 5; kappa1 = 0.5; kappa2 = 2; kappa3 = 0.5; weights = identity; s_start = 2 }}\n\
         simulate {{ t_end = 10; output_step = 10 }}"
    );
    s
}

/// The criterion filters given on the command line (`cargo bench --bench simulation
/// -- scaling_robot_steps/Explicit`): the timed runs outside criterion honour them too,
/// so one group can be measured without the ≈ 4 min of the others.
fn filters() -> Vec<String> {
    // Criterion's flags without a value; every other `--flag` takes the next argument.
    const SWITCHES: [&str; 7] =
        ["--bench", "--exact", "--quiet", "--verbose", "--list", "--noplot", "--ignored"];
    let args: Vec<String> = std::env::args().skip(1).collect();
    let takes_value = |a: &str| a.starts_with("--") && !a.contains('=') && !SWITCHES.contains(&a);
    (0..args.len())
        .filter(|&i| !args[i].starts_with('-') && (i == 0 || !takes_value(&args[i - 1])))
        .map(|i| args[i].clone())
        .collect()
}

/// Is a benchmark with this id selected (every id when no filter is given)?
fn wanted(id: &str) -> bool {
    let f = filters();
    f.is_empty() || f.iter().any(|f| id.contains(f.as_str()))
}

fn compile(name: &str, src: &str) -> formation_dsl::Compiled {
    formation_dsl::compile(name, src).unwrap_or_else(|e| panic!("{name}: {e:?}"))
}

fn run(f: &Formation, s: &SimulationSettings) -> RunStats {
    simulate(f, s, |sample| {
        black_box(sample);
        Ok(())
    })
    .expect("the benchmark formations simulate")
}

fn with_method(s: SimulationSettings, method: Method) -> SimulationSettings {
    SimulationSettings { method, ..s }
}

fn describe(label: &str, n: usize, st: &RunStats, secs: f64) {
    let robot_steps = st.steps.accepted as f64 * n as f64;
    println!(
        "{label}: method {:?}, {} steps ({} rejected), {} rhs, {} jacobians, {} factorisations, {} newton iterations{}; \
         {:.3} ms; {:.3e} robot-steps/s; {:.1} ns per robot-step; {:.1} ns per robot-rhs",
        st.method,
        st.steps.accepted,
        st.steps.rejected,
        st.steps.rhs_evaluations,
        st.implicit.jacobians,
        st.implicit.factorisations,
        st.implicit.newton_iterations,
        match (st.probe, st.switched_at) {
            (Some(p), Some(t)) => format!(
                ", Dormand–Prince until t = {t:.4} ({} steps, {} rhs, counted above), then Radau IIA",
                p.steps.accepted, p.steps.rhs_evaluations
            ),
            (Some(p), None) => format!(", watched {} steps: not stiff", p.steps.accepted),
            _ => String::new(),
        },
        secs * 1e3,
        robot_steps / secs,
        secs * 1e9 / robot_steps,
        secs * 1e9 / (st.steps.rhs_evaluations as f64 * n as f64),
    );
}

/// Median wall time of `reps` runs, with the stats of the last.
fn timed(f: &Formation, s: &SimulationSettings, reps: usize) -> (RunStats, f64) {
    let mut times = Vec::new();
    let mut st = None;
    for _ in 0..reps {
        let t0 = Instant::now();
        st = Some(run(f, s));
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (st.unwrap(), times[times.len() / 2])
}

fn bench_fig4(c: &mut Criterion) {
    if !wanted("fig4_end_to_end/auto") {
        return;
    }
    let fig4 = compile("fig4.formation", FIG4);
    let (st, secs) = timed(fig4.scenario().formation(), fig4.scenario().simulation(), 5);
    describe("fig4 end-to-end (auto, 30 s, 3001 samples)", 3, &st, secs);
    let mut g = c.benchmark_group("fig4_end_to_end");
    g.sample_size(20).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    g.bench_function("auto", |b| b.iter(|| run(fig4.scenario().formation(), fig4.scenario().simulation())));
    g.finish();
}

fn bench_methods(c: &mut Criterion) {
    let mut g = c.benchmark_group("methods");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    let cases: Vec<(String, usize, formation_dsl::Compiled)> = vec![
        ("printed/N=3".into(), 3, compile("fig4.formation", FIG4)),
        ("tuned/N=3".into(), 3, compile("fig4-tuned.formation", FIG4_TUNED)),
        ("printed/N=1000".into(), 1000, compile("printed-1000", &generated(1000, PRINTED))),
        ("tuned/N=1000".into(), 1000, compile("tuned-1000", &generated(1000, TUNED))),
    ];
    for (name, n, c) in &cases {
        for method in [Method::Explicit, Method::Implicit, Method::Auto] {
            if !wanted(&format!("methods/{name}/{method:?}")) {
                continue;
            }
            let s = with_method(*c.scenario().simulation(), method);
            let (st, secs) = timed(c.scenario().formation(), &s, 3);
            describe(&format!("methods {name} {method:?}"), *n, &st, secs);
            g.throughput(Throughput::Elements(st.steps.accepted * *n as u64));
            g.bench_with_input(BenchmarkId::new(name.clone(), format!("{method:?}")), &s, |b, s| {
                b.iter(|| run(c.scenario().formation(), s))
            });
        }
    }
    g.finish();
}

fn bench_scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("scaling_robot_steps");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    for n in [10usize, 100, 1000, 10_000] {
        let selected = |method: Method| wanted(&format!("scaling_robot_steps/{method:?}/{n}"));
        if !selected(Method::Explicit) && !selected(Method::Implicit) {
            continue;
        }
        let comp = compile("generated", &generated(n, PRINTED));
        for method in [Method::Explicit, Method::Implicit] {
            if !selected(method) {
                continue;
            }
            let s = with_method(*comp.scenario().simulation(), method);
            let reps = if n >= 10_000 { 1 } else { 3 };
            let (st, secs) = timed(comp.scenario().formation(), &s, reps);
            describe(&format!("scaling N={n} {method:?}"), n, &st, secs);
            if n < 10_000 {
                g.throughput(Throughput::Elements(st.steps.accepted * n as u64));
                g.bench_with_input(BenchmarkId::new(format!("{method:?}"), n), &s, |b, s| {
                    b.iter(|| run(comp.scenario().formation(), s))
                });
            }
        }
    }
    g.finish();
}

/// The dynamic loop of EtsRo experiment 1 (40 s, 2001 samples): explicit, implicit
/// and auto at the file's tolerances, implicit at rtol 1e-12 (the accuracy of the
/// explicit run), each with its largest state error (`Sample::loop_state`) over the output grid against
/// Dormand–Prince at rtol 1e-12, atol 1e-14.
fn bench_dynamic(c: &mut Criterion) {
    let comp = compile("etsro-experiment1.formation", ETSRO1);
    let sc = comp.scenario();
    let (f, d) = (sc.formation(), sc.dynamics().expect("a dynamic file"));
    let states = |s: &SimulationSettings| {
        let mut out = Vec::new();
        let st = simulate_loop(DynamicLoop::new(f, d), s, |x| {
            out.push(x.loop_state());
            Ok(())
        })
        .expect("experiment 1 simulates");
        (out, st)
    };
    let base = *sc.simulation();
    let reference =
        states(&SimulationSettings { method: Method::Explicit, rtol: 1e-12, atol: 1e-14, ..base }).0;
    let cases = [
        ("explicit", SimulationSettings { method: Method::Explicit, ..base }),
        ("implicit", SimulationSettings { method: Method::Implicit, ..base }),
        ("auto", SimulationSettings { method: Method::Auto, ..base }),
        (
            "implicit-rtol1e-12",
            SimulationSettings { method: Method::Implicit, rtol: 1e-12, atol: 1e-14, ..base },
        ),
    ];
    let mut g = c.benchmark_group("dynamic_etsro1");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    for (name, s) in &cases {
        if !wanted(&format!("dynamic_etsro1/{name}")) {
            continue;
        }
        let (out, _) = states(s);
        let error = out
            .iter()
            .zip(&reference)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        let mut times = Vec::new();
        let mut st = None;
        for _ in 0..5 {
            let t0 = Instant::now();
            st = Some(simulate_loop(DynamicLoop::new(f, d), s, |x| {
                black_box(x);
                Ok(())
            }));
            times.push(t0.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let st = st.unwrap().expect("simulates");
        describe(
            &format!("dynamic etsro-experiment1 {name} (max state error {error:.2e})"),
            3,
            &st,
            times[2],
        );
        g.bench_function(*name, |b| {
            b.iter(|| {
                simulate_loop(DynamicLoop::new(f, d), s, |x| {
                    black_box(x);
                    Ok(())
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_fig4, bench_methods, bench_scaling, bench_dynamic);
criterion_main!(benches);
