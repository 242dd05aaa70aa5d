//! Claims `eq37.printed` and `eq37.intended`: the paper's Eq. (37)–(38), origin
//! `paper` (docs/theory.md erratum 5). As printed, `V̇₂ ≤ δV₂ + ρ` is true but vacuous; as
//! intended, `V̇₂ ≤ −δV₂ + ρ` is false, and the search below finds a state where it
//! fails, then shows (38) failing along the trajectory from there.
//!
//! `δ = min(1, 2µ₁, …, 2µ_N)` with `µᵢ = min(k1ᵢ, k2ᵢ, ε_ω)` (the paper prints
//! `min(1, 2µ₁, …, µ_N)`; we read the factor 2 as applying to every µᵢ, and the
//! refutation holds for any δ > 0), and ρ the maximum of `½ Σ Θ̃ᵀΓ⁻¹Θ̃` over
//! `Θ ∈ [c ± µ_M]`, `Θ̂ ∈ [c ± (µ_M + k)]`, i.e. over the box `|Θ̃ⱼ| ≤ 2µ_Mⱼ + kⱼ`:
//! a convex quadratic, so the maximum is at one of the 2⁶ vertices.

//! The two claims are [`printed`] and [`intended`]; δ and ρ, which both state, are here.

use nalgebra::{Matrix6, Vector6};
use serde_json::{json, Value};

use crate::dynamic::DynData;

pub(crate) mod intended;
pub(crate) mod printed;

/// `(δ, µᵢ)`.
pub(super) fn delta(data: &DynData<'_>) -> (f64, Vec<f64>) {
    let f = data.f;
    let eps = f.sync.eps_omega;
    let mu: Vec<f64> = f.robots.iter().map(|r| r.gains.k1.min(r.gains.k2).min(eps)).collect();
    let d = mu.iter().fold(1.0f64, |a, m| a.min(2.0 * m));
    (d, mu)
}

/// ρ per robot by vertex enumeration (`method` says whether Γ is diagonal, where the
/// per-coordinate sum `½ Σ wⱼ² / Γⱼⱼ` gives the same).
pub(super) fn rho(data: &DynData<'_>) -> (f64, Vec<Value>) {
    let mut total = 0.0;
    let mut per = Vec::new();
    for ((robot, d), g) in data.f.robots.iter().zip(data.dynamics).zip(&data.gain_inv_sym) {
        let w = Vector6::from_fn(|j, _| 2.0 * d.bounds[j].radius + d.bounds[j].layer);
        let mut best = 0.0f64;
        let mut v = Vector6::zeros();
        for mask in 0..64u32 {
            for j in 0..6 {
                v[j] = if mask & (1 << j) != 0 { w[j] } else { -w[j] };
            }
            best = best.max(0.5 * v.dot(&(g * v)));
        }
        let diagonal = is_diagonal(&d.gain);
        let per_coordinate =
            diagonal.then(|| 0.5 * (0..6).map(|j| w[j] * w[j] / d.gain[(j, j)]).sum::<f64>());
        total += best;
        per.push(json!({
            "robot": robot.name,
            "rho": best,
            "method": if diagonal { "vertex enumeration; Γ diagonal, equal to ½ Σ wⱼ²/Γⱼⱼ" } else { "vertex enumeration (2⁶ vertices)" },
            "per_coordinate": per_coordinate,
            "half_widths": w.as_slice(),
        }));
    }
    (total, per)
}

fn is_diagonal(g: &Matrix6<f64>) -> bool {
    (0..6).all(|i| (0..6).all(|j| i == j || g[(i, j)] == 0.0))
}
