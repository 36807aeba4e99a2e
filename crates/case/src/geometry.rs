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

/// A geometry error: which part of the shape is wrong and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeError(pub String);

impl Shape {
    /// Checks coordinates count against `dim`, positive sizes and finite values.
    pub fn validate(&self, dim: usize) -> Result<(), ShapeError> {
        let finite = |v: &[f64], what: &str| -> Result<(), ShapeError> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(ShapeError(format!("{what}: expected finite coordinates, found {v:?}")))
            }
        };
        match self {
            Shape::Box { min, max } => {
                if min.len() != dim || max.len() != dim {
                    return Err(ShapeError(format!(
                        "box: expected {dim} coordinates in min and max, found {} and {}",
                        min.len(),
                        max.len()
                    )));
                }
                finite(min, "box.min")?;
                finite(max, "box.max")?;
                if min.iter().zip(max).any(|(a, b)| b <= a) {
                    return Err(ShapeError(format!(
                        "box: expected max > min on every axis, found min = {min:?}, max = {max:?}"
                    )));
                }
            }
            Shape::Polygon { points } => {
                if dim != 2 {
                    return Err(ShapeError("polygon: only in 2D decks (dimension = 2)".into()));
                }
                if points.len() < 3 {
                    return Err(ShapeError(format!(
                        "polygon: expected at least 3 points, found {}",
                        points.len()
                    )));
                }
                for p in points {
                    finite(p, "polygon.points")?;
                }
                if polygon_area(points).abs() <= 0.0 {
                    return Err(ShapeError("polygon: degenerate (zero area)".into()));
                }
            }
            Shape::Circle { center, radius } => {
                if dim != 2 {
                    return Err(ShapeError("circle: only in 2D decks (use sphere or cylinder in 3D)".into()));
                }
                finite(center, "circle.center")?;
                positive(*radius, "circle.radius")?;
            }
            Shape::Sphere { center, radius } => {
                if dim != 3 {
                    return Err(ShapeError("sphere: only in 3D decks (use circle in 2D)".into()));
                }
                finite(center, "sphere.center")?;
                positive(*radius, "sphere.radius")?;
            }
            Shape::Cylinder { start, end, radius } => {
                if dim != 3 {
                    return Err(ShapeError("cylinder: only in 3D decks (use circle in 2D)".into()));
                }
                finite(start, "cylinder.start")?;
                finite(end, "cylinder.end")?;
                positive(*radius, "cylinder.radius")?;
                let len2: f64 = start.iter().zip(end).map(|(a, b)| (b - a) * (b - a)).sum();
                if len2 <= 0.0 {
                    return Err(ShapeError("cylinder: start and end coincide".into()));
                }
            }
            Shape::Union { shapes } | Shape::Intersection { shapes } => {
                if shapes.is_empty() {
                    return Err(ShapeError("union/intersection: expected at least one shape".into()));
                }
                for s in shapes {
                    s.validate(dim)?;
                }
            }
            Shape::Difference { base, minus } => {
                base.validate(dim)?;
                for s in minus {
                    s.validate(dim)?;
                }
            }
        }
        Ok(())
    }

    /// Whether point `p` (2 or 3 coordinates, m) lies inside the shape.
    pub fn contains(&self, p: &[f64]) -> bool {
        match self {
            Shape::Box { min, max } => p
                .iter()
                .zip(min.iter().zip(max))
                .all(|(x, (a, b))| *x >= *a && *x <= *b),
            Shape::Polygon { points } => point_in_polygon(points, p[0], p[1]),
            Shape::Circle { center, radius } => {
                let (dx, dy) = (p[0] - center[0], p[1] - center[1]);
                dx * dx + dy * dy <= radius * radius
            }
            Shape::Sphere { center, radius } => {
                let d2: f64 = (0..3).map(|i| (p[i] - center[i]).powi(2)).sum();
                d2 <= radius * radius
            }
            Shape::Cylinder { start, end, radius } => {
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
            Shape::Intersection { shapes } => shapes.iter().all(|s| s.contains(p)),
            Shape::Difference { base, minus } => {
                base.contains(p) && !minus.iter().any(|s| s.contains(p))
            }
        }
    }

    /// Axis-aligned bounding box `(min, max)` with `dim` coordinates each.
    pub fn bounding_box(&self, dim: usize) -> (Vec<f64>, Vec<f64>) {
        match self {
            Shape::Box { min, max } => (min.clone(), max.clone()),
            Shape::Polygon { points } => {
                let mut lo = vec![f64::INFINITY; 2];
                let mut hi = vec![f64::NEG_INFINITY; 2];
                for q in points {
                    for i in 0..2 {
                        lo[i] = lo[i].min(q[i]);
                        hi[i] = hi[i].max(q[i]);
                    }
                }
                (lo, hi)
            }
            Shape::Circle { center, radius } => (
                center.iter().map(|c| c - radius).collect(),
                center.iter().map(|c| c + radius).collect(),
            ),
            Shape::Sphere { center, radius } => (
                center.iter().map(|c| c - radius).collect(),
                center.iter().map(|c| c + radius).collect(),
            ),
            Shape::Cylinder { start, end, radius } => (
                (0..3).map(|i| start[i].min(end[i]) - radius).collect(),
                (0..3).map(|i| start[i].max(end[i]) + radius).collect(),
            ),
            Shape::Union { shapes } => {
                let mut lo = vec![f64::INFINITY; dim];
                let mut hi = vec![f64::NEG_INFINITY; dim];
                for s in shapes {
                    let (a, b) = s.bounding_box(dim);
                    for i in 0..dim {
                        lo[i] = lo[i].min(a[i]);
                        hi[i] = hi[i].max(b[i]);
                    }
                }
                (lo, hi)
            }
            Shape::Intersection { shapes } => {
                let mut lo = vec![f64::NEG_INFINITY; dim];
                let mut hi = vec![f64::INFINITY; dim];
                for s in shapes {
                    let (a, b) = s.bounding_box(dim);
                    for i in 0..dim {
                        lo[i] = lo[i].max(a[i]);
                        hi[i] = hi[i].min(b[i]);
                    }
                }
                (lo, hi)
            }
            Shape::Difference { base, .. } => base.bounding_box(dim),
        }
    }
}

fn positive(v: f64, what: &str) -> Result<(), ShapeError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ShapeError(format!("{what}: expected a positive length in m, found {v}")))
    }
}

/// Signed area of a polygon (shoelace), m^2.
pub fn polygon_area(points: &[[f64; 2]]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// Even-odd point-in-polygon test.
fn point_in_polygon(points: &[[f64; 2]], x: f64, y: f64) -> bool {
    let n = points.len();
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
}
