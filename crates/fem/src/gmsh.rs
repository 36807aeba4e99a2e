//! Reading Gmsh MSH 4.1 files (ASCII or binary, through the `mshio` crate): 4-node
//! quadrilaterals (D = 2) or 8-node hexahedra (D = 3); physical groups become named sets.

use std::collections::{BTreeMap, HashMap};

use mshio::mshfile::ElementType;
use nalgebra::SVector;

use crate::element::{corner_jacobians, nodes_per_element};
use crate::mesh::Mesh;
use crate::FemError;

/// `$PhysicalNames` (not parsed by mshio; always ASCII in MSH 4.1): (dim, tag) -> name.
fn physical_names(bytes: &[u8]) -> HashMap<(i32, i32), String> {
    let mut out = HashMap::new();
    let text = String::from_utf8_lossy(bytes);
    let Some(start) = text.find("$PhysicalNames") else {
        return out;
    };
    let body = &text[start..];
    let end = body.find("$EndPhysicalNames").unwrap_or(body.len());
    for line in body[..end].lines().skip(2) {
        let mut parts = line.trim().splitn(3, char::is_whitespace);
        let (Some(d), Some(t), Some(name)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        if let (Ok(d), Ok(t)) = (d.parse::<i32>(), t.parse::<i32>()) {
            out.insert((d, t), name.trim().trim_matches('"').to_string());
        }
    }
    out
}

/// 1-based line number of the position where `rest` starts inside `bytes`.
fn line_of(bytes: &[u8], rest: &[u8]) -> usize {
    let offset = bytes.len().saturating_sub(rest.len());
    bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1
}

/// 1-based line of the first `key` (a section name) in `bytes`, 0 if absent.
fn section_line(bytes: &[u8], key: &[u8]) -> usize {
    match bytes.windows(key.len()).position(|w| w == key) {
        Some(p) => line_of(bytes, &bytes[p..]),
        None => 0,
    }
}

/// `$MeshFormat` file type (true: binary) and size_t size, None if unreadable.
fn mesh_format(bytes: &[u8]) -> Option<(bool, usize)> {
    let key = b"$MeshFormat";
    let pos = bytes.windows(key.len()).position(|w| w == key)? + key.len();
    let rest = &bytes[pos..bytes.len().min(pos + 64)];
    let text = String::from_utf8_lossy(rest);
    let mut it = text.split_ascii_whitespace();
    let _version = it.next()?;
    let binary = match it.next()? {
        "0" => false,
        "1" => true,
        _ => return None,
    };
    let size_t: usize = it.next()?.parse().ok()?;
    matches!(size_t, 4 | 8).then_some((binary, size_t))
}

/// Checks the counts in the `$Nodes` and `$Elements` headers against the bytes that follow,
/// before the parser sees them: a count that cannot fit in the rest of the file (a corrupt or
/// hostile header) is refused here instead of driving allocations, and zero counts (which the
/// parser does not expect) are refused with a clear message. Headers that cannot be read are
/// left to the parser, which reports them.
fn check_declared_counts(bytes: &[u8]) -> Result<(), FemError> {
    let Some((binary, size_t)) = mesh_format(bytes) else {
        return Ok(());
    };
    for (key, what, item_ascii, item_binary) in [
        (&b"$Nodes"[..], "nodes", 8usize, size_t + 24),
        (&b"$Elements"[..], "elements", 4, 2 * size_t),
    ] {
        // The section keyword on a line of its own (not bytes inside binary data).
        let Some(pos) = (0..bytes.len().saturating_sub(key.len())).find(|&p| {
            bytes[p..].starts_with(key)
                && (p == 0 || bytes[p - 1] == b'\n')
                && matches!(bytes.get(p + key.len()), Some(b'\n' | b'\r'))
        }) else {
            continue;
        };
        let line = line_of(bytes, &bytes[pos..]) + 1;
        let mut start = pos + key.len();
        while start < bytes.len() && (bytes[start] == b'\r' || bytes[start] == b'\n') {
            start += 1;
        }
        let counts: Option<[u64; 4]> = if binary {
            let mut c = [0u64; 4];
            let mut ok = true;
            for (k, ck) in c.iter_mut().enumerate() {
                let a = start + k * size_t;
                match bytes.get(a..a + size_t) {
                    Some(raw) if size_t == 8 => {
                        *ck = u64::from_le_bytes(raw.try_into().expect("8 bytes"))
                    }
                    Some(raw) if size_t == 4 => {
                        *ck = u64::from(u32::from_le_bytes(raw.try_into().expect("4 bytes")))
                    }
                    _ => ok = false,
                }
            }
            ok.then_some(c)
        } else {
            let end = bytes[start..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |p| start + p);
            std::str::from_utf8(&bytes[start..end]).ok().and_then(|l| {
                let v: Vec<u64> = l
                    .split_ascii_whitespace()
                    .map(|t| t.parse().ok())
                    .collect::<Option<_>>()?;
                <[u64; 4]>::try_from(v).ok()
            })
        };
        let Some([blocks, items, _, _]) = counts else {
            continue;
        };
        let remaining = (bytes.len() - start) as u64;
        let (per_item, per_block) = if binary {
            (item_binary as u64, 12 + size_t as u64)
        } else {
            (item_ascii as u64, 8)
        };
        let key = String::from_utf8_lossy(key);
        if items == 0 || blocks == 0 {
            return Err(FemError::Gmsh(format!(
                "line {line}: {key} header declares {blocks} blocks and {items} {what}, expected \
                 at least one of each"
            )));
        }
        for (count, each, name) in [(items, per_item, what), (blocks, per_block, "blocks")] {
            if count.saturating_mul(each) > remaining {
                return Err(FemError::Gmsh(format!(
                    "line {line}: {key} header declares {count} {name}, which need at least {each} \
                     bytes each, but only {remaining} bytes follow (truncated or corrupt file)"
                )));
            }
        }
    }
    Ok(())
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
        check_declared_counts(bytes)?;
        // mshio is a third-party parser: a panic inside it (e.g. an arithmetic overflow on a
        // corrupt header in a debug build) must still come back as an error.
        let parsed = std::panic::catch_unwind(|| mshio::parse_msh_bytes(bytes)).map_err(|_| {
            FemError::Gmsh(
                "the MSH parser failed on this file (corrupt or unsupported content)".into(),
            )
        })?;
        let msh = parsed.map_err(|err| {
            let (line, what) = match err.backtrace.first() {
                Some((rest, kind)) => (line_of(bytes, rest), kind.to_string()),
                None => (0, "unknown parse error".to_string()),
            };
            let context: Vec<String> = err
                .backtrace
                .iter()
                .filter_map(|(_, k)| k.context().map(|c| c.to_string()))
                .collect();
            if context.is_empty() {
                FemError::Gmsh(format!("line {line}: {what}"))
            } else {
                FemError::Gmsh(format!("line {line}: {what} (in {})", context.join(" / ")))
            }
        })?;
        let names = physical_names(bytes);
        let nodes_sec = msh
            .data
            .nodes
            .as_ref()
            .ok_or_else(|| FemError::Gmsh("no $Nodes section, expected one".into()))?;
        let elems_sec = msh
            .data
            .elements
            .as_ref()
            .ok_or_else(|| FemError::Gmsh("no $Elements section, expected one".into()))?;

        let nodes_line = section_line(bytes, b"$Nodes");
        let elements_line = section_line(bytes, b"$Elements");
        let block_nodes: usize = nodes_sec.node_blocks.iter().map(|b| b.nodes.len()).sum();
        if block_nodes as u64 != nodes_sec.num_nodes {
            return Err(FemError::Gmsh(format!(
                "line {nodes_line}: $Nodes header declares {} nodes, its blocks hold {block_nodes}",
                nodes_sec.num_nodes
            )));
        }
        let block_elements: usize = elems_sec
            .element_blocks
            .iter()
            .map(|b| b.elements.len())
            .sum();
        if block_elements as u64 != elems_sec.num_elements {
            return Err(FemError::Gmsh(format!(
                "line {elements_line}: $Elements header declares {} elements, its blocks hold \
                 {block_elements}",
                elems_sec.num_elements
            )));
        }

        // nodes and tag map
        let mut nodes = Vec::new();
        let mut tag_to_index: HashMap<u64, usize> = HashMap::new();
        let mut next_tag = nodes_sec.min_node_tag;
        for block in &nodes_sec.node_blocks {
            let base = nodes.len();
            let mut tags = vec![0u64; block.nodes.len()];
            match &block.node_tags {
                Some(map) => {
                    for (&tag, &i) in map {
                        tags[i] = tag;
                    }
                }
                None => {
                    for t in tags.iter_mut() {
                        *t = next_tag;
                        next_tag = next_tag.wrapping_add(1);
                    }
                }
            }
            for (i, &tag) in tags.iter().enumerate() {
                if tag_to_index.insert(tag, base + i).is_some() {
                    return Err(FemError::Gmsh(format!(
                        "line {nodes_line}: node tag {tag} is defined twice, expected unique tags"
                    )));
                }
                let n = &block.nodes[i];
                if !(n.x.is_finite() && n.y.is_finite() && n.z.is_finite()) {
                    return Err(FemError::Gmsh(format!(
                        "line {nodes_line}: node tag {tag} has coordinates ({}, {}, {}), expected \
                         finite values in m",
                        n.x, n.y, n.z
                    )));
                }
            }
            for n in &block.nodes {
                let xyz = [n.x, n.y, n.z];
                nodes.push(SVector::<f64, D>::from_fn(|i, _| xyz[i]));
            }
        }

        // physical tags of entities
        let mut entity_physicals: HashMap<(i32, i32), Vec<i32>> = HashMap::new();
        if let Some(ent) = &msh.data.entities {
            for p in &ent.points {
                entity_physicals.insert((0, p.tag), p.physical_tags.clone());
            }
            for c in &ent.curves {
                entity_physicals.insert((1, c.tag), c.physical_tags.clone());
            }
            for s in &ent.surfaces {
                entity_physicals.insert((2, s.tag), s.physical_tags.clone());
            }
            for v in &ent.volumes {
                entity_physicals.insert((3, v.tag), v.physical_tags.clone());
            }
        }
        let set_name = |dim: i32, tag: i32| {
            names
                .get(&(dim, tag))
                .cloned()
                .unwrap_or_else(|| format!("physical_{dim}_{tag}"))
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
        let lookup = |element_tag: u64, tag: u64| {
            tag_to_index.get(&tag).copied().ok_or_else(|| {
                FemError::Gmsh(format!(
                    "element tag {element_tag} refers to node tag {tag}, which is not in $Nodes"
                ))
            })
        };
        for block in &elems_sec.element_blocks {
            let dim = block.entity_dim;
            let physicals = entity_physicals
                .get(&(dim, block.entity_tag))
                .cloned()
                .unwrap_or_default();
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
                    let mut conn = Vec::with_capacity(npe);
                    for &t in &el.nodes {
                        conn.push(lookup(el.element_tag, t)?);
                    }
                    if conn.len() != npe {
                        return Err(FemError::Gmsh(format!(
                            "element tag {} has {} nodes, expected {npe}",
                            el.element_tag,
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
                    element_tags.push(el.element_tag);
                    for &p in &physicals {
                        element_sets.entry(set_name(dim, p)).or_default().push(e);
                        node_sets.entry(set_name(dim, p)).or_default().extend(&conn);
                    }
                }
            } else if !physicals.is_empty() {
                for el in &block.elements {
                    let mut conn = Vec::with_capacity(el.nodes.len());
                    for &t in &el.nodes {
                        conn.push(lookup(el.element_tag, t)?);
                    }
                    for &p in &physicals {
                        node_sets.entry(set_name(dim, p)).or_default().extend(&conn);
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
