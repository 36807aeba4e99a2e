//! Gmsh `.msh` 4.1 meshes (ASCII and binary, read by the shared `gmsh` crate) with physical
//! groups.
//!
//! The domain is made of the elements of the highest dimension present (triangles/quads for
//! shells, tetrahedra for volumes). Every physical group becomes a node set (the nodes of its
//! elements, of any dimension: points and lines name inlets and vents); physical groups of the
//! domain dimension also become element sets (preform zones, race-tracking channels). Groups
//! are named by `$PhysicalNames`, or `physical{tag}` when unnamed.

use std::collections::BTreeMap;

use gmsh::{ElementType, GmshError};

use crate::{DarcyError, Element, Mesh};

impl From<GmshError> for DarcyError {
    fn from(e: GmshError) -> Self {
        match e {
            GmshError::Format { line, message } => DarcyError::MeshFormat { line, message },
            GmshError::Element {
                element_tag,
                message,
            } => DarcyError::MeshElement {
                element_tag,
                message,
            },
        }
    }
}

/// Reads a mesh from the bytes of a `.msh` 4.1 file. Thickness is 1 m for every element; set
/// `mesh.thickness` afterwards for shells.
pub fn read_msh(bytes: &[u8]) -> Result<Mesh, DarcyError> {
    let msh = gmsh::read_msh(bytes)?;
    let dim_of = |t: ElementType| -> Option<i32> {
        match t {
            ElementType::Pnt => Some(0),
            ElementType::Lin2 => Some(1),
            ElementType::Tri3 | ElementType::Qua4 => Some(2),
            ElementType::Tet4 => Some(3),
            _ => None,
        }
    };
    let mut domain_dim = 0;
    for block in &msh.blocks {
        match dim_of(block.element_type) {
            Some(d) => domain_dim = domain_dim.max(d),
            None => {
                let tag = block.elements.first().map(|e| e.tag).unwrap_or(0);
                return Err(DarcyError::MeshElement {
                    element_tag: tag,
                    message: format!(
                        "unsupported element type {:?} (expected point, line2, tri3, quad4 or tet4)",
                        block.element_type
                    ),
                });
            }
        }
    }
    if domain_dim < 2 {
        return Err(DarcyError::MeshFormat {
            line: msh.last_line,
            message: "no triangle, quadrilateral or tetrahedron elements".into(),
        });
    }

    let group_name = |dim: i32, tag: i32| {
        msh.physical_name(dim, tag)
            .map_or_else(|| format!("physical{tag}"), str::to_string)
    };
    let mut elements = Vec::new();
    let mut element_tags = Vec::new();
    let mut node_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    let mut element_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for block in &msh.blocks {
        let dim = dim_of(block.element_type).expect("checked above");
        let needed = match block.element_type {
            ElementType::Pnt => 1,
            ElementType::Lin2 => 2,
            ElementType::Tri3 => 3,
            _ => 4,
        };
        for el in &block.elements {
            if el.nodes.len() < needed {
                return Err(DarcyError::MeshElement {
                    element_tag: el.tag,
                    message: format!("has {} nodes, expected {needed}", el.nodes.len()),
                });
            }
            let ids = &el.nodes[..needed];
            for &g in &block.physical_tags {
                node_sets
                    .entry(group_name(block.dim, g))
                    .or_default()
                    .extend_from_slice(ids);
            }
            if dim == domain_dim {
                let e = elements.len();
                elements.push(match block.element_type {
                    ElementType::Tri3 => Element::tri3(ids[0], ids[1], ids[2]),
                    ElementType::Qua4 => Element::quad4(ids[0], ids[1], ids[2], ids[3]),
                    _ => Element::tet4(ids[0], ids[1], ids[2], ids[3]),
                });
                element_tags.push(el.tag);
                for &g in &block.physical_tags {
                    element_sets
                        .entry(group_name(block.dim, g))
                        .or_default()
                        .push(e);
                }
            }
        }
    }
    for set in node_sets.values_mut() {
        set.sort_unstable();
        set.dedup();
    }
    let ne = elements.len();
    let mut mesh = Mesh::new(msh.nodes, elements, vec![1.0; ne]);
    mesh.node_sets = node_sets;
    mesh.element_sets = element_sets;
    mesh.validate().map_err(|err| {
        let e = match &err {
            DarcyError::DegenerateElement { element, .. }
            | DarcyError::InvertedElement { element, .. }
            | DarcyError::NodeIndex { element, .. } => Some(*element),
            _ => None,
        };
        match e {
            Some(e) => DarcyError::MeshElement {
                element_tag: element_tags[e],
                message: err.to_string(),
            },
            None => err,
        }
    })?;
    Ok(mesh)
}

/// Reads a `.msh` 4.1 file from disk.
pub fn read_msh_file(path: &std::path::Path) -> Result<Mesh, DarcyError> {
    let bytes = std::fs::read(path).map_err(|e| DarcyError::MeshFormat {
        line: 0,
        message: format!("cannot read {}: {e}", path.display()),
    })?;
    read_msh(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles on the unit square, inlet = left line, vent = point 3, zone = surface.
    pub(crate) const SQUARE: &str = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n3\n1 1 \"inlet\"\n0 2 \"vent\"\n2 3 \"preform\"\n$EndPhysicalNames\n$Entities\n1 1 1 0\n3 1 1 0 1 2\n4 0 0 0 0 1 0 1 1 2 1 -2\n1 0 0 0 1 1 0 1 3 1 4\n$EndEntities\n$Nodes\n3 4 1 4\n0 3 0 1\n1\n1 1 0\n1 4 0 2\n2\n3\n0 0 0\n0 1 0\n2 1 0 1\n4\n1 0 0\n$EndNodes\n$Elements\n3 4 1 4\n0 3 15 1\n1 1\n1 4 1 1\n2 2 3\n2 1 2 2\n3 2 4 1\n4 2 1 3\n$EndElements\n";

    #[test]
    fn reads_ascii_with_groups() {
        let m = read_msh(SQUARE.as_bytes()).unwrap();
        assert_eq!(m.node_count(), 4);
        assert_eq!(m.element_count(), 2);
        assert_eq!(m.node_set("inlet").unwrap().len(), 2);
        assert_eq!(m.node_set("vent").unwrap().len(), 1);
        assert_eq!(m.element_set("preform").unwrap(), &[0, 1]);
        let area: f64 = (0..2).map(|e| m.element_geometry(e).unwrap().measure).sum();
        assert!((area - 1.0).abs() < 1e-14);
    }

    #[test]
    fn contiguous_but_unordered_node_tags() {
        // Swap the tags of nodes 2 and 3 (and fix the connectivity accordingly): same mesh.
        let swapped = SQUARE
            .replace("1 4 0 2\n2\n3\n", "1 4 0 2\n3\n2\n")
            .replace("1 4 1 1\n2 2 3\n", "1 4 1 1\n2 3 2\n")
            .replace("3 2 4 1\n4 2 1 3\n", "3 3 4 1\n4 3 1 2\n");
        let a = read_msh(SQUARE.as_bytes()).unwrap();
        let b = read_msh(swapped.as_bytes()).unwrap();
        for e in 0..2 {
            let xa: Vec<[f64; 3]> = a.elements[e].nodes().iter().map(|&i| a.nodes[i]).collect();
            let xb: Vec<[f64; 3]> = b.elements[e].nodes().iter().map(|&i| b.nodes[i]).collect();
            assert_eq!(xa, xb);
        }
    }

    #[test]
    fn truncated_file_names_a_line() {
        let cut = &SQUARE[..SQUARE.find("$EndNodes").unwrap() - 6];
        match read_msh(cut.as_bytes()) {
            Err(DarcyError::MeshFormat { line, .. }) => assert!(line > 10, "line {line}"),
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn wrong_node_tag_names_the_element() {
        let bad = SQUARE.replace("4 2 1 3\n", "4 2 1 9\n");
        match read_msh(bad.as_bytes()) {
            Err(DarcyError::MeshElement {
                element_tag: 4,
                message,
            }) => assert!(message.contains("node tag 9"), "{message}"),
            other => panic!("expected an element error, got {other:?}"),
        }
    }

    #[test]
    fn degenerate_element_names_the_element() {
        // Move node 1 to (2, 0): element 3 (nodes 2 4 1) collapses onto y = 0.
        let bad = SQUARE.replace("1 1 0\n", "2 0 0\n");
        match read_msh(bad.as_bytes()) {
            Err(DarcyError::MeshElement { element_tag: 3, .. }) => {}
            other => panic!("expected a degenerate element error, got {other:?}"),
        }
    }

    /// The SQUARE mesh in binary MSH 4.1 (little endian, 8-byte size_t).
    fn square_binary() -> Vec<u8> {
        let mut b: Vec<u8> = Vec::new();
        let st = |b: &mut Vec<u8>, v: u64| b.extend_from_slice(&v.to_le_bytes());
        let int = |b: &mut Vec<u8>, v: i32| b.extend_from_slice(&v.to_le_bytes());
        let dbl = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_le_bytes());
        b.extend_from_slice(b"$MeshFormat\n4.1 1 8\n");
        int(&mut b, 1);
        b.extend_from_slice(b"\n$EndMeshFormat\n");
        b.extend_from_slice(
            b"$PhysicalNames\n2\n1 1 \"inlet\"\n2 3 \"preform\"\n$EndPhysicalNames\n",
        );
        b.extend_from_slice(b"$Entities\n");
        for n in [0u64, 1, 1, 0] {
            st(&mut b, n);
        }
        // curve 4 with physical 1, bounded by points 1, -2
        int(&mut b, 4);
        for v in [0.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            dbl(&mut b, v);
        }
        st(&mut b, 1);
        int(&mut b, 1);
        st(&mut b, 2);
        int(&mut b, 1);
        int(&mut b, -2);
        // surface 1 with physical 3, bounded by curve 4
        int(&mut b, 1);
        for v in [0.0, 0.0, 0.0, 1.0, 1.0, 0.0] {
            dbl(&mut b, v);
        }
        st(&mut b, 1);
        int(&mut b, 3);
        st(&mut b, 1);
        int(&mut b, 4);
        b.extend_from_slice(b"\n$EndEntities\n$Nodes\n");
        for n in [2u64, 4, 1, 4] {
            st(&mut b, n);
        }
        // curve 4: nodes 1 (0,0), 2 (0,1)
        int(&mut b, 1);
        int(&mut b, 4);
        int(&mut b, 0);
        st(&mut b, 2);
        st(&mut b, 1);
        st(&mut b, 2);
        for v in [0.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            dbl(&mut b, v);
        }
        // surface 1: nodes 3 (1,0), 4 (1,1)
        int(&mut b, 2);
        int(&mut b, 1);
        int(&mut b, 0);
        st(&mut b, 2);
        st(&mut b, 3);
        st(&mut b, 4);
        for v in [1.0, 0.0, 0.0, 1.0, 1.0, 0.0] {
            dbl(&mut b, v);
        }
        b.extend_from_slice(b"\n$EndNodes\n$Elements\n");
        for n in [2u64, 3, 1, 3] {
            st(&mut b, n);
        }
        int(&mut b, 1);
        int(&mut b, 4);
        int(&mut b, 1);
        st(&mut b, 1);
        for v in [1u64, 1, 2] {
            st(&mut b, v);
        }
        int(&mut b, 2);
        int(&mut b, 1);
        int(&mut b, 2);
        st(&mut b, 2);
        for v in [2u64, 1, 3, 4, 3, 1, 4, 2] {
            st(&mut b, v);
        }
        b.extend_from_slice(b"\n$EndElements\n");
        b
    }

    #[test]
    fn reads_binary_with_groups() {
        let bytes = square_binary();
        let m = read_msh(&bytes).unwrap();
        assert_eq!((m.node_count(), m.element_count()), (4, 2));
        assert_eq!(m.node_set("inlet").unwrap(), &[0, 1]);
        assert_eq!(m.element_set("preform").unwrap(), &[0, 1]);
        assert!((m.total_measure().unwrap() - 1.0).abs() < 1e-14);
        // Truncated binary file: an error, not a panic.
        assert!(read_msh(&bytes[..bytes.len() - 40]).is_err());
    }
}
