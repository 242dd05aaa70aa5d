//! Finding a candidate P in floating point (docs/theory.md section 10): Stein
//! solutions at sample points of the box, then the SDD inner approximation of the
//! LMIs `cP − (N_sᵀP + PN_s) − T_s N_sᵀPN_s ⪰ 0` at those points (section 8's
//! machinery): bisection on α_S for the file's (T, D), one feasibility solve at a
//! modest rate for a margin's interval. Nothing here is a proof: [`super::proof`] is.

use nalgebra::DMatrix;

use formation_core::Cancel;

use super::exact::SampleLmis;
use super::model::{SampledLoop, Sweep};
use crate::certificates::socp::{constrain_sdd, Affine, AffineMatrix, Socp};
use crate::control::check;

/// One sample point of a box: N there and its period.
pub(super) struct Sample {
    /// `N = (M − I)/T` at the point.
    pub n: DMatrix<f64>,
    /// The sample period there.
    pub t: f64,
}

/// What the SDD search looks for.
#[derive(Clone, Copy)]
pub(super) enum Target {
    /// The largest α_S up to the cap, by bisection.
    Best { cap: f64 },
    /// Any P at this α_S.
    At(f64),
}

/// `c = (ρ² − 1)/T` that P shows at the samples, in floating point: the largest
/// generalised eigenvalue of `H = NᵀP + PN + T NᵀPN` against P.
fn c_of(p: &DMatrix<f64>, samples: &[Sample]) -> Option<f64> {
    sample_cs(p, samples).map(|cs| cs.into_iter().fold(f64::NEG_INFINITY, f64::max))
}

/// [`c_of`] at each sample; `None` when P is not positive definite.
pub(super) fn sample_cs(p: &DMatrix<f64>, samples: &[Sample]) -> Option<Vec<f64>> {
    let li = p.clone().cholesky()?.l().try_inverse()?;
    Some(
        samples
            .iter()
            .map(|s| {
                let h = s.n.transpose() * p + p * &s.n + s.n.transpose() * p * &s.n * s.t;
                let m = &li * h * li.transpose();
                let m = (&m + m.transpose()) * 0.5;
                m.symmetric_eigenvalues().max()
            })
            .collect(),
    )
}

/// The Stein solution `NᵀP + PN + T NᵀPN = −I` (that is `MᵀPM − P = −T I`).
fn stein(s: &Sample) -> Option<DMatrix<f64>> {
    let d = s.n.nrows();
    let nt = s.n.transpose();
    let eye = DMatrix::<f64>::identity(d, d);
    // vec(NᵀP) = (I ⊗ Nᵀ) vec P, vec(PN) = (Nᵀ ⊗ I) vec P, vec(NᵀPN) = (Nᵀ ⊗ Nᵀ) vec P.
    let op = nt.kronecker(&eye) + eye.kronecker(&nt) + nt.kronecker(&nt) * s.t;
    let rhs = -nalgebra::DVector::from_iterator(d * d, eye.iter().copied());
    let x = op.lu().solve(&rhs)?;
    let p = DMatrix::from_column_slice(d, d, x.as_slice());
    let p = (&p + p.transpose()) * 0.5;
    p.clone().cholesky().map(|_| p)
}

/// `L = chol(M)⁻ᵀ` as rows, the basis change of section 8.
fn basis_of(m: &DMatrix<f64>) -> Option<Vec<Vec<f64>>> {
    let d = m.nrows();
    let m = (m + m.transpose()) * 0.5;
    let l = m.cholesky()?.l().try_inverse()?.transpose();
    Some((0..d).map(|i| (0..d).map(|j| l[(i, j)]).collect()).collect())
}

impl SampledLoop {
    /// The loop at the ends and the midpoint of the fourth coordinate (just its
    /// midpoint when it is a point).
    pub(super) fn point_loops(&self) -> Vec<SampledLoop> {
        let s = self.sampling_range();
        let at: Vec<f64> = if s.width() > 0.0 { vec![s.lo(), s.mid(), s.hi()] } else { vec![s.mid()] };
        at.into_iter()
            .map(|x| match self.sweep {
                Sweep::Periods => SampledLoop { period: (x, x), ..*self },
                Sweep::Delays => SampledLoop { delay: (x, x), ..*self },
                Sweep::Rates => SampledLoop { period: (1.0 / x, 1.0 / x), sweep: Sweep::Periods, ..*self },
            })
            .collect()
    }

    /// The samples: `k` per axis of the p-box, at the ends and the midpoint of the
    /// fourth coordinate (just its midpoint when it is a point).
    pub(super) fn samples(&self, k: usize) -> Option<Vec<Sample>> {
        let mut out = Vec::new();
        for point in self.point_loops() {
            for p in self.grid(k) {
                out.push(Sample { n: point.n_at(p)?, t: point.mid_period() });
            }
        }
        Some(out)
    }

    /// A candidate P for the file's (T, D) and the `c` it shows at a fine grid: the
    /// best of the Stein solution at the box centre, the sum of the Stein solutions at
    /// the grid points, and the largest rate of the exact LMIs from them (with `exact`;
    /// the SDD bisection without, or where the barrier method fails).
    /// `frozen` is [`SampledLoop::frozen_radius`], which caps the search.
    pub(super) fn candidate(
        &self,
        frozen: f64,
        exact: bool,
        cancel: Option<&Cancel>,
    ) -> Result<(DMatrix<f64>, f64), String> {
        let unsettled = "the series for e^{FT} did not settle";
        let tuning = self.plant.tuning();
        let samples = self.samples(tuning.lmi_grid).ok_or(unsettled)?;
        let fine = self.samples(tuning.rank_grid).ok_or(unsettled)?;
        let mut cands = self.steins(&samples);
        let rank = |cands: &[DMatrix<f64>]| {
            let mut best: Option<(DMatrix<f64>, f64)> = None;
            for p in cands {
                let Some(c) = c_of(p, &fine) else { continue };
                if best.as_ref().is_none_or(|(_, b)| c < *b) {
                    best = Some((p.clone(), c));
                }
            }
            best
        };
        let start =
            rank(&cands).ok_or("no positive definite Stein solution (a frozen M(p) is not Schur stable)")?;
        let t = self.mid_period();
        let cap = -frozen.ln() / t;
        if cap > 0.0 {
            check(cancel).map_err(|_| "cancelled".to_string())?;
            // The exact LMIs first (unless `exact` is false); the SDD inner
            // approximation where they fail.
            match SampleLmis::new(&samples).filter(|_| exact).and_then(|l| l.largest_rate(cap, &start.0)) {
                Some((_, p)) => cands.push(p),
                None => cands.extend(self.sdd_search(&start.0, &samples, Target::Best { cap }, cancel)?),
            }
        }
        let (p, c) = rank(&cands).ok_or("no candidate P")?;
        if c.is_nan() || c >= 0.0 {
            return Err(format!("no candidate P contracts at every sample point (c = {c:.3e})"));
        }
        Ok((normalised(p), c))
    }

    /// A candidate P for a margin's interval: LMIs at the interval's ends and
    /// midpoint, one feasibility solve at a fraction of the frozen rate (a margin needs
    /// only ρ < 1), in the basis of the best of the Stein solutions and `near` (the
    /// previous interval's P); `None` when none is found.
    pub(super) fn margin_candidate(
        &self,
        near: Option<&DMatrix<f64>>,
        cancel: Option<&Cancel>,
    ) -> Result<Option<(DMatrix<f64>, f64)>, String> {
        let Some(samples) = self.samples(2) else { return Ok(None) };
        let mut cands = self.steins(&samples);
        cands.extend(near.filter(|p| p.nrows() == self.dim()).cloned());
        let Some(start) =
            cands.iter().filter_map(|p| c_of(p, &samples).map(|c| (p, c))).min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return Ok(None);
        };
        if start.1 < 0.0 {
            return Ok(Some((normalised(start.0.clone()), start.1)));
        }
        let cap = -self.frozen_radius().map_or(0.0, |(r, _)| r.ln()) / self.period.1;
        if cap.is_nan() || cap <= 0.0 {
            return Ok(None);
        }
        for frac in [0.3, 0.05] {
            if let Some(p) = self.sdd_search(start.0, &samples, Target::At(frac * cap), cancel)? {
                if let Some(c) = c_of(&p, &samples).filter(|c| *c < 0.0) {
                    return Ok(Some((normalised(p), c)));
                }
            }
        }
        Ok(None)
    }

    /// What [`UltimateSearch::candidate`] needs, built once for every component:
    /// `None` when a series does not settle.
    pub(super) fn ultimate_search(&self) -> Option<UltimateSearch> {
        let tuning = self.plant.tuning();
        // The maps at r = 0 over the LMI grid and at r = T at the centre, without
        // repeats (E is constant on the kinematic loop).
        let centre = self.grid(1)[0];
        let mut ws: Vec<DMatrix<f64>> = Vec::new();
        let maps = self
            .grid(tuning.lmi_grid)
            .into_iter()
            .filter_map(|q| Some(self.disturbance_maps_at(q)?[0].clone()));
        for w in maps.chain(self.disturbance_maps_at(centre).map(|[_, w]| w)) {
            if !ws.iter().any(|v| (v - &w).amax() <= 1e-12 * w.amax()) {
                ws.push(w);
            }
        }
        Some(UltimateSearch {
            samples: self.samples(ULTIMATE_GRID)?,
            fine: self.samples(tuning.rank_grid)?,
            ws,
            period: self.mid_period(),
            states: self.plant.states(),
        })
    }

    /// Stein solutions: at the box centre (the middle sample), and their sum.
    pub(super) fn steins(&self, samples: &[Sample]) -> Vec<DMatrix<f64>> {
        let mut cands = Vec::new();
        if let Some(p) = samples.get(samples.len() / 2).and_then(stein) {
            cands.push(p);
        }
        let all: Option<Vec<DMatrix<f64>>> = samples.iter().map(stein).collect();
        if let Some(ps) = all {
            let d = self.dim();
            cands.push(ps.iter().fold(DMatrix::zeros(d, d), |a, p| a + p));
        }
        cands
    }

    /// The SDD inner approximation of `{P ⪰ I, c_s P − (N_sᵀP + PN_s) − T_s N_sᵀPN_s ⪰ 0
    /// at every sample}`, `c_s = (e^{−2αT_s} − 1)/T_s`, in the basis of `p0` (its
    /// Cholesky factor) and, for [`Target::Best`], once more in the bases of the first
    /// answer's LMIs; its P. Floating point: a candidate only.
    pub(super) fn sdd_search(
        &self,
        p0: &DMatrix<f64>,
        samples: &[Sample],
        target: Target,
        cancel: Option<&Cancel>,
    ) -> Result<Option<DMatrix<f64>>, String> {
        let d = self.dim();
        let tuning = self.plant.tuning();
        let c_of_alpha = |a: f64, t: f64| (-2.0 * a * t).exp_m1() / t;
        // P = Σ x_k unit(a, b) (P_ab = P_ba = x_k), a ≤ b.
        let pairs: Vec<(usize, usize)> = (0..d).flat_map(|a| (a..d).map(move |b| (a, b))).collect();
        let index = |i: usize, j: usize| pairs.iter().position(|&q| q == (i.min(j), i.max(j))).unwrap_or(0);
        let unit = |a: usize, b: usize| {
            let mut e = DMatrix::<f64>::zeros(d, d);
            e[(a, b)] = 1.0;
            e[(b, a)] = 1.0;
            e
        };
        // H_s(unit_k) = N_sᵀE + EN_s + T_s N_sᵀEN_s.
        let h: Vec<Vec<DMatrix<f64>>> = samples
            .iter()
            .map(|s| {
                pairs
                    .iter()
                    .map(|&(a, b)| {
                        let e = unit(a, b);
                        s.n.transpose() * &e + &e * &s.n + s.n.transpose() * &e * &s.n * s.t
                    })
                    .collect()
            })
            .collect();
        let lmi_value = |p: &DMatrix<f64>, s: usize, c: f64| {
            let mut q = p * c;
            for (k, &(a, b)) in pairs.iter().enumerate() {
                q -= &h[s][k] * p[(a, b)];
            }
            q
        };
        let solve = |alpha: f64,
                     bp: &Option<Vec<Vec<f64>>>,
                     bl: &[Option<Vec<Vec<f64>>>]|
         -> Result<Option<DMatrix<f64>>, String> {
            check(cancel).map_err(|_| "cancelled".to_string())?;
            let mut sp = Socp::new(pairs.len());
            if let (Some(tol), Target::Best { .. }) = (tuning.solver_tolerance, target) {
                sp.set_tolerance(tol);
            }
            // P − I.
            let pm: AffineMatrix = (0..d)
                .map(|i| {
                    (0..d)
                        .map(|j| {
                            let mut e = Affine::var(index(i, j), 1.0);
                            if i == j {
                                e.constant -= 1.0;
                            }
                            e
                        })
                        .collect()
                })
                .collect();
            constrain_sdd(&mut sp, &pm, bp.as_deref());
            for (s, hs) in h.iter().enumerate() {
                let c = c_of_alpha(alpha, samples[s].t);
                let m: AffineMatrix = (0..d)
                    .map(|i| {
                        (0..d)
                            .map(|j| {
                                let mut e = Affine::default();
                                for (k, &(a, b)) in pairs.iter().enumerate() {
                                    let mut v = -hs[k][(i, j)];
                                    if (i, j) == (a, b) || (i, j) == (b, a) {
                                        v += c;
                                    }
                                    if v != 0.0 {
                                        e.add_var(k, v);
                                    }
                                }
                                e
                            })
                            .collect()
                    })
                    .collect();
                constrain_sdd(&mut sp, &m, bl.get(s).and_then(|b| b.as_deref()));
            }
            for (k, &(a, b)) in pairs.iter().enumerate() {
                if a == b {
                    sp.minimise_linear(k, 1.0);
                }
            }
            let sol = sp.solve().map_err(|e| e.to_string())?;
            Ok(sol.solved().then(|| DMatrix::from_fn(d, d, |i, j| sol.x[index(i, j)])))
        };
        let tolerance = tuning.bisection_tolerance;
        // Bisection on [lo, cap] in at most `steps` solves: its feasible answers in
        // order, the last the highest. The midpoints visited depend only on which are
        // feasible, so `lo` itself is solved only when no midpoint is (and never when
        // `lo_known`: an answer there is in hand).
        let bisect = |lo: f64,
                      cap: f64,
                      (steps, lo_known): (usize, bool),
                      bp: &Option<Vec<Vec<f64>>>,
                      bl: &[Option<Vec<Vec<f64>>>]|
         -> Result<Vec<(f64, DMatrix<f64>)>, String> {
            let mut found = Vec::new();
            let (mut a, mut b) = (lo, cap);
            for _ in 0..steps {
                if b - a <= tolerance * b {
                    break;
                }
                let m = 0.5 * (a + b);
                match solve(m, bp, bl)? {
                    Some(p) => {
                        found.push((m, p));
                        a = m;
                    }
                    None => b = m,
                }
            }
            if found.is_empty() && !lo_known {
                found.extend(solve(lo, bp, bl)?.map(|p| (lo, p)));
            }
            Ok(found)
        };
        // Pass 1: every block in the basis of p0 (scaled so that p0 ⪰ 2I).
        let lmin = p0.symmetric_eigenvalues().min();
        let p0 = p0 * (2.0 / lmin);
        let b0 = basis_of(&p0);
        let same = vec![b0.clone(); samples.len()];
        let cap = match target {
            Target::At(alpha) => return solve(alpha, &b0, &same),
            Target::Best { cap } => cap,
        };
        let found = bisect(1e-6 * cap, cap, (tuning.first_pass_steps, false), &b0, &same)?;
        let Some(last) = found.last() else { return Ok(None) };
        // An `AlmostSolved` answer near the boundary may meet its LMIs only loosely:
        // when the last answer's P shows less than half the rate it was solved for (at
        // the samples), pass 2 starts from the answer whose P shows the most.
        let shown = |p: &DMatrix<f64>| c_of(p, samples).unwrap_or(f64::INFINITY);
        let asked = |a: f64| samples.iter().map(|s| c_of_alpha(a, s.t)).fold(f64::NEG_INFINITY, f64::max);
        let (a1, p1) = if shown(&last.1) <= 0.5 * asked(last.0) {
            last.clone()
        } else {
            let scores: Vec<f64> = found.iter().map(|(_, p)| shown(p)).collect();
            let best = (0..found.len()).min_by(|&x, &y| scores[x].total_cmp(&scores[y])).unwrap_or(0);
            found[best].clone()
        };
        // The bases of an answer's LMIs at half its rate (and of P − I/2).
        let bases_of = |p: &DMatrix<f64>, a: f64| {
            let mut pm = p.clone();
            for k in 0..d {
                pm[(k, k)] -= 0.5;
            }
            let bl: Vec<Option<Vec<Vec<f64>>>> = (0..samples.len())
                .map(|s| basis_of(&lmi_value(p, s, c_of_alpha(0.5 * a, samples[s].t))))
                .collect();
            (basis_of(&pm), bl)
        };
        // Pass 2 in the bases of the first answer. Its lower end is solved only when no
        // midpoint is feasible, and is then below a1. The second answer is kept when it
        // was solved for more, or (p1 being a loose `AlmostSolved` one) when it shows
        // more.
        let (bp, bl) = bases_of(&p1, a1);
        let (mut a, mut p) = match bisect(0.5 * a1, cap, (14, false), &bp, &bl)?.pop() {
            Some((a2, p2)) if a2 > a1 || shown(&p2) < shown(&p1) => (a2, p2),
            _ => (a1, p1),
        };
        // Further passes (`refinements`), each in the bases of the previous answer and
        // above its rate, while each gains at least the bisection's tolerance.
        for _ in 0..tuning.refinements {
            if cap - a <= tolerance * cap {
                break;
            }
            let (bp, bl) = bases_of(&p, a);
            match bisect(a, cap, (14, true), &bp, &bl)?.pop() {
                Some((m, q)) if m > a && shown(&q) < shown(&p) => {
                    let gained = m >= a * (1.0 + tolerance);
                    (a, p) = (m, q);
                    if !gained {
                        break;
                    }
                }
                _ => break,
            }
        }
        Ok(Some(p))
    }
}

/// Grid points per axis for the LMIs of the ultimate bound's P: the corners (and
/// w̄ = 0) give the bounds the full LMI grid gives, in half the time.
const ULTIMATE_GRID: usize = 2;

/// The per-component search of the ultimate bound ([`super::refine_ultimate`]): the
/// LMI and ranking samples and the disturbance maps `W` at the LMI grid.
pub(super) struct UltimateSearch {
    samples: Vec<Sample>,
    fine: Vec<Sample>,
    ws: Vec<DMatrix<f64>>,
    period: f64,
    states: usize,
}

impl UltimateSearch {
    /// The samples' LMIs.
    pub(super) fn lmis(&self) -> Option<SampleLmis<'_>> {
        SampleLmis::new(&self.samples)
    }

    /// `sqrt(max_w λmax(WᵀP_zz W) (P⁻¹)_kk)/(1 − ρ)`: component k's bound of
    /// [`super::ultimate`] but for T and the enclosures, which every P shares.
    fn estimate(&self, q: &DMatrix<f64>, k: usize, rho: f64) -> f64 {
        let n = self.states;
        let inv = q.clone().try_inverse().map_or(f64::NAN, |m| m[(k, k)]);
        let beta2 = self
            .ws
            .iter()
            .map(|w| {
                (w.transpose() * q.view((0, 0), (n, n)) * w).symmetric_part().symmetric_eigenvalues().max()
            })
            .fold(0.0, f64::max);
        let e = (beta2 * inv).sqrt() / (1.0 - rho);
        if e.is_nan() || rho >= 1.0 {
            f64::INFINITY
        } else {
            e
        }
    }

    /// One solve of [`UltimateSearch::best_of`]: for coordinate k of z, the P of
    /// [`SampleLmis::ultimate_p`] at the fraction `frac` of `alpha` (the α_S the rate's
    /// `p` shows at the fine grid), from `p`, with the `c` it shows at the fine grid
    /// and its bound estimated at the contraction `first · c`; `None` when the solve
    /// fails or P does not contract there. Independent of the other solves, so they
    /// run side by side.
    pub(super) fn solve_at(
        &self,
        lmis: &SampleLmis<'_>,
        p: &DMatrix<f64>,
        (alpha, frac, first): (f64, f64, f64),
        k: usize,
    ) -> Option<UltimateSolve> {
        let q = lmis.ultimate_p(frac * alpha, p, k, &self.ws)?;
        let c = c_of(&q, &self.fine).filter(|c| *c < 0.0)?;
        let estimate = self.estimate(&q, k, (1.0 + first * c * self.period).sqrt());
        Some(UltimateSolve { q, c, estimate })
    }

    /// The best of coordinate k's solves ([`UltimateSearch::solve_at`] at each rate,
    /// in order): the one whose estimated bound is lowest (the first of equals).
    pub(super) fn best(solves: impl IntoIterator<Item = Option<UltimateSolve>>) -> Option<UltimateSolve> {
        let mut best: Option<UltimateSolve> = None;
        for s in solves.into_iter().flatten() {
            if best.as_ref().is_none_or(|b| s.estimate < b.estimate) {
                best = Some(s);
            }
        }
        best
    }

    /// Whether `best` is worth proving for coordinate k: its estimate beats that of the
    /// rate's `p` at `rho` by a percent.
    pub(super) fn beats(&self, best: &UltimateSolve, p: &DMatrix<f64>, rho: f64, k: usize) -> bool {
        best.estimate < 0.99 * self.estimate(p, k, rho)
    }
}

impl UltimateSolve {
    /// The candidate to prove: the P scaled to λmin = 1, with its `c`.
    pub(super) fn candidate(&self) -> (DMatrix<f64>, f64) {
        (normalised(self.q.clone()), self.c)
    }
}

/// One solve of the ultimate bound's search for a component.
pub(super) struct UltimateSolve {
    /// The P found.
    q: DMatrix<f64>,
    /// The `c` it shows at the fine grid.
    c: f64,
    /// Its estimated bound on the component.
    estimate: f64,
}

/// P scaled to λmin = 1, so the interval test's margins are relative.
fn normalised(p: DMatrix<f64>) -> DMatrix<f64> {
    let lmin = p.symmetric_eigenvalues().min();
    p / lmin
}
