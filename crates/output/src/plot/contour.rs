//! Iso-lines of a gridded scalar field by marching squares, joined into polylines.

use std::collections::HashMap;

/// Iso-lines `value = level` of a field sampled on a regular grid, as polylines in m.
///
/// `values[i + nx * j]` is the value at `(origin[0] + i * spacing[0], origin[1] + j *
/// spacing[1])`. Each grid cell whose four corners are finite is cut by linear interpolation
/// along its edges (marching squares; saddle cells are resolved with the mean of the corners).
/// Cells with a NaN corner are skipped, so lines stop at the edge of the data. Segments are
/// joined through shared edges: a closed line ends with its first point repeated.
///
/// For a fill-time map, the iso-line at `level = t` is the flow front at time t.
pub fn contour_lines(
    values: &[f64],
    nx: usize,
    ny: usize,
    origin: [f64; 2],
    spacing: [f64; 2],
    level: f64,
) -> Vec<Vec<(f64, f64)>> {
    if nx < 2 || ny < 2 || values.len() != nx * ny || !level.is_finite() {
        return Vec::new();
    }
    let v = |i: usize, j: usize| values[i + nx * j];
    let pos = |i: usize, j: usize| {
        (
            origin[0] + i as f64 * spacing[0],
            origin[1] + j as f64 * spacing[1],
        )
    };
    // Edge ids: horizontal edge from (i, j) to (i+1, j) is 2 (i + nx j), vertical edge from
    // (i, j) to (i, j+1) is 2 (i + nx j) + 1.
    let h = |i: usize, j: usize| 2 * (i + nx * j);
    let vert = |i: usize, j: usize| 2 * (i + nx * j) + 1;
    // Crossing point of an edge, always interpolated from its own two ends in the same order,
    // so both cells sharing the edge compute the same point.
    let crossing = |edge: usize| -> (f64, f64) {
        let k = edge / 2;
        let (i, j) = (k % nx, k / nx);
        let (i2, j2) = if edge.is_multiple_of(2) {
            (i + 1, j)
        } else {
            (i, j + 1)
        };
        let (a, b) = (v(i, j), v(i2, j2));
        let t = if b != a {
            ((level - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let (p, q) = (pos(i, j), pos(i2, j2));
        (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1))
    };

    let mut segments: Vec<[usize; 2]> = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let c = [v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)];
            if c.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let index = c
                .iter()
                .enumerate()
                .fold(0usize, |acc, (b, &x)| acc | (usize::from(x >= level) << b));
            let (bottom, right, top, left) = (h(i, j), vert(i + 1, j), h(i, j + 1), vert(i, j));
            let centre_above = 0.25 * (c[0] + c[1] + c[2] + c[3]) >= level;
            let mut push = |a: usize, b: usize| segments.push([a, b]);
            match index {
                0 | 15 => {}
                1 | 14 => push(left, bottom),
                2 | 13 => push(bottom, right),
                3 | 12 => push(left, right),
                4 | 11 => push(right, top),
                6 | 9 => push(bottom, top),
                7 | 8 => push(left, top),
                5 => {
                    if centre_above {
                        push(bottom, right);
                        push(top, left);
                    } else {
                        push(left, bottom);
                        push(right, top);
                    }
                }
                10 => {
                    if centre_above {
                        push(left, bottom);
                        push(right, top);
                    } else {
                        push(bottom, right);
                        push(top, left);
                    }
                }
                _ => unreachable!("4-bit case index"),
            }
        }
    }

    // Join segments into polylines through shared edges (each edge has at most two ends).
    let mut at_edge: HashMap<usize, Vec<usize>> = HashMap::with_capacity(2 * segments.len());
    for (s, seg) in segments.iter().enumerate() {
        for &e in seg {
            at_edge.entry(e).or_default().push(s);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut lines = Vec::new();
    let mut walk = |start_seg: usize, start_edge: usize, used: &mut Vec<bool>| {
        let mut edges = vec![start_edge];
        let (mut seg, mut edge) = (start_seg, start_edge);
        loop {
            used[seg] = true;
            let [a, b] = segments[seg];
            edge = if a == edge { b } else { a };
            edges.push(edge);
            let next = at_edge[&edge].iter().copied().find(|&s| !used[s]);
            match next {
                Some(s) => seg = s,
                None => break,
            }
        }
        lines.push(edges.into_iter().map(crossing).collect::<Vec<_>>());
    };
    // Open lines first, from an end that belongs to a single segment.
    for s in 0..segments.len() {
        if used[s] {
            continue;
        }
        if let Some(&e) = segments[s].iter().find(|e| at_edge[e].len() == 1) {
            walk(s, e, &mut used);
        }
    }
    // What is left are closed loops.
    for s in 0..segments.len() {
        if !used[s] {
            walk(s, segments[s][0], &mut used);
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn length(line: &[(f64, f64)]) -> f64 {
        line.windows(2)
            .map(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt())
            .sum()
    }

    #[test]
    fn linear_field_gives_exact_straight_line() {
        // f = x on [0, 1] x [0, 0.5]: the level 0.37 line is x = 0.37, from y = 0 to 0.5.
        let (nx, ny) = (21, 11);
        let h = 0.05;
        let values: Vec<f64> = (0..nx * ny).map(|k| (k % nx) as f64 * h).collect();
        let lines = contour_lines(&values, nx, ny, [0.0, 0.0], [h, h], 0.37);
        assert_eq!(lines.len(), 1);
        let line = &lines[0];
        assert_eq!(line.len(), ny);
        for p in line {
            assert!((p.0 - 0.37).abs() < 1e-12, "{p:?}");
        }
        let ys: Vec<f64> = line.iter().map(|p| p.1).collect();
        let (lo, hi) = (
            ys.iter().cloned().fold(f64::MAX, f64::min),
            ys.iter().cloned().fold(f64::MIN, f64::max),
        );
        assert!(lo.abs() < 1e-12 && (hi - 0.5).abs() < 1e-12);
    }

    #[test]
    fn circle_of_distance_field() {
        // f = distance to (0.5, 0.5); level r: a closed line on the circle of radius r.
        let n = 101;
        let h = 0.01;
        let r = 0.3;
        let values: Vec<f64> = (0..n * n)
            .map(|k| {
                let (x, y) = ((k % n) as f64 * h, (k / n) as f64 * h);
                ((x - 0.5).powi(2) + (y - 0.5).powi(2)).sqrt()
            })
            .collect();
        let lines = contour_lines(&values, n, n, [0.0, 0.0], [h, h], r);
        assert_eq!(lines.len(), 1);
        let line = &lines[0];
        assert_eq!(line.first(), line.last(), "closed");
        // Linear interpolation along an edge of length h of a field with |grad f| = 1 and
        // curvature at most 1 / (r - h) misplaces the crossing by at most h^2 / (8 (r - h)).
        let max_dev = line
            .iter()
            .map(|p| (((p.0 - 0.5).powi(2) + (p.1 - 0.5).powi(2)).sqrt() - r).abs())
            .fold(0.0, f64::max);
        assert!(
            max_dev <= h * h / (8.0 * (r - h)),
            "max radial deviation {max_dev}"
        );
        // Perimeter of the polygon against 2 pi r (measured 6.8e-5 at h = r / 30).
        let rel = (length(line) - 2.0 * std::f64::consts::PI * r).abs()
            / (2.0 * std::f64::consts::PI * r);
        assert!(rel < 2e-4, "perimeter error {rel}");
    }

    #[test]
    fn nan_cells_cut_the_line_and_saddles_are_resolved() {
        // f = x with a NaN column at i = 5: the x = 0.5 line crosses cells (4,*) next to it.
        let (nx, ny) = (11, 6);
        let mut values: Vec<f64> = (0..nx * ny).map(|k| (k % nx) as f64 * 0.1).collect();
        for j in 0..ny {
            values[5 + nx * j] = f64::NAN;
        }
        assert!(contour_lines(&values, nx, ny, [0.0; 2], [0.1; 2], 0.45).is_empty());
        let lines = contour_lines(&values, nx, ny, [0.0; 2], [0.1; 2], 0.25);
        assert_eq!(lines.len(), 1);

        // Checkerboard saddle: corners 1, 0, 1, 0 (index 5); mean 0.5 >= 0.5 -> centre above.
        let values = vec![1.0, 0.0, 0.0, 1.0];
        let lines = contour_lines(&values, 2, 2, [0.0; 2], [1.0; 2], 0.5);
        assert_eq!(lines.len(), 2);
        // The two segments cut off the low corners (1, 0) and (0, 1).
        for l in &lines {
            assert_eq!(l.len(), 2);
            let mid = ((l[0].0 + l[1].0) / 2.0, (l[0].1 + l[1].1) / 2.0);
            assert!(
                (mid.0 - 0.75).abs() < 1e-12 && (mid.1 - 0.25).abs() < 1e-12
                    || (mid.0 - 0.25).abs() < 1e-12 && (mid.1 - 0.75).abs() < 1e-12,
                "{l:?}"
            );
        }
        assert!(contour_lines(&values, 2, 2, [0.0; 2], [1.0; 2], f64::NAN).is_empty());
        assert!(contour_lines(&values, 3, 2, [0.0; 2], [1.0; 2], 0.5).is_empty());
    }
}
