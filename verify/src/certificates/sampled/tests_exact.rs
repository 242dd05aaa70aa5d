//! The exact sampled LMIs ([`super::exact`]) and the ultimate bound with a P per
//! component ([`super::refine_ultimate`]), against closed forms, the SDD search and
//! an adversary.

use nalgebra::DMatrix;
use proptest::prelude::*;

use super::exact::SampleLmis;
use super::proof::{prove, BoxProof};
use super::search::{Sample, Target};
use super::tests::{adversary_peaks, fig4_tuned_sampled, fig4_tuned_sampled_rate};
use super::{refine_ultimate, ultimate};

/// A Schur-stable M with spectral radius about `radius`: a random matrix scaled.
fn strategy_schur(n: usize) -> impl Strategy<Value = (DMatrix<f64>, f64)> {
    (proptest::collection::vec(-1.0..1.0f64, n * n), 0.3..0.98f64).prop_filter_map(
        "a matrix with a nonzero spectral radius",
        move |(entries, radius)| {
            let m = DMatrix::from_row_slice(n, n, &entries);
            let r = spectral_radius(&m);
            (r > 1e-3).then(|| (m * (radius / r), radius))
        },
    )
}

fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..Default::default() })]

    /// One sample: the best rate any P shows is `−ln ρ(M)/T` (a P with
    /// `MᵀPM ⪯ r²P` exists for every r > ρ(M), none for r < ρ(M)). The exact search
    /// reaches it to its precision and never passes it.
    #[test]
    fn one_sample_reaches_the_spectral_radius(
        (m, radius) in strategy_schur(4),
        t in 0.01..0.5f64,
    ) {
        let n = (&m - DMatrix::identity(4, 4)) / t;
        let samples = [Sample { n, t }];
        let lmis = SampleLmis::new(&samples).unwrap();
        let want = -radius.ln() / t;
        let cap = 2.0 * want;
        let start = DMatrix::identity(4, 4);
        // The identity may show no rate at all: then the search starts from zero.
        let (alpha, p) = lmis.largest_rate(cap, &start).expect("a rate");
        prop_assert!(alpha <= want * (1.0 + 1e-9), "{alpha} > {want}");
        prop_assert!(alpha >= want * (1.0 - 1e-2), "{alpha} ≪ {want}");
        // What P shows is checked independently: MᵀPM ⪯ e^{−2αT}P.
        let q = &p * (-2.0 * alpha * t).exp() - m.transpose() * &p * &m;
        prop_assert!(q.symmetric_eigenvalues().min() >= -1e-9 * p.norm());
    }
}

/// The exact LMIs admit every P the SDD inner approximation admits: on
/// fig4-tuned-sampled their largest rate at the samples is at least the SDD
/// search's, and at most the frozen cap.
#[test]
fn the_exact_search_beats_the_sdd_one() {
    let sl = fig4_tuned_sampled();
    let samples = sl.samples(3).unwrap();
    let start = sl.steins(&samples).into_iter().next().unwrap();
    let (frozen, _) = sl.frozen_radius().unwrap();
    let cap = -frozen.ln() / sl.period.0;
    let lmis = SampleLmis::new(&samples).unwrap();
    let (exact, p) = lmis.largest_rate(cap, &start).unwrap();
    let sdd = sl.sdd_search(&start, &samples, Target::Best { cap }, None).unwrap().unwrap();
    let sdd = lmis.shown(&sdd);
    assert!(exact >= sdd, "exact {exact} < SDD {sdd}");
    assert!(exact <= cap * (1.0 + 1e-9), "{exact} above the cap {cap}");
    assert_eq!(exact, lmis.shown(&p).min(cap));
}

/// Every component's own P is proved at its ρ, gives the bound it claims, and no
/// component is looser than the rate's P makes it.
#[test]
fn each_refined_component_is_proved_by_its_own_p() {
    let sl = fig4_tuned_sampled();
    let rate = fig4_tuned_sampled_rate();
    let mut refined = rate.clone();
    refine_ultimate(&sl, &mut refined, None).unwrap();
    let (before, after) = (rate.ultimate.clone().unwrap(), refined.ultimate.clone().unwrap());
    assert_eq!(refined.own_ultimate.len(), 4);
    assert!(refined.own_ultimate.iter().any(Option::is_some), "no component improved");
    for (k, own) in refined.own_ultimate.iter().enumerate() {
        assert!(after[k] <= before[k], "component {k}: {} > {}", after[k], before[k]);
        let Some(own) = own else {
            assert_eq!(after[k], before[k]);
            continue;
        };
        assert_eq!(after[k], own.bound);
        // The claimed ρ is proved with its own P (the c it implies, rounded up: weaker).
        let c = (own.rho * own.rho - 1.0) / sl.period.0;
        assert!(matches!(prove(&sl, &own.p, c, None), BoxProof::Proved { .. }), "component {k}");
        let again = ultimate::per_unit_disturbance(&sl, &own.p, own.rho).unwrap();
        assert_eq!(again[k], own.bound);
    }
    // The rate itself is untouched.
    assert_eq!((refined.rho, refined.alpha_s, &refined.p), (rate.rho, rate.alpha_s, &rate.p));
}

/// The refined bound holds against the adversary of the rate's bound.
#[test]
fn the_refined_bound_holds_against_the_worst_held_disturbance() {
    let sl = fig4_tuned_sampled();
    let mut refined = fig4_tuned_sampled_rate().clone();
    refine_ultimate(&sl, &mut refined, None).unwrap();
    let bound = refined.ultimate.clone().unwrap();
    for (k, own) in refined.own_ultimate.iter().enumerate() {
        // Pushed outward in the norm of the P that proves component k.
        let p = own.as_ref().map_or(&refined.p, |o| &o.p);
        let seen = adversary_peaks(&sl, p, 31 + k as u64);
        assert!(seen[k] <= bound[k], "z_{k}: {} > {}", seen[k], bound[k]);
    }
}
