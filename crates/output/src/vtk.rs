//! ParaView-ready VTK XML files: `.vtu` (unstructured grid: particles or meshes), `.vti`
//! (image data: maps on a regular background grid) and the `.pvd` time-series index.
//!
//! Data arrays are written inline as `format="binary"`: little-endian values, prefixed by a
//! `UInt64` byte count, base64-encoded (the layout VTK's own writer uses for uncompressed data,
//! `header_type="UInt64"`). Reals are `Float64`, so nothing is lost between a run and its
//! pictures. Every file is written through [`crate::atomic`], so a ParaView session that reloads
//! while a run is writing never sees a half-written frame.

use std::fmt::Write as _;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use base64::engine::general_purpose::STANDARD;
use base64::write::EncoderWriter;

use crate::atomic::{write_atomic, write_atomic_with};
use crate::format::fmt_f64;
use crate::OutputError;

/// Values of one named field, one entry per point (or per cell).
#[derive(Debug, Clone, Copy)]
pub enum FieldData<'a> {
    /// A scalar per entry (e.g. pressure in Pa, apparent density in kg/m³).
    Scalar(&'a [f64]),
    /// A 3-vector per entry (e.g. velocity in m/s).
    Vector(&'a [[f64; 3]]),
    /// A 2-vector per entry, written as a 3-vector with zero z (2D runs).
    Vector2(&'a [[f64; 2]]),
    /// A 3×3 tensor per entry, row-major (e.g. stress in Pa).
    Tensor(&'a [[f64; 9]]),
    /// An integer per entry (e.g. particle kind, region or material id).
    Int(&'a [i32]),
}

impl FieldData<'_> {
    /// Number of entries (points or cells).
    pub fn len(&self) -> usize {
        match self {
            FieldData::Scalar(v) => v.len(),
            FieldData::Vector(v) => v.len(),
            FieldData::Vector2(v) => v.len(),
            FieldData::Tensor(v) => v.len(),
            FieldData::Int(v) => v.len(),
        }
    }

    /// `true` when there are no entries.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Components per entry as written to VTK (1, 3 or 9).
    pub fn components(&self) -> usize {
        match self {
            FieldData::Scalar(_) | FieldData::Int(_) => 1,
            FieldData::Vector(_) | FieldData::Vector2(_) => 3,
            FieldData::Tensor(_) => 9,
        }
    }

    fn vtk_type(&self) -> &'static str {
        match self {
            FieldData::Int(_) => "Int32",
            _ => "Float64",
        }
    }
}

/// A named field attached to the points or cells of a file.
#[derive(Debug, Clone, Copy)]
pub struct Field<'a> {
    /// Name shown in ParaView, with its unit if useful, e.g. `"pressure"`.
    pub name: &'a str,
    /// The values.
    pub data: FieldData<'a>,
}

impl<'a> Field<'a> {
    /// A scalar field.
    pub fn scalar(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            data: FieldData::Scalar(values),
        }
    }
    /// A 3-vector field.
    pub fn vector(name: &'a str, values: &'a [[f64; 3]]) -> Self {
        Self {
            name,
            data: FieldData::Vector(values),
        }
    }
    /// A 2-vector field (written with zero z).
    pub fn vector2(name: &'a str, values: &'a [[f64; 2]]) -> Self {
        Self {
            name,
            data: FieldData::Vector2(values),
        }
    }
    /// A 3×3 tensor field, row-major.
    pub fn tensor(name: &'a str, values: &'a [[f64; 9]]) -> Self {
        Self {
            name,
            data: FieldData::Tensor(values),
        }
    }
    /// An integer field.
    pub fn int(name: &'a str, values: &'a [i32]) -> Self {
        Self {
            name,
            data: FieldData::Int(values),
        }
    }
}

/// VTK cell types supported for meshes (the numbers are VTK's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CellType {
    /// `VTK_VERTEX` (1).
    Vertex,
    /// `VTK_LINE` (3).
    Line,
    /// `VTK_TRIANGLE` (5).
    Triangle,
    /// `VTK_QUAD` (9), nodes counter-clockwise.
    Quad,
    /// `VTK_TETRA` (10).
    Tetra,
    /// `VTK_HEXAHEDRON` (12): nodes 0-3 bottom face counter-clockwise, 4-7 top face.
    Hexahedron,
}

impl CellType {
    /// VTK's numeric cell type.
    pub fn vtk_id(self) -> u8 {
        match self {
            CellType::Vertex => 1,
            CellType::Line => 3,
            CellType::Triangle => 5,
            CellType::Quad => 9,
            CellType::Tetra => 10,
            CellType::Hexahedron => 12,
        }
    }

    /// Number of nodes of a cell of this type.
    pub fn node_count(self) -> usize {
        match self {
            CellType::Vertex => 1,
            CellType::Line => 2,
            CellType::Triangle => 3,
            CellType::Quad | CellType::Tetra => 4,
            CellType::Hexahedron => 8,
        }
    }
}

/// One mesh cell: its type and its node indices into the point array (VTK node order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    /// A single point.
    Vertex([usize; 1]),
    /// A 2-node line.
    Line([usize; 2]),
    /// A 3-node triangle.
    Triangle([usize; 3]),
    /// A 4-node quadrilateral.
    Quad([usize; 4]),
    /// A 4-node tetrahedron.
    Tetra([usize; 4]),
    /// An 8-node hexahedron.
    Hexahedron([usize; 8]),
}

impl Cell {
    /// The cell's type.
    pub fn cell_type(&self) -> CellType {
        match self {
            Cell::Vertex(_) => CellType::Vertex,
            Cell::Line(_) => CellType::Line,
            Cell::Triangle(_) => CellType::Triangle,
            Cell::Quad(_) => CellType::Quad,
            Cell::Tetra(_) => CellType::Tetra,
            Cell::Hexahedron(_) => CellType::Hexahedron,
        }
    }

    /// The node indices.
    pub fn nodes(&self) -> &[usize] {
        match self {
            Cell::Vertex(n) => n,
            Cell::Line(n) => n,
            Cell::Triangle(n) => n,
            Cell::Quad(n) | Cell::Tetra(n) => n,
            Cell::Hexahedron(n) => n,
        }
    }

    /// Builds a cell from a type and a node list, checking the node count.
    pub fn new(cell_type: CellType, nodes: &[usize]) -> Result<Self, OutputError> {
        let wrong = || {
            OutputError::input(
                "cell nodes",
                format!(
                    "a {cell_type:?} needs {} nodes, found {}",
                    cell_type.node_count(),
                    nodes.len()
                ),
            )
        };
        Ok(match cell_type {
            CellType::Vertex => Cell::Vertex(nodes.try_into().map_err(|_| wrong())?),
            CellType::Line => Cell::Line(nodes.try_into().map_err(|_| wrong())?),
            CellType::Triangle => Cell::Triangle(nodes.try_into().map_err(|_| wrong())?),
            CellType::Quad => Cell::Quad(nodes.try_into().map_err(|_| wrong())?),
            CellType::Tetra => Cell::Tetra(nodes.try_into().map_err(|_| wrong())?),
            CellType::Hexahedron => Cell::Hexahedron(nodes.try_into().map_err(|_| wrong())?),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Low-level writing
// ---------------------------------------------------------------------------------------------

/// Escapes a string for use inside a double-quoted XML attribute.
pub(crate) fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Writes `count` little-endian values of `size` bytes each, produced by `fill` into a scratch
/// buffer, as one base64 block prefixed with the UInt64 byte count.
fn write_base64_block<W, I, const N: usize>(w: &mut W, count: usize, values: I) -> io::Result<()>
where
    W: Write,
    I: Iterator<Item = [u8; N]>,
{
    const CHUNK: usize = 1 << 15;
    let mut enc = EncoderWriter::new(&mut *w, &STANDARD);
    enc.write_all(&((count * N) as u64).to_le_bytes())?;
    let mut buf: Vec<u8> = Vec::with_capacity(CHUNK + N);
    let mut written = 0usize;
    for bytes in values {
        buf.extend_from_slice(&bytes);
        written += 1;
        if buf.len() >= CHUNK {
            enc.write_all(&buf)?;
            buf.clear();
        }
    }
    enc.write_all(&buf)?;
    enc.finish()?;
    debug_assert_eq!(written, count);
    Ok(())
}

fn data_array_open<W: Write>(
    w: &mut W,
    indent: &str,
    vtk_type: &str,
    name: Option<&str>,
    components: usize,
) -> io::Result<()> {
    write!(w, "{indent}<DataArray type=\"{vtk_type}\"")?;
    if let Some(name) = name {
        write!(w, " Name=\"{}\"", xml_escape(name))?;
    }
    write!(w, " NumberOfComponents=\"{components}\" format=\"binary\">")
}

fn write_field<W: Write>(w: &mut W, indent: &str, field: &Field<'_>) -> io::Result<()> {
    let d = &field.data;
    data_array_open(w, indent, d.vtk_type(), Some(field.name), d.components())?;
    match d {
        FieldData::Scalar(v) => {
            write_base64_block(w, v.len(), v.iter().map(|x| x.to_le_bytes()))?;
        }
        FieldData::Vector(v) => {
            write_base64_block(w, 3 * v.len(), v.iter().flatten().map(|x| x.to_le_bytes()))?
        }
        FieldData::Vector2(v) => write_base64_block(
            w,
            3 * v.len(),
            v.iter()
                .flat_map(|p| [p[0], p[1], 0.0])
                .map(|x| x.to_le_bytes()),
        )?,
        FieldData::Tensor(v) => {
            write_base64_block(w, 9 * v.len(), v.iter().flatten().map(|x| x.to_le_bytes()))?
        }
        FieldData::Int(v) => write_base64_block(w, v.len(), v.iter().map(|x| x.to_le_bytes()))?,
    }
    writeln!(w, "</DataArray>")
}

/// Writes a `<PointData>` / `<CellData>` block, naming the first scalar and vector as active.
fn write_attribute_block<W: Write>(w: &mut W, tag: &str, fields: &[Field<'_>]) -> io::Result<()> {
    if fields.is_empty() {
        return Ok(());
    }
    write!(w, "      <{tag}")?;
    if let Some(f) = fields.iter().find(|f| f.data.components() == 1) {
        write!(w, " Scalars=\"{}\"", xml_escape(f.name))?;
    }
    if let Some(f) = fields.iter().find(|f| f.data.components() == 3) {
        write!(w, " Vectors=\"{}\"", xml_escape(f.name))?;
    }
    writeln!(w, ">")?;
    for f in fields {
        write_field(w, "        ", f)?;
    }
    writeln!(w, "      </{tag}>")
}

/// Checks names (non-empty, unique) and lengths of a set of fields.
fn check_fields(
    path: &Path,
    what: &str,
    fields: &[Field<'_>],
    expected_len: usize,
) -> Result<(), OutputError> {
    for (i, f) in fields.iter().enumerate() {
        if f.name.trim().is_empty() {
            return Err(OutputError::invalid(
                path,
                format!("{what} field {i} has an empty name"),
            ));
        }
        if fields[..i].iter().any(|g| g.name == f.name) {
            return Err(OutputError::invalid(
                path,
                format!("{what} field name `{}` is used twice", f.name),
            ));
        }
        if f.data.len() != expected_len {
            return Err(OutputError::invalid(
                path,
                format!(
                    "{what} field `{}` has {} entries, expected {expected_len}",
                    f.name,
                    f.data.len()
                ),
            ));
        }
    }
    Ok(())
}

const HEADER: &str = "<?xml version=\"1.0\"?>\n";

fn vtk_file_open<W: Write>(w: &mut W, kind: &str) -> io::Result<()> {
    write!(w, "{HEADER}")?;
    writeln!(
        w,
        "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    )
}

fn write_points_block<W: Write>(w: &mut W, points: &[[f64; 3]]) -> io::Result<()> {
    writeln!(w, "      <Points>")?;
    data_array_open(w, "        ", "Float64", Some("Points"), 3)?;
    write_base64_block(
        w,
        3 * points.len(),
        points.iter().flatten().map(|x| x.to_le_bytes()),
    )?;
    writeln!(w, "</DataArray>")?;
    writeln!(w, "      </Points>")
}

fn write_cells_block<W, C, O, T>(
    w: &mut W,
    n_connectivity: usize,
    connectivity: C,
    n_cells: usize,
    offsets: O,
    types: T,
) -> io::Result<()>
where
    W: Write,
    C: Iterator<Item = i64>,
    O: Iterator<Item = i64>,
    T: Iterator<Item = u8>,
{
    writeln!(w, "      <Cells>")?;
    data_array_open(w, "        ", "Int64", Some("connectivity"), 1)?;
    write_base64_block(w, n_connectivity, connectivity.map(i64::to_le_bytes))?;
    writeln!(w, "</DataArray>")?;
    data_array_open(w, "        ", "Int64", Some("offsets"), 1)?;
    write_base64_block(w, n_cells, offsets.map(i64::to_le_bytes))?;
    writeln!(w, "</DataArray>")?;
    data_array_open(w, "        ", "UInt8", Some("types"), 1)?;
    write_base64_block(w, n_cells, types.map(|t| [t]))?;
    writeln!(w, "</DataArray>")?;
    writeln!(w, "      </Cells>")
}

// ---------------------------------------------------------------------------------------------
// Public writers
// ---------------------------------------------------------------------------------------------

/// 2D positions (m) as VTK points with z = 0.
pub fn lift_2d(points: &[[f64; 2]]) -> Vec<[f64; 3]> {
    points.iter().map(|p| [p[0], p[1], 0.0]).collect()
}

/// Writes particles as a VTK unstructured grid (`.vtu`) with one `VTK_VERTEX` cell per point,
/// so that ParaView shows them directly (Points representation or Point Gaussian).
///
/// `points` are positions in m (use z = 0 in 2D); each field has one entry per point.
pub fn write_points_vtu(
    path: impl AsRef<Path>,
    points: &[[f64; 3]],
    fields: &[Field<'_>],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_fields(path, "point", fields, points.len())?;
    let n = points.len();
    write_atomic_with(path, |w| {
        vtk_file_open(w, "UnstructuredGrid")?;
        writeln!(w, "  <UnstructuredGrid>")?;
        writeln!(
            w,
            "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
        )?;
        write_attribute_block(w, "PointData", fields)?;
        write_points_block(w, points)?;
        write_cells_block(
            w,
            n,
            0..n as i64,
            n,
            1..=n as i64,
            std::iter::repeat_n(CellType::Vertex.vtk_id(), n),
        )?;
        writeln!(w, "    </Piece>")?;
        writeln!(w, "  </UnstructuredGrid>")?;
        writeln!(w, "</VTKFile>")
    })
}

/// Writes an unstructured mesh (`.vtu`): triangles, quads, tetrahedra, hexahedra (mixed
/// allowed), with fields on points (one entry per point) and on cells (one per cell).
///
/// `points` are node positions in m (z = 0 in 2D). Node indices are checked against the number
/// of points.
pub fn write_mesh_vtu(
    path: impl AsRef<Path>,
    points: &[[f64; 3]],
    cells: &[Cell],
    point_fields: &[Field<'_>],
    cell_fields: &[Field<'_>],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_fields(path, "point", point_fields, points.len())?;
    check_fields(path, "cell", cell_fields, cells.len())?;
    for f in point_fields {
        if cell_fields.iter().any(|g| g.name == f.name) {
            // Same name on points and cells is allowed by VTK but confusing: reject it.
            return Err(OutputError::invalid(
                path,
                format!("field name `{}` is used for both points and cells", f.name),
            ));
        }
    }
    if let Some((i, c)) = cells
        .iter()
        .enumerate()
        .find(|(_, c)| c.nodes().iter().any(|&n| n >= points.len()))
    {
        return Err(OutputError::invalid(
            path,
            format!(
                "cell {i} ({:?}) refers to node {}, but there are only {} points",
                c.cell_type(),
                c.nodes().iter().max().copied().unwrap_or(0),
                points.len()
            ),
        ));
    }
    let n_conn: usize = cells.iter().map(|c| c.nodes().len()).sum();
    let offsets = cells.iter().scan(0i64, |acc, c| {
        *acc += c.nodes().len() as i64;
        Some(*acc)
    });
    write_atomic_with(path, |w| {
        vtk_file_open(w, "UnstructuredGrid")?;
        writeln!(w, "  <UnstructuredGrid>")?;
        writeln!(
            w,
            "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
            points.len(),
            cells.len()
        )?;
        write_attribute_block(w, "PointData", point_fields)?;
        write_attribute_block(w, "CellData", cell_fields)?;
        write_points_block(w, points)?;
        write_cells_block(
            w,
            n_conn,
            cells
                .iter()
                .flat_map(|c| c.nodes().iter().map(|&n| n as i64)),
            cells.len(),
            offsets,
            cells.iter().map(|c| c.cell_type().vtk_id()),
        )?;
        writeln!(w, "    </Piece>")?;
        writeln!(w, "  </UnstructuredGrid>")?;
        writeln!(w, "</VTKFile>")
    })
}

/// Writes a field on a regular background grid as VTK image data (`.vti`).
///
/// `dims` is the number of grid points along x, y, z (use `dims[2] = 1` in 2D), `origin` the
/// position of point (0, 0, 0) in m and `spacing` the distance between points in m. Fields are
/// point data with one entry per grid point, x varying fastest: entry `i + nx (j + ny k)` is at
/// `origin + (i, j, k) * spacing`. NaN is allowed (e.g. "never filled" in a fill-time map).
pub fn write_image_vti(
    path: impl AsRef<Path>,
    origin: [f64; 3],
    spacing: [f64; 3],
    dims: [usize; 3],
    fields: &[Field<'_>],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    if dims.contains(&0) {
        return Err(OutputError::invalid(
            path,
            format!("grid dimensions must be at least 1 along each axis, found {dims:?}"),
        ));
    }
    if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(OutputError::invalid(
            path,
            format!("grid spacing must be finite and positive, found {spacing:?}"),
        ));
    }
    if origin.iter().any(|o| !o.is_finite()) {
        return Err(OutputError::invalid(
            path,
            format!("grid origin must be finite, found {origin:?}"),
        ));
    }
    let n = dims[0] * dims[1] * dims[2];
    check_fields(path, "point", fields, n)?;
    let extent = format!("0 {} 0 {} 0 {}", dims[0] - 1, dims[1] - 1, dims[2] - 1);
    let triple = |v: [f64; 3]| format!("{} {} {}", fmt_f64(v[0]), fmt_f64(v[1]), fmt_f64(v[2]));
    write_atomic_with(path, |w| {
        vtk_file_open(w, "ImageData")?;
        writeln!(
            w,
            "  <ImageData WholeExtent=\"{extent}\" Origin=\"{}\" Spacing=\"{}\">",
            triple(origin),
            triple(spacing)
        )?;
        writeln!(w, "    <Piece Extent=\"{extent}\">")?;
        write_attribute_block(w, "PointData", fields)?;
        writeln!(w, "    </Piece>")?;
        writeln!(w, "  </ImageData>")?;
        writeln!(w, "</VTKFile>")
    })
}

// ---------------------------------------------------------------------------------------------
// PVD time series
// ---------------------------------------------------------------------------------------------

/// One entry of a `.pvd` collection.
#[derive(Debug, Clone, PartialEq)]
pub struct PvdEntry {
    /// Simulated time in s.
    pub time: f64,
    /// Block index within the time step (e.g. 0 = particles, 1 = mesh).
    pub part: usize,
    /// File name relative to the folder of the `.pvd` file.
    pub file: String,
}

/// A ParaView time series (`<name>.pvd` in `dir`), rewritten atomically after every addition so
/// that it is always a valid file listing only complete frames.
#[derive(Debug, Clone)]
pub struct PvdSeries {
    path: PathBuf,
    entries: Vec<PvdEntry>,
}

impl PvdSeries {
    /// Starts a new, empty series `<dir>/<name>.pvd` (written immediately; the folder must
    /// exist). An existing file of that name is replaced.
    pub fn new(dir: impl AsRef<Path>, name: &str) -> Result<Self, OutputError> {
        let path = dir.as_ref().join(format!("{name}.pvd"));
        if name.is_empty() || name.contains(['/', '\\']) {
            return Err(OutputError::invalid(
                &path,
                format!("series name must be a plain non-empty file stem, found `{name}`"),
            ));
        }
        let series = Self {
            path,
            entries: Vec::new(),
        };
        series.write()?;
        Ok(series)
    }

    /// Re-opens an existing series after a restart, keeping only the entries with
    /// `time <= keep_until` (s); the file is rewritten at once.
    pub fn resume(dir: impl AsRef<Path>, name: &str, keep_until: f64) -> Result<Self, OutputError> {
        let path = dir.as_ref().join(format!("{name}.pvd"));
        let text =
            std::fs::read_to_string(&path).map_err(|e| OutputError::io("reading", &path, e))?;
        let mut entries = parse_pvd(&path, &text)?;
        entries.retain(|e| e.time <= keep_until);
        let series = Self { path, entries };
        series.write()?;
        Ok(series)
    }

    /// Path of the `.pvd` file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The entries so far.
    pub fn entries(&self) -> &[PvdEntry] {
        &self.entries
    }

    /// Adds `file` (relative to the `.pvd`'s folder) at simulated time `time` (s) as part 0.
    pub fn add(&mut self, time: f64, file: &str) -> Result<(), OutputError> {
        self.add_part(time, 0, file)
    }

    /// Adds block `part` of the time step `time` (s). Several parts may share one time.
    pub fn add_part(&mut self, time: f64, part: usize, file: &str) -> Result<(), OutputError> {
        if !time.is_finite() {
            return Err(OutputError::invalid(
                &self.path,
                format!("time step must be finite, found {time}"),
            ));
        }
        if file.is_empty() {
            return Err(OutputError::invalid(&self.path, "empty data file name"));
        }
        if let Some(last) = self.entries.last() {
            if time < last.time {
                return Err(OutputError::invalid(
                    &self.path,
                    format!(
                        "times must not decrease: {} after {}",
                        fmt_f64(time),
                        fmt_f64(last.time)
                    ),
                ));
            }
        }
        self.entries.push(PvdEntry {
            time,
            part,
            file: file.to_string(),
        });
        if let Err(e) = self.write() {
            self.entries.pop();
            return Err(e);
        }
        Ok(())
    }

    fn write(&self) -> Result<(), OutputError> {
        let mut s = String::with_capacity(200 + 90 * self.entries.len());
        s.push_str(HEADER);
        s.push_str(
            "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for e in &self.entries {
            let _ = writeln!(
                s,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"{}\" file=\"{}\"/>",
                fmt_f64(e.time),
                e.part,
                xml_escape(&e.file)
            );
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(&self.path, s.as_bytes())
    }
}

fn xml_unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Extracts `name="value"` from one tag's text.
fn attribute<'t>(tag: &'t str, name: &str) -> Option<&'t str> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
}

/// Reads the `<DataSet>` entries of a `.pvd` written by [`PvdSeries`].
fn parse_pvd(path: &Path, text: &str) -> Result<Vec<PvdEntry>, OutputError> {
    if !text.contains("type=\"Collection\"") {
        return Err(OutputError::Parse {
            path: path.to_path_buf(),
            line: 1,
            message: "expected a VTKFile of type Collection".into(),
        });
    }
    let mut entries = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some(pos) = line.find("<DataSet") else {
            continue;
        };
        let tag = &line[pos..];
        let bad = |message: String| OutputError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            message,
        };
        let time = attribute(tag, "timestep")
            .ok_or_else(|| bad("DataSet without timestep".into()))?
            .parse::<f64>()
            .map_err(|e| bad(format!("timestep is not a number: {e}")))?;
        let part = match attribute(tag, "part") {
            Some(p) => p
                .parse::<usize>()
                .map_err(|e| bad(format!("part is not an index: {e}")))?,
            None => 0,
        };
        let file =
            xml_unescape(attribute(tag, "file").ok_or_else(|| bad("DataSet without file".into()))?);
        entries.push(PvdEntry { time, part, file });
    }
    Ok(entries)
}

mod read;
pub use read::{entry_path, read_pvd, read_vtu, VtuArray, VtuFrame};

#[cfg(test)]
mod tests;
