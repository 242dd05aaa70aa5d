//! The certificates' common inputs (docs/theory.md section 8): the level `c = V(t₀)`
//! (or c₂ = V₂(t₀)) over every declared start, the path bounds V̄ᵢ, Ω̄ᵢ over s_range,
//! W̲, W̄ and the horizons T*, computed once per run ([`Common`], cached in the
//! claims' context) with interval arithmetic (section 9).

use std::cell::RefCell;

use formation_core::interval::Interval;

use crate::bits_map::BitsMap;
use crate::bounds::{maximise_until, minimise_until, Budget};
use crate::gain::{Margin, Omega0Bounds};
use crate::problem::{IntervalPath, Problem, Smoothness};
use crate::smooth::{derivatives, Rough};
use formation_core::parallel::{parallel_map, thread_count};
use formation_core::Cancel;

/// Boxes per branch and bound of a path bound (docs/theory.md section 9).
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

/// v̄ = |ξ'|, ω̄ = (x'y'' − x''y')/|ξ'|² (the path quantities of (3)–(10)) and
/// v̄ω̄ = (x'y'' − x''y')/|ξ'| over one box.
type BoxValues = [Interval; 3];

/// The three quantities of [`path_ranges`] over a box, from ξ' and ξ'' (ENTIRE where
/// the path is not smooth on it: there they would be derivative formulas, not
/// derivatives), its smoothness recorded in `rough`, and remembered by box: the six
/// searches (v̄, ω̄, v̄ω̄, each minimised and maximised) bisect the same range the
/// same way, so they meet the same boxes, and each box's values are computed once.
/// The same values as computed per search, bit for bit (a test compares); `rough` is
/// noted once per box, which leaves it as noting at every lookup would (it keeps the
/// narrowest box, whatever the multiplicity).
struct Memo<'a> {
    path: &'a dyn IntervalPath,
    rough: &'a Rough,
    seen: RefCell<BitsMap<(u64, u64), BoxValues>>,
}

impl Memo<'_> {
    fn values(&self, s: Interval) -> BoxValues {
        let key = (s.lo().to_bits(), s.hi().to_bits());
        if let Some(known) = self.seen.borrow().get(&key) {
            return *known;
        }
        let mut d = [[Interval::ZERO; 2]; 3];
        let flag = derivatives(self.path, s, &mut d);
        self.rough.note(s, flag);
        let (d1, d2) = (d[1], d[2]);
        let speed2 = d1[0].sqr() + d1[1].sqr();
        let v = speed2.sqrt();
        let cross = d1[0] * d2[1] - d2[0] * d1[1];
        let values = [v, cross / speed2, cross / v];
        self.seen.borrow_mut().insert(key, values);
        values
    }
}

/// Certified ranges of v̄, ω̄, v̄ω̄ over `s_range` by branch and bound; `Err` with
/// the reason when some bound is not finite: a stationary point, or a box where the
/// path is not known to be smooth (where, and which primitive). A set `cancel` stops
/// the searches (the bounds are then loose but still certified).
pub(crate) fn path_ranges(
    p: &dyn IntervalPath,
    (lo, hi): (f64, f64),
    cancel: Option<&Cancel>,
) -> Result<PathRanges, String> {
    let rough = Rough::default();
    let memo = Memo { path: p, rough: &rough, seen: RefCell::default() };
    let v = |s: Interval| memo.values(s)[0];
    let w = |s: Interval| memo.values(s)[1];
    let vw = |s: Interval| memo.values(s)[2];
    let [v, w, vw] =
        certified_ranges((lo, hi), [&v, &w, &vw], &rough, cancel, RANGES_ROUGH, RANGES_NOT_FINITE)?;
    Ok(PathRanges { v, w, vw })
}

/// Why [`path_ranges`] fails on a box where the path is not known to be smooth.
const RANGES_ROUGH: &str = "the path is not known to be C¹ on {where}, so V̄ and Ω̄ are not certified";
/// Why [`path_ranges`] fails otherwise.
const RANGES_NOT_FINITE: &str = "the path bounds over s_range are not finite";

/// The certified range of each of `fs` over `[lo, hi]` by branch and bound, or why
/// not: `rough_reason` (with `{where}` replaced by where the path was not smooth) or
/// `not_finite`. A box that is not smooth gives ENTIRE derivatives, so finite bounds
/// come from a cover by smooth boxes (the branch and bound refines a rough box until
/// its parts are smooth, or the bound stays infinite).
fn certified_ranges<const K: usize>(
    (lo, hi): (f64, f64),
    fs: [&dyn Fn(Interval) -> Interval; K],
    rough: &Rough,
    cancel: Option<&Cancel>,
    rough_reason: &str,
    not_finite: &str,
) -> Result<[(f64, f64); K], String> {
    let budget = Budget { rel: 1e-4, abs: 1e-9, max_boxes: PATH_BOXES };
    let mut out = [(0.0, 0.0); K];
    let mut finite = true;
    for (o, f) in out.iter_mut().zip(fs) {
        let a = minimise_until(lo, hi, f, budget, cancel).lower;
        let b = maximise_until(lo, hi, f, budget, cancel).upper;
        finite = a.is_finite() && b.is_finite();
        if !finite {
            break;
        }
        *o = (a, b);
    }
    match (finite, rough.describe()) {
        (true, _) => Ok(out),
        (false, Some(where_)) => Err(rough_reason.replace("{where}", &where_)),
        (false, None) => Err(not_finite.into()),
    }
}

/// Certified ranges of `v̄′ = dv̄/ds = ξ′·ξ″/|ξ′|` and
/// `ω̄′ = dω̄/ds = (x′y‴ − x‴y′)/|ξ′|² − 2(x′y″ − x″y′)(ξ′·ξ″)/|ξ′|⁴` over `s_range`
/// (third path derivatives; the dynamic S needs them, as α̇ does), or why not.
pub(crate) fn path_rates(
    p: &dyn IntervalPath,
    (lo, hi): (f64, f64),
    cancel: Option<&Cancel>,
) -> Result<[(f64, f64); 2], String> {
    let rough = Rough::default();
    let d123 = |s: Interval| {
        let mut d = [[Interval::ZERO; 2]; 4];
        rough.note(s, derivatives(p, s, &mut d));
        (d[1], d[2], d[3])
    };
    let v_prime = |s: Interval| {
        let (d1, d2, _) = d123(s);
        (d1[0] * d2[0] + d1[1] * d2[1]) / (d1[0].sqr() + d1[1].sqr()).sqrt()
    };
    let w_prime = |s: Interval| {
        let (d1, d2, d3) = d123(s);
        let n2 = d1[0].sqr() + d1[1].sqr();
        let cross = d1[0] * d2[1] - d2[0] * d1[1];
        let cross_prime = d1[0] * d3[1] - d3[0] * d1[1];
        let dot = d1[0] * d2[0] + d1[1] * d2[1];
        cross_prime / n2 - cross * dot * 2.0 / n2.sqr()
    };
    certified_ranges(
        (lo, hi),
        [&v_prime, &w_prime],
        &rough,
        cancel,
        "the path is not known to be C³ on {where}, so v̄′ and ω̄′ are not certified",
        "the bounds of v̄′ and ω̄′ over s_range are not finite",
    )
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
    let wrapped = wrapped_heading_error(Interval::new(pose_box[2].0, pose_box[2].1), theta_d);
    let th = Interval::point(wrapped.mag().min(Interval::PI.hi()));
    let sigma = Interval::point(s) - s0;
    let sum =
        Interval::point(dx.mag()).sqr() + Interval::point(dy.mag()).sqr() + th.sqr() + sigma.sqr() * gamma;
    (sum * 0.5).hi()
}

/// The kinematic level: `max(c_start, c_box)` — a start outside its box is an input
/// error of the language, but a problem built in code may have one.
fn kinematic_level(c_start: f64, c_box: Option<f64>) -> f64 {
    c_box.map_or(c_start, |b| b.max(c_start))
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
    /// The horizon of the error bounds: how long every sᵢ surely stays in s_range, in
    /// both directions. T* when (21) holds with a certified ε₂ > 0 (no sᵢ moves
    /// backwards); otherwise also `minᵢ (sᵢ(0) − lo) / (ε_ω − W̲(1 − κ1)(1 − κ3))`, the
    /// fastest backward motion (22) allows. Outside s_range the paths are not known to
    /// be regular, so V (14) is not known to be non-increasing there.
    pub t_stay: f64,
    /// What went wrong, if something every certificate needs is missing.
    pub missing: Option<String>,
    /// What went wrong, if the level c itself is not certified (a robot's path has no
    /// enclosure, so its term of V(t₀) is unknown).
    pub missing_level: Option<String>,
}

impl Common {
    /// The level c that bounds V along the run: the largest V(t₀) over every initial
    /// state the file declares (its start and its start boxes), and for a dynamic file c₂.
    pub fn c(&self) -> f64 {
        self.c2.unwrap_or_else(|| kinematic_level(self.c_start, self.c_box))
    }

    /// `sqrt(2c)`, rounded up.
    pub fn radius(&self) -> f64 {
        (Interval::point(self.c()) * 2.0).sqrt().hi()
    }

    /// Computes them for `p` over `s_range`, with the bounds on ω₀ and the margin ε₂ of
    /// the run's context; `cancel` stops the path searches.
    pub(crate) fn of(
        p: &Problem,
        s_range: (f64, f64),
        omega0: &Omega0Bounds,
        margin: &Margin,
        cancel: Option<&Cancel>,
    ) -> Common {
        let f = &p.formation;
        let certified = omega0.certified;
        let (w_lo, w_hi) =
            if certified { (omega0.inf.lower, omega0.sup.upper) } else { (f64::NEG_INFINITY, f64::INFINITY) };
        let mut missing = None;
        let mut missing_level = None;
        if !certified {
            missing = Some("ω₀ has no interval enclosure, so W̲ and W̄ are not certified".to_string());
        }
        let mut paths = Vec::new();
        let mut c_start = 0.0;
        let mut c_box = 0.0;
        let any_box = p.start_boxes.iter().any(Option::is_some);
        let enclosed = |i: usize| p.interval_paths.get(i).and_then(|x| x.as_ref());
        // Each robot's ranges depend on its path alone: side by side, in robot order.
        let n = f.robots.len();
        let mut ranges = parallel_map(
            n,
            thread_count(n),
            || (),
            |_, i| enclosed(i).map(|ip| path_ranges(ip.as_ref(), s_range, cancel)),
        )
        .into_iter();
        for (i, r) in f.robots.iter().enumerate() {
            let pr = ranges.next().flatten();
            let (Some(ip), Some(pr)) = (enclosed(i), pr) else {
                let why = format!("robot {} has no interval enclosure of its path", r.name);
                missing_level.get_or_insert(why.clone());
                missing.get_or_insert(why);
                paths.push(None);
                continue;
            };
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
        let c2 = p.dynamics.as_ref().map(|d| c2_upper(p, d, kinematic_level(c_start, c_box)));
        let reach = (Interval::point(w_hi) + f.sync.eps_omega).hi();
        let t_star = f
            .robots
            .iter()
            .map(|r| ((Interval::point(s_range.1) - r.s_start) / reach).lo())
            .fold(f64::INFINITY, f64::min);
        let t_stay = if margin.certified && margin.eps2 > 0.0 {
            t_star
        } else {
            // ṡᵢ ≥ W̲(1 − κ1)(1 − κ3) − ε_ω by (20), (22): the fastest backward rate.
            let sy = &f.sync;
            // (A negative W̲, from an undecided sign of ω₀, is not scaled down.)
            let factor = (Interval::ONE - sy.kappa1) * (Interval::ONE - sy.kappa3);
            let floor = if w_lo >= 0.0 { Interval::point(w_lo) * factor } else { Interval::point(w_lo) };
            let back = (Interval::point(sy.eps_omega) - floor).hi();
            f.robots
                .iter()
                .map(|r| {
                    let room = (Interval::point(r.s_start) - s_range.0).lo().max(0.0);
                    if back <= 0.0 {
                        f64::INFINITY
                    } else {
                        (Interval::point(room) / back).lo()
                    }
                })
                .fold(t_star, f64::min)
        };
        Common { paths, w_lo, w_hi, c_start, c_box, c2, t_star, t_stay, missing, missing_level }
    }
}

/// The wrapped heading error `θ − θ_d` over a box of headings, enclosed: shifted by
/// the multiple of 2π nearest its midpoint, or `[−π, π]` when it straddles ±π.
fn wrapped_heading_error(theta: Interval, theta_d: Interval) -> Interval {
    let diff = theta - theta_d;
    let two_pi = Interval::PI * 2.0;
    let k = (diff.mid() / two_pi.mid()).round();
    let wrapped = diff - two_pi * k;
    if wrapped.is_subset_of(Interval::new(-Interval::PI.lo(), Interval::PI.lo())) {
        wrapped
    } else {
        Interval::new(-Interval::PI.hi(), Interval::PI.hi())
    }
}

/// `sinc θ` over `|θ| ≤ π`, enclosed: sinc is even and decreasing on `[0, π]`, so it
/// lies in `[sinc(mag θ), 1]`.
fn sinc_enclosure(theta: Interval) -> Interval {
    let m = theta.mag().min(Interval::PI.hi());
    if m == 0.0 {
        return Interval::ONE;
    }
    let mi = Interval::point(m);
    Interval::new((mi.sin() / mi).lo().max(0.0), 1.0)
}

/// One robot's tracking errors (7) and path quantities at t₀ over a box of start
/// poses, enclosed: `(x_e, y_e, θ_e, v̄_d, ω̄_d)`.
fn errors_at_start(p: &Problem, i: usize, pose_box: [(f64, f64); 3]) -> Option<[Interval; 5]> {
    let r = &p.formation.robots[i];
    let path = p.interval_paths.get(i)?.as_ref()?;
    let mut d = [[Interval::ZERO; 2]; 3];
    // The derivatives are those of the path only where it is smooth.
    if path.eval_interval(Interval::point(r.s_start), &mut d) != Smoothness::Smooth {
        return None;
    }
    let speed2 = d[1][0].sqr() + d[1][1].sqr();
    let v_bar = speed2.sqrt();
    let w_bar = (d[1][0] * d[2][1] - d[2][0] * d[1][1]) / speed2;
    let theta_d = d[1][1].atan2(d[1][0]);
    let b = |k: usize| Interval::new(pose_box[k].0, pose_box[k].1);
    let (dx, dy, th) = (b(0) - d[0][0], b(1) - d[0][1], b(2));
    let (c, s) = (th.cos(), th.sin());
    Some([c * dx + s * dy, -(s * dx) + c * dy, wrapped_heading_error(th, theta_d), v_bar, w_bar])
}

/// The virtual control α(t₀) = (12), (18) of every robot over its box of start poses
/// (its start when it has none), enclosed: tracking errors (7) by interval rotation,
/// and `ϖ = ṡ₀(0)` of (20) with the quadratic form Q enclosed from every robot's errors.
fn alpha_at_start(p: &Problem) -> Option<Vec<[Interval; 2]>> {
    let f = &p.formation;
    let errors: Vec<[Interval; 5]> = f
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let point = [(r.start.x, r.start.x), (r.start.y, r.start.y), (r.start.theta, r.start.theta)];
            errors_at_start(p, i, p.start_boxes.get(i).copied().flatten().unwrap_or(point))
        })
        .collect::<Option<_>>()?;
    let sy = &f.sync;
    let w = sy.weights;
    let q = errors
        .iter()
        .fold(Interval::ZERO, |q, e| q + e[0].sqr() * w.gx + e[1].sqr() * w.gy + e[2].sqr() * w.gtheta);
    let omega0 = p.interval_omega0.as_ref()?.eval_interval(Interval::ZERO);
    // (20) at t = 0: ω₀(0)(1 − κ1)(1 − κ3 tanh Q).
    let varpi = omega0 * (Interval::ONE - sy.kappa1) * (Interval::ONE - q.tanh() * sy.kappa3);
    let finite = |x: Interval| !x.is_nai() && x.lo().is_finite() && x.hi().is_finite();
    f.robots
        .iter()
        .zip(&errors)
        .map(|(r, &[xe, ye, the, v_bar, w_bar])| {
            let g = r.gains;
            // (12), (18).
            let av = -(xe * g.k1) + v_bar * varpi * the.cos();
            let aw = -(the * g.k2) - ye * v_bar * varpi * sinc_enclosure(the) + w_bar * varpi;
            (finite(av) && finite(aw)).then_some([av, aw])
        })
        .collect()
}

/// `c₂ = max V₂(t₀)` over the declared parameter box and start boxes (section 8): per
/// robot the maximum of `½(ν_eᵀM̄ν_e + Θ̃ᵀΓ⁻¹Θ̃)` — convex in Θ, so at a vertex —
/// added to the kinematic level `c`, with `ν_e(t₀) = ν₀ − α(t₀)` enclosed over the
/// robot's start box (its start when it has none): α depends on the start pose, so
/// the file's own start alone would under-estimate V₂(t₀) over the box.
fn c2_upper(p: &Problem, dynamics: &[formation_core::dynamic_loop::RobotDynamics], c: f64) -> f64 {
    let Some(alphas) = alpha_at_start(p) else {
        return f64::INFINITY;
    };
    let mut extra = Interval::ZERO;
    for (d, alpha) in dynamics.iter().zip(&alphas) {
        let nu_e = [Interval::point(d.nu0.x) - alpha[0], Interval::point(d.nu0.y) - alpha[1]];
        let Some(gi) = d.gain.try_inverse() else {
            return f64::INFINITY;
        };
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
            // Θ₂ = M̄11, Θ₃ = M̄22: ν_eᵀM̄ν_e over the ν_e box is largest at |ν_e| = mag.
            let m = Interval::point(theta[1]) * Interval::point(nu_e[0].mag()).sqr()
                + Interval::point(theta[2]) * Interval::point(nu_e[1].mag()).sqr();
            let err = theta - d.initial_estimate;
            // Θ̃ᵀΓ⁻¹Θ̃ in floats (Γ⁻¹ itself is a float inverse), given a relative margin.
            let q = (err.transpose() * gi * err)[0];
            let q = Interval::new(q - 1e-9 * q.abs(), q + 1e-9 * q.abs());
            best = best.max(((m + q) * 0.5).hi());
        }
        extra += best;
    }
    (Interval::point(c) + extra).hi()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{fig4_paths, CuspPath};

    /// [`path_ranges`] as it was before its values were remembered by box: each
    /// search computes its own quantity from the path's derivatives, noting the
    /// smoothness at every evaluation.
    fn path_ranges_per_search(p: &dyn IntervalPath, (lo, hi): (f64, f64)) -> Result<PathRanges, String> {
        let rough = Rough::default();
        let derivs = |s: Interval| {
            let mut d = [[Interval::ZERO; 2]; 3];
            rough.note(s, derivatives(p, s, &mut d));
            (d[1], d[2])
        };
        let v = |s: Interval| {
            let (d1, _) = derivs(s);
            (d1[0].sqr() + d1[1].sqr()).sqrt()
        };
        let cross = |s: Interval| {
            let (d1, d2) = derivs(s);
            d1[0] * d2[1] - d2[0] * d1[1]
        };
        let w = |s: Interval| {
            let (d1, _) = derivs(s);
            cross(s) / (d1[0].sqr() + d1[1].sqr())
        };
        let vw = |s: Interval| cross(s) / v(s);
        let [v, w, vw] =
            certified_ranges((lo, hi), [&v, &w, &vw], &rough, None, RANGES_ROUGH, RANGES_NOT_FINITE)?;
        Ok(PathRanges { v, w, vw })
    }

    #[test]
    fn remembered_values_are_the_per_search_ones() {
        let bits = |r: &Result<PathRanges, String>| match r {
            Ok(r) => Ok([r.v.0, r.v.1, r.w.0, r.w.1, r.vw.0, r.vw.1].map(f64::to_bits)),
            Err(e) => Err(e.clone()),
        };
        let paths: Vec<Box<dyn IntervalPath>> =
            fig4_paths().into_iter().map(|p| Box::new(p) as Box<dyn IntervalPath>).collect();
        for (i, p) in paths.iter().enumerate() {
            for range in [(0.0, 30.0), (-3.0, 50.0), (2.5, 2.5 + 1e-3)] {
                let (ours, theirs) =
                    (path_ranges(p.as_ref(), range, None), path_ranges_per_search(p.as_ref(), range));
                assert!(ours.is_ok(), "path {i} on {range:?}: {ours:?}");
                assert_eq!(bits(&ours), bits(&theirs), "path {i} on {range:?}");
            }
        }
        // A cusp: not finite, with the same reason.
        for range in [(-1.0, 1.0), (0.5, 2.0)] {
            let (ours, theirs) =
                (path_ranges(&CuspPath, range, None), path_ranges_per_search(&CuspPath, range));
            assert_eq!(bits(&ours), bits(&theirs), "cusp on {range:?}");
        }
    }
}
