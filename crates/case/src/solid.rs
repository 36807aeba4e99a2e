//! Finite-element bodies of a deck (`[[solid]]`) and preforms bound to a solid face
//! (`[[preform]] gap = {...}`): the structural side of the FE-SPH method (paper 3.5, 5.3).
//!
//! ```toml
//! [[solid]]
//! name = "core"
//! mesh = { origin = [0.0, 0.002], size = [0.1, 0.005], divisions = [100, 5] }   # m, m, -
//! hourglass_coefficient = 0.1          # Flanagan-Belytschko kappa
//! damping = 2000.0                     # 1/s, mass-proportional
//! material = { density = 100.0, young_modulus = 1e6, poisson_ratio = 0.05,
//!              initial_stress = [[0.0, 0.0], [0.0, -3e4]] }                   # kg/m^3, Pa, -, Pa
//! boundary = [ { face = "ymax", condition = "roller" },
//!              { face = "ymin", condition = "support" } ]
//! contact = { thickness = 1.25e-4, steps_per_period = 10.0 }                  # m, -
//!
//! [[preform]]
//! name = "skin"
//! shape = { type = "box", min = [0.0, 0.0], max = [0.1, 0.002] }
//! porosity = 0.5
//! permeability = { k = 2e-8 }
//! gap = { solid = "core", face = "ymin", wall_point = [0.0, 0.0], wall_normal = [0.0, 1.0],
//!         porosity_law = { type = "fibre_conservation", fibre_volume_fraction = 0.5 },
//!         permeability_law = { type = "kozeny_carman", constant = 2e-8 } }
//! ```

use crate::deck::Axis;
use serde::Deserialize;

/// `[[solid]]`: an elastic body meshed with quadrilaterals (2D, plane strain) or hexahedra (3D).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidSection {
    pub name: String,
    /// A structured block mesh (m).
    pub mesh: Option<BlockMeshSection>,
    /// Or: a Gmsh MSH 4.1 file of quads/hexes (path relative to the deck) whose physical groups
    /// name the faces.
    pub mesh_file: Option<String>,
    pub material: SolidMaterialSection,
    /// Flanagan-Belytschko hourglass stiffness coefficient (dimensionless). Default 0.1.
    #[serde(default = "default_hourglass")]
    pub hourglass_coefficient: f64,
    /// Mass-proportional damping alpha, 1/s (force -alpha m v). Default 0.
    #[serde(default)]
    pub damping: f64,
    /// Safety factor on the critical FE time step, in (0, 1]. Default 0.9.
    #[serde(default = "default_safety")]
    pub time_step_safety: f64,
    /// Conditions on named faces (node sets).
    #[serde(default)]
    pub boundary: Vec<SolidBoundarySection>,
    /// Penalty contact between the fluid particles and the body's outer faces.
    #[serde(default)]
    pub contact: SolidContactSection,
}

fn default_hourglass() -> f64 {
    0.1
}
fn default_safety() -> f64 {
    0.9
}

/// `mesh = { origin, size, divisions }`: a block of `divisions[i]` elements over
/// `[origin, origin + size]` (m). Its faces are named `xmin`, `xmax`, `ymin`, `ymax` (`zmin`,
/// `zmax` in 3D).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockMeshSection {
    pub origin: Vec<f64>,
    pub size: Vec<f64>,
    pub divisions: Vec<usize>,
}

/// `material = {...}`: linear elastic with initial stress.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidMaterialSection {
    /// kg/m^3
    pub density: f64,
    /// Pa
    pub young_modulus: f64,
    /// Dimensionless, in [0, 0.5).
    pub poisson_ratio: f64,
    /// Initial (residual) stress tensor, Pa, tension positive, rows of D components
    /// (e.g. `[[0, 0], [0, -3e4]]`: 30 kPa compression across y). Default zero.
    pub initial_stress: Option<Vec<Vec<f64>>>,
}

/// A boundary condition on a face.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SolidCondition {
    /// Every component fixed.
    Fixed,
    /// The normal component fixed (the face axis of a block face, or `components`).
    Roller,
    /// A unilateral rigid stop (the fibre bed of paper 5.3 carrying the core's initial stress):
    /// the face nodes may move away from their initial position into the body but not back
    /// past it, along the face axis (or `components`).
    Support,
}

/// `boundary = [{ face, condition, components }]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidBoundarySection {
    /// Node set: `xmin` ... `zmax` of a block mesh, or a physical group of the mesh file.
    pub face: String,
    pub condition: SolidCondition,
    /// Components the condition acts on (`"x"`, `"y"`, `"z"`); default: all for `fixed`, the
    /// face axis of a block face for `roller` and `support`.
    pub components: Option<Vec<Axis>>,
}

/// `contact = {...}`: penalty contact of the fluid particles on the body's outer faces.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidContactSection {
    /// Contact thickness, m: particles are held this far from the faces. Default: half the
    /// particle spacing (the wall-particle offset of the lattice).
    pub thickness: Option<f64>,
    /// Constant penalty stiffness, N/m (per metre of depth in 2D). Default: the mass-scaled
    /// rule (period of each particle's contact oscillator = `steps_per_period` SPH time steps).
    pub stiffness: Option<f64>,
    /// Time steps per contact period of the mass-scaled rule (>= 4). Default 10.
    pub steps_per_period: Option<f64>,
    /// Contact damping, fraction of critical, in [0, 1). Default 0.
    pub damping_ratio: Option<f64>,
    /// What the faces receive from particles in a porous medium: `"pore_pressure"` (default:
    /// the contact force divided by the particle's porosity) or `"fluid_phase"` (the contact
    /// force itself, `phi p`).
    pub face_load: Option<FaceLoadSection>,
    /// Boundary particles carried by the faces of a node set (`{ face = "ymin", layers = 3 }`):
    /// the fluid sees those faces as SPH walls and they receive the extrapolated wall pressure.
    pub boundary_particles: Option<BoundaryParticlesSection>,
}

/// `contact.boundary_particles`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundaryParticlesSection {
    /// Node set whose outer faces carry the particles.
    pub face: String,
    /// Rows behind the face (default: those of the mould walls, max(3, ceil(2h / dp))).
    pub layers: Option<usize>,
    /// The mould wall particles beyond the face's free ends (in the rows' continuation):
    /// `static` (default), `follow` (they move with the face's end), `carry` (they move with
    /// it and pass the fluid's reaction on them to the end node) or `gate` (as `follow`, and a
    /// gate whose segment ends at the face's end follows it: the inflow box spans the opened
    /// gap) or `gate_carry` (as `gate`, and the end walls load the end node as `carry`).
    #[serde(default)]
    pub ends: FaceEndsSection,
}

/// `contact.boundary_particles.ends`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceEndsSection {
    #[default]
    Static,
    Follow,
    Carry,
    Gate,
    GateCarry,
}

/// `contact.face_load`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceLoadSection {
    PorePressure,
    FluidPhase,
}

/// Porosity of a gap-bound preform as a function of the gap.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PorosityLawSection {
    /// `phi = 1 - Vf0 gap_0 / gap`: fibre volume conserved.
    FibreConservation {
        /// Fibre volume fraction Vf0 at gap `gap_0` (dimensionless).
        fibre_volume_fraction: f64,
        /// Gap at which the fibre fraction is Vf0, m. Default: the initial gap.
        gap_0: Option<f64>,
    },
    /// Piecewise linear phi(gap): gaps in m (increasing), porosities in (0, 1].
    Table { gap: Vec<f64>, porosity: Vec<f64> },
}

/// Permeability of a gap-bound preform as a function of its porosity.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PermeabilityLawSection {
    /// `K = constant phi^3 / (1 - phi)^2`, constant in m^2.
    KozenyCarman { constant: f64 },
    /// Log-linear K(phi): porosities increasing in (0, 1], permeabilities in m^2.
    Table {
        porosity: Vec<f64>,
        permeability: Vec<f64>,
    },
}

/// `gap = {...}` of a `[[preform]]`: porosity and permeability follow the local gap between a
/// solid's face and a mould wall.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PreformGapSection {
    /// Name of the `[[solid]]`.
    pub solid: String,
    /// Its face (node set) facing the wall.
    pub face: String,
    /// A point of the mould wall plane, m.
    pub wall_point: Vec<f64>,
    /// Unit normal of the wall, a coordinate axis, pointing into the cavity towards the face.
    pub wall_normal: Vec<f64>,
    pub porosity_law: PorosityLawSection,
    pub permeability_law: PermeabilityLawSection,
    /// Lateral spacing of the gap samples, m. Default: half the particle spacing.
    pub sample_spacing: Option<f64>,
    /// Width of the linear transition at the region's borders, m (paper 4.2). Default: the
    /// smoothing length.
    pub transition_width: Option<f64>,
    /// Medium of the inflow boxes of the gates that open onto the preform. Default
    /// [`GateMedium::Gap`].
    #[serde(default)]
    pub gate_medium: GateMedium,
}

/// `preform.gap.gate_medium`: what the inflow box of a gate opening onto a gap-bound preform
/// carries (its particles' porosity, so their mass `rho0 phi dp^D`, and the drag in their
/// pressure extrapolation).
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum GateMedium {
    /// The gap medium at the exit, following the deforming face (the binding reaches over the
    /// box, the gap taken at the exit): the resin enters with the skin's current porosity and
    /// no transition band lies across the exit.
    #[default]
    Gap,
    /// The preform's deck properties (the skin at rest), blended with the gap medium over
    /// `transition_width` across the exit.
    Static,
}

impl PorosityLawSection {
    /// The law with the initial gap `initial_gap` (m) as the default `gap_0`.
    pub fn to_model(&self, initial_gap: f64) -> crate::sandwich_model::GapPorosityLaw {
        match self {
            PorosityLawSection::FibreConservation {
                fibre_volume_fraction,
                gap_0,
            } => crate::sandwich_model::GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0: *fibre_volume_fraction,
                gap_0: gap_0.unwrap_or(initial_gap),
            },
            PorosityLawSection::Table { gap, porosity } => {
                crate::sandwich_model::GapPorosityLaw::Table {
                    gap: gap.clone(),
                    porosity: porosity.clone(),
                }
            }
        }
    }
}

impl PermeabilityLawSection {
    pub fn to_model(&self) -> crate::sandwich_model::PermeabilityLaw {
        match self {
            PermeabilityLawSection::KozenyCarman { constant } => {
                crate::sandwich_model::PermeabilityLaw::KozenyCarman {
                    constant: *constant,
                }
            }
            PermeabilityLawSection::Table {
                porosity,
                permeability,
            } => crate::sandwich_model::PermeabilityLaw::Table {
                porosity: porosity.clone(),
                permeability: permeability.clone(),
            },
        }
    }
}
