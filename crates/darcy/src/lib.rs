//! Eulerian Darcy filling solver for Liquid Composite Moulding: the control-volume / finite
//! element method of Bruschke & Advani (1990), the fast everyday filling tool (the role
//! PAM-RTM plays in the FE-SPH paper) and the reference the SPH fills are compared with.
//!
//! Resin flow in the preform obeys Darcy's law (paper eq. 4 limit of eq. 3, `v = phi u`):
//! `v = -(K / mu) grad p`, `div v = 0` in the filled region, `p = p_front` at the flow front,
//! no flux through walls. Each node owns a control volume (its lumped share `int N_a` of the
//! elements around it, times porosity and shell thickness); the Galerkin residual of the
//! pressure equation is the net volumetric flux into each control volume. Each step the
//! pressure is solved on the filled nodes (sparse SPD Cholesky), the fluxes into the partially
//! filled front CVs are computed, and the time step is the time the first of them needs to
//! fill.
//!
//! Units: SI throughout (m, s, Pa, Pa s, m^2 for permeability, m^3/s for flow rates).

// `!(x > 0.0)` is used on purpose: it rejects NaN inputs as well as non-positive ones.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Small fixed-size tensor and element loops read best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod error;
pub mod gmsh;
mod linear;
pub mod mesh;
pub mod mesher;
pub mod permeability;
pub mod problem;
pub mod sample;
pub mod solver;
pub mod state;

pub use error::DarcyError;
pub use gmsh::{read_msh, read_msh_file};
pub use mesh::{Element, ElementKind, Mesh};
pub use mesher::{box_tets, circle, disc_with_hole, polygon_with_holes, rectangle};
pub use permeability::{
    from_principal_2d, from_principal_3d, isotropic, rotate, PermeabilityTensor,
};
pub use problem::{DarcyProblem, Inlet, InletCondition, Vent};
pub use sample::sample_on_grid;
pub use solver::{Completion, DarcySolver, DrySpot, SolveStats, StepInfo};
