//! The report for people ([`crate::report::Report::render`]): a tally, one line per
//! claim (the `not_applicable` ones folded into one), details of what needs reading,
//! counterexamples in one compact paragraph, every line wrapped to the width, the
//! status words coloured when asked.

use std::fmt::Write as _;

use serde_json::Value;

use crate::report::{ClaimResult, Origin, Report, Status, Verdict};

/// How to render: colour, line width and the caller's exit status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Style {
    /// ANSI colours on the status words.
    pub color: bool,
    /// Wrap lines to this many characters (at least 40).
    pub width: usize,
    /// The exit status the caller will end with, shown as `(exit N)` after the
    /// result line; `None` shows none. The program decides it from
    /// [`Report::verdict`]: the library decides no exit status.
    pub exit_status: Option<u8>,
}

impl Default for Style {
    /// No colour, 100 columns.
    fn default() -> Self {
        Style { color: false, width: 100, exit_status: None }
    }
}

impl Style {
    /// `word` in the colour of `status` (green proved/held, red refuted, yellow
    /// inconclusive, dim not applicable), or as is without colour.
    fn paint(&self, status: Status, word: &str) -> String {
        if !self.color {
            return word.to_string();
        }
        let code = match status {
            Status::Proved => "1;32",
            Status::Held => "32",
            Status::Refuted => "1;31",
            Status::Inconclusive => "33",
            Status::NotApplicable => "2",
        };
        format!("\x1b[{code}m{word}\x1b[0m")
    }
}

/// Wraps `text` into lines of at most `width` characters: the first starts with
/// `first`, the others with `indent`; words longer than a line are cut.
pub fn wrap(text: &str, first: &str, indent: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = first.to_string();
    let mut len = first.chars().count();
    let mut empty = true;
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let need = word.len() + usize::from(!empty);
            if len + need <= width {
                if !empty {
                    line.push(' ');
                }
                line.extend(word.iter());
                len += need;
                empty = false;
                break;
            }
            if empty {
                // Alone on a line and still too long: cut it.
                let room = width.saturating_sub(len).max(1);
                let rest = word.split_off(room.min(word.len()));
                line.extend(word.iter());
                lines.push(std::mem::replace(&mut line, indent.to_string()));
                len = indent.chars().count();
                word = rest;
                if word.is_empty() {
                    break;
                }
                continue;
            }
            lines.push(std::mem::replace(&mut line, indent.to_string()));
            len = indent.chars().count();
            empty = true;
        }
    }
    if !empty || lines.is_empty() {
        lines.push(line);
    }
    lines
}

/// Wraps `parts` joined by `; ` like [`wrap`], but breaks lines only between parts
/// (so `x = 1` stays together), except inside a part longer than a whole line.
pub fn wrap_parts(parts: &[String], first: &str, indent: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut line = first.to_string();
    let mut len = first.chars().count();
    let mut empty = true;
    for (k, part) in parts.iter().enumerate() {
        let text = if k + 1 < parts.len() { format!("{part};") } else { part.clone() };
        let n = text.chars().count();
        if !empty && len + 1 + n > width {
            lines.push(std::mem::replace(&mut line, indent.to_string()));
            len = indent.chars().count();
            empty = true;
        }
        if len + n + usize::from(!empty) <= width {
            if !empty {
                line.push(' ');
                len += 1;
            }
            line.push_str(&text);
            len += n;
            empty = false;
        } else {
            // Longer than a line: wrapped by words, continuing on the last line.
            let mut wrapped = wrap(&text, &line, indent, width);
            line = wrapped.pop().unwrap_or_default();
            len = line.chars().count();
            lines.extend(wrapped);
            empty = false;
        }
    }
    lines.push(line);
    lines
}

/// A number in at most 6 significant digits.
fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if (1e-4..1e6).contains(&a) {
        let digits = (5 - a.log10().floor() as i32).clamp(0, 10) as usize;
        let s = format!("{x:.digits$}");
        let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
        s
    } else {
        format!("{x:.5e}")
    }
}

/// A JSON value in one short phrase: numbers shortened, long number lists counted,
/// nested objects reduced to their numbers.
fn compact(v: &Value, depth: usize) -> String {
    match v {
        Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), short),
        Value::String(s) => s.clone(),
        Value::Array(a) if a.len() > 6 && a.iter().all(Value::is_number) => format!("[{} numbers]", a.len()),
        Value::Array(a) if depth > 1 => format!("[{} entries]", a.len()),
        Value::Array(a) => {
            format!("[{}]", a.iter().map(|x| compact(x, depth + 1)).collect::<Vec<_>>().join(", "))
        }
        Value::Object(m) if depth > 1 => format!("{{{} keys}}", m.len()),
        Value::Object(m) => {
            let parts: Vec<String> = m
                .iter()
                .filter(|(_, x)| !x.is_null())
                .map(|(k, x)| format!("{k} = {}", compact(x, depth + 1)))
                .collect();
            format!("{{{}}}", parts.join(", "))
        }
        other => other.to_string(),
    }
}

/// The state keys shown per robot in a compact counterexample.
const ROBOT_KEYS: [(&str, &str); 6] =
    [("x", "x"), ("y", "y"), ("theta", "θ"), ("s", "s"), ("v", "v"), ("omega", "ω")];

/// A counterexample in one paragraph: its scalars, then per robot its state; the
/// `state` vector and large nested parts are left to `--json`.
pub fn compact_counterexample(ce: &Value) -> String {
    counterexample_parts(ce).join("; ")
}

/// The parts of [`compact_counterexample`].
fn counterexample_parts(ce: &Value) -> Vec<String> {
    let Value::Object(m) = ce else {
        return vec![compact(ce, 0)];
    };
    let mut parts: Vec<String> = Vec::new();
    for (k, v) in m {
        match (k.as_str(), v) {
            ("state", _) | (_, Value::Null) => {}
            ("robots", Value::Array(robots)) => {
                for r in robots {
                    let name = r["robot"].as_str().unwrap_or("?");
                    let state: Vec<String> = ROBOT_KEYS
                        .iter()
                        .filter_map(|(key, shown)| {
                            r[*key].as_f64().map(|x| format!("{shown} = {}", short(x)))
                        })
                        .collect();
                    parts.push(format!("{name}: {}", state.join(", ")));
                }
            }
            (_, Value::Object(_)) | (_, Value::Array(_)) => {
                let text = compact(v, 1);
                if text.chars().count() <= 80 {
                    parts.push(format!("{k} = {text}"));
                } else {
                    parts.push(format!("{k} = {}", compact(v, 2)));
                }
            }
            _ => parts.push(format!("{k} = {}", compact(v, 0))),
        }
    }
    parts
}

// The report's human rendering lives here, so report does not depend on render.
impl Report {
    /// The report for people, uncoloured, 100 columns wide: see [`Report::render`].
    pub fn render_human(&self) -> String {
        self.render(&Style::default())
    }

    /// The report for people: a tally of the statuses; one line per claim (status,
    /// `(paper)` for the paper's claims, id, statement, key number), the
    /// `not_applicable` claims folded into one line; then the details of every
    /// claim not proved, held or not applicable, and of every warning, with a
    /// counterexample in one compact paragraph (in full in the JSON); the verdict
    /// names the refuted paper claims separately, since they never change the exit
    /// status. Lines wrap at `style.width`; status words are coloured if `style.color`.
    pub fn render(&self, style: &Style) -> String {
        human(self, style)
    }
}

/// The report for people; see [`Report::render`].
pub fn human(r: &Report, style: &Style) -> String {
    let width = style.width.max(40);
    let mut out = String::new();
    let put = |out: &mut String, lines: Vec<String>| {
        for l in lines {
            let _ = writeln!(out, "{l}");
        }
    };
    let head = format!(
        "formation verify {} — formation \"{}\", seed {}, {} samples, s in [{}, {}], t in [{}, {}]",
        r.file, r.formation, r.seed, r.samples, r.s_range[0], r.s_range[1], r.t_range[0], r.t_range[1]
    );
    put(&mut out, wrap(&head, "", "  ", width));
    for w in &r.warnings {
        put(&mut out, wrap(w, "  warning: ", "           ", width));
    }
    let count = |s: Status| r.claims.iter().filter(|c| c.status == s).count();
    let tally = [Status::Proved, Status::Held, Status::Refuted, Status::Inconclusive, Status::NotApplicable]
        .map(|s| format!("{} {}", count(s), s.as_str().replace('_', " ")))
        .join(", ");
    put(&mut out, wrap(&tally, "", "  ", width));
    let shown: Vec<&ClaimResult> = r.claims.iter().filter(|c| c.status != Status::NotApplicable).collect();
    let id_width = shown.iter().map(|c| c.id.chars().count()).max().unwrap_or(0);
    let tag = |c: &ClaimResult| {
        let paper = if c.origin == Origin::Paper { " (paper)" } else { "" };
        format!("{}{paper}", c.status.as_str())
    };
    let tag_width = shown.iter().map(|c| tag(c).len()).max().unwrap_or(0);
    for c in &shown {
        let t = tag(c);
        // Pad first, then paint: the escape codes take no columns.
        let first = format!(
            "  {}{} {:<id_width$}  ",
            style.paint(c.status, &t),
            " ".repeat(tag_width - t.len()),
            c.id
        );
        let visible = 2 + tag_width + 1 + id_width + 2;
        let text = format!("{} — {}", c.statement, c.summary);
        if visible + 30 <= width {
            // The text in a column beside the ids.
            let indent = " ".repeat(visible);
            let mut lines = wrap(&text, &indent, &indent, width);
            lines[0] = format!("{first}{}", &lines[0][visible..]);
            put(&mut out, lines);
        } else {
            // Too narrow for a column: the text under the id.
            let _ = writeln!(out, "{}", first.trim_end());
            put(&mut out, wrap(&text, "      ", "      ", width));
        }
    }
    let na: Vec<&ClaimResult> = r.claims.iter().filter(|c| c.status == Status::NotApplicable).collect();
    if !na.is_empty() {
        let ids: Vec<&str> = na.iter().map(|c| c.id.as_str()).collect();
        let reason =
            na[0].reason.as_deref().filter(|first| na.iter().all(|c| c.reason.as_deref() == Some(first)));
        let text = match reason {
            Some(why) => format!("{} ({why})", ids.join(", ")),
            None => ids.join(", "),
        };
        let word = Status::NotApplicable.as_str();
        let first = format!("  {word}: ");
        let mut lines = wrap(&text, &first, "    ", width);
        lines[0] = lines[0].replacen(word, &style.paint(Status::NotApplicable, word), 1);
        put(&mut out, lines);
    }
    // The margins of cert.sampled (`--margins`), as a short table.
    if let Some(c) = r.claims.iter().find(|c| c.id == "cert.sampled") {
        let rows: Vec<(&str, &str, &Value)> = [("max_delay", "D*"), ("max_sample_period", "T*")]
            .into_iter()
            .filter_map(|(key, sym)| c.evidence.get(key).filter(|v| v.is_object()).map(|v| (key, sym, v)))
            .collect();
        if !rows.is_empty() {
            let _ = writeln!(out, "\ncert.sampled margins (S proved on every value of the range):");
            for (key, sym, m) in rows {
                put(
                    &mut out,
                    wrap(&margin_line(sym, m), &format!("  {key:<18} "), "                     ", width),
                );
            }
        }
        // The dynamic loop's robust blocks (the `true_within` box), one line per loop.
        let blocks = c.evidence.get("robust").and_then(Value::as_array).map_or(&[][..], Vec::as_slice);
        if !blocks.is_empty() {
            let _ = writeln!(
                out,
                "\ncert.sampled over the `true_within` box (evidence, not the claim's status):"
            );
        }
        for b in blocks {
            let get = |k: &str| b.get(k).and_then(Value::as_str).unwrap_or("");
            let detail = match get("verdict") {
                "refuted" => {
                    let w = &b["witness"];
                    let l = |i: usize| w["lambda"].get(i).and_then(Value::as_f64).unwrap_or(f64::NAN);
                    let theta: Vec<String> = w["theta"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|x| short(x.as_f64().unwrap_or(f64::NAN)))
                        .collect();
                    let im = |i: usize| w["lambda_im"].get(i).and_then(Value::as_f64);
                    let lambda = match (im(0), im(1)) {
                        (Some(b0), Some(b1)) => format!(
                            "an eigenvalue pair a ± ib, a ∈ [{}, {}], b ∈ [{}, {}], |λ| ≥ {}",
                            short(l(0)),
                            short(l(1)),
                            short(b0),
                            short(b1),
                            short(w["modulus_lower"].as_f64().unwrap_or(f64::NAN))
                        ),
                        _ => format!("an eigenvalue λ ∈ [{}, {}]", short(l(0)), short(l(1))),
                    };
                    format!("{lambda} of the frozen map at Θ = ({}) (re-checked)", theta.join(", "))
                }
                "proved" => format!(
                    "ρ ≤ {}, α_S ≥ {}",
                    short(b["rho"].as_f64().unwrap_or(f64::NAN)),
                    short(b["alpha_s"].as_f64().unwrap_or(f64::NAN))
                ),
                _ => get("reason").to_string(),
            };
            let text = format!("{} for robot {}: {detail}", get("verdict"), get("robot"));
            put(&mut out, wrap(&text, "  ", "    ", width));
        }
    }
    // Details: every claim not proved, held or not applicable, and every warning.
    for c in &r.claims {
        let quiet = matches!(c.status, Status::Proved | Status::Held | Status::NotApplicable)
            && c.warnings.is_empty();
        if quiet {
            continue;
        }
        let _ = writeln!(out, "\n{} ({}):", c.id, style.paint(c.status, c.status.as_str()));
        if let Some(reason) = &c.reason {
            put(&mut out, wrap(reason, "  ", "  ", width));
        }
        if !c.depends_on.is_empty() {
            put(&mut out, wrap(&c.depends_on.join(", "), "  depends on: ", "    ", width));
        }
        if let Some(n) = &c.numerical_failure {
            put(&mut out, wrap(n, "  numerical failure: ", "    ", width));
        }
        for w in &c.warnings {
            put(&mut out, wrap(w, "  warning: ", "    ", width));
        }
        if let Some(ce) = &c.counterexample {
            put(&mut out, wrap_parts(&counterexample_parts(ce), "  counterexample: ", "    ", width));
            let replay = if ce.get("state").is_some_and(Value::is_array) {
                format!(
                    "(in full with --json; replay it: formation verify {f} --json --out REPORT.json, then formation simulate {f} --from REPORT.json --claim {})",
                    c.id,
                    f = r.file
                )
            } else {
                "(in full with --json)".to_string()
            };
            put(&mut out, wrap(&replay, "    ", "    ", width));
        }
    }
    let verdict = match r.verdict() {
        Verdict::Passed => "every toolkit claim proved or held".to_string(),
        Verdict::NumericalFailure => "numerical failure".to_string(),
        Verdict::Failed => {
            let bad: Vec<&str> = r.failing_claims().map(|c| c.id.as_str()).collect();
            format!("not verified: {}", bad.join(", "))
        }
    };
    let paper: Vec<&str> = r
        .claims
        .iter()
        .filter(|c| c.origin == Origin::Paper && c.status == Status::Refuted)
        .map(|c| c.id.as_str())
        .collect();
    let paper = if paper.is_empty() {
        String::new()
    } else {
        format!("; the paper's {} refuted (reported, not counted)", paper.join(", "))
    };
    let _ = writeln!(out);
    let exit = style.exit_status.map_or(String::new(), |status| format!(" (exit {status})"));
    put(&mut out, wrap(&format!("result: {verdict}{paper}{exit}"), "", "  ", width));
    out
}

/// One margin of cert.sampled in words: its value and range, or that none was proved.
fn margin_line(sym: &str, m: &Value) -> String {
    let count = m.get("intervals").and_then(Value::as_array).map_or(0, Vec::len);
    let stopped = m.get("stopped").and_then(Value::as_str).unwrap_or("");
    let on = m.get("proved_on").and_then(Value::as_array);
    match (m.get("value").and_then(Value::as_f64), on) {
        (Some(v), Some(a)) => {
            let x = |i: usize| a.get(i).and_then(Value::as_f64).unwrap_or(f64::NAN);
            format!(
                "{sym} = {} s, proved on [{}, {}] s in {count} intervals; stopped: {stopped}",
                short(v),
                short(x(0)),
                short(x(1))
            )
        }
        // A delay margin none of whose intervals from 0 was proved.
        _ => format!("{sym}: no range from 0 proved; stopped: {stopped}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_every_word_within_the_width() {
        let text = "a bb ccc dddd eeeee ffffff ggggggg hhhhhhhh iiiiiiiii jjjjjjjjjj";
        for width in [12, 20, 33] {
            let lines = wrap(text, "> ", "  ", width);
            assert!(lines.iter().all(|l| l.chars().count() <= width), "{width}: {lines:?}");
            let joined: Vec<&str> =
                lines.iter().flat_map(|l| l.split_whitespace()).filter(|w| *w != ">").collect();
            assert_eq!(joined.join(" "), text);
        }
        // A word longer than a line is cut, not lost.
        let lines = wrap("abcdefghijklmnopqrstuvwxyz", "", "", 10);
        assert_eq!(lines.concat(), "abcdefghijklmnopqrstuvwxyz");
        assert!(lines.iter().all(|l| l.chars().count() <= 10));
    }

    #[test]
    fn parts_stay_whole_unless_longer_than_a_line() {
        let parts: Vec<String> =
            ["a = 1", "bb = 22", "ccc = 333", "a very long part that cannot fit on any line at all"]
                .map(String::from)
                .into();
        let lines = wrap_parts(&parts, "ce: ", "  ", 22);
        assert!(lines.iter().all(|l| l.chars().count() <= 22), "{lines:?}");
        assert_eq!(lines[0], "ce: a = 1; bb = 22;");
        // A part longer than a line starts a line of its own and wraps by words.
        assert_eq!(lines[1], "  ccc = 333;");
        assert!(lines[2].starts_with("  a very long"), "{lines:?}");
        let words: Vec<&str> = lines.iter().flat_map(|l| l.split_whitespace()).collect();
        assert_eq!(words.join(" "), format!("ce: {}", parts.join("; ")));
    }

    #[test]
    fn a_margin_reads_as_its_range_or_as_none_proved() {
        let m = serde_json::json!({ "value": 0.1, "proved_on": [0.0, 0.1], "intervals": [{}, {}], "stopped": "the search limit 0.1 was reached" });
        assert_eq!(
            margin_line("D*", &m),
            "D* = 0.1 s, proved on [0, 0.1] s in 2 intervals; stopped: the search limit 0.1 was reached"
        );
        let none = serde_json::json!({ "value": null, "proved_on": null, "intervals": [], "stopped": "not searched" });
        assert_eq!(margin_line("D*", &none), "D*: no range from 0 proved; stopped: not searched");
    }

    #[test]
    fn colour_wraps_only_the_status_word() {
        let s = Style { color: true, width: 80, exit_status: None };
        assert_eq!(s.paint(Status::Refuted, "refuted"), "\x1b[1;31mrefuted\x1b[0m");
        assert_eq!(Style::default().paint(Status::Refuted, "refuted"), "refuted");
    }

    #[test]
    fn compact_counterexamples_show_the_state_per_robot() {
        let ce = serde_json::json!({
            "t": 0.0, "s0": 2.0, "state": [1.0, 2.0, 3.0, 4.0, 5.0],
            "robots": [{"robot": "r1", "x": 1.0, "y": 2.0, "theta": 3.0, "s": 4.0, "xe": 9.0}],
            "judged": {"badness": 12.5, "state_derivative": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        });
        let text = compact_counterexample(&ce);
        assert!(text.contains("r1: x = 1, y = 2, θ = 3, s = 4"), "{text}");
        assert!(text.contains("judged = {badness = 12.5, state_derivative = [7 numbers]}"), "{text}");
        assert!(!text.contains("xe"), "{text}");
        assert_eq!(short(0.123456789), "0.123457");
        assert_eq!(short(-1234.5678), "-1234.57");
        assert_eq!(short(1.5e-7), "1.50000e-7");
    }
}
