//! End-to-end tests of the `formation` program: exit statuses, outputs, diagnostics.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run formation")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A parsed CSV trajectory: header and numeric rows.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn parse(text: &str) -> Csv {
        let mut lines = text.lines();
        let header = lines.next().expect("header").split(',').map(str::to_string).collect();
        let rows = lines.map(|l| l.split(',').map(|v| v.parse::<f64>().expect("number")).collect()).collect();
        Csv { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))
    }
    fn last(&self, name: &str) -> f64 {
        self.rows.last().unwrap()[self.col(name)]
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn check_summarises_fig4() {
    let o = formation(&["check", "examples/fig4.formation"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("formation \"fig4\" is valid"), "{out}");
    assert!(out.contains("robots: 3"), "{out}");
    assert!(out.contains("gain condition (21) holds"), "{out}");
    assert!(out.contains("1.25"), "{out}");
}

#[test]
fn check_shows_symbolic_derivatives() {
    let o = formation(&["check", "examples/fig4.formation", "--show-derivatives"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("ξ' = ("), "{out}");
    assert!(out.contains("ξ'' = ("), "{out}");
    assert!(out.contains("sin"), "the derivative of cos(0.1 s) has a sine: {out}");
}

#[test]
fn simulate_fig4_tuned_converges_with_robots_in_line() {
    let o = formation(&["simulate", "examples/fig4-tuned.formation", "--format", "csv"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = Csv::parse(&stdout(&o));
    let mut expected = vec!["t".to_string(), "s0".into(), "s0_dot".into(), "V".into()];
    for r in ["r1", "r2", "r3"] {
        for c in ["x", "y", "theta", "s", "s_dot", "xe", "ye", "thetae", "v", "omega"] {
            expected.push(format!("{r}.{c}"));
        }
    }
    assert_eq!(csv.header, expected);
    assert_eq!(csv.rows.len(), 3001);
    assert_eq!(csv.last("t"), 30.0);
    for r in ["r1", "r2", "r3"] {
        for c in ["xe", "ye", "thetae"] {
            let e = csv.last(&format!("{r}.{c}"));
            assert!(e.abs() < 1e-3, "{r}.{c} = {e}");
        }
    }
    // In line on the three sinusoids: same x, one metre apart in y, r2 below r1 below r3.
    let (x1, x2, x3) = (csv.last("r1.x"), csv.last("r2.x"), csv.last("r3.x"));
    assert!((x1 - x2).abs() < 1e-3 && (x1 - x3).abs() < 1e-3, "{x1} {x2} {x3}");
    let (y1, y2, y3) = (csv.last("r1.y"), csv.last("r2.y"), csv.last("r3.y"));
    assert!((y1 - y2 - 1.0).abs() < 2e-3 && (y3 - y1 - 1.0).abs() < 2e-3, "{y1} {y2} {y3}");
    let s0 = csv.last("s0");
    let cos = (0.1 * s0).cos() * 0.5;
    assert!((y1 - cos).abs() < 2e-3, "robot 1 on the centre sinusoid: {y1} vs {cos}");
    let summary = stderr(&o);
    assert!(summary.contains("final errors at t = 30"), "{summary}");
    assert!(summary.contains("path-parameter error"), "{summary}");
    assert!(summary.contains("max V increase"), "{summary}");
}

#[test]
fn simulate_fig4_reproduces_erratum_8() {
    let dir = temp_dir("fig4");
    let out = dir.join("fig4.csv");
    let o = formation(&["simulate", "examples/fig4.formation", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "with --out nothing goes to standard output");
    let csv = Csv::parse(&std::fs::read_to_string(&out).unwrap());
    let ye1 = csv.last("r1.ye");
    assert!((ye1 - 1.4774).abs() < 2e-3, "erratum 8: robot 1's y_e at t = 30 is {ye1}");
    for r in ["r1", "r2", "r3"] {
        assert!(csv.last(&format!("{r}.xe")).abs() < 1e-3);
    }
    // V never increases by more than the integration tolerance.
    let v = csv.col("V");
    let worst = csv.rows.windows(2).map(|w| w[1][v] - w[0][v]).fold(0.0, f64::max);
    assert!(worst < 1e-6, "V increased by {worst}");
    // θ is the integrated heading, θ_e is wrapped.
    for row in &csv.rows {
        let te = row[csv.col("r1.thetae")];
        assert!(te > -std::f64::consts::PI && te <= std::f64::consts::PI);
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn simulate_json_and_t_end_override() {
    let o = formation(&["simulate", "examples/fig4-tuned.formation", "--format", "json", "--t-end", "1.005"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(doc["formation"], "fig4-tuned");
    assert_eq!(doc["robots"], serde_json::json!(["r1", "r2", "r3"]));
    let samples = doc["samples"].as_array().unwrap();
    // 0, 0.01, …, 1.00, then exactly t_end.
    assert_eq!(samples.len(), 102);
    assert_eq!(samples.last().unwrap()["t"], 1.005);
    assert_eq!(samples[0]["robots"][0]["x"], -4.0);
    assert!(doc["summary"]["final_errors"][0]["ye"].is_number());
}

#[test]
fn output_overrides_are_validated() {
    let o = formation(&["simulate", "examples/fig4.formation", "--rtol", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--rtol must be positive and finite, got -1"), "{}", stderr(&o));
}

#[test]
fn malformed_file_gives_positioned_diagnostic_and_exit_2() {
    let o = formation(&["check", "tests/inputs/errors/syntax.formation"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("tests/inputs/errors/syntax.formation:4:"), "file:line:column: {err}");
    assert!(err.contains("controller kinematic { k1 150; k2 = 70 }"), "the line itself: {err}");
    assert!(err.contains('='), "what was expected: {err}");
    assert!(!err.contains("panicked"));
}

/// One file per kind of error of docs/language.md, the exit status and a phrase of the diagnostic.
#[test]
fn every_kind_of_input_error_is_exit_2_with_its_message() {
    let cases: &[(&str, &[&str])] = &[
        ("syntax", &["expected", ":4:"]),
        ("unknown-name", &["centre", "center", ":3:"]),
        ("arity", &["atan2", "2", ":2:"]),
        ("omega0-dip", &["omega0(t) must be positive on [0, t_end], but omega0(50.00", ":7:"]),
        ("start-outside-box", &["starts outside its start_box: y = 3 is not in [1.5, 2.5]", ":4:"]),
        // The header points at the redefinition (line 4), rustc's convention (issue 13).
        (
            "duplicate-robot",
            &["robot `r1` is defined twice", "duplicate-robot.formation:4:7", "defined again here"],
        ),
        ("missing-sync", &["sync"]),
        ("missing-robot", &["robot"]),
        ("out-of-range", &["kappa1 must be in [0, 1), got 1.2", ":5:"]),
        ("not-finite", &["1e999", ":2:"]),
    ];
    for (name, phrases) in cases {
        let file = format!("tests/inputs/errors/{name}.formation");
        for cmd in ["check", "simulate"] {
            let o = formation(&[cmd, &file]);
            assert_eq!(o.status.code(), Some(2), "{cmd} {file}: {}", stderr(&o));
            let err = stderr(&o);
            for p in *phrases {
                assert!(err.contains(p), "{cmd} {file}: expected {p:?} in\n{err}");
            }
            assert!(!err.contains("panicked"), "{err}");
            assert!(stdout(&o).is_empty(), "nothing on standard output after an input error");
        }
    }
}

#[test]
fn io_errors_are_exit_2() {
    let o = formation(&["check", "tests/inputs/no-such-file.formation"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot read `tests/inputs/no-such-file.formation`"), "{}", stderr(&o));
    // An unwritable destination is reported before the run starts.
    let o = formation(&["simulate", "examples/fig4.formation", "--out", "/nonexistent-dir/x.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot write `/nonexistent-dir/x.csv`"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("final errors"), "no run happened");
}

#[test]
fn non_utf8_input_is_exit_2_with_position() {
    let dir = temp_dir("utf8");
    let file = dir.join("bad.formation");
    std::fs::write(&file, b"formation \"x\"\npath p(s) = (s, \xff)\n").unwrap();
    let o = formation(&["check", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not valid UTF-8 text: invalid byte at line 2, column 17"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn usage_errors_are_exit_2() {
    assert_eq!(formation(&["simulate"]).status.code(), Some(2));
    assert_eq!(formation(&["frobnicate"]).status.code(), Some(2));
    let o = formation(&["simulate", "examples/fig4.formation", "--format", "xml"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(formation(&["--help"]).status.code(), Some(0));
}

#[test]
fn numerical_failure_is_exit_3_naming_robot_time_and_quantity() {
    let dir = temp_dir("numerical");
    let out = dir.join("singular.csv");
    let o = formation(&[
        "simulate",
        "tests/inputs/numerical/singular-path.formation",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("numerical failure"), "{err}");
    assert!(err.contains("robot `r1`"), "{err}");
    assert!(err.contains("at t = "), "{err}");
    assert!(!out.exists(), "no half-written output after a failure");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn violated_gain_condition_is_a_warning_not_an_error() {
    let file = "tests/inputs/warnings/eps-too-large.formation";
    let o = formation(&["check", file]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("gain condition (21) is VIOLATED"), "{}", stdout(&o));
    assert!(stderr(&o).contains("(21)"), "a warning on standard error: {}", stderr(&o));
    let o = formation(&["simulate", file]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("(21)"), "{}", stderr(&o));
}

#[test]
fn every_example_checks_and_simulates() {
    let dir = root().join("examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("formation") {
            continue;
        }
        n += 1;
        let rel = Path::new("examples").join(path.file_name().unwrap());
        let rel = rel.to_str().unwrap();
        let o = formation(&["check", rel]);
        assert_eq!(o.status.code(), Some(0), "check {rel}: {}", stderr(&o));
        let o = formation(&["simulate", rel, "--out", "/dev/null"]);
        assert_eq!(o.status.code(), Some(0), "simulate {rel}: {}", stderr(&o));
    }
    assert!(n >= 5, "examples found: {n}");
}

#[test]
fn etsro_dynamic_simulation_writes_torques_and_estimates_and_converges() {
    let o = formation(&[
        "simulate",
        "examples/etsro-experiment1.formation",
        "--t-end",
        "300",
        "--output-step",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = Csv::parse(&stdout(&o));
    for c in ["V2", "r1.tau_r", "r1.tau_l", "r3.theta_hat1", "r3.theta_hat6"] {
        csv.col(c);
    }
    // The ten kinematic columns per robot stay first and in order.
    assert_eq!(&csv.header[..6], &["t", "s0", "s0_dot", "V", "r1.x", "r1.y"]);
    // V₂ never increases; the small experimental gains converge slowly (τ ≈ 90 s for y_e).
    let v2 = csv.col("V2");
    assert!(csv.rows.windows(2).all(|w| w[1][v2] <= w[0][v2] + 1e-6));
    let at_40 = &csv.rows[40];
    let ye40 = at_40[csv.col("r2.ye")].abs();
    assert!(ye40 > 0.1 && ye40 < 0.8, "y_e at t = 40: {ye40}");
    for r in ["r1", "r2", "r3"] {
        for c in ["xe", "ye", "thetae"] {
            let e = csv.last(&format!("{r}.{c}"));
            assert!(e.abs() < 0.05, "{r}.{c} = {e} at t = 300");
        }
    }
}

#[test]
fn a_path_with_a_pole_stops_the_run_with_exit_3() {
    let dir = temp_dir("pole");
    let out = dir.join("pole.csv");
    let o =
        formation(&["simulate", "tests/inputs/numerical/blow-up.formation", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("numerical failure") && err.contains("at t = 0.21"), "{err}");
    assert!(!out.exists(), "no half-written output after a failure");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn plot_writes_every_figure_as_svg_and_png() {
    let dir = temp_dir("plot");
    let o =
        formation(&["plot", "examples/fig4-tuned.formation", "--out", dir.to_str().unwrap(), "--t-end", "5"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for fig in ["overview", "a-paths", "b-xe", "c-ye", "d-thetae", "e-path-parameter-error", "f-velocity"] {
        let svg = std::fs::read_to_string(dir.join(format!("fig4-tuned-{fig}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && (svg.contains("t (s)") || svg.contains("x (m)")), "{fig}");
        if fig != "e-path-parameter-error" {
            assert!(svg.contains("r1") && svg.contains("r3"), "{fig}: one legend entry per robot");
        }
        let png = std::fs::read(dir.join(format!("fig4-tuned-{fig}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{fig}");
    }
    // No temporary files are left behind.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with('.')));
    // Dynamic files add torques and estimates.
    let o = formation(&[
        "plot",
        "examples/etsro-experiment2.formation",
        "--out",
        dir.to_str().unwrap(),
        "--format",
        "svg",
        "--t-end",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let h = std::fs::read_to_string(dir.join("etsro-experiment2-h-estimates.svg")).unwrap();
    assert!(h.contains("damping D11"));
    assert!(dir.join("etsro-experiment2-g-torques.svg").exists());
    // An unusable directory is an I/O error before the run.
    let o = formation(&["plot", "examples/fig4.formation", "--out", "/proc/formation-no"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot write"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn saturated_inputs_never_exceed_the_limits() {
    let o = formation(&["simulate", "tests/inputs/plant/fig4-realistic.formation", "--t-end", "10"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = Csv::parse(&stdout(&o));
    let mut clipped = 0;
    for r in ["r1", "r2", "r3"] {
        let (v, w, vc, wc) = (
            csv.col(&format!("{r}.v")),
            csv.col(&format!("{r}.omega")),
            csv.col(&format!("{r}.v_cmd")),
            csv.col(&format!("{r}.omega_cmd")),
        );
        for row in &csv.rows {
            assert!(row[v].abs() <= 0.5 && row[w].abs() <= 1.5, "{r}: applied ({}, {})", row[v], row[w]);
            if row[vc].abs() > 0.5 || row[wc].abs() > 1.5 {
                clipped += 1;
            } else {
                // Unsaturated: applied as commanded.
                assert_eq!((row[v], row[w]), (row[vc], row[wc]));
            }
        }
    }
    assert!(clipped > 0, "the test file must actually saturate");
    let err = stderr(&o);
    assert!(err.contains("saturated samples per robot: r1 "), "{err}");
    // A safety radius turns the close approach into an event with its time.
    assert!(err.contains("SAFETY: `r1`–`r3` closer than safety_radius = 0.8 from t = "), "{err}");
}

#[test]
fn the_same_seed_reproduces_a_noisy_run_bit_for_bit() {
    let a = formation(&["simulate", "tests/inputs/plant/fig4-realistic.formation", "--t-end", "5"]);
    let b = formation(&["simulate", "tests/inputs/plant/fig4-realistic.formation", "--t-end", "5"]);
    assert_eq!(a.status.code(), Some(0));
    assert_eq!(a.stdout, b.stdout);
    // Another seed gives another run: the noise is really there.
    let src = std::fs::read_to_string(root().join("tests/inputs/plant/fig4-realistic.formation")).unwrap();
    let dir = temp_dir("seed");
    let other = dir.join("seed4.formation");
    std::fs::write(&other, src.replace("seed = 3", "seed = 4")).unwrap();
    let c = formation(&["simulate", other.to_str().unwrap(), "--t-end", "5"]);
    assert_eq!(c.status.code(), Some(0), "{}", stderr(&c));
    assert_ne!(a.stdout, c.stdout);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_etsro_delay_sweep_finds_the_largest_tolerable_delay() {
    let o = formation(&[
        "simulate",
        "examples/etsro-sampled.formation",
        "--sweep",
        "delay=0:0.02:0.001",
        "--format",
        "json",
        "--output-step",
        "0.5",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let largest = doc["largest_converging"].as_f64().expect("some delay converges");
    // About 2 ms with a 5 ms host loop — far below the paper's 100 ms (see the file).
    assert!((0.001..0.005).contains(&largest), "{largest}");
    let points = doc["points"].as_array().unwrap();
    let at = |d: f64| points.iter().find(|p| (p["values"][0].as_f64().unwrap() - d).abs() < 1e-12).unwrap();
    assert_eq!(at(0.001)["converged"], true, "well below the limit");
    assert_eq!(at(0.02)["converged"], false, "far past the limit");
    assert!(stderr(&o).contains("largest delay that still converges"));
}

#[test]
fn sweep_output_does_not_depend_on_formation_threads() {
    let dir = temp_dir("sweep-threads");
    let run = |threads: &str, format: &str| {
        let out = dir.join(format!("sweep-{threads}.{format}"));
        let o = Command::new(env!("CARGO_BIN_EXE_formation"))
            .args(["simulate", "examples/fig4-tuned.formation", "--sweep", "k1=0.5:4:0.5", "--t-end", "4"])
            .args(["--output-step", "0.1", "--format", format, "--out", out.to_str().unwrap()])
            .env("FORMATION_THREADS", threads)
            .current_dir(root())
            .output()
            .expect("run formation");
        assert_eq!(o.status.code(), Some(0), "FORMATION_THREADS={threads}: {}", stderr(&o));
        (std::fs::read(&out).unwrap(), o.stderr)
    };
    for format in ["csv", "json"] {
        let (serial, serial_err) = run("1", format);
        let text = String::from_utf8_lossy(&serial).into_owned();
        if format == "csv" {
            assert_eq!(text.lines().count(), 9, "{text}");
        } else {
            let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(doc["points"].as_array().unwrap().len(), 8, "{text}");
        }
        for threads in ["2", "3", "8"] {
            let (parallel, parallel_err) = run(threads, format);
            assert_eq!(parallel, serial, "{format}, FORMATION_THREADS={threads}");
            assert_eq!(parallel_err, serial_err, "{format}, FORMATION_THREADS={threads}");
        }
    }
    let o = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(["simulate", "examples/fig4-tuned.formation", "--sweep", "k1=1:2:1"])
        .env("FORMATION_THREADS", "-1")
        .current_dir(root())
        .output()
        .expect("run formation");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("FORMATION_THREADS = `-1`"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sweep_input_errors_are_exit_2() {
    let o = formation(&["simulate", "examples/fig4.formation", "--sweep", "colour=0:1:1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot sweep `colour`"), "{}", stderr(&o));
    let o = formation(&["simulate", "examples/fig4.formation", "--sweep", "delay=0:0.1:0.05"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`delay` needs `sample_period`"), "{}", stderr(&o));
    let o = formation(&["simulate", "examples/fig4.formation", "--sweep", "k1=-1:1:1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("k1 must be positive, got -1"), "{}", stderr(&o));
}
