//! Restart files: a small self-checking binary container for the state of a run.
//!
//! A checkpoint holds the solver kind (`"sph"`, `"darcy"`, `"fem"`, ...), the hash of the deck
//! that produced it, the simulated time (s), the step counter and any number of named sections
//! of raw little-endian arrays (`f64`, `u64`, `u32`, `u8`). It is written with
//! [`write_atomic`](crate::write_atomic) (temporary file, fsync, rename), so a run killed while
//! writing leaves the previous checkpoint intact.
//!
//! # Layout (all integers and floats little endian)
//! ```text
//! magic            8 bytes  "RFCHKPT\0"
//! format version   u32      FORMAT_VERSION
//! deck hash        u64
//! kind             u32 length + UTF-8 bytes
//! time             f64      s
//! step             u64
//! section count    u32
//! per section:     u32 name length + UTF-8 name, u8 type (0 f64, 1 u64, 2 u32, 3 u8),
//!                  u64 element count, the elements
//! checksum         u64      FNV-1a 64 of every byte before it
//! ```
//! [`Checkpoint::read`] refuses a file with another magic, another format version, a bad
//! checksum (truncated or corrupted), another solver kind or another deck hash, each with a
//! message saying what was expected and what was found. Element counts are checked against the
//! bytes present before anything is allocated.

use std::path::{Path, PathBuf};

use crate::OutputError;

/// First eight bytes of every checkpoint file.
pub const MAGIC: [u8; 8] = *b"RFCHKPT\0";

/// Version of the layout written by this build; files of any other version are refused.
pub const FORMAT_VERSION: u32 = 1;

/// FNV-1a 64-bit hash of `bytes` (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The data of one named section.
#[derive(Debug, Clone, PartialEq)]
pub enum SectionData {
    /// 64-bit floats (positions, velocities, pressures...).
    F64(Vec<f64>),
    /// 64-bit unsigned integers (ids, counters).
    U64(Vec<u64>),
    /// 32-bit unsigned integers (indices).
    U32(Vec<u32>),
    /// Bytes (flags).
    U8(Vec<u8>),
}

impl SectionData {
    fn type_code(&self) -> u8 {
        match self {
            SectionData::F64(_) => 0,
            SectionData::U64(_) => 1,
            SectionData::U32(_) => 2,
            SectionData::U8(_) => 3,
        }
    }

    fn type_name(&self) -> &'static str {
        type_name(self.type_code())
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            SectionData::F64(v) => v.len(),
            SectionData::U64(v) => v.len(),
            SectionData::U32(v) => v.len(),
            SectionData::U8(v) => v.len(),
        }
    }

    /// True when the section holds no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn type_name(code: u8) -> &'static str {
    match code {
        0 => "f64",
        1 => "u64",
        2 => "u32",
        3 => "u8",
        _ => "unknown",
    }
}

fn element_size(code: u8) -> Option<usize> {
    match code {
        0 | 1 => Some(8),
        2 => Some(4),
        3 => Some(1),
        _ => None,
    }
}

/// Builds a checkpoint section by section, then writes it atomically.
///
/// ```
/// use output::checkpoint::{Checkpoint, CheckpointWriter};
/// # fn main() -> Result<(), output::OutputError> {
/// # let dir = std::env::temp_dir().join(format!("ckpt-doc-{}", std::process::id()));
/// # std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("checkpoint.bin");
/// CheckpointWriter::new("sph", 0xdead_beef, 0.25, 1000)
///     .f64s("position", &[0.0, 0.1, 0.2])
///     .u32s("id", &[0, 1, 2])
///     .write_atomic(&path)?;
/// let c = Checkpoint::read(&path, "sph", 0xdead_beef)?;
/// assert_eq!((c.time(), c.step()), (0.25, 1000));
/// assert_eq!(c.f64s_exact("position", 3)?, &[0.0, 0.1, 0.2]);
/// # std::fs::remove_dir_all(&dir).ok();
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone)]
pub struct CheckpointWriter {
    kind: String,
    deck_hash: u64,
    time: f64,
    step: u64,
    sections: Vec<(String, SectionData)>,
}

impl CheckpointWriter {
    /// A checkpoint of solver `kind` for the deck with hash `deck_hash`, at simulated time
    /// `time` (s) after `step` steps.
    pub fn new(kind: &str, deck_hash: u64, time: f64, step: u64) -> Self {
        CheckpointWriter {
            kind: kind.to_string(),
            deck_hash,
            time,
            step,
            sections: Vec::new(),
        }
    }

    /// Adds a section of any type.
    pub fn section(mut self, name: &str, data: SectionData) -> Self {
        self.sections.push((name.to_string(), data));
        self
    }

    /// Adds an `f64` section.
    pub fn f64s(self, name: &str, values: &[f64]) -> Self {
        self.section(name, SectionData::F64(values.to_vec()))
    }

    /// Adds a `u64` section.
    pub fn u64s(self, name: &str, values: &[u64]) -> Self {
        self.section(name, SectionData::U64(values.to_vec()))
    }

    /// Adds a `u32` section.
    pub fn u32s(self, name: &str, values: &[u32]) -> Self {
        self.section(name, SectionData::U32(values.to_vec()))
    }

    /// Adds a `u8` section.
    pub fn u8s(self, name: &str, values: &[u8]) -> Self {
        self.section(name, SectionData::U8(values.to_vec()))
    }

    /// Adds every `(name, values)` pair as an `f64` section (the form the solver state
    /// snapshots give, e.g. `darcy::state::DarcyState::to_sections`).
    pub fn f64_sections<S: AsRef<str>>(mut self, sections: Vec<(S, Vec<f64>)>) -> Self {
        for (name, values) in sections {
            self.sections
                .push((name.as_ref().to_string(), SectionData::F64(values)));
        }
        self
    }

    /// The file content. Fails (naming `path`, used for the message only) on two sections of
    /// the same name or a name or kind longer than `u32::MAX` bytes.
    pub fn to_bytes(&self, path: &Path) -> Result<Vec<u8>, OutputError> {
        for (i, (name, _)) in self.sections.iter().enumerate() {
            if self.sections[..i].iter().any(|(n, _)| n == name) {
                return Err(OutputError::invalid(
                    path,
                    format!("checkpoint section `{name}` given twice, expected unique names"),
                ));
            }
        }
        let len32 = |s: &str, what: &str| {
            u32::try_from(s.len()).map_err(|_| {
                OutputError::invalid(
                    path,
                    format!(
                        "{what} is {} bytes long, expected at most {}",
                        s.len(),
                        u32::MAX
                    ),
                )
            })
        };
        let payload: usize = self
            .sections
            .iter()
            .map(|(n, d)| n.len() + 13 + d.len() * element_size(d.type_code()).unwrap_or(8))
            .sum();
        let mut b = Vec::with_capacity(64 + self.kind.len() + payload);
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&self.deck_hash.to_le_bytes());
        b.extend_from_slice(&len32(&self.kind, "solver kind")?.to_le_bytes());
        b.extend_from_slice(self.kind.as_bytes());
        b.extend_from_slice(&self.time.to_le_bytes());
        b.extend_from_slice(&self.step.to_le_bytes());
        let count = u32::try_from(self.sections.len())
            .map_err(|_| OutputError::invalid(path, "more than u32::MAX checkpoint sections"))?;
        b.extend_from_slice(&count.to_le_bytes());
        for (name, data) in &self.sections {
            b.extend_from_slice(&len32(name, "section name")?.to_le_bytes());
            b.extend_from_slice(name.as_bytes());
            b.push(data.type_code());
            b.extend_from_slice(&(data.len() as u64).to_le_bytes());
            match data {
                SectionData::F64(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
                SectionData::U64(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
                SectionData::U32(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
                SectionData::U8(v) => b.extend_from_slice(v),
            }
        }
        let sum = fnv1a64(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        Ok(b)
    }

    /// Writes the checkpoint to `path` atomically (temporary name, fsync, rename).
    pub fn write_atomic(&self, path: impl AsRef<Path>) -> Result<(), OutputError> {
        let path = path.as_ref();
        let bytes = self.to_bytes(path)?;
        crate::write_atomic(path, &bytes)
    }
}

/// A checkpoint read back and checked (see the module documentation).
#[derive(Debug, Clone)]
pub struct Checkpoint {
    path: PathBuf,
    version: u32,
    deck_hash: u64,
    kind: String,
    time: f64,
    step: u64,
    sections: Vec<(String, SectionData)>,
}

/// Bounds-checked little-endian reader over the checkpoint bytes.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], OutputError> {
        let remaining = self.bytes.len() - self.pos;
        if n > remaining {
            return Err(OutputError::invalid(
                self.path,
                format!(
                    "checkpoint is truncated or corrupted: {what} needs {n} bytes at offset {}, \
                     only {remaining} left",
                    self.pos
                ),
            ));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, OutputError> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, OutputError> {
        let mut a = [0u8; 4];
        a.copy_from_slice(self.take(4, what)?);
        Ok(u32::from_le_bytes(a))
    }
    fn u64(&mut self, what: &str) -> Result<u64, OutputError> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.take(8, what)?);
        Ok(u64::from_le_bytes(a))
    }
    fn f64(&mut self, what: &str) -> Result<f64, OutputError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    fn string(&mut self, what: &str) -> Result<String, OutputError> {
        let n = self.u32(what)? as usize;
        let raw = self.take(n, what)?;
        String::from_utf8(raw.to_vec()).map_err(|_| {
            OutputError::invalid(
                self.path,
                format!("checkpoint {what} is not valid UTF-8, expected text"),
            )
        })
    }
}

impl Checkpoint {
    /// Reads and checks the checkpoint at `path`: magic, format version, checksum, then that it
    /// was written by solver `expected_kind` for the deck with hash `expected_deck_hash`.
    pub fn read(
        path: impl AsRef<Path>,
        expected_kind: &str,
        expected_deck_hash: u64,
    ) -> Result<Checkpoint, OutputError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| OutputError::io("reading", path, e))?;
        Self::from_bytes(&bytes, path, expected_kind, expected_deck_hash)
    }

    /// Like [`Checkpoint::read`] on bytes already in memory; `path` names the file in messages.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        expected_kind: &str,
        expected_deck_hash: u64,
    ) -> Result<Checkpoint, OutputError> {
        let c = Self::parse(bytes, path)?;
        if c.kind != expected_kind {
            return Err(OutputError::invalid(
                path,
                format!(
                    "checkpoint was written by the `{}` solver, this run uses the `{expected_kind}` \
                     solver",
                    c.kind
                ),
            ));
        }
        if c.deck_hash != expected_deck_hash {
            return Err(OutputError::invalid(
                path,
                format!(
                    "checkpoint was written by a different deck (hash {:016x}, this deck \
                     {expected_deck_hash:016x}); restart with the deck that wrote it or start \
                     a fresh run",
                    c.deck_hash
                ),
            ));
        }
        Ok(c)
    }

    /// Parses and checks the container only (magic, version, checksum, structure), without
    /// checking the solver kind or the deck hash.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Checkpoint, OutputError> {
        let bad = |m: String| OutputError::invalid(path, m);
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(bad(format!(
                "not a resinflow checkpoint: expected the magic bytes {:?} at the start, found {:?}",
                String::from_utf8_lossy(&MAGIC),
                String::from_utf8_lossy(&bytes[..bytes.len().min(MAGIC.len())])
            )));
        }
        let mut cur = Cursor {
            bytes,
            pos: MAGIC.len(),
            path,
        };
        let version = cur.u32("format version")?;
        if version != FORMAT_VERSION {
            return Err(bad(format!(
                "checkpoint format version {version} is not supported by this build, which \
                 reads version {FORMAT_VERSION}; start a fresh run"
            )));
        }
        // Header (20 bytes) plus checksum (8) at least.
        if bytes.len() < MAGIC.len() + 4 + 8 + 8 {
            return Err(bad(format!(
                "checkpoint is truncated: {} bytes, expected at least {}",
                bytes.len(),
                MAGIC.len() + 4 + 8 + 8
            )));
        }
        let body_len = bytes.len() - 8;
        let mut stored = [0u8; 8];
        stored.copy_from_slice(&bytes[body_len..]);
        let stored = u64::from_le_bytes(stored);
        let computed = fnv1a64(&bytes[..body_len]);
        if stored != computed {
            return Err(bad(format!(
                "checkpoint is truncated or corrupted: checksum {computed:016x} of its {body_len} \
                 bytes does not match the stored {stored:016x}"
            )));
        }
        cur.bytes = &bytes[..body_len];
        let deck_hash = cur.u64("deck hash")?;
        let kind = cur.string("solver kind")?;
        let time = cur.f64("time")?;
        let step = cur.u64("step")?;
        let count = cur.u32("section count")? as usize;
        let mut sections: Vec<(String, SectionData)> = Vec::new();
        for k in 0..count {
            let name = cur.string(&format!("name of section {k}"))?;
            let code = cur.u8(&format!("type of section `{name}`"))?;
            let size = element_size(code).ok_or_else(|| {
                bad(format!(
                    "section `{name}` has type code {code}, expected 0 (f64), 1 (u64), 2 (u32) \
                     or 3 (u8)"
                ))
            })?;
            let n = cur.u64(&format!("length of section `{name}`"))?;
            let nbytes = usize::try_from(n)
                .ok()
                .and_then(|n| n.checked_mul(size))
                .ok_or_else(|| bad(format!("section `{name}` declares {n} elements: too many")))?;
            let raw = cur.take(nbytes, &format!("data of section `{name}`"))?;
            let data = match code {
                0 => SectionData::F64(
                    raw.chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                        .collect(),
                ),
                1 => SectionData::U64(
                    raw.chunks_exact(8)
                        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
                        .collect(),
                ),
                2 => SectionData::U32(
                    raw.chunks_exact(4)
                        .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
                        .collect(),
                ),
                _ => SectionData::U8(raw.to_vec()),
            };
            if sections.iter().any(|(n, _)| *n == name) {
                return Err(bad(format!("section `{name}` appears twice")));
            }
            sections.push((name, data));
        }
        if cur.pos != body_len {
            return Err(bad(format!(
                "checkpoint has {} unexpected bytes after its last section",
                body_len - cur.pos
            )));
        }
        Ok(Checkpoint {
            path: path.to_path_buf(),
            version,
            deck_hash,
            kind,
            time,
            step,
            sections,
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// Format version of the file (always [`FORMAT_VERSION`] once read).
    pub fn version(&self) -> u32 {
        self.version
    }
    /// Hash of the deck that wrote it.
    pub fn deck_hash(&self) -> u64 {
        self.deck_hash
    }
    /// Solver kind that wrote it.
    pub fn kind(&self) -> &str {
        &self.kind
    }
    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Step counter.
    pub fn step(&self) -> u64 {
        self.step
    }
    /// Names of the sections, in file order.
    pub fn section_names(&self) -> Vec<&str> {
        self.sections.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The section `name`, or an error listing the sections present.
    pub fn section(&self, name: &str) -> Result<&SectionData, OutputError> {
        self.sections
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, d)| d)
            .ok_or_else(|| {
                OutputError::invalid(
                    &self.path,
                    format!(
                        "checkpoint has no section `{name}` (sections: {})",
                        self.section_names().join(", ")
                    ),
                )
            })
    }

    fn wrong_type(&self, name: &str, expected: &str, found: &SectionData) -> OutputError {
        OutputError::invalid(
            &self.path,
            format!(
                "checkpoint section `{name}` holds {} values, expected {expected}",
                found.type_name()
            ),
        )
    }

    fn check_len(&self, name: &str, found: usize, expected: usize) -> Result<(), OutputError> {
        if found != expected {
            return Err(OutputError::invalid(
                &self.path,
                format!("checkpoint section `{name}` has {found} values, expected {expected}"),
            ));
        }
        Ok(())
    }

    /// The `f64` section `name`.
    pub fn f64s(&self, name: &str) -> Result<&[f64], OutputError> {
        match self.section(name)? {
            SectionData::F64(v) => Ok(v),
            other => Err(self.wrong_type(name, "f64", other)),
        }
    }
    /// The `u64` section `name`.
    pub fn u64s(&self, name: &str) -> Result<&[u64], OutputError> {
        match self.section(name)? {
            SectionData::U64(v) => Ok(v),
            other => Err(self.wrong_type(name, "u64", other)),
        }
    }
    /// The `u32` section `name`.
    pub fn u32s(&self, name: &str) -> Result<&[u32], OutputError> {
        match self.section(name)? {
            SectionData::U32(v) => Ok(v),
            other => Err(self.wrong_type(name, "u32", other)),
        }
    }
    /// The `u8` section `name`.
    pub fn u8s(&self, name: &str) -> Result<&[u8], OutputError> {
        match self.section(name)? {
            SectionData::U8(v) => Ok(v),
            other => Err(self.wrong_type(name, "u8", other)),
        }
    }
    /// The `f64` section `name`, which must hold exactly `len` values.
    pub fn f64s_exact(&self, name: &str, len: usize) -> Result<&[f64], OutputError> {
        let v = self.f64s(name)?;
        self.check_len(name, v.len(), len)?;
        Ok(v)
    }
    /// The `u64` section `name`, which must hold exactly `len` values.
    pub fn u64s_exact(&self, name: &str, len: usize) -> Result<&[u64], OutputError> {
        let v = self.u64s(name)?;
        self.check_len(name, v.len(), len)?;
        Ok(v)
    }
    /// The `u32` section `name`, which must hold exactly `len` values.
    pub fn u32s_exact(&self, name: &str, len: usize) -> Result<&[u32], OutputError> {
        let v = self.u32s(name)?;
        self.check_len(name, v.len(), len)?;
        Ok(v)
    }
    /// The `u8` section `name`, which must hold exactly `len` values.
    pub fn u8s_exact(&self, name: &str, len: usize) -> Result<&[u8], OutputError> {
        let v = self.u8s(name)?;
        self.check_len(name, v.len(), len)?;
        Ok(v)
    }

    /// Every `f64` section as `(name, values)`, in file order (the input of the solver state
    /// snapshots' `from_sections`).
    pub fn f64_sections(&self) -> Vec<(String, Vec<f64>)> {
        self.sections
            .iter()
            .filter_map(|(n, d)| match d {
                SectionData::F64(v) => Some((n.clone(), v.clone())),
                _ => None,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    fn sample() -> CheckpointWriter {
        let f: Vec<f64> = (0..50)
            .map(|i| (i as f64 * 0.37).sin() * 1e-3)
            .chain([f64::NAN, f64::INFINITY, -0.0, f64::MIN_POSITIVE / 4.0])
            .collect();
        CheckpointWriter::new("sph", 0x0123_4567_89ab_cdef, 1.25e-3, 4242)
            .f64s("position", &f)
            .u64s("id", &[0, 1, u64::MAX, 1 << 40])
            .u32s("cell", &[7, 0, u32::MAX])
            .u8s("flags", &[0, 1, 255])
            .f64s("empty", &[])
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = TempDir::new("ckpt-roundtrip");
        let path = dir.path().join("checkpoint.bin");
        let w = sample();
        w.write_atomic(&path).unwrap();
        let c = Checkpoint::read(&path, "sph", 0x0123_4567_89ab_cdef).unwrap();
        assert_eq!(c.kind(), "sph");
        assert_eq!(c.version(), FORMAT_VERSION);
        assert_eq!(c.time().to_bits(), 1.25e-3f64.to_bits());
        assert_eq!(c.step(), 4242);
        let SectionData::F64(expected) = &w.sections[0].1 else {
            unreachable!()
        };
        let got = c.f64s_exact("position", expected.len()).unwrap();
        assert!(got
            .iter()
            .zip(expected)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(c.u64s("id").unwrap(), &[0, 1, u64::MAX, 1 << 40]);
        assert_eq!(c.u32s_exact("cell", 3).unwrap(), &[7, 0, u32::MAX]);
        assert_eq!(c.u8s("flags").unwrap(), &[0, 1, 255]);
        assert!(c.f64s("empty").unwrap().is_empty());
        assert_eq!(
            c.section_names(),
            vec!["position", "id", "cell", "flags", "empty"]
        );
        assert_eq!(c.f64_sections().len(), 2);
        // no temporary file left
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["checkpoint.bin".to_string()]);
    }

    #[test]
    fn accessors_refuse_missing_mistyped_and_missized_sections() {
        let bytes = sample().to_bytes(Path::new("c.bin")).unwrap();
        let c = Checkpoint::from_bytes(&bytes, Path::new("c.bin"), "sph", 0x0123_4567_89ab_cdef)
            .unwrap();
        let e = c.f64s("velocity").unwrap_err().to_string();
        assert!(
            e.contains("no section `velocity`") && e.contains("position"),
            "{e}"
        );
        let e = c.u32s("position").unwrap_err().to_string();
        assert!(e.contains("holds f64 values, expected u32"), "{e}");
        let e = c.u32s_exact("cell", 4).unwrap_err().to_string();
        assert!(e.contains("has 3 values, expected 4"), "{e}");
        let e = CheckpointWriter::new("sph", 1, 0.0, 0)
            .f64s("a", &[1.0])
            .u8s("a", &[1])
            .to_bytes(Path::new("c.bin"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`a` given twice"), "{e}");
    }

    #[test]
    fn truncation_at_every_97th_byte_is_refused() {
        let bytes = sample().to_bytes(Path::new("c.bin")).unwrap();
        let mut cuts: Vec<usize> = (0..bytes.len()).step_by(97).collect();
        cuts.extend([bytes.len() - 1, bytes.len() - 8, 1, 12]);
        for cut in cuts {
            let r = Checkpoint::from_bytes(
                &bytes[..cut],
                Path::new("c.bin"),
                "sph",
                0x0123_4567_89ab_cdef,
            );
            let e = r.expect_err("truncated checkpoint accepted").to_string();
            assert!(
                e.contains("truncated") || e.contains("not a resinflow checkpoint"),
                "cut {cut}: {e}"
            );
        }
    }

    #[test]
    fn every_flipped_byte_is_refused() {
        let bytes = sample().to_bytes(Path::new("c.bin")).unwrap();
        for i in 0..bytes.len() {
            for bit in [0x01u8, 0x80] {
                let mut b = bytes.clone();
                b[i] ^= bit;
                let r =
                    Checkpoint::from_bytes(&b, Path::new("c.bin"), "sph", 0x0123_4567_89ab_cdef);
                let e = r.expect_err("corrupted checkpoint accepted").to_string();
                assert!(
                    e.contains("corrupted") || e.contains("magic") || e.contains("format version"),
                    "byte {i}: {e}"
                );
            }
        }
    }

    #[test]
    fn wrong_deck_kind_and_version_are_refused() {
        let p = Path::new("out/case/checkpoint.bin");
        let bytes = sample().to_bytes(p).unwrap();
        let e = Checkpoint::from_bytes(&bytes, p, "sph", 0x1111)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("checkpoint was written by a different deck (hash 0123456789abcdef, this deck 0000000000001111)"),
            "{e}"
        );
        assert!(e.contains("out/case/checkpoint.bin"), "{e}");
        let e = Checkpoint::from_bytes(&bytes, p, "darcy", 0x0123_4567_89ab_cdef)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`sph` solver") && e.contains("`darcy` solver"),
            "{e}"
        );
        for version in [0u32, FORMAT_VERSION + 1] {
            // A well-formed file of another version (checksum recomputed).
            let mut b = bytes[..bytes.len() - 8].to_vec();
            b[8..12].copy_from_slice(&version.to_le_bytes());
            let sum = fnv1a64(&b);
            b.extend_from_slice(&sum.to_le_bytes());
            let e = Checkpoint::from_bytes(&b, p, "sph", 0x0123_4567_89ab_cdef)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("format version {version} is not supported")),
                "{e}"
            );
        }
        let e = Checkpoint::from_bytes(b"hello world, not a checkpoint", p, "sph", 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a resinflow checkpoint"), "{e}");
        let e = Checkpoint::read(Path::new("/nonexistent/ckpt.bin"), "sph", 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/ckpt.bin"), "{e}");
    }

    #[test]
    fn huge_declared_section_is_refused_before_allocating() {
        // A valid checksum around a section that declares 2^60 elements.
        let mut b = Vec::new();
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&7u64.to_le_bytes());
        b.extend_from_slice(&3u32.to_le_bytes());
        b.extend_from_slice(b"sph");
        b.extend_from_slice(&0.0f64.to_le_bytes());
        b.extend_from_slice(&0u64.to_le_bytes());
        b.extend_from_slice(&1u32.to_le_bytes());
        b.extend_from_slice(&1u32.to_le_bytes());
        b.push(b'x');
        b.push(0);
        b.extend_from_slice(&(1u64 << 60).to_le_bytes());
        let sum = fnv1a64(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        let e = Checkpoint::from_bytes(&b, Path::new("c.bin"), "sph", 7)
            .unwrap_err()
            .to_string();
        assert!(e.contains("section `x`"), "{e}");
    }

    #[test]
    fn fnv1a64_matches_published_vectors() {
        // Reference values of the FNV-1a 64-bit test suite (Fowler, Noll, Vo).
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }
}
