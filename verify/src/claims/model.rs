//! Claim `model.structure`: the structure of the body-velocity model (29) that the
//! proof of (36) uses — M̄ symmetric positive definite, C̄(ω) skew-symmetric, D̄
//! symmetric positive semidefinite, B̄ invertible — for each robot's true model, by
//! exact comparisons and interval arithmetic. The evidence also records that the
//! body model is the congruence `TᵀMT, TᵀCT, TᵀDT, B̄ = Tᵀ` of the wheel-level model
//! (docs/theory.md erratum 4), and the model warns when two robots start at the same pose
//! (erratum 6).

use nalgebra::{Matrix2, Matrix6};
use serde_json::{json, Value};

use formation_core::dynamics::BodyModel;
use formation_core::interval::Interval;

use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::report::Status;

/// A property decided three ways.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Decision {
    Yes,
    No,
    Undecided,
}

impl Decision {
    fn of_lower(lower: Interval, strict: bool) -> Decision {
        let ok = if strict { lower.lo() > 0.0 } else { lower.lo() >= 0.0 };
        let bad = if strict { lower.hi() <= 0.0 } else { lower.hi() < 0.0 };
        match (ok, bad) {
            (true, _) => Decision::Yes,
            (_, true) => Decision::No,
            _ => Decision::Undecided,
        }
    }
    fn and(self, o: Decision) -> Decision {
        match (self, o) {
            (Decision::No, _) | (_, Decision::No) => Decision::No,
            (Decision::Yes, Decision::Yes) => Decision::Yes,
            _ => Decision::Undecided,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Decision::Yes => "proved",
            Decision::No => "refuted",
            Decision::Undecided => "undecided",
        }
    }
}

fn iv(x: f64) -> Interval {
    Interval::point(x)
}

/// `det A` enclosed.
fn det(a: &Matrix2<f64>) -> Interval {
    iv(a[(0, 0)]) * iv(a[(1, 1)]) - iv(a[(0, 1)]) * iv(a[(1, 0)])
}

/// Symmetric (exactly) and positive definite (`a11 > 0`, `det > 0`, enclosed) or
/// semidefinite (`a11, a22 ≥ 0`, `det ≥ 0`).
fn symmetric_definite(a: &Matrix2<f64>, strict: bool) -> (Decision, Value) {
    let symmetric = a[(0, 1)] == a[(1, 0)];
    let d = det(a);
    let dec = if symmetric { Decision::Yes } else { Decision::No }
        .and(Decision::of_lower(iv(a[(0, 0)]), strict))
        .and(Decision::of_lower(iv(a[(1, 1)]), strict))
        .and(Decision::of_lower(d, strict));
    (dec, json!({ "symmetric": symmetric, "det_lower": d.lo(), "det_upper": d.hi(), "status": dec.name() }))
}

/// C̄(ω) = m_c a ω J with J skew: checked exactly at several ω (the implemented
/// matrix is linear in ω, so zero diagonal and opposite off-diagonal entries at
/// these points are the structure).
fn skew(m: &BodyModel) -> (Decision, Value) {
    let omegas = [1.0, -2.5, 7.0, 1e-3];
    let ok = omegas.iter().all(|&w| {
        let c = m.c_bar(w);
        c[(0, 0)] == 0.0 && c[(1, 1)] == 0.0 && c[(0, 1)] == -c[(1, 0)]
    });
    let dec = if ok { Decision::Yes } else { Decision::No };
    (dec, json!({ "omegas": omegas, "mca": m.mca, "status": dec.name() }))
}

/// B̄ invertible: `det B̄` enclosed away from zero.
fn invertible(b: &Matrix2<f64>) -> (Decision, Value) {
    let d = det(b);
    let dec = if d.lo() > 0.0 || d.hi() < 0.0 {
        Decision::Yes
    } else if d.lo() == 0.0 && d.hi() == 0.0 {
        Decision::No
    } else {
        Decision::Undecided
    };
    (dec, json!({ "det_lower": d.lo(), "det_upper": d.hi(), "status": dec.name() }))
}

/// Largest relative deviation between two matrices.
fn deviation(a: &Matrix2<f64>, b: &Matrix2<f64>) -> f64 {
    (a - b).abs().max() / (1.0 + a.abs().max().max(b.abs().max()))
}

/// Is the symmetric part of `g` positive definite (Cholesky)?
fn positive_definite6(g: &Matrix6<f64>) -> bool {
    ((g + g.transpose()) * 0.5).cholesky().is_some()
}

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>) -> Outcome {
    let f = data.f;
    let mut status = Decision::Yes;
    let mut failure: Option<Value> = None;
    let mut warnings = Vec::new();
    let mut robots = Vec::new();
    for (robot, d) in f.robots.iter().zip(data.dynamics) {
        let m = &d.plant;
        let checks = [
            ("m_bar_positive_definite", symmetric_definite(&m.m_bar, true)),
            ("c_bar_skew_symmetric", skew(m)),
            ("d_bar_positive_semidefinite", symmetric_definite(&m.d_bar, false)),
            ("b_bar_invertible", invertible(&m.b_bar)),
        ];
        let mut entry = json!({ "robot": robot.name });
        for (name, (dec, ev)) in &checks {
            entry[*name] = ev.clone();
            status = status.and(*dec);
            if *dec == Decision::No && failure.is_none() {
                failure = Some(json!({ "robot": robot.name, "property": name, "evidence": ev }));
            }
        }
        // Erratum 4: the body model is the congruence of the wheel-level model.
        let (mw, c, dw) = d.wheel.wheel_level();
        let t = d.wheel.wheel_map();
        let tt = t.transpose();
        let cw = Matrix2::new(0.0, c, -c, 0.0);
        let congruence = [
            deviation(&(tt * mw * t), &m.m_bar),
            deviation(&(tt * cw * t), &m.c_bar(1.0)),
            deviation(&(tt * dw * t), &m.d_bar),
            deviation(&tt, &m.b_bar),
        ];
        let worst = congruence.iter().copied().fold(0.0, f64::max);
        let matches = worst <= 1e-12;
        let similarity = t.try_inverse().map(|ti| ti * cw * t);
        let skew_defect = similarity.map(|s| (s + s.transpose()).norm() / s.norm().max(f64::MIN_POSITIVE));
        entry["congruence"] = json!({
            "max_relative_deviation": worst,
            "matches": matches,
            "similarity_skew_defect": skew_defect.filter(|v| v.is_finite()),
        });
        if !matches {
            warnings.push(format!(
                "`{}`: the body model differs from the congruence TᵀMT, TᵀCT, TᵀDT of its wheel parameters by {worst:.2e} (relative; docs/theory.md erratum 4)",
                robot.name
            ));
        }
        let k1_pd = symmetric_definite(&d.k1, true).0 == Decision::Yes;
        let gain_pd = positive_definite6(&d.gain);
        let gain_diagonal = (0..6).all(|i| (0..6).all(|j| i == j || d.gain[(i, j)] == 0.0));
        let b_known = d.b_bar == m.b_bar;
        entry["controller"] = json!({
            "k1_positive_definite": k1_pd,
            "gain_positive_definite": gain_pd,
            "gain_diagonal": gain_diagonal,
            "b_bar_equals_plant": b_known,
        });
        if !k1_pd {
            warnings
                .push(format!("`{}`: K1 is not symmetric positive definite, as (34) requires", robot.name));
        }
        if !gain_pd {
            warnings.push(format!(
                "`{}`: the adaptation gain Γ is not positive definite, as (35) requires",
                robot.name
            ));
        }
        if !b_known {
            warnings.push(format!(
                "`{}`: the controller's B̄ differs from the plant's (B̄ is assumed known)",
                robot.name
            ));
        }
        robots.push(entry);
    }
    // Erratum 6: coincident start poses.
    let mut same_pose = Vec::new();
    for i in 0..f.robots.len() {
        for j in i + 1..f.robots.len() {
            let (a, b) = (&f.robots[i].start, &f.robots[j].start);
            let d = (a.x - b.x).hypot(a.y - b.y).max((a.theta - b.theta).abs());
            if d <= cx.tol.coincidence {
                same_pose.push(json!([f.robots[i].name, f.robots[j].name]));
                warnings.push(format!(
                    "robots `{}` and `{}` start at the same pose ({}, {}, {}), as the paper's printed experiment did (docs/theory.md erratum 6); see formation.sanity",
                    f.robots[i].name, f.robots[j].name, a.x, a.y, a.theta
                ));
            }
        }
    }
    let evidence = json!({ "robots": robots, "same_start_pose": same_pose });
    let mut out = Outcome::new(Status::Proved, evidence);
    out.warnings = warnings;
    match status {
        Decision::Yes => {
            out.summary = format!(
                "{} robot model(s): M̄ ≻ 0, C̄ skew, D̄ ⪰ 0, B̄ invertible (exact and interval checks)",
                f.robots.len()
            );
        }
        Decision::No => {
            out.status = Status::Refuted;
            let ce = failure.unwrap_or(Value::Null);
            out.summary = format!("`{}` fails {}", ce["robot"].as_str().unwrap_or("?"), ce["property"]);
            out.reason = Some(format!(
                "the model of `{}` does not have the structure (29) the proof of (36) uses: {}",
                ce["robot"].as_str().unwrap_or("?"),
                ce["property"].as_str().unwrap_or("?")
            ));
            out.counterexample = Some(ce);
        }
        Decision::Undecided => {
            out.status = Status::Inconclusive;
            out.summary = "a determinant's enclosure contains zero".into();
            out.reason = Some(
                "interval arithmetic could not decide the sign of a determinant (a boundary case, e.g. D̄ singular with rounding)"
                    .into(),
            );
        }
    }
    out
}
