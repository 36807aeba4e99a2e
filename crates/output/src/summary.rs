//! The run summary (`summary.json`): what was run, with which version and parameters, how
//! long it took and the final figures, as pretty-printed JSON.

use std::path::Path;

use serde::Serialize;

use crate::atomic::write_atomic;
use crate::OutputError;

/// Writes `value` (typically a [`serde_json::Value`]) as pretty JSON with a final newline,
/// atomically. Non-finite floats, which JSON cannot hold, are written as `null` by serde_json.
pub fn write_summary<T: Serialize + ?Sized>(
    path: impl AsRef<Path>,
    value: &T,
) -> Result<(), OutputError> {
    let path = path.as_ref();
    let mut bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| OutputError::invalid(path, format!("cannot serialise to JSON: {e}")))?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;
    use serde_json::json;

    #[test]
    fn writes_pretty_json_that_reads_back() {
        let dir = TempDir::new("summary");
        let path = dir.path().join("summary.json");
        let value = json!({
            "case": "rtm_isotropic",
            "version": "0.1.0",
            "parameters": {"permeability": 1e-10, "porosity": 0.5, "viscosity": 0.1},
            "wall_time_s": 12.5,
            "fill_time_s": 1.0 / 3.0,
            "steps": 123456,
            "inlets": [{"name": "gate", "pressure_pa": 1e5}],
        });
        write_summary(&path, &value).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with("}\n"));
        assert!(
            text.contains("\n  \"case\": \"rtm_isotropic\""),
            "pretty: {text}"
        );
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, value);
        assert_eq!(back["fill_time_s"].as_f64().unwrap(), 1.0 / 3.0);

        let err = write_summary(dir.path().join("nope").join("s.json"), &value).unwrap_err();
        assert!(err.to_string().contains("s.json"), "{err}");
    }
}
