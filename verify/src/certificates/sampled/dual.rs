//! Forward-mode derivatives in interval arithmetic: an enclosure with its partials in
//! the six coordinates of a sub-box `(v̄, w̄, ϖ, s, v̄′, ω̄′)` (s the sample period or
//! the delay; v̄′, ω̄′ only in the dynamic loop), so the partials enclose the
//! derivative over the whole box; matrices of them; and the series
//! `φ₁(X) = Σ X^j/(j+1)!` with its tail bounded.

use nalgebra::DMatrix;

use formation_core::interval::Interval;

/// Coordinates of a sub-box: v̄, w̄, ϖ, the sampling coordinate, v̄′ and ω̄′.
pub(super) const VARS: usize = 6;
/// The tail of φ₁'s series allowed in an enclosure with partials ([`phi1`]).
const PARTIALS_TAIL: f64 = 1e-12;
/// Largest series order of φ₁.
const MAX_ORDER: i32 = 80;

/// An enclosure with its partial derivatives.
#[derive(Clone, Copy, Debug)]
/// `N` partials: [`VARS`] for the proof's enclosures, 0 for values alone (the centre
/// of a sub-box, the floating-point grids), which then cost no derivative work.
pub(super) struct Dual<const N: usize = VARS> {
    pub v: Interval,
    pub d: [Interval; N],
}

impl<const N: usize> Dual<N> {
    pub const ZERO: Dual<N> = Dual { v: Interval::ZERO, d: [Interval::ZERO; N] };

    pub fn constant(v: Interval) -> Dual<N> {
        Dual { v, d: [Interval::ZERO; N] }
    }

    /// The coordinate `k` over `v` (its partial is not tracked when `k ≥ N`: values
    /// alone).
    pub fn var(v: Interval, k: usize) -> Dual<N> {
        let mut d = [Interval::ZERO; N];
        if let Some(x) = d.get_mut(k) {
            *x = Interval::ONE;
        }
        Dual { v, d }
    }

    pub fn add(self, o: Dual<N>) -> Dual<N> {
        Dual { v: self.v + o.v, d: std::array::from_fn(|k| self.d[k] + o.d[k]) }
    }

    pub fn sub(self, o: Dual<N>) -> Dual<N> {
        Dual { v: self.v - o.v, d: std::array::from_fn(|k| self.d[k] - o.d[k]) }
    }

    pub fn mul(self, o: Dual<N>) -> Dual<N> {
        Dual { v: self.v * o.v, d: std::array::from_fn(|k| self.d[k] * o.v + self.v * o.d[k]) }
    }

    /// `1/x`, `∂(1/x) = −∂x/x²`.
    pub fn recip(self) -> Dual<N> {
        let r = Interval::ONE / self.v;
        let r2 = r.sqr();
        Dual { v: r, d: std::array::from_fn(|k| -(self.d[k] * r2)) }
    }

    pub fn scale(self, s: Interval) -> Dual<N> {
        Dual { v: self.v * s, d: std::array::from_fn(|k| self.d[k] * s) }
    }

    pub fn neg(self) -> Dual<N> {
        self.scale(-Interval::ONE)
    }

    /// Whether the value and every partial are exactly `[0, 0]`.
    fn is_zero(&self) -> bool {
        let z = |x: &Interval| x.lo() == 0.0 && x.hi() == 0.0;
        z(&self.v) && self.d.iter().all(z)
    }

    /// Whether the value or a partial is NaI.
    fn has_nai(&self) -> bool {
        self.v.is_nai() || self.d.iter().any(|x| x.is_nai())
    }
}

/// A dense matrix of [`Dual`]s.
#[derive(Clone, Debug)]
pub(super) struct DualMatrix<const N: usize = VARS> {
    pub rows: usize,
    pub cols: usize,
    e: Vec<Dual<N>>,
}

impl<const N: usize> DualMatrix<N> {
    pub fn zeros(rows: usize, cols: usize) -> Self {
        DualMatrix { rows, cols, e: vec![Dual::ZERO; rows * cols] }
    }

    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n, n);
        for i in 0..n {
            m.set(i, i, Dual::constant(Interval::ONE));
        }
        m
    }

    pub fn at(&self, i: usize, j: usize) -> Dual<N> {
        self.e[i * self.cols + j]
    }

    pub fn set(&mut self, i: usize, j: usize, x: Dual<N>) {
        self.e[i * self.cols + j] = x;
    }

    /// Adds `m` into the block at `(r0, c0)`.
    pub fn add_block(&mut self, r0: usize, c0: usize, m: &DualMatrix<N>) {
        for i in 0..m.rows {
            for j in 0..m.cols {
                let x = self.at(r0 + i, c0 + j).add(m.at(i, j));
                self.set(r0 + i, c0 + j, x);
            }
        }
    }

    pub fn mul(&self, o: &DualMatrix<N>) -> DualMatrix<N> {
        // An exactly zero factor (F's structure, the identity's off-diagonal) adds
        // exactly [0, 0] (0·∞ is 0 here), so it is skipped, unless a NaI would have
        // spread through it.
        let skip = !self.e.iter().chain(&o.e).any(Dual::has_nai);
        let zero = |m: &DualMatrix<N>| -> Vec<bool> { m.e.iter().map(|x| skip && x.is_zero()).collect() };
        let (za, zb) = (zero(self), zero(o));
        let mut out = Self::zeros(self.rows, o.cols);
        for i in 0..self.rows {
            for j in 0..o.cols {
                let mut s = Dual::ZERO;
                for k in 0..self.cols {
                    if za[i * self.cols + k] || zb[k * o.cols + j] {
                        continue;
                    }
                    s = s.add(self.at(i, k).mul(o.at(k, j)));
                }
                out.set(i, j, s);
            }
        }
        out
    }

    /// The block of `rows × cols` entries at `(r0, c0)`.
    pub fn block(&self, r0: usize, c0: usize, rows: usize, cols: usize) -> DualMatrix<N> {
        let mut out = Self::zeros(rows, cols);
        for i in 0..rows {
            for j in 0..cols {
                out.set(i, j, self.at(r0 + i, c0 + j));
            }
        }
        out
    }

    pub fn sub(&self, o: &DualMatrix<N>) -> DualMatrix<N> {
        self.add(&o.scale(-Interval::ONE))
    }

    pub fn add(&self, o: &DualMatrix<N>) -> DualMatrix<N> {
        let e = self.e.iter().zip(&o.e).map(|(a, b)| a.add(*b)).collect();
        DualMatrix { rows: self.rows, cols: self.cols, e }
    }

    pub fn scale(&self, s: Interval) -> DualMatrix<N> {
        DualMatrix { rows: self.rows, cols: self.cols, e: self.e.iter().map(|a| a.scale(s)).collect() }
    }

    /// Every entry times the scalar `s` (with the product rule).
    pub fn scale_dual(&self, s: Dual<N>) -> DualMatrix<N> {
        DualMatrix { rows: self.rows, cols: self.cols, e: self.e.iter().map(|a| a.mul(s)).collect() }
    }

    /// Upper bounds of `‖·‖∞` (largest row sum of magnitudes) of the values and of
    /// each partial, over the box.
    fn norms(&self) -> (f64, [f64; N]) {
        let row_max = |f: &dyn Fn(&Dual<N>) -> Interval| {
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
pub(super) fn phi1<const N: usize>(x: &DualMatrix<N>) -> Option<DualMatrix<N>> {
    let n = x.rows;
    let (xn, dxn) = x.norms();
    if !xn.is_finite() || dxn.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let dmax = dxn.iter().fold(0.0f64, |a, b| a.max(*b));
    // The tail each entry's enclosure may carry: values alone feed the floating-point
    // searches and a box's centre, so they are summed to well below rounding; with
    // partials the series serves a centred form, whose remainder (the partials'
    // spread over the box) is far wider than this.
    let tolerance = if N == 0 { 1e-18 } else { PARTIALS_TAIL };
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
        let small = value_tail.hi() <= tolerance && d_tail.hi() * dmax <= tolerance;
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

/// `φ₁(X) = Σ_{j≥0} X^j/(j+1)!` in plain floating point, summed until the tail bound
/// of [`phi1`] (values alone) is below 1e-18 ‖·‖∞, and `None` where [`phi1`] gives up
/// (the series does not settle within its largest order): an estimate for ranking,
/// not an enclosure.
pub(super) fn phi1_float(x: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = x.nrows();
    let xn = x.row_iter().map(|r| r.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0f64, f64::max);
    if !xn.is_finite() {
        return None;
    }
    let mut sum = DMatrix::identity(n, n);
    let mut term = DMatrix::identity(n, n);
    // c = x^j/(j+1)! after order j.
    let mut c = 1.0;
    for j in 1..=MAX_ORDER {
        let jf = f64::from(j);
        term = &term * x / (jf + 1.0);
        sum += &term;
        c *= xn / (jf + 1.0);
        if jf + 3.0 <= 2.0 * xn {
            continue;
        }
        // The tail after order J = j, as in `phi1`.
        let tail = c * xn / (jf + 2.0) / (1.0 - xn / (jf + 3.0));
        let q = (jf + 2.0) * xn / ((jf + 1.0) * (jf + 3.0));
        if tail <= 1e-18 || j == MAX_ORDER {
            return (tail.is_finite() && q < 1.0).then_some(sum);
        }
    }
    None
}
