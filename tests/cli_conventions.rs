//! End-to-end tests of the conventions of issue 13: closed pipes, write errors,
//! colour, `--quiet`, output-format inference, completions and the man page,
//! JSON diagnostics.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_formation"));
    c.current_dir(root()).env_remove("NO_COLOR").env_remove("CLICOLOR_FORCE");
    c
}

fn formation(args: &[&str]) -> Output {
    bin().args(args).output().expect("run formation")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("formation-conv-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A trajectory of about 900 kB (CSV), far more than a pipe holds.
const LONG: &str = "tests/inputs/pipe/long-output.formation";

/// Runs `args`, reads `keep` bytes of standard output, closes it, and waits at most
/// 5 s: returns the exit status and standard error, or panics on a hang.
fn close_after(args: &[&str], keep: usize) -> (Option<i32>, String) {
    let mut child =
        bin().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn formation");
    let mut out = child.stdout.take().expect("stdout");
    let mut buf = vec![0u8; keep];
    let _ = out.read_exact(&mut buf);
    drop(out);
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut err = String::new();
            let _ = child.stderr.take().expect("stderr").read_to_string(&mut err);
            return (status.code(), err);
        }
        if start.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("`formation {}` still running 5 s after its reader closed the pipe", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_closed_pipe_ends_simulate_promptly_and_quietly_200_times() {
    // The reader closes at varying points, from before the header to mid-stream:
    // the formatter thread and the writer race differently each time (issue 13:
    // this hung most times).
    for i in 0..200usize {
        let keep = (i * 7919) % 120_000;
        let format = if i % 4 == 3 { "json" } else { "csv" };
        let (code, err) = close_after(&["simulate", LONG, "--format", format], keep);
        assert_eq!(code, Some(0), "run {i} (keep {keep} bytes, {format}): {err}");
        assert!(err.is_empty(), "run {i}: a closed pipe is not an error worth a message:\n{err}");
    }
}

#[test]
fn a_closed_pipe_ends_every_subcommand_with_status_0() {
    let runs: [&[&str]; 7] = [
        &["check", "examples/fig4.formation"],
        &["check", "examples/fig4.formation", "--json"],
        &["verify", "examples/fig4.formation", "--samples", "20", "--only", "assumption1.regular"],
        &["verify", "examples/fig4.formation", "--samples", "20", "--only", "assumption1.regular", "--json"],
        &["simulate", LONG, "--sweep", "k1=1:3:1", "--t-end", "0.5"],
        &["completions", "bash"],
        &["man"],
    ];
    for args in runs {
        let (code, err) = close_after(args, 0);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked") && !err.contains("cannot write"), "{args:?}: {err}");
    }
}

#[test]
fn other_write_errors_keep_their_message_and_exit_2() {
    if !std::path::Path::new("/dev/full").exists() {
        return;
    }
    for args in [
        &["simulate", LONG, "--out", "/dev/full"][..],
        &["simulate", LONG, "--out", "/dev/full", "--format", "json"][..],
    ] {
        let o = formation(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("No space left on device"), "{args:?}: {}", stderr(&o));
    }
    // Standard output on a full device.
    let full = std::fs::File::options().write(true).open("/dev/full").expect("/dev/full");
    let o = bin().args(["check", "examples/fig4.formation"]).stdout(full).output().expect("run");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot write standard output"), "{}", stderr(&o));
}

// ---- colour and progress, in a pseudo-terminal ----

/// Runs the program with `args` in a pseudo-terminal (util-linux `script`), standard
/// error included in what it returns; `None` when `script` is not installed.
fn in_pty(args: &[&str], env: &[(&str, &str)]) -> Option<String> {
    let quote = |a: &str| format!("'{}'", a.replace('\'', r"'\''"));
    let mut line = quote(env!("CARGO_BIN_EXE_formation"));
    for a in args {
        line += " ";
        line += &quote(a);
    }
    let mut c = Command::new("script");
    c.args(["-qec", &line, "/dev/null"])
        .current_dir(root())
        .env_remove("NO_COLOR")
        .env_remove("CLICOLOR_FORCE");
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.stdin(Stdio::null()).output().ok()?;
    o.status.code()?;
    Some(String::from_utf8_lossy(&o.stdout).into_owned())
}

const ANSI: &str = "\x1b[";
const BAD: &str = "tests/inputs/errors/unknown-name.formation";

#[test]
fn colour_on_a_terminal_follows_color_then_no_color() {
    let Some(plain_tty) = in_pty(&["check", BAD], &[]) else {
        eprintln!("skipped: no `script` (util-linux) for a pseudo-terminal");
        return;
    };
    assert!(plain_tty.contains("unknown path") || plain_tty.contains("unknown name"), "{plain_tty}");
    assert!(plain_tty.contains(ANSI), "a terminal gets colour by default:\n{plain_tty}");
    let no_color = in_pty(&["check", BAD], &[("NO_COLOR", "1")]).expect("pty");
    assert!(!no_color.contains(ANSI), "NO_COLOR is honoured (issue 13):\n{no_color}");
    let forced = in_pty(&["check", BAD, "--color", "always"], &[("NO_COLOR", "1")]).expect("pty");
    assert!(forced.contains(ANSI), "--color beats NO_COLOR:\n{forced}");
    let never = in_pty(&["--color", "never", "check", BAD], &[]).expect("pty");
    assert!(!never.contains(ANSI), "--color never, before the subcommand:\n{never}");
}

#[test]
fn clicolor_force_colours_a_pipe_unless_no_color() {
    let o = bin().args(["check", BAD]).env("CLICOLOR_FORCE", "1").output().expect("run");
    assert!(stderr(&o).contains(ANSI), "{}", stderr(&o));
    let o = bin().args(["check", BAD]).env("CLICOLOR_FORCE", "1").env("NO_COLOR", "1").output().expect("run");
    assert!(!stderr(&o).contains(ANSI), "{}", stderr(&o));
    let o = formation(&["check", BAD]);
    assert!(!stderr(&o).contains(ANSI), "a pipe gets no colour:\n{}", stderr(&o));
}

#[test]
fn progress_on_a_terminal_for_simulate_and_tune_and_quiet_silences_it() {
    let Some(sim) = in_pty(&["simulate", LONG, "--out", "/dev/null"], &[]) else {
        eprintln!("skipped: no `script` (util-linux) for a pseudo-terminal");
        return;
    };
    assert!(sim.contains("simulate █"), "{sim}");
    assert!(sim.contains("final errors"), "{sim}");
    let quiet = in_pty(&["simulate", LONG, "--out", "/dev/null", "--quiet"], &[]).expect("pty");
    assert!(!quiet.contains('█') && !quiet.contains("final errors"), "{quiet}");
    let tune = in_pty(&["tune", LONG], &[]).expect("pty");
    assert!(tune.contains("tune: working…"), "{tune}");
    assert!(tune.contains("k1 = "), "{tune}");
    let quiet = in_pty(&["-q", "tune", LONG], &[]).expect("pty");
    assert!(!quiet.contains("working…"), "{quiet}");
    // Not a terminal: no progress line.
    let o = formation(&["tune", LONG]);
    assert!(!stderr(&o).contains("working"), "{}", stderr(&o));
}

#[test]
fn quiet_drops_the_summary_but_not_the_output_or_warnings() {
    for args in [
        &["simulate", "tests/inputs/warnings/eps-too-large.formation", "--quiet"][..],
        &["--quiet", "simulate", "tests/inputs/warnings/eps-too-large.formation"][..],
    ] {
        let o = formation(args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(stdout(&o).starts_with("t,s0,s0_dot,V"), "{args:?}");
        let err = stderr(&o);
        assert!(!err.contains("final errors"), "{args:?}: {err}");
        assert!(err.contains("gain condition (21)"), "warnings stay: {err}");
    }
}

// ---- output formats ----

#[test]
fn out_extension_chooses_the_format() {
    let dir = temp_dir("ext");
    let json = dir.join("run.json");
    let o = formation(&["simulate", LONG, "--t-end", "0.1", "--out", json.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).expect("--out x.json writes JSON");
    assert!(doc["samples"].is_array());
    let csv = dir.join("run.CSV");
    let o = formation(&["simulate", LONG, "--t-end", "0.1", "--out", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(std::fs::read_to_string(&csv).unwrap().starts_with("t,s0,s0_dot,V"));
    // An unknown extension needs --format.
    let txt = dir.join("run.txt");
    let o = formation(&["simulate", LONG, "--t-end", "0.1", "--out", txt.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot tell the output format"), "{}", stderr(&o));
    assert!(!txt.exists());
    let o =
        formation(&["simulate", LONG, "--t-end", "0.1", "--out", txt.to_str().unwrap(), "--format", "json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(std::fs::read_to_string(&txt).unwrap().starts_with('{'));
    // verify: `.json` means --json, `.txt` the readable report, others need --json.
    let only = ["--samples", "20", "--only", "assumption1.regular"];
    let report = dir.join("report.json");
    let mut args = vec!["verify", "examples/fig4.formation", "--out", report.to_str().unwrap()];
    args.extend(only);
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).expect("JSON");
    assert!(formation_verify::schema::validate_report(&doc).is_empty());
    let other = dir.join("report.dat");
    let mut args = vec!["verify", "examples/fig4.formation", "--out", other.to_str().unwrap()];
    args.extend(only);
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot tell the report format"), "{}", stderr(&o));
}

#[test]
fn verify_samples_zero_is_a_usage_error() {
    // Was "min ṡᵢ = NaN ≥ …" and exit 1.
    let o = formation(&["verify", "examples/fig4.formation", "--samples", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--samples"), "{}", stderr(&o));
    assert!(!stdout(&o).contains("NaN"));
}

// ---- completions and the man page ----

#[test]
fn completions_for_every_shell_and_a_man_page() {
    for shell in ["bash", "zsh", "fish", "powershell", "elvish"] {
        let o = formation(&["completions", shell]);
        assert_eq!(o.status.code(), Some(0), "{shell}: {}", stderr(&o));
        let script = stdout(&o);
        for word in ["formation", "simulate", "verify", "--message-format"] {
            assert!(script.contains(word), "{shell} script lacks {word}");
        }
    }
    let o = formation(&["man"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let page = stdout(&o);
    assert!(page.contains(".TH formation"), "{}", &page[..page.len().min(300)]);
    assert!(page.contains("completions") && page.contains("\\-\\-color"), "{page}");
}

#[test]
fn the_readme_completion_and_man_commands_run() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README");
    let commands: Vec<&str> = readme
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("formation completions ") || l.starts_with("formation man"))
        .collect();
    assert!(commands.len() >= 2, "README shows completions and man: {commands:?}");
    for line in commands {
        // Up to a redirection or pipe: the command itself.
        let cmd = line.split(['>', '|']).next().unwrap().trim();
        let args: Vec<&str> = cmd.split_whitespace().skip(1).collect();
        let o = formation(&args);
        assert_eq!(o.status.code(), Some(0), "README: `{line}`: {}", stderr(&o));
        assert!(!o.stdout.is_empty(), "{line}");
    }
    assert!(readme.contains("cargo install --path ."), "README has an Install section");
}

// ---- JSON diagnostics ----

fn json_lines(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not one JSON object per line: {e}: {l}")))
        .collect()
}

#[test]
fn message_format_json_writes_one_valid_object_per_diagnostic() {
    let dir = root().join("tests/inputs/errors");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.push(root().join("tests/inputs/warnings/eps-too-large.formation"));
    files.push(root().join("no-such-file.formation"));
    for f in files {
        let o = formation(&["--message-format", "json", "check", f.to_str().unwrap()]);
        let lines = json_lines(&stderr(&o));
        assert!(!lines.is_empty(), "{}", f.display());
        for d in &lines {
            let errors = formation_verify::schema::validate_diagnostic(d);
            assert!(errors.is_empty(), "{}: {errors:?}\n{d}", f.display());
        }
    }
}

#[test]
fn json_diagnostic_fields_count_characters() {
    let dir = temp_dir("json-diag");
    let f = dir.join("unicode.formation");
    // `é` is two bytes: the column of `kl` counts it as one character.
    std::fs::write(
        &f,
        "formation \"é\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller kinematic { k2 = 1; /*é*/ kl = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n"
            .replace("/*é*/ ", ""),
    )
    .unwrap();
    let o = formation(&["check", f.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(2));
    let lines = json_lines(&stderr(&o));
    assert_eq!(lines.len(), 1, "no cascade after the suggestion: {lines:?}");
    let d = &lines[0];
    assert_eq!(d["file"], f.to_str().unwrap());
    assert_eq!(d["severity"], "error");
    assert_eq!(d["code"], "formation::unknown_name");
    assert_eq!(d["message"], "unknown setting `kl` in `controller kinematic`");
    assert_eq!(d["help"], "did you mean `k1`?");
    assert_eq!((d["line"].as_u64(), d["column"].as_u64()), (Some(4), Some(32)));
    assert_eq!((d["end_line"].as_u64(), d["end_column"].as_u64()), (Some(4), Some(34)));
    assert_eq!(d["labels"][0]["message"], "not defined");
    // --json: a summary object on standard output too.
    let summary: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("summary");
    assert_eq!(summary["valid"], false);
    assert_eq!(summary["errors"], 1);
    // Columns in characters, not bytes: a line with `é` before the error.
    let g = dir.join("unicode2.formation");
    std::fs::write(&g, "formation \"é\" x\n").unwrap();
    let o = formation(&["--message-format", "json", "check", g.to_str().unwrap()]);
    let d = &json_lines(&stderr(&o))[0];
    assert_eq!(d["column"].as_u64(), Some(15), "{d}");
}

#[test]
fn check_json_prints_a_summary_object() {
    let o = formation(&["check", "examples/fig4.formation", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(s["valid"], true);
    assert_eq!(s["formation"], "fig4");
    assert_eq!(s["robots"].as_array().map(Vec::len), Some(3));
    assert_eq!(s["simulate"]["method"], "auto");
}

#[test]
fn check_json_shows_the_sampled_settings_as_written() {
    let sampled = |file: &str| {
        let o = formation(&["check", file, "--json"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
        s["sampled"].clone()
    };
    let nulls = serde_json::json!({ "sample_period": null, "delay": null, "noise": null, "seed": null });
    assert_eq!(sampled("examples/fig4.formation"), nulls);
    // `simulate { ...; sample_period = 0.005; delay = 0.001 }`: no noise, no seed written.
    let etsro = serde_json::json!({ "sample_period": 0.005, "delay": 0.001, "noise": null, "seed": null });
    assert_eq!(sampled("examples/etsro-sampled.formation"), etsro);
    let dir = temp_dir("sampled");
    let f = dir.join("seeded.formation");
    let text = std::fs::read_to_string(root().join("examples/fig4.formation")).unwrap().replace(
        "simulate { t_end = 30; output_step = 0.01 }",
        "simulate { t_end = 30; output_step = 0.01; sample_period = 0.01; noise = (0.001, 0.002); seed = 4 }",
    );
    assert!(text.contains("seed = 4"));
    std::fs::write(&f, text).unwrap();
    let seeded =
        serde_json::json!({ "sample_period": 0.01, "delay": null, "noise": [0.001, 0.002], "seed": 4 });
    assert_eq!(sampled(f.to_str().unwrap()), seeded);
    // The text summary gives the values the run uses: the delay defaults to 0.
    let out = stdout(&formation(&["check", f.to_str().unwrap()]));
    assert!(
        out.contains(
            "sampled-data control: sample_period = 0.01 s, delay = 0 s, noise σ_xy = 0.001 m, σ_θ = 0.002 rad, seed = 4"
        ),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

// ---- check shows what the file builds ----

#[test]
fn check_shows_controller_limits_sampling_and_speeds() {
    let o = formation(&["check", "examples/fig4.formation"]);
    let out = stdout(&o);
    // Was `method = Auto` (Debug spelling).
    assert!(out.contains("method = auto"), "{out}");
    // |ξ'(2)| ω₀ for r1 of Fig. 4: ξ' = (0.1, −0.05 sin(0.2)), ω₀ = 5.
    let speed = (0.1f64.powi(2) + (0.05 * 0.2f64.sin()).powi(2)).sqrt() * 5.0;
    assert!(out.contains(&format!("ω₀(0) = {speed:.6} m/s")), "{speed:.6}\n{out}");
    assert!(out.contains("controller: kinematic"), "{out}");
    let o = formation(&["check", "examples/etsro-experiment1.formation"]);
    let out = stdout(&o);
    for needle in ["controller: dynamic", "K1 = diag(", "model (true plant): r = ", "adapt: gain Γ = diag("]
    {
        assert!(out.contains(needle), "{needle}\n{out}");
    }
    let out = stdout(&formation(&["check", "examples/etsro-sampled.formation"]));
    assert!(out.contains("sampled-data control: sample_period = "), "{out}");
    let out = stdout(&formation(&["check", "examples/etsro-limits.formation"]));
    assert!(out.contains("limits: v_max = "), "{out}");
}

#[test]
fn check_warns_about_a_start_where_the_path_is_not_regular() {
    let dir = temp_dir("cusp");
    let f = dir.join("cusp0.formation");
    let text = std::fs::read_to_string(root().join("tests/verify/cusp.formation")).unwrap();
    std::fs::write(&f, text.replace("s_start = -2", "s_start = 0")).unwrap();
    let o = formation(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "a warning, not an error: {}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("Assumption 1") && err.contains("not regular at its start parameter s = 0"),
        "{err}"
    );
    assert!(err.contains("cusp0.formation:7:"), "points at the robot's path line: {err}");
}

#[test]
fn sweep_gives_the_gain_condition_warning_as_simulate_does() {
    let o = formation(&[
        "simulate",
        "tests/inputs/warnings/eps-too-large.formation",
        "--sweep",
        "k1=1:2:1",
        "--t-end",
        "0.2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("gain condition (21) is violated"), "{}", stderr(&o));
    // Sweeping ε_ω itself: the values that violate (21) are named.
    let o = formation(&["simulate", LONG, "--sweep", "eps_omega=0.1:0.5:0.2", "--t-end", "0.2"]);
    let err = stderr(&o);
    assert!(err.contains("violated at eps_omega=0.3, eps_omega=0.5"), "{err}");
}

#[test]
fn byte_order_mark_is_skipped() {
    let dir = temp_dir("bom");
    let f = dir.join("bom.formation");
    let text = std::fs::read_to_string(root().join("examples/fig4.formation")).unwrap();
    std::fs::write(&f, format!("\u{feff}{text}")).unwrap();
    let o = formation(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
