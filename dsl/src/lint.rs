//! Warnings about a file that compiles but probably does not say what was meant:
//! a start angle beyond 2π (degrees written as radians?), robots starting at the
//! same place, and a path that is not regular where its robot starts (Assumption 1,
//! docs/theory.md: ξᵢ' ≠ 0; the simulation divides by |ξᵢ'|).

use std::collections::HashMap;

use crate::compiled::Compiled;
use crate::errors::{Diagnostic, ErrorKind};
use crate::print::number;

/// Below this, |ξᵢ'(sᵢ(0))| counts as zero.
const REGULAR_EPS: f64 = 1e-12;

/// The warnings for `c`, in robot order.
pub fn warnings(c: &Compiled) -> Vec<Diagnostic> {
    let mut out = Vec::new();
    let info = &c.source;
    let suspicious = |span: crate::ast::Span, message: String, label: &str, help: Option<String>| {
        info.diagnostic(ErrorKind::Suspicious {
            message,
            span: span.into(),
            label: label.into(),
            other: None,
            help,
        })
    };
    let mut starts: HashMap<(u64, u64), usize> = HashMap::new();
    let robots = &c.scenario().formation().robots;
    for (i, (r, spans)) in robots.iter().zip(&info.robots).enumerate() {
        let theta = r.start.theta;
        if theta.abs() > std::f64::consts::TAU {
            out.push(suspicious(
                spans.start,
                format!(
                    "robot `{}` starts at θ = {} rad, beyond 2π: angles are in radians (degrees?)",
                    r.name,
                    number(theta)
                ),
                "start angle beyond 2π",
                Some(format!("for {} degrees write `{} * pi / 180`", number(theta), number(theta))),
            ));
        }
        // +0.0 and -0.0 are the same place.
        let key = ((r.start.x + 0.0).to_bits(), (r.start.y + 0.0).to_bits());
        if let Some(&j) = starts.get(&key) {
            out.push(info.diagnostic(ErrorKind::Suspicious {
                message: format!(
                    "robots `{}` and `{}` start at the same position ({}, {})",
                    robots[j].name,
                    r.name,
                    number(r.start.x),
                    number(r.start.y)
                ),
                span: spans.start.into(),
                label: "same position".into(),
                other: Some(info.robots[j].start.into()),
                help: Some("two robots cannot occupy one place; `verify` refutes formation.sanity".into()),
            }));
        } else {
            starts.insert(key, i);
        }
        let d = r.path.derivatives(r.s_start, 1);
        let speed = d.get(1).map_or(f64::NAN, |v| v.norm());
        if speed.is_nan() || speed <= REGULAR_EPS {
            out.push(suspicious(
                spans.path,
                format!(
                    "robot `{}`'s path is not regular at its start parameter s = {}: |ξ'(s)| = {}",
                    r.name,
                    number(r.s_start),
                    number(speed)
                ),
                "ξ' vanishes here at the start",
                Some(
                    "Assumption 1 needs ξ'(s) ≠ 0 along the path (the controller divides by |ξ'|); \
                     `simulate` fails at t = 0. Start the robot elsewhere (`s = ...`) or reparametrise"
                        .into(),
                ),
            ));
        }
    }
    out
}

/// |ξᵢ'(sᵢ(0))| · ω₀(0): robot `i`'s desired speed at the start (m/s), since
/// ṡᵢ ≈ ω₀ when the formation is synchronised and ω₀ is a rate of s (1/s), not a speed.
pub fn desired_start_speed(c: &Compiled, i: usize) -> f64 {
    let formation = c.scenario().formation();
    let r = &formation.robots[i];
    let d = r.path.derivatives(r.s_start, 1);
    d.get(1).map_or(f64::NAN, |v| v.norm()) * formation.sync.omega0.value(0.0)
}
