//! Malformed Gmsh meshes must give a clean error that names the line, element, node or section,
//! never a panic or an allocation sized by a corrupt count. The shared generator of the `gmsh`
//! crate (`gmsh::testing`) produces a few hundred broken MSH 4.1 files (ASCII and binary) from
//! valid triangle, quad and tetrahedron meshes: truncations, wrong node tags, negative and huge
//! counts, NaN coordinates, inverted and degenerate elements, missing sections and garbage bytes.

use darcy::read_msh;
use gmsh::testing::{check_valid_meshes, fuzz_malformed, Kind, Summary};

const KINDS: [Kind; 3] = [Kind::Tri, Kind::Quad, Kind::Tet];

fn read(_kind: Kind, bytes: &[u8]) -> Result<Summary, String> {
    let m = read_msh(bytes).map_err(|e| e.to_string())?;
    Ok(Summary {
        n_nodes: m.node_count(),
        n_elements: m.element_count(),
        nodes: m.nodes.iter().flatten().copied().collect(),
        inlet: m.node_set("inlet").map_or(0, |s| s.len()),
        measure: m.total_measure().map_err(|e| e.to_string())?,
    })
}

#[test]
fn valid_meshes_are_read() {
    check_valid_meshes(&KINDS, read);
}

#[test]
fn fuzzed_meshes_give_located_errors() {
    let cases = fuzz_malformed(&KINDS, read);
    assert!(cases >= 300, "only {cases} cases");
}
