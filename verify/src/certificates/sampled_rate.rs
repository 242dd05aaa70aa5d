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
//! Proof over the p-box: branch and bound over sub-boxes B. On B, N is enclosed by a
//! centred form `N(p_c) + Σ_j J_j Δp_j + R` (J_j any matrices, here the midpoints of
//! the interval derivatives `[∂N/∂p_j](B)` from forward-mode AD in interval
//! arithmetic, R their spread times the box radii). Q is matrix-concave in N
//! (`NᵀPN` is matrix-convex for P ⪰ 0), so `Q ≻ 0` at the 8 vertices of the affine
//! part, each with the interval remainder, proves `Q ≻ 0` on B; each vertex by the
//! interval Cholesky test of section 8. P itself comes from floating point (Stein
//! solutions at sample points of the box); only the check is rigorous.

use nalgebra::DMatrix;

use formation_core::interval::Interval;
use formation_core::Cancel;

use super::cholesky::is_positive_definite;
use super::local_rate::Linearisation;
use super::socp::{constrain_sdd, Affine, AffineMatrix, Socp};
use crate::control::check;

/// Longest delay handled, in sample periods (the state has `4 + 3(ℓ + 1)` entries).
pub(crate) const MAX_DELAY_PERIODS: usize = 4;
/// Sub-boxes the branch and bound may examine per attempt.
const MAX_BOXES: usize = 40_000;
/// Bisections of one sub-box at most.
const MAX_DEPTH: u32 = 40;
/// Largest series order of φ₁.
const MAX_ORDER: i32 = 80;

/// An enclosure with its partial derivatives in `p = (v̄, w̄, ϖ)`: forward-mode AD
/// in interval arithmetic, so the partials enclose the derivative over a box.
#[derive(Clone, Copy, Debug)]
struct Dual {
    v: Interval,
    d: [Interval; 3],
}

impl Dual {
    const ZERO: Dual = Dual { v: Interval::ZERO, d: [Interval::ZERO; 3] };

    fn constant(v: Interval) -> Dual {
        Dual { v, d: [Interval::ZERO; 3] }
    }

    fn var(v: Interval, k: usize) -> Dual {
        let mut d = [Interval::ZERO; 3];
        d[k] = Interval::ONE;
        Dual { v, d }
    }

    fn add(self, o: Dual) -> Dual {
        Dual { v: self.v + o.v, d: std::array::from_fn(|k| self.d[k] + o.d[k]) }
    }

    fn mul(self, o: Dual) -> Dual {
        Dual { v: self.v * o.v, d: std::array::from_fn(|k| self.d[k] * o.v + self.v * o.d[k]) }
    }

    fn scale(self, s: Interval) -> Dual {
        Dual { v: self.v * s, d: std::array::from_fn(|k| self.d[k] * s) }
    }

    fn neg(self) -> Dual {
        self.scale(-Interval::ONE)
    }
}

/// A dense matrix of [`Dual`]s.
#[derive(Clone, Debug)]
struct DualMatrix {
    rows: usize,
    cols: usize,
    e: Vec<Dual>,
}

impl DualMatrix {
    fn zeros(rows: usize, cols: usize) -> Self {
        DualMatrix { rows, cols, e: vec![Dual::ZERO; rows * cols] }
    }

    fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n, n);
        for i in 0..n {
            m.set(i, i, Dual::constant(Interval::ONE));
        }
        m
    }

    fn at(&self, i: usize, j: usize) -> Dual {
        self.e[i * self.cols + j]
    }

    fn set(&mut self, i: usize, j: usize, x: Dual) {
        self.e[i * self.cols + j] = x;
    }

    fn mul(&self, o: &DualMatrix) -> DualMatrix {
        let mut out = Self::zeros(self.rows, o.cols);
        for i in 0..self.rows {
            for j in 0..o.cols {
                let mut s = Dual::ZERO;
                for k in 0..self.cols {
                    s = s.add(self.at(i, k).mul(o.at(k, j)));
                }
                out.set(i, j, s);
            }
        }
        out
    }

    fn add(&self, o: &DualMatrix) -> DualMatrix {
        let e = self.e.iter().zip(&o.e).map(|(a, b)| a.add(*b)).collect();
        DualMatrix { rows: self.rows, cols: self.cols, e }
    }

    fn scale(&self, s: Interval) -> DualMatrix {
        DualMatrix { rows: self.rows, cols: self.cols, e: self.e.iter().map(|a| a.scale(s)).collect() }
    }

    /// Upper bounds of `‖·‖∞` (largest row sum of magnitudes) of the values and of
    /// each partial, over the box.
    fn norms(&self) -> (f64, [f64; 3]) {
        let row_max = |f: &dyn Fn(&Dual) -> Interval| {
            (0..self.rows)
                .map(|i| {
                    (0..self.cols)
                        .fold(Interval::ZERO, |s, j| s + Interval::point(f(&self.at(i, j)).mag()))
                        .hi()
                })
                .fold(0.0f64, f64::max)
        };
        (row_max(&|x| x.v), std::array::from_fn(|k| row_max(&|x| x.d[k])))
    }
}

/// `φ₁(X) = Σ_{j≥0} X^j/(j+1)!` enclosed with its partials, the series truncated at
/// order J with the tail bounded in `‖·‖∞` (so entrywise):
/// `Σ_{j>J} x^j/(j+1)! ≤ x^{J+1}/(J+2)! / (1 − x/(J+3))` for the value and
/// `Σ_{j>J} j x^{j−1} dx/(j+1)! ≤ dx (J+1)x^J/(J+2)! / (1 − (J+2)x/((J+1)(J+3)))`
/// for each partial (`‖∂X^j‖ ≤ j‖X‖^{j−1}‖∂X‖`), `x ≥ ‖X‖∞`, `dx ≥ ‖∂X‖∞` over the box.
/// `None` when the series does not settle (x too large).
fn phi1(x: &DualMatrix) -> Option<DualMatrix> {
    let n = x.rows;
    let (xn, dxn) = x.norms();
    if !xn.is_finite() || dxn.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let xi = Interval::point(xn);
    let mut sum = DualMatrix::identity(n);
    let mut term = DualMatrix::identity(n);
    // c = x^j/(j+1)! after order j, enclosed.
    let mut c = Interval::ONE;
    for j in 1..=MAX_ORDER {
        term = term.mul(x).scale(Interval::ONE / Interval::point(f64::from(j + 1)));
        sum = sum.add(&term);
        c = c * xi / Interval::point(f64::from(j + 1));
        let jf = f64::from(j);
        if jf + 3.0 <= 2.0 * xn {
            continue;
        }
        // The tail after order J = j.
        let next = c * xi / Interval::point(jf + 2.0); // x^{J+1}/(J+2)!
        let value_tail = next / (Interval::ONE - xi / Interval::point(jf + 3.0));
        // (J+1) x^J/(J+2)! = c (J+1)/(J+2).
        let q = Interval::point(jf + 2.0) * xi / (Interval::point(jf + 1.0) * Interval::point(jf + 3.0));
        let d_tail = c * Interval::point(jf + 1.0) / Interval::point(jf + 2.0) / (Interval::ONE - q);
        let small =
            value_tail.hi() <= 1e-18 && d_tail.hi() * dxn.iter().fold(0.0f64, |a, b| a.max(*b)) <= 1e-18;
        if small || j == MAX_ORDER {
            if !(value_tail.hi().is_finite() && d_tail.hi().is_finite()) || q.hi() >= 1.0 {
                return None;
            }
            let tv = value_tail.hi();
            for e in &mut sum.e {
                e.v += Interval::new(-tv, tv);
                for (k, d) in e.d.iter_mut().enumerate() {
                    let t = (d_tail * Interval::point(dxn[k])).hi();
                    *d += Interval::new(-t, t);
                }
            }
            return Some(sum);
        }
    }
    None
}

/// The sampled loop of one robot: gains, p-box, T and D.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SampledLoop {
    /// Gains and the p-box of certificate U (its q-box is not used).
    pub lin: Linearisation,
    /// Sample period T > 0.
    pub period: f64,
    /// Delay D ≥ 0.
    pub delay: f64,
    /// ℓ = ⌊D/T⌋.
    pub ell: usize,
    /// `D' = D − ℓT`, enclosed.
    frac: Interval,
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
                "the delay is {r:.3} sample periods; S handles at most {} (a state of 4 + 3(ℓ + 1) entries)",
                MAX_DELAY_PERIODS + 1
            ),
            SetupError::Undecided => f.write_str(
                "delay / sample_period is within rounding of an integer: ℓ = ⌊D/T⌋ is not decided",
            ),
            SetupError::Range => f.write_str("sample_period must be > 0 and delay ≥ 0, both finite"),
        }
    }
}

impl SampledLoop {
    /// The loop at period `period` and delay `delay`.
    pub fn new(lin: Linearisation, period: f64, delay: f64) -> Result<Self, SetupError> {
        if !(period.is_finite() && period > 0.0 && delay.is_finite() && delay >= 0.0) {
            return Err(SetupError::Range);
        }
        let ratio = delay / period;
        if ratio >= (MAX_DELAY_PERIODS + 1) as f64 {
            return Err(SetupError::DelayTooLong(ratio));
        }
        let ell = ratio.floor() as usize;
        let t = Interval::point(period);
        // D' = D − ℓT, rigorously in [0, T): otherwise ℓ is not decided.
        let frac = if delay == 0.0 {
            Interval::ZERO
        } else {
            let f = Interval::point(delay) - t * Interval::point(ell as f64);
            if f.lo() < 0.0 && f.hi() > 0.0 || f.hi() >= period {
                // Exactly zero (D = ℓT in binary) is fine; a straddle is not.
                return Err(SetupError::Undecided);
            }
            f.intersect(Interval::new(0.0, period)).ok_or(SetupError::Undecided)?
        };
        Ok(SampledLoop { lin, period, delay, ell, frac })
    }

    /// The state dimension `4 + 3(ℓ + 1)`.
    pub fn dim(&self) -> usize {
        4 + 3 * (self.ell + 1)
    }

    /// F, G, K of section 10 at p (any enclosure).
    fn fgk(&self, p: [Dual; 3]) -> (DualMatrix, DualMatrix, DualMatrix) {
        let [v, w, varpi] = p;
        let c = |x: f64| Dual::constant(Interval::point(x));
        let l = &self.lin;
        let a = w.mul(varpi);
        let b = v.mul(varpi);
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

    /// `N = (M − I)/T` enclosed with its partials over the box p.
    fn n_matrix(&self, p: [Dual; 3]) -> Option<DualMatrix> {
        let (f, g, k) = self.fgk(p);
        let t = Interval::point(self.period);
        let inv_t = Interval::ONE / t;
        let ra = t - self.frac;
        let rb = self.frac;
        // (Φ − I)/T = F φ₁(FT).
        let phi_t = phi1(&f.scale(t))?;
        let phi_minus_i = f.mul(&phi_t);
        // Γ₀/T = ((T − D')/T) φ₁(F(T − D')) G.
        let fa = f.scale(ra);
        let phi_a = phi1(&fa)?;
        let gamma0 = phi_a.mul(&g).scale(ra * inv_t);
        // Γ₁/T = e^{F(T−D')} (D'/T) φ₁(F D') G, e^{X} = I + X φ₁(X).
        let exp_a = DualMatrix::identity(4).add(&fa.mul(&phi_a));
        let gamma1 = exp_a.mul(&phi1(&f.scale(rb))?).mul(&g).scale(rb * inv_t);
        let n = self.dim();
        let ell = self.ell;
        let slot = |s: usize| 4 + 3 * s;
        let mut out = DualMatrix::zeros(n, n);
        let put = |out: &mut DualMatrix, r0: usize, c0: usize, m: &DualMatrix| {
            for i in 0..m.rows {
                for j in 0..m.cols {
                    let x = out.at(r0 + i, c0 + j).add(m.at(i, j));
                    out.set(r0 + i, c0 + j, x);
                }
            }
        };
        // Row z: (Φ − I)/T z + Γ₀/T u_{k−ℓ} + Γ₁/T u_{k−ℓ−1}.
        put(&mut out, 0, 0, &phi_minus_i);
        if ell == 0 {
            // u_k = −K z_k acts at once.
            put(&mut out, 0, 0, &gamma0.mul(&k).scale(-Interval::ONE));
        } else {
            put(&mut out, 0, slot(ell - 1), &gamma0);
        }
        put(&mut out, 0, slot(ell), &gamma1);
        // Slot 0 (u_k): (−K z_k − u_{k−1})/T; slot s: (u_{k−s} − u_{k−s−1})/T.
        put(&mut out, slot(0), 0, &k.scale(-inv_t));
        let eye = DualMatrix::identity(3);
        for s in 0..=ell {
            put(&mut out, slot(s), slot(s), &eye.scale(-inv_t));
            if s > 0 {
                put(&mut out, slot(s), slot(s - 1), &eye.scale(inv_t));
            }
        }
        Some(out)
    }

    /// N at a point, in floating point (midpoints of the enclosure).
    pub fn n_at(&self, p: [f64; 3]) -> Option<DMatrix<f64>> {
        let m = self.n_matrix(p.map(|x| Dual::constant(Interval::point(x))))?;
        Some(DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid()))
    }

    /// The one-step map `M = I + T N` at a point, in floating point.
    pub fn m_at(&self, p: [f64; 3]) -> Option<DMatrix<f64>> {
        let n = self.n_at(p)?;
        Some(DMatrix::identity(n.nrows(), n.nrows()) + n * self.period)
    }

    /// The p-box.
    fn p_box(&self) -> [Interval; 3] {
        self.lin.p.map(|(lo, hi)| Interval::new(lo, hi))
    }

    /// Sample points of the p-box: `k` per axis (and w̄ = 0 when inside).
    fn grid(&self, k: usize) -> Vec<[f64; 3]> {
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

    /// The frozen spectral radius `max ρ(M(p))` over a grid of the p-box, with the p
    /// that attains it: a lower bound of what any common P must beat (floating point).
    pub fn frozen_radius(&self) -> Option<(f64, [f64; 3])> {
        let mut best: Option<(f64, [f64; 3])> = None;
        for p in self.grid(9) {
            let m = self.m_at(p)?;
            let r = m.complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0f64, f64::max);
            if best.is_none_or(|(b, _)| r > b) {
                best = Some((r, p));
            }
        }
        best
    }

    /// `c = (ρ² − 1)/T` that P shows at the points, in floating point: the largest
    /// generalised eigenvalue of `H = NᵀP + PN + T NᵀPN` against P.
    fn c_of(&self, p: &DMatrix<f64>, ns: &[DMatrix<f64>]) -> Option<f64> {
        let l = p.clone().cholesky()?.l();
        let li = l.try_inverse()?;
        let mut c = f64::NEG_INFINITY;
        for n in ns {
            let h = n.transpose() * p + p * n + n.transpose() * p * n * self.period;
            let m = &li * h * li.transpose();
            let m = (&m + m.transpose()) * 0.5;
            c = c.max(m.symmetric_eigen().eigenvalues.max());
        }
        Some(c)
    }

    /// The Stein solution `NᵀP + PN + T NᵀPN = −I` (that is `MᵀPM − P = −T I`).
    fn stein(&self, n: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let d = n.nrows();
        let nt = n.transpose();
        let eye = DMatrix::<f64>::identity(d, d);
        let op = nt.kronecker(&eye) + eye.kronecker(&nt) + nt.kronecker(&nt) * self.period;
        // vec(NᵀP) = (I ⊗ Nᵀ) vec P, vec(PN) = (Nᵀ ⊗ I) vec P, vec(NᵀPN) = (Nᵀ ⊗ Nᵀ) vec P.
        let rhs = -nalgebra::DVector::from_iterator(d * d, eye.iter().copied());
        let x = op.lu().solve(&rhs)?;
        let p = DMatrix::from_column_slice(d, d, x.as_slice());
        let p = (&p + p.transpose()) * 0.5;
        p.clone().cholesky().map(|_| p)
    }

    /// A candidate P and the `c` it shows at the fine grid, in floating point: the
    /// best of the Stein solution at the box centre, the sum of the Stein solutions at
    /// the grid points, and the SDD search ([`Self::sdd_search`]) started from them.
    fn candidate(&self, cancel: Option<&Cancel>) -> Result<(DMatrix<f64>, f64), String> {
        let pts = self.grid(3);
        let ns: Vec<DMatrix<f64>> = pts
            .iter()
            .map(|&p| self.n_at(p))
            .collect::<Option<_>>()
            .ok_or("the series for e^{FT} did not settle")?;
        let fine: Vec<DMatrix<f64>> = self.grid(5).into_iter().filter_map(|p| self.n_at(p)).collect();
        let centre = self.lin.p.map(|(lo, hi)| 0.5 * (lo + hi));
        let mut cands = Vec::new();
        if let Some(p) = self.n_at(centre).and_then(|n| self.stein(&n)) {
            cands.push(p);
        }
        let steins: Option<Vec<DMatrix<f64>>> = ns.iter().map(|n| self.stein(n)).collect();
        if let Some(ps) = steins {
            let d = self.dim();
            cands.push(ps.iter().fold(DMatrix::zeros(d, d), |a, p| a + p));
        }
        let rank = |cands: &[DMatrix<f64>]| {
            let mut best: Option<(DMatrix<f64>, f64)> = None;
            for p in cands {
                let Some(c) = self.c_of(p, &fine) else { continue };
                if best.as_ref().is_none_or(|(_, b)| c < *b) {
                    best = Some((p.clone(), c));
                }
            }
            best
        };
        let start =
            rank(&cands).ok_or("no positive definite Stein solution (a frozen M(p) is not Schur stable)")?;
        if let Some(p) = self.sdd_search(&start.0, &ns, cancel)? {
            cands.push(p);
        }
        let (p, c) = rank(&cands).ok_or("no candidate P")?;
        if c.is_nan() || c >= 0.0 {
            return Err(format!("no candidate P contracts at every sample point (c = {c:.3e})"));
        }
        // Scale P to λmin = 1, so the interval test's margins are relative.
        let lmin = p.clone().symmetric_eigen().eigenvalues.min();
        Ok((p / lmin, c))
    }

    /// The largest `α_S` on `[lo, cap]` for which the SDD inner approximation of
    /// `{P ⪰ I, cP − (N_sᵀP + PN_s) − T N_sᵀPN_s ⪰ 0 at every sample N_s}` is feasible
    /// (bisection), in the basis of `p0` (its Cholesky factor), then once more in the
    /// bases of the first answer's LMIs; its P. Floating point: a candidate only.
    fn sdd_search(
        &self,
        p0: &DMatrix<f64>,
        ns: &[DMatrix<f64>],
        cancel: Option<&Cancel>,
    ) -> Result<Option<DMatrix<f64>>, String> {
        let d = self.dim();
        let t = self.period;
        let cap = -self.frozen_radius().map_or(0.0, |(r, _)| r.ln()) / t;
        if cap.is_nan() || cap <= 0.0 {
            return Ok(None);
        }
        let c_of_alpha = |a: f64| (-2.0 * a * t).exp_m1() / t;
        // Coefficient matrices of each LMI in the symmetric basis E_ab, a ≤ b.
        let pairs: Vec<(usize, usize)> = (0..d).flat_map(|a| (a..d).map(move |b| (a, b))).collect();
        let unit = |a: usize, b: usize| {
            let mut e = DMatrix::<f64>::zeros(d, d);
            e[(a, b)] = 1.0;
            e[(b, a)] = 1.0;
            e
        };
        let h: Vec<Vec<DMatrix<f64>>> = ns
            .iter()
            .map(|n| {
                pairs
                    .iter()
                    .map(|&(a, b)| {
                        let e = unit(a, b);
                        n.transpose() * &e + &e * n + n.transpose() * &e * n * t
                    })
                    .collect()
            })
            .collect();
        let basis_of = |m: &DMatrix<f64>| -> Option<Vec<Vec<f64>>> {
            let m = (m + m.transpose()) * 0.5;
            let l = m.cholesky()?.l().try_inverse()?.transpose();
            Some((0..d).map(|i| (0..d).map(|j| l[(i, j)]).collect()).collect())
        };
        let lmi_value = |p: &DMatrix<f64>, s: usize, c: f64| {
            let mut q = p * c;
            for (k, &(a, b)) in pairs.iter().enumerate() {
                q -= &h[s][k] * p[(a, b)];
            }
            q
        };
        let solve = |c: f64,
                     bp: &Option<Vec<Vec<f64>>>,
                     bl: &[Option<Vec<Vec<f64>>>]|
         -> Result<Option<DMatrix<f64>>, String> {
            check(cancel).map_err(|_| "cancelled".to_string())?;
            let mut sp = Socp::new(pairs.len());
            // P − I.
            let pm: AffineMatrix = (0..d)
                .map(|i| {
                    (0..d)
                        .map(|j| {
                            let k = pairs.iter().position(|&q| q == (i.min(j), i.max(j))).unwrap_or(0);
                            let mut e = Affine::var(k, 1.0);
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
                let m: AffineMatrix = (0..d)
                    .map(|i| {
                        (0..d)
                            .map(|j| {
                                let mut e = Affine::default();
                                for (k, &(a, b)) in pairs.iter().enumerate() {
                                    // P = Σ x_k unit(a, b): P_ab = P_ba = x_k.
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
            Ok(sol.solved().then(|| {
                DMatrix::from_fn(d, d, |i, j| {
                    let k = pairs.iter().position(|&q| q == (i.min(j), i.max(j))).unwrap_or(0);
                    sol.x[k]
                })
            }))
        };
        let bisect = |lo: f64,
                      bp: &Option<Vec<Vec<f64>>>,
                      bl: &[Option<Vec<Vec<f64>>>]|
         -> Result<Option<(f64, DMatrix<f64>)>, String> {
            let Some(p) = solve(c_of_alpha(lo), bp, bl)? else { return Ok(None) };
            let mut best = (lo, p);
            let (mut a, mut b) = (lo, cap);
            for _ in 0..14 {
                if b - a <= 2e-3 * b {
                    break;
                }
                let m = 0.5 * (a + b);
                match solve(c_of_alpha(m), bp, bl)? {
                    Some(p) => {
                        best = (m, p);
                        a = m;
                    }
                    None => b = m,
                }
            }
            Ok(Some(best))
        };
        // Pass 1: every block in the basis of p0 (scaled so that p0 ⪰ 2I).
        let lmin = p0.clone().symmetric_eigen().eigenvalues.min();
        let p0 = p0 * (2.0 / lmin);
        let b0 = basis_of(&p0);
        let first = bisect(1e-6 * cap, &b0, &vec![b0.clone(); ns.len()])?;
        let Some((a1, p1)) = first else { return Ok(None) };
        // Pass 2: the bases of the first answer at half its rate.
        let half = c_of_alpha(0.5 * a1);
        let mut pm = p1.clone();
        for k in 0..d {
            pm[(k, k)] -= 0.5;
        }
        let bl: Vec<Option<Vec<Vec<f64>>>> =
            (0..ns.len()).map(|s| basis_of(&lmi_value(&p1, s, half))).collect();
        match bisect(0.5 * a1, &basis_of(&pm), &bl)? {
            Some((a2, p2)) if a2 > a1 => Ok(Some(p2)),
            _ => Ok(Some(p1)),
        }
    }
}

/// One failed sub-box of the branch and bound.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FailedBox {
    /// The sub-box of p = (v̄, w̄, ϖ).
    pub p_box: [(f64, f64); 3],
    /// Its depth.
    pub depth: u32,
}

/// The branch and bound's answer for one `c`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum BoxProof {
    /// `Q ≻ 0` on every sub-box.
    Proved {
        /// Sub-boxes proved.
        sub_boxes: usize,
        /// Deepest bisection.
        depth: u32,
    },
    /// A sub-box failed at the depth limit, or the budget ran out.
    Failed(FailedBox),
    /// The caller's flag stopped it.
    Cancelled,
}

/// The rigorous check of section 10: `cP − (NᵀP + PN) − T NᵀPN ≻ 0` for every N the
/// p-box allows, by branch and bound with the centred form and vertex argument of the
/// module doc, and P ≻ 0 — all by the interval Cholesky test.
pub(crate) fn prove(sl: &SampledLoop, p: &DMatrix<f64>, c: f64, cancel: Option<&Cancel>) -> BoxProof {
    let d = sl.dim();
    let pi: Vec<Vec<Interval>> =
        (0..d).map(|i| (0..d).map(|j| Interval::point(0.5 * (p[(i, j)] + p[(j, i)]))).collect()).collect();
    let whole = sl.p_box();
    let fail =
        |b: &[Interval; 3], depth| BoxProof::Failed(FailedBox { p_box: b.map(|x| (x.lo(), x.hi())), depth });
    if !is_positive_definite(&pi) {
        return fail(&whole, 0);
    }
    let mut stack = vec![(whole, 0u32)];
    let (mut done, mut deepest) = (0usize, 0u32);
    while let Some((b, depth)) = stack.pop() {
        if check(cancel).is_err() {
            return BoxProof::Cancelled;
        }
        done += 1;
        deepest = deepest.max(depth);
        match check_box(sl, &pi, c, &b) {
            Some(true) => continue,
            _ if depth >= MAX_DEPTH || done + stack.len() >= MAX_BOXES => return fail(&b, depth),
            Some(false) | None => {}
        }
        // Split where the box's variation is largest.
        let k = (0..3)
            .filter(|&k| b[k].width() > 0.0)
            .max_by(|&i, &j| (b[i].width() * scale(sl, i)).total_cmp(&(b[j].width() * scale(sl, j))));
        let Some(k) = k else { return fail(&b, depth) };
        let (lo, hi) = b[k].bisect();
        let (mut b1, mut b2) = (b, b);
        b1[k] = lo;
        b2[k] = hi;
        stack.push((b1, depth + 1));
        stack.push((b2, depth + 1));
    }
    BoxProof::Proved { sub_boxes: done, depth: deepest }
}

/// How strongly N varies with `p_k` (a fixed weight for choosing the split).
fn scale(sl: &SampledLoop, k: usize) -> f64 {
    let mid = sl.lin.p.map(|(lo, hi)| 0.5 * (lo + hi));
    // |∂(v̄ϖ)/∂v̄| = ϖ etc., plus the ε terms of K: a rough but fixed weight.
    match k {
        0 => mid[2].abs() + sl.lin.eps + 1.0,
        1 => mid[2].abs() + sl.lin.eps + 1.0,
        _ => mid[0].abs() + mid[1].abs(),
    }
}

/// `Some(true)` when `Q ≻ 0` is proved on the box b.
fn check_box(sl: &SampledLoop, pi: &[Vec<Interval>], c: f64, b: &[Interval; 3]) -> Option<bool> {
    let d = sl.dim();
    let centre: [f64; 3] = b.map(|x| x.mid());
    let radius: [f64; 3] =
        std::array::from_fn(|k| (b[k].hi() - centre[k]).max(centre[k] - b[k].lo()).next_up());
    let over = sl.n_matrix(std::array::from_fn(|k| Dual::var(b[k], k)))?;
    let at_c = sl.n_matrix(centre.map(|x| Dual::constant(Interval::point(x))))?;
    // W = N(p_c) + Σ_j ([∂N/∂p_j](B) − J_j)[−r_j, r_j], J_j the midpoints.
    let mut w = vec![vec![Interval::ZERO; d]; d];
    let mut jac = vec![vec![[0.0f64; 3]; d]; d];
    for i in 0..d {
        for j in 0..d {
            let e = over.at(i, j);
            let mut x = at_c.at(i, j).v;
            for k in 0..3 {
                let m = e.d[k].mid();
                jac[i][j][k] = m;
                x += (e.d[k] - Interval::point(m)) * Interval::new(-radius[k], radius[k]);
            }
            w[i][j] = x;
        }
    }
    let ci = Interval::point(c);
    let t = Interval::point(sl.period);
    for mask in 0..8u32 {
        let sigma: [f64; 3] =
            std::array::from_fn(|k| if mask >> k & 1 == 1 { radius[k] } else { -radius[k] });
        let nv: Vec<Vec<Interval>> = (0..d)
            .map(|i| {
                (0..d)
                    .map(|j| {
                        (0..3).fold(w[i][j], |x, k| {
                            x + Interval::point(jac[i][j][k]) * Interval::point(sigma[k])
                        })
                    })
                    .collect()
            })
            .collect();
        // PN, then Q = cP − (NᵀP + PN) − T Nᵀ(PN).
        let pn: Vec<Vec<Interval>> = (0..d)
            .map(|i| (0..d).map(|j| (0..d).fold(Interval::ZERO, |s, k| s + pi[i][k] * nv[k][j])).collect())
            .collect();
        let q: Vec<Vec<Interval>> = (0..d)
            .map(|i| {
                (0..d)
                    .map(|j| {
                        let ntpn = (0..d).fold(Interval::ZERO, |s, k| s + nv[k][i] * pn[k][j]);
                        ci * pi[i][j] - (pn[j][i] + pn[i][j]) - t * ntpn
                    })
                    .collect()
            })
            .collect();
        if !is_positive_definite(&q) {
            return Some(false);
        }
    }
    Some(true)
}

/// A certified sampled rate for one robot.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SampledRate {
    /// Certified `ρ` (an upper bound): `MᵀPM ⪯ ρ²P` for every transition.
    pub rho: f64,
    /// `α_S = −ln ρ / T` (a lower bound).
    pub alpha_s: f64,
    /// The P that proves it (λmin(P) = 1 in floating point).
    pub p: DMatrix<f64>,
    /// Sub-boxes of the proof.
    pub sub_boxes: usize,
    /// Deepest bisection.
    pub depth: u32,
    /// The frozen spectral radius over a grid of the p-box (floating point) and its p.
    pub frozen_radius: (f64, [f64; 3]),
    /// A candidate, not certified: `α_S` P shows at the grid points in floats.
    pub candidate_alpha_s: f64,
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
        failed: Option<FailedBox>,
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

/// `(ρ, α_S)` certified by `c`: `ρ = sqrt(1 + cT)` rounded up, `α_S = −ln(1 + cT)/(2T)`
/// rounded down.
fn rate_of(c: f64, period: f64) -> (f64, f64) {
    let r2 = Interval::ONE + Interval::point(c) * Interval::point(period);
    let rho = r2.sqrt().hi();
    let alpha = (-(r2.ln()) / (Interval::point(2.0) * Interval::point(period))).lo();
    (rho, alpha)
}

/// Certificate S for one robot's sampled loop.
pub(crate) fn certify(sl: &SampledLoop, cancel: Option<&Cancel>) -> Result<SampledRate, SampledFailure> {
    let frozen = sl.frozen_radius().ok_or_else(|| SampledFailure::NotProved {
        reason: "the series for e^{FT} did not settle on the p-box".into(),
        failed: None,
    })?;
    if frozen.0.is_nan() || frozen.0 >= 1.0 {
        return Err(SampledFailure::FrozenUnstable { radius: frozen.0, p: frozen.1 });
    }
    let (p, c_float) =
        sl.candidate(cancel).map_err(|reason| SampledFailure::NotProved { reason, failed: None })?;
    let candidate_alpha_s = -(1.0 + c_float * sl.period).ln() / (2.0 * sl.period);
    let mut last = None;
    for f in [0.995, 0.95, 0.8, 0.5, 0.2] {
        let c = c_float * f;
        let r = prove(sl, &p, c, cancel);
        match r {
            BoxProof::Proved { sub_boxes, depth } => {
                let (rho, alpha_s) = rate_of(c, sl.period);
                if !(rho < 1.0 && alpha_s > 0.0) {
                    break;
                }
                return Ok(SampledRate {
                    rho,
                    alpha_s,
                    p,
                    sub_boxes,
                    depth,
                    frozen_radius: frozen,
                    candidate_alpha_s,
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
        failed: last,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::certificates::local_rate::scenario1;

    /// F − GK = A(p) of section 8 U (the linearised law closes the loop of U).
    #[test]
    fn f_minus_gk_is_a_of_u() {
        let lin = scenario1(2.3, 1.7, 0.4);
        let sl = SampledLoop::new(lin, 0.05, 0.0).unwrap();
        for p in sl.grid(3) {
            let (f, g, k) = sl.fgk(p.map(|x| Dual::constant(Interval::point(x))));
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
        let (f, g, k) = sl.fgk(p.map(|x| Dual::constant(Interval::point(x))));
        let fl = |m: &DualMatrix| DMatrix::from_fn(m.rows, m.cols, |i, j| m.at(i, j).v.mid());
        let (f, g, k) = (fl(&f), fl(&g), fl(&k));
        let block = |r: f64| {
            let mut a = DMatrix::<f64>::zeros(7, 7);
            a.view_mut((0, 0), (4, 4)).copy_from(&(&f * r));
            a.view_mut((0, 4), (4, 3)).copy_from(&(&g * r));
            a.exp()
        };
        let t = sl.period;
        let frac = sl.delay - sl.ell as f64 * t;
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

    /// Fig. 4 with the tuned gains (2, 1, 0.5) at T = 50 ms, D = 10 ms (issue 17's
    /// kinematic sampled example: frozen spectral radius about 0.9967, α_S ≈ 0.067).
    fn fig4_tuned_sampled() -> SampledLoop {
        SampledLoop::new(scenario1(2.0, 1.0, 0.5), 0.05, 0.01).unwrap()
    }

    /// Its certificate, computed once for the tests that use it.
    fn fig4_tuned_sampled_rate() -> &'static SampledRate {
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
            let over = sl.n_matrix(std::array::from_fn(|k| Dual::var(b[k], k))).unwrap();
            let n = sl.dim();
            for corner in 0..8u32 {
                let p: [f64; 3] = std::array::from_fn(|k| if corner >> k & 1 == 1 { b[k].hi() } else { b[k].lo() });
                let at = sl.n_at(p).unwrap();
                for i in 0..n {
                    for j in 0..n {
                        proptest::prop_assert!(over.at(i, j).v.contains(at[(i, j)]));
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
        let c = (rho * rho - 1.0) / sl.period;
        assert!(matches!(prove(&sl, &r.p, c, None), BoxProof::Failed(_)));
        // A P that is not a Lyapunov matrix fails too.
        let eye = DMatrix::identity(sl.dim(), sl.dim());
        assert!(matches!(prove(&sl, &eye, 0.5 * c, None), BoxProof::Failed(_)));
        // A set flag stops the proof.
        let cancel = Cancel::new();
        cancel.cancel();
        assert_eq!(prove(&sl, &r.p, 0.5 * c, Some(&cancel)), BoxProof::Cancelled);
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
}
