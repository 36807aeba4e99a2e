//! Geometry primitives of input decks and constructive solid geometry on them.
//!
//! Coordinates are in metres. A shape only answers "is this point inside" and "what box bounds
//! you": particle generation samples a lattice against it.

use serde::Deserialize;

/// A shape of the deck, tagged by `type`.
///
/// ```toml
/// shape = { type = "box", min = [0.0, 0.0], max = [0.4, 0.3] }
/// shape = { type = "difference", base = { type = "box", min = [-0.04, -0.04], max = [1.65, 1.0] },
///           minus = [ { type = "box", min = [0.0, 0.0], max = [1.61, 1.1] } ] }
/// ```
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// Axis-aligned box from `min` to `max` (m), 2 or 3 coordinates.
    Box { min: Vec<f64>, max: Vec<f64> },
    /// 2D closed polygon, vertices in order (m); even-odd rule.
    Polygon { points: Vec<[f64; 2]> },
    /// 2D disc of `radius` (m) around `center`.
    Circle { center: [f64; 2], radius: f64 },
    /// 3D sphere of `radius` (m) around `center`.
    Sphere { center: [f64; 3], radius: f64 },
    /// 3D finite cylinder: axis from `start` to `end` (m), `radius` (m).
    Cylinder {
        start: [f64; 3],
        end: [f64; 3],
        radius: f64,
    },
    /// Points inside any of `shapes`.
    Union { shapes: Vec<Shape> },
    /// Points inside all of `shapes`.
    Intersection { shapes: Vec<Shape> },
    /// Points inside `base` and in none of `minus`.
    Difference { base: Box<Shape>, minus: Vec<Shape> },
}

/// A geometry error: which part of the shape is wrong (`path`, e.g. `.minus[0].radius`, empty
/// for the shape itself) and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeError {
    pub path: String,
    pub message: String,
}

impl std::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path.trim_start_matches('.'), self.message)
        }
    }
}

impl std::error::Error for ShapeError {}

fn shape_error(path: &str, message: impl Into<String>) -> ShapeError {
    ShapeError {
        path: path.to_string(),
        message: message.into(),
    }
}

/// Polygons whose |area| is below this fraction of their bounding box area are degenerate
/// (collinear points, a sliver, or a self-cancelling outline).
pub const DEGENERATE_POLYGON_AREA_RATIO: f64 = 1e-9;

impl Shape {
    /// Checks coordinates count against `dim`, positive sizes and finite values.
    pub fn validate(&self, dim: usize) -> Result<(), ShapeError> {
        self.validate_at(dim, "")
    }

    fn validate_at(&self, dim: usize, path: &str) -> Result<(), ShapeError> {
        let at = |key: &str| format!("{path}.{key}");
        let finite = |v: &[f64], key: &str| -> Result<(), ShapeError> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(shape_error(
                    &at(key),
                    format!("expected finite coordinates in m, found {v:?}"),
                ))
            }
        };
        let positive = |v: f64, key: &str| -> Result<(), ShapeError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(shape_error(
                    &at(key),
                    format!("expected a positive length in m, found {v}"),
                ))
            }
        };
        let only = |wanted: usize, what: &str, instead: &str| -> Result<(), ShapeError> {
            if dim == wanted {
                Ok(())
            } else {
                Err(shape_error(
                    &at("type"),
                    format!("a {what} exists only in {wanted}D decks, this deck has dimension = {dim} ({instead})"),
                ))
            }
        };
        match self {
            Shape::Box { min, max } => {
                for (v, key) in [(min, "min"), (max, "max")] {
                    if v.len() != dim {
                        return Err(shape_error(
                            &at(key),
                            format!(
                                "expected {dim} coordinates (dimension = {dim}), found {}",
                                v.len()
                            ),
                        ));
                    }
                    finite(v, key)?;
                }
                if let Some(axis) = (0..dim).find(|&i| max[i] <= min[i]) {
                    return Err(shape_error(
                        path,
                        format!(
                            "box: expected max > min on every axis, found min = {min:?}, max = {max:?} (axis {axis})"
                        ),
                    ));
                }
            }
            Shape::Polygon { points } => {
                only(2, "polygon", "use a box, sphere, cylinder or CSG of them")?;
                if points.len() < 3 {
                    return Err(shape_error(
                        &at("points"),
                        format!("expected at least 3 points, found {}", points.len()),
                    ));
                }
                if let Some((i, p)) = points
                    .iter()
                    .enumerate()
                    .find(|(_, p)| !p.iter().all(|x| x.is_finite()))
                {
                    return Err(shape_error(
                        &format!("{path}.points[{i}]"),
                        format!("expected finite coordinates in m, found {p:?}"),
                    ));
                }
                let (lo, hi) = self.bounding_box(2);
                let box_area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
                let area = polygon_area(points).abs();
                if !(box_area.is_finite() && area.is_finite()) {
                    return Err(shape_error(
                        &at("points"),
                        format!("the polygon's extent overflows: bounding box {lo:?} to {hi:?} m"),
                    ));
                }
                if area.is_nan() || area <= DEGENERATE_POLYGON_AREA_RATIO * box_area {
                    return Err(shape_error(
                        &at("points"),
                        format!(
                            "degenerate polygon: area {area:e} m^2 in a bounding box of {box_area:e} m^2 (collinear or repeated points, or a self-cancelling outline)"
                        ),
                    ));
                }
            }
            Shape::Circle { center, radius } => {
                only(2, "circle", "use sphere or cylinder in 3D")?;
                finite(center, "center")?;
                positive(*radius, "radius")?;
            }
            Shape::Sphere { center, radius } => {
                only(3, "sphere", "use circle in 2D")?;
                finite(center, "center")?;
                positive(*radius, "radius")?;
            }
            Shape::Cylinder { start, end, radius } => {
                only(3, "cylinder", "use box or polygon in 2D")?;
                finite(start, "start")?;
                finite(end, "end")?;
                positive(*radius, "radius")?;
                let len2: f64 = start.iter().zip(end).map(|(a, b)| (b - a) * (b - a)).sum();
                if !(len2 > 0.0 && len2.is_finite()) {
                    return Err(shape_error(
                        path,
                        format!("cylinder: expected distinct start and end at a finite distance, found {start:?} and {end:?}"),
                    ));
                }
            }
            Shape::Union { shapes } | Shape::Intersection { shapes } => {
                if shapes.is_empty() {
                    return Err(shape_error(&at("shapes"), "expected at least one shape"));
                }
                for (i, s) in shapes.iter().enumerate() {
                    s.validate_at(dim, &format!("{path}.shapes[{i}]"))?;
                }
            }
            Shape::Difference { base, minus } => {
                base.validate_at(dim, &at("base"))?;
                for (i, s) in minus.iter().enumerate() {
                    s.validate_at(dim, &format!("{path}.minus[{i}]"))?;
                }
            }
        }
        Ok(())
    }

    /// Whether point `p` (2 or 3 coordinates, m) lies inside the shape. A point with the wrong
    /// number of coordinates for the shape is outside.
    pub fn contains(&self, p: &[f64]) -> bool {
        match self {
            Shape::Box { min, max } => {
                p.len() == min.len()
                    && p.len() == max.len()
                    && p.iter()
                        .zip(min.iter().zip(max))
                        .all(|(x, (a, b))| *x >= *a && *x <= *b)
            }
            Shape::Polygon { points } => match p {
                [x, y] => point_in_polygon(points, *x, *y),
                _ => false,
            },
            Shape::Circle { center, radius } => match p {
                [x, y] => {
                    let (dx, dy) = (x - center[0], y - center[1]);
                    dx * dx + dy * dy <= radius * radius
                }
                _ => false,
            },
            Shape::Sphere { center, radius } => match p {
                [_, _, _] => {
                    let d2: f64 = (0..3).map(|i| (p[i] - center[i]).powi(2)).sum();
                    d2 <= radius * radius
                }
                _ => false,
            },
            Shape::Cylinder { start, end, radius } => {
                if p.len() != 3 {
                    return false;
                }
                let axis: [f64; 3] = std::array::from_fn(|i| end[i] - start[i]);
                let rel: [f64; 3] = std::array::from_fn(|i| p[i] - start[i]);
                let len2: f64 = axis.iter().map(|a| a * a).sum();
                let t = (0..3).map(|i| rel[i] * axis[i]).sum::<f64>() / len2;
                if !(0.0..=1.0).contains(&t) {
                    return false;
                }
                let d2: f64 = (0..3).map(|i| (rel[i] - t * axis[i]).powi(2)).sum();
                d2 <= radius * radius
            }
            Shape::Union { shapes } => shapes.iter().any(|s| s.contains(p)),
            Shape::Intersection { shapes } => {
                !shapes.is_empty() && shapes.iter().all(|s| s.contains(p))
            }
            Shape::Difference { base, minus } => {
                base.contains(p) && !minus.iter().any(|s| s.contains(p))
            }
        }
    }

    /// Axis-aligned bounding box `(min, max)` with `dim` coordinates each, m. Axes a shape does
    /// not have (a circle asked for 3) are unbounded; an empty shape has min > max.
    pub fn bounding_box(&self, dim: usize) -> (Vec<f64>, Vec<f64>) {
        let mut lo = vec![f64::NEG_INFINITY; dim];
        let mut hi = vec![f64::INFINITY; dim];
        let mut set = |a: &[f64], b: &[f64]| {
            let n = dim.min(a.len()).min(b.len());
            lo[..n].copy_from_slice(&a[..n]);
            hi[..n].copy_from_slice(&b[..n]);
        };
        match self {
            Shape::Box { min, max } => set(min, max),
            Shape::Polygon { points } => {
                let mut a = [f64::INFINITY; 2];
                let mut b = [f64::NEG_INFINITY; 2];
                for q in points {
                    for i in 0..2 {
                        a[i] = a[i].min(q[i]);
                        b[i] = b[i].max(q[i]);
                    }
                }
                set(&a, &b);
            }
            Shape::Circle { center, radius } => {
                let a: Vec<f64> = center.iter().map(|c| c - radius).collect();
                let b: Vec<f64> = center.iter().map(|c| c + radius).collect();
                set(&a, &b);
            }
            Shape::Sphere { center, radius } => {
                let a: Vec<f64> = center.iter().map(|c| c - radius).collect();
                let b: Vec<f64> = center.iter().map(|c| c + radius).collect();
                set(&a, &b);
            }
            Shape::Cylinder { start, end, radius } => {
                let a: Vec<f64> = (0..3).map(|i| start[i].min(end[i]) - radius).collect();
                let b: Vec<f64> = (0..3).map(|i| start[i].max(end[i]) + radius).collect();
                set(&a, &b);
            }
            Shape::Union { shapes } => {
                lo.fill(f64::INFINITY);
                hi.fill(f64::NEG_INFINITY);
                for s in shapes {
                    let (a, b) = s.bounding_box(dim);
                    for i in 0..dim {
                        lo[i] = lo[i].min(a[i]);
                        hi[i] = hi[i].max(b[i]);
                    }
                }
            }
            Shape::Intersection { shapes } => {
                for s in shapes {
                    let (a, b) = s.bounding_box(dim);
                    for i in 0..dim {
                        lo[i] = lo[i].max(a[i]);
                        hi[i] = hi[i].min(b[i]);
                    }
                }
                if shapes.is_empty() {
                    lo.fill(f64::INFINITY);
                    hi.fill(f64::NEG_INFINITY);
                }
            }
            Shape::Difference { base, .. } => return base.bounding_box(dim),
        }
        (lo, hi)
    }
}

/// Signed area of a polygon (shoelace, relative to the first vertex), m^2.
pub fn polygon_area(points: &[[f64; 2]]) -> f64 {
    let Some(&o) = points.first() else {
        return 0.0;
    };
    let n = points.len();
    (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            (a[0] - o[0]) * (b[1] - o[1]) - (b[0] - o[0]) * (a[1] - o[1])
        })
        .sum::<f64>()
        * 0.5
}

/// Even-odd point-in-polygon test; fewer than 3 points contain nothing.
fn point_in_polygon(points: &[[f64; 2]], x: f64, y: f64) -> bool {
    let n = points.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (pi, pj) = (points[i], points[j]);
        if (pi[1] > y) != (pj[1] > y) {
            let xc = pi[0] + (y - pi[1]) * (pj[0] - pi[0]) / (pj[1] - pi[1]);
            if x < xc {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csg_difference_makes_a_tank() {
        let tank = Shape::Difference {
            base: Box::new(Shape::Box {
                min: vec![-0.1, -0.1],
                max: vec![1.1, 1.0],
            }),
            minus: vec![Shape::Box {
                min: vec![0.0, 0.0],
                max: vec![1.0, 2.0],
            }],
        };
        tank.validate(2).unwrap();
        assert!(tank.contains(&[-0.05, 0.5]));
        assert!(tank.contains(&[0.5, -0.05]));
        assert!(!tank.contains(&[0.5, 0.5]));
        assert!(!tank.contains(&[2.0, 0.5]));
    }

    #[test]
    fn polygon_and_circle() {
        let tri = Shape::Polygon {
            points: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        };
        tri.validate(2).unwrap();
        assert!(tri.contains(&[0.2, 0.2]));
        assert!(!tri.contains(&[0.8, 0.8]));
        let c = Shape::Circle {
            center: [0.0, 0.0],
            radius: 1.0,
        };
        assert!(c.contains(&[0.5, 0.5]));
        assert!(!c.contains(&[0.9, 0.9]));
    }

    #[test]
    fn cylinder_3d() {
        let c = Shape::Cylinder {
            start: [0.0, 0.0, 0.0],
            end: [0.0, 0.0, 2.0],
            radius: 0.5,
        };
        c.validate(3).unwrap();
        assert!(c.contains(&[0.3, 0.0, 1.0]));
        assert!(!c.contains(&[0.3, 0.0, 2.1]));
        assert!(!c.contains(&[0.6, 0.0, 1.0]));
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Shape::Box {
            min: vec![0.0, 0.0],
            max: vec![0.0, 1.0]
        }
        .validate(2)
        .is_err());
        assert!(Shape::Circle {
            center: [0.0, 0.0],
            radius: -1.0
        }
        .validate(2)
        .is_err());
        assert!(Shape::Sphere {
            center: [0.0, 0.0, 0.0],
            radius: 1.0
        }
        .validate(2)
        .is_err());
        assert!(Shape::Box {
            min: vec![0.0, f64::NAN],
            max: vec![1.0, 1.0]
        }
        .validate(2)
        .is_err());
    }

    #[test]
    fn wrong_length_points_are_outside_not_a_panic() {
        let shapes = [
            Shape::Box {
                min: vec![0.0, 0.0],
                max: vec![1.0, 1.0],
            },
            Shape::Polygon {
                points: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
            },
            Shape::Polygon { points: vec![] },
            Shape::Circle {
                center: [0.0, 0.0],
                radius: 1.0,
            },
            Shape::Sphere {
                center: [0.0, 0.0, 0.0],
                radius: 1.0,
            },
            Shape::Cylinder {
                start: [0.0, 0.0, 0.0],
                end: [0.0, 0.0, 0.0],
                radius: 1.0,
            },
            Shape::Intersection { shapes: vec![] },
        ];
        for s in &shapes {
            for p in [&[][..], &[0.1][..], &[0.1, 0.1, 0.1, 0.1][..]] {
                assert!(!s.contains(p), "{s:?} contains {p:?}");
            }
            // Bounding boxes always have the asked-for length.
            for dim in 0..4 {
                let (lo, hi) = s.bounding_box(dim);
                assert_eq!((lo.len(), hi.len()), (dim, dim));
            }
        }
        let (lo, hi) = Shape::Intersection { shapes: vec![] }.bounding_box(2);
        assert!(lo[0] > hi[0], "an empty intersection has an empty box");
    }

    #[test]
    fn degenerate_polygons_are_errors_and_good_ones_are_not() {
        let poly = |p: &[[f64; 2]]| Shape::Polygon { points: p.to_vec() };
        // Collinear (exactly and with round-off), repeated, self-cancelling bow tie.
        for bad in [
            poly(&[[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]]),
            poly(&[[0.1, 0.2], [0.3, 0.6], [0.7, 1.4]]),
            poly(&[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]),
            poly(&[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]),
            poly(&[[0.0, 0.0], [1.0, 0.0]]),
        ] {
            let e = bad.validate(2).unwrap_err();
            assert_eq!(e.path, ".points", "{e}");
        }
        let e = poly(&[[0.0, 0.0], [1.0, 0.0], [f64::NAN, 1.0]])
            .validate(2)
            .unwrap_err();
        assert_eq!(e.path, ".points[2]");
        // A small triangle far from the origin keeps its area (shoelace about the first vertex).
        let far = poly(&[[1e6, 1e6], [1e6 + 1e-3, 1e6], [1e6, 1e6 + 1e-3]]);
        far.validate(2).unwrap();
        assert!(
            (polygon_area(&[[1e6, 1e6], [1e6 + 1e-3, 1e6], [1e6, 1e6 + 1e-3]]) - 5e-7).abs()
                < 1e-12
        );
    }

    #[test]
    fn polygon_with_many_points_is_a_fine_circle() {
        // 1e5 vertices on the unit circle: the even-odd test agrees with the disc.
        let n = 100_000;
        let points: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                [a.cos(), a.sin()]
            })
            .collect();
        let area = polygon_area(&points);
        assert!((area - std::f64::consts::PI).abs() < 1e-8, "{area}");
        let p = Shape::Polygon { points };
        p.validate(2).unwrap();
        for (x, y, inside) in [
            (0.0, 0.0, true),
            (0.7, 0.7, true),
            (0.71, 0.71, false),
            (-0.999, 0.0, true),
            (1.001, 0.0, false),
        ] {
            assert_eq!(p.contains(&[x, y]), inside, "({x}, {y})");
        }
    }

    #[test]
    fn nested_shape_errors_carry_their_path() {
        let s = Shape::Difference {
            base: Box::new(Shape::Box {
                min: vec![0.0, 0.0],
                max: vec![1.0, 1.0],
            }),
            minus: vec![Shape::Union {
                shapes: vec![
                    Shape::Circle {
                        center: [0.0, 0.0],
                        radius: 0.1,
                    },
                    Shape::Circle {
                        center: [0.0, f64::INFINITY],
                        radius: 0.1,
                    },
                ],
            }],
        };
        let e = s.validate(2).unwrap_err();
        assert_eq!(e.path, ".minus[0].shapes[1].center");
        assert!(
            e.to_string()
                .starts_with("minus[0].shapes[1].center: expected finite"),
            "{e}"
        );
    }
}
