//! The premise rule: a claim is at most as strong as its weakest premise (issue 12).

use crate::report::{ClaimResult, Status};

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
mod tests {
    use super::*;
    use crate::report::Origin;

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
}
