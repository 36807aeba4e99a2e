//! Virtual permeability of periodic unit cells with SPH (paper section 5.4, eq 27-28, Table 1).
//!
//! A unit cell ([`CellSpec`]) is a box `[0, L_0] x .. x [0, L_{D-1}]`, periodic along the axes
//! where the fabric repeats and closed by wall layers along the others (e.g. a duct). Solid
//! obstacles ([`Obstacle`]: boxes, spheres/discs, cylinders, square and hexagonal cylinder
//! arrays, closed STL surfaces, voxel images) turn lattice nodes into `ParticleKind::Wall`
//! particles (Adami treatment of the `sph` crate); wall particles deeper than the kernel support
//! inside the solid are dropped ([`build_cell`]).
//!
//! [`run_permeability`] starts the cell full and at rest, drives it by a body force along one
//! axis (eq 28, `K = u^ phi mu / (rho g)`) or by an imposed mean velocity (eq 27: the body force,
//! i.e. the equivalent pressure gradient `G = rho g`, is adjusted until the mean velocity matches)
//! and runs until the mean velocity is steady ([`SteadyStateDetector`]).
//! [`run_permeability_tensor`] drives along every axis and assembles `K_ij = mu phi u^_i / (rho g_j)`.
//!
//! Reference solutions used by the verification cases are in [`analytic`].

pub mod analytic;
pub mod deck;
pub mod driver;
pub mod geometry;
pub mod steady;
pub mod stl;
pub mod voxel;

pub use deck::{
    parse_cell_section, run_cell_deck, CellDeck, DeckOutcome, ObstacleDeck, RunSummary,
};
pub use driver::{
    run_permeability, run_permeability_tensor, Drive, PermeabilityOptions, PermeabilityResult,
    PermeabilityTensor,
};
pub use geometry::{build_cell, Arrangement, CellParticles, CellSpec, Obstacle};
pub use steady::SteadyStateDetector;
pub use stl::TriangleMesh;
pub use voxel::VoxelImage;

/// Errors of the unit-cell crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitCellError {
    /// The cell description is inconsistent or out of range.
    #[error("invalid unit cell: {0}")]
    InvalidCell(String),
    /// The run options are out of range.
    #[error("invalid permeability options: {0}")]
    InvalidOptions(String),
    /// An STL or voxel file could not be parsed.
    #[error("cannot read geometry: {0}")]
    Geometry(String),
    /// A deck key is missing or wrong.
    #[error("invalid [cell] section: {0}")]
    Deck(String),
    /// The SPH solver refused the scene or blew up.
    #[error(transparent)]
    Sph(#[from] sph::SphError),
}
