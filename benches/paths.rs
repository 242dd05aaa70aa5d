//! Issue 6, group 1: path evaluation, value and derivatives to order 3, through the
//! compiled DSL (`formation_dsl::compile`, then `CompiledPath::eval_into` with 4
//! outputs) next to the same computation written by hand with closed-form
//! derivatives — the floor. Goal: compiled within 1.5× of hand-written.
//!
//! Issue 16: the interval enclosures `verify` evaluates on boxes of s, to order 3, of
//! diamond-circle's four robots (offsets of one centre path), one robot at a time
//! and as their family (`formation_dsl::PathFamily`, one joint code).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use formation_core::Path;
use nalgebra::Vector2;

/// Evaluations per benchmark iteration (s sweeps a range, so no value is constant-folded).
const BATCH: usize = 1000;

fn s_values() -> Vec<f64> {
    (0..BATCH).map(|k| 2.0 + 0.15 * k as f64).collect()
}

/// Fig. 4 centre ξ₀(s) = (0.1 s − 3.5, 0.5 cos(0.1 s)), orders 0..=3 (docs/theory.md section 6).
#[inline]
fn fig4_centre(s: f64, out: &mut [Vector2<f64>; 4]) {
    let (sn, cs) = (0.1 * s).sin_cos();
    out[0] = Vector2::new(0.1 * s - 3.5, 0.5 * cs);
    out[1] = Vector2::new(0.1, -0.05 * sn);
    out[2] = Vector2::new(0.0, -0.005 * cs);
    out[3] = Vector2::new(0.0, 0.0005 * sn);
}

/// Body-frame offset l = (0, 1) on the Fig. 4 centre (section 1):
/// ξ = ξ₀ + R(θ₀) l = ξ₀ + (−y₀', x₀') r, r = (x₀'² + y₀'²)^(−1/2), x₀' = 0.1,
/// with u = y₀' and the closed-form derivatives of r by the chain rule:
/// r' = −u u' r³, r'' = −(u'² + u u'') r³ + 3 u² u'² r⁵,
/// r''' = −(3 u' u'' + u u''') r³ − 3 (u'² + u u'') r² r' + 6 (u u'³ + u² u' u'') r⁵ + 15 u² u'² r⁴ r'.
#[inline]
fn fig4_body(s: f64, out: &mut [Vector2<f64>; 4]) {
    fig4_centre(s, out);
    let (sn, cs) = (0.1 * s).sin_cos();
    let (u, u1, u2, u3) = (-0.05 * sn, -0.005 * cs, 0.0005 * sn, 0.00005 * cs);
    let r = (0.01 + u * u).sqrt().recip();
    let (r2, r3) = (r * r, r * r * r);
    let r5 = r3 * r2;
    let r4 = r2 * r2;
    let d1 = -u * u1 * r3;
    let a = u1 * u1 + u * u2;
    let d2 = -a * r3 + 3.0 * u * u * u1 * u1 * r5;
    let d3 = -(3.0 * u1 * u2 + u * u3) * r3 - 3.0 * a * r2 * d1
        + 6.0 * (u * u1 * u1 * u1 + u * u * u1 * u2) * r5
        + 15.0 * u * u * u1 * u1 * r4 * d1;
    let rr = [r, d1, d2, d3];
    let uu = [u, u1, u2, u3];
    // Leibniz: (u r)^(k) = Σ C(k, j) u^(j) r^(k−j).
    const C: [[f64; 4]; 4] =
        [[1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [1.0, 2.0, 1.0, 0.0], [1.0, 3.0, 3.0, 1.0]];
    for k in 0..4 {
        let mut ur = 0.0;
        for j in 0..=k {
            ur += C[k][j] * uu[j] * rr[k - j];
        }
        out[k] += Vector2::new(-ur, 0.1 * rr[k]);
    }
}

/// Lemniscate of Gerono, ξ(s) = (2 cos(w s), sin(2 w s)) with w = 0.1.
#[inline]
fn lemniscate(s: f64, out: &mut [Vector2<f64>; 4]) {
    let w = 0.1;
    let (sn, cs) = (w * s).sin_cos();
    let (s2, c2) = (2.0 * w * s).sin_cos();
    let (w2, w3) = (w * w, w * w * w);
    out[0] = Vector2::new(2.0 * cs, s2);
    out[1] = Vector2::new(-2.0 * w * sn, 2.0 * w * c2);
    out[2] = Vector2::new(-2.0 * w2 * cs, -4.0 * w2 * s2);
    out[3] = Vector2::new(2.0 * w3 * sn, -8.0 * w3 * c2);
}

/// A hand-written path: orders 0..=3 at s.
type HandPath = fn(f64, &mut [Vector2<f64>; 4]);

const SOURCE: &str = r#"
formation "paths"
const amp = 0.5
path center(s) = (0.1*s - 3.5, amp*cos(0.1*s))
path lem(s) = (2*cos(0.1*s), sin(0.2*s))
robot centre { path = center + world(0, 0); start = (-4, 2, 0.8) }
robot body   { path = center + body(0, 1);  start = (-3.5, -1, 0.8) }
robot lemni  { path = lem;                  start = (2, 0, 1.5) }
controller kinematic { k1 = 2; k2 = 1 }
sync { eps_omega = 0.5; omega0(t) = 5; s_start = 2 }
"#;

fn bench_paths(c: &mut Criterion) {
    let compiled = formation_dsl::compile("paths.formation", SOURCE).expect("the bench source compiles");
    let paths: Vec<_> = compiled.scenario().formation().robots.iter().map(|r| r.path.clone()).collect();
    let hand: [(&str, HandPath); 3] =
        [("fig4_centre", fig4_centre), ("body_offset", fig4_body), ("lemniscate", lemniscate)];
    let ss = s_values();
    // The floor is only a floor if it computes the same thing.
    for ((name, f), p) in hand.iter().zip(&paths) {
        for &s in ss.iter().step_by(97) {
            let mut a = [Vector2::zeros(); 4];
            let mut b = [Vector2::zeros(); 4];
            f(s, &mut a);
            p.eval_into(s, &mut b);
            for k in 0..4 {
                assert!(
                    (a[k] - b[k]).norm() < 1e-12 * (1.0 + a[k].norm()),
                    "{name} order {k} at s = {s}: {a:?} vs {b:?}"
                );
            }
        }
    }
    let mut group = c.benchmark_group("path_eval_order3");
    group.throughput(Throughput::Elements(BATCH as u64));
    for ((name, f), p) in hand.iter().zip(&paths) {
        group.bench_function(format!("{name}/hand"), |b| {
            let mut out = [Vector2::zeros(); 4];
            b.iter(|| {
                let mut acc = 0.0;
                for &s in &ss {
                    f(black_box(s), &mut out);
                    acc += out[3].y + out[0].x;
                }
                acc
            })
        });
        group.bench_function(format!("{name}/compiled"), |b| {
            let mut out = [Vector2::zeros(); 4];
            b.iter(|| {
                let mut acc = 0.0;
                for &s in &ss {
                    p.eval_into(black_box(s), &mut out);
                    acc += out[3].y + out[0].x;
                }
                acc
            })
        });
    }
    group.finish();
}

/// Boxes of s, `BATCH` of them, of widths a branch and bound meets.
fn s_boxes() -> Vec<formation_core::interval::Interval> {
    (0..BATCH)
        .map(|k| {
            let lo = 0.125 * k as f64;
            formation_core::interval::Interval::new(lo, lo + 0.5f64.powi(1 + (k % 12) as i32))
        })
        .collect()
}

fn bench_enclosures(c: &mut Criterion) {
    use formation_core::enclosure::Smoothness;
    use formation_core::interval::Interval;
    let path = format!("{}/examples/diamond-circle.formation", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let compiled = formation_dsl::compile("diamond-circle.formation", &text).expect("the example compiles");
    let robots = &compiled.scenario().formation().robots;
    let enclosures: Vec<_> =
        robots.iter().map(|r| r.path.enclosure().expect("compiled paths are enclosed")).collect();
    let (family, _) = enclosures[0].family().expect("the four robots are one family");
    let n = family.members();
    assert_eq!(n, robots.len());
    let boxes = s_boxes();
    // The family's entries are the robots' own (the property test's claim, on these boxes).
    let mut all = vec![[Interval::ZERO; 2]; 4 * n];
    let mut flags = vec![Smoothness::Smooth; n];
    for &s in boxes.iter().step_by(37) {
        family.eval_interval_all(s, 4, &mut all, &mut flags);
        for (k, e) in enclosures.iter().enumerate() {
            let mut own = [[Interval::ZERO; 2]; 4];
            assert_eq!(e.eval_interval(s, &mut own), flags[k]);
            assert_eq!(format!("{own:?}"), format!("{:?}", &all[4 * k..4 * k + 4]));
        }
    }
    let mut group = c.benchmark_group("path_interval_order3");
    group.throughput(Throughput::Elements((BATCH * n) as u64));
    group.bench_function("diamond_circle/one_robot_at_a_time", |b| {
        let mut out = [[Interval::ZERO; 2]; 4];
        b.iter(|| {
            let mut acc = 0.0;
            for &s in &boxes {
                for e in &enclosures {
                    let _ = e.eval_interval(black_box(s), &mut out);
                    acc += out[3][1].hi() + out[0][0].lo();
                }
            }
            acc
        })
    });
    group.bench_function("diamond_circle/family", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &s in &boxes {
                family.eval_interval_all(black_box(s), 4, &mut all, &mut flags);
                acc += all[4 * n - 1][1].hi() + all[0][0].lo();
            }
            acc
        })
    });
    group.finish();
}

criterion_group!(benches, bench_paths, bench_enclosures);
criterion_main!(benches);
