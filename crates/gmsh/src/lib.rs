//! Gmsh `.msh` 4.1 reader shared by the mesh-based solvers (the Darcy CV/FE mesh, the explicit FE
//! mesh): ASCII and binary files through the `mshio` parser, hardened against malformed input.
//!
//! [`read_msh`] returns the nodes in file order, every element block with its element type, the
//! physical tags of its entity and its elements' nodes as indices into the node list, and the
//! `$PhysicalNames`. What a solver accepts (which element types, which orientation, which
//! dimension) is its own business: this crate only guarantees that what it returns is
//! consistent (every node index valid, finite coordinates, unique node tags, header counts
//! matching the blocks) and that a corrupt or hostile file is an error naming the line, the
//! section or the element, never a panic or an allocation sized by a corrupt count.

use std::collections::HashMap;

pub use mshio::mshfile::ElementType;

#[cfg(feature = "testing")]
pub mod testing;

/// Why a file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GmshError {
    /// The file is not a readable MSH 4.1 file (truncated, unsupported, a bad section...);
    /// `line` is 1-based (0 when no line applies).
    #[error("line {line}: {message}")]
    Format { line: usize, message: String },
    /// An element is invalid (e.g. it refers to an undefined node tag).
    #[error("element tag {element_tag}: {message}")]
    Element { element_tag: u64, message: String },
}

/// One element: its Gmsh tag and its nodes as indices into [`MshMesh::nodes`].
#[derive(Debug, Clone, PartialEq)]
pub struct MshElement {
    pub tag: u64,
    pub nodes: Vec<usize>,
}

/// A block of elements of one type on one geometric entity.
#[derive(Debug, Clone, PartialEq)]
pub struct ElementBlock {
    /// Dimension of the entity (0 points, 1 curves, 2 surfaces, 3 volumes).
    pub dim: i32,
    pub entity_tag: i32,
    pub element_type: ElementType,
    /// Physical tags of the entity (from `$Entities`; empty without it).
    pub physical_tags: Vec<i32>,
    pub elements: Vec<MshElement>,
}

/// The content of a `.msh` file.
#[derive(Debug, Clone, PartialEq)]
pub struct MshMesh {
    /// Node coordinates (m) in file order.
    pub nodes: Vec<[f64; 3]>,
    /// Gmsh tag of each node.
    pub node_tags: Vec<u64>,
    pub blocks: Vec<ElementBlock>,
    /// `$PhysicalNames`: (dim, tag) -> name.
    pub physical_names: HashMap<(i32, i32), String>,
    /// 1-based lines of the `$Nodes` and `$Elements` keywords and of the file's end.
    pub nodes_line: usize,
    pub elements_line: usize,
    pub last_line: usize,
}

impl MshMesh {
    /// The name of physical group (dim, tag), or `None` when `$PhysicalNames` does not name it.
    pub fn physical_name(&self, dim: i32, tag: i32) -> Option<&str> {
        self.physical_names.get(&(dim, tag)).map(String::as_str)
    }

    /// Highest dimension of the element blocks (0 without elements).
    pub fn max_dim(&self) -> i32 {
        self.blocks.iter().map(|b| b.dim).max().unwrap_or(0)
    }
}

/// Reads the bytes of a `.msh` 4.1 file (ASCII or binary).
pub fn read_msh(bytes: &[u8]) -> Result<MshMesh, GmshError> {
    let physical_names = physical_names(bytes)?;
    check_declared_counts(bytes)?;
    // mshio is a third-party parser: a panic inside it (e.g. an arithmetic overflow on a
    // corrupt header in a debug build) must still come back as an error.
    let parsed = std::panic::catch_unwind(|| mshio::parse_msh_bytes(bytes)).map_err(|_| {
        GmshError::Format {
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
        GmshError::Format { line, message }
    })?;
    let last_line = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
    let nodes_section = msh.data.nodes.as_ref().ok_or_else(|| GmshError::Format {
        line: last_line,
        message: "no $Nodes section, expected one".into(),
    })?;
    let elements_section = msh
        .data
        .elements
        .as_ref()
        .ok_or_else(|| GmshError::Format {
            line: last_line,
            message: "no $Elements section, expected one".into(),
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
        return Err(GmshError::Format {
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
        return Err(GmshError::Format {
            line: elements_line,
            message: format!(
                "$Elements header declares {} elements, its blocks hold {block_elements}",
                elements_section.num_elements
            ),
        });
    }

    // Nodes: tag -> index.
    let mut nodes = Vec::with_capacity(block_nodes);
    let mut node_tags = Vec::with_capacity(block_nodes);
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
            return Err(GmshError::Format {
                line: nodes_line,
                message: "node block without tags in a sparse-tagged file".into(),
            });
        }
        for (node, tag) in block.nodes.iter().zip(tags) {
            if !(node.x.is_finite() && node.y.is_finite() && node.z.is_finite()) {
                return Err(GmshError::Format {
                    line: nodes_line,
                    message: format!(
                        "node tag {tag} has coordinates ({}, {}, {}), expected finite values in m",
                        node.x, node.y, node.z
                    ),
                });
            }
            if node_index.insert(tag, nodes.len()).is_some() {
                return Err(GmshError::Format {
                    line: nodes_line,
                    message: format!("node tag {tag} is defined twice, expected unique tags"),
                });
            }
            nodes.push([node.x, node.y, node.z]);
            node_tags.push(tag);
        }
    }

    let mut blocks = Vec::with_capacity(elements_section.element_blocks.len());
    for block in &elements_section.element_blocks {
        let mut elements = Vec::with_capacity(block.elements.len());
        for el in &block.elements {
            let ids = el
                .nodes
                .iter()
                .map(|tag| {
                    node_index
                        .get(tag)
                        .copied()
                        .ok_or_else(|| GmshError::Element {
                            element_tag: el.element_tag,
                            message: format!(
                                "refers to node tag {tag}, which is not defined in $Nodes"
                            ),
                        })
                })
                .collect::<Result<Vec<usize>, _>>()?;
            elements.push(MshElement {
                tag: el.element_tag,
                nodes: ids,
            });
        }
        blocks.push(ElementBlock {
            dim: block.entity_dim,
            entity_tag: block.entity_tag,
            element_type: block.element_type,
            physical_tags: entity_groups
                .get(&(block.entity_dim, block.entity_tag))
                .cloned()
                .unwrap_or_default(),
            elements,
        });
    }
    Ok(MshMesh {
        nodes,
        node_tags,
        blocks,
        physical_names,
        nodes_line,
        elements_line,
        last_line,
    })
}

/// Reads a `.msh` 4.1 file from disk.
pub fn read_msh_file(path: &std::path::Path) -> Result<MshMesh, GmshError> {
    let bytes = std::fs::read(path).map_err(|e| GmshError::Format {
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
fn check_declared_counts(bytes: &[u8]) -> Result<(), GmshError> {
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
            return Err(GmshError::Format {
                line: line + 1,
                message: format!(
                    "{key} header declares {blocks} blocks and {items} {what}, expected at least one of each"
                ),
            });
        }
        for (count, each, name) in [(items, per_item, what), (blocks, per_block, "blocks")] {
            if count.saturating_mul(each) > remaining {
                return Err(GmshError::Format {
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
fn physical_names(bytes: &[u8]) -> Result<HashMap<(i32, i32), String>, GmshError> {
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
        .ok_or_else(|| GmshError::Format {
            line: first_line + 1,
            message: "expected the number of physical names".into(),
        })?;
    for k in 0..count {
        let line_no = first_line + 2 + k;
        let line = lines.next().ok_or_else(|| GmshError::Format {
            line: line_no,
            message: format!("truncated $PhysicalNames: {k} of {count} names"),
        })?;
        let mut it = line.trim().splitn(3, ' ');
        let bad = || GmshError::Format {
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

    /// Two triangles on the unit square; node tags listed out of order (4 before 2, 3).
    const SQUARE: &str = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n2 3 \"preform\"\n$EndPhysicalNames\n$Entities\n0 0 1 0\n1 0 0 0 1 1 0 1 3 0\n$EndEntities\n$Nodes\n2 4 1 4\n2 1 0 2\n1\n4\n0 0 0\n0 1 0\n2 1 0 2\n2\n3\n1 0 0\n1 1 0\n$EndNodes\n$Elements\n1 2 1 2\n2 1 2 2\n1 1 2 3\n2 1 3 4\n$EndElements\n";

    #[test]
    fn reads_nodes_blocks_and_groups() {
        let m = read_msh(SQUARE.as_bytes()).unwrap();
        assert_eq!(m.node_tags, vec![1, 4, 2, 3]);
        assert_eq!(m.nodes[1], [0.0, 1.0, 0.0]);
        assert_eq!(m.blocks.len(), 1);
        let b = &m.blocks[0];
        assert_eq!((b.dim, b.element_type), (2, ElementType::Tri3));
        assert_eq!(b.physical_tags, vec![3]);
        assert_eq!(m.physical_name(2, 3), Some("preform"));
        // Element 2 = tags (1, 3, 4) -> indices (0, 3, 1).
        assert_eq!(b.elements[1].nodes, vec![0, 3, 1]);
        assert_eq!(m.max_dim(), 2);
    }

    #[test]
    fn undefined_node_tag_names_the_element() {
        let bad = SQUARE.replace("2 1 3 4\n$EndElements", "2 1 3 9\n$EndElements");
        let e = read_msh(bad.as_bytes()).unwrap_err();
        assert_eq!(
            e,
            GmshError::Element {
                element_tag: 2,
                message: "refers to node tag 9, which is not defined in $Nodes".into()
            }
        );
    }

    #[test]
    fn truncated_and_duplicate_tags_name_a_line() {
        let cut = &SQUARE.as_bytes()[..SQUARE.find("$Elements").unwrap()];
        assert!(matches!(read_msh(cut), Err(GmshError::Format { .. })));
        let dup = SQUARE.replace("2\n3\n1 0 0", "2\n2\n1 0 0");
        let e = read_msh(dup.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("node tag 2 is defined twice"), "{e}");
        assert!(e.starts_with("line 12"), "{e}");
    }
}
