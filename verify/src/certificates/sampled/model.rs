//! The linearised sampled loop of one robot (docs/theory.md section 10): F, G, K and
//! `N = (M − I)/T`, enclosed over a sub-box of `(v̄, w̄, ϖ)` and of the sample period
//! or the delay.

use nalgebra::DMatrix;

use formation_core::interval::Interval;

use super::dual::{phi1, phi1_float, Dual, DualMatrix, VARS};
use super::dynamic::{self, DynamicModel};
use crate::certificates::local_rate::Linearisation;

/// Longest delay handled, in sample periods: `D < (MAX_DELAY_PERIODS + 1) T` (the
/// state has `4 + 3(ℓ + 1)` entries).
pub(crate) const MAX_DELAY_PERIODS: usize = 4;

/// Which of T and D the fourth coordinate of a sub-box ranges over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Sweep {
    /// The sample period (a point for the file's own T, D).
    Periods,
    /// The delay, at a fixed period.
    Delays,
    /// The sampling rate h = 1/T, at a fixed delay: N's input rows are affine in h
    /// (−K h, −I h), so a range of periods costs fewer sub-boxes than in T.
    Rates,
}

/// Which loop is sampled: the kinematic one (held v, ω, ṡᵢ) or the dynamic one (held
/// torques and ṡᵢ, ν_e in the state, [`dynamic`]).
// The loop is plain Copy data, copied with every sub-loop; boxing the model would
// cost that for 200 bytes.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Plant {
    /// `z = (x_e, y_e, θ_e, σ)`, `u = (δv, δω, δṡᵢ)`.
    Kinematic,
    /// `z = (x_e, y_e, θ_e, σ, v_e, ω_e)`, `u = (f_v, f_ω, δṡᵢ)`.
    Dynamic(DynamicModel),
}

/// The search and proof settings of a loop (floating-point guidance only: none of
/// them changes what a proof proves).
pub(super) struct Tuning {
    /// Fractions of the candidate's rate the proof tries, in order.
    pub ladder: &'static [f64],
    /// Grid points per axis for the LMIs of the candidate search.
    pub lmi_grid: usize,
    /// Grid points per axis for ranking the candidates.
    pub rank_grid: usize,
    /// The relative tolerance of the SDD bisection on α_S.
    pub bisection_tolerance: f64,
    /// Bisection steps of the SDD search's first pass (in the basis of a Stein
    /// solution; the later passes take up to 14).
    pub first_pass_steps: usize,
    /// Passes of the SDD search beyond the second, each in the bases of the last
    /// answer's LMIs.
    pub refinements: usize,
    /// Clarabel's tolerance for the solves of the search at the file's (T, D), when not
    /// its default (a margin's one feasibility solve keeps the default).
    pub solver_tolerance: Option<f64>,
    /// Fractions of its own candidate's rate at which a component of the ultimate
    /// bound is proved with its own P, in order (`super::refine_ultimate`).
    pub ultimate_ladder: &'static [f64],
}

impl Plant {
    /// The dynamic loop's 9 × 9 SDD solves dominate its search (its proof, in the
    /// basis of each sub-box's centre, takes 59 sub-boxes on EtsRo at 0.995), so its
    /// candidates are ranked on a coarser grid and the bisection stops sooner (2 LMI
    /// points per axis found no candidate on EtsRo).
    pub(super) fn tuning(&self) -> Tuning {
        const LADDER: &[f64] = &[0.995, 0.95, 0.8, 0.5, 0.2];
        match self {
            Plant::Kinematic => Tuning {
                ladder: LADDER,
                lmi_grid: 3,
                rank_grid: 5,
                bisection_tolerance: 2e-3,
                first_pass_steps: 14,
                refinements: 0,
                solver_tolerance: None,
                ultimate_ladder: &[0.995, 0.98, 0.9],
            },
            Plant::Dynamic(_) => Tuning {
                ladder: LADDER,
                lmi_grid: 3,
                rank_grid: 3,
                bisection_tolerance: 5e-2,
                first_pass_steps: 1,
                refinements: 2,
                solver_tolerance: Some(1e-6),
                // A sub-box of the dynamic loop costs ten of the kinematic one's.
                ultimate_ladder: &[0.98, 0.9],
            },
        }
    }

    /// Grid points per axis of the p-box for `tune`'s frozen caps, one cap per gain
    /// candidate: the dynamic loop's 9 × 9 maps are ranked on the corners (and w̄ = 0).
    pub(crate) fn cap_grid(&self) -> usize {
        match self {
            Plant::Kinematic => 3,
            Plant::Dynamic(_) => 2,
        }
    }

    /// The dimension of z.
    pub fn states(&self) -> usize {
        match self {
            Plant::Kinematic => 4,
            Plant::Dynamic(_) => 6,
        }
    }
}

/// The sampled loop of one robot: gains, p-box, and T, D (one of them possibly a range
/// within one band of ℓ = ⌊D/T⌋).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SampledLoop {
    /// Gains and the p-box of certificate U (its q-box is not used).
    pub lin: Linearisation,
    /// The loop.
    pub plant: Plant,
    /// Sample periods `[lo, hi]`, T > 0.
    pub period: (f64, f64),
    /// Delays `[lo, hi]`, D ≥ 0.
    pub delay: (f64, f64),
    /// ℓ = ⌊D/T⌋ on the whole range.
    pub ell: usize,
    /// The fourth coordinate.
    pub sweep: Sweep,
}

/// Why S could not be set up for a (T, D).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum SetupError {
    /// D ≥ (MAX_DELAY_PERIODS + 1) T.
    DelayTooLong(f64),
    /// D is within rounding of a multiple of T: ℓ is not decided by the arithmetic.
    Undecided,
    /// T or D out of range.
    Range,
}

impl std::fmt::Display for SetupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetupError::DelayTooLong(r) => write!(
                f,
                "the delay is {r:.3} sample periods; S handles less than {} (a state of 4 + 3(ℓ + 1) entries)",
                MAX_DELAY_PERIODS + 1
            ),
            SetupError::Undecided => {
                f.write_str("delay / sample_period is within rounding of an integer: ℓ = ⌊D/T⌋ is not decided")
            }
            SetupError::Range => f.write_str("sample_period must be > 0 and delay ≥ 0, both finite"),
        }
    }
}

/// Relative distance below the largest floating-point frozen radius within which the
/// radii are computed again from the enclosed maps ([`frozen_window`]): the maps agree
/// to about 1e-13 relative, so a simple eigenvalue's radius to about that, a double
/// one's to about its square root, 3e-7.
pub(crate) const FROZEN_WINDOW: f64 = 1e-6;

/// The indices among `floats` (floating-point frozen radii, `None` when one was not
/// found) whose radius lies within [`FROZEN_WINDOW`] of the largest: where the largest
/// radius of the enclosed maps lies, and the first point that attains it. Every one of
/// the `n` indices when a radius is missing or not finite.
pub(crate) fn frozen_window(floats: Option<&[f64]>, n: usize) -> Vec<usize> {
    match floats {
        Some(fl) if !fl.is_empty() && fl.iter().all(|r| r.is_finite()) => {
            let best = fl.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (0..fl.len()).filter(|&i| fl[i] >= best * (1.0 - FROZEN_WINDOW)).collect()
        }
        _ => (0..n).collect(),
    }
}

/// The largest modulus of the eigenvalues of `m`.
pub(crate) fn spectral_radius(m: DMatrix<f64>) -> f64 {
    m.complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0f64, f64::max)
}

impl SampledLoop {
    /// The loop at the file's period `period` and delay `delay`.
    pub fn new(lin: Linearisation, period: f64, delay: f64) -> Result<Self, SetupError> {
        if !(period.is_finite() && period > 0.0 && delay.is_finite() && delay >= 0.0) {
            return Err(SetupError::Range);
        }
        let ratio = delay / period;
        if ratio >= (MAX_DELAY_PERIODS + 1) as f64 {
            return Err(SetupError::DelayTooLong(ratio));
        }
        let ell = ratio.floor() as usize;
        if delay > 0.0 {
            // D' = D − ℓT, rigorously in [0, T): otherwise ℓ is not decided (exactly
            // zero, D = ℓT in binary, is fine).
            let f = Interval::point(delay) - Interval::point(period) * Interval::point(ell as f64);
            if f.lo() < 0.0 && f.hi() > 0.0 || f.hi() >= period || f.hi() < 0.0 {
                return Err(SetupError::Undecided);
            }
        }
        Ok(SampledLoop {
            lin,
            plant: Plant::Kinematic,
            period: (period, period),
            delay: (delay, delay),
            ell,
            sweep: Sweep::Periods,
        })
    }

    /// The loop for every delay of `delays` at `period`, with the model of band `ell`.
    /// The enclosures extend the band's formulas analytically to the whole range, so
    /// a proof covers exactly the delays of the range where the band's model holds,
    /// `ℓT ≤ D ≤ (ℓ + 1)T`.
    pub fn over_delays(
        lin: Linearisation,
        plant: Plant,
        period: f64,
        delays: (f64, f64),
        ell: usize,
    ) -> Self {
        SampledLoop { lin, plant, period: (period, period), delay: delays, ell, sweep: Sweep::Delays }
    }

    /// The loop for every period of `periods` at `delay`, with the model of band
    /// `ell` (valid where `ℓT ≤ D ≤ (ℓ + 1)T`, as for [`Self::over_delays`]).
    pub fn over_periods(
        lin: Linearisation,
        plant: Plant,
        periods: (f64, f64),
        delay: f64,
        ell: usize,
    ) -> Self {
        SampledLoop { lin, plant, period: periods, delay: (delay, delay), ell, sweep: Sweep::Rates }
    }

    /// The same loop for another plant.
    pub fn with_plant(self, plant: Plant) -> Self {
        SampledLoop { plant, ..self }
    }

    /// The state dimension `n + 3(ℓ + 1)`, n = 4 (kinematic) or 6 (dynamic).
    pub fn dim(&self) -> usize {
        self.plant.states() + 3 * (self.ell + 1)
    }

    /// The range of the fourth coordinate.
    pub fn sampling_range(&self) -> Interval {
        let (lo, hi) = match self.sweep {
            Sweep::Periods => self.period,
            Sweep::Delays => self.delay,
            // h = 1/T over [1/T_hi, 1/T_lo], rounded outward.
            Sweep::Rates => {
                let (a, b) = self.period;
                return (Interval::ONE / Interval::new(a, b)).hull(Interval::ONE / Interval::new(a, b));
            }
        };
        Interval::new(lo, hi)
    }

    /// The periods a sub-box with fourth coordinate `s` covers.
    pub fn periods_of(&self, s: Interval) -> Interval {
        match self.sweep {
            Sweep::Periods => s,
            Sweep::Delays => Interval::point(self.period.0),
            Sweep::Rates => Interval::ONE / s,
        }
    }

    /// T, 1/T and D' = D − ℓT as functions of the fourth coordinate `s` (with the
    /// partials it carries).
    fn scalars<const N: usize>(&self, s: Dual<N>) -> (Dual<N>, Dual<N>, Dual<N>) {
        let ell = Interval::point(self.ell as f64);
        let frac_at = |t: Dual<N>| {
            if self.delay.1 == 0.0 {
                Dual::ZERO
            } else {
                Dual::constant(Interval::point(self.delay.0)).sub(t.scale(ell))
            }
        };
        match self.sweep {
            Sweep::Periods => (s, s.recip(), frac_at(s)),
            Sweep::Rates => {
                let t = s.recip();
                (t, s, frac_at(t))
            }
            Sweep::Delays => {
                let t = Interval::point(self.period.0);
                let td = Dual::constant(t);
                (td, td.recip(), s.sub(Dual::constant(t * ell)))
            }
        }
    }

    /// F, G, K of section 10 at p (any enclosure): the kinematic ones, or the dynamic
    /// loop's built from them ([`dynamic::fgk`]).
    #[cfg(test)]
    pub(super) fn fgk<const N: usize>(
        &self,
        p: [Dual<N>; 3],
    ) -> (DualMatrix<N>, DualMatrix<N>, DualMatrix<N>) {
        self.fgk_in(p, None)
    }

    /// [`Self::fgk`] with `(v̄′, ω̄′)` given (sub-box coordinates); without them the
    /// dynamic loop takes its model's ranges as constants.
    pub(super) fn fgk_in<const N: usize>(
        &self,
        p: [Dual<N>; 3],
        primes: Option<[Dual<N>; 2]>,
    ) -> (DualMatrix<N>, DualMatrix<N>, DualMatrix<N>) {
        let kinematic = self.fgk_kinematic(p);
        match &self.plant {
            Plant::Kinematic => kinematic,
            Plant::Dynamic(m) => dynamic::fgk(m, p, primes, kinematic),
        }
    }

    /// The kinematic F, G, K at p.
    fn fgk_kinematic<const N: usize>(
        &self,
        p: [Dual<N>; 3],
    ) -> (DualMatrix<N>, DualMatrix<N>, DualMatrix<N>) {
        let [v, w, varpi] = p;
        let c = |x: f64| Dual::<N>::constant(Interval::point(x));
        let l = &self.lin;
        let a = w.mul(varpi);
        let b = v.mul(varpi);
        // (8) linearised: ẋ_e = w̄ϖ y_e + δv − v̄ δṡ, ẏ_e = −w̄ϖ x_e + v̄ϖ θ_e, θ̇_e = δω − w̄ δṡ, σ̇ = δṡ.
        let mut f = DualMatrix::zeros(4, 4);
        f.set(0, 1, a);
        f.set(1, 0, a.neg());
        f.set(1, 2, b);
        let mut g = DualMatrix::zeros(4, 3);
        g.set(0, 0, c(1.0));
        g.set(0, 2, v.neg());
        g.set(2, 1, c(1.0));
        g.set(2, 2, w.neg());
        g.set(3, 2, c(1.0));
        // (12), (18) and ṡᵢ = s̃̇ᵢ + ϖ of (16), (18) linearised: δv = −k1 x_e, δω = −v̄ϖ y_e − k2 θ_e,
        // δṡ = ε_ω(v̄ x_e + w̄ θ_e − γσ).
        let mut k = DualMatrix::zeros(3, 4);
        let eps = Interval::point(l.eps);
        k.set(0, 0, c(l.k1));
        k.set(1, 1, b);
        k.set(1, 2, c(l.k2));
        k.set(2, 0, v.scale(-eps));
        k.set(2, 2, w.scale(-eps));
        k.set(2, 3, Dual::constant(eps * Interval::point(l.gamma)));
        (f, g, k)
    }

    /// `N = (M − I)/T` enclosed with its partials over the sub-box `(p, s)`.
    pub(super) fn n_matrix<const N: usize>(&self, p: [Dual<N>; 3], s: Interval) -> Option<DualMatrix<N>> {
        self.n_matrix_in(p, None, Dual::var(s, 3))
    }

    /// [`Self::n_matrix`] over a whole sub-box `(v̄, w̄, ϖ, s, v̄′, ω̄′)` given as duals
    /// (each carrying the partials the caller tracks).
    pub(super) fn n_matrix_of<const N: usize>(&self, b: [Dual<N>; VARS]) -> Option<DualMatrix<N>> {
        let primes = matches!(self.plant, Plant::Dynamic(_)).then_some([b[4], b[5]]);
        self.n_matrix_in([b[0], b[1], b[2]], primes, b[3])
    }

    fn n_matrix_in<const N: usize>(
        &self,
        p: [Dual<N>; 3],
        primes: Option<[Dual<N>; 2]>,
        s: Dual<N>,
    ) -> Option<DualMatrix<N>> {
        let (f, g, k) = self.fgk_in(p, primes);
        let (t, inv_t, frac) = self.scalars(s);
        let ra = t.sub(frac);
        let rb = frac;
        let (wa, wb) = (ra.mul(inv_t), rb.mul(inv_t));
        let fa = f.scale_dual(ra);
        let phi_a = phi1(&fa)?;
        // e^{F(T−D')} φ₁(F D'), e^{X} = I + X φ₁(X).
        let nx = self.plant.states();
        let exp_a = DualMatrix::identity(nx).add(&fa.mul(&phi_a));
        let exp_phi_b = exp_a.mul(&phi1(&f.scale_dual(rb))?);
        // (Φ − I)/T = F φ₁(FT). With partials, Tφ₁(FT) = ∫₀ᵀ e^{Fr} dr split at T − D':
        // φ₁(FT) = ((T − D')/T) φ₁(F(T − D')) + (D'/T) e^{F(T−D')} φ₁(F D'), so the
        // longest series is not summed. Values alone (a box's centre, the searches'
        // floating-point grids) cost little and take the series itself, so the
        // searches see the floats they always saw.
        let phi_t = if N == 0 {
            phi1(&f.scale_dual(t))?
        } else {
            phi_a.scale_dual(wa).add(&exp_phi_b.scale_dual(wb))
        };
        let phi_minus_i = f.mul(&phi_t);
        // Γ₀/T = ((T − D')/T) φ₁(F(T − D')) G.
        let gamma0 = phi_a.mul(&g).scale_dual(wa);
        // Γ₁/T = e^{F(T−D')} (D'/T) φ₁(F D') G.
        let gamma1 = exp_phi_b.mul(&g).scale_dual(wb);
        Some(self.assemble(&phi_minus_i, &gamma0, &gamma1, &k, inv_t))
    }

    /// N from its blocks: `(Φ − I)/T`, `Γ₀/T`, `Γ₁/T`, K and 1/T, the state z followed
    /// by the ℓ + 1 held inputs.
    fn assemble<const N: usize>(
        &self,
        phi_minus_i: &DualMatrix<N>,
        gamma0: &DualMatrix<N>,
        gamma1: &DualMatrix<N>,
        k: &DualMatrix<N>,
        inv_t: Dual<N>,
    ) -> DualMatrix<N> {
        let nx = self.plant.states();
        let ell = self.ell;
        let slot = |s: usize| nx + 3 * s;
        let mut out = DualMatrix::zeros(self.dim(), self.dim());
        // Row z: (Φ − I)/T z + Γ₀/T u_{k−ℓ} + Γ₁/T u_{k−ℓ−1}.
        out.add_block(0, 0, phi_minus_i);
        if ell == 0 {
            // u_k = −K z_k acts at once.
            out.add_block(0, 0, &gamma0.mul(k).scale(-Interval::ONE));
        } else {
            out.add_block(0, slot(ell - 1), gamma0);
        }
        out.add_block(0, slot(ell), gamma1);
        // Slot 0 (u_k): (−K z_k − u_{k−1})/T; slot s: (u_{k−s} − u_{k−s−1})/T.
        let minus_inv_t = inv_t.neg();
        out.add_block(slot(0), 0, &k.scale_dual(minus_inv_t));
        let eye = DualMatrix::identity(3);
        for s in 0..=ell {
            out.add_block(slot(s), slot(s), &eye.scale_dual(minus_inv_t));
            if s > 0 {
                out.add_block(slot(s), slot(s - 1), &eye.scale_dual(inv_t));
            }
        }
        out
    }

    /// The midpoint of the fourth coordinate.
    fn mid_s(&self) -> f64 {
        self.sampling_range().mid()
    }

    /// The period at the midpoint of the fourth coordinate.
    pub fn mid_period(&self) -> f64 {
        self.periods_of(Interval::point(self.mid_s())).mid()
    }

    /// N at p (and the midpoint of the fourth coordinate), in floating point.
    pub fn n_at(&self, p: [f64; 3]) -> Option<DMatrix<f64>> {
        let m =
            self.n_matrix(p.map(|x| Dual::<0>::constant(Interval::point(x))), Interval::point(self.mid_s()))?;
        Some(DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid()))
    }

    /// The one-step map `M = I + T N` at p, in floating point.
    pub fn m_at(&self, p: [f64; 3]) -> Option<DMatrix<f64>> {
        let n = self.n_at(p)?;
        Some(DMatrix::identity(n.nrows(), n.nrows()) + n * self.mid_period())
    }

    /// [`Self::m_at`] (docs/theory.md section 10) in plain floating point: F, G, K and
    /// T, 1/T, D' from the midpoints of their enclosures at p, the series
    /// ([`phi1_float`]) and products in f64. Several times faster, and agrees with [`Self::m_at`] to rounding (tested);
    /// for `tune`'s ranking of candidate gains, which wants an estimate of many frozen
    /// maps, not an enclosure.
    pub fn m_at_float(&self, p: [f64; 3]) -> Option<DMatrix<f64>> {
        let point = |x: f64| Dual::<0>::constant(Interval::point(x));
        let (f, g, k) = self.fgk_in(p.map(point), None);
        let (t, inv_t, frac) = self.scalars(point(self.mid_s()));
        let mid = |m: &DualMatrix<0>| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
        let (f, g) = (mid(&f), mid(&g));
        let (t, inv_t_f, frac) = (t.v.mid(), inv_t.v.mid(), frac.v.mid());
        // As in `n_matrix_in` with values alone.
        let (ra, rb) = (t - frac, frac);
        let fa = &f * ra;
        let phi_a = phi1_float(&fa)?;
        let exp_a = DMatrix::identity(f.nrows(), f.nrows()) + &fa * &phi_a;
        let exp_phi_b = exp_a * phi1_float(&(&f * rb))?;
        let phi_minus_i = &f * phi1_float(&(&f * t))?;
        let gamma0 = &phi_a * &g * (ra * inv_t_f);
        let gamma1 = &exp_phi_b * &g * (rb * inv_t_f);
        let dual = |m: &DMatrix<f64>| {
            let mut d = DualMatrix::<0>::zeros(m.nrows(), m.ncols());
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    d.set(i, j, point(m[(i, j)]));
                }
            }
            d
        };
        let n = self.assemble(&dual(&phi_minus_i), &dual(&gamma0), &dual(&gamma1), &k, point(inv_t_f));
        let n = mid(&n);
        Some(DMatrix::identity(n.nrows(), n.nrows()) + n * self.mid_period())
    }

    /// The disturbance's input maps `e^{Fr}E` at p for r = 0 and r = T (E = G[:, 0..2],
    /// [`super::ultimate`]), in floating point, at the midpoint of the fourth
    /// coordinate and of (v̄′, ω̄′).
    pub fn disturbance_maps_at(&self, p: [f64; 3]) -> Option<[DMatrix<f64>; 2]> {
        let c = |x: f64| Dual::<0>::constant(Interval::point(x));
        let b = self.whole_box();
        let (f, g, _) = self.fgk_in(p.map(c), Some([c(b[4].mid()), c(b[5].mid())]));
        let n = self.plant.states();
        let e = g.block(0, 0, n, 2);
        let x = f.scale(Interval::point(self.mid_period()));
        let exp = DualMatrix::identity(n).add(&x.mul(&phi1(&x)?));
        let mid = |m: &DualMatrix<0>| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
        Some([mid(&e), mid(&exp.mul(&e))])
    }

    /// The whole box `(v̄, w̄, ϖ, s, v̄′, ω̄′)` (v̄′ = ω̄′ = 0 for the kinematic loop,
    /// which does not use them).
    pub fn whole_box(&self) -> [Interval; VARS] {
        let p = self.lin.p;
        let (vp, wp) = match &self.plant {
            Plant::Kinematic => ((0.0, 0.0), (0.0, 0.0)),
            Plant::Dynamic(m) => (m.v_prime, m.w_prime),
        };
        [
            Interval::new(p[0].0, p[0].1),
            Interval::new(p[1].0, p[1].1),
            Interval::new(p[2].0, p[2].1),
            self.sampling_range(),
            Interval::new(vp.0, vp.1),
            Interval::new(wp.0, wp.1),
        ]
    }

    /// Sample points of the p-box: `k` per axis (and w̄ = 0 when inside).
    pub fn grid(&self, k: usize) -> Vec<[f64; 3]> {
        let axis = |(lo, hi): (f64, f64), zero: bool| {
            let mut v: Vec<f64> = if k <= 1 || lo == hi {
                vec![0.5 * (lo + hi)]
            } else {
                (0..k).map(|i| lo + (hi - lo) * i as f64 / (k - 1) as f64).collect()
            };
            if zero && lo < 0.0 && hi > 0.0 && !v.contains(&0.0) {
                v.push(0.0);
            }
            v
        };
        let mut out = Vec::new();
        for &v in &axis(self.lin.p[0], false) {
            for &w in &axis(self.lin.p[1], true) {
                for &o in &axis(self.lin.p[2], false) {
                    out.push([v, w, o]);
                }
            }
        }
        out
    }

    /// The frozen spectral radius `max ρ(M(p))` over a grid of the p-box (at the
    /// midpoint of the fourth coordinate), with the p that attains it: a lower bound
    /// of what any common P must beat (floating point).
    pub fn frozen_radius(&self) -> Option<(f64, [f64; 3])> {
        self.frozen_radius_on(9)
    }

    /// [`Self::frozen_radius`] on a grid of `k` points per axis: the largest spectral
    /// radius of the maps [`Self::m_at`] and the first p (in grid order) that attains
    /// it; `None` when a map is not found.
    ///
    /// Computed with [`Self::m_at_float`] first, which equals [`Self::m_at`] to
    /// rounding (radii within 1e-9 relative, tested): the largest radius of the maps
    /// `m_at` lies among the points whose floating-point radius is within
    /// [`FROZEN_WINDOW`] of the floating-point largest ([`frozen_window`]), and only
    /// those are computed from the enclosed maps, so the answer is that of
    /// [`Self::m_at`] at every point.
    pub fn frozen_radius_on(&self, k: usize) -> Option<(f64, [f64; 3])> {
        let grid = self.grid(k);
        let floats: Option<Vec<f64>> =
            grid.iter().map(|&p| self.m_at_float(p).map(spectral_radius)).collect();
        let mut best: Option<(f64, [f64; 3])> = None;
        for i in frozen_window(floats.as_deref(), grid.len()) {
            let r = spectral_radius(self.m_at(grid[i])?);
            if best.is_none_or(|(b, _)| r > b) {
                best = Some((r, grid[i]));
            }
        }
        best
    }

    /// [`Self::frozen_radius_on`] from every point's enclosed map: what it stands for
    /// (tests).
    #[cfg(test)]
    pub(super) fn frozen_radius_enclosed_on(&self, k: usize) -> Option<(f64, [f64; 3])> {
        self.frozen_radius_by(k, Self::m_at)
    }

    /// [`Self::frozen_radius_on`] with the maps of [`Self::m_at_float`]: `tune`'s
    /// ranking of candidate gains.
    pub fn frozen_radius_float_on(&self, k: usize) -> Option<(f64, [f64; 3])> {
        self.frozen_radius_by(k, Self::m_at_float)
    }

    /// The largest spectral radius of `m_of(p)` over the grid of `k` points per axis,
    /// and the first p that attains it.
    fn frozen_radius_by(
        &self,
        k: usize,
        m_of: impl Fn(&Self, [f64; 3]) -> Option<DMatrix<f64>>,
    ) -> Option<(f64, [f64; 3])> {
        let mut best: Option<(f64, [f64; 3])> = None;
        for p in self.grid(k) {
            let r = spectral_radius(m_of(self, p)?);
            if best.is_none_or(|(b, _)| r > b) {
                best = Some((r, p));
            }
        }
        best
    }
}
