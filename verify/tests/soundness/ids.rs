//! Every claim id and evidence key the harness reads, in one place, so that a change of
//! the report (the `cert.bounds` / `cert.input_bounds` split, `depends_on`) is adapted
//! here and nowhere else. A claim the report does not contain is skipped.

use formation_verify::{ClaimResult, Report, Status};
use serde_json::Value;

pub const REGULAR: &str = "assumption1.regular";
pub const GAIN21: &str = "eq21.gain_condition";
pub const SANITY: &str = "formation.sanity";
pub const BOUNDS: &str = "cert.bounds";
/// The v, ω bounds after the split; until then they are in [`BOUNDS`].
pub const INPUT_BOUNDS: &str = "cert.input_bounds";
pub const GAINS: &str = "cert.gains";
pub const LOCAL_RATE: &str = "cert.local_rate";
pub const SAMPLED: &str = "cert.sampled";
pub const SAFE_FORMATION: &str = "safety.formation_safe";
pub const SAFE_FEASIBLE: &str = "safety.feasible";
pub const SAFE_INVARIANCE: &str = "safety.invariance";

/// The claims the oracles attack, and their premises, that the verifier knows (so a
/// claim not on this branch yet is skipped); `cert.local_rate` (a bisection of
/// solves, the slowest claim) only when `rate`; `cert.sampled` is not applicable (and
/// instant) unless the file is sampled.
pub fn attacked(rate: bool) -> Vec<String> {
    let wanted = [
        REGULAR,
        GAIN21,
        SANITY,
        BOUNDS,
        INPUT_BOUNDS,
        GAINS,
        LOCAL_RATE,
        SAMPLED,
        SAFE_FORMATION,
        SAFE_FEASIBLE,
        SAFE_INVARIANCE,
    ];
    formation_verify::CLAIMS
        .iter()
        .map(|c| c.id)
        .filter(|id| wanted.contains(id) && (rate || *id != LOCAL_RATE))
        .map(str::to_string)
        .collect()
}

/// Whether a falsification of `found` is one of the claim a regression file names:
/// the same id, or `cert.input_bounds` for a file written when its v, ω bounds were
/// still part of `cert.bounds`.
pub fn same_claim(named: &str, found: &str) -> bool {
    named == found || (named == BOUNDS && found == INPUT_BOUNDS)
}

/// The claim `id` if the report has it and it is `proved`.
pub fn proved<'a>(r: &'a Report, id: &str) -> Option<&'a ClaimResult> {
    r.claims.iter().find(|c| c.id == id && c.status == Status::Proved)
}

/// The status of claim `id`, if the report has it.
pub fn status(r: &Report, id: &str) -> Option<Status> {
    r.claims.iter().find(|c| c.id == id).map(|c| c.status)
}

pub fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

/// ε₁ of `assumption1.regular`.
pub fn eps1(c: &ClaimResult) -> Option<f64> {
    num(&c.evidence, "eps1")
}

/// ε₂ of `eq21.gain_condition`: the certified lower bound of
/// `inf ω₀ (1 − κ1)(1 − κ3) − ε_ω`.
pub fn eps2(c: &ClaimResult) -> Option<f64> {
    num(&c.evidence, "eps2")
}

/// `formation.sanity`: the certified lower bound of the closest distance of desired
/// positions at equal s, if reported.
pub fn sanity_distance_lower(c: &ClaimResult) -> Option<f64> {
    c.evidence.get("closest_desired").and_then(|d| num(d, "distance_lower"))
}

/// The horizon of a certificate: `horizon` (cert.bounds: while every sᵢ surely stays
/// in s_range) or `horizon_t_star` (cert.input_bounds, cert.gains: T*).
pub fn horizon(c: &ClaimResult) -> Option<f64> {
    num(&c.evidence, "horizon").or_else(|| num(&c.evidence, "horizon_t_star"))
}

/// One robot's bounds as the certificates state them (`None`: not stated).
#[derive(Clone, Debug, Default)]
pub struct RobotBounds {
    pub xe: Option<f64>,
    pub ye: Option<f64>,
    pub thetae: Option<f64>,
    pub sigma: Option<f64>,
    pub v: Option<f64>,
    pub omega: Option<f64>,
    pub nu_ev: Option<f64>,
    pub nu_eomega: Option<f64>,
    pub theta_hat: Option<Vec<(f64, f64)>>,
}

/// Per robot (report order), the bounds of `cert.bounds` and `cert.input_bounds` that
/// are proved: error bounds from the first, v and ω from the second when the report has
/// it, else from the first.
pub fn robot_bounds(r: &Report) -> Vec<RobotBounds> {
    let errors = proved(r, BOUNDS);
    let split = r.claims.iter().any(|c| c.id == INPUT_BOUNDS);
    let inputs = if split { proved(r, INPUT_BOUNDS) } else { errors };
    let rows = |c: Option<&ClaimResult>| -> Vec<Value> {
        c.and_then(|c| c.evidence.get("robots")).and_then(Value::as_array).cloned().unwrap_or_default()
    };
    let (e, i) = (rows(errors), rows(inputs));
    let n = e.len().max(i.len());
    (0..n)
        .map(|k| {
            let mut b = RobotBounds::default();
            if let Some(row) = e.get(k) {
                b.xe = num(row, "xe");
                b.ye = num(row, "ye");
                b.thetae = num(row, "thetae");
                b.sigma = num(row, "s_minus_s0");
                b.nu_ev = num(row, "nu_ev");
                b.nu_eomega = num(row, "nu_eomega");
                b.theta_hat = row.get("theta_hat").and_then(Value::as_array).map(|a| {
                    a.iter().filter_map(|p| Some((p.get(0)?.as_f64()?, p.get(1)?.as_f64()?))).collect()
                });
            }
            if let Some(row) = i.get(k) {
                b.v = num(row, "v_bound");
                b.omega = num(row, "omega_bound");
            }
            b
        })
        .collect()
}

/// The horizon of the bounds claims (the smaller of the two when split).
pub fn bounds_horizon(r: &Report) -> Option<f64> {
    [BOUNDS, INPUT_BOUNDS].iter().filter_map(|id| proved(r, id)).filter_map(horizon).reduce(f64::min)
}

/// `cert.local_rate`: the certified α (top level and per robot). The evidence labels
/// its numbers (`labels`): the solver's candidates (`candidate_*`, before the re-check)
/// may exceed what can be certified and are not attacked; every number listed as
/// certified that is a rate is.
pub fn local_rates(c: &ClaimResult) -> Vec<(String, usize, f64)> {
    let mut out = Vec::new();
    if let Some(a) = num(&c.evidence, "alpha") {
        out.push(("alpha".to_string(), usize::MAX, a));
    }
    let certified: Vec<String> = c.evidence["labels"]["certified"]
        .as_array()
        .map(|a| a.iter().filter_map(|k| k.as_str().map(String::from)).collect())
        // An unlabelled report: every α-like key counts as claimed.
        .unwrap_or_else(|| ["alpha", "alpha_sdd", "alpha_sdd_basis"].map(String::from).to_vec());
    if let Some(rows) = c.evidence.get("robots").and_then(Value::as_array) {
        for (i, row) in rows.iter().enumerate() {
            for key in certified.iter().filter(|k| k.starts_with("alpha")) {
                if let Some(a) = num(row, key) {
                    out.push((key.clone(), i, a));
                }
            }
        }
    }
    out
}
