//! Malformed Gmsh meshes must give a clean error that names the line, element, node or section,
//! never a panic or an allocation sized by a corrupt count. The shared generator of the `gmsh`
//! crate (`gmsh::testing`) produces a few hundred broken MSH 4.1 files (ASCII and binary) from
//! valid quadrilateral and hexahedron meshes: truncations, wrong node tags, negative and huge
//! counts, NaN coordinates, inverted and degenerate elements, missing sections and garbage bytes.

use fem::Mesh;
use gmsh::testing::{check_valid_meshes, fuzz_malformed, Kind, Summary};

const KINDS: [Kind; 2] = [Kind::Quad, Kind::Hex];

fn summary<const D: usize>(m: Mesh<D>) -> Summary {
    let measure = (0..m.n_elements())
        .map(|e| {
            let x: Vec<_> = m.element_nodes(e).iter().map(|&n| m.nodes()[n]).collect();
            fem::ElementKinematics::<D>::new(e, &x).unwrap().volume
        })
        .sum();
    Summary {
        n_nodes: m.n_nodes(),
        n_elements: m.n_elements(),
        nodes: m.nodes().iter().flat_map(|x| x.iter().copied()).collect(),
        inlet: m.node_set("inlet").map_or(0, |s| s.len()),
        measure,
    }
}

fn read(kind: Kind, bytes: &[u8]) -> Result<Summary, String> {
    match kind {
        Kind::Quad => Mesh::<2>::from_msh_bytes(bytes).map(summary),
        _ => Mesh::<3>::from_msh_bytes(bytes).map(summary),
    }
    .map_err(|e| e.to_string())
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
