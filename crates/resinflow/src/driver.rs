//! What the SPH and coupled run drivers share: the cadence of frames and history rows
//! ([`Cadence`]), the checkpoint cadence in simulated and wall time ([`CheckpointClock`]), the
//! restart file (`checkpoint.bin`: the solver's state sections and the driver's `driver.*`
//! sections) and the continuation of `history.csv` and `case.pvd` by a restarted run, which
//! drops the rows and frames after the checkpoint's last regular ones (e.g. those written at an
//! interruption) so that it writes exactly what an uninterrupted run would.

use output::checkpoint::{Checkpoint, CheckpointWriter, SectionData};
use output::history::HistoryWriter;
use output::vtk::PvdSeries;
use sph::StateSection;
use std::path::Path;
use std::time::Instant;

/// Checkpoint section of the driver's counters (`u64`).
pub(crate) const DRIVER_COUNTS: &str = "driver.counts";
/// Checkpoint section of the driver's times (`f64`, s).
pub(crate) const DRIVER_TIMES: &str = "driver.times";
/// Checkpoint section of a filling run's fill times per fill-grid node (`f64`, s; NaN: dry).
const DRIVER_FILL_TIME: &str = "driver.fill_time";

/// Where the series of regular frames and history rows stand: the index of the next frame, the
/// simulated times (s) of the next frame, row and checkpoint, and the step and simulated time
/// (s) of the last regular row and frame (a restart keeps the rows and frames up to them).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Cadence {
    /// Index of the next regular frame.
    pub(crate) frame: usize,
    /// Simulated time of the next regular frame, s.
    pub(crate) next_frame: f64,
    /// Simulated time of the next regular history row, s.
    pub(crate) next_history: f64,
    /// Step and simulated time (s) of the last regular history row.
    pub(crate) recorded_step: u64,
    pub(crate) recorded_time: f64,
    /// Step and simulated time (s) of the last regular frame.
    pub(crate) framed_step: u64,
    pub(crate) framed_time: f64,
    /// Simulated time of the next checkpoint, s (NaN: no simulated-time cadence).
    pub(crate) next_checkpoint: f64,
}

impl Cadence {
    /// A fresh run whose frame 0 and first history row (step 0, t = 0) are written: the next
    /// frame and row are due after `frame_interval` and `history_interval` (s), the first
    /// checkpoint after `checkpoint_interval` (s; `None`: no simulated-time cadence).
    pub(crate) fn start(
        frame_interval: f64,
        history_interval: f64,
        checkpoint_interval: Option<f64>,
    ) -> Self {
        Cadence {
            frame: 1,
            next_frame: frame_interval,
            next_history: history_interval,
            recorded_step: 0,
            recorded_time: 0.0,
            framed_step: 0,
            framed_time: 0.0,
            next_checkpoint: checkpoint_interval.unwrap_or(f64::NAN),
        }
    }

    /// A regular history row is due at simulated time `time` (s).
    pub(crate) fn row_due(&self, time: f64) -> bool {
        time >= self.next_history
    }

    /// A regular row was written at `step`, `time` (s); the next is due `interval` (s) later.
    pub(crate) fn recorded(&mut self, step: u64, time: f64, interval: f64) {
        self.recorded_step = step;
        self.recorded_time = time;
        self.next_history += interval;
    }

    /// A regular frame is due at simulated time `time` (s).
    pub(crate) fn frame_due(&self, time: f64) -> bool {
        time >= self.next_frame
    }

    /// Regular frame `self.frame` was written at `step`, `time` (s); the next is due `interval`
    /// (s) later.
    pub(crate) fn framed(&mut self, step: u64, time: f64, interval: f64) {
        self.frame += 1;
        self.framed_step = step;
        self.framed_time = time;
        self.next_frame += interval;
    }

    /// The end state at `step`, `time` (s) closes the series: it is the last regular row
    /// (`row`) and frame (`frame`) where those were written for it.
    pub(crate) fn closed(&mut self, step: u64, time: f64, row: bool, frame: bool) {
        if row {
            self.recorded_step = step;
            self.recorded_time = time;
        }
        if frame {
            self.frame += 1;
            self.framed_step = step;
            self.framed_time = time;
        }
    }

    /// The counters stored first in `driver.counts`: frame, recorded step, framed step.
    pub(crate) fn counts(&self) -> [u64; 3] {
        [self.frame as u64, self.recorded_step, self.framed_step]
    }

    /// The times stored first in `driver.times` (s): next frame, next row, last row, last
    /// frame. (`next_checkpoint` has its own place in each driver's layout.)
    pub(crate) fn times(&self) -> [f64; 4] {
        [
            self.next_frame,
            self.next_history,
            self.recorded_time,
            self.framed_time,
        ]
    }

    /// The cadence back from [`Cadence::counts`], [`Cadence::times`] (the first 3 and 4 values
    /// of `counts` and `times`) and the next checkpoint time (s).
    pub(crate) fn from_parts(
        counts: &[u64],
        times: &[f64],
        next_checkpoint: f64,
    ) -> anyhow::Result<Self> {
        anyhow::ensure!(
            counts.len() >= 3 && times.len() >= 4,
            "driver cadence: expected at least 3 counts and 4 times, found {} and {}",
            counts.len(),
            times.len()
        );
        Ok(Cadence {
            frame: usize::try_from(counts[0])?,
            next_frame: times[0],
            next_history: times[1],
            recorded_step: counts[1],
            recorded_time: times[2],
            framed_step: counts[2],
            framed_time: times[3],
            next_checkpoint,
        })
    }
}

/// When restart files are due: every `interval` of simulated time (s; `None`: no such cadence),
/// every `wall_interval` of wall time (s) and on request (a signal).
#[derive(Debug, Clone)]
pub(crate) struct CheckpointClock {
    interval: Option<f64>,
    wall_interval: f64,
    last_wall: Instant,
}

impl CheckpointClock {
    /// The wall-time cadence counts from now.
    pub(crate) fn new(settings: &case::scene::OutputSettings) -> Self {
        CheckpointClock {
            interval: settings.checkpoint_interval,
            wall_interval: settings.checkpoint_wall_interval,
            last_wall: Instant::now(),
        }
    }

    /// Whether a checkpoint is due after the step that reached `time` (s) (`requested`: a stop
    /// was asked for); when it is, `cadence.next_checkpoint` moves past `time`.
    pub(crate) fn due(&self, cadence: &mut Cadence, time: f64, requested: bool) -> bool {
        let due_sim = time >= cadence.next_checkpoint;
        let due_wall = self.last_wall.elapsed().as_secs_f64() >= self.wall_interval;
        if !(due_sim || due_wall || requested) {
            return false;
        }
        if let Some(c) = self.interval {
            while cadence.next_checkpoint <= time {
                cadence.next_checkpoint += c;
            }
        }
        true
    }

    /// A checkpoint was written: the wall-time cadence counts from now.
    pub(crate) fn written(&mut self) {
        self.last_wall = Instant::now();
    }
}

/// The solver-state sections of a checkpoint (the `driver.*` ones are ignored by the states).
pub(crate) fn state_sections(c: &Checkpoint) -> Vec<(String, StateSection)> {
    c.section_names()
        .into_iter()
        .filter_map(|name| match c.section(name).ok()? {
            SectionData::F64(v) => Some((name.to_string(), StateSection::F64(v.clone()))),
            SectionData::U64(v) => Some((name.to_string(), StateSection::U64(v.clone()))),
            _ => None,
        })
        .collect()
}

/// The checkpoint section of a filling run's fill times (s per fill-grid node).
pub(crate) fn fill_time_section(fill_times: &[f64]) -> (String, SectionData) {
    (
        DRIVER_FILL_TIME.to_string(),
        SectionData::F64(fill_times.to_vec()),
    )
}

/// The fill tracker's values of a checkpoint ([`sph::FillTracker::checkpoint_values`]: the
/// fill times and the evaluation schedule, or the fill times alone in files of earlier
/// versions) when `fill_nodes` (the fill grid's node count of a filling run) is given.
pub(crate) fn read_fill_times(
    c: &Checkpoint,
    fill_nodes: Option<usize>,
) -> anyhow::Result<Option<Vec<f64>>> {
    Ok(match fill_nodes {
        Some(nodes) => {
            let v = c.f64s(DRIVER_FILL_TIME)?;
            if v.len() != nodes && v.len() != nodes + 2 {
                anyhow::bail!(
                    "{}: checkpoint section `{DRIVER_FILL_TIME}` has {} values, expected {nodes} (the fill times of the deck's fill map) or {} (with the evaluation schedule)",
                    c.path().display(),
                    v.len(),
                    nodes + 2
                );
            }
            Some(v.to_vec())
        }
        None => None,
    })
}

/// Writes `dir/checkpoint.bin` atomically: solver `kind`, the deck's hash, the solver's
/// `state` sections at `time` (s) and `step`, then the driver's sections.
pub(crate) fn write_checkpoint(
    dir: &Path,
    kind: &str,
    deck: &case::LoadedDeck,
    (time, step): (f64, u64),
    state: Vec<(String, StateSection)>,
    driver: Vec<(String, SectionData)>,
) -> anyhow::Result<()> {
    let mut w = CheckpointWriter::new(kind, deck.hash(), time, step);
    for (name, sec) in state {
        w = match sec {
            StateSection::F64(v) => w.section(&name, SectionData::F64(v)),
            StateSection::U64(v) => w.section(&name, SectionData::U64(v)),
        };
    }
    for (name, data) in driver {
        w = w.section(&name, data);
    }
    w.write_atomic(dir.join(crate::run_darcy::CHECKPOINT_FILE))?;
    Ok(())
}

/// The outputs a restarted run continues: `history.csv` up to the cadence's last regular row
/// (with the rows kept, for the plots), `case.pvd` up to its last regular frame.
pub(crate) fn resume_series(
    dir: &Path,
    columns: &[&str],
    cadence: &Cadence,
) -> anyhow::Result<(HistoryWriter, Vec<Vec<f64>>, PvdSeries)> {
    let path = dir.join("history.csv");
    let history = HistoryWriter::resume(&path, columns, cadence.recorded_time)?;
    let (_, rows) = output::history::read_history(&path)?;
    let pvd = PvdSeries::resume(dir, "case", cadence.framed_time)?;
    Ok((history, rows, pvd))
}

/// The error that ends an interrupted run at `time` (s), `step`: how to continue it.
pub(crate) fn interrupted_error(
    time: f64,
    step: u64,
    deck: &case::LoadedDeck,
    dir: &Path,
) -> anyhow::Error {
    anyhow::anyhow!(
        "interrupted at t = {time} s (step {step}); outputs up to this step are written; continue with `resinflow run {} --restart {}` (with the same --set overrides)",
        deck.file.display(),
        dir.join(crate::run_darcy::CHECKPOINT_FILE).display()
    )
}

/// Restores the fill times of a filling run's tracker from a checkpoint at `path`.
pub(crate) fn restore_fill<const D: usize>(
    filling: Option<&mut crate::run::Filling<D>>,
    fill_times: Option<Vec<f64>>,
    path: &Path,
) -> anyhow::Result<()> {
    if let (Some(f), Some(times)) = (filling, fill_times) {
        f.tracker
            .restore_checkpoint_values(&times)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cadence_round_trips_through_its_parts() {
        let mut c = Cadence::start(0.1, 0.01, Some(0.25));
        c.recorded(7, 0.0105, 0.01);
        c.framed(9, 0.1002, 0.1);
        let back = Cadence::from_parts(&c.counts(), &c.times(), c.next_checkpoint).unwrap();
        assert_eq!(back, c);
        assert_eq!((c.frame, c.next_history, c.next_frame), (2, 0.02, 0.2));
        let e = Cadence::from_parts(&[1, 2], &c.times(), 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected at least 3 counts"), "{e}");
    }

    #[test]
    fn the_checkpoint_clock_moves_the_next_time_past_the_step() {
        let settings = |interval| case::scene::OutputSettings {
            dir: "out".into(),
            frame_interval: 1.0,
            history_interval: 1.0,
            checkpoint_interval: interval,
            checkpoint_wall_interval: 1e9,
        };
        let clock = CheckpointClock::new(&settings(Some(0.1)));
        let mut c = Cadence::start(1.0, 1.0, Some(0.1));
        assert!(!clock.due(&mut c, 0.05, false));
        assert!(clock.due(&mut c, 0.05, true));
        assert_eq!(c.next_checkpoint, 0.1);
        assert!(clock.due(&mut c, 0.35, false));
        assert!(
            (c.next_checkpoint - 0.4).abs() < 1e-12,
            "{}",
            c.next_checkpoint
        );
        let none = CheckpointClock::new(&settings(None));
        let mut c = Cadence::start(1.0, 1.0, None);
        assert!(!none.due(&mut c, 5.0, false));
        assert!(none.due(&mut c, 5.0, true));
        assert!(c.next_checkpoint.is_nan());
    }
}
