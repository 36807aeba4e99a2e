//! `resinflow run` of a coupled deck (a `[mould]` with a `[[solid]]`): SPH filling, explicit FE
//! and penalty contact in one loop (`coupled::CoupledSimulation`), the `support` conditions
//! constraints of the FE step. Writes one PVD series with two parts per frame (part 0:
//! particles, part 1: the FE mesh with its displacement and stress), `history.csv`,
//! `inlet_pressure.png` with the 1D model of the case overlaid, `core_displacement.png`,
//! `core_lift.png` (the core face's lift over the pressure probe, run and model, with the onset
//! lift), `gap_profile.png`, the fill-time map and `summary.json` with the comparison numbers.
//!
//! Restart files (`checkpoint.bin`, kind `coupled`) are written at the SPH runs' cadences
//! (`output.checkpoint_interval` in simulated time, `output.checkpoint_wall_interval` in wall
//! time), on SIGINT/SIGTERM and at the end: the coupled state (`coupled::CoupledState`: SPH,
//! FE, contact-free driver state, gap-refresh positions) and this driver's cadences, counters,
//! pressure-probe mean and fill times. `--restart` continues from it to the same outputs, byte
//! for byte, as an uninterrupted run.

use crate::driver::{Cadence, CheckpointClock, DRIVER_COUNTS, DRIVER_TIMES};
use crate::run::{plot_particles, Filling};
use case::coupled_scene::CoupledScene;
use output::checkpoint::{Checkpoint, SectionData};
use output::vtk::{Cell, CellType, Field, PvdSeries};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Columns of a coupled run's `history.csv`.
pub const COUPLED_HISTORY_COLUMNS: [&str; 14] = [
    "time_s",
    "step",
    "dt_s",
    "dt_sph_s",
    "dt_fem_s",
    "dt_contact_s",
    "probe_pressure_mean_Pa",
    "core_max_displacement_m",
    "filled_fraction",
    "contact_pairs",
    "max_penetration_m",
    "fluid_particles",
    "kinetic_energy_J",
    "probe_face_lift_m",
];

/// Index of `probe_face_lift_m` in [`COUPLED_HISTORY_COLUMNS`].
const LIFT_COLUMN: usize = 13;

/// Solver kind recorded in coupled restart files.
const COUPLED_CHECKPOINT_KIND: &str = "coupled";

/// What the last step reported that a history row shows.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LastStep {
    dt: f64,
    dt_sph: f64,
    dt_fem: f64,
    dt_contact: f64,
    contact_pairs: f64,
    max_penetration: f64,
}

impl LastStep {
    fn of(i: &coupled::CoupledStepInfo) -> Self {
        LastStep {
            dt: i.dt,
            dt_sph: i.dt_sph,
            dt_fem: i.dt_fem,
            dt_contact: i.dt_contact,
            contact_pairs: i.contact_pairs as f64,
            max_penetration: i.max_penetration,
        }
    }
}

/// What the coupled run's driver carries from step to step besides the simulation (stored in
/// the `driver.*` sections of a restart file).
#[derive(Debug, Clone, PartialEq)]
struct DriverState {
    /// Frames, history rows and the next checkpoint.
    cadence: Cadence,
    /// Times the fill reached `FILLED` and 1, s.
    filled_99: Option<f64>,
    filled_at: Option<f64>,
    /// Wall seconds of contact, SPH, FE and gap work so far.
    seconds: [f64; 4],
    /// The last step's report (None before the first step).
    last_info: Option<LastStep>,
}

const DRIVER_TIMES_LEN: usize = 19;

fn nan_none(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn none_nan(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

impl DriverState {
    fn sections(
        &self,
        mean: &PressureMean,
        fill_times: Option<&[f64]>,
    ) -> Vec<(String, SectionData)> {
        let l = self.last_info.unwrap_or_default();
        let mut times = self.cadence.times().to_vec();
        times.extend([
            self.cadence.next_checkpoint,
            nan_none(self.filled_99),
            nan_none(self.filled_at),
            mean.sum,
            mean.time,
        ]);
        times.extend(self.seconds);
        times.extend([
            l.dt,
            l.dt_sph,
            l.dt_fem,
            l.dt_contact,
            l.contact_pairs,
            l.max_penetration,
        ]);
        debug_assert_eq!(times.len(), DRIVER_TIMES_LEN);
        let mut counts = self.cadence.counts().to_vec();
        counts.push(u64::from(self.last_info.is_some()));
        let mut v = vec![
            (DRIVER_COUNTS.to_string(), SectionData::U64(counts)),
            (DRIVER_TIMES.to_string(), SectionData::F64(times)),
        ];
        v.extend(fill_times.map(crate::driver::fill_time_section));
        v
    }

    /// Reads the driver sections of `c` (`fill_nodes`: the fill tracker's node count of a
    /// filling run, whose fill times are returned).
    fn from_checkpoint(
        c: &Checkpoint,
        fill_nodes: Option<usize>,
    ) -> anyhow::Result<(DriverState, PressureMean, Option<Vec<f64>>)> {
        let n = c.u64s_exact(DRIVER_COUNTS, 4)?;
        let t = c.f64s_exact(DRIVER_TIMES, DRIVER_TIMES_LEN)?;
        if n[3] > 1 || n[0] == 0 {
            anyhow::bail!(
                "{}: checkpoint section `{DRIVER_COUNTS}` is {n:?}, expected [frame >= 1, step, step, 0 or 1]",
                c.path().display()
            );
        }
        let fill = crate::driver::read_fill_times(c, fill_nodes)?;
        let state = DriverState {
            cadence: Cadence::from_parts(n, t, t[4])?,
            filled_99: none_nan(t[5]),
            filled_at: none_nan(t[6]),
            seconds: [t[9], t[10], t[11], t[12]],
            last_info: (n[3] == 1).then_some(LastStep {
                dt: t[13],
                dt_sph: t[14],
                dt_fem: t[15],
                dt_contact: t[16],
                contact_pairs: t[17],
                max_penetration: t[18],
            }),
        };
        let mean = PressureMean {
            sum: t[7],
            time: t[8],
        };
        Ok((state, mean, fill))
    }
}

/// Writes `dir/checkpoint.bin` (atomically): the coupled state, the driver state and, for
/// filling runs, the fill times.
fn write_coupled_checkpoint(
    dir: &Path,
    deck: &case::LoadedDeck,
    sim: &coupled::CoupledSimulation<2>,
    st: &DriverState,
    mean: &PressureMean,
    filling: &Option<Filling<2>>,
) -> anyhow::Result<()> {
    let fill = filling.as_ref().map(|f| f.tracker.checkpoint_values());
    crate::driver::write_checkpoint(
        dir,
        COUPLED_CHECKPOINT_KIND,
        deck,
        (sim.time(), sim.step_count()),
        sim.state().to_sections(),
        st.sections(mean, fill.as_deref()),
    )
}

/// Simpson panels per smooth piece of the model's integrals (converged far below plot accuracy).
const MODEL_PANELS: usize = 64;

fn mesh_frame(dir: &Path, index: usize, fem: &fem::FeSolver<2>) -> anyhow::Result<String> {
    let name = format!("frames/mesh_{index:05}.vtu");
    let points: Vec<[f64; 3]> = fem.positions().iter().map(|x| [x[0], x[1], 0.0]).collect();
    let mesh = fem.mesh();
    let cells = (0..mesh.n_elements())
        .map(|e| Cell::new(CellType::Quad, mesh.element_nodes(e)))
        .collect::<Result<Vec<_>, _>>()?;
    let displacement: Vec<[f64; 3]> = fem
        .displacements()
        .iter()
        .map(|u| [u[0], u[1], 0.0])
        .collect();
    let velocity: Vec<[f64; 3]> = fem.velocities().iter().map(|v| [v[0], v[1], 0.0]).collect();
    let stress = fem.element_stress();
    let syy: Vec<f64> = stress.iter().map(|s| s[(1, 1)]).collect();
    let sxx: Vec<f64> = stress.iter().map(|s| s[(0, 0)]).collect();
    let sxy: Vec<f64> = stress.iter().map(|s| s[(0, 1)]).collect();
    output::vtk::write_mesh_vtu(
        dir.join(&name),
        &points,
        &cells,
        &[
            Field::vector("displacement", &displacement),
            Field::vector("velocity", &velocity),
        ],
        &[
            Field::scalar("stress_xx", &sxx),
            Field::scalar("stress_yy", &syy),
            Field::scalar("stress_xy", &sxy),
        ],
    )?;
    Ok(name)
}

fn particle_frame(dir: &Path, index: usize, p: &sph::Particles<2>) -> anyhow::Result<String> {
    let name = format!("frames/particles_{index:05}.vtu");
    let points: Vec<[f64; 3]> = p.position.iter().map(|x| [x[0], x[1], 0.0]).collect();
    let velocity: Vec<[f64; 3]> = p.velocity.iter().map(|v| [v[0], v[1], 0.0]).collect();
    let kind: Vec<i32> = p.kind.iter().map(|k| *k as i32).collect();
    let id: Vec<i32> = p.id.iter().map(|k| *k as i32).collect();
    output::vtk::write_points_vtu(
        dir.join(&name),
        &points,
        &[
            Field::vector("velocity", &velocity),
            Field::scalar("pressure", &p.pressure),
            Field::scalar("density", &p.density),
            Field::scalar("porosity", &p.porosity),
            Field::int("kind", &kind),
            Field::int("id", &id),
        ],
    )?;
    Ok(name)
}

/// Both parts of frame `index` at `time` into the one PVD.
fn write_frames(
    dir: &Path,
    pvd: &mut PvdSeries,
    index: usize,
    time: f64,
    sim: &coupled::CoupledSimulation<2>,
) -> anyhow::Result<()> {
    let a = particle_frame(dir, index, &sim.sph().particles)?;
    let b = mesh_frame(dir, index, sim.fem())?;
    pvd.add_part(time, 0, &a)?;
    pvd.add_part(time, 1, &b)?;
    Ok(())
}

/// Time-weighted mean of the inlet pressure since the last history row (the probe's pressure
/// carries the acoustic and particle-entry noise of a weakly compressible fill).
#[derive(Debug, Default, Clone, PartialEq)]
struct PressureMean {
    sum: f64,
    time: f64,
}

impl PressureMean {
    fn add(&mut self, p: f64, dt: f64) {
        if p.is_finite() {
            self.sum += p * dt;
            self.time += dt;
        }
    }

    /// The mean (Pa), reset; `None` when no sample.
    fn take(&mut self) -> Option<f64> {
        let m = (self.time > 0.0).then(|| self.sum / self.time);
        *self = PressureMean::default();
        m
    }
}

/// Largest displacement magnitude of the FE nodes, m.
fn max_displacement(fem: &fem::FeSolver<2>) -> f64 {
    fem.displacements()
        .iter()
        .map(|u| u.norm())
        .fold(0.0, f64::max)
}

/// Gap along the bound face: (x, gap) of its nodes sorted along the wall, m.
fn gap_along_face(scene: &CoupledScene, fem: &fem::FeSolver<2>) -> Vec<(f64, f64)> {
    let Some(g) = scene.gaps.first() else {
        return Vec::new();
    };
    let axis = if g.wall_normal[1] != 0.0 { 1 } else { 0 };
    let lateral = 1 - axis;
    let mut nodes: Vec<usize> = g.faces.iter().flat_map(|f| f.nodes().to_vec()).collect();
    nodes.sort_unstable();
    nodes.dedup();
    let mut out: Vec<(f64, f64)> = nodes
        .iter()
        .map(|&n| {
            let x = fem.positions()[n];
            (
                x[lateral],
                (x[axis] - g.wall_point[axis]) * g.wall_normal[axis],
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

pub fn run_coupled(
    mut scene: CoupledScene,
    deck: &case::LoadedDeck,
    out: Option<PathBuf>,
    restart: Option<&Path>,
    interrupt: &crate::interrupt::Interrupt,
) -> anyhow::Result<PathBuf> {
    let dir = out.unwrap_or(scene.sph.output.dir.clone());
    let lock = output::lock::OutputDir::lock(&dir)?;
    std::fs::create_dir_all(dir.join("frames"))?;
    let started = Instant::now();
    let name = scene.sph.name.clone();
    let end_time = scene.sph.end_time;
    let frame_interval = scene.sph.output.frame_interval;
    let history_interval = scene.sph.output.history_interval;
    let dp = scene.sph.dp;
    let (x_lo, x_hi) = verify::sandwich_cases::scene_probe_band(&scene);
    let probe = 0.5 * (x_lo + x_hi);
    // the core face's lift over the probe (history column, core_lift.png)
    let face_probe =
        verify::sandwich_cases::FaceProbe::new(&scene, scene.fem_model.mesh.nodes(), probe);
    let mut filling = match scene.sph.filling.clone() {
        Some(info) => Some(Filling::<2>::new(info, dp)?),
        None => None,
    };
    let mut run = scene.simulation().map_err(|e| anyhow::anyhow!(e))?;
    let history_path = dir.join("history.csv");
    let (mut history, mut pvd, mut rows, mut st, mut mean) = match restart {
        Some(path) => {
            let ckpt = Checkpoint::read(path, COUPLED_CHECKPOINT_KIND, deck.hash())?;
            let state =
                coupled::CoupledState::<2>::from_sections(&crate::driver::state_sections(&ckpt))
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            run.sim
                .restore(state)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let nodes = filling.as_ref().map(|f| f.tracker.fill_times().len());
            let (st, mean, fill) = DriverState::from_checkpoint(&ckpt, nodes)?;
            crate::driver::restore_fill(filling.as_mut(), fill, path)?;
            let (history, rows, pvd) =
                crate::driver::resume_series(&dir, &COUPLED_HISTORY_COLUMNS, &st.cadence)?;
            eprintln!(
                "restarting from {} at t = {} s, step {}",
                path.display(),
                run.sim.time(),
                run.sim.step_count()
            );
            (history, pvd, rows, st, mean)
        }
        None => {
            let history =
                output::history::HistoryWriter::create(&history_path, &COUPLED_HISTORY_COLUMNS)?;
            let mut pvd = PvdSeries::new(&dir, "case")?;
            write_frames(&dir, &mut pvd, 0, 0.0, &run.sim)?;
            let st = DriverState {
                cadence: Cadence::start(
                    frame_interval,
                    history_interval,
                    scene.sph.output.checkpoint_interval,
                ),
                filled_99: None,
                filled_at: None,
                seconds: [0.0; 4],
                last_info: None,
            };
            (history, pvd, Vec::new(), st, PressureMean::default())
        }
    };
    let record = |history: &mut output::history::HistoryWriter,
                  sim: &coupled::CoupledSimulation<2>,
                  mean_pressure: &mut PressureMean,
                  filling: &Option<Filling<2>>,
                  info: Option<&LastStep>,
                  rows: &mut Vec<Vec<f64>>|
     -> anyhow::Result<()> {
        let d = sim.sph().diagnostics();
        let p_in = mean_pressure.take().unwrap_or(f64::NAN);
        let filled = filling
            .as_ref()
            .map_or(f64::NAN, |f| f.tracker.total_filled_fraction());
        let i = info.copied().unwrap_or_default();
        let row = vec![
            sim.time(),
            sim.step_count() as f64,
            i.dt,
            i.dt_sph,
            i.dt_fem,
            i.dt_contact,
            p_in,
            max_displacement(sim.fem()),
            filled,
            i.contact_pairs,
            i.max_penetration,
            d.fluid_particles as f64,
            d.kinetic_energy,
            face_probe
                .as_ref()
                .map_or(f64::NAN, |f| f.lift(sim.fem().displacements())),
        ];
        history.append(&row)?;
        rows.push(row);
        Ok(())
    };
    if restart.is_none() {
        record(&mut history, &run.sim, &mut mean, &filling, None, &mut rows)?;
    }
    let mut progress = output::progress::Progress::new(end_time, &name);
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let first_step = run.sim.step_count();
    let mut checkpoints = CheckpointClock::new(&scene.sph.output);
    while run.sim.time() < end_time * (1.0 - 1e-12) && st.filled_at.is_none() {
        let info = match run.step() {
            Ok(info) => info,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        st.seconds[0] += info.seconds_contact;
        st.seconds[1] += info.seconds_sph;
        st.seconds[2] += info.seconds_fem;
        st.seconds[3] += info.seconds_gap;
        st.last_info = Some(LastStep::of(&info));
        if let Some(f) = &mut filling {
            // evaluated once the fluid may have moved a tenth of a node spacing (`sph::fill`),
            // as in `resinflow run` of SPH decks
            f.tracker
                .update_when_moved(info.time, &run.sim.sph().particles);
        }
        if let Some(p) = verify::sandwich_cases::band_pressure(&run.sim.sph().particles, x_lo, x_hi)
        {
            mean.add(p, info.dt);
        }
        if st.cadence.row_due(info.time) {
            record(
                &mut history,
                &run.sim,
                &mut mean,
                &filling,
                st.last_info.as_ref(),
                &mut rows,
            )?;
            st.cadence.recorded(info.step, info.time, history_interval);
        }
        if st.cadence.frame_due(info.time) {
            write_frames(&dir, &mut pvd, st.cadence.frame, info.time, &run.sim)?;
            st.cadence.framed(info.step, info.time, frame_interval);
        }
        progress.update(info.time, info.step);
        if let Some(f) = &filling {
            if st.filled_99.is_none()
                && f.tracker.total_filled_fraction() >= verify::sandwich_cases::FILLED
            {
                st.filled_99 = Some(info.time);
            }
            if f.tracker.total_filled_fraction() >= 1.0 {
                st.filled_at = Some(info.time);
            }
        }
        // read once: a signal arriving now is acted on at the next step, after its checkpoint
        let stop = interrupt.requested();
        if checkpoints.due(&mut st.cadence, info.time, stop) {
            history.sync()?;
            write_coupled_checkpoint(&dir, deck, &run.sim, &st, &mean, &filling)?;
            checkpoints.written();
        }
        if stop {
            interrupted = true;
            failure = Some(format!(
                "interrupted by a signal at step {} (t = {} s); outputs up to this step are written",
                info.step, info.time
            ));
            break;
        }
    }
    progress.finish();
    // The end state (completed, failed or interrupted) closes the series; a restart from the
    // interruption's checkpoint drops the extra row and frame again.
    let mut frame = st.cadence.frame - 1;
    let (row_missing, frame_missing) = (
        st.cadence.recorded_step != run.sim.step_count(),
        st.cadence.framed_step != run.sim.step_count(),
    );
    if row_missing {
        record(
            &mut history,
            &run.sim,
            &mut mean,
            &filling,
            st.last_info.as_ref(),
            &mut rows,
        )?;
    }
    if frame_missing {
        write_frames(&dir, &mut pvd, st.cadence.frame, run.sim.time(), &run.sim)?;
        frame = st.cadence.frame;
    }
    if !interrupted {
        st.cadence.closed(
            run.sim.step_count(),
            run.sim.time(),
            row_missing,
            frame_missing,
        );
        history.sync()?;
        write_coupled_checkpoint(&dir, deck, &run.sim, &st, &mean, &filling)?;
    }
    drop(history);
    let seconds = st.seconds;
    let filled_99 = st.filled_99;
    let filled_at = st.filled_at;
    let wall = started.elapsed().as_secs_f64();
    // Plots and the comparison with the 1D model.
    // The pressure column holds interval means: compare at the intervals' mid-times.
    let times: Vec<f64> = rows
        .iter()
        .enumerate()
        .map(|(k, r)| {
            if k == 0 {
                r[0]
            } else {
                0.5 * (rows[k - 1][0] + r[0])
            }
        })
        .collect();
    let p_run: Vec<f64> = rows.iter().map(|r| r[6]).collect();
    let mut lift_series: Vec<output::plot::Series> = Vec::new();
    let fill_time = filled_99.or(filled_at).unwrap_or(run.sim.time());
    let mut series = vec![output::plot::Series::line(
        "FE-SPH (probe near the inlet, interval mean)",
        times
            .iter()
            .zip(&p_run)
            .filter(|(_, p)| p.is_finite())
            .map(|(t, p)| (*t, *p))
            .collect(),
    )];
    let mut comparison = serde_json::Value::Null;
    let gap_run = gap_along_face(&scene, run.sim.fem());
    let mut gap_series = vec![output::plot::Series::line(
        "FE core face",
        gap_run.iter().map(|(x, g)| (*x, g * 1e3)).collect(),
    )];
    match &scene.model {
        Ok(model) => {
            let n = 200;
            let curve: Vec<(f64, f64)> = (0..=n)
                .map(|i| {
                    let t = fill_time * i as f64 / n as f64;
                    (t, model.probe_pressure(t, probe, MODEL_PANELS))
                })
                .collect();
            series.push(output::plot::Series::line("1D model (Winkler core)", curve));
            let rigid = case::sandwich_model::SandwichModel {
                core_oedometric_modulus: f64::INFINITY,
                ..model.clone()
            };
            series.push(output::plot::Series::line(
                "1D model, rigid core",
                (0..=n)
                    .map(|i| {
                        let t = fill_time * i as f64 / n as f64;
                        (t, rigid.probe_pressure(t, probe, MODEL_PANELS))
                    })
                    .collect(),
            ));
            // The window ends when the run or the model has filled the skin.
            let skin_length = scene.gaps.first().map(|g| {
                let lateral = if g.wall_normal[1] != 0.0 { 0 } else { 1 };
                g.region_max[lateral] - g.region_min[lateral]
            });
            let model_fill = skin_length
                .map(|length| model.state_at_front(length, MODEL_PANELS).time)
                .unwrap_or(f64::INFINITY);
            // The transient model (storage of the opening gap included): the reference of
            // `resinflow validate sandwich/inlet_pressure`.
            let transient = skin_length.map(|length| model.transient(length, 160, 800));
            // both series through the same centred mean of at least FILTER_WINDOW (acoustics)
            let filter = case::sandwich_model::filter_half_width(
                times.get(2).zip(times.get(1)).map_or(0.0, |(b, a)| b - a),
            );
            let mut transient_comparison = serde_json::Value::Null;
            match transient {
                Some(Ok(tr)) => {
                    let onset = model.onset(MODEL_PANELS).time;
                    series.push(output::plot::Series::line(
                        "1D model, transient (gap storage)",
                        (0..=n)
                            .map(|i| {
                                let t = fill_time * i as f64 / n as f64;
                                (t, tr.pressure_at(probe, t))
                            })
                            .collect(),
                    ));
                    let ct = tr.compare_filtered(
                        &times,
                        &p_run,
                        probe,
                        fill_time.min(tr.fill_time),
                        onset,
                        filter,
                    );
                    eprintln!(
                        "{name}: inlet pressure vs the transient 1D model over the second half of the fill: max {:.2} %, rms {:.2} % ({} samples); model fill {:.4e} s",
                        100.0 * ct.pressure_error_max,
                        100.0 * ct.pressure_error_rms,
                        ct.samples,
                        tr.fill_time
                    );
                    // The onset of the core's deformation: the face over the probe lifted by
                    // the model's onset lift (both series through the same filter).
                    let delta = model.onset_lift();
                    let end = fill_time.min(tr.fill_time);
                    let (mut lt, mut lr, mut lm) = (Vec::new(), Vec::new(), Vec::new());
                    for r in rows
                        .iter()
                        .filter(|r| r[0] <= end && r[LIFT_COLUMN].is_finite())
                    {
                        lt.push(r[0]);
                        lr.push(r[LIFT_COLUMN]);
                        lm.push(model.lift(tr.pressure_at(probe, r[0])));
                    }
                    lift_series.push(output::plot::Series::line(
                        "FE-SPH (face over the probe)",
                        lt.iter().zip(&lr).map(|(&t, &l)| (t, l * 1e6)).collect(),
                    ));
                    lift_series.push(output::plot::Series::line(
                        "1D model, transient (Winkler core)",
                        lt.iter().zip(&lm).map(|(&t, &l)| (t, l * 1e6)).collect(),
                    ));
                    if let (Some(&a), Some(&b)) = (lt.first(), lt.last()) {
                        lift_series.push(output::plot::Series::line(
                            "onset lift",
                            vec![(a, delta * 1e6), (b, delta * 1e6)],
                        ));
                    }
                    let mm = |v: &[f64]| case::sandwich_model::moving_mean(v, filter);
                    let (ltf, lrf, lmf) = (mm(&lt), mm(&lr), mm(&lm));
                    let onset_run = case::sandwich_model::first_crossing(&ltf, &lrf, delta);
                    let onset_model = case::sandwich_model::first_crossing(&ltf, &lmf, delta);
                    eprintln!(
                        "{name}: onset of the core's deformation (face over the probe lifted by {:.1} um): {:.4e} s (transient model {:.4e} s, {:+.2} %)",
                        delta * 1e6,
                        onset_run.unwrap_or(f64::NAN),
                        onset_model.unwrap_or(f64::NAN),
                        100.0 * (onset_run.unwrap_or(f64::NAN) / onset_model.unwrap_or(f64::NAN) - 1.0)
                    );
                    transient_comparison = serde_json::json!({
                        "onset_lift_m": delta,
                        "onset_lift_crossing_run_s": onset_run,
                        "onset_lift_crossing_model_s": onset_model,
                        "fill_time_model_s": tr.fill_time,
                        "pressure_error_max": ct.pressure_error_max,
                        "pressure_error_rms": ct.pressure_error_rms,
                        "samples": ct.samples,
                        "slope_change_run_s": ct.onset_run,
                        "slope_change_model_fit_s": ct.onset_model_fit,
                        "filter_samples": 2 * filter + 1,
                        "slope_fit_rms_run_Pa": ct.fit_rms_run,
                        "slope_fit_rms_model_Pa": ct.fit_rms_model,
                        "final_pressure_run_Pa": ct.final_pressure_run,
                        "final_pressure_model_Pa": ct.final_pressure_model,
                    });
                }
                Some(Err(why)) => eprintln!("{name}: no transient 1D model ({why})"),
                None => {}
            }
            let c = model.compare_filtered(
                &times,
                &p_run,
                probe,
                fill_time.min(model_fill),
                MODEL_PANELS,
                filter,
            );
            let end = model.state_at_time(run.sim.time(), MODEL_PANELS);
            gap_series.push(output::plot::Series::line(
                "1D model",
                model
                    .profile(end.inlet_pressure, 100, MODEL_PANELS)
                    .iter()
                    .map(|p| (p.x, p.gap * 1e3))
                    .collect(),
            ));
            eprintln!(
                "{name}: inlet pressure vs the 1D model over the second half of the fill: max {:.2} %, rms {:.2} % ({} samples); slope change at {:.4e} s (model fit {:.4e} s, model onset {:.4e} s)",
                100.0 * c.pressure_error_max,
                100.0 * c.pressure_error_rms,
                c.samples,
                c.onset_run.unwrap_or(f64::NAN),
                c.onset_model_fit.unwrap_or(f64::NAN),
                c.onset_model
            );
            comparison = serde_json::json!({
                "window_end_s": c.fill_time,
                "fill_time_run_s": fill_time,
                "fill_time_model_s": model_fill,
                "pressure_error_max": c.pressure_error_max,
                "pressure_error_rms": c.pressure_error_rms,
                "samples": c.samples,
                "slope_change_run_s": c.onset_run,
                "slope_change_model_fit_s": c.onset_model_fit,
                "model_onset_s": c.onset_model,
                "final_pressure_run_Pa": c.final_pressure_run,
                "final_pressure_model_Pa": c.final_pressure_model,
                "probe_band_m": [x_lo, x_hi],
                "transient_model": transient_comparison,
                "model": {
                    "viscosity_Pa_s": model.viscosity,
                    "flow_rate_m2_per_s": model.flow_rate,
                    "skin_thickness_m": model.skin_thickness,
                    "core_thickness_m": model.core_thickness,
                    "core_oedometric_modulus_Pa": model.core_oedometric_modulus,
                    "core_initial_stress_Pa": model.core_initial_stress,
                    "storage_flux_fraction_at_end": model.storage_flux_fraction(end.inlet_pressure.max(1e-30), MODEL_PANELS),
                },
            });
        }
        Err(why) => eprintln!("{name}: no 1D model for this deck ({why})"),
    }
    output::plot::line_plot(
        dir.join("inlet_pressure.png"),
        &output::plot::LinePlot {
            title: format!(
                "Pressure {:.1} mm from the inlet: FE-SPH vs 1D model",
                probe * 1e3
            ),
            x_label: "time (s)".into(),
            y_label: "inlet pressure (Pa)".into(),
            series,
            ..Default::default()
        },
    )?;
    if !lift_series.is_empty() {
        output::plot::line_plot(
            dir.join("core_lift.png"),
            &output::plot::LinePlot {
                title: format!("Core face lift {:.1} mm from the inlet", probe * 1e3),
                x_label: "time (s)".into(),
                y_label: "lift (um)".into(),
                series: lift_series,
                ..Default::default()
            },
        )?;
    }
    output::plot::line_plot(
        dir.join("gap_profile.png"),
        &output::plot::LinePlot {
            title: format!("Skin gap at t = {:.4} s", run.sim.time()),
            x_label: "distance from the inlet (m)".into(),
            y_label: "gap (mm)".into(),
            series: gap_series,
            ..Default::default()
        },
    )?;
    let fem = run.sim.fem();
    output::plot::scatter_plot(
        dir.join("core_displacement.png"),
        &output::plot::ScatterPlot {
            title: format!("Core displacement at t = {:.4} s (nodes)", run.sim.time()),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            points: fem.positions().iter().map(|x| [x[0], x[1]]).collect(),
            values: fem.displacements().iter().map(|u| u[1]).collect(),
            colour_bar_label: "displacement y (m)".into(),
            point_size: 4,
            ..Default::default()
        },
    )?;
    plot_particles(
        &dir.join("final_pressure.png"),
        &run.sim.sph().particles,
        run.sim.time(),
    )?;
    let mut filling_summary = serde_json::Value::Null;
    if let Some(f) = &filling {
        f.map().write(&dir, &name)?;
        filling_summary = serde_json::json!({
            "fill_time_s": filled_at,
            "fill_time_99_percent_s": filled_99,
            "filled_fraction": f.tracker.total_filled_fraction(),
        });
    }
    let steps = run.sim.step_count();
    let total: f64 = seconds.iter().sum::<f64>().max(1e-12);
    let summary = serde_json::json!({
        "resinflow_version": env!("CARGO_PKG_VERSION"),
        "case": name,
        "deck_file": deck.file.display().to_string(),
        "deck_hash": format!("{:016x}", deck.hash()),
        "deck": deck.canonical,
        "solver": "coupled sph-fe 2D",
        "status": match &failure {
            None => "completed",
            Some(f) if f.starts_with("interrupted") => "interrupted",
            Some(_) => "failed",
        },
        "failure": failure,
        "simulated_time_s": run.sim.time(),
        "end_time_s": end_time,
        "steps": steps,
        "wall_time_s": wall,
        "steps_per_second": (steps - first_step) as f64 / wall.max(1e-9),
        "restarted_from": restart.map(|p| p.display().to_string()),
        "particles": run.sim.sph().particles.len(),
        "elements": fem.mesh().n_elements(),
        "nodes": fem.mesh().n_nodes(),
        "time_share": {
            "contact": seconds[0] / total,
            "sph": seconds[1] / total,
            "fem": seconds[2] / total,
            "gap": seconds[3] / total,
        },
        "filling": filling_summary,
        "core_max_displacement_m": max_displacement(fem),
        "comparison_1d_model": comparison,
    });
    output::summary::write_summary(dir.join("summary.json"), &summary)?;
    eprintln!(
        "{name}: {steps} coupled steps, t = {:.6} s, wall {:.1} s ({:.1} steps/s), {} frames; {} elements, core max displacement {:.4e} m",
        run.sim.time(),
        wall,
        (steps - first_step) as f64 / wall.max(1e-9),
        frame + 1,
        fem.mesh().n_elements(),
        max_displacement(fem)
    );
    drop(lock);
    if interrupted {
        return Err(crate::driver::interrupted_error(
            run.sim.time(),
            steps,
            deck,
            &dir,
        ));
    }
    match failure {
        Some(f) => Err(anyhow::anyhow!(
            "{f}; the last state is frame {frame} in {}",
            dir.display()
        )),
        None => Ok(dir),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_lift_column_index_names_the_lift() {
        assert_eq!(
            super::COUPLED_HISTORY_COLUMNS[super::LIFT_COLUMN],
            "probe_face_lift_m"
        );
    }
}
