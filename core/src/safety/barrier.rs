//! The barriers of the safety filter and the linear conditions on the inputs they
//! give (docs/theory.md section 11).
//!
//! With `eᵢ = (cos θᵢ, sin θᵢ)`, `nᵢ = (−sin θᵢ, cos θᵢ)` and
//! `dp̃ᵢ/dt = vᵢ eᵢ + λ ωᵢ nᵢ`:
//!
//! - pair: `h = |d|² − R²`, `d = p̃ᵢ − p̃ⱼ`, `ḣ = 2dᵀ(vᵢeᵢ + λωᵢnᵢ) − 2dᵀ(vⱼeⱼ + λωⱼnⱼ)`;
//! - circle (c, ρ): `h = |d|² − (ρ + r/2 + λ)²`, `d = p̃ᵢ − c`, `ḣ = 2dᵀ(vᵢeᵢ + λωᵢnᵢ)`;
//! - wall (q, n_w): `h = n_wᵀ(p̃ᵢ − q) − r/2 − λ`, `ḣ = n_wᵀ(vᵢeᵢ + λωᵢnᵢ)`.
//!
//! The continuous filter asks `ḣ(u) ≥ −g h + ε` ([`super::TOLERANCE`]). The sampled
//! filter (fact 3) asks, at each `t_k`,
//! `ḣ_k(u) − Σᵢ cᵢ |ωᵢ| ≥ −(γ/T) h_k + ε` with `γ = min(1, gT)`,
//! `cᵢ = T |d| s̄ᵢ` for pairs and circles and `cᵢ = (T/2) s̄ᵢ` for walls,
//! `s̄ᵢ = sqrt(v_maxᵢ² + λ² ω_maxᵢ²)`: then h ≥ 0 on the whole period, not only at
//! the samples. (`−cᵢ|ωᵢ|` is concave, so the set is convex; the QP writes it as the
//! rows with `−cᵢσᵢωᵢ` for every sign pattern σ: the formulation with variables
//! `zᵢ ≥ |ωᵢ|` of docs/theory.md section 11.3, with z eliminated.)

use nalgebra::Vector2;
use serde::Serialize;

use super::{Obstacle, SafetySpec, TOLERANCE};
use crate::formation::Pose;

/// Which barrier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum BarrierKind {
    /// Robots i < j.
    Pair(usize, usize),
    /// Robot i and obstacle o (a circle or a wall, by its index in [`SafetySpec::obstacles`]).
    Obstacle(usize, usize),
}

/// When the filter runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Timing {
    /// At every evaluation of the vector field.
    Continuous,
    /// At `t_k = kT`, the result held on `[t_k, t_{k+1})`.
    Sampled {
        /// T > 0 (s).
        period: f64,
    },
}

impl Timing {
    /// The rate that multiplies h: g (continuous) or γ/T with `γ = min(1, gT)`.
    pub fn effective_gain(self, g: f64) -> f64 {
        match self {
            Timing::Continuous => g,
            Timing::Sampled { period } => (g * period).min(1.0) / period,
        }
    }
}

/// One barrier's condition on the inputs at one state:
/// `Σ_k a_k · (v, ω)_{robot k} − Σ_k c_k |ω_{robot k}| ≥ rhs`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierCondition {
    /// Which barrier.
    pub kind: BarrierKind,
    /// h at the state.
    pub h: f64,
    /// The robots (the second only for pairs).
    pub robots: [usize; 2],
    /// How many robots: 1 or 2.
    pub count: usize,
    /// Coefficients of `(vₖ, ωₖ)` in ḣ.
    pub a: [[f64; 2]; 2],
    /// Coefficients of `|ωₖ|` (0 for the continuous filter).
    pub c: [f64; 2],
    /// `−g_eff h + ε`.
    pub rhs: f64,
}

impl BarrierCondition {
    /// The robots of this condition.
    pub fn robots(&self) -> &[usize] {
        &self.robots[..self.count]
    }

    /// `ḣ(u) − Σ cₖ|ωₖ| − rhs` at the inputs `u` (per robot `[v, ω]`): ≥ 0 when the
    /// enforced condition holds, ≥ −ε when the exact one does.
    pub fn slack(&self, u: &[[f64; 2]]) -> f64 {
        let mut s = -self.rhs;
        for k in 0..self.count {
            let ui = u[self.robots[k]];
            s += self.a[k][0] * ui[0] + self.a[k][1] * ui[1] - self.c[k] * ui[1].abs();
        }
        s
    }
}

/// The look-ahead point `p + λ (cos θ, sin θ)` and the directions `e`, `n` of its
/// velocity `v e + λ ω n`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LookAhead {
    /// p̃.
    pub point: Vector2<f64>,
    /// (cos θ, sin θ).
    pub e: Vector2<f64>,
    /// (−sin θ, cos θ).
    pub n: Vector2<f64>,
}

impl LookAhead {
    /// The look-ahead point of `pose` at distance `lambda`.
    pub fn of(pose: Pose, lambda: f64) -> Self {
        let (sn, cs) = pose.theta.sin_cos();
        let e = Vector2::new(cs, sn);
        LookAhead {
            point: Vector2::new(pose.x + lambda * cs, pose.y + lambda * sn),
            e,
            n: Vector2::new(-sn, cs),
        }
    }

    /// The coefficients of `(v, ω)` in `wᵀ dp̃/dt`.
    fn rate(&self, w: Vector2<f64>, lambda: f64) -> [f64; 2] {
        [w.dot(&self.e), lambda * w.dot(&self.n)]
    }
}

/// What the conditions need besides the state.
#[derive(Clone, Debug)]
pub struct ConditionContext<'a> {
    /// The filter's settings.
    pub spec: &'a SafetySpec,
    /// Continuous or sampled.
    pub timing: Timing,
    /// Per robot `s̄ᵢ = sqrt(v_maxᵢ² + λ² ω_maxᵢ²)` (sampled filter only; may be
    /// empty for the continuous one).
    pub speed_bounds: &'a [f64],
}

impl ConditionContext<'_> {
    fn period(&self) -> f64 {
        match self.timing {
            Timing::Continuous => 0.0,
            Timing::Sampled { period } => period,
        }
    }

    fn rhs(&self, h: f64) -> f64 {
        -self.timing.effective_gain(self.spec.gain) * h + TOLERANCE
    }

    /// s̄ᵢ for the sampled margin; 0 for the continuous filter (which has none, and
    /// whose robots may have no limits: s̄ = ∞ must not meet T = 0).
    fn speed(&self, i: usize) -> f64 {
        match self.timing {
            Timing::Continuous => 0.0,
            Timing::Sampled { .. } => self.speed_bounds.get(i).copied().unwrap_or(0.0),
        }
    }

    /// The pair condition of robots `i < j`.
    pub fn pair(&self, i: usize, j: usize, pi: &LookAhead, pj: &LookAhead) -> BarrierCondition {
        let lambda = self.spec.lookahead;
        let big_r = self.spec.outer_radius();
        let d = pi.point - pj.point;
        let h = d.norm_squared() - big_r * big_r;
        let (ai, aj) = (pi.rate(2.0 * d, lambda), pj.rate(-2.0 * d, lambda));
        let t_d = self.period() * d.norm();
        BarrierCondition {
            kind: BarrierKind::Pair(i, j),
            h,
            robots: [i, j],
            count: 2,
            a: [ai, aj],
            c: [t_d * self.speed(i), t_d * self.speed(j)],
            rhs: self.rhs(h),
        }
    }

    /// The condition of robot `i` and obstacle `o`.
    pub fn obstacle(&self, i: usize, o: usize, pi: &LookAhead) -> BarrierCondition {
        let spec = self.spec;
        let lambda = spec.lookahead;
        let (h, a, c) = match spec.obstacles[o] {
            Obstacle::Circle { centre, radius } => {
                let d = pi.point - centre;
                let keep = radius + spec.radius / 2.0 + lambda;
                let h = d.norm_squared() - keep * keep;
                (h, pi.rate(2.0 * d, lambda), self.period() * d.norm() * self.speed(i))
            }
            Obstacle::Wall { point, normal } => {
                let h = normal.dot(&(pi.point - point)) - spec.radius / 2.0 - lambda;
                (h, pi.rate(normal, lambda), 0.5 * self.period() * self.speed(i))
            }
        };
        BarrierCondition {
            kind: BarrierKind::Obstacle(i, o),
            h,
            robots: [i, usize::MAX],
            count: 1,
            a: [a, [0.0; 2]],
            c: [c, 0.0],
            rhs: self.rhs(h),
        }
    }
}

/// `s̄ = sqrt(v_max² + λ² ω_max²)`, the largest speed of a look-ahead point.
pub fn speed_bound(v_max: f64, omega_max: f64, lambda: f64) -> f64 {
    v_max.hypot(lambda * omega_max)
}

/// The sensing distance D* of fact 5 between look-ahead points: a pair farther apart
/// than this cannot constrain any input within the limits, so dropping it leaves the
/// QP unchanged. `s_bar` and `omega_max` are the largest over the robots.
///
/// With `S' = 2(s̄ᵢ + s̄ⱼ)` (sampled: `+ T(s̄ᵢω_maxᵢ + s̄ⱼω_maxⱼ)`), `g'` the effective
/// gain and `R_ε² = R² + ε/g'`, `|ḣ| ≤ |d| S'` and the condition holds for every
/// admissible input once `|d| S' ≤ g'(|d|² − R_ε²)`, i.e.
/// `|d| ≥ [S' + sqrt(S'² + 4 g'² R_ε²)] / (2g')`.
pub fn sensing_distance(spec: &SafetySpec, timing: Timing, s_bar: f64, omega_max: f64) -> f64 {
    let g = timing.effective_gain(spec.gain);
    let period = match timing {
        Timing::Continuous => 0.0,
        Timing::Sampled { period } => period,
    };
    let s = 4.0 * s_bar + 2.0 * period * s_bar * omega_max;
    let big_r = spec.outer_radius();
    let r_eps2 = big_r * big_r + TOLERANCE / g;
    // Rounded up: the distance only has to be an upper bound of the true D*.
    (s + (s * s + 4.0 * g * g * r_eps2).sqrt()) / (2.0 * g) * (1.0 + 1e-9)
}

/// The barriers a set of poses violates (h < ε/g_eff, the inflated radius of fact 4),
/// with their h: empty when the poses lie in the filter's safe set.
pub fn violations(spec: &SafetySpec, timing: Timing, poses: &[Pose]) -> Vec<(BarrierKind, f64)> {
    let ctx = ConditionContext { spec, timing, speed_bounds: &[] };
    let points: Vec<LookAhead> = poses.iter().map(|p| LookAhead::of(*p, spec.lookahead)).collect();
    let floor = TOLERANCE / timing.effective_gain(spec.gain);
    let mut out = Vec::new();
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let c = ctx.pair(i, j, &points[i], &points[j]);
            if super::below(c.h, floor) {
                out.push((c.kind, c.h));
            }
        }
        for o in 0..spec.obstacles.len() {
            let c = ctx.obstacle(i, o, &points[i]);
            if super::below(c.h, floor) {
                out.push((c.kind, c.h));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn spec() -> SafetySpec {
        let mut s = SafetySpec::new(0.5);
        s.obstacles = vec![
            Obstacle::Circle { centre: Vector2::new(1.0, 2.0), radius: 0.3 },
            Obstacle::Wall { point: Vector2::new(0.0, -3.0), normal: Vector2::new(0.6, 0.8) },
        ];
        s
    }

    fn pose() -> impl Strategy<Value = Pose> {
        (-3.0f64..3.0, -3.0f64..3.0, -4.0f64..4.0).prop_map(|(x, y, theta)| Pose { x, y, theta })
    }

    fn input() -> impl Strategy<Value = [f64; 2]> {
        (-2.0f64..2.0, -3.0f64..3.0).prop_map(|(v, w)| [v, w])
    }

    /// h of barrier `kind` at `poses`, computed from its definition.
    fn h_of(spec: &SafetySpec, kind: BarrierKind, poses: &[Pose]) -> f64 {
        let la = |p: Pose| {
            Vector2::new(p.x + spec.lookahead * p.theta.cos(), p.y + spec.lookahead * p.theta.sin())
        };
        match kind {
            BarrierKind::Pair(i, j) => {
                (la(poses[i]) - la(poses[j])).norm_squared() - spec.outer_radius().powi(2)
            }
            BarrierKind::Obstacle(i, o) => match spec.obstacles[o] {
                Obstacle::Circle { centre, radius } => {
                    (la(poses[i]) - centre).norm_squared()
                        - (radius + spec.radius / 2.0 + spec.lookahead).powi(2)
                }
                Obstacle::Wall { point, normal } => {
                    normal.dot(&(la(poses[i]) - point)) - spec.radius / 2.0 - spec.lookahead
                }
            },
        }
    }

    /// The unicycle (1) moved by `dt` under `u` (Euler, for a central difference).
    fn moved(p: Pose, u: [f64; 2], dt: f64) -> Pose {
        Pose {
            x: p.x + dt * u[0] * p.theta.cos(),
            y: p.y + dt * u[0] * p.theta.sin(),
            theta: p.theta + dt * u[1],
        }
    }

    proptest! {
        /// ḣ(u) of every barrier is the time derivative of h along (1): central
        /// differences of the definition.
        #[test]
        fn barrier_rates_are_the_derivative_of_h(
            p0 in pose(), p1 in pose(), u0 in input(), u1 in input()
        ) {
            let spec = spec();
            let ctx = ConditionContext { spec: &spec, timing: Timing::Continuous, speed_bounds: &[] };
            let (l0, l1) = (LookAhead::of(p0, spec.lookahead), LookAhead::of(p1, spec.lookahead));
            let mut conds = vec![ctx.pair(0, 1, &l0, &l1)];
            conds.extend((0..2).map(|o| ctx.obstacle(1, o, &l1)));
            let u = [u0, u1];
            let dt = 1e-6;
            for c in conds {
                let plus = [moved(p0, u0, dt), moved(p1, u1, dt)];
                let minus = [moved(p0, u0, -dt), moved(p1, u1, -dt)];
                let fd = (h_of(&spec, c.kind, &plus) - h_of(&spec, c.kind, &minus)) / (2.0 * dt);
                prop_assert!((c.h - h_of(&spec, c.kind, &[p0, p1])).abs() <= 1e-12 * (1.0 + c.h.abs()));
                let rate = c.slack(&u) + c.rhs;
                prop_assert!((rate - fd).abs() <= 1e-6 * (1.0 + fd.abs()), "{:?}: {rate} vs {fd}", c.kind);
            }
        }
    }

    #[test]
    fn the_sampled_gain_is_capped_at_one_over_the_period() {
        assert_eq!(Timing::Continuous.effective_gain(50.0), 50.0);
        assert_relative_eq!(Timing::Sampled { period: 0.05 }.effective_gain(10.0), 10.0);
        assert_relative_eq!(Timing::Sampled { period: 0.05 }.effective_gain(50.0), 20.0);
    }

    /// The smallest slack of a pair at look-ahead distance `dist` over 256 headings
    /// (the second robot facing the first) and every vertex of the input boxes.
    fn worst_slack(ctx: &ConditionContext<'_>, dist: f64, v_max: f64, w_max: f64) -> f64 {
        let lambda = ctx.spec.lookahead;
        let mut worst = f64::INFINITY;
        for k in 0..256 {
            let theta = k as f64 * std::f64::consts::TAU / 256.0;
            let l0 = LookAhead::of(Pose { x: 0.0, y: 0.0, theta }, lambda);
            let th1 = std::f64::consts::PI - theta;
            let at = l0.point + Vector2::new(dist, 0.0);
            let p1 = Pose { x: at.x - lambda * th1.cos(), y: at.y - lambda * th1.sin(), theta: th1 };
            let c = ctx.pair(0, 1, &l0, &LookAhead::of(p1, lambda));
            for corner in 0..16 {
                let s = |b: usize| if corner >> b & 1 == 1 { 1.0 } else { -1.0 };
                let u = [[s(0) * v_max, s(1) * w_max], [s(2) * v_max, s(3) * w_max]];
                worst = worst.min(c.slack(&u));
            }
        }
        worst
    }

    #[test]
    fn beyond_the_sensing_distance_no_admissible_input_violates_a_pair() {
        let spec = SafetySpec::new(0.5);
        let (v_max, w_max) = (1.0, 2.0);
        let s_bar = speed_bound(v_max, w_max, spec.lookahead);
        for timing in [Timing::Continuous, Timing::Sampled { period: 0.05 }] {
            let d_star = sensing_distance(&spec, timing, s_bar, w_max);
            let ctx = ConditionContext { spec: &spec, timing, speed_bounds: &[s_bar, s_bar] };
            assert!(worst_slack(&ctx, d_star, v_max, w_max) >= 0.0, "{timing:?} at D*");
            // The bound is nearly tight: a little inside it some input violates the pair.
            assert!(worst_slack(&ctx, 0.97 * d_star, v_max, w_max) < 0.0, "{timing:?} at 0.97 D*");
        }
    }

    #[test]
    fn a_start_closer_than_the_outer_radius_is_a_violation() {
        // Facing each other 0.6 m apart with r = 0.5, λ = 0.125: |p̃ᵢ − p̃ⱼ| = 0.35 < 0.75.
        let spec = SafetySpec::new(0.5);
        let poses =
            [Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x: 0.6, y: 0.0, theta: std::f64::consts::PI }];
        let v = violations(&spec, Timing::Continuous, &poses);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].0, BarrierKind::Pair(0, 1));
        assert_relative_eq!(v[0].1, 0.35f64.powi(2) - 0.75f64.powi(2), epsilon = 1e-12);
        // Back to back 0.6 m apart: the look-ahead points are 0.85 m apart.
        let poses =
            [Pose { x: 0.0, y: 0.0, theta: std::f64::consts::PI }, Pose { x: 0.6, y: 0.0, theta: 0.0 }];
        assert!(violations(&spec, Timing::Continuous, &poses).is_empty());
    }
}
