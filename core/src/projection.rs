//! The Lipschitz projection operator of Pomet and Praly (docs/theory.md section 5), applied
//! component-wise to the parameter estimates (erratum 7: the first case is `Ξ ≤ 0`,
//! the second `Ξ > 0 and Ξ' π ≤ 0`).

use serde::{Deserialize, Serialize};

use crate::resolution::{MAX_MAGNITUDE, MIN_SCALE, RESOLUTION};

/// The known interval of one true parameter, `|µ − c| ≤ µ_M`, and the boundary layer `k`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectionBounds {
    /// Centre c.
    pub centre: f64,
    /// Radius µ_M ≥ 0.
    pub radius: f64,
    /// Layer width k > 0.
    pub layer: f64,
}

/// Why a [`ProjectionBounds`] cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProjectionError {
    /// The centre, radius or layer is not a finite number of its sign.
    #[error("the projection bounds need a finite centre, a radius ≥ 0 and a layer > 0, got centre {centre}, radius {radius}, layer {layer}")]
    Invalid {
        /// c.
        centre: f64,
        /// µ_M.
        radius: f64,
        /// k.
        layer: f64,
    },
    /// `|c| + µ_M + k` above [`MAX_MAGNITUDE`]: `(µ_M + k)²` and `k² + 2kµ_M` would overflow.
    #[error("|c| + µ_M + k = {reach:e} is above {max:e}: the squares in Ξ overflow")]
    TooLarge {
        /// `|c| + µ_M + k`.
        reach: f64,
        /// [`MAX_MAGNITUDE`].
        max: f64,
    },
    /// The layer below [`ProjectionBounds::min_layer`]: Ξ is rounding noise.
    #[error(
        "layer k = {layer:e} is below 1e-8·(µ_M + |c|) = {min:e}: the projection's Ξ cannot be resolved in double precision"
    )]
    LayerTooThin {
        /// k.
        layer: f64,
        /// [`ProjectionBounds::min_layer`].
        min: f64,
    },
}

impl ProjectionBounds {
    /// The smallest layer k for which Ξ is resolved: `max(1e-8·(µ_M + |c|), 1e-100)`.
    ///
    /// Why: in the layer the numerator `e² − µ_M²` of Ξ is at most `k² + 2kµ_M`, but
    /// it is computed with a rounding error of about `4u µ_M (µ_M + |c|)` (e = µ̂ − c
    /// carries `u(|c| + µ_M)`, doubled by the square, plus the roundings of e² and
    /// µ_M²); divided by `k² + 2kµ_M ≥ 2kµ_M` (or k² when µ_M = 0, where the error is
    /// `2uk|c|`) the error of Ξ is at most about `2u(µ_M + |c|)/k`. With
    /// `k ≥ RESOLUTION·(µ_M + |c|)` it is below `2u/1e-8 ≈ 2.2e-8`, so Ξ ∈ [0, 1] and
    /// the properties (a)–(d) hold to that accuracy. The floor `MIN_SCALE` keeps k² normal.
    pub fn min_layer(centre: f64, radius: f64) -> f64 {
        (RESOLUTION * (radius + centre.abs())).max(MIN_SCALE)
    }

    /// Bounds `|µ − c| ≤ µ_M` with layer k, validated: finite, `µ_M ≥ 0`, `k > 0`,
    /// `|c| + µ_M + k ≤ MAX_MAGNITUDE` and `k ≥` [`ProjectionBounds::min_layer`].
    /// Problems built in code should use this rather than the struct literal.
    pub fn new(centre: f64, radius: f64, layer: f64) -> Result<ProjectionBounds, ProjectionError> {
        if !(centre.is_finite() && radius.is_finite() && radius >= 0.0 && layer.is_finite() && layer > 0.0) {
            return Err(ProjectionError::Invalid { centre, radius, layer });
        }
        let reach = centre.abs() + radius + layer;
        if reach > MAX_MAGNITUDE {
            return Err(ProjectionError::TooLarge { reach, max: MAX_MAGNITUDE });
        }
        let min = Self::min_layer(centre, radius);
        if layer < min {
            return Err(ProjectionError::LayerTooThin { layer, min });
        }
        Ok(ProjectionBounds { centre, radius, layer })
    }

    /// `k² + 2 k µ_M`, the normalisation of Ξ.
    fn scale(&self) -> f64 {
        self.layer * self.layer + 2.0 * self.layer * self.radius
    }

    /// `Ξ(µ̂) = (e² − µ_M²) / (k² + 2 k µ_M)`, `e = µ̂ − c`: ≤ 0 inside the true
    /// interval, 1 on the outer boundary `|e| = µ_M + k`.
    pub fn xi(&self, estimate: f64) -> f64 {
        let e = estimate - self.centre;
        (e * e - self.radius * self.radius) / self.scale()
    }

    /// `Ξ'(µ̂) = 2 e / (k² + 2 k µ_M)`.
    pub fn xi_prime(&self, estimate: f64) -> f64 {
        2.0 * (estimate - self.centre) / self.scale()
    }

    /// `proj(π, µ̂)`: π unchanged inside the true interval or when π points inward;
    /// scaled by `1 − Ξ` when it points outward in the layer.
    #[inline]
    pub fn project(&self, pi: f64, estimate: f64) -> f64 {
        let xi = self.xi(estimate);
        if xi <= 0.0 || self.xi_prime(estimate) * pi <= 0.0 {
            pi
        } else {
            (1.0 - xi) * pi
        }
    }

    /// The Lipschitz constant of property (b) on `{|e| ≤ µ_M + k, |π| ≤ P}`:
    /// `1 + 2 P (µ_M + k) / (k² + 2 k µ_M)`.
    pub fn lipschitz_bound(&self, pi_max: f64) -> f64 {
        1.0 + 2.0 * pi_max * (self.radius + self.layer) / self.scale()
    }

    /// Is `estimate` in the projection set `|µ̂ − c| ≤ µ_M + k` (where (a) keeps it)?
    pub fn contains_estimate(&self, estimate: f64) -> bool {
        (estimate - self.centre).abs() <= self.radius + self.layer
    }

    /// Is `value` in the true interval `|µ − c| ≤ µ_M`?
    pub fn contains_true(&self, value: f64) -> bool {
        (value - self.centre).abs() <= self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Bounds with centre, radius and layer in realistic ranges (radius may be 0).
    fn bounds_strategy() -> impl Strategy<Value = ProjectionBounds> {
        (-100.0f64..100.0, 0.0f64..50.0, 1e-3f64..5.0).prop_map(|(centre, radius, layer)| ProjectionBounds {
            centre,
            radius,
            layer,
        })
    }

    /// A bound, an estimate in the projection set (`u ∈ [−1, 1]` of its half-width), π.
    fn case_strategy() -> impl Strategy<Value = (ProjectionBounds, f64, f64)> {
        (bounds_strategy(), -1.0f64..=1.0, -100.0f64..100.0)
            .prop_map(|(b, u, pi)| (b, b.centre + u * (b.radius + b.layer), pi))
    }

    proptest! {
        /// (c): |proj(π, µ̂)| ≤ |π| on the projection set.
        #[test]
        fn property_c_never_amplifies((b, est, pi) in case_strategy()) {
            prop_assert!(b.project(pi, est).abs() <= pi.abs() * (1.0 + 1e-12));
        }

        /// (d): (µ − µ̂) proj ≥ (µ − µ̂) π for every true µ in the true interval.
        #[test]
        fn property_d_helps_every_true_value((b, est, pi) in case_strategy(), w in -1.0f64..=1.0) {
            let mu = b.centre + w * b.radius;
            let lhs = (mu - est) * b.project(pi, est);
            let rhs = (mu - est) * pi;
            prop_assert!(lhs >= rhs - 1e-9 * (1.0 + rhs.abs()), "{lhs} < {rhs}");
        }

        /// (b): Lipschitz with the constant of section 5, in the max norm of (Δπ, Δµ̂).
        #[test]
        fn property_b_lipschitz_constant((b, e1, p1) in case_strategy(), u2 in -1.0f64..=1.0, p2 in -100.0f64..100.0) {
            let e2 = b.centre + u2 * (b.radius + b.layer);
            let l = b.lipschitz_bound(100.0);
            let lhs = (b.project(p1, e1) - b.project(p2, e2)).abs();
            let rhs = l * (p1 - p2).abs().max((e1 - e2).abs());
            prop_assert!(lhs <= rhs * (1.0 + 1e-9) + 1e-9, "{lhs} > {rhs}");
        }

        /// (a): on the outer boundary Ξ = 1, so an outward π is cancelled.
        #[test]
        fn property_a_boundary_cancels_outward_motion(b in bounds_strategy(), side in prop::bool::ANY, pi in 0.0f64..100.0) {
            let sign = if side { 1.0 } else { -1.0 };
            let est = b.centre + sign * (b.radius + b.layer);
            prop_assert!((b.xi(est) - 1.0).abs() < 1e-9);
            prop_assert!(b.project(sign * pi, est).abs() <= 1e-9 * pi);
        }
    }

    /// The layer rule of [`ProjectionBounds::min_layer`], tested against what it
    /// protects: at the limit Ξ on the outer boundary is 1 to within 1e-7 and (c)
    /// holds; far below it (the issue's `layer = 1e-300`) the constructor refuses.
    #[test]
    fn constructor_refuses_layers_the_arithmetic_cannot_resolve() {
        let err = ProjectionBounds::new(62.5, 31.25, 1e-300).unwrap_err();
        assert!(matches!(err, ProjectionError::LayerTooThin { .. }), "{err}");
        assert_eq!(
            err.to_string(),
            "layer k = 1e-300 is below 1e-8·(µ_M + |c|) = 9.375e-7: the projection's Ξ cannot be resolved in double precision"
        );
        let b = ProjectionBounds::new(62.5, 31.25, ProjectionBounds::min_layer(62.5, 31.25)).unwrap();
        for est in [b.centre + b.radius + b.layer, b.centre - b.radius - b.layer] {
            assert!((b.xi(est) - 1.0).abs() < 1e-7, "Ξ = {}", b.xi(est));
        }
        for u in 0..=1000 {
            let est = b.centre + b.radius + b.layer * f64::from(u) / 1000.0;
            assert!(b.project(1.0, est).abs() <= 1.0 + 1e-7);
        }
        assert!(matches!(ProjectionBounds::new(0.0, 1e100, 1e99), Err(ProjectionError::TooLarge { .. })));
        assert!(matches!(ProjectionBounds::new(0.0, -1.0, 1.0), Err(ProjectionError::Invalid { .. })));
        assert!(matches!(ProjectionBounds::new(0.0, 0.0, 1e-101), Err(ProjectionError::LayerTooThin { .. })));
        assert!(ProjectionBounds::new(1.0, 0.5, 0.1).is_ok());
    }

    #[test]
    fn cases_by_hand() {
        let b = ProjectionBounds { centre: 1.0, radius: 0.5, layer: 0.1 };
        // Inside: unchanged either way.
        assert_eq!(b.project(3.0, 1.2), 3.0);
        assert_eq!(b.project(-3.0, 1.2), -3.0);
        // In the layer, e = 0.55: Ξ = (0.3025 − 0.25)/(0.01 + 0.1) = 0.477…; outward π scaled.
        let xi = (0.55f64 * 0.55 - 0.25) / 0.11;
        assert_relative_eq!(b.project(2.0, 1.55), (1.0 - xi) * 2.0, epsilon = 1e-14);
        assert_eq!(b.project(-2.0, 1.55), -2.0);
        // On the outer boundary Ξ = 1 and an outward π is cancelled exactly (property (a)).
        assert_relative_eq!(b.xi(1.6), 1.0, epsilon = 1e-14);
        assert!(b.project(2.0, 1.6).abs() < 1e-13);
        assert!(b.project(-2.0, 0.4).abs() < 1e-13);
    }
}
