//! Certificate S (docs/theory.md section 10) for the kinematic loop: the linearised
//! sampled-data loop near the formation, with the inputs `u = (δv, δω, δṡᵢ)` computed
//! from the state measured at `t_k − D` and held on `[t_k, t_k+1)`, is exponentially
//! stable with one Lyapunov matrix P for every transition the p-box allows.
//!
//! Per robot, `ż = F(p) z + G(p) u`, `u = −K(p) z`, `p = (v̄, w̄, ϖ)`. With
//! `D = ℓT + D'`, `0 ≤ D' < T`, and `z_k = z(t_k − D)`:
//!
//! ```text
//! z_{k+1} = Φ z_k + Γ₀ u_{k−ℓ} + Γ₁ u_{k−ℓ−1},     u_k = −K z_k,
//! Φ = e^{FT},  Γ₀ = ∫₀^{T−D'} e^{Fr} dr G,  Γ₁ = e^{F(T−D')} ∫₀^{D'} e^{Fr} dr G,
//! ```
//!
//! so `ζ_k = (z_k, u_{k−1}, …, u_{k−ℓ−1})` (dimension `4 + 3(ℓ + 1)`) obeys
//! `ζ_{k+1} = M(p) ζ_k`. The model holds p constant within a sample and lets it jump
//! anywhere in the box between samples (the limit the claim states).
//!
//! Conditioning: `N = (M − I)/T` is built from `φ₁(X) = Σ X^j/(j+1)!` (never as
//! `M − I`), and `MᵀPM ⪯ ρ²P` is checked as
//! `Q = cP − (NᵀP + PN) − T NᵀPN ⪰ 0`, `c = (ρ² − 1)/T`.
//!
//! Modules: [`dual`] (interval forward-mode derivatives and φ₁), [`model`] (F, G, K,
//! N), [`search`] (a candidate P, floating point), [`proof`] (the branch and bound
//! that proves it), [`margins`] (the delay and period margins), [`ultimate`] (the
//! ultimate bound per unit disturbance), [`refute`] (an enclosed unstable eigenvalue).

mod dual;
pub(crate) mod dynamic;
mod exact;
pub(crate) mod inputs;
pub(crate) mod margins;
pub(crate) mod model;
pub(crate) mod proof;
pub(crate) mod refute;
mod search;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_dynamic;
#[cfg(test)]
mod tests_exact;
#[cfg(test)]
mod tests_linear;
#[cfg(test)]
mod tests_series;
pub(crate) mod ultimate;

use nalgebra::DMatrix;

use formation_core::interval::Interval;
use formation_core::parallel::{join, parallel_map, thread_count};
use formation_core::Cancel;

pub(crate) use model::{Plant, SampledLoop, SetupError};
pub(crate) use proof::Boxes;
use proof::{prove_in, BoxProof, FailedBox, MAX_BOXES};
use search::{UltimateSearch, UltimateSolve};

/// A certified sampled rate for one robot.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SampledRate {
    /// Certified `ρ` (an upper bound): `MᵀPM ⪯ ρ²P` for every transition.
    pub rho: f64,
    /// `α_S = −ln ρ / T` (a lower bound).
    pub alpha_s: f64,
    /// The P that proves it (λmin(P) = 1 in floating point).
    pub p: DMatrix<f64>,
    /// The contraction `c = (ρ² − 1)/T` proved with P.
    pub c: f64,
    /// The ultimate bound per unit actuation error on each coordinate of z
    /// ([`ultimate::per_unit_disturbance`]), if its enclosures succeed.
    pub ultimate: Option<Vec<f64>>,
    /// Sub-boxes of the proof.
    pub sub_boxes: usize,
    /// Deepest bisection.
    pub depth: u32,
    /// The frozen spectral radius over a grid of the p-box (floating point) and its p.
    pub frozen_radius: (f64, [f64; 3]),
    /// A candidate, not certified: `α_S` P shows at the grid points in floats.
    pub candidate_alpha_s: f64,
    /// Per coordinate of z, the P of its own that proves `ultimate` there
    /// ([`refine_ultimate`]); empty until refined, `None` where P's bound stands.
    pub own_ultimate: Vec<Option<OwnBound>>,
}

/// Why S gave no rate for a robot.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum SampledFailure {
    /// T, D outside what S handles.
    Setup(SetupError),
    /// The frozen loop is not Schur stable at a p of the box (floating point: evidence).
    FrozenUnstable {
        /// The largest |λ| found.
        radius: f64,
        /// Where.
        p: [f64; 3],
    },
    /// No P found, or the proof failed on a sub-box.
    NotProved {
        /// What failed.
        reason: String,
        /// The failing sub-box, if the branch and bound ran.
        failed: Option<Box<FailedBox>>,
    },
    /// The caller's flag stopped the work.
    Cancelled,
}

impl std::fmt::Display for SampledFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampledFailure::Setup(e) => write!(f, "{e}"),
            SampledFailure::FrozenUnstable { radius, p } => write!(
                f,
                "the frozen sampled loop has spectral radius {radius:.6} ≥ 1 at (v̄, w̄, ϖ) = ({:.6}, {:.6}, {:.6}) (floating point)",
                p[0], p[1], p[2]
            ),
            SampledFailure::NotProved { reason, failed } => {
                f.write_str(reason)?;
                if let Some(b) = failed {
                    write!(
                        f,
                        " (failing sub-box v̄ ∈ [{:.6e}, {:.6e}], w̄ ∈ [{:.6e}, {:.6e}], ϖ ∈ [{:.6e}, {:.6e}] at depth {})",
                        b.p_box[0].0, b.p_box[0].1, b.p_box[1].0, b.p_box[1].1, b.p_box[2].0, b.p_box[2].1, b.depth
                    )?;
                }
                Ok(())
            }
            SampledFailure::Cancelled => f.write_str("cancelled"),
        }
    }
}

/// `ρ = sqrt(1 + cT)` rounded up: the contraction `c` proves at the period T.
pub(crate) fn rho_bound(c: f64, period: f64) -> f64 {
    (Interval::ONE + Interval::point(c) * Interval::point(period)).sqrt().hi()
}

/// `(ρ, α_S)` certified by `c`: `ρ = sqrt(1 + cT)` rounded up, `α_S = −ln(1 + cT)/(2T)`
/// rounded down.
fn rate_of(c: f64, period: f64) -> (f64, f64) {
    let r2 = Interval::ONE + Interval::point(c) * Interval::point(period);
    let alpha = (-(r2.ln()) / (Interval::point(2.0) * Interval::point(period))).lo();
    (rho_bound(c, period), alpha)
}
/// One component of the ultimate bound proved with a Lyapunov matrix of its own.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct OwnBound {
    /// The bound per unit |d| on the component.
    pub bound: f64,
    /// The P that proves it (λmin(P) = 1 in floating point).
    pub p: DMatrix<f64>,
    /// Its certified contraction per sample.
    pub rho: f64,
    /// Sub-boxes of its proof.
    pub sub_boxes: usize,
}

/// Fractions of the rate's candidate α_S at which [`refine_ultimate`] solves for a
/// component's own P (the bound trades shape against `1/(1 − ρ)`).
const ULTIMATE_RATES: [f64; 3] = [0.9, 0.97, 0.995];
/// Sub-boxes one component's proof may examine.
const ULTIMATE_BOXES: usize = 2_000;

/// The ultimate bound per coordinate k of z with a Lyapunov matrix per component
/// (docs/theory.md section 10): for each k, the P of [`SampledLoop::ultimate_candidates`]
/// that minimises component k's bound at a fraction of the rate, proved by
/// [`proof::prove_in`] at its own ρ, replaces the rate's bound where its
/// certified bound is lower (in `rate.ultimate`, the P in `rate.own_ultimate`).
/// Nothing changes where the rate's bound is not certified.
pub(crate) fn refine_ultimate(
    sl: &SampledLoop,
    rate: &mut SampledRate,
    cancel: Option<&Cancel>,
) -> Result<(), SampledFailure> {
    refine_ultimate_in(&Boxes::shared(*sl), rate, cancel)
}

/// [`refine_ultimate`] on the loop of `boxes`, sharing its enclosures (those of the
/// rate's proof, [`certify_in`]).
pub(crate) fn refine_ultimate_in(
    boxes: &Boxes,
    rate: &mut SampledRate,
    cancel: Option<&Cancel>,
) -> Result<(), SampledFailure> {
    if rate.ultimate.is_none() {
        return Ok(());
    }
    let sl = boxes.sampled_loop();
    let Some(search) = sl.ultimate_search() else { return Ok(()) };
    let solves = ultimate_solves(sl, &search, &rate.p, rate.candidate_alpha_s);
    refine_with(boxes, rate, &search, solves, cancel)
}

/// The LMI solves of the ultimate bound's search ([`UltimateSearch::solve_at`]), for
/// every component at every rate, side by side, in that order: they need only the
/// rate's candidate `p` and the α_S it shows, not its proof. `None` when the samples'
/// LMIs cannot be formed.
fn ultimate_solves(
    sl: &SampledLoop,
    search: &UltimateSearch,
    p: &DMatrix<f64>,
    candidate_alpha_s: f64,
) -> Option<Vec<Option<UltimateSolve>>> {
    let lmis = search.lmis()?;
    let (n, per) = (sl.plant.states(), ULTIMATE_RATES.len());
    let first = sl.plant.tuning().ultimate_ladder[0];
    Some(parallel_map(
        n * per,
        thread_count(n * per),
        || (),
        |_, j| search.solve_at(&lmis, p, (candidate_alpha_s, ULTIMATE_RATES[j % per], first), j / per),
    ))
}

/// The rest of [`refine_ultimate_in`] from the solves: each component's best, its
/// proof where it beats the rate's bound (the components side by side) and the bound.
fn refine_with(
    boxes: &Boxes,
    rate: &mut SampledRate,
    search: &UltimateSearch,
    solves: Option<Vec<Option<UltimateSolve>>>,
    cancel: Option<&Cancel>,
) -> Result<(), SampledFailure> {
    let (Some(solves), Some(_)) = (solves, &rate.ultimate) else { return Ok(()) };
    let bests = bests_of(boxes.sampled_loop(), solves);
    let worth = worth_proving(search, &bests, rate);
    let proofs = own_proofs(boxes, &bests, &worth, cancel);
    finish_ultimate(rate, &worth, proofs, cancel)
}

/// Which components' best solves beat the rate's estimate at its proved ρ
/// ([`UltimateSearch::beats`]): only their proofs may replace the rate's bound.
fn worth_proving(search: &UltimateSearch, bests: &[Option<UltimateSolve>], rate: &SampledRate) -> Vec<bool> {
    bests
        .iter()
        .enumerate()
        .map(|(k, b)| b.as_ref().is_some_and(|b| search.beats(b, &rate.p, rate.rho, k)))
        .collect()
}

/// Each component's best solve ([`UltimateSearch::best`] of its rates).
fn bests_of(sl: &SampledLoop, solves: Vec<Option<UltimateSolve>>) -> Vec<Option<UltimateSolve>> {
    let mut solves = solves.into_iter();
    (0..sl.plant.states()).map(|_| UltimateSearch::best(solves.by_ref().take(ULTIMATE_RATES.len()))).collect()
}

/// The proofs of the components' best P where `prove[k]` (side by side): each at the
/// ladder's steps until one is proved, with its bound on component k. A proof
/// depends on the component's P alone, not on the rate's.
fn own_proofs(
    boxes: &Boxes,
    bests: &[Option<UltimateSolve>],
    prove: &[bool],
    cancel: Option<&Cancel>,
) -> Vec<Option<OwnBound>> {
    let sl = boxes.sampled_loop();
    let ladder = sl.plant.tuning().ultimate_ladder;
    parallel_map(
        bests.len(),
        thread_count(bests.len()),
        || (),
        |_, k| {
            let (p, c_float) = bests[k].as_ref().filter(|_| prove[k])?.candidate();
            for &f in ladder {
                let c = c_float * f;
                match prove_in(boxes, &p, c, ULTIMATE_BOXES, cancel) {
                    BoxProof::Proved { sub_boxes, .. } => {
                        let rho = rho_bound(c, sl.period.0);
                        let bound = ultimate::per_unit_disturbance(sl, &p, rho)?.get(k).copied()?;
                        return Some(OwnBound { bound, p, rho, sub_boxes });
                    }
                    BoxProof::Failed(_) => {}
                    BoxProof::Cancelled => return None,
                }
            }
            None
        },
    )
}

/// The bound from the components' proofs: component k's own bound replaces the rate's
/// where `worth[k]` ([`worth_proving`]) and its proved bound is lower. Nothing changes
/// where the rate's bound is not certified.
fn finish_ultimate(
    rate: &mut SampledRate,
    worth: &[bool],
    proofs: Vec<Option<OwnBound>>,
    cancel: Option<&Cancel>,
) -> Result<(), SampledFailure> {
    let Some(base) = rate.ultimate.clone() else { return Ok(()) };
    if cancel.is_some_and(Cancel::is_cancelled) {
        return Err(SampledFailure::Cancelled);
    }
    let n = base.len().min(proofs.len());
    let found: Vec<Option<OwnBound>> = proofs
        .into_iter()
        .take(n)
        .enumerate()
        .map(|(k, own)| own.filter(|o| worth[k] && o.bound < base[k]))
        .collect();
    let mut ultimate = base;
    for (u, own) in ultimate.iter_mut().zip(&found) {
        if let Some(o) = own {
            *u = o.bound;
        }
    }
    rate.ultimate = Some(ultimate);
    rate.own_ultimate = found;
    Ok(())
}

/// The start of the margins' walks ([`margins`]): the SDD search's P and the `c` at
/// the first step of the ladder. The exact search's P sits on the boundary of the
/// samples' LMIs, where it proves the file's own (T, D) best but its neighbours
/// badly (on etsro-sampled its walk spent its budget on proofs that ran out of
/// sub-boxes); the SDD inner approximation keeps P inside. `None` when no candidate
/// is found (the walk then starts from fresh candidates).
pub(crate) fn margin_seed(sl: &SampledLoop, cancel: Option<&Cancel>) -> Option<(DMatrix<f64>, f64)> {
    let (frozen, _) = sl.frozen_radius().filter(|(r, _)| *r < 1.0)?;
    let (p, c) = sl.candidate(frozen, false, cancel).ok()?;
    Some((p, c * sl.plant.tuning().ladder[0]))
}

/// Certificate S for one robot's sampled loop.
pub(crate) fn certify(sl: &SampledLoop, cancel: Option<&Cancel>) -> Result<SampledRate, SampledFailure> {
    certify_in(&Boxes::shared(*sl), cancel)
}

/// [`certify`] on the loop of `boxes`, keeping its sub-boxes' enclosures there (for
/// the ladder's later steps and [`refine_ultimate_in`]).
pub(crate) fn certify_in(boxes: &Boxes, cancel: Option<&Cancel>) -> Result<SampledRate, SampledFailure> {
    let candidate = rate_candidate(boxes.sampled_loop(), cancel)?;
    prove_rate(boxes, candidate, cancel)
}

/// [`certify_in`] then [`refine_ultimate_in`], as one: the ultimate bound's LMI solves
/// need only the rate's candidate, and the components' proofs only their own P, so
/// both run beside the rate's proof. The answer is the two calls' (what runs beside
/// is discarded when the rate is not proved, and a component's proof where it would
/// not have been run).
pub(crate) fn certify_refined_in(
    boxes: &Boxes,
    cancel: Option<&Cancel>,
) -> Result<SampledRate, SampledFailure> {
    let sl = boxes.sampled_loop();
    let candidate = rate_candidate(sl, cancel)?;
    let search = sl.ultimate_search();
    let (p, alpha) = (candidate.p.clone(), candidate.alpha_s);
    // Beside the rate's proof: the components' solves, then the proofs of their best
    // P, every one (which of them count needs the rate's ρ; a proof needs only its P).
    let (rate, own) = join(
        || prove_rate(boxes, candidate, cancel),
        || {
            let solves = ultimate_solves(sl, search.as_ref()?, &p, alpha)?;
            let bests = bests_of(sl, solves);
            let proofs = own_proofs(boxes, &bests, &vec![true; bests.len()], cancel);
            Some((bests, proofs))
        },
    );
    let mut rate = rate?;
    if let (Some(search), Some((bests, proofs))) = (&search, own) {
        let worth = worth_proving(search, &bests, &rate);
        finish_ultimate(&mut rate, &worth, proofs, cancel)?;
    }
    Ok(rate)
}

/// The rate's candidate ([`SampledLoop::candidate`]) with the frozen radius.
struct RateCandidate {
    frozen: (f64, [f64; 3]),
    p: DMatrix<f64>,
    /// The `c` P shows at the fine grid.
    c: f64,
    /// The α_S that `c` means.
    alpha_s: f64,
}

/// The frozen radius and the candidate P of [`certify_in`].
fn rate_candidate(sl: &SampledLoop, cancel: Option<&Cancel>) -> Result<RateCandidate, SampledFailure> {
    let frozen = sl.frozen_radius().ok_or_else(|| SampledFailure::NotProved {
        reason: "the series for e^{FT} did not settle on the p-box".into(),
        failed: None,
    })?;
    if frozen.0.is_nan() || frozen.0 >= 1.0 {
        return Err(SampledFailure::FrozenUnstable { radius: frozen.0, p: frozen.1 });
    }
    let (p, c) = sl
        .candidate(frozen.0, true, cancel)
        .map_err(|reason| SampledFailure::NotProved { reason, failed: None })?;
    let alpha_s = -(1.0 + c * sl.period.0).ln() / (2.0 * sl.period.0);
    Ok(RateCandidate { frozen, p, c, alpha_s })
}

/// The proof of [`certify_in`]: the candidate at each step of the ladder until one is
/// proved.
fn prove_rate(
    boxes: &Boxes,
    candidate: RateCandidate,
    cancel: Option<&Cancel>,
) -> Result<SampledRate, SampledFailure> {
    let sl = boxes.sampled_loop();
    let RateCandidate { frozen, p, c: c_float, alpha_s: candidate_alpha_s } = candidate;
    let mut last = None;
    for &f in sl.plant.tuning().ladder {
        let c = c_float * f;
        let r = prove_in(boxes, &p, c, MAX_BOXES, cancel);
        match r {
            BoxProof::Proved { sub_boxes, depth } => {
                let (rho, alpha_s) = rate_of(c, sl.period.0);
                if !(rho < 1.0 && alpha_s > 0.0) {
                    break;
                }
                let ultimate = ultimate::per_unit_disturbance(sl, &p, rho);
                return Ok(SampledRate {
                    rho,
                    alpha_s,
                    p,
                    c,
                    ultimate,
                    sub_boxes,
                    depth,
                    frozen_radius: frozen,
                    candidate_alpha_s,
                    own_ultimate: Vec::new(),
                });
            }
            BoxProof::Failed(b) => last = Some(b),
            BoxProof::Cancelled => return Err(SampledFailure::Cancelled),
        }
    }
    Err(SampledFailure::NotProved {
        reason: format!(
            "the candidate P (α_S = {candidate_alpha_s:.6e} at the sample points) was not proved on the whole p-box, even at a fifth of its rate"
        ),
        failed: last.map(Box::new),
    })
}
