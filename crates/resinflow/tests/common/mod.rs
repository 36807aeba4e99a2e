//! Helpers shared by the restart tests (SPH, Darcy and coupled runs): run a deck from `cases/`,
//! stop it with a signal at a chosen moment, restart it, and compare two run folders byte for
//! byte.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// `resinflow run cases/<deck> --set ... --out <out>`.
pub fn resinflow_run(deck: &str, sets: &[&str], out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_resinflow"));
    c.arg("run").arg(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../cases")
            .join(deck),
    );
    for s in sets {
        c.args(["--set", s]);
    }
    c.arg("--out").arg(out);
    c
}

/// An empty temporary folder name, unique per test process.
pub fn temp_dir(prefix: &str, tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("{prefix}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Data rows of `dir/history.csv` (0 if absent).
pub fn history_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("history.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// Sends `sig` (e.g. "INT", "TERM", "KILL") with the `kill` command.
pub fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status();
}

/// Starts the run (after clearing `out`), waits until `ready(out)`, sends `sig`; returns stderr.
pub fn stop_when(mut cmd: Command, out: &Path, ready: impl Fn(&Path) -> bool, sig: &str) -> String {
    let _ = std::fs::remove_dir_all(out);
    let mut child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !ready(out) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be stopped"
        );
        assert!(t0.elapsed() < Duration::from_secs(120), "run too slow");
        std::thread::sleep(Duration::from_millis(2));
    }
    signal(child.id(), sig);
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success(), "the run was not stopped by SIG{sig}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `cmd --restart ckpt` (with `RAYON_NUM_THREADS = threads` if given); it must succeed and
/// say it restarted. Returns stderr.
pub fn restart(mut cmd: Command, ckpt: &Path, threads: Option<&str>) -> String {
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    let o = cmd.arg("--restart").arg(ckpt).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "restart failed: {err}");
    assert!(err.contains("restarting from"), "{err}");
    err
}

/// history.csv, case.pvd, every frame (and with `fill_map` the fill-time map) of `b` equal
/// those of `a` byte for byte. Returns the frame files (`frames/...`) of `a`, sorted.
pub fn assert_same_outputs(a: &Path, b: &Path, fill_map: bool) -> Vec<String> {
    let mut files = vec!["history.csv".to_string(), "case.pvd".to_string()];
    if fill_map {
        files.push("fill_time_grid.json".into());
    }
    let mut frames: Vec<String> = std::fs::read_dir(a.join("frames"))
        .unwrap()
        .map(|e| format!("frames/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    frames.sort();
    files.extend(frames.iter().cloned());
    for f in &files {
        let x = std::fs::read(a.join(f)).unwrap();
        let y = std::fs::read(b.join(f)).unwrap_or_default();
        assert!(
            x == y,
            "{f} differs between the uninterrupted run ({}) and the restarted one ({})",
            a.display(),
            b.display()
        );
    }
    frames
}
