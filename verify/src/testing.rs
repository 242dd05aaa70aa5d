//! A property-test kit: the paper's conditions on your own scenarios, as proptest
//! suites in your own `cargo test` (feature `proptest`).
//!
//! The strategies draw the inputs `verify`'s sampled claims draw — closed-loop states
//! near the formation or in the start boxes, path parameters in the scenario's s
//! range, parameter estimates in their projection sets — with bounded ranges that
//! shrink toward the formation (zero tracking error, sᵢ = s₀, t = 0, the interval's
//! centre). The assertions return [`TestCaseError`], so inside `proptest!` a failure
//! is shrunk to a small counterexample:
//!
//! | assertion | what it asserts | equations (docs/theory.md) |
//! |---|---|---|
//! | [`assert_lyapunov_decrease`] | `V̇ = rhs(19)` and `V̇ ≤ 0` along the kinematic loop at one state | (14), (19), section 3 |
//! | [`assert_projection_properties`] | properties (a)–(d) of the projection operator at one point | section 5 |
//! | [`assert_claims_hold`] | every applicable toolkit claim of `verify` is proved or held | every claim of [`crate::CLAIMS`] |
//!
//! ```
//! use formation_core::prelude::*;
//! use formation_verify::testing::{assert_lyapunov_decrease, states_near_formation};
//! use proptest::prelude::*;
//! use proptest::test_runner::TestRunner;
//!
//! let circle = CirclePath::new(Vector2::new(0.0, 0.0), 5.0);
//! let scenario = Scenario::builder("one on a circle")
//!     .robot(Robot::new("r1", circle, Pose { x: 5.5, y: 0.0, theta: 1.6 }, KinematicGains::new(2.0, 1.0)))
//!     .sync(SyncLaw::new(0.05, ConstantFunction(0.2)))
//!     .build()
//!     .unwrap();
//! // In a test crate this is a `proptest! { ... }` block; here the runner by hand.
//! TestRunner::default()
//!     .run(&states_near_formation(&scenario, 1.0), |state| assert_lyapunov_decrease(&scenario, &state))
//!     .unwrap();
//! ```
//!
//! The `*_of` variants take the object under test explicitly (a [`Problem`] with its
//! vector field, a [`ProjectionOperator`]), for a loop or an operator of your own.

use std::f64::consts::PI;

use formation_core::closed_loop::{s_param, state_len, ClosedLoop, ROBOT_STATES};
use formation_core::dynamic_loop::RobotDynamics;
use formation_core::projection::ProjectionBounds;
use formation_core::Scenario;
use nalgebra::{Vector2, Vector6};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

use crate::cases::Scratch;
use crate::claims::lyapunov::LyapunovJudge;
use crate::claims::projection::a::boundary_tolerance;
use crate::claims::projection::b::Lipschitz;
use crate::claims::projection::c::NoLarger;
use crate::claims::projection::d::TowardsTruth;
use crate::claims::projection::{outer, Property, PI_MAX};
use crate::problem::{ImplementedProjection, Problem, ProjectionOperator};
use crate::report::{Origin, Status};
use crate::sampled::Judge;
use crate::{verify, Tolerances, VerifyOptions};

/// A closed-loop state of the kinematic loop at a time: what the strategies draw and
/// [`assert_lyapunov_decrease`] judges.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Time t (s).
    pub t: f64,
    /// `[x, y, θ, s]` per robot (robot order), then s₀: the layout of
    /// [`formation_core::closed_loop`] and of `simulate`'s state.
    pub y: Vec<f64>,
}

/// Panics unless `lo ≤ hi`, both finite (a strategy over an empty or unbounded range
/// is a bug in the test, as for proptest's own ranges).
fn check_range(what: &str, (lo, hi): (f64, f64)) {
    assert!(
        lo.is_finite() && hi.is_finite() && lo <= hi,
        "{what} = ({lo}, {hi}) must be finite with lo ≤ hi"
    );
}

/// `[lo, hi]` as a strategy that shrinks toward `lo` (a point range is a constant).
fn from_low(lo: f64, hi: f64) -> BoxedStrategy<f64> {
    if lo < hi {
        (0.0..=1.0f64).prop_map(move |u| (lo + u * (hi - lo)).min(hi)).boxed()
    } else {
        Just(lo).boxed()
    }
}

/// `[−r, r]` as a strategy that shrinks toward 0.
fn symmetric(r: f64) -> BoxedStrategy<f64> {
    if r > 0.0 {
        (-r..=r).boxed()
    } else {
        Just(0.0).boxed()
    }
}

/// Path parameters s in the scenario's s range ([`Scenario::s_range`]: the one of
/// `verify`'s path bounds), shrinking toward its lower end.
pub fn path_parameters(scenario: &Scenario) -> impl Strategy<Value = f64> {
    let (lo, hi) = scenario.s_range();
    check_range("s_range", (lo, hi));
    from_low(lo, hi)
}

/// States of the kinematic loop within `radius` of the formation, at t in
/// `[0, t_end]`: s₀ in the s range ([`Scenario::s_range`]), each robot's
/// `sᵢ = s₀ + σᵢ` with `|σᵢ| ≤ radius` (clamped into the s range), and its pose at
/// tracking error (7) `|x_e|, |y_e| ≤ radius`, `|θ_e| ≤ min(radius, π)` from its
/// desired pose `(ξᵢ(sᵢ), θ_d = atan2 ξᵢ'(sᵢ))`: `θ = θ_d + θ_e`,
/// `(x, y) = ξᵢ + R(θ) (x_e, y_e)`. Shrinks toward the formation itself
/// (zero errors, sᵢ = s₀ = the lower end of the s range, t = 0).
///
/// (19) holds at every state, so any radius is a valid domain; `verify`'s claim
/// `eq19.lyapunov` samples positions within ±5 m and every heading.
///
/// # Panics
/// If `radius` is not finite and ≥ 0.
pub fn states_near_formation(scenario: &Scenario, radius: f64) -> impl Strategy<Value = State> {
    assert!(radius.is_finite() && radius >= 0.0, "radius = {radius} must be finite and ≥ 0");
    let (s_lo, s_hi) = scenario.s_range();
    check_range("s_range", (s_lo, s_hi));
    let t_end = scenario.simulation().t_end;
    let formation = scenario.formation().clone();
    let n = formation.robots.len();
    let robot = (symmetric(radius), symmetric(radius), symmetric(radius), symmetric(radius.min(PI)));
    (from_low(0.0, t_end), from_low(s_lo, s_hi), vec![robot; n]).prop_map(move |(t, s0, errors)| {
        let mut y = Vec::with_capacity(state_len(n));
        for (r, (sigma, xe, ye, te)) in formation.robots.iter().zip(errors) {
            let s = (s0 + sigma).clamp(s_lo, s_hi);
            let mut d = [Vector2::zeros(); 3];
            r.path.eval_into(s, &mut d);
            let theta = d[1].y.atan2(d[1].x) + te;
            let (sn, cs) = theta.sin_cos();
            // The inverse of (7): (x, y) − ξ = R(θ) (x_e, y_e).
            y.extend_from_slice(&[d[0].x + cs * xe - sn * ye, d[0].y + sn * xe + cs * ye, theta, s]);
        }
        y.push(s0);
        State { t, y }
    })
}

/// Initial states from the scenario's start boxes ([`Scenario::start_boxes`]): t = 0,
/// each sᵢ its start parameter, s₀ its start, each pose in its robot's box (shrinking
/// toward the box's lower corner); a robot without a box starts at its start pose.
/// These are the states certificate B (`cert.bounds`, docs/theory.md section 8) bounds
/// V(t₀) over.
pub fn states_in_start_box(scenario: &Scenario) -> impl Strategy<Value = State> {
    let f = scenario.formation();
    let robots: Vec<_> = f
        .robots
        .iter()
        .zip(scenario.start_boxes())
        .map(|(r, pose_box)| {
            let p = r.start;
            let [x, y, theta] = pose_box.unwrap_or([(p.x, p.x), (p.y, p.y), (p.theta, p.theta)]);
            for (what, range) in [("x", x), ("y", y), ("theta", theta)] {
                check_range(&format!("the start box's {what} range of {}", r.name), range);
            }
            (from_low(x.0, x.1), from_low(y.0, y.1), from_low(theta.0, theta.1), Just(r.s_start))
        })
        .collect();
    let s0 = f.sync.s0_start;
    robots.prop_map(move |poses| {
        let mut y: Vec<f64> = poses.into_iter().flat_map(|(x, y, theta, s)| [x, y, theta, s]).collect();
        y.push(s0);
        State { t: 0.0, y }
    })
}

/// Estimates µ̂ in the projection set `|µ̂ − c| ≤ µ_M + k` of `bounds` (docs/theory.md
/// section 5), shrinking toward the centre c; one draw in four is exactly on
/// `|e| = µ_M` or on the boundary `|e| = µ_M + k`, where property (a) bites.
pub fn estimates(bounds: ProjectionBounds) -> impl Strategy<Value = f64> {
    let (c, m, w) = (bounds.centre, bounds.radius, outer(&bounds));
    // `c ± w` may round to just outside the set: step back in by ulps.
    let inside = move |mut x: f64| {
        while !bounds.contains_estimate(x) {
            x = if x > c { x.next_down() } else { x.next_up() };
        }
        x
    };
    prop_oneof![
        12 => (-1.0..=1.0f64).prop_map(move |u| inside(c + u * w)),
        1 => Just(inside(c + m)),
        1 => Just(inside(c - m)),
        1 => Just(inside(c + w)),
        1 => Just(inside(c - w)),
    ]
}

/// Adaptation signals π in `[−P, P]`, P = [`PI_MAX`] (the domain of property (b) and
/// of `verify`'s projection claims), shrinking toward 0.
pub fn adaptation_signals() -> impl Strategy<Value = f64> {
    prop_oneof![8 => -PI_MAX..=PI_MAX, 1 => Just(PI_MAX), 1 => Just(-PI_MAX)]
}

/// Points `(π, µ̂)` of the domain of section 5 for one parameter:
/// `(`[`adaptation_signals`]`, `[`estimates`]`(bounds))`.
pub fn projection_inputs(bounds: ProjectionBounds) -> impl Strategy<Value = (f64, f64)> {
    (adaptation_signals(), estimates(bounds))
}

/// Parameter estimates Θ̂ of a robot's adaptive controller (30)–(35), every component
/// in its projection set (the box `Π |θ̂ⱼ − cⱼ| ≤ µ_Mⱼ + kⱼ` that (a) keeps Θ̂ in); see
/// [`estimates`].
pub fn parameter_estimates(dynamics: &RobotDynamics) -> impl Strategy<Value = Vector6<f64>> {
    let b = dynamics.bounds;
    (estimates(b[0]), estimates(b[1]), estimates(b[2]), estimates(b[3]), estimates(b[4]), estimates(b[5]))
        .prop_map(|(a, b, c, d, e, f)| Vector6::new(a, b, c, d, e, f))
}

/// [`assert_lyapunov_decrease_of`] on the scenario's own kinematic loop
/// ([`Problem::from_scenario`]).
pub fn assert_lyapunov_decrease(scenario: &Scenario, state: &State) -> Result<(), TestCaseError> {
    assert_lyapunov_decrease_of(&Problem::from_scenario(scenario), state)
}

/// (19) at one state, as claim `eq19.lyapunov` checks it at each of its cases: with
/// `f` the problem's kinematic vector field ([`Problem::field`]; (1), (12), (18),
/// (20), (22)) and V of (14), V̇ = ∇V · f by the exact chain rule
/// ([`crate::lyapunov::lyapunov_rate`]) must equal
/// `rhs(19) = −Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ)`, and be ≤ 0, both within
/// `tol · (1 + Σ|terms|)` with `tol` the scenario's `lyapunov` tolerance (default
/// 1e-10). For a dynamic controller this is the loop of its reference velocities
/// (section 3); the dynamic identity is `verify`'s.
///
/// Fails (with V̇, rhs(19) and the allowed error) when either part fails, when the
/// field is not finite, or when `state.y` has the wrong length.
pub fn assert_lyapunov_decrease_of(problem: &Problem, state: &State) -> Result<(), TestCaseError> {
    let f = &problem.formation;
    let n = f.robots.len();
    if state.y.len() != state_len(n) {
        return Err(TestCaseError::fail(format!(
            "the state has {} entries; {n} robots need {}",
            state.y.len(),
            state_len(n)
        )));
    }
    let mut sc = Scratch::new(n);
    sc.y.copy_from_slice(&state.y);
    for (i, (robot, (d, theta_d))) in
        f.robots.iter().zip(sc.derivs.iter_mut().zip(&mut sc.theta_d)).enumerate()
    {
        robot.path.eval_into(s_param(&state.y, i), d);
        *theta_d = d[1].y.atan2(d[1].x);
    }
    let mut lp = ClosedLoop::new(f);
    problem
        .field
        .rhs_with_path_derivatives(&mut lp, state.t, &sc.y, &sc.derivs, &mut sc.dy)
        .map_err(|e| TestCaseError::fail(format!("the vector field failed at t = {}: {e}", state.t)))?;
    if let Some(k) = sc.dy.iter().position(|v| !v.is_finite()) {
        let what = f.robots.get(k / ROBOT_STATES).map_or("s₀", |r| r.name.as_str());
        return Err(TestCaseError::fail(format!(
            "the vector field is not finite at t = {} (entry {k}, {what})",
            state.t
        )));
    }
    let (tol, _) = Tolerances::from_named(&problem.settings.tolerances);
    let judge = LyapunovJudge { tol: tol.lyapunov };
    let judged = judge.judge(f, &sc);
    if passes(judged.badness) {
        return Ok(());
    }
    let r = crate::lyapunov::lyapunov_rate(f, &sc);
    let allowed = tol.lyapunov * r.scale;
    let what = if (r.v_dot - r.rhs19).abs() > allowed { "V̇ ≠ rhs(19)" } else { "V̇ > 0" };
    Err(TestCaseError::fail(format!(
        "(19) fails at t = {}: {what}: V̇ = {:e}, rhs(19) = {:e}, allowed error {allowed:e} (tol {} · scale {:e})",
        state.t, r.v_dot, r.rhs19, tol.lyapunov, r.scale
    )))
}

/// A claim's per-case judgement passes: `badness ≤ 1` (NaN fails).
fn passes(badness: f64) -> bool {
    badness <= 1.0
}

/// [`assert_projection_properties_of`] for the toolkit's operator
/// ([`ProjectionBounds::project`]).
pub fn assert_projection_properties(
    bounds: &ProjectionBounds,
    pi: f64,
    estimate: f64,
) -> Result<(), TestCaseError> {
    assert_projection_properties_of(&ImplementedProjection, bounds, pi, estimate)
}

/// Properties (a)–(d) of docs/theory.md section 5 for the operator `op` at the point
/// `(π, µ̂)`, with `e = µ̂ − c`, `L = 1 + 2P(µ_M + k)/(k² + 2kµ_M)` and P = [`PI_MAX`],
/// with the tolerances of `verify`'s claims `projection.a` … `.d`:
///
/// - (a), the tangency condition that keeps `dµ̂/dt = g proj(π, µ̂)` in the projection
///   set: on its boundary (Ξ(µ̂) ≥ 1 up to rounding, i.e. `|e| = µ_M + k`), proj does
///   not point outward, `sign(e) · proj ≤ tol · |π|`;
/// - (b), Lipschitz with constant L in the max norm: `|proj(π, µ̂) − proj(π', µ̂')| ≤
///   L · max(|π − π'|, |µ̂ − µ̂'|)` for the neighbours `(π', µ̂')` at relative distances
///   1e-9, 1e-4 and 0.1 of the domain along each axis and diagonal (clamped into it);
/// - (c), `|proj(π, µ̂)| ≤ |π|`;
/// - (d), `(µ − µ̂) proj(π, µ̂) ≥ (µ − µ̂) π` for every true µ, `|µ − c| ≤ µ_M`: the
///   difference is affine in µ, so the two ends µ = c ± µ_M decide it exactly.
///
/// The properties are stated on `|e| ≤ µ_M + k`, `|π| ≤ P` only: a point outside
/// fails (it is a mistake in the test's strategy; [`projection_inputs`] stays inside).
pub fn assert_projection_properties_of(
    op: &dyn ProjectionOperator,
    bounds: &ProjectionBounds,
    pi: f64,
    estimate: f64,
) -> Result<(), TestCaseError> {
    let b = bounds;
    let w = outer(b);
    let fail =
        |what: String| Err(TestCaseError::fail(format!("{what} at π = {pi}, µ̂ = {estimate}, bounds {b:?}")));
    if !(pi.abs() <= PI_MAX && b.contains_estimate(estimate)) {
        return fail(format!("outside the domain |µ̂ − c| ≤ µ_M + k = {w}, |π| ≤ {PI_MAX}"));
    }
    let pr = op.project(b, pi, estimate);
    // (a)
    let tol = boundary_tolerance(b);
    let e = estimate - b.centre;
    if b.xi(estimate) >= 1.0 - tol && e.signum() * pr > tol * pi.abs() {
        return fail(format!("(a) fails: on the boundary proj = {pr} points outward"));
    }
    // (b)
    for h in [1e-9, 1e-4, 0.1] {
        for (dp, dm) in [(1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, -1.0)] {
            for sign in [1.0, -1.0] {
                let p2 = (pi + sign * dp * h * PI_MAX).clamp(-PI_MAX, PI_MAX);
                let m2 = (estimate + sign * dm * h * w).clamp(b.centre - w, b.centre + w);
                let (bad, ratio) = Lipschitz.judge(op, b, &[estimate, pi, m2, p2]);
                if !passes(bad) {
                    let pr2 = op.project(b, p2, m2);
                    return fail(format!(
                        "(b) fails: |Δproj| / (L ‖Δ‖∞) = {ratio} against (π', µ̂') = ({p2}, {m2}), proj = {pr}, {pr2}"
                    ));
                }
            }
        }
    }
    // (c)
    if !passes(NoLarger.judge(op, b, &[estimate, pi, 0.0, 0.0]).0) {
        return fail(format!("(c) fails: |proj| = {} > |π|", pr.abs()));
    }
    // (d)
    for mu in [b.centre - b.radius, b.centre + b.radius] {
        if !passes(TowardsTruth.judge(op, b, &[estimate, pi, mu, 0.0]).0) {
            return fail(format!(
                "(d) fails for µ = {mu}: (µ − µ̂)(π − proj) = {} > 0",
                (mu - estimate) * (pi - pr)
            ));
        }
    }
    Ok(())
}

/// Runs [`verify`] on the scenario and fails unless every claim that counts is
/// `proved` or `held`. A claim counts when it applies (`not_applicable` is ignored)
/// and its origin is the toolkit: the claims of origin `paper` (`eq37.*`, the paper's
/// statements as printed) are reported by `verify` but never fail it. This is exactly
/// [`crate::Report::passed`]: a refuted or inconclusive toolkit claim, or a
/// numerical failure in any claim, fails. The error names every such claim with its status and
/// reason (or summary).
///
/// `options` selects claims, samples and seed as for `formation verify`
/// (`VerifyOptions::default()`: every claim, the scenario's own settings). It runs the
/// whole verifier (simulation and certificates included), so it suits a `#[test]` or a
/// proptest with few cases rather than one per sampled state.
pub fn assert_claims_hold(scenario: &Scenario, options: &VerifyOptions) -> Result<(), TestCaseError> {
    let report = verify(scenario, options).map_err(|e| TestCaseError::fail(format!("verify failed: {e}")))?;
    let failed: Vec<String> = report
        .claims
        .iter()
        .filter(|c| {
            let fails =
                c.origin == Origin::Toolkit && matches!(c.status, Status::Refuted | Status::Inconclusive);
            fails || c.numerical_failure.is_some()
        })
        .map(|c| {
            let why = c.numerical_failure.as_ref().or(c.reason.as_ref()).unwrap_or(&c.summary);
            format!("{} {}: {why}", c.id, c.status.as_str())
        })
        .collect();
    if failed.is_empty() {
        return Ok(());
    }
    Err(TestCaseError::fail(format!(
        "{} of the claims on `{}` do not hold:\n  {}",
        failed.len(),
        report.formation,
        failed.join("\n  ")
    )))
}
