//! The certificates of spec section 8 (issue 8), computed with Clarabel and then
//! re-checked independently of the solver: `cert.bounds` (B, bounds along the run),
//! `cert.gains` (G, gain feasibility under actuator limits) and `cert.local_rate`
//! (U, local exponential rate and ultimate bound); for a dynamic controller G is the
//! LP over diag(K1) of `torque`. Also the search of `formation tune`.
//!
//! The common inputs of section 8 — `c = V(t₀)` (or V₂), the path bounds V̄ᵢ, Ω̄ᵢ,
//! the q-box of U and W̲, W̄ — are computed once per run ([`Common`]) with interval
//! arithmetic (section 9).

pub(crate) mod bounds;
pub(crate) mod cholesky;
pub(crate) mod gains;
pub(crate) mod local_rate;
pub(crate) mod socp;
pub(crate) mod torque;
pub mod tune;

use formation_core::dynamic_loop::DynamicLoop;
use formation_core::interval::Interval;

use crate::bounds::{maximise, minimise, Budget};
use crate::claims::Context;
use crate::problem::{IntervalPath, Problem};
use crate::smooth::{derivatives, Rough};

/// Boxes per branch and bound of a path bound (spec section 9).
const PATH_BOXES: u64 = 3_000;

/// Certified ranges of one robot's path quantities over s_range: `(lower, upper)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PathRanges {
    /// v̄_d = |ξ'|.
    pub v: (f64, f64),
    /// ω̄_d = (x'y'' − x''y') / |ξ'|².
    pub w: (f64, f64),
    /// v̄_d ω̄_d = (x'y'' − x''y') / |ξ'|.
    pub vw: (f64, f64),
}

impl PathRanges {
    /// V̄ = max v̄_d.
    pub fn v_max(&self) -> f64 {
        self.v.1
    }
    /// Ω̄ = max |ω̄_d|.
    pub fn w_abs_max(&self) -> f64 {
        self.w.0.abs().max(self.w.1.abs())
    }
}

/// Path derivatives 1 and 2 over `s`: ENTIRE where the path is not smooth on `s`
/// (there they would be derivative formulas, not derivatives), recorded in `rough`.
fn derivs(p: &dyn IntervalPath, s: Interval, rough: &Rough) -> ([Interval; 2], [Interval; 2]) {
    let mut d = [[Interval::ZERO; 2]; 3];
    rough.note(s, derivatives(p, s, &mut d));
    (d[1], d[2])
}

/// Certified ranges of v̄, ω̄, v̄ω̄ over `s_range` by branch and bound; `Err` with
/// the reason when some bound is not finite: a stationary point, or a box where the
/// path is not known to be smooth (where, and which primitive).
pub(crate) fn path_ranges(p: &dyn IntervalPath, (lo, hi): (f64, f64)) -> Result<PathRanges, String> {
    let budget = Budget { rel: 1e-4, abs: 1e-9, max_boxes: PATH_BOXES };
    let rough = Rough::default();
    let v = |s: Interval| {
        let (d1, _) = derivs(p, s, &rough);
        (d1[0].sqr() + d1[1].sqr()).sqrt()
    };
    let cross = |s: Interval| {
        let (d1, d2) = derivs(p, s, &rough);
        d1[0] * d2[1] - d2[0] * d1[1]
    };
    let w = |s: Interval| {
        let (d1, _) = derivs(p, s, &rough);
        cross(s) / (d1[0].sqr() + d1[1].sqr())
    };
    let vw = |s: Interval| cross(s) / v(s);
    let range = |f: &dyn Fn(Interval) -> Interval| {
        let a = minimise(lo, hi, f, budget).lower;
        let b = maximise(lo, hi, f, budget).upper;
        (a.is_finite() && b.is_finite()).then_some((a, b))
    };
    let ranges = (|| Some(PathRanges { v: range(&v)?, w: range(&w)?, vw: range(&vw)? }))();
    // A box that is not smooth gives ENTIRE derivatives, so finite bounds come from a
    // cover by smooth boxes (the branch and bound refines a rough box until its parts
    // are smooth, or the bound stays infinite).
    match (ranges, rough.describe()) {
        (Some(r), _) => Ok(r),
        (None, Some(where_)) => {
            Err(format!("the path is not known to be C¹ on {where_}, so V̄ and Ω̄ are not certified"))
        }
        (None, None) => Err("the path bounds over s_range are not finite".into()),
    }
}

/// An upper bound on one robot's term of V (14), `½(x_e² + y_e² + θ_e² + γσ²)`, over
/// a box of poses (a point box for the file's start): `x_e² + y_e² = |p − ξ|²`
/// (a rotation), and `|θ_e| ≤ min(|θ − θ_d − 2πk|, π)` for any integer k.
pub(crate) fn v_term_upper(
    path: &dyn IntervalPath,
    pose_box: [(f64, f64); 3],
    s: f64,
    s0: f64,
    gamma: f64,
) -> f64 {
    let mut d = [[Interval::ZERO; 2]; 2];
    // Not smooth at s: ξ' is ENTIRE, θ_d NaI, and |θ_e| ≤ π is used below.
    let _ = derivatives(path, Interval::point(s), &mut d);
    let dx = Interval::new(pose_box[0].0, pose_box[0].1) - d[0][0];
    let dy = Interval::new(pose_box[1].0, pose_box[1].1) - d[0][1];
    let theta_d = d[1][1].atan2(d[1][0]);
    let diff = Interval::new(pose_box[2].0, pose_box[2].1) - theta_d;
    let two_pi = Interval::PI * 2.0;
    let k = (diff.mid() / two_pi.mid()).round();
    let wrapped = diff - two_pi * k;
    let th = if wrapped.is_subset_of(Interval::new(-Interval::PI.lo(), Interval::PI.lo())) {
        wrapped.mag()
    } else {
        Interval::PI.hi()
    };
    let th = Interval::point(th.min(Interval::PI.hi()));
    let sigma = Interval::point(s) - s0;
    let sum =
        Interval::point(dx.mag()).sqr() + Interval::point(dy.mag()).sqr() + th.sqr() + sigma.sqr() * gamma;
    (sum * 0.5).hi()
}

/// The common inputs of section 8.
#[derive(Clone, Debug)]
pub(crate) struct Common {
    /// Certified path ranges per robot (`None`: no enclosure or unbounded).
    pub paths: Vec<Option<PathRanges>>,
    /// W̲: certified lower bound on inf ω₀ (−∞ if not certified).
    pub w_lo: f64,
    /// W̄: certified upper bound on sup ω₀ (+∞ if not certified).
    pub w_hi: f64,
    /// Upper bound on V(t₀) from the file's start (interval arithmetic).
    pub c_start: f64,
    /// Upper bound on max V(t₀) over the start boxes (robots without a box: their start).
    pub c_box: Option<f64>,
    /// Dynamic: `c₂ = max V₂(t₀)` over the parameter box, with its per-robot extra terms.
    pub c2: Option<f64>,
    /// T* = minᵢ (hi − sᵢ(0)) / (W̄ + ε_ω), rounded down.
    pub t_star: f64,
    /// What went wrong, if something every certificate needs is missing.
    pub missing: Option<String>,
}

impl Common {
    /// The level c that bounds V along the run: the box value when boxes are given,
    /// and for a dynamic file c₂.
    pub fn c(&self) -> f64 {
        self.c2.unwrap_or(self.c_box.unwrap_or(self.c_start))
    }

    /// `sqrt(2c)`, rounded up.
    pub fn radius(&self) -> f64 {
        (Interval::point(self.c()) * 2.0).sqrt().hi()
    }

    /// Computes them for `cx`.
    pub(crate) fn of(cx: &Context<'_>) -> Common {
        let p = cx.problem;
        let f = &p.formation;
        let certified = cx.omega0.certified;
        let (w_lo, w_hi) = if certified {
            (cx.omega0.inf.lower, cx.omega0.sup.upper)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        let mut missing = None;
        if !certified {
            missing = Some("ω₀ has no interval enclosure, so W̲ and W̄ are not certified".to_string());
        }
        let mut paths = Vec::new();
        let mut c_start = 0.0;
        let mut c_box = 0.0;
        let any_box = p.start_boxes.iter().any(Option::is_some);
        for (i, r) in f.robots.iter().enumerate() {
            let Some(ip) = p.interval_paths.get(i).and_then(|x| x.as_ref()) else {
                missing.get_or_insert(format!("robot {} has no interval enclosure of its path", r.name));
                paths.push(None);
                continue;
            };
            let pr = path_ranges(ip.as_ref(), cx.s_range);
            if let Err(why) = &pr {
                missing.get_or_insert(format!("robot {}: {why}", r.name));
            }
            paths.push(pr.ok());
            let s = r.start;
            let point = [(s.x, s.x), (s.y, s.y), (s.theta, s.theta)];
            let t0 = v_term_upper(ip.as_ref(), point, r.s_start, f.sync.s0_start, r.gains.gamma);
            c_start += t0;
            let tb = match p.start_boxes.get(i).copied().flatten() {
                Some(b) => v_term_upper(ip.as_ref(), b, r.s_start, f.sync.s0_start, r.gains.gamma),
                None => t0,
            };
            c_box += tb;
        }
        let c_start = Interval::point(c_start).hi().next_up();
        let c_box = any_box.then(|| c_box.next_up());
        let c2 = p.dynamics.as_ref().map(|d| c2_upper(p, d, c_box.unwrap_or(c_start)));
        let reach = (Interval::point(w_hi) + f.sync.eps_omega).hi();
        let t_star = f
            .robots
            .iter()
            .map(|r| ((Interval::point(cx.s_range.1) - r.s_start) / reach).lo())
            .fold(f64::INFINITY, f64::min);
        Common { paths, w_lo, w_hi, c_start, c_box, c2, t_star, missing }
    }
}

/// `c₂ = max V₂(t₀)` over the declared parameter box (section 8): per robot the
/// maximum of `½(ν_eᵀM̄ν_e + Θ̃ᵀΓ⁻¹Θ̃)` — convex in Θ, so at a vertex — added to the
/// kinematic level `c`. ν_e(t₀) is a float evaluation, given a relative margin.
fn c2_upper(p: &Problem, dynamics: &[formation_core::dynamic_loop::RobotDynamics], c: f64) -> f64 {
    let mut lp = DynamicLoop::new(&p.formation, dynamics);
    let y0 = lp.initial_state();
    if lp.evaluate(0.0, &y0).is_err() {
        return f64::INFINITY;
    }
    let mut extra = 0.0;
    for (ev, d) in lp.robots().iter().zip(dynamics) {
        let gi = d.gain.try_inverse().unwrap_or_else(nalgebra::Matrix6::zeros);
        let nu = ev.nu_e;
        let mut best = f64::NEG_INFINITY;
        for mask in 0..64u32 {
            let theta = nalgebra::Vector6::from_fn(|j, _| {
                let b = &d.bounds[j];
                if mask >> j & 1 == 1 {
                    b.centre + b.radius
                } else {
                    b.centre - b.radius
                }
            });
            let err = theta - d.initial_estimate;
            let v = theta[1] * nu[0] * nu[0] + theta[2] * nu[1] * nu[1] + (err.transpose() * gi * err)[0];
            best = best.max(0.5 * v);
        }
        extra += best;
    }
    // A relative margin for the float evaluation of ν_e and Θ̃ᵀΓ⁻¹Θ̃.
    ((c + extra) * (1.0 + 1e-9)).next_up()
}
