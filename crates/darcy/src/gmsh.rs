//! Gmsh `.msh` 4.1 reader (ASCII and binary, through `mshio`) with physical groups.
//!
//! The domain is made of the elements of the highest dimension present (triangles/quads for
//! shells, tetrahedra for volumes). Every physical group becomes a node set (the nodes of its
//! elements, of any dimension: points and lines name inlets and vents); physical groups of the
//! domain dimension also become element sets (preform zones, race-tracking channels). Groups
//! are named by `$PhysicalNames`, or `physical{tag}` when unnamed.

use std::collections::{BTreeMap, HashMap};

use mshio::mshfile::ElementType;

use crate::{DarcyError, Element, Mesh};

/// Reads a mesh from the bytes of a `.msh` 4.1 file. Thickness is 1 m for every element; set
/// `mesh.thickness` afterwards for shells.
pub fn read_msh(bytes: &[u8]) -> Result<Mesh, DarcyError> {
    let names = physical_names(bytes)?;
    check_declared_counts(bytes)?;
    // mshio is a third-party parser: a panic inside it (e.g. an arithmetic overflow on a
    // corrupt header in a debug build) must still come back as an error.
    let parsed = std::panic::catch_unwind(|| mshio::parse_msh_bytes(bytes)).map_err(|_| {
        DarcyError::MeshFormat {
            line: 0,
            message: "the MSH parser failed on this file (corrupt or unsupported content)".into(),
        }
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
        let message = if context.is_empty() {
            what
        } else {
            format!("{what} (in {})", context.join(" / "))
        };
        DarcyError::MeshFormat { line, message }
    })?;
    let last_line = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
    let nodes_section = msh
        .data
        .nodes
        .as_ref()
        .ok_or_else(|| DarcyError::MeshFormat {
            line: last_line,
            message: "no $Nodes section".into(),
        })?;
    let elements_section = msh
        .data
        .elements
        .as_ref()
        .ok_or_else(|| DarcyError::MeshFormat {
            line: last_line,
            message: "no $Elements section".into(),
        })?;

    // Physical tags per (dim, entity tag).
    let mut entity_groups: HashMap<(i32, i32), Vec<i32>> = HashMap::new();
    if let Some(ent) = &msh.data.entities {
        for p in &ent.points {
            entity_groups.insert((0, p.tag), p.physical_tags.clone());
        }
        for c in &ent.curves {
            entity_groups.insert((1, c.tag), c.physical_tags.clone());
        }
        for s in &ent.surfaces {
            entity_groups.insert((2, s.tag), s.physical_tags.clone());
        }
        for v in &ent.volumes {
            entity_groups.insert((3, v.tag), v.physical_tags.clone());
        }
    }

    let nodes_line = section_line(bytes, b"$Nodes");
    let elements_line = section_line(bytes, b"$Elements");
    let block_nodes: usize = nodes_section
        .node_blocks
        .iter()
        .map(|b| b.nodes.len())
        .sum();
    if block_nodes as u64 != nodes_section.num_nodes {
        return Err(DarcyError::MeshFormat {
            line: nodes_line,
            message: format!(
                "$Nodes header declares {} nodes, its blocks hold {block_nodes}",
                nodes_section.num_nodes
            ),
        });
    }
    let block_elements: usize = elements_section
        .element_blocks
        .iter()
        .map(|b| b.elements.len())
        .sum();
    if block_elements as u64 != elements_section.num_elements {
        return Err(DarcyError::MeshFormat {
            line: elements_line,
            message: format!(
                "$Elements header declares {} elements, its blocks hold {block_elements}",
                elements_section.num_elements
            ),
        });
    }

    // Nodes: tag -> index.
    let mut coords = Vec::new();
    let mut node_index: HashMap<u64, usize> = HashMap::new();
    let sparse = nodes_section
        .node_blocks
        .iter()
        .any(|b| b.node_tags.is_some());
    let mut next_tag = nodes_section.min_node_tag;
    // mshio drops contiguous node tags; in ASCII files read them back (binary files are taken
    // to list contiguous tags in increasing order, as Gmsh writes them).
    let ascii_tags = if msh.header.file_type == 0 {
        ascii_node_tags(bytes).filter(|t| {
            t.len() == nodes_section.node_blocks.len()
                && t.iter()
                    .zip(&nodes_section.node_blocks)
                    .all(|(a, b)| a.len() == b.nodes.len())
        })
    } else {
        None
    };
    for (b, block) in nodes_section.node_blocks.iter().enumerate() {
        let mut tags = vec![0u64; block.nodes.len()];
        match (&block.node_tags, &ascii_tags) {
            (Some(map), _) => {
                for (&tag, &k) in map {
                    tags[k] = tag;
                }
            }
            (None, Some(all)) => tags.copy_from_slice(&all[b]),
            (None, None) => {
                for t in tags.iter_mut() {
                    *t = next_tag;
                    next_tag = next_tag.wrapping_add(1);
                }
            }
        }
        if sparse && block.node_tags.is_none() {
            return Err(DarcyError::MeshFormat {
                line: 0,
                message: "node block without tags in a sparse-tagged file".into(),
            });
        }
        for (node, tag) in block.nodes.iter().zip(tags) {
            if !(node.x.is_finite() && node.y.is_finite() && node.z.is_finite()) {
                return Err(DarcyError::MeshFormat {
                    line: nodes_line,
                    message: format!(
                        "node tag {tag} has coordinates ({}, {}, {}), expected finite values in m",
                        node.x, node.y, node.z
                    ),
                });
            }
            if node_index.insert(tag, coords.len()).is_some() {
                return Err(DarcyError::MeshFormat {
                    line: 0,
                    message: format!("node tag {tag} defined twice"),
                });
            }
            coords.push([node.x, node.y, node.z]);
        }
    }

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
    for block in &elements_section.element_blocks {
        match dim_of(block.element_type) {
            Some(d) => domain_dim = domain_dim.max(d),
            None => {
                let tag = block.elements.first().map(|e| e.element_tag).unwrap_or(0);
                return Err(DarcyError::MeshElement { element_tag: tag, message: format!("unsupported element type {:?} (expected point, line2, tri3, quad4 or tet4)", block.element_type) });
            }
        }
    }
    if domain_dim < 2 {
        return Err(DarcyError::MeshFormat {
            line: last_line,
            message: "no triangle, quadrilateral or tetrahedron elements".into(),
        });
    }

    let group_name = |dim: i32, tag: i32| {
        names
            .get(&(dim, tag))
            .cloned()
            .unwrap_or_else(|| format!("physical{tag}"))
    };
    let mut elements = Vec::new();
    let mut element_tags = Vec::new();
    let mut node_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    let mut element_sets: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for block in &elements_section.element_blocks {
        let dim = dim_of(block.element_type).expect("checked above");
        let groups = entity_groups
            .get(&(block.entity_dim, block.entity_tag))
            .cloned()
            .unwrap_or_default();
        let needed = match block.element_type {
            ElementType::Pnt => 1,
            ElementType::Lin2 => 2,
            ElementType::Tri3 => 3,
            _ => 4,
        };
        for el in &block.elements {
            if el.nodes.len() < needed {
                return Err(DarcyError::MeshElement {
                    element_tag: el.element_tag,
                    message: format!("has {} nodes, expected {needed}", el.nodes.len()),
                });
            }
            let mut ids = [0usize; 4];
            for (k, tag) in el.nodes.iter().take(needed).enumerate() {
                ids[k] = *node_index.get(tag).ok_or_else(|| DarcyError::MeshElement {
                    element_tag: el.element_tag,
                    message: format!("refers to node tag {tag}, which is not defined in $Nodes"),
                })?;
            }
            for &g in &groups {
                node_sets
                    .entry(group_name(block.entity_dim, g))
                    .or_default()
                    .extend_from_slice(&ids[..needed]);
            }
            if dim == domain_dim {
                let e = elements.len();
                elements.push(match block.element_type {
                    ElementType::Tri3 => Element::tri3(ids[0], ids[1], ids[2]),
                    ElementType::Qua4 => Element::quad4(ids[0], ids[1], ids[2], ids[3]),
                    _ => Element::tet4(ids[0], ids[1], ids[2], ids[3]),
                });
                element_tags.push(el.element_tag);
                for &g in &groups {
                    element_sets
                        .entry(group_name(block.entity_dim, g))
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
    let mut mesh = Mesh::new(coords, elements, vec![1.0; ne]);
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

/// Node tags per node block of an ASCII `$Nodes` section (None if it cannot be read).
fn ascii_node_tags(bytes: &[u8]) -> Option<Vec<Vec<u64>>> {
    let key = b"$Nodes";
    let start = bytes.windows(key.len()).position(|w| w == key)? + key.len();
    let end = start + bytes[start..].windows(9).position(|w| w == b"$EndNodes")?;
    let text = std::str::from_utf8(&bytes[start..end]).ok()?;
    let mut it = text.split_ascii_whitespace();
    let mut next = || it.next().and_then(|t| t.parse::<f64>().ok());
    let blocks = next()? as usize;
    for _ in 0..3 {
        next()?;
    }
    let mut out = Vec::with_capacity(blocks);
    for _ in 0..blocks {
        let dim = next()? as usize;
        let _entity = next()?;
        let parametric = next()? != 0.0;
        let n = next()? as usize;
        let tags: Vec<u64> = (0..n)
            .map(|_| next().map(|t| t as u64))
            .collect::<Option<_>>()?;
        let per_node = 3 + if parametric { dim } else { 0 };
        for _ in 0..n.checked_mul(per_node)? {
            next()?;
        }
        out.push(tags);
    }
    Some(out)
}

/// 1-based line of the first `key` (a section name) in `bytes`, 0 if absent.
fn section_line(bytes: &[u8], key: &[u8]) -> usize {
    match bytes.windows(key.len()).position(|w| w == key) {
        Some(p) => line_of(bytes, &bytes[p..]),
        None => 0,
    }
}

/// Checks the counts in the `$Nodes` and `$Elements` headers against the bytes that follow,
/// before the parser sees them: a count that cannot fit in the rest of the file (a corrupt or
/// hostile header) is refused here instead of driving allocations, and zero counts (which the
/// parser does not expect) are refused with a clear message. Files whose header cannot be read
/// are left to the parser, which reports them.
fn check_declared_counts(bytes: &[u8]) -> Result<(), DarcyError> {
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
        let line = line_of(bytes, &bytes[pos..]);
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
            return Err(DarcyError::MeshFormat {
                line: line + 1,
                message: format!(
                    "{key} header declares {blocks} blocks and {items} {what}, expected at least one of each"
                ),
            });
        }
        for (count, each, name) in [(items, per_item, what), (blocks, per_block, "blocks")] {
            if count.saturating_mul(each) > remaining {
                return Err(DarcyError::MeshFormat {
                    line: line + 1,
                    message: format!(
                        "{key} header declares {count} {name}, which need at least {each} bytes each, \
                         but only {remaining} bytes follow (truncated or corrupt file)"
                    ),
                });
            }
        }
    }
    Ok(())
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

/// 1-based line number of the position where `rest` starts inside `bytes`.
fn line_of(bytes: &[u8], rest: &[u8]) -> usize {
    let offset = bytes.len().saturating_sub(rest.len());
    bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1
}

/// `$PhysicalNames` (always ASCII): (dim, tag) -> name.
fn physical_names(bytes: &[u8]) -> Result<HashMap<(i32, i32), String>, DarcyError> {
    let mut out = HashMap::new();
    let key = b"$PhysicalNames";
    let Some(start) = bytes.windows(key.len()).position(|w| w == key) else {
        return Ok(out);
    };
    let first_line = line_of(bytes, &bytes[start..]);
    let text = String::from_utf8_lossy(&bytes[start..]);
    let mut lines = text.lines().skip(1);
    let count: usize = lines
        .next()
        .and_then(|l| l.trim().parse().ok())
        .ok_or_else(|| DarcyError::MeshFormat {
            line: first_line + 1,
            message: "expected the number of physical names".into(),
        })?;
    for k in 0..count {
        let line_no = first_line + 2 + k;
        let line = lines.next().ok_or_else(|| DarcyError::MeshFormat {
            line: line_no,
            message: format!("truncated $PhysicalNames: {k} of {count} names"),
        })?;
        let mut it = line.trim().splitn(3, ' ');
        let bad = || DarcyError::MeshFormat {
            line: line_no,
            message: format!("expected `dim tag \"name\"`, found `{line}`"),
        };
        let dim: i32 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let tag: i32 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let name = it
            .next()
            .ok_or_else(bad)?
            .trim()
            .trim_matches('"')
            .to_string();
        out.insert((dim, tag), name);
    }
    Ok(out)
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
