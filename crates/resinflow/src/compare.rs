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
