//! End-to-end: a coarse, short run of the sandwich deck (paper 5.3) through the coupled driver
//! writes the complete output folder: one PVD with particle and mesh parts, the history, the
//! plots and the summary with the 1D-model comparison.

use std::path::PathBuf;
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn sandwich_deck_runs_coupled_and_writes_outputs() {
    let out = std::env::temp_dir().join(format!("resinflow-cli-sandwich-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let deck = repo().join("cases/paper_5_3_sandwich.toml");
    let check = Command::new(env!("CARGO_BIN_EXE_resinflow"))
        .arg("check")
        .arg(&deck)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(
        text.contains("250 elements") && text.contains("1D model"),
        "{text}"
    );
    let run = Command::new(env!("CARGO_BIN_EXE_resinflow"))
        .arg("run")
        .arg(&deck)
        .args([
            "--set",
            "solver.dp=5e-4",
            "--set",
            "case.end_time=0.006",
            "--set",
            "output.frame_interval=0.002",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "run failed: {stderr}");
    for f in [
        "case.pvd",
        "history.csv",
        "summary.json",
        "inlet_pressure.png",
        "gap_profile.png",
        "core_displacement.png",
        "core_lift.png",
        "final_pressure.png",
        "fill_time.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}: {stderr}");
    }
    let (cols, rows) = output::history::read_history(out.join("history.csv")).unwrap();
    assert_eq!(cols[0], "time_s");
    assert!(cols.iter().any(|c| c == "dt_contact_s"));
    assert!(rows.len() > 5);
    // The core face over the probe stays on its support before the model's onset (t < 0.02 s):
    // the resin pressure is below the core's initial stress.
    let lift = cols.iter().position(|c| c == "probe_face_lift_m").unwrap();
    let largest = rows.iter().map(|r| r[lift]).fold(0.0f64, f64::max);
    assert!(
        rows.iter().all(|r| r[lift].is_finite()) && largest < 1e-6,
        "face lift before the onset: largest {largest} m"
    );
    // Resin came in and the fill advances.
    let filled = rows.last().unwrap()[8];
    assert!(filled > 0.05 && filled < 1.0, "filled fraction {filled}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed", "{summary}");
    assert_eq!(summary["elements"], 250);
    assert!(
        summary["comparison_1d_model"]["model_onset_s"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    // The transient 1D model (the validate reference) is in the summary and fills the skin
    // close to the quasi-steady model (1.7 % apart for this deck's physics).
    let c = &summary["comparison_1d_model"];
    let transient_fill = c["transient_model"]["fill_time_model_s"].as_f64().unwrap();
    let quasi_steady_fill = c["fill_time_model_s"].as_f64().unwrap();
    assert!(
        ((transient_fill - quasi_steady_fill) / quasi_steady_fill).abs() < 0.05,
        "transient {transient_fill} s vs quasi-steady {quasi_steady_fill} s"
    );
    // the onset lift of the deck, mu Q tc^2 / (K0 t0 E_oed): mu 0.1 Pa s, Q 1e-3 m^2/s, tc 5 mm,
    // K0 = 5e-8 phi^3 / (1 - phi)^2 at phi 0.5, t0 2 mm, E_oed of E = 1 MPa, nu = 0.05
    let e_oed = 1e6 * 0.95 / (1.05 * 0.9);
    let k0 = 5e-8 * 0.125 / 0.25;
    let expected = 0.1 * 1e-3 * 5e-3 * 5e-3 / (k0 * 2e-3 * e_oed);
    let delta = c["transient_model"]["onset_lift_m"].as_f64().unwrap();
    assert!(
        (delta / expected - 1.0).abs() < 1e-12,
        "onset lift {delta} m, expected {expected} m"
    );
    assert!(c["transient_model"]["pressure_error_max"]
        .as_f64()
        .is_some_and(f64::is_finite));
    // One PVD, two parts per frame, each file present.
    let pvd = std::fs::read_to_string(out.join("case.pvd")).unwrap();
    assert!(pvd.contains("part=\"1\"") && pvd.contains("mesh_"), "{pvd}");
    for file in pvd.split("file=\"").skip(1) {
        let name = file.split('"').next().unwrap();
        assert!(out.join(name).is_file(), "missing frame {name}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
