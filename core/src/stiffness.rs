//! The Newton linear algebra of the kinematic closed loop (docs/theory.md section 3), in O(N)
//! per factorisation and per solve, never forming an N×N matrix.
//!
//! Structure. With state `[z₁, …, z_N, s₀]`, `zᵢ = (xᵢ, yᵢ, θᵢ, sᵢ)`, robot i's rates
//! `fᵢ(zᵢ, s₀, ϖ)` depend on the others only through the centre rate
//! `ϖ = ṡ₀ = W(t, Q)` of (20), `Q = Σ qⱼ(zⱼ)`, `qⱼ = gx x_e² + gy y_e² + gθ θ_e²`,
//! and on s₀ only through `σᵢ = sᵢ − s₀` in φᵢ (18). Hence
//!
//! ```text
//! J = D + u wᵀ + c e_{s₀}ᵀ,
//! D = blockdiag(∂fᵢ/∂zᵢ |_{ϖ, s₀ frozen}, 0),   u = (∂fᵢ/∂ϖ …, 1),
//! w = (W_Q ∇qᵢ …, 0),   c = (∂fᵢ/∂s₀ …, 0),   W_Q = ∂W/∂Q = −ω₀ (1 − κ1 e^{−κ2 t}) κ3 sech² Q,
//! ```
//!
//! block-diagonal plus rank two. `(μI − J)⁻¹` follows from per-robot 4×4 LU
//! factorisations of `μI − Dᵢ` and the Sherman–Morrison–Woodbury formula
//! (Golub and Van Loan, *Matrix Computations*, 2.1.4) with a 2×2 capacitance matrix.
//!
//! The frozen blocks Dᵢ come from four coloured forward differences (perturb the
//! k-th state of every robot at once: with ϖ frozen, robot i's rates see only its own
//! state), the rank-two factors analytically from (7), (12), (18), (20), (22):
//! `∂x_e/∂x = cos θ`, `∂x_e/∂y = sin θ`, `∂x_e/∂θ = y_e`, `∂y_e/∂x = −sin θ`,
//! `∂y_e/∂y = cos θ`, `∂y_e/∂θ = −x_e`, `∂θ_e/∂θ = 1`, and in s through ξ'(s) and
//! `θ_d' = ω̄_d`; `∂v/∂ϖ = v̄_d cos θ_e`, `∂ω/∂ϖ = −y_e v̄_d sinc θ_e + ω̄_d`,
//! `∂ṡᵢ/∂ϖ = 1`, `∂ṡᵢ/∂s₀ = ε_ω γᵢ sech² φᵢ`.

// Index loops mirror the published algorithms (radau5.f, LU by rows) entry by entry.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

use nalgebra::{Complex, Matrix4};

use crate::closed_loop::{ClosedLoop, ROBOT_STATES};
use crate::controller::sinc;
use crate::errors::NumericalFailure;
use crate::implicit::{fd_increment, NewtonSolver};

/// A field entry of the small factorisations: `f64` or `Complex<f64>`.
trait Entry:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    fn real(x: f64) -> Self;
    fn modulus(self) -> f64;
}

impl Entry for f64 {
    #[inline]
    fn real(x: f64) -> Self {
        x
    }
    #[inline]
    fn modulus(self) -> f64 {
        self.abs()
    }
}

impl Entry for Complex<f64> {
    #[inline]
    fn real(x: f64) -> Self {
        Complex::new(x, 0.0)
    }
    #[inline]
    fn modulus(self) -> f64 {
        self.norm()
    }
}

/// LU with partial pivoting of a 4×4 matrix, in place.
#[derive(Clone, Copy, Debug)]
struct Lu4<T> {
    a: [[T; 4]; 4],
    piv: [usize; 4],
}

impl<T: Entry> Lu4<T> {
    /// `None` if a pivot is zero or not finite.
    #[inline]
    fn factor(mut a: [[T; 4]; 4]) -> Option<Self> {
        let mut piv = [0, 1, 2, 3];
        for k in 0..4 {
            let p = (k..4).max_by(|&i, &j| a[i][k].modulus().total_cmp(&a[j][k].modulus())).unwrap_or(k);
            let m = a[p][k].modulus();
            if !(m > 0.0 && m.is_finite()) {
                return None;
            }
            a.swap(k, p);
            piv.swap(k, p);
            for i in k + 1..4 {
                let l = a[i][k] / a[k][k];
                a[i][k] = l;
                for j in k + 1..4 {
                    a[i][j] = a[i][j] - l * a[k][j];
                }
            }
        }
        Some(Lu4 { a, piv })
    }

    #[inline]
    fn solve(&self, b: [T; 4]) -> [T; 4] {
        let a = &self.a;
        let mut x = [b[self.piv[0]], b[self.piv[1]], b[self.piv[2]], b[self.piv[3]]];
        for i in 1..4 {
            for j in 0..i {
                x[i] = x[i] - a[i][j] * x[j];
            }
        }
        for i in (0..4).rev() {
            for j in i + 1..4 {
                x[i] = x[i] - a[i][j] * x[j];
            }
            x[i] = x[i] / a[i][i];
        }
        x
    }
}

/// One factorisation of `μI − J`: the blocks' LUs, `Z = (μI − D)⁻¹ [u c]` and the
/// inverse of the capacitance matrix `K = I − [w e_{s₀}]ᵀ Z`.
#[derive(Clone, Debug)]
struct Factor<T> {
    lu: Vec<Lu4<T>>,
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

    fn factor(&mut self, jac: &FormationJacobian, mu: T) -> bool {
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
            let Some(lu) = Lu4::factor(m) else {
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
    fn solve(&self, jac: &FormationJacobian, get: impl Fn(usize) -> T, mut set: impl FnMut(usize, T)) {
        let n = self.lu.len();
        let last = ROBOT_STATES * n;
        let zero = T::real(0.0);
        let mut wy = zero;
        for (i, lu) in self.lu.iter().enumerate() {
            let b = ROBOT_STATES * i;
            let y = lu.solve([get(b), get(b + 1), get(b + 2), get(b + 3)]);
            for (k, &yk) in y.iter().enumerate() {
                wy = wy + T::real(jac.w[i][k]) * yk;
                set(b + k, yk);
            }
        }
        let y_last = get(last) / self.mu;
        let a0 = self.k_inv[0][0] * wy + self.k_inv[0][1] * y_last;
        let a1 = self.k_inv[1][0] * wy + self.k_inv[1][1] * y_last;
        for i in 0..n {
            let b = ROBOT_STATES * i;
            for k in 0..4 {
                set(b + k, get(b + k) + self.zu[i][k] * a0 + self.zc[i][k] * a1);
            }
        }
        set(last, y_last + self.zu_last * a0);
    }
}

/// The structured Jacobian `J = D + u wᵀ + c e_{s₀}ᵀ` of the kinematic loop.
#[derive(Clone, Debug, Default)]
pub struct FormationJacobian {
    /// `Dᵢ = ∂fᵢ/∂zᵢ` with ϖ and s₀ frozen, row-major.
    pub blocks: Vec<[[f64; 4]; 4]>,
    /// `∂fᵢ/∂ϖ` per robot (the s₀ entry of u is 1).
    pub u: Vec<[f64; 4]>,
    /// `W_Q ∇qᵢ` per robot (the s₀ entry of w is 0).
    pub w: Vec<[f64; 4]>,
    /// `∂ṡᵢ/∂s₀` per robot (the only non-zero entry of robot i's part of c).
    pub c: Vec<f64>,
}

impl FormationJacobian {
    /// The full matrix (for tests on small N: O(N²) memory).
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let n = self.blocks.len();
        let m = ROBOT_STATES * n + 1;
        let mut j = nalgebra::DMatrix::zeros(m, m);
        let mut u = vec![0.0; m];
        let mut w = vec![0.0; m];
        u[m - 1] = 1.0;
        for i in 0..n {
            let b = ROBOT_STATES * i;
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

    /// The largest spectral radius of the robots' diagonal blocks `Dᵢ + uᵢ wᵢᵀ`
    /// (the fast, per-robot modes that limit an explicit method's step).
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

/// [`NewtonSolver`] of the kinematic [`ClosedLoop`]: the structured Jacobian, its
/// factorisations and O(N) solves. Every buffer is reused: a Jacobian, a
/// factorisation or a solve allocates nothing once the first has sized them.
#[derive(Clone, Debug)]
pub struct FormationNewton {
    jac: FormationJacobian,
    y_pert: Vec<f64>,
    f_pert: Vec<f64>,
    delta: Vec<f64>,
    real: Factor<f64>,
    complex: Factor<Complex<f64>>,
}

impl FormationNewton {
    /// A solver for a loop of `robots` robots.
    pub fn new(robots: usize) -> Self {
        let n = ROBOT_STATES * robots + 1;
        let mut real = Factor::new();
        let mut complex = Factor::new();
        real.lu.reserve(robots);
        real.zu.reserve(robots);
        real.zc.reserve(robots);
        complex.lu.reserve(robots);
        complex.zu.reserve(robots);
        complex.zc.reserve(robots);
        FormationNewton {
            jac: FormationJacobian {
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
    pub fn jacobian_matrix(&self) -> &FormationJacobian {
        &self.jac
    }

    /// Forms the structured Jacobian at `(t, y)` with `fy = f(t, y)`; returns the
    /// evaluations of the loop it used (five: one for the analytic factors, four
    /// coloured differences).
    pub fn form(
        &mut self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        fy: &[f64],
    ) -> Result<u64, NumericalFailure> {
        let f = lp.formation();
        let sync = &f.sync;
        let wts = sync.weights;
        lp.evaluate(t, y)?;
        let sh = *lp.shared();
        let varpi = sh.s0_dot;
        let sech2 = |x: f64| {
            let c = x.cosh();
            if c.is_finite() {
                1.0 / (c * c)
            } else {
                0.0
            }
        };
        // ∂ϖ/∂Q from (20).
        let w_q = -sh.omega0 * sync.ramp(t) * sync.kappa3 * sech2(sh.quadratic_form);
        for (i, (robot, ev)) in f.robots.iter().zip(lp.robots()).enumerate() {
            let theta = y[ROBOT_STATES * i + 2];
            let (sn, cs) = theta.sin_cos();
            let (e, q) = (&ev.error, &ev.quantities);
            let dv = q.v_bar * e.thetae.cos();
            let domega = -e.ye * q.v_bar * sinc(e.thetae) + q.omega_bar;
            self.jac.u[i] = [cs * dv, sn * dv, domega, 1.0];
            self.jac.c[i] = sync.eps_omega * robot.gains.gamma * sech2(ev.phi);
            let (xd1, yd1) = (q.tangent.x, q.tangent.y);
            let dxe_ds = -(cs * xd1 + sn * yd1);
            let dye_ds = -(-sn * xd1 + cs * yd1);
            let (gx, gy, gt) = (wts.gx * e.xe, wts.gy * e.ye, wts.gtheta * e.thetae);
            let grad = [
                2.0 * (gx * cs - gy * sn),
                2.0 * (gx * sn + gy * cs),
                2.0 * (gx * e.ye - gy * e.xe + gt),
                2.0 * (gx * dxe_ds + gy * dye_ds - gt * q.omega_bar),
            ];
            self.jac.w[i] = grad.map(|g| w_q * g);
        }
        let n = self.jac.blocks.len();
        for k in 0..ROBOT_STATES {
            self.y_pert.copy_from_slice(y);
            for i in 0..n {
                let j = ROBOT_STATES * i + k;
                let d = fd_increment(y[j]);
                // An exactly representable increment: (y + d) − y = d.
                let d = (y[j] + d) - y[j];
                self.delta[i] = d;
                self.y_pert[j] = y[j] + d;
            }
            lp.rhs_with_centre_rate(t, &self.y_pert, varpi, &mut self.f_pert)?;
            for i in 0..n {
                let b = ROBOT_STATES * i;
                for r in 0..ROBOT_STATES {
                    self.jac.blocks[i][r][k] = (self.f_pert[b + r] - fy[b + r]) / self.delta[i];
                }
            }
        }
        Ok(5)
    }
}

impl<'a> NewtonSolver<ClosedLoop<'a>> for FormationNewton {
    fn jacobian(
        &mut self,
        sys: &mut ClosedLoop<'a>,
        t: f64,
        y: &[f64],
        fy: &[f64],
    ) -> Result<u64, NumericalFailure> {
        self.form(sys, t, y, fy)
    }

    fn factor_real(&mut self, gamma: f64) -> bool {
        self.real.factor(&self.jac, gamma)
    }

    fn factor_complex(&mut self, alpha: f64, beta: f64) -> bool {
        self.complex.factor(&self.jac, Complex::new(alpha, beta))
    }

    fn solve_real(&mut self, b: &mut [f64]) {
        let cell = std::cell::Cell::from_mut(b).as_slice_of_cells();
        self.real.solve(&self.jac, |i| cell[i].get(), |i, v| cell[i].set(v));
    }

    fn solve_complex(&mut self, re: &mut [f64], im: &mut [f64]) {
        let re = std::cell::Cell::from_mut(re).as_slice_of_cells();
        let im = std::cell::Cell::from_mut(im).as_slice_of_cells();
        self.complex.solve(
            &self.jac,
            |i| Complex::new(re[i].get(), im[i].get()),
            |i, v: Complex<f64>| {
                re[i].set(v.re);
                im[i].set(v.im);
            },
        );
    }

    fn spectral_radius(&self) -> f64 {
        self.jac.block_spectral_radius()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::{ActuatorLimits, Formation, KinematicGains, Pose, Robot, SyncLaw, Weights};
    use crate::path::{ConstantFunction, LinePath, Path};
    use nalgebra::{DMatrix, DVector, Vector2};
    use std::sync::Arc;

    /// A curved path with closed-form derivatives: `(a s, b sin(c s))`.
    #[derive(Debug)]
    struct Wave(f64, f64, f64, f64);
    impl Path for Wave {
        fn max_order(&self) -> usize {
            usize::MAX
        }
        fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
            let (a, b, c, off) = (self.0, self.1, self.2, self.3);
            let (sn, cs) = (c * s).sin_cos();
            for (k, o) in out.iter_mut().enumerate() {
                let x = match k {
                    0 => a * s,
                    1 => a,
                    _ => 0.0,
                };
                let y = b * c.powi(k as i32) * [sn, cs, -sn, -cs][k % 4] + if k == 0 { off } else { 0.0 };
                *o = Vector2::new(x, y);
            }
        }
    }

    fn formation(n: usize, k1: f64) -> Formation {
        let robots = (0..n)
            .map(|i| Robot {
                name: format!("r{i}"),
                path: if i % 3 == 2 {
                    Arc::new(LinePath {
                        origin: Vector2::new(0.0, i as f64),
                        direction: Vector2::new(0.3, 0.1),
                    }) as Arc<dyn Path>
                } else {
                    Arc::new(Wave(0.2, 0.5, 0.3, i as f64))
                },
                start: Pose { x: 0.3 * i as f64 - 0.5, y: i as f64 + 0.4, theta: 0.3 + 0.2 * i as f64 },
                s_start: 1.0 + 0.1 * i as f64,
                gains: KinematicGains { k1: k1 + i as f64, k2: 7.0 + i as f64, gamma: 1.0 + 0.5 * i as f64 },
                limits: ActuatorLimits::default(),
            })
            .collect();
        Formation {
            name: "test".into(),
            robots,
            sync: SyncLaw {
                eps_omega: 0.3,
                omega0: Arc::new(ConstantFunction(2.0)),
                kappa1: 0.5,
                kappa2: 2.0,
                kappa3: 0.5,
                weights: Weights { gx: 1.0, gy: 0.7, gtheta: 1.3 },
                s0_start: 1.2,
            },
            safety_radius: None,
        }
    }

    fn dense_fd_jacobian(lp: &mut ClosedLoop<'_>, t: f64, y: &[f64]) -> DMatrix<f64> {
        let m = y.len();
        let mut j = DMatrix::zeros(m, m);
        let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
        for k in 0..m {
            let h = 1e-6 * (1.0 + y[k].abs());
            let mut yp = y.to_vec();
            yp[k] += h;
            lp.rhs(t, &yp, &mut fp).unwrap();
            yp[k] -= 2.0 * h;
            lp.rhs(t, &yp, &mut fm).unwrap();
            for r in 0..m {
                j[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        j
    }

    fn structured_at(f: &Formation, t: f64) -> (FormationNewton, Vec<f64>, DMatrix<f64>) {
        let mut lp = ClosedLoop::new(f);
        let y = lp.initial_state();
        let mut fy = vec![0.0; y.len()];
        lp.rhs(t, &y, &mut fy).unwrap();
        let mut nw = FormationNewton::new(f.robots.len());
        assert_eq!(nw.form(&mut lp, t, &y, &fy).unwrap(), 5);
        let dense = dense_fd_jacobian(&mut lp, t, &y);
        (nw, y, dense)
    }

    #[test]
    fn structured_jacobian_matches_dense_differences() {
        for &(n, k1) in &[(1, 3.0), (3, 150.0), (5, 2.0)] {
            let f = formation(n, k1);
            let (nw, _, dense) = structured_at(&f, 0.4);
            let s = nw.jacobian_matrix().to_dense();
            let scale = dense.abs().max();
            let diff = (&s - &dense).abs().max();
            assert!(diff < 1e-6 * scale, "N = {n}: max difference {diff} (scale {scale})\n{s}\n{dense}");
            // The coupling is really there: off-diagonal blocks are non-zero.
            if n > 1 {
                assert!(dense[(0, 4)].abs() + dense[(3, 7)].abs() > 0.0);
            }
        }
    }

    #[test]
    fn structured_solves_match_dense_lu() {
        let f = formation(4, 40.0);
        let (mut nw, y, _) = structured_at(&f, 0.9);
        let j = nw.jacobian_matrix().to_dense();
        let m = y.len();
        let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.37).sin() + 0.1).collect();
        let bi: Vec<f64> = (0..m).map(|i| (i as f64 * 0.71).cos()).collect();
        // Real: (γI − J) x = b.
        let gamma = 37.5;
        assert!(NewtonSolver::<ClosedLoop>::factor_real(&mut nw, gamma));
        let mut x = b.clone();
        NewtonSolver::<ClosedLoop>::solve_real(&mut nw, &mut x);
        let dense = DMatrix::identity(m, m) * gamma - &j;
        let xd = dense.lu().solve(&DVector::from_column_slice(&b)).unwrap();
        let err = (DVector::from_column_slice(&x) - &xd).abs().max();
        assert!(err < 1e-12 * (1.0 + xd.abs().max()), "real solve error {err}");
        // Complex: ((α + iβ)I − J) x = b.
        let (al, be) = (21.0, -13.0);
        assert!(NewtonSolver::<ClosedLoop>::factor_complex(&mut nw, al, be));
        let (mut xr, mut xi) = (b.clone(), bi.clone());
        NewtonSolver::<ClosedLoop>::solve_complex(&mut nw, &mut xr, &mut xi);
        let shift = Complex::new(al, be);
        let dc =
            DMatrix::from_fn(m, m, |r, k| if r == k { shift } else { Complex::new(0.0, 0.0) } - j[(r, k)]);
        let rhs = DVector::from_fn(m, |i, _| Complex::new(b[i], bi[i]));
        let xc = dc.lu().solve(&rhs).unwrap();
        for i in 0..m {
            let e = (Complex::new(xr[i], xi[i]) - xc[i]).norm();
            assert!(e < 1e-12 * (1.0 + xc[i].norm()), "complex solve error {e} at {i}");
        }
    }

    #[test]
    fn block_spectral_radius_sees_the_gains() {
        let (stiff, _, _) = structured_at(&formation(3, 150.0), 0.5);
        let (soft, _, _) = structured_at(&formation(3, 1.0), 0.5);
        let (rs, rn) =
            (stiff.jacobian_matrix().block_spectral_radius(), soft.jacobian_matrix().block_spectral_radius());
        assert!(rs > 140.0, "{rs}");
        assert!(rn < 20.0, "{rn}");
    }
}
