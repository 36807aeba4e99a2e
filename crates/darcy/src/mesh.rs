//! Finite-element meshes of the preform: 2D triangles / quadrilaterals (flat or shells of given
//! thickness lying in 3D, "2.5D") and 3D tetrahedra, with named node and element sets.

use std::collections::BTreeMap;

use crate::DarcyError;

/// The kinds of linear elements the CV/FE solver knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ElementKind {
    /// 3-node linear triangle (surface / shell element).
    Tri3,
    /// 4-node bilinear quadrilateral (surface / shell element).
    Quad4,
    /// 4-node linear tetrahedron (volume element).
    Tet4,
}

impl ElementKind {
    /// Number of nodes of the element.
    pub fn node_count(self) -> usize {
        match self {
            ElementKind::Tri3 => 3,
            ElementKind::Quad4 | ElementKind::Tet4 => 4,
        }
    }

    /// Topological dimension (2 for shells, 3 for volumes).
    pub fn dimension(self) -> usize {
        match self {
            ElementKind::Tri3 | ElementKind::Quad4 => 2,
            ElementKind::Tet4 => 3,
        }
    }

    /// Short name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            ElementKind::Tri3 => "tri3",
            ElementKind::Quad4 => "quad4",
            ElementKind::Tet4 => "tet4",
        }
    }
}

/// One element: its kind and its node indices (counter-clockwise for surface elements when seen
/// from the side of the normal; positive volume for tetrahedra).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Element {
    pub kind: ElementKind,
    /// Node indices; only the first `kind.node_count()` are used (the rest are 0).
    pub connectivity: [usize; 4],
}

impl Element {
    /// A triangle on nodes `a, b, c`.
    pub fn tri3(a: usize, b: usize, c: usize) -> Element {
        Element {
            kind: ElementKind::Tri3,
            connectivity: [a, b, c, 0],
        }
    }
    /// A quadrilateral on nodes `a, b, c, d` (in order around the element).
    pub fn quad4(a: usize, b: usize, c: usize, d: usize) -> Element {
        Element {
            kind: ElementKind::Quad4,
            connectivity: [a, b, c, d],
        }
    }
    /// A tetrahedron on nodes `a, b, c, d` (positive volume: (b-a)x(c-a).(d-a) > 0).
    pub fn tet4(a: usize, b: usize, c: usize, d: usize) -> Element {
        Element {
            kind: ElementKind::Tet4,
            connectivity: [a, b, c, d],
        }
    }
    /// The element's node indices.
    pub fn nodes(&self) -> &[usize] {
        &self.connectivity[..self.kind.node_count()]
    }
}

/// A mesh of the mould cavity / preform.
///
/// Node coordinates are in metres. `thickness` (m, one per element) is the cavity thickness of
/// surface elements (shells); it is ignored for tetrahedra (use 1.0 there).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub nodes: Vec<[f64; 3]>,
    pub elements: Vec<Element>,
    /// Cavity thickness per element, m (surface elements only).
    pub thickness: Vec<f64>,
    /// Named node sets (inlets, vents, boundaries), node indices.
    pub node_sets: BTreeMap<String, Vec<usize>>,
    /// Named element sets (preform zones, race-tracking channels), element indices.
    pub element_sets: BTreeMap<String, Vec<usize>>,
}

/// Local geometry of one element needed by the CV/FE method.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ElementGeometry {
    /// Area (surface elements, m^2) or volume (tets, m^3).
    pub measure: f64,
    /// `int N_a dOmega` per node (same unit as `measure`): the lumped control-volume share.
    pub lumped: [f64; 4],
}

impl Mesh {
    /// An empty mesh.
    pub fn new(nodes: Vec<[f64; 3]>, elements: Vec<Element>, thickness: Vec<f64>) -> Mesh {
        Mesh {
            nodes,
            elements,
            thickness,
            node_sets: BTreeMap::new(),
            element_sets: BTreeMap::new(),
        }
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.elements.len()
    }

    /// Node set by name, with an error listing the available names.
    pub fn node_set(&self, name: &str) -> Result<&[usize], DarcyError> {
        self.node_sets
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| DarcyError::UnknownSet {
                what: "node",
                name: name.into(),
                available: self
                    .node_sets
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Element set by name, with an error listing the available names.
    pub fn element_set(&self, name: &str) -> Result<&[usize], DarcyError> {
        self.element_sets
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| DarcyError::UnknownSet {
                what: "element",
                name: name.into(),
                available: self
                    .element_sets
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Area (surface elements, m^2) or volume (tetrahedra, m^3) of element `e`.
    pub fn element_measure(&self, e: usize) -> Result<f64, DarcyError> {
        if e >= self.elements.len() {
            return Err(DarcyError::ElementOutOfRange {
                owner: "Mesh::element_measure".into(),
                element: e,
                element_count: self.elements.len(),
            });
        }
        Ok(self.element_geometry(e)?.measure)
    }

    /// Total area (surface meshes, m^2) or volume (tetrahedra, m^3).
    pub fn total_measure(&self) -> Result<f64, DarcyError> {
        (0..self.elements.len())
            .map(|e| self.element_measure(e))
            .sum()
    }

    /// Checks connectivity, thickness, sets and element shapes (degenerate / inverted elements).
    pub fn validate(&self) -> Result<(), DarcyError> {
        let n = self.nodes.len();
        if self.thickness.len() != self.elements.len() {
            return Err(DarcyError::FieldLength {
                field: "mesh.thickness".into(),
                expected: self.elements.len(),
                found: self.thickness.len(),
            });
        }
        for (e, el) in self.elements.iter().enumerate() {
            for &a in el.nodes() {
                if a >= n {
                    return Err(DarcyError::NodeIndex {
                        element: e,
                        node: a,
                        node_count: n,
                    });
                }
            }
            if el.kind.dimension() == 2
                && !(self.thickness[e] > 0.0 && self.thickness[e].is_finite())
            {
                return Err(DarcyError::Thickness {
                    element: e,
                    value: self.thickness[e],
                });
            }
            self.element_geometry(e)?;
        }
        for (name, set) in &self.node_sets {
            if let Some(&a) = set.iter().find(|&&a| a >= n) {
                return Err(DarcyError::NodeOutOfRange {
                    owner: format!("node set `{name}`"),
                    node: a,
                    node_count: n,
                });
            }
        }
        for (name, set) in &self.element_sets {
            if let Some(&e) = set.iter().find(|&&e| e >= self.elements.len()) {
                return Err(DarcyError::ElementOutOfRange {
                    owner: format!("element set `{name}`"),
                    element: e,
                    element_count: self.elements.len(),
                });
            }
        }
        Ok(())
    }

    /// Coordinates of the nodes of element `e`.
    pub(crate) fn element_coords(&self, e: usize) -> ([[f64; 3]; 4], usize) {
        let el = &self.elements[e];
        let mut x = [[0.0; 3]; 4];
        for (k, &a) in el.nodes().iter().enumerate() {
            x[k] = self.nodes[a];
        }
        (x, el.kind.node_count())
    }

    /// Measure and lumped nodal integrals of element `e`, with shape checks.
    pub(crate) fn element_geometry(&self, e: usize) -> Result<ElementGeometry, DarcyError> {
        let el = self.elements[e];
        let (x, nn) = self.element_coords(e);
        let hmax = max_edge(&x[..nn]);
        match el.kind {
            ElementKind::Tri3 => {
                let (_, area) = tri_local(&x);
                let threshold = 1e-12 * hmax * hmax;
                if !(area > threshold) {
                    return Err(DarcyError::DegenerateElement {
                        element: e,
                        kind: el.kind.name(),
                        measure: area,
                        threshold,
                    });
                }
                Ok(ElementGeometry {
                    measure: area,
                    lumped: [area / 3.0, area / 3.0, area / 3.0, 0.0],
                })
            }
            ElementKind::Quad4 => {
                let local = quad_local(&x);
                let mut lumped = [0.0; 4];
                let mut measure = 0.0;
                let threshold = 1e-12 * hmax * hmax;
                // Corner Jacobians: all must be positive for a valid (convex) quad.
                for (xi, eta) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let (_, det, _) = quad_jacobian(&local, xi, eta);
                    if det <= 0.0 {
                        return Err(DarcyError::InvertedElement {
                            element: e,
                            kind: el.kind.name(),
                            jacobian: det,
                        });
                    }
                }
                for (xi, eta) in GAUSS2 {
                    let (n, det, _) = quad_jacobian(&local, xi, eta);
                    measure += det;
                    for k in 0..4 {
                        lumped[k] += n[k] * det;
                    }
                }
                if !(measure > threshold) {
                    return Err(DarcyError::DegenerateElement {
                        element: e,
                        kind: el.kind.name(),
                        measure,
                        threshold,
                    });
                }
                Ok(ElementGeometry { measure, lumped })
            }
            ElementKind::Tet4 => {
                let (_, det) = tet_gradients(&x);
                let vol = det / 6.0;
                let threshold = 1e-12 * hmax * hmax * hmax;
                if vol < -threshold {
                    return Err(DarcyError::InvertedElement {
                        element: e,
                        kind: el.kind.name(),
                        jacobian: det,
                    });
                }
                if !(vol > threshold) {
                    return Err(DarcyError::DegenerateElement {
                        element: e,
                        kind: el.kind.name(),
                        measure: vol,
                        threshold,
                    });
                }
                Ok(ElementGeometry {
                    measure: vol,
                    lumped: [vol / 4.0; 4],
                })
            }
        }
    }

    /// Conductance matrix of element `e`: `int grad N_a . (K/mu) grad N_b dOmega` (times the
    /// thickness for shells), m^3/(Pa s). `permeability` is the element's tensor in the global
    /// frame (m^2); for shells it is projected onto the element plane, `K_p = T^T K T` with
    /// `T = [e1 e2]` an orthonormal basis of the plane. Nodal flux into CV `a` is
    /// `-sum_b S_ab p_b` (Bruschke & Advani CV/FE: for linear elements the median-dual CV
    /// flux equals the Galerkin residual).
    pub(crate) fn element_conductance(
        &self,
        e: usize,
        permeability: &[[f64; 3]; 3],
        viscosity: f64,
    ) -> [[f64; 4]; 4] {
        let el = self.elements[e];
        let (x, _) = self.element_coords(e);
        let mut s = [[0.0; 4]; 4];
        match el.kind {
            ElementKind::Tri3 => {
                let (frame, area) = tri_local(&x);
                let k2 = project(permeability, &frame.axes);
                let p = &frame.points;
                let twice = 2.0 * area;
                let mut g = [[0.0; 2]; 3];
                for k in 0..3 {
                    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                    g[k] = [(p[i][1] - p[j][1]) / twice, (p[j][0] - p[i][0]) / twice];
                }
                let f = area * self.thickness[e] / viscosity;
                for a in 0..3 {
                    for b in 0..3 {
                        s[a][b] = f * quad_form2(&g[a], &k2, &g[b]);
                    }
                }
            }
            ElementKind::Quad4 => {
                let frame = quad_local(&x);
                let k2 = project(permeability, &frame.axes);
                let f = self.thickness[e] / viscosity;
                for (xi, eta) in GAUSS2 {
                    let (_, det, g) = quad_jacobian(&frame, xi, eta);
                    for a in 0..4 {
                        for b in 0..4 {
                            s[a][b] += f * det * quad_form2(&g[a], &k2, &g[b]);
                        }
                    }
                }
            }
            ElementKind::Tet4 => {
                let (g, det) = tet_gradients(&x);
                let f = det / 6.0 / viscosity;
                for a in 0..4 {
                    for b in 0..4 {
                        let mut v = 0.0;
                        for i in 0..3 {
                            for j in 0..3 {
                                v += g[a][i] * permeability[i][j] * g[b][j];
                            }
                        }
                        s[a][b] = f * v;
                    }
                }
            }
        }
        s
    }

    /// The element's permeability as used by the solver: projected onto the element plane for
    /// surface elements (2x2, padded with zeros), unchanged 3x3 for tetrahedra.
    pub(crate) fn effective_permeability(
        &self,
        e: usize,
        k: &[[f64; 3]; 3],
    ) -> (usize, [[f64; 3]; 3]) {
        let el = self.elements[e];
        let (x, _) = self.element_coords(e);
        match el.kind {
            ElementKind::Tri3 => {
                let (frame, _) = tri_local(&x);
                let k2 = project(k, &frame.axes);
                (
                    2,
                    [
                        [k2[0][0], k2[0][1], 0.0],
                        [k2[1][0], k2[1][1], 0.0],
                        [0.0; 3],
                    ],
                )
            }
            ElementKind::Quad4 => {
                let frame = quad_local(&x);
                let k2 = project(k, &frame.axes);
                (
                    2,
                    [
                        [k2[0][0], k2[0][1], 0.0],
                        [k2[1][0], k2[1][1], 0.0],
                        [0.0; 3],
                    ],
                )
            }
            ElementKind::Tet4 => (3, *k),
        }
    }
}

/// 2x2 Gauss points on [-1, 1]^2 (unit weights).
const GAUSS2: [(f64, f64); 4] = {
    let g = 0.577_350_269_189_625_8;
    [(-g, -g), (g, -g), (g, g), (-g, g)]
};

/// An orthonormal frame in the plane of a surface element and the nodes' local coordinates.
pub(crate) struct LocalFrame {
    /// e1, e2: orthonormal in-plane axes (global components).
    pub axes: [[f64; 3]; 2],
    /// Local (e1, e2) coordinates of the nodes relative to node 0 / the centre.
    pub points: [[f64; 2]; 4],
}

pub(crate) fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub(crate) fn norm(a: &[f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn scale(a: &[f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn max_edge(x: &[[f64; 3]]) -> f64 {
    let mut h: f64 = 0.0;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            h = h.max(norm(&sub(&x[i], &x[j])));
        }
    }
    h
}

/// Local frame of a triangle (e1 along edge 0-1) and its area.
fn tri_local(x: &[[f64; 3]; 4]) -> (LocalFrame, f64) {
    let d1 = sub(&x[1], &x[0]);
    let d2 = sub(&x[2], &x[0]);
    let n = cross(&d1, &d2);
    let twice = norm(&n);
    let l1 = norm(&d1);
    if twice == 0.0 || l1 == 0.0 {
        return (
            LocalFrame {
                axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                points: [[0.0; 2]; 4],
            },
            0.0,
        );
    }
    let e1 = scale(&d1, 1.0 / l1);
    let e2 = cross(&scale(&n, 1.0 / twice), &e1);
    let points = [
        [0.0, 0.0],
        [l1, 0.0],
        [dot(&d2, &e1), dot(&d2, &e2)],
        [0.0, 0.0],
    ];
    (
        LocalFrame {
            axes: [e1, e2],
            points,
        },
        0.5 * twice,
    )
}

/// Local frame of a (possibly slightly warped) quadrilateral: e1 along the mean xi direction,
/// normal from the cross product of the diagonals; nodes projected onto that plane.
fn quad_local(x: &[[f64; 3]; 4]) -> LocalFrame {
    let c = scale(
        &[
            x[0][0] + x[1][0] + x[2][0] + x[3][0],
            x[0][1] + x[1][1] + x[2][1] + x[3][1],
            x[0][2] + x[1][2] + x[2][2] + x[3][2],
        ],
        0.25,
    );
    let exi = sub(
        &[x[1][0] + x[2][0], x[1][1] + x[2][1], x[1][2] + x[2][2]],
        &[x[0][0] + x[3][0], x[0][1] + x[3][1], x[0][2] + x[3][2]],
    );
    let n = cross(&sub(&x[2], &x[0]), &sub(&x[3], &x[1]));
    let (ln, lx) = (norm(&n), norm(&exi));
    if ln == 0.0 || lx == 0.0 {
        return LocalFrame {
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            points: [[0.0; 2]; 4],
        };
    }
    let nn = scale(&n, 1.0 / ln);
    // Remove any normal component of e1 (warped quads).
    let exi = sub(&exi, &scale(&nn, dot(&exi, &nn)));
    let e1 = scale(&exi, 1.0 / norm(&exi));
    let e2 = cross(&nn, &e1);
    let mut points = [[0.0; 2]; 4];
    for k in 0..4 {
        let d = sub(&x[k], &c);
        points[k] = [dot(&d, &e1), dot(&d, &e2)];
    }
    LocalFrame {
        axes: [e1, e2],
        points,
    }
}

/// Bilinear shape functions at (xi, eta), Jacobian determinant and physical gradients.
fn quad_jacobian(frame: &LocalFrame, xi: f64, eta: f64) -> ([f64; 4], f64, [[f64; 2]; 4]) {
    let sx = [-1.0, 1.0, 1.0, -1.0];
    let sy = [-1.0, -1.0, 1.0, 1.0];
    let mut n = [0.0; 4];
    let mut dn = [[0.0; 2]; 4];
    let mut j = [[0.0; 2]; 2];
    for k in 0..4 {
        n[k] = 0.25 * (1.0 + sx[k] * xi) * (1.0 + sy[k] * eta);
        dn[k] = [
            0.25 * sx[k] * (1.0 + sy[k] * eta),
            0.25 * sy[k] * (1.0 + sx[k] * xi),
        ];
        for a in 0..2 {
            for b in 0..2 {
                j[a][b] += dn[k][a] * frame.points[k][b];
            }
        }
    }
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let mut g = [[0.0; 2]; 4];
    if det != 0.0 {
        let inv = [
            [j[1][1] / det, -j[0][1] / det],
            [-j[1][0] / det, j[0][0] / det],
        ];
        for k in 0..4 {
            g[k] = [
                inv[0][0] * dn[k][0] + inv[0][1] * dn[k][1],
                inv[1][0] * dn[k][0] + inv[1][1] * dn[k][1],
            ];
        }
    }
    (n, det, g)
}

/// Gradients of the tet's linear shape functions and det J (= 6 x signed volume).
fn tet_gradients(x: &[[f64; 3]; 4]) -> ([[f64; 3]; 4], f64) {
    let a = sub(&x[1], &x[0]);
    let b = sub(&x[2], &x[0]);
    let c = sub(&x[3], &x[0]);
    let det = dot(&a, &cross(&b, &c));
    let mut g = [[0.0; 3]; 4];
    if det != 0.0 {
        // Rows of J^-T: gradients of N1, N2, N3.
        g[1] = scale(&cross(&b, &c), 1.0 / det);
        g[2] = scale(&cross(&c, &a), 1.0 / det);
        g[3] = scale(&cross(&a, &b), 1.0 / det);
        for i in 0..3 {
            g[0][i] = -(g[1][i] + g[2][i] + g[3][i]);
        }
    }
    (g, det)
}

/// `T^T K T` for the in-plane axes `T = [e1 e2]`.
fn project(k: &[[f64; 3]; 3], axes: &[[f64; 3]; 2]) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            let mut v = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    v += axes[a][i] * k[i][j] * axes[b][j];
                }
            }
            out[a][b] = v;
        }
    }
    out
}

fn quad_form2(g: &[f64; 2], k: &[[f64; 2]; 2], h: &[f64; 2]) -> f64 {
    g[0] * (k[0][0] * h[0] + k[0][1] * h[1]) + g[1] * (k[1][0] * h[0] + k[1][1] * h[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tet_volume_and_inverted() {
        let mut m = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            vec![Element::tet4(0, 1, 2, 3)],
            vec![1.0],
        );
        let g = m.element_geometry(0).unwrap();
        assert!((g.measure - 1.0 / 6.0).abs() < 1e-15);
        m.elements[0] = Element::tet4(0, 2, 1, 3);
        assert!(matches!(
            m.validate(),
            Err(DarcyError::InvertedElement { element: 0, .. })
        ));
    }

    #[test]
    fn bad_connectivity_and_degenerate() {
        let mut m = Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            vec![Element::tri3(0, 1, 2)],
            vec![1.0],
        );
        assert!(matches!(
            m.validate(),
            Err(DarcyError::DegenerateElement { element: 0, .. })
        ));
        m.elements[0] = Element::tri3(0, 1, 5);
        assert!(matches!(
            m.validate(),
            Err(DarcyError::NodeIndex {
                element: 0,
                node: 5,
                ..
            })
        ));
    }

    #[test]
    fn bowtie_quad_is_inverted() {
        let m = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0],
            ],
            vec![Element::quad4(0, 1, 2, 3)],
            vec![1.0],
        );
        assert!(matches!(
            m.validate(),
            Err(DarcyError::InvertedElement { .. }) | Err(DarcyError::DegenerateElement { .. })
        ));
    }

    #[test]
    fn conductance_rows_sum_to_zero_and_match_1d() {
        // Unit square quad, K = 1, mu = 1, b = 1: a linear field p = x gives flux -1 through x = 1.
        let m = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            vec![Element::quad4(0, 1, 2, 3)],
            vec![1.0],
        );
        let k = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
        let s = m.element_conductance(0, &k, 1.0);
        let p = [0.0, 1.0, 1.0, 0.0];
        let r: Vec<f64> = (0..4)
            .map(|a| (0..4).map(|b| s[a][b] * p[b]).sum())
            .collect();
        for a in 0..4 {
            assert!((s[a].iter().sum::<f64>()).abs() < 1e-14);
        }
        assert!((r[1] + r[2] - 1.0).abs() < 1e-14, "{r:?}");
    }
}
