//! A small dense solver for linear matrix inequalities, exact PSD constraints (no SDD
//! approximation, no BLAS): minimise `cᵀx` subject to
//! `G_j(x) = G_j0 + Σ_k x_k G_jk ⪰ 0` for a few hundred blocks of a few rows each —
//! the polytopic Lyapunov LMIs of U (docs/theory.md section 8).
//!
//! The method is the log-barrier path-following method: for growing s, Newton's method
//! on the self-concordant `f_s(x) = s·cᵀx − Σ_j log det G_j(x)`. While the Newton
//! decrement λ is large, a backtracking line search from the full step (Armijo); where
//! the rounding of f_s hides its decrease, the damped step `x + Δ/(1 + λ)`, which never
//! leaves the domain in exact arithmetic. Every point is re-checked by a Cholesky
//! factorisation of every block.
//! At a centred point the duality gap is at most `ν/s`, `ν = Σ_j n_j`, and
//! `Z_j = G_j(x)⁻¹/s` are approximate dual matrices.
//!
//! Its answers are floating-point candidates only: every matrix a certificate keeps is
//! re-checked by the caller in interval arithmetic.

use nalgebra::DMatrix;

/// Factor by which s grows between centrings.
const GROWTH: f64 = 30.0;
/// `λ²/2` below which a point counts as centred.
const CENTRED: f64 = 1e-10;
/// Newton steps allowed in one solve, over all centrings.
const MAX_NEWTON: usize = 400;
/// Newton decrement below which the full step is taken.
const FULL_STEP: f64 = 0.25;

/// One block `G(x) = G0 + Σ_k x_k G_k`, symmetric `n × n`, stored row-major.
#[derive(Clone, Debug)]
struct Block {
    n: usize,
    g0: Vec<f64>,
    /// `G_k` for every variable k, each `n × n`, concatenated.
    gk: Vec<f64>,
}

impl Block {
    /// `G(x)`, row-major.
    fn value(&self, x: &[f64]) -> Vec<f64> {
        let mut g = Vec::new();
        self.value_into(x, &mut g);
        g
    }

    /// `G(x)`, row-major, into `g` (resized; the barrier's line search calls this for
    /// every block at every trial point, so it reuses one buffer).
    fn value_into(&self, x: &[f64], g: &mut Vec<f64>) {
        let nn = self.n * self.n;
        g.clear();
        g.extend_from_slice(&self.g0);
        for (k, &xk) in x.iter().enumerate() {
            if xk != 0.0 {
                for (gi, gk) in g.iter_mut().zip(&self.gk[k * nn..(k + 1) * nn]) {
                    *gi += xk * gk;
                }
            }
        }
    }
}

/// The constraints `G_j(x) ⪰ 0` over `m` variables.
#[derive(Clone, Debug)]
pub(crate) struct Lmi {
    m: usize,
    blocks: Vec<Block>,
}

/// Why a solve stopped without an answer.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum LmiFailure {
    /// The starting point is not strictly feasible.
    Start,
    /// Newton's system was singular, or a step could not stay in the domain.
    Numerical,
    /// The Newton step budget ran out.
    Budget,
}

/// A centred point of the barrier problem.
#[derive(Clone, Debug)]
pub(crate) struct Centred {
    /// The point (strictly feasible).
    pub x: Vec<f64>,
    /// The barrier parameter it is centred for.
    pub s: f64,
    /// The duality-gap bound `ν/s`.
    pub gap: f64,
}

impl Lmi {
    /// No blocks yet, over `m` variables.
    pub(crate) fn new(m: usize) -> Self {
        Lmi { m, blocks: Vec::new() }
    }

    /// Adds `G0 + Σ_k x_k G_k ⪰ 0`: `g0` is `n × n` row-major and `gk(k)` gives `G_k`.
    pub(crate) fn add_block(&mut self, n: usize, g0: Vec<f64>, gk: impl Fn(usize) -> Vec<f64>) {
        debug_assert_eq!(g0.len(), n * n);
        let mut all = Vec::with_capacity(self.m * n * n);
        for k in 0..self.m {
            let g = gk(k);
            debug_assert_eq!(g.len(), n * n);
            all.extend_from_slice(&g);
        }
        self.blocks.push(Block { n, g0, gk: all });
    }

    /// The barrier parameter `ν = Σ_j n_j`.
    pub(crate) fn nu(&self) -> f64 {
        self.blocks.iter().map(|b| b.n as f64).sum()
    }

    /// `G_j(x)`, row-major.
    pub(crate) fn block_at(&self, j: usize, x: &[f64]) -> Vec<f64> {
        self.blocks[j].value(x)
    }

    /// `−Σ_j log det G_j(x)`, or `None` when some block is not positive definite.
    fn barrier(&self, x: &[f64]) -> Option<f64> {
        let mut f = 0.0;
        let mut g = Vec::new();
        for b in &self.blocks {
            b.value_into(x, &mut g);
            f -= 2.0 * cholesky(b.n, &mut g)?;
        }
        Some(f)
    }

    /// `f_s(x) = s·cᵀx − Σ_j log det G_j(x)`, or `None` outside the domain.
    fn objective_checked(&self, c: &[f64], x: &[f64], s: f64) -> Option<f64> {
        let lin: f64 = c.iter().zip(x).map(|(a, b)| a * b).sum();
        self.barrier(x).map(|b| s * lin + b).filter(|f| f.is_finite())
    }

    /// `f_s(x)` at a point of the domain.
    fn objective(&self, c: &[f64], x: &[f64], s: f64) -> f64 {
        self.objective_checked(c, x, s).unwrap_or(f64::INFINITY)
    }

    /// Whether every block is positive definite at x (by floating-point Cholesky).
    pub(crate) fn strictly_feasible(&self, x: &[f64]) -> bool {
        self.barrier(x).is_some_and(f64::is_finite)
    }

    /// The gradient and Hessian of the barrier at x.
    fn derivatives(&self, x: &[f64]) -> Option<(Vec<f64>, DMatrix<f64>)> {
        let m = self.m;
        let mut grad = vec![0.0; m];
        // Upper triangle of the Hessian, row-major m × m.
        let mut hess = vec![0.0; m * m];
        let mut packed: Vec<f64> = Vec::new();
        for b in &self.blocks {
            // Fixed sizes let the compiler unroll the small products.
            match b.n {
                1 => accumulate::<1>(b, x, &mut grad, &mut hess, &mut packed)?,
                2 => accumulate::<2>(b, x, &mut grad, &mut hess, &mut packed)?,
                4 => accumulate::<4>(b, x, &mut grad, &mut hess, &mut packed)?,
                5 => accumulate::<5>(b, x, &mut grad, &mut hess, &mut packed)?,
                // The sampled LMIs of S: 4 + 3 and 6 + 3 states, and 4 + 6 (ℓ = 1).
                7 => accumulate::<7>(b, x, &mut grad, &mut hess, &mut packed)?,
                9 => accumulate::<9>(b, x, &mut grad, &mut hess, &mut packed)?,
                10 => accumulate::<10>(b, x, &mut grad, &mut hess, &mut packed)?,
                // The ultimate bound's [[P, e_k], [e_kᵀ, 1]] on the 7 × 7 loop: the
                // general algorithm, inlined with its size known.
                8 => accumulate_any(b, 8, x, &mut grad, &mut hess, &mut packed)?,
                n => accumulate_any(b, n, x, &mut grad, &mut hess, &mut packed)?,
            }
        }
        Some((grad, DMatrix::from_fn(m, m, |k, q| hess[k.min(q) * m + k.max(q)])))
    }

    /// Minimises `cᵀx` from the strictly feasible `x0`, starting at barrier parameter
    /// `s0` (or an estimate of the central one when `None`), until the gap bound is at
    /// most `gap` or `stop` (called at every centred point) says enough.
    pub(crate) fn minimise(
        &self,
        c: &[f64],
        x0: Vec<f64>,
        s0: Option<f64>,
        gap: f64,
        mut stop: impl FnMut(&Centred) -> bool,
    ) -> Result<Centred, LmiFailure> {
        if !self.strictly_feasible(&x0) {
            return Err(LmiFailure::Start);
        }
        let nu = self.nu();
        let mut x = x0;
        let mut steps = 0usize;
        let mut s = match s0 {
            Some(s) => s,
            None => {
                // The s that best centres x0: argmin over s of ‖s c + ∇φ‖ in H⁻¹.
                let (g, h) = self.derivatives(&x).ok_or(LmiFailure::Numerical)?;
                let ch = h.cholesky().ok_or(LmiFailure::Numerical)?;
                let hc = ch.solve(&nalgebra::DVector::from_column_slice(c));
                let cc: f64 = c.iter().zip(hc.iter()).map(|(a, b)| a * b).sum();
                let cg: f64 = g.iter().zip(hc.iter()).map(|(a, b)| a * b).sum();
                let s = -cg / cc;
                if s.is_finite() && s > 0.0 {
                    s
                } else {
                    1.0
                }
            }
        };
        loop {
            self.centre(c, &mut x, s, &mut steps)?;
            let point = Centred { x: x.clone(), s, gap: nu / s };
            if point.gap <= gap || stop(&point) {
                return Ok(point);
            }
            s *= GROWTH;
        }
    }

    /// Newton's method on `s·cᵀx + barrier(x)`, in place.
    fn centre(&self, c: &[f64], x: &mut [f64], s: f64, steps: &mut usize) -> Result<(), LmiFailure> {
        loop {
            if *steps >= MAX_NEWTON {
                return Err(LmiFailure::Budget);
            }
            *steps += 1;
            let (mut g, h) = self.derivatives(x).ok_or(LmiFailure::Numerical)?;
            for (gk, ck) in g.iter_mut().zip(c) {
                *gk += s * ck;
            }
            let ch = h.cholesky().ok_or(LmiFailure::Numerical)?;
            let dx = ch.solve(&nalgebra::DVector::from_column_slice(&g));
            let dec2: f64 = g.iter().zip(dx.iter()).map(|(a, b)| a * b).sum();
            if !dec2.is_finite() {
                return Err(LmiFailure::Numerical);
            }
            if dec2 / 2.0 <= CENTRED {
                return Ok(());
            }
            let lambda = dec2.max(0.0).sqrt();
            // Backtracking from the full step (Armijo on f_s); where the rounding of f
            // hides the decrease, the damped step `1/(1 + λ)`, which decreases f_s by
            // at least `λ − ln(1 + λ)` in exact arithmetic.
            let f0 = self.objective(c, x, s);
            let mut trial = vec![0.0; x.len()];
            let mut accepted = false;
            let mut tau = 1.0;
            let at = |tau: f64, trial: &mut Vec<f64>| {
                for ((t, xi), d) in trial.iter_mut().zip(x.iter()).zip(dx.iter()) {
                    *t = xi - tau * d;
                }
            };
            if lambda > FULL_STEP {
                for _ in 0..30 {
                    at(tau, &mut trial);
                    if let Some(f) = self.objective_checked(c, &trial, s) {
                        if f <= f0 - 0.25 * tau * dec2 {
                            accepted = true;
                            break;
                        }
                    }
                    tau *= 0.5;
                }
                if !accepted {
                    tau = 1.0 / (1.0 + lambda);
                }
            }
            if !accepted {
                let mut moved = false;
                for _ in 0..60 {
                    at(tau, &mut trial);
                    if self.strictly_feasible(&trial) {
                        moved = true;
                        break;
                    }
                    tau *= 0.5;
                }
                if !moved {
                    return Err(LmiFailure::Numerical);
                }
            }
            // A step too small to change x: as centred as floating point allows.
            if trial == x {
                return Ok(());
            }
            x.copy_from_slice(&trial);
        }
    }

    /// `Z_j = G_j(x)⁻¹ / s` at a centred point: approximate dual matrices, row-major.
    pub(crate) fn duals(&self, point: &Centred) -> Vec<Vec<f64>> {
        (0..self.blocks.len())
            .map(|j| {
                let n = self.blocks[j].n;
                let g = DMatrix::from_row_slice(n, n, &self.block_at(j, &point.x));
                let inv = g.try_inverse().unwrap_or_else(|| DMatrix::zeros(n, n)) / point.s;
                inv.transpose().as_slice().to_vec()
            })
            .collect()
    }
}

/// Adds one block's barrier derivatives at x: with `G = LLᵀ` and
/// `Ŵ_k = L⁻¹ G_k L⁻ᵀ`, `∂_k(−log det G) = −tr Ŵ_k` and
/// `∂_k∂_q(−log det G) = ⟨Ŵ_k, Ŵ_q⟩`. Ŵ_k is stored packed (upper triangle, the
/// off-diagonal entries scaled by √2) so that a plain dot product is the Frobenius one.
// The indices follow the formulas (triangular factors, packed storage).
#[allow(clippy::needless_range_loop)]
fn accumulate<const N: usize>(
    b: &Block,
    x: &[f64],
    grad: &mut [f64],
    hess: &mut [f64],
    packed: &mut Vec<f64>,
) -> Option<()> {
    let m = grad.len();
    let nn = N * N;
    let value = b.value(x);
    let g: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|j| value[i * N + j]));
    // L, then L⁻¹ (lower triangular).
    let mut l = [[0.0f64; N]; N];
    for j in 0..N {
        let mut d = g[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..N {
            let mut v = g[i][j];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            l[i][j] = v / l[j][j];
        }
    }
    let mut li = [[0.0f64; N]; N];
    for j in 0..N {
        li[j][j] = 1.0 / l[j][j];
        for i in j + 1..N {
            let mut v = 0.0;
            for k in j..i {
                v += l[i][k] * li[k][j];
            }
            li[i][j] = -v / l[i][i];
        }
    }
    let len = N * (N + 1) / 2;
    packed.clear();
    packed.resize(m * len, 0.0);
    let mut zero = vec![false; m];
    for k in 0..m {
        let gk = &b.gk[k * nn..(k + 1) * nn];
        if gk.iter().all(|v| *v == 0.0) {
            zero[k] = true;
            continue;
        }
        // T = G_k L⁻ᵀ, then Ŵ = L⁻¹ T (upper triangle).
        let mut t = [[0.0f64; N]; N];
        for i in 0..N {
            for j in 0..N {
                let mut v = 0.0;
                for a in 0..=j {
                    v += gk[i * N + a] * li[j][a];
                }
                t[i][j] = v;
            }
        }
        let out = &mut packed[k * len..(k + 1) * len];
        let mut idx = 0;
        let mut trace = 0.0;
        for i in 0..N {
            for j in i..N {
                let mut v = 0.0;
                for a in 0..=i {
                    v += li[i][a] * t[a][j];
                }
                if i == j {
                    trace += v;
                    out[idx] = v;
                } else {
                    out[idx] = v * std::f64::consts::SQRT_2;
                }
                idx += 1;
            }
        }
        grad[k] -= trace;
    }
    hessian_products(m, len, &packed[..], &zero, hess);
    Some(())
}

/// `hess[k·m + q] += ⟨W_k, W_q⟩` for `q ≥ k` over the nonzero rows of `packed` (m rows
/// of `len`). Two k by four q at a time: each product is summed in its own order, as a
/// plain dot product would (the same floats, tested against it), but the eight sums do
/// not wait for each other and share their loads. The pair's second row also gets its
/// product with the first row's q = k, below the diagonal, which is never read.
fn hessian_products(m: usize, len: usize, packed: &[f64], zero: &[bool], hess: &mut [f64]) {
    let live: Vec<usize> = (0..m).filter(|&k| !zero[k]).collect();
    let row = |q: usize| &packed[q * len..(q + 1) * len];
    let mut pairs = live.chunks_exact(2);
    for (a, ks) in (&mut pairs).enumerate() {
        let (w0, w1) = (row(ks[0]), row(ks[1]));
        let mut rest = live[2 * a..].chunks_exact(4);
        for qs in &mut rest {
            let mut acc = [[-0.0f64; 4]; 2];
            let (r0, r1, r2, r3) = (row(qs[0]), row(qs[1]), row(qs[2]), row(qs[3]));
            for e in 0..len {
                let (x0, x1) = (w0[e], w1[e]);
                let c = [r0[e], r1[e], r2[e], r3[e]];
                for j in 0..4 {
                    acc[0][j] += x0 * c[j];
                    acc[1][j] += x1 * c[j];
                }
            }
            for (j, &q) in qs.iter().enumerate() {
                hess[ks[0] * m + q] += acc[0][j];
                hess[ks[1] * m + q] += acc[1][j];
            }
        }
        for &q in rest.remainder() {
            let wq = row(q);
            hess[ks[0] * m + q] += w0.iter().zip(wq).map(|(a, b)| a * b).sum::<f64>();
            hess[ks[1] * m + q] += w1.iter().zip(wq).map(|(a, b)| a * b).sum::<f64>();
        }
    }
    // An odd row last: its only q is itself.
    for &k in pairs.remainder() {
        let wk = row(k);
        hess[k * m + k] += wk.iter().zip(wk).map(|(a, b)| a * b).sum::<f64>();
    }
}

/// [`accumulate`] for a block of any size.
#[inline(always)]
fn accumulate_any(
    b: &Block,
    n: usize,
    x: &[f64],
    grad: &mut [f64],
    hess: &mut [f64],
    packed: &mut Vec<f64>,
) -> Option<()> {
    let m = grad.len();
    let nn = n * n;
    let mut l = b.value(x);
    cholesky(n, &mut l)?;
    packed.clear();
    packed.resize(m * nn, 0.0);
    let mut y = vec![0.0; nn];
    for k in 0..m {
        y.copy_from_slice(&b.gk[k * nn..(k + 1) * nn]);
        lower_solve(n, &l, &mut y);
        transpose(n, &mut y);
        lower_solve(n, &l, &mut y);
        grad[k] -= (0..n).map(|i| y[i * n + i]).sum::<f64>();
        packed[k * nn..(k + 1) * nn].copy_from_slice(&y);
    }
    // Every row, zero or not: the plain dot products of each pair.
    hessian_products(m, nn, &packed[..], &vec![false; m], hess);
    Some(())
}

/// In-place Cholesky `A = LLᵀ` of a row-major `n × n` matrix (lower triangle of L
/// written, the upper one left); returns `Σ log L_ii`, or `None` when a pivot is not
/// positive.
#[inline(always)]
fn cholesky(n: usize, a: &mut [f64]) -> Option<f64> {
    let mut logdet = 0.0;
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let ljj = d.sqrt();
        a[j * n + j] = ljj;
        logdet += ljj.ln();
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / ljj;
        }
    }
    Some(logdet)
}

/// Solves `L Y = B` in place for the columns of the row-major `b`, with L the lower
/// triangle of `l`.
#[inline(always)]
fn lower_solve(n: usize, l: &[f64], b: &mut [f64]) {
    for col in 0..n {
        for i in 0..n {
            let mut v = b[i * n + col];
            for k in 0..i {
                v -= l[i * n + k] * b[k * n + col];
            }
            b[i * n + col] = v / l[i * n + i];
        }
    }
}

#[inline(always)]
fn transpose(n: usize, a: &mut [f64]) {
    for i in 0..n {
        for j in i + 1..n {
            a.swap(i * n + j, j * n + i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked products are the plain dot products, bit for bit, on the upper
    /// triangle of the live rows (zero rows skipped), for every count of rows.
    #[test]
    fn the_blocked_hessian_products_are_the_plain_dot_products() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for m in 1..12 {
            for len in [1, 3, 10, 45] {
                let packed: Vec<f64> = (0..m * len).map(|_| next() * 3.0).collect();
                let zero: Vec<bool> = (0..m).map(|k| k % 5 == 3).collect();
                let start: Vec<f64> = (0..m * m).map(|_| next()).collect();
                let mut hess = start.clone();
                hessian_products(m, len, &packed, &zero, &mut hess);
                for k in (0..m).filter(|&k| !zero[k]) {
                    for q in (k..m).filter(|&q| !zero[q]) {
                        let (wk, wq) = (&packed[k * len..(k + 1) * len], &packed[q * len..(q + 1) * len]);
                        let plain = start[k * m + q] + wk.iter().zip(wq).map(|(a, b)| a * b).sum::<f64>();
                        assert_eq!(
                            hess[k * m + q].to_bits(),
                            plain.to_bits(),
                            "m {m}, len {len}, ({k}, {q})"
                        );
                    }
                }
                for k in 0..m {
                    for q in k..m {
                        if zero[k] || zero[q] {
                            assert_eq!(hess[k * m + q].to_bits(), start[k * m + q].to_bits());
                        }
                    }
                }
            }
        }
    }

    /// min t subject to diag(t − a_i) ⪰ 0 written as 1×1 blocks: t* = max a_i.
    #[test]
    fn scalar_blocks_find_the_largest_entry() {
        let a = [0.3, -1.0, 2.5, 1.75];
        let mut lmi = Lmi::new(1);
        for &ai in &a {
            lmi.add_block(1, vec![-ai], |_| vec![1.0]);
        }
        let p = lmi.minimise(&[1.0], vec![10.0], None, 1e-8, |_| false).unwrap();
        assert!((p.x[0] - 2.5).abs() <= 1e-9, "{p:?}");
        // The duals sum to the objective's gradient (Σ Z_j = 1) and pick the active block.
        let z = lmi.duals(&p);
        assert!((z.iter().map(|z| z[0]).sum::<f64>() - 1.0).abs() < 1e-4);
        assert!(z[2][0] > 0.99);
    }

    /// min λ subject to λI − M ⪰ 0 for a symmetric 3×3 M: λ* = λmax(M), against
    /// nalgebra's symmetric eigenvalues.
    #[test]
    fn one_block_finds_the_largest_eigenvalue() {
        let m = nalgebra::Matrix3::new(2.0, -1.0, 0.5, -1.0, 3.0, 0.25, 0.5, 0.25, -4.0);
        let want = m.symmetric_eigenvalues().max();
        let mut lmi = Lmi::new(1);
        lmi.add_block(3, (-m).transpose().as_slice().to_vec(), |_| {
            nalgebra::Matrix3::<f64>::identity().as_slice().to_vec()
        });
        assert!(!lmi.strictly_feasible(&[want - 1e-6]));
        let p = lmi.minimise(&[1.0], vec![want + 10.0], None, 1e-11, |_| false).unwrap();
        assert!((p.x[0] - want).abs() <= 1e-9, "{} vs {want}", p.x[0]);
        assert!(matches!(
            lmi.minimise(&[1.0], vec![want - 1.0], None, 1e-9, |_| false),
            Err(LmiFailure::Start)
        ));
    }
}
