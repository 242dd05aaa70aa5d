//! End-to-end tests of the notebook-ready outputs of `formation simulate`: the wide
//! and long CSV layouts, robot names in JSON, the `--meta` document, the README's
//! pandas and MATLAB recipes; and of the sweeps (grids, lists, seeds, tolerance).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use approx::assert_relative_eq;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn formation(args: &[&str]) -> Output {
    formation_in(&root(), args)
}

fn formation_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation")).args(args).current_dir(dir).output().expect("run formation")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-outputs-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A CSV table as text fields: header and rows (no quoting: the writer never quotes).
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn parse(text: &str) -> Table {
        let mut lines = text.lines();
        let header = lines.next().expect("header").split(',').map(str::to_string).collect();
        let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
        Table { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }
    fn num(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)]
            .parse()
            .unwrap_or_else(|_| panic!("{name} at row {row} is not a number"))
    }
}

#[test]
fn long_rows_hold_the_same_values_as_the_wide_columns() {
    for file in ["examples/fig4-tuned.formation", "examples/etsro-experiment1.formation"] {
        let args = ["simulate", file, "--t-end", "0.5", "--output-step", "0.1"];
        let wide = formation(&args);
        assert_eq!(wide.status.code(), Some(0), "{}", stderr(&wide));
        let long = formation(&[&args[..], &["--layout", "long"]].concat());
        assert_eq!(long.status.code(), Some(0), "{}", stderr(&long));
        let (wide, long) = (Table::parse(&stdout(&wide)), Table::parse(&stdout(&long)));
        let robots = ["r1", "r2", "r3"];
        assert_eq!(long.rows.len(), wide.rows.len() * robots.len(), "{file}");
        let globals = long.col("robot");
        assert_eq!(&long.header[..4], ["t", "s0", "s0_dot", "V"]);
        // The robot's columns: the wide ones of r1, prefix removed, in the same order.
        let r1: Vec<String> =
            wide.header.iter().filter_map(|h| h.strip_prefix("r1.").map(str::to_string)).collect();
        assert_eq!(long.header[globals + 1..], r1[..], "{file}");
        for (k, row) in long.rows.iter().enumerate() {
            let (w, name) = (k / robots.len(), robots[k % robots.len()]);
            assert_eq!(row[globals], name);
            for (j, h) in long.header.iter().enumerate() {
                if j == globals {
                    continue;
                }
                let wide_name = if j < globals { h.clone() } else { format!("{name}.{h}") };
                // The same text: the same double, printed the same way.
                assert_eq!(row[j], wide.rows[w][wide.col(&wide_name)], "{file} row {k} {h}");
            }
        }
    }
    let o = formation(&["simulate", "examples/fig4.formation", "--layout", "long", "--format", "json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--layout long applies to CSV output"), "{}", stderr(&o));
}

#[test]
fn the_rate_columns_are_the_derivatives_of_the_parameters() {
    // Ideal loop: s0_dot and NAME.s_dot are the rates of s0 and NAME.s (central
    // differences on a fine grid agree to the step's order).
    let o =
        formation(&["simulate", "examples/fig4-tuned.formation", "--t-end", "2", "--output-step", "0.001"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = Table::parse(&stdout(&o));
    for k in [100, 500, 1500] {
        for (p, rate) in [("s0", "s0_dot"), ("r1.s", "r1.s_dot"), ("r3.s", "r3.s_dot")] {
            let diff = (t.num(k + 1, p) - t.num(k - 1, p)) / 0.002;
            assert_relative_eq!(diff, t.num(k, rate), max_relative = 1e-4);
        }
    }
    // Sampled-data run (period 0.05, output every 0.01): between two updates the
    // rates are held, so sᵢ and s₀ grow exactly linearly at the written rate.
    let o = formation(&["simulate", "tests/inputs/plant/fig4-realistic.formation", "--t-end", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = Table::parse(&stdout(&o));
    let mut checked = 0;
    for k in 0..t.rows.len() - 1 {
        let (t0, t1) = (t.num(k, "t"), t.num(k + 1, "t"));
        // Both inside one period (0.05 j, 0.05 (j + 1)]: a sample at the end of a
        // period shows the rates held over it.
        let period = |t: f64| (t / 0.05 - 1e-9).ceil();
        if t0 == 0.0 || period(t0) != period(t1) {
            continue;
        }
        for (p, rate) in [("s0", "s0_dot"), ("r2.s", "r2.s_dot")] {
            assert_eq!(t.num(k, rate), t.num(k + 1, rate), "{rate} held at t = {t0}");
            let slope = (t.num(k + 1, p) - t.num(k, p)) / (t1 - t0);
            assert_relative_eq!(slope, t.num(k, rate), max_relative = 1e-6);
        }
        checked += 1;
    }
    assert!(checked > 100, "{checked}");
}

#[test]
fn json_robot_records_carry_their_names() {
    let o = formation(&[
        "simulate",
        "examples/etsro-experiment1.formation",
        "--t-end",
        "0.2",
        "--format",
        "json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names = doc["robots"].as_array().unwrap().clone();
    for s in doc["samples"].as_array().unwrap() {
        for list in ["robots", "dynamic"] {
            let records = s[list].as_array().unwrap();
            let got: Vec<&serde_json::Value> = records.iter().map(|r| &r["robot"]).collect();
            assert_eq!(got, names.iter().collect::<Vec<_>>(), "{list}");
        }
        assert!(s["s0_dot"].is_number() && s["robots"][0]["s_dot"].is_number());
        // What json_normalize(samples, "robots", ["t", "s0"]) reads.
        assert!(s["t"].is_number() && s["s0"].is_number());
    }
}

/// SHA-256 by the system's `sha256sum`, if there is one: an oracle independent of ours.
fn system_sha256(path: &Path) -> Option<String> {
    let o = Command::new("sha256sum").arg(path).output().ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).split_whitespace().next().unwrap().to_string())
}

#[test]
fn meta_describes_the_file_its_hash_settings_and_units() {
    let dir = temp_dir("meta");
    for (format, layout) in [("csv", "wide"), ("csv", "long"), ("json", "wide")] {
        let out = dir.join(format!("run-{layout}.{format}"));
        let meta = dir.join(format!("run-{layout}-{format}.meta.json"));
        let o = formation(&[
            "simulate",
            "tests/inputs/plant/fig4-realistic.formation",
            "--t-end",
            "1",
            "--format",
            format,
            "--layout",
            layout,
            "--out",
            out.to_str().unwrap(),
            "--meta",
            meta.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(doc["output"]["file"], out.to_str().unwrap());
        assert_eq!(doc["output"]["bytes"], bytes.len() as u64);
        let sha = doc["output"]["sha256"].as_str().unwrap();
        assert_eq!(sha.len(), 64);
        if let Some(expected) = system_sha256(&out) {
            assert_eq!(sha, expected, "{format} {layout}");
        }
        let input = root().join("tests/inputs/plant/fig4-realistic.formation");
        if let Some(expected) = system_sha256(&input) {
            assert_eq!(doc["input"]["sha256"], expected.as_str());
        }
        assert_eq!(doc["tool_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(doc["settings"]["t_end"], 1.0);
        assert_eq!(doc["plant"]["sampled"]["period"], 0.05);
        assert_eq!(doc["format"], format);
        let columns = doc["columns"].as_array().unwrap();
        let unit = |name: &str| {
            columns.iter().find(|c| c["name"] == name).unwrap_or_else(|| panic!("no {name}"))["unit"].clone()
        };
        if format == "csv" {
            // One entry per header field, in order.
            let text = String::from_utf8(bytes).unwrap();
            let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
            let names: Vec<&str> = columns.iter().map(|c| c["name"].as_str().unwrap()).collect();
            assert_eq!(names, header);
            let x = if layout == "long" { "x" } else { "r2.x" };
            let omega_cmd = if layout == "long" { "omega_cmd" } else { "r3.omega_cmd" };
            assert_eq!(unit(x), "m");
            assert_eq!(unit(omega_cmd), "rad/s");
        } else {
            assert_eq!(unit("thetae"), "rad");
        }
        assert_eq!(unit("t"), "s");
        assert_eq!(unit("s0_dot"), "1/s");
    }
    // To standard output: the file is `-`, the hash that of the bytes written.
    let meta = dir.join("stdout.meta.json");
    let o = formation(&[
        "simulate",
        "examples/fig4.formation",
        "--t-end",
        "0.1",
        "--meta",
        meta.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    assert_eq!(doc["output"]["file"], "-");
    assert_eq!(doc["output"]["bytes"], o.stdout.len() as u64);
    let piped = dir.join("stdout.csv");
    std::fs::write(&piped, &o.stdout).unwrap();
    if let Some(expected) = system_sha256(&piped) {
        assert_eq!(doc["output"]["sha256"], expected.as_str());
    }
    // A sweep writes no trajectory.
    let o = formation(&[
        "simulate",
        "examples/fig4.formation",
        "--sweep",
        "k1=1,2",
        "--meta",
        meta.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--meta applies to a trajectory, not to --sweep"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

/// The fenced block of `lang` that follows `heading` in the README.
fn readme_block(heading: &str, lang: &str, nth: usize) -> String {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let section = &readme[readme.find(heading).unwrap_or_else(|| panic!("no {heading}"))..];
    let fence = format!("```{lang}\n");
    let mut rest = section;
    for _ in 0..nth {
        rest = &rest[rest.find(&fence).unwrap() + fence.len()..];
    }
    let start = rest.find(&fence).unwrap_or_else(|| panic!("no {lang} block")) + fence.len();
    let end = start + rest[start..].find("```").unwrap();
    rest[start..end].to_string()
}

fn pandas_available() -> bool {
    Command::new("python3").args(["-c", "import pandas"]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn the_readme_notebook_recipes_work_on_the_files_they_name() {
    const HEADING: &str = "## Loading a trajectory in a notebook";
    let dir = temp_dir("recipe");
    // The command of the recipe, run as written (from the repository's root, the
    // outputs moved to a scratch directory).
    let command = readme_block(HEADING, "sh", 0);
    let words: Vec<&str> = command.split_whitespace().collect();
    assert_eq!(words[..2], ["formation", "simulate"], "{command}");
    let mut args: Vec<String> = words[1..].iter().map(|w| w.to_string()).collect();
    for a in args.iter_mut().filter(|a| a.starts_with("fig4-long")) {
        *a = dir.join(a.as_str()).to_str().unwrap().to_string();
    }
    let o = formation(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = dir.join("fig4-long.csv");
    assert!(dir.join("fig4-long.meta.json").exists());
    let json = formation(&["simulate", "examples/fig4.formation", "--format", "json", "--t-end", "3"]);
    std::fs::write(dir.join("fig4.json"), &json.stdout).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let table = Table::parse(&text);
    // What the recipes rely on, checked without pandas or MATLAB: a header of
    // distinct names that MATLAB keeps (valid identifiers, so `T.robot`, `T.ye`);
    // the same field count on every row; a text `robot` column, every other field a
    // number; each (t, robot) once and every robot at every t (so `pivot` works).
    let distinct: BTreeSet<&String> = table.header.iter().collect();
    assert_eq!(distinct.len(), table.header.len());
    for h in &table.header {
        let mut chars = h.chars();
        assert!(chars.next().is_some_and(|c| c.is_ascii_alphabetic()), "{h}");
        assert!(chars.all(|c| c.is_ascii_alphanumeric() || c == '_'), "MATLAB would rename `{h}`");
    }
    let robot = table.col("robot");
    let mut at: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for row in &table.rows {
        assert_eq!(row.len(), table.header.len());
        for (j, field) in row.iter().enumerate() {
            if j != robot {
                assert!(field.parse::<f64>().is_ok_and(f64::is_finite), "{field}");
            }
        }
        assert!(
            at.entry(row[table.col("t")].clone()).or_default().insert(row[robot].clone()),
            "(t, robot) twice"
        );
    }
    let robots: BTreeSet<String> = ["r1", "r2", "r3"].map(String::from).into();
    assert!(at.values().all(|r| *r == robots));
    assert_eq!(at.len(), 3001);
    // The MATLAB recipe names only columns the file has.
    let matlab = readme_block(HEADING, "matlab", 0);
    for name in ["robot", "t", "ye"] {
        assert!(matlab.contains(&format!("T.{name}")) || matlab.contains(&format!("r1.{name}")), "{matlab}");
        table.col(name);
    }
    if pandas_available() {
        let check = "\nassert list(ye.columns) == ['r1', 'r2', 'r3'], ye.columns\nassert len(ye) == 3001\n";
        let script = readme_block(HEADING, "python", 0) + check;
        let o = Command::new("python3").args(["-c", &script]).current_dir(&dir).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let check =
            "\nassert set(df['robot']) == {'r1', 'r2', 'r3'} and 'xe' in df.columns and 't' in df.columns\n";
        let script = readme_block(HEADING, "python", 1) + check;
        let o = Command::new("python3").args(["-c", &script]).current_dir(&dir).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    } else {
        // The JSON recipe: json_normalize(samples, "robots", ["t", "s0"]) needs a
        // list of records per sample and the meta keys on each sample.
        let doc: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
        for s in doc["samples"].as_array().unwrap() {
            assert!(s["t"].is_number() && s["s0"].is_number());
            assert!(s["robots"]
                .as_array()
                .unwrap()
                .iter()
                .all(|r| r["robot"].is_string() && r["xe"].is_number()));
        }
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_grid_of_sweeps_runs_every_combination_first_slowest() {
    let o = formation(&[
        "simulate",
        "examples/fig4-tuned.formation",
        "--sweep",
        "k1=1,4",
        "--sweep",
        "eps_omega=0.1:0.3:0.1",
        "--t-end",
        "3",
        "--output-step",
        "0.1",
        "--converged-below",
        "0.5",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = Table::parse(&stdout(&o));
    assert_eq!(
        t.header[..6],
        ["k1", "eps_omega", "converged", "reason", "eq21", "tail_error"].map(String::from)
    );
    assert_eq!(t.header[6..9], ["r1.xe", "r1.ye", "r1.thetae"].map(String::from));
    let points: Vec<(f64, f64)> =
        (0..t.rows.len()).map(|k| (t.num(k, "k1"), t.num(k, "eps_omega"))).collect();
    assert_eq!(points, [(1.0, 0.1), (1.0, 0.2), (1.0, 0.3), (4.0, 0.1), (4.0, 0.2), (4.0, 0.3)]);
    let mut converged = 0;
    for row in &t.rows {
        let c = &row[t.col("converged")];
        let tail: f64 = row[t.col("tail_error")].parse().unwrap();
        // The verdict and its reason follow the tolerance given.
        assert_eq!(c == "true", tail < 0.5, "{row:?}");
        assert_eq!(row[t.col("reason")], if c == "true" { "converged" } else { "above_tolerance" });
        // (21) for fig4-tuned: ε_ω < 5 · 0.5 · 0.5 = 1.25 at every point here.
        assert_eq!(row[t.col("eq21")], "true");
        converged += usize::from(c == "true");
    }
    let err = stderr(&o);
    assert!(err.contains(&format!("{converged} of 6 points converged (every error below 0.5")), "{err}");
    assert!(!err.contains("still converges"), "only one-dimensional sweeps have a largest value: {err}");
    // The same grid as JSON: values in command-line order, the count.
    let o = formation(&[
        "simulate",
        "examples/fig4-tuned.formation",
        "--sweep",
        "k1=1,4",
        "--sweep",
        "eps_omega=0.1:0.3:0.1",
        "--t-end",
        "3",
        "--output-step",
        "0.1",
        "--converged-below",
        "0.5",
        "--format",
        "json",
    ]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["settings"], serde_json::json!(["k1", "eps_omega"]));
    assert_eq!(doc["points"][4]["values"], serde_json::json!([4.0, 0.2]));
    assert_eq!(doc["converged_points"], converged);
    assert!(doc["largest_converging"].is_null());
    assert_eq!(doc["points"][0]["final_errors"][2]["robot"], "r3");
}

#[test]
fn the_convergence_tolerance_decides_the_verdict_and_eq21_is_reported() {
    // eps_omega = 1.3 violates (21) on fig4-tuned (ε_ω < 1.25): the column says so.
    let run = |tol: &str| {
        let o = formation(&[
            "simulate",
            "examples/fig4-tuned.formation",
            "--sweep",
            "eps_omega=0.1,1.3",
            "--t-end",
            "2",
            "--output-step",
            "0.1",
            "--converged-below",
            tol,
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        (Table::parse(&stdout(&o)), stderr(&o))
    };
    let (strict, err) = run("1e-9");
    assert_eq!(strict.rows[0][strict.col("eq21")], "true");
    assert_eq!(strict.rows[1][strict.col("eq21")], "false");
    assert!(strict.rows.iter().all(|r| r[strict.col("converged")] == "false"));
    assert!(err.contains("no value converged") && err.contains("below 0.000000001"), "{err}");
    assert!(err.contains("(21) violated"), "{err}");
    let (loose, err) = run("1e9");
    assert!(loose.rows.iter().all(|r| r[loose.col("converged")] == "true"));
    assert!(err.contains("largest eps_omega that still converges (every error below 1000000000"), "{err}");
    for bad in ["0", "-1", "nan"] {
        let o = formation(&[
            "simulate",
            "examples/fig4.formation",
            "--sweep",
            "k1=1,2",
            "--converged-below",
            bad,
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(stderr(&o).contains("--converged-below must be positive and finite"), "{}", stderr(&o));
    }
}

#[test]
fn a_converged_set_with_a_gap_is_noted() {
    // A list out of order on purpose: t_end = 3 ends with a tail error of about 1.28,
    // t_end = 0.5 of about 1.65; below 1.4 that is converging, not, converging.
    let o = formation(&[
        "simulate",
        "examples/fig4-tuned.formation",
        "--sweep",
        "t_end=3,0.5,3",
        "--output-step",
        "0.1",
        "--converged-below",
        "1.4",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = Table::parse(&stdout(&o));
    let verdicts: Vec<&str> = t.rows.iter().map(|r| r[t.col("converged")].as_str()).collect();
    assert_eq!(verdicts, ["true", "false", "true"], "{}", stdout(&o));
    let err = stderr(&o);
    assert!(err.contains("largest t_end that still converges"), "{err}");
    assert!(err.contains("note: the converged values of t_end are not an interval"), "{err}");
}

#[test]
fn seed_sweeps_are_noise_ensembles_and_independent_of_threads() {
    let dir = temp_dir("seed-sweep");
    let run = |threads: &str| {
        let out = dir.join(format!("seeds-{threads}.csv"));
        let o = Command::new(env!("CARGO_BIN_EXE_formation"))
            .args(["simulate", "tests/inputs/plant/fig4-realistic.formation", "--sweep", "seed=1:4:1"])
            .args([
                "--sweep",
                "k2=1,2",
                "--t-end",
                "2",
                "--output-step",
                "0.1",
                "--out",
                out.to_str().unwrap(),
            ])
            .env("FORMATION_THREADS", threads)
            .current_dir(root())
            .output()
            .expect("run formation");
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        (std::fs::read_to_string(&out).unwrap(), o.stderr)
    };
    let (serial, serial_err) = run("1");
    let t = Table::parse(&serial);
    assert_eq!(t.rows.len(), 8);
    assert_eq!(t.header[..2], ["seed", "k2"].map(String::from));
    // Different seeds, different noise: the final errors differ.
    let finals: BTreeSet<String> =
        (0..t.rows.len()).step_by(2).map(|k| t.rows[k][t.col("r1.ye")].clone()).collect();
    assert_eq!(finals.len(), 4, "{serial}");
    for threads in ["2", "5"] {
        assert_eq!(run(threads), (serial.clone(), serial_err.clone()), "FORMATION_THREADS={threads}");
    }
    // A seed is only meaningful with noise, and is an integer.
    let o = formation(&["simulate", "examples/fig4.formation", "--sweep", "seed=1,2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("`seed` is the seed of the measurement noise: the file has no `noise`"),
        "{}",
        stderr(&o)
    );
    let o = formation(&["simulate", "tests/inputs/plant/fig4-realistic.formation", "--sweep", "seed=1.5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("seed must be a non-negative integer, got 1.5"), "{}", stderr(&o));
    let o = formation(&["simulate", "examples/fig4.formation", "--sweep", "k1=1,2", "--sweep", "k1=3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`k1` is swept twice"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn converged_below_without_a_sweep_is_a_usage_error() {
    let o = formation(&["simulate", "examples/fig4.formation", "--converged-below", "0.1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--sweep"), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
}
