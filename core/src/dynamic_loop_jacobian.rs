//! The dynamic closed loop's Jacobian in the blocks-plus-shared-values form that
//! [`crate::integrator::BlockAggregateNewton`] factorises in O(N) (docs/theory.md section 4, "How the robots couple").
//!
//! With state `[y₁, …, y_N, s₀]`, `yᵢ = (xᵢ, yᵢ, θᵢ, sᵢ, vᵢ, ωᵢ, Θ̂ᵢ)` (12 entries),
//! robot i's rates (1), (22), (29), (35) depend on the other robots only through
//! three shared values,
//!
//! ```text
//! σ₀ = s₀,   σ₁ = Q = Σⱼ qⱼ,   σ₂ = Q̇ = Σⱼ q̇ⱼ,
//! qⱼ = gx x_e² + gy y_e² + gθ θ_e²,   q̇ⱼ = 2 (gx x_e ẋ_e + gy y_e ẏ_e + gθ θ_e θ̇_e),
//! ```
//!
//! s₀ through σᵢ = sᵢ − s₀ in φᵢ (18), Q through ṡ₀ = ϖ = W(t, Q) of (20) in α (30)
//! and ṡᵢ (22), and Q̇ through s̈₀ in α̇, hence in Φ, τ (34) and dΘ̂/dt (35). qⱼ depends
//! on robot j alone; q̇ⱼ on robot j, s₀ (through ṡⱼ) and Q (through ϖ); ṡ₀ on Q alone.
//! That is the structure [`BlockAggregateSystem`] states: the solver differences
//! `DynamicLoop::evaluate_with` with `(s₀, Q, Q̇)` frozen.

use crate::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES, SHARED};
use crate::errors::NumericalFailure;
use crate::integrator::BlockAggregateSystem;

impl BlockAggregateSystem<DYNAMIC_ROBOT_STATES, SHARED> for DynamicLoop<'_> {
    fn rhs_with_shared(
        &mut self,
        t: f64,
        y: &[f64],
        frozen: Option<&[f64; SHARED]>,
        dy: &mut [f64],
        parts: &mut [[f64; SHARED]],
    ) -> Result<[f64; SHARED], NumericalFailure> {
        self.evaluate_with(t, y, frozen)?;
        self.write_rates(y, dy);
        parts.copy_from_slice(self.parts());
        let sh = self.shared();
        Ok([frozen.map_or(y[y.len() - 1], |v| v[0]), sh.quadratic_form, sh.quadratic_form_dot])
    }
}

/// The dynamic loop's structured Newton solver.
pub type DynamicNewton = crate::integrator::BlockAggregateNewton<DYNAMIC_ROBOT_STATES, SHARED>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::{DenseNewton, NewtonSolver};
    use crate::reference;
    use nalgebra::{Complex, DMatrix, DVector};
    use proptest::prelude::*;

    /// The EtsRo reference scenario's loop (three robots on the Fig. 4 paths), or its
    /// first `n` robots.
    fn etsro(n: usize) -> (crate::formation::Formation, Vec<crate::dynamic_loop::RobotDynamics>) {
        let s = reference::etsro();
        let mut f = s.formation().clone();
        f.robots.truncate(n);
        let d = s.dynamics().expect("dynamic")[..n].to_vec();
        (f, d)
    }

    /// A state away from the start: poses, path parameters, velocities and estimates
    /// moved by `p` (estimates kept inside their projection bounds' interior).
    fn moved_state(lp: &DynamicLoop<'_>, p: &[f64; 7]) -> Vec<f64> {
        let mut y = lp.initial_state();
        let n = lp.formation().robots.len();
        for i in 0..n {
            let b = DYNAMIC_ROBOT_STATES * i;
            let k = i as f64 + 1.0;
            y[b] += p[0] * k;
            y[b + 1] += p[1];
            y[b + 2] += p[2] / k;
            y[b + 3] += p[3] * k;
            y[b + 4] = p[4];
            y[b + 5] = p[5] * k;
            for j in 0..6 {
                y[b + 6 + j] *= 1.0 + p[6] * ((i + j) as f64).sin();
            }
        }
        let last = y.len() - 1;
        y[last] += 0.5 * p[3];
        y
    }

    fn state_moves() -> impl Strategy<Value = [f64; 7]> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -2.0f64..2.0, -0.3f64..0.5, -0.5f64..0.5, -0.3f64..0.3)
            .prop_map(|(a, b, c, d, e, f, g)| [a, b, c, d, e, f, g])
    }

    fn structured(lp: &mut DynamicLoop<'_>, t: f64, y: &[f64]) -> DynamicNewton {
        let mut fy = vec![0.0; y.len()];
        lp.rhs(t, y, &mut fy).unwrap();
        let mut nw = DynamicNewton::new(lp.formation().robots.len());
        let spent = NewtonSolver::<DynamicLoop>::jacobian(&mut nw, lp, t, y, &fy).unwrap();
        assert_eq!(spent, 1 + 12 + 3);
        nw
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]

        /// The contract of [`BlockAggregateSystem`], exactly: with `(s₀, Q, Q̇)` frozen,
        /// moving robot j (or the state's s₀) changes no other robot's rates or parts,
        /// and the last rate not at all.
        #[test]
        fn frozen_shared_values_isolate_the_robots(p in state_moves(), t in 0.0f64..5.0, j in 0usize..3, k in 0usize..13, step in -0.3f64..0.3) {
            let (f, d) = etsro(3);
            let mut lp = DynamicLoop::new(&f, &d);
            let y = moved_state(&lp, &p);
            let m = y.len();
            let (mut base, mut moved) = (vec![0.0; m], vec![0.0; m]);
            let (mut pb, mut pm) = (vec![[0.0; SHARED]; 3], vec![[0.0; SHARED]; 3]);
            let shared = lp.rhs_with_shared(t, &y, None, &mut base, &mut pb).unwrap();
            let mut z = y.clone();
            // k = 12 moves s₀, else entry k of robot j.
            let at = if k == 12 { m - 1 } else { DYNAMIC_ROBOT_STATES * j + k };
            z[at] += step;
            lp.rhs_with_shared(t, &z, Some(&shared), &mut moved, &mut pm).unwrap();
            for i in 0..3 {
                if k == 12 || i != j {
                    let o = DYNAMIC_ROBOT_STATES * i;
                    prop_assert_eq!(&base[o..o + DYNAMIC_ROBOT_STATES], &moved[o..o + DYNAMIC_ROBOT_STATES]);
                    prop_assert_eq!(&pb[i][1..], &pm[i][1..]);
                }
            }
            prop_assert_eq!(base[m - 1], moved[m - 1]);
        }

        /// J v against a central difference of the whole vector field along v (every
        /// evaluation computes the shared values from the state), row by row, relative
        /// to the row's |J| |v|: a missing coupling term shows at its own size.
        #[test]
        fn structured_jacobian_matches_directional_differences(p in state_moves(), t in 0.0f64..5.0, seed in 0u64..1000) {
            let (f, d) = etsro(3);
            let mut lp = DynamicLoop::new(&f, &d);
            let y = moved_state(&lp, &p);
            let m = y.len();
            let v: Vec<f64> = (0..m).map(|i| ((i as f64 + 1.0) * (seed as f64 + 0.5)).sin() * (1e-2 + 0.1 * y[i].abs())).collect();
            let j = structured(&mut lp, t, &y).jacobian_matrix().to_dense();
            let jv = &j * DVector::from_column_slice(&v);
            let size = j.abs() * DVector::from_iterator(m, v.iter().map(|x| x.abs()));
            let h = 1e-4;
            let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
            let yp: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a + h * b).collect();
            let ym: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a - h * b).collect();
            lp.rhs(t, &yp, &mut fp).unwrap();
            lp.rhs(t, &ym, &mut fm).unwrap();
            let mut f0 = vec![0.0; m];
            lp.rhs(t, &y, &mut f0).unwrap();
            let v_max = v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            for r in 0..m {
                let cd = (fp[r] - fm[r]) / (2.0 * h);
                // The solver's forward differences resolve an entry to about
                // u |f_r| / δ: where ∂f_r is tiny against f_r (ṡ₀ = W(t, Q) at large Q,
                // W_Q ∝ sech² Q), that is what is left of the row.
                let noise = 1e-7 * (1.0 + f0[r].abs()) * v_max;
                prop_assert!((jv[r] - cd).abs() <= 1e-4 * size[r] + noise, "row {r}: J v = {} vs {cd} (|J||v| = {})", jv[r], size[r]);
            }
        }
    }

    #[test]
    fn the_robots_really_are_coupled() {
        let (f, d) = etsro(3);
        let mut lp = DynamicLoop::new(&f, &d);
        let y = moved_state(&lp, &[0.3, -0.2, 0.4, 1.0, 0.2, 0.1, 0.1]);
        let j = structured(&mut lp, 1.0, &y).jacobian_matrix().to_dense();
        // Robot 1's rates depend on robot 2's state (through Q and Q̇), and every
        // robot's ṡᵢ on s₀.
        assert!(j.view((0, 12), (12, 12)).abs().max() > 1e-6, "{j}");
        for i in 0..3 {
            assert!(j[(12 * i + 3, 36)].abs() > 1e-6);
        }
    }

    /// The 12-state blocks' solves against dense LU of the same matrix.
    #[test]
    fn structured_solves_match_dense_lu() {
        let (f, d) = etsro(3);
        let mut lp = DynamicLoop::new(&f, &d);
        let y = moved_state(&lp, &[0.2, 0.3, -0.5, -1.0, 0.3, 0.2, 0.2]);
        let mut nw = structured(&mut lp, 2.0, &y);
        let j = nw.jacobian_matrix().to_dense();
        let m = y.len();
        let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.37).sin() + 0.1).collect();
        let bi: Vec<f64> = (0..m).map(|i| (i as f64 * 0.71).cos()).collect();
        let gamma = 37.5;
        assert!(NewtonSolver::<DynamicLoop>::factor_real(&mut nw, gamma));
        let mut x = b.clone();
        NewtonSolver::<DynamicLoop>::solve_real(&mut nw, &mut x);
        let xd = (DMatrix::identity(m, m) * gamma - &j).lu().solve(&DVector::from_column_slice(&b)).unwrap();
        let err = (DVector::from_column_slice(&x) - &xd).abs().max();
        assert!(err < 1e-11 * (1.0 + xd.abs().max()), "real solve error {err}");
        let (al, be) = (21.0, -13.0);
        assert!(NewtonSolver::<DynamicLoop>::factor_complex(&mut nw, al, be));
        let (mut xr, mut xi) = (b.clone(), bi.clone());
        NewtonSolver::<DynamicLoop>::solve_complex(&mut nw, &mut xr, &mut xi);
        let shift = Complex::new(al, be);
        let dc =
            DMatrix::from_fn(m, m, |r, k| if r == k { shift } else { Complex::new(0.0, 0.0) } - j[(r, k)]);
        let xc = dc.lu().solve(&DVector::from_fn(m, |i, _| Complex::new(b[i], bi[i]))).unwrap();
        let scale = 1.0 + xc.iter().map(|z| z.norm()).fold(0.0, f64::max);
        for i in 0..m {
            let e = (Complex::new(xr[i], xi[i]) - xc[i]).norm();
            assert!(e < 1e-11 * scale, "complex solve error {e} at {i}");
        }
    }

    /// Radau IIA with the structured solver and with the dense reference (its own
    /// forward differences, dense LU) follow the same trajectory: the two differ in
    /// the Newton matrix only, which changes the iteration, not the solution.
    #[test]
    fn radau_with_the_structured_solver_follows_the_dense_reference() {
        fn run<'a>(
            lp: &mut DynamicLoop<'a>,
            newton: &mut dyn NewtonSolver<DynamicLoop<'a>>,
        ) -> (Vec<Vec<f64>>, crate::integrator::StepStats) {
            let y0 = lp.initial_state();
            let tol = crate::integrator::Tolerances::new(1e-8, 1e-10);
            let grid = (0..=30).map(|k| 0.1 * k as f64);
            let mut out = Vec::new();
            let (_, steps, _) = crate::integrator::Radau5::new(y0.len())
                .integrate(lp, newton, 0.0, &y0, 3.0, &tol, grid, |_, _, y: &[f64]| {
                    out.push(y.to_vec());
                    Ok::<(), NumericalFailure>(())
                })
                .unwrap();
            (out, steps)
        }
        let (f, d) = etsro(3);
        let mut lp = DynamicLoop::new(&f, &d);
        let n = lp.state_len();
        let (structured, s_steps) = run(&mut lp, &mut DynamicNewton::new(3));
        let (dense, d_steps) = run(&mut lp, &mut DenseNewton::new(n));
        assert_eq!(structured.len(), 31);
        let mut worst: f64 = 0.0;
        for (a, b) in structured.iter().zip(&dense) {
            for (x, y) in a.iter().zip(b) {
                worst = worst.max((x - y).abs() / (1.0 + y.abs()));
            }
        }
        // Radau IIA's local tolerance is 0.1 rtol^(2/3) ≈ 5e-7.
        assert!(worst < 5e-6, "structured and dense differ by {worst}");
        // The structured Jacobian costs 16 right-hand sides, the dense one 37.
        assert!(s_steps.rhs_evaluations < d_steps.rhs_evaluations, "{s_steps:?} vs {d_steps:?}");
    }

    #[test]
    fn the_unfrozen_evaluation_is_the_vector_field() {
        let (f, d) = etsro(3);
        let mut lp = DynamicLoop::new(&f, &d);
        let y = moved_state(&lp, &[0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]);
        let m = y.len();
        let (mut a, mut b) = (vec![0.0; m], vec![0.0; m]);
        let mut parts = vec![[0.0; SHARED]; 3];
        lp.rhs(0.4, &y, &mut a).unwrap();
        let shared = lp.rhs_with_shared(0.4, &y, None, &mut b, &mut parts).unwrap();
        assert_eq!(a, b);
        // Frozen at the values it computes, it is the same field again.
        lp.rhs_with_shared(0.4, &y, Some(&shared), &mut b, &mut parts).unwrap();
        assert_eq!(a, b);
        assert_eq!(shared[0], y[m - 1]);
        assert_eq!(shared[1], parts.iter().map(|p| p[1]).sum::<f64>());
        assert_eq!(shared[2], parts.iter().map(|p| p[2]).sum::<f64>());
        assert_eq!(shared[1], lp.shared().quadratic_form);
    }

    #[test]
    fn block_spectral_radius_sees_the_torque_gain() {
        let (f, mut d) = etsro(2);
        let mut lp = DynamicLoop::new(&f, &d);
        let y = lp.initial_state();
        let stiff = structured(&mut lp, 0.0, &y).jacobian_matrix().block_spectral_radius();
        // ω's mode of the torque loop (34) on the true plant (29): −K1₂₂ / M̄22.
        let omega_mode = d[0].k1[(1, 1)] / d[0].plant.m_bar[(1, 1)];
        assert!((stiff - omega_mode).abs() < 0.1 * omega_mode, "{stiff} vs {omega_mode}");
        for r in &mut d {
            r.k1 /= 100.0;
        }
        let mut lp = DynamicLoop::new(&f, &d);
        let soft = structured(&mut lp, 0.0, &y).jacobian_matrix().block_spectral_radius();
        assert!(soft < stiff / 5.0, "{soft} vs {stiff}");
    }
}
