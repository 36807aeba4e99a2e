//! The TOML input deck: its sections and keys, with units, and `--set` overrides.
//!
//! Every key is documented in `docs/deck.md`. Unknown keys are errors (serde
//! `deny_unknown_fields`), bad values are errors that name the key.

use crate::geometry::Shape;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// An input-deck error: the file, the key, what was expected and what was found.
#[derive(Debug, thiserror::Error)]
pub enum DeckError {
    #[error("{file}: cannot read the deck: {message}")]
    Read { file: PathBuf, message: String },
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: {key}: {message}")]
    Invalid {
        file: PathBuf,
        key: String,
        message: String,
    },
    #[error("{file}: --set {assignment}: {message}")]
    Override {
        file: PathBuf,
        assignment: String,
        message: String,
    },
}

/// The whole deck.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deck {
    pub case: CaseSection,
    #[serde(default)]
    pub solver: SolverSection,
    pub fluid: FluidSection,
    #[serde(default)]
    pub region: Vec<RegionSection>,
    #[serde(default)]
    pub boundaries: BoundariesSection,
    #[serde(default)]
    pub output: OutputSection,
}

/// `[case]`: what is simulated.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSection {
    /// Case name; the output folder defaults to `out/<name>`.
    pub name: String,
    /// 2 or 3.
    pub dimension: usize,
    #[serde(default)]
    pub description: String,
    /// Simulated end time, s.
    pub end_time: f64,
    /// Body force per unit mass (gravity), m/s^2, one component per axis. Default zero.
    #[serde(default)]
    pub gravity: Option<Vec<f64>>,
}

/// Kernel choice.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KernelName {
    CubicSpline,
    WendlandC2,
}

/// `[solver]`: numerical controls of the particle solver.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// Initial particle spacing, m.
    pub dp: f64,
    /// Smoothing length over spacing, h = h_factor * dp (dimensionless).
    pub h_factor: f64,
    pub kernel: KernelName,
    /// Acoustic Courant factor: dt <= cfl * h / (c + |u|max).
    pub cfl: f64,
    /// Viscous factor: dt <= viscous_factor * h^2 rho / mu.
    pub viscous_factor: f64,
    /// Body-force factor: dt <= force_factor * sqrt(h / |a|max).
    pub force_factor: f64,
    /// Upper bound on the time step, s (none by default).
    pub max_dt: Option<f64>,
    /// XSPH strength epsilon (eq 26); 0 disables.
    pub xsph: f64,
    /// Smoothing length follows density: h = h0 (rho0 / rho)^(1/d).
    pub variable_h: bool,
    /// Particles are reordered by cell every this many steps (0 = never).
    pub reorder_interval: usize,
    /// A particle faster than this (m/s) stops the run as unstable. Default: the reference sound speed c0.
    pub max_speed: Option<f64>,
    /// Origin of the particle lattice, m (points at origin + (i + 1/2) dp). Default zero.
    pub lattice_origin: Option<Vec<f64>>,
}

impl Default for SolverSection {
    fn default() -> Self {
        SolverSection {
            dp: f64::NAN,
            h_factor: 1.3,
            kernel: KernelName::CubicSpline,
            cfl: 0.2,
            viscous_factor: 0.125,
            force_factor: 0.25,
            max_dt: None,
            xsph: 0.3,
            variable_h: false,
            reorder_interval: 20,
            max_speed: None,
            lattice_origin: None,
        }
    }
}

/// `[fluid]`: the resin (or water).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Reference density rho0, kg/m^3.
    pub density: f64,
    /// Dynamic viscosity mu, Pa s (0 = inviscid).
    #[serde(default)]
    pub viscosity: f64,
    pub eos: EosSection,
    #[serde(default)]
    pub artificial_viscosity: ArtificialViscositySection,
}

/// A maximum velocity given as a number (m/s) or `"auto"`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum MaxVelocity {
    Value(f64),
    /// "auto": sqrt(2 |g| H) with H the height of the fluid regions along gravity (free fall).
    Auto(String),
}

/// `[fluid.eos]`: Murnaghan equation of state (eq 15). Exactly one of `bulk_modulus`,
/// `sound_speed` or `max_velocity` fixes B.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EosSection {
    /// Reference pressure p0, Pa.
    #[serde(default)]
    pub p0: f64,
    /// Exponent gamma (dimensionless).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Artificial bulk modulus B, Pa.
    pub bulk_modulus: Option<f64>,
    /// Reference sound speed c0, m/s: B = rho0 c0^2 / gamma.
    pub sound_speed: Option<f64>,
    /// Expected maximum velocity, m/s, or "auto": c0 = sound_speed_factor * max_velocity.
    pub max_velocity: Option<MaxVelocity>,
    /// Ratio of sound speed to maximum velocity (paper 3.3: at least 10).
    #[serde(default = "default_sound_factor")]
    pub sound_speed_factor: f64,
}

fn default_gamma() -> f64 {
    7.0
}
fn default_sound_factor() -> f64 {
    10.0
}

/// `[fluid.artificial_viscosity]`: Monaghan artificial viscosity.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArtificialViscositySection {
    pub alpha: f64,
    pub beta: f64,
}

impl Default for ArtificialViscositySection {
    fn default() -> Self {
        ArtificialViscositySection {
            alpha: 0.01,
            beta: 0.0,
        }
    }
}

/// What a region holds.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RegionKind {
    /// Filled with fluid particles at start.
    Fluid,
    /// Solid wall of boundary particles.
    Wall,
}

/// `[[region]]`: a geometry and what it is.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSection {
    pub name: String,
    pub kind: RegionKind,
    pub shape: Shape,
    /// Initial velocity of fluid / prescribed velocity of a wall, m/s.
    pub velocity: Option<Vec<f64>>,
    /// Where regions overlap, the higher priority wins (default: wall 1, fluid 0); overlapping
    /// regions of equal priority and different kinds are an error.
    pub priority: Option<i32>,
    /// Level of the free surface along -gravity, m: the region starts in hydrostatic balance.
    pub hydrostatic_surface: Option<f64>,
}

/// Axis name.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// `[boundaries]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BoundariesSection {
    pub periodic: Vec<PeriodicSection>,
    pub mirror: Vec<MirrorSection>,
    /// Fluid particles leaving this box (m) count as escaped.
    pub domain: Option<DomainSection>,
}

/// `[[boundaries.periodic]]`: the domain repeats along `axis` with period `max - min` (m).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PeriodicSection {
    pub axis: Axis,
    pub min: f64,
    pub max: f64,
}

/// Which side of a mirror plane holds the fluid.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Above,
    Below,
}

/// `[[boundaries.mirror]]`: a plane of symmetry normal to `axis` at `position` (m).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MirrorSection {
    pub axis: Axis,
    pub position: f64,
    pub fluid_side: Side,
}

/// `[boundaries.domain]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

/// `[output]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Output folder; default `out/<case.name>`.
    pub dir: Option<String>,
    /// Simulated time between VTU frames, s. Default end_time / 50.
    pub frame_interval: Option<f64>,
    /// Simulated time between history.csv lines, s. Default frame_interval / 10.
    pub history_interval: Option<f64>,
}

/// A deck read from a file, with the overrides applied, and its canonical text.
#[derive(Debug, Clone)]
pub struct LoadedDeck {
    pub file: PathBuf,
    pub deck: Deck,
    /// The merged deck (file + overrides) as TOML text: echoed into summaries and hashed.
    pub canonical: String,
}

impl LoadedDeck {
    /// 64-bit FNV-1a hash of the canonical text (identifies the deck in checkpoints).
    pub fn hash(&self) -> u64 {
        let mut h: u64 = 0xcbf29ce484222325;
        for b in self.canonical.as_bytes() {
            h ^= *b as u64;
            h = h.wrapping_mul(0x100000001b3);
        }
        h
    }

    pub fn invalid(&self, key: &str, message: impl Into<String>) -> DeckError {
        DeckError::Invalid {
            file: self.file.clone(),
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Reads `path`, applies `overrides` (`key.path=value`, value in TOML syntax or a bare string),
/// and deserialises the deck.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedDeck, DeckError> {
    let text = std::fs::read_to_string(path).map_err(|e| DeckError::Read {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    parse(path, &text, overrides)
}

/// Like [`load`] from a string; `path` only names the deck in messages.
pub fn parse(path: &Path, text: &str, overrides: &[String]) -> Result<LoadedDeck, DeckError> {
    let file = path.to_path_buf();
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| DeckError::Parse {
        file: file.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    for assignment in overrides {
        apply_override(&mut table, assignment).map_err(|message| DeckError::Override {
            file: file.clone(),
            assignment: assignment.clone(),
            message,
        })?;
    }
    let canonical = toml::to_string(&table).map_err(|e| DeckError::Parse {
        file: file.clone(),
        message: e.to_string(),
    })?;
    let deck: Deck = Deck::deserialize(toml::Value::Table(table)).map_err(|e| DeckError::Parse {
        file: file.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    Ok(LoadedDeck {
        file,
        deck,
        canonical,
    })
}

/// Sets `a.b.c = value` in `table`; integer segments index arrays (`region.0.velocity`).
fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| "expected KEY=VALUE, e.g. solver.dp=0.005".to_string())?;
    let key = key.trim();
    let value_text = value.trim();
    let value: toml::Value = match format!("v = {value_text}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value_text.into())),
        Err(_) => toml::Value::String(value_text.to_string()),
    };
    let segments: Vec<&str> = key.split('.').collect();
    if segments.iter().any(|s| s.is_empty()) {
        return Err(format!("empty segment in key `{key}`"));
    }
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_path(&mut root, &segments, key, value);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

fn set_path(
    node: &mut toml::Value,
    segments: &[&str],
    key: &str,
    value: toml::Value,
) -> Result<(), String> {
    let seg = segments[0];
    let last = segments.len() == 1;
    let child = match node {
        toml::Value::Table(t) => {
            if last {
                t.insert(seg.to_string(), value);
                return Ok(());
            }
            t.entry(seg.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        }
        toml::Value::Array(a) => {
            let idx: usize = seg
                .parse()
                .map_err(|_| format!("`{seg}` should be an array index in `{key}`"))?;
            let len = a.len();
            let slot = a
                .get_mut(idx)
                .ok_or_else(|| format!("index {idx} out of range (array has {len}) in `{key}`"))?;
            if last {
                *slot = value;
                return Ok(());
            }
            slot
        }
        _ => return Err(format!("`{seg}` in `{key}` is below a value that is not a table")),
    };
    set_path(child, &segments[1..], key, value)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DECK: &str = r#"
[case]
name = "t"
dimension = 2
end_time = 1.0
[solver]
dp = 0.01
[fluid]
density = 1000.0
[fluid.eos]
sound_speed = 20.0
[[region]]
name = "water"
kind = "fluid"
shape = { type = "box", min = [0.0, 0.0], max = [0.1, 0.1] }
"#;

    #[test]
    fn parses_and_overrides() {
        let d = parse(Path::new("t.toml"), DECK, &["solver.dp=0.005".into(), "region.0.name=w2".into()])
            .unwrap();
        assert_eq!(d.deck.solver.dp, 0.005);
        assert_eq!(d.deck.region[0].name, "w2");
        assert_eq!(d.deck.solver.h_factor, 1.3);
    }

    #[test]
    fn unknown_key_names_key_and_file() {
        let bad = DECK.replace("dp = 0.01", "dp = 0.01\ndpp = 3");
        let e = parse(Path::new("bad.toml"), &bad, &[]).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("dpp"), "{e}");
    }

    #[test]
    fn wrong_type_is_an_error() {
        let bad = DECK.replace("dp = 0.01", "dp = \"small\"");
        let e = parse(Path::new("bad.toml"), &bad, &[]).unwrap_err().to_string();
        assert!(e.contains("dp"), "{e}");
    }

    #[test]
    fn bad_override_is_an_error() {
        let e = parse(Path::new("t.toml"), DECK, &["region.7.name=x".into()]).unwrap_err();
        assert!(e.to_string().contains("out of range"), "{e}");
        let e = parse(Path::new("t.toml"), DECK, &["nokey".into()]).unwrap_err();
        assert!(e.to_string().contains("KEY=VALUE"), "{e}");
    }

    #[test]
    fn hash_changes_with_overrides() {
        let a = parse(Path::new("t.toml"), DECK, &[]).unwrap();
        let b = parse(Path::new("t.toml"), DECK, &["solver.dp=0.005".into()]).unwrap();
        assert_ne!(a.hash(), b.hash());
        assert_eq!(a.hash(), parse(Path::new("t.toml"), DECK, &[]).unwrap().hash());
    }
}
