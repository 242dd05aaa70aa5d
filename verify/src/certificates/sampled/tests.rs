//! The oracles of certificate S (docs/theory.md section 10).

use nalgebra::DMatrix;

use formation_core::interval::Interval;
use formation_core::Cancel;

use super::dual::{Dual, DualMatrix, VARS};
use super::margins::{max_delay, max_sample_period};
use super::proof::{prove, prove_in, prove_within, BoxProof, Boxes};
use super::{certify, Plant, SampledLoop, SampledRate, SetupError};
use crate::certificates::local_rate::scenario1;

/// F − GK = A(p) of section 8 U (the linearised law closes the loop of U).
#[test]
fn f_minus_gk_is_a_of_u() {
    let lin = scenario1(2.3, 1.7, 0.4);
    let sl = SampledLoop::new(lin, 0.05, 0.0).unwrap();
    for p in sl.grid(3) {
        let (f, g, k) = sl.fgk(p.map(|x| Dual::<0>::constant(Interval::point(x))));
        let gk = g.mul(&k);
        let [v, w, o] = p;
        let a = lin.a_at(&[v * v, v * w, w * w, v * o, w * o, v, w]);
        for i in 0..4 {
            for j in 0..4 {
                let x = f.at(i, j).v.mid() - gk.at(i, j).v.mid();
                assert!((x - a[(i, j)]).abs() <= 1e-12, "({i}, {j}): {x} vs {}", a[(i, j)]);
            }
        }
    }
}

/// M by Van Loan's block exponential, an independent formulation:
/// `exp([[F, G], [0, 0]] r) = [[e^{Fr}, ∫₀^r e^{Fs} ds G], [0, I]]`.
fn van_loan_m(sl: &SampledLoop, p: [f64; 3]) -> DMatrix<f64> {
    let (f, g, k) = sl.fgk(p.map(|x| Dual::<0>::constant(Interval::point(x))));
    let fl = |m: &DualMatrix<0>| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
    let (f, g, k) = (fl(&f), fl(&g), fl(&k));
    let block = |r: f64| {
        let mut a = DMatrix::<f64>::zeros(7, 7);
        a.view_mut((0, 0), (4, 4)).copy_from(&(&f * r));
        a.view_mut((0, 4), (4, 3)).copy_from(&(&g * r));
        a.exp()
    };
    let t = sl.period.0;
    let frac = sl.delay.0 - sl.ell as f64 * t;
    let ea = block(t - frac);
    let eb = block(frac);
    let phi = block(t).view((0, 0), (4, 4)).into_owned();
    let gamma0 = ea.view((0, 4), (4, 3)).into_owned();
    let gamma1 = ea.view((0, 0), (4, 4)) * eb.view((0, 4), (4, 3));
    let d = sl.dim();
    let mut m = DMatrix::<f64>::zeros(d, d);
    let slot = |s: usize| 4 + 3 * s;
    m.view_mut((0, 0), (4, 4)).copy_from(&phi);
    if sl.ell == 0 {
        let z = m.view((0, 0), (4, 4)) - &gamma0 * &k;
        m.view_mut((0, 0), (4, 4)).copy_from(&z);
    } else {
        m.view_mut((0, slot(sl.ell - 1)), (4, 3)).copy_from(&gamma0);
    }
    m.view_mut((0, slot(sl.ell)), (4, 3)).copy_from(&gamma1);
    m.view_mut((4, 0), (3, 4)).copy_from(&(-&k));
    for s in 1..=sl.ell {
        m.view_mut((slot(s), slot(s - 1)), (3, 3)).copy_from(&DMatrix::identity(3, 3));
    }
    m
}

#[test]
fn the_discretisation_matches_van_loan() {
    let lin = scenario1(2.0, 1.0, 0.5);
    for (t, d) in [(0.05, 0.0), (0.05, 0.01), (0.02, 0.05), (0.1, 0.1)] {
        let sl = SampledLoop::new(lin, t, d).unwrap();
        for p in sl.grid(2) {
            let m = sl.m_at(p).unwrap();
            let want = van_loan_m(&sl, p);
            let err = (&m - &want).abs().max();
            assert!(err <= 1e-12, "T {t} D {d} p {p:?}: {err:e}\n{m}\n{want}");
        }
    }
}

/// Kinematic gains (k1, k2, ε_ω) over the tune boxes' range.
fn kinematic_gains() -> impl proptest::strategy::Strategy<Value = (f64, f64, f64)> {
    (0.2..60.0f64, 0.2..60.0f64, 0.05..1.2f64)
}

/// `|a − b| ≤ rel · max(1, max |b|)` entrywise.
fn maps_agree(a: &DMatrix<f64>, b: &DMatrix<f64>, rel: f64) -> bool {
    (a - b).abs().max() <= rel * b.abs().max().max(1.0)
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]
    /// The floating-point one-step map (tune's ranking) agrees with the enclosed one's
    /// midpoints to rounding, with and without delays of up to two periods, and so do
    /// the frozen radii taken from them.
    #[test]
    fn the_float_map_agrees_with_the_enclosed_one(
        (k1, k2, eps) in kinematic_gains(),
        (t, d) in period_and_delay(),
    ) {
        let Ok(sl) = SampledLoop::new(scenario1(k1, k2, eps), t, d) else { return Ok(()) };
        for p in sl.grid(2) {
            let (m, want) = (sl.m_at_float(p), sl.m_at(p));
            let (Some(m), Some(want)) = (m, want) else {
                proptest::prop_assert!(false, "the series did not settle at T {} p {:?}", t, p);
                unreachable!()
            };
            proptest::prop_assert!(maps_agree(&m, &want, 1e-13), "T {} D {} p {:?}\n{}\n{}", t, d, p, m, want);
        }
        let (r, exact) = (sl.frozen_radius_float_on(2).unwrap(), sl.frozen_radius_enclosed_on(2).unwrap());
        proptest::prop_assert!((r.0 - exact.0).abs() <= 1e-9 * exact.0, "{:?} against {:?}", r, exact);
        // The frozen radius from the floating-point window is the enclosed maps' own.
        proptest::prop_assert_eq!(sl.frozen_radius_on(3), sl.frozen_radius_enclosed_on(3));
    }
}

/// The frozen radius on the fine grid (9 points per axis, the cap of S's search) is
/// the enclosed maps' own, value and point, on Fig. 4 tuned at 50 ms.
#[test]
fn the_frozen_radius_is_the_enclosed_maps_own() {
    let sl = fig4_tuned_sampled();
    assert_eq!(sl.frozen_radius(), sl.frozen_radius_enclosed_on(9));
}

/// φ₁ in floating point against its closed form on a diagonal, `(eˣ − 1)/x`, and
/// against the enclosure of [`super::dual::phi1`] on a full matrix; `None` where the
/// enclosure gives up.
#[test]
fn the_float_series_meets_its_closed_form_and_the_enclosure() {
    let x = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-3.0, -0.5, 1e-9, 0.7, 4.0]));
    let phi = super::dual::phi1_float(&x).unwrap();
    for i in 0..5 {
        let v = x[(i, i)];
        let want = if v.abs() < 1e-6 { 1.0 + v / 2.0 } else { v.exp_m1() / v };
        assert!((phi[(i, i)] - want).abs() <= 2e-15 * want.abs(), "{v}: {} vs {want}", phi[(i, i)]);
    }
    let full = DMatrix::from_fn(4, 4, |i, j| ((i * 4 + j) as f64 * 0.37).sin() * 1.5);
    let enclosed = {
        let mut m = DualMatrix::<0>::zeros(4, 4);
        for i in 0..4 {
            for j in 0..4 {
                m.set(i, j, Dual::constant(Interval::point(full[(i, j)])));
            }
        }
        super::dual::phi1(&m).unwrap()
    };
    let phi = super::dual::phi1_float(&full).unwrap();
    for i in 0..4 {
        for j in 0..4 {
            let e = enclosed.at(i, j).v;
            let slack = 1e-15 * (1.0 + e.mid().abs());
            assert!(
                e.lo() - slack <= phi[(i, j)] && phi[(i, j)] <= e.hi() + slack,
                "[{i}][{j}]: {} not in {e}",
                phi[(i, j)]
            );
        }
    }
    // ‖X‖∞ = 200: past the series' largest order, for both.
    let huge = DMatrix::from_diagonal_element(3, 3, 200.0);
    let huge_enclosed = {
        let mut m = DualMatrix::<0>::zeros(3, 3);
        for i in 0..3 {
            m.set(i, i, Dual::constant(Interval::point(200.0)));
        }
        m
    };
    assert!(super::dual::phi1_float(&huge).is_none() && super::dual::phi1(&huge_enclosed).is_none());
}

/// Fig. 4 with the tuned gains (2, 1, 0.5) at T = 50 ms, D = 10 ms (issue 17's
/// kinematic sampled example: frozen spectral radius about 0.9967, α_S ≈ 0.067).
pub(super) fn fig4_tuned_sampled() -> SampledLoop {
    SampledLoop::new(scenario1(2.0, 1.0, 0.5), 0.05, 0.01).unwrap()
}

/// Its certificate, computed once for the tests that use it.
pub(super) fn fig4_tuned_sampled_rate() -> &'static SampledRate {
    static RATE: std::sync::OnceLock<SampledRate> = std::sync::OnceLock::new();
    RATE.get_or_init(|| certify(&fig4_tuned_sampled(), None).unwrap())
}

#[test]
fn the_frozen_radius_of_fig4_tuned_sampled() {
    let (r, p) = fig4_tuned_sampled().frozen_radius().unwrap();
    assert!((r - 0.9967).abs() < 1e-4, "{r}");
    // The slowest p: the smallest v̄ϖ, on the straight part (w̄ = 0).
    assert_eq!(p, [0.1, 0.0, 2.5]);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// The enclosure over a sub-box contains N at points of it, and its partials
    /// contain central differences at the centre (up to their truncation error).
    #[test]
    fn the_enclosures_contain_points_and_derivatives(
        (t, d) in period_and_delay(),
        u in proptest::array::uniform3(0.0..1.0f64),
        w in 1e-3..0.2f64,
    ) {
        let sl = SampledLoop::new(scenario1(2.0, 1.0, 0.5), t, d).unwrap();
        let b: [Interval; 3] = std::array::from_fn(|k| {
            let (lo, hi) = sl.lin.p[k];
            let a = lo + (hi - lo) * u[k] * (1.0 - w);
            Interval::new(a, a + (hi - lo) * w)
        });
        let over = sl.n_matrix(std::array::from_fn(|k| Dual::<VARS>::var(b[k], k)), Interval::point(t)).unwrap();
        let n = sl.dim();
        for corner in 0..8u32 {
            let p: [f64; 3] = std::array::from_fn(|k| if corner >> k & 1 == 1 { b[k].hi() } else { b[k].lo() });
            // Both are enclosures of the same N(p): they must meet (the float n_at is
            // only as close as the point's own series tail).
            let at = sl
                .n_matrix(p.map(|x| Dual::<0>::constant(Interval::point(x))), Interval::point(t))
                .unwrap();
            for i in 0..n {
                for j in 0..n {
                    let (a, e) = (at.at(i, j).v, over.at(i, j).v);
                    proptest::prop_assert!(a.intersect(e).is_some(), "N[{i}][{j}]: {a} vs {e}");
                }
            }
        }
        let c = b.map(|x| x.mid());
        for k in 0..3 {
            let h = 1e-5 * b[k].width().max(1e-3);
            let (mut up, mut dn) = (c, c);
            up[k] += h;
            dn[k] -= h;
            let fd = (sl.n_at(up).unwrap() - sl.n_at(dn).unwrap()) / (2.0 * h);
            for i in 0..n {
                for j in 0..n {
                    let e = over.at(i, j).d[k];
                    let slack = 1e-6 * (1.0 + fd[(i, j)].abs());
                    proptest::prop_assert!(
                        e.lo() - slack <= fd[(i, j)] && fd[(i, j)] <= e.hi() + slack,
                        "∂N[{i}][{j}]/∂p{k}: {} not in {e}", fd[(i, j)]
                    );
                }
            }
        }
    }
}

/// Sample periods and delays, the delay up to two periods (ℓ ≤ 2).
fn period_and_delay() -> impl proptest::strategy::Strategy<Value = (f64, f64)> {
    use proptest::strategy::Strategy;
    (0.005..0.2f64, 0.0..2.0f64).prop_map(|(t, r)| (t, if r < 0.2 { 0.0 } else { r * t }))
}

/// The certificate's meaning, checked with an independent discretisation (Van
/// Loan): with p jumping at random in the box at every sample, every step of the
/// linear loop contracts in the P-norm by ρ.
#[test]
fn random_switching_contracts_by_rho_in_the_p_norm() {
    let sl = fig4_tuned_sampled();
    let r = fig4_tuned_sampled_rate();
    let mut rng = formation_core::random::Xoshiro256::seed_from(17);
    let d = sl.dim();
    let mut zeta = nalgebra::DVector::from_fn(d, |_, _| rng.uniform() - 0.5);
    for _ in 0..400 {
        let p: [f64; 3] = std::array::from_fn(|k| {
            let (lo, hi) = sl.lin.p[k];
            lo + (hi - lo) * rng.uniform()
        });
        let next = van_loan_m(&sl, p) * &zeta;
        let v0 = (zeta.transpose() * &r.p * &zeta)[0];
        let v1 = (next.transpose() * &r.p * &next)[0];
        assert!(v1 <= r.rho * r.rho * v0 * (1.0 + 1e-9), "{v1} > ρ² {v0}");
        zeta = next / v1.sqrt();
    }
}

#[test]
fn nothing_is_proved_beyond_the_frozen_radius() {
    let sl = fig4_tuned_sampled();
    let r = fig4_tuned_sampled_rate();
    let (frozen, _) = r.frozen_radius;
    assert!(r.rho >= frozen, "certified ρ {} below the frozen radius {frozen}", r.rho);
    assert!(r.alpha_s <= 0.067 && r.alpha_s > 0.06, "{r:?}");
    // Any P must fail just below the frozen radius: ρ(M(p)) ≤ ρ is necessary.
    let rho = frozen * (1.0 - 1e-5);
    let c = (rho * rho - 1.0) / sl.period.0;
    assert!(matches!(prove(&sl, &r.p, c, None), BoxProof::Failed(_)));
    // A P that is not a Lyapunov matrix fails too.
    let eye = DMatrix::identity(sl.dim(), sl.dim());
    assert!(matches!(prove(&sl, &eye, 0.5 * c, None), BoxProof::Failed(_)));
    // A set flag stops the proof.
    let cancel = Cancel::new();
    cancel.cancel();
    assert_eq!(prove(&sl, &r.p, 0.5 * c, Some(&cancel)), BoxProof::Cancelled);
}

/// Enclosures kept for later proofs on the same loop change no answer: every proof
/// through one shared set (the rate's c, a failing c, the identity, a small budget,
/// and each again from what the first ones kept) is the proof computed afresh.
#[test]
fn shared_enclosures_change_no_proof() {
    let sl = fig4_tuned_sampled();
    let r = fig4_tuned_sampled_rate();
    let boxes = Boxes::shared(sl);
    let eye = DMatrix::identity(sl.dim(), sl.dim());
    let frozen = r.frozen_radius.0 * (1.0 - 1e-5);
    let failing = (frozen * frozen - 1.0) / sl.period.0;
    let cases = [(&r.p, r.c, 40_000), (&r.p, failing, 40_000), (&eye, 0.5 * r.c, 40_000), (&r.p, r.c, 20)];
    for round in 0..2 {
        for (p, c, budget) in cases {
            let fresh = prove_within(&sl, p, c, budget, None);
            assert_eq!(
                prove_in(&boxes, p, c, budget, None),
                fresh,
                "round {round}, c = {c}, budget {budget}"
            );
        }
    }
    assert!(
        matches!(prove_in(&boxes, &r.p, r.c, 40_000, None), BoxProof::Proved { sub_boxes, .. } if sub_boxes == r.sub_boxes)
    );
}

/// The second thread works out the box below the one examined ahead of its turn; the
/// depth-first order, and so every answer (proved with its count and depth, failed
/// with its box, by the depth limit or the budget), is the serial one.
#[test]
fn working_boxes_out_ahead_changes_no_proof() {
    use formation_core::parallel::with_threads;
    let sl = fig4_tuned_sampled();
    let r = fig4_tuned_sampled_rate();
    let eye = DMatrix::identity(sl.dim(), sl.dim());
    let frozen = r.frozen_radius.0 * (1.0 - 1e-5);
    let failing = (frozen * frozen - 1.0) / sl.period.0;
    let cases = [(&r.p, r.c, 40_000), (&r.p, failing, 40_000), (&eye, 0.5 * r.c, 40_000), (&r.p, r.c, 20)];
    for (p, c, budget) in cases {
        let serial = with_threads(1, || prove_within(&sl, p, c, budget, None));
        match (budget, &serial) {
            (40_000, BoxProof::Proved { .. }) => assert_eq!(c, r.c),
            (_, BoxProof::Failed(_)) => {}
            other => panic!("{other:?}"),
        }
        for threads in [2, 3] {
            let ahead = with_threads(threads, || prove_within(&sl, p, c, budget, None));
            assert_eq!(ahead, serial, "{threads} threads, c = {c}, budget {budget}");
        }
    }
}

/// The ultimate bound's solves run beside the rate's proof: the answer, own Ps and
/// all, is the rate's proof and then the refinement, on one thread or two.
#[test]
fn refining_beside_the_proof_is_refining_after_it() {
    use super::{certify_in, certify_refined_in, refine_ultimate_in};
    use formation_core::parallel::with_threads;
    let sl = fig4_tuned_sampled();
    let boxes = Boxes::shared(sl);
    let mut after = with_threads(1, || certify_in(&boxes, None)).unwrap();
    with_threads(1, || refine_ultimate_in(&boxes, &mut after, None)).unwrap();
    assert_eq!(after.own_ultimate.len(), 4);
    assert!(after.own_ultimate.iter().all(Option::is_some), "{:?}", after.ultimate);
    for threads in [1, 2] {
        let beside = with_threads(threads, || certify_refined_in(&Boxes::shared(sl), None)).unwrap();
        assert_eq!(beside, after, "{threads} threads");
    }
}

#[test]
fn the_setup_refuses_what_it_cannot_decide() {
    let lin = scenario1(2.0, 1.0, 0.5);
    assert_eq!(SampledLoop::new(lin, 0.0, 0.0), Err(SetupError::Range));
    assert_eq!(SampledLoop::new(lin, 0.01, -1.0), Err(SetupError::Range));
    assert!(matches!(SampledLoop::new(lin, 0.01, 0.06), Err(SetupError::DelayTooLong(_))));
    // 0.15 − 3 · 0.05 straddles 0 in floating point.
    let r = SampledLoop::new(lin, 0.05, 0.15);
    assert!(
        matches!(r, Err(SetupError::Undecided)) || r.as_ref().is_ok_and(|s| s.ell == 3 || s.ell == 2),
        "{r:?}"
    );
    // D = T exactly: ℓ = 1, D' = 0.
    let s = SampledLoop::new(lin, 0.05, 0.05).unwrap();
    assert_eq!((s.ell, s.dim()), (1, 10));
    assert_eq!(
        SetupError::Undecided.to_string(),
        "delay / sample_period is within rounding of an integer: ℓ = ⌊D/T⌋ is not decided"
    );
}

/// Section 10's consistency with U, in its direction: with D = 0, α_S(T) tends to
/// the continuous rate as T → 0, and `α_U − tol ≤ α_S(T) ≤ cap + C·T` at
/// T = 1e-2/‖A‖ and 1e-3/‖A‖ (U over the q-box, which contains the p-box's A).
#[test]
fn as_t_shrinks_alpha_s_meets_u() {
    let lin = scenario1(2.0, 1.0, 0.5);
    let u = crate::certificates::local_rate::certify(&lin, false, None).unwrap();
    let centre = lin.p.map(|(lo, hi)| 0.5 * (lo + hi));
    let [v, w, o] = centre;
    let a_norm = lin.a_at(&[v * v, v * w, w * w, v * o, w * o, v, w]).norm();
    for scale in [1e-2, 1e-3] {
        let t = scale / a_norm;
        let sl = SampledLoop::new(lin, t, 0.0).unwrap();
        let now = std::time::Instant::now();
        let r = certify(&sl, None).unwrap();
        eprintln!(
            "T {t:e}: α_S {} α_U {} cap {} ({:?}) boxes {}",
            r.alpha_s,
            u.alpha,
            u.eigenvalue_cap,
            now.elapsed(),
            r.sub_boxes
        );
        assert!(r.alpha_s >= u.alpha - 1e-3, "α_S {} < α_U {}", r.alpha_s, u.alpha);
        assert!(r.alpha_s <= u.eigenvalue_cap + 10.0 * t, "α_S {} > cap {}", r.alpha_s, u.eigenvalue_cap);
    }
}

/// The line case of `tests/verify/line-sampled.formation`: v̄ = 1, w̄ = 0, ϖ ∈ [0.5, 1].
fn line(k1: f64, k2: f64) -> crate::certificates::local_rate::Linearisation {
    let pr = crate::certificates::PathRanges { v: (1.0, 1.0), w: (0.0, 0.0), vw: (0.0, 0.0) };
    crate::certificates::local_rate::Linearisation::new(k1, k2, 1.0, 0.2, &pr, (0.5, 1.0))
}

/// The largest frozen spectral radius over a grid of ϖ, with Van Loan's M.
fn frozen_at(lin: crate::certificates::local_rate::Linearisation, t: f64, d: f64) -> f64 {
    let sl = SampledLoop::new(lin, t, d).unwrap();
    sl.grid(9)
        .into_iter()
        .map(|p| van_loan_m(&sl, p).complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

/// The margins cover their range with contiguous intervals of ρ < 1, and every (T, D)
/// of the range is frozen-stable (a necessary condition checked with Van Loan's M);
/// with gains whose delay margin ends inside the search, D* stays below the first
/// frozen-unstable delay.
#[test]
fn margins_cover_their_range_and_stay_below_the_frozen_boundary() {
    let lin = line(1.0, 1.0);
    let (t, d) = (0.1, 0.05);
    for (m, start) in [
        (max_delay(lin, Plant::Kinematic, t, None, None).unwrap(), 0.0),
        (max_sample_period(lin, Plant::Kinematic, t, d, None, None).unwrap(), t),
    ] {
        assert_eq!(m.start, start);
        assert!(m.value > start, "{m:?}");
        assert_eq!(m.intervals.first().unwrap().lo, start);
        assert_eq!(m.intervals.last().unwrap().hi, m.value);
        assert!(m.intervals.windows(2).all(|w| w[0].hi == w[1].lo));
        assert!(m.intervals.iter().all(|i| i.rho < 1.0));
    }
    let md = max_delay(lin, Plant::Kinematic, t, None, None).unwrap();
    for k in 0..=12 {
        let dk = md.value * k as f64 / 12.0;
        if SampledLoop::new(lin, t, dk).is_ok() {
            assert!(frozen_at(lin, t, dk) < 1.0, "D = {dk}");
        }
    }
    let mt = max_sample_period(lin, Plant::Kinematic, t, d, None, None).unwrap();
    for k in 0..=12 {
        let tk = t + (mt.value - t) * k as f64 / 12.0;
        if SampledLoop::new(lin, tk, d).is_ok() {
            assert!(frozen_at(lin, tk, d) < 1.0, "T = {tk}");
        }
    }
    // High gains: the delay margin ends inside [0, 2T], below the frozen boundary.
    let stiff = line(10.0, 4.0);
    let m = max_delay(stiff, Plant::Kinematic, t, None, None).unwrap();
    let boundary = (0..=400)
        .map(|k| 2.0 * t * k as f64 / 400.0)
        .find(|&dk| SampledLoop::new(stiff, t, dk).is_ok_and(|_| frozen_at(stiff, t, dk) >= 1.0));
    let boundary = boundary.expect("the stiff loop has a frozen-unstable delay below 2T");
    assert!(m.value < boundary, "D* {} ≥ the frozen boundary {boundary}", m.value);
    assert!(m.stopped.starts_with("not proved") || m.stopped.starts_with("the budget"), "{m:?}");
    // Seeded with the P proved at D = 0 (as `verify --margins` seeds the walk with the
    // file's), the walk may get further, never past the boundary.
    let at_zero = certify(&SampledLoop::new(stiff, t, 0.0).unwrap(), None).unwrap();
    let seeded = max_delay(stiff, Plant::Kinematic, t, Some((at_zero.p.clone(), at_zero.c)), None).unwrap();
    assert!(!seeded.intervals.is_empty() && seeded.value < boundary, "{seeded:?} vs {boundary}");
}

/// `∫₀^T e^{Fs} ds G[:, 0..2]` by Van Loan's block exponential: the step a constant
/// unit actuation error adds to z.
fn van_loan_disturbance(sl: &SampledLoop, p: [f64; 3]) -> DMatrix<f64> {
    let (f, g, _) = sl.fgk(p.map(|x| Dual::<0>::constant(Interval::point(x))));
    let fl = |m: &DualMatrix<0>| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
    let t = sl.period.0;
    let mut a = DMatrix::<f64>::zeros(7, 7);
    a.view_mut((0, 0), (4, 4)).copy_from(&(fl(&f) * t));
    a.view_mut((0, 4), (4, 3)).copy_from(&(fl(&g) * t));
    a.exp().view((0, 4), (4, 2)).into_owned()
}

/// The ultimate bound per unit disturbance holds against an adversary: p jumping at
/// random in the box, and at every sample the unit actuation error that pushes ζ
/// outward in the P-norm most (Van Loan's discretisation, independent of the
/// enclosures). It is no looser than the P-norm argument needs: without its factor
/// 1/(1 − ρ) the adversary's run would exceed it.
#[test]
fn the_ultimate_bound_holds_against_the_worst_held_disturbance() {
    let sl = fig4_tuned_sampled();
    let r = fig4_tuned_sampled_rate();
    let bound = r.ultimate.clone().expect("the enclosures settle on fig4-tuned-sampled");
    assert_eq!(bound.len(), 4);
    let seen = adversary_peaks(&sl, &r.p, 29);
    for j in 0..4 {
        assert!(seen[j] <= bound[j], "z_{j}: {} > {}", seen[j], bound[j]);
    }
    let gap = 1.0 - r.rho;
    assert!((0..4).any(|j| seen[j] > gap * bound[j]), "{seen:?} vs {bound:?} (1 − ρ = {gap:e})");
}

/// The largest |z_j| after a transient of the adversary that jumps p at random in the
/// box and at every sample adds the unit actuation error pushing ζ outward in the
/// P-norm most (Van Loan's discretisation, independent of the enclosures).
pub(super) fn adversary_peaks(sl: &SampledLoop, p_norm: &DMatrix<f64>, seed: u64) -> [f64; 4] {
    let mut rng = formation_core::random::Xoshiro256::seed_from(seed);
    let d = sl.dim();
    let mut zeta = nalgebra::DVector::<f64>::zeros(d);
    let mut seen = [0.0f64; 4];
    for step in 0..6000 {
        let p: [f64; 3] = std::array::from_fn(|k| {
            let (lo, hi) = sl.lin.p[k];
            lo + (hi - lo) * rng.uniform()
        });
        let next = van_loan_m(sl, p) * &zeta;
        let gd = van_loan_disturbance(sl, p);
        // d maximising ‖Mζ + (Γ_d d, 0)‖_P over |d| = 1, to first order: along Γ_dᵀ P_z· Mζ.
        let push = gd.transpose() * (p_norm.view((0, 0), (4, d)) * &next);
        let dir = if push.norm() > 0.0 {
            push.normalize()
        } else {
            nalgebra::DVector::from_element(2, 0.5f64.sqrt())
        };
        let mut z = next;
        let kick = &gd * dir;
        for i in 0..4 {
            z[i] += kick[i];
        }
        zeta = z;
        if step > 3000 {
            for (s, x) in seen.iter_mut().zip(zeta.iter()) {
                *s = s.max(x.abs());
            }
        }
    }
    seen
}

/// Refutation by a complex pair: the stiff line loop just beyond its first
/// frozen-unstable delay loses stability by an oscillation; Krawczyk's test on the real
/// form encloses the pair, whose float value (Van Loan's M, independent) lies inside
/// the enclosure, and |λ| > 1. Below the boundary nothing is refuted.
#[test]
fn an_oscillatory_instability_is_refuted_by_an_enclosed_complex_pair() {
    let stiff = line(10.0, 4.0);
    let t = 0.1;
    let grid: Vec<f64> = (0..=400).map(|k| 2.0 * t * k as f64 / 400.0).collect();
    let boundary = grid
        .iter()
        .copied()
        .find(|&dk| SampledLoop::new(stiff, t, dk).is_ok_and(|_| frozen_at(stiff, t, dk) >= 1.0))
        .expect("the stiff loop has a frozen-unstable delay below 2T");
    let d = boundary + 0.01 * t;
    let sl = SampledLoop::new(stiff, t, d).unwrap();
    // The worst p of the grid, and its dominant eigenvalue (Van Loan).
    let (p, lambda) = sl
        .grid(9)
        .into_iter()
        .map(|p| {
            let ev = van_loan_m(&sl, p).complex_eigenvalues();
            let top = ev.iter().copied().max_by(|a, b| a.norm().total_cmp(&b.norm())).unwrap();
            (p, top)
        })
        .max_by(|a, b| a.1.norm().total_cmp(&b.1.norm()))
        .unwrap();
    assert!(lambda.norm() > 1.0 && lambda.im.abs() > 1e-3, "not an oscillation: {lambda}");
    let e = super::refute::unstable_eigenvalue(&sl, p).expect("the pair is enclosed");
    let (re, im) = (e.lambda, e.lambda_im.expect("a complex pair"));
    // Van Loan's float exponential carries its own rounding (about 1e-15).
    let near = |(lo, hi): (f64, f64), x: f64| lo - 1e-12 <= x && x <= hi + 1e-12;
    assert!(near(re, lambda.re), "{re:?} ∌ {}", lambda.re);
    assert!(near(im, lambda.im.abs()), "{im:?} ∌ {}", lambda.im.abs());
    assert!(e.modulus > 1.0 && e.modulus <= lambda.norm() + 1e-12, "{} vs {}", e.modulus, lambda.norm());
    let below = SampledLoop::new(stiff, t, 0.5 * boundary).unwrap();
    assert_eq!(super::refute::unstable_eigenvalue(&below, p), None);
}

proptest::proptest! {
    // 3 cases in `cargo test` (each proof takes seconds); `FORMATION_S_CASES=n` for a
    // longer attack.
    #![proptest_config(proptest::prelude::ProptestConfig {
        cases: std::env::var("FORMATION_S_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3),
        ..Default::default()
    })]

    /// Whatever S proves on a random kinematic loop (gains, T, D with ℓ ≤ 1), the
    /// definition confirms: at random p of the box, Van Loan's M satisfies
    /// `MᵀPM ⪯ ρ²P` (largest generalised eigenvalue). An attack on the proof's
    /// enclosures and on its basis-changed positive-definiteness test.
    #[test]
    fn what_s_proves_on_random_loops_holds_at_random_p(
        k1 in 0.3..3.0f64, k2 in 0.3..3.0f64, eps in 0.05..0.6f64,
        t in 0.01..0.2f64, r in 0.0..1.5f64, seed in 0u64..1000,
    ) {
        let d = if r < 0.2 { 0.0 } else { r * t };
        let Ok(sl) = SampledLoop::new(scenario1(k1, k2, eps), t, d) else { return Ok(()) };
        let Ok(rate) = certify(&sl, None) else { return Ok(()) };
        if std::env::var_os("FORMATION_S_CASES").is_some() {
            eprintln!("proved: k = ({k1:.3}, {k2:.3}, {eps:.3}), T = {t:.4}, D = {d:.4}, ρ = {}", rate.rho);
        }
        let li = rate.p.clone().cholesky().unwrap().l().try_inverse().unwrap();
        let mut rng = formation_core::random::Xoshiro256::seed_from(seed);
        for _ in 0..200 {
            let p: [f64; 3] = std::array::from_fn(|k| {
                let (lo, hi) = sl.lin.p[k];
                lo + (hi - lo) * rng.uniform()
            });
            let m = van_loan_m(&sl, p);
            let g = &li * m.transpose() * &rate.p * &m * li.transpose();
            let worst = ((&g + g.transpose()) * 0.5).symmetric_eigen().eigenvalues.max();
            proptest::prop_assert!(worst <= rate.rho * rate.rho * (1.0 + 1e-9), "at {p:?}: {worst} > ρ² = {}", rate.rho * rate.rho);
        }
    }
}
