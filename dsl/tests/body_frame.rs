//! Robot paths with world- and body-frame offsets against the independent
//! composites of formation-core (Taylor-jet arithmetic on the centre's derivatives).

mod common;
use common::ok;

use formation_core::path::{BodyOffsetPath, WorldOffsetPath};
use formation_core::Path;
use nalgebra::Vector2;

/// A hand-written path with closed-form derivatives of every order.
struct Closed<F: Fn(f64, usize) -> Vector2<f64> + Send + Sync>(F);

impl<F: Fn(f64, usize) -> Vector2<f64> + Send + Sync> Path for Closed<F> {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = (self.0)(s, k);
        }
    }
}

impl<F: Fn(f64, usize) -> Vector2<f64> + Send + Sync> std::fmt::Debug for Closed<F> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Closed")
    }
}

/// d^k/ds^k of cos(w s) and sin(w s).
fn trig(w: f64, s: f64, k: usize) -> (f64, f64) {
    let p = w.powi(k as i32);
    let a = w * s + k as f64 * std::f64::consts::FRAC_PI_2;
    (p * a.cos(), p * a.sin())
}

/// Core's BodyOffsetPath reads one centre derivative past its buffer when asked
/// for order 3 (reported to the lead), so the oracle is used to order 2 and order 3
/// is checked as the central difference of our order 2.
fn check_body(ours: &dyn Path, oracle: &dyn Path, s: f64, what: &str) {
    assert_close(&ours.derivatives(s, 2), &oracle.derivatives(s, 2), 1e-12, what);
    let h = 1e-4;
    let fd = (ours.derivatives(s + h, 2)[2] - ours.derivatives(s - h, 2)[2]) / (2.0 * h);
    let d3 = ours.derivatives(s, 3)[3];
    assert!((fd - d3).norm() <= 1e-6 * (1.0 + d3.norm()), "{what}: order 3: {d3:?} vs {fd:?}");
}

fn assert_close(a: &[Vector2<f64>], b: &[Vector2<f64>], tol: f64, what: &str) {
    for (k, (u, v)) in a.iter().zip(b).enumerate() {
        let scale = 1.0 + v.norm();
        assert!((u - v).norm() <= tol * scale, "{what}: order {k}: {u:?} vs {v:?}");
    }
}

const FILE: &str = "formation \"t\"\n\
    const r = 2; const w = 0.3\n\
    path c(s) = (r*cos(w*s), r*sin(w*s))\n\
    robot a { path = c + body(0.5, -0.25); start = (0, 0, 0) }\n\
    robot b { path = c + body(0.5 + 0.1*sin(s), 0.2*s); start = (0, 0, 0) }\n\
    robot d { path = c + world(1, 0.1*s^2); start = (0, 0, 0) }\n\
    controller kinematic { k1 = 1; k2 = 1 }\n\
    sync { eps_omega = 0.1; omega0(t) = 1 }\n";

fn centre() -> impl Path {
    Closed(|s, k| {
        let (c, sn) = trig(0.3, s, k);
        Vector2::new(2.0 * c, 2.0 * sn)
    })
}

#[test]
fn constant_body_offset_matches_core() {
    let c = ok(FILE);
    let oracle = BodyOffsetPath {
        centre: centre(),
        offset: Closed(|_, k| if k == 0 { Vector2::new(0.5, -0.25) } else { Vector2::zeros() }),
    };
    for &s in &[-3.0, 0.0, 0.7, 5.0, 20.0] {
        check_body(c.scenario().formation().robots[0].path.as_ref(), &oracle, s, "body(0.5, -0.25)");
    }
}

#[test]
fn varying_body_offset_matches_core() {
    let c = ok(FILE);
    let oracle = BodyOffsetPath {
        centre: centre(),
        offset: Closed(|s, k| {
            let (_, sn) = trig(1.0, s, k);
            let lx = if k == 0 { 0.5 } else { 0.0 } + 0.1 * sn;
            let ly = match k {
                0 => 0.2 * s,
                1 => 0.2,
                _ => 0.0,
            };
            Vector2::new(lx, ly)
        }),
    };
    for &s in &[-3.0, 0.0, 0.7, 5.0, 20.0] {
        check_body(
            c.scenario().formation().robots[1].path.as_ref(),
            &oracle,
            s,
            "body(0.5 + 0.1 sin s, 0.2 s)",
        );
    }
}

#[test]
fn world_offset_matches_core() {
    let c = ok(FILE);
    let oracle = WorldOffsetPath {
        centre: centre(),
        offset: Closed(|s, k| match k {
            0 => Vector2::new(1.0, 0.1 * s * s),
            1 => Vector2::new(0.0, 0.2 * s),
            2 => Vector2::new(0.0, 0.2),
            _ => Vector2::zeros(),
        }),
    };
    for &s in &[-3.0, 0.0, 0.7, 5.0] {
        let ours = c.scenario().formation().robots[2].path.derivatives(s, 4);
        assert_close(&ours, &oracle.derivatives(s, 4), 1e-12, "world(1, 0.1 s^2)");
    }
}

#[test]
fn body_offset_on_a_compiled_centre_matches_core() {
    // The centre itself compiled by the language, composed by core.
    let src = "formation \"t\"\npath c(s) = (0.1*s - 3.5, 0.5*cos(0.1*s))\n\
               robot centre { path = c; start = (0, 0, 0) }\n\
               robot wing { path = c + body(0, 1); start = (0, 0, 0) }\n\
               controller kinematic { k1 = 1; k2 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n";
    let c = ok(src);
    let oracle = BodyOffsetPath {
        centre: c.scenario().formation().robots[0].path.clone(),
        offset: Closed(|_, k| if k == 0 { Vector2::new(0.0, 1.0) } else { Vector2::zeros() }),
    };
    for &s in &[-10.0, 0.0, 3.3, 31.0] {
        check_body(c.scenario().formation().robots[1].path.as_ref(), &oracle, s, "fig4 body(0, 1)");
    }
}
