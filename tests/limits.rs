//! Unbounded work from a tiny or huge setting (issue 12, hole 6): every refusal's
//! message and exit status through the binary, each run under a time limit so that a
//! regression fails instead of hanging CI; and a long `simulate --out` or `verify`
//! killed by SIGTERM or SIGINT stops through its cancel flag (it says where) and
//! leaves no temporary file behind.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Exit status and stderr of one run, failing the test after 20 s (a hang check, not
/// a timing: every refusal here happens before any work).
fn run(args: &[&str]) -> (Option<i32>, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn formation");
    wait_for(child, &format!("{args:?}"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-limits-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A one-robot file with `extra` appended, written to a fresh directory.
fn file(name: &str, extra: &str) -> (PathBuf, String) {
    let dir = temp_dir(name);
    let path = dir.join("f.formation");
    std::fs::write(
        &path,
        format!(
            "formation \"t\"\npath p(s) = (s, 0)\nrobot r {{ path = p; start = (0, 1, 0) }}\n\
             controller kinematic {{ k1 = 1; k2 = 1 }}\nsync {{ eps_omega = 0.1; omega0(t) = 1 }}\n{extra}"
        ),
    )
    .unwrap();
    let shown = path.display().to_string();
    (dir, shown)
}

/// Exit status 2 with `expected` in the message, and nothing left in `dir` but the file.
fn assert_refused(args: &[&str], expected: &str, dir: Option<&PathBuf>) {
    let (code, err) = run(args);
    assert_eq!(code, Some(2), "{args:?}: {err}");
    let flat = err.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(flat.contains(expected), "{args:?}: expected `{expected}` in\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    if let Some(dir) = dir {
        let left: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 1, "{args:?} left {left:?}");
    }
}

#[test]
fn output_step_in_the_file_is_refused_at_the_setting() {
    let (dir, f) = file("output_step", "simulate { output_step = 1e-300 }\n");
    let out = dir.join("traj.csv").display().to_string();
    for cmd in [vec!["check", &f], vec!["simulate", &f, "--out", &out], vec!["plot", &f, "--out", &out]] {
        assert_refused(
            &cmd,
            "t_end / output_step = 30 / 1e-300 asks for 3e301 output samples, above the cap of 10000000",
            Some(&dir),
        );
    }
    // Positioned: file:line:column of the value.
    let (_, err) = run(&["simulate", &f]);
    assert!(err.contains("f.formation:6:26"), "{err}");
}

#[test]
fn output_step_flag_is_refused_by_name() {
    assert_refused(
        &["simulate", "examples/fig4.formation", "--output-step", "1e-300"],
        "--output-step: t_end / output_step = ",
        None,
    );
    assert_refused(
        &["simulate", "examples/fig4.formation", "--output-step", "1e-300"],
        "output samples, above the cap of 10000000; choose a larger --output-step or a smaller --t-end",
        None,
    );
}

#[test]
fn t_end_flag_is_refused_by_name() {
    let dir = temp_dir("t_end_flag");
    let out = dir.join("figs").display().to_string();
    assert_refused(
        &["simulate", "examples/fig4.formation", "--t-end", "1e300"],
        "--t-end: t_end / output_step = 1e300 / 0.01",
        None,
    );
    assert_refused(
        &["plot", "examples/fig4.formation", "--t-end", "1e300", "--out", &out],
        "--t-end: t_end / output_step",
        None,
    );
    assert_refused(
        &["simulate", "examples/fig4.formation", "--t-end", "1e6", "--output-step", "0.01"],
        "--t-end and --output-step: t_end / output_step = 1000000 / 0.01 asks for 1.0000e8 output samples",
        None,
    );
}

#[test]
fn rtol_flag_below_resolution_is_refused() {
    assert_refused(
        &["simulate", "examples/fig4.formation", "--rtol", "1e-20"],
        "--rtol must be in [1e-14, 1)",
        None,
    );
}

#[test]
fn sample_period_in_the_file_is_refused() {
    let (dir, f) = file("sample_period", "simulate { sample_period = 1e-9 }\n");
    let out = dir.join("traj.csv").display().to_string();
    assert_refused(
        &["simulate", &f, "--out", &out],
        "t_end / sample_period = 30 / 1e-9 asks for 3e10 controller updates, above the cap of 10000000",
        Some(&dir),
    );
}

#[test]
fn sweep_with_a_tiny_step_is_refused() {
    assert_refused(
        &["simulate", "examples/fig4.formation", "--sweep", "k1=0.1:1:1e-300"],
        "9.0000e299 points; a sweep may have at most 10000",
        None,
    );
}

#[test]
fn sweep_points_are_bounded_work_each() {
    assert_refused(
        &["simulate", "examples/fig4.formation", "--sweep", "t_end=1e6:2e6:1e6"],
        "--sweep t_end=1000000: output samples t_end / output_step: 1.0000e8 exceeds the cap of 10000000",
        None,
    );
    assert_refused(
        &["simulate", "examples/etsro-sampled.formation", "--sweep", "sample_period=1e-9:1e-9:1"],
        "controller updates t_end / sample_period",
        None,
    );
}

#[test]
fn verify_samples_flag_is_capped() {
    assert_refused(
        &["verify", "examples/fig4.formation", "--samples", "10000001"],
        "--samples 10000001 is above the cap of 10000000 cases per sampled claim",
        None,
    );
}

/// Waits for `child` (failing after 20 s: a hang check, not a timing) and returns its
/// exit code and stderr.
fn wait_for(mut child: std::process::Child, what: &str) -> (Option<i32>, String) {
    let mut err = child.stderr.take().unwrap();
    let err_t = std::thread::spawn(move || {
        let mut s = Vec::new();
        err.read_to_end(&mut s).ok();
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if start.elapsed() > Duration::from_secs(20) {
            child.kill().ok();
            panic!("formation did not finish within 20 s ({what})");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    (status.code(), String::from_utf8_lossy(&err_t.join().unwrap()).into_owned())
}

/// A long `simulate --out` killed by `signal` leaves neither the target nor its
/// temporary file, and exits with 128 + the signal number; it stopped through the
/// cancel flag the integrator checks (the message names the time reached), not by
/// the fallback exit.
fn killed_run_leaves_no_temporary_file(signal: &str, code: i32) {
    let dir = temp_dir(&format!("kill-{signal}"));
    let out = dir.join("traj.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["simulate", "examples/fig4.formation", "--t-end", "90000", "--out"])
        .arg(&out)
        .current_dir(root())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn formation");
    // Wait until the temporary file exists and has data (the run is under way).
    let start = Instant::now();
    let tmp_written = || {
        std::fs::read_dir(&dir).unwrap().any(|e| {
            let e = e.unwrap();
            e.file_name().to_string_lossy().contains(".tmp-") && e.metadata().is_ok_and(|m| m.len() > 0)
        })
    };
    while !tmp_written() {
        assert!(start.elapsed() < Duration::from_secs(20), "no temporary file appeared");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it was killed");
        std::thread::sleep(Duration::from_millis(10));
    }
    let pid = child.id().to_string();
    let sent = Command::new("kill").args([&format!("-{signal}"), &pid]).status().expect("run kill");
    assert!(sent.success());
    let (status, err) = wait_for(child, &format!("SIG{signal}"));
    assert_eq!(status, Some(code), "{err}");
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "SIG{signal} left {left:?}");
    let said = format!("error: interrupted by SIG{signal}: the simulation was cancelled at t = ");
    assert!(err.contains(&said) && err.trim_end().ends_with("; nothing was written"), "{err}");
}

#[test]
fn sigint_stops_verify_inside_a_claim_with_no_report() {
    let dir = temp_dir("kill-verify");
    let out = dir.join("report.json");
    let child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["verify", "examples/fig4.formation", "--samples", "10000000", "--out"])
        .arg(&out)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn formation");
    // The handler is installed first thing; ten million cases per claim take minutes.
    std::thread::sleep(Duration::from_secs(1));
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().expect("run kill").success());
    let (status, err) = wait_for(child, "SIGINT");
    assert_eq!(status, Some(130), "{err}");
    assert!(err.contains("error: interrupted by SIGINT: cancelled at claim `"), "{err}");
    assert!(err.trim_end().ends_with("`: no report"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "SIGINT left {left:?}");
}

#[test]
fn sigterm_removes_the_temporary_file() {
    killed_run_leaves_no_temporary_file("TERM", 143);
}

#[test]
fn sigint_removes_the_temporary_file() {
    killed_run_leaves_no_temporary_file("INT", 130);
}
