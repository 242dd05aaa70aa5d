//! `formation simulate FILE --from REPORT.json --claim ID`: start the ideal loop at
//! the state of a claim's counterexample (poses, sᵢ, s₀ and, for dynamic files, ν
//! and Θ̂), at the counterexample's time, and say what the claim predicts along the
//! run and whether the run bears it out.

use std::path::Path;

use formation_core::closed_loop::{ClosedLoop, ROBOT_STATES};
use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::scenario::{Controller, RunOptions, RunResult, ScenarioSpec};
use formation_core::simulate::{Sample, SimulationError};
use formation_core::{Formation, Pose, RunControl, Scenario};
use serde_json::Value;
use thiserror::Error;

/// Why a counterexample cannot be replayed (all input errors, exit 2).
#[derive(Debug, Error)]
pub enum ReplayError {
    /// The report could not be read.
    #[error("cannot read the report `{path}`: {message}")]
    Read {
        /// The report.
        path: String,
        /// Why.
        message: String,
    },
    /// The report is not a `formation verify --json` report.
    #[error("`{path}` is not a `formation verify --json` report (no `claims` list)")]
    NotAReport {
        /// The report.
        path: String,
    },
    /// No claim of that id in the report.
    #[error("the report `{path}` has no claim `{claim}`; its claims: {known}")]
    UnknownClaim {
        /// The report.
        path: String,
        /// The id asked for.
        claim: String,
        /// The ids it has.
        known: String,
    },
    /// The claim has no counterexample.
    #[error("claim `{claim}` is {status} in `{path}` and has no counterexample to replay")]
    NoCounterexample {
        /// The report.
        path: String,
        /// The claim.
        claim: String,
        /// Its status.
        status: String,
    },
    /// The counterexample is not a state of the loop (e.g. a gain or a path parameter).
    #[error("the counterexample of `{claim}` is not a state of the closed loop (it holds {keys}): nothing to simulate from")]
    NotAState {
        /// The claim.
        claim: String,
        /// Its keys.
        keys: String,
    },
    /// The state does not fit the file.
    #[error(
        "the counterexample of `{claim}` does not fit `{file}`: {why} (is the report from another file?)"
    )]
    Mismatch {
        /// The claim.
        claim: String,
        /// The .formation file.
        file: String,
        /// What differs.
        why: String,
    },
}

/// What a claim predicts along a trajectory, and what the run showed.
#[derive(Clone, Debug)]
pub enum Prediction {
    /// V (or V₂) never increases: (19), (36).
    NonIncreasing {
        /// `V` or `V2`.
        what: &'static str,
        /// The claim's inequality, for the summary.
        law: &'static str,
    },
    /// ṡᵢ ≥ `bound` for every robot: (22).
    RateAtLeast {
        /// ε₂ (or 0 when (21) fails).
        bound: f64,
    },
    /// V₂(t) ≤ V₂(t₀)e^{−δτ} + ρ/δ (1 − e^{−δτ}), τ = t − t₀: (38).
    Bound38 {
        /// δ.
        delta: f64,
        /// ρ.
        rho: f64,
    },
    /// An identity at every state, not a sign: the run shows how `what` went.
    Identity {
        /// `V`.
        what: &'static str,
        /// The identity, for the summary.
        law: &'static str,
    },
    /// The claim says nothing about a trajectory: the run is only shown.
    Nothing,
}

/// A replay: the file set to the counterexample's state, and its prediction.
pub struct Replay {
    /// The file's scenario with the counterexample's state as its start (not
    /// validated again: the state may lie outside the start boxes or `s_range`).
    pub spec: ScenarioSpec,
    /// The claim id.
    pub claim: String,
    /// The report's path, as given.
    pub report: String,
    /// The counterexample's time: the run starts there.
    pub t0: f64,
    /// What the claim predicts along the run.
    pub prediction: Prediction,
    /// Things the user should know (e.g. ν and Θ̂ kept from the file).
    pub notes: Vec<String>,
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// Reads `report`, finds `claim`, and sets a copy of `scenario`'s start to its
/// counterexample.
pub fn prepare(report: &Path, claim: &str, file: &Path, scenario: &Scenario) -> Result<Replay, ReplayError> {
    let path = report.display().to_string();
    let text = std::fs::read_to_string(report)
        .map_err(|e| ReplayError::Read { path: path.clone(), message: e.to_string() })?;
    let doc: Value = serde_json::from_str(&text)
        .map_err(|e| ReplayError::Read { path: path.clone(), message: format!("not JSON: {e}") })?;
    let claims = doc["claims"].as_array().ok_or_else(|| ReplayError::NotAReport { path: path.clone() })?;
    let c = claims.iter().find(|c| c["id"] == claim).ok_or_else(|| ReplayError::UnknownClaim {
        path: path.clone(),
        claim: claim.into(),
        known: claims.iter().filter_map(|c| c["id"].as_str()).collect::<Vec<_>>().join(", "),
    })?;
    let status = c["status"].as_str().unwrap_or("?").to_string();
    let ce = match &c["counterexample"] {
        Value::Null => {
            return Err(ReplayError::NoCounterexample { path, claim: claim.into(), status });
        }
        v => v,
    };
    let mismatch =
        |why: String| ReplayError::Mismatch { claim: claim.into(), file: file.display().to_string(), why };
    let state: Option<Vec<f64>> = ce["state"].as_array().map(|a| a.iter().filter_map(num).collect());
    let (Some(state), Some(t0)) = (state, num(&ce["t"])) else {
        let keys = ce.as_object().map_or(String::new(), |m| m.keys().cloned().collect::<Vec<_>>().join(", "));
        return Err(ReplayError::NotAState { claim: claim.into(), keys });
    };
    let mut spec = scenario.spec().clone();
    let n = spec.formation.robots.len();
    let mut notes = Vec::new();
    if let Some(robots) = ce["robots"].as_array() {
        let theirs: Vec<&str> = robots.iter().filter_map(|r| r["robot"].as_str()).collect();
        let ours: Vec<&str> = spec.formation.robots.iter().map(|r| r.name.as_str()).collect();
        if theirs != ours {
            return Err(mismatch(format!("its robots are {theirs:?}, the file's {ours:?}")));
        }
    }
    let stride = if state.len() == ROBOT_STATES * n + 1 {
        ROBOT_STATES
    } else if state.len() == DYNAMIC_ROBOT_STATES * n + 1 {
        DYNAMIC_ROBOT_STATES
    } else {
        return Err(mismatch(format!("its state has {} values, not {} per robot and s₀", state.len(), n)));
    };
    if !state.iter().all(|v| v.is_finite()) || !t0.is_finite() {
        return Err(mismatch("its state is not finite".into()));
    }
    for (i, r) in spec.formation.robots.iter_mut().enumerate() {
        let b = stride * i;
        r.start = Pose { x: state[b], y: state[b + 1], theta: state[b + 2] };
        r.s_start = state[b + 3];
    }
    spec.formation.sync.s0_start = state[state.len() - 1];
    let dynamics = match &mut spec.controller {
        Controller::Dynamic(d) => Some(d),
        _ => None,
    };
    match (dynamics, stride) {
        (Some(dynamics), DYNAMIC_ROBOT_STATES) => {
            for (i, d) in dynamics.iter_mut().enumerate() {
                let b = DYNAMIC_ROBOT_STATES * i;
                d.nu0.x = state[b + 4];
                d.nu0.y = state[b + 5];
                for j in 0..6 {
                    d.initial_estimate[j] = state[b + 6 + j];
                }
            }
        }
        (Some(_), _) => notes
            .push(format!("`{claim}` is a claim on the kinematic state: ν and Θ̂ start at the file's values")),
        (None, DYNAMIC_ROBOT_STATES) => {
            return Err(mismatch(
                "it is a state of the dynamic loop; the file's controller is kinematic".into(),
            ));
        }
        (None, _) => {}
    }
    let ev = &c["evidence"];
    let dynamic = scenario.dynamics().is_some();
    let prediction = match claim {
        // With the dynamics (19) gains the coupling terms: an identity, no sign.
        "eq19.lyapunov" if dynamic => Prediction::Identity {
            what: "V",
            law: "V̇ = −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ) + Σ(x_e ν_ev + θ_e ν_eω)",
        },
        "eq19.lyapunov" => Prediction::NonIncreasing { what: "V", law: "V̇ ≤ 0" },
        "eq36.v2_decrease" => Prediction::NonIncreasing { what: "V2", law: "V̇₂ ≤ 0" },
        "eq22.s_rate" => Prediction::RateAtLeast { bound: num(&ev["threshold"]).unwrap_or(0.0) },
        "eq37.intended" => match (num(&ev["delta"]), num(&ev["rho"])) {
            (Some(delta), Some(rho)) if delta > 0.0 => Prediction::Bound38 { delta, rho },
            _ => Prediction::Nothing,
        },
        _ => Prediction::Nothing,
    };
    if !scenario.plant().is_ideal() {
        notes.push(
            "the claims concern the ideal loop: the replay ignores the file's actuator limits and sampled-data settings"
                .into(),
        );
    }
    Ok(Replay { spec, claim: claim.into(), report: path, t0, prediction, notes })
}

/// Simulates the ideal loop of `scenario` for its `t_end` from the counterexample:
/// time `t0` and the start [`prepare`] set in `spec` (the samples' `t` runs from `t0`
/// to `t0 + t_end`), with either method (core's [`RunOptions::t0`]).
pub fn run_from(
    scenario: &Scenario,
    spec: &ScenarioSpec,
    t0: f64,
    control: RunControl<'_>,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunResult, SimulationError> {
    let f: &Formation = &spec.formation;
    let y0 = match &spec.controller {
        Controller::Dynamic(d) => DynamicLoop::new(f, d).initial_state(),
        _ => ClosedLoop::new(f).initial_state(),
    };
    scenario.simulate_with(&RunOptions::ideal().starting_at(t0, Some(y0)), control, sink)
}

/// Follows a run for the claim's prediction.
pub struct Watch {
    prediction: Prediction,
    first: Option<(f64, f64)>,
    prev: Option<(f64, f64)>,
    /// Largest increase between samples: (increase, from t, to t).
    rise: (f64, f64, f64),
    /// Highest value and when.
    peak: (f64, f64),
    /// Smallest ṡᵢ: (value, robot, t).
    min_rate: (f64, usize, f64),
    /// Largest excess over (38): (excess, t, value, bound).
    excess: (f64, f64, f64, f64),
}

impl Watch {
    /// A watch for `prediction`.
    pub fn new(prediction: Prediction) -> Self {
        Watch {
            prediction,
            first: None,
            prev: None,
            rise: (0.0, 0.0, 0.0),
            peak: (f64::NEG_INFINITY, 0.0),
            min_rate: (f64::INFINITY, 0, 0.0),
            excess: (f64::NEG_INFINITY, 0.0, 0.0, 0.0),
        }
    }

    /// Updates with one sample.
    pub fn record(&mut self, s: &Sample) {
        let v = match self.prediction {
            Prediction::NonIncreasing { what: "V", .. } | Prediction::Identity { .. } => s.lyapunov,
            _ => s.lyapunov2.unwrap_or(s.lyapunov),
        };
        let (t0, v0) = *self.first.get_or_insert((s.t, v));
        if let Some((tp, vp)) = self.prev {
            if v - vp > self.rise.0 {
                self.rise = (v - vp, tp, s.t);
            }
        }
        self.prev = Some((s.t, v));
        if v > self.peak.0 {
            self.peak = (v, s.t);
        }
        for (i, r) in s.robots.iter().enumerate() {
            if r.s_dot < self.min_rate.0 {
                self.min_rate = (r.s_dot, i, s.t);
            }
        }
        if let Prediction::Bound38 { delta, rho } = self.prediction {
            // (38): V₂(t) ≤ V₂(t₀) e^{−δτ} + ρ/δ (1 − e^{−δτ}).
            let decay = (-delta * (s.t - t0)).exp();
            let bound = v0 * decay + rho / delta * (1.0 - decay);
            if v - bound > self.excess.0 {
                self.excess = (v - bound, s.t, v, bound);
            }
        }
    }

    /// One line: what the claim predicts and what the run did.
    pub fn verdict(&self, claim: &str, names: &[String], tolerance: f64) -> String {
        let (t0, v0) = self.first.unwrap_or((0.0, f64::NAN));
        match &self.prediction {
            Prediction::NonIncreasing { what, law } => {
                let (rise, from, to) = self.rise;
                if rise > tolerance * (1.0 + v0.abs()) {
                    format!(
                        "{claim} predicts {law}, so {what} never increases: {what} rose by {rise:.4e} between t = {from} and t = {to} (from {v0:.6e} at t = {t0} to at most {:.6e} at t = {})",
                        self.peak.0, self.peak.1
                    )
                } else {
                    format!(
                        "{claim} predicts {law}, so {what} never increases: it did not along this run (largest rise {rise:.2e} between samples)"
                    )
                }
            }
            Prediction::RateAtLeast { bound } => {
                let (m, i, t) = self.min_rate;
                let name = names.get(i).map_or("?", String::as_str);
                let held = if m >= *bound { "it held" } else { "it failed" };
                format!("{claim} predicts ṡᵢ ≥ {bound:.6} for every robot: {held}, min ṡᵢ = {m:.6} (`{name}`, t = {t})")
            }
            Prediction::Bound38 { delta, rho } => {
                let (e, t, v, b) = self.excess;
                if e > tolerance * (1.0 + b.abs()) {
                    format!(
                        "{claim} predicts V₂(t) ≤ V₂(t₀)e^(−δ(t − t₀)) + ρ/δ (1 − e^(−δ(t − t₀))) (δ = {delta:.4}, ρ = {rho:.4e}): V₂ = {v:.6e} exceeds the bound {b:.6e} by {e:.4e} at t = {t}"
                    )
                } else {
                    format!(
                        "{claim} predicts V₂(t) ≤ V₂(t₀)e^(−δ(t − t₀)) + ρ/δ (1 − e^(−δ(t − t₀))) (δ = {delta:.4}, ρ = {rho:.4e}): it held along this run"
                    )
                }
            }
            Prediction::Identity { what, law } => format!(
                "{claim} predicts the identity {law} at every state, not a sign: along this run {what} went from {v0:.6e} (t = {t0}) to at most {:.6e} (t = {})",
                self.peak.0, self.peak.1
            ),
            Prediction::Nothing => {
                format!("{claim} makes no prediction along a trajectory: the run is shown as is")
            }
        }
    }
}
