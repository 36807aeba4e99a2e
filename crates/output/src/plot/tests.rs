//! Each plot is rendered into a temporary folder, decoded back from PNG, and checked for size
//! and for the colours that must be there (series, colour map, iso-lines, overlays, no-data).

use super::*;
use crate::test_util::TempDir;

fn decode(path: &Path) -> image::RgbImage {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .expect("decodable PNG")
        .to_rgb8()
}

fn count(img: &image::RgbImage, f: impl Fn([u8; 3]) -> bool) -> usize {
    img.pixels().filter(|p| f(p.0)).count()
}

fn near(a: [u8; 3], b: [u8; 3], tol: i32) -> bool {
    (0..3).all(|c| (a[c] as i32 - b[c] as i32).abs() <= tol)
}

#[test]
fn line_plot_png() {
    let dir = TempDir::new("plot_line");
    let path = dir.path().join("pressure.png");
    let analytic: Vec<(f64, f64)> = (0..=100)
        .map(|k| {
            let t = k as f64 * 0.01;
            (t, 1e5 * t.sqrt())
        })
        .collect();
    let mut sim: Vec<(f64, f64)> = (0..=20)
        .map(|k| {
            let t = k as f64 * 0.05;
            (t, 1.02e5 * t.sqrt())
        })
        .collect();
    sim[10].1 = f64::NAN; // a gap must not break the plot
    let plot = LinePlot {
        title: "Injection pressure".into(),
        x_label: "time (s)".into(),
        y_label: "pressure (Pa)".into(),
        series: vec![
            Series {
                name: "analytic".into(),
                points: analytic,
                style: SeriesStyle::Dashed,
            },
            Series {
                name: "SPH".into(),
                points: sim,
                style: SeriesStyle::LineAndMarkers,
            },
            Series::line("empty", vec![]),
        ],
        legend: LegendPosition::LowerRight,
        size: (800, 600),
    };
    line_plot(&path, &plot).unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (800, 600));
    let non_white = count(&img, |p| p != [255, 255, 255]);
    assert!(non_white > 5000, "{non_white}");
    let blue = count(&img, |p| near(p, [31, 119, 180], 10));
    let orange = count(&img, |p| near(p, [255, 127, 14], 10));
    assert!(blue > 300 && orange > 300, "blue {blue}, orange {orange}");
    // Text was rendered (dark anti-aliased glyph pixels from the bundled font).
    let dark = count(&img, |p| p.iter().all(|&c| c < 80));
    assert!(dark > 1000, "{dark}");

    // A plot with no data at all still renders (start of a run).
    line_plot(&path, &LinePlot::default()).unwrap();
    assert_eq!(decode(&path).dimensions(), (1000, 700));
    let bad = LinePlot {
        size: (10, 10),
        ..LinePlot::default()
    };
    assert!(line_plot(&path, &bad).is_err());
}

/// A radial fill-time map (Darcy, constant pressure, inlet radius r0) with NaN outside r = 0.4.
fn radial_map() -> FieldMap {
    let (nx, ny) = (81, 61);
    let h = 0.0125;
    let r0 = 0.02;
    let values: Vec<f64> = (0..nx * ny)
        .map(|k| {
            let x = (k % nx) as f64 * h - 0.5;
            let y = (k / nx) as f64 * h - 0.375;
            let r = (x * x + y * y).sqrt().max(r0);
            if r > 0.4 {
                f64::NAN
            } else {
                2.0 * r * r * (r / r0).ln() - r * r + r0 * r0
            }
        })
        .collect();
    FieldMap {
        title: "Fill time".into(),
        origin: [-0.5, -0.375],
        spacing: [h, h],
        nx,
        ny,
        values,
        colour_bar_label: "fill time (s)".into(),
        contour_levels: vec![0.05, 0.1, 0.2],
        size: (900, 700),
        ..FieldMap::default()
    }
}

#[test]
fn field_map_png() {
    let dir = TempDir::new("plot_map");
    let path = dir.path().join("fill_time.png");
    let mut map = radial_map();
    let front: Vec<(f64, f64)> = (0..=64)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 64.0;
            (0.25 * a.cos(), 0.25 * a.sin())
        })
        .collect();
    map.overlays = vec![LineOverlay {
        name: "SPH front".into(),
        polylines: vec![front],
    }];
    field_map(&path, &map).unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (900, 700));
    let grey = count(&img, |p| p == [215, 215, 215]);
    let dark_purple = count(&img, |p| near(p, viridis(0.0), 12));
    let yellow = count(&img, |p| near(p, viridis(1.0), 12));
    let red = count(&img, |p| near(p, [230, 25, 25], 12));
    let black = count(&img, |p| p == [0, 0, 0]);
    assert!(grey > 10_000, "no-data region {grey}");
    assert!(dark_purple > 1000 && yellow > 100, "{dark_purple} {yellow}");
    assert!(red > 300, "overlay {red}");
    assert!(black > 1500, "contours and text {black}");

    // Inconsistent sizes are refused and nothing is written.
    let bad_path = dir.path().join("bad.png");
    let mut bad = radial_map();
    bad.values.pop();
    assert!(field_map(&bad_path, &bad).is_err());
    let mut bad = radial_map();
    bad.value_range = Some((1.0, 1.0));
    assert!(field_map(&bad_path, &bad).is_err());
    assert!(!bad_path.exists());
    // All-NaN map (nothing filled yet) still renders.
    let mut empty = radial_map();
    empty.values.iter_mut().for_each(|v| *v = f64::NAN);
    field_map(&bad_path, &empty).unwrap();
}

#[test]
fn scatter_plot_png() {
    let dir = TempDir::new("plot_scatter");
    let path = dir.path().join("particles.png");
    let points: Vec<[f64; 2]> = (0..2000)
        .map(|k| [(k % 50) as f64 * 0.01, (k / 50) as f64 * 0.005])
        .collect();
    let mut values: Vec<f64> = points.iter().map(|p| 1e5 * (1.0 - p[0] / 0.5)).collect();
    values[0] = f64::NAN;
    let front = |x: f64| -> Vec<(f64, f64)> { vec![(x, 0.0), (x, 0.2)] };
    let plot = ScatterPlot {
        title: "Particles".into(),
        points: points.clone(),
        values,
        colour_bar_label: "pressure (Pa)".into(),
        overlays: vec![
            LineOverlay {
                name: "SPH".into(),
                polylines: vec![front(0.3)],
            },
            LineOverlay {
                name: "Darcy".into(),
                polylines: vec![front(0.32)],
            },
        ],
        point_size: 3,
        size: (1000, 500),
        ..ScatterPlot::default()
    };
    scatter_plot(&path, &plot).unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (1000, 500));
    let red = count(&img, |p| near(p, [230, 25, 25], 12));
    let black_overlay = count(&img, |p| p == [0, 0, 0]);
    let yellow = count(&img, |p| near(p, viridis(1.0), 12));
    assert!(red > 100, "first overlay {red}");
    assert!(
        black_overlay > 400,
        "second overlay and text {black_overlay}"
    );
    assert!(yellow > 100, "{yellow}");

    // Uniform colour without values, no colour bar.
    let plain = ScatterPlot {
        points,
        ..ScatterPlot::default()
    };
    scatter_plot(&path, &plain).unwrap();
    let img = decode(&path);
    assert!(count(&img, |p| near(p, [31, 119, 180], 10)) > 2000);
    let bad = ScatterPlot {
        points: vec![[0.0, 0.0]],
        values: vec![1.0, 2.0],
        ..ScatterPlot::default()
    };
    assert!(scatter_plot(&path, &bad).is_err());
}

#[test]
fn tick_labels() {
    assert_eq!(tick_label(0.0), "0");
    assert_eq!(tick_label(0.25), "0.25");
    assert_eq!(tick_label(12345.0), "12345");
    assert_eq!(tick_label(150000.0), "1.5e5");
    assert_eq!(tick_label(2.5e-6), "2.5e-6");
    assert_eq!(tick_on(-2.78e-17, 0.3), "0");
    assert_eq!(tick_on(1e-4, 0.3), "1e-4");
}

/// Mean (column, row) of the pixels matching `colour`.
fn centroid(img: &image::RgbImage, colour: [u8; 3]) -> (f64, f64, usize) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (x, y, p) in img.enumerate_pixels() {
        if near(p.0, colour, 6) {
            sx += x as f64;
            sy += y as f64;
            n += 1;
        }
    }
    (sx / n.max(1) as f64, sy / n.max(1) as f64, n)
}

#[test]
fn map_orientation_and_aspect() {
    // Values rise with x in a 2:1 domain: low end (purple) on the left, high (yellow) on the
    // right; then with y: high values at the top of the image (small row numbers).
    let dir = TempDir::new("plot_orient");
    let path = dir.path().join("o.png");
    let (nx, ny) = (40, 20);
    for along_x in [true, false] {
        let values: Vec<f64> = (0..nx * ny)
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                let high = if along_x { i >= nx / 2 } else { j >= ny / 2 };
                if high {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let map = FieldMap {
            origin: [0.0, 0.0],
            spacing: [0.05, 0.05],
            nx,
            ny,
            values,
            ..FieldMap::default()
        };
        field_map(&path, &map).unwrap();
        let img = decode(&path);
        // Restrict to the plotting area (left of the colour bar).
        let plot_area = image::imageops::crop_imm(&img, 0, 0, 1000 - 150, 800).to_image();
        let (lx, ly, ln) = centroid(&plot_area, viridis(0.0));
        let (hx, hy, hn) = centroid(&plot_area, viridis(1.0));
        assert!(ln > 1000 && hn > 1000, "{ln} {hn}");
        // Equal scales: the 2 m x 1 m domain is twice as wide as high, so the two halves have
        // the same pixel count within a few per cent.
        assert!((ln as f64 / hn as f64 - 1.0).abs() < 0.05, "{ln} vs {hn}");
        if along_x {
            assert!(
                hx > lx + 100.0 && (hy - ly).abs() < 5.0,
                "x: {lx},{ly} -> {hx},{hy}"
            );
        } else {
            assert!(
                hy + 50.0 < ly && (hx - lx).abs() < 5.0,
                "y: {lx},{ly} -> {hx},{hy}"
            );
        }
    }
    // The domain's pixel box has the domain's aspect ratio 2:1.
    let img = decode(&path);
    let plot_area = image::imageops::crop_imm(&img, 0, 0, 850, 800).to_image();
    let coloured: Vec<(u32, u32)> = plot_area
        .enumerate_pixels()
        .filter(|(_, _, p)| near(p.0, viridis(0.0), 6) || near(p.0, viridis(1.0), 6))
        .map(|(x, y, _)| (x, y))
        .collect();
    let (x0, x1) = coloured
        .iter()
        .fold((u32::MAX, 0), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = coloured
        .iter()
        .fold((u32::MAX, 0), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let aspect = (x1 - x0 + 1) as f64 / (y1 - y0 + 1) as f64;
    assert!((aspect - 2.0).abs() < 0.01, "aspect {aspect}");
}
