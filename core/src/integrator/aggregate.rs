//! The Newton linear algebra of blocks coupled through a few shared values: the
//! dynamic loop's structured solver ([`BlockAggregateNewton`]; docs/theory.md section 4, "How the robots couple").
//!
//! The state is `y = [y₁, …, y_N, y_c]`: N blocks `yᵢ ∈ ℝᴮ` and one coupling state
//! `y_c` last (the formation's s₀). The blocks see one another only through K shared
//! values `σ₀ … σ_{K−1}`: `σ₀ = y_c` itself, and the others are sums over the blocks,
//! each depending on the blocks and on the earlier shared values,
//!
//! ```text
//! σ_a = Σᵢ p_{a,i}(yᵢ, σ₀, …, σ_{a−1}),  a = 1 … K−1,
//! ẏᵢ = fᵢ(t, yᵢ, σ),   ẏ_c = f_c(t, σ).
//! ```
//!
//! (The dynamic loop: σ = (s₀, Q, Q̇) of (20) and its time derivative, through which
//! ṡ₀ = ϖ and s̈₀ reach every robot's α (30) and α̇.) By the chain rule,
//!
//! ```text
//! J = D + U Vᵀ,   D = blockdiag(∂fᵢ/∂yᵢ |_σ, 0),   U = [∂f/∂σ₀ … ∂f/∂σ_{K−1}],
//! V = [G₀ … G_{K−1}],   G₀ = e_c,   G_a = Σᵢ ∂p_{a,i}/∂y |_σ + Σ_{b<a} (Σᵢ ∂p_{a,i}/∂σ_b) G_b,
//! ```
//!
//! G_a being the total gradient of σ_a. `(μI − J)⁻¹` follows from per-block B×B LU
//! factorisations of `μI − Dᵢ` and the Woodbury formula (Golub and Van Loan, *Matrix
//! Computations*, 2.1.4) with a K×K capacitance matrix:
//!
//! ```text
//! Z = (μI − D)⁻¹ U,   C = I − VᵀZ,   x = y + Z C⁻¹ Vᵀ y,   y = (μI − D)⁻¹ b.
//! ```
//!
//! O(N B³) per factorisation and O(N B²) per solve, never an N×N matrix. The system
//! supplies only evaluations with σ frozen ([`BlockAggregateSystem`]); the solver
//! differences them: one base evaluation, B coloured ones (the k-th state of every
//! block at once: with σ frozen, block i's rates and parts see block i alone) and one
//! per shared value.

// Index loops mirror the formulas entry by entry.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Complex, DMatrix};

use super::newton::{exact_increment, NewtonSolver};
use super::small_lu::{Entry, InPlace, Real, SmallLu, Split};
use super::OdeSystem;
use crate::errors::NumericalFailure;

/// An [`OdeSystem`] of N blocks of `B` states and one coupling state last, whose
/// blocks are coupled only through `K` shared values, the first of them the coupling
/// state (see the module documentation).
pub trait BlockAggregateSystem<const B: usize, const K: usize>: OdeSystem {
    /// Writes `f(t, y)` into `dy` with the shared values held at `frozen` (computed
    /// from `y` if `None`), writes every block's parts `p_{a,i}` into `parts[i][a]`
    /// (for `a ≥ 1`, each computed with the earlier shared values as used; `parts[i][0]`
    /// is not read) and returns the shared values used.
    fn rhs_with_shared(
        &mut self,
        t: f64,
        y: &[f64],
        frozen: Option<&[f64; K]>,
        dy: &mut [f64],
        parts: &mut [[f64; K]],
    ) -> Result<[f64; K], NumericalFailure>;
}

/// A Jacobian `J = blockdiag(Dᵢ, 0) + U Vᵀ` of N blocks of `B` states and one
/// coupling state last, U and V of `K` columns (see the module documentation).
#[derive(Clone, Debug)]
pub struct BlockAggregateJacobian<const B: usize, const K: usize> {
    /// `Dᵢ = ∂fᵢ/∂yᵢ` with the shared values frozen, row-major.
    pub blocks: Vec<[[f64; B]; B]>,
    /// Block i's rows of U: `u[i][a] = ∂fᵢ/∂σ_a`.
    pub u: Vec<[[f64; B]; K]>,
    /// The coupling state's row of U: `∂f_c/∂σ_a`.
    pub u_last: [f64; K],
    /// Block i's entries of V: `g[i][a]` = the gradient of σ_a in yᵢ.
    pub g: Vec<[[f64; B]; K]>,
    /// The coupling state's entries of V: `∂σ_a/∂y_c` (1 for σ₀).
    pub g_last: [f64; K],
}

impl<const B: usize, const K: usize> BlockAggregateJacobian<B, K> {
    fn zeros(blocks: usize) -> Self {
        BlockAggregateJacobian {
            blocks: vec![[[0.0; B]; B]; blocks],
            u: vec![[[0.0; B]; K]; blocks],
            u_last: [0.0; K],
            g: vec![[[0.0; B]; K]; blocks],
            g_last: [0.0; K],
        }
    }

    /// The full matrix (for tests on small N: O(N²) memory).
    pub fn to_dense(&self) -> DMatrix<f64> {
        let n = self.blocks.len();
        let m = B * n + 1;
        let column = |cols: &[[[f64; B]; K]], last: &[f64; K], a: usize, r: usize| {
            if r == m - 1 {
                last[a]
            } else {
                cols[r / B][a][r % B]
            }
        };
        DMatrix::from_fn(m, m, |r, k| {
            let d =
                if r < m - 1 && k < m - 1 && r / B == k / B { self.blocks[r / B][r % B][k % B] } else { 0.0 };
            d + (0..K)
                .map(|a| column(&self.u, &self.u_last, a, r) * column(&self.g, &self.g_last, a, k))
                .sum::<f64>()
        })
    }

    /// The largest spectral radius of the diagonal blocks of J,
    /// `Dᵢ + Σ_a u[i][a] g[i][a]ᵀ` (for the dynamic loop: the fast, per-robot modes
    /// that limit an explicit method's step).
    pub fn block_spectral_radius(&self) -> f64 {
        let mut rho: f64 = 0.0;
        for i in 0..self.blocks.len() {
            let m = DMatrix::from_fn(B, B, |r, k| {
                self.blocks[i][r][k] + (0..K).map(|a| self.u[i][a][r] * self.g[i][a][k]).sum::<f64>()
            });
            let r = m.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            rho = rho.max(if r.is_finite() { r } else { m.abs().max() * B as f64 });
        }
        rho
    }
}

/// One factorisation of `μI − J`: the blocks' LUs, `Z = (μI − D)⁻¹ U` and the LU of
/// the capacitance matrix `C = I − VᵀZ`.
#[derive(Clone, Debug)]
struct Factor<T, const B: usize, const K: usize> {
    lu: Vec<SmallLu<T, B>>,
    z: Vec<[[T; B]; K]>,
    z_last: [T; K],
    mu: T,
    capacitance: Option<SmallLu<T, K>>,
}

impl<T: Entry, const B: usize, const K: usize> Factor<T, B, K> {
    fn new(blocks: usize) -> Self {
        Factor {
            lu: Vec::with_capacity(blocks),
            z: Vec::with_capacity(blocks),
            z_last: [T::real(0.0); K],
            mu: T::real(1.0),
            capacitance: None,
        }
    }

    fn factor(&mut self, jac: &BlockAggregateJacobian<B, K>, mu: T) -> bool {
        self.lu.clear();
        self.z.clear();
        self.capacitance = None;
        let size = mu.modulus();
        if !(size > 0.0 && size.is_finite()) {
            return false;
        }
        let zero = T::real(0.0);
        // VᵀZ, accumulated block by block.
        let mut vz = [[zero; K]; K];
        for i in 0..jac.blocks.len() {
            let d = &jac.blocks[i];
            let shifted: [[T; B]; B] = std::array::from_fn(|r| {
                std::array::from_fn(|k| if r == k { mu - T::real(d[r][k]) } else { T::real(-d[r][k]) })
            });
            let Some(lu) = SmallLu::factor(shifted) else {
                return false;
            };
            let z: [[T; B]; K] = std::array::from_fn(|a| lu.solve(jac.u[i][a].map(T::real)));
            for a in 0..K {
                for b in 0..K {
                    for k in 0..B {
                        vz[a][b] = vz[a][b] + T::real(jac.g[i][a][k]) * z[b][k];
                    }
                }
            }
            self.lu.push(lu);
            self.z.push(z);
        }
        // The coupling state's diagonal entry of μI − D is μ.
        self.mu = mu;
        self.z_last = jac.u_last.map(|u| T::real(u) / mu);
        let c: [[T; K]; K] = std::array::from_fn(|a| {
            std::array::from_fn(|b| {
                let vzab = vz[a][b] + T::real(jac.g_last[a]) * self.z_last[b];
                T::real(if a == b { 1.0 } else { 0.0 }) - vzab
            })
        });
        self.capacitance = SmallLu::factor(c);
        self.capacitance.is_some()
    }

    /// Solves `(μI − J) x = b` in place: `y = (μI − D)⁻¹ b`, `β = C⁻¹ Vᵀ y`, `x = y + Z β`.
    #[inline]
    fn solve(&self, jac: &BlockAggregateJacobian<B, K>, x: &mut impl InPlace<T>) {
        let capacitance = self.capacitance.as_ref().expect("factor before solve");
        let n = self.lu.len();
        let last = B * n;
        let y_last = x.get(last) / self.mu;
        let mut vy: [T; K] = std::array::from_fn(|a| T::real(jac.g_last[a]) * y_last);
        for (i, lu) in self.lu.iter().enumerate() {
            let o = B * i;
            let y = lu.solve(std::array::from_fn(|k| x.get(o + k)));
            for a in 0..K {
                for k in 0..B {
                    vy[a] = vy[a] + T::real(jac.g[i][a][k]) * y[k];
                }
            }
            for (k, &yk) in y.iter().enumerate() {
                x.set(o + k, yk);
            }
        }
        let beta = capacitance.solve(vy);
        for i in 0..n {
            let o = B * i;
            for k in 0..B {
                let mut v = x.get(o + k);
                for a in 0..K {
                    v = v + self.z[i][a][k] * beta[a];
                }
                x.set(o + k, v);
            }
        }
        let mut x_last = y_last;
        for a in 0..K {
            x_last = x_last + self.z_last[a] * beta[a];
        }
        x.set(last, x_last);
    }
}

/// [`NewtonSolver`] of a [`BlockAggregateSystem`] (the dynamic closed loop): the
/// Jacobian `J = blockdiag(Dᵢ, 0) + U Vᵀ` from `1 + B + K` evaluations with the
/// shared values frozen, its factorisations and O(N) solves by Woodbury (see the
/// module documentation). Every buffer is reused: once the first Jacobian has sized
/// them, nothing allocates but [`NewtonSolver::spectral_radius`].
#[derive(Clone, Debug)]
pub struct BlockAggregateNewton<const B: usize, const K: usize> {
    jac: BlockAggregateJacobian<B, K>,
    f_base: Vec<f64>,
    f_pert: Vec<f64>,
    y_pert: Vec<f64>,
    parts_base: Vec<[f64; K]>,
    parts_pert: Vec<[f64; K]>,
    delta: Vec<f64>,
    real: Factor<f64, B, K>,
    complex: Factor<Complex<f64>, B, K>,
}

impl<const B: usize, const K: usize> BlockAggregateNewton<B, K> {
    /// A solver for systems of `blocks` blocks and the coupling state.
    pub fn new(blocks: usize) -> Self {
        let n = B * blocks + 1;
        BlockAggregateNewton {
            jac: BlockAggregateJacobian::zeros(blocks),
            f_base: vec![0.0; n],
            f_pert: vec![0.0; n],
            y_pert: vec![0.0; n],
            parts_base: vec![[0.0; K]; blocks],
            parts_pert: vec![[0.0; K]; blocks],
            delta: vec![0.0; blocks],
            real: Factor::new(blocks),
            complex: Factor::new(blocks),
        }
    }

    /// The last Jacobian.
    pub fn jacobian_matrix(&self) -> &BlockAggregateJacobian<B, K> {
        &self.jac
    }
}

impl<S: BlockAggregateSystem<B, K> + ?Sized, const B: usize, const K: usize> NewtonSolver<S>
    for BlockAggregateNewton<B, K>
{
    /// The base evaluation, B coloured block differences and one difference per
    /// shared value: `1 + B + K` evaluations (`fy` is not reused: the base evaluation
    /// also yields the parts).
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], _fy: &[f64]) -> Result<u64, NumericalFailure> {
        let n = self.jac.blocks.len();
        let last = B * n;
        let shared = sys.rhs_with_shared(t, y, None, &mut self.f_base, &mut self.parts_base)?;
        // Dᵢ and ∂p_{a,i}/∂yᵢ, the latter kept in g until the chain rule below.
        for k in 0..B {
            self.y_pert.copy_from_slice(y);
            for i in 0..n {
                let j = B * i + k;
                self.delta[i] = exact_increment(y[j]);
                self.y_pert[j] = y[j] + self.delta[i];
            }
            sys.rhs_with_shared(t, &self.y_pert, Some(&shared), &mut self.f_pert, &mut self.parts_pert)?;
            for i in 0..n {
                let o = B * i;
                for r in 0..B {
                    self.jac.blocks[i][r][k] = (self.f_pert[o + r] - self.f_base[o + r]) / self.delta[i];
                }
                for a in 1..K {
                    self.jac.g[i][a][k] = (self.parts_pert[i][a] - self.parts_base[i][a]) / self.delta[i];
                }
            }
        }
        // U = ∂f/∂σ_b, and Σᵢ ∂p_{a,i}/∂σ_b for a > b.
        let mut dp_dsigma = [[0.0; K]; K];
        for b in 0..K {
            let mut moved = shared;
            let d = exact_increment(shared[b]);
            moved[b] += d;
            sys.rhs_with_shared(t, y, Some(&moved), &mut self.f_pert, &mut self.parts_pert)?;
            for i in 0..n {
                let o = B * i;
                for r in 0..B {
                    self.jac.u[i][b][r] = (self.f_pert[o + r] - self.f_base[o + r]) / d;
                }
            }
            self.jac.u_last[b] = (self.f_pert[last] - self.f_base[last]) / d;
            for a in b + 1..K {
                dp_dsigma[a][b] =
                    (0..n).map(|i| self.parts_pert[i][a] - self.parts_base[i][a]).sum::<f64>() / d;
            }
        }
        // The chain rule: G₀ = e_c, G_a = ∂p_a/∂y + Σ_{b<a} (Σᵢ ∂p_{a,i}/∂σ_b) G_b.
        for i in 0..n {
            self.jac.g[i][0] = [0.0; B];
        }
        self.jac.g_last = [0.0; K];
        self.jac.g_last[0] = 1.0;
        for a in 1..K {
            let mut g_last = 0.0;
            for b in 0..a {
                g_last += dp_dsigma[a][b] * self.jac.g_last[b];
            }
            self.jac.g_last[a] = g_last;
            for i in 0..n {
                for b in 1..a {
                    let (c, gb) = (dp_dsigma[a][b], self.jac.g[i][b]);
                    for k in 0..B {
                        self.jac.g[i][a][k] += c * gb[k];
                    }
                }
            }
        }
        Ok(1 + B as u64 + K as u64)
    }

    fn factor_real(&mut self, gamma: f64) -> bool {
        self.real.factor(&self.jac, gamma)
    }

    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool {
        self.complex.factor(&self.jac, Complex::new(alpha, beta))
    }

    fn solve_real(&mut self, b: &mut [f64]) {
        self.real.solve(&self.jac, &mut Real(b));
    }

    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]) {
        self.complex.solve(&self.jac, &mut Split(re, im));
    }

    fn spectral_radius(&self) -> f64 {
        self.jac.block_spectral_radius()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use proptest::prelude::*;

    /// A test model with a closed-form Jacobian: blocks of 3, σ = (y_c, σ₁, σ₂),
    ///
    /// ```text
    /// σ₁ = Σⱼ (yⱼ₀² + σ₀ yⱼ₁),   σ₂ = Σⱼ (yⱼ₂ σ₁ + σ₀² yⱼ₀),
    /// ẏᵢ = (−aᵢ yᵢ₀ + σ₁ yᵢ₁,  yᵢ₀ yᵢ₂ − σ₂,  sin yᵢ₁ + σ₀ σ₁ yᵢ₂),   ẏ_c = σ₁ + σ₂ / 2,
    /// ```
    ///
    /// so σ₂ depends on σ₀ and σ₁, and every block on every other through both.
    struct Chain {
        a: Vec<f64>,
    }

    impl Chain {
        fn shared(&self, y: &[f64], frozen: Option<&[f64; 3]>, parts: &mut [[f64; 3]]) -> [f64; 3] {
            let n = self.a.len();
            let s0 = frozen.map_or(y[3 * n], |f| f[0]);
            let mut s1 = 0.0;
            for i in 0..n {
                parts[i][1] = y[3 * i] * y[3 * i] + s0 * y[3 * i + 1];
                s1 += parts[i][1];
            }
            let s1 = frozen.map_or(s1, |f| f[1]);
            let mut s2 = 0.0;
            for i in 0..n {
                parts[i][2] = y[3 * i + 2] * s1 + s0 * s0 * y[3 * i];
                s2 += parts[i][2];
            }
            [s0, s1, frozen.map_or(s2, |f| f[2])]
        }

        /// ∂f/∂y written out by the chain rule, independently of the solver.
        fn jacobian(&self, y: &[f64]) -> DMatrix<f64> {
            let n = self.a.len();
            let m = 3 * n + 1;
            let [s0, s1, _] = self.shared(y, None, &mut vec![[0.0; 3]; n]);
            let sum_y1: f64 = (0..n).map(|j| y[3 * j + 1]).sum();
            let sum_y2: f64 = (0..n).map(|j| y[3 * j + 2]).sum();
            let sum_y0: f64 = (0..n).map(|j| y[3 * j]).sum();
            // Total gradients of σ₁ and σ₂ in y (the last entry is y_c).
            let mut g1 = DVector::zeros(m);
            let mut g2 = DVector::zeros(m);
            for k in 0..n {
                g1[3 * k] = 2.0 * y[3 * k];
                g1[3 * k + 1] = s0;
            }
            g1[m - 1] = sum_y1;
            for k in 0..n {
                g2[3 * k] = s0 * s0;
                g2[3 * k + 2] = s1;
            }
            g2[m - 1] = 2.0 * s0 * sum_y0;
            g2 += &g1 * sum_y2;
            let mut j = DMatrix::zeros(m, m);
            for i in 0..n {
                let (y0, y1, y2) = (y[3 * i], y[3 * i + 1], y[3 * i + 2]);
                let own = [[-self.a[i], s1, 0.0], [y2, 0.0, y0], [0.0, y1.cos(), s0 * s1]];
                let d_s0 = [0.0, 0.0, s1 * y2];
                let d_s1 = [y1, 0.0, s0 * y2];
                let d_s2 = [0.0, -1.0, 0.0];
                for r in 0..3 {
                    for k in 0..3 {
                        j[(3 * i + r, 3 * i + k)] += own[r][k];
                    }
                    j[(3 * i + r, m - 1)] += d_s0[r];
                    for c in 0..m {
                        j[(3 * i + r, c)] += d_s1[r] * g1[c] + d_s2[r] * g2[c];
                    }
                }
            }
            for c in 0..m {
                j[(m - 1, c)] = g1[c] + 0.5 * g2[c];
            }
            j
        }
    }

    impl OdeSystem for Chain {
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            let mut parts = vec![[0.0; 3]; self.a.len()];
            self.rhs_with_shared(t, y, None, dy, &mut parts).map(|_| ())
        }
    }

    impl BlockAggregateSystem<3, 3> for Chain {
        fn rhs_with_shared(
            &mut self,
            _t: f64,
            y: &[f64],
            frozen: Option<&[f64; 3]>,
            dy: &mut [f64],
            parts: &mut [[f64; 3]],
        ) -> Result<[f64; 3], NumericalFailure> {
            let n = self.a.len();
            let s = self.shared(y, frozen, parts);
            for i in 0..n {
                let (y0, y1, y2) = (y[3 * i], y[3 * i + 1], y[3 * i + 2]);
                dy[3 * i] = -self.a[i] * y0 + s[1] * y1;
                dy[3 * i + 1] = y0 * y2 - s[2];
                dy[3 * i + 2] = y1.sin() + s[0] * s[1] * y2;
            }
            dy[3 * n] = s[1] + 0.5 * s[2];
            Ok(s)
        }
    }

    /// A state of `n` blocks with entries in [−1, 1] and rates `aᵢ` in [1, 50].
    fn chain_state() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
        (1usize..5).prop_flat_map(|n| {
            (prop::collection::vec(-1.0f64..1.0, 3 * n + 1), prop::collection::vec(1.0f64..50.0, n))
        })
    }

    fn structured(sys: &mut Chain, y: &[f64]) -> BlockAggregateNewton<3, 3> {
        let mut fy = vec![0.0; y.len()];
        sys.rhs(0.0, y, &mut fy).unwrap();
        let mut nw = BlockAggregateNewton::<3, 3>::new(sys.a.len());
        assert_eq!(nw.jacobian(sys, 0.0, y, &fy).unwrap(), 1 + 3 + 3);
        nw
    }

    proptest! {
        /// The differenced structure against the closed form (forward differences:
        /// agreement to about √u of the entries' scale).
        #[test]
        fn jacobian_matches_its_closed_form((y, a) in chain_state()) {
            let mut sys = Chain { a };
            let nw = structured(&mut sys, &y);
            let exact = sys.jacobian(&y);
            let got = nw.jacobian_matrix().to_dense();
            let scale = 1.0 + exact.abs().max();
            let err = (&got - &exact).abs().max();
            prop_assert!(err < 1e-6 * scale, "error {err}\n{got}\n{exact}");
        }

        /// Woodbury's solves against dense LU of the same matrix, real and complex.
        #[test]
        fn solves_match_dense_lu((y, a) in chain_state(), gamma in 2.0f64..80.0, beta in -30.0f64..30.0) {
            let mut sys = Chain { a };
            let mut nw = structured(&mut sys, &y);
            let j = nw.jacobian_matrix().to_dense();
            let m = y.len();
            let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.37).sin() + y[i]).collect();
            let dense = DMatrix::identity(m, m) * gamma - &j;
            if let Some(xd) = dense.clone().lu().solve(&DVector::from_column_slice(&b)) {
                prop_assume!(dense.clone().lu().determinant().abs() > 1e-8);
                prop_assert!(NewtonSolver::<Chain>::factor_real(&mut nw, gamma));
                let mut x = b.clone();
                NewtonSolver::<Chain>::solve_real(&mut nw, &mut x);
                let err = (DVector::from_column_slice(&x) - &xd).abs().max();
                let cond = dense.norm() * dense.clone().try_inverse().unwrap().norm();
                prop_assert!(err < 1e-13 * cond * (1.0 + xd.abs().max()), "real: error {err}, cond {cond}");
            }
            let shift = Complex::new(gamma, beta);
            let dc = DMatrix::from_fn(m, m, |r, k| if r == k { shift } else { Complex::new(0.0, 0.0) } - j[(r, k)]);
            let rhs = DVector::from_fn(m, |i, _| Complex::new(b[i], -b[m - 1 - i]));
            if let Some(xc) = dc.clone().lu().solve(&rhs) {
                prop_assume!(dc.clone().lu().determinant().norm() > 1e-8);
                prop_assert!(NewtonSolver::<Chain>::factor_complex(&mut nw, gamma, beta));
                let (mut re, mut im): (Vec<f64>, Vec<f64>) = rhs.iter().map(|z| (z.re, z.im)).unzip();
                NewtonSolver::<Chain>::solve_complex(&mut nw, &mut re, &mut im);
                let cond = dc.norm() * dc.clone().try_inverse().unwrap().norm();
                let scale = 1.0 + xc.iter().map(|z| z.norm()).fold(0.0, f64::max);
                for i in 0..m {
                    let e = (Complex::new(re[i], im[i]) - xc[i]).norm();
                    prop_assert!(e < 1e-13 * cond * scale, "complex: error {e} at {i}, cond {cond}");
                }
            }
        }
    }

    #[test]
    fn singular_shifts_are_reported() {
        let mut sys = Chain { a: vec![3.0, 5.0] };
        let y = [0.1, 0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
        let mut nw = structured(&mut sys, &y);
        assert!(!NewtonSolver::<Chain>::factor_real(&mut nw, 0.0));
        assert!(!NewtonSolver::<Chain>::factor_real(&mut nw, f64::NAN));
        assert!(NewtonSolver::<Chain>::factor_real(&mut nw, 100.0));
    }

    #[test]
    fn block_spectral_radius_is_the_diagonal_blocks() {
        let mut sys = Chain { a: vec![40.0, 2.0] };
        let y = [0.1, 0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
        let nw = structured(&mut sys, &y);
        let j = sys.jacobian(&y);
        let mut rho: f64 = 0.0;
        for i in 0..2 {
            let block = j.view((3 * i, 3 * i), (3, 3)).clone_owned();
            rho = rho.max(block.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max));
        }
        let got = NewtonSolver::<Chain>::spectral_radius(&nw);
        assert!((got - rho).abs() < 1e-5 * rho, "{got} vs {rho}");
        assert!(rho > 39.0);
    }
}
