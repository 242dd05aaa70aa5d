//! Issue 6, group 3: verify. Lyapunov-identity checks per second (one core): states
//! drawn from the seeded generator in batches, the vector field evaluated, V̇ by the
//! chain rule through V (14) against the right-hand side of (19) — the inner loop of
//! claim `eq19.lyapunov` — and the whole claims `eq19.lyapunov` and
//! `assumption1.regular` (the interval bound of Assumption 1) on the Fig. 4 file.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use formation_core::closed_loop::ClosedLoop;
use formation_verify::cases::{Case, Domain, Scratch};
use formation_verify::lyapunov::lyapunov_rate;
use formation_verify::sampling::Xoshiro256;
use formation_verify::{verify, VerifyOptions};

const FIG4: &str = include_str!("../examples/fig4.formation");
const BATCH: u64 = 10_000;

fn bench_verify(c: &mut Criterion) {
    let compiled = formation_dsl::compile("fig4.formation", FIG4).expect("fig4 compiles");
    let f = compiled.scenario().formation();
    let domain = Domain::new((0.0, compiled.scenario().simulation().t_end), compiled.scenario().s_range());
    let mut g = c.benchmark_group("verify");
    g.throughput(Throughput::Elements(BATCH));
    g.bench_function("lyapunov_identity_states", |b| {
        let mut lp = ClosedLoop::new(f);
        let mut case = Case::zeros(f.robots.len());
        let mut sc = Scratch::new(f.robots.len());
        let mut batch = 0u64;
        b.iter(|| {
            let mut rng = Xoshiro256::stream(0, 19, batch);
            batch += 1;
            let mut worst: f64 = 0.0;
            for _ in 0..BATCH {
                case.draw(&mut rng, &domain);
                sc.fill(f, &case);
                if lp.rhs_with_path_derivatives(case.t, &sc.y, &sc.derivs, &mut sc.dy).is_ok() {
                    worst = worst.max(lyapunov_rate(f, &sc).residual());
                }
            }
            assert!(worst < 1e-9, "(19) residual {worst}");
            black_box(worst)
        })
    });
    g.finish();

    for (id, samples) in [("eq19.lyapunov", 100_000u64), ("assumption1.regular", 1)] {
        // One group per claim: a throughput in states only means something for eq19.
        let mut g = c.benchmark_group(format!("verify_claim_{id}"));
        g.sample_size(10).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_secs(1));
        let opts = VerifyOptions {
            file: "fig4.formation".into(),
            samples: Some(samples),
            seed: Some(0),
            only: Some(vec![id.into()]),
            margins: false,
        };
        let report = verify(compiled.scenario(), &opts).expect("verify runs");
        println!("{id}: {:?}", report.claims.iter().map(|c| format!("{:?}", c.status)).collect::<Vec<_>>());
        if samples > 1 {
            g.throughput(Throughput::Elements(samples));
        }
        g.bench_function(id, |b| b.iter(|| verify(compiled.scenario(), &opts).expect("verify runs")));
        g.finish();
    }
}

criterion_group!(benches, bench_verify);
criterion_main!(benches);
