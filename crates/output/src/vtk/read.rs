//! Reading back the `.vtu` frames and `.pvd` series this crate writes (for post-processing
//! such as `resinflow compare`): inline `format="binary"` arrays, `UInt64` headers, no
//! compression. Anything else is an error that names the file and what was found.

use std::path::{Path, PathBuf};

use base64::engine::general_purpose::STANDARD;
use base64::Engine as _;

use super::{attribute, parse_pvd, xml_unescape, PvdEntry};
use crate::OutputError;

/// One named data array of a `.vtu` file, values widened to f64.
#[derive(Debug, Clone, PartialEq)]
pub struct VtuArray {
    pub name: String,
    /// Values per entry (1 scalar, 3 vector, 9 tensor).
    pub components: usize,
    /// `components` values per entry, entry after entry.
    pub values: Vec<f64>,
}

/// The content of one unstructured-grid frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VtuFrame {
    /// Point coordinates (m).
    pub points: Vec<[f64; 3]>,
    /// Point data arrays, in file order.
    pub point_data: Vec<VtuArray>,
    /// Cell connectivity (point indices), cell after cell.
    pub connectivity: Vec<usize>,
    /// End of each cell in `connectivity`.
    pub offsets: Vec<usize>,
}

impl VtuFrame {
    /// The point array `name`, if present.
    pub fn point_array(&self, name: &str) -> Option<&VtuArray> {
        self.point_data.iter().find(|a| a.name == name)
    }

    /// The point nodes of each cell.
    pub fn cells(&self) -> impl Iterator<Item = &[usize]> {
        let mut start = 0;
        self.offsets.iter().map(move |&end| {
            let c = &self.connectivity[start..end];
            start = end;
            c
        })
    }
}

/// Reads the entries of a `.pvd` series (file names relative to its folder).
pub fn read_pvd(path: impl AsRef<Path>) -> Result<Vec<PvdEntry>, OutputError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| OutputError::io("reading", path, e))?;
    parse_pvd(path, &text)
}

/// Reads a `.vtu` frame written by [`super::write_points_vtu`] or [`super::write_mesh_vtu`]:
/// its points, point data and cells (cell data is skipped).
pub fn read_vtu(path: impl AsRef<Path>) -> Result<VtuFrame, OutputError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| OutputError::io("reading", path, e))?;
    parse_vtu(path, &text)
}

fn parse_vtu(path: &Path, text: &str) -> Result<VtuFrame, OutputError> {
    let bad = |m: String| OutputError::invalid(path, m);
    if !text.contains("type=\"UnstructuredGrid\"") {
        return Err(bad("expected a VTKFile of type UnstructuredGrid".into()));
    }
    if !text.contains("header_type=\"UInt64\"") {
        return Err(bad(
            "expected header_type=\"UInt64\" (the layout resinflow writes)".into(),
        ));
    }
    if text.contains("compressor=") {
        return Err(bad(
            "compressed VTK data is not supported (resinflow writes none)".into(),
        ));
    }
    let mut frame = VtuFrame::default();
    // the section (Points, PointData, Cells, CellData) each array sits in
    let section_of = |pos: usize| -> &'static str {
        let before = &text[..pos];
        let last = |tag: &str| before.rfind(tag).map_or(-1, |p| p as i64);
        let open = [
            ("Points", last("<Points")),
            ("PointData", last("<PointData")),
            ("Cells", last("<Cells")),
            ("CellData", last("<CellData")),
        ];
        let (name, at) = open
            .iter()
            .max_by_key(|(_, p)| *p)
            .copied()
            .unwrap_or(("", -1));
        let closed = last(&format!("</{name}>"));
        if at < 0 || closed > at {
            ""
        } else {
            name
        }
    };
    let mut rest = 0;
    while let Some(found) = text[rest..].find("<DataArray") {
        let start = rest + found;
        let tag_end = text[start..]
            .find('>')
            .map(|e| start + e)
            .ok_or_else(|| bad(format!("unterminated DataArray tag at byte {start}")))?;
        let tag = &text[start..tag_end];
        let body_end = text[tag_end..]
            .find("</DataArray>")
            .map(|e| tag_end + e)
            .ok_or_else(|| bad(format!("DataArray at byte {start} is not closed")))?;
        rest = body_end;
        let name = xml_unescape(attribute(tag, "Name").unwrap_or(""));
        let vtk_type = attribute(tag, "type").unwrap_or("");
        let components: usize = attribute(tag, "NumberOfComponents")
            .unwrap_or("1")
            .parse()
            .map_err(|e| bad(format!("array `{name}`: NumberOfComponents: {e}")))?;
        if attribute(tag, "format") != Some("binary") {
            return Err(bad(format!(
                "array `{name}`: expected format=\"binary\", found {:?}",
                attribute(tag, "format")
            )));
        }
        let raw = STANDARD
            .decode(text[tag_end + 1..body_end].trim())
            .map_err(|e| bad(format!("array `{name}`: invalid base64: {e}")))?;
        let values = decode_values(&raw, vtk_type)
            .map_err(|m| bad(format!("array `{name}` ({vtk_type}): {m}")))?;
        match (section_of(start), name.as_str()) {
            ("Points", _) => {
                if !values.len().is_multiple_of(3) {
                    return Err(bad(format!(
                        "{} point coordinates, not a multiple of 3",
                        values.len()
                    )));
                }
                frame.points = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            }
            ("PointData", _) => frame.point_data.push(VtuArray {
                name,
                components,
                values,
            }),
            ("Cells", "connectivity") => {
                frame.connectivity = to_indices(&values, "connectivity").map_err(bad)?
            }
            ("Cells", "offsets") => frame.offsets = to_indices(&values, "offsets").map_err(bad)?,
            _ => {}
        }
    }
    let n = frame.points.len();
    for a in &frame.point_data {
        if a.values.len() != n * a.components {
            return Err(bad(format!(
                "point array `{}` has {} values, expected {} points x {}",
                a.name,
                a.values.len(),
                n,
                a.components
            )));
        }
    }
    let mut previous = 0;
    for &o in &frame.offsets {
        if o < previous || o > frame.connectivity.len() {
            return Err(bad(format!(
                "cell offsets must rise within the {} connectivity entries, found {o} after {previous}",
                frame.connectivity.len()
            )));
        }
        previous = o;
    }
    if let Some(&k) = frame.connectivity.iter().find(|&&k| k >= n) {
        return Err(bad(format!("cell node {k} beyond the {n} points")));
    }
    Ok(frame)
}

fn to_indices(values: &[f64], what: &str) -> Result<Vec<usize>, String> {
    values
        .iter()
        .map(|&v| {
            if v >= 0.0 && v.fract() == 0.0 {
                Ok(v as usize)
            } else {
                Err(format!("{what} entry {v} is not a non-negative integer"))
            }
        })
        .collect()
}

/// Little-endian values after the UInt64 byte count.
fn decode_values(raw: &[u8], vtk_type: &str) -> Result<Vec<f64>, String> {
    let header: [u8; 8] = raw
        .get(..8)
        .and_then(|h| h.try_into().ok())
        .ok_or_else(|| "shorter than its 8-byte header".to_string())?;
    let n = u64::from_le_bytes(header) as usize;
    let body = raw
        .get(8..8 + n)
        .ok_or_else(|| format!("header says {n} bytes, found {}", raw.len() - 8))?;
    fn each<const N: usize>(b: &[u8], f: impl Fn([u8; N]) -> f64) -> Result<Vec<f64>, String> {
        if !b.len().is_multiple_of(N) {
            return Err(format!("{} bytes, not a multiple of {N}", b.len()));
        }
        Ok(b.chunks_exact(N)
            .map(|c| f(c.try_into().expect("chunk of N bytes")))
            .collect())
    }
    match vtk_type {
        "Float64" => each::<8>(body, f64::from_le_bytes),
        "Float32" => each::<4>(body, |b| f32::from_le_bytes(b) as f64),
        "Int64" => each::<8>(body, |b| i64::from_le_bytes(b) as f64),
        "Int32" => each::<4>(body, |b| i32::from_le_bytes(b) as f64),
        "UInt8" => each::<1>(body, |b| b[0] as f64),
        other => Err(format!("unsupported type `{other}`")),
    }
}

/// Path of a series entry's file.
pub fn entry_path(pvd: &Path, entry: &PvdEntry) -> PathBuf {
    pvd.parent().unwrap_or(Path::new(".")).join(&entry.file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vtk::{write_mesh_vtu, write_points_vtu, Cell, CellType, Field, PvdSeries};

    #[test]
    fn frames_read_back_what_was_written() {
        let tmp = crate::test_util::TempDir::new("vtu_read");
        let dir = tmp.path().to_path_buf();
        let points = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 2.0, 0.5],
            [1.5, 1.0, -1.0],
        ];
        let p = [1.0e5, -2.5, 3.25e-7, 0.0];
        let v = [
            [1.0, 2.0, 3.0],
            [4.0, 5.0, 6.0],
            [-1.0, 0.0, 1.0],
            [0.1, 0.2, 0.3],
        ];
        let kind = [0, 1, 2, -3];
        let f = dir.join("p.vtu");
        write_points_vtu(
            &f,
            &points,
            &[
                Field::scalar("pressure", &p),
                Field::vector("velocity", &v),
                Field::int("kind", &kind),
            ],
        )
        .unwrap();
        let r = read_vtu(&f).unwrap();
        assert_eq!(r.points, points);
        assert_eq!(r.point_array("pressure").unwrap().values, p);
        let vel = r.point_array("velocity").unwrap();
        assert_eq!(vel.components, 3);
        assert_eq!(vel.values, v.iter().flatten().copied().collect::<Vec<_>>());
        assert_eq!(r.point_array("kind").unwrap().values, [0.0, 1.0, 2.0, -3.0]);

        let cells = [
            Cell::new(CellType::Triangle, &[0, 1, 2]).unwrap(),
            Cell::new(CellType::Quad, &[0, 1, 3, 2]).unwrap(),
        ];
        let m = dir.join("m.vtu");
        write_mesh_vtu(&m, &points, &cells, &[Field::scalar("pressure", &p)], &[]).unwrap();
        let r = read_vtu(&m).unwrap();
        let read: Vec<Vec<usize>> = r.cells().map(|c| c.to_vec()).collect();
        assert_eq!(read, vec![vec![0, 1, 2], vec![0, 1, 3, 2]]);
        assert_eq!(r.point_array("pressure").unwrap().values, p);

        let mut s = PvdSeries::new(&dir, "case").unwrap();
        s.add(0.0, "p.vtu").unwrap();
        s.add(0.125, "m.vtu").unwrap();
        let e = read_pvd(dir.join("case.pvd")).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!((e[1].time, e[1].file.as_str()), (0.125, "m.vtu"));
        assert_eq!(entry_path(&dir.join("case.pvd"), &e[1]), dir.join("m.vtu"));
    }

    #[test]
    fn bad_frames_are_errors_naming_the_file() {
        let tmp = crate::test_util::TempDir::new("vtu_read_bad");
        let dir = tmp.path().to_path_buf();
        let f = dir.join("bad.vtu");
        std::fs::write(&f, "<VTKFile type=\"PolyData\"></VTKFile>").unwrap();
        let e = read_vtu(&f).unwrap_err().to_string();
        assert!(
            e.contains("bad.vtu") && e.contains("UnstructuredGrid"),
            "{e}"
        );
        let g = dir.join("short.vtu");
        std::fs::write(
            &g,
            "<VTKFile type=\"UnstructuredGrid\" header_type=\"UInt64\"><PointData>\
             <DataArray type=\"Float64\" Name=\"p\" NumberOfComponents=\"1\" format=\"binary\">AAAA</DataArray>\
             </PointData></VTKFile>",
        )
        .unwrap();
        let e = read_vtu(&g).unwrap_err().to_string();
        assert!(e.contains("short.vtu") && e.contains("`p`"), "{e}");
        assert!(read_vtu(dir.join("missing.vtu")).is_err());
    }
}
