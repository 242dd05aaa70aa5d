//! The synchronisation law: the centre's rate (20), each robot's rate (22) and the
//! forward-motion condition (21).

use crate::formation::SyncLaw;

impl SyncLaw {
    /// The start-up ramp of (20): `1 − κ1 e^{−κ2 t}` (t₀ = 0).
    #[inline]
    pub fn ramp(&self, t: f64) -> f64 {
        1.0 - self.kappa1 * (-self.kappa2 * t).exp()
    }

    /// (20): `ṡ₀ = ω₀(t) (1 − κ1 e^{−κ2 t}) (1 − κ3 tanh(Q))`, where
    /// `Q = x_eᵀΓx x_e + y_eᵀΓy y_e + θ_eᵀΓθ θ_e` is given by the caller.
    #[inline]
    pub fn centre_rate(&self, t: f64, omega0: f64, quadratic_form: f64) -> f64 {
        omega0 * self.ramp(t) * (1.0 - self.kappa3 * quadratic_form.tanh())
    }

    /// (22): `ṡᵢ = −ε_ω tanh(φᵢ) + ṡ₀`.
    #[inline]
    pub fn path_rate(&self, phi: f64, s0_dot: f64) -> f64 {
        -self.eps_omega * phi.tanh() + s0_dot
    }

    /// (21): the margin `ε₂ = inf ω₀ (1 − κ1)(1 − κ3) − ε_ω`, given `inf ω₀` over the
    /// time range considered; (21) holds when it is positive, and then `ṡᵢ ≥ ε₂`.
    pub fn forward_margin(&self, inf_omega0: f64) -> f64 {
        inf_omega0 * (1.0 - self.kappa1) * (1.0 - self.kappa3) - self.eps_omega
    }

    /// An estimate of `inf ω₀` over `[0, t_end]` from `n + 1` equally spaced samples:
    /// for warnings only (`verify` bounds it rigorously by interval arithmetic).
    pub fn sampled_inf_omega0(&self, t_end: f64, n: usize) -> f64 {
        let n = n.max(1);
        (0..=n).map(|k| self.omega0.value(t_end * k as f64 / n as f64)).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn fig4_sync() -> SyncLaw {
        crate::reference::paper_sync(0.12)
    }

    #[test]
    fn fig4_gain_condition_holds_with_margin() {
        // Spec section 6: 0.12 < 5 · 0.5 · 0.5 = 1.25.
        assert_relative_eq!(fig4_sync().forward_margin(5.0), 1.25 - 0.12, epsilon = 1e-15);
    }

    #[test]
    fn centre_rate_by_hand() {
        let s = fig4_sync();
        // t = 0: ramp = 0.5; Q = 0: tanh factor 1 → 2.5.
        assert_relative_eq!(s.centre_rate(0.0, 5.0, 0.0), 2.5, epsilon = 1e-15);
        // Large Q: factor → 1 − κ3 = 0.5; t large: ramp → 1.
        assert_relative_eq!(s.centre_rate(100.0, 5.0, 1e3), 2.5, epsilon = 1e-12);
        let q: f64 = 0.7;
        let expect = 5.0 * (1.0 - 0.5 * (-2.0f64).exp()) * (1.0 - 0.5 * q.tanh());
        assert_relative_eq!(s.centre_rate(1.0, 5.0, q), expect, epsilon = 1e-15);
        // (22), erratum 1: ṡᵢ = s̃̇ᵢ + ϖ with s̃̇ᵢ = −ε_ω tanh φ.
        assert_relative_eq!(s.path_rate(0.3, 2.0), 2.0 - 0.12 * 0.3f64.tanh(), epsilon = 1e-15);
    }
}
