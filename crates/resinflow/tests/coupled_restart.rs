//! Coupled SPH-FE runs restart: a coarse sandwich run (paper 5.3 deck, `--set` overrides)
//! stopped by SIGINT, and one killed with SIGKILL after a simulated-time checkpoint and
//! restarted on one thread, continue with `--restart` to history.csv, case.pvd, every frame
//! (particles and mesh) and the fill-time map identical byte for byte to an uninterrupted run.
//! A checkpoint of another deck (other overrides) and one of another solver are refused.

mod common;

use common::{history_rows, restart, stop_when};
use std::path::{Path, PathBuf};
use std::process::Command;

const DECK: &str = "paper_5_3_sandwich.toml";
const SETS: [&str; 4] = [
    "solver.dp=5e-4",
    "case.end_time=0.004",
    "output.frame_interval=0.0008",
    "output.checkpoint_interval=0.0015",
];

fn run(sets: &[&str], out: &Path) -> Command {
    common::resinflow_run(DECK, sets, out)
}

fn temp_dir(tag: &str) -> PathBuf {
    common::temp_dir("resinflow-coupled-restart", tag)
}

/// The restarted run's outputs equal the uninterrupted run's, particle and mesh frames alike.
fn assert_same_outputs(a: &Path, b: &Path) {
    let frames = common::assert_same_outputs(a, b, true);
    assert!(frames.len() >= 10, "{} frame files", frames.len());
    assert!(frames.iter().any(|f| f.contains("mesh_")));
}

#[test]
fn interrupted_coupled_runs_restart_to_the_same_result() {
    let full = temp_dir("full");
    let o = run(&SETS, &full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        full.join("checkpoint.bin").is_file(),
        "a completed run leaves a checkpoint"
    );
    let rows = history_rows(&full);

    // SIGINT a third of the way: checkpoint at the interruption.
    let cut = temp_dir("int");
    let err = stop_when(
        run(&SETS, &cut),
        &cut,
        |d| history_rows(d) >= rows / 3,
        "INT",
    );
    assert!(err.contains("interrupted at t ="), "{err}");
    assert!(err.contains("--restart"), "{err}");
    let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    let ckpt = cut.join("checkpoint.bin");
    restart(run(&SETS, &cut), &ckpt, None);
    assert_same_outputs(&full, &cut);
    let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"completed\""), "{summary}");

    // SIGKILL after the first simulated-time checkpoint (t = 0.0015 s), restart on one thread.
    let killed = temp_dir("kill");
    let _ = stop_when(
        run(&SETS, &killed),
        &killed,
        |d| d.join("checkpoint.bin").is_file() && history_rows(d) >= rows / 2,
        "KILL",
    );
    restart(
        run(&SETS, &killed),
        &killed.join("checkpoint.bin"),
        Some("1"),
    );
    assert_same_outputs(&full, &killed);

    // Refusals: another deck (other overrides), another solver's checkpoint.
    let other = temp_dir("other");
    let mut sets = SETS.to_vec();
    sets.push("output.history_interval=0.0008");
    let o = run(&sets, &other)
        .arg("--restart")
        .arg(&ckpt)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted another deck's checkpoint");
    assert!(err.contains("different deck"), "{err}");
    let sph = temp_dir("sph");
    let o = Command::new(env!("CARGO_BIN_EXE_resinflow"))
        .arg("run")
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/dam_break_2d.toml"))
        .args(["--set", "solver.dp=0.02", "--set", "case.end_time=0.01"])
        .arg("--out")
        .arg(&sph)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&SETS, &other)
        .arg("--restart")
        .arg(sph.join("checkpoint.bin"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted an SPH checkpoint");
    assert!(err.contains("checkpoint.bin"), "names the file: {err}");
    println!("SPH checkpoint refused: {err}");
    for d in [full, cut, killed, other, sph] {
        let _ = std::fs::remove_dir_all(d);
    }
}
