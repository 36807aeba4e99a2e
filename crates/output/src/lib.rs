//! Output for resinflow runs: everything that touches files, written so that a killed run
//! leaves only complete, readable files behind.
//!
//! The crate knows nothing of the physics: it takes plain data (slices of `f64`,
//! `[f64; 3]`, names) and is shared by the SPH particle solver, the Darcy filling solver and
//! the FE structural solver.
//!
//! | module | what |
//! | --- | --- |
//! | [`atomic`] | write-to-temporary, fsync, rename |
//! | [`vtk`] | ParaView files: particles and meshes (`.vtu`), grids (`.vti`), time series (`.pvd`) |
//! | [`history`] | CSV time histories, flushed line by line, resumable |
//! | [`plot`] | PNG line plots, colour maps with iso-lines, particle scatter plots |
//! | [`summary`] | pretty JSON run summary |
//! | [`progress`] | progress bar on a terminal, plain lines otherwise |
//! | [`lock`] | exclusive lock on an output folder |
//! | [`compare`] | fill-time map and curve comparison, resampling of scattered data |
//!
//! All units are SI.
//!
//! ```
//! use output::{write_points_vtu, Field, HistoryWriter, OutputDir, PvdSeries};
//!
//! # fn main() -> Result<(), output::OutputError> {
//! # let base = std::env::temp_dir().join(format!("output-doc-{}", std::process::id()));
//! let out = OutputDir::lock(base.join("case"))?; // fails if another run uses the folder
//! let frames = out.subdir("frames")?;
//! let mut series = PvdSeries::new(out.path(), "case")?;
//! let mut history = HistoryWriter::create(out.join("history.csv"), &["time", "p_inlet"])?;
//!
//! let positions = [[0.0, 0.0, 0.0], [0.001, 0.0, 0.0]];
//! let pressure = [1.0e5, 0.9e5];
//! write_points_vtu(frames.join("particles_0000.vtu"), &positions,
//!                  &[Field::scalar("pressure", &pressure)])?;
//! series.add(0.0, "frames/particles_0000.vtu")?; // case.pvd is valid after every add
//! history.append(&[0.0, 1.0e5])?;                 // flushed line by line
//! # drop(out);
//! # std::fs::remove_dir_all(&base).ok();
//! # Ok(())
//! # }
//! ```

pub mod atomic;
pub mod checkpoint;
pub mod compare;
mod error;
pub mod format;
pub mod history;
pub mod lock;
pub mod plot;
pub mod progress;
pub mod summary;
pub mod vtk;

#[cfg(test)]
pub(crate) mod test_util;

pub use atomic::{write_atomic, write_atomic_with};
pub use compare::{
    compare_curves, compare_fill_time_maps, resample_nearest, CurveComparison, FillTimeComparison,
    Grid2,
};
pub use error::OutputError;
pub use history::{read_history, HistoryWriter};
pub use lock::OutputDir;
pub use plot::{
    contour_lines, field_map, line_plot, scatter_plot, viridis, FieldMap, LegendPosition,
    LineOverlay, LinePlot, ScatterPlot, Series, SeriesStyle,
};
pub use progress::Progress;
pub use summary::write_summary;
pub use vtk::{
    lift_2d, write_image_vti, write_mesh_vtu, write_points_vtu, Cell, CellType, Field, FieldData,
    PvdEntry, PvdSeries,
};
