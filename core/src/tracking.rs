//! Tracking errors in the robot's own frame (7).

use nalgebra::Vector2;

use crate::formation::Pose;

/// `(x_e, y_e, θ_e)` of one robot (7).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackingError {
    /// Along-heading error `x_e`.
    pub xe: f64,
    /// Lateral error `y_e`.
    pub ye: f64,
    /// Heading error `θ_e`, wrapped into (−π, π].
    pub thetae: f64,
}

/// Wraps an angle into (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let r = a.rem_euclid(TAU);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

impl TrackingError {
    /// (7): `x_e = cos θ (x − x_d) + sin θ (y − y_d)`, `y_e = −sin θ (x − x_d) + cos θ (y − y_d)`,
    /// `θ_e = θ − θ_d` wrapped.
    #[inline]
    pub fn new(pose: &Pose, desired: Vector2<f64>, theta_d: f64) -> Self {
        Self::with_heading_trig(pose, desired, theta_d, pose.theta.sin_cos())
    }

    /// [`TrackingError::new`] with `(sin θ, cos θ)` of the robot's heading given: the
    /// closed loop reuses them for the unicycle rates (1).
    #[inline]
    pub fn with_heading_trig(pose: &Pose, desired: Vector2<f64>, theta_d: f64, (sn, cs): (f64, f64)) -> Self {
        let dx = pose.x - desired.x;
        let dy = pose.y - desired.y;
        TrackingError {
            xe: cs * dx + sn * dy,
            ye: -sn * dx + cs * dy,
            thetae: wrap_angle(pose.theta - theta_d),
        }
    }

    /// `x_e² + y_e² + θ_e²`.
    pub fn norm_squared(&self) -> f64 {
        self.xe * self.xe + self.ye * self.ye + self.thetae * self.thetae
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_is_half_open() {
        assert_eq!(wrap_angle(PI), PI);
        assert_relative_eq!(wrap_angle(-PI), PI, epsilon = 1e-15);
        assert_relative_eq!(wrap_angle(3.0 * PI / 2.0), -PI / 2.0, epsilon = 1e-15);
        assert_relative_eq!(wrap_angle(7.0), 7.0 - 2.0 * PI, epsilon = 1e-15);
    }

    #[test]
    fn hand_computed_errors() {
        // Robot at (1, 1) heading π/2, desired (0, 0) heading 0:
        // x_e = cos(π/2)·1 + sin(π/2)·1 = 1, y_e = −1 + 0 = −1, θ_e = π/2.
        let e = TrackingError::new(&Pose { x: 1.0, y: 1.0, theta: PI / 2.0 }, Vector2::zeros(), 0.0);
        assert_relative_eq!(e.xe, 1.0, epsilon = 1e-15);
        assert_relative_eq!(e.ye, -1.0, epsilon = 1e-15);
        assert_relative_eq!(e.thetae, PI / 2.0, epsilon = 1e-15);
    }

    proptest! {
        #[test]
        fn wrapped_angle_is_in_range_and_congruent(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI && w <= PI);
            let k = (a - w) / (2.0 * PI);
            prop_assert!((k - k.round()).abs() < 1e-9);
        }

        #[test]
        fn error_is_a_rotation_of_the_position_error(x in -5.0f64..5.0, y in -5.0f64..5.0, th in -10.0f64..10.0) {
            let e = TrackingError::new(&Pose { x, y, theta: th }, Vector2::new(0.3, -0.2), 0.1);
            let d2 = (x - 0.3).powi(2) + (y + 0.2).powi(2);
            assert_relative_eq!(e.xe * e.xe + e.ye * e.ye, d2, max_relative = 1e-12, epsilon = 1e-12);
        }
    }
}
