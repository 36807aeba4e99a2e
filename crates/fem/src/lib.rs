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
//!
//! ```
//! use fem::nalgebra::Vector3;
//! use fem::{project_onto_face, FeModel, FeSolver, LinearElastic, Mesh, TimeCurve};
//!
//! // a foam block, bottom fixed, pressure ramped on the top face
//! let mesh = Mesh::<3>::block([0.0; 3], [0.1, 0.1, 0.2], [2, 2, 4])?;
//! let top = mesh.outer_faces_on_node_set("zmax")?;
//! let mut model = FeModel::new(mesh);
//! model.add_part("all", LinearElastic::new(5e7, 0.3, 100.0))?;
//! model.fix("zmin", &[0, 1, 2])?;
//! model.add_pressure(&top, 1e4, TimeCurve::Ramp { duration: 1e-3 })?;
//! let mut solver = FeSolver::new(model)?;
//! let dt = solver.stable_time_step();
//! let mut e0 = None;
//! for _ in 0..100 {
//!     // coupling: a penalty force on the face nodes of a point near the top face
//!     let p = Vector3::new(0.03, 0.04, 0.2005);
//!     let pr = project_onto_face(solver.positions(), &top[0], &p);
//!     let force = pr.normal * (-1.0e3 * (pr.signed_distance - 1e-3).min(0.0));
//!     for (&n, w) in top[0].nodes().iter().zip(pr.weights) {
//!         solver.external_force_mut()[n] -= force * w;
//!     }
//!     solver.step(dt)?;
//!     e0.get_or_insert(solver.energies().total());
//! }
//! // the balance is constant from the first step on (see `solver` for its O(dt^2) start)
//! let e = solver.energies();
//! assert!((e.total() - e0.unwrap()).abs() <= 1e-9 * e.external_work.abs().max(1e-30));
//! # Ok::<(), fem::FemError>(())
//! ```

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
pub mod state;
pub mod surface;

pub use bench::fem_bench;
pub use element::{nodes_per_element, ElementKinematics};
pub use error::FemError;
pub use material::LinearElastic;
pub use mesh::Mesh;
pub use model::{Constraint, FeModel, Motion, NodalLoad, Part, SolverControls, TimeCurve};
pub use nalgebra;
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
