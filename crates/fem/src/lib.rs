//! Explicit finite elements for resinflow: the structural side of the FE-SPH method
//! (paper, sections 4.1 and 5.3: "first-order, iso-parametric and under-integrated hexahedron
//! elements with hourglass control", linear elastic with initial internal stress).
//!
//! * [`Mesh`]: 4-node quadrilaterals (D = 2, plane strain) or 8-node hexahedra (D = 3) with named
//!   node/element sets; a block mesher ([`Mesh::block`]) and a Gmsh MSH 4.1 reader
//!   ([`Mesh::from_msh_bytes`]).
//! * [`FeModel`]: mesh, a [`LinearElastic`] material per element set, constraints (fixed or
//!   prescribed velocity per component), nodal/traction/pressure loads with [`TimeCurve`]s and
//!   [`SolverControls`] (hourglass coefficient, time-step safety, mass damping, parallelism).
//! * [`FeSolver`]: one-point elements with Flanagan-Belytschko (1981) stiffness hourglass
//!   control, lumped masses, central-difference integration, stable time step, energy
//!   bookkeeping ([`Energies`]) and the coupling interface [`FeSolver::external_force_mut`].
//! * Surface: outer faces ([`Face`]), normals, centroids and point-to-face projection with
//!   shape-function weights for penalty contact ([`project_onto_face`]).
//!
//! All quantities are SI; in 2D, forces, masses and energies are per metre of thickness.

// Index loops over element nodes and tensor components read like the formulas they implement;
// `!(x > 0.0)` comparisons are deliberate: they also reject NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod bench;
pub mod element;
mod error;
mod gmsh;
pub mod material;
pub mod mesh;
pub mod model;
pub mod solver;
pub mod surface;

pub use bench::fem_bench;
pub use element::{nodes_per_element, ElementKinematics};
pub use error::FemError;
pub use material::LinearElastic;
pub use mesh::Mesh;
pub use model::{Constraint, FeModel, Motion, NodalLoad, Part, SolverControls, TimeCurve};
pub use solver::{Energies, FeSolver};
pub use surface::{
    face_area, face_centroid, face_centroids, face_node_areas, face_normal, project_onto_face,
    Face, FaceProjection,
};

/// 2D (plane strain, 4-node quadrilaterals) model.
pub type FeModel2 = FeModel<2>;
/// 3D (8-node hexahedra) model.
pub type FeModel3 = FeModel<3>;
/// 2D solver.
pub type FeSolver2 = FeSolver<2>;
/// 3D solver.
pub type FeSolver3 = FeSolver<3>;
