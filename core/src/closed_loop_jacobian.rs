//! The kinematic closed loop's Jacobian in the block-diagonal-plus-rank-two form
//! that [`crate::integrator::BlockRankTwoNewton`] factorises in O(N) (docs/theory.md section 3).
//!
//! With state `[z₁, …, z_N, s₀]`, `zᵢ = (xᵢ, yᵢ, θᵢ, sᵢ)`, robot i's rates
//! `fᵢ(zᵢ, s₀, ϖ)` depend on the others only through the centre rate
//! `ϖ = ṡ₀ = W(t, Q)` of (20), `Q = Σ qⱼ(zⱼ)`, `qⱼ = gx x_e² + gy y_e² + gθ θ_e²`,
//! and on s₀ only through `σᵢ = sᵢ − s₀` in φᵢ (18). Hence
//!
//! ```text
//! J = D + u wᵀ + c e_{s₀}ᵀ,
//! D = blockdiag(∂fᵢ/∂zᵢ |_{ϖ, s₀ frozen}, 0),   u = (∂fᵢ/∂ϖ …, 1),
//! w = (W_Q ∇qᵢ …, 0),   c = (∂fᵢ/∂s₀ …, 0),   W_Q = ∂W/∂Q = −ω₀ (1 − κ1 e^{−κ2 t}) κ3 sech² Q.
//! ```
//!
//! The frozen blocks Dᵢ come from the solver's coloured differences on
//! [`ClosedLoop::rhs_with_centre_rate`], the rank-two factors analytically from (7),
//! (12), (18), (20), (22): `∂x_e/∂x = cos θ`, `∂x_e/∂y = sin θ`, `∂x_e/∂θ = y_e`,
//! `∂y_e/∂x = −sin θ`, `∂y_e/∂y = cos θ`, `∂y_e/∂θ = −x_e`, `∂θ_e/∂θ = 1`, and in s
//! through ξ'(s) and `θ_d' = ω̄_d`; `∂v/∂ϖ = v̄_d cos θ_e`,
//! `∂ω/∂ϖ = −y_e v̄_d sinc θ_e + ω̄_d`, `∂ṡᵢ/∂ϖ = 1`, `∂ṡᵢ/∂s₀ = ε_ω γᵢ sech² φᵢ`.

use crate::closed_loop::{ClosedLoop, ROBOT_STATES};
use crate::controller::sinc;
use crate::errors::NumericalFailure;
use crate::integrator::newton::{BlockRankTwoJacobian, BlockRankTwoSystem, BLOCK};

// The solver's blocks are the robots' states.
const _: () = assert!(ROBOT_STATES == BLOCK);

impl BlockRankTwoSystem for ClosedLoop<'_> {
    fn rank_two_factors(
        &mut self,
        t: f64,
        y: &[f64],
        jac: &mut BlockRankTwoJacobian,
    ) -> Result<f64, NumericalFailure> {
        let lp = self;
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
            jac.u[i] = [cs * dv, sn * dv, domega, 1.0];
            jac.c[i] = sync.eps_omega * robot.gains.gamma * sech2(ev.phi);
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
            jac.w[i] = grad.map(|g| w_q * g);
        }
        Ok(varpi)
    }

    fn rhs_with_coupling(
        &mut self,
        t: f64,
        y: &[f64],
        coupling: f64,
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.rhs_with_centre_rate(t, y, coupling, dy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::{ActuatorLimits, Formation, KinematicGains, Pose, Robot, SyncLaw, Weights};
    use crate::integrator::newton::{BlockRankTwoNewton, NewtonSolver};
    use crate::path::{ConstantFunction, LinePath, Path};
    use nalgebra::{Complex, DMatrix, DVector, Vector2};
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

    fn structured_at(f: &Formation, t: f64) -> (BlockRankTwoNewton, Vec<f64>, DMatrix<f64>) {
        let mut lp = ClosedLoop::new(f);
        let y = lp.initial_state();
        let mut fy = vec![0.0; y.len()];
        lp.rhs(t, &y, &mut fy).unwrap();
        let mut nw = BlockRankTwoNewton::new(f.robots.len());
        assert_eq!(NewtonSolver::<ClosedLoop>::jacobian(&mut nw, &mut lp, t, &y, &fy).unwrap(), 5);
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
