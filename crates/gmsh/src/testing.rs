//! Generators of valid and malformed Gmsh MSH 4.1 files (ASCII and binary) for the fuzz tests
//! of the mesh readers built on this crate (the Darcy and FE meshes): a deterministic seeded
//! generator turns valid triangle, quadrilateral, tetrahedron and hexahedron meshes into a few
//! hundred broken files. Each reader's test passes a closure that reads the bytes into a
//! [`Summary`] (or an error message); the checks here are the same for every reader.

use std::panic::{catch_unwind, AssertUnwindSafe};

/// What the fuzz checks need of a mesh a reader accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub n_nodes: usize,
    pub n_elements: usize,
    /// Node coordinates, flattened.
    pub nodes: Vec<f64>,
    /// Number of nodes in the node set "inlet".
    pub inlet: usize,
    /// Total area (2D) or volume (3D) of the domain elements.
    pub measure: f64,
}

/// Reads `bytes`, turning a panic into a test failure with the case name.
fn read_checked(
    read: &impl Fn(Kind, &[u8]) -> Result<Summary, String>,
    kind: Kind,
    case: &str,
    bytes: &[u8],
) -> Result<Summary, String> {
    match catch_unwind(AssertUnwindSafe(|| read(kind, bytes))) {
        Ok(r) => r,
        Err(_) => panic!("the reader panicked on case `{case}`"),
    }
}

/// xorshift64* (Vigna 2016): deterministic pseudo-random numbers for the fuzzer.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Kind {
    /// 3-node triangles (2D shell).
    Tri,
    /// 4-node quadrilaterals (2D).
    Quad,
    /// 4-node tetrahedra.
    Tet,
    /// 8-node hexahedra.
    Hex,
}

/// A valid mesh: nodes (tags 1..), one domain block, one boundary line/triangle block.
pub struct Spec {
    pub kind: Kind,
    pub nodes: Vec<[f64; 3]>,
    /// Node tags (1-based) of the domain elements.
    pub elements: Vec<Vec<u64>>,
    /// Node tags of the boundary facets on x = 0 (lines in 2D, triangles for tets,
    /// quadrilaterals for hexahedra), group "inlet".
    pub boundary: Vec<Vec<u64>>,
}

/// A valid unit-square (2D) or 1 x 1 x 0.5 box (3D) mesh of n x n (x 1) cells.
pub fn spec(kind: Kind, n: usize) -> Spec {
    let mut nodes = Vec::new();
    let mut elements = Vec::new();
    let mut boundary = Vec::new();
    let nz = if matches!(kind, Kind::Tet | Kind::Hex) {
        1
    } else {
        0
    };
    let id = |i: usize, j: usize, k: usize| (1 + i + (n + 1) * (j + (n + 1) * k)) as u64;
    for k in 0..=nz {
        for j in 0..=n {
            for i in 0..=n {
                nodes.push([i as f64 / n as f64, j as f64 / n as f64, k as f64 * 0.5]);
            }
        }
    }
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (
                id(i, j, 0),
                id(i + 1, j, 0),
                id(i + 1, j + 1, 0),
                id(i, j + 1, 0),
            );
            match kind {
                Kind::Tri => {
                    elements.push(vec![a, b, c]);
                    elements.push(vec![a, c, d]);
                }
                Kind::Quad => elements.push(vec![a, b, c, d]),
                Kind::Hex => {
                    let (e, f, g, h) = (
                        id(i, j, 1),
                        id(i + 1, j, 1),
                        id(i + 1, j + 1, 1),
                        id(i, j + 1, 1),
                    );
                    elements.push(vec![a, b, c, d, e, f, g, h]);
                }
                Kind::Tet => {
                    let (e, f, g, h) = (
                        id(i, j, 1),
                        id(i + 1, j, 1),
                        id(i + 1, j + 1, 1),
                        id(i, j + 1, 1),
                    );
                    // Six positive tetrahedra around the diagonal a-g of the cube.
                    for [p, q, r] in [
                        [b, c, g],
                        [c, d, g],
                        [d, h, g],
                        [h, e, g],
                        [e, f, g],
                        [f, b, g],
                    ] {
                        elements.push(vec![a, p, q, r]);
                    }
                }
            }
        }
    }
    for j in 0..n {
        match kind {
            Kind::Tet => boundary.push(vec![id(0, j, 0), id(0, j + 1, 0), id(0, j, 1)]),
            Kind::Hex => boundary.push(vec![
                id(0, j, 0),
                id(0, j + 1, 0),
                id(0, j + 1, 1),
                id(0, j, 1),
            ]),
            _ => boundary.push(vec![id(0, j, 0), id(0, j + 1, 0)]),
        }
    }
    let mut s = Spec {
        kind,
        nodes,
        elements,
        boundary,
    };
    // Orient every tetrahedron positively (the corner order above is not always).
    if kind == Kind::Tet {
        for el in &mut s.elements {
            let x: Vec<[f64; 3]> = el.iter().map(|&t| s.nodes[t as usize - 1]).collect();
            let d = |a: usize| [x[a][0] - x[0][0], x[a][1] - x[0][1], x[a][2] - x[0][2]];
            let (u, v, w) = (d(1), d(2), d(3));
            let det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
                + u[2] * (v[0] * w[1] - v[1] * w[0]);
            if det < 0.0 {
                el.swap(1, 2);
            }
        }
    }
    s
}

/// (domain dimension, domain element type, boundary element type) in Gmsh numbering.
pub fn types(kind: Kind) -> (i32, i32, i32) {
    match kind {
        Kind::Tri => (2, 2, 1),
        Kind::Quad => (2, 3, 1),
        Kind::Tet => (3, 4, 2),
        Kind::Hex => (3, 5, 3),
    }
}

fn names(kind: Kind) -> String {
    let (dim, _, _) = types(kind);
    format!(
        "$PhysicalNames\n2\n{} 1 \"inlet\"\n{dim} 2 \"preform\"\n$EndPhysicalNames\n",
        dim - 1
    )
}

/// ASCII MSH 4.1. Returns the text as lines.
pub fn ascii(s: &Spec) -> Vec<String> {
    let (dim, et, bt) = types(s.kind);
    let mut l: Vec<String> = Vec::new();
    l.extend(["$MeshFormat", "4.1 0 8", "$EndMeshFormat"].map(String::from));
    l.extend(names(s.kind).lines().map(String::from));
    l.push("$Entities".into());
    if dim == 2 {
        l.push("0 1 1 0".into());
        l.push("1 0 0 0 0 1 0 1 1 0".into());
        l.push("1 0 0 0 1 1 0 1 2 0".into());
    } else {
        l.push("0 0 1 1".into());
        l.push("1 0 0 0 0 1 1 1 1 0".into());
        l.push("1 0 0 0 1 1 1 1 2 0".into());
    }
    l.push("$EndEntities".into());
    let nn = s.nodes.len();
    l.push("$Nodes".into());
    l.push(format!("1 {nn} 1 {nn}"));
    l.push(format!("{dim} 1 0 {nn}"));
    for t in 1..=nn {
        l.push(t.to_string());
    }
    for x in &s.nodes {
        l.push(format!("{} {} {}", x[0], x[1], x[2]));
    }
    l.push("$EndNodes".into());
    let ne = s.elements.len() + s.boundary.len();
    l.push("$Elements".into());
    l.push(format!("2 {ne} 1 {ne}"));
    l.push(format!("{} 1 {bt} {}", dim - 1, s.boundary.len()));
    let mut tag = 1;
    for b in &s.boundary {
        l.push(format!("{tag} {}", join(b)));
        tag += 1;
    }
    l.push(format!("{dim} 1 {et} {}", s.elements.len()));
    for e in &s.elements {
        l.push(format!("{tag} {}", join(e)));
        tag += 1;
    }
    l.push("$EndElements".into());
    l
}

fn join(v: &[u64]) -> String {
    v.iter()
        .map(|t| t.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Lines joined into the bytes of a file.
pub fn text(lines: &[String]) -> Vec<u8> {
    let mut s = lines.join("\n");
    s.push('\n');
    s.into_bytes()
}

/// Byte offsets of interesting fields of a binary file.
pub struct Offsets {
    pub node_header: usize,
    pub node_block_count: usize,
    pub coords: usize,
    pub element_header: usize,
    pub domain_block_count: usize,
    pub first_domain_element: usize,
    pub nodes_section: (usize, usize),
    pub elements_section: (usize, usize),
}

/// Binary MSH 4.1 (little endian, 8-byte size_t) and the offsets of its fields.
pub fn binary(s: &Spec) -> (Vec<u8>, Offsets) {
    let (dim, et, bt) = types(s.kind);
    let mut b: Vec<u8> = Vec::new();
    fn st(b: &mut Vec<u8>, v: u64) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    fn int(b: &mut Vec<u8>, v: i32) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    fn dbl(b: &mut Vec<u8>, v: f64) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(b"$MeshFormat\n4.1 1 8\n");
    int(&mut b, 1);
    b.extend_from_slice(b"\n$EndMeshFormat\n");
    b.extend_from_slice(names(s.kind).as_bytes());
    b.extend_from_slice(b"$Entities\n");
    let counts: [u64; 4] = if dim == 2 { [0, 1, 1, 0] } else { [0, 0, 1, 1] };
    for c in counts {
        st(&mut b, c);
    }
    for (tag, phys, maxz) in [(1, 1, dim as f64 - 2.0), (1, 2, dim as f64 - 2.0)] {
        int(&mut b, tag);
        for v in [0.0, 0.0, 0.0, 1.0, 1.0, maxz] {
            dbl(&mut b, v);
        }
        st(&mut b, 1);
        int(&mut b, phys);
        st(&mut b, 0);
    }
    b.extend_from_slice(b"\n$EndEntities\n");
    let nodes_start = b.len();
    b.extend_from_slice(b"$Nodes\n");
    let nn = s.nodes.len() as u64;
    let node_header = b.len();
    for v in [1, nn, 1, nn] {
        st(&mut b, v);
    }
    int(&mut b, dim);
    int(&mut b, 1);
    int(&mut b, 0);
    let node_block_count = b.len();
    st(&mut b, nn);
    for t in 1..=nn {
        st(&mut b, t);
    }
    let coords = b.len();
    for x in &s.nodes {
        for v in x {
            dbl(&mut b, *v);
        }
    }
    b.extend_from_slice(b"\n$EndNodes\n");
    let nodes_end = b.len();
    b.extend_from_slice(b"$Elements\n");
    let ne = (s.elements.len() + s.boundary.len()) as u64;
    let element_header = b.len();
    for v in [2, ne, 1, ne] {
        st(&mut b, v);
    }
    int(&mut b, dim - 1);
    int(&mut b, 1);
    int(&mut b, bt);
    st(&mut b, s.boundary.len() as u64);
    let mut tag = 1;
    for f in &s.boundary {
        st(&mut b, tag);
        f.iter().for_each(|&t| st(&mut b, t));
        tag += 1;
    }
    int(&mut b, dim);
    int(&mut b, 1);
    int(&mut b, et);
    let domain_block_count = b.len();
    st(&mut b, s.elements.len() as u64);
    let first_domain_element = b.len();
    for e in &s.elements {
        st(&mut b, tag);
        e.iter().for_each(|&t| st(&mut b, t));
        tag += 1;
    }
    b.extend_from_slice(b"\n$EndElements\n");
    let elements_end = b.len();
    (
        b,
        Offsets {
            node_header,
            node_block_count,
            coords,
            element_header,
            domain_block_count,
            first_domain_element,
            nodes_section: (nodes_start, nodes_end),
            elements_section: (nodes_end, elements_end),
        },
    )
}

/// The error must say where: a line, an element, a node, a section or a field.
fn assert_located(case: &str, r: Result<Summary, String>) -> String {
    let e = match r {
        Ok(m) => panic!(
            "case `{case}`: malformed mesh accepted ({} nodes, {} elements)",
            m.n_nodes, m.n_elements
        ),
        Err(e) => e,
    };
    let located = ["line ", "element", "node", "$", "section", "field", "count"]
        .iter()
        .any(|k| e.contains(k));
    assert!(located, "case `{case}`: error does not say where: {e}");
    if std::env::var_os("FUZZ_VERBOSE").is_some() {
        eprintln!("{case}: {e}");
    }
    e
}

fn set_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

/// Reads valid meshes of each kind in ASCII and binary and checks what the reader returns: the
/// same nodes from both, the element count, the "inlet" node set and the total measure.
pub fn check_valid_meshes(kinds: &[Kind], read: impl Fn(Kind, &[u8]) -> Result<Summary, String>) {
    for &kind in kinds {
        let s = spec(kind, 3);
        let a = read_checked(&read, kind, "valid ascii", &text(&ascii(&s))).unwrap();
        let (bin, _) = binary(&s);
        let b = read_checked(&read, kind, "valid binary", &bin).unwrap();
        assert_eq!(a.nodes, b.nodes, "{kind:?}");
        assert_eq!(a.n_elements, s.elements.len(), "{kind:?}");
        assert_eq!(a.n_nodes, s.nodes.len(), "{kind:?}");
        let inlet = match kind {
            Kind::Tri | Kind::Quad => 4,
            Kind::Tet => 7,
            Kind::Hex => 8,
        };
        assert_eq!(a.inlet, inlet, "{kind:?}");
        let expected = if matches!(kind, Kind::Tet | Kind::Hex) {
            0.5
        } else {
            1.0
        };
        assert!(
            (a.measure - expected).abs() < 1e-12,
            "{kind:?}: {}",
            a.measure
        );
    }
}

/// Feeds a few hundred malformed files (ASCII and binary, from valid meshes of each kind) to
/// `read` and requires each to be refused with an error that says where (a line, an element, a
/// node, a section): truncations, wrong node tags, negative and huge counts, non-finite
/// coordinates, inverted and degenerate elements, missing sections, garbage bytes. A panic or
/// an accepted malformed file fails the test. Returns the number of cases.
pub fn fuzz_malformed(
    kinds: &[Kind],
    read: impl Fn(Kind, &[u8]) -> Result<Summary, String>,
) -> usize {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut cases = 0usize;
    for &kind in kinds {
        let s = spec(kind, 3);
        let lines = ascii(&s);
        let good = text(&lines);
        let (bin, off) = binary(&s);
        let find = |prefix: &str| lines.iter().position(|l| l == prefix).unwrap();
        let nodes_line = find("$Nodes");
        let elements_line = find("$Elements");
        let first_coord = nodes_line + 3 + s.nodes.len();
        let first_domain = elements_line + 4 + s.boundary.len();

        // 1. Truncations at many offsets (every one before the final `$EndElements` is invalid).
        let last_ascii = good.len() - "$EndElements\n".len();
        for k in 0..40 {
            let cut = if k < 20 {
                k * last_ascii / 20
            } else {
                rng.below(last_ascii)
            };
            let case = format!("{kind:?} ascii truncated at byte {cut}");
            assert_located(&case, read_checked(&read, kind, &case, &good[..cut]));
            cases += 1;
        }
        let last_bin = bin.len() - "$EndElements\n".len();
        for k in 0..40 {
            let cut = if k < 20 {
                k * last_bin / 20
            } else {
                rng.below(last_bin)
            };
            let case = format!("{kind:?} binary truncated at byte {cut}");
            assert_located(&case, read_checked(&read, kind, &case, &bin[..cut]));
            cases += 1;
        }

        // 2. Wrong node tags in a domain element.
        for bad in ["0", "999", "18446744073709551615", "-3", "1.5", "x"] {
            let mut l = lines.clone();
            let e = first_domain + rng.below(s.elements.len());
            let mut f: Vec<String> = l[e].split(' ').map(String::from).collect();
            let k = 1 + rng.below(f.len() - 1);
            f[k] = bad.into();
            l[e] = f.join(" ");
            let case = format!("{kind:?} ascii node tag {bad} in line {}", e + 1);
            let msg = assert_located(&case, read_checked(&read, kind, &case, &text(&l)));
            if bad == "999" {
                assert!(msg.contains("node tag 999"), "{case}: {msg}");
            }
            cases += 1;
        }
        for bad in [0u64, 999, u64::MAX, 1 << 40] {
            let mut b = bin.clone();
            let per = s.elements[0].len() + 1;
            let e = rng.below(s.elements.len());
            let at = off.first_domain_element + 8 * (per * e + 1 + rng.below(per - 1));
            set_u64(&mut b, at, bad);
            let case = format!("{kind:?} binary node tag {bad}");
            assert_located(&case, read_checked(&read, kind, &case, &b));
            cases += 1;
        }

        // 3. Negative and huge counts (refused before anything of that size is allocated).
        for (what, line, field) in [
            ("node blocks", nodes_line + 1, 0),
            ("nodes", nodes_line + 1, 1),
            ("nodes in block", nodes_line + 2, 3),
            ("element blocks", elements_line + 1, 0),
            ("elements", elements_line + 1, 1),
            ("elements in block", first_domain - 1, 3),
        ] {
            for bad in [
                "-1",
                "-1000000",
                "1000000000000",
                "18446744073709551615",
                "0",
            ] {
                let mut l = lines.clone();
                let mut f: Vec<String> = l[line].split(' ').map(String::from).collect();
                f[field] = bad.into();
                l[line] = f.join(" ");
                let case = format!("{kind:?} ascii {what} = {bad}");
                assert_located(&case, read_checked(&read, kind, &case, &text(&l)));
                cases += 1;
            }
        }
        for (what, at) in [
            ("node blocks", off.node_header),
            ("nodes", off.node_header + 8),
            ("nodes in block", off.node_block_count),
            ("element blocks", off.element_header),
            ("elements", off.element_header + 8),
            ("elements in block", off.domain_block_count),
        ] {
            for bad in [u64::MAX, 1 << 62, 1 << 40, 0] {
                let mut b = bin.clone();
                set_u64(&mut b, at, bad);
                let case = format!("{kind:?} binary {what} = {bad}");
                assert_located(&case, read_checked(&read, kind, &case, &b));
                cases += 1;
            }
        }

        // 4. Non-finite coordinates.
        for bad in ["nan", "NaN", "inf", "-inf", "1e400"] {
            let mut l = lines.clone();
            let k = rng.below(s.nodes.len());
            let mut f: Vec<String> = l[first_coord + k].split(' ').map(String::from).collect();
            f[rng.below(2)] = bad.into();
            l[first_coord + k] = f.join(" ");
            let case = format!("{kind:?} ascii coordinate {bad} at node tag {}", k + 1);
            let msg = assert_located(&case, read_checked(&read, kind, &case, &text(&l)));
            assert!(msg.contains("node"), "{case}: {msg}");
            cases += 1;
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut b = bin.clone();
            let k = rng.below(s.nodes.len());
            let at = off.coords + 24 * k + 8 * rng.below(2);
            b[at..at + 8].copy_from_slice(&bad.to_le_bytes());
            let case = format!("{kind:?} binary coordinate {bad} at node tag {}", k + 1);
            let msg = assert_located(&case, read_checked(&read, kind, &case, &b));
            assert!(msg.contains("node"), "{case}: {msg}");
            cases += 1;
        }

        // 5. Inverted elements (triangle shells have no orientation: only quads and tets) and
        //    degenerate ones (a repeated node, or three collinear corners).
        for rep in 0..4 {
            let e = rng.below(s.elements.len());
            let mut l = lines.clone();
            let mut f: Vec<String> = l[first_domain + e].split(' ').map(String::from).collect();
            let tag: usize = f[0].parse().unwrap();
            let inverted = kind != Kind::Tri && rep % 2 == 0;
            if inverted {
                f.swap(2, 3);
            } else {
                f[2] = f[1].clone();
            }
            l[first_domain + e] = f.join(" ");
            let case = format!(
                "{kind:?} ascii {} element tag {tag}",
                if inverted { "inverted" } else { "degenerate" }
            );
            let msg = assert_located(&case, read_checked(&read, kind, &case, &text(&l)));
            assert!(msg.contains(&format!("element tag {tag}")), "{case}: {msg}");
            cases += 1;
        }
        {
            // Collapse a whole row of nodes onto the row below: flat elements.
            let mut l = lines.clone();
            for i in 0..=3 {
                let k = 4 + i;
                l[first_coord + k] = format!("{} 0 0", i as f64 / 3.0);
            }
            let case = format!("{kind:?} ascii collapsed row");
            let msg = assert_located(&case, read_checked(&read, kind, &case, &text(&l)));
            assert!(msg.contains("element tag"), "{case}: {msg}");
            cases += 1;
        }

        // 6. Missing sections.
        for section in [
            "MeshFormat",
            "Nodes",
            "Elements",
            "Entities",
            "PhysicalNames",
        ] {
            let start = find(&format!("${section}"));
            let end = find(&format!("$End{section}"));
            let mut l = lines.clone();
            l.drain(start..=end);
            let case = format!("{kind:?} ascii without ${section}");
            let r = read_checked(&read, kind, &case, &text(&l));
            match section {
                // Without groups the mesh is still a mesh: just no named sets.
                "Entities" | "PhysicalNames" => {
                    if let Ok(m) = r {
                        assert_eq!(m.n_elements, s.elements.len(), "{case}");
                    }
                }
                _ => {
                    assert_located(&case, r);
                }
            }
            cases += 1;
        }
        for (section, (a, b)) in [
            ("Nodes", off.nodes_section),
            ("Elements", off.elements_section),
        ] {
            let mut v = bin[..a].to_vec();
            v.extend_from_slice(&bin[b..]);
            let case = format!("{kind:?} binary without ${section}");
            assert_located(&case, read_checked(&read, kind, &case, &v));
            cases += 1;
        }

        // 7. Garbage: random bytes overwritten (the result may still be a valid mesh), random
        //    bytes of random length, and a valid file followed by junk.
        for k in 0..30 {
            let (src, label) = if k % 2 == 0 {
                (&good, "ascii")
            } else {
                (&bin, "binary")
            };
            let mut v = src.clone();
            for _ in 0..1 + rng.below(6) {
                let at = rng.below(v.len());
                v[at] = rng.next_u64() as u8;
            }
            let case = format!("{kind:?} {label} with garbage bytes #{k}");
            if let Err(e) = read_checked(&read, kind, &case, &v) {
                let _ = assert_located(&case, Err(e));
            }
            cases += 1;
        }
        for k in 0..10 {
            let len = rng.below(2000);
            let v: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            let case = format!("random bytes #{k} ({len} bytes)");
            assert_located(&case, read_checked(&read, kind, &case, &v));
            let mut w = b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n".to_vec();
            w.extend_from_slice(&v);
            assert_located(&case, read_checked(&read, kind, &case, &w));
            cases += 2;
        }
    }
    if std::env::var_os("FUZZ_VERBOSE").is_some() {
        eprintln!("{cases} cases");
    }
    cases
}
