//! The claims of issues 3 and 4 (and the certificates of issue 8): fixed ids
//! ([`ClaimId`]) and statements ([`CLAIMS`]), and the run of each claim into a
//! [`ClaimResult`] by one exhaustive dispatch over [`ClaimId`]. Each claim is one
//! module below, with its `run` and what only it uses; what several share is in the
//! crate's shared modules (see the crate doc), which never use a claim module.

use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::report::{ClaimResult, Origin, Status};

pub(crate) use crate::premises::apply_premises;
pub use crate::tolerances::Tolerances;

mod bounds;
mod eq37;
mod gain_condition;
mod gains;
mod input_bounds;
mod local_rate;
pub(crate) mod lyapunov;
mod model;
pub mod projection;
mod regular;
mod s_rate;
mod safety;
mod sampled;
mod sanity;
mod simulation;
mod v2_decrease;

/// The id of a claim; serialised as its id string (`"eq19.lyapunov"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum ClaimId {
    /// `assumption1.regular`: Assumption 1 (4): the paths are regular.
    Regular,
    /// `eq21.gain_condition`: (21): the gain condition, forward motion.
    GainCondition,
    /// `eq19.lyapunov`: (19): the V̇ identity and V̇ ≤ 0.
    Lyapunov,
    /// `eq22.s_rate`: (22): ṡᵢ ≥ ε₂ > 0.
    SRate,
    /// `theorem2.simulation`: Theorem 2 on the file's scenario.
    Simulation,
    /// `formation.sanity`: Distinct starts and the safety radius.
    Sanity,
    /// `model.structure`: (29): the structure of the body model.
    ModelStructure,
    /// `projection.a`: Section 5 (a): Θ̂ stays in its projection set.
    ProjectionA,
    /// `projection.b`: Section 5 (b): proj is Lipschitz.
    ProjectionB,
    /// `projection.c`: Section 5 (c): |proj(π, µ̂)| ≤ |π|.
    ProjectionC,
    /// `projection.d`: Section 5 (d): proj moves towards the true parameter.
    ProjectionD,
    /// `eq36.v2_decrease`: (36): the decrease of V₂.
    V2Decrease,
    /// `eq37.printed`: (37) as printed (origin `paper`).
    Eq37Printed,
    /// `eq37.intended`: (37)–(38) as intended (origin `paper`).
    Eq37Intended,
    /// `cert.bounds`: Section 8 B: error bounds along the run.
    Bounds,
    /// `cert.input_bounds`: Section 8 B: bounds on the inputs v, ω.
    InputBounds,
    /// `cert.gains`: Section 8 G: gains meeting the limits.
    Gains,
    /// `cert.local_rate`: Section 8 U: local rate and ultimate bound.
    LocalRate,
    /// `cert.sampled`: Section 10 S: the sampled-data loop's certified contraction.
    Sampled,
    /// `safety.formation_safe`: Section 11: the desired formation's look-ahead points
    /// keep every barrier positive.
    SafetyFormation,
    /// `safety.feasible`: Section 11 fact 1: the filter's QP is feasible on the safe set.
    SafetyFeasible,
    /// `safety.invariance`: Section 11 facts 2–3: the safe set is forward invariant.
    SafetyInvariance,
    /// `safety.convergence`: Section 11: the filtered runs reach the formation.
    SafetyConvergence,
}

impl ClaimId {
    /// Every claim, in the fixed (report) order of [`CLAIMS`].
    pub const ALL: [ClaimId; 23] = [
        ClaimId::Regular,
        ClaimId::GainCondition,
        ClaimId::Lyapunov,
        ClaimId::SRate,
        ClaimId::Simulation,
        ClaimId::Sanity,
        ClaimId::ModelStructure,
        ClaimId::ProjectionA,
        ClaimId::ProjectionB,
        ClaimId::ProjectionC,
        ClaimId::ProjectionD,
        ClaimId::V2Decrease,
        ClaimId::Eq37Printed,
        ClaimId::Eq37Intended,
        ClaimId::Bounds,
        ClaimId::InputBounds,
        ClaimId::Gains,
        ClaimId::LocalRate,
        ClaimId::Sampled,
        ClaimId::SafetyFormation,
        ClaimId::SafetyFeasible,
        ClaimId::SafetyInvariance,
        ClaimId::SafetyConvergence,
    ];

    /// The fixed id string.
    pub const fn as_str(self) -> &'static str {
        match self {
            ClaimId::Regular => "assumption1.regular",
            ClaimId::GainCondition => "eq21.gain_condition",
            ClaimId::Lyapunov => "eq19.lyapunov",
            ClaimId::SRate => "eq22.s_rate",
            ClaimId::Simulation => "theorem2.simulation",
            ClaimId::Sanity => "formation.sanity",
            ClaimId::ModelStructure => "model.structure",
            ClaimId::ProjectionA => "projection.a",
            ClaimId::ProjectionB => "projection.b",
            ClaimId::ProjectionC => "projection.c",
            ClaimId::ProjectionD => "projection.d",
            ClaimId::V2Decrease => "eq36.v2_decrease",
            ClaimId::Eq37Printed => "eq37.printed",
            ClaimId::Eq37Intended => "eq37.intended",
            ClaimId::Bounds => "cert.bounds",
            ClaimId::InputBounds => "cert.input_bounds",
            ClaimId::Gains => "cert.gains",
            ClaimId::LocalRate => "cert.local_rate",
            ClaimId::Sampled => "cert.sampled",
            ClaimId::SafetyFormation => "safety.formation_safe",
            ClaimId::SafetyFeasible => "safety.feasible",
            ClaimId::SafetyInvariance => "safety.invariance",
            ClaimId::SafetyConvergence => "safety.convergence",
        }
    }

    /// The claim's fixed description in [`CLAIMS`].
    pub fn info(self) -> &'static ClaimInfo {
        &CLAIMS[self as usize]
    }
}

impl fmt::Display for ClaimId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no claim.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownClaimId(pub String);

impl fmt::Display for UnknownClaimId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown claim `{}`; valid ids: {}", self.0, claim_ids().join(", "))
    }
}

impl std::error::Error for UnknownClaimId {}

impl FromStr for ClaimId {
    type Err = UnknownClaimId;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ClaimId::ALL.into_iter().find(|c| c.as_str() == s).ok_or_else(|| UnknownClaimId(s.to_string()))
    }
}

impl Serialize for ClaimId {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for ClaimId {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// One claim's fixed description.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClaimInfo {
    /// Fixed id (`claim.as_str()`).
    pub id: &'static str,
    /// The id as a [`ClaimId`].
    pub claim: ClaimId,
    /// One-line statement.
    pub statement: &'static str,
    /// Equation or assumption number in docs/theory.md.
    pub equation: &'static str,
    /// `toolkit` (counts in the report's verdict) or `paper` (quoted, never counts).
    pub origin: Origin,
    /// Only for a dynamic controller (else `not_applicable`, "kinematic controller").
    pub dynamic_only: bool,
    /// The premises: ids of the claims this one rests on, for every controller. A claim
    /// is at most as strong as its weakest premise ([`premises`] adds the dynamic ones).
    pub depends_on: &'static [ClaimId],
}

/// Regular paths: the closed loop (θ_d of (3)) is defined only where `|ξᵢ'| > 0`.
const REGULAR: &[ClaimId] = &[ClaimId::Regular];
/// Regular paths and forward motion: (21) with inf ω₀ > 0 keeps every sᵢ moving
/// forward, so it stays inside s_range for t ≤ T* and the path bounds apply.
const FORWARD: &[ClaimId] = &[ClaimId::Regular, ClaimId::GainCondition];

const fn toolkit(
    claim: ClaimId,
    statement: &'static str,
    equation: &'static str,
    depends_on: &'static [ClaimId],
) -> ClaimInfo {
    let id = claim.as_str();
    ClaimInfo { id, claim, statement, equation, origin: Origin::Toolkit, dynamic_only: false, depends_on }
}

const fn dynamic(
    claim: ClaimId,
    statement: &'static str,
    equation: &'static str,
    origin: Origin,
) -> ClaimInfo {
    let id = claim.as_str();
    ClaimInfo { id, claim, statement, equation, origin, dynamic_only: true, depends_on: &[] }
}

/// The premises of `info` for a kinematic (`dynamic = false`) or dynamic file: its
/// [`ClaimInfo::depends_on`], and for a dynamic controller also `projection.a` for the
/// certificates, whose level c₂ = V₂(t₀) bounds Θ̃ only while Θ̂ stays in its
/// projection box. The identities (19) and (36), proved once for every file in
/// docs/theory.md and guarded by the implementation's tests, are never premises.
pub fn premises(info: &ClaimInfo, dynamic: bool) -> Vec<&'static str> {
    premises_of(info.claim, dynamic).into_iter().map(ClaimId::as_str).collect()
}

/// [`premises`] as [`ClaimId`]s.
pub fn premises_of(claim: ClaimId, dynamic: bool) -> Vec<ClaimId> {
    let info = claim.info();
    let mut out = info.depends_on.to_vec();
    if dynamic && info.id.starts_with("cert.") {
        out.push(ClaimId::ProjectionA);
    }
    out
}

/// The claims, in report order: the kinematic ones of issue 3, then the dynamic
/// ones of issue 4 (model, projection, Lyapunov decrease, the paper's (37)), then the
/// certificates of issue 8 (docs/theory.md section 8).
pub const CLAIMS: [ClaimInfo; 23] = [
    toolkit(
        ClaimId::Regular,
        "Assumption 1 (4): every path is regular, |ξᵢ'(s)|² ≥ ε₁ > 0 on s_range",
        "(4)", &[]),
    toolkit(
        ClaimId::GainCondition,
        "(21): ε_ω < inf ω₀ (1 − κ1)(1 − κ3) on [0, t_end], with 0 ≤ κ1, κ3 < 1, κ2 ≥ 0",
        "(21)", &[]),
    toolkit(
        ClaimId::Lyapunov,
        "(19): V̇ = −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ) ≤ 0 along the closed loop (dynamic: + Σ(x_e ν_ev + θ_e ν_eω))",
        "(19)",
        &[],
    ),
    toolkit(ClaimId::SRate, "(22): ṡᵢ ≥ ε₂ > 0 at every state", "(22)", &[ClaimId::GainCondition]),
    toolkit(
        ClaimId::Simulation,
        "Theorem 2 on the file's scenario: V (dynamic: V₂) non-increasing, ṡᵢ ≥ ε₂ along the run",
        "Theorem 2", FORWARD),
    toolkit(
        ClaimId::Sanity,
        "Sanity: distinct start positions; desired positions at equal s ≥ safety_radius apart",
        "section 1", &[]),
    dynamic(
        ClaimId::ModelStructure,
        "(29): M̄ symmetric positive definite, C̄(ω) skew-symmetric, D̄ positive semidefinite, B̄ invertible",
        "(29)",
        Origin::Toolkit,
    ),
    dynamic(
        ClaimId::ProjectionA,
        "Projection (a): with dΘ̂/dt = Γ proj(π, Θ̂), every |Θ̂ⱼ − cⱼ| stays ≤ µ_Mⱼ + kⱼ",
        "section 5 (a)",
        Origin::Toolkit,
    ),
    dynamic(
        ClaimId::ProjectionB,
        "Projection (b): proj is Lipschitz on |e| ≤ µ_M + k, |π| ≤ P with constant 1 + 2P(µ_M + k)/(k² + 2kµ_M)",
        "section 5 (b)",
        Origin::Toolkit,
    ),
    dynamic(
        ClaimId::ProjectionC,
        "Projection (c): |proj(π, µ̂)| ≤ |π| on |e| ≤ µ_M + k",
        "section 5 (c)",
        Origin::Toolkit,
    ),
    dynamic(
        ClaimId::ProjectionD,
        "Projection (d): (µ − µ̂) proj(π, µ̂) ≥ (µ − µ̂) π for every true µ with |µ − c| ≤ µ_M",
        "section 5 (d)",
        Origin::Toolkit,
    ),
    dynamic(
        ClaimId::V2Decrease,
        "(36): V̇₂ ≤ −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ + ν_eᵀ(D̄ + K1)ν_e) along the dynamic closed loop",
        "(36)",
        Origin::Toolkit,
    ),
    dynamic(ClaimId::Eq37Printed, "(37) as printed: V̇₂ ≤ δV₂ + ρ", "(37)", Origin::Paper),
    // eq37.intended follows; the certificates after it.
    dynamic(
        ClaimId::Eq37Intended,
        "(37)–(38) as intended: V̇₂ ≤ −δV₂ + ρ, hence V₂(t) ≤ V₂(0)e^{−δt} + ρ/δ (1 − e^{−δt})",
        "(37)–(38)",
        Origin::Paper,
    ),
    toolkit(
        ClaimId::Bounds,
        "B: V (dynamic: V₂) never increases, so per robot |x_e|, |y_e| ≤ sqrt(2c), |θ_e| ≤ min(π, sqrt(2c)), |sᵢ − s₀| ≤ sqrt(2c/γᵢ) (dynamic: ν_eᵀM̄ν_e ≤ 2c₂, Θ̂ in its widened projection box) while every sᵢ surely stays in s_range (where the paths are regular; the horizon is stated), c the largest V(t₀) of every declared start",
        "section 8 (B)",
        REGULAR,
    ),
    toolkit(
        ClaimId::InputBounds,
        "B (inputs): every sᵢ moves forward and stays in s_range for t ≤ T*, so with the path bounds over s_range |vᵢ| ≤ k1 sqrt(2c) + V̄ᵢW̄ (12) and |ωᵢ| ≤ max(k2|θ_e| + V̄ᵢW̄|y_e|) + Ω̄ᵢW̄ (18) for t ≤ T* (dynamic: |α| + |ν_e|)",
        "section 8 (B)",
        FORWARD,
    ),
    toolkit(
        ClaimId::Gains,
        "G: the file's gains satisfy (21) with margin and keep |vᵢ| ≤ v_max, |ωᵢ| ≤ ω_max for t ≤ T* (with the feasible gain set); dynamic: K1 keeps every wheel torque |τ| ≤ tau_max (LP over diag(K1), k1, k2, ε_ω fixed)",
        "section 8 (G)",
        FORWARD,
    ),
    toolkit(
        ClaimId::LocalRate,
        "U (local, linearisation): the per-robot error dynamics near the formation decay at a certified rate α > 0, with an ultimate bound per unit actuation error",
        "section 8 (U)", FORWARD),
    toolkit(
        ClaimId::Sampled,
        "S (local, linearisation, sampled): with the file's sample period T and delay D, inputs computed from the state measured at t_k − D and held (v, ω and ṡᵢ), one P contracts the linearised sampled loop by ρ < 1 per sample for every transition the p-box allows (p held within a sample), so it is exponentially stable at rate α_S = −ln ρ / T; dynamic files: torques and ṡᵢ held, ν_e in the state, estimates held at Θ̂ = Θ, stated for the file's `model` (the `true_within` box is the evidence block `robust`)",
        "section 10 (S)", FORWARD),
    toolkit(
        ClaimId::SafetyFormation,
        "Safety: the desired formation's look-ahead points ξ̃ᵢ = ξᵢ + λξᵢ'/|ξᵢ'| keep every barrier positive on s_range: |ξ̃ᵢ − ξ̃ⱼ| > R = r + 2λ for every pair at equal s, and the margins of every circle and wall",
        "section 11", REGULAR),
    toolkit(
        ClaimId::SafetyFeasible,
        "Safety, fact 1: on the safe set (every h ≥ ε/g) the filter's QP is feasible at every state, since u = 0 meets every barrier condition and every limit (sampled: without measurement noise)",
        "section 11 (fact 1)", &[]),
    toolkit(
        ClaimId::SafetyInvariance,
        "Safety, facts 2–3: for the exact filter the safe set is forward invariant from this file's starts (starts checked in interval arithmetic; sampled: h ≥ 0 at all times under the held inputs, with limits and no noise); the run's re-checks, fallbacks and distances are evidence",
        "section 11 (facts 2, 3)", &[ClaimId::SafetyFeasible]),
    toolkit(
        ClaimId::SafetyConvergence,
        "Safety (simulation): the filtered runs from the file's start and from random starts in the start boxes (those outside the safe set rejected) reach |x_e|, |y_e|, |θ_e|, |sᵢ − s₀| ≤ converged by t_end, without deadlock",
        "section 11", &[ClaimId::Regular, ClaimId::GainCondition, ClaimId::SafetyFormation]),
];

/// The claims that describe the unfiltered law (docs/theory.md section 11, fact 6):
/// on a filtered file each says so.
const UNFILTERED_LAW: [ClaimId; 7] = [
    ClaimId::Lyapunov,
    ClaimId::SRate,
    ClaimId::Bounds,
    ClaimId::InputBounds,
    ClaimId::Gains,
    ClaimId::LocalRate,
    ClaimId::Sampled,
];

// The table, ALL and the discriminants agree, and every premise precedes its claim
// (checked at compile time).
const _: () = {
    let mut k = 0;
    while k < CLAIMS.len() {
        assert!(CLAIMS[k].claim as usize == k && ClaimId::ALL[k] as usize == k);
        let mut j = 0;
        while j < CLAIMS[k].depends_on.len() {
            assert!((CLAIMS[k].depends_on[j] as usize) < k);
            j += 1;
        }
        k += 1;
    }
};

/// The ids of [`CLAIMS`], in order.
pub fn claim_ids() -> Vec<&'static str> {
    CLAIMS.iter().map(|c| c.id).collect()
}

/// A claim of the dynamic controller only: `run` on the dynamic data, or
/// `not_applicable` ("kinematic controller") without.
fn dynamic_only(data: Option<&DynData<'_>>, run: impl FnOnce(&DynData<'_>) -> Outcome) -> Outcome {
    match data {
        Some(d) => run(d),
        None => {
            let mut out = Outcome::new(Status::NotApplicable, serde_json::json!({}));
            out.summary = "kinematic controller".into();
            out.reason = Some("kinematic controller".into());
            out
        }
    }
}

/// The outcome of `claim`: the one dispatch from ids to implementations.
fn outcome(cx: &Context<'_>, claim: ClaimId, data: Option<&DynData<'_>>) -> Outcome {
    let id = claim.as_str();
    match claim {
        ClaimId::Regular => regular::run(cx),
        ClaimId::GainCondition => gain_condition::run(cx),
        ClaimId::Lyapunov => match data {
            Some(d) => lyapunov::run_dynamic(cx, d, id),
            None => lyapunov::run(cx, id),
        },
        ClaimId::SRate => s_rate::run(cx, id),
        ClaimId::Simulation if cx.problem.safety.is_some() => {
            let mut out = Outcome::new(Status::NotApplicable, serde_json::json!({}));
            out.summary = "the loop is filtered".into();
            out.reason = Some(
                "the file's loop runs through the safety filter, under which V may increase while a barrier is active (docs/theory.md section 11, fact 6); see safety.convergence"
                    .into(),
            );
            out
        }
        ClaimId::Simulation => simulation::run(cx),
        ClaimId::Sanity => sanity::run(cx),
        ClaimId::ModelStructure => dynamic_only(data, |d| model::run(cx, d)),
        ClaimId::ProjectionA => dynamic_only(data, |d| projection::a::run(cx, d)),
        ClaimId::ProjectionB => dynamic_only(data, |d| projection::b::run(cx, d, id)),
        ClaimId::ProjectionC => dynamic_only(data, |d| projection::c::run(cx, d, id)),
        ClaimId::ProjectionD => dynamic_only(data, |d| projection::d::run(cx, d, id)),
        ClaimId::V2Decrease => dynamic_only(data, |d| v2_decrease::run(cx, d, id)),
        ClaimId::Eq37Printed => dynamic_only(data, |d| eq37::printed::run(cx, d)),
        ClaimId::Eq37Intended => dynamic_only(data, |d| eq37::intended::run(cx, d, id)),
        ClaimId::Bounds => bounds::run(cx, cx.common()),
        ClaimId::InputBounds => input_bounds::run(cx, cx.common()),
        ClaimId::Gains => gains::run(cx, cx.common()),
        ClaimId::LocalRate => local_rate::run(cx, cx.common()),
        ClaimId::Sampled => sampled::run(cx, cx.common()),
        ClaimId::SafetyFormation => safety::formation_safe(cx),
        ClaimId::SafetyFeasible => safety::feasible(cx),
        ClaimId::SafetyInvariance => safety::invariance(cx),
        ClaimId::SafetyConvergence => safety::convergence(cx),
    }
}

/// The claims that take longest where they apply, which `verify` starts first so that
/// the others fill the threads beside them; the rest start in report order.
pub(crate) const LONGEST_FIRST: [ClaimId; 10] = [
    ClaimId::Sampled,
    ClaimId::SafetyConvergence,
    ClaimId::Eq37Intended,
    ClaimId::LocalRate,
    ClaimId::Regular,
    ClaimId::Bounds,
    ClaimId::Sanity,
    ClaimId::V2Decrease,
    ClaimId::Lyapunov,
    ClaimId::Simulation,
];

/// Runs claim `info` and times it.
pub(crate) fn run_claim(cx: &Context<'_>, info: &ClaimInfo) -> ClaimResult {
    let start = Instant::now();
    let data = DynData::of(cx);
    let mut out = outcome(cx, info.claim, data.as_ref());
    // A loop the caller's flag cut short never counts as proved or held (the run
    // then reports nothing at all: `VerifyError::Cancelled`).
    if cx.cancelled() {
        out = Outcome::stopped();
    }
    if cx.problem.safety.is_some()
        && UNFILTERED_LAW.contains(&info.claim)
        && out.status != Status::NotApplicable
    {
        out.warnings.push(
            "describes the unfiltered law: the file's safety filter changes the commands while a barrier is active (docs/theory.md section 11, fact 6)"
                .into(),
        );
    }
    let mut evidence = out.evidence;
    if !evidence.is_object() {
        evidence = serde_json::json!({ "value": evidence });
    }
    ClaimResult {
        id: info.id.into(),
        statement: info.statement.into(),
        equation: info.equation.into(),
        origin: info.origin,
        depends_on: Vec::new(),
        status: out.status,
        summary: out.summary,
        reason: out.reason,
        warnings: out.warnings,
        evidence,
        counterexample: out.counterexample,
        numerical_failure: out.numerical_failure,
        elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip() {
        for (k, claim) in ClaimId::ALL.into_iter().enumerate() {
            assert_eq!(CLAIMS[k].id, claim.as_str());
            assert_eq!(claim.as_str().parse::<ClaimId>(), Ok(claim));
            assert_eq!(serde_json::to_value(claim).unwrap(), serde_json::json!(claim.as_str()));
            assert_eq!(serde_json::from_value::<ClaimId>(serde_json::json!(claim.as_str())).unwrap(), claim);
        }
        assert_eq!(claim_ids().len(), ClaimId::ALL.len());
        assert!("eq99.nothing".parse::<ClaimId>().is_err());
    }

    #[test]
    fn every_premise_precedes_its_claim() {
        for (k, info) in CLAIMS.iter().enumerate() {
            for dynamic in [false, true] {
                for p in premises(info, dynamic) {
                    let at =
                        CLAIMS.iter().position(|c| c.id == p).unwrap_or_else(|| panic!("{p} is no claim"));
                    assert!(at < k, "{} depends on {p}, which comes after it", info.id);
                }
            }
        }
    }
}
