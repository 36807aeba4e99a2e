//! Meshes of 4-node quadrilaterals (D = 2) or 8-node hexahedra (D = 3) with named node and
//! element sets, a structured block mesher and validation.

use std::collections::BTreeMap;

use nalgebra::SVector;

use crate::element::{check_dimension, check_element, corner_natural, nodes_per_element};
use crate::FemError;

/// A validated mesh: node coordinates (m), element connectivity (`2^D` node indices per element,
/// in the order of [`crate::element`]) and named node / element sets.
#[derive(Clone, Debug)]
pub struct Mesh<const D: usize> {
    nodes: Vec<SVector<f64, D>>,
    connectivity: Vec<usize>,
    node_sets: BTreeMap<String, Vec<usize>>,
    element_sets: BTreeMap<String, Vec<usize>>,
}

fn known(names: &BTreeMap<String, Vec<usize>>) -> String {
    if names.is_empty() {
        "none".into()
    } else {
        names.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}

impl<const D: usize> Mesh<D> {
    /// Builds a mesh from node coordinates (m) and a flat connectivity (`2^D` entries per
    /// element). Fails on an unsupported dimension, a connectivity of the wrong length, a node
    /// index out of range, a non-finite coordinate or an inverted/degenerate element (a
    /// non-positive Jacobian determinant at any corner).
    pub fn new(nodes: Vec<SVector<f64, D>>, connectivity: Vec<usize>) -> Result<Self, FemError> {
        check_dimension::<D>()?;
        let mesh = Mesh {
            nodes,
            connectivity,
            node_sets: BTreeMap::new(),
            element_sets: BTreeMap::new(),
        };
        mesh.validate()?;
        Ok(mesh)
    }

    fn validate(&self) -> Result<(), FemError> {
        let npe = nodes_per_element::<D>();
        if !self.connectivity.len().is_multiple_of(npe) {
            return Err(FemError::ConnectivityLength {
                len: self.connectivity.len(),
                per_element: npe,
            });
        }
        if let Some(node) = self
            .nodes
            .iter()
            .position(|x| !x.iter().all(|v| v.is_finite()))
        {
            return Err(FemError::NonFiniteNode { node });
        }
        let n_nodes = self.nodes.len();
        for (element, conn) in self.connectivity.chunks(npe).enumerate() {
            if let Some(&node) = conn.iter().find(|&&n| n >= n_nodes) {
                return Err(FemError::BadNodeIndex {
                    element,
                    node,
                    n_nodes,
                });
            }
            let x: Vec<_> = conn.iter().map(|&n| self.nodes[n]).collect();
            check_element::<D>(element, &x)?;
        }
        Ok(())
    }

    /// Structured block of `divisions[i]` elements along axis `i` over the box
    /// `[lower, upper]` (m). Node `(i, j, k)` has index `i + (nx+1) (j + (ny+1) k)`, element
    /// `(i, j, k)` index `i + nx (j + ny k)`. Node sets `xmin`, `xmax`, `ymin`, `ymax` (and
    /// `zmin`, `zmax` in 3D) hold the face nodes, node set `all` every node; element set `all`
    /// every element.
    pub fn block(
        lower: [f64; D],
        upper: [f64; D],
        divisions: [usize; D],
    ) -> Result<Self, FemError> {
        check_dimension::<D>()?;
        for i in 0..D {
            if divisions[i] == 0 {
                return Err(FemError::InvalidParameter {
                    what: "block mesh divisions",
                    expected: "at least 1 element along every axis",
                    found: 0.0,
                });
            }
            if !(upper[i] > lower[i]) {
                return Err(FemError::InvalidParameter {
                    what: "block mesh extent (upper - lower)",
                    expected: "> 0 m along every axis",
                    found: upper[i] - lower[i],
                });
            }
        }
        let mut n = [1usize; 3];
        let mut e = [1usize; 3];
        for i in 0..D {
            n[i] = divisions[i] + 1;
            e[i] = divisions[i];
        }
        let node_index = |i: usize, j: usize, k: usize| i + n[0] * (j + n[1] * k);
        let mut nodes = Vec::with_capacity(n[0] * n[1] * n[2]);
        let mut sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        let names = [["xmin", "xmax"], ["ymin", "ymax"], ["zmin", "zmax"]];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let ijk = [i, j, k];
                    let mut x = SVector::<f64, D>::zeros();
                    for d in 0..D {
                        let t = ijk[d] as f64 / divisions[d] as f64;
                        x[d] = lower[d] + t * (upper[d] - lower[d]);
                    }
                    let id = nodes.len();
                    for d in 0..D {
                        if ijk[d] == 0 {
                            sets.entry(names[d][0].into()).or_default().push(id);
                        }
                        if ijk[d] == divisions[d] {
                            sets.entry(names[d][1].into()).or_default().push(id);
                        }
                    }
                    nodes.push(x);
                }
            }
        }
        let npe = nodes_per_element::<D>();
        let mut connectivity = Vec::with_capacity(e[0] * e[1] * e[2] * npe);
        for k in 0..e[2] {
            for j in 0..e[1] {
                for i in 0..e[0] {
                    for a in 0..npe {
                        let off = |d: usize| {
                            if d < D {
                                ((corner_natural::<D>(a, d) + 1.0) * 0.5) as usize
                            } else {
                                0
                            }
                        };
                        connectivity.push(node_index(i + off(0), j + off(1), k + off(2)));
                    }
                }
            }
        }
        let n_elements = connectivity.len() / npe;
        sets.insert("all".into(), (0..nodes.len()).collect());
        let mut mesh = Mesh::new(nodes, connectivity)?;
        mesh.node_sets = sets;
        mesh.element_sets
            .insert("all".into(), (0..n_elements).collect());
        Ok(mesh)
    }

    /// Returns the mesh with every node moved by `f` (e.g. to distort a block), re-validated.
    pub fn map_nodes(
        mut self,
        f: impl Fn(&SVector<f64, D>) -> SVector<f64, D>,
    ) -> Result<Self, FemError> {
        for x in &mut self.nodes {
            *x = f(x);
        }
        self.validate()?;
        Ok(self)
    }

    /// Returns the mesh with new node coordinates (same count), re-validated.
    pub fn with_nodes(mut self, nodes: Vec<SVector<f64, D>>) -> Result<Self, FemError> {
        if nodes.len() != self.nodes.len() {
            return Err(FemError::LengthMismatch {
                what: "node coordinates",
                expected: self.nodes.len(),
                found: nodes.len(),
            });
        }
        self.nodes = nodes;
        self.validate()?;
        Ok(self)
    }

    /// Adds (or replaces) a named node set. Fails on an index out of range.
    pub fn add_node_set(&mut self, name: &str, nodes: Vec<usize>) -> Result<(), FemError> {
        if let Some(&index) = nodes.iter().find(|&&n| n >= self.nodes.len()) {
            return Err(FemError::BadSetIndex {
                set: name.into(),
                kind: "node",
                index,
                count: self.nodes.len(),
            });
        }
        self.node_sets.insert(name.into(), nodes);
        Ok(())
    }

    /// Adds (or replaces) a named element set. Fails on an index out of range.
    pub fn add_element_set(&mut self, name: &str, elements: Vec<usize>) -> Result<(), FemError> {
        let count = self.n_elements();
        if let Some(&index) = elements.iter().find(|&&e| e >= count) {
            return Err(FemError::BadSetIndex {
                set: name.into(),
                kind: "element",
                index,
                count,
            });
        }
        self.element_sets.insert(name.into(), elements);
        Ok(())
    }

    /// Node coordinates, m.
    pub fn nodes(&self) -> &[SVector<f64, D>] {
        &self.nodes
    }

    /// Flat connectivity, `2^D` node indices per element.
    pub fn connectivity(&self) -> &[usize] {
        &self.connectivity
    }

    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    pub fn n_elements(&self) -> usize {
        self.connectivity.len() / nodes_per_element::<D>()
    }

    /// Node indices of element `element` (panics if out of range, like slice indexing).
    pub fn element_nodes(&self, element: usize) -> &[usize] {
        let npe = nodes_per_element::<D>();
        &self.connectivity[element * npe..(element + 1) * npe]
    }

    /// The named node set.
    pub fn node_set(&self, name: &str) -> Result<&[usize], FemError> {
        self.node_sets
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| FemError::UnknownNodeSet {
                name: name.into(),
                known: known(&self.node_sets),
            })
    }

    /// The named element set.
    pub fn element_set(&self, name: &str) -> Result<&[usize], FemError> {
        self.element_sets
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| FemError::UnknownElementSet {
                name: name.into(),
                known: known(&self.element_sets),
            })
    }

    pub fn node_sets(&self) -> &BTreeMap<String, Vec<usize>> {
        &self.node_sets
    }

    pub fn element_sets(&self) -> &BTreeMap<String, Vec<usize>> {
        &self.element_sets
    }

    /// Nodes within `tolerance` (m) of the plane `x[axis] = value`: a convenience for selecting
    /// boundary nodes of imported meshes.
    pub fn nodes_on_plane(&self, axis: usize, value: f64, tolerance: f64) -> Vec<usize> {
        (0..self.nodes.len())
            .filter(|&n| axis < D && (self.nodes[n][axis] - value).abs() <= tolerance)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn block_sets_and_counts() {
        let m = Mesh::<3>::block([0.0; 3], [2.0, 1.0, 1.0], [4, 2, 3]).unwrap();
        assert_eq!(m.n_nodes(), 5 * 3 * 4);
        assert_eq!(m.n_elements(), 24);
        assert_eq!(m.node_set("xmax").unwrap().len(), 12);
        assert_eq!(m.node_set("zmin").unwrap().len(), 15);
        assert!(m
            .node_set("xmax")
            .unwrap()
            .iter()
            .all(|&n| (m.nodes()[n].x - 2.0).abs() < 1e-15));
        assert!(matches!(
            m.node_set("top"),
            Err(FemError::UnknownNodeSet { .. })
        ));
        let m2 = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [3, 2]).unwrap();
        assert_eq!(m2.element_set("all").unwrap().len(), 6);
        assert!(m2.node_sets().get("zmin").is_none());
    }

    #[test]
    fn validation_errors_name_the_culprit() {
        let nodes = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(0.0, 1.0),
        ];
        assert!(matches!(
            Mesh::<2>::new(nodes.clone(), vec![0, 1, 2, 7]),
            Err(FemError::BadNodeIndex {
                element: 0,
                node: 7,
                n_nodes: 4
            })
        ));
        assert!(matches!(
            Mesh::<2>::new(nodes.clone(), vec![0, 3, 2, 1]),
            Err(FemError::InvertedElement { element: 0, .. })
        ));
        assert!(matches!(
            Mesh::<2>::new(nodes.clone(), vec![0, 1, 2]),
            Err(FemError::ConnectivityLength { .. })
        ));
        assert!(Mesh::<2>::new(nodes, vec![0, 1, 2, 3]).is_ok());
        assert!(matches!(
            Mesh::<1>::new(vec![], vec![]),
            Err(FemError::UnsupportedDimension(1))
        ));
        // a hexahedron folded over itself
        let m = Mesh::<3>::block([0.0; 3], [1.0; 3], [1, 1, 1]).unwrap();
        let folded = m.map_nodes(|x| {
            if x.z > 0.5 && x.x > 0.5 {
                Vector3::new(x.x, x.y, -1.0)
            } else {
                *x
            }
        });
        assert!(matches!(folded, Err(FemError::InvertedElement { .. })));
    }
}
