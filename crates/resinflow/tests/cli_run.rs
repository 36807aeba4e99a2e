//! End-to-end: the binary runs a real deck and writes a complete, readable output folder.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_resinflow"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("resinflow-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn dam_break_2d_runs_and_writes_outputs() {
    let out = temp_dir("dam");
    let status = bin()
        .arg("run")
        .arg(repo().join("cases/dam_break_2d.toml"))
        .args(["--set", "solver.dp=0.02", "--set", "case.end_time=0.05"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "run failed: {stderr}");
    for f in [
        "case.pvd",
        "history.csv",
        "summary.json",
        "kinetic_energy.png",
        "final_pressure.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let (cols, rows) = output::history::read_history(out.join("history.csv")).unwrap();
    assert_eq!(cols[0], "time_s");
    assert!(rows.len() > 5);
    // Mass is conserved to round-off in the closed tank.
    let m0 = rows[0][4];
    let m1 = rows.last().unwrap()[4];
    assert!((m1 - m0).abs() <= 1e-12 * m0, "mass drift {m0} -> {m1}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
    assert!(summary["steps"].as_u64().unwrap() > 10);
    // where the steps' time went: every phase timed, together within the run's wall time
    let phases = summary["step_phases_s"].as_object().unwrap();
    for phase in ["grid", "wall pass", "momentum", "continuity"] {
        assert!(phases[phase].as_f64().unwrap() > 0.0, "{phase}: {phases:?}");
    }
    let timed: f64 = phases.values().map(|t| t.as_f64().unwrap()).sum();
    let wall = summary["wall_time_s"].as_f64().unwrap();
    assert!(
        timed > 0.0 && timed <= wall,
        "{timed} s of phases in {wall} s"
    );
    let pvd = std::fs::read_to_string(out.join("case.pvd")).unwrap();
    let frames = pvd.matches("<DataSet").count();
    assert!(frames >= 2, "{pvd}");
    // No lock left behind.
    assert!(!out.join(".lock").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn check_prints_the_scene() {
    let o = bin()
        .arg("check")
        .arg(repo().join("cases/dam_break_3d.toml"))
        .output()
        .unwrap();
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("80400 fluid"), "{s}");
    assert!(s.contains("dt ="), "{s}");
    assert!(s.contains("memory"), "{s}");
}

#[test]
fn bad_deck_exits_2_with_the_key() {
    let d = temp_dir("bad");
    let deck = d.join("bad.toml");
    let text = std::fs::read_to_string(repo().join("cases/dam_break_2d.toml"))
        .unwrap()
        .replace("dp = 0.005", "dp = -0.005");
    std::fs::write(&deck, text).unwrap();
    let o = bin().arg("check").arg(&deck).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.toml") && e.contains("solver.dp"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn validate_lists_cases() {
    let o = bin().args(["validate", "--list"]).output().unwrap();
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("sph/poiseuille"), "{s}");
}

#[test]
fn darcy_fill_and_compare() {
    let a = temp_dir("darcy-a");
    let b = temp_dir("darcy-b");
    for (dir, size) in [(&a, "0.006"), (&b, "0.01")] {
        let o = bin()
            .arg("run")
            .arg(repo().join("cases/paper_5_1_isotropic.toml"))
            .args(["--set", "solver.method=darcy", "--set"])
            .arg(format!("darcy.mesh_size={size}"))
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in [
            "fill_time_grid.json",
            "fill_time.vti",
            "fill_time.png",
            "inlet_pressure.png",
            "summary.json",
            "case.pvd",
        ] {
            assert!(dir.join(f).is_file(), "missing {f}");
        }
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        // The resin volume injected equals the pore volume: fill time = phi V / Q.
        let filled = summary["filled_fraction"].as_f64().unwrap();
        assert!(filled > 0.99, "filled fraction {filled}");
    }
    let o = bin().arg("compare").arg(&a).arg(&b).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out} {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("verdict") && out.contains("B/A"), "{out}");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("compare.json")).unwrap()).unwrap();
    // Two mesh sizes of the same mould agree closely.
    assert!(c["mean_abs_difference"].as_f64().unwrap() < 0.02, "{c}");
    let r = c["inlet_pressure_ratios"][0][3].as_f64().unwrap();
    assert!((r - 1.0).abs() < 0.05, "{c}");
    assert!(b.join("compare_fronts.png").is_file());
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// A Darcy deck on a Gmsh mesh (`darcy.mesh_file`, preform/inlet/vent by physical group):
/// rectilinear constant-pressure filling vs t(x) = phi mu x^2 / (2 K dp), and a wrong group name
/// is a clean error naming the key.
#[test]
fn darcy_mesh_file_deck_fills_like_the_analytic_strip() {
    let out = temp_dir("mesh-file");
    let deck = repo().join("cases/gmsh_strip_darcy.toml");
    let status = bin()
        .arg("run")
        .arg(&deck)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "run failed: {stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["completion"], "filled");
    let (phi, mu, k, dp, l) = (0.5, 0.1, 1e-10, 1e5, 0.4);
    let t_fill = phi * mu * l * l / (2.0 * k * dp);
    let t = summary["fill_time_s"].as_f64().unwrap();
    let err = (t - t_fill).abs() / t_fill;
    println!("mesh-file strip: fill time {t:.3} s vs {t_fill:.3} s, error {err:.2e}");
    assert!(err < 0.01, "fill time {t} vs {t_fill}");
    // fill-time map along the centre line, second half of the strip
    let grid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fill_time_grid.json")).unwrap())
            .unwrap();
    let (nx, ny) = (
        grid["nx"].as_u64().unwrap() as usize,
        grid["ny"].as_u64().unwrap() as usize,
    );
    let dx = grid["spacing"].as_f64().unwrap();
    let x0 = grid["origin"][0].as_f64().unwrap();
    let times = grid["fill_time"].as_array().unwrap();
    let j = ny / 2;
    let mut worst: f64 = 0.0;
    for i in nx / 2..nx - 1 {
        let x = x0 + i as f64 * dx;
        let exact = phi * mu * x * x / (2.0 * k * dp);
        let ti = times[j * nx + i].as_f64().unwrap();
        worst = worst.max((ti - exact).abs() / t_fill);
    }
    println!("mesh-file strip: max fill-time map error {worst:.2e} of t_fill");
    assert!(worst < 0.02, "fill-time map error {worst}");
    // a physical group the mesh does not have
    let bad = out.join("bad.toml");
    let text = std::fs::read_to_string(&deck)
        .unwrap()
        .replace(
            "meshes/strip.msh",
            &repo().join("cases/meshes/strip.msh").display().to_string(),
        )
        .replace("group = \"vent\"", "group = \"outlet\"");
    std::fs::write(&bad, text).unwrap();
    let status = bin().arg("check").arg(&bad).output().unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert_eq!(status.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("vent[0]") && stderr.contains("outlet"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// `resinflow sweep` runs a deck once per value and tabulates the runs (here the Darcy strip at
/// two injection pressures: the fill time scales as 1 / dp).
#[test]
fn sweep_tabulates_one_run_per_value() {
    let out = temp_dir("sweep");
    let status = bin()
        .arg("sweep")
        .arg(repo().join("cases/gmsh_strip_darcy.toml"))
        .args(["--vary", "inlet.0.pressure=1e5,2e5"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("fill_time_s"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    let col = rows[0].iter().position(|c| *c == "fill_time_s").unwrap();
    let t1: f64 = rows[1][col].parse().unwrap();
    let t2: f64 = rows[2][col].parse().unwrap();
    assert!((t1 / t2 - 2.0).abs() < 0.02, "fill times {t1} and {t2}");
    assert!(out.join("pressure=1e5/summary.json").is_file());
    // a key the deck does not have is refused before any run
    let status = bin()
        .arg("sweep")
        .arg(repo().join("cases/gmsh_strip_darcy.toml"))
        .args(["--vary", "darcy.no_such_key=1,2"])
        .arg("--out")
        .arg(out.join("bad"))
        .output()
        .unwrap();
    assert_eq!(status.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&out);
}

/// `[fluid.eos]` is needed by SPH runs only: a mould deck without it is a clean error for SPH and
/// runs with the Darcy solver.
#[test]
fn eos_is_required_for_sph_only() {
    let out = temp_dir("no-eos");
    let text = std::fs::read_to_string(repo().join("cases/paper_5_1_isotropic.toml")).unwrap();
    let mut kept = Vec::new();
    let mut in_eos = false;
    for line in text.lines() {
        if line.trim_start().starts_with('[') {
            in_eos = line.trim() == "[fluid.eos]";
        }
        if !in_eos {
            kept.push(line);
        }
    }
    let deck = out.join("no_eos.toml");
    std::fs::write(&deck, kept.join("\n")).unwrap();
    let status = bin().arg("check").arg(&deck).output().unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert_eq!(status.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("fluid.eos") && stderr.contains("SPH"),
        "{stderr}"
    );
    let status = bin()
        .arg("check")
        .arg(&deck)
        .args(["--set", "solver.method=darcy"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}

/// An SPH filling run stops when the mould is filled (`case.stop_when_filled`, default true):
/// a 60 mm x 30 mm strip with paper 5.1's resin and preform (phi = 0.5, K = 1e-10 m^2,
/// mu = 1e-3 Pa s, v = 0.05 m/s superficial through a gate over the whole left side, the right
/// side vented). Darcy, 1D: fill time phi L / v = 0.6 s, injection pressure
/// mu v (L - x_s) / K at the end, x_s = h the mean position of the sampled particles (the fluid
/// within 2h of the gate). The weakly compressible resin (10 % at 0.15 MPa) stores a few
/// percent of the injected mass (fill later, resin slower at the gate), and the mould counts
/// as filled when the last fill-map nodes along the vent, in the corners, are within the
/// wetting radius of a particle: measured +9.3 % on the fill time (+6.6 % on a 0.1 m strip: a
/// lag of about 0.05 s, half a particle row's travel), -0.2 % on the pressure; asserted 12 %
/// (what the fill time guards: the run stops at the fill, not at `end_time` = 3 s nor before
/// the front reaches the vent) and 8 %.
#[test]
fn sph_filling_stops_when_the_mould_is_filled() {
    let out = temp_dir("sph-fill");
    let deck = out.join("strip.toml");
    std::fs::write(
        &deck,
        r#"
[case]
name = "strip"
dimension = 2
end_time = 3.0
[solver]
dp = 0.005
kernel = "wendland_c2"
[fluid]
density = 1000.0
viscosity = 0.001
[fluid.eos]
max_pressure = 1.5e5
density_variation = 0.1
[fluid.artificial_viscosity]
alpha = 0.1
[mould]
outline = [[0.0, 0.0], [0.06, 0.0], [0.06, 0.03], [0.0, 0.03]]
[[preform]]
name = "mat"
shape = { type = "box", min = [0.0, 0.0], max = [0.06, 0.03] }
porosity = 0.5
permeability = { k = 1e-10 }
[[inlet]]
name = "gate"
segment = [[0.0, 0.0], [0.0, 0.03]]
velocity = 0.05
[[vent]]
name = "vent"
segment = [[0.06, 0.0], [0.06, 0.03]]
"#,
    )
    .unwrap();
    let o = bin()
        .arg("run")
        .arg(&deck)
        .arg("--out")
        .arg(out.join("run"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("mould filled at t ="), "{stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run/summary.json")).unwrap())
            .unwrap();
    let f = &s["filling"];
    assert_eq!(f["stopped_when_filled"], true);
    let t_fill = f["fill_time_s"].as_f64().unwrap();
    assert_eq!(s["simulated_time_s"].as_f64().unwrap(), t_fill);
    let t_ref = 0.5 * 0.06 / 0.05;
    let p = f["final_inlet_pressure_fit_Pa"]["gate"].as_f64().unwrap();
    let p_ref = 1e-3 * 0.05 * (0.06 - 1.3 * 0.005) / 1e-10;
    println!(
        "fill time {t_fill:.4} s vs {t_ref} s ({:+.2} %); final injection pressure {p:.0} Pa vs {p_ref:.0} Pa ({:+.2} %)",
        100.0 * (t_fill / t_ref - 1.0),
        100.0 * (p / p_ref - 1.0)
    );
    assert!((t_fill / t_ref - 1.0).abs() < 0.12, "fill time {t_fill} s");
    assert!((p / p_ref - 1.0).abs() < 0.08, "final pressure {p} Pa");
    // and it can be told to go on
    let o = bin()
        .arg("run")
        .arg(&deck)
        .args([
            "--set",
            "case.stop_when_filled=false",
            "--set",
            "case.end_time=0.7",
        ])
        .arg("--out")
        .arg(out.join("on"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("on/summary.json")).unwrap())
            .unwrap();
    assert!(s["simulated_time_s"].as_f64().unwrap() >= 0.7 - 1e-9);
    assert_eq!(s["filling"]["stopped_when_filled"], false);
    assert!((s["filling"]["fill_time_s"].as_f64().unwrap() - t_fill).abs() < 1e-9);
}
