//! Pure helpers for comparing runs (used by `resinflow compare`, e.g. SPH against Darcy):
//! fill-time maps on a common grid, curves such as injection pressure against time, and
//! resampling of scattered particle data onto a grid.

use crate::OutputError;

/// A regular 2D grid of sample points: point `(i, j)` is at
/// `origin + (i * spacing[0], j * spacing[1])` (m), stored at index `i + nx * j`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid2 {
    /// Position of point (0, 0) in m.
    pub origin: [f64; 2],
    /// Distance between neighbouring points in m.
    pub spacing: [f64; 2],
    /// Number of points along x.
    pub nx: usize,
    /// Number of points along y.
    pub ny: usize,
}

impl Grid2 {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// `true` if the grid has no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position (m) of point `(i, j)`.
    pub fn point(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + i as f64 * self.spacing[0],
            self.origin[1] + j as f64 * self.spacing[1],
        ]
    }

    fn check(&self, what: &str) -> Result<(), OutputError> {
        if self.nx == 0 || self.ny == 0 {
            return Err(OutputError::input(
                what,
                format!(
                    "grid needs at least 1 x 1 points, found {} x {}",
                    self.nx, self.ny
                ),
            ));
        }
        if self.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0))
            || self.origin.iter().any(|o| !o.is_finite())
        {
            return Err(OutputError::input(
                what,
                format!(
                    "grid origin must be finite and spacing positive, found origin {:?}, spacing {:?}",
                    self.origin, self.spacing
                ),
            ));
        }
        Ok(())
    }
}

/// Differences between two fill-time maps on the same grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FillTimeComparison {
    /// Mean of |a - b| / fill_time over the points filled in both maps (NaN if there are none).
    pub mean_abs_difference: f64,
    /// Maximum of |a - b| / fill_time over the points filled in both maps (NaN if none).
    pub max_abs_difference: f64,
    /// Fraction of the points filled in at least one map where the maps disagree: filled in only
    /// one of them, or filled in both with |a - b| / fill_time > threshold. On a uniform grid
    /// this is an area fraction.
    pub disagreeing_area_fraction: f64,
    /// Points filled in both maps.
    pub filled_in_both: usize,
    /// Points filled only in map a.
    pub filled_only_in_a: usize,
    /// Points filled only in map b.
    pub filled_only_in_b: usize,
}

/// Compares fill-time maps `a` and `b` (s, one value per grid point, NaN or infinite = never
/// filled) sampled on the same grid. Differences are expressed as fractions of `fill_time` (s,
/// e.g. the reference run's total fill time); `threshold` is such a fraction (e.g. 0.05).
pub fn compare_fill_time_maps(
    a: &[f64],
    b: &[f64],
    fill_time: f64,
    threshold: f64,
) -> Result<FillTimeComparison, OutputError> {
    if a.len() != b.len() {
        return Err(OutputError::input(
            "fill-time maps",
            format!(
                "expected maps on the same grid, found {} and {} points",
                a.len(),
                b.len()
            ),
        ));
    }
    if !(fill_time.is_finite() && fill_time > 0.0) {
        return Err(OutputError::input(
            "fill_time",
            format!("expected a positive fill time in s, found {fill_time}"),
        ));
    }
    if !(threshold.is_finite() && threshold >= 0.0) {
        return Err(OutputError::input(
            "threshold",
            format!("expected a non-negative fraction, found {threshold}"),
        ));
    }
    let (mut both, mut only_a, mut only_b, mut disagree) = (0usize, 0usize, 0usize, 0usize);
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    for (&ta, &tb) in a.iter().zip(b) {
        match (ta.is_finite(), tb.is_finite()) {
            (true, true) => {
                let d = (ta - tb).abs() / fill_time;
                both += 1;
                sum += d;
                max = max.max(d);
                if d > threshold {
                    disagree += 1;
                }
            }
            (true, false) => only_a += 1,
            (false, true) => only_b += 1,
            (false, false) => {}
        }
    }
    let filled_any = both + only_a + only_b;
    Ok(FillTimeComparison {
        mean_abs_difference: if both > 0 {
            sum / both as f64
        } else {
            f64::NAN
        },
        max_abs_difference: if both > 0 { max } else { f64::NAN },
        disagreeing_area_fraction: if filled_any > 0 {
            (disagree + only_a + only_b) as f64 / filled_any as f64
        } else {
            0.0
        },
        filled_in_both: both,
        filled_only_in_a: only_a,
        filled_only_in_b: only_b,
    })
}

/// Resamples scattered values (`points` in m, one value each) onto `grid` by nearest
/// neighbour: each grid point takes the value of the closest point within `radius` (m), or NaN
/// if there is none. Ties go to the lowest point index; points or values that are not finite
/// are ignored.
pub fn resample_nearest(
    points: &[[f64; 2]],
    values: &[f64],
    grid: &Grid2,
    radius: f64,
) -> Result<Vec<f64>, OutputError> {
    grid.check("resampling grid")?;
    if points.len() != values.len() {
        return Err(OutputError::input(
            "scattered data",
            format!(
                "expected one value per point, found {} points and {} values",
                points.len(),
                values.len()
            ),
        ));
    }
    if !(radius.is_finite() && radius > 0.0) {
        return Err(OutputError::input(
            "radius",
            format!("expected a positive search radius in m, found {radius}"),
        ));
    }
    let mut out = vec![f64::NAN; grid.len()];
    let valid: Vec<usize> = (0..points.len())
        .filter(|&k| points[k].iter().all(|c| c.is_finite()) && values[k].is_finite())
        .collect();
    if valid.is_empty() {
        return Ok(out);
    }
    // Bucket the points in square cells of side `radius` over their bounding box.
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for &k in &valid {
        for d in 0..2 {
            lo[d] = lo[d].min(points[k][d]);
            hi[d] = hi[d].max(points[k][d]);
        }
    }
    // Cap the bucket count so a tiny radius over a huge box cannot exhaust memory.
    let max_cells = 4 * valid.len().max(16);
    let mut cell = radius;
    let dims = |cell: f64| -> [usize; 2] {
        [
            ((hi[0] - lo[0]) / cell).floor() as usize + 1,
            ((hi[1] - lo[1]) / cell).floor() as usize + 1,
        ]
    };
    while dims(cell)[0].saturating_mul(dims(cell)[1]) > max_cells {
        cell *= 2.0;
    }
    let [bx, by] = dims(cell);
    let bucket_of = |p: [f64; 2]| -> (usize, usize) {
        (
            (((p[0] - lo[0]) / cell).floor() as usize).min(bx - 1),
            (((p[1] - lo[1]) / cell).floor() as usize).min(by - 1),
        )
    };
    // Counting sort of the points by bucket.
    let mut start = vec![0usize; bx * by + 1];
    for &k in &valid {
        let (i, j) = bucket_of(points[k]);
        start[i + bx * j + 1] += 1;
    }
    for c in 0..bx * by {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut sorted = vec![0usize; valid.len()];
    for &k in &valid {
        let (i, j) = bucket_of(points[k]);
        let c = i + bx * j;
        sorted[fill[c]] = k;
        fill[c] += 1;
    }
    let r2 = radius * radius;
    let reach = (radius / cell).ceil() as i64;
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let q = grid.point(i, j);
            // Bucket coordinates of q (may lie outside the box).
            let ci = ((q[0] - lo[0]) / cell).floor();
            let cj = ((q[1] - lo[1]) / cell).floor();
            let i0 = (ci as i64 - reach).max(0);
            let i1 = (ci as i64 + reach).min(bx as i64 - 1);
            let j0 = (cj as i64 - reach).max(0);
            let j1 = (cj as i64 + reach).min(by as i64 - 1);
            let mut best: Option<(f64, usize)> = None;
            for bj in j0..=j1 {
                for bi in i0..=i1 {
                    let c = bi as usize + bx * bj as usize;
                    for &k in &sorted[start[c]..start[c + 1]] {
                        let dx = points[k][0] - q[0];
                        let dy = points[k][1] - q[1];
                        let d2 = dx * dx + dy * dy;
                        if d2 <= r2 && best.is_none_or(|(bd, bk)| d2 < bd || (d2 == bd && k < bk)) {
                            best = Some((d2, k));
                        }
                    }
                }
            }
            if let Some((_, k)) = best {
                out[i + grid.nx * j] = values[k];
            }
        }
    }
    Ok(out)
}

/// Differences of a curve against a reference curve (e.g. injection pressure, Pa, against
/// time, s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveComparison {
    /// Maximum |y - y_ref(x)| over the compared points (unit of y).
    pub max_abs_difference: f64,
    /// Root mean square of y - y_ref(x) (unit of y).
    pub rms_difference: f64,
    /// `max_abs_difference` divided by the largest |y_ref| over the compared points.
    pub relative_max_difference: f64,
    /// Points of the curve inside the reference's x range.
    pub compared_points: usize,
}

/// Compares `curve` against `reference`: the reference (x strictly increasing) is linearly
/// interpolated at each x of `curve` that lies within its range; points outside are skipped,
/// as are non-finite ones.
pub fn compare_curves(
    reference: &[(f64, f64)],
    curve: &[(f64, f64)],
) -> Result<CurveComparison, OutputError> {
    if reference.len() < 2 {
        return Err(OutputError::input(
            "reference curve",
            format!("expected at least 2 points, found {}", reference.len()),
        ));
    }
    if let Some(k) = (1..reference.len()).find(|&k| {
        reference[k].0 <= reference[k - 1].0
            || !reference[k].0.is_finite()
            || !reference[k - 1].0.is_finite()
    }) {
        return Err(OutputError::input(
            "reference curve",
            format!(
                "expected strictly increasing finite x, found x[{}] = {} after x[{}] = {}",
                k,
                reference[k].0,
                k - 1,
                reference[k - 1].0
            ),
        ));
    }
    if let Some(k) = reference
        .iter()
        .position(|p| !(p.0.is_finite() && p.1.is_finite()))
    {
        return Err(OutputError::input(
            "reference curve",
            format!(
                "expected finite points, found {:?} at index {k}",
                reference[k]
            ),
        ));
    }
    let (x_min, x_max) = (reference[0].0, reference[reference.len() - 1].0);
    let (mut n, mut max, mut sum2, mut ref_max) = (0usize, 0.0f64, 0.0f64, 0.0f64);
    for &(x, y) in curve {
        if !(x.is_finite() && y.is_finite()) || x < x_min || x > x_max {
            continue;
        }
        // Segment k with reference[k].0 <= x <= reference[k + 1].0.
        let k = reference
            .partition_point(|p| p.0 <= x)
            .clamp(1, reference.len() - 1)
            - 1;
        let (x0, y0) = reference[k];
        let (x1, y1) = reference[k + 1];
        let y_ref = y0 + (y1 - y0) * (x - x0) / (x1 - x0);
        let d = y - y_ref;
        n += 1;
        max = max.max(d.abs());
        sum2 += d * d;
        ref_max = ref_max.max(y_ref.abs());
    }
    if n == 0 {
        return Err(OutputError::input(
            "curve",
            format!("no finite point lies within the reference's x range [{x_min}, {x_max}]"),
        ));
    }
    Ok(CurveComparison {
        max_abs_difference: max,
        rms_difference: (sum2 / n as f64).sqrt(),
        relative_max_difference: if ref_max > 0.0 {
            max / ref_max
        } else {
            f64::NAN
        },
        compared_points: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_time_map_differences() {
        // 10 x 10 grid; map a fills everything at 1 s except 10 never-filled points.
        let mut a = vec![1.0; 100];
        for v in a.iter_mut().take(10) {
            *v = f64::NAN;
        }
        // Map b: 1.1 s on the points 10..50, 1 s on 50..95, never filled on 95..100 and 0..5.
        let mut b = vec![1.0; 100];
        for (k, v) in b.iter_mut().enumerate() {
            if (10..50).contains(&k) {
                *v = 1.1;
            }
            if !(5..95).contains(&k) {
                *v = f64::NAN;
            }
        }
        let c = compare_fill_time_maps(&a, &b, 2.0, 0.01).unwrap();
        assert_eq!(c.filled_in_both, 85);
        assert_eq!(c.filled_only_in_a, 5);
        assert_eq!(c.filled_only_in_b, 5);
        // 40 of 85 points differ by 0.1 s = 0.05 of the fill time.
        assert!((c.mean_abs_difference - 0.05 * 40.0 / 85.0).abs() < 1e-14);
        assert!((c.max_abs_difference - 0.05).abs() < 1e-14);
        assert!((c.disagreeing_area_fraction - 50.0 / 95.0).abs() < 1e-14);
        // With a threshold above 0.05 only the one-sided points disagree.
        let c = compare_fill_time_maps(&a, &b, 2.0, 0.06).unwrap();
        assert!((c.disagreeing_area_fraction - 10.0 / 95.0).abs() < 1e-14);
        // Identical maps.
        let c = compare_fill_time_maps(&a, &a, 1.0, 0.0).unwrap();
        assert_eq!(c.max_abs_difference, 0.0);
        assert_eq!(c.disagreeing_area_fraction, 0.0);
        // Nothing filled anywhere.
        let c = compare_fill_time_maps(&[f64::NAN; 3], &[f64::NAN; 3], 1.0, 0.1).unwrap();
        assert!(c.mean_abs_difference.is_nan() && c.disagreeing_area_fraction == 0.0);
        assert!(compare_fill_time_maps(&a, &b[..99], 1.0, 0.1).is_err());
        assert!(compare_fill_time_maps(&a, &b, 0.0, 0.1).is_err());
        assert!(compare_fill_time_maps(&a, &b, 1.0, -0.1).is_err());
    }

    /// Brute-force nearest neighbour within `radius`, lowest index on ties.
    fn brute(points: &[[f64; 2]], values: &[f64], q: [f64; 2], radius: f64) -> f64 {
        let mut best: Option<(f64, usize)> = None;
        for (k, p) in points.iter().enumerate() {
            let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            if d2 <= radius * radius && best.is_none_or(|(bd, _)| d2 < bd) {
                best = Some((d2, k));
            }
        }
        best.map_or(f64::NAN, |(_, k)| values[k])
    }

    #[test]
    fn resampling_matches_brute_force_and_linear_field() {
        // Pseudo-random scattered particles in [0, 1] x [0, 0.5], value f = x + 2 y.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let points: Vec<[f64; 2]> = (0..4000).map(|_| [rnd(), 0.5 * rnd()]).collect();
        let values: Vec<f64> = points.iter().map(|p| p[0] + 2.0 * p[1]).collect();
        let grid = Grid2 {
            origin: [-0.1, -0.1],
            spacing: [0.02, 0.02],
            nx: 61,
            ny: 36,
        };
        let radius = 0.03;
        let out = resample_nearest(&points, &values, &grid, radius).unwrap();
        let mut inside = 0;
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                let q = grid.point(i, j);
                let v = out[i + grid.nx * j];
                let b = brute(&points, &values, q, radius);
                assert!(v.to_bits() == b.to_bits(), "({i}, {j}): {v} vs {b}");
                if v.is_finite() {
                    inside += 1;
                    // |grad f| = sqrt(5), nearest point is within `radius`.
                    assert!((v - (q[0] + 2.0 * q[1])).abs() <= 5f64.sqrt() * radius + 1e-12);
                }
                // Points far outside the particle box get no value.
                if q[0] < -radius || q[1] < -radius || q[0] > 1.0 + radius || q[1] > 0.5 + radius {
                    assert!(v.is_nan());
                }
            }
        }
        assert!(inside > 1000, "{inside}");
        // A tiny radius over a big box stays bounded (bucket cap) and still exact.
        let out = resample_nearest(&points[..50], &values[..50], &grid, 1e-9).unwrap();
        assert!(out.iter().all(|v| v.is_nan()));
        assert!(resample_nearest(&points, &values[..10], &grid, 0.1).is_err());
        assert!(resample_nearest(&points, &values, &grid, 0.0).is_err());
        let empty = resample_nearest(&[], &[], &grid, 0.1).unwrap();
        assert!(empty.iter().all(|v| v.is_nan()));
    }

    #[test]
    fn curve_comparison() {
        // Reference y = x^2 on 1001 points of [0, 1]: linear interpolation error <= h^2/4.
        let h = 1e-3;
        let reference: Vec<(f64, f64)> = (0..=1000)
            .map(|k| (k as f64 * h, (k as f64 * h).powi(2)))
            .collect();
        let curve: Vec<(f64, f64)> = (0..=37)
            .map(|k| {
                let x = (k as f64 * 0.0271).min(1.0);
                (x, x * x)
            })
            .chain([(1.5, 0.0), (-0.5, 0.0), (f64::NAN, 1.0)])
            .collect();
        let c = compare_curves(&reference, &curve).unwrap();
        assert_eq!(c.compared_points, 38);
        assert!(
            c.max_abs_difference <= h * h / 4.0 + 1e-15,
            "{}",
            c.max_abs_difference
        );
        assert!(c.max_abs_difference > 0.0);
        // A constant shift of 0.1 is measured exactly.
        let shifted: Vec<(f64, f64)> = curve.iter().map(|&(x, y)| (x, y + 0.1)).collect();
        let c = compare_curves(&reference, &shifted).unwrap();
        assert!((c.max_abs_difference - 0.1).abs() < 1e-6);
        assert!((c.rms_difference - 0.1).abs() < 1e-6);
        assert!(
            (c.relative_max_difference - 0.1).abs() < 1e-6,
            "max |y_ref| = 1"
        );
        assert!(compare_curves(&[(0.0, 1.0), (0.0, 2.0)], &curve).is_err());
        assert!(compare_curves(&reference, &[(2.0, 1.0)]).is_err());
        assert!(compare_curves(&[(0.0, 1.0), (1.0, f64::NAN)], &curve).is_err());
    }
}
