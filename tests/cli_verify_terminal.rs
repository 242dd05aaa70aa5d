//! End-to-end tests of `formation verify` read in a terminal (tally, folded
//! `not_applicable` claims, width, colour, compact counterexamples) and of
//! `formation simulate --from REPORT --claim ID`, which replays a counterexample.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use approx::assert_relative_eq;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn formation_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_formation"));
    c.args(args).current_dir(root()).env_remove("COLUMNS").env_remove("NO_COLOR");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run formation")
}

fn formation(args: &[&str]) -> Output {
    formation_env(args, &[])
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-vt-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `verify --json` of `file` written to `dir/NAME.json`; the report and its path.
fn report(dir: &Path, file: &str, extra: &[&str]) -> (serde_json::Value, PathBuf) {
    let path = dir.join(format!("{}.json", Path::new(file).file_stem().unwrap().to_str().unwrap()));
    let mut args = vec!["verify", file, "--json", "--out", path.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = formation(&args);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    (serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap(), path)
}

fn claim<'a>(doc: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    doc["claims"].as_array().unwrap().iter().find(|c| c["id"] == id).unwrap()
}

#[test]
fn human_verify_output_has_a_tally_folds_not_applicable_and_fits_the_width() {
    let dir = temp_dir("human");
    let file = "tests/verify/eps-too-large.formation";
    let (doc, _) = report(&dir, file, &["--samples", "2000"]);
    for width in ["70", "100", "140"] {
        let o = formation_env(&["verify", file, "--samples", "2000"], &[("COLUMNS", width)]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let text = stdout(&o);
        let w: usize = width.parse().unwrap();
        for line in text.lines() {
            assert!(line.chars().count() <= w, "wider than {w}: `{line}`");
        }
        assert!(!text.contains('\x1b'), "no colour into a pipe: {text}");
        // The tally counts what the JSON report says.
        let count = |s: &str| doc["claims"].as_array().unwrap().iter().filter(|c| c["status"] == s).count();
        let tally = format!(
            "{} proved, {} held, {} refuted, {} inconclusive, {} not applicable",
            count("proved"),
            count("held"),
            count("refuted"),
            count("inconclusive"),
            count("not_applicable")
        );
        assert!(text.lines().any(|l| l == tally), "{tally} in\n{text}");
        // Every not_applicable claim on the one folded entry, none on a line of its own.
        let folded: String = text
            .lines()
            .skip_while(|l| !l.starts_with("  not_applicable: "))
            .take_while(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        for c in doc["claims"].as_array().unwrap().iter().filter(|c| c["status"] == "not_applicable") {
            let id = c["id"].as_str().unwrap();
            assert!(folded.contains(id), "{id} not folded: {folded}");
            assert_eq!(text.matches(id).count(), 1, "{id} appears once:\n{text}");
        }
        // The counterexample in a compact paragraph: its robots' states, no JSON dump.
        let ce_start = text.find("eq22.s_rate (refuted):").unwrap();
        let details = text[ce_start..].split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(details.contains("counterexample: "), "{details}");
        assert!(details.contains("r3: x = "), "{details}");
        assert!(!details.contains("\"state\""), "{details}");
        assert!(!text.lines().any(|l| l.trim() == "{"), "no pretty-printed JSON:\n{text}");
        assert!(details.contains("--from REPORT.json --claim eq22.s_rate"), "{details}");
        // The result line ends with the exit status the program decided.
        let result = text[text.find("result: not verified: ").expect("result line")..].split_whitespace();
        assert!(result.collect::<Vec<_>>().join(" ").ends_with("(exit 1)"), "{text}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn verify_colours_the_statuses_on_a_terminal_unless_no_color() {
    // `script` gives the program a pseudo-terminal (util-linux); skip without it.
    let Ok(probe) = Command::new("script").args(["-qec", "true", "/dev/null"]).output() else {
        eprintln!("no `script`: skipped");
        return;
    };
    if !probe.status.success() {
        eprintln!("`script` cannot open a pseudo-terminal here: skipped");
        return;
    }
    let bin = env!("CARGO_BIN_EXE_formation");
    let run = |no_color: bool| {
        let cmd = format!("{bin} verify tests/verify/eps-too-large.formation --samples 500");
        let mut c = Command::new("script");
        c.args(["-qec", &cmd, "/dev/null"]).current_dir(root()).env("COLUMNS", "100");
        if no_color {
            c.env("NO_COLOR", "1");
        } else {
            c.env_remove("NO_COLOR");
        }
        String::from_utf8_lossy(&c.output().unwrap().stdout).into_owned()
    };
    let coloured = run(false);
    assert!(coloured.contains("\x1b[1;31mrefuted\x1b[0m"), "{coloured}");
    assert!(coloured.contains("\x1b[1;32mproved\x1b[0m"), "{coloured}");
    // Padding is outside the escape codes: the ids still line up.
    let plain = run(true);
    // The report only: the file's (21) warning before it is a diagnostic on stderr.
    let plain = &plain[plain.find("formation verify ").unwrap()..];
    assert!(!plain.contains("\x1b["), "NO_COLOR: {plain}");
    assert!(plain.contains("refuted      eq21.gain_condition"), "{plain}");
}

/// Per robot (x, y, θ, s) from a counterexample's `robots`.
fn ce_poses(ce: &serde_json::Value) -> Vec<[f64; 4]> {
    ce["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| ["x", "y", "theta", "s"].map(|k| r[k].as_f64().unwrap()))
        .collect()
}

fn first_row(csv: &str) -> (Vec<String>, Vec<f64>) {
    let mut lines = csv.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    let row = lines.next().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    (header, row)
}

fn at(header: &[String], row: &[f64], name: &str) -> f64 {
    row[header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name}"))]
}

#[test]
fn a_kinematic_counterexample_replays_from_its_state_and_the_summary_says_it_fails() {
    let dir = temp_dir("replay-kin");
    let file = "tests/verify/eps-too-large.formation";
    let (doc, path) = report(&dir, file, &["--samples", "2000", "--only", "eq22.s_rate"]);
    let ce = &claim(&doc, "eq22.s_rate")["counterexample"];
    let o = formation(&[
        "simulate",
        file,
        "--from",
        path.to_str().unwrap(),
        "--claim",
        "eq22.s_rate",
        "--t-end",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (header, row) = first_row(&stdout(&o));
    assert_eq!(at(&header, &row, "t"), ce["t"].as_f64().unwrap());
    assert_eq!(at(&header, &row, "s0"), ce["s0"].as_f64().unwrap());
    for (i, pose) in ce_poses(ce).iter().enumerate() {
        for (k, name) in ["x", "y", "theta", "s"].iter().enumerate() {
            assert_eq!(at(&header, &row, &format!("r{}.{name}", i + 1)), pose[k], "r{} {name}", i + 1);
        }
    }
    // The rate the claim judged at the counterexample is the first row's.
    let min_rate = (1..=3).map(|i| at(&header, &row, &format!("r{i}.s_dot"))).fold(f64::INFINITY, f64::min);
    assert_relative_eq!(min_rate, -ce["judged"]["metric"].as_f64().unwrap(), max_relative = 1e-12);
    let err = stderr(&o);
    assert!(err.contains("replay of `eq22.s_rate`"), "{err}");
    assert!(
        err.contains("eq22.s_rate predicts ṡᵢ ≥ 0.000000 for every robot: it failed, min ṡᵢ = -0.050000"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_dynamic_counterexample_replays_with_nu_and_estimates_and_reproduces_verifys_trajectory() {
    let dir = temp_dir("replay-dyn");
    let file = "examples/etsro-experiment1.formation";
    let (doc, path) = report(&dir, file, &["--samples", "200", "--only", "eq37.intended"]);
    let ce = &claim(&doc, "eq37.intended")["counterexample"];
    let o = formation(&["simulate", file, "--from", path.to_str().unwrap(), "--claim", "eq37.intended"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (header, row) = first_row(&stdout(&o));
    for (i, r) in ce["robots"].as_array().unwrap().iter().enumerate() {
        let n = r["robot"].as_str().unwrap();
        assert_eq!(at(&header, &row, &format!("{n}.x")), r["x"].as_f64().unwrap());
        assert_eq!(at(&header, &row, &format!("{n}.v")), r["v"].as_f64().unwrap(), "ν of robot {i}");
        assert_eq!(at(&header, &row, &format!("{n}.omega")), r["omega"].as_f64().unwrap());
        for j in 0..6 {
            let hat = at(&header, &row, &format!("{n}.theta_hat{}", j + 1));
            assert_eq!(hat, r["theta_hat"][j].as_f64().unwrap(), "{n} Θ̂{}", j + 1);
        }
    }
    // verify integrated the same trajectory for (38) on its own, over the file's
    // t_end on its output grid: the worst excess over the bound, and when, agree
    // with the replay's.
    let traj = &ce["trajectory38"];
    let (excess, when) = (traj["max_violation"].as_f64().unwrap(), traj["at_elapsed"].as_f64().unwrap());
    let err = stderr(&o);
    let line = err
        .lines()
        .find(|l| l.starts_with("eq37.intended predicts V₂(t) ≤"))
        .unwrap_or_else(|| panic!("{err}"));
    let by = line.split(" by ").nth(1).unwrap();
    let replay_excess: f64 = by.split_whitespace().next().unwrap().parse().unwrap();
    let replay_t: f64 = by.rsplit("t = ").next().unwrap().parse().unwrap();
    assert_relative_eq!(replay_excess, excess, max_relative = 1e-3);
    assert_relative_eq!(replay_t, when, epsilon = 1e-9);
    // With the dynamics (19) is an identity with coupling terms, not a sign: the
    // replay of a state under that claim does not predict a decrease.
    let as_eq19 = serde_json::json!({ "claims": [{
        "id": "eq19.lyapunov", "status": "refuted", "evidence": {}, "counterexample": ce,
    }]});
    let crafted = dir.join("eq19.json");
    std::fs::write(&crafted, as_eq19.to_string()).unwrap();
    let o = formation(&[
        "simulate",
        file,
        "--from",
        crafted.to_str().unwrap(),
        "--claim",
        "eq19.lyapunov",
        "--t-end",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("eq19.lyapunov predicts the identity V̇ = −Σ("), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a sign"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_counterexample_at_a_later_time_starts_the_run_there() {
    let dir = temp_dir("replay-t0");
    let file = "examples/fig4.formation";
    // The file's own start as a state: from t = 0 the replay is the plain run.
    let plain = formation(&["simulate", file, "--t-end", "1"]);
    let (header, row) = first_row(&stdout(&plain));
    let mut state = Vec::new();
    for i in 1..=3 {
        for k in ["x", "y", "theta", "s"] {
            state.push(at(&header, &row, &format!("r{i}.{k}")));
        }
    }
    state.push(at(&header, &row, "s0"));
    let write = |t: f64| {
        let robots: Vec<serde_json::Value> =
            (1..=3).map(|i| serde_json::json!({ "robot": format!("r{i}") })).collect();
        let doc = serde_json::json!({ "claims": [{
            "id": "eq19.lyapunov", "status": "refuted", "evidence": {},
            "counterexample": { "t": t, "s0": state[12], "state": state, "robots": robots },
        }]});
        let path = dir.join(format!("at-{t}.json"));
        std::fs::write(&path, doc.to_string()).unwrap();
        path
    };
    let from0 = write(0.0);
    let o = formation(&[
        "simulate",
        file,
        "--t-end",
        "1",
        "--from",
        from0.to_str().unwrap(),
        "--claim",
        "eq19.lyapunov",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(o.stdout, plain.stdout, "from the file's own start at t = 0: the plain run");
    assert!(
        stderr(&o).contains("eq19.lyapunov predicts V̇ ≤ 0, so V never increases: it did not"),
        "{}",
        stderr(&o)
    );
    // From t₀ = 3: the same state, the ramp of (20) further on: ṡ₀ scales by
    // (1 − κ1 e^{−κ2 t₀}) / (1 − κ1) with κ1 = 0.5, κ2 = 2.
    let from3 = write(3.0);
    let o = formation(&[
        "simulate",
        file,
        "--t-end",
        "1",
        "--from",
        from3.to_str().unwrap(),
        "--claim",
        "eq19.lyapunov",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (h3, r3) = first_row(&stdout(&o));
    assert_eq!(at(&h3, &r3, "t"), 3.0);
    assert_eq!(stdout(&o).lines().last().unwrap().split(',').next(), Some("4"));
    let ramp = (1.0 - 0.5 * (-6.0f64).exp()) / 0.5;
    assert_relative_eq!(at(&h3, &r3, "s0_dot"), at(&header, &row, "s0_dot") * ramp, max_relative = 1e-12);
    assert!(stderr(&o).contains("the run starts at its counterexample, t = 3"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn replay_errors_are_exit_2_with_their_message() {
    let dir = temp_dir("replay-errors");
    let (_, eps) = report(&dir, "tests/verify/eps-too-large.formation", &["--samples", "500"]);
    let (_, etsro) = report(
        &dir,
        "examples/etsro-experiment1.formation",
        &["--samples", "100", "--only", "eq37.intended"],
    );
    let eps = eps.to_str().unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["tests/verify/eps-too-large.formation", "--from", eps, "--claim", "eq99.nothing"], "has no claim `eq99.nothing`; its claims: assumption1.regular"),
        (&["tests/verify/eps-too-large.formation", "--from", eps, "--claim", "eq19.lyapunov"], "claim `eq19.lyapunov` is held in"),
        (&["tests/verify/eps-too-large.formation", "--from", eps, "--claim", "eq21.gain_condition"], "the counterexample of `eq21.gain_condition` is not a state of the closed loop (it holds eps_omega, limit, omega0, t)"),
        (&["examples/fig4.formation", "--from", etsro.to_str().unwrap(), "--claim", "eq37.intended"], "it is a state of the dynamic loop; the file's controller is kinematic"),
        (&["examples/fig4.formation", "--from", "no/such/report.json", "--claim", "eq19.lyapunov"], "cannot read the report `no/such/report.json`"),
        (&["examples/fig4.formation", "--from", "examples/fig4.formation", "--claim", "eq19.lyapunov"], "not JSON"),
        (&["examples/fig4.formation", "--from", eps], "--claim <ID>"),
        (&["examples/fig4.formation", "--sweep", "k1=1,2", "--from", eps, "--claim", "eq22.s_rate"], "--from applies to a trajectory, not to --sweep"),
    ];
    for (args, message) in cases {
        let o = formation(&[&["simulate"], args].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(message), "{args:?}: expected `{message}` in {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    std::fs::remove_dir_all(dir).ok();
}
