//! Issue 16: the certificates users wait for, each as one whole claim through
//! `verify --only` (the JSON of the bench's first run is printed, so a bench that
//! stopped proving shows): U (`cert.local_rate`) on Fig. 4 and on diamond-circle (three
//! distinct robot loops), the branch-and-bound claims `formation.sanity`,
//! `cert.bounds` and `assumption1.regular` on narrowing-gap, S (`cert.sampled`) on the
//! kinematic and the dynamic sampled examples, and `tune` on Fig. 4 and on the
//! dynamic sampled file (its inner loop: the ranking and the S proofs).
//!
//! `cargo bench --bench certificates` (dev profile numbers are in docs/performance.md;
//! the bench builds in release).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use formation_verify::{tune, verify, Status, VerifyOptions};

fn compiled(name: &str) -> formation_dsl::Compiled {
    let path = format!("{}/examples/{name}.formation", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    formation_dsl::compile(&format!("{name}.formation"), &text).unwrap_or_else(|e| panic!("{name}: {e:?}"))
}

fn bench_certificates(c: &mut Criterion) {
    let claims = [
        ("fig4", "cert.local_rate"),
        ("diamond-circle", "cert.local_rate"),
        ("narrowing-gap", "formation.sanity"),
        ("narrowing-gap", "cert.bounds"),
        ("narrowing-gap", "assumption1.regular"),
        ("fig4-tuned-sampled", "cert.sampled"),
        ("etsro-sampled", "cert.sampled"),
    ];
    for (file, id) in claims {
        let compiled = compiled(file);
        let opts = VerifyOptions {
            file: format!("{file}.formation"),
            samples: Some(200),
            seed: Some(0),
            only: Some(vec![id.into()]),
            margins: false,
        };
        let report = verify(compiled.scenario(), &opts).expect("verify runs");
        let claim = report.claims.iter().find(|r| r.id == id).expect("the claim ran");
        println!("{file} {id}: {:?}", claim.status);
        assert!(matches!(claim.status, Status::Proved | Status::Held), "{file} {id}: {:?}", claim.status);
        let mut g = c.benchmark_group(format!("certificate_{id}"));
        g.sample_size(10).measurement_time(Duration::from_secs(10)).warm_up_time(Duration::from_secs(1));
        g.bench_function(file, |b| b.iter(|| verify(compiled.scenario(), &opts).expect("verify runs")));
        g.finish();
    }
    for file in ["fig4", "etsro-sampled"] {
        let compiled = compiled(file);
        let mut g = c.benchmark_group("tune");
        g.sample_size(10).measurement_time(Duration::from_secs(30)).warm_up_time(Duration::from_secs(1));
        g.bench_function(file, |b| b.iter(|| tune(compiled.scenario()).expect("tune runs")));
        g.finish();
    }
}

criterion_group!(benches, bench_certificates);
criterion_main!(benches);
