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
    /// `[mould]`: the cavity of a filling case (see [`crate::mould`]).
    pub mould: Option<crate::mould::MouldSection>,
    /// `[[preform]]`: fibre preforms (porosity, permeability).
    #[serde(default)]
    pub preform: Vec<crate::mould::PreformSection>,
    /// `[[inlet]]`: injection gates.
    #[serde(default)]
    pub inlet: Vec<crate::mould::InletSection>,
    /// `[[vent]]`: air vents.
    #[serde(default)]
    pub vent: Vec<crate::mould::VentSection>,
    /// `[darcy]`: controls of the Darcy CV/FE filling solver.
    pub darcy: Option<crate::mould::DarcySection>,
    /// `[[solid]]`: finite-element bodies (see [`crate::solid`]); a `[mould]` deck with a solid
    /// runs the coupled SPH-FE solver.
    #[serde(default)]
    pub solid: Vec<crate::solid::SolidSection>,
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
    /// SPH mould filling: stop when the mould is filled (every fill-map node along the vents
    /// wetted; without vents, every cavity node), before `end_time`. Default true.
    #[serde(default)]
    pub stop_when_filled: Option<bool>,
}

/// Kernel choice.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KernelName {
    CubicSpline,
    WendlandC2,
}

/// The solver of a deck.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverMethod {
    #[default]
    Sph,
    Darcy,
}

/// `[solver]`: numerical controls of the particle solver.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// Which solver runs the deck: `sph` (particles, default) or `darcy` (Eulerian CV/FE filling;
    /// needs the [mould] sections).
    pub method: SolverMethod,
    /// Initial particle spacing, m (required).
    pub dp: Option<f64>,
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
    /// Kernel gradient correction of the viscous terms (eq 19 gradient and the eq 17/18 stress
    /// divergence): removes the resolution-independent ~1 % viscosity error of the uncorrected
    /// operator. Default false.
    pub kernel_gradient_correction: bool,
    /// Kernel-normalised continuity divergence (eq 13) where a particle's support is
    /// truncated (flow fronts): see `sph::SphConfig::continuity_correction`. Default false.
    pub continuity_correction: bool,
    /// Kernel-normalised pressure gradient (eq 14) of particles with a full support: see
    /// `sph::SphConfig::pressure_gradient_correction`. Viscous fluids only. Default false.
    pub pressure_gradient_correction: bool,
    /// Wall particles keep their lattice volume (their mass follows the extrapolated wall
    /// density): see `sph::SphConfig::wall_lattice_volume`. Default true.
    pub wall_lattice_volume: bool,
    /// Kinematic no-penetration guard on a mould's wall surface (outline and inserts): a fluid
    /// particle that ends a step beyond it is put back on it with its velocity into the wall
    /// removed; see `sph::SphConfig::wall_guard`. Default true.
    pub wall_guard: bool,
    /// With `wall_guard`: a fluid particle whose move of the step would end beyond the wall
    /// surface loses its velocity into the wall before the continuity equation (its density
    /// then follows the move it makes); see `sph::SphConfig::wall_guard_velocity`. Default true.
    pub wall_guard_velocity: bool,
    /// Wall particles take the mirrored velocity `2 u_w - u~` in the continuity equation
    /// (true) or their own velocity (false); see `sph::SphConfig::continuity_wall_mirror`.
    /// Default true.
    pub continuity_wall_mirror: bool,
    /// The continuity equation uses the velocity the particles move with, XSPH included; see
    /// `sph::SphConfig::xsph_continuity`. Default false.
    pub xsph_continuity: bool,
    /// Particles are reordered by cell every this many steps (0 = never).
    pub reorder_interval: usize,
    /// A particle faster than this (m/s) stops the run as unstable. Default: the reference sound speed c0.
    pub max_speed: Option<f64>,
    /// Origin of the particle lattice, m (points at origin + (i + 1/2) dp). Default zero.
    pub lattice_origin: Option<Vec<f64>>,
    /// Runaway guard: a step with dt below this, s, stops the run as failed. Default: none
    /// (the `min_dt_fraction` floor only).
    pub min_dt: Option<f64>,
    /// Runaway guard: a step with dt below this fraction of the first step's dt stops the run
    /// (dimensionless, in [0, 1); 0 disables). Default 1e-3.
    pub min_dt_fraction: f64,
    /// Runaway guard: largest relative fluid mass drift
    /// |fluid + vented - injected - initial| / (initial + injected) (dimensionless). Default 1e-9.
    pub mass_tolerance: f64,
    /// What a mass drift beyond `mass_tolerance` does: `stop` (default) or `warn` (once).
    pub on_mass_drift: MassDriftAction,
    /// `solver.start_up`: start-up ramp of paper 3.4 (none by default).
    pub start_up: Option<StartUpSection>,
}

/// Reaction to a fluid mass drift beyond `solver.mass_tolerance`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum MassDriftAction {
    /// Stop the run as failed (keeping the last frame).
    #[default]
    Stop,
    /// Print a warning once (recorded in summary.json) and go on.
    Warn,
}

/// `solver.start_up = { duration, artificial_viscosity = { alpha, beta } }`: over `duration`
/// (s) the artificial viscosity goes linearly from these `alpha`, `beta` to the
/// `fluid.artificial_viscosity` values and a `fluid.rheology` law is activated linearly from
/// its zero-shear viscosity. Without `artificial_viscosity` only the law is ramped.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartUpSection {
    /// Ramp interval, s (> 0).
    pub duration: f64,
    /// Artificial viscosity at t = 0 (dimensionless alpha, beta).
    pub artificial_viscosity: Option<StartUpAvSection>,
}

/// `solver.start_up.artificial_viscosity`: both coefficients required.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartUpAvSection {
    pub alpha: f64,
    pub beta: f64,
}

impl Default for SolverSection {
    fn default() -> Self {
        SolverSection {
            method: SolverMethod::Sph,
            dp: None,
            h_factor: 1.3,
            kernel: KernelName::CubicSpline,
            cfl: 0.2,
            viscous_factor: 0.125,
            force_factor: 0.25,
            max_dt: None,
            xsph: 0.3,
            variable_h: false,
            kernel_gradient_correction: false,
            continuity_correction: false,
            pressure_gradient_correction: false,
            wall_lattice_volume: true,
            wall_guard: true,
            wall_guard_velocity: true,
            continuity_wall_mirror: true,
            xsph_continuity: false,
            reorder_interval: 20,
            max_speed: None,
            lattice_origin: None,
            min_dt: None,
            min_dt_fraction: 1e-3,
            mass_tolerance: 1e-9,
            on_mass_drift: MassDriftAction::Stop,
            start_up: None,
        }
    }
}

/// `[fluid]`: the resin (or water).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Reference density rho0, kg/m^3.
    pub density: f64,
    /// Dynamic viscosity mu of a Newtonian fluid, Pa s (absent or 0 = inviscid); exclusive
    /// with `rheology`.
    #[serde(default)]
    pub viscosity: Option<f64>,
    /// `fluid.rheology`: a viscosity law (Carreau, power law, Cross, Newtonian).
    pub rheology: Option<RheologySection>,
    /// `[fluid.eos]`: required by SPH runs (the Darcy solver is incompressible and needs none).
    pub eos: Option<EosSection>,
    #[serde(default)]
    pub artificial_viscosity: ArtificialViscositySection,
}

impl FluidSection {
    /// `fluid.viscosity` (Pa s), 0 when absent.
    pub fn newtonian_viscosity(&self) -> f64 {
        self.viscosity.unwrap_or(0.0)
    }
}

/// Viscosity models of `fluid.rheology.model`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RheologyModel {
    /// `mu` (Pa s).
    Newtonian,
    /// Paper eq 7: `mu_0`, `mu_inf` (Pa s), `xi` (s), `alpha`, `beta` (-).
    Carreau,
    /// `consistency` (Pa s^n), `n` (-), `mu_max` (Pa s).
    PowerLaw,
    /// `mu_0`, `mu_inf` (Pa s), `xi` (s), `m` (-).
    Cross,
}

/// `fluid.rheology = { model = "...", ... }`: the keys a model needs are required, the others
/// are errors (checked when the scene is built, naming the key).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RheologySection {
    pub model: RheologyModel,
    /// Newtonian viscosity, Pa s.
    pub mu: Option<f64>,
    /// Zero-shear viscosity, Pa s (Carreau, Cross).
    pub mu_0: Option<f64>,
    /// Infinite-shear viscosity, Pa s (Carreau, Cross).
    pub mu_inf: Option<f64>,
    /// Time constant, s (Carreau, Cross).
    pub xi: Option<f64>,
    /// Carreau transition exponent (-).
    pub alpha: Option<f64>,
    /// Carreau power-law index (-).
    pub beta: Option<f64>,
    /// Power-law consistency K, Pa s^n.
    pub consistency: Option<f64>,
    /// Power-law index (-).
    pub n: Option<f64>,
    /// Power-law viscosity cap, Pa s (guard at zero strain rate; bounds the time step).
    pub mu_max: Option<f64>,
    /// Cross exponent (-).
    pub m: Option<f64>,
}

/// A maximum velocity given as a number (m/s) or `"auto"`.
#[derive(Debug, Clone, PartialEq)]
pub enum MaxVelocity {
    Value(f64),
    /// "auto": sqrt(2 |g| H) with H the height of the fluid regions along gravity (free fall).
    Auto(String),
}

impl<'de> Deserialize<'de> for MaxVelocity {
    fn deserialize<De: serde::Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = MaxVelocity;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a speed in m/s or the string \"auto\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<MaxVelocity, E> {
                Ok(MaxVelocity::Value(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<MaxVelocity, E> {
                Ok(MaxVelocity::Value(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<MaxVelocity, E> {
                Ok(MaxVelocity::Value(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<MaxVelocity, E> {
                Ok(MaxVelocity::Auto(v.to_string()))
            }
        }
        deserializer.deserialize_any(Visitor)
    }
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
    /// Expected maximum gauge pressure, Pa: B is chosen so that this pressure compresses the
    /// fluid by `density_variation` (drag-dominated filling, where the paper's velocity rule
    /// gives a far too soft fluid): B = max_pressure / ((1 + density_variation)^gamma - 1).
    pub max_pressure: Option<f64>,
    /// Relative density change allowed at `max_pressure` (dimensionless). Default 0.01.
    #[serde(default = "default_density_variation")]
    pub density_variation: f64,
    /// Tension limit of the EOS, Pa (at most p0; none by default).
    pub min_pressure: Option<f64>,
}

fn default_density_variation() -> f64 {
    0.01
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
    /// Spacing of the background grid of fill-time maps (filling decks), m. Default: the larger
    /// mould side / 200.
    pub fill_map_spacing: Option<f64>,
    /// Simulated time between restart files (checkpoint.bin), s. Default: none (only the
    /// wall-clock cadence, on SIGINT/SIGTERM and at the end).
    pub checkpoint_interval: Option<f64>,
    /// Wall-clock time between restart files, s. Default 600.
    pub checkpoint_wall_interval: Option<f64>,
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
    /// 64-bit FNV-1a hash of the canonical text without the [`RUN_CONTROL_KEYS`] (identifies
    /// the deck in checkpoints: a run can be restarted with a later end time, other runaway
    /// guards or other checkpoint cadences, but not with other physics, geometry or outputs).
    pub fn hash(&self) -> u64 {
        let text = match self.canonical.parse::<toml::Table>() {
            Ok(mut table) => {
                for key in RUN_CONTROL_KEYS {
                    let (section, name) = key.split_once('.').expect("section.key");
                    if let Some(toml::Value::Table(t)) = table.get_mut(section) {
                        t.remove(name);
                        if t.is_empty() {
                            table.remove(section);
                        }
                    }
                }
                toml::to_string(&table).unwrap_or_else(|_| self.canonical.clone())
            }
            Err(_) => self.canonical.clone(),
        };
        let mut h: u64 = 0xcbf29ce484222325;
        for b in text.as_bytes() {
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

/// Keys that control how far and how safely a run goes, not what it computes: left out of
/// [`LoadedDeck::hash`], so that a checkpoint can be continued after changing them (run
/// longer, relax a runaway guard that stopped the run, checkpoint more or less often).
pub const RUN_CONTROL_KEYS: [&str; 8] = [
    "case.end_time",
    "case.stop_when_filled",
    "solver.min_dt",
    "solver.min_dt_fraction",
    "solver.mass_tolerance",
    "solver.on_mass_drift",
    "output.checkpoint_interval",
    "output.checkpoint_wall_interval",
];

/// Most `.`-separated segments an override key may have (the deepest deck key has 7).
pub const MAX_OVERRIDE_SEGMENTS: usize = 32;

/// Reads `path`, applies `overrides` (`key.path=value`, value in TOML syntax or a bare string),
/// and deserialises the deck.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedDeck, DeckError> {
    let bytes = std::fs::read(path).map_err(|e| DeckError::Read {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    parse_bytes(path, &bytes, overrides)
}

/// Like [`parse`] from raw bytes: text that is not UTF-8 is an error naming the line.
pub fn parse_bytes(
    path: &Path,
    bytes: &[u8],
    overrides: &[String],
) -> Result<LoadedDeck, DeckError> {
    match std::str::from_utf8(bytes) {
        Ok(text) => parse(path, text, overrides),
        Err(e) => {
            let at = e.valid_up_to();
            let valid = &bytes[..at];
            let line = valid.iter().filter(|b| **b == b'\n').count() + 1;
            let line_start = valid.iter().rposition(|b| *b == b'\n').map_or(0, |p| p + 1);
            let column = String::from_utf8_lossy(&valid[line_start..])
                .chars()
                .count()
                + 1;
            Err(DeckError::Parse {
                file: path.to_path_buf(),
                message: format!(
                    "line {line}, column {column}: expected UTF-8 text, found the invalid byte 0x{:02x} (byte offset {at})",
                    bytes[at]
                ),
            })
        }
    }
}

/// Like [`load`] from a string; `path` only names the deck in messages.
pub fn parse(path: &Path, text: &str, overrides: &[String]) -> Result<LoadedDeck, DeckError> {
    let file = path.to_path_buf();
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| DeckError::Parse {
            file: file.clone(),
            message: syntax_message(text, &e),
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
        message: format!("cannot write the merged deck back as TOML: {e}"),
    })?;
    if let Err((key, message)) = check_tables(&table) {
        return Err(DeckError::Invalid { file, key, message });
    }
    let deck = match Deck::deserialize(toml::Value::Table(table.clone())) {
        Ok(deck) => deck,
        Err(e) => {
            let (key, mut message) = schema_error(&table, &e);
            // Without overrides the text is the deck: point at the line as well.
            if overrides.is_empty() {
                let span = toml::from_str::<Deck>(text).err().and_then(|e| e.span());
                // A span over the whole document (a key missing at the top) says nothing.
                if let Some(span) = span.filter(|s| s.start > 0 || s.end < text.trim_end().len()) {
                    let (line, column) = line_column(text, span.start);
                    message.push_str(&format!(" (line {line}, column {column})"));
                }
            }
            return Err(DeckError::Invalid { file, key, message });
        }
    };
    Ok(LoadedDeck {
        file,
        deck,
        canonical,
    })
}

/// Sections that must be tables when present. (serde fills a struct from an array too, in
/// field order: `output = []` or `solver = [0.01]` would otherwise be accepted.)
const TABLES: [&str; 13] = [
    "case",
    "solver",
    "solver.start_up",
    "solver.start_up.artificial_viscosity",
    "fluid",
    "fluid.eos",
    "fluid.rheology",
    "fluid.artificial_viscosity",
    "boundaries",
    "boundaries.domain",
    "output",
    "mould",
    "darcy",
];

/// Arrays whose elements must be tables.
const TABLE_ARRAYS: [&str; 7] = [
    "region",
    "boundaries.periodic",
    "boundaries.mirror",
    "preform",
    "inlet",
    "vent",
    "solid",
];

fn type_name(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a float",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date-time",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Checks that sections are tables and arrays of tables hold tables: (key, message) if not.
fn check_tables(table: &toml::Table) -> Result<(), (String, String)> {
    for key in TABLES {
        if let Some(v) = lookup(table, key) {
            if !v.is_table() {
                return Err((
                    key.into(),
                    format!("invalid type: {}, expected a table", type_name(v)),
                ));
            }
        }
    }
    for key in TABLE_ARRAYS {
        match lookup(table, key) {
            Some(toml::Value::Array(a)) => {
                if let Some((i, v)) = a.iter().enumerate().find(|(_, v)| !v.is_table()) {
                    return Err((
                        format!("{key}[{i}]"),
                        format!("invalid type: {}, expected a table", type_name(v)),
                    ));
                }
            }
            Some(v) => {
                return Err((
                    key.into(),
                    format!(
                        "invalid type: {}, expected an array of tables",
                        type_name(v)
                    ),
                ));
            }
            None => {}
        }
    }
    Ok(())
}

/// 1-based line and column (in characters) of byte offset `at` of `text`.
fn line_column(text: &str, at: usize) -> (usize, usize) {
    let mut at = at.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// `line L, column C: message`, then the offending line with a caret under the column.
fn syntax_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim_end().replace('\n', "; ");
    let Some(span) = e.span() else {
        return format!("TOML syntax error: {message}");
    };
    let (line, column) = line_column(text, span.start);
    let content: String = text
        .split('\n')
        .nth(line - 1)
        .unwrap_or("")
        .trim_end_matches('\r')
        .chars()
        .map(|c| if c.is_control() { '\u{fffd}' } else { c })
        .take(200)
        .collect();
    let gutter = " ".repeat(line.to_string().len());
    let caret = " ".repeat(column.saturating_sub(1).min(200));
    format!("line {line}, column {column}: {message}\n  {line} | {content}\n  {gutter} | {caret}^")
}

/// The deck key and a message for a deserialisation error.
///
/// The TOML value deserialiser names the key path without array indices (`region.kind`): the
/// elements of the deck's arrays of tables are tried one by one to name the element
/// (`region[1].kind`). `missing field` / `unknown field` errors get the field in the key.
fn schema_error(table: &toml::Table, e: &toml::de::Error) -> (String, String) {
    let display = e.to_string();
    let mut key = display
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("in `").and_then(|l| l.strip_suffix('`')))
        .unwrap_or("")
        .to_string();
    let mut message = e.message().trim_end().to_string();
    type Check = fn(toml::Value) -> Result<(), toml::de::Error>;
    let arrays: [(&str, Check); 7] = [
        ("region", |v| RegionSection::deserialize(v).map(drop)),
        ("boundaries.periodic", |v| {
            PeriodicSection::deserialize(v).map(drop)
        }),
        ("boundaries.mirror", |v| {
            MirrorSection::deserialize(v).map(drop)
        }),
        ("preform", |v| {
            crate::mould::PreformSection::deserialize(v).map(drop)
        }),
        ("inlet", |v| {
            crate::mould::InletSection::deserialize(v).map(drop)
        }),
        ("vent", |v| {
            crate::mould::VentSection::deserialize(v).map(drop)
        }),
        ("solid", |v| {
            crate::solid::SolidSection::deserialize(v).map(drop)
        }),
    ];
    for (array_key, check) in arrays {
        if key != array_key && !key.starts_with(&format!("{array_key}.")) {
            continue;
        }
        let elements = lookup(table, array_key)
            .and_then(|v| v.as_array())
            .cloned()
            .unwrap_or_default();
        for (i, element) in elements.into_iter().enumerate() {
            if let Err(inner) = check(element) {
                let (inner_key, inner_message) = schema_error(&toml::Table::new(), &inner);
                let element_key = format!("{array_key}[{i}]");
                let key = match inner_key.as_str() {
                    "(deck)" => element_key,
                    k => format!("{element_key}.{k}"),
                };
                return (key, inner_message);
            }
        }
    }
    if let Some(field) = between(&message, "missing field `", "`") {
        key = join_key(&key, &field);
        message = "required key is missing".into();
    } else if let Some(field) = between(&message, "unknown field `", "`") {
        key = join_key(&key, &field);
        let expected = message.split_once(", expected ").map(|x| x.1.to_string());
        message = match expected {
            Some(x) => format!("unknown key, expected {x}"),
            None => "unknown key".into(),
        };
    }
    if key.is_empty() {
        key = "(deck)".into();
    }
    (key, message)
}

/// The value at dotted path `dotted` (tables only).
fn lookup<'a>(table: &'a toml::Table, dotted: &str) -> Option<&'a toml::Value> {
    let mut segments = dotted.split('.');
    let mut node = table.get(segments.next()?)?;
    for s in segments {
        node = node.get(s)?;
    }
    Some(node)
}

fn between(s: &str, start: &str, end: &str) -> Option<String> {
    let rest = s.split_once(start)?.1;
    Some(rest.split_once(end)?.0.to_string())
}

fn join_key(parent: &str, child: &str) -> String {
    if parent.is_empty() {
        child.to_string()
    } else {
        format!("{parent}.{child}")
    }
}

/// Sets `a.b.c = value` in `table`; integer segments index arrays (`region.0.velocity`).
fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| "expected KEY=VALUE, e.g. solver.dp=0.005".to_string())?;
    let key = key.trim();
    let value_text = value.trim();
    if key.is_empty() {
        return Err("expected a key before `=`, e.g. solver.dp=0.005".into());
    }
    let value: toml::Value = match format!("v = {value_text}").parse::<toml::Table>() {
        Ok(mut t) if t.len() == 1 => t
            .remove("v")
            .unwrap_or(toml::Value::String(value_text.into())),
        Ok(_) => {
            return Err(format!(
                "expected one TOML value after `=`, found `{value_text}`"
            ))
        }
        Err(_) => {
            if value_text.contains(['\n', '\r', '\0']) {
                return Err("expected a value on one line".into());
            }
            toml::Value::String(value_text.to_string())
        }
    };
    let segments: Vec<&str> = key.split('.').map(str::trim).collect();
    if segments.iter().any(|s| s.is_empty()) {
        return Err(format!("empty segment in key `{key}`"));
    }
    if segments.len() > MAX_OVERRIDE_SEGMENTS {
        return Err(format!(
            "expected a key of at most {MAX_OVERRIDE_SEGMENTS} segments, found {}",
            segments.len()
        ));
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
    let Some((&seg, rest)) = segments.split_first() else {
        return Err(format!("empty key `{key}`"));
    };
    let last = rest.is_empty();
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
        _ => {
            return Err(format!(
                "`{seg}` in `{key}` is below a value that is not a table"
            ))
        }
    };
    set_path(child, rest, key, value)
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
        let d = parse(
            Path::new("t.toml"),
            DECK,
            &["solver.dp=0.005".into(), "region.0.name=w2".into()],
        )
        .unwrap();
        assert_eq!(d.deck.solver.dp, Some(0.005));
        assert_eq!(d.deck.region[0].name, "w2");
        assert_eq!(d.deck.solver.h_factor, 1.3);
    }

    #[test]
    fn unknown_key_names_key_and_file() {
        let bad = DECK.replace("dp = 0.01", "dp = 0.01\ndpp = 3");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml") && e.contains("dpp"), "{e}");
    }

    #[test]
    fn wrong_type_is_an_error() {
        let bad = DECK.replace("dp = 0.01", "dp = \"small\"");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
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
        assert_eq!(
            a.hash(),
            parse(Path::new("t.toml"), DECK, &[]).unwrap().hash()
        );
        // Run-control keys do not change it; a physics or output key does.
        for set in [
            "case.end_time=9.0",
            "solver.mass_tolerance=1e-6",
            "solver.on_mass_drift=\"warn\"",
            "output.checkpoint_interval=0.5",
        ] {
            let c = parse(Path::new("t.toml"), DECK, &[set.into()]).unwrap();
            assert_ne!(a.canonical, c.canonical, "{set}");
            assert_eq!(a.hash(), c.hash(), "{set}");
        }
        let d = parse(
            Path::new("t.toml"),
            DECK,
            &["output.frame_interval=0.5".into()],
        )
        .unwrap();
        assert_ne!(a.hash(), d.hash());
    }

    #[test]
    fn syntax_error_names_line_and_column() {
        let bad = DECK.replace("[solver]", "[solver");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("bad.toml: line 6, column 8:"), "{e}");
        assert!(e.contains("6 | [solver"), "{e}");
    }

    #[test]
    fn schema_errors_name_the_element_the_key_and_the_line() {
        let bad = DECK.replace("kind = \"fluid\"", "kind = \"liquid\"");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bad.toml: region[0].kind: unknown variant `liquid`"),
            "{e}"
        );
        assert!(e.contains("(line 14, column 8)"), "{e}");
        let bad = DECK.replace("name = \"water\"\n", "");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bad.toml: region[0].name: required key is missing"),
            "{e}"
        );
        let e = parse(Path::new("bad.toml"), "", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bad.toml: case: required key is missing"),
            "{e}"
        );
        let bad = DECK.replace("density = 1000.0", "density = 1000.0\nfoo = 1");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bad.toml: fluid.foo: unknown key, expected one of"),
            "{e}"
        );
        let bad = DECK.replace("sound_speed = 20.0", "max_velocity = true");
        let e = parse(Path::new("bad.toml"), &bad, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fluid.eos.max_velocity") && e.contains("\"auto\""),
            "{e}"
        );
    }

    #[test]
    fn max_velocity_takes_integers_floats_and_strings() {
        for (v, expected) in [
            ("3", MaxVelocity::Value(3.0)),
            ("2.5", MaxVelocity::Value(2.5)),
            ("\"auto\"", MaxVelocity::Auto("auto".into())),
        ] {
            let text = DECK.replace("sound_speed = 20.0", &format!("max_velocity = {v}"));
            let d = parse(Path::new("t.toml"), &text, &[]).unwrap();
            assert_eq!(
                d.deck.fluid.eos.as_ref().unwrap().max_velocity,
                Some(expected)
            );
        }
    }

    #[test]
    fn invalid_utf8_names_line_and_byte() {
        let mut bytes = DECK.as_bytes().to_vec();
        let at = DECK.find("dp").unwrap();
        bytes[at] = 0xff;
        let e = parse_bytes(Path::new("bin.toml"), &bytes, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bin.toml: line 7, column 1:") && e.contains("0xff"),
            "{e}"
        );
    }

    #[test]
    fn malformed_overrides_are_errors() {
        for (o, needle) in [
            ("=3", "expected a key"),
            ("solver..dp=3", "empty segment"),
            ("solver.dp=1\nx = 2", "one TOML value"),
            ("case.name.x=1", "not a table"),
            ("region.x.name=1", "array index"),
        ] {
            let e = parse(Path::new("t.toml"), DECK, &[o.into()])
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("t.toml: --set") && e.contains(needle),
                "{o}: {e}"
            );
        }
        let deep = format!("{}=1", vec!["a"; 10_000].join("."));
        let e = parse(Path::new("t.toml"), DECK, &[deep])
            .unwrap_err()
            .to_string();
        assert!(e.contains("at most 32 segments"), "{e}");
        // A wrong type through an override names the key.
        let e = parse(Path::new("t.toml"), DECK, &["solver.dp=small".into()])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml: solver.dp: invalid type"), "{e}");
    }

    #[test]
    fn sections_given_as_arrays_are_errors() {
        // serde would fill these structs from arrays in field order.
        let e = parse(
            Path::new("t.toml"),
            &format!(
                "solver = [0.01]\n{}",
                DECK.replace("[solver]\ndp = 0.01", "")
            ),
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("t.toml: solver: invalid type: an array"),
            "{e}"
        );
        let e = parse(Path::new("t.toml"), DECK, &["fluid.eos=[0.0]".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.toml: fluid.eos: invalid type: an array"),
            "{e}"
        );
        let e = parse(Path::new("t.toml"), DECK, &["region=3".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.toml: region: invalid type: an integer, expected an array of tables"),
            "{e}"
        );
        for extra in ["output = []", "boundaries = []"] {
            let e = parse(Path::new("t.toml"), &format!("{extra}\n{DECK}"), &[])
                .unwrap_err()
                .to_string();
            assert!(e.contains("invalid type"), "{extra}: {e}");
        }
        let e = parse(
            Path::new("t.toml"),
            DECK,
            &["region.0=[\"w\", \"fluid\"]".into()],
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.toml: region[0]: invalid type: an array"),
            "{e}"
        );
    }
}
