//! Soundness property test: `proved` is never false.
//!
//! Random formations are generated as `.formation` text from a grammar of the language
//! ([`gen`]); each file the language accepts is verified with reduced samples, and every
//! `proved` claim and certified number is attacked by an oracle that does not share the
//! verifier's arithmetic ([`oracles`]): dense sampling with local minimisation (paths,
//! ω₀, distances), simulation with our own integrator from the file's start and from
//! random starts in the start boxes (`cert.bounds`, `cert.input_bounds`, `cert.gains`),
//! eigenvalues of the frozen linearisation (`cert.local_rate`). A falsified `proved` is
//! a failure that prints the file, the claim, the bound and the falsifying value.
//!
//! The fast slice (`cargo test -p formation-verify --test soundness`) runs a fixed seed
//! and [`FAST_CASES`] cases, only the attacked claims and their premises
//! (`cert.local_rate` on every [`RATE_EVERY`]-th file: every file, since U solves its
//! LMIs exactly in milliseconds), with reduced samples; timing in
//! the doc comment of [`random_formations_never_prove_a_falsehood`]. The long run:
//!
//! ```sh
//! FORMATION_SOUNDNESS_CASES=100000 FORMATION_SOUNDNESS_SEED=1 \
//!   cargo test --release -p formation-verify --test soundness -- --nocapture random
//! ```
//!
//! More cases than the fast slice select the long effort (denser sampling, six starts
//! per box, 3·10⁵ integrator steps per run) and `cert.local_rate` on every file. Knobs:
//! `FORMATION_SOUNDNESS_SAVE=1` (or a directory) writes every falsified case under
//! `tests/soundness/regressions/` (then name it, keep one file per class, and replay it
//! in [`regressions_are_no_longer_proved_and_false`]); `FORMATION_SOUNDNESS_RATE_EVERY=n`,
//! `FORMATION_SOUNDNESS_EFFORT=fast`, `FORMATION_SOUNDNESS_ALL=1` (every claim, not only
//! the attacked ones), `FORMATION_SOUNDNESS_VERBOSE=1` (time per file).

mod soundness {
    pub mod gen;
    pub mod ids;
    pub mod ode;
    pub mod oracles;
}

use std::path::PathBuf;
use std::time::Instant;

use formation_verify::{verify_problem, Problem, Report, VerifyOptions};
use soundness::gen::{self, Case};
use soundness::oracles::{self, Effort, Falsified};

/// Cases of the fast slice.
const FAST_CASES: u64 = 30;
/// Seed of the fast slice.
const FAST_SEED: u64 = 12;
/// The fast slice runs cert.local_rate on every this-many-th file.
const RATE_EVERY: u64 = 1;
/// Samples per sampled claim (the harness attacks the rigorous claims; the sampled ones
/// only need to run).
const SAMPLES: u64 = 64;

/// Holes of issue 12 whose fix is on another branch (8: new, see `hole_of`): a falsification the classifier puts
/// in one of these classes is printed but tolerated in the random slice. The lead
/// empties this list when the fixes are merged (then every such case fails the test).
const KNOWN_OPEN_HOLES: &[u8] = &[];

/// Regression files (under `tests/soundness/regressions/`) that still fail on this
/// branch because their fix is on another one, with the hole number. The replay test
/// asserts that they still fail, so the list cannot go stale: empty it when merging.
const KNOWN_OPEN: &[(&str, u8)] = &[];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn env_u64(name: &str) -> Option<u64> {
    std::env::var(name).ok().and_then(|v| v.trim().parse().ok())
}

/// What became of one generated file.
enum Outcome {
    /// The language rejected it (the first line of the diagnostic).
    Rejected(String),
    /// `verify` refused it (input error).
    Refused,
    Verified {
        report: Box<Report>,
        falsified: Vec<Falsified>,
    },
    /// `verify` or an oracle panicked (bad input must never panic).
    Panicked(String),
}

/// Compiles, verifies and attacks one file.
fn attack(
    name: &str,
    text: &str,
    s_hints: &[f64],
    t_hints: &[f64],
    effort: Effort,
    seed: u64,
    only: Option<Vec<String>>,
) -> Outcome {
    let compiled = match formation_dsl::compile(name, text) {
        Ok(c) => c,
        Err(e) => return Outcome::Rejected(format!("{e}").lines().next().unwrap_or("").to_string()),
    };
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let p = Problem::from_scenario(compiled.scenario());
        let o = VerifyOptions {
            file: name.into(),
            samples: Some(SAMPLES),
            seed: Some(seed),
            only: only.clone(),
            margins: false,
        };
        let t0 = Instant::now();
        match verify_problem(&p, &o) {
            Err(_) => Outcome::Refused,
            Ok(report) => {
                let t1 = Instant::now();
                let falsified = oracles::all(&p, &report, s_hints, t_hints, effort, seed);
                if std::env::var_os("FORMATION_SOUNDNESS_VERBOSE").is_some() {
                    let mut slow: Vec<(f64, &str)> =
                        report.claims.iter().map(|c| (c.elapsed_ms, c.id.as_str())).collect();
                    slow.sort_by(|a, b| b.0.total_cmp(&a.0));
                    println!(
                        "{name}: verify {:.0} ms (slowest {:?}), oracles {:.0} ms",
                        (t1 - t0).as_secs_f64() * 1e3,
                        &slow[..3.min(slow.len())],
                        t1.elapsed().as_secs_f64() * 1e3
                    );
                }
                Outcome::Verified { report: Box::new(report), falsified }
            }
        }
    }));
    run.unwrap_or_else(|e| {
        let msg =
            e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()));
        Outcome::Panicked(msg.unwrap_or_default())
    })
}

/// The hole of issue 12 a falsification belongs to (by the file's features and the
/// report), or `None`: a new hole.
fn hole_of(case: &Case, report: &Report, f: &Falsified) -> Option<u8> {
    use soundness::ids;
    let has = |x: &str| case.features.contains(&x);
    let kink = [
        "asin-kink",
        "acos-kink",
        "sqrt-kink",
        "pow-kink",
        "atan2-cut",
        "atan2-cut-scaled",
        "atan2-cut-path",
    ]
    .iter()
    .any(|k| has(k));
    if f.claim == ids::LOCAL_RATE && (f.what.contains("alpha_sdd")) {
        return Some(7);
    }
    let bounds_claim = [ids::BOUNDS, ids::INPUT_BOUNDS, ids::GAINS].contains(&f.claim);
    if bounds_claim && has("start-outside-box") && f.at.contains("the file's start") {
        return Some(2);
    }
    // The bounds that need the path bounds over s_range (forward motion).
    let input = f.claim == ids::GAINS || f.what.contains("|v|") || f.what.contains("|ω|");
    let no21 = ids::status(report, ids::GAIN21) != Some(formation_verify::Status::Proved);
    let dip = has("omega0-dip-negative") || has("omega0-negative") || has("eps-too-large");
    if input && (no21 || dip) {
        return Some(3);
    }
    if kink {
        return Some(1);
    }
    // New hole 8: a dynamic file's c₂ takes ν_e(t₀) = ν(0) − α(0) at the file's start
    // only, though α(0) depends on the start pose in the box.
    if f.claim == ids::BOUNDS && case.features.contains(&"dynamic") && f.at.contains("in the start boxes") {
        return Some(8);
    }
    None
}

fn print_failure(name: &str, text: &str, f: &Falsified, hole: Option<u8>) -> String {
    let h = hole.map_or("NEW".to_string(), |h| format!("hole {h}"));
    format!("── falsified proved ({h}) in {name}: {f}\n{text}\n")
}

/// Generates a case of run `seed`; `Err` (the diagnostic) if even the placeholder does
/// not compile.
fn case(seed: u64, index: u64) -> Result<Case, String> {
    let d = gen::draft(seed, index);
    let c0 = formation_dsl::compile("placeholder", &gen::placeholder(&d)).map_err(|e| format!("{e}"))?;
    let desired: Vec<(f64, f64, f64)> = c0
        .scenario()
        .formation()
        .robots
        .iter()
        .map(|r| {
            let d = r.path.derivatives(r.s_start, 1);
            let th = d[1].y.atan2(d[1].x);
            if d[0].x.is_finite() && d[0].y.is_finite() && th.is_finite() {
                (d[0].x, d[0].y, th)
            } else {
                (0.0, 0.0, 0.0)
            }
        })
        .collect();
    Ok(gen::finish(&d, format!("gen-{seed}-{index}"), &desired))
}

/// The fast slice: [`FAST_CASES`] files from seed [`FAST_SEED`] (override with
/// `FORMATION_SOUNDNESS_CASES`, `FORMATION_SOUNDNESS_SEED`). Fails on any falsified
/// `proved` outside [`KNOWN_OPEN_HOLES`], on a panic, and if fewer than a quarter of
/// the files compile (the generator must exercise the verifier, not the parser).
///
/// Time (test profile, `cargo test -p formation-verify --test soundness`, the whole
/// target: this test, the replay and the planted-claims test): 11 s wall on an idle
/// 2-core machine, `cert.local_rate` on every file included.
#[test]
fn random_formations_never_prove_a_falsehood() {
    let start = Instant::now();
    let cases = env_u64("FORMATION_SOUNDNESS_CASES").unwrap_or(FAST_CASES);
    let seed = env_u64("FORMATION_SOUNDNESS_SEED").unwrap_or(FAST_SEED);
    let save = std::env::var("FORMATION_SOUNDNESS_SAVE").ok();
    let long = cases > FAST_CASES;
    let fast_effort = std::env::var("FORMATION_SOUNDNESS_EFFORT").is_ok_and(|e| e == "fast");
    let effort = if long && !fast_effort { Effort::LONG } else { Effort::FAST };
    let rate_every =
        env_u64("FORMATION_SOUNDNESS_RATE_EVERY").unwrap_or(if long { 1 } else { RATE_EVERY }).max(1);
    let all_claims = std::env::var_os("FORMATION_SOUNDNESS_ALL").is_some();
    let (mut rejected, mut refused, mut verified, mut proved) = (0u64, 0u64, 0u64, 0u64);
    let mut tolerated = Vec::new();
    let mut failures = Vec::new();
    let mut reasons: std::collections::BTreeMap<String, u64> = Default::default();
    let mut attacked: std::collections::BTreeMap<String, u64> = Default::default();
    let first = env_u64("FORMATION_SOUNDNESS_FIRST").unwrap_or(0);
    let verbose = std::env::var_os("FORMATION_SOUNDNESS_VERBOSE").is_some();
    for index in first..first + cases {
        let c = match case(seed, index) {
            Ok(c) => c,
            Err(e) => {
                rejected += 1;
                *reasons.entry(e.lines().next().unwrap_or("").chars().take(60).collect()).or_default() += 1;
                continue;
            }
        };
        if verbose {
            println!("{}: starting\n{}", c.name, c.text);
        }
        // Only the attacked claims and their premises, with the slow cert.local_rate on
        // every `rate_every`-th file (all claims with FORMATION_SOUNDNESS_ALL).
        let only = (!all_claims).then(|| soundness::ids::attacked(index % rate_every == 0));
        match attack(&c.name, &c.text, &c.s_hints, &c.t_hints, effort, index, only) {
            Outcome::Rejected(e) => {
                rejected += 1;
                *reasons.entry(e.chars().take(60).collect()).or_default() += 1;
            }
            Outcome::Refused => refused += 1,
            Outcome::Panicked(m) => failures.push(format!("── panic in {}: {m}\n{}\n", c.name, c.text)),
            Outcome::Verified { report, falsified } => {
                verified += 1;
                for c in report.claims.iter().filter(|c| c.status == formation_verify::Status::Proved) {
                    proved += 1;
                    *attacked.entry(c.id.clone()).or_default() += 1;
                }
                for f in &falsified {
                    let hole = hole_of(&c, &report, f);
                    let text = print_failure(&c.name, &c.text, f, hole);
                    if let Some(dir) = &save {
                        save_regression(dir, &c, f, hole);
                    }
                    match hole {
                        Some(h) if KNOWN_OPEN_HOLES.contains(&h) => tolerated.push(text),
                        _ => failures.push(text),
                    }
                }
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "soundness: seed {seed}, {cases} files: {rejected} rejected by the language, {refused} refused by verify, {verified} verified ({proved} proved claims attacked), {} falsified in known open holes, {} failures, {secs:.1} s",
        tolerated.len(),
        failures.len()
    );
    println!("  proved and attacked: {attacked:?}");
    for (r, n) in &reasons {
        println!("  rejected ×{n}: {r}");
    }
    for t in &tolerated {
        println!("tolerated (known open hole):\n{t}");
    }
    assert!(
        failures.is_empty(),
        "{} falsified proved claims or panics:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(verified * 4 >= cases, "only {verified} of {cases} generated files were verified");
    assert!(proved > 0, "no proved claim was attacked");
}

/// Writes a falsified case to `dir` (`1`: the regressions directory).
fn save_regression(dir: &str, c: &Case, f: &Falsified, hole: Option<u8>) {
    let dir = if dir == "1" { root().join("tests/soundness/regressions") } else { PathBuf::from(dir) };
    let _ = std::fs::create_dir_all(&dir);
    let slug: String = f.claim.chars().map(|ch| if ch.is_ascii_alphanumeric() { ch } else { '-' }).collect();
    let path = dir.join(format!("{}-{slug}.formation", c.name));
    let h = hole.map_or("NEW".to_string(), |h| h.to_string());
    let header = format!(
        "// soundness regression (hole {h}): {} proved, {} bound {:.6e}, falsifying value {:.6e} at {}\n// claim: {}\n// hole: {h}\n// features: {}\n// s_hints: {:?}\n// t_hints: {:?}\n",
        f.claim,
        f.what,
        f.bound,
        f.value,
        f.at,
        f.claim,
        c.features.join(" "),
        c.s_hints,
        c.t_hints
    );
    let _ = std::fs::write(path, header + &c.text);
}

/// The header lines `// key: value` of a regression file.
fn header(text: &str, key: &str) -> Option<String> {
    text.lines()
        .take_while(|l| l.starts_with("//"))
        .find_map(|l| l.strip_prefix(&format!("// {key}: ")).map(str::to_string))
}

fn floats(s: Option<String>) -> Vec<f64> {
    s.map(|s| {
        s.trim_matches(|c| c == '[' || c == ']').split(',').filter_map(|x| x.trim().parse().ok()).collect()
    })
    .unwrap_or_default()
}

/// Every file under `tests/soundness/regressions/` replayed: its claim (header
/// `// claim: ID`) must no longer be proved and false — rejected by the language,
/// refused, not proved, or proved and not falsified. Files in [`KNOWN_OPEN`] must
/// still fail (their fix is on another branch).
#[test]
fn regressions_are_no_longer_proved_and_false() {
    let dir = root().join("tests/soundness/regressions");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "formation"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    assert!(!files.is_empty(), "no regression files in {}", dir.display());
    let mut problems = Vec::new();
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(path).unwrap();
        let claim = header(&text, "claim").unwrap_or_else(|| panic!("{name}: no `// claim:` header"));
        let (s_hints, t_hints) = (floats(header(&text, "s_hints")), floats(header(&text, "t_hints")));
        let only = Some(soundness::ids::attacked(claim == soundness::ids::LOCAL_RATE));
        let mut verdict = String::new();
        let still = match attack(&name, &text, &s_hints, &t_hints, Effort::FAST, 0, only) {
            Outcome::Verified { falsified, report } => {
                if let Some(c) = report.claims.iter().find(|c| c.id == claim) {
                    verdict =
                        format!("{} ({})", c.status.as_str(), c.reason.as_deref().unwrap_or(&c.summary));
                }
                falsified
                    .into_iter()
                    .filter(|f| soundness::ids::same_claim(&claim, f.claim))
                    .map(|f| f.to_string())
                    .collect::<Vec<_>>()
            }
            Outcome::Panicked(m) => vec![format!("panic: {m}")],
            Outcome::Rejected(e) => {
                verdict = format!("rejected by the language: {e}");
                Vec::new()
            }
            Outcome::Refused => {
                verdict = "refused by verify".into();
                Vec::new()
            }
        };
        let open = KNOWN_OPEN.iter().find(|(f, _)| *f == name);
        match (open, still.is_empty()) {
            (None, false) => {
                problems.push(format!("{name}: {claim} is proved and false again: {}", still.join("; ")))
            }
            (Some((_, hole)), true) => problems.push(format!(
                "{name}: listed in KNOWN_OPEN (hole {hole}) but no longer falsified: remove it from the list"
            )),
            (Some((_, hole)), false) => {
                println!("{name}: still open (hole {hole}, listed in KNOWN_OPEN): {}", still.join("; "))
            }
            (None, true) => println!("{name}: fixed: {claim} {verdict}"),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The oracles can fail: on a real example, every certified number made slightly too
/// strong is falsified, and the true report is not.
#[test]
fn the_oracles_falsify_planted_false_claims() {
    let text = std::fs::read_to_string(root().join("examples/fig4-tuned.formation")).unwrap();
    let text = text.replace("t_end = 30", "t_end = 4");
    let compiled = formation_dsl::compile("fig4-tuned", &text).unwrap();
    let scenario = compiled.scenario().modify(|s| s.formation.safety_radius = Some(0.5));
    let p = Problem::from_scenario(&scenario.unwrap());
    let o = VerifyOptions {
        file: "fig4-tuned".into(),
        samples: Some(SAMPLES),
        seed: Some(1),
        only: None,
        margins: false,
    };
    let report = verify_problem(&p, &o).unwrap();
    let honest = oracles::all(&p, &report, &[], &[], Effort::FAST, 1);
    assert!(honest.is_empty(), "the true report is falsified: {honest:?}");
    use soundness::ids;
    let tweak = |id: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut r = report.clone();
        let c = r.claims.iter_mut().find(|c| c.id == id).unwrap();
        assert_eq!(
            c.status,
            formation_verify::Status::Proved,
            "{id} is not proved on fig4-tuned: {}",
            report.render_human()
        );
        edit(&mut c.evidence);
        r
    };
    let scale = |v: &mut serde_json::Value, f: f64| *v = (v.as_f64().unwrap() * f).into();
    let planted: Vec<(&str, Report)> = vec![
        // 1 % too strong (each is certified within a relative 1e-4 or better).
        (ids::REGULAR, tweak(ids::REGULAR, &|e| scale(&mut e["eps1"], 1.01))),
        (ids::GAIN21, tweak(ids::GAIN21, &|e| scale(&mut e["eps2"], 1.01))),
        (ids::SANITY, tweak(ids::SANITY, &|e| scale(&mut e["closest_desired"]["distance_lower"], 1.01))),
        (ids::LOCAL_RATE, tweak(ids::LOCAL_RATE, &|e| scale(&mut e["alpha"], 1.01))),
        // Below what the start itself shows (every robot starts off its path, turned).
        (ids::BOUNDS, tweak(ids::BOUNDS, &|e| e["robots"][0]["ye"] = 1e-3.into())),
        (ids::BOUNDS, tweak(ids::BOUNDS, &|e| e["robots"][1]["thetae"] = 1e-3.into())),
        (ids::INPUT_BOUNDS, tweak(ids::INPUT_BOUNDS, &|e| e["robots"][2]["v_bound"] = 1e-3.into())),
    ];
    for (id, r) in planted {
        let f = oracles::all(&p, &r, &[], &[], Effort::FAST, 1);
        assert!(f.iter().any(|f| f.claim == id), "a planted false {id} was not falsified: {f:?}");
    }
}

/// The sampled oracle attacks every P of cert.sampled's evidence: the true report of
/// fig4-tuned-sampled passes, and an ultimate-bound component's own P claimed at a ρ a
/// percent below the one it was proved at is falsified (below the frozen radius), as is
/// the rate's.
#[test]
fn the_sampled_oracle_attacks_every_lyapunov_matrix() {
    let text = std::fs::read_to_string(root().join("examples/fig4-tuned-sampled.formation")).unwrap();
    let compiled = formation_dsl::compile("fig4-tuned-sampled", &text).unwrap();
    let p = Problem::from_scenario(compiled.scenario());
    let o = VerifyOptions {
        file: "fig4-tuned-sampled".into(),
        samples: Some(SAMPLES),
        seed: Some(1),
        only: Some(vec![soundness::ids::SAMPLED.to_string()]),
        margins: false,
    };
    let report = verify_problem(&p, &o).unwrap();
    let honest = oracles::all(&p, &report, &[], &[], Effort::FAST, 1);
    assert!(honest.is_empty(), "the true report is falsified: {honest:?}");
    let tweak = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut r = report.clone();
        let c = r.claims.iter_mut().find(|c| c.id == soundness::ids::SAMPLED).unwrap();
        assert_eq!(c.status, formation_verify::Status::Proved, "{}", report.render_human());
        edit(&mut c.evidence);
        r
    };
    let lower = |v: &mut serde_json::Value| *v = (v.as_f64().unwrap() * 0.99).into();
    let own = tweak(&|e| {
        let owns = e["robots"][0]["ultimate_bound_per_unit_d"]["own_p"].as_array_mut().unwrap();
        assert!(!owns.is_empty(), "no component has a P of its own");
        lower(&mut owns[0]["rho"]);
    });
    let rate = tweak(&|e| lower(&mut e["robots"][0]["rho"]));
    for (what, r) in [("an own P", own), ("the rate's P", rate)] {
        let f = oracles::all(&p, &r, &[], &[], Effort::FAST, 1);
        assert!(
            f.iter().any(|f| f.claim == soundness::ids::SAMPLED),
            "{what}'s planted ρ was not falsified: {f:?}"
        );
    }
}
