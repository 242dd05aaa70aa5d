//! The barrier's derivatives as they were computed one k at a time (rows of `Ŵ_k`
//! stored by k): the reference that the k-vectorised kernels of [`super`] are tested
//! against, bit for bit.

use nalgebra::DMatrix;

use super::{cholesky, lower_solve, transpose, Block, Lmi};

/// `G(x)` one k after another over every entry.
fn value(b: &Block, x: &[f64]) -> Vec<f64> {
    let nn = b.n * b.n;
    let mut g = b.g0.clone();
    for (k, &xk) in x.iter().enumerate() {
        if xk != 0.0 {
            for (gi, gk) in g.iter_mut().zip(&b.gk[k * nn..(k + 1) * nn]) {
                *gi += xk * gk;
            }
        }
    }
    g
}

/// [`Lmi::derivatives`] by the per-k kernels below.
pub(super) fn derivatives(lmi: &Lmi, x: &[f64]) -> Option<(Vec<f64>, DMatrix<f64>)> {
    let m = lmi.m;
    let mut grad = vec![0.0; m];
    let mut hess = vec![0.0; m * m];
    let mut packed: Vec<f64> = Vec::new();
    for b in &lmi.blocks {
        match b.n {
            1 => accumulate::<1>(b, x, &mut grad, &mut hess, &mut packed)?,
            2 => accumulate::<2>(b, x, &mut grad, &mut hess, &mut packed)?,
            4 => accumulate::<4>(b, x, &mut grad, &mut hess, &mut packed)?,
            5 => accumulate::<5>(b, x, &mut grad, &mut hess, &mut packed)?,
            7 => accumulate::<7>(b, x, &mut grad, &mut hess, &mut packed)?,
            9 => accumulate::<9>(b, x, &mut grad, &mut hess, &mut packed)?,
            10 => accumulate::<10>(b, x, &mut grad, &mut hess, &mut packed)?,
            n => accumulate_any(b, n, x, &mut grad, &mut hess, &mut packed)?,
        }
    }
    Some((grad, DMatrix::from_fn(m, m, |k, q| hess[k.min(q) * m + k.max(q)])))
}

/// Adds one block's barrier derivatives at x: with `G = LLᵀ` and
/// `Ŵ_k = L⁻¹ G_k L⁻ᵀ`, `∂_k(−log det G) = −tr Ŵ_k` and
/// `∂_k∂_q(−log det G) = ⟨Ŵ_k, Ŵ_q⟩`. Ŵ_k is stored packed (upper triangle, the
/// off-diagonal entries scaled by √2) so that a plain dot product is the Frobenius one.
// The indices follow the formulas (triangular factors, packed storage).
#[allow(clippy::needless_range_loop)]
pub(super) fn accumulate<const N: usize>(
    b: &Block,
    x: &[f64],
    grad: &mut [f64],
    hess: &mut [f64],
    packed: &mut Vec<f64>,
) -> Option<()> {
    let m = grad.len();
    let nn = N * N;
    let value = value(b, x);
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
pub(super) fn accumulate_any(
    b: &Block,
    n: usize,
    x: &[f64],
    grad: &mut [f64],
    hess: &mut [f64],
    packed: &mut Vec<f64>,
) -> Option<()> {
    let m = grad.len();
    let nn = n * n;
    let mut l = value(b, x);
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
