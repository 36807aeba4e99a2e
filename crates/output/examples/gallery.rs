//! Writes one file of every kind into a folder, to look at them in ParaView or an image viewer:
//! `cargo run -p output --release --example gallery -- /tmp/gallery`.

use output::{
    contour_lines, field_map, line_plot, scatter_plot, write_image_vti, write_mesh_vtu,
    write_points_vtu, write_summary, Cell, Field, FieldMap, HistoryWriter, LineOverlay, LinePlot,
    OutputDir, PvdSeries, ScatterPlot, Series, SeriesStyle,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| "gallery".into());
    let out = OutputDir::lock(&dir)?;
    let frames = out.subdir("frames")?;

    // Radial Darcy filling at constant pressure: t(r) = phi mu / (4 K dp) (2 r^2 ln(r/r0) - r^2 + r0^2).
    let (phi, mu, k, dp, r0) = (0.5, 0.1, 1e-10, 1e5, 0.01);
    let fill_time = |r: f64| {
        let r = r.max(r0);
        phi * mu / (4.0 * k * dp) * (2.0 * r * r * (r / r0).ln() - r * r + r0 * r0)
    };

    // Particles on a lattice, filled up to the front at t = 20 s.
    let mut series = PvdSeries::new(out.path(), "case")?;
    let mut history = HistoryWriter::create(out.join("history.csv"), &["time", "front_radius"])?;
    let h = 0.005;
    let lattice: Vec<[f64; 3]> = (-40..=40)
        .flat_map(|j| (-40..=40).map(move |i| [i as f64 * h, j as f64 * h, 0.0]))
        .collect();
    for (n, t) in [5.0, 10.0, 20.0].into_iter().enumerate() {
        let filled: Vec<[f64; 3]> = lattice
            .iter()
            .copied()
            .filter(|p| fill_time((p[0] * p[0] + p[1] * p[1]).sqrt()) <= t)
            .collect();
        let r_front = filled
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt())
            .fold(0.0, f64::max);
        let pressure: Vec<f64> = filled
            .iter()
            .map(|p| {
                let r = (p[0] * p[0] + p[1] * p[1]).sqrt().max(r0);
                dp * (1.0 - (r / r0).ln() / (r_front / r0).ln())
            })
            .collect();
        let velocity: Vec<[f64; 3]> = filled.iter().map(|p| [p[0], p[1], 0.0]).collect();
        let file = format!("frames/particles_{n:04}.vtu");
        write_points_vtu(
            out.join(&file),
            &filled,
            &[
                Field::scalar("pressure", &pressure),
                Field::vector("velocity", &velocity),
            ],
        )?;
        series.add(t, &file)?;
        history.append(&[t, r_front])?;
    }

    // A small hex mesh (2 x 2 x 1 cells) with a tet on top.
    let mut pts = Vec::new();
    for z in 0..2 {
        for y in 0..3 {
            for x in 0..3 {
                pts.push([x as f64 * 0.1, y as f64 * 0.1, z as f64 * 0.05]);
            }
        }
    }
    let id = |x: usize, y: usize, z: usize| x + 3 * y + 9 * z;
    let mut cells = Vec::new();
    for y in 0..2 {
        for x in 0..2 {
            cells.push(Cell::Hexahedron([
                id(x, y, 0),
                id(x + 1, y, 0),
                id(x + 1, y + 1, 0),
                id(x, y + 1, 0),
                id(x, y, 1),
                id(x + 1, y, 1),
                id(x + 1, y + 1, 1),
                id(x, y + 1, 1),
            ]));
        }
    }
    pts.push([0.1, 0.1, 0.15]);
    cells.push(Cell::Tetra([
        id(1, 1, 1),
        id(2, 1, 1),
        id(1, 2, 1),
        pts.len() - 1,
    ]));
    let disp: Vec<[f64; 3]> = pts.iter().map(|p| [0.0, 0.0, -0.1 * p[2]]).collect();
    let material: Vec<i32> = (0..cells.len() as i32).map(|c| c % 2).collect();
    write_mesh_vtu(
        frames.join("mesh.vtu"),
        &pts,
        &cells,
        &[Field::vector("displacement", &disp)],
        &[Field::int("material", &material)],
    )?;
    series.add_part(20.0, 1, "frames/mesh.vtu")?;

    // Fill-time map on a grid.
    let (nx, ny) = (161, 121);
    let g = 0.0025;
    let origin = [-0.2, -0.15];
    let values: Vec<f64> = (0..nx * ny)
        .map(|q| {
            let x = origin[0] + (q % nx) as f64 * g;
            let y = origin[1] + (q / nx) as f64 * g;
            let t = fill_time((x * x + y * y).sqrt());
            if t > 60.0 {
                f64::NAN
            } else {
                t
            }
        })
        .collect();
    write_image_vti(
        out.join("fill_time.vti"),
        [origin[0], origin[1], 0.0],
        [g, g, 1.0],
        [nx, ny, 1],
        &[Field::scalar("fill_time", &values)],
    )?;
    let front = |t: f64, scale: f64| LineOverlay {
        name: format!("front x{scale} at {t} s"),
        polylines: contour_lines(&values, nx, ny, origin, [g, g], t)
            .into_iter()
            .map(|l| l.into_iter().map(|(x, y)| (x * scale, y * scale)).collect())
            .collect(),
    };
    field_map(
        out.join("fill_time.png"),
        &FieldMap {
            title: "Radial filling, constant pressure".into(),
            origin,
            spacing: [g, g],
            nx,
            ny,
            values: values.clone(),
            colour_bar_label: "fill time (s)".into(),
            contour_levels: vec![5.0, 10.0, 20.0, 40.0],
            overlays: vec![front(30.0, 1.05)],
            ..FieldMap::default()
        },
    )?;
    let particles: Vec<[f64; 2]> = lattice
        .iter()
        .filter(|p| fill_time((p[0] * p[0] + p[1] * p[1]).sqrt()) <= 20.0)
        .map(|p| [p[0], p[1]])
        .collect();
    let pvals: Vec<f64> = particles
        .iter()
        .map(|p| fill_time((p[0] * p[0] + p[1] * p[1]).sqrt()))
        .collect();
    scatter_plot(
        out.join("particles.png"),
        &ScatterPlot {
            title: "Particles at t = 20 s".into(),
            points: particles,
            values: pvals,
            colour_bar_label: "fill time (s)".into(),
            overlays: vec![front(20.0, 1.0), front(20.0, 1.1)],
            point_size: 3,
            ..ScatterPlot::default()
        },
    )?;
    let analytic: Vec<(f64, f64)> = (0..=200)
        .map(|i| {
            let r = r0 + i as f64 * 0.001;
            (fill_time(r), r)
        })
        .collect();
    let sim: Vec<(f64, f64)> = analytic
        .iter()
        .step_by(20)
        .map(|&(t, r)| (t, r * 1.01))
        .collect();
    line_plot(
        out.join("front.png"),
        &LinePlot {
            title: "Front radius".into(),
            x_label: "time (s)".into(),
            y_label: "front radius (m)".into(),
            series: vec![
                Series {
                    name: "analytic".into(),
                    points: analytic,
                    style: SeriesStyle::Dashed,
                },
                Series {
                    name: "simulation".into(),
                    points: sim,
                    style: SeriesStyle::LineAndMarkers,
                },
            ],
            legend: output::plot::LegendPosition::LowerRight,
            ..LinePlot::default()
        },
    )?;
    write_summary(
        out.join("summary.json"),
        &serde_json::json!({"case": "gallery", "frames": series.entries().len()}),
    )?;
    Ok(())
}
