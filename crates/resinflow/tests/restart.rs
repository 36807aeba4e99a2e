//! SIGINT stops a Darcy fill cleanly with a restart file; `--restart` continues it to the same
//! result, bit for bit, as an uninterrupted run. A restart file from another deck is refused.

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
    let d = std::env::temp_dir().join(format!("resinflow-restart-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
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
