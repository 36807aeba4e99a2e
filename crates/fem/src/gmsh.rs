//! Reading Gmsh MSH 4.1 files (ASCII or binary, through the shared `gmsh` crate): 4-node
//! quadrilaterals (D = 2) or 8-node hexahedra (D = 3); physical groups become named sets.

use std::collections::BTreeMap;

use gmsh::{ElementType, GmshError};
use nalgebra::SVector;

use crate::element::{corner_jacobians, nodes_per_element};
use crate::mesh::Mesh;
use crate::FemError;

impl From<GmshError> for FemError {
    fn from(e: GmshError) -> Self {
        FemError::Gmsh(match e {
            GmshError::Format { line: 0, message } => message,
            other => other.to_string(),
        })
    }
}

impl<const D: usize> Mesh<D> {
    /// Reads a Gmsh MSH 4.1 mesh (the bytes of an ASCII or binary file).
    ///
    /// Elements of dimension D must be 4-node quadrilaterals (2D) or 8-node hexahedra (3D);
    /// they keep Gmsh's node order, which is this crate's. Elements whose corner Jacobians are
    /// all negative (a surface meshed with a downward normal, a mirrored volume) are reoriented;
    /// partially inverted elements are an error. Physical groups of dimension D become element
    /// sets (named by `$PhysicalNames`, else `physical_<dim>_<tag>`); every physical group
    /// (any dimension) also becomes a node set of its elements' nodes. Nodes are renumbered
    /// 0.. in file order; coordinates past D are dropped. Node tags of a block without an
    /// explicit sparse map are taken as consecutive from the section's smallest tag.
    pub fn from_msh_bytes(bytes: &[u8]) -> Result<Self, FemError> {
        crate::element::check_dimension::<D>()?;
        let msh = gmsh::read_msh(bytes)?;
        let nodes: Vec<SVector<f64, D>> = msh
            .nodes
            .iter()
            .map(|xyz| SVector::<f64, D>::from_fn(|i, _| xyz[i]))
            .collect();
        let set_name = |dim: i32, tag: i32| {
            msh.physical_name(dim, tag)
                .map_or_else(|| format!("physical_{dim}_{tag}"), str::to_string)
        };

        let npe = nodes_per_element::<D>();
        let volume_type = if D == 2 {
            ElementType::Qua4
        } else {
            ElementType::Hex8
        };
        let mut connectivity = Vec::new();
        let mut element_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        let mut node_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        let mut element_tags: Vec<u64> = Vec::new();
        for block in &msh.blocks {
            let dim = block.dim;
            if dim as usize > D {
                return Err(FemError::Gmsh(format!(
                    "elements of dimension {dim} (entity {}), expected a mesh of dimension {D}",
                    block.entity_tag
                )));
            }
            if dim as usize == D {
                if block.element_type != volume_type {
                    return Err(FemError::Gmsh(format!(
                        "element type {:?} in a {D}D block of entity {}, expected {:?} only",
                        block.element_type, block.entity_tag, volume_type
                    )));
                }
                for el in &block.elements {
                    let e = connectivity.len() / npe;
                    let mut conn = el.nodes.clone();
                    if conn.len() != npe {
                        return Err(FemError::Gmsh(format!(
                            "element tag {} has {} nodes, expected {npe}",
                            el.tag,
                            conn.len()
                        )));
                    }
                    let x: Vec<_> = conn.iter().map(|&n| nodes[n]).collect();
                    let dets = corner_jacobians::<D>(&x);
                    if dets[..npe].iter().all(|&d| d < 0.0) {
                        conn = if D == 2 {
                            vec![conn[0], conn[3], conn[2], conn[1]]
                        } else {
                            vec![
                                conn[4], conn[5], conn[6], conn[7], conn[0], conn[1], conn[2],
                                conn[3],
                            ]
                        };
                    }
                    connectivity.extend_from_slice(&conn);
                    element_tags.push(el.tag);
                    for &p in &block.physical_tags {
                        element_sets.entry(set_name(dim, p)).or_default().push(e);
                        node_sets.entry(set_name(dim, p)).or_default().extend(&conn);
                    }
                }
            } else {
                for el in &block.elements {
                    for &p in &block.physical_tags {
                        node_sets
                            .entry(set_name(dim, p))
                            .or_default()
                            .extend(&el.nodes);
                    }
                }
            }
        }
        if connectivity.is_empty() {
            return Err(FemError::Gmsh(format!(
                "no {volume_type:?} elements of dimension {D}, expected at least one"
            )));
        }
        let mut mesh = Mesh::new(nodes, connectivity).map_err(|err| match err {
            FemError::InvertedElement { element, .. } | FemError::BadNodeIndex { element, .. } => {
                FemError::Gmsh(format!(
                    "element tag {}: {err}",
                    element_tags.get(element).copied().unwrap_or(0)
                ))
            }
            other => other,
        })?;
        for (name, mut set) in node_sets {
            set.sort_unstable();
            set.dedup();
            mesh.add_node_set(&name, set)?;
        }
        for (name, set) in element_sets {
            mesh.add_element_set(&name, set)?;
        }
        let all: Vec<usize> = (0..mesh.n_elements()).collect();
        if mesh.element_set("all").is_err() {
            mesh.add_element_set("all", all)?;
        }
        if mesh.node_set("all").is_err() {
            let all_nodes = (0..mesh.n_nodes()).collect();
            mesh.add_node_set("all", all_nodes)?;
        }
        Ok(mesh)
    }

    /// Reads a Gmsh MSH 4.1 file from `path` (see [`Mesh::from_msh_bytes`]).
    pub fn read_msh(path: &std::path::Path) -> Result<Self, FemError> {
        let bytes = std::fs::read(path)
            .map_err(|e| FemError::Gmsh(format!("cannot read {}: {e}", path.display())))?;
        Self::from_msh_bytes(&bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fmt::Write;

    /// A 2 x 1 x 1 hexahedron block in MSH 4.1 ASCII, with a physical volume "core" and a
    /// physical surface "bottom" (the two z = 0 quadrilaterals), sparse-free node tags from 1.
    fn two_hex_msh(mirror_second: bool) -> String {
        let m = Mesh::<3>::block([0.0; 3], [2.0, 1.0, 1.0], [2, 1, 1]).unwrap();
        let mut s = String::new();
        s.push_str("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
        s.push_str("$PhysicalNames\n2\n2 5 \"bottom\"\n3 7 \"core\"\n$EndPhysicalNames\n");
        s.push_str("$Entities\n0 0 1 1\n");
        s.push_str("1 0 0 0 2 1 0 1 5 0\n");
        s.push_str("1 0 0 0 2 1 1 1 7 0\n$EndEntities\n");
        let n = m.n_nodes();
        writeln!(s, "$Nodes\n1 {n} 1 {n}\n3 1 0 {n}").unwrap();
        for i in 0..n {
            writeln!(s, "{}", i + 1).unwrap();
        }
        for x in m.nodes() {
            writeln!(s, "{} {} {}", x.x, x.y, x.z).unwrap();
        }
        s.push_str("$EndNodes\n");
        let bottom = m.outer_faces_on_node_set("zmin").unwrap();
        writeln!(s, "$Elements\n2 4 1 4\n3 1 5 2").unwrap();
        for e in 0..2 {
            let mut conn: Vec<usize> = m.element_nodes(e).to_vec();
            if mirror_second && e == 1 {
                conn = vec![
                    conn[4], conn[5], conn[6], conn[7], conn[0], conn[1], conn[2], conn[3],
                ];
            }
            let tags: Vec<String> = conn.iter().map(|n| (n + 1).to_string()).collect();
            writeln!(s, "{} {}", e + 1, tags.join(" ")).unwrap();
        }
        writeln!(s, "2 1 3 2").unwrap();
        for (k, f) in bottom.iter().enumerate() {
            let tags: Vec<String> = f.nodes().iter().map(|n| (n + 1).to_string()).collect();
            writeln!(s, "{} {}", k + 3, tags.join(" ")).unwrap();
        }
        s.push_str("$EndElements\n");
        s
    }

    #[test]
    fn reads_hexahedra_and_physical_groups() {
        let text = two_hex_msh(true);
        let m = Mesh::<3>::from_msh_bytes(text.as_bytes()).unwrap();
        assert_eq!(m.n_elements(), 2);
        assert_eq!(m.n_nodes(), 12);
        assert_eq!(m.element_set("core").unwrap(), &[0, 1]);
        assert_eq!(m.node_set("bottom").unwrap().len(), 6);
        assert!(m
            .node_set("bottom")
            .unwrap()
            .iter()
            .all(|&n| m.nodes()[n].z.abs() < 1e-15));
        // the mirrored element was reoriented: total volume 2
        let vol: f64 = (0..2)
            .map(|e| {
                let x: Vec<_> = m.element_nodes(e).iter().map(|&n| m.nodes()[n]).collect();
                crate::ElementKinematics::<3>::new(e, &x).unwrap().volume
            })
            .sum();
        assert!((vol - 2.0).abs() < 1e-14);
        assert_eq!(m.outer_faces().len(), 10);
    }

    #[test]
    fn reads_quadrilaterals_reorienting_clockwise_ones() {
        // 2 x 1 quads over [0,2] x [0,1]; the second one listed clockwise; physical curve
        // "left" (x = 0) and physical surface "plate"; node tags 10.. (dense, offset)
        let xy = [
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [0.0, 1.0],
            [1.0, 1.0],
            [2.0, 1.0],
        ];
        let mut s = String::new();
        s.push_str("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
        s.push_str("$PhysicalNames\n2\n1 3 \"left\"\n2 4 \"plate\"\n$EndPhysicalNames\n");
        s.push_str("$Entities\n0 1 1 0\n1 0 0 0 0 1 0 1 3 0\n1 0 0 0 2 1 0 1 4 0\n$EndEntities\n");
        writeln!(s, "$Nodes\n1 6 10 15\n2 1 0 6").unwrap();
        for i in 0..6 {
            writeln!(s, "{}", 10 + i).unwrap();
        }
        for p in xy {
            writeln!(s, "{} {} 0", p[0], p[1]).unwrap();
        }
        s.push_str("$EndNodes\n");
        s.push_str("$Elements\n2 3 1 3\n2 1 3 2\n1 10 11 14 13\n2 11 14 15 12\n");
        s.push_str("1 1 1 1\n3 10 13\n$EndElements\n");
        let m = Mesh::<2>::from_msh_bytes(s.as_bytes()).unwrap();
        assert_eq!(m.n_elements(), 2);
        assert_eq!(m.element_set("plate").unwrap(), &[0, 1]);
        assert_eq!(m.node_set("left").unwrap(), &[0, 3]);
        let area: f64 = (0..2)
            .map(|e| {
                let x: Vec<_> = m.element_nodes(e).iter().map(|&n| m.nodes()[n]).collect();
                crate::ElementKinematics::<2>::new(e, &x).unwrap().volume
            })
            .sum();
        assert!((area - 2.0).abs() < 1e-14);
        assert_eq!(m.outer_faces().len(), 6);
    }

    #[test]
    fn rejects_wrong_element_type_and_garbage() {
        let text = two_hex_msh(false);
        assert!(matches!(
            Mesh::<2>::from_msh_bytes(text.as_bytes()),
            Err(FemError::Gmsh(_))
        ));
        assert!(matches!(
            Mesh::<3>::from_msh_bytes(b"not a mesh"),
            Err(FemError::Gmsh(_))
        ));
    }
}
