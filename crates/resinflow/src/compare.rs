//! `resinflow compare RUN_A RUN_B`: two runs of the same mould (SPH vs Darcy, or two
//! resolutions): fill-time maps on a common grid, inlet-pressure histories, an overlay PNG of
//! the fronts, and a one-line verdict.

use crate::filling::FillTimeMap;
use output::compare::{compare_fill_time_maps, resample_nearest, Grid2};
use output::plot::{contour_lines, field_map, FieldMap, LineOverlay};
use std::path::Path;
use std::process::ExitCode;

/// What `compare` measured (also written as `compare.json` next to the overlay).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Comparison {
    pub fill_time_a_s: f64,
    pub fill_time_b_s: f64,
    pub mean_abs_difference: f64,
    pub max_abs_difference: f64,
    pub disagreeing_area_fraction: f64,
    /// (inlet, pressure of A at its end of fill, pressure of B at its end, B / A)
    pub inlet_pressure_ratios: Vec<(String, f64, f64, f64)>,
    /// An SPH run against a Darcy run of a deck with ports: the SPH port pressure against
    /// the Darcy field at the same particles, per SPH frame (empty otherwise; see
    /// [`port_band_comparison`]).
    pub port_band: Vec<PortBandSample>,
}

/// Last finite value of every `inlet_pressure_<name>_Pa` column.
fn final_inlet_pressures(dir: &Path) -> anyhow::Result<Vec<(String, f64)>> {
    let (cols, rows) = output::history::read_history(dir.join("history.csv"))?;
    let mut out = Vec::new();
    for (c, name) in cols.iter().enumerate() {
        if let Some(inlet) = name
            .strip_prefix("inlet_pressure_")
            .and_then(|s| s.strip_suffix("_Pa"))
        {
            let last = rows
                .iter()
                .rev()
                .map(|r| r[c])
                .find(|v| v.is_finite())
                .unwrap_or(f64::NAN);
            out.push((inlet.to_string(), last));
        }
    }
    Ok(out)
}

/// B's fill-time values on A's grid.
fn on_grid_of(a: &FillTimeMap, b: &FillTimeMap) -> anyhow::Result<Vec<f64>> {
    if a.origin == b.origin && a.spacing == b.spacing && a.nx == b.nx && a.ny == b.ny {
        return Ok(b.values());
    }
    let mut points = Vec::new();
    let mut values = Vec::new();
    for j in 0..b.ny {
        for i in 0..b.nx {
            let k = i + b.nx * j;
            if let Some(t) = b.fill_time[k] {
                points.push([
                    b.origin[0] + i as f64 * b.spacing,
                    b.origin[1] + j as f64 * b.spacing,
                ]);
                values.push(t);
            }
        }
    }
    let grid = Grid2 {
        origin: a.origin,
        spacing: [a.spacing, a.spacing],
        nx: a.nx,
        ny: a.ny,
    };
    Ok(resample_nearest(
        &points,
        &values,
        &grid,
        1.5 * b.spacing.max(a.spacing),
    )?)
}

pub fn compare(
    a_dir: &Path,
    b_dir: &Path,
    times: &[f64],
    threshold: f64,
) -> anyhow::Result<Comparison> {
    let a = FillTimeMap::read(a_dir)?;
    let b = FillTimeMap::read(b_dir)?;
    let av = a.values();
    let mut bv = on_grid_of(&a, &b)?;
    // Compare only over A's cavity.
    for (v, c) in bv.iter_mut().zip(&a.cavity) {
        if !c {
            *v = f64::NAN;
        }
    }
    let ta = a.last_fill_time();
    let tb = b.last_fill_time();
    let reference = ta.max(tb);
    let c = compare_fill_time_maps(&av, &bv, reference, threshold)?;
    let pa = final_inlet_pressures(a_dir)?;
    let pb = final_inlet_pressures(b_dir)?;
    let ratios = pa
        .iter()
        .filter_map(|(n, p)| {
            pb.iter()
                .find(|(m, _)| m == n)
                .map(|(_, q)| (n.clone(), *p, *q, q / p))
        })
        .collect();
    // Overlay: A's map with its fronts (black) and B's fronts at the same times.
    let times: Vec<f64> = if times.is_empty() {
        (1..5).map(|k| reference * k as f64 / 5.0).collect()
    } else {
        times.to_vec()
    };
    let polylines = times
        .iter()
        .flat_map(|t| contour_lines(&bv, a.nx, a.ny, a.origin, [a.spacing, a.spacing], *t))
        .collect();
    field_map(
        b_dir.join("compare_fronts.png"),
        &FieldMap {
            title: format!(
                "fronts at t = {} s: A black, B colour",
                times
                    .iter()
                    .map(|t| format!("{t:.2}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            origin: a.origin,
            spacing: [a.spacing, a.spacing],
            nx: a.nx,
            ny: a.ny,
            values: av.clone(),
            colour_bar_label: "fill time (s)".into(),
            contour_levels: times.clone(),
            overlays: vec![LineOverlay {
                name: format!("B = {}", b_dir.display()),
                polylines,
            }],
            ..Default::default()
        },
    )?;
    let result = Comparison {
        fill_time_a_s: ta,
        fill_time_b_s: tb,
        mean_abs_difference: c.mean_abs_difference,
        max_abs_difference: c.max_abs_difference,
        disagreeing_area_fraction: c.disagreeing_area_fraction,
        inlet_pressure_ratios: ratios,
        // the fill-time comparison stands without it (e.g. runs without a deck echo)
        port_band: match port_band_comparison(a_dir, b_dir) {
            Ok(samples) => samples.unwrap_or_default(),
            Err(e) => {
                eprintln!("note: no port-band pressure comparison: {e}");
                Vec::new()
            }
        },
    };
    output::summary::write_summary(b_dir.join("compare.json"), &result)?;
    Ok(result)
}

pub fn main(a: &Path, b: &Path, times: &[f64], threshold: f64) -> ExitCode {
    match compare(a, b, times, threshold) {
        Ok(c) => {
            crate::out!("compare {} (A) with {} (B)", a.display(), b.display());
            crate::out!(
                "fill time             A {:.4} s, B {:.4} s (B/A = {:.3})",
                c.fill_time_a_s,
                c.fill_time_b_s,
                c.fill_time_b_s / c.fill_time_a_s
            );
            crate::out!(
                "fill-time difference  mean {:.2} %, max {:.2} % of the fill time",
                100.0 * c.mean_abs_difference,
                100.0 * c.max_abs_difference
            );
            crate::out!("fronts disagree       on {:.2} % of the filled area (by more than {:.0} % of the fill time)", 100.0 * c.disagreeing_area_fraction, 100.0 * threshold);
            for (n, pa, pb, r) in &c.inlet_pressure_ratios {
                crate::out!(
                    "inlet {n:<14} final pressure A {pa:.4e} Pa, B {pb:.4e} Pa, B/A = {r:.3}"
                );
            }
            if !c.port_band.is_empty() {
                crate::out!("\nport pressure where SPH measures it (fluid particles with r0 <= r <= r0 + 2h; Darcy field interpolated there):");
                crate::out!(
                    "{:<12} {:>9} {:>9} {:>14} {:>16} {:>11}",
                    "inlet",
                    "t (s)",
                    "particles",
                    "SPH band (Pa)",
                    "Darcy there (Pa)",
                    "SPH/Darcy"
                );
                for b in &c.port_band {
                    crate::out!(
                        "{:<12} {:>9.4} {:>9} {:>14.4e} {:>16.4e} {:>11.3}",
                        b.inlet,
                        b.time_s,
                        b.band_particles,
                        b.sph_band_pa,
                        b.darcy_at_band_pa,
                        b.sph_over_darcy
                    );
                }
            }
            crate::out!(
                "\n{:<12} {:>10} {:>10} {:>12} {:>12}\n{:<12} {:>10.3} {:>10.3} {:>11.2}% {:>11.2}%",
                "verdict", "tB/tA", "pB/pA", "mean dt/t", "area off",
                "", c.fill_time_b_s / c.fill_time_a_s,
                c.inlet_pressure_ratios.first().map(|r| r.3).unwrap_or(f64::NAN),
                100.0 * c.mean_abs_difference, 100.0 * c.disagreeing_area_fraction
            );
            crate::out!("overlay: {}", b.join("compare_fronts.png").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(crate::EXIT_INPUT)
        }
    }
}

/// One SPH frame of [`port_band_comparison`]: the port pressure where the SPH run measures it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PortBandSample {
    pub inlet: String,
    /// Time of the SPH frame (s).
    pub time_s: f64,
    /// Fluid particles in the band `r0 <= r <= r0 + 2h` of the port that lie in the Darcy mesh.
    pub band_particles: usize,
    /// Their mean pressure in the SPH frame (what the SPH history reports as the port
    /// pressure), Pa.
    pub sph_band_pa: f64,
    /// The Darcy pressure at the same particles: linear in the Darcy cell holding each one,
    /// linear in time between the two Darcy frames around the SPH frame's time, Pa.
    pub darcy_at_band_pa: f64,
    pub sph_over_darcy: f64,
}

/// Which solver a run used and its ports (name, centre in m, radius in m), from the deck echo
/// of its `summary.json`; `h` is the deck's smoothing length (m; SPH runs).
struct RunDeck {
    darcy: bool,
    ports: Vec<(String, [f64; 2], f64)>,
    h: f64,
}

fn run_deck(dir: &Path) -> anyhow::Result<RunDeck> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow::anyhow!("reading `{}`: {e}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("`{}` is not JSON: {e}", path.display()))?;
    let echo = json
        .get("deck")
        .and_then(|d| d.as_str())
        .ok_or_else(|| anyhow::anyhow!("`{}` has no deck echo (`deck`)", path.display()))?;
    let loaded = case::deck::parse(&path, echo, &[])?;
    let d = &loaded.deck;
    let ports = d
        .inlet
        .iter()
        .filter_map(|i| {
            i.port
                .as_ref()
                .map(|p| (i.name.clone(), p.center, p.radius))
        })
        .collect();
    Ok(RunDeck {
        darcy: d.solver.method == case::deck::SolverMethod::Darcy,
        ports,
        h: d.solver.h_factor * d.solver.dp.unwrap_or(f64::NAN),
    })
}

/// A Darcy frame's pressure at `x` (linear in the triangle holding it; a quad as two
/// triangles), among `cells`; `None` outside them.
fn sample_cells(
    frame: &output::vtk::VtuFrame,
    cells: &[Vec<usize>],
    p: &[f64],
    x: [f64; 2],
) -> Option<f64> {
    let pt = |k: usize| [frame.points[k][0], frame.points[k][1]];
    for c in cells {
        let tris: &[[usize; 3]] = match c.len() {
            3 => &[[0, 1, 2]],
            4 => &[[0, 1, 2], [0, 2, 3]],
            _ => &[],
        };
        for t in tris {
            let (a, b, d) = (pt(c[t[0]]), pt(c[t[1]]), pt(c[t[2]]));
            let det = (b[1] - d[1]) * (a[0] - d[0]) + (d[0] - b[0]) * (a[1] - d[1]);
            if det == 0.0 {
                continue;
            }
            let l1 = ((b[1] - d[1]) * (x[0] - d[0]) + (d[0] - b[0]) * (x[1] - d[1])) / det;
            let l2 = ((d[1] - a[1]) * (x[0] - d[0]) + (a[0] - d[0]) * (x[1] - d[1])) / det;
            let l3 = 1.0 - l1 - l2;
            if l1.min(l2).min(l3) >= -1e-9 {
                return Some(l1 * p[c[t[0]]] + l2 * p[c[t[1]]] + l3 * p[c[t[2]]]);
            }
        }
    }
    None
}

/// The Darcy run's pressure at the points `xs`, at time `t` (s): linear in time between its
/// frames around `t` (`None` outside their times, or where a point is outside the cells near
/// the port of centre `c` and outer radius `reach`, m).
/// The Darcy run's frames, each read from disk once while consecutive SPH frames fall between
/// the same two (the most recent few are kept).
struct DarcyFrames<'a> {
    pvd: &'a Path,
    entries: Vec<output::vtk::PvdEntry>,
    read: Vec<(usize, output::vtk::VtuFrame)>,
}

impl DarcyFrames<'_> {
    fn frame(&mut self, k: usize) -> anyhow::Result<&output::vtk::VtuFrame> {
        if let Some(i) = self.read.iter().position(|(j, _)| *j == k) {
            return Ok(&self.read[i].1);
        }
        let path = output::vtk::entry_path(self.pvd, &self.entries[k]);
        let frame = output::vtk::read_vtu(&path)?;
        if frame.point_array("pressure").is_none() {
            anyhow::bail!("`{}` has no point array `pressure`", path.display());
        }
        if self.read.len() >= 3 {
            self.read.remove(0);
        }
        self.read.push((k, frame));
        Ok(&self.read.last().expect("just pushed").1)
    }
}

fn darcy_at(
    darcy: &mut DarcyFrames<'_>,
    t: f64,
    c: [f64; 2],
    reach: f64,
    xs: &[[f64; 2]],
) -> anyhow::Result<Option<Vec<Option<f64>>>> {
    let frames = &darcy.entries;
    let Some(k) = frames
        .windows(2)
        .position(|w| w[0].time <= t && t <= w[1].time)
    else {
        return Ok(None);
    };
    let (t0, t1) = (frames[k].time, frames[k + 1].time);
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    let mut out = vec![Some(0.0); xs.len()];
    for (index, weight) in [(k, 1.0 - w), (k + 1, w)] {
        let frame = darcy.frame(index)?;
        let p = &frame
            .point_array("pressure")
            .expect("checked on reading")
            .values;
        let near = |k: usize| {
            let q = frame.points[k];
            (q[0] - c[0]).abs() <= reach && (q[1] - c[1]).abs() <= reach
        };
        // the cells with a node in the port's box (they hold every band point when the mesh is
        // finer than the band's width)
        let cells: Vec<Vec<usize>> = frame
            .cells()
            .filter(|n| n.iter().any(|&k| near(k)))
            .map(|n| n.to_vec())
            .collect();
        for (o, x) in out.iter_mut().zip(xs) {
            *o = match (*o, sample_cells(frame, &cells, p, *x)) {
                (Some(acc), Some(v)) => Some(acc + weight * v),
                _ => None,
            };
        }
    }
    Ok(Some(out))
}

/// The port pressure of an SPH run against the Darcy run's field sampled at the same points.
/// The SPH history reports the mean pressure of the fluid particles in the band
/// `r0 <= r <= r0 + 2h` of a port; the Darcy history the pressure at the port wall `r = r0`. Near a port the
/// pressure falls steeply along the radius, so the two histories differ by the drop across
/// the band (paper 5.2: 13-18 %). This reads every SPH frame after the start, takes its band
/// particles, and interpolates the Darcy field there. `None` when the pair is not one SPH and
/// one Darcy run of a deck with ports.
pub fn port_band_comparison(
    a_dir: &Path,
    b_dir: &Path,
) -> anyhow::Result<Option<Vec<PortBandSample>>> {
    let (da, db) = (run_deck(a_dir)?, run_deck(b_dir)?);
    let (sph_dir, sph, darcy_dir) = match (da.darcy, db.darcy) {
        (false, true) => (a_dir, da, b_dir),
        (true, false) => (b_dir, db, a_dir),
        _ => return Ok(None),
    };
    if sph.ports.is_empty() || !sph.h.is_finite() {
        return Ok(None);
    }
    let sph_pvd = sph_dir.join("case.pvd");
    let darcy_pvd = darcy_dir.join("case.pvd");
    let sph_frames: Vec<_> = output::vtk::read_pvd(&sph_pvd)?
        .into_iter()
        .filter(|e| e.part == 0 && e.time > 0.0)
        .collect();
    let mut darcy = DarcyFrames {
        pvd: &darcy_pvd,
        entries: output::vtk::read_pvd(&darcy_pvd)?
            .into_iter()
            .filter(|e| e.part == 0)
            .collect(),
        read: Vec::new(),
    };
    let fluid = sph::ParticleKind::Fluid as i32 as f64;
    let reach = sph::kernel::SUPPORT_FACTOR * sph.h;
    let mut samples = Vec::new();
    for entry in &sph_frames {
        let path = output::vtk::entry_path(&sph_pvd, entry);
        let frame = output::vtk::read_vtu(&path)?;
        let array = |name: &str| {
            frame
                .point_array(name)
                .map(|a| &a.values)
                .ok_or_else(|| anyhow::anyhow!("`{}` has no point array `{name}`", path.display()))
        };
        let (p, kind) = (array("pressure")?, array("kind")?);
        for (name, c, r0) in &sph.ports {
            let band: Vec<usize> = (0..frame.points.len())
                .filter(|&i| {
                    let q = frame.points[i];
                    let r = (q[0] - c[0]).hypot(q[1] - c[1]);
                    kind[i] == fluid && (*r0..=r0 + reach).contains(&r)
                })
                .collect();
            if band.is_empty() {
                continue;
            }
            let xs: Vec<[f64; 2]> = band
                .iter()
                .map(|&i| [frame.points[i][0], frame.points[i][1]])
                .collect();
            let Some(at) = darcy_at(&mut darcy, entry.time, *c, r0 + reach + 2.0 * sph.h, &xs)?
            else {
                continue;
            };
            let pairs: Vec<(f64, f64)> = band
                .iter()
                .zip(&at)
                .filter_map(|(&i, d)| d.map(|d| (p[i], d)))
                .collect();
            if pairs.is_empty() {
                continue;
            }
            let n = pairs.len() as f64;
            let sph_mean = pairs.iter().map(|q| q.0).sum::<f64>() / n;
            let darcy_mean = pairs.iter().map(|q| q.1).sum::<f64>() / n;
            samples.push(PortBandSample {
                inlet: name.clone(),
                time_s: entry.time,
                band_particles: pairs.len(),
                sph_band_pa: sph_mean,
                darcy_at_band_pa: darcy_mean,
                sph_over_darcy: sph_mean / darcy_mean,
            });
        }
    }
    Ok(Some(samples))
}

#[cfg(test)]
mod tests {
    use super::*;
    use output::vtk::{write_mesh_vtu, write_points_vtu, Cell, CellType, Field, PvdSeries};

    fn temp_dir(tag: &str) -> std::path::PathBuf {
        let d =
            std::env::temp_dir().join(format!("resinflow-compare-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("frames")).unwrap();
        d
    }

    fn write_summary(dir: &Path, overrides: &[String]) {
        let deck =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/paper_5_2_anisotropic.toml");
        let loaded = case::deck::load(&deck, overrides).unwrap();
        let s = serde_json::json!({ "deck": loaded.canonical });
        std::fs::write(dir.join("summary.json"), s.to_string()).unwrap();
    }

    /// The Darcy field is linear in space (so the cells interpolate it exactly) and in time
    /// (so the two frames do): the sampled band mean is the field's mean over the band's
    /// particles, whatever the SPH pressures are.
    #[test]
    fn the_darcy_field_is_sampled_at_the_sph_band_particles() {
        let (sph, darcy) = (temp_dir("sph"), temp_dir("darcy"));
        write_summary(&sph, &[]);
        write_summary(&darcy, &["solver.method=\"darcy\"".into()]);
        // a 0.2 m square in 80 x 80 quads split into triangles
        let n = 80;
        let points: Vec<[f64; 3]> = (0..=n)
            .flat_map(|j| {
                (0..=n).map(move |i| [0.2 * i as f64 / n as f64, 0.2 * j as f64 / n as f64, 0.0])
            })
            .collect();
        let node = |i: usize, j: usize| i + (n + 1) * j;
        let mut cells = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (
                    node(i, j),
                    node(i + 1, j),
                    node(i + 1, j + 1),
                    node(i, j + 1),
                );
                cells.push(Cell::new(CellType::Triangle, &[a, b, c]).unwrap());
                cells.push(Cell::new(CellType::Triangle, &[a, c, d]).unwrap());
            }
        }
        let field = |t: f64, x: &[f64; 3]| 100.0 + 1000.0 * t + 2000.0 * x[0] - 500.0 * x[1];
        let mut pvd = PvdSeries::new(&darcy, "case").unwrap();
        for (k, t) in [0.0, 0.4].into_iter().enumerate() {
            let p: Vec<f64> = points.iter().map(|x| field(t, x)).collect();
            let name = format!("frames/darcy_{k:05}.vtu");
            write_mesh_vtu(
                darcy.join(&name),
                &points,
                &cells,
                &[Field::scalar("pressure", &p)],
                &[],
            )
            .unwrap();
            pvd.add(t, &name).unwrap();
        }
        // particles on rings around the port (centre (0.1, 0.1), r0 = 0.01 m; the deck's h = 1.3 x
        // 2.5 mm, so the band ends at r = 16.5 mm):
        // fluid inside and outside the band, and a wall particle in it
        let (c, r0, h) = ([0.1, 0.1], 0.01, 1.3 * 0.0025);
        let mut x = Vec::new();
        let mut kind = Vec::new();
        for (r, k) in [
            (0.011, 0),
            (0.013, 0),
            (0.0162, 0),
            (0.0168, 0),
            (0.02, 0),
            (0.012, 1),
        ] {
            for m in 0..24 {
                let a = 2.0 * std::f64::consts::PI * (m as f64 + 0.3) / 24.0;
                x.push([c[0] + r * a.cos(), c[1] + r * a.sin(), 0.0]);
                kind.push(k);
            }
        }
        let p_sph: Vec<f64> = x.iter().map(|x| 0.9 * field(0.1, x)).collect();
        let hs = vec![h; x.len()];
        let mut pvd = PvdSeries::new(&sph, "case").unwrap();
        write_points_vtu(
            sph.join("frames/particles_00000.vtu"),
            &x,
            &[
                Field::scalar("pressure", &p_sph),
                Field::scalar("smoothing_length", &hs),
                Field::int("kind", &kind),
            ],
        )
        .unwrap();
        pvd.add(0.1, "frames/particles_00000.vtu").unwrap();

        let band: Vec<&[f64; 3]> = x
            .iter()
            .zip(&kind)
            .filter(|(q, k)| {
                let r = (q[0] - c[0]).hypot(q[1] - c[1]);
                **k == 0 && r >= r0 && r <= r0 + 2.0 * h
            })
            .map(|(q, _)| q)
            .collect();
        assert_eq!(band.len(), 3 * 24, "three fluid rings in the band");
        let exact = band.iter().map(|q| field(0.1, q)).sum::<f64>() / band.len() as f64;
        for (a, b) in [(&sph, &darcy), (&darcy, &sph)] {
            let s = port_band_comparison(a, b)
                .unwrap()
                .expect("an SPH and a Darcy run");
            assert_eq!(s.len(), 1);
            let s = &s[0];
            assert_eq!((s.inlet.as_str(), s.band_particles), ("centre", 72));
            assert!(
                (s.darcy_at_band_pa - exact).abs() < 1e-9 * exact,
                "{s:?} vs {exact}"
            );
            assert!((s.sph_band_pa - 0.9 * exact).abs() < 1e-9 * exact, "{s:?}");
            assert!((s.sph_over_darcy - 0.9).abs() < 1e-9, "{s:?}");
        }
        // two SPH runs: no such comparison
        assert!(port_band_comparison(&sph, &sph).unwrap().is_none());
        let _ = std::fs::remove_dir_all(&sph);
        let _ = std::fs::remove_dir_all(&darcy);
    }
}
