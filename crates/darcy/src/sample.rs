//! Sampling of nodal fields onto regular grids (fill-time maps, SPH-vs-Darcy comparisons).

use crate::{DarcyError, ElementKind, Mesh};

/// Samples the nodal field `values` at the points `origin + (i dx, j dy)`, `i < nx`, `j < ny`
/// (row-major: index `j * nx + i`), by linear interpolation on the element containing each
/// point; NaN outside the mesh (or where a containing element has a NaN node value, e.g. an
/// unfilled node's fill time).
///
/// Surface meshes are sampled in their projection onto the x-y plane (quads as two linear
/// triangles); tetrahedral meshes in the plane z = `origin[2]`. `spacing = [dx, dy]` in m.
pub fn sample_on_grid(
    mesh: &Mesh,
    values: &[f64],
    origin: [f64; 3],
    spacing: [f64; 2],
    nx: usize,
    ny: usize,
) -> Result<Vec<f64>, DarcyError> {
    if values.len() != mesh.nodes.len() {
        return Err(DarcyError::FieldLength {
            field: "values".into(),
            expected: mesh.nodes.len(),
            found: values.len(),
        });
    }
    if !(spacing[0] > 0.0 && spacing[1] > 0.0) {
        return Err(DarcyError::Parameter {
            name: "spacing".into(),
            expected: "both > 0 m".into(),
            value: spacing[0].min(spacing[1]),
        });
    }
    let mut out = vec![f64::NAN; nx * ny];
    if nx == 0 || ny == 0 {
        return Ok(out);
    }
    let z0 = origin[2];
    // Bin every (sub-)simplex by its x-y bounding box onto the grid's cells.
    for (e, el) in mesh.elements.iter().enumerate() {
        let c = el.nodes();
        if c.iter().any(|&a| a >= mesh.nodes.len()) {
            return Err(DarcyError::NodeIndex {
                element: e,
                node: *c.iter().max().unwrap_or(&0),
                node_count: mesh.nodes.len(),
            });
        }
        let simplices: Vec<[usize; 4]> = match el.kind {
            ElementKind::Tri3 => vec![[c[0], c[1], c[2], usize::MAX]],
            ElementKind::Quad4 => vec![
                [c[0], c[1], c[2], usize::MAX],
                [c[0], c[2], c[3], usize::MAX],
            ],
            ElementKind::Tet4 => vec![[c[0], c[1], c[2], c[3]]],
        };
        for s in simplices {
            let count = if s[3] == usize::MAX { 3 } else { 4 };
            let pts: Vec<[f64; 3]> = s[..count].iter().map(|&a| mesh.nodes[a]).collect();
            if count == 4 {
                let zmin = pts.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
                let zmax = pts.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
                if z0 < zmin || z0 > zmax {
                    continue;
                }
            }
            let (xmin, xmax) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p[0]), b.max(p[0]))
                });
            let (ymin, ymax) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p[1]), b.max(p[1]))
                });
            let i0 = ((xmin - origin[0]) / spacing[0]).ceil().max(0.0) as usize;
            let j0 = ((ymin - origin[1]) / spacing[1]).ceil().max(0.0) as usize;
            let i1 = ((xmax - origin[0]) / spacing[0]).floor();
            let j1 = ((ymax - origin[1]) / spacing[1]).floor();
            if i1 < 0.0 || j1 < 0.0 {
                continue;
            }
            let i1 = (i1 as usize).min(nx - 1);
            let j1 = (j1 as usize).min(ny - 1);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let x = [
                        origin[0] + i as f64 * spacing[0],
                        origin[1] + j as f64 * spacing[1],
                        z0,
                    ];
                    if let Some(w) = barycentric(&pts, &x) {
                        let v: f64 = s[..count]
                            .iter()
                            .zip(&w)
                            .map(|(&a, wk)| wk * values[a])
                            .sum();
                        let k = j * nx + i;
                        if out[k].is_nan() {
                            out[k] = v;
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Barycentric coordinates of `x` in the triangle (x-y projection) or tetrahedron `p`, if inside
/// (with a relative tolerance of 1e-10).
fn barycentric(p: &[[f64; 3]], x: &[f64; 3]) -> Option<Vec<f64>> {
    let eps = 1e-10;
    if p.len() == 3 {
        let d =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if d == 0.0 {
            return None;
        }
        let l1 =
            ((x[0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (x[1] - p[0][1])) / d;
        let l2 =
            ((p[1][0] - p[0][0]) * (x[1] - p[0][1]) - (x[0] - p[0][0]) * (p[1][1] - p[0][1])) / d;
        let l0 = 1.0 - l1 - l2;
        (l0 >= -eps && l1 >= -eps && l2 >= -eps).then(|| vec![l0, l1, l2])
    } else {
        let s = crate::mesh::sub;
        let (a, b, c) = (s(&p[1], &p[0]), s(&p[2], &p[0]), s(&p[3], &p[0]));
        let r = s(x, &p[0]);
        let det = crate::mesh::dot(&a, &crate::mesh::cross(&b, &c));
        if det == 0.0 {
            return None;
        }
        let l1 = crate::mesh::dot(&r, &crate::mesh::cross(&b, &c)) / det;
        let l2 = crate::mesh::dot(&a, &crate::mesh::cross(&r, &c)) / det;
        let l3 = crate::mesh::dot(&a, &crate::mesh::cross(&b, &r)) / det;
        let l0 = 1.0 - l1 - l2 - l3;
        (l0 >= -eps && l1 >= -eps && l2 >= -eps && l3 >= -eps).then(|| vec![l0, l1, l2, l3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesher::rectangle;

    #[test]
    fn linear_field_is_reproduced_and_nan_outside() {
        let m = rectangle(1.0, 1.0, 5, 5, ElementKind::Quad4, 1.0).unwrap();
        let v: Vec<f64> = m.nodes.iter().map(|x| 2.0 * x[0] + 3.0 * x[1]).collect();
        let g = sample_on_grid(&m, &v, [-0.25, 0.05, 0.0], [0.1, 0.1], 15, 10).unwrap();
        for j in 0..10 {
            for i in 0..15 {
                let (x, y) = (-0.25 + 0.1 * i as f64, 0.05 + 0.1 * j as f64);
                let s = g[j * 15 + i];
                if (0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y) {
                    assert!((s - (2.0 * x + 3.0 * y)).abs() < 1e-12, "{x} {y} {s}");
                } else {
                    assert!(s.is_nan());
                }
            }
        }
        assert!(sample_on_grid(&m, &v[1..], [0.0; 3], [0.1, 0.1], 2, 2).is_err());
    }
}
