//! Every example configuration, shortened to 200 steps, on 1 and 2 threads, against
//! fingerprints of its outputs recorded in `tests/golden/fingerprints.txt`: the
//! thermo rows, the trajectory, the checkpoint and every measurement table must stay
//! the same to the last bit when the code is reorganised.
//!
//! A change that is meant to change the numbers records them again with
//! `FPMD_BLESS=1 cargo test --release -p fpmd --test golden`, and says why in its
//! commit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The example shortened: 200 steps, 100 of equilibration, a frame every 50.
fn shortened(text: &str) -> String {
    let mut out = String::new();
    let mut in_run = false;
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if line.trim_start().starts_with('[') {
            in_run = line.trim() == "[run]";
        }
        let replaced = match key {
            "steps" if in_run => "steps = 200",
            "equilibration" if in_run => "equilibration = 100",
            "trajectory_every" if in_run => "trajectory_every = 50",
            "checkpoint_every" if in_run => "checkpoint_every = 100",
            _ => line,
        };
        out.push_str(replaced);
        out.push('\n');
    }
    out
}

/// The fingerprint of every output that must not change, by file name.
fn fingerprints(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        // summary.json holds timings; the plots are drawings of the tables.
        let kept = name == "checkpoint" || name.ends_with(".csv") || name.ends_with(".xyz");
        if kept {
            let bytes = std::fs::read(&path).unwrap();
            out.insert(name, format!("{:016x}", fpmd_io::checkpoint::fingerprint(&bytes)));
        }
    }
    out
}

fn run(config: &Path, out: &Path, threads: &str) -> BTreeMap<String, String> {
    let o = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args([
            "run",
            config.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
            "--force",
            "--threads",
            threads,
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}: {}",
        config.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    fingerprints(out)
}

#[test]
fn every_example_gives_its_recorded_outputs_on_one_and_two_threads() {
    let examples = workspace().join("examples");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&examples)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    names.sort();
    let tmp = std::env::temp_dir().join(format!("fpmd-golden-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut lines = vec![];
    for path in &names {
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        let config = tmp.join(format!("{stem}.toml"));
        std::fs::write(&config, shortened(&std::fs::read_to_string(path).unwrap())).unwrap();
        let one = run(&config, &tmp.join(format!("{stem}-1")), "1");
        let two = run(&config, &tmp.join(format!("{stem}-2")), "2");
        assert_eq!(one, two, "{stem}: the outputs depend on the thread count");
        for (file, hash) in one {
            lines.push(format!("{stem} {file} {hash}"));
        }
    }
    std::fs::remove_dir_all(&tmp).unwrap();
    let recorded_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/fingerprints.txt");
    let now = lines.join("\n") + "\n";
    if std::env::var_os("FPMD_BLESS").is_some() {
        std::fs::create_dir_all(recorded_path.parent().unwrap()).unwrap();
        std::fs::write(&recorded_path, &now).unwrap();
        return;
    }
    let recorded = std::fs::read_to_string(&recorded_path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; record it with FPMD_BLESS=1 cargo test --release -p fpmd --test golden",
            recorded_path.display()
        )
    });
    let differ: Vec<String> = recorded
        .lines()
        .zip(now.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, b)| format!("recorded {a}\n     now {b}"))
        .collect();
    assert!(
        differ.is_empty() && recorded.lines().count() == now.lines().count(),
        "outputs changed:\n{}\n(recorded {} lines, now {})",
        differ.join("\n"),
        recorded.lines().count(),
        now.lines().count()
    );
}
