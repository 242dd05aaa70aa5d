//! Random closed-loop states for the sampled claims (19), (22), written as offsets
//! from each robot's desired pose so that they shrink to readable counterexamples.

use nalgebra::Vector2;
use serde_json::{json, Value};

use formation_core::closed_loop::{state_len, ROBOT_STATES};
use formation_core::quantities::PathQuantities;
use formation_core::Formation;

use crate::sampling::Xoshiro256;

/// Half-width of the position box around each desired position (m), as issue 3 asks.
pub const POSITION_BOX: f64 = 5.0;

/// One robot's part of a case.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotCase {
    /// Path parameter sᵢ.
    pub s: f64,
    /// `x − x_d(sᵢ)` (m).
    pub dx: f64,
    /// `y − y_d(sᵢ)` (m).
    pub dy: f64,
    /// `θ − θ_d(sᵢ)` (rad).
    pub dtheta: f64,
}

/// A closed-loop state and time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Case {
    /// Time t.
    pub t: f64,
    /// Centre parameter s₀.
    pub s0: f64,
    /// The robots, in formation order.
    pub robots: Vec<RobotCase>,
}

/// Where cases are drawn: t in `[0, t_end]`, sᵢ and s₀ in `s_range`, positions within
/// ±`position` (normally [`POSITION_BOX`]) of the desired ones, any heading around the
/// desired one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    /// Time range.
    pub t: (f64, f64),
    /// Parameter range.
    pub s: (f64, f64),
    /// Half-width of the position box (m).
    pub position: f64,
}

impl Domain {
    /// The domain with the standard [`POSITION_BOX`].
    pub fn new(t: (f64, f64), s: (f64, f64)) -> Self {
        Domain { t, s, position: POSITION_BOX }
    }

    /// Bounds and shrink target of coordinate `k` (see [`Case::coord`]).
    pub(crate) fn bounds(&self, k: usize, case: &Case) -> ((f64, f64), f64) {
        use std::f64::consts::PI;
        match k {
            0 => (self.t, self.t.0),
            1 => (self.s, self.s.0),
            _ => match (k - 2) % 4 {
                0 => (self.s, case.s0.clamp(self.s.0, self.s.1)),
                1 | 2 => ((-self.position, self.position), 0.0),
                _ => ((-PI, PI), 0.0),
            },
        }
    }
}

impl Case {
    /// A case for `n` robots, all zeros.
    pub fn zeros(n: usize) -> Self {
        Case { t: 0.0, s0: 0.0, robots: vec![RobotCase::default(); n] }
    }

    /// Draws a case into `self` (no allocation). One case in eight is at t = 0,
    /// where the start-up ramp of (20) makes ṡ₀ smallest.
    pub fn draw(&mut self, rng: &mut Xoshiro256, d: &Domain) {
        use std::f64::consts::PI;
        self.t = if rng.one_in(8) { d.t.0 } else { rng.uniform(d.t.0, d.t.1) };
        self.s0 = rng.uniform(d.s.0, d.s.1);
        for r in &mut self.robots {
            r.s = rng.uniform(d.s.0, d.s.1);
            r.dx = rng.uniform(-d.position, d.position);
            r.dy = rng.uniform(-d.position, d.position);
            r.dtheta = rng.uniform(-PI, PI);
        }
    }

    /// Number of coordinates: t, s₀, then (sᵢ, dx, dy, dθ) per robot.
    pub fn coords(&self) -> usize {
        2 + 4 * self.robots.len()
    }

    /// Coordinate `k`.
    pub fn coord(&self, k: usize) -> f64 {
        match k {
            0 => self.t,
            1 => self.s0,
            _ => {
                let r = &self.robots[(k - 2) / 4];
                [r.s, r.dx, r.dy, r.dtheta][(k - 2) % 4]
            }
        }
    }

    /// Sets coordinate `k`.
    pub fn set_coord(&mut self, k: usize, v: f64) {
        match k {
            0 => self.t = v,
            1 => self.s0 = v,
            _ => {
                let r = &mut self.robots[(k - 2) / 4];
                *[&mut r.s, &mut r.dx, &mut r.dy, &mut r.dtheta][(k - 2) % 4] = v;
            }
        }
    }
}

/// A case as a list of real coordinates, which [`shrink_by`] moves one at a time.
pub trait Coordinates: Clone + PartialEq {
    /// Number of coordinates.
    fn coords(&self) -> usize;
    /// Coordinate `k`.
    fn coord(&self, k: usize) -> f64;
    /// Sets coordinate `k`.
    fn set_coord(&mut self, k: usize, v: f64);
}

impl Coordinates for Case {
    fn coords(&self) -> usize {
        Case::coords(self)
    }
    fn coord(&self, k: usize) -> f64 {
        Case::coord(self, k)
    }
    fn set_coord(&mut self, k: usize, v: f64) {
        Case::set_coord(self, k, v)
    }
}

/// Scratch space of one sampled evaluation (reused across cases).
#[derive(Clone, Debug)]
pub struct Scratch {
    /// State `[x, y, θ, s per robot…, s₀]`.
    pub y: Vec<f64>,
    /// Its time derivative from the vector field.
    pub dy: Vec<f64>,
    /// `[ξ, ξ', ξ'']` of each robot at its sᵢ.
    pub derivs: Vec<[Vector2<f64>; 3]>,
    /// θ_d = atan2(ξ') of each robot at its sᵢ.
    pub theta_d: Vec<f64>,
}

impl Scratch {
    /// Scratch space for `n` robots.
    pub fn new(n: usize) -> Self {
        Scratch {
            y: vec![0.0; state_len(n)],
            dy: vec![0.0; state_len(n)],
            derivs: vec![[Vector2::zeros(); 3]; n],
            theta_d: vec![0.0; n],
        }
    }

    /// Evaluates the paths at the case's sᵢ (into `derivs` and `theta_d`) and writes
    /// the state into `self.y`.
    pub fn fill(&mut self, f: &Formation, case: &Case) {
        let robots = f.robots.iter().zip(&case.robots).zip(self.derivs.iter_mut().zip(&mut self.theta_d));
        for (i, ((robot, rc), (d, theta_d))) in robots.enumerate() {
            robot.path.eval_into(rc.s, d);
            *theta_d = d[1].y.atan2(d[1].x);
            let theta_d = *theta_d;
            let b = ROBOT_STATES * i;
            self.y[b] = d[0].x + rc.dx;
            self.y[b + 1] = d[0].y + rc.dy;
            self.y[b + 2] = theta_d + rc.dtheta;
            self.y[b + 3] = rc.s;
        }
        let last = self.y.len() - 1;
        self.y[last] = case.s0;
    }
}

/// The case as JSON: the state to paste back (`t`, `state` in the layout of
/// `closed_loop`), and per robot its offsets and tracking errors (7).
pub fn case_json(f: &Formation, case: &Case) -> Value {
    let mut scratch = Scratch::new(f.robots.len());
    scratch.fill(f, case);
    let robots: Vec<Value> = f
        .robots
        .iter()
        .zip(&case.robots)
        .zip(&scratch.derivs)
        .enumerate()
        .map(|(i, ((robot, rc), d))| {
            let q = PathQuantities::from_derivatives(d);
            let p = formation_core::closed_loop::pose(&scratch.y, i);
            let e = formation_core::tracking::TrackingError::new(&p, q.position, q.theta_d);
            json!({
                "robot": robot.name,
                "x": p.x, "y": p.y, "theta": p.theta, "s": rc.s,
                "offset": { "dx": rc.dx, "dy": rc.dy, "dtheta": rc.dtheta },
                "xe": e.xe, "ye": e.ye, "thetae": e.thetae, "s_minus_s0": rc.s - case.s0,
            })
        })
        .collect();
    json!({ "t": case.t, "s0": case.s0, "state": scratch.y, "robots": robots })
}

/// Decimal roundings of `x`, shortest first: 0 to 6 decimals, then 1 to 17
/// significant digits (the last is `x` itself).
pub fn readable_candidates(x: f64) -> impl Iterator<Item = f64> {
    let places = (0..=6usize).map(move |p| format!("{x:.p$}"));
    let digits = (0..17usize).map(move |p| format!("{x:.p$e}"));
    places.chain(digits).filter_map(|s| s.parse::<f64>().ok()).chain(std::iter::once(x))
}

/// Shrinks a failing case toward the desired poses, sᵢ = s₀, t = 0, then rounds
/// each coordinate to the shortest decimal that still fails. `badness(c) > 1` means
/// `c` fails; a candidate is accepted only while its badness stays above
/// `max(1, min(badness(case), 10) / 2)`, so the counterexample fails clearly, not by
/// a rounding error. Candidates per coordinate: its target, the target ± 1 and ± 0.1
/// toward the current value, then the current value's decimal roundings (which may
/// lie a little further from the target: 2.96 becomes 3).
pub fn shrink(case: &Case, domain: &Domain, badness: impl FnMut(&Case) -> f64) -> Case {
    shrink_by(case, |k, c| domain.bounds(k, c), badness)
}

/// [`shrink`] for any [`Coordinates`]: `bounds(k, case)` gives coordinate `k`'s
/// range and shrink target.
pub fn shrink_by<C: Coordinates>(
    case: &C,
    bounds: impl Fn(usize, &C) -> ((f64, f64), f64),
    mut badness: impl FnMut(&C) -> f64,
) -> C {
    let b0 = badness(case);
    let keep = (b0.min(10.0) / 2.0).max(1.0);
    let mut best = case.clone();
    for _round in 0..4 {
        let before = best.clone();
        for k in 0..best.coords() {
            let ((lo, hi), target) = bounds(k, &best);
            let current = best.coord(k);
            if current == target {
                continue;
            }
            let toward = if current > target { 1.0 } else { -1.0 };
            let dist = (current - target).abs();
            let simple = [target, target + toward, target + 0.1 * toward];
            let simple = simple.into_iter().filter(|r| (r - target).abs() < dist);
            for r in simple.chain(readable_candidates(current)) {
                if r == current {
                    break;
                }
                if !(lo..=hi).contains(&r) {
                    continue;
                }
                let mut trial = best.clone();
                trial.set_coord(k, r);
                if badness(&trial) > keep {
                    best = trial;
                    break;
                }
            }
        }
        if best == before {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readable_candidates_start_short() {
        let c: Vec<f64> = readable_candidates(1.23456).take(3).collect();
        assert_eq!(c, [1.0, 1.2, 1.23]);
        assert_eq!(readable_candidates(1e-9).next(), Some(0.0));
    }

    #[test]
    fn shrink_moves_to_targets_and_rounds() {
        // Fails when dx > 1 (badness = dx): dx keeps failing clearly, and is rounded.
        let mut case = Case::zeros(1);
        case.t = 7.3;
        case.s0 = 3.3;
        case.robots[0] = RobotCase { s: 4.4, dx: 4.137, dy: -2.2, dtheta: 0.7 };
        let d = Domain::new((0.0, 30.0), (2.0, 150.0));
        let out = shrink(&case, &d, |c| c.robots[0].dx);
        assert_eq!(out.t, 0.0);
        assert_eq!(out.s0, 2.0);
        assert_eq!(out.robots[0].s, 2.0);
        assert_eq!(out.robots[0].dy, 0.0);
        assert_eq!(out.robots[0].dtheta, 0.0);
        assert_eq!(out.robots[0].dx, 4.0);
        assert!(format!("{}", out.robots[0].dx).len() <= 4, "{}", out.robots[0].dx);
    }
}
