//! The report of `formation verify`: one result per claim, serialised as JSON by
//! the schema in `verify/schema/report.schema.json`, or rendered for people.

use serde::Serialize;
use serde_json::Value;

/// Version of the report's JSON layout (`schema_version` in the output).
pub const SCHEMA_VERSION: u32 = 2;

/// Where a claim comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Origin {
    /// Guaranteed by this toolkit: a failure fails the [`Report::verdict`].
    Toolkit,
    /// Quoted from the paper as printed: reported, never fails the verdict.
    Paper,
}

/// The outcome of one claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Status {
    /// Rigorous: interval arithmetic or algebra that cannot miss a case.
    Proved,
    /// Sampled: every case tried satisfied it.
    Held,
    /// A counterexample was found.
    Refuted,
    /// Neither proved nor refuted (the reason says why).
    Inconclusive,
    /// Does not apply to this file (the reason says why).
    NotApplicable,
}

impl Status {
    /// The lower-case name used in JSON and in the human output.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Proved => "proved",
            Status::Held => "held",
            Status::Refuted => "refuted",
            Status::Inconclusive => "inconclusive",
            Status::NotApplicable => "not_applicable",
        }
    }
}

/// The result of one claim.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClaimResult {
    /// Fixed id, e.g. `eq19.lyapunov`.
    pub id: String,
    /// One-line statement with its equation number.
    pub statement: String,
    /// The equation or assumption number of docs/theory.md, e.g. `(19)`.
    pub equation: String,
    /// `toolkit` or `paper`.
    pub origin: Origin,
    /// The premises: ids of the claims this one rests on (possibly none). Its status is
    /// at most as strong as the weakest of theirs (proved > held > inconclusive).
    pub depends_on: Vec<String>,
    /// The outcome.
    pub status: Status,
    /// The key number, in one line (e.g. `ε₁ ≥ 0.0100 (r1)`).
    pub summary: String,
    /// Why the claim is refuted, inconclusive or not applicable; `None` otherwise.
    pub reason: Option<String>,
    /// Things the user should know even when the claim holds.
    pub warnings: Vec<String>,
    /// Bounds found, cases tried, seed, worst case seen (an object).
    pub evidence: Value,
    /// A counterexample the user can paste back, or `None`.
    pub counterexample: Option<Value>,
    /// A numerical failure during the check ([`Verdict::NumericalFailure`]), or `None`.
    pub numerical_failure: Option<String>,
    /// Wall time of this claim (ms); the only non-deterministic field besides the report's.
    pub elapsed_ms: f64,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// Always `formation verify`.
    pub tool: String,
    /// Version of the toolkit.
    pub tool_version: String,
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The file verified, as the user named it.
    pub file: String,
    /// The formation's name.
    pub formation: String,
    /// Seed of the sampled claims.
    pub seed: u64,
    /// Cases per sampled claim.
    pub samples: u64,
    /// Parameter range of the path bounds.
    pub s_range: [f64; 2],
    /// Time range `[0, t_end]` of (21) and of the sampled states.
    pub t_range: [f64; 2],
    /// Warnings about the input as a whole (e.g. an unknown tolerance name).
    pub warnings: Vec<String>,
    /// The claims, in the fixed order.
    pub claims: Vec<ClaimResult>,
    /// Wall time of the whole run (ms).
    pub elapsed_ms: f64,
}

/// What a [`Report`] says as a whole ([`Report::verdict`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Verdict {
    /// Every `toolkit` claim that applies is proved or held, and no claim met a
    /// numerical failure.
    Passed,
    /// A `toolkit` claim is refuted or inconclusive.
    Failed,
    /// A claim met a numerical failure.
    NumericalFailure,
}

impl Report {
    /// The report as one answer for a CI: [`Verdict::NumericalFailure`] if any claim
    /// met a numerical failure, else [`Verdict::Failed`] if any `toolkit` claim is
    /// refuted or inconclusive, else [`Verdict::Passed`]. `paper` claims never count.
    /// (The program turns the verdict into its exit status; the library decides none.)
    pub fn verdict(&self) -> Verdict {
        if self.numerical_failure().is_some() {
            Verdict::NumericalFailure
        } else if self.failing_claims().next().is_some() {
            Verdict::Failed
        } else {
            Verdict::Passed
        }
    }

    /// Did the report pass ([`Verdict::Passed`])?
    pub fn passed(&self) -> bool {
        self.verdict() == Verdict::Passed
    }

    /// The `toolkit` claims that are refuted or inconclusive, in the fixed order.
    pub fn failing_claims(&self) -> impl Iterator<Item = &ClaimResult> {
        self.claims.iter().filter(|c| {
            c.origin == Origin::Toolkit && matches!(c.status, Status::Refuted | Status::Inconclusive)
        })
    }

    /// The first claim with a numerical failure, if any.
    pub fn numerical_failure(&self) -> Option<&ClaimResult> {
        self.claims.iter().find(|c| c.numerical_failure.is_some())
    }

    /// The report as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
