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
    /// The k whose `G_k` is not zero, ascending.
    live: Vec<usize>,
    /// The same entries by entry, then by live k: `gkt[e·S + i] = G_{live[i]}[e]`,
    /// zero for `i ≥ live.len()`, so that the barrier's congruences run across k in
    /// vectors of [`LANES`].
    gkt: Vec<f64>,
    /// `S`: `live.len()` rounded up to a multiple of [`LANES`].
    stride: usize,
}

impl Block {
    /// `G(x)`, row-major.
    fn value(&self, x: &[f64]) -> Vec<f64> {
        let mut g = Vec::new();
        self.value_into(x, &mut g);
        g
    }

    formation_core::wide_twin! {
        /// `G(x)`, row-major, into `g` (resized; the barrier's line search calls this
        /// for every block at every trial point, so it reuses one buffer). Each entry
        /// is `G0 + x_0 G_0 + x_1 G_1 + …` summed in the order of k, skipping the
        /// `x_k = 0`.
        fn value_into(&self, x: &[f64], g: &mut Vec<f64>) = value_wide / value_body
    }

    #[inline(always)]
    fn value_body(&self, x: &[f64], g: &mut Vec<f64>) {
        const W: usize = 8;
        let nn = self.n * self.n;
        g.clear();
        g.extend_from_slice(&self.g0);
        let full = nn / W * W;
        // Eight entries at a time in registers; each sums in the order of k.
        for c in (0..full).step_by(W) {
            let mut acc: [f64; W] = g[c..c + W].try_into().expect("W entries");
            for (k, &xk) in x.iter().enumerate() {
                if xk != 0.0 {
                    let r: &[f64; W] = self.gk[k * nn + c..k * nn + c + W].try_into().expect("W entries");
                    for u in 0..W {
                        acc[u] += xk * r[u];
                    }
                }
            }
            g[c..c + W].copy_from_slice(&acc);
        }
        for (e, ge) in g.iter_mut().enumerate().skip(full) {
            for (k, &xk) in x.iter().enumerate() {
                if xk != 0.0 {
                    *ge += xk * self.gk[k * nn + e];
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
        let nn = n * n;
        let mut all = Vec::with_capacity(self.m * nn);
        for k in 0..self.m {
            let g = gk(k);
            debug_assert_eq!(g.len(), nn);
            all.extend_from_slice(&g);
        }
        let live: Vec<usize> =
            (0..self.m).filter(|&k| all[k * nn..(k + 1) * nn].iter().any(|v| *v != 0.0)).collect();
        let stride = live.len().div_ceil(LANES) * LANES;
        let gkt = (0..nn)
            .flat_map(|e| (0..stride).map(move |i| (i, e)))
            .map(|(i, e)| live.get(i).map_or(0.0, |&k| all[k * nn + e]))
            .collect();
        self.blocks.push(Block { n, g0, gk: all, live, gkt, stride });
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

    /// [`Lmi::barrier`] at x, keeping every block's factor in `into`.
    fn factor(&self, x: &[f64], into: &mut Factors) -> Option<f64> {
        into.x.clear();
        into.l.resize_with(self.blocks.len(), Vec::new);
        let mut f = 0.0;
        for (b, g) in self.blocks.iter().zip(&mut into.l) {
            b.value_into(x, g);
            f -= 2.0 * cholesky(b.n, g)?;
        }
        into.x.extend(x.iter().map(|v| v.to_bits()));
        into.barrier = f;
        Some(f)
    }

    /// `f_s(x) = s·cᵀx − Σ_j log det G_j(x)` from `barrier(x)`, or `None` outside the
    /// domain.
    fn objective_of(c: &[f64], x: &[f64], s: f64, barrier: Option<f64>) -> Option<f64> {
        let lin: f64 = c.iter().zip(x).map(|(a, b)| a * b).sum();
        barrier.map(|b| s * lin + b).filter(|f| f.is_finite())
    }

    /// Whether every block is positive definite at x (by floating-point Cholesky).
    #[cfg(test)]
    fn strictly_feasible(&self, x: &[f64]) -> bool {
        self.barrier(x).is_some_and(f64::is_finite)
    }

    /// The gradient and Hessian of the barrier at x, from the blocks' factors there
    /// when `known` holds them.
    fn derivatives(&self, x: &[f64], known: Option<&Factors>) -> Option<(Vec<f64>, DMatrix<f64>)> {
        let m = self.m;
        let mut grad = vec![0.0; m];
        // Upper triangle of the Hessian, row-major m × m.
        let mut hess = vec![0.0; m * m];
        let mut sc = Scratch::default();
        let mut own = Vec::new();
        for (j, b) in self.blocks.iter().enumerate() {
            let l: &[f64] = match known {
                Some(f) => &f.l[j],
                None => {
                    b.value_into(x, &mut own);
                    cholesky(b.n, &mut own)?;
                    &own
                }
            };
            // Fixed sizes let the compiler unroll the small products.
            match b.n {
                1 => accumulate::<1>(b, l, &mut grad, &mut hess, &mut sc),
                2 => accumulate::<2>(b, l, &mut grad, &mut hess, &mut sc),
                4 => accumulate::<4>(b, l, &mut grad, &mut hess, &mut sc),
                5 => accumulate::<5>(b, l, &mut grad, &mut hess, &mut sc),
                // The sampled LMIs of S: 4 + 3 and 6 + 3 states, and 4 + 6 (ℓ = 1).
                7 => accumulate::<7>(b, l, &mut grad, &mut hess, &mut sc),
                9 => accumulate::<9>(b, l, &mut grad, &mut hess, &mut sc),
                10 => accumulate::<10>(b, l, &mut grad, &mut hess, &mut sc),
                // The ultimate bound's [[P, e_k], [e_kᵀ, 1]] on the 7 × 7 loop: the
                // general algorithm, inlined with its size known.
                8 => accumulate_any(b, 8, l, &mut grad, &mut hess, &mut sc),
                n => accumulate_any(b, n, l, &mut grad, &mut hess, &mut sc),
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
        // The factors at x and at the line search's latest trial.
        let (mut at_x, mut at_trial) = (Factors::default(), Factors::default());
        if !self.factor(&x0, &mut at_x).is_some_and(f64::is_finite) {
            return Err(LmiFailure::Start);
        }
        let nu = self.nu();
        let mut x = x0;
        let mut steps = 0usize;
        let mut s = match s0 {
            Some(s) => s,
            None => {
                // The s that best centres x0: argmin over s of ‖s c + ∇φ‖ in H⁻¹.
                let (g, h) = self.derivatives(&x, Some(&at_x)).ok_or(LmiFailure::Numerical)?;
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
            self.centre(c, &mut x, s, &mut steps, (&mut at_x, &mut at_trial))?;
            let point = Centred { x: x.clone(), s, gap: nu / s };
            if point.gap <= gap || stop(&point) {
                return Ok(point);
            }
            s *= GROWTH;
        }
    }

    /// Newton's method on `s·cᵀx + barrier(x)`, in place. `at_x` holds the blocks'
    /// factors at x where they are known (those of the trial the line search
    /// accepted), `at_trial` those of its latest trial: a factor is computed once per
    /// point.
    fn centre(
        &self,
        c: &[f64],
        x: &mut [f64],
        s: f64,
        steps: &mut usize,
        (at_x, at_trial): (&mut Factors, &mut Factors),
    ) -> Result<(), LmiFailure> {
        loop {
            if *steps >= MAX_NEWTON {
                return Err(LmiFailure::Budget);
            }
            *steps += 1;
            let known = at_x.holds(x).then_some(&*at_x);
            let (mut g, h) = self.derivatives(x, known).ok_or(LmiFailure::Numerical)?;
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
            let barrier = match known {
                Some(f) => Some(f.barrier),
                None => self.barrier(x),
            };
            let f0 = Self::objective_of(c, x, s, barrier).unwrap_or(f64::INFINITY);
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
                    let barrier = self.factor(&trial, at_trial);
                    if let Some(f) = Self::objective_of(c, &trial, s, barrier) {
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
                    if self.factor(&trial, at_trial).is_some_and(f64::is_finite) {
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
            std::mem::swap(at_x, at_trial);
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

/// Every block's Cholesky factor at one point, with the barrier there: the line
/// search factors each trial, and the accepted one is where [`Lmi::derivatives`]
/// runs next (and the next line search starts), so they reuse its factors: the same
/// function of the same point, so the same floats.
#[derive(Default)]
struct Factors {
    /// The point's bits; empty when no factor is held.
    x: Vec<u64>,
    /// `barrier(x)`.
    barrier: f64,
    /// Per block, `G_j(x)` factored in place by [`cholesky`] (L in the lower triangle).
    l: Vec<Vec<f64>>,
}

impl Factors {
    /// Whether these are the factors at x.
    fn holds(&self, x: &[f64]) -> bool {
        !self.x.is_empty() && self.x.len() == x.len() && self.x.iter().zip(x).all(|(a, b)| *a == b.to_bits())
    }
}

/// Buffers of [`Lmi::derivatives`], reused from block to block.
#[derive(Default)]
struct Scratch {
    /// `L⁻¹`, row-major.
    li: Vec<f64>,
    /// `T_k = G_k L⁻ᵀ` for every live k, by entry then by k.
    t: Vec<f64>,
    /// The packed `Ŵ_k` for every live k, by entry then by k.
    w: Vec<f64>,
    /// `tr Ŵ_k` for every live k.
    trace: Vec<f64>,
    /// `0..m`: every k (the live ones of a block of any size).
    all: Vec<usize>,
    /// One `Ŵ_k` of a block of any size.
    y: Vec<f64>,
}

/// Adds one block's barrier derivatives at x from the factor `G(x) = LLᵀ` (L in the
/// lower triangle of the row-major `l`): with
/// `Ŵ_k = L⁻¹ G_k L⁻ᵀ`, `∂_k(−log det G) = −tr Ŵ_k` and
/// `∂_k∂_q(−log det G) = ⟨Ŵ_k, Ŵ_q⟩`. Ŵ_k is stored packed (upper triangle, the
/// off-diagonal entries scaled by √2) so that a plain dot product is the Frobenius one.
/// The k whose `G_k` is zero add nothing and are skipped.
// The indices follow the formulas (triangular factors).
#[allow(clippy::needless_range_loop)]
fn accumulate<const N: usize>(b: &Block, l: &[f64], grad: &mut [f64], hess: &mut [f64], sc: &mut Scratch) {
    // L⁻¹ (lower triangular) from L, the lower triangle of `l`.
    let l: [[f64; N]; N] =
        std::array::from_fn(|i| std::array::from_fn(|j| if j <= i { l[i * N + j] } else { 0.0 }));
    sc.li.clear();
    sc.li.resize(N * N, 0.0);
    for j in 0..N {
        sc.li[j * N + j] = 1.0 / l[j][j];
        for i in j + 1..N {
            let mut v = 0.0;
            for k in j..i {
                v += l[i][k] * sc.li[k * N + j];
            }
            sc.li[i * N + j] = -v / l[i][i];
        }
    }
    congruences(N, &sc.li, &b.gkt, b.stride, &mut sc.t, &mut sc.w, &mut sc.trace);
    for (&k, tr) in b.live.iter().zip(&sc.trace) {
        grad[k] -= tr;
    }
    hessian_products(grad.len(), N * (N + 1) / 2, &b.live, b.stride, &sc.w, hess);
}

formation_core::wide_twin! {
    /// `T_k = G_k L⁻ᵀ` and the packed upper triangle of `Ŵ_k = L⁻¹ T_k` with its
    /// trace, for every k of `gkt` at once ([`Block::gkt`]'s layout with `stride`,
    /// and so the outputs'): each entry is the sum, in the order of the formula, that
    /// a product of one k would compute, so the floats are that product's; the k run
    /// side by side in vectors.
    fn congruences(
        n: usize,
        li: &[f64],
        gkt: &[f64],
        stride: usize,
        t: &mut Vec<f64>,
        w: &mut Vec<f64>,
        trace: &mut Vec<f64>,
    ) = congruences_wide / congruences_body
}

#[inline(always)]
fn congruences_body(
    n: usize,
    li: &[f64],
    gkt: &[f64],
    stride: usize,
    t: &mut Vec<f64>,
    w: &mut Vec<f64>,
    trace: &mut Vec<f64>,
) {
    debug_assert_eq!(stride % LANES, 0);
    t.clear();
    t.resize(n * n * stride, 0.0);
    // T_ij = Σ_{a ≤ j} (G_k)_ia (L⁻¹)_ja: the rows (i, a) of gkt for a = 0..=j follow
    // each other.
    for i in 0..n {
        let g = &gkt[i * n * stride..(i + 1) * n * stride];
        for (j, out) in t[i * n * stride..(i + 1) * n * stride].chunks_exact_mut(stride).enumerate() {
            combine(out, &li[j * n..j * n + j + 1], g.chunks_exact(stride));
        }
    }
    // Ŵ_ij = Σ_{a ≤ i} (L⁻¹)_ia T_aj, i ≤ j: the rows (a, j) of T, n apart.
    w.clear();
    w.resize(n * (n + 1) / 2 * stride, 0.0);
    trace.clear();
    trace.resize(stride, 0.0);
    let mut outs = w.chunks_exact_mut(stride);
    for i in 0..n {
        let lrow = &li[i * n..i * n + i + 1];
        for j in i..n {
            let out = outs.next().expect("n(n + 1)/2 rows");
            combine(out, lrow, t[j * stride..].chunks_exact(stride).step_by(n));
            if i == j {
                for (tr, o) in trace.iter_mut().zip(out.iter()) {
                    *tr += *o;
                }
            } else {
                for o in out.iter_mut() {
                    *o *= std::f64::consts::SQRT_2;
                }
            }
        }
    }
}

/// The k of the barrier's kernels that run side by side.
const LANES: usize = 8;

/// `out[k] = Σ_a coef[a]·rows_a[k]`, summed from +0 in the order of a for each k,
/// [`LANES`] k at a time in registers (`out.len()` a multiple of it; the rows as long).
#[inline(always)]
fn combine<'r>(out: &mut [f64], coef: &[f64], rows: impl Iterator<Item = &'r [f64]> + Clone) {
    for (c, o) in out.chunks_exact_mut(LANES).enumerate() {
        let mut acc = [0.0f64; LANES];
        for (r, &l) in rows.clone().zip(coef) {
            let r: &[f64; LANES] = r[c * LANES..(c + 1) * LANES].try_into().expect("LANES entries");
            for u in 0..LANES {
                acc[u] += r[u] * l;
            }
        }
        o.copy_from_slice(&acc);
    }
}

formation_core::wide_twin! {
    /// `hess[k·m + q] += ⟨W_k, W_q⟩` for `q ≥ k` over the rows `live` of `w`, whose
    /// `len` entries are stored by entry, then by row (`w[e·stride + i]` is entry e of
    /// row `live[i]`). Each product is summed from −0 in the order of e, as a plain dot
    /// product would (the same floats, tested against it); two rows by eight, four or
    /// one q at a time, the q side by side in vectors. The pair's second row also gets
    /// its product with the first row, below the diagonal, which is never read.
    fn hessian_products(m: usize, len: usize, live: &[usize], stride: usize, w: &[f64], hess: &mut [f64]) =
        hessian_wide / hessian_body
}

#[inline(always)]
fn hessian_body(m: usize, len: usize, live: &[usize], stride: usize, w: &[f64], hess: &mut [f64]) {
    let rows = live.len();
    if rows == 0 {
        return;
    }
    debug_assert!(stride >= rows);
    let w = &w[..len * stride];
    let mut a = 0;
    while a + 1 < rows {
        let mut q = a;
        while q + 8 <= rows {
            pair_products::<8>(m, live, stride, w, a, q, hess);
            q += 8;
        }
        while q + 4 <= rows {
            pair_products::<4>(m, live, stride, w, a, q, hess);
            q += 4;
        }
        while q < rows {
            pair_products::<1>(m, live, stride, w, a, q, hess);
            q += 1;
        }
        a += 2;
    }
    // An odd row last: its only q is itself.
    if a < rows {
        let sum = w.chunks_exact(stride).fold(-0.0, |acc, r| acc + r[a] * r[a]);
        hess[live[a] * m + live[a]] += sum;
    }
}

/// The products of rows `a`, `a + 1` with rows `q..q + W` of [`hessian_body`].
#[inline(always)]
fn pair_products<const W: usize>(
    m: usize,
    live: &[usize],
    stride: usize,
    w: &[f64],
    a: usize,
    q: usize,
    hess: &mut [f64],
) {
    let mut acc = [[-0.0f64; W]; 2];
    for r in w.chunks_exact(stride) {
        let (x0, x1) = (r[a], r[a + 1]);
        let c: &[f64; W] = r[q..q + W].try_into().expect("W entries");
        for j in 0..W {
            acc[0][j] += x0 * c[j];
            acc[1][j] += x1 * c[j];
        }
    }
    for j in 0..W {
        hess[live[a] * m + live[q + j]] += acc[0][j];
        hess[live[a + 1] * m + live[q + j]] += acc[1][j];
    }
}

/// [`accumulate`] for a block of any size, by triangular solves: Ŵ_k whole (both
/// triangles, unscaled), every k.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // k indexes the gradient and the columns of Ŵ.
fn accumulate_any(b: &Block, n: usize, l: &[f64], grad: &mut [f64], hess: &mut [f64], sc: &mut Scratch) {
    let m = grad.len();
    let nn = n * n;
    sc.w.clear();
    sc.w.resize(m * nn, 0.0);
    sc.y.resize(nn, 0.0);
    for k in 0..m {
        sc.y.copy_from_slice(&b.gk[k * nn..(k + 1) * nn]);
        lower_solve(n, l, &mut sc.y);
        transpose(n, &mut sc.y);
        lower_solve(n, l, &mut sc.y);
        grad[k] -= (0..n).map(|i| sc.y[i * n + i]).sum::<f64>();
        for (e, v) in sc.y.iter().enumerate() {
            sc.w[e * m + k] = *v;
        }
    }
    // Every row, zero or not: the plain dot products of each pair.
    if sc.all.len() != m {
        sc.all = (0..m).collect();
    }
    hessian_products(m, nn, &sc.all, m, &sc.w, hess);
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
#[path = "lmi_reference.rs"]
mod reference;

#[cfg(test)]
mod tests {
    use super::*;

    /// A generator of uniform floats in [−0.5, 0.5).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// The blocked products are the plain dot products, bit for bit, on the upper
    /// triangle of the live rows (the other rows untouched), for every count of rows,
    /// in both builds.
    #[test]
    fn the_blocked_hessian_products_are_the_plain_dot_products() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        for m in 1..20 {
            for len in [1, 3, 10, 45] {
                let packed: Vec<f64> = (0..m * len).map(|_| next() * 3.0).collect();
                let live: Vec<usize> = (0..m).filter(|k| k % 5 != 3).collect();
                // Stored by entry with three columns of padding, which must not be read.
                let stride = live.len() + 3;
                let by_entry: Vec<f64> = (0..len)
                    .flat_map(|e| (0..stride).map(move |i| (i, e)))
                    .map(|(i, e)| live.get(i).map_or(f64::NAN, |&k| packed[k * len + e]))
                    .collect();
                let start: Vec<f64> = (0..m * m).map(|_| next()).collect();
                let mut hess = start.clone();
                hessian_products(m, len, &live, stride, &by_entry, &mut hess);
                let mut baseline = start.clone();
                hessian_body(m, len, &live, stride, &by_entry, &mut baseline);
                for k in 0..m {
                    for q in k..m {
                        let (wk, wq) = (&packed[k * len..(k + 1) * len], &packed[q * len..(q + 1) * len]);
                        let want = if live.contains(&k) && live.contains(&q) {
                            start[k * m + q] + wk.iter().zip(wq).map(|(a, b)| a * b).sum::<f64>()
                        } else {
                            start[k * m + q]
                        };
                        let at = format!("m {m}, len {len}, ({k}, {q})");
                        assert_eq!(hess[k * m + q].to_bits(), want.to_bits(), "{at}");
                        assert_eq!(baseline[k * m + q].to_bits(), want.to_bits(), "baseline {at}");
                    }
                }
            }
        }
    }

    /// The barrier's gradient and Hessian are those of the per-k formulation
    /// ([`reference`]), bit for bit, for every block size the dispatch names and two it
    /// does not, with zero `G_k` among the variables, in both builds of the kernels.
    #[test]
    fn the_derivatives_are_the_per_k_formulations() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for n in [1, 2, 3, 4, 5, 6, 7, 8, 9, 10] {
            for m in [1, 2, 7, 12, 46] {
                let mut lmi = Lmi::new(m);
                for _ in 0..3 {
                    // G0 = AAᵀ + n·I (positive definite at x = 0); G_k symmetric, every
                    // fourth zero.
                    let a: Vec<f64> = (0..n * n).map(|_| next()).collect();
                    let g0: Vec<f64> = (0..n * n)
                        .map(|e| {
                            let (i, j) = (e / n, e % n);
                            (0..n).map(|c| a[i * n + c] * a[j * n + c]).sum::<f64>()
                                + if i == j { n as f64 } else { 0.0 }
                        })
                        .collect();
                    let gk: Vec<Vec<f64>> = (0..m)
                        .map(|k| {
                            let r: Vec<f64> = (0..n * n).map(|_| next()).collect();
                            (0..n * n)
                                .map(|e| {
                                    if k % 4 == 1 {
                                        0.0
                                    } else {
                                        r[(e / n) * n + e % n] + r[(e % n) * n + e / n]
                                    }
                                })
                                .collect()
                        })
                        .collect();
                    lmi.add_block(n, g0, |k| gk[k].clone());
                }
                let x: Vec<f64> =
                    (0..m).map(|k| if k % 3 == 2 { 0.0 } else { 0.1 * next() / m as f64 }).collect();
                let (want_grad, want_hess) = reference::derivatives(&lmi, &x).expect("positive definite");
                // From the blocks' own factors, and from those the line search keeps.
                let mut factors = Factors::default();
                let barrier = lmi.factor(&x, &mut factors);
                assert!(factors.holds(&x));
                assert_eq!(barrier.map(f64::to_bits), lmi.barrier(&x).map(f64::to_bits), "n {n}, m {m}");
                for known in [None, Some(&factors)] {
                    let (grad, hess) = lmi.derivatives(&x, known).expect("positive definite");
                    for k in 0..m {
                        assert_eq!(grad[k].to_bits(), want_grad[k].to_bits(), "n {n}, m {m}, gradient {k}");
                        for q in 0..m {
                            let at = format!("n {n}, m {m}, ({k}, {q}), factors kept: {}", known.is_some());
                            assert_eq!(hess[(k, q)].to_bits(), want_hess[(k, q)].to_bits(), "{at}");
                        }
                    }
                }
                // The baseline builds of G(x) and the congruences compute the same floats.
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let b = &lmi.blocks[0];
                let mut sc = Scratch::default();
                let (mut value, mut baseline) = (Vec::new(), Vec::new());
                b.value_into(&x, &mut value);
                b.value_body(&x, &mut baseline);
                assert_eq!(bits(&value), bits(&baseline), "n {n}, m {m}: G(x)");
                let li: Vec<f64> = (0..n * n).map(|_| next()).collect();
                congruences(n, &li, &b.gkt, b.stride, &mut sc.t, &mut sc.w, &mut sc.trace);
                let wide = (bits(&sc.t), bits(&sc.w), bits(&sc.trace));
                congruences_body(n, &li, &b.gkt, b.stride, &mut sc.t, &mut sc.w, &mut sc.trace);
                assert_eq!(wide, (bits(&sc.t), bits(&sc.w), bits(&sc.trace)), "n {n}, m {m}");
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
