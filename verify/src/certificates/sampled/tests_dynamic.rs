//! The oracles of the dynamic S (docs/theory.md section 10): the closed loop of the
//! linearisation, finite differences of the implemented vector field, and the
//! refutation's enclosed eigenvalue.

use approx::assert_relative_eq;
use nalgebra::{DMatrix, Vector2};
use proptest::prelude::*;

use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::interval::Interval;
use formation_core::quantities::{PathQuantities, PathRates};

use super::dual::{Dual, DualMatrix};
use super::dynamic::DynamicModel;
use super::refute::unstable_eigenvalue;
use super::{Plant, SampledLoop};
use crate::cert_inputs::PathRanges;
use crate::certificates::local_rate::Linearisation;

/// EtsRo's Θ = (m_c a, M̄11, M̄22, D̄11, D̄12, D̄22) (docs/theory.md section 4).
pub(super) const ETSRO: [f64; 6] = [0.046, 9.86, 0.090_52, 62.5, 0.0, 0.625];

fn lin(k1: f64, k2: f64) -> Linearisation {
    let pr = PathRanges { v: (0.1, 0.1), w: (-0.01, 0.01), vw: (-0.001, 0.001) };
    Linearisation::new(k1, k2, 1.0, 0.1, &pr, (0.75, 1.5))
}

pub(super) fn model(theta: [f64; 6], k1: [f64; 2], primes: [f64; 2], omega0: f64, ramp: f64) -> DynamicModel {
    let pt = |x: f64| (x, x);
    DynamicModel {
        theta: theta.map(pt),
        k1: [[k1[0], 0.0], [0.0, k1[1]]],
        v_prime: pt(primes[0]),
        w_prime: pt(primes[1]),
        omega0: pt(omega0),
        omega0_prime: (0.0, 0.0),
        ramp: pt(ramp),
        kappa2: 1.0,
    }
}

fn point(p: [f64; 3]) -> [Dual; 3] {
    p.map(|x| Dual::constant(Interval::point(x)))
}

fn floats(m: &DualMatrix) -> DMatrix<f64> {
    DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid())
}

/// `F_d − G_d K_d` at a point, in floating point.
fn closed_loop(sl: &SampledLoop, p: [f64; 3]) -> DMatrix<f64> {
    let (f, g, k) = sl.fgk(point(p));
    floats(&f) - floats(&g) * floats(&k)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// (32)–(34) linearised: `F_d − G_d K_d = [[A, G_ν], [−M̄⁻¹S, −M̄⁻¹(D̄ + K1)]]`
    /// with A = F − GK of the kinematic loop, for any p, model, gains, v̄′, ω̄′.
    #[test]
    fn the_dynamic_linearisation_closes_to_the_continuous_loop(
        v in 0.05f64..2.0, w in -1.0f64..1.0, varpi in 0.2f64..5.0,
        scale in proptest::array::uniform6(0.3f64..3.0), d12 in -0.5f64..0.5,
        k1 in proptest::array::uniform2(1.0f64..50.0), primes in proptest::array::uniform2(-0.5f64..0.5),
        gains in proptest::array::uniform2(0.1f64..3.0),
    ) {
        let mut theta: [f64; 6] = std::array::from_fn(|j| ETSRO[j] * scale[j]);
        theta[4] = d12;
        let m = model(theta, k1, primes, 1.5, 0.8);
        let kin = SampledLoop::new(lin(gains[0], gains[1]), 0.005, 0.0).unwrap();
        let dynamic = kin.with_plant(Plant::Dynamic(m));
        let got = closed_loop(&dynamic, [v, w, varpi]);
        let (f, g, k) = kin.fgk(point([v, w, varpi]));
        let a = floats(&f) - floats(&g) * floats(&k);
        let g = floats(&g);
        let mut want = DMatrix::<f64>::zeros(6, 6);
        want.view_mut((0, 0), (4, 4)).copy_from(&a);
        want.view_mut((0, 4), (4, 2)).copy_from(&g.view((0, 0), (4, 2)));
        let (m11, m22) = (theta[1], theta[2]);
        want[(4, 0)] = -1.0 / m11;
        want[(5, 2)] = -1.0 / m22;
        let dk = [[theta[3] + k1[0], theta[4]], [theta[4], theta[5] + k1[1]]];
        for i in 0..2 {
            for j in 0..2 {
                want[(4 + i, 4 + j)] = -dk[i][j] / [m11, m22][i];
            }
        }
        let scale = want.amax();
        for (x, y) in got.iter().zip(want.iter()) {
            prop_assert!((x - y).abs() <= 1e-12 * scale, "{got} vs {want}");
        }
    }
}

/// One EtsRo robot on a sinusoid (v̄′, ω̄′ ≠ 0) during the ramp (ϖ̇ ≠ 0), with larger
/// kinematic gains than the paper's so that every block of F_d − G_d K_d is exercised.
const ONE_ROBOT: &str = r#"formation "fd"
path c(s) = (0.1*s - 4.5, 0.3*sin(0.06*s))
robot r1 { path = c; start = (-4.5, 0.2, 0) }
controller dynamic {
  k1 = 1.3; k2 = 2; gamma = 1
  K1 = diag(25, 35)
  model = etsro
  adapt { gain = diag(0.5, 100, 1, 500, 5, 5); true_within = relative(0.5); layer = (0.005, 0.5, 0.005, 3, 0.05, 0.03); initial = nominal }
}
sync { eps_omega = 0.1; omega0(t) = 1.5; kappa1 = 0.5; kappa2 = 1; kappa3 = 0.5; weights = identity; s_start = 0 }
simulate { t_end = 10 }
"#;

/// The identity of section 10 against the implemented field: at a nominal state
/// (sᵢ = s₀, on the path, ν = α, Θ̂ = Θ), states from small (z, ν_e) offsets by the
/// inverse error map; the implemented rates mapped back through (8) and
/// `ν̇_e = ν̇ − α̇`; central differences in the 6 error coordinates against
/// `F_d − G_d K_d` at p = (v̄, ω̄, ϖ) with the path's v̄′, ω̄′ and ϖ̇ there.
#[test]
fn the_dynamic_linearisation_matches_finite_differences_of_the_implemented_field() {
    let compiled = formation_dsl::compile("fd.formation", ONE_ROBOT).expect("compiles");
    let scenario = compiled.scenario();
    let formation = scenario.formation();
    let dynamics = scenario.dynamics().expect("dynamic");
    let mut lp = DynamicLoop::new(formation, dynamics);
    let robot = &formation.robots[0];
    let (t, s0) = (0.7, 30.0);
    let mut d = [Vector2::zeros(); 4];
    robot.path.eval_into(s0, &mut d);
    let q = PathQuantities::from_derivatives(&d);
    let rates = PathRates::from_derivatives(&d);
    let sync = &formation.sync;
    let ramp = sync.ramp(t);
    let varpi = 1.5 * ramp;
    let theta = dynamics[0].plant.theta();
    // The six error rates at offsets e = (x_e, y_e, θ_e, σ, v_e, ω_e).
    let mut rates_at = |e: [f64; 6]| -> [f64; 6] {
        // The errors are relative to the robot's own path point ξ(sᵢ), sᵢ = s₀ + σ.
        let mut d = [Vector2::zeros(); 4];
        robot.path.eval_into(s0 + e[3], &mut d);
        let q = PathQuantities::from_derivatives(&d);
        let th = q.theta_d + e[2];
        let (sn, cs) = th.sin_cos();
        let mut y = vec![0.0; DYNAMIC_ROBOT_STATES + 1];
        y[0] = q.position.x + cs * e[0] - sn * e[1];
        y[1] = q.position.y + sn * e[0] + cs * e[1];
        y[2] = th;
        y[3] = s0 + e[3];
        y[6..12].copy_from_slice(theta.as_slice());
        y[DYNAMIC_ROBOT_STATES] = s0;
        // α does not depend on ν: evaluate once for it, then set ν = α + ν_e.
        lp.evaluate(t, &y).unwrap();
        let alpha = lp.robots()[0].kinematic.command;
        y[4] = alpha.v + e[4];
        y[5] = alpha.omega + e[5];
        lp.evaluate(t, &y).unwrap();
        let ev = &lp.robots()[0];
        let nu_e_dot = ev.nu_dot - ev.alpha_dot;
        let [xd, yd, td] = ev.error_rates;
        [xd, yd, td, ev.kinematic.s_dot - lp.shared().s0_dot, nu_e_dot.x, nu_e_dot.y]
    };
    let h = 1e-6;
    let mut fd = DMatrix::<f64>::zeros(6, 6);
    for j in 0..6 {
        let mut up = [0.0; 6];
        let mut down = [0.0; 6];
        up[j] = h;
        down[j] = -h;
        let (a, b) = (rates_at(up), rates_at(down));
        for i in 0..6 {
            fd[(i, j)] = (a[i] - b[i]) / (2.0 * h);
        }
    }
    let g = robot.gains;
    let dm = &dynamics[0];
    let m = DynamicModel {
        theta: std::array::from_fn(|j| (theta[j], theta[j])),
        k1: [[dm.k1[(0, 0)], dm.k1[(0, 1)]], [dm.k1[(1, 0)], dm.k1[(1, 1)]]],
        v_prime: (rates.v_bar_prime, rates.v_bar_prime),
        w_prime: (rates.omega_bar_prime, rates.omega_bar_prime),
        omega0: (1.5, 1.5),
        omega0_prime: (0.0, 0.0),
        ramp: (ramp, ramp),
        kappa2: sync.kappa2,
    };
    let pr = PathRanges { v: (q.v_bar, q.v_bar), w: (q.omega_bar, q.omega_bar), vw: (0.0, 0.0) };
    let l = Linearisation::new(g.k1, g.k2, g.gamma, sync.eps_omega, &pr, (varpi, varpi));
    let sl = SampledLoop::new(l, 0.005, 0.0).unwrap().with_plant(Plant::Dynamic(m));
    let want = closed_loop(&sl, [q.v_bar, q.omega_bar, varpi]);
    assert!(rates.v_bar_prime.abs() > 1e-6 && rates.omega_bar_prime.abs() > 1e-6, "a curved point");
    let scale = want.amax();
    for i in 0..6 {
        for j in 0..6 {
            assert!(
                (fd[(i, j)] - want[(i, j)]).abs() <= 1e-6 * scale,
                "entry ({i}, {j}): finite differences {} vs F_d − G_d K_d {}\n{fd}{want}",
                fd[(i, j)],
                want[(i, j)]
            );
        }
    }
}

/// The refutation's eigenvalue: with M̄22 and D̄22 at half the EtsRo values the torque
/// loop at T = 5 ms is unstable already at D = 0 (docs/theory.md section 10); the
/// enclosure is proved, has |λ| > 1 and contains the floating-point eigenvalue. With
/// the nominal model there is nothing to refute.
#[test]
fn an_unstable_frozen_loop_is_refuted_by_an_enclosed_eigenvalue() {
    let p = [0.1, 0.0, 1.5];
    let at = |theta: [f64; 6], d: f64| {
        SampledLoop::new(lin(0.04, 2.0), 0.005, d).unwrap().with_plant(Plant::Dynamic(model(
            theta,
            [25.0, 35.0],
            [0.0, 0.0],
            1.5,
            1.0,
        )))
    };
    let mut low = ETSRO;
    low[2] *= 0.5;
    low[5] *= 0.5;
    let sl = at(low, 0.0);
    let e = unstable_eigenvalue(&sl, p).expect("refuted");
    assert!(e.lambda.0 <= e.lambda.1 && e.lambda.1 < -1.0, "{e:?}");
    assert!(e.lambda.1 - e.lambda.0 < 1e-9);
    let m = sl.m_at(p).unwrap();
    let nearest = m
        .complex_eigenvalues()
        .iter()
        .map(|c| c.re)
        .min_by(|a, b| (a - e.lambda.0).abs().total_cmp(&(b - e.lambda.0).abs()))
        .unwrap();
    assert_relative_eq!(nearest, 0.5 * (e.lambda.0 + e.lambda.1), max_relative = 1e-9);
    assert_eq!(unstable_eigenvalue(&at(ETSRO, 0.001), p), None);
}

/// A delay interval of the dynamic loop (the paper's K1 on EtsRo at 200 Hz) around
/// the file's delay is proved with the P certified there, and what it proves holds: at
/// random p of the box and D of the interval, the float one-step map satisfies
/// `MᵀPM ⪯ ρ²P` (largest generalised eigenvalue, from the definition of M there).
#[test]
fn a_dynamic_delay_interval_is_proved_and_every_map_in_it_contracts() {
    let (period, delay) = (0.005, 0.001);
    let (file, rate) = etsro_sampled_rate(period, delay);
    let plant = file.plant;
    let (lo, hi) = (delay - period / 64.0, delay + period / 64.0);
    let sl = SampledLoop::over_delays(file.lin, plant, period, (lo, hi), 0);
    let (p, _, rho) =
        super::margins::prove_interval(&sl, Some(&(rate.p, rate.c)), None).unwrap().expect("proved");
    assert!(rho < 1.0, "{rho}");
    let li = p.clone().cholesky().unwrap().l().try_inverse().unwrap();
    let mut rng = formation_core::random::Xoshiro256::seed_from(5);
    let mut worst = 0.0f64;
    for k in 0..60 {
        // The ends of the interval first, then random delays.
        let d = match k {
            0 => lo,
            1 => hi,
            _ => lo + (hi - lo) * rng.uniform(),
        };
        let at = SampledLoop::over_delays(sl.lin, plant, period, (d, d), 0);
        let q: [f64; 3] = std::array::from_fn(|j| {
            let (a, b) = sl.lin.p[j];
            a + (b - a) * rng.uniform()
        });
        let m = at.m_at(q).unwrap();
        let g = &li * m.transpose() * &p * &m * li.transpose();
        let g = (&g + g.transpose()) * 0.5;
        worst = worst.max(g.symmetric_eigen().eigenvalues.max());
    }
    assert!(worst <= rho * rho * (1.0 + 1e-9), "{worst} > ρ² = {}", rho * rho);
}

/// `examples/etsro-sampled.formation`'s loop (its first robot; the three share it):
/// the p-box and the model's ranges as `cert.sampled` builds them from the file.
fn etsro_sampled() -> (Linearisation, Plant) {
    let pr = PathRanges {
        v: (0.09999999999999994, 0.10160708636704438),
        w: (-0.010800000000000032, 0.010800000000000032),
        vw: (-0.0010800000000000028, 0.0010800000000000028),
    };
    let lin = Linearisation::new(0.04, 2.0, 1.0, 0.1, &pr, (0.75, 1.5));
    let mut m = model(ETSRO, [25.0, 35.0], [0.0, 0.0], 1.5, 1.0);
    m.theta[5] = (0.6250000000000001, 0.6250000000000001);
    m.v_prime = (-9.65069590356657e-5, 9.650694674090387e-5);
    m.w_prime = (-0.0006277211298998073, 0.000627720572921339);
    m.ramp = (0.5, 1.0);
    (lin, Plant::Dynamic(m))
}

/// The dynamic loop's floating-point one-step map (tune's ranking) agrees with the
/// enclosed one's midpoints to rounding: EtsRo's loop at 200 Hz, with and without a
/// delay, and at a slower rate with a delay over a period.
#[test]
fn the_dynamic_float_map_agrees_with_the_enclosed_one() {
    let (lin, plant) = etsro_sampled();
    for (t, d) in [(0.005, 0.001), (0.005, 0.0), (0.02, 0.03)] {
        let sl = SampledLoop::new(lin, t, d).unwrap().with_plant(plant);
        for p in sl.grid(3) {
            let (m, want) = (sl.m_at_float(p).unwrap(), sl.m_at(p).unwrap());
            let err = (&m - &want).abs().max();
            assert!(err <= 1e-13 * want.abs().max().max(1.0), "T {t} D {d} p {p:?}: {err:e}");
        }
        let (r, exact) = (sl.frozen_radius_float_on(2).unwrap(), sl.frozen_radius_enclosed_on(2).unwrap());
        assert!((r.0 - exact.0).abs() <= 1e-9 * exact.0, "{r:?} against {exact:?}");
        assert_eq!(sl.frozen_radius_on(5), sl.frozen_radius_enclosed_on(5), "T {t} D {d}");
    }
}

/// The robust block's screen from floating-point maps gives the enclosed maps'
/// verdict: on a `true_within` box wide enough to hold an unstable frozen loop (as
/// examples/etsro-sampled.formation's) the same largest radius, Θ and p, the witness
/// the refutation starts from; on a narrow one, where every frozen loop is stable, a
/// radius below 1 within rounding of theirs.
#[test]
fn the_fast_robust_screen_is_the_enclosed_maps_screen() {
    let (lin, plant) = etsro_sampled();
    let Plant::Dynamic(nominal) = plant else { unreachable!() };
    let sl = SampledLoop::new(lin, 0.005, 0.001).unwrap();
    let mut radii = Vec::new();
    for relative in [0.5, 0.02] {
        let mut m = nominal;
        m.theta = ETSRO.map(|x| {
            let (a, b) = (x * (1.0 - relative), x * (1.0 + relative));
            (a.min(b), a.max(b))
        });
        let exact = super::refute::frozen_screen(&sl, &m, false).expect("maps found");
        let fast = super::refute::frozen_screen(&sl, &m, true).expect("maps found");
        if exact.0 >= 1.0 {
            assert_eq!(fast, exact, "relative {relative}");
        } else {
            assert!(
                fast.0 < 1.0 && (fast.0 - exact.0).abs() <= 1e-12,
                "relative {relative}: {fast:?} {exact:?}"
            );
        }
        radii.push(exact.0);
    }
    assert!(radii[0] >= 1.0 && radii[1] < 1.0, "{radii:?}");
}

/// That loop at (T, D) and its certificate S.
fn etsro_sampled_rate(period: f64, delay: f64) -> (SampledLoop, super::SampledRate) {
    let (lin, plant) = etsro_sampled();
    let file = SampledLoop::new(lin, period, delay).unwrap().with_plant(plant);
    let rate = super::certify(&file, None).expect("proved at the file's delay");
    (file, rate)
}

/// The delay margin of EtsRo at 200 Hz, as `--margins` finds it (seeded with the P
/// proved at the file's delay): its intervals cover [0, D*] contiguously with ρ < 1,
/// and D* lies below the first delay at which a frozen map of the box is unstable
/// (float M at the box's grid, D scanned upward) and below the simulated sweep's first
/// failing delay, 3 ms (`examples/etsro-sampled.formation`'s header).
#[test]
fn etsro_delay_margin_lies_below_the_frozen_and_the_simulated_boundaries() {
    let (period, delay) = (0.005, 0.001);
    let (file, rate) = etsro_sampled_rate(period, delay);
    let (lin, plant) = (file.lin, file.plant);
    let m = super::margins::max_delay(lin, plant, period, Some((rate.p, rate.c)), None).unwrap();
    assert!(m.value > delay && m.value < 0.003, "{m:?}");
    let mut at = 0.0;
    for i in &m.intervals {
        assert!(i.lo == at && i.hi > i.lo && i.rho < 1.0, "{m:?}");
        at = i.hi;
    }
    assert_eq!(at, m.value);
    // The first frozen-unstable delay, on a grid of D of step T/200.
    let unstable = (1..=400)
        .map(|k| k as f64 * period / 200.0)
        .find(|&d| {
            let sl = SampledLoop::over_delays(lin, plant, period, (d, d), (d / period).floor() as usize);
            sl.frozen_radius_on(3).is_some_and(|(r, _)| r >= 1.0)
        })
        .expect("the loop goes unstable within 2 periods of delay");
    assert!(m.value < unstable, "D* = {} ≥ the first frozen-unstable delay {unstable}", m.value);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The proof's enclosure of the dynamic N over a sub-box, with partials in the five
    /// coordinates that move (v̄, w̄, ϖ, v̄′, ω̄′; the file's own T is a point, as in the
    /// branch and bound): it meets N at the corners (summed without the split of
    /// φ₁(FT)), and its partials contain central differences at the centre.
    #[test]
    fn the_dynamic_enclosure_with_partials_contains_points_and_derivatives(
        u in proptest::array::uniform5(0.0f64..1.0),
        w in 1e-3f64..0.3,
        ratio in prop_oneof![Just(0.0), 0.05f64..0.95, 1.05f64..1.9],
        k1 in proptest::array::uniform2(5.0f64..40.0),
    ) {
        let t = 0.005;
        let mut m = model(ETSRO, k1, [0.0, 0.0], 1.5, 0.8);
        m.v_prime = (-0.02, 0.03);
        m.w_prime = (-0.4, 0.2);
        let pr = PathRanges { v: (0.08, 0.12), w: (-0.01, 0.01), vw: (-0.001, 0.001) };
        let lin = Linearisation::new(0.04, 2.0, 1.0, 0.1, &pr, (0.75, 1.5));
        let sl = SampledLoop::new(lin, t, ratio * t).unwrap().with_plant(Plant::Dynamic(m));
        let whole = sl.whole_box();
        let live = [0usize, 1, 2, 4, 5];
        let mut b = whole;
        for (slot, &k) in live.iter().enumerate() {
            let (lo, hi) = (whole[k].lo(), whole[k].hi());
            let a = lo + (hi - lo) * u[slot] * (1.0 - w);
            b[k] = Interval::new(a, a + (hi - lo) * w);
        }
        let mut duals = b.map(Dual::<5>::constant);
        for (slot, &k) in live.iter().enumerate() {
            duals[k] = Dual::var(b[k], slot);
        }
        let over = sl.n_matrix_of(duals).unwrap();
        let at = |q: [f64; 6]| sl.n_matrix_of(q.map(|x| Dual::<0>::constant(Interval::point(x)))).unwrap();
        let n = sl.dim();
        for corner in 0..32u32 {
            let mut q = b.map(|x| x.mid());
            for (slot, &k) in live.iter().enumerate() {
                q[k] = if corner >> slot & 1 == 1 { b[k].hi() } else { b[k].lo() };
            }
            let e = at(q);
            for i in 0..n {
                for j in 0..n {
                    let (a, o) = (e.at(i, j).v, over.at(i, j).v);
                    prop_assert!(a.intersect(o).is_some(), "N[{i}][{j}] at corner {corner}: {a} vs {o}");
                }
            }
        }
        let c = b.map(|x| x.mid());
        for (slot, &k) in live.iter().enumerate() {
            let h = 1e-4 * b[k].width();
            let (mut up, mut dn) = (c, c);
            up[k] += h;
            dn[k] -= h;
            let (eu, ed) = (at(up), at(dn));
            for i in 0..n {
                for j in 0..n {
                    let fd = (eu.at(i, j).v.mid() - ed.at(i, j).v.mid()) / (2.0 * h);
                    let d = over.at(i, j).d[slot];
                    let slack = 1e-6 * (1.0 + fd.abs());
                    prop_assert!(
                        d.lo() - slack <= fd && fd <= d.hi() + slack,
                        "∂N[{i}][{j}]/∂q{k}: {fd} not in {d}"
                    );
                }
            }
        }
    }
}
