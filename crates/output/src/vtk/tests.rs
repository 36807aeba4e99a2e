//! Re-parses the written files with a real XML parser and decodes the binary arrays, checking
//! both the structure ParaView relies on and a bit-exact round trip of the data.

use std::collections::HashMap;
use std::path::Path;

use base64::Engine as _;
use quick_xml::events::Event;
use quick_xml::Reader;

use super::*;
use crate::test_util::TempDir;

/// One element: its tag, attributes, the chain of enclosing tags, and its text.
#[derive(Debug)]
struct Element {
    tag: String,
    attrs: HashMap<String, String>,
    parents: Vec<String>,
    text: String,
}

fn parse(path: &Path) -> Vec<Element> {
    let xml = std::fs::read_to_string(path).unwrap();
    assert!(xml.starts_with("<?xml version=\"1.0\"?>"));
    let mut reader = Reader::from_str(&xml);
    let mut stack: Vec<String> = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    let mut out: Vec<Element> = Vec::new();
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) => {
                let el = element(&e, &stack);
                stack.push(el.tag.clone());
                open.push(out.len());
                out.push(el);
            }
            Event::Empty(e) => out.push(element(&e, &stack)),
            Event::Text(t) => {
                if let Some(&i) = open.last() {
                    out[i].text.push_str(t.unescape().unwrap().trim());
                }
            }
            Event::End(e) => {
                let name = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
                assert_eq!(stack.pop().as_deref(), Some(name.as_str()), "balanced tags");
                open.pop();
            }
            Event::Eof => break,
            _ => {}
        }
    }
    assert!(stack.is_empty(), "all tags closed");
    out
}

fn element(e: &quick_xml::events::BytesStart<'_>, stack: &[String]) -> Element {
    let tag = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
    let attrs = e
        .attributes()
        .map(|a| {
            let a = a.unwrap();
            (
                String::from_utf8(a.key.as_ref().to_vec()).unwrap(),
                a.unescape_value().unwrap().into_owned(),
            )
        })
        .collect();
    Element {
        tag,
        attrs,
        parents: stack.to_vec(),
        text: String::new(),
    }
}

/// Decodes one inline binary DataArray: checks the UInt64 byte-count header, returns the payload.
fn payload(el: &Element) -> Vec<u8> {
    assert_eq!(el.attrs["format"], "binary");
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(el.text.as_bytes())
        .expect("valid base64");
    assert!(bytes.len() >= 8);
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    assert_eq!(n, bytes.len() - 8, "header byte count matches payload");
    bytes[8..].to_vec()
}

fn as_f64(el: &Element) -> Vec<f64> {
    assert_eq!(el.attrs["type"], "Float64");
    payload(el)
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn as_i64(el: &Element) -> Vec<i64> {
    assert_eq!(el.attrs["type"], "Int64");
    payload(el)
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn as_i32(el: &Element) -> Vec<i32> {
    assert_eq!(el.attrs["type"], "Int32");
    payload(el)
        .chunks_exact(4)
        .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn array<'e>(doc: &'e [Element], parent: &str, name: &str) -> &'e Element {
    doc.iter()
        .find(|e| {
            e.tag == "DataArray"
                && e.parents.last().map(String::as_str) == Some(parent)
                && e.attrs.get("Name").map(String::as_str) == Some(name)
        })
        .unwrap_or_else(|| panic!("no DataArray {name} in {parent}"))
}

fn first<'e>(doc: &'e [Element], tag: &str) -> &'e Element {
    doc.iter().find(|e| e.tag == tag).unwrap()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn particles_vtu_round_trip() {
    let dir = TempDir::new("vtu_points");
    let path = dir.path().join("particles_000001.vtu");
    let n = 1003; // not a multiple of the base64 group or the chunk size
    let points: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.37;
            [t.sin(), t.cos() * 1e-3, -t * 1e5]
        })
        .collect();
    let mut pressure: Vec<f64> = (0..n).map(|i| (i as f64).sqrt() * 1e5 + 0.1).collect();
    pressure[7] = f64::NAN;
    let velocity: Vec<[f64; 3]> = (0..n).map(|i| [i as f64, -(i as f64), 1.0 / 3.0]).collect();
    let v2: Vec<[f64; 2]> = (0..n).map(|i| [i as f64 * 0.5, 2.0]).collect();
    let kind: Vec<i32> = (0..n).map(|i| (i % 3) as i32 - 1).collect();
    write_points_vtu(
        &path,
        &points,
        &[
            Field::scalar("pressure", &pressure),
            Field::vector("velocity", &velocity),
            Field::vector2("drag <2D> & \"more\"", &v2),
            Field::int("kind", &kind),
        ],
    )
    .unwrap();

    let doc = parse(&path);
    let root = first(&doc, "VTKFile");
    assert_eq!(root.attrs["type"], "UnstructuredGrid");
    assert_eq!(root.attrs["byte_order"], "LittleEndian");
    assert_eq!(root.attrs["header_type"], "UInt64");
    let piece = first(&doc, "Piece");
    assert_eq!(piece.attrs["NumberOfPoints"], n.to_string());
    assert_eq!(piece.attrs["NumberOfCells"], n.to_string());
    let pd = first(&doc, "PointData");
    assert_eq!(pd.attrs["Scalars"], "pressure");
    assert_eq!(pd.attrs["Vectors"], "velocity");

    let pts = array(&doc, "Points", "Points");
    assert_eq!(pts.attrs["NumberOfComponents"], "3");
    let flat: Vec<f64> = points.iter().flatten().copied().collect();
    assert_eq!(bits(&as_f64(pts)), bits(&flat));
    assert_eq!(
        bits(&as_f64(array(&doc, "PointData", "pressure"))),
        bits(&pressure)
    );
    let vel: Vec<f64> = velocity.iter().flatten().copied().collect();
    assert_eq!(as_f64(array(&doc, "PointData", "velocity")), vel);
    let drag = array(&doc, "PointData", "drag <2D> & \"more\"");
    assert_eq!(drag.attrs["NumberOfComponents"], "3");
    let padded: Vec<f64> = v2.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
    assert_eq!(as_f64(drag), padded);
    assert_eq!(as_i32(array(&doc, "PointData", "kind")), kind);

    let conn = as_i64(array(&doc, "Cells", "connectivity"));
    let offs = as_i64(array(&doc, "Cells", "offsets"));
    let types = payload(array(&doc, "Cells", "types"));
    assert_eq!(conn, (0..n as i64).collect::<Vec<_>>());
    assert_eq!(offs, (1..=n as i64).collect::<Vec<_>>());
    assert!(types.iter().all(|&t| t == 1) && types.len() == n);
}

#[test]
fn empty_particle_set_is_valid() {
    let dir = TempDir::new("vtu_empty");
    let path = dir.path().join("empty.vtu");
    write_points_vtu(&path, &[], &[Field::scalar("p", &[])]).unwrap();
    let doc = parse(&path);
    assert_eq!(first(&doc, "Piece").attrs["NumberOfPoints"], "0");
    assert!(as_f64(array(&doc, "Points", "Points")).is_empty());
}

#[test]
fn mixed_mesh_vtu_round_trip() {
    let dir = TempDir::new("vtu_mesh");
    let path = dir.path().join("mesh.vtu");
    // A unit cube (hex) with a tet on top, a quad and a triangle beside it.
    let points: Vec<[f64; 3]> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
        [0.5, 0.5, 2.0],
        [2.0, 0.0, 0.0],
        [2.0, 1.0, 0.0],
    ];
    let cells = vec![
        Cell::Hexahedron([0, 1, 2, 3, 4, 5, 6, 7]),
        Cell::Tetra([4, 5, 6, 8]),
        Cell::Quad([1, 9, 10, 2]),
        Cell::Triangle([9, 10, 2]),
    ];
    let node_p: Vec<f64> = points.iter().map(|p| p[2] * 1e5).collect();
    let stress: Vec<[f64; 9]> = (0..4)
        .map(|c| std::array::from_fn(|k| (c * 9 + k) as f64 * 1.5e6))
        .collect();
    let material = vec![1, 2, 3, 3];
    write_mesh_vtu(
        &path,
        &points,
        &cells,
        &[Field::scalar("pressure", &node_p)],
        &[
            Field::tensor("stress", &stress),
            Field::int("material", &material),
        ],
    )
    .unwrap();
    let doc = parse(&path);
    let piece = first(&doc, "Piece");
    assert_eq!(piece.attrs["NumberOfPoints"], "11");
    assert_eq!(piece.attrs["NumberOfCells"], "4");
    assert_eq!(as_f64(array(&doc, "PointData", "pressure")), node_p);
    let s = array(&doc, "CellData", "stress");
    assert_eq!(s.attrs["NumberOfComponents"], "9");
    let flat: Vec<f64> = stress.iter().flatten().copied().collect();
    assert_eq!(as_f64(s), flat);
    assert_eq!(as_i32(array(&doc, "CellData", "material")), material);
    let conn = as_i64(array(&doc, "Cells", "connectivity"));
    let expect: Vec<i64> = cells
        .iter()
        .flat_map(|c| c.nodes().iter().map(|&n| n as i64))
        .collect();
    assert_eq!(conn, expect);
    assert_eq!(as_i64(array(&doc, "Cells", "offsets")), vec![8, 12, 16, 19]);
    assert_eq!(payload(array(&doc, "Cells", "types")), vec![12, 10, 9, 5]);
}

#[test]
fn mesh_input_errors_are_reported() {
    let dir = TempDir::new("vtu_bad");
    let path = dir.path().join("bad.vtu");
    let pts = [[0.0; 3]; 3];
    let err = write_mesh_vtu(&path, &pts, &[Cell::Triangle([0, 1, 3])], &[], &[]).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("bad.vtu") && msg.contains("node 3"), "{msg}");
    let err = write_mesh_vtu(
        &path,
        &pts,
        &[Cell::Triangle([0, 1, 2])],
        &[Field::scalar("p", &[1.0, 2.0])],
        &[],
    )
    .unwrap_err();
    assert!(err.to_string().contains("2 entries, expected 3"), "{err}");
    let err = write_points_vtu(
        &path,
        &pts,
        &[Field::scalar("p", &[0.0; 3]), Field::scalar("p", &[0.0; 3])],
    )
    .unwrap_err();
    assert!(err.to_string().contains("used twice"), "{err}");
    assert!(!path.exists(), "nothing written on bad input");
    assert!(Cell::new(CellType::Quad, &[0, 1, 2]).is_err());
    assert_eq!(
        Cell::new(CellType::Tetra, &[0, 1, 2, 3]).unwrap(),
        Cell::Tetra([0, 1, 2, 3])
    );
}

#[test]
fn image_vti_round_trip() {
    let dir = TempDir::new("vti");
    let path = dir.path().join("fill_time.vti");
    let dims = [7, 5, 1];
    let origin = [-0.1, 0.25, 0.0];
    let spacing = [0.01, 0.02, 1.0];
    let values: Vec<f64> = (0..35)
        .map(|k| if k % 6 == 0 { f64::NAN } else { k as f64 * 0.1 })
        .collect();
    write_image_vti(
        &path,
        origin,
        spacing,
        dims,
        &[Field::scalar("fill_time", &values)],
    )
    .unwrap();
    let doc = parse(&path);
    assert_eq!(first(&doc, "VTKFile").attrs["type"], "ImageData");
    let img = first(&doc, "ImageData");
    assert_eq!(img.attrs["WholeExtent"], "0 6 0 4 0 0");
    let o: Vec<f64> = img.attrs["Origin"]
        .split(' ')
        .map(|s| s.parse().unwrap())
        .collect();
    let s: Vec<f64> = img.attrs["Spacing"]
        .split(' ')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(o, origin);
    assert_eq!(s, spacing);
    assert_eq!(first(&doc, "Piece").attrs["Extent"], "0 6 0 4 0 0");
    assert_eq!(
        bits(&as_f64(array(&doc, "PointData", "fill_time"))),
        bits(&values)
    );
    assert!(write_image_vti(&path, origin, [0.0, 1.0, 1.0], dims, &[]).is_err());
    assert!(write_image_vti(&path, origin, spacing, [0, 1, 1], &[]).is_err());
}

#[test]
fn pvd_series_is_valid_after_every_add_and_resumes() {
    let dir = TempDir::new("pvd");
    let mut series = PvdSeries::new(dir.path(), "case").unwrap();
    let check = |expected: &[(f64, usize, &str)]| {
        let doc = parse(&dir.path().join("case.pvd"));
        assert_eq!(first(&doc, "VTKFile").attrs["type"], "Collection");
        let sets: Vec<&Element> = doc
            .iter()
            .filter(|e| e.tag == "DataSet")
            .inspect(|e| assert_eq!(e.parents.last().unwrap(), "Collection"))
            .collect();
        assert_eq!(sets.len(), expected.len());
        for (e, (t, p, f)) in sets.iter().zip(expected) {
            assert_eq!(e.attrs["timestep"].parse::<f64>().unwrap(), *t);
            assert_eq!(e.attrs["part"], p.to_string());
            assert_eq!(e.attrs["file"], *f);
        }
    };
    check(&[]);
    series.add_part(0.0, 0, "frames/particles_0.vtu").unwrap();
    series.add_part(0.0, 1, "frames/mesh_0.vtu").unwrap();
    check(&[
        (0.0, 0, "frames/particles_0.vtu"),
        (0.0, 1, "frames/mesh_0.vtu"),
    ]);
    series.add(0.1, "frames/particles_1.vtu").unwrap();
    series.add(1.0 / 3.0, "frames/a&b.vtu").unwrap();
    check(&[
        (0.0, 0, "frames/particles_0.vtu"),
        (0.0, 1, "frames/mesh_0.vtu"),
        (0.1, 0, "frames/particles_1.vtu"),
        (1.0 / 3.0, 0, "frames/a&b.vtu"),
    ]);
    assert!(series.add(0.05, "late.vtu").is_err(), "time going back");
    assert_eq!(series.entries().len(), 4);

    let resumed = PvdSeries::resume(dir.path(), "case", 0.1).unwrap();
    assert_eq!(resumed.entries().len(), 3);
    assert_eq!(resumed.entries()[2].file, "frames/particles_1.vtu");
    check(&[
        (0.0, 0, "frames/particles_0.vtu"),
        (0.0, 1, "frames/mesh_0.vtu"),
        (0.1, 0, "frames/particles_1.vtu"),
    ]);
    assert!(PvdSeries::new(dir.path(), "a/b").is_err());
    assert!(PvdSeries::resume(dir.path(), "missing", 1.0).is_err());
}

/// With a Python that has VTK (`RESINFLOW_VTK_PYTHON`, else `python3`), VTK's own XML readers
/// must load every kind of file and see the same numbers. Skipped when VTK is not installed.
#[test]
fn real_vtk_readers_accept_the_files_when_available() {
    let python = std::env::var("RESINFLOW_VTK_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_vtk = std::process::Command::new(&python)
        .args(["-c", "import vtk"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !has_vtk {
        return;
    }
    let dir = TempDir::new("vtk_real");
    let n = 257;
    let points: Vec<[f64; 3]> = (0..n)
        .map(|i| [i as f64 * 0.01, (i % 7) as f64, 0.0])
        .collect();
    let p: Vec<f64> = (0..n).map(|i| i as f64 * 3.5).collect();
    let v: Vec<[f64; 3]> = (0..n).map(|i| [1.0, i as f64, -2.0]).collect();
    let kind: Vec<i32> = (0..n).map(|i| i as i32 % 4).collect();
    write_points_vtu(
        dir.path().join("p.vtu"),
        &points,
        &[
            Field::scalar("pressure", &p),
            Field::vector("velocity", &v),
            Field::int("kind", &kind),
        ],
    )
    .unwrap();
    let mesh_pts = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
        [0.5, 0.5, 2.0],
    ];
    let cells = [
        Cell::Hexahedron([0, 1, 2, 3, 4, 5, 6, 7]),
        Cell::Tetra([4, 5, 6, 8]),
        Cell::Quad([0, 1, 5, 4]),
        Cell::Triangle([4, 5, 8]),
    ];
    let cell_value = [1.5, 2.5, 3.5, 4.5];
    write_mesh_vtu(
        dir.path().join("m.vtu"),
        &mesh_pts,
        &cells,
        &[],
        &[Field::scalar("cell_value", &cell_value)],
    )
    .unwrap();
    let grid: Vec<f64> = (0..12).map(|k| k as f64 * 0.25).collect();
    write_image_vti(
        dir.path().join("g.vti"),
        [1.0, 2.0, 0.0],
        [0.5, 0.25, 1.0],
        [4, 3, 1],
        &[Field::scalar("fill_time", &grid)],
    )
    .unwrap();
    let script = r#"
import sys, vtk
from vtk.util.numpy_support import vtk_to_numpy as n
d = sys.argv[1]
def rd(reader, f):
    r = reader(); r.SetFileName(d + "/" + f); r.Update()
    assert r.GetErrorCode() == 0, f
    return r.GetOutput()
o = rd(vtk.vtkXMLUnstructuredGridReader, "p.vtu")
pd = o.GetPointData()
print(o.GetNumberOfPoints(), o.GetNumberOfCells(), n(pd.GetArray("pressure")).sum(),
      n(pd.GetArray("velocity"))[:, 1].sum(), n(pd.GetArray("kind")).sum(), o.GetBounds()[1])
m = rd(vtk.vtkXMLUnstructuredGridReader, "m.vtu")
print(m.GetNumberOfPoints(), m.GetNumberOfCells(),
      " ".join(str(m.GetCellType(i)) for i in range(m.GetNumberOfCells())),
      n(m.GetCellData().GetArray("cell_value")).sum())
g = rd(vtk.vtkXMLImageDataReader, "g.vti")
print(g.GetNumberOfPoints(), " ".join(str(x) for x in g.GetDimensions()),
      " ".join(str(x) for x in g.GetOrigin()), " ".join(str(x) for x in g.GetSpacing()),
      n(g.GetPointData().GetArray("fill_time")).sum())
"#;
    let out = std::process::Command::new(&python)
        .args(["-c", script])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect())
        .collect();
    let psum: f64 = p.iter().sum();
    let vsum: f64 = v.iter().map(|x| x[1]).sum();
    let ksum: i32 = kind.iter().sum();
    assert_eq!(
        lines[0],
        vec![
            n as f64,
            n as f64,
            psum,
            vsum,
            ksum as f64,
            points[n - 1][0]
        ]
    );
    assert_eq!(lines[1], vec![9.0, 4.0, 12.0, 10.0, 9.0, 5.0, 12.0]);
    assert_eq!(
        lines[2],
        vec![
            12.0,
            4.0,
            3.0,
            1.0,
            1.0,
            2.0,
            0.0,
            0.5,
            0.25,
            1.0,
            grid.iter().sum::<f64>()
        ]
    );
}
