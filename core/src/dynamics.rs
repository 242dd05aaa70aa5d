//! The dynamic model (29) of a differential-drive robot in body velocities
//! `ν = (v, ω)` (docs/theory.md section 4, erratum 4: the congruence `TᵀMT`, not `B⁻¹MB`).

use nalgebra::{Matrix2, Vector2, Vector6};
use serde::{Deserialize, Serialize};

/// Wheel-level physical parameters (Fukao et al., 2000).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WheelParameters {
    /// Wheel radius r (m).
    pub r: f64,
    /// Half axle length b (m).
    pub b: f64,
    /// Distance a from the axle centre to the mass centre (m).
    pub a: f64,
    /// Body mass m_c (kg).
    pub m_c: f64,
    /// Wheel mass m_w (kg).
    pub m_w: f64,
    /// Body inertia I_c (kg m²).
    pub i_c: f64,
    /// Wheel inertia about its axle I_w (kg m²).
    pub i_w: f64,
    /// Wheel inertia about a diameter I_m (kg m²).
    pub i_m: f64,
    /// Right wheel damping d11 (N m s).
    pub d11: f64,
    /// Left wheel damping d22 (N m s).
    pub d22: f64,
}

impl WheelParameters {
    /// The EtsRo robot of the paper's Table 1, with our documented damping
    /// d11 = d22 = 0.05 N m s (the paper gives none).
    pub const ETSRO: WheelParameters = WheelParameters {
        r: 0.04,
        b: 0.1,
        a: 0.02,
        m_c: 2.3,
        m_w: 0.28,
        i_c: 0.01,
        i_w: 0.0056,
        i_m: 0.002,
        d11: 0.05,
        d22: 0.05,
    };

    /// Total mass `m = m_c + 2 m_w`.
    pub fn mass(&self) -> f64 {
        self.m_c + 2.0 * self.m_w
    }

    /// Total inertia `I = m_c a² + 2 m_w b² + I_c + 2 I_m`.
    pub fn inertia(&self) -> f64 {
        self.m_c * self.a * self.a + 2.0 * self.m_w * self.b * self.b + self.i_c + 2.0 * self.i_m
    }

    /// The wheel-level model `M η̇ + C(ω) η + D η = τ`: `(M, c, D)` with
    /// `C(ω) = c ω [[0, 1], [−1, 0]]`.
    pub fn wheel_level(&self) -> (Matrix2<f64>, f64, Matrix2<f64>) {
        let (r, b) = (self.r, self.b);
        let (m, i) = (self.mass(), self.inertia());
        let m11 = r * r * (m * b * b + i) / (4.0 * b * b) + self.i_w;
        let m12 = r * r * (m * b * b - i) / (4.0 * b * b);
        let c = r * r * self.m_c * self.a / (2.0 * b);
        (Matrix2::new(m11, m12, m12, m11), c, Matrix2::new(self.d11, 0.0, 0.0, self.d22))
    }

    /// `T` with `η = T ν`: `T = (1/r) [[1, b], [1, −b]]`.
    pub fn wheel_map(&self) -> Matrix2<f64> {
        Matrix2::new(1.0, self.b, 1.0, -self.b) / self.r
    }

    /// The body-velocity model (29).
    pub fn body_model(&self) -> BodyModel {
        let (r, b) = (self.r, self.b);
        let r2 = r * r;
        let dsum = self.d11 + self.d22;
        let ddiff = self.d11 - self.d22;
        BodyModel {
            m_bar: Matrix2::new(
                self.mass() + 2.0 * self.i_w / r2,
                0.0,
                0.0,
                self.inertia() + 2.0 * b * b * self.i_w / r2,
            ),
            mca: self.m_c * self.a,
            d_bar: Matrix2::new(dsum, b * ddiff, b * ddiff, b * b * dsum) / r2,
            b_bar: Matrix2::new(1.0, 1.0, b, -b) / r,
        }
    }
}

/// (29): `M̄ ν̇ + C̄(ω) ν + D̄ ν = B̄ τ`, with `C̄(ω) = m_c a ω [[0, −1], [1, 0]]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyModel {
    /// `M̄ = diag(m + 2 I_w / r², I + 2 b² I_w / r²)`.
    pub m_bar: Matrix2<f64>,
    /// `m_c a`, the coefficient of C̄.
    pub mca: f64,
    /// `D̄ = (1/r²) [[d11 + d22, b (d11 − d22)], [b (d11 − d22), b² (d11 + d22)]]`.
    pub d_bar: Matrix2<f64>,
    /// `B̄ = (1/r) [[1, 1], [b, −b]]`.
    pub b_bar: Matrix2<f64>,
}

impl BodyModel {
    /// `C̄(ω)`.
    pub fn c_bar(&self, omega: f64) -> Matrix2<f64> {
        Matrix2::new(0.0, -self.mca * omega, self.mca * omega, 0.0)
    }

    /// The parameter vector `Θ = (m_c a, M̄11, M̄22, D̄11, D̄12, D̄22)` of section 4.
    pub fn theta(&self) -> Vector6<f64> {
        Vector6::new(
            self.mca,
            self.m_bar[(0, 0)],
            self.m_bar[(1, 1)],
            self.d_bar[(0, 0)],
            self.d_bar[(0, 1)],
            self.d_bar[(1, 1)],
        )
    }

    /// `ν̇ = M̄⁻¹ (B̄ τ − C̄(ω) ν − D̄ ν)` (29).
    #[inline]
    pub fn acceleration(&self, nu: Vector2<f64>, tau: Vector2<f64>) -> Vector2<f64> {
        let rhs = self.b_bar * tau - self.c_bar(nu.y) * nu - self.d_bar * nu;
        // M̄ is diagonal (section 4).
        Vector2::new(rhs.x / self.m_bar[(0, 0)], rhs.y / self.m_bar[(1, 1)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn etsro_values_of_section_4() {
        let m = WheelParameters::ETSRO.body_model();
        assert_relative_eq!(m.m_bar[(0, 0)], 9.86, epsilon = 1e-12);
        assert_relative_eq!(m.m_bar[(1, 1)], 0.09052, epsilon = 1e-12);
        assert_relative_eq!(m.mca, 0.046, epsilon = 1e-15);
        assert_relative_eq!(m.d_bar[(0, 0)], 62.5, epsilon = 1e-12);
        assert_relative_eq!(m.d_bar[(1, 1)], 0.625, epsilon = 1e-12);
        assert_eq!(m.d_bar[(0, 1)], 0.0);
    }

    fn parameters_strategy() -> impl Strategy<Value = WheelParameters> {
        (
            0.02f64..0.2,
            0.05f64..0.5,
            -0.1f64..0.1,
            0.5f64..20.0,
            0.05f64..2.0,
            1e-3f64..0.5,
            1e-4f64..0.01,
            1e-4f64..0.01,
            0.0f64..0.5,
            0.0f64..0.5,
        )
            .prop_map(|(r, b, a, m_c, m_w, i_c, i_w, i_m, d11, d22)| WheelParameters {
                r,
                b,
                a,
                m_c,
                m_w,
                i_c,
                i_w,
                i_m,
                d11,
                d22,
            })
    }

    proptest! {
        /// Erratum 4: the body model is the congruence TᵀMT, TᵀCT, TᵀDT, B̄ = Tᵀ of the
        /// wheel-level model, and keeps M̄, D̄ symmetric and C̄ skew-symmetric.
        #[test]
        fn body_model_is_the_congruence_of_the_wheel_model(p in parameters_strategy(), omega in -5.0f64..5.0) {
            let (mw, c, dw) = p.wheel_level();
            let t = p.wheel_map();
            let m = p.body_model();
            let cw = Matrix2::new(0.0, c * omega, -c * omega, 0.0);
            assert_relative_eq!(t.transpose() * mw * t, m.m_bar, max_relative = 1e-12, epsilon = 1e-12);
            assert_relative_eq!(t.transpose() * cw * t, m.c_bar(omega), max_relative = 1e-12, epsilon = 1e-12);
            assert_relative_eq!(t.transpose() * dw * t, m.d_bar, max_relative = 1e-12, epsilon = 1e-12);
            assert_relative_eq!(t.transpose(), m.b_bar, max_relative = 1e-15);
            let cb = m.c_bar(omega);
            assert_relative_eq!(cb + cb.transpose(), Matrix2::zeros(), epsilon = 1e-15);
            prop_assert!(m.m_bar[(0, 0)] > 0.0 && m.m_bar[(1, 1)] > 0.0);
            prop_assert!(m.d_bar.determinant() >= -1e-12 * m.d_bar.norm_squared());
            prop_assert!(m.b_bar.determinant().abs() > 0.0);
        }

        /// The similarity transform the paper prints, B⁻¹MB with B = T, breaks the
        /// skew-symmetry of C (erratum 4); the congruence keeps it.
        #[test]
        fn similarity_transform_breaks_skew_symmetry(p in parameters_strategy(), omega in 0.5f64..5.0) {
            let (_, c, _) = p.wheel_level();
            let t = p.wheel_map();
            let cw = Matrix2::new(0.0, c * omega, -c * omega, 0.0);
            let sim = t.try_inverse().unwrap() * cw * t;
            prop_assume!(c.abs() > 1e-6);
            prop_assert!((sim + sim.transpose()).norm() > 1e-9 * sim.norm());
        }
    }
}
