//! Fixture-based tests of configuration parsing and validation, in the style of
//! lumol's input tests.
//!
//! * Every `tests/fixtures/good/*.toml` and every `examples/*.toml` of the workspace
//!   must parse and validate.
//! * Every `tests/fixtures/bad/*.toml` must be refused. Such a file starts with one or
//!   more comment lines `# error: <text>`; the error message must contain each
//!   `<text>`, and must be a single, non-empty line.
//!
//! All files are checked before the test fails, and each failure names its file.

use std::path::{Path, PathBuf};
use std::time::Instant;

use fpmd_io::config::Config;

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `.toml` files of `dir`, sorted by name.
fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()));
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .toml files in {}", dir.display());
    files
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

fn name(path: &Path) -> String {
    path.file_name().unwrap().to_string_lossy().into_owned()
}

/// The `# error:` substrings at the start of a bad fixture (before any other line).
fn expected_errors(text: &str) -> Vec<String> {
    text.lines()
        .take_while(|l| l.starts_with('#'))
        .filter_map(|l| l.strip_prefix("# error:"))
        .map(|e| e.trim().to_string())
        .collect()
}

fn check_good(files: &[PathBuf]) -> Vec<String> {
    let mut failures = vec![];
    for path in files {
        if let Err(e) = Config::parse(&read(path)) {
            failures.push(format!("{}: should parse, but gave: {}", name(path), e));
        }
    }
    failures
}

#[test]
fn good_fixtures_parse() {
    let failures = check_good(&toml_files(&manifest_dir().join("tests/fixtures/good")));
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn examples_parse() {
    let failures = check_good(&toml_files(&manifest_dir().join("../../examples")));
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn good_fixtures_round_trip() {
    // What checkpoints store (`to_toml`) must parse back to the same configuration.
    let mut failures = vec![];
    for path in toml_files(&manifest_dir().join("tests/fixtures/good")) {
        let config = Config::parse(&read(&path)).unwrap_or_else(|e| panic!("{}: {e}", name(&path)));
        match Config::parse(&config.to_toml()) {
            Ok(back) if back == config => {}
            Ok(_) => failures.push(format!(
                "{}: to_toml does not parse back to the same configuration",
                name(&path)
            )),
            Err(e) => failures.push(format!("{}: to_toml does not parse back: {e}", name(&path))),
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn bad_fixtures_fail_with_their_message() {
    let mut failures = vec![];
    for path in toml_files(&manifest_dir().join("tests/fixtures/bad")) {
        let file = name(&path);
        let text = read(&path);
        let expected = expected_errors(&text);
        if expected.is_empty() || expected.iter().any(String::is_empty) {
            failures.push(format!("{file}: the fixture needs `# error: <text>` lines at the top"));
            continue;
        }
        let start = Instant::now();
        let result = Config::parse(&text);
        let elapsed = start.elapsed();
        let message = match result {
            Ok(_) => {
                failures.push(format!("{file}: parsed, but should fail with {expected:?}"));
                continue;
            }
            Err(e) => e.to_string(),
        };
        println!("{file}: {message}");
        if message.trim().is_empty() {
            failures.push(format!("{file}: the error message is empty"));
        }
        if message.contains('\n') {
            failures.push(format!("{file}: the error message spans several lines: {message:?}"));
        }
        for e in &expected {
            if !message.contains(e.as_str()) {
                failures.push(format!("{file}: the message does not contain {e:?}: {message}"));
            }
        }
        // Refusing a configuration must not build (or allocate) the system.
        if elapsed.as_secs_f64() > 5.0 {
            failures.push(format!("{file}: refusing it took {elapsed:?}"));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}
