//! The master side of the contact: faces of a finite-element mesh (segments in 2D, bilinear
//! quadrilaterals in 3D), given as node indices into the FE node array.

use fem::{Face, Mesh};

use crate::ContactError;

/// Master faces of a penalty contact (paper, section 3.5: "segments (master) of the outer surface
/// of the finite element" mesh).
///
/// A face is `D` = 2: a segment of 2 nodes whose outward normal is the tangent `x1 - x0` turned
/// clockwise; `D` = 3: a bilinear quadrilateral of 4 nodes whose outward normal is along
/// `(x2 - x0) x (x3 - x1)` (the node order of [`fem::Face`]). The node indices refer to the FE
/// node array passed to [`crate::PenaltyContact::compute`].
#[derive(Clone, Debug, PartialEq)]
pub struct ContactSurface<const D: usize> {
    faces: Vec<[usize; 4]>,
    n_nodes: usize,
}

impl<const D: usize> ContactSurface<D> {
    /// Nodes per face: 2 in 2D, 4 in 3D.
    pub const NODES_PER_FACE: usize = if D == 2 { 2 } else { 4 };

    /// A surface from explicit face node lists (each of [`Self::NODES_PER_FACE`] indices below
    /// `n_nodes`, ordered so that the normal points out of the solid, see the type docs), e.g.
    /// a rigid mould wall meshed by hand. Fails on an unsupported dimension, a wrong node count
    /// or an index out of range.
    pub fn from_face_nodes(
        face_nodes: &[Vec<usize>],
        n_nodes: usize,
    ) -> Result<Self, ContactError> {
        if D != 2 && D != 3 {
            return Err(ContactError::UnsupportedDimension(D));
        }
        let npf = Self::NODES_PER_FACE;
        let mut faces = Vec::with_capacity(face_nodes.len());
        for (face, nodes) in face_nodes.iter().enumerate() {
            if nodes.len() != npf {
                return Err(ContactError::FaceNodeCount {
                    face,
                    expected: npf,
                    found: nodes.len(),
                    dim: D,
                });
            }
            if let Some(&node) = nodes.iter().find(|&&n| n >= n_nodes) {
                return Err(ContactError::BadFaceNode {
                    face,
                    node,
                    n_nodes,
                });
            }
            let mut f = [0usize; 4];
            f[..npf].copy_from_slice(nodes);
            faces.push(f);
        }
        Ok(ContactSurface { faces, n_nodes })
    }

    /// A surface from faces of `fem` (e.g. [`Mesh::outer_faces`]); `n_nodes` is the node count
    /// of the mesh they belong to.
    pub fn from_faces(faces: &[Face], n_nodes: usize) -> Result<Self, ContactError> {
        let lists: Vec<Vec<usize>> = faces.iter().map(|f| f.nodes().to_vec()).collect();
        Self::from_face_nodes(&lists, n_nodes)
    }

    /// The whole outer surface of `mesh` (faces used by exactly one element).
    pub fn outer(mesh: &Mesh<D>) -> Result<Self, ContactError> {
        Self::from_faces(&mesh.outer_faces(), mesh.n_nodes())
    }

    /// Outer faces of `mesh` whose nodes all belong to the named node set (e.g. `zmax`).
    pub fn on_node_set(mesh: &Mesh<D>, node_set: &str) -> Result<Self, ContactError> {
        Self::from_faces(&mesh.outer_faces_on_node_set(node_set)?, mesh.n_nodes())
    }

    /// Boundary faces of the named element set of `mesh` (e.g. the outer surface of a core).
    pub fn of_element_set(mesh: &Mesh<D>, element_set: &str) -> Result<Self, ContactError> {
        Self::from_faces(
            &mesh.outer_faces_in_element_set(element_set)?,
            mesh.n_nodes(),
        )
    }

    /// Number of faces.
    pub fn len(&self) -> usize {
        self.faces.len()
    }

    /// Whether the surface has no face.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// Node count of the FE node array the faces refer to.
    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }

    /// Node indices of face `face` ([`Self::NODES_PER_FACE`] of them). Panics if `face` is out
    /// of range, like slice indexing.
    pub fn face_nodes(&self, face: usize) -> &[usize] {
        &self.faces[face][..Self::NODES_PER_FACE]
    }

    pub(crate) fn raw(&self, face: usize) -> &[usize; 4] {
        &self.faces[face]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surfaces_from_meshes_and_errors() {
        let m3 = Mesh::<3>::block([0.0; 3], [1.0, 1.0, 0.2], [3, 2, 1]).unwrap();
        let all = ContactSurface::outer(&m3).unwrap();
        assert_eq!(all.len(), 2 * (6 + 3 + 2));
        let top = ContactSurface::on_node_set(&m3, "zmax").unwrap();
        assert_eq!(top.len(), 6);
        assert_eq!(top.face_nodes(0).len(), 4);
        assert_eq!(
            ContactSurface::of_element_set(&m3, "all").unwrap().len(),
            all.len()
        );
        assert!(matches!(
            ContactSurface::on_node_set(&m3, "lid"),
            Err(ContactError::Mesh(_))
        ));
        let m2 = Mesh::<2>::block([0.0; 2], [1.0, 0.1], [4, 1]).unwrap();
        let s2 = ContactSurface::outer(&m2).unwrap();
        assert_eq!(s2.len(), 10);
        assert_eq!(s2.face_nodes(3).len(), 2);
        assert!(matches!(
            ContactSurface::<2>::from_face_nodes(&[vec![0, 1, 2]], 3),
            Err(ContactError::FaceNodeCount {
                face: 0,
                expected: 2,
                found: 3,
                dim: 2
            })
        ));
        assert!(matches!(
            ContactSurface::<3>::from_face_nodes(&[vec![0, 1, 2, 9]], 4),
            Err(ContactError::BadFaceNode {
                face: 0,
                node: 9,
                n_nodes: 4
            })
        ));
        assert!(matches!(
            ContactSurface::<4>::from_face_nodes(&[], 0),
            Err(ContactError::UnsupportedDimension(4))
        ));
    }
}
