//! `resinflow permeability DECK`: virtual permeability of a periodic unit cell (paper 5.4,
//! eq 27-28), with the steady-state history and the velocity field written out.

use crate::{EXIT_INPUT, EXIT_RUNTIME};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn write_result<const D: usize>(
    dir: &Path,
    name: &str,
    r: &unitcell::PermeabilityResult<D>,
) -> anyhow::Result<()> {
    let mut h = output::history::HistoryWriter::create(
        dir.join(format!("{name}_history.csv")),
        &["time_s", "mean_velocity_m_per_s"],
    )?;
    for (t, u) in &r.history {
        h.append(&[*t, *u])?;
    }
    let points: Vec<[f64; 3]> = r
        .positions
        .iter()
        .map(|x| std::array::from_fn(|i| if i < D { x[i] } else { 0.0 }))
        .collect();
    let velocity: Vec<[f64; 3]> = r
        .velocities
        .iter()
        .map(|v| std::array::from_fn(|i| if i < D { v[i] } else { 0.0 }))
        .collect();
    output::vtk::write_points_vtu(
        dir.join(format!("{name}_velocity.vtu")),
        &points,
        &[output::vtk::Field::vector("velocity", &velocity)],
    )?;
    output::plot::line_plot(
        dir.join(format!("{name}_history.png")),
        &output::plot::LinePlot {
            title: format!("Mean velocity along axis {} (steady state)", r.axis),
            x_label: "time (s)".into(),
            y_label: "mean fluid velocity (m/s)".into(),
            series: vec![output::plot::Series::line("u^", r.history.clone())],
            ..Default::default()
        },
    )?;
    Ok(())
}

fn report<const D: usize>(r: &unitcell::PermeabilityResult<D>) -> serde_json::Value {
    serde_json::json!({
        "axis": r.axis,
        "permeability_m2": r.permeability,
        "permeability_column_m2": r.permeability_column.to_vec(),
        "mean_velocity_m_per_s": r.mean_velocity.to_vec(),
        "superficial_velocity_m_per_s": r.superficial_velocity,
        "fluid_fraction": r.fluid_fraction,
        "reynolds": r.reynolds,
        "converged": r.converged,
        "steps": r.steps,
        "simulated_time_s": r.time,
        "dt_s": r.dt,
        "fluid_particles": r.fluid_particles,
        "wall_particles": r.wall_particles,
        "wall_time_s": r.wall_seconds,
        "warnings": r.warnings,
    })
}

fn run<const D: usize>(
    spec: &unitcell::CellSpec,
    options: &unitcell::PermeabilityOptions,
    tensor: bool,
    dir: &Path,
) -> anyhow::Result<serde_json::Value> {
    if tensor {
        let t = unitcell::run_permeability_tensor::<D>(spec, options)?;
        let mut runs = Vec::new();
        for r in &t.runs {
            write_result(dir, &format!("axis{}", r.axis), r)?;
            for w in &r.warnings {
                eprintln!("warning: {w}");
            }
            runs.push(report(r));
        }
        crate::out!("permeability tensor K (m^2):");
        for i in 0..D {
            let row: Vec<String> = (0..D)
                .map(|j| format!("{:>13.5e}", t.tensor[(i, j)]))
                .collect();
            crate::out!("  [{}]", row.join(" "));
        }
        let rows: Vec<Vec<f64>> = (0..D)
            .map(|i| (0..D).map(|j| t.tensor[(i, j)]).collect())
            .collect();
        Ok(serde_json::json!({ "tensor_m2": rows, "runs": runs }))
    } else {
        let r = unitcell::run_permeability::<D>(spec, options)?;
        write_result(dir, &format!("axis{}", r.axis), &r)?;
        for w in &r.warnings {
            eprintln!("warning: {w}");
        }
        crate::out!(
            "K along axis {} = {:.5e} m^2 (Re = {:.3e}, fluid fraction {:.4}, {} steps to t = {:.4} s, {})",
            r.axis,
            r.permeability,
            r.reynolds,
            r.fluid_fraction,
            r.steps,
            r.time,
            if r.converged { "steady" } else { "NOT steady" }
        );
        Ok(report(&r))
    }
}

pub fn main(deck: &Path, out: Option<PathBuf>) -> ExitCode {
    let text = match std::fs::read_to_string(deck) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {}: cannot read the deck: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let value: toml::Value = match text.parse::<toml::Table>() {
        Ok(t) => toml::Value::Table(t),
        Err(e) => {
            eprintln!("error: {}: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let cell = match unitcell::parse_cell_section(&value) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {}: cell: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let base = deck
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .to_path_buf();
    let mut read = |f: &str| std::fs::read(base.join(f)).map_err(|e| format!("{f}: {e}"));
    let spec = match cell.to_spec(&mut read) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: cell: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let options = match cell.options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {}: cell: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let stem = deck
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "cell".into());
    let dir = out.unwrap_or_else(|| Path::new("out").join(&stem));
    let lock = match output::lock::OutputDir::lock(&dir) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    let result = match cell.dimension {
        2 => run::<2>(&spec, &options, cell.tensor, &dir),
        _ => run::<3>(&spec, &options, cell.tensor, &dir),
    };
    let code = match result {
        Ok(summary) => {
            let summary = serde_json::json!({
                "resinflow_version": env!("CARGO_PKG_VERSION"),
                "deck_file": deck.display().to_string(),
                "deck": text,
                "result": summary,
            });
            if let Err(e) = output::summary::write_summary(dir.join("summary.json"), &summary) {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_RUNTIME);
            }
            eprintln!("results in {}", dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {}: {e}", deck.display());
            ExitCode::from(EXIT_RUNTIME)
        }
    };
    drop(lock);
    code
}
