//! The claims of issues 3 and 4: fixed ids and statements, the shared context, and the
//! run of each claim into a [`ClaimResult`].

use std::collections::BTreeMap;
use std::time::Instant;

use serde_json::Value;

use crate::dynamic::DynData;
use crate::gain::{Margin, Omega0Bounds};
use crate::problem::Problem;
use crate::report::{ClaimResult, Origin, Status};

/// One claim's fixed description.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClaimInfo {
    /// Fixed id.
    pub id: &'static str,
    /// One-line statement.
    pub statement: &'static str,
    /// Equation or assumption number in docs/theory.md.
    pub equation: &'static str,
    /// `toolkit` (decides the exit status) or `paper` (quoted, never does).
    pub origin: Origin,
    /// Only for a dynamic controller (else `not_applicable`, "kinematic controller").
    pub dynamic_only: bool,
    /// The premises: ids of the claims this one rests on, for every controller. A claim
    /// is at most as strong as its weakest premise ([`premises`] adds the dynamic ones).
    pub depends_on: &'static [&'static str],
}

/// Regular paths: the closed loop (θ_d of (3)) is defined only where `|ξᵢ'| > 0`.
const REGULAR: &[&str] = &["assumption1.regular"];
/// Regular paths and forward motion: (21) with inf ω₀ > 0 keeps every sᵢ moving
/// forward, so it stays inside s_range for t ≤ T* and the path bounds apply.
const FORWARD: &[&str] = &["assumption1.regular", "eq21.gain_condition"];

const fn toolkit(
    id: &'static str,
    statement: &'static str,
    equation: &'static str,
    depends_on: &'static [&'static str],
) -> ClaimInfo {
    ClaimInfo { id, statement, equation, origin: Origin::Toolkit, dynamic_only: false, depends_on }
}

const fn dynamic(
    id: &'static str,
    statement: &'static str,
    equation: &'static str,
    origin: Origin,
) -> ClaimInfo {
    ClaimInfo { id, statement, equation, origin, dynamic_only: true, depends_on: &[] }
}

/// The premises of `info` for a kinematic (`dynamic = false`) or dynamic file: its
/// [`ClaimInfo::depends_on`], and for a dynamic controller also `projection.a` for the
/// certificates, whose level c₂ = V₂(t₀) bounds Θ̃ only while Θ̂ stays in its
/// projection box. The identities (19) and (36), proved once for every file in
/// docs/theory.md and guarded by the implementation's tests, are never premises.
pub fn premises(info: &ClaimInfo, dynamic: bool) -> Vec<&'static str> {
    let mut out = info.depends_on.to_vec();
    if dynamic && info.id.starts_with("cert.") {
        out.push("projection.a");
    }
    out
}

/// The claims, in report order: the kinematic ones of issue 3, then the dynamic
/// ones of issue 4 (model, projection, Lyapunov decrease, the paper's (37)), then the
/// certificates of issue 8 (docs/theory.md section 8).
pub const CLAIMS: [ClaimInfo; 18] = [
    toolkit(
        "assumption1.regular",
        "Assumption 1 (4): every path is regular, |ξᵢ'(s)|² ≥ ε₁ > 0 on s_range",
        "(4)", &[]),
    toolkit(
        "eq21.gain_condition",
        "(21): ε_ω < inf ω₀ (1 − κ1)(1 − κ3) on [0, t_end], with 0 ≤ κ1, κ3 < 1, κ2 ≥ 0",
        "(21)", &[]),
    toolkit(
        "eq19.lyapunov",
        "(19): V̇ = −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ) ≤ 0 along the closed loop (dynamic: + Σ(x_e ν_ev + θ_e ν_eω))",
        "(19)",
        &[],
    ),
    toolkit("eq22.s_rate", "(22): ṡᵢ ≥ ε₂ > 0 at every state", "(22)", &["eq21.gain_condition"]),
    toolkit(
        "theorem2.simulation",
        "Theorem 2 on the file's scenario: V (dynamic: V₂) non-increasing, ṡᵢ ≥ ε₂ along the run",
        "Theorem 2", FORWARD),
    toolkit(
        "formation.sanity",
        "Sanity: distinct start positions; desired positions at equal s ≥ safety_radius apart",
        "section 1", &[]),
    dynamic(
        "model.structure",
        "(29): M̄ symmetric positive definite, C̄(ω) skew-symmetric, D̄ positive semidefinite, B̄ invertible",
        "(29)",
        Origin::Toolkit,
    ),
    dynamic(
        "projection.a",
        "Projection (a): with dΘ̂/dt = Γ proj(π, Θ̂), every |Θ̂ⱼ − cⱼ| stays ≤ µ_Mⱼ + kⱼ",
        "section 5 (a)",
        Origin::Toolkit,
    ),
    dynamic(
        "projection.b",
        "Projection (b): proj is Lipschitz on |e| ≤ µ_M + k, |π| ≤ P with constant 1 + 2P(µ_M + k)/(k² + 2kµ_M)",
        "section 5 (b)",
        Origin::Toolkit,
    ),
    dynamic(
        "projection.c",
        "Projection (c): |proj(π, µ̂)| ≤ |π| on |e| ≤ µ_M + k",
        "section 5 (c)",
        Origin::Toolkit,
    ),
    dynamic(
        "projection.d",
        "Projection (d): (µ − µ̂) proj(π, µ̂) ≥ (µ − µ̂) π for every true µ with |µ − c| ≤ µ_M",
        "section 5 (d)",
        Origin::Toolkit,
    ),
    dynamic(
        "eq36.v2_decrease",
        "(36): V̇₂ ≤ −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ + ν_eᵀ(D̄ + K1)ν_e) along the dynamic closed loop",
        "(36)",
        Origin::Toolkit,
    ),
    dynamic("eq37.printed", "(37) as printed: V̇₂ ≤ δV₂ + ρ", "(37)", Origin::Paper),
    // eq37.intended follows; the certificates after it.
    dynamic(
        "eq37.intended",
        "(37)–(38) as intended: V̇₂ ≤ −δV₂ + ρ, hence V₂(t) ≤ V₂(0)e^{−δt} + ρ/δ (1 − e^{−δt})",
        "(37)–(38)",
        Origin::Paper,
    ),
    toolkit(
        "cert.bounds",
        "B: V (dynamic: V₂) never increases, so per robot |x_e|, |y_e| ≤ sqrt(2c), |θ_e| ≤ min(π, sqrt(2c)), |sᵢ − s₀| ≤ sqrt(2c/γᵢ) (dynamic: ν_eᵀM̄ν_e ≤ 2c₂, Θ̂ in its widened projection box) while every sᵢ surely stays in s_range (where the paths are regular; the horizon is stated), c the largest V(t₀) of every declared start",
        "section 8 (B)",
        REGULAR,
    ),
    toolkit(
        "cert.input_bounds",
        "B (inputs): every sᵢ moves forward and stays in s_range for t ≤ T*, so with the path bounds over s_range |vᵢ| ≤ k1 sqrt(2c) + V̄ᵢW̄ (12) and |ωᵢ| ≤ max(k2|θ_e| + V̄ᵢW̄|y_e|) + Ω̄ᵢW̄ (18) for t ≤ T* (dynamic: |α| + |ν_e|)",
        "section 8 (B)",
        FORWARD,
    ),
    toolkit(
        "cert.gains",
        "G: the file's gains satisfy (21) with margin and keep |vᵢ| ≤ v_max, |ωᵢ| ≤ ω_max for t ≤ T* (with the feasible gain set); dynamic: K1 keeps every wheel torque |τ| ≤ tau_max (LP over diag(K1), k1, k2, ε_ω fixed)",
        "section 8 (G)",
        FORWARD,
    ),
    toolkit(
        "cert.local_rate",
        "U (local, linearisation): the per-robot error dynamics near the formation decay at a certified rate α > 0, with an ultimate bound per unit actuation error",
        "section 8 (U)", FORWARD),
];

/// The ids of [`CLAIMS`], in order.
pub fn claim_ids() -> Vec<&'static str> {
    CLAIMS.iter().map(|c| c.id).collect()
}

/// Named tolerances, settable in the file's `verify { ... }` block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// `lyapunov`: relative tolerance of the identity (19); default 1e-10.
    pub lyapunov: f64,
    /// `regularity`: the absolute floor of Assumption 1 (4), in the squared units of
    /// ξ' (default 1e-12): `assumption1.regular` is proved when the certified
    /// `min |ξ'|²` exceeds it, and refuted only at a point where the path is smooth
    /// and the enclosure of `|ξ'|²` is at most it. (It was relative, τ = this ·
    /// max |ξ'|², which refuted regular paths whose |ξ'|² spans many decades.)
    pub regularity: f64,
    /// `coincidence`: start positions closer than this (m) coincide; default 1e-9.
    pub coincidence: f64,
    /// `s_rate`: relative slack of `ṡᵢ ≥ ε₂` (22); default 1e-12.
    pub s_rate: f64,
    /// `v_increase`: allowed increase of V between samples, in units of the
    /// integrator's own error scale; default 100.
    pub v_increase: f64,
    /// `converged`: errors above this at t_end are a warning of claim 5; default 1e-2.
    pub converged: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            lyapunov: 1e-10,
            regularity: 1e-12,
            coincidence: 1e-9,
            s_rate: 1e-12,
            v_increase: 100.0,
            converged: 1e-2,
        }
    }
}

impl Tolerances {
    /// The names accepted in `verify { ... }`.
    pub const NAMES: [&'static str; 6] =
        ["lyapunov", "regularity", "coincidence", "s_rate", "v_increase", "converged"];

    /// The defaults overridden by `named`; unknown names and invalid values give a warning each.
    pub fn from_named(named: &BTreeMap<String, f64>) -> (Self, Vec<String>) {
        let mut t = Tolerances::default();
        let mut warnings = Vec::new();
        for (name, &v) in named {
            let slot = match name.as_str() {
                "lyapunov" => &mut t.lyapunov,
                "regularity" => &mut t.regularity,
                "coincidence" => &mut t.coincidence,
                "s_rate" => &mut t.s_rate,
                "v_increase" => &mut t.v_increase,
                "converged" => &mut t.converged,
                _ => {
                    warnings.push(format!(
                        "unknown tolerance `{name}` ignored (known: {})",
                        Tolerances::NAMES.join(", ")
                    ));
                    continue;
                }
            };
            if v.is_finite() && v >= 0.0 {
                *slot = v;
            } else {
                warnings.push(format!("tolerance `{name}` = {v} ignored: it must be finite and ≥ 0"));
            }
        }
        (t, warnings)
    }
}

/// What every claim reads.
#[derive(Debug)]
pub(crate) struct Context<'a> {
    pub problem: &'a Problem,
    pub seed: u64,
    pub samples: u64,
    pub s_range: (f64, f64),
    pub t_range: (f64, f64),
    pub tol: Tolerances,
    pub omega0: Omega0Bounds,
    pub margin: Margin,
    /// The certificates' common inputs, computed on first use.
    pub cert: std::sync::OnceLock<crate::certificates::Common>,
}

impl Context<'_> {
    /// The certificates' common inputs (section 8), computed once.
    pub(crate) fn common(&self) -> &crate::certificates::Common {
        self.cert.get_or_init(|| crate::certificates::Common::of(self))
    }
}

/// A claim's outcome before its fixed description is attached.
#[derive(Clone, Debug)]
pub(crate) struct Outcome {
    pub status: Status,
    pub summary: String,
    pub reason: Option<String>,
    pub warnings: Vec<String>,
    pub evidence: Value,
    pub counterexample: Option<Value>,
    pub numerical_failure: Option<String>,
}

impl Outcome {
    pub(crate) fn new(status: Status, evidence: Value) -> Self {
        Outcome {
            status,
            summary: String::new(),
            reason: None,
            warnings: Vec::new(),
            evidence,
            counterexample: None,
            numerical_failure: None,
        }
    }
}

/// Runs claim `info` and times it.
pub(crate) fn run_claim(cx: &Context<'_>, info: &ClaimInfo) -> ClaimResult {
    let start = Instant::now();
    let data = DynData::of(cx);
    let out = match (info.id, &data) {
        (_, None) if info.dynamic_only => {
            let mut out = Outcome::new(Status::NotApplicable, serde_json::json!({}));
            out.summary = "kinematic controller".into();
            out.reason = Some("kinematic controller".into());
            out
        }
        ("assumption1.regular", _) => crate::regularity::run(cx),
        ("eq21.gain_condition", _) => crate::gain::run(cx),
        ("eq19.lyapunov", Some(d)) => crate::dynamic::run_lyapunov(cx, d, info.id),
        ("eq19.lyapunov", None) => crate::sampled::run_lyapunov(cx, info.id),
        ("eq22.s_rate", _) => crate::sampled::run_rate(cx, info.id),
        ("theorem2.simulation", _) => crate::simulation::run(cx),
        ("formation.sanity", _) => crate::sanity::run(cx),
        ("model.structure", Some(d)) => crate::model::run(cx, d),
        ("projection.a", Some(d)) => crate::projection_claims::run_a(cx, d),
        ("projection.b", Some(d)) => crate::projection_claims::run_b(cx, d, info.id),
        ("projection.c", Some(d)) => crate::projection_claims::run_c(cx, d, info.id),
        ("projection.d", Some(d)) => crate::projection_claims::run_d(cx, d, info.id),
        ("eq36.v2_decrease", Some(d)) => crate::dynamic::run_v2_decrease(cx, d, info.id),
        ("eq37.printed", Some(d)) => crate::eq37::run_printed(cx, d),
        ("eq37.intended", Some(d)) => crate::eq37::run_intended(cx, d, info.id),
        ("cert.bounds", _) => crate::certificates::bounds::run(cx, cx.common()),
        ("cert.input_bounds", _) => crate::certificates::bounds::run_inputs(cx, cx.common()),
        ("cert.gains", _) => crate::certificates::gains::run(cx, cx.common()),
        ("cert.local_rate", _) => crate::certificates::local_rate::run(cx, cx.common()),
        (other, _) => unreachable!("claim id {other} has no implementation"),
    };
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

/// The strength order of [`Status`] for the premise rule: proved > held > the rest.
fn strength(status: Status) -> u8 {
    match status {
        Status::Proved => 2,
        Status::Held => 1,
        _ => 0,
    }
}

/// The premise rule: a claim is at most as strong as its weakest premise. A refuted or
/// inconclusive premise makes a proved or held claim `inconclusive` with reason
/// "premise <id> is <status>" (its own verdict is kept in the evidence as
/// `without_premises`); a held premise caps a proved claim at `held`. A refutation
/// rests on its own re-checked witness, not on the premises, so it stands. `done`
/// holds the results of the claims run before (premises come first in [`CLAIMS`]); a
/// premise that is not applicable (no such part in this file) weakens nothing.
pub(crate) fn apply_premises(result: &mut ClaimResult, done: &[ClaimResult]) {
    if matches!(result.status, Status::NotApplicable | Status::Refuted | Status::Inconclusive) {
        return;
    }
    let mut weakest: Option<&ClaimResult> = None;
    for id in &result.depends_on {
        let Some(p) = done.iter().find(|d| &d.id == id) else {
            // Every premise precedes its claim in CLAIMS; a missing one is a bug here.
            debug_assert!(false, "premise {id} of {} was not run first", result.id);
            continue;
        };
        if p.status == Status::NotApplicable {
            continue;
        }
        if weakest.is_none_or(|w| strength(p.status) < strength(w.status)) {
            weakest = Some(p);
        }
    }
    let Some(w) = weakest else { return };
    let (id, status) = (w.id.clone(), w.status);
    if strength(status) == 0 {
        let own = serde_json::json!({
            "status": result.status,
            "summary": result.summary,
            "reason": result.reason,
            "counterexample": result.counterexample,
        });
        if let Some(obj) = result.evidence.as_object_mut() {
            obj.insert("without_premises".into(), own);
        }
        result.status = Status::Inconclusive;
        result.reason = Some(format!("premise {id} is {}", status.as_str()));
        result.summary = format!("premise {id} is {}", status.as_str());
        result.counterexample = None;
    } else if strength(status) < strength(result.status) {
        result.status = status;
        result.warnings.push(format!("at most {}: premise {id} is {}", status.as_str(), status.as_str()));
    }
}

#[cfg(test)]
mod premise_tests {
    use super::*;

    fn result(id: &str, status: Status, depends_on: &[&str]) -> ClaimResult {
        ClaimResult {
            id: id.into(),
            statement: String::new(),
            equation: String::new(),
            origin: Origin::Toolkit,
            depends_on: depends_on.iter().map(|s| s.to_string()).collect(),
            status,
            summary: "own summary".into(),
            reason: None,
            warnings: Vec::new(),
            evidence: serde_json::json!({}),
            counterexample: Some(serde_json::json!({ "x": 1 })),
            numerical_failure: None,
            elapsed_ms: 0.0,
        }
    }

    #[test]
    fn the_weakest_premise_caps_the_claim() {
        use Status::*;
        // (premise statuses, own status) -> expected status.
        let cases = [
            (vec![Proved, Proved], Proved, Proved),
            (vec![Proved, Held], Proved, Held),
            (vec![Held, Proved], Held, Held),
            (vec![Proved, Inconclusive], Proved, Inconclusive),
            (vec![Refuted, Proved], Held, Inconclusive),
            // A refutation has its own witness; an inconclusive claim keeps its reason.
            (vec![Refuted], Refuted, Refuted),
            (vec![Inconclusive], Inconclusive, Inconclusive),
            (vec![NotApplicable, Proved], Proved, Proved),
            (vec![Refuted], NotApplicable, NotApplicable),
            (vec![Held], Inconclusive, Inconclusive),
        ];
        for (premises, own, want) in cases {
            let ids: Vec<String> = (0..premises.len()).map(|k| format!("p{k}")).collect();
            let done: Vec<ClaimResult> =
                premises.iter().zip(&ids).map(|(&s, id)| result(id, s, &[])).collect();
            let refs: Vec<&str> = ids.iter().map(String::as_str).collect();
            let mut r = result("c", own, &refs);
            apply_premises(&mut r, &done);
            assert_eq!(r.status, want, "premises {premises:?}, own {own:?}");
            if want == Inconclusive && own != Inconclusive {
                let weak = premises.iter().position(|&s| strength(s) == 0).unwrap();
                assert_eq!(
                    r.reason.as_deref(),
                    Some(format!("premise p{weak} is {}", premises[weak].as_str()).as_str())
                );
                assert_eq!(r.evidence["without_premises"]["status"], own.as_str());
                assert!(r.counterexample.is_none());
            }
        }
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
