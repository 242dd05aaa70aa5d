//! V̇ along a vector field by the exact chain rule through V (14), and the right-hand
//! side of (19), computed here independently of `formation-core`'s controller.

use nalgebra::Vector2;

use formation_core::closed_loop::ROBOT_STATES;
use formation_core::tracking::wrap_angle;
use formation_core::Formation;

use crate::cases::Scratch;

/// V̇ and the right-hand side of (19) at one state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LyapunovRate {
    /// `∇V · f`, V̇ along the vector field f.
    pub v_dot: f64,
    /// `−Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ)`, the right-hand side of (19).
    pub rhs19: f64,
    /// `1 + Σ |terms|` of both sides: the scale of their rounding errors.
    pub scale: f64,
}

impl LyapunovRate {
    /// `|V̇ − rhs(19)| / scale`.
    pub fn residual(&self) -> f64 {
        (self.v_dot - self.rhs19).abs() / self.scale
    }
}

/// V̇ from the state `scratch.y`, its derivative `scratch.dy` and the path
/// derivatives `scratch.derivs`, by the chain rule through V (14) (with
/// `σᵢ = sᵢ − s₀`, `(x_d', y_d') = ξᵢ'(sᵢ)`, `ω̄_d` the curvature form):
///
/// ```text
/// ∂V/∂xᵢ = x_e cos θ − y_e sin θ          ∂V/∂yᵢ = x_e sin θ + y_e cos θ
/// ∂V/∂θᵢ = θ_e
/// ∂V/∂sᵢ = −x_e (cos θ x_d' + sin θ y_d') − y_e (−sin θ x_d' + cos θ y_d') − θ_e ω̄_d + γ σᵢ
/// ∂V/∂s₀ = −Σ γ σᵢ
/// ```
///
/// (∂x_e/∂θ = y_e and ∂y_e/∂θ = −x_e cancel in ∂V/∂θ; θ_d' = ω̄_d.)
///
/// θ_d of each robot is the one [`Scratch::fill`] computed from the same ξ'.
pub fn lyapunov_rate(f: &Formation, scratch: &Scratch) -> LyapunovRate {
    rate(f, &scratch.y, &scratch.dy, &scratch.derivs, ROBOT_STATES, |i, _| scratch.theta_d[i])
}

/// [`lyapunov_rate`] for a state with `stride` entries per robot, the first four of
/// which are `(x, y, θ, s)` (the kinematic loop: 4; the dynamic loop: 12), and
/// `derivs[i]` starting with `[ξ, ξ', ξ'']` of robot i at its sᵢ.
pub fn lyapunov_rate_in<const K: usize>(
    f: &Formation,
    y: &[f64],
    dy: &[f64],
    derivs: &[[Vector2<f64>; K]],
    stride: usize,
) -> LyapunovRate {
    rate(f, y, dy, derivs, stride, |_, d| d[1].y.atan2(d[1].x))
}

/// [`lyapunov_rate_in`] with θ_d of robot i given by `theta_d(i, derivs[i])`.
#[inline]
fn rate<const K: usize>(
    f: &Formation,
    y: &[f64],
    dy: &[f64],
    derivs: &[[Vector2<f64>; K]],
    stride: usize,
    theta_d: impl Fn(usize, &[Vector2<f64>; K]) -> f64,
) -> LyapunovRate {
    let s0 = y[y.len() - 1];
    let eps = f.sync.eps_omega;
    let (mut v_dot, mut rhs19, mut scale) = (0.0, 0.0, 1.0);
    let mut ds0_coeff = 0.0;
    let mut ds0_abs = 0.0;
    for (i, (robot, d)) in f.robots.iter().zip(derivs).enumerate() {
        let b = stride * i;
        let (x, yy, theta, s) = (y[b], y[b + 1], y[b + 2], y[b + 3]);
        let (d0, d1, d2) = (d[0], d[1], d[2]);
        let speed2 = d1.x * d1.x + d1.y * d1.y;
        let v_bar = speed2.sqrt();
        let omega_bar = (d1.x * d2.y - d2.x * d1.y) / speed2;
        let theta_d = theta_d(i, d);
        let (sn, cs) = theta.sin_cos();
        let (ex, ey) = (x - d0.x, yy - d0.y);
        // (7)
        let xe = cs * ex + sn * ey;
        let ye = -sn * ex + cs * ey;
        let te = wrap_angle(theta - theta_d);
        let sigma = s - s0;
        let g = &robot.gains;

        let along = cs * d1.x + sn * d1.y;
        let across = -sn * d1.x + cs * d1.y;
        let grad = [
            xe * cs - ye * sn,
            xe * sn + ye * cs,
            te,
            -xe * along - ye * across - te * omega_bar + g.gamma * sigma,
        ];
        let grad_abs = [
            (xe * cs).abs() + (ye * sn).abs(),
            (xe * sn).abs() + (ye * cs).abs(),
            te.abs(),
            (xe * along).abs() + (ye * across).abs() + (te * omega_bar).abs() + (g.gamma * sigma).abs(),
        ];
        for k in 0..4 {
            v_dot += grad[k] * dy[b + k];
            scale += grad_abs[k] * dy[b + k].abs();
        }
        ds0_coeff -= g.gamma * sigma;
        ds0_abs += (g.gamma * sigma).abs();

        // φ of (18) and the robot's term of (19).
        let (st, ct) = te.sin_cos();
        let phi = -v_bar * ct * xe + ye * v_bar * st - te * omega_bar + g.gamma * sigma;
        let tanh_phi = phi.tanh();
        let terms = [g.k1 * xe * xe, g.k2 * te * te, eps * phi * tanh_phi];
        let phi_abs = (v_bar * ct * xe).abs()
            + (ye * v_bar * st).abs()
            + (te * omega_bar).abs()
            + (g.gamma * sigma).abs();
        rhs19 -= terms[0] + terms[1] + terms[2];
        scale += terms[0] + terms[1] + eps * phi_abs * tanh_phi.abs();
    }
    let s0_dot = dy[dy.len() - 1];
    v_dot += ds0_coeff * s0_dot;
    scale += ds0_abs * s0_dot.abs();
    LyapunovRate { v_dot, rhs19, scale }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cases::Case;
    use crate::fixtures::fig4;
    use formation_core::closed_loop::ClosedLoop;

    #[test]
    fn matches_the_core_rhs19_and_a_central_difference() {
        let f = fig4().into_spec().formation;
        let mut lp = ClosedLoop::new(&f);
        let mut case = Case::zeros(3);
        case.t = 0.7;
        case.s0 = 3.0;
        for (i, r) in case.robots.iter_mut().enumerate() {
            r.s = 2.5 + i as f64;
            r.dx = 0.3 - 0.2 * i as f64;
            r.dy = -0.4 + 0.5 * i as f64;
            r.dtheta = 0.2 * i as f64 - 0.3;
        }
        let mut sc = Scratch::new(3);
        sc.fill(&f, &case);
        lp.rhs(case.t, &sc.y, &mut sc.dy).unwrap();
        // The loop fed with fill's path values computes the same field, bit for bit.
        let mut dy = vec![0.0; sc.dy.len()];
        lp.rhs_with_path_derivatives(case.t, &sc.y, &sc.derivs, &mut dy).unwrap();
        assert_eq!(
            dy.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            sc.dy.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let rate = lyapunov_rate(&f, &sc);
        // fill's θ_d gives the same rate as recomputing it from ξ'.
        assert_eq!(rate, lyapunov_rate_in(&f, &sc.y, &sc.dy, &sc.derivs, ROBOT_STATES));
        assert!(rate.residual() < 1e-13, "{rate:?}");
        let core = lp.lyapunov_rate_rhs19();
        assert!((rate.rhs19 - core).abs() < 1e-12 * (1.0 + core.abs()));
        // Secondary check: central difference of V along the flow.
        let h = 1e-6;
        let mut v_at = |sign: f64| {
            let y: Vec<f64> = sc.y.iter().zip(&sc.dy).map(|(a, b)| a + sign * h * b).collect();
            lp.evaluate(case.t, &y).unwrap();
            lp.lyapunov()
        };
        let fd = (v_at(1.0) - v_at(-1.0)) / (2.0 * h);
        assert!((fd - rate.v_dot).abs() < 1e-6 * (1.0 + fd.abs()), "{fd} vs {}", rate.v_dot);
    }
}
