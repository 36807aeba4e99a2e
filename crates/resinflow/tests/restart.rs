//! SIGINT stops a Darcy fill cleanly with a restart file; `--restart` continues it to the same
//! result, bit for bit, as an uninterrupted run. A restart file from another deck is refused.
//!
//! The same for SPH runs: a mould filling run stopped by SIGINT and a dam break stopped by
//! SIGTERM, then by SIGKILL after a simulated-time checkpoint, continue with `--restart` to
//! history.csv, case.pvd, every frame and the fill-time map identical byte for byte to an
//! uninterrupted run (the SIGKILL restart with one thread: the result does not depend on the
//! thread count). Checkpoints of another deck, another format version, truncated or corrupted
//! ones are refused with a clear message.

mod common;

use common::history_rows;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_resinflow"))
}

fn deck() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/paper_5_1_isotropic.toml")
}

const SETS: [&str; 4] = [
    "--set",
    "solver.method=darcy",
    "--set",
    "darcy.mesh_size=0.003",
];

fn temp_dir(tag: &str) -> PathBuf {
    common::temp_dir("resinflow-restart", tag)
}

#[test]
fn interrupted_darcy_run_restarts_to_the_same_result() {
    let full = temp_dir("full");
    let o = bin()
        .arg("run")
        .arg(deck())
        .args(SETS)
        .arg("--out")
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cut = temp_dir("cut");
    let mut interrupted = false;
    for delay_ms in [150u64, 400, 800, 1500] {
        let _ = std::fs::remove_dir_all(&cut);
        let child = bin()
            .arg("run")
            .arg(deck())
            .args(SETS)
            .arg("--out")
            .arg(&cut)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        unsafe_kill_int(child.id());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        if err.contains("interrupted at t =") {
            assert!(!o.status.success());
            interrupted = true;
            break;
        }
    }
    if !interrupted {
        eprintln!("the run finished before every SIGINT: nothing to restart on this machine");
        return;
    }
    let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    let o = bin()
        .arg("run")
        .arg(deck())
        .args(SETS)
        .arg("--out")
        .arg(&cut)
        .arg("--restart")
        .arg(cut.join("checkpoint.bin"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["fill_time_grid.json", "history.csv"] {
        let a = std::fs::read(full.join(f)).unwrap();
        let b = std::fs::read(cut.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the uninterrupted and the restarted run"
        );
    }
    // Another deck (different overrides) is refused with a clear message.
    let o = bin()
        .arg("run")
        .arg(deck())
        .args(SETS)
        .args(["--set", "darcy.fill_tolerance=0.02"])
        .arg("--out")
        .arg(temp_dir("other"))
        .arg("--restart")
        .arg(cut.join("checkpoint.bin"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("different deck"), "{err}");
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&cut);
    let _ = std::fs::remove_dir_all(temp_dir("other"));
}

/// Sends SIGINT with the `kill` command (no libc binding needed).
fn unsafe_kill_int(pid: u32) {
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
}

fn sph_run(deck: &str, sets: &[&str], out: &std::path::Path) -> Command {
    common::resinflow_run(deck, sets, out)
}

/// Starts the run, waits until history.csv has `rows` rows, sends `sig`; returns stderr.
fn interrupt_after_rows(cmd: Command, out: &std::path::Path, rows: usize, sig: &str) -> String {
    common::stop_when(cmd, out, |d| history_rows(d) >= rows, sig)
}

/// history.csv, case.pvd, every frame (and the fill-time map) of `b` equal those of `a`, and
/// every frame is listed in case.pvd.
fn assert_same_outputs(a: &std::path::Path, b: &std::path::Path, filling: bool) {
    let frames = common::assert_same_outputs(a, b, filling);
    assert!(frames.len() >= 5, "{} frames", frames.len());
    let pvd = std::fs::read_to_string(a.join("case.pvd")).unwrap();
    for f in &frames {
        assert!(pvd.contains(f.as_str()), "{f} is not in case.pvd");
    }
}

fn restart(cmd: Command, ckpt: &std::path::Path) -> String {
    common::restart(cmd, ckpt, None)
}

fn refused(mut cmd: Command, ckpt: &std::path::Path, expected: &str) {
    let o = cmd.arg("--restart").arg(ckpt).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted {}", ckpt.display());
    assert!(err.contains(expected), "expected `{expected}` in: {err}");
    assert!(
        err.contains(&ckpt.display().to_string()),
        "names the file: {err}"
    );
}

const FILLING: &str = "paper_5_1_isotropic.toml";
const FILLING_SETS: [&str; 3] = [
    "solver.dp=0.01",
    "case.end_time=0.2",
    "output.frame_interval=0.02",
];
const DAM: &str = "dam_break_2d.toml";
const DAM_SETS: [&str; 3] = [
    "solver.dp=0.02",
    "case.end_time=0.5",
    "output.checkpoint_interval=0.1",
];

#[test]
fn interrupted_sph_runs_restart_to_the_same_result() {
    let start = std::time::Instant::now();
    // Mould filling (porous media, inlets, vent, fill tracker): SIGINT mid-run.
    let full = temp_dir("sph-fill-full");
    let o = sph_run(FILLING, &FILLING_SETS, &full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = history_rows(&full);
    let cut = temp_dir("sph-fill-cut");
    let err = interrupt_after_rows(sph_run(FILLING, &FILLING_SETS, &cut), &cut, rows / 3, "INT");
    assert!(err.contains("interrupted at t ="), "{err}");
    let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    let ckpt = cut.join("checkpoint.bin");
    restart(sph_run(FILLING, &FILLING_SETS, &cut), &ckpt);
    assert_same_outputs(&full, &cut, true);
    let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"completed\""), "{summary}");

    // Refusals, each with a message naming the file.
    let other = temp_dir("sph-other");
    let mut sets = FILLING_SETS.to_vec();
    sets.push("output.history_interval=0.004");
    refused(sph_run(FILLING, &sets, &other), &ckpt, "different deck");
    let bytes = std::fs::read(&ckpt).unwrap();
    let _ = std::fs::create_dir_all(&other);
    let mut version = bytes.clone();
    version[8..12].copy_from_slice(&99u32.to_le_bytes());
    let f = other.join("version.bin");
    std::fs::write(&f, &version).unwrap();
    refused(
        sph_run(FILLING, &FILLING_SETS, &other),
        &f,
        "format version 99 is not supported",
    );
    let f = other.join("truncated.bin");
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    refused(
        sph_run(FILLING, &FILLING_SETS, &other),
        &f,
        "truncated or corrupted",
    );
    let mut corrupt = bytes.clone();
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 0x10;
    let f = other.join("corrupted.bin");
    std::fs::write(&f, &corrupt).unwrap();
    refused(
        sph_run(FILLING, &FILLING_SETS, &other),
        &f,
        "truncated or corrupted",
    );
    // The refused restarts left the run folder alone.
    assert_same_outputs(&full, &cut, true);

    // Dam break: SIGTERM mid-run, restart.
    let full = temp_dir("sph-dam-full");
    let o = sph_run(DAM, &DAM_SETS, &full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = history_rows(&full);
    let cut = temp_dir("sph-dam-cut");
    let err = interrupt_after_rows(sph_run(DAM, &DAM_SETS, &cut), &cut, rows / 3, "TERM");
    assert!(err.contains("interrupted at t ="), "{err}");
    restart(sph_run(DAM, &DAM_SETS, &cut), &cut.join("checkpoint.bin"));
    assert_same_outputs(&full, &cut, false);
    // SIGKILL after the checkpoint of t = 0.2 s (row 100 of 250): no clean stop, the history and
    // frames beyond the checkpoint are dropped on restart; restarted with one thread.
    let _ = interrupt_after_rows(sph_run(DAM, &DAM_SETS, &cut), &cut, rows / 2 + 10, "KILL");
    let mut cmd = sph_run(DAM, &DAM_SETS, &cut);
    cmd.env("RAYON_NUM_THREADS", "1");
    let err = restart(cmd, &cut.join("checkpoint.bin"));
    // The kill lands after the t = 0.2 s checkpoint; on a loaded machine the run may have
    // reached a later one (0.3 or 0.4 s) before the signal: any of them is a valid restart.
    assert!(
        ["at t = 0.2", "at t = 0.3", "at t = 0.4"]
            .iter()
            .any(|t| err.contains(t)),
        "{err}"
    );
    assert_same_outputs(&full, &cut, false);
    for d in [
        "sph-fill-full",
        "sph-fill-cut",
        "sph-other",
        "sph-dam-full",
        "sph-dam-cut",
    ] {
        let _ = std::fs::remove_dir_all(temp_dir(d));
    }
    eprintln!(
        "SPH restart checks in {:.1} s",
        start.elapsed().as_secs_f64()
    );
}

/// A time-step floor above the actual dt stops a dam break after its first step: exit 1, the
/// step, time, limiting particle and cause in the message and in summary.json (status failed),
/// the last good state kept as the last frame and history row.
#[test]
fn a_collapsed_time_step_stops_the_run_and_keeps_the_last_good_frame() {
    let out = temp_dir("sph-min-dt");
    let o = sph_run(DAM, &["solver.dp=0.02", "solver.min_dt=1.0"], &out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("time step collapsed at step 1 (t = "), "{err}");
    assert!(err.contains("(solver.min_dt = 1e0 s)"), "{err}");
    assert!(err.contains("limited by particle id "), "{err}");
    assert!(err.contains("the last good state is frame 1"), "{err}");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"failed\""), "{summary}");
    assert!(summary.contains("time step collapsed"), "{summary}");
    assert!(out.join("frames/particles_00001.vtu").exists());
    let pvd = std::fs::read_to_string(out.join("case.pvd")).unwrap();
    assert!(pvd.contains("particles_00001.vtu"), "{pvd}");
    assert_eq!(history_rows(&out), 2, "rows at t = 0 and after step 1");
    let _ = std::fs::remove_dir_all(&out);
}

/// Fluid particles outside `boundaries.domain` are reported, not dropped: a warning with the
/// step and time, the `escaped_particles` history column, `excluded_particles` in the summary.
#[test]
fn escaped_particles_are_counted_and_reported() {
    let out = temp_dir("sph-escape");
    let o = sph_run(
        DAM,
        &[
            "solver.dp=0.02",
            "case.end_time=0.02",
            "boundaries.domain={ min = [-1.0, -1.0], max = [2.0, 0.45] }",
        ],
        &out,
    )
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("26 fluid particle(s) outside the domain box (boundaries.domain) at step 1"),
        "{err}"
    );
    let (columns, rows) = output::history::read_history(out.join("history.csv")).unwrap();
    let c = columns
        .iter()
        .position(|c| c == "escaped_particles")
        .unwrap();
    assert_eq!(rows.last().unwrap()[c], 26.0);
    let fluid = columns.iter().position(|c| c == "fluid_particles").unwrap();
    assert_eq!(rows.last().unwrap()[fluid], 325.0, "still simulated");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"escaped\": 26"), "{summary}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Checkpoints written every step (wall-clock cadence ~0) leave the results untouched, and the
/// last one continues a finished run without adding a row or frame.
#[test]
fn checkpointing_every_step_does_not_change_the_results() {
    let plain = temp_dir("sph-plain");
    let sets = [
        "solver.dp=0.02",
        "case.end_time=0.03",
        "output.frame_interval=0.005",
    ];
    let o = sph_run(DAM, &sets, &plain).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let every = temp_dir("sph-every");
    let sets_every = [
        sets[0],
        sets[1],
        sets[2],
        "output.checkpoint_wall_interval=1e-9",
    ];
    let o = sph_run(DAM, &sets_every, &every).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_outputs(&plain, &every, false);
    restart(
        sph_run(DAM, &sets_every, &every),
        &every.join("checkpoint.bin"),
    );
    assert_same_outputs(&plain, &every, false);
    let _ = std::fs::remove_dir_all(&plain);
    let _ = std::fs::remove_dir_all(&every);
}

/// A finished run continues to a later end time from its end-of-run checkpoint, with a relaxed
/// runaway guard and another checkpoint cadence (run-control keys are not in the deck hash),
/// to the same result as a run made to the later end time at once; a changed physics key is
/// still refused.
#[test]
fn a_finished_run_continues_to_a_later_end_time() {
    let sets = |end: &str, extra: &[&str]| {
        let mut v = vec![
            "solver.dp=0.02".to_string(),
            "output.frame_interval=0.05".to_string(),
            "output.history_interval=0.005".to_string(),
            format!("case.end_time={end}"),
        ];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    fn refs(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    let full = temp_dir("sph-longer-full");
    let _ = std::fs::remove_dir_all(&full);
    let o = sph_run(DAM, &refs(&sets("0.5", &[])), &full)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let part = temp_dir("sph-longer-part");
    let _ = std::fs::remove_dir_all(&part);
    let o = sph_run(DAM, &refs(&sets("0.25", &[])), &part)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ckpt = part.join("checkpoint.bin");
    let changed_physics = sets("0.5", &["fluid.density=999.0"]);
    refused(
        sph_run(DAM, &refs(&changed_physics), &part),
        &ckpt,
        "different deck",
    );
    let longer = sets(
        "0.5",
        &[
            "solver.mass_tolerance=1e-6",
            "output.checkpoint_interval=0.1",
        ],
    );
    let err = restart(sph_run(DAM, &refs(&longer), &part), &ckpt);
    assert!(err.contains("at t = 0.25"), "{err}");
    assert_same_outputs(&full, &part, false);
    for d in ["sph-longer-full", "sph-longer-part"] {
        let _ = std::fs::remove_dir_all(temp_dir(d));
    }
}
