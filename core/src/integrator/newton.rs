//! The linear algebra of Radau IIA's simplified Newton iteration ([`NewtonSolver`]):
//! a Jacobian `J ≈ ∂f/∂y` and the factorisations of `γ I − J` and `(α + iβ) I − J`.
//!
//! - [`DenseNewton`]: J by forward differences, dense LU (nalgebra); the reference.
//! - [`BlockRankTwoNewton`]: the formation's structured solver, O(N) per Jacobian,
//!   factorisation and solve, never forming an N×N matrix. The kinematic loop's
//!   Jacobian (docs/theory.md section 3) is block-diagonal plus rank two,
//!
//!   ```text
//!   J = D + u wᵀ + c e_{s₀}ᵀ,   D = blockdiag(D₁, …, D_N, 0),
//!   ```
//!
//!   one 4×4 block Dᵢ per robot (its rates' dependence on its own state with the
//!   coupling frozen) and two couplings through the last state s₀: every robot's
//!   rates depend on the others only through the centre rate `ϖ = ṡ₀ = W(t, Q)` of
//!   (20), `Q = Σ qⱼ(zⱼ)` (the rank-one `u wᵀ`, `u = ∂f/∂ϖ`, `w = ∇Q W_Q`), and on s₀
//!   only through `σᵢ = sᵢ − s₀` in φᵢ (18) (the column c). The system supplies u, w,
//!   c analytically and the frozen rates ([`BlockRankTwoSystem`]; the kinematic
//!   [`crate::closed_loop::ClosedLoop`] in [`crate::closed_loop_jacobian`]).
//!   `(μI − J)⁻¹` follows from per-block 4×4 LU factorisations of `μI − Dᵢ` and the
//!   Sherman–Morrison–Woodbury formula (Golub and Van Loan, *Matrix Computations*,
//!   2.1.4) with a 2×2 capacitance matrix. The blocks Dᵢ come from four coloured
//!   forward differences: perturb the k-th state of every block at once — with the
//!   coupling frozen, block i's rates see only its own state.

// Index loops mirror the published algorithms (radau5.f, LU by rows) entry by entry.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Complex, DMatrix, DVector, Matrix4};

use super::small_lu::{Entry, InPlace, Real, SmallLu, Split};
use super::OdeSystem;
use crate::errors::NumericalFailure;

/// The linear algebra of the simplified Newton iteration: a Jacobian `J ≈ ∂f/∂y` at
/// the start of a step and the factorisations of the two shifted matrices.
pub trait NewtonSolver<S: ?Sized> {
    /// Forms J at `(t, y)`, where `fy = f(t, y)`; returns the right-hand-side
    /// evaluations it spent.
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], fy: &[f64]) -> Result<u64, NumericalFailure>;
    /// Factorises `γ I − J`; `false` if it is singular.
    fn factor_real(&mut self, gamma: f64) -> bool;
    /// Factorises `(α + iβ) I − J`; `false` if it is singular.
    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool;
    /// Solves `(γ I − J) x = b` in place.
    fn solve_real(&mut self, b: &mut [f64]);
    /// Solves `((α + iβ) I − J) (x_re + i x_im) = b_re + i b_im` in place.
    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]);
    /// An estimate of the spectral radius of the last Jacobian (for `method = auto`).
    fn spectral_radius(&self) -> f64;
}

/// The dense reference solver: J by forward differences (n evaluations), LU
/// factorisations of the full matrices (nalgebra). O(n³) per factorisation and it
/// allocates: for small systems and for testing the structured solvers.
#[derive(Clone, Debug)]
pub struct DenseNewton {
    jac: DMatrix<f64>,
    real: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    complex: Option<nalgebra::LU<Complex<f64>, nalgebra::Dyn, nalgebra::Dyn>>,
    y_pert: Vec<f64>,
    f_pert: Vec<f64>,
}

impl DenseNewton {
    /// A solver for systems of dimension `n`.
    pub fn new(n: usize) -> Self {
        DenseNewton {
            jac: DMatrix::zeros(n, n),
            real: None,
            complex: None,
            y_pert: vec![0.0; n],
            f_pert: vec![0.0; n],
        }
    }

    /// The last Jacobian.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.jac
    }

    /// Sets the Jacobian directly (for systems with a known one).
    pub fn set_matrix(&mut self, jac: DMatrix<f64>) {
        self.jac = jac;
    }
}

/// The forward-difference increment of RADAU5: `√(u · max(1e-5, |y|))`.
#[inline]
pub(crate) fn fd_increment(y: f64) -> f64 {
    (f64::EPSILON * y.abs().max(1e-5)).sqrt()
}

/// [`fd_increment`] made exactly representable at `y`: `(y + d) − y = d`, so that a
/// difference quotient divides by the step actually taken.
#[inline]
pub(crate) fn exact_increment(y: f64) -> f64 {
    (y + fd_increment(y)) - y
}

impl<S: OdeSystem + ?Sized> NewtonSolver<S> for DenseNewton {
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], fy: &[f64]) -> Result<u64, NumericalFailure> {
        let n = y.len();
        self.y_pert.copy_from_slice(y);
        for j in 0..n {
            let d = fd_increment(y[j]);
            self.y_pert[j] = y[j] + d;
            sys.rhs(t, &self.y_pert, &mut self.f_pert)?;
            self.y_pert[j] = y[j];
            for i in 0..n {
                self.jac[(i, j)] = (self.f_pert[i] - fy[i]) / d;
            }
        }
        Ok(n as u64)
    }

    fn factor_real(&mut self, gamma: f64) -> bool {
        let n = self.jac.nrows();
        let m = DMatrix::identity(n, n) * gamma - &self.jac;
        let lu = m.lu();
        let ok = lu.is_invertible();
        self.real = Some(lu);
        ok
    }

    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool {
        let n = self.jac.nrows();
        let shift = Complex::new(alpha, beta);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j { shift } else { Complex::new(0.0, 0.0) };
            d - Complex::new(self.jac[(i, j)], 0.0)
        });
        let lu = m.lu();
        let ok = lu.is_invertible();
        self.complex = Some(lu);
        ok
    }

    fn solve_real(&mut self, b: &mut [f64]) {
        let lu = self.real.as_ref().expect("factor_real before solve_real");
        let mut v = DVector::from_column_slice(b);
        lu.solve_mut(&mut v);
        b.copy_from_slice(v.as_slice());
    }

    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]) {
        let lu = self.complex.as_ref().expect("factor_complex before solve_complex");
        let mut v = DVector::from_fn(re.len(), |i, _| Complex::new(re[i], im[i]));
        lu.solve_mut(&mut v);
        for (i, z) in v.iter().enumerate() {
            re[i] = z.re;
            im[i] = z.im;
        }
    }

    fn spectral_radius(&self) -> f64 {
        // The ∞-norm bounds every eigenvalue's modulus.
        self.jac.row_iter().map(|r| r.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max)
    }
}

/// States per block of a [`BlockRankTwoJacobian`] (a robot's `(x, y, θ, s)`).
pub const BLOCK: usize = 4;

/// An [`OdeSystem`] whose state is `N` blocks of [`BLOCK`] states and one coupling
/// state last, with a Jacobian of the form [`BlockRankTwoJacobian`]: block i's rates
/// depend on the other blocks only through one scalar coupling value (the
/// formation's ϖ), and on the last state only at each block's last state.
pub trait BlockRankTwoSystem: OdeSystem {
    /// Evaluates the system at `(t, y)`, writes the rank-two factors `u`, `w`, `c`
    /// of every block into `jac` (sized for this system) and returns the coupling
    /// value there.
    fn rank_two_factors(
        &mut self,
        t: f64,
        y: &[f64],
        jac: &mut BlockRankTwoJacobian,
    ) -> Result<f64, NumericalFailure>;

    /// `f(t, y)` with the coupling held at `coupling`, so that block i's rates depend
    /// on block i's state alone (the blocks `Dᵢ`).
    fn rhs_with_coupling(
        &mut self,
        t: f64,
        y: &[f64],
        coupling: f64,
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure>;
}

/// One factorisation of `μI − J`: the blocks' LUs, `Z = (μI − D)⁻¹ [u c]` and the
/// inverse of the capacitance matrix `K = I − [w e_{s₀}]ᵀ Z`.
#[derive(Clone, Debug)]
struct Factor<T> {
    lu: Vec<SmallLu<T, 4>>,
    zu: Vec<[T; 4]>,
    zc: Vec<[T; 4]>,
    /// (μI − D)⁻¹ u and c at the s₀ entry: `1/μ` and 0.
    zu_last: T,
    mu: T,
    k_inv: [[T; 2]; 2],
}

impl<T: Entry> Factor<T> {
    fn new() -> Self {
        Factor {
            lu: Vec::new(),
            zu: Vec::new(),
            zc: Vec::new(),
            zu_last: T::real(0.0),
            mu: T::real(1.0),
            k_inv: [[T::real(1.0), T::real(0.0)], [T::real(0.0), T::real(1.0)]],
        }
    }

    fn factor(&mut self, jac: &BlockRankTwoJacobian, mu: T) -> bool {
        let n = jac.blocks.len();
        self.lu.clear();
        self.zu.clear();
        self.zc.clear();
        let zero = T::real(0.0);
        let mut wzu = zero;
        let mut wzc = zero;
        for i in 0..n {
            let d = &jac.blocks[i];
            let m: [[T; 4]; 4] = std::array::from_fn(|r| {
                std::array::from_fn(|k| if r == k { mu - T::real(d[r][k]) } else { T::real(-d[r][k]) })
            });
            let Some(lu) = SmallLu::factor(m) else {
                return false;
            };
            let u = jac.u[i].map(T::real);
            let zu = lu.solve(u);
            let zc = lu.solve([zero, zero, zero, T::real(jac.c[i])]);
            for k in 0..4 {
                let w = T::real(jac.w[i][k]);
                wzu = wzu + w * zu[k];
                wzc = wzc + w * zc[k];
            }
            self.lu.push(lu);
            self.zu.push(zu);
            self.zc.push(zc);
        }
        if mu.modulus() == 0.0 {
            return false;
        }
        self.mu = mu;
        self.zu_last = T::real(1.0) / mu;
        // K = I − VᵀZ with V = [w e_{s₀}]: rows (w·Zu, w·Zc) and (Zu_last, Zc_last = 0).
        let k = [[T::real(1.0) - wzu, -wzc], [-self.zu_last, T::real(1.0)]];
        let det = k[0][0] * k[1][1] - k[0][1] * k[1][0];
        let dm = det.modulus();
        if !(dm > 1e-300 && dm.is_finite()) {
            return false;
        }
        self.k_inv = [[k[1][1] / det, -k[0][1] / det], [-k[1][0] / det, k[0][0] / det]];
        true
    }

    /// Solves `(μI − J) x = b`: `y = (μI − D)⁻¹ b`, `α = K⁻¹ Vᵀ y`, `x = y + Z α`.
    #[inline]
    fn solve(&self, jac: &BlockRankTwoJacobian, x: &mut impl InPlace<T>) {
        let n = self.lu.len();
        let last = BLOCK * n;
        let zero = T::real(0.0);
        let mut wy = zero;
        for (i, lu) in self.lu.iter().enumerate() {
            let b = BLOCK * i;
            let y = lu.solve([x.get(b), x.get(b + 1), x.get(b + 2), x.get(b + 3)]);
            for (k, &yk) in y.iter().enumerate() {
                wy = wy + T::real(jac.w[i][k]) * yk;
                x.set(b + k, yk);
            }
        }
        let y_last = x.get(last) / self.mu;
        let a0 = self.k_inv[0][0] * wy + self.k_inv[0][1] * y_last;
        let a1 = self.k_inv[1][0] * wy + self.k_inv[1][1] * y_last;
        for i in 0..n {
            let b = BLOCK * i;
            for k in 0..4 {
                x.set(b + k, x.get(b + k) + self.zu[i][k] * a0 + self.zc[i][k] * a1);
            }
        }
        x.set(last, y_last + self.zu_last * a0);
    }
}

/// A Jacobian `J = D + u wᵀ + c e_lastᵀ` of `N` blocks of [`BLOCK`] states and one
/// coupling state last (the formation's s₀): D block-diagonal (zero at the coupling
/// state), u with 1 at the coupling state, w and c zero there, c non-zero only at each
/// block's last state.
#[derive(Clone, Debug, Default)]
pub struct BlockRankTwoJacobian {
    /// `Dᵢ = ∂fᵢ/∂zᵢ` with the coupling frozen, row-major.
    pub blocks: Vec<[[f64; 4]; 4]>,
    /// u per block (the coupling entry of u is 1); for the formation `∂fᵢ/∂ϖ`.
    pub u: Vec<[f64; 4]>,
    /// w per block (the coupling entry of w is 0); for the formation `W_Q ∇qᵢ`.
    pub w: Vec<[f64; 4]>,
    /// c per block: its entry at the block's last state (the only non-zero one);
    /// for the formation `∂ṡᵢ/∂s₀`.
    pub c: Vec<f64>,
}

impl BlockRankTwoJacobian {
    /// The full matrix (for tests on small N: O(N²) memory).
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let n = self.blocks.len();
        let m = BLOCK * n + 1;
        let mut j = nalgebra::DMatrix::zeros(m, m);
        let mut u = vec![0.0; m];
        let mut w = vec![0.0; m];
        u[m - 1] = 1.0;
        for i in 0..n {
            let b = BLOCK * i;
            for r in 0..4 {
                for k in 0..4 {
                    j[(b + r, b + k)] = self.blocks[i][r][k];
                }
                u[b + r] = self.u[i][r];
                w[b + r] = self.w[i][r];
            }
            j[(b + 3, m - 1)] += self.c[i];
        }
        for r in 0..m {
            for k in 0..m {
                j[(r, k)] += u[r] * w[k];
            }
        }
        j
    }

    /// The largest spectral radius of the diagonal blocks `Dᵢ + uᵢ wᵢᵀ` (for the
    /// formation: the fast, per-robot modes that limit an explicit method's step).
    pub fn block_spectral_radius(&self) -> f64 {
        let mut rho: f64 = 0.0;
        for i in 0..self.blocks.len() {
            let m = Matrix4::from_fn(|r, k| self.blocks[i][r][k] + self.u[i][r] * self.w[i][k]);
            let r = m.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            rho = rho.max(if r.is_finite() { r } else { m.abs().max() * 4.0 });
        }
        rho
    }
}

/// [`NewtonSolver`] of a [`BlockRankTwoSystem`] (the kinematic closed loop): the
/// structured Jacobian `J = D + u wᵀ + c e_{s₀}ᵀ`, its factorisations and O(N)
/// solves by Sherman–Morrison–Woodbury (see the module documentation). Every buffer
/// is reused: a Jacobian, a factorisation or a solve allocates nothing once the
/// first has sized them.
#[derive(Clone, Debug)]
pub struct BlockRankTwoNewton {
    jac: BlockRankTwoJacobian,
    y_pert: Vec<f64>,
    f_pert: Vec<f64>,
    delta: Vec<f64>,
    real: Factor<f64>,
    complex: Factor<Complex<f64>>,
}

impl BlockRankTwoNewton {
    /// A solver for systems of `robots` blocks (robots) and the coupling state.
    pub fn new(robots: usize) -> Self {
        let n = BLOCK * robots + 1;
        let mut real = Factor::new();
        let mut complex = Factor::new();
        real.lu.reserve(robots);
        real.zu.reserve(robots);
        real.zc.reserve(robots);
        complex.lu.reserve(robots);
        complex.zu.reserve(robots);
        complex.zc.reserve(robots);
        BlockRankTwoNewton {
            jac: BlockRankTwoJacobian {
                blocks: vec![[[0.0; 4]; 4]; robots],
                u: vec![[0.0; 4]; robots],
                w: vec![[0.0; 4]; robots],
                c: vec![0.0; robots],
            },
            y_pert: vec![0.0; n],
            f_pert: vec![0.0; n],
            delta: vec![0.0; robots],
            real,
            complex,
        }
    }

    /// The last Jacobian.
    pub fn jacobian_matrix(&self) -> &BlockRankTwoJacobian {
        &self.jac
    }
}

impl<S: BlockRankTwoSystem + ?Sized> NewtonSolver<S> for BlockRankTwoNewton {
    /// The rank-two factors from the system, the blocks by coloured differences:
    /// `1 + BLOCK` evaluations.
    fn jacobian(&mut self, sys: &mut S, t: f64, y: &[f64], fy: &[f64]) -> Result<u64, NumericalFailure> {
        let coupling = sys.rank_two_factors(t, y, &mut self.jac)?;
        let n = self.jac.blocks.len();
        for k in 0..BLOCK {
            self.y_pert.copy_from_slice(y);
            for i in 0..n {
                let j = BLOCK * i + k;
                let d = exact_increment(y[j]);
                self.delta[i] = d;
                self.y_pert[j] = y[j] + d;
            }
            sys.rhs_with_coupling(t, &self.y_pert, coupling, &mut self.f_pert)?;
            for i in 0..n {
                let b = BLOCK * i;
                for r in 0..BLOCK {
                    self.jac.blocks[i][r][k] = (self.f_pert[b + r] - fy[b + r]) / self.delta[i];
                }
            }
        }
        Ok(1 + BLOCK as u64)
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
