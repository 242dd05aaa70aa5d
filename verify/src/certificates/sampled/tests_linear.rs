//! The discretisation of section 10 against a direct simulation of the linear loop
//! with `simulate`'s semantics: the state is measured at `t_k − D`, the input
//! `u_k = −K z(t_k − D)` is held on `[t_k, t_{k+1})`, and `ż = F z + G u` is
//! integrated by classical Runge–Kutta in small steps between the switching and
//! measuring instants. After k samples the simulated `(z(t_k − D), u_{k−1}, …,
//! u_{k−ℓ−1})` must be `M^k ζ₀`.

use nalgebra::{DMatrix, DVector};

use formation_core::interval::Interval;

use super::dual::Dual;
use super::tests_dynamic::ETSRO;
use super::{Plant, SampledLoop};
use crate::certificates::local_rate::scenario1;

/// `z` advanced by `ż = F z + G u` over `dt` (u constant), RK4 in `steps` steps.
fn rk4(f: &DMatrix<f64>, g: &DMatrix<f64>, u: &DVector<f64>, z: DVector<f64>, dt: f64) -> DVector<f64> {
    let steps = 400;
    let h = dt / steps as f64;
    let gu = g * u;
    let rate = |z: &DVector<f64>| f * z + &gu;
    (0..steps).fold(z, |z, _| {
        let k1 = rate(&z);
        let k2 = rate(&(&z + &k1 * (h / 2.0)));
        let k3 = rate(&(&z + &k2 * (h / 2.0)));
        let k4 = rate(&(&z + &k3 * h));
        z + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
    })
}

/// Runs `samples` periods from ζ₀ and returns the simulated ζ at the end.
fn simulate(sl: &SampledLoop, p: [f64; 3], zeta0: &DVector<f64>, samples: usize) -> DVector<f64> {
    let (f, g, k) = sl.fgk(p.map(|x| Dual::<0>::constant(Interval::point(x))));
    let fl = |m: &super::dual::DualMatrix<0>| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
    let (f, g, k) = (fl(&f), fl(&g), fl(&k));
    let (t, d, ell) = (sl.period.0, sl.delay.0, sl.ell);
    let nx = sl.plant.states();
    // u_j for j = −1, …, −ℓ−1 from ζ₀; later ones computed from the measurements.
    let mut inputs: std::collections::BTreeMap<i64, DVector<f64>> =
        (0..=ell).map(|s| (-(s as i64) - 1, zeta0.rows(nx + 3 * s, 3).into_owned())).collect();
    let mut z: DVector<f64> = zeta0.rows(0, nx).into_owned();
    // From t = −D: events at the measuring instants jT − D and the switches jT.
    let mut now = -d;
    let mut measured = vec![z.clone()];
    inputs.insert(0, -&k * &z);
    for j in 1..=samples as i64 {
        let target = j as f64 * t - d;
        // Switches in (now, target]: the input of the interval holding each piece.
        let mut cuts: Vec<f64> =
            ((-(ell as i64) - 2)..=j).map(|m| m as f64 * t).filter(|&c| c > now && c < target).collect();
        cuts.push(target);
        for c in cuts {
            // The period holding the piece: the one of its midpoint.
            let held = (0.5 * (now + c) / t).floor() as i64;
            let u = inputs.get(&held).expect("the input of that period is known").clone();
            z = rk4(&f, &g, &u, z, c - now);
            now = c;
        }
        measured.push(z.clone());
        inputs.insert(j, -&k * &z);
    }
    let last = samples as i64;
    let mut zeta = DVector::zeros(sl.dim());
    zeta.rows_mut(0, nx).copy_from(&measured[samples]);
    for s in 0..=ell {
        zeta.rows_mut(nx + 3 * s, 3).copy_from(&inputs[&(last - 1 - s as i64)]);
    }
    zeta
}

fn check(sl: &SampledLoop, p: [f64; 3], samples: usize) {
    let m = sl.m_at(p).unwrap();
    let d = sl.dim();
    let zeta0 = DVector::from_fn(d, |i, _| ((i * 7 + 3) % 11) as f64 / 11.0 - 0.45);
    let want = (0..samples).fold(zeta0.clone(), |z, _| &m * z);
    let got = simulate(sl, p, &zeta0, samples);
    let scale = want.amax().max(got.amax());
    assert!(
        (&got - &want).amax() <= 1e-9 * scale,
        "T = {}, D = {}, ℓ = {}: {got} vs {want}",
        sl.period.0,
        sl.delay.0,
        sl.ell
    );
}

#[test]
fn the_kinematic_discretisation_matches_a_direct_simulation() {
    for (t, d) in [(0.05, 0.0), (0.05, 0.01), (0.05, 0.06), (0.02, 0.05), (0.1, 0.1)] {
        let sl = SampledLoop::new(scenario1(2.0, 1.0, 0.5), t, d).unwrap();
        for p in sl.grid(2) {
            check(&sl, p, 6);
        }
    }
}

#[test]
fn the_dynamic_discretisation_matches_a_direct_simulation() {
    let model = super::tests_dynamic::model(ETSRO, [25.0, 35.0], [1e-4, -6e-4], 1.5, 0.8);
    for (t, d) in [(0.005, 0.0), (0.005, 0.001), (0.005, 0.0065)] {
        let sl = SampledLoop::new(scenario1(0.04, 2.0, 1.0), t, d).unwrap().with_plant(Plant::Dynamic(model));
        for p in sl.grid(2) {
            check(&sl, p, 6);
        }
    }
}
