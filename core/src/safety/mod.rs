//! Collision avoidance by control barrier functions (docs/theory.md section 11): a
//! filter that changes each robot's commanded `(v, ω)` as little as possible so that
//! no two robots come closer than a radius and no robot enters an obstacle.
//!
//! - [`SafetySpec`]: the file's `safety { ... }` block as plain data;
//! - [`barrier`]: the look-ahead points, the barriers `h` and their rates `ḣ(u)`,
//!   the constraint rows of the continuous and of the sampled filter, the sensing
//!   distance D*;
//! - [`arc`]: the exact motion of a unicycle under a held input (the sampled
//!   filter's prediction and its plant);
//! - [`filter`]: the QP of each evaluation, solved exactly per connected component
//!   of the barrier graph ([`crate::qp`]), re-checked, with the fallback u = 0;
//! - [`FilteredLoop`]: the kinematic closed loop with the continuous filter in its
//!   vector field.
//!
//! Robots are discs of diameter `r`. With the look-ahead point
//! `p̃ᵢ = pᵢ + λ (cos θᵢ, sin θᵢ)`, `dp̃ᵢ/dt = R(θᵢ) (vᵢ, λωᵢ)` (an invertible input
//! map), and `|p̃ᵢ − p̃ⱼ| ≥ R = r + 2λ` implies `|pᵢ − pⱼ| ≥ r`.

pub mod arc;
pub mod barrier;
pub mod filter;
mod filtered_loop;
pub mod step;
#[cfg(test)]
mod tests;

pub use filtered_loop::FilteredLoop;

use nalgebra::Vector2;
use serde::Serialize;

/// Whether `x ≥ bound` fails, NaN included (a NaN barrier or slack never passes).
#[inline]
pub(crate) fn below(x: f64, bound: f64) -> bool {
    x.partial_cmp(&bound).is_none_or(std::cmp::Ordering::is_lt)
}

/// The constraint tolerance ε of fact 4 (in the units of ḣ: m²/s for pairs and
/// circles, m/s for walls). Every barrier is enforced with the margin ε
/// (`ḣ(u) ≥ −g h + ε`), and a solve is accepted when it keeps `ḣ(u) ≥ −g h`, the
/// exact condition, on the applied input: the margin absorbs the solver's tolerance,
/// so the stated radius is kept. It is the same as enforcing the inflated radius
/// `R_ε² = R² + ε/g`.
pub const TOLERANCE: f64 = 1e-9;

/// An obstacle of the safety filter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Obstacle {
    /// A disc of radius `radius` round `centre`: centres stay `radius + r/2` away.
    Circle {
        /// The centre (m).
        #[serde(serialize_with = "xy")]
        centre: Vector2<f64>,
        /// The radius ρ > 0 (m).
        radius: f64,
    },
    /// The half-plane `nᵀ(p − q) < 0` is forbidden: centres stay `r/2` on the free side.
    Wall {
        /// A point q of the wall (m).
        #[serde(serialize_with = "xy")]
        point: Vector2<f64>,
        /// The unit normal n, into the free side.
        #[serde(serialize_with = "xy")]
        normal: Vector2<f64>,
    },
}

/// A point as `[x, y]`.
fn xy<S: serde::Serializer>(v: &Vector2<f64>, s: S) -> Result<S::Ok, S::Error> {
    [v.x, v.y].serialize(s)
}

/// The safety filter's settings (`safety { ... }`), with the defaults of the language.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SafetySpec {
    /// r > 0: robots are discs of diameter r (centres at least r apart).
    pub radius: f64,
    /// λ > 0, the look-ahead distance (default r/4).
    pub lookahead: f64,
    /// g > 0 (1/s), the barrier gain of `ḣ ≥ −g h` (default 1).
    pub gain: f64,
    /// w_ω > 0 (m²), the weight of ω in the cost (default λ²: the cost is then the
    /// squared change of the look-ahead velocities).
    pub omega_weight: f64,
    /// The obstacles (may be empty).
    pub obstacles: Vec<Obstacle>,
    /// A sensing distance (m) between look-ahead points beyond which pairs are
    /// ignored; `None`: the proved distance D* where limits give one, else every pair.
    pub sensing: Option<f64>,
}

impl SafetySpec {
    /// A filter of radius `r` with the defaults: λ = r/4, g = 1, w_ω = λ², no
    /// obstacles, no sensing distance.
    pub fn new(radius: f64) -> Self {
        let lookahead = radius / 4.0;
        SafetySpec {
            radius,
            lookahead,
            gain: 1.0,
            omega_weight: lookahead * lookahead,
            obstacles: Vec::new(),
            sensing: None,
        }
    }

    /// R = r + 2λ, the distance look-ahead points keep.
    pub fn outer_radius(&self) -> f64 {
        self.radius + 2.0 * self.lookahead
    }
}

/// The safety columns of one output sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SafetySample {
    /// 1 if the filter changed some robot's command at this state, else 0.
    pub active: u8,
    /// The smallest barrier value h over the barriers considered (m² for pairs
    /// and circles, m for walls); +∞ when there is none.
    pub h_min: f64,
    /// The smallest centre distance |pᵢ − pⱼ| over the pairs considered (m); +∞
    /// with one robot or none within the sensing distance.
    pub d_min: f64,
    /// 1 if the fallback u = 0 was applied at this state, else 0.
    pub fallback: u8,
    /// `Σᵢ |uᵢ − uᵢ⁰|²`, the squared change of the commands ((m/s)² + (rad/s)²);
    /// its integral over the run is the filter's intervention.
    pub change: f64,
}

/// What the filter did over a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FilterStats {
    /// Filter evaluations (vector-field evaluations, or sampling instants).
    pub evaluations: u64,
    /// Evaluations at which some command was changed.
    pub active: u64,
    /// QP solves (per component).
    pub solves: u64,
    /// Evaluations at which the fallback u = 0 was applied on the safe set (a solve
    /// that failed or did not pass its re-check).
    pub fallbacks: u64,
    /// Evaluations at states outside the (inflated) safe set, where the QP need not be
    /// feasible and u = 0 was applied: the integrator's trial states of steps it then
    /// rejects, or a start outside S.
    pub outside_safe_set: u64,
    /// Solves whose active constraints were linearly dependent (where the filtered
    /// input need not be Lipschitz).
    pub rank_deficient: u64,
    /// The largest number of robots in one component.
    pub largest_component: usize,
    /// Re-solves the lazy scheme needed (barriers added after a solve).
    pub lazy_additions: u64,
}
