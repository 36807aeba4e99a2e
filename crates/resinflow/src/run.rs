//! `resinflow run`: deck -> scene -> solver -> writers.

use crate::driver::{Cadence, CheckpointClock, DRIVER_COUNTS, DRIVER_TIMES};
use crate::EXIT_RUNTIME;
use case::{Scene, SphScene};
use output::checkpoint::{Checkpoint, SectionData};
use output::vtk::{Field, PvdSeries};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Columns of an SPH run's `history.csv`.
pub const SPH_HISTORY_COLUMNS: [&str; 10] = [
    "time_s",
    "step",
    "dt_s",
    "kinetic_energy_J",
    "fluid_mass_kg",
    "max_speed_m_per_s",
    "fluid_particles",
    "min_density_kg_per_m3",
    "max_density_kg_per_m3",
    "escaped_particles",
];

pub fn main(
    deck: &Path,
    set: &[String],
    force: bool,
    out: Option<PathBuf>,
    restart: Option<PathBuf>,
) -> ExitCode {
    let (loaded, summary, scene) = match crate::check::prepare(deck, set, force) {
        Ok(x) => x,
        Err(code) => return code,
    };
    for l in &summary.lines {
        eprintln!("{l}");
    }
    let interrupt = crate::interrupt::Interrupt::install();
    let result = match scene {
        Scene::Darcy(s) => {
            crate::run_darcy::run_darcy(*s, &loaded, out, restart.as_deref(), &interrupt)
        }
        Scene::Sph2(s) => run_sph(s, &loaded, out, restart.as_deref(), &interrupt),
        Scene::Sph3(s) => run_sph(s, &loaded, out, restart.as_deref(), &interrupt),
        Scene::Coupled(s) => {
            crate::run_coupled::run_coupled(*s, &loaded, out, restart.as_deref(), &interrupt)
        }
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

pub(crate) fn write_frame<const D: usize>(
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

/// Fill tracking of a mould-filling run (2D decks with a `[mould]`).
pub(crate) struct Filling<const D: usize> {
    pub(crate) info: case::sph_filling::FillingInfo,
    pub(crate) tracker: sph::FillTracker<D>,
    /// Label of open (non-preform) cavity nodes in the tracker.
    open_label: usize,
}

impl<const D: usize> Filling<D> {
    pub(crate) fn new(info: case::sph_filling::FillingInfo, dp: f64) -> anyhow::Result<Self> {
        let g = info.fill_grid;
        let open_label = info.preform_names.len();
        let labels = info
            .preform_of_node
            .iter()
            .map(|l| l.unwrap_or(open_label))
            .collect();
        let origin = nalgebra::SVector::<f64, D>::from_fn(|i, _| g.origin[i.min(1)]);
        let dims: [usize; D] = std::array::from_fn(|i| if i == 0 { g.nx } else { g.ny });
        let tracker =
            sph::FillTracker::new(origin, g.spacing, dims, info.cavity.clone(), labels, dp)?;
        Ok(Filling {
            info,
            tracker,
            open_label,
        })
    }

    fn columns(&self) -> Vec<String> {
        let mut c = vec!["filled_fraction".to_string()];
        for n in &self.info.preform_names {
            c.push(format!("filled_fraction_{n}"));
        }
        for n in &self.info.inlet_names {
            c.push(format!("inlet_pressure_{n}_Pa"));
        }
        c
    }

    fn values(&self, sim: &sph::Simulation<D>) -> Vec<f64> {
        let mut v = vec![self.tracker.total_filled_fraction()];
        for k in 0..self.info.preform_names.len() {
            v.push(self.tracker.filled_fraction(k));
        }
        v.extend(sim.inlet_pressures());
        v
    }

    /// Whether the mould is filled: every fill-map node along the vents wetted (the dry nodes
    /// left are cut off from every vent: dry spots), or, without vents, every cavity node.
    pub(crate) fn is_filled(&self) -> bool {
        let times = self.tracker.fill_times();
        if self.info.vent_nodes.is_empty() {
            self.tracker.total_filled_fraction() >= 1.0
        } else {
            self.info.vent_nodes.iter().all(|&k| times[k].is_finite())
        }
    }

    pub(crate) fn map(&self) -> crate::filling::FillTimeMap {
        let g = self.info.fill_grid;
        crate::filling::FillTimeMap {
            origin: g.origin,
            spacing: g.spacing,
            nx: g.nx,
            ny: g.ny,
            fill_time: self
                .tracker
                .fill_times()
                .iter()
                .map(|t| if t.is_finite() { Some(*t) } else { None })
                .collect(),
            cavity: self.info.cavity.clone(),
        }
    }
}

/// Fraction of the simulated time over which the end-of-run inlet pressure is fitted by a
/// straight line (summary `final_inlet_pressure_fit_Pa`).
const END_FIT_FRACTION: f64 = 0.05;

/// Solver kind recorded in SPH restart files.
const SPH_CHECKPOINT_KIND: &str = "sph";

/// What an SPH run's driver carries from step to step besides the simulation: the output
/// cadences and counters, the runaway-guard state and the warnings so far. A restart file
/// stores it in its `driver.*` sections, so that a restarted run writes exactly the frames and
/// history rows an uninterrupted one would.
#[derive(Debug, Clone, PartialEq)]
struct DriverState {
    /// Frames, history rows and the next checkpoint.
    cadence: Cadence,
    /// dt of the last step, s.
    last_dt: f64,
    /// dt of the first step, s (NaN before it): the base of `solver.min_dt_fraction`.
    first_dt: f64,
    /// Fluid mass at t = 0 (kg; kg/m in 2D).
    initial_fluid_mass: f64,
    /// Time the mould filled (`Filling::is_filled`), s (NaN: not yet).
    filled_at: f64,
    /// A mass-drift warning was given (`on_mass_drift = "warn"`).
    mass_warned: bool,
    /// The first escape from the domain box was reported.
    escape_warned: bool,
    /// Warnings so far (summary.json).
    warnings: Vec<String>,
}

const DRIVER_WARNINGS: &str = "driver.warnings";

impl DriverState {
    /// The state as checkpoint sections (`fill_times`: the fill tracker of a filling run).
    fn sections(&self, fill_times: Option<&[f64]>) -> Vec<(String, SectionData)> {
        let mut counts = self.cadence.counts().to_vec();
        counts.extend([u64::from(self.mass_warned), u64::from(self.escape_warned)]);
        let mut times = self.cadence.times().to_vec();
        times.extend([
            self.last_dt,
            self.first_dt,
            self.initial_fluid_mass,
            self.filled_at,
            self.cadence.next_checkpoint,
        ]);
        let mut v = vec![
            (DRIVER_COUNTS.to_string(), SectionData::U64(counts)),
            (DRIVER_TIMES.to_string(), SectionData::F64(times)),
            (
                DRIVER_WARNINGS.to_string(),
                SectionData::U8(self.warnings.join("\n").into_bytes()),
            ),
        ];
        v.extend(fill_times.map(crate::driver::fill_time_section));
        v
    }

    /// Reads the driver sections of `c`; `fill_nodes`: the node count of the fill tracker of a
    /// filling run (its fill times are returned).
    fn from_checkpoint(
        c: &Checkpoint,
        fill_nodes: Option<usize>,
    ) -> anyhow::Result<(DriverState, Option<Vec<f64>>)> {
        let n = c.u64s_exact(DRIVER_COUNTS, 5)?;
        let t = c.f64s_exact(DRIVER_TIMES, 9)?;
        let flag = |i: usize| -> anyhow::Result<bool> {
            match n[i] {
                0 => Ok(false),
                1 => Ok(true),
                v => anyhow::bail!(
                    "{}: checkpoint section `{DRIVER_COUNTS}` value {i} is {v}, expected 0 or 1",
                    c.path().display()
                ),
            }
        };
        let warnings = String::from_utf8(c.u8s(DRIVER_WARNINGS)?.to_vec()).map_err(|_| {
            anyhow::anyhow!(
                "{}: checkpoint section `{DRIVER_WARNINGS}` is not UTF-8 text",
                c.path().display()
            )
        })?;
        let fill = crate::driver::read_fill_times(c, fill_nodes)?;
        let state = DriverState {
            cadence: Cadence::from_parts(n, t, t[8])?,
            last_dt: t[4],
            first_dt: t[5],
            initial_fluid_mass: t[6],
            filled_at: t[7],
            mass_warned: flag(3)?,
            escape_warned: flag(4)?,
            warnings: warnings
                .split('\n')
                .filter(|w| !w.is_empty())
                .map(str::to_string)
                .collect(),
        };
        Ok((state, fill))
    }
}

/// Writes `dir/checkpoint.bin` (atomically): the simulation state, the driver state and, for
/// filling runs, the fill times.
fn write_sph_checkpoint<const D: usize>(
    dir: &Path,
    deck: &case::LoadedDeck,
    sim: &sph::Simulation<D>,
    st: &DriverState,
    filling: &Option<Filling<D>>,
) -> anyhow::Result<()> {
    let fill = filling.as_ref().map(|f| f.tracker.checkpoint_values());
    crate::driver::write_checkpoint(
        dir,
        SPH_CHECKPOINT_KIND,
        deck,
        (sim.time(), sim.step_count()),
        sim.state().to_sections(),
        st.sections(fill.as_deref()),
    )
}

/// Runaway checks after a step (issue 7 item 4): the time-step floor (every step) and, when
/// `global` (the driver passes the steps that write a history row, so that the O(N) sums are not
/// paid every step), non-finite fluid totals, the fluid mass balance and escapes from the domain
/// box. Returns the reason to stop, if any; warnings go to stderr and `st.warnings`.
fn check_guards<const D: usize>(
    sim: &sph::Simulation<D>,
    info: &sph::StepInfo,
    guards: &case::scene::RunGuards,
    st: &mut DriverState,
    global: bool,
) -> Option<String> {
    let at = format!("step {} (t = {} s)", info.step, info.time);
    let floor = guards.dt_floor(st.first_dt);
    if info.dt < floor {
        let lim = sim.time_step_limit();
        let source = match guards.min_dt {
            Some(m) if m >= floor => format!("solver.min_dt = {m:e} s"),
            _ => format!(
                "solver.min_dt_fraction = {} of the first step's dt {:e} s",
                guards.min_dt_fraction, st.first_dt
            ),
        };
        let particle = lim
            .particle_id
            .map(|id| format!("particle id {id}"))
            .unwrap_or_else(|| "no particle".into());
        return Some(format!(
            "time step collapsed at {at}: dt = {:e} s is below the floor {floor:e} s ({source}); \
             the next step is limited by {particle} through the {} (dt = {:e} s)",
            info.dt, lim.criterion, lim.dt
        ));
    }
    if !global {
        return None;
    }
    let d = sim.diagnostics();
    if !(d.kinetic_energy.is_finite() && d.max_density.is_finite() && d.min_density.is_finite()) {
        return Some(format!(
            "non-finite fluid state at {at}: kinetic energy {} J, density {} .. {} kg/m^3",
            d.kinetic_energy, d.min_density, d.max_density
        ));
    }
    let total = st.initial_fluid_mass + d.injected_mass;
    let drift = (d.fluid_mass + d.vented_mass - d.injected_mass - st.initial_fluid_mass)
        / total.max(f64::MIN_POSITIVE);
    if !(drift.is_finite() && drift.abs() <= guards.mass_tolerance) {
        let msg = format!(
            "fluid mass drift {drift:e} at {at} beyond solver.mass_tolerance = {:e}: fluid {:e} + \
             vented {:e} - injected {:e} - initial {:e} kg (per m in 2D)",
            guards.mass_tolerance,
            d.fluid_mass,
            d.vented_mass,
            d.injected_mass,
            st.initial_fluid_mass
        );
        if guards.stop_on_mass_drift {
            return Some(msg);
        }
        if !st.mass_warned {
            st.mass_warned = true;
            warn(
                st,
                format!("{msg}; going on (solver.on_mass_drift = \"warn\")"),
            );
        }
    }
    if d.escaped_particles > 0 && !st.escape_warned {
        st.escape_warned = true;
        warn(
            st,
            format!(
                "{} fluid particle(s) outside the domain box (boundaries.domain) at {at}: counted \
                 in history.csv (escaped_particles) and summary.json (excluded_particles); they \
                 are still simulated and stay in the mass balance",
                d.escaped_particles
            ),
        );
    }
    None
}

fn warn(st: &mut DriverState, msg: String) {
    eprintln!("warning: {msg}");
    st.warnings.push(msg);
}

fn run_sph<const D: usize>(
    scene: SphScene<D>,
    deck: &case::LoadedDeck,
    out: Option<PathBuf>,
    restart: Option<&Path>,
    interrupt: &crate::interrupt::Interrupt,
) -> anyhow::Result<PathBuf> {
    let dir = out.unwrap_or(scene.output.dir.clone());
    let guards = case::scene::run_guards(deck)?;
    let lock = output::lock::OutputDir::lock(&dir)?;
    std::fs::create_dir_all(dir.join("frames"))?;
    let started = Instant::now();
    let end_time = scene.end_time;
    let frame_interval = scene.output.frame_interval;
    let history_interval = scene.output.history_interval;
    let mut filling = match scene.filling.clone() {
        Some(info) if D == 2 => Some(Filling::<D>::new(info, scene.dp)?),
        _ => None,
    };
    let mut columns: Vec<String> = SPH_HISTORY_COLUMNS.iter().map(|s| s.to_string()).collect();
    if let Some(f) = &filling {
        columns.extend(f.columns());
    }
    let col_refs: Vec<&str> = columns.iter().map(|c| c.as_str()).collect();
    let history_path = dir.join("history.csv");
    let record = |history: &mut output::history::HistoryWriter,
                  sim: &sph::Simulation<D>,
                  filling: &Option<Filling<D>>,
                  dt: f64,
                  rows: &mut Vec<Vec<f64>>|
     -> anyhow::Result<()> {
        let d = sim.diagnostics();
        let mut row = vec![
            sim.time(),
            sim.step_count() as f64,
            dt,
            d.kinetic_energy,
            d.fluid_mass,
            d.max_speed,
            d.fluid_particles as f64,
            d.min_density,
            d.max_density,
            d.escaped_particles as f64,
        ];
        if let Some(f) = filling {
            row.extend(f.values(sim));
        }
        history.append(&row)?;
        rows.push(row);
        Ok(())
    };
    let (mut sim, mut st, mut history, mut pvd, mut rows) = match restart {
        Some(path) => {
            let ckpt = Checkpoint::read(path, SPH_CHECKPOINT_KIND, deck.hash())?;
            let state =
                sph::SimulationState::<D>::from_sections(&crate::driver::state_sections(&ckpt))
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let sim = sph::Simulation::from_state(scene.config, state)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let nodes = filling.as_ref().map(|f| f.tracker.fill_times().len());
            let (st, fill) = DriverState::from_checkpoint(&ckpt, nodes)?;
            crate::driver::restore_fill(filling.as_mut(), fill, path)?;
            let (history, rows, pvd) = crate::driver::resume_series(&dir, &col_refs, &st.cadence)?;
            eprintln!(
                "restarting from {} at t = {} s, step {}",
                path.display(),
                sim.time(),
                sim.step_count()
            );
            (sim, st, history, pvd, rows)
        }
        None => {
            let sim = sph::Simulation::new(scene.particles, scene.config)?;
            let mut history = output::history::HistoryWriter::create(&history_path, &col_refs)?;
            let mut pvd = PvdSeries::new(&dir, "case")?;
            write_frame(&dir, &mut pvd, 0, 0.0, &sim.particles)?;
            let mut rows = Vec::new();
            record(&mut history, &sim, &filling, 0.0, &mut rows)?;
            let st = DriverState {
                cadence: Cadence::start(
                    frame_interval,
                    history_interval,
                    scene.output.checkpoint_interval,
                ),
                last_dt: 0.0,
                first_dt: f64::NAN,
                initial_fluid_mass: sim.diagnostics().fluid_mass,
                filled_at: f64::NAN,
                mass_warned: false,
                escape_warned: false,
                warnings: Vec::new(),
            };
            (sim, st, history, pvd, rows)
        }
    };
    let mut progress = output::progress::Progress::new(end_time, &scene.name);
    // Steps of this session (a restarted run counts from its checkpoint) for the step rate.
    let first_step = sim.step_count();
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let mut checkpoints = CheckpointClock::new(&scene.output);
    let stop_when_filled = filling.as_ref().is_some_and(|f| f.info.stop_when_filled);
    while sim.time() < end_time * (1.0 - 1e-12) && (!stop_when_filled || st.filled_at.is_nan()) {
        let info = match sim.step() {
            Ok(info) => info,
            Err(e) => {
                // The particles still hold the last good state: it becomes the last frame.
                failure = Some(e.to_string());
                break;
            }
        };
        st.last_dt = info.dt;
        if st.first_dt.is_nan() {
            st.first_dt = info.dt;
        }
        let row_due = st.cadence.row_due(info.time);
        if let Some(f) = &mut filling {
            // evaluated once the fluid may have moved a tenth of a node spacing (`sph::fill`),
            // whatever the output cadence, so that the fill times do not depend on it
            f.tracker.update_when_moved(info.time, &sim.particles);
        }
        if row_due {
            record(&mut history, &sim, &filling, info.dt, &mut rows)?;
            st.cadence.recorded(info.step, info.time, history_interval);
        }
        if st.cadence.frame_due(info.time) {
            write_frame(&dir, &mut pvd, st.cadence.frame, info.time, &sim.particles)?;
            st.cadence.framed(info.step, info.time, frame_interval);
        }
        progress.update(info.time, info.step);
        if let Some(reason) = check_guards(&sim, &info, &guards, &mut st, row_due) {
            failure = Some(reason);
            break;
        }
        if let Some(f) = &filling {
            if st.filled_at.is_nan() && f.is_filled() {
                st.filled_at = info.time;
            }
        }
        if checkpoints.due(&mut st.cadence, info.time, interrupt.requested()) {
            history.sync()?;
            write_sph_checkpoint(&dir, deck, &sim, &st, &filling)?;
            checkpoints.written();
        }
        if interrupt.requested() {
            interrupted = true;
            // The interrupted state as a last row and frame; a restart drops both (it goes
            // on from the checkpoint's last regular row and frame).
            if st.cadence.recorded_step != info.step {
                record(&mut history, &sim, &filling, info.dt, &mut rows)?;
            }
            if st.cadence.framed_step != info.step {
                write_frame(&dir, &mut pvd, st.cadence.frame, info.time, &sim.particles)?;
            }
            break;
        }
    }
    progress.finish();
    // Index of the last frame written.
    let mut last_frame = st.cadence.frame - 1;
    let (row_missing, frame_missing) = (
        st.cadence.recorded_step != sim.step_count(),
        st.cadence.framed_step != sim.step_count(),
    );
    if frame_missing {
        last_frame = st.cadence.frame;
    }
    if !interrupted {
        if let Some(f) = &mut filling {
            f.tracker.update(sim.time(), &sim.particles);
        }
        // The end state (completed, or the last good state of a failed run) closes the series.
        if row_missing {
            record(&mut history, &sim, &filling, st.last_dt, &mut rows)?;
        }
        if frame_missing {
            write_frame(&dir, &mut pvd, st.cadence.frame, sim.time(), &sim.particles)?;
        }
        st.cadence
            .closed(sim.step_count(), sim.time(), row_missing, frame_missing);
        history.sync()?;
        write_sph_checkpoint(&dir, deck, &sim, &st, &filling)?;
    }
    let filled_at = (!st.filled_at.is_nan()).then_some(st.filled_at);
    let wall = started.elapsed().as_secs_f64();
    plot_history(&dir, &rows)?;
    plot_particles(&dir.join("final_pressure.png"), &sim.particles, sim.time())?;
    let mut filling_summary = serde_json::Value::Null;
    if let Some(f) = &filling {
        f.map().write(&dir, &scene.name)?;
        let base = SPH_HISTORY_COLUMNS.len() + 1 + f.info.preform_names.len();
        let pressure_cols: Vec<(String, usize)> = f
            .info
            .inlet_names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.clone(), base + k))
            .collect();
        crate::filling::plot_inlet_pressure(
            &dir.join("inlet_pressure.png"),
            &rows,
            &pressure_cols,
        )?;
        let last = rows.last().cloned().unwrap_or_default();
        let finals: serde_json::Map<String, serde_json::Value> = pressure_cols
            .iter()
            .map(|(n, c)| {
                (
                    n.clone(),
                    serde_json::json!(last.get(*c).copied().unwrap_or(f64::NAN)),
                )
            })
            .collect();
        // The probe carries the inflow's layer-by-layer sawtooth: the end value of a straight
        // line fitted over the last END_FIT_FRACTION of the run is the figure to compare.
        let fitted: serde_json::Map<String, serde_json::Value> = pressure_cols
            .iter()
            .map(|(n, c)| {
                let v = crate::filling::end_value(&rows, *c, END_FIT_FRACTION * sim.time());
                (n.clone(), serde_json::json!(v))
            })
            .collect();
        let fractions: serde_json::Map<String, serde_json::Value> = f
            .info
            .preform_names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.clone(), serde_json::json!(f.tracker.filled_fraction(k))))
            .collect();
        let dry: Vec<serde_json::Value> = f
            .tracker
            .dry_spots()
            .iter()
            .map(|s| serde_json::json!({"nodes": s.nodes, "area_m2": s.area, "centroid_m": s.centroid.as_slice()}))
            .collect();
        eprintln!(
            "{}: {:.2} % of the cavity wetted{}; {} dry spot(s)",
            scene.name,
            100.0 * f.tracker.total_filled_fraction(),
            filled_at
                .map(|t| format!(", mould filled at t = {t:.4} s"))
                .unwrap_or_else(|| ", the mould did not fill".into()),
            dry.len()
        );
        for (n, p) in &finals {
            eprintln!(
                "  inlet {n}: final injection pressure {:.4e} Pa ({:.4e} Pa from a line fitted over the last {:.0} % of the run)",
                p.as_f64().unwrap_or(f64::NAN),
                fitted[n].as_f64().unwrap_or(f64::NAN),
                100.0 * END_FIT_FRACTION
            );
        }
        let _ = f.open_label;
        filling_summary = serde_json::json!({
            "fill_time_s": filled_at,
            "stopped_when_filled": stop_when_filled && filled_at.is_some(),
            "filled_fraction": f.tracker.total_filled_fraction(),
            "filled_fraction_per_preform": fractions,
            "final_inlet_pressure_Pa": finals,
            "final_inlet_pressure_fit_Pa": fitted,
            "final_inlet_pressure_fit_window_s": END_FIT_FRACTION * sim.time(),
            "dry_spots": dry,
        });
    }
    let d = sim.diagnostics();
    let total = st.initial_fluid_mass + d.injected_mass;
    let drift = (d.fluid_mass + d.vented_mass - d.injected_mass - st.initial_fluid_mass)
        / total.max(f64::MIN_POSITIVE);
    let summary = serde_json::json!({
        "resinflow_version": env!("CARGO_PKG_VERSION"),
        "case": scene.name,
        "deck_file": deck.file.display().to_string(),
        "deck_hash": format!("{:016x}", deck.hash()),
        "deck": deck.canonical,
        "solver": format!("sph {D}D"),
        "status": if failure.is_some() { "failed" } else if interrupted { "interrupted" } else { "completed" },
        "failure": failure,
        "warnings": st.warnings,
        "restarted_from": restart.map(|p| p.display().to_string()),
        "simulated_time_s": sim.time(),
        "end_time_s": end_time,
        "steps": sim.step_count(),
        "wall_time_s": wall,
        "steps_per_second": (sim.step_count() - first_step) as f64 / wall.max(1e-9),
        "step_phases_s": sim
            .phase_times()
            .phases()
            .iter()
            .map(|&(phase, t)| (phase.to_string(), serde_json::json!(t)))
            .collect::<serde_json::Map<_, _>>(),
        "particles": sim.particles.len(),
        "filling": filling_summary,
        "guards": {
            "dt_floor_s": guards.dt_floor(st.first_dt),
            "mass_tolerance": guards.mass_tolerance,
            "on_mass_drift": if guards.stop_on_mass_drift { "stop" } else { "warn" },
        },
        "mass_balance": {
            "initial_fluid_kg": st.initial_fluid_mass,
            "fluid_kg": d.fluid_mass,
            "injected_kg": d.injected_mass,
            "vented_kg": d.vented_mass,
            "relative_drift": drift,
        },
        "excluded_particles": {
            "escaped": d.escaped_particles,
            "note": "fluid particles outside boundaries.domain: counted here and in history.csv, still simulated and in the mass balance",
        },
        "final": {
            "fluid_particles": d.fluid_particles,
            "fluid_mass_kg": d.fluid_mass,
            "kinetic_energy_J": d.kinetic_energy,
            "max_speed_m_per_s": d.max_speed,
            "escaped_particles": d.escaped_particles,
            "vented_particles": d.vented_particles,
            "injected_particles": d.injected_particles,
            "wall_corrections": d.wall_corrections,
            "wall_velocity_corrections": d.wall_velocity_corrections,
            "outside_walls": d.outside_walls,
        },
    });
    output::summary::write_summary(dir.join("summary.json"), &summary)?;
    eprintln!(
        "{}: {} steps, t = {:.6} s, wall {:.1} s ({:.1} steps/s), {} frames",
        scene.name,
        sim.step_count(),
        sim.time(),
        wall,
        (sim.step_count() - first_step) as f64 / wall.max(1e-9),
        last_frame + 1
    );
    drop(lock);
    if let Some(f) = failure {
        return Err(anyhow::anyhow!(
            "{f}; the last good state is frame {last_frame} in {}",
            dir.display()
        ));
    }
    if interrupted {
        return Err(crate::driver::interrupted_error(
            sim.time(),
            sim.step_count(),
            deck,
            &dir,
        ));
    }
    Ok(dir)
}

/// PNG snapshot of the particles coloured by pressure (2D: x-y; 3D: projected on x-z).
pub(crate) fn plot_particles<const D: usize>(
    path: &Path,
    p: &sph::Particles<D>,
    time: f64,
) -> anyhow::Result<()> {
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
            y_label: if D == 3 {
                "z (m)".into()
            } else {
                "y (m)".into()
            },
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
    let series =
        |col: usize, name: &str| Series::line(name, rows.iter().map(|r| (r[0], r[col])).collect());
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

#[cfg(test)]
mod tests {
    use super::*;
    use case::scene::RunGuards;
    use nalgebra::Vector2;
    use output::checkpoint::CheckpointWriter;
    use sph::{Murnaghan, ParticleKind, Particles, Simulation, SphConfig};

    /// A 6 x 6 water block on a floor of 3 wall layers, under gravity; a domain box.
    fn block() -> Simulation<2> {
        let dp = 0.01;
        let mut p = Particles::<2>::new();
        for j in -3..6 {
            for i in 0..6 {
                let kind = if j < 0 {
                    ParticleKind::Wall
                } else {
                    ParticleKind::Fluid
                };
                let x = Vector2::new((i as f64 + 0.5) * dp, (j as f64 + 0.5) * dp);
                p.push(
                    kind,
                    x,
                    Vector2::zeros(),
                    1000.0,
                    1000.0 * dp * dp,
                    1.3 * dp,
                );
            }
        }
        let eos = Murnaghan::with_sound_speed(1000.0, 0.0, 10.0, 7.0).unwrap();
        let mut c = SphConfig::<2>::new(eos);
        c.gravity = Vector2::new(0.0, -9.81);
        c.domain = Some((Vector2::new(-1.0, -1.0), Vector2::new(1.0, 1.0)));
        Simulation::new(p, c).unwrap()
    }

    fn guards() -> RunGuards {
        RunGuards {
            min_dt: None,
            min_dt_fraction: 1e-3,
            mass_tolerance: 1e-9,
            stop_on_mass_drift: true,
        }
    }

    fn fresh(sim: &Simulation<2>) -> DriverState {
        DriverState {
            cadence: Cadence::start(0.1, 0.01, None),
            last_dt: 0.0,
            first_dt: f64::NAN,
            initial_fluid_mass: sim.diagnostics().fluid_mass,
            filled_at: f64::NAN,
            mass_warned: false,
            escape_warned: false,
            warnings: Vec::new(),
        }
    }

    #[test]
    fn a_healthy_run_passes_the_guards() {
        let mut sim = block();
        let mut st = fresh(&sim);
        for _ in 0..20 {
            let info = sim.step().unwrap();
            if st.first_dt.is_nan() {
                st.first_dt = info.dt;
            }
            assert_eq!(check_guards(&sim, &info, &guards(), &mut st, true), None);
        }
        assert!(st.warnings.is_empty(), "{:?}", st.warnings);
    }

    #[test]
    fn a_time_step_below_the_floor_stops_with_step_time_and_particle() {
        let mut sim = block();
        let mut st = fresh(&sim);
        let info = sim.step().unwrap();
        st.first_dt = info.dt;
        // An absolute floor above the actual dt.
        let g = RunGuards {
            min_dt: Some(1.0),
            ..guards()
        };
        let why = check_guards(&sim, &info, &g, &mut st, true).expect("stops");
        assert!(why.contains("time step collapsed at step 1 (t = "), "{why}");
        assert!(
            why.contains("below the floor 1e0 s (solver.min_dt = 1e0 s)"),
            "{why}"
        );
        assert!(why.contains("limited by particle id "), "{why}");
        assert!(why.contains("acoustic (CFL) limit"), "{why}");
        // The relative floor: a first dt 2000 x the actual one puts the floor above it.
        st.first_dt = 2000.0 * info.dt;
        let why = check_guards(&sim, &info, &guards(), &mut st, true).expect("stops");
        assert!(why.contains("solver.min_dt_fraction = 0.001"), "{why}");
        // 999 x: the floor is just below the step.
        st.first_dt = 999.0 * info.dt;
        assert_eq!(check_guards(&sim, &info, &guards(), &mut st, true), None);
    }

    #[test]
    fn a_mass_drift_stops_or_warns_once() {
        let mut sim = block();
        let mut st = fresh(&sim);
        let info = sim.step().unwrap();
        st.first_dt = info.dt;
        // Perturb one fluid particle's mass by 1e-6 of the total (36 particles).
        let i = sim
            .particles
            .kind
            .iter()
            .position(|k| *k == ParticleKind::Fluid)
            .unwrap();
        sim.particles.mass[i] *= 1.0 + 36e-6;
        // Between history rows only the time-step floor is checked.
        assert_eq!(check_guards(&sim, &info, &guards(), &mut st, false), None);
        let why = check_guards(&sim, &info, &guards(), &mut st, true).expect("stops");
        assert!(why.starts_with("fluid mass drift 1.0000"), "{why}");
        assert!(why.contains("e-6 at step 1 (t = "), "{why}");
        assert!(why.contains("beyond solver.mass_tolerance = 1e-9"), "{why}");
        // Within a looser tolerance: nothing.
        let loose = RunGuards {
            mass_tolerance: 2e-6,
            ..guards()
        };
        assert_eq!(check_guards(&sim, &info, &loose, &mut st, true), None);
        // on_mass_drift = "warn": one warning, the run goes on.
        let warn = RunGuards {
            stop_on_mass_drift: false,
            ..guards()
        };
        assert_eq!(check_guards(&sim, &info, &warn, &mut st, true), None);
        assert_eq!(check_guards(&sim, &info, &warn, &mut st, true), None);
        assert_eq!(st.warnings.len(), 1, "{:?}", st.warnings);
        assert!(st.warnings[0].contains("going on"), "{:?}", st.warnings);
        // A non-finite mass or velocity stops as well.
        sim.particles.mass[i] = f64::NAN;
        let why = check_guards(&sim, &info, &guards(), &mut st, true).expect("stops");
        assert!(why.starts_with("non-finite fluid state at step 1"), "{why}");
        sim.particles.mass[i] = 1e-300;
        let why = check_guards(&sim, &info, &guards(), &mut st, true).expect("stops");
        assert!(why.starts_with("fluid mass drift -2.7"), "{why}");
        sim.particles.velocity[i][0] = f64::INFINITY;
        let why = check_guards(&sim, &info, &guards(), &mut st, true).expect("stops");
        assert!(why.contains("kinetic energy inf J"), "{why}");
    }

    #[test]
    fn escaped_particles_are_reported_once() {
        let mut sim = block();
        sim.config.domain = Some((Vector2::new(-1.0, -1.0), Vector2::new(1.0, 0.045)));
        let mut st = fresh(&sim);
        let info = sim.step().unwrap();
        st.first_dt = info.dt;
        let n = sim.diagnostics().escaped_particles;
        assert_eq!(n, 6, "the top row is above the box");
        assert_eq!(check_guards(&sim, &info, &guards(), &mut st, true), None);
        assert_eq!(check_guards(&sim, &info, &guards(), &mut st, true), None);
        assert_eq!(st.warnings.len(), 1);
        assert!(
            st.warnings[0].starts_with("6 fluid particle(s) outside the domain box"),
            "{:?}",
            st.warnings
        );
    }

    #[test]
    fn driver_state_round_trips_through_a_checkpoint() {
        let sim = block();
        let mut st = fresh(&sim);
        st.first_dt = 1e-4;
        st.cadence.next_checkpoint = 0.25;
        st.escape_warned = true;
        st.warnings = vec!["one".into(), "two".into()];
        let fill = [0.5, f64::NAN, 0.0];
        let mut w = CheckpointWriter::new("sph", 7, 0.0, 0);
        for (name, data) in st.sections(Some(&fill)) {
            w = w.section(&name, data);
        }
        let bytes = w.to_bytes(Path::new("c.bin")).unwrap();
        let c = Checkpoint::from_bytes(&bytes, Path::new("c.bin"), "sph", 7).unwrap();
        let (back, times) = DriverState::from_checkpoint(&c, Some(3)).unwrap();
        // NaN fields compare unequal: compare the debug text.
        assert_eq!(format!("{back:?}"), format!("{st:?}"));
        let times = times.unwrap();
        assert_eq!((times[0], times[1].is_nan(), times[2]), (0.5, true, 0.0));
        let e = DriverState::from_checkpoint(&c, Some(4))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`driver.fill_time` has 3 values, expected 4 (the fill times of the deck's fill map) or 6 (with the evaluation schedule)"),
            "{e}"
        );
    }
}
