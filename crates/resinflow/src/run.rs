//! `resinflow run`: deck -> scene -> solver -> writers.

use crate::check::{memory_check, summarise};
use crate::{EXIT_INPUT, EXIT_RUNTIME};
use case::{Scene, SphScene};
use output::vtk::{Field, PvdSeries};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Columns of an SPH run's `history.csv`.
pub const SPH_HISTORY_COLUMNS: [&str; 9] = [
    "time_s",
    "step",
    "dt_s",
    "kinetic_energy_J",
    "fluid_mass_kg",
    "max_speed_m_per_s",
    "fluid_particles",
    "min_density_kg_per_m3",
    "max_density_kg_per_m3",
];

pub fn main(deck: &Path, set: &[String], force: bool, out: Option<PathBuf>) -> ExitCode {
    let loaded = match case::load(deck, set) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let options = case::scene::BuildOptions {
        force,
        ..case::scene::BuildOptions::machine()
    };
    let scene = match case::scene::build_with(&loaded, &options) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let (summary, scene) = match summarise(scene) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {}: {e}", deck.display());
            return ExitCode::from(EXIT_INPUT);
        }
    };
    if let Err(e) = memory_check(&summary, force) {
        eprintln!("error: {}: {e}", deck.display());
        return ExitCode::from(EXIT_INPUT);
    }
    for l in &summary.lines {
        eprintln!("{l}");
    }
    let result = match scene {
        Scene::Sph2(s) => run_sph(s, &loaded, out),
        Scene::Sph3(s) => run_sph(s, &loaded, out),
        Scene::Darcy(s) => crate::run_darcy::run_darcy(*s, &loaded, out),
    };
    match result {
        Ok(dir) => {
            eprintln!("results in {}", dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

/// Positions padded to 3 components for VTK.
fn points3<const D: usize>(p: &sph::Particles<D>) -> Vec<[f64; 3]> {
    p.position
        .iter()
        .map(|x| std::array::from_fn(|i| if i < D { x[i] } else { 0.0 }))
        .collect()
}

fn write_frame<const D: usize>(
    dir: &Path,
    pvd: &mut PvdSeries,
    index: usize,
    time: f64,
    p: &sph::Particles<D>,
) -> anyhow::Result<()> {
    let name = format!("frames/particles_{index:05}.vtu");
    let velocity: Vec<[f64; 3]> = p
        .velocity
        .iter()
        .map(|v| std::array::from_fn(|i| if i < D { v[i] } else { 0.0 }))
        .collect();
    let kind: Vec<i32> = p.kind.iter().map(|k| *k as i32).collect();
    let id: Vec<i32> = p.id.iter().map(|k| *k as i32).collect();
    let fields = [
        Field::vector("velocity", &velocity),
        Field::scalar("pressure", &p.pressure),
        Field::scalar("density", &p.density),
        Field::scalar("smoothing_length", &p.smoothing_length),
        Field::int("kind", &kind),
        Field::int("id", &id),
    ];
    output::vtk::write_points_vtu(dir.join(&name), &points3(p), &fields)?;
    pvd.add(time, &name)?;
    Ok(())
}

fn run_sph<const D: usize>(
    scene: SphScene<D>,
    deck: &case::LoadedDeck,
    out: Option<PathBuf>,
) -> anyhow::Result<PathBuf> {
    let dir = out.unwrap_or(scene.output.dir.clone());
    let lock = output::lock::OutputDir::lock(&dir)?;
    std::fs::create_dir_all(dir.join("frames"))?;
    let started = Instant::now();
    let end_time = scene.end_time;
    let frame_interval = scene.output.frame_interval;
    let history_interval = scene.output.history_interval;
    let mut sim = sph::Simulation::new(scene.particles, scene.config)?;
    let mut history = output::history::HistoryWriter::create(dir.join("history.csv"), &SPH_HISTORY_COLUMNS)?;
    let mut pvd = PvdSeries::new(&dir, "case")?;
    let mut frame = 0usize;
    write_frame(&dir, &mut pvd, frame, 0.0, &sim.particles)?;
    frame += 1;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut record = |sim: &sph::Simulation<D>, dt: f64, rows: &mut Vec<Vec<f64>>| -> anyhow::Result<()> {
        let d = sim.diagnostics();
        let row = vec![
            sim.time(),
            sim.step_count() as f64,
            dt,
            d.kinetic_energy,
            d.fluid_mass,
            d.max_speed,
            d.fluid_particles as f64,
            d.min_density,
            d.max_density,
        ];
        history.append(&row)?;
        rows.push(row);
        Ok(())
    };
    record(&sim, 0.0, &mut rows)?;
    let mut next_frame = frame_interval;
    let mut next_history = history_interval;
    let mut progress = output::progress::Progress::new(end_time, &scene.name);
    let mut failure: Option<String> = None;
    let mut last_dt = 0.0;
    while sim.time() < end_time * (1.0 - 1e-12) {
        match sim.step() {
            Ok(info) => {
                last_dt = info.dt;
                if info.time >= next_history {
                    record(&sim, info.dt, &mut rows)?;
                    next_history += history_interval;
                }
                if info.time >= next_frame {
                    write_frame(&dir, &mut pvd, frame, info.time, &sim.particles)?;
                    frame += 1;
                    next_frame += frame_interval;
                }
                progress.update(info.time, info.step);
            }
            Err(e) => {
                // The particles still hold the last good state: keep it as a frame.
                write_frame(&dir, &mut pvd, frame, sim.time(), &sim.particles)?;
                failure = Some(e.to_string());
                break;
            }
        }
    }
    progress.finish();
    if failure.is_none() {
        record(&sim, last_dt, &mut rows)?;
        write_frame(&dir, &mut pvd, frame, sim.time(), &sim.particles)?;
    }
    let wall = started.elapsed().as_secs_f64();
    plot_history(&dir, &rows)?;
    plot_particles(&dir.join("final_pressure.png"), &sim.particles, sim.time())?;
    let d = sim.diagnostics();
    let summary = serde_json::json!({
        "resinflow_version": env!("CARGO_PKG_VERSION"),
        "case": scene.name,
        "deck_file": deck.file.display().to_string(),
        "deck_hash": format!("{:016x}", deck.hash()),
        "deck": deck.canonical,
        "solver": format!("sph {D}D"),
        "status": if failure.is_some() { "failed" } else { "completed" },
        "failure": failure,
        "simulated_time_s": sim.time(),
        "end_time_s": end_time,
        "steps": sim.step_count(),
        "wall_time_s": wall,
        "steps_per_second": sim.step_count() as f64 / wall.max(1e-9),
        "particles": sim.particles.len(),
        "final": {
            "fluid_particles": d.fluid_particles,
            "fluid_mass_kg": d.fluid_mass,
            "kinetic_energy_J": d.kinetic_energy,
            "max_speed_m_per_s": d.max_speed,
        },
    });
    output::summary::write_summary(dir.join("summary.json"), &summary)?;
    eprintln!(
        "{}: {} steps, t = {:.6} s, wall {:.1} s ({:.1} steps/s), {} frames",
        scene.name,
        sim.step_count(),
        sim.time(),
        wall,
        sim.step_count() as f64 / wall.max(1e-9),
        frame + 1
    );
    drop(lock);
    match failure {
        Some(f) => Err(anyhow::anyhow!(
            "{f}; the last good state is frame {frame} in {}",
            dir.display()
        )),
        None => Ok(dir),
    }
}

/// PNG snapshot of the particles coloured by pressure (2D: x-y; 3D: projected on x-z).
fn plot_particles<const D: usize>(path: &Path, p: &sph::Particles<D>, time: f64) -> anyhow::Result<()> {
    let (a, b) = if D == 3 { (0, 2) } else { (0, 1) };
    let mut points = Vec::with_capacity(p.len());
    let mut values = Vec::with_capacity(p.len());
    for i in 0..p.len() {
        points.push([p.position[i][a], p.position[i][b]]);
        values.push(if p.kind[i] == sph::ParticleKind::Fluid {
            p.pressure[i]
        } else {
            f64::NAN
        });
    }
    output::plot::scatter_plot(
        path,
        &output::plot::ScatterPlot {
            title: format!("Particles at t = {time:.4} s (walls grey)"),
            y_label: if D == 3 { "z (m)".into() } else { "y (m)".into() },
            points,
            values,
            colour_bar_label: "pressure (Pa)".into(),
            ..Default::default()
        },
    )?;
    Ok(())
}

/// PNG plots of the history: kinetic energy and maximum speed over time.
fn plot_history(dir: &Path, rows: &[Vec<f64>]) -> anyhow::Result<()> {
    use output::plot::{line_plot, LinePlot, Series};
    let series = |col: usize, name: &str| {
        Series::line(name, rows.iter().map(|r| (r[0], r[col])).collect())
    };
    line_plot(
        dir.join("kinetic_energy.png"),
        &LinePlot {
            title: "Kinetic energy".into(),
            x_label: "time (s)".into(),
            y_label: "kinetic energy (J)".into(),
            series: vec![series(3, "fluid")],
            ..Default::default()
        },
    )?;
    line_plot(
        dir.join("max_speed.png"),
        &LinePlot {
            title: "Maximum fluid speed".into(),
            x_label: "time (s)".into(),
            y_label: "speed (m/s)".into(),
            series: vec![series(5, "max |u|")],
            ..Default::default()
        },
    )?;
    Ok(())
}
