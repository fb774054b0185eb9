//! An interrupted or terminated command removes its unfinished outputs: a long write is
//! signalled once its temporary file exists, and nothing of it is left.
#![cfg(unix)]

use std::fs;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// The names in `dir` that belong to the output `big.csv` (the file or its temporaries).
fn outputs(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("big.csv"))
        .collect()
}

fn signalled_during_the_write(signal: &str) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ltvkit"))
        .current_dir(d)
        .args(["simulate", "--scenario", "ltv", "--split", "train"])
        .args(["--trajectories", "20000", "--out", "big.csv"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while outputs(d).is_empty() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no temporary file appeared"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before the signal"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let sent = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{signal}: {status:?}");
    assert!(outputs(d).is_empty(), "{signal}: left {:?}", outputs(d));
}

#[test]
fn sigterm_during_a_write_leaves_no_file() {
    signalled_during_the_write("-TERM");
}

#[test]
fn sigint_during_a_write_leaves_no_file() {
    signalled_during_the_write("-INT");
}
