//! CSV time histories (time, injection pressure, filled fraction, energy, ...).
//!
//! One header line with the column names, then one line per record with every value in its
//! shortest exact (round-trip) decimal form. Each record is handed to the operating system in a
//! single write as soon as it is appended, so a run killed with `kill -9` leaves a file that is
//! valid up to its last complete line; [`read_history`] ignores a trailing partial line and
//! [`HistoryWriter::open_append`] cuts it off before continuing.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::format::fmt_f64;
use crate::OutputError;

/// Appends records to a CSV history file.
#[derive(Debug)]
pub struct HistoryWriter {
    path: PathBuf,
    file: File,
    columns: Vec<String>,
    line: String,
}

fn check_columns(path: &Path, columns: &[&str]) -> Result<(), OutputError> {
    if columns.is_empty() {
        return Err(OutputError::invalid(
            path,
            "expected at least one column, found none",
        ));
    }
    for (i, c) in columns.iter().enumerate() {
        if c.trim().is_empty() || c.trim() != *c {
            return Err(OutputError::invalid(
                path,
                format!("column {i} name `{c}` is empty or has surrounding spaces"),
            ));
        }
        if c.contains([',', '"', '\n', '\r']) {
            return Err(OutputError::invalid(
                path,
                format!("column name `{c}` must not contain a comma, quote or line break"),
            ));
        }
        if columns[..i].contains(c) {
            return Err(OutputError::invalid(
                path,
                format!("column name `{c}` is used twice"),
            ));
        }
    }
    Ok(())
}

impl HistoryWriter {
    /// Creates (or truncates) `path` and writes the header line `columns` joined by commas.
    pub fn create(path: impl AsRef<Path>, columns: &[&str]) -> Result<Self, OutputError> {
        let path = path.as_ref().to_path_buf();
        check_columns(&path, columns)?;
        let mut file = File::create(&path).map_err(|e| OutputError::io("creating", &path, e))?;
        let header = format!("{}\n", columns.join(","));
        file.write_all(header.as_bytes())
            .map_err(|e| OutputError::io("writing", &path, e))?;
        Ok(Self {
            path,
            file,
            columns: columns.iter().map(|s| s.to_string()).collect(),
            line: String::new(),
        })
    }

    /// Opens an existing history to continue it after a restart.
    ///
    /// The header must be exactly `columns` (else [`OutputError::HeaderMismatch`]); a trailing
    /// partial line left by a killed run is removed so that new records start on a fresh line.
    pub fn open_append(path: impl AsRef<Path>, columns: &[&str]) -> Result<Self, OutputError> {
        Self::resume(path, columns, f64::INFINITY)
    }

    /// Like [`open_append`](Self::open_append), but also drops the records whose first column
    /// (time, s) is greater than `keep_until`: use it when restarting from a checkpoint taken at
    /// `keep_until`, so that the history does not hold the same times twice.
    pub fn resume(
        path: impl AsRef<Path>,
        columns: &[&str],
        keep_until: f64,
    ) -> Result<Self, OutputError> {
        let path = path.as_ref().to_path_buf();
        check_columns(&path, columns)?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| OutputError::io("opening", &path, e))?;
        let mut text = String::new();
        file.read_to_string(&mut text)
            .map_err(|e| OutputError::io("reading", &path, e))?;
        let (found, rows, complete_len) = parse(&path, &text)?;
        if found.iter().map(String::as_str).ne(columns.iter().copied()) {
            return Err(OutputError::HeaderMismatch {
                path,
                expected: columns.iter().map(|s| s.to_string()).collect(),
                found,
            });
        }
        // Byte length to keep: the header plus the leading rows with time <= keep_until.
        let keep_rows = rows.iter().take_while(|r| r[0] <= keep_until).count();
        let keep_len = if keep_rows == rows.len() {
            complete_len
        } else {
            // Offset of the end of line `keep_rows + 1` (header is line 0).
            text.match_indices('\n')
                .nth(keep_rows)
                .map(|(i, _)| i + 1)
                .unwrap_or(complete_len)
        };
        file.set_len(keep_len as u64)
            .map_err(|e| OutputError::io("truncating", &path, e))?;
        file.seek(SeekFrom::End(0))
            .map_err(|e| OutputError::io("seeking", &path, e))?;
        Ok(Self {
            path,
            file,
            columns: columns.iter().map(|s| s.to_string()).collect(),
            line: String::new(),
        })
    }

    /// Path of the file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Appends one record (one value per column) and hands it to the operating system at once.
    pub fn append(&mut self, values: &[f64]) -> Result<(), OutputError> {
        if values.len() != self.columns.len() {
            return Err(OutputError::invalid(
                &self.path,
                format!(
                    "expected {} values ({}), found {}",
                    self.columns.len(),
                    self.columns.join(", "),
                    values.len()
                ),
            ));
        }
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            self.line.push_str(&fmt_f64(*v));
        }
        self.line.push('\n');
        // One write call per line: a kill leaves either the whole line or a prefix of it.
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| OutputError::io("writing", &self.path, e))
    }

    /// Forces the data to the disk (fsync), e.g. at a checkpoint.
    pub fn sync(&mut self) -> Result<(), OutputError> {
        self.file
            .sync_data()
            .map_err(|e| OutputError::io("syncing", &self.path, e))
    }
}

/// Parses history text: header, complete rows, and the byte length of the complete part.
/// Column names, rows, and the byte length of the complete (newline-terminated) part.
type Parsed = (Vec<String>, Vec<Vec<f64>>, usize);

fn parse(path: &Path, text: &str) -> Result<Parsed, OutputError> {
    let complete_len = text.rfind('\n').map_or(0, |i| i + 1);
    let complete = &text[..complete_len];
    let mut lines = complete.lines();
    let header = lines.next().ok_or_else(|| OutputError::Parse {
        path: path.to_path_buf(),
        line: 1,
        message: "expected a header line, found an empty (or unterminated) file".into(),
    })?;
    let columns: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let row: Result<Vec<f64>, _> = line.split(',').map(|s| s.trim().parse::<f64>()).collect();
        let row = row.map_err(|e| OutputError::Parse {
            path: path.to_path_buf(),
            line: i + 2,
            message: format!("expected numbers, found `{line}` ({e})"),
        })?;
        if row.len() != columns.len() {
            return Err(OutputError::Parse {
                path: path.to_path_buf(),
                line: i + 2,
                message: format!("expected {} values, found {}", columns.len(), row.len()),
            });
        }
        rows.push(row);
    }
    Ok((columns, rows, complete_len))
}

/// Reads a history file: column names and rows. A trailing partial line (no final newline, as
/// left by a killed run) is ignored; a malformed complete line is an error naming its number.
pub fn read_history(path: impl AsRef<Path>) -> Result<(Vec<String>, Vec<Vec<f64>>), OutputError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| OutputError::io("reading", path, e))?;
    let (columns, rows, _) = parse(path, &text)?;
    Ok((columns, rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    const COLS: [&str; 4] = ["time", "p_inlet_0", "filled_fraction", "dt"];

    fn row(k: usize) -> Vec<f64> {
        let t = k as f64 * 1e-3 / 3.0;
        vec![
            t,
            1e5 + (t * 7.0).sin() * 1234.5678,
            (t / 0.01).min(1.0),
            1e-9 / 7.0,
        ]
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = TempDir::new("hist_rt");
        let path = dir.path().join("history.csv");
        let mut w = HistoryWriter::create(&path, &COLS).unwrap();
        let mut special = row(0);
        special[2] = f64::NAN;
        w.append(&special).unwrap();
        for k in 1..50 {
            w.append(&row(k)).unwrap();
        }
        // Readable without closing the writer: each line was flushed by append.
        let (cols, rows) = read_history(&path).unwrap();
        assert_eq!(cols, COLS);
        assert_eq!(rows.len(), 50);
        assert!(rows[0][2].is_nan());
        for (k, r) in rows.iter().enumerate().skip(1) {
            let bits: Vec<u64> = r.iter().map(|x| x.to_bits()).collect();
            let expect: Vec<u64> = row(k).iter().map(|x| x.to_bits()).collect();
            assert_eq!(bits, expect, "row {k}");
        }
        assert!(w.append(&[1.0, 2.0]).is_err());
    }

    #[test]
    fn partial_last_line_is_ignored_and_cut_on_append() {
        let dir = TempDir::new("hist_partial");
        let path = dir.path().join("history.csv");
        let mut w = HistoryWriter::create(&path, &COLS).unwrap();
        for k in 0..3 {
            w.append(&row(k)).unwrap();
        }
        drop(w);
        // What a kill -9 in the middle of a write could leave.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"0.5,1.2e5,0.").unwrap();
        drop(f);
        let (_, rows) = read_history(&path).unwrap();
        assert_eq!(rows.len(), 3);

        let mut w = HistoryWriter::open_append(&path, &COLS).unwrap();
        w.append(&row(3)).unwrap();
        let (_, rows) = read_history(&path).unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[3], row(3));
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 5);
    }

    #[test]
    fn resume_drops_records_after_checkpoint() {
        let dir = TempDir::new("hist_resume");
        let path = dir.path().join("history.csv");
        let mut w = HistoryWriter::create(&path, &COLS).unwrap();
        for k in 0..10 {
            w.append(&row(k)).unwrap();
        }
        drop(w);
        let keep_until = row(5)[0];
        let mut w = HistoryWriter::resume(&path, &COLS, keep_until).unwrap();
        assert_eq!(read_history(&path).unwrap().1.len(), 6);
        w.append(&row(6)).unwrap();
        let (_, rows) = read_history(&path).unwrap();
        assert_eq!(rows, (0..7).map(row).collect::<Vec<_>>());
    }

    #[test]
    fn header_mismatch_and_bad_input_are_reported() {
        let dir = TempDir::new("hist_bad");
        let path = dir.path().join("history.csv");
        HistoryWriter::create(&path, &COLS).unwrap();
        let err = HistoryWriter::open_append(&path, &["time", "pressure"]).unwrap_err();
        assert!(matches!(err, OutputError::HeaderMismatch { .. }));
        assert!(err.to_string().contains("history.csv"), "{err}");
        assert!(HistoryWriter::create(&path, &["a,b"]).is_err());
        assert!(HistoryWriter::create(&path, &["t", "t"]).is_err());
        assert!(HistoryWriter::create(&path, &[]).is_err());
        let missing = dir.path().join("missing.csv");
        let err = HistoryWriter::open_append(&missing, &COLS).unwrap_err();
        assert!(err.to_string().contains("missing.csv"), "{err}");

        std::fs::write(&path, "time,p\n0.0,1.0\n0.1,oops\n").unwrap();
        let err = read_history(&path).unwrap_err();
        assert!(matches!(err, OutputError::Parse { line: 3, .. }), "{err}");
        std::fs::write(&path, "time,p\n0.0,1.0,2.0\n").unwrap();
        assert!(read_history(&path).is_err());
    }
}
