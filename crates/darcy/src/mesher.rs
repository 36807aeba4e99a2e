//! Built-in meshers for simple decks: structured rectangles, radial-structured discs with a
//! central hole, unstructured polygons with holes (constrained Delaunay + refinement, `spade`)
//! and structured tetrahedral boxes. Every mesher names its boundary node sets.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use spade::{ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation};

use crate::{DarcyError, Element, ElementKind, Mesh};

/// Structured rectangle `[0, lx] x [0, ly]` (m) in the z = 0 plane, `nx x ny` cells, each a
/// quad or split into two triangles (alternating diagonals would bias nothing in 1D; we use the
/// same diagonal). Node sets: `left`, `right`, `bottom`, `top`, `all`; element set `all`.
pub fn rectangle(
    lx: f64,
    ly: f64,
    nx: usize,
    ny: usize,
    kind: ElementKind,
    thickness: f64,
) -> Result<Mesh, DarcyError> {
    if !(lx > 0.0 && ly > 0.0) {
        return Err(DarcyError::Mesher(format!(
            "rectangle sides must be > 0 m, found {lx} x {ly}"
        )));
    }
    if nx == 0 || ny == 0 {
        return Err(DarcyError::Mesher(format!(
            "rectangle needs nx, ny >= 1, found {nx} x {ny}"
        )));
    }
    if kind == ElementKind::Tet4 {
        return Err(DarcyError::Mesher(
            "rectangle builds tri3 or quad4 elements, found tet4 (use box_tets)".into(),
        ));
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let mut nodes = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            nodes.push([lx * i as f64 / nx as f64, ly * j as f64 / ny as f64, 0.0]);
        }
    }
    let mut elements = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if kind == ElementKind::Quad4 {
                elements.push(Element::quad4(a, b, c, d));
            } else {
                elements.push(Element::tri3(a, b, c));
                elements.push(Element::tri3(a, c, d));
            }
        }
    }
    let ne = elements.len();
    let mut mesh = Mesh::new(nodes, elements, vec![thickness; ne]);
    mesh.node_sets
        .insert("left".into(), (0..=ny).map(|j| id(0, j)).collect());
    mesh.node_sets
        .insert("right".into(), (0..=ny).map(|j| id(nx, j)).collect());
    mesh.node_sets
        .insert("bottom".into(), (0..=nx).map(|i| id(i, 0)).collect());
    mesh.node_sets
        .insert("top".into(), (0..=nx).map(|i| id(i, ny)).collect());
    mesh.node_sets
        .insert("all".into(), (0..mesh.nodes.len()).collect());
    mesh.element_sets.insert("all".into(), (0..ne).collect());
    mesh.validate()?;
    Ok(mesh)
}

/// Disc (annulus) `r0 <= r <= r1` (m) centred at the origin in the z = 0 plane,
/// radial-structured: `n_radial` rings of cells, `n_theta` sectors; ring widths grow
/// geometrically by `grading` (1 = uniform, > 1 = finer near the hole). Cells are quads or two
/// triangles. Node sets `inner`, `outer`, `all`.
pub fn disc_with_hole(
    r0: f64,
    r1: f64,
    n_radial: usize,
    n_theta: usize,
    grading: f64,
    kind: ElementKind,
    thickness: f64,
) -> Result<Mesh, DarcyError> {
    if !(r0 > 0.0 && r1 > r0) {
        return Err(DarcyError::Mesher(format!(
            "disc needs 0 < r0 < r1, found r0 = {r0} m, r1 = {r1} m"
        )));
    }
    if n_radial == 0 || n_theta < 3 {
        return Err(DarcyError::Mesher(format!(
            "disc needs n_radial >= 1 and n_theta >= 3, found {n_radial}, {n_theta}"
        )));
    }
    if !(grading > 0.0 && grading.is_finite()) {
        return Err(DarcyError::Mesher(format!(
            "disc grading must be > 0, found {grading}"
        )));
    }
    if kind == ElementKind::Tet4 {
        return Err(DarcyError::Mesher(
            "disc builds tri3 or quad4 elements, found tet4".into(),
        ));
    }
    // Ring radii: widths w_k = w0 g^k.
    let mut radii = vec![r0];
    let total: f64 = (0..n_radial).map(|k| grading.powi(k as i32)).sum();
    let mut r = r0;
    for k in 0..n_radial {
        r += (r1 - r0) * grading.powi(k as i32) / total;
        radii.push(r);
    }
    radii[n_radial] = r1;
    let id = |i: usize, j: usize| i * n_theta + (j % n_theta);
    let mut nodes = Vec::new();
    for &ri in &radii {
        for j in 0..n_theta {
            let th = 2.0 * PI * j as f64 / n_theta as f64;
            nodes.push([ri * th.cos(), ri * th.sin(), 0.0]);
        }
    }
    let mut elements = Vec::new();
    for i in 0..n_radial {
        for j in 0..n_theta {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if kind == ElementKind::Quad4 {
                elements.push(Element::quad4(a, b, c, d));
            } else {
                elements.push(Element::tri3(a, b, c));
                elements.push(Element::tri3(a, c, d));
            }
        }
    }
    let ne = elements.len();
    let mut mesh = Mesh::new(nodes, elements, vec![thickness; ne]);
    mesh.node_sets
        .insert("inner".into(), (0..n_theta).map(|j| id(0, j)).collect());
    mesh.node_sets.insert(
        "outer".into(),
        (0..n_theta).map(|j| id(n_radial, j)).collect(),
    );
    mesh.node_sets
        .insert("all".into(), (0..mesh.nodes.len()).collect());
    mesh.element_sets.insert("all".into(), (0..ne).collect());
    mesh.validate()?;
    Ok(mesh)
}

/// Unstructured triangle mesh of a polygon with polygonal holes (z = 0), by constrained Delaunay
/// triangulation and Ruppert refinement to triangles of area <= `max_area` (m^2, angles >= 25
/// degrees away from acute input corners). `outer` is counter-clockwise or clockwise, holes
/// likewise; holes must lie inside `outer` and not touch it.
///
/// Node sets: `edge{k}` for the k-th outer edge (from vertex k to k+1), `outer` (whole outer
/// boundary), `hole{h}` per hole, `all`; element set `all`.
pub fn polygon_with_holes(
    outer: &[[f64; 2]],
    holes: &[Vec<[f64; 2]>],
    max_area: f64,
    thickness: f64,
) -> Result<Mesh, DarcyError> {
    if outer.len() < 3 {
        return Err(DarcyError::Mesher(format!(
            "polygon needs >= 3 vertices, found {}",
            outer.len()
        )));
    }
    if !(max_area > 0.0) {
        return Err(DarcyError::Mesher(format!(
            "max_area must be > 0 m^2, found {max_area}"
        )));
    }
    let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::new();
    let mut add_loop = |pts: &[[f64; 2]], what: &str| -> Result<(), DarcyError> {
        if pts.len() < 3 {
            return Err(DarcyError::Mesher(format!(
                "{what} needs >= 3 vertices, found {}",
                pts.len()
            )));
        }
        let handles: Vec<_> = pts
            .iter()
            .map(|p| {
                cdt.insert(Point2::new(p[0], p[1]))
                    .map_err(|e| DarcyError::Mesher(format!("{what}: vertex {p:?}: {e:?}")))
            })
            .collect::<Result<_, _>>()?;
        for k in 0..handles.len() {
            let (a, b) = (handles[k], handles[(k + 1) % handles.len()]);
            if a == b {
                return Err(DarcyError::Mesher(format!("{what}: repeated vertex {k}")));
            }
            if cdt.can_add_constraint(a, b) {
                cdt.add_constraint(a, b);
            } else {
                return Err(DarcyError::Mesher(format!(
                    "{what}: edge {k} intersects another boundary edge"
                )));
            }
        }
        Ok(())
    };
    add_loop(outer, "outer polygon")?;
    for (h, hole) in holes.iter().enumerate() {
        add_loop(hole, &format!("hole {h}"))?;
    }
    let params = RefinementParameters::<f64>::new()
        .exclude_outer_faces(true)
        .with_max_allowed_area(max_area)
        .with_angle_limit(spade::AngleLimit::from_deg(25.0))
        .with_max_additional_vertices(50_000_000);
    let result = cdt.refine(params);
    if !result.refinement_complete {
        return Err(DarcyError::Mesher(
            "Delaunay refinement did not complete (vertex budget exhausted)".into(),
        ));
    }
    let excluded: std::collections::HashSet<_> = result.excluded_faces.iter().copied().collect();
    let mut index = BTreeMap::new();
    let mut nodes = Vec::new();
    let mut elements = Vec::new();
    for face in cdt.inner_faces() {
        if excluded.contains(&face.fix()) {
            continue;
        }
        let vs = face.vertices();
        let mut ids = [0usize; 3];
        for (k, v) in vs.iter().enumerate() {
            let fix = v.fix();
            ids[k] = *index.entry(fix).or_insert_with(|| {
                let p = v.position();
                nodes.push([p.x, p.y, 0.0]);
                nodes.len() - 1
            });
        }
        // spade faces are counter-clockwise.
        elements.push(Element::tri3(ids[0], ids[1], ids[2]));
    }
    if elements.is_empty() {
        return Err(DarcyError::Mesher(
            "polygon produced no triangles (degenerate outline?)".into(),
        ));
    }
    let ne = elements.len();
    let mut mesh = Mesh::new(nodes, elements, vec![thickness; ne]);
    // Boundary node sets by geometry: nodes on each constraint segment.
    let scale = outer
        .iter()
        .fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs()))
        .max(1e-300);
    let on_segment = |x: &[f64; 3], a: &[f64; 2], b: &[f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let s = ((x[0] - a[0]) * dx + (x[1] - a[1]) * dy) / l2;
        let (px, py) = (a[0] + s * dx - x[0], a[1] + s * dy - x[1]);
        (-1e-9..=1.0 + 1e-9).contains(&s) && (px * px + py * py).sqrt() <= 1e-9 * scale
    };
    let mut all_outer = Vec::new();
    for k in 0..outer.len() {
        let (a, b) = (&outer[k], &outer[(k + 1) % outer.len()]);
        let set: Vec<usize> = (0..mesh.nodes.len())
            .filter(|&i| on_segment(&mesh.nodes[i], a, b))
            .collect();
        all_outer.extend_from_slice(&set);
        mesh.node_sets.insert(format!("edge{k}"), set);
    }
    all_outer.sort_unstable();
    all_outer.dedup();
    mesh.node_sets.insert("outer".into(), all_outer);
    for (h, hole) in holes.iter().enumerate() {
        let mut set = Vec::new();
        for k in 0..hole.len() {
            let (a, b) = (&hole[k], &hole[(k + 1) % hole.len()]);
            set.extend((0..mesh.nodes.len()).filter(|&i| on_segment(&mesh.nodes[i], a, b)));
        }
        set.sort_unstable();
        set.dedup();
        mesh.node_sets.insert(format!("hole{h}"), set);
    }
    mesh.node_sets
        .insert("all".into(), (0..mesh.nodes.len()).collect());
    mesh.element_sets.insert("all".into(), (0..ne).collect());
    mesh.validate()?;
    Ok(mesh)
}

/// Regular polygon approximating a circle of radius `r` centred at `c` with `n` vertices
/// (counter-clockwise), for use as an outline or a hole.
pub fn circle(c: [f64; 2], r: f64, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let th = 2.0 * PI * k as f64 / n as f64;
            [c[0] + r * th.cos(), c[1] + r * th.sin()]
        })
        .collect()
}

/// Structured tetrahedral box `[0, lx] x [0, ly] x [0, lz]` (m): `nx x ny x nz` hexahedra, each
/// split into 6 tetrahedra around its main diagonal (conforming Kuhn split). Node sets `left`
/// (x = 0), `right` (x = lx), `front` (y = 0), `back`, `bottom` (z = 0), `top`, `all`.
pub fn box_tets(l: [f64; 3], n: [usize; 3]) -> Result<Mesh, DarcyError> {
    if !(l.iter().all(|&v| v > 0.0)) || n.contains(&0) {
        return Err(DarcyError::Mesher(format!(
            "box needs sides > 0 m and >= 1 cell per side, found {l:?}, {n:?}"
        )));
    }
    let [nx, ny, nz] = n;
    let id = |i: usize, j: usize, k: usize| (k * (ny + 1) + j) * (nx + 1) + i;
    let mut nodes = Vec::new();
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                nodes.push([
                    l[0] * i as f64 / nx as f64,
                    l[1] * j as f64 / ny as f64,
                    l[2] * k as f64 / nz as f64,
                ]);
            }
        }
    }
    // Kuhn triangulation: paths from corner 0 to corner 7 through the cube's vertices.
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut elements = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for p in perms {
                    let mut c = [i, j, k];
                    let mut v = vec![id(c[0], c[1], c[2])];
                    for axis in p {
                        c[axis] += 1;
                        v.push(id(c[0], c[1], c[2]));
                    }
                    let mut el = Element::tet4(v[0], v[1], v[2], v[3]);
                    // Orient positively.
                    let x: Vec<[f64; 3]> = v.iter().map(|&a| nodes[a]).collect();
                    let s = crate::mesh::sub;
                    let det = crate::mesh::dot(
                        &s(&x[1], &x[0]),
                        &crate::mesh::cross(&s(&x[2], &x[0]), &s(&x[3], &x[0])),
                    );
                    if det < 0.0 {
                        el.connectivity.swap(1, 2);
                    }
                    elements.push(el);
                }
            }
        }
    }
    let ne = elements.len();
    let mut mesh = Mesh::new(nodes, elements, vec![1.0; ne]);
    let pick = |f: &dyn Fn(usize, usize, usize) -> bool| {
        let mut v = Vec::new();
        for k in 0..=nz {
            for j in 0..=ny {
                for i in 0..=nx {
                    if f(i, j, k) {
                        v.push(id(i, j, k));
                    }
                }
            }
        }
        v
    };
    mesh.node_sets
        .insert("left".into(), pick(&|i, _, _| i == 0));
    mesh.node_sets
        .insert("right".into(), pick(&|i, _, _| i == nx));
    mesh.node_sets
        .insert("front".into(), pick(&|_, j, _| j == 0));
    mesh.node_sets
        .insert("back".into(), pick(&|_, j, _| j == ny));
    mesh.node_sets
        .insert("bottom".into(), pick(&|_, _, k| k == 0));
    mesh.node_sets
        .insert("top".into(), pick(&|_, _, k| k == nz));
    mesh.node_sets
        .insert("all".into(), (0..mesh.nodes.len()).collect());
    mesh.element_sets.insert("all".into(), (0..ne).collect());
    mesh.validate()?;
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangle_area_and_sets() {
        let m = rectangle(2.0, 1.0, 4, 2, ElementKind::Tri3, 0.01).unwrap();
        let area: f64 = (0..m.element_count())
            .map(|e| m.element_geometry(e).unwrap().measure)
            .sum();
        assert!((area - 2.0).abs() < 1e-12);
        assert_eq!(m.node_set("left").unwrap().len(), 3);
        assert!(m.node_set("nope").is_err());
    }

    #[test]
    fn disc_area() {
        let m = disc_with_hole(0.1, 1.0, 10, 64, 1.1, ElementKind::Quad4, 1.0).unwrap();
        let area: f64 = (0..m.element_count())
            .map(|e| m.element_geometry(e).unwrap().measure)
            .sum();
        let poly = 0.5 * 64.0 * (2.0 * PI / 64.0).sin() * (1.0 - 0.01);
        assert!((area - poly).abs() < 1e-12 * poly);
    }

    #[test]
    fn polygon_with_hole_area() {
        let outer = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let hole = vec![[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]];
        let m = polygon_with_holes(&outer, &[hole], 0.002, 1.0).unwrap();
        let area: f64 = (0..m.element_count())
            .map(|e| m.element_geometry(e).unwrap().measure)
            .sum();
        assert!((area - 0.96).abs() < 1e-12, "{area}");
        let max = (0..m.element_count())
            .map(|e| m.element_geometry(e).unwrap().measure)
            .fold(0.0, f64::max);
        assert!(
            max <= 0.002 * (1.0 + 1e-9),
            "max {max} n {}",
            m.element_count()
        );
        assert!(m.node_set("hole0").unwrap().len() >= 4);
        assert!(m.node_set("edge3").unwrap().len() >= 2);
    }

    #[test]
    fn box_volume() {
        let m = box_tets([1.0, 0.5, 0.25], [4, 2, 1]).unwrap();
        let vol: f64 = (0..m.element_count())
            .map(|e| m.element_geometry(e).unwrap().measure)
            .sum();
        assert!((vol - 0.125).abs() < 1e-14);
    }
}
