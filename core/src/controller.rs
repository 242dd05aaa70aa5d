//! The kinematic formation controller (12), (18) of docs/theory.md section 3.

use crate::formation::KinematicGains;
use crate::quantities::PathQuantities;
use crate::tracking::TrackingError;

/// `sinc(θ) = sin θ / θ`, `sinc(0) = 1`, evaluated stably near 0 by its Taylor series.
#[inline]
pub fn sinc(theta: f64) -> f64 {
    // Below 1e-3 the series (truncation error below θ⁶/5040 < 2e-22), so no sine.
    if theta * theta < 1e-6 {
        sinc_with_sin(theta, 0.0)
    } else {
        theta.sin() / theta
    }
}

/// Velocities `(v, ω)` commanded to one robot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KinematicCommand {
    /// Forward velocity v (m/s).
    pub v: f64,
    /// Angular velocity ω (rad/s).
    pub omega: f64,
}

/// (12) and (18) with synchronisation rate `ϖ = ṡ₀` (16):
/// `v = −k1 x_e + v̄_d ϖ cos θ_e`,
/// `ω = −k2 θ_e − y_e v̄_d ϖ sinc(θ_e) + ω̄_d ϖ`.
#[inline]
pub fn kinematic_command(
    e: &TrackingError,
    q: &PathQuantities,
    gains: &KinematicGains,
    varpi: f64,
) -> KinematicCommand {
    kinematic_command_with_trig(e, q, gains, varpi, e.thetae.sin_cos())
}

/// [`kinematic_command`] with `(sin θ_e, cos θ_e)` given: the closed loop computes
/// them once for (12), (18) and φ.
#[inline]
pub fn kinematic_command_with_trig(
    e: &TrackingError,
    q: &PathQuantities,
    gains: &KinematicGains,
    varpi: f64,
    (sin_e, cos_e): (f64, f64),
) -> KinematicCommand {
    let vd = q.v_bar * varpi;
    KinematicCommand {
        v: -gains.k1 * e.xe + vd * cos_e,
        omega: -gains.k2 * e.thetae - e.ye * vd * sinc_with_sin(e.thetae, sin_e) + q.omega_bar * varpi,
    }
}

/// [`sinc`] with `sin θ` given (used only away from 0, where sinc is `sin θ / θ`).
#[inline]
pub fn sinc_with_sin(theta: f64, sin_theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < 1e-6 {
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
    } else {
        sin_theta / theta
    }
}

/// The synchronisation error signal of (18):
/// `φ = −v̄_d cos(θ_e) x_e + y_e v̄_d sin(θ_e) − θ_e ω̄_d + γ (sᵢ − s₀)`.
#[inline]
pub fn phi(e: &TrackingError, q: &PathQuantities, gamma: f64, s_minus_s0: f64) -> f64 {
    phi_with_trig(e, q, gamma, s_minus_s0, e.thetae.sin_cos())
}

/// [`phi`] with `(sin θ_e, cos θ_e)` given.
#[inline]
pub fn phi_with_trig(
    e: &TrackingError,
    q: &PathQuantities,
    gamma: f64,
    s_minus_s0: f64,
    (sn, cs): (f64, f64),
) -> f64 {
    -q.v_bar * cs * e.xe + e.ye * q.v_bar * sn - e.thetae * q.omega_bar + gamma * s_minus_s0
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector2;

    #[test]
    fn sinc_is_smooth_at_zero() {
        assert_eq!(sinc(0.0), 1.0);
        for &x in &[1e-8, 1e-4, 9.9e-4, 1.01e-3, 0.5, -2.0] {
            let exact = if x == 0.0 { 1.0 } else { f64::sin(x) / x };
            assert_relative_eq!(sinc(x), exact, max_relative = 1e-15);
        }
    }

    #[test]
    fn hand_computed_command() {
        // x_e = 0.2, y_e = −0.5, θ_e = 0.3; v̄ = 0.1, ω̄ = 0.04; k1 = 2, k2 = 1, γ = 1; ϖ = 5.
        let e = TrackingError { xe: 0.2, ye: -0.5, thetae: 0.3 };
        let q = PathQuantities {
            position: Vector2::zeros(),
            tangent: Vector2::new(0.1, 0.0),
            theta_d: 0.0,
            v_bar: 0.1,
            omega_bar: 0.04,
        };
        let g = KinematicGains { k1: 2.0, k2: 1.0, gamma: 1.0 };
        let u = kinematic_command(&e, &q, &g, 5.0);
        // v = −0.4 + 0.5 cos 0.3 = 0.0776682...
        assert_relative_eq!(u.v, -0.4 + 0.5 * 0.955_336_489_125_606, epsilon = 1e-15);
        // ω = −0.3 + 0.5·0.5·sin(0.3)/0.3 + 0.2 = −0.1 + 0.25·0.985067355...
        assert_relative_eq!(u.omega, -0.1 + 0.25 * 0.985_067_355_537_798_1, epsilon = 1e-15);
        // φ = −0.1·cos(0.3)·0.2 + (−0.5)·0.1·sin(0.3) − 0.3·0.04 + 1·0.25
        let f = phi(&e, &q, 1.0, 0.25);
        let expect = -0.02 * 0.955_336_489_125_606 - 0.05 * 0.295_520_206_661_339_6 - 0.012 + 0.25;
        assert_relative_eq!(f, expect, epsilon = 1e-15);
    }
}
