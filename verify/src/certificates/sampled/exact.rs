//! The sampled LMIs of the candidate search (docs/theory.md section 10) solved exactly —
//! every block a true PSD constraint — by the barrier method of
//! [`crate::certificates::lmi`], as U's are (section 8):
//!
//! - the *slack* at α: `t*(α) = max t` subject to `P ⪰ 0`, `tr P = 1` and
//!   `c_s(α) P − H_s(P) ⪰ t I` at every sample s, with
//!   `H_s(P) = N_sᵀP + PN_s + T_s N_sᵀPN_s` and `c_s(α) = (e^{−2αT_s} − 1)/T_s`.
//!   An α is feasible at the samples exactly when `t*(α) > 0` (then P ≻ 0: on a null
//!   vector v of P the block is `−T_s |P^{1/2} N_s v|² ≤ 0`). By the envelope theorem
//!   its slope is `Σ_s c_s'(α) ⟨Z_s, P⟩`, `c_s'(α) = −2e^{−2αT_s}`, with the blocks'
//!   dual matrices Z_s;
//! - the largest α: [`largest_root`] on `t*(α) = 0`, every feasible P raising the
//!   bracket to what it shows at the samples (its generalised eigenvalues);
//! - the ultimate bound's P for one component ([`SampleLmis::ultimate_p`]), as U's
//!   per-component problem: minimise `λmax(WᵀP_zz W)` subject to `(P⁻¹)_kk ≤ 1` and
//!   the samples' LMIs at a given α.
//!
//! Floating point throughout: a candidate for [`super::proof`].

use nalgebra::DMatrix;

use formation_core::interval::Interval;

use super::search::{sample_cs, Sample};
use crate::certificates::cholesky::is_positive_definite;
use crate::certificates::exact_rate::largest_root;
use crate::certificates::lmi::{Centred, Lmi};

/// Relative precision of the root α: the proof certifies a fraction of it (at best
/// 0.995), and the last digits cost the barrier method its hardest solves.
const ROOT_REL: f64 = 1e-4;

/// Relative gap at which the ultimate bound's P is taken.
const ULTIMATE_REL: f64 = 1e-3;

/// The sampled LMIs' data that does not depend on α, with P written as
/// `P = E_dd + Σ_k y_k D_k` over the `d(d+1)/2 − 1` free entries (tr P = 1).
pub(super) struct SampleLmis<'a> {
    samples: &'a [Sample],
    d: usize,
    /// `D_k`: the unit matrix of entry k, minus `E_dd` for a diagonal entry.
    dirs: Vec<DMatrix<f64>>,
    /// The free entries `(i, j)`, `i ≤ j`, in the order of y.
    entries: Vec<(usize, usize)>,
    /// `H_s(E_dd)` per sample.
    h_last: Vec<DMatrix<f64>>,
    /// `H_s(D_k)` per sample, per k.
    h_dirs: Vec<Vec<DMatrix<f64>>>,
}

/// The symmetric unit matrix of entry (i, j): 1 at `(i, j)` and `(j, i)`.
fn unit(d: usize, i: usize, j: usize) -> DMatrix<f64> {
    let mut e = DMatrix::zeros(d, d);
    e[(i, j)] = 1.0;
    e[(j, i)] = 1.0;
    e
}

/// `H(P) = NᵀP + PN + T NᵀPN`.
fn h_of(s: &Sample, p: &DMatrix<f64>) -> DMatrix<f64> {
    let np = s.n.transpose() * p;
    let h = &np + np.transpose() + &np * &s.n * s.t;
    (&h + h.transpose()) * 0.5
}

/// `c_s(α) = (e^{−2αT} − 1)/T` and its derivative `−2e^{−2αT}`.
fn c_of_alpha(alpha: f64, t: f64) -> (f64, f64) {
    ((-2.0 * alpha * t).exp_m1() / t, -2.0 * (-2.0 * alpha * t).exp())
}

impl<'a> SampleLmis<'a> {
    /// The data of the samples' LMIs (all samples of one dimension).
    pub(super) fn new(samples: &'a [Sample]) -> Option<Self> {
        let d = samples.first()?.n.nrows();
        let last = DMatrix::from_fn(d, d, |i, j| if i == d - 1 && j == d - 1 { 1.0 } else { 0.0 });
        let entries: Vec<(usize, usize)> = (0..d)
            .flat_map(|i| (i..d).map(move |j| (i, j)))
            .filter(|&(i, j)| i != d - 1 || j != d - 1)
            .collect();
        let dirs: Vec<DMatrix<f64>> = entries
            .iter()
            .map(|&(i, j)| {
                let mut e = unit(d, i, j);
                if i == j {
                    e[(d - 1, d - 1)] = -1.0;
                }
                e
            })
            .collect();
        let h_last = samples.iter().map(|s| h_of(s, &last)).collect();
        let h_dirs = samples.iter().map(|s| dirs.iter().map(|e| h_of(s, e)).collect()).collect();
        Some(SampleLmis { samples, d, dirs, entries, h_last, h_dirs })
    }

    /// P from y (its first `d(d+1)/2 − 1` entries).
    fn p_of(&self, y: &[f64]) -> DMatrix<f64> {
        let d = self.d;
        let mut p = DMatrix::zeros(d, d);
        p[(d - 1, d - 1)] = 1.0;
        for (k, e) in self.dirs.iter().enumerate() {
            p += e * y[k];
        }
        p
    }

    /// y (then t) from P, scaled to trace 1 by the caller.
    fn y_of(&self, p: &DMatrix<f64>, t: f64) -> Vec<f64> {
        let mut y: Vec<f64> = self.entries.iter().map(|&(i, j)| 0.5 * (p[(i, j)] + p[(j, i)])).collect();
        y.push(t);
        y
    }

    /// The slack problem at α: block 0 is P ⪰ 0, block 1 + s is sample s's LMI
    /// `c_s P − H_s(P) − t I ⪰ 0`.
    fn problem(&self, alpha: f64) -> Lmi {
        let (d, m) = (self.d, self.dirs.len());
        let flat = |a: &DMatrix<f64>| a.as_slice().to_vec();
        let mut lmi = Lmi::new(m + 1);
        let mut last = DMatrix::zeros(d, d);
        last[(d - 1, d - 1)] = 1.0;
        lmi.add_block(d, flat(&last), |k| if k < m { flat(&self.dirs[k]) } else { vec![0.0; d * d] });
        let minus_eye = flat(&-DMatrix::<f64>::identity(d, d));
        for (s, sample) in self.samples.iter().enumerate() {
            let c = c_of_alpha(alpha, sample.t).0;
            let g0 = &last * c - &self.h_last[s];
            lmi.add_block(d, flat(&g0), |k| {
                if k < m {
                    flat(&(&self.dirs[k] * c - &self.h_dirs[s][k]))
                } else {
                    minus_eye.clone()
                }
            });
        }
        lmi
    }

    /// The α P shows at the samples: `min_s −ln(1 + c_s T_s)/(2T_s)` with c_s its
    /// largest generalised eigenvalue of `H_s` against P; `−∞` when P is not positive
    /// definite.
    pub(super) fn shown(&self, p: &DMatrix<f64>) -> f64 {
        let Some(cs) = sample_cs(p, self.samples) else { return f64::NEG_INFINITY };
        cs.iter()
            .zip(self.samples)
            .map(|(c, s)| -(c * s.t).ln_1p() / (2.0 * s.t))
            .map(|a| if a.is_nan() { f64::NEG_INFINITY } else { a })
            .fold(f64::INFINITY, f64::min)
    }

    /// The slack at α from the start `p` (any P ≻ 0): `(t, P, dt/dα)` at the centred
    /// point that fixes t's sign, or `None` when the barrier method fails.
    pub(super) fn slack(&self, alpha: f64, p: &DMatrix<f64>) -> Option<(f64, DMatrix<f64>, f64)> {
        let m = self.dirs.len();
        let lmi = self.problem(alpha);
        let p = p.symmetric_part() / p.trace();
        // The start's blocks at t = 0, and the scale of their H part.
        let (mut lowest, mut scale) = (f64::INFINITY, f64::MIN_POSITIVE);
        for s in self.samples {
            let h = h_of(s, &p);
            scale = scale.max(h.abs().max());
            lowest = lowest.min((&p * c_of_alpha(alpha, s.t).0 - h).symmetric_eigenvalues().min());
        }
        let t0 = lowest - 0.1 * (lowest.abs() + scale);
        let mut c = vec![0.0; m + 1];
        c[m] = -1.0;
        // Until t's sign is sure (t* lies in [t, t + gap]) and its value known to 5 %,
        // or as far as the rounding of the blocks allows.
        let floor = 1e-13 * scale;
        let done = |pt: &Centred| {
            let t = pt.x[m];
            (t > 0.0 || t + pt.gap < 0.0) && pt.gap <= 0.05 * t.abs() || pt.gap <= floor
        };
        let pt = lmi.minimise(&c, self.y_of(&p, t0), None, floor, done).ok()?;
        let t = pt.x[m];
        let p = self.p_of(&pt.x);
        let z = lmi.duals(&pt);
        let slope: f64 = z[1..]
            .iter()
            .zip(self.samples)
            .map(|(zs, s)| {
                c_of_alpha(alpha, s.t).1 * zs.iter().zip(p.iter()).map(|(a, b)| a * b).sum::<f64>()
            })
            .sum();
        Some((t, p, slope))
    }

    /// The largest α at most `cap` the samples' exact LMIs admit, from `start`, and a
    /// P showing it at the samples (floating point); `None` when none above 0 was found.
    pub(super) fn largest_rate(&self, cap: f64, start: &DMatrix<f64>) -> Option<(f64, DMatrix<f64>)> {
        largest_root(
            cap,
            ROOT_REL,
            start.clone(),
            |p| self.shown(p).min(cap),
            |alpha, p| self.slack(alpha, p),
        )
    }
}

impl SampleLmis<'_> {
    /// The P of the ultimate bound's component k ([`super::ultimate`]): minimise
    /// `max_w λmax(WᵀP_zz W)` over the disturbance maps `ws` (n × 2, P_zz the leading
    /// n × n block) subject to `(P⁻¹)_kk ≤ 1` (the Schur complement
    /// `[[P, e_k], [e_kᵀ, 1]] ⪰ 0`) and the samples' LMIs at α, from `start`, which meets
    /// them strictly. The bound `Tβ sqrt((P⁻¹)_kk)/(1 − ρ)` does not change when P is
    /// scaled, so at a fixed ρ this P minimises its component k over the samples.
    /// `None` when no centred point's P passes the interval Cholesky test.
    pub(super) fn ultimate_p(
        &self,
        alpha: f64,
        start: &DMatrix<f64>,
        k: usize,
        ws: &[DMatrix<f64>],
    ) -> Option<DMatrix<f64>> {
        let d = self.d;
        let all: Vec<(usize, usize)> = (0..d).flat_map(|i| (i..d).map(move |j| (i, j))).collect();
        let m = all.len();
        let units: Vec<DMatrix<f64>> = all.iter().map(|&(i, j)| unit(d, i, j)).collect();
        let flat = |a: &DMatrix<f64>| a.as_slice().to_vec();
        let mut lmi = Lmi::new(m + 1);
        // [[P, e_k], [e_kᵀ, 1]] ⪰ 0.
        let e = d + 1;
        let mut schur0 = DMatrix::zeros(e, e);
        schur0[(k, d)] = 1.0;
        schur0[(d, k)] = 1.0;
        schur0[(d, d)] = 1.0;
        lmi.add_block(e, flat(&schur0), |v| {
            let mut g = DMatrix::zeros(e, e);
            if v < m {
                g.view_mut((0, 0), (d, d)).copy_from(&units[v]);
            }
            flat(&g)
        });
        // τ I − WᵀP_zz W ⪰ 0.
        let gain = |w: &DMatrix<f64>, p: &DMatrix<f64>| {
            let n = w.nrows();
            let q = w.transpose() * p.view((0, 0), (n, n)) * w;
            (&q + q.transpose()) * 0.5
        };
        for w in ws {
            lmi.add_block(2, vec![0.0; 4], |v| {
                if v < m {
                    flat(&-gain(w, &units[v]))
                } else {
                    vec![1.0, 0.0, 0.0, 1.0]
                }
            });
        }
        for s in self.samples {
            let c = c_of_alpha(alpha, s.t).0;
            lmi.add_block(d, vec![0.0; d * d], |v| {
                if v < m {
                    flat(&(&units[v] * c - h_of(s, &units[v])))
                } else {
                    vec![0.0; d * d]
                }
            });
        }
        // Scaled so that (P⁻¹)_kk = 1/2: strictly inside the Schur block.
        let p = start.symmetric_part();
        let inv = p.clone().try_inverse()?;
        if inv[(k, k)].is_nan() || inv[(k, k)] <= 0.0 {
            return None;
        }
        let p = p * (2.0 * inv[(k, k)]);
        let tau = ws.iter().map(|w| gain(w, &p).symmetric_eigenvalues().max()).fold(0.0, f64::max);
        let mut x0: Vec<f64> = all.iter().map(|&(i, j)| p[(i, j)]).collect();
        x0.push(2.0 * tau + f64::MIN_POSITIVE.sqrt());
        let mut cost = vec![0.0; m + 1];
        cost[m] = 1.0;
        let p_of = |x: &[f64]| units.iter().zip(x).fold(DMatrix::zeros(d, d), |p, (u, xk)| p + u * *xk);
        // To a tenth of a percent of the objective, or until the central path's P is too
        // close to singular for the interval Cholesky of the proof (the last point
        // before is kept).
        let mut kept = None;
        let _ = lmi.minimise(&cost, x0, None, 0.0, |pt| {
            let q = p_of(&pt.x);
            let qi: Vec<Vec<Interval>> =
                (0..d).map(|i| (0..d).map(|j| Interval::point(q[(i, j)])).collect()).collect();
            if !is_positive_definite(&qi) {
                return true;
            }
            kept = Some(q);
            pt.gap <= ULTIMATE_REL * pt.x[m]
        });
        kept
    }
}
