//! The exact motion of a unicycle (1) under a held input `(v, ω)`:
//! `θ(τ) = θ + ωτ`, `p(τ) = p + vτ sinc(ωτ/2) (cos(θ + ωτ/2), sin(θ + ωτ/2))`.
//! The look-ahead point moves on the circle
//! `p̃(τ) = p̃ + τ sinc(ωτ/2) R(θ + ωτ/2) (v, λω)`, which the sampled filter's
//! condition (fact 3) bounds, and which its delay predictor uses.

use crate::formation::Pose;

/// `sin x / x`, with its series where the quotient loses digits.
pub fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        // 1 − x²/6 + x⁴/120: the next term is below 1e-18 here.
        let x2 = x * x;
        1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    } else {
        x.sin() / x
    }
}

/// The pose after `tau` under the held input `(v, omega)`.
pub fn advance(p: Pose, v: f64, omega: f64, tau: f64) -> Pose {
    let half = 0.5 * omega * tau;
    let chord = v * tau * sinc(half);
    let (sn, cs) = (p.theta + half).sin_cos();
    Pose { x: p.x + chord * cs, y: p.y + chord * sn, theta: p.theta + omega * tau }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::errors::NumericalFailure;
    use crate::integrator::{Dopri5, OdeSystem, Tolerances};
    use proptest::prelude::*;

    struct Unicycle {
        v: f64,
        omega: f64,
    }

    impl OdeSystem for Unicycle {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
            dy[0] = self.v * y[2].cos();
            dy[1] = self.v * y[2].sin();
            dy[2] = self.omega;
            Ok(())
        }
    }

    proptest! {
        /// The closed form against an independent integration of (1) at tight tolerance.
        #[test]
        fn the_arc_is_the_solution_of_the_unicycle(
            x in -5.0f64..5.0, y in -5.0f64..5.0, theta in -4.0f64..4.0,
            v in -2.0f64..2.0, omega in -5.0f64..5.0, tau in 0.0f64..2.0,
        ) {
            let p = advance(Pose { x, y, theta }, v, omega, tau);
            let mut sys = Unicycle { v, omega };
            let tol = Tolerances::new(1e-12, 1e-13);
            let (end, _) = Dopri5::new(3)
                .integrate(&mut sys, 0.0, &[x, y, theta], tau, &tol, [], |_: &mut Unicycle, _, _| {
                    Ok::<(), NumericalFailure>(())
                })
                .unwrap();
            prop_assert!((p.x - end[0]).abs() < 1e-9 && (p.y - end[1]).abs() < 1e-9, "{p:?} vs {end:?}");
            prop_assert!((p.theta - end[2]).abs() < 1e-12);
        }

        /// The series branch meets the quotient at the switch.
        #[test]
        fn sinc_is_continuous_at_the_switch(x in 0.5e-4f64..2e-4) {
            let q = x.sin() / x;
            prop_assert!((sinc(x) - q).abs() <= 4.0 * f64::EPSILON);
        }
    }

    #[test]
    fn a_straight_input_moves_along_the_heading() {
        let p = advance(Pose { x: 1.0, y: 2.0, theta: 0.0 }, 3.0, 0.0, 0.5);
        assert_eq!((p.x, p.y, p.theta), (2.5, 2.0, 0.0));
    }
}
