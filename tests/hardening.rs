//! Hostile and malformed input: every file gets a positioned diagnostic and exit
//! status 2, never a panic, a stack overflow or a hang; outputs are reproducible.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Exit status, stdout and stderr of one run, failing the test after 10 s (a hang check,
/// not a timing).
fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn formation");
    // Drain the pipes on threads so a large output cannot block the child.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out_t = std::thread::spawn(move || {
        let mut s = Vec::new();
        out.read_to_end(&mut s).ok();
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = Vec::new();
        err.read_to_end(&mut s).ok();
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if start.elapsed() > Duration::from_secs(10) {
            child.kill().ok();
            panic!("formation {args:?} did not finish within 10 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let out = String::from_utf8_lossy(&out_t.join().unwrap()).into_owned();
    let err = String::from_utf8_lossy(&err_t.join().unwrap()).into_owned();
    (status.code(), out, err)
}

/// A diagnostic names the file with a line and column.
fn has_position(stderr: &str, file: &str) -> bool {
    let name = Path::new(file).file_name().unwrap().to_string_lossy().into_owned();
    stderr.lines().any(|l| {
        l.find(&format!("{name}:")).is_some_and(|at| {
            let rest = &l[at + name.len() + 1..];
            let mut parts = rest.split(|c: char| !c.is_ascii_digit()).filter(|p| !p.is_empty());
            parts.next().is_some() && parts.next().is_some()
        }) || (l.contains(&name) && l.contains("line ") && l.contains("column "))
    })
}

fn assert_input_error(file: &str) {
    for cmd in ["check", "simulate", "verify"] {
        let (code, out, err) = run(&[cmd, file]);
        assert_eq!(code, Some(2), "{cmd} {file}: exit {code:?}\n{err}");
        assert!(has_position(&err, file), "{cmd} {file}: no file:line:column in\n{err}");
        assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{cmd} {file}:\n{err}");
        assert!(out.is_empty(), "{cmd} {file}: output after an input error");
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-hardening-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_corpus_file_is_an_input_error_with_a_position() {
    let mut files = Vec::new();
    for dir in ["tests/corpus", "tests/inputs/errors"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            files.push(format!("{dir}/{}", e.unwrap().file_name().to_string_lossy()));
        }
    }
    files.sort();
    assert!(files.len() >= 30, "corpus too small: {}", files.len());
    for f in files {
        assert_input_error(&f);
    }
}

#[test]
fn the_examples_truncated_at_every_line_never_crash() {
    // Library-level, on a 2 MiB thread like a test harness's: each prefix compiles or
    // gives positioned diagnostics.
    let handle = std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(|| {
            let mut cases = 0;
            for entry in std::fs::read_dir(root().join("examples")).unwrap() {
                let path = entry.unwrap().path();
                // examples/ also holds the user crate (a directory).
                if path.extension().is_none_or(|e| e != "formation") {
                    continue;
                }
                let src = std::fs::read_to_string(&path).unwrap();
                let cuts = src.char_indices().filter(|&(_, c)| c == '\n').map(|(i, _)| i);
                for cut in std::iter::once(0).chain(cuts) {
                    cases += 1;
                    let prefix = &src[..cut];
                    if let Err(d) = formation_dsl::compile("truncated.formation", prefix) {
                        let text = d.render_plain();
                        assert!(text.contains("truncated.formation:"), "no position:\n{text}");
                    }
                }
            }
            cases
        })
        .unwrap();
    assert!(handle.join().expect("no panic, no stack overflow") > 100);
}

#[test]
fn generated_hostile_files_are_refused_without_hanging() {
    let dir = temp_dir("generated");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    };
    // Expressions nested 100,000 deep.
    let deep =
        format!("formation \"deep\"\npath p(s) = ({}s{}, s)\n", "(".repeat(100_000), ")".repeat(100_000));
    let f = write("deep.formation", &deep);
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2));
    assert!(err.contains("too deep") && has_position(&err, &f), "{}", &err[..err.len().min(2000)]);
    // The 200 KB line is shown as a window around the offending bracket, not echoed whole.
    assert!(err.len() < 2000, "diagnostic of {} bytes", err.len());
    // 100,000 unary minuses (depth without parentheses).
    let f =
        write("minus.formation", &format!("formation \"m\"\npath p(s) = ({}s, s)\n", "-".repeat(100_000)));
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2), "{}", &err[..err.len().min(2000)]);
    // A 10 MB file: one expression of 2.5 million terms, past the graph-size limit.
    let mut big = String::from("formation \"big\"\npath p(s) = (s");
    while big.len() < 10_000_000 {
        big.push_str(" + s*0.5");
    }
    big.push_str(", s)\n");
    let f = write("big.formation", &big);
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2), "{}", &err[..err.len().min(2000)]);
    assert!(has_position(&err, &f));
    assert!(err.len() < 4000, "diagnostic of {} bytes", err.len());
    // A derivative graph that would explode: each fn squares the size of the last.
    let mut explode = String::from("formation \"explode\"\nfn f0(x) = sin(x) * cos(x)\n");
    for k in 1..40 {
        explode.push_str(&format!("fn f{k}(x) = f{}(f{}(x)) * f{}(x)\n", k - 1, k - 1, k - 1));
    }
    explode.push_str("path p(s) = (f39(s), s)\n");
    let f = write("explode.formation", &explode);
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2), "{err}");
    assert!(has_position(&err, &f), "{err}");
    // More robots than one file may declare, refused before any path is built.
    let mut many = String::from("formation \"many\"\npath c(s) = (s, 0)\n");
    for i in 0..=100_000 {
        many.push_str(&format!("robot r{i} {{ path = c; start = (0, {i}, 0) }}\n"));
    }
    let f = write("many.formation", &many);
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("too many robots: a formation may have at most 100000") && has_position(&err, &f),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn files_over_the_size_limit_are_refused_before_reading() {
    let dir = temp_dir("size");
    let p = dir.join("huge.formation");
    let file = std::fs::File::create(&p).unwrap();
    file.set_len(17 * 1024 * 1024).unwrap();
    let (code, _, err) = run(&["check", p.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(err.contains("the largest accepted .formation file is 16777216 bytes"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn simulate_is_deterministic_byte_for_byte() {
    let (c1, a, _) = run(&["simulate", "examples/fig5.formation", "--t-end", "5"]);
    let (c2, b, _) = run(&["simulate", "examples/fig5.formation", "--t-end", "5"]);
    assert_eq!((c1, c2), (Some(0), Some(0)));
    assert!(a.len() > 10_000);
    assert_eq!(a, b);
    let (_, a, _) =
        run(&["simulate", "examples/diamond-circle.formation", "--format", "json", "--t-end", "3"]);
    let (_, b, _) =
        run(&["simulate", "examples/diamond-circle.formation", "--format", "json", "--t-end", "3"]);
    assert_eq!(a, b);
}

#[test]
fn verify_json_is_identical_across_runs_apart_from_timings() {
    let strip = |s: &str| -> String {
        s.lines().filter(|l| !l.contains("\"elapsed_ms\"")).collect::<Vec<_>>().join("\n")
    };
    let (_, a, _) = run(&["verify", "examples/fig4.formation", "--json", "--samples", "3000"]);
    let (_, b, _) = run(&["verify", "examples/fig4.formation", "--json", "--samples", "3000"]);
    assert!(a.contains("\"claims\""));
    assert_eq!(strip(&a), strip(&b));
}
