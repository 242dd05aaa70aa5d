//! Steps of an adaptive integrator that cannot jump across a barrier.
//!
//! The filter keeps the exact solution in the safe set; an integrator only evaluates
//! the vector field at its stages, and a long step whose end lies in the safe set may
//! have carried two robots through each other in between (their look-ahead points on
//! opposite sides of the forbidden disc). A step is refused when a barrier could lie
//! between its ends: for each pair (and robot–obstacle), the chord of the relative
//! look-ahead motion, widened by how far a curve may depart from its chord, comes
//! closer than the barrier's radius — unless every look-ahead point moved at most
//! R/8, for then the relative chord is at most R/4 long and can dip at most
//! `R − sqrt(R² − R²/64) < 0.8 %` of R into a disc it does not end in (obstacle discs
//! have radius ≥ R/2, walls cannot be crossed by a chord with both ends in front).
//! Pairs that stay far apart never limit a step, so a run whose filter never acts
//! takes the unfiltered run's steps.

use nalgebra::Vector2;

use super::barrier::LookAhead;
use super::{Obstacle, SafetySpec};
use crate::formation::Pose;

/// A curve of total turning |Δθ| ≤ 1 rad departs from its chord of length c by at
/// most c |Δθ| (generously); beyond 1 rad nothing is assumed.
fn departure(chord: f64, turn: f64) -> f64 {
    if turn <= 1.0 {
        chord * turn
    } else {
        f64::INFINITY
    }
}

/// The smallest |a + τ(b − a)| over τ ∈ [0, 1].
fn segment_distance(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    let tau = if len2 > 0.0 { (-a.dot(&d) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (a + d * tau).norm()
}

/// `None` if the step from `start` to `end` (robot poses) may be accepted, else the
/// factor to shrink it by.
pub fn limit(spec: &SafetySpec, start: &[Pose], end: &[Pose]) -> Option<f64> {
    let lambda = spec.lookahead;
    let big_r = spec.outer_radius();
    let reach = big_r / 8.0;
    let n = start.len();
    let a: Vec<Vector2<f64>> = start.iter().map(|p| LookAhead::of(*p, lambda).point).collect();
    let b: Vec<Vector2<f64>> = end.iter().map(|p| LookAhead::of(*p, lambda).point).collect();
    let chord: Vec<f64> = (0..n).map(|i| (b[i] - a[i]).norm()).collect();
    let dev: Vec<f64> = (0..n).map(|i| departure(chord[i], (end[i].theta - start[i].theta).abs())).collect();
    let mut worst: f64 = 0.0;
    let mut refuse = |moved: f64| {
        if moved > reach {
            worst = worst.max(moved);
        }
    };
    // Pairs: only those that may come within R + their departures of each other.
    let c_max = chord.iter().copied().fold(0.0, f64::max);
    let d_max = dev.iter().copied().fold(0.0, f64::max);
    let near = big_r + 2.0 * (c_max + d_max);
    for i in 0..n {
        for j in i + 1..n {
            if (b[i] - b[j]).norm() >= near + c_max {
                continue;
            }
            let m = segment_distance(a[i] - a[j], b[i] - b[j]);
            if super::below(m - dev[i] - dev[j], big_r) {
                refuse(chord[i].max(chord[j]));
            }
        }
        for o in &spec.obstacles {
            match *o {
                Obstacle::Circle { centre, radius } => {
                    let keep = radius + spec.radius / 2.0 + lambda;
                    if super::below(segment_distance(a[i] - centre, b[i] - centre) - dev[i], keep) {
                        refuse(chord[i]);
                    }
                }
                Obstacle::Wall { point, normal } => {
                    let h = |p: Vector2<f64>| normal.dot(&(p - point)) - spec.radius / 2.0 - lambda;
                    if super::below(h(a[i]).min(h(b[i])) - dev[i], 0.0) {
                        refuse(chord[i]);
                    }
                }
            }
        }
    }
    (worst > 0.0).then(|| 0.9 * reach / worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    #[test]
    fn a_step_through_each_other_is_refused() {
        let spec = SafetySpec::new(0.5);
        // Head-on, from 3 m apart to passed through (both ends far apart).
        let start = [at(-1.5, 0.0, 0.0), at(1.5, 0.0, std::f64::consts::PI)];
        let end = [at(1.5, 0.0, 0.0), at(-1.5, 0.0, std::f64::consts::PI)];
        let f = limit(&spec, &start, &end).expect("refused");
        assert!(f > 0.0 && f < 0.1, "{f}");
    }

    #[test]
    fn far_pairs_and_short_steps_are_accepted() {
        let spec = SafetySpec::new(0.5);
        let start = [at(0.0, 0.0, 0.0), at(0.0, 5.0, 0.0)];
        let end = [at(2.0, 0.0, 0.1), at(2.0, 5.0, 0.1)];
        assert_eq!(limit(&spec, &start, &end), None);
        // Close, but each look-ahead point moves less than R/8.
        let start = [at(0.0, 0.0, 0.0), at(0.0, 0.76, 0.0)];
        let end = [at(0.05, 0.0, 0.0), at(0.05, 0.76, 0.0)];
        assert_eq!(limit(&spec, &start, &end), None);
    }

    #[test]
    fn a_step_across_a_circle_is_refused() {
        let mut spec = SafetySpec::new(0.5);
        spec.obstacles = vec![Obstacle::Circle { centre: Vector2::new(0.0, 0.0), radius: 0.3 }];
        let start = [at(-2.0, 0.0, 0.0)];
        let end = [at(2.0, 0.0, 0.0)];
        assert!(limit(&spec, &start, &end).is_some());
    }
}
