//! Path quantities of one robot, functions of its own parameter sᵢ (docs/theory.md section 1,
//! equations (3)–(10); erratum 2: ω̄_d is the curvature form).

use nalgebra::Vector2;

/// θ_d, v̄_d and ω̄_d of a path at one parameter value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathQuantities {
    /// ξ(s), the desired position.
    pub position: Vector2<f64>,
    /// ξ'(s).
    pub tangent: Vector2<f64>,
    /// `θ_d = atan2(y_d', x_d')`.
    pub theta_d: f64,
    /// `v̄_d = sqrt(x_d'² + y_d'²)`, speed per unit parameter.
    pub v_bar: f64,
    /// `ω̄_d = (x_d' y_d'' − x_d'' y_d') / (x_d'² + y_d'²)`, turn rate per unit parameter.
    pub omega_bar: f64,
}

/// The s-derivatives v̄_d' and ω̄_d' (section 1), needed by the dynamic controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathRates {
    /// `v̄_d' = (x' x'' + y' y'') / v̄_d`.
    pub v_bar_prime: f64,
    /// `ω̄_d' = [(x' y''' − x''' y')(x'² + y'²) − 2 (x' y'' − x'' y')(x' x'' + y' y'')] / (x'² + y'²)²`.
    pub omega_bar_prime: f64,
}

impl PathQuantities {
    /// From `[ξ, ξ', ξ'']` (at least three derivatives; extra entries are ignored).
    #[inline]
    pub fn from_derivatives(d: &[Vector2<f64>]) -> Self {
        let (p, d1, d2) = (d[0], d[1], d[2]);
        let speed2 = d1.norm_squared();
        PathQuantities {
            position: p,
            tangent: d1,
            theta_d: d1.y.atan2(d1.x),
            v_bar: speed2.sqrt(),
            omega_bar: (d1.x * d2.y - d2.x * d1.y) / speed2,
        }
    }
}

impl PathRates {
    /// From `[ξ, ξ', ξ'', ξ''']` (at least four derivatives).
    pub fn from_derivatives(d: &[Vector2<f64>]) -> Self {
        let (d1, d2, d3) = (d[1], d[2], d[3]);
        let speed2 = d1.norm_squared();
        let dot12 = d1.dot(&d2);
        let cross12 = d1.x * d2.y - d2.x * d1.y;
        let cross13 = d1.x * d3.y - d3.x * d1.y;
        PathRates {
            v_bar_prime: dot12 / speed2.sqrt(),
            omega_bar_prime: (cross13 * speed2 - 2.0 * cross12 * dot12) / (speed2 * speed2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// A circle of radius ρ at rate c: ξ = ρ(cos cs, sin cs).
    fn circle(rho: f64, c: f64, s: f64) -> [Vector2<f64>; 4] {
        let (sn, cs) = (c * s).sin_cos();
        [
            Vector2::new(rho * cs, rho * sn),
            Vector2::new(-rho * c * sn, rho * c * cs),
            Vector2::new(-rho * c * c * cs, -rho * c * c * sn),
            Vector2::new(rho * c * c * c * sn, -rho * c * c * c * cs),
        ]
    }

    /// A parabola ξ = (s, a s²): curvature form known in closed form.
    fn parabola(a: f64, s: f64) -> [Vector2<f64>; 4] {
        [
            Vector2::new(s, a * s * s),
            Vector2::new(1.0, 2.0 * a * s),
            Vector2::new(0.0, 2.0 * a),
            Vector2::zeros(),
        ]
    }

    fn radius_strategy() -> impl Strategy<Value = f64> {
        0.1f64..10.0
    }
    fn rate_strategy() -> impl Strategy<Value = f64> {
        prop_oneof![0.05f64..3.0, -3.0f64..-0.05]
    }

    proptest! {
        #[test]
        fn circle_has_constant_speed_and_turn_rate(rho in radius_strategy(), c in rate_strategy(), s in -10.0f64..10.0) {
            let q = PathQuantities::from_derivatives(&circle(rho, c, s));
            assert_relative_eq!(q.v_bar, rho * c.abs(), max_relative = 1e-12);
            // Turn rate per unit parameter of a circle is its angular rate c.
            assert_relative_eq!(q.omega_bar, c, max_relative = 1e-12);
            let r = PathRates::from_derivatives(&circle(rho, c, s));
            prop_assert!(r.v_bar_prime.abs() < 1e-10 * rho * c.abs());
            prop_assert!(r.omega_bar_prime.abs() < 1e-10 * c.abs());
        }

        #[test]
        fn parabola_matches_closed_form(a in -2.0f64..2.0, s in -3.0f64..3.0) {
            let d = parabola(a, s);
            let q = PathQuantities::from_derivatives(&d);
            let w = 1.0 + 4.0 * a * a * s * s;
            assert_relative_eq!(q.theta_d, (2.0 * a * s).atan(), epsilon = 1e-14);
            assert_relative_eq!(q.v_bar, w.sqrt(), max_relative = 1e-14);
            assert_relative_eq!(q.omega_bar, 2.0 * a / w, epsilon = 1e-14);
            let r = PathRates::from_derivatives(&d);
            assert_relative_eq!(r.v_bar_prime, 4.0 * a * a * s / w.sqrt(), epsilon = 1e-13);
            // d/ds (2a / (1 + 4a²s²)) = −16 a³ s / w²
            assert_relative_eq!(r.omega_bar_prime, -16.0 * a * a * a * s / (w * w), epsilon = 1e-13);
        }
    }
}
