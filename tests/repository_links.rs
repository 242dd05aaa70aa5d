//! The repository refers only to itself: no path into the team's working files, no
//! local path of a machine, no placeholder host, in any tracked file (README, docs/,
//! rustdoc, manifests, schemas, tests). Citations of published works and external
//! documentation are fine. Issue 13.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Patterns that must appear in no tracked file (built from pieces so that this file
/// does not match itself).
fn forbidden() -> Vec<String> {
    vec![
        ["shared", "/"].concat(),
        ["formation-control", ".md"].concat(),
        ["dsl", ".md"].concat(),
        ["example", ".invalid"].concat(),
        ["/work", "/"].concat(),
        ["/home", "/"].concat(),
        ["/Users", "/"].concat(),
    ]
}

/// Patterns that must not appear in documentation: `.md`, `.json` and `.toml` files
/// and doc comments. "The spec" is the team's file; users read docs/theory.md.
fn forbidden_in_docs() -> Vec<String> {
    vec![["spec", " section"].concat(), ["spec", " erratum"].concat(), ["the ", "spec"].concat()]
}

fn tracked_files() -> Option<Vec<PathBuf>> {
    let o = Command::new("git").args(["ls-files", "-z"]).current_dir(root()).output().ok()?;
    if !o.status.success() {
        return None;
    }
    let list = String::from_utf8(o.stdout).ok()?;
    Some(list.split('\0').filter(|p| !p.is_empty()).map(|p| root().join(p)).collect())
}

/// `pattern` occurs in `line`, not as the start of a longer word ("the spectral").
fn contains_word(line: &str, pattern: &str) -> bool {
    let open_ended = pattern.chars().last().is_some_and(char::is_alphanumeric);
    line.match_indices(pattern).any(|(i, _)| {
        !open_ended || !line[i + pattern.len()..].chars().next().is_some_and(char::is_alphanumeric)
    })
}

/// Every hit of the patterns in `text` (a file called `name`), as `name:line: text`.
fn hits(name: &str, text: &str) -> Vec<String> {
    let docs_file = [".md", ".json", ".toml"].iter().any(|e| name.ends_with(e));
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let doc_line = docs_file || {
            let t = line.trim_start();
            t.starts_with("//!") || t.starts_with("///")
        };
        let mut patterns = forbidden();
        if doc_line {
            patterns.extend(forbidden_in_docs());
        }
        if patterns.iter().any(|p| contains_word(line, p)) {
            out.push(format!("{name}:{}: {}", n + 1, line.trim()));
        }
    }
    out
}

#[test]
fn no_tracked_file_points_outside_the_repository() {
    let Some(files) = tracked_files() else {
        eprintln!("skipped: not a git checkout");
        return;
    };
    assert!(files.len() > 50, "git ls-files listed {} files", files.len());
    let mut all = Vec::new();
    for f in files {
        // Binary files (figures, fonts) and files deleted in the work tree are skipped.
        let Ok(text) = std::fs::read_to_string(&f) else { continue };
        let name = f.strip_prefix(root()).unwrap_or(&f).display().to_string();
        all.extend(hits(&name, &text));
    }
    assert!(all.is_empty(), "references that leave the repository:\n{}", all.join("\n"));
}

#[test]
fn the_patterns_catch_what_they_should() {
    // The checker itself: a hit in a doc comment and in a manifest, none in code.
    let spec = ["shared", "/spec/", "formation-control", ".md"].concat();
    assert_eq!(hits("a.rs", &format!("//! see {spec}\nfn f() {{}}\n")).len(), 1);
    assert_eq!(
        hits("Cargo.toml", &format!("repository = \"https://{}/x\"", ["example", ".invalid"].concat())).len(),
        1
    );
    let section = ["spec", " section 8"].concat();
    assert_eq!(hits("a.rs", &format!("/// {section}\nlet spec = 1; // {section}\n")).len(), 1);
    assert!(hits("a.rs", "/// docs/theory.md section 8\n").is_empty());
    assert!(hits("a.rs", &format!("/// {}tral radius\n", ["the ", "spec"].concat())).is_empty());
    assert!(hits("README.md", "see [docs/language.md](docs/language.md)").is_empty());
}

#[test]
fn licence_files_match_the_manifest() {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).expect("Cargo.toml");
    assert!(manifest.contains("license = \"MIT OR Apache-2.0\""), "the manifest's licence changed");
    assert!(!manifest.contains("repository ="), "no placeholder repository URL (issue 13)");
    for (file, title) in [("LICENSE-MIT", "MIT License"), ("LICENSE-APACHE", "Apache License")] {
        let text = std::fs::read_to_string(root().join(file)).unwrap_or_else(|_| panic!("{file} missing"));
        assert!(text.contains(title), "{file}");
    }
}
