//! The margins of certificate S (docs/theory.md section 10): the largest D* such that
//! S is proved on **every** D ∈ [0, D*] at the file's period, and the largest T* such
//! that it is proved on every T ∈ [T_file, T*] at the file's delay. Stability is not
//! monotone in D, so an end point proves nothing below it: the range is covered by
//! intervals, each proved with its own P as one more dimension of the branch and
//! bound, walked upward until an interval fails at the smallest width. The walk starts
//! from the file's own P (proved at its T and D) and tries each interval's P on the
//! next one first.

use nalgebra::DMatrix;

use formation_core::interval::Interval;
use formation_core::Cancel;

use super::model::{Plant, SampledLoop, MAX_DELAY_PERIODS};
use super::proof::{prove_within, BoxProof};
use super::{rho_bound, SampledFailure};
use crate::certificates::local_rate::Linearisation;

/// First interval width, in periods of the file.
const FIRST_WIDTH: f64 = 1.0 / 8.0;
/// Smallest interval width, in periods of the file: below it the walk stops.
const MIN_WIDTH: f64 = 1.0 / 32.0;
/// The period search stops at this multiple of the file's period.
const PERIOD_LIMIT: f64 = 4.0;
/// Interval proofs one walk may try (proved or not).
const MAX_ATTEMPTS: usize = 16;
/// The delay search stops at this many sample periods (the state, and the cost of
/// each interval's proof, grow with ℓ).
const MARGIN_DELAY_PERIODS: usize = 2;
/// Sub-boxes per interval's proof.
const INTERVAL_BOXES: usize = 3_000;
/// Sub-boxes for the previous interval's P on the next interval (a shortcut: a P that
/// needs more is replaced by a fresh candidate).
const SEED_BOXES: usize = 600;

/// One proved interval of a margin.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MarginInterval {
    /// The interval of D (or T).
    pub lo: f64,
    /// Its upper end.
    pub hi: f64,
    /// ℓ = ⌊D/T⌋ on it.
    pub ell: usize,
    /// The contraction proved on it (an upper bound; < 1).
    pub rho: f64,
    /// The condition number of its P (floating point, evidence): the transient factor
    /// `sqrt(cond P)` of the decay it proves.
    pub cond: f64,
}

/// A margin: proved on every value of `[start, value]`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Margin {
    /// D* or T*.
    pub value: f64,
    /// Where the cover starts: 0 for the delay, the file's T for the period.
    pub start: f64,
    /// The intervals, in order; their union is `[start, value]`.
    pub intervals: Vec<MarginInterval>,
    /// Why the walk stopped.
    pub stopped: String,
}

/// The walk: the bands of ℓ, and the loop of an interval within one.
struct Walk<'a> {
    /// `(ℓ, band end)` of the band containing a value (the end rounded up).
    band: &'a dyn Fn(f64) -> Option<(usize, f64)>,
    /// The loop over `[lo, hi]` in band ℓ.
    loop_of: &'a dyn Fn(f64, f64, usize) -> SampledLoop,
    /// Where the search stops at the latest.
    limit: f64,
    /// The file's period (the unit of widths).
    unit: f64,
}

/// A proved P for `sl`, trying the previous one first: `(P, c, ρ)`.
pub(super) fn prove_interval(
    sl: &SampledLoop,
    prev: Option<&(DMatrix<f64>, f64)>,
    cancel: Option<&Cancel>,
) -> Result<Option<(DMatrix<f64>, f64, f64)>, SampledFailure> {
    let t_lo = sl.period.0;
    let attempt = |p: &DMatrix<f64>,
                   c: f64,
                   factors: &[f64],
                   boxes: usize|
     -> Result<Option<(DMatrix<f64>, f64, f64)>, SampledFailure> {
        for &f in factors {
            match prove_within(sl, p, c * f, boxes, cancel) {
                BoxProof::Proved { .. } => return Ok(Some((p.clone(), c, rho_bound(c * f, t_lo)))),
                BoxProof::Cancelled => return Err(SampledFailure::Cancelled),
                BoxProof::Failed(_) => {}
            }
        }
        Ok(None)
    };
    // A frozen M that is not Schur stable at an end or the middle of the interval (on
    // a coarse grid, floating point) is beyond every P: no proof is tried.
    let unstable = |pl: &SampledLoop| pl.frozen_radius_on(3).is_none_or(|(r, _)| r.is_nan() || r >= 1.0);
    if sl.point_loops().iter().any(unstable) {
        return Ok(None);
    }
    if let Some((p, c)) = prev.filter(|(p, _)| p.nrows() == sl.dim()) {
        if let Some(r) = attempt(p, *c, &[0.5], SEED_BOXES)? {
            return Ok(Some(r));
        }
    }
    match sl.margin_candidate(prev.map(|(p, _)| p), cancel) {
        Ok(Some((p, c))) => attempt(&p, c, &[0.5, 0.1], INTERVAL_BOXES),
        Ok(None) => Ok(None),
        Err(_) => Err(SampledFailure::Cancelled),
    }
}

/// Walks upward from `start` (see the module doc).
fn walk(
    w: &Walk<'_>,
    start: f64,
    seed: Option<(DMatrix<f64>, f64)>,
    cancel: Option<&Cancel>,
) -> Result<Margin, SampledFailure> {
    let mut lo = start;
    let mut width = FIRST_WIDTH * w.unit;
    let mut prev = seed;
    let mut intervals = Vec::new();
    let mut attempts = 0;
    // Successes since the last failure: the width grows again only after two.
    let mut streak = 2;
    let stopped = loop {
        if attempts == MAX_ATTEMPTS {
            break format!("the budget of {MAX_ATTEMPTS} interval proofs was spent");
        }
        attempts += 1;
        if lo >= w.limit {
            break format!("the search limit {:.6} was reached", w.limit);
        }
        let Some((ell, band_end)) = (w.band)(lo) else {
            break format!("beyond {} sample periods of delay, S is not set up", MAX_DELAY_PERIODS + 1);
        };
        let mut hi = (lo + width).min(band_end).min(w.limit);
        if band_end - hi < 0.25 * width {
            hi = band_end.min(w.limit);
        }
        let sl = (w.loop_of)(lo, hi, ell);
        match prove_interval(&sl, prev.as_ref(), cancel)? {
            Some((p, c, rho)) => {
                let ev = p.symmetric_eigenvalues();
                intervals.push(MarginInterval { lo, hi, ell, rho, cond: ev.max() / ev.min() });
                prev = Some((p, c));
                lo = hi;
                streak += 1;
                if streak >= 2 {
                    width = (2.0 * width).min(w.unit);
                }
            }
            None => {
                streak = 0;
                width *= 0.5;
                if width < MIN_WIDTH * w.unit {
                    break format!("not proved on [{lo:.6}, {:.6}]", lo + 2.0 * width);
                }
            }
        }
    };
    Ok(Margin { value: lo, start, intervals, stopped })
}

/// `max_delay`: the largest D* with S proved on every D ∈ [0, D*] at `period`.
pub(crate) fn max_delay(
    lin: Linearisation,
    plant: Plant,
    period: f64,
    seed: Option<(DMatrix<f64>, f64)>,
    cancel: Option<&Cancel>,
) -> Result<Margin, SampledFailure> {
    let t = Interval::point(period);
    let band = move |d: f64| {
        let ell = (d / period).floor() as usize;
        // The band holding d: [ℓT, (ℓ + 1)T]; at its rounded end, the next one.
        let ell = if d >= (t * Interval::point((ell + 1) as f64)).hi() { ell + 1 } else { ell };
        (ell <= MAX_DELAY_PERIODS).then(|| (ell, (t * Interval::point((ell + 1) as f64)).hi()))
    };
    let loop_of =
        move |lo: f64, hi: f64, ell: usize| SampledLoop::over_delays(lin, plant, period, (lo, hi), ell);
    let limit = (t * Interval::point(MARGIN_DELAY_PERIODS.min(MAX_DELAY_PERIODS + 1) as f64)).lo();
    walk(&Walk { band: &band, loop_of: &loop_of, limit, unit: period }, 0.0, seed, cancel)
}

/// `max_sample_period`: the largest T* with S proved on every T ∈ [T_file, T*] at
/// `delay` (periods below the file's are not claimed: with D fixed, T → 0 grows ℓ
/// without bound).
pub(crate) fn max_sample_period(
    lin: Linearisation,
    plant: Plant,
    period: f64,
    delay: f64,
    seed: Option<(DMatrix<f64>, f64)>,
    cancel: Option<&Cancel>,
) -> Result<Margin, SampledFailure> {
    let limit = PERIOD_LIMIT * period;
    let band = move |t: f64| {
        if delay == 0.0 {
            return Some((0, limit));
        }
        let ell = (delay / t).floor() as usize;
        // ℓ is constant for T ∈ (D/(ℓ+1), D/ℓ]; at the rounded end, the next band.
        let end = |ell: usize| {
            if ell == 0 {
                limit
            } else {
                (Interval::point(delay) / Interval::point(ell as f64)).hi()
            }
        };
        let ell = if ell > 0 && t >= end(ell) { ell - 1 } else { ell };
        (ell <= MAX_DELAY_PERIODS).then(|| (ell, end(ell)))
    };
    let loop_of =
        move |lo: f64, hi: f64, ell: usize| SampledLoop::over_periods(lin, plant, (lo, hi), delay, ell);
    walk(&Walk { band: &band, loop_of: &loop_of, limit, unit: period }, period, seed, cancel)
}
