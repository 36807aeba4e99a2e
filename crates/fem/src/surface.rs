//! Outer surface of a mesh (faces used by exactly one element) and the geometry a penalty
//! contact needs: outward normals, centroids and the projection of a point onto a face with the
//! nodal shape-function weights of the projected point.

use std::collections::HashMap;

use nalgebra::{SVector, Vector3};

use crate::element::element_faces;
use crate::mesh::Mesh;
use crate::FemError;

/// One face of an element: a segment (2 nodes) in 2D, a bilinear quadrilateral (4 nodes) in 3D.
/// Nodes are ordered so that the normal of [`face_normal`] points out of the element.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Face {
    /// The element owning the face.
    pub element: usize,
    /// Index of the face in the element's face list (see [`crate::element::element_faces`]).
    pub local_face: usize,
    nodes: [usize; 4],
    count: usize,
}

impl Face {
    /// Global node indices of the face (2 in 2D, 4 in 3D).
    pub fn nodes(&self) -> &[usize] {
        &self.nodes[..self.count]
    }
}

/// Closest point of a face to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceProjection<const D: usize> {
    /// The closest point on the face, m.
    pub closest_point: SVector<f64, D>,
    /// `(point - closest_point) . n` with `n` the outward unit normal at the closest point, m:
    /// negative when the point lies behind the face (penetration).
    pub signed_distance: f64,
    /// Outward unit normal at the closest point.
    pub normal: SVector<f64, D>,
    /// Face shape-function weights of the closest point (sum 1), one per face node: use them
    /// to spread a contact force onto the face nodes. Entries past the face's node count are 0.
    pub weights: [f64; 4],
    /// Natural coordinates of the closest point on the face, in [-1, 1] (only the first `D-1`
    /// are used).
    pub natural: [f64; 2],
    /// Whether the unconstrained foot of the perpendicular lies on the face (not clamped to an
    /// edge or a corner).
    pub inside: bool,
}

fn to3<const D: usize>(v: &SVector<f64, D>) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for i in 0..D.min(3) {
        out[i] = v[i];
    }
    out
}

fn from3<const D: usize>(v: &Vector3<f64>) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|i, _| if i < 3 { v[i] } else { 0.0 })
}

impl<const D: usize> Mesh<D> {
    /// Outer faces of the whole mesh: faces used by exactly one element, in element order.
    pub fn outer_faces(&self) -> Vec<Face> {
        let all: Vec<usize> = (0..self.n_elements()).collect();
        self.boundary_faces(&all)
    }

    /// Faces of the given elements used by exactly one of them (the boundary of that part),
    /// in element order. Fails on an element index out of range.
    pub fn outer_faces_of_elements(&self, elements: &[usize]) -> Result<Vec<Face>, FemError> {
        if let Some(&index) = elements.iter().find(|&&e| e >= self.n_elements()) {
            return Err(FemError::BadSetIndex {
                set: "<element list>".into(),
                kind: "element",
                index,
                count: self.n_elements(),
            });
        }
        Ok(self.boundary_faces(elements))
    }

    /// Boundary faces of the named element set (see [`Mesh::outer_faces_of_elements`]).
    pub fn outer_faces_in_element_set(&self, name: &str) -> Result<Vec<Face>, FemError> {
        let set = self.element_set(name)?.to_vec();
        self.outer_faces_of_elements(&set)
    }

    /// Outer faces of the whole mesh whose nodes all belong to the named node set (e.g. the
    /// `zmax` faces of a block).
    pub fn outer_faces_on_node_set(&self, name: &str) -> Result<Vec<Face>, FemError> {
        let mut member = vec![false; self.n_nodes()];
        for &n in self.node_set(name)? {
            member[n] = true;
        }
        Ok(self
            .outer_faces()
            .into_iter()
            .filter(|f| f.nodes().iter().all(|&n| member[n]))
            .collect())
    }

    fn boundary_faces(&self, elements: &[usize]) -> Vec<Face> {
        let mut candidates = Vec::new();
        let mut count: HashMap<[usize; 4], usize> = HashMap::new();
        for &e in elements {
            let conn = self.element_nodes(e);
            for (lf, local) in element_faces::<D>().iter().enumerate() {
                let mut nodes = [usize::MAX; 4];
                for (k, &l) in local.iter().enumerate() {
                    nodes[k] = conn[l];
                }
                let mut key = nodes;
                key.sort_unstable();
                *count.entry(key).or_insert(0) += 1;
                candidates.push((
                    key,
                    Face {
                        element: e,
                        local_face: lf,
                        nodes,
                        count: local.len(),
                    },
                ));
            }
        }
        candidates
            .into_iter()
            .filter(|(key, _)| count[key] == 1)
            .map(|(_, f)| f)
            .collect()
    }
}

/// Centroid (mean of the face nodes) of `face` in the configuration `positions`, m.
pub fn face_centroid<const D: usize>(
    positions: &[SVector<f64, D>],
    face: &Face,
) -> SVector<f64, D> {
    let nodes = face.nodes();
    nodes
        .iter()
        .fold(SVector::<f64, D>::zeros(), |acc, &n| acc + positions[n])
        / nodes.len() as f64
}

/// Centroids of all `faces` in the configuration `positions`, m.
pub fn face_centroids<const D: usize>(
    positions: &[SVector<f64, D>],
    faces: &[Face],
) -> Vec<SVector<f64, D>> {
    faces.iter().map(|f| face_centroid(positions, f)).collect()
}

/// Face position and its tangents at natural coordinates `(s, t)` (3D) or `s` (2D).
fn face_point(
    x: &[Vector3<f64>],
    s: f64,
    t: f64,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, [f64; 4]) {
    if x.len() == 2 {
        let w = [0.5 * (1.0 - s), 0.5 * (1.0 + s), 0.0, 0.0];
        let p = x[0] * w[0] + x[1] * w[1];
        let ts = (x[1] - x[0]) * 0.5;
        (p, ts, Vector3::z(), w)
    } else {
        const C: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        let mut w = [0.0; 4];
        let mut p = Vector3::zeros();
        let mut ts = Vector3::zeros();
        let mut tt = Vector3::zeros();
        for a in 0..4 {
            w[a] = 0.25 * (1.0 + C[a][0] * s) * (1.0 + C[a][1] * t);
            p += x[a] * w[a];
            ts += x[a] * (0.25 * C[a][0] * (1.0 + C[a][1] * t));
            tt += x[a] * (0.25 * C[a][1] * (1.0 + C[a][0] * s));
        }
        (p, ts, tt, w)
    }
}

/// Outward unit normal of `face` at its centre in the configuration `positions`.
/// 2D: the edge tangent turned clockwise; 3D: `(x2 - x0) x (x3 - x1)` normalised.
pub fn face_normal<const D: usize>(positions: &[SVector<f64, D>], face: &Face) -> SVector<f64, D> {
    let x: Vec<Vector3<f64>> = face.nodes().iter().map(|&n| to3(&positions[n])).collect();
    let n = if x.len() == 2 {
        (x[1] - x[0]).cross(&Vector3::z())
    } else {
        (x[2] - x[0]).cross(&(x[3] - x[1]))
    };
    from3(&n.normalize())
}

/// Area of `face` (length per unit thickness in 2D) in the configuration `positions`, m^2 (m),
/// by 2 x 2 Gauss quadrature of the bilinear face (exact for a planar face).
pub fn face_area<const D: usize>(positions: &[SVector<f64, D>], face: &Face) -> f64 {
    let x: Vec<Vector3<f64>> = face.nodes().iter().map(|&n| to3(&positions[n])).collect();
    if x.len() == 2 {
        return (x[1] - x[0]).norm();
    }
    let g = 1.0 / 3.0_f64.sqrt();
    let mut area = 0.0;
    for s in [-g, g] {
        for t in [-g, g] {
            let (_, ts, tt, _) = face_point(&x, s, t);
            area += ts.cross(&tt).norm();
        }
    }
    area
}

/// Tributary areas `int N_a dA` of the face nodes (m^2; m in 2D) in the configuration
/// `positions`, by 2 x 2 Gauss quadrature (exact for planar faces); they sum to the face area.
pub fn face_node_areas<const D: usize>(positions: &[SVector<f64, D>], face: &Face) -> [f64; 4] {
    let x: Vec<Vector3<f64>> = face.nodes().iter().map(|&n| to3(&positions[n])).collect();
    if x.len() == 2 {
        let half = 0.5 * (x[1] - x[0]).norm();
        return [half, half, 0.0, 0.0];
    }
    let g = 1.0 / 3.0_f64.sqrt();
    let mut out = [0.0; 4];
    for s in [-g, g] {
        for t in [-g, g] {
            let (_, ts, tt, w) = face_point(&x, s, t);
            let da = ts.cross(&tt).norm();
            for a in 0..4 {
                out[a] += w[a] * da;
            }
        }
    }
    out
}

/// Projects `point` onto `face` (configuration `positions`): closest point, signed normal
/// distance and the face-node weights of the closest point, for penalty contact. A segment is
/// projected exactly; a bilinear quadrilateral by Gauss-Newton iterations on its natural
/// coordinates, clamped to the face.
pub fn project_onto_face<const D: usize>(
    positions: &[SVector<f64, D>],
    face: &Face,
    point: &SVector<f64, D>,
) -> FaceProjection<D> {
    let x: Vec<Vector3<f64>> = face.nodes().iter().map(|&n| to3(&positions[n])).collect();
    let p = to3(point);
    let (s, t, inside) = if x.len() == 2 {
        let d = x[1] - x[0];
        let s_free = 2.0 * (p - x[0]).dot(&d) / d.norm_squared().max(f64::MIN_POSITIVE) - 1.0;
        (s_free.clamp(-1.0, 1.0), 0.0, s_free.abs() <= 1.0)
    } else {
        let (mut s, mut t) = (0.0_f64, 0.0_f64);
        let mut inside = true;
        for _ in 0..20 {
            let (xp, ts, tt, _) = face_point(&x, s, t);
            let r = xp - p;
            let (a11, a12, a22) = (ts.dot(&ts), ts.dot(&tt), tt.dot(&tt));
            let (b1, b2) = (-r.dot(&ts), -r.dot(&tt));
            let det = a11 * a22 - a12 * a12;
            if !(det > 0.0) {
                break;
            }
            let ds = (b1 * a22 - b2 * a12) / det;
            let dt = (a11 * b2 - a12 * b1) / det;
            let (sn, tn) = (s + ds, t + dt);
            inside = sn.abs() <= 1.0 + 1e-12 && tn.abs() <= 1.0 + 1e-12;
            s = sn.clamp(-1.0, 1.0);
            t = tn.clamp(-1.0, 1.0);
            if ds.abs() + dt.abs() < 1e-14 {
                break;
            }
        }
        (s, t, inside)
    };
    let (xc, ts, tt, weights) = face_point(&x, s, t);
    // 2D: `tt` is e_z and `ts x e_z` is the tangent turned clockwise (outward).
    let n = ts.cross(&tt).normalize();
    FaceProjection {
        closest_point: from3(&xc),
        signed_distance: (p - xc).dot(&n),
        normal: from3(&n),
        weights,
        natural: [s, t],
        inside,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn block_surface_counts_and_normals() {
        let m = Mesh::<3>::block([0.0; 3], [2.0, 1.0, 3.0], [2, 1, 3]).unwrap();
        let faces = m.outer_faces();
        // 2 x 1 x 3 elements: faces normal to z, x and y
        assert_eq!(faces.len(), 2 * (2 + 3 + 6));
        let top = m.outer_faces_on_node_set("zmax").unwrap();
        assert_eq!(top.len(), 2);
        let area: f64 = top.iter().map(|f| face_area(m.nodes(), f)).sum();
        assert!((area - 2.0).abs() < 1e-14);
        for f in &faces {
            // outward: from the element centroid towards the face centroid
            let c: Vector3<f64> = m
                .element_nodes(f.element)
                .iter()
                .fold(Vector3::zeros(), |a, &n| a + m.nodes()[n])
                / 8.0;
            let n = face_normal(m.nodes(), f);
            assert!((face_centroid(m.nodes(), f) - c).dot(&n) > 0.0);
        }
        let m2 = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [3, 2]).unwrap();
        let f2 = m2.outer_faces();
        assert_eq!(f2.len(), 10);
        for f in &f2 {
            let c: Vector2<f64> = m2
                .element_nodes(f.element)
                .iter()
                .fold(Vector2::zeros(), |a, &n| a + m2.nodes()[n])
                / 4.0;
            assert!((face_centroid(m2.nodes(), f) - c).dot(&face_normal(m2.nodes(), f)) > 0.0);
        }
    }

    #[test]
    fn projection_onto_warped_quad_and_segment() {
        // a face of a distorted hexahedron: check the closest point is a stationary point of
        // the distance (residual orthogonal to both tangents) and the weights reproduce it.
        let m = Mesh::<3>::block([0.0; 3], [1.0; 3], [1, 1, 1])
            .unwrap()
            .map_nodes(|x| {
                if x.z > 0.5 {
                    Vector3::new(x.x, x.y, 1.0 + 0.2 * x.x * x.y)
                } else {
                    *x
                }
            })
            .unwrap();
        let face = m.outer_faces_on_node_set("all").unwrap()[1];
        let p = Vector3::new(0.3, 0.7, 0.8);
        let pr = project_onto_face(m.nodes(), &face, &p);
        assert!(pr.inside);
        assert!(
            pr.signed_distance < 0.0,
            "point below the top face penetrates it"
        );
        let rebuilt = face
            .nodes()
            .iter()
            .zip(pr.weights.iter())
            .fold(Vector3::zeros(), |a, (&n, w)| a + m.nodes()[n] * *w);
        assert!((rebuilt - pr.closest_point).norm() < 1e-14);
        assert!((pr.weights.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        let r = p - pr.closest_point;
        assert!((r.norm() - pr.signed_distance.abs()).abs() < 1e-10);
        assert!(r.cross(&pr.normal).norm() < 1e-10);

        let m2 = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [1, 1]).unwrap();
        let top = m2.outer_faces_on_node_set("ymax").unwrap()[0];
        let pr2 = project_onto_face(m2.nodes(), &top, &Vector2::new(0.25, 1.5));
        assert!((pr2.signed_distance - 0.5).abs() < 1e-14);
        assert!((pr2.closest_point - Vector2::new(0.25, 1.0)).norm() < 1e-14);
        let w_expected = if m2.nodes()[top.nodes()[0]].x > 0.5 {
            [0.25, 0.75]
        } else {
            [0.75, 0.25]
        };
        assert!((pr2.weights[0] - w_expected[0]).abs() < 1e-14);
        let outside = project_onto_face(m2.nodes(), &top, &Vector2::new(1.5, 0.5));
        assert!(!outside.inside);
    }
}
