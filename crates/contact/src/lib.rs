//! Penalty contact between SPH particles (slaves) and the outer faces of a finite-element mesh
//! (masters): the sliding interface of the paper's mixed FE-SPH method (section 3.5; used for
//! the resin / foam-core coupling of section 5.3).
//!
//! * [`ContactSurface`]: the master faces (segments in 2D, bilinear quadrilaterals in 3D) as node
//!   indices into the FE node array, from a [`fem::Mesh`] (whole outer surface, a node set or an
//!   element set) or from explicit lists.
//! * [`PenaltyContact`]: contact thickness, [`PenaltyStiffness`] rule (stable by default:
//!   [`PenaltyStiffness::MassScaled`]), optional damping; [`PenaltyContact::compute`] finds the
//!   contacts on a cell grid over the faces ([`FaceGrid`], counting sort, never all pairs) and
//!   returns the particle and node forces ([`ContactResult`]), equal and opposite, friction-free.
//! * Stable time step of the contact oscillator: [`PenaltyContact::stable_time_step`] (a priori,
//!   particle side) and [`ContactResult::stable_time_step`] (current contacts, particle and node
//!   sides), so the coupled `dt = min(dt_sph, dt_fem, dt_contact)`.
//!
//! # Coupled step
//! With positions at `t^n` and the latest velocities: `r = contact.compute(...)`; then
//! `dt = min(dt_sph, dt_fem, contact.stable_time_step(m_p), r.stable_time_step(fe.masses()))`
//! (the last one covers many particles pressing on a light FE node, the binding limit for a
//! light foam core); add `r.particle_forces` to the particle forces and `r.node_forces` to
//! `fem::FeSolver::external_force_mut`; update velocities and positions with the same `dt`.
//! Momentum is then conserved to round-off (verification case `contact/momentum`).
//!
//! # Limitations
//! * One face per particle (the deepest penetration): a particle pushed deeper than the
//!   thickness into the solid near a convex edge may be expelled through the side face. With
//!   the default stiffness the penetration stays a few percent of the thickness.
//! * Solids must be thicker than the depth limit (default: the thickness), or particles on one
//!   side are caught by the faces of the other side.
//! * Faces are rounded by the thickness at their edges only on the outer side; 3D faces are
//!   bilinear patches, their edge contact uses the straight edges (exact).
//! * No friction, no adhesion, no self-contact of the FE mesh.
//!
//! The crate does not know about particles' other fields: it takes plain slices of positions
//! (m), velocities (m/s) and masses (kg; per metre of thickness in 2D). All quantities are SI.
//!
//! ```
//! use contact::{ContactParameters, ContactSurface, PenaltyContact, PenaltyStiffness};
//! use fem::{nalgebra::Vector3, Mesh};
//!
//! // the top of a foam block, a resin particle 0.4 mm above it, contact thickness 1 mm
//! let mesh = Mesh::<3>::block([0.0; 3], [0.1, 0.1, 0.02], [4, 4, 1])?;
//! let surface = ContactSurface::on_node_set(&mesh, "zmax")?;
//! let dt = 1e-5;
//! let params = ContactParameters::new(1e-3, PenaltyStiffness::mass_scaled(dt));
//! let mut contact = PenaltyContact::new(surface, params)?;
//! let x = [Vector3::new(0.031, 0.052, 0.0204)];
//! let v = [Vector3::zeros()];
//! let m = [1.1e-6];
//! let still = vec![Vector3::zeros(); mesh.n_nodes()];
//! let r = contact.compute(&x, &v, &m, mesh.nodes(), &still)?;
//! assert_eq!(r.active_pairs, 1);
//! assert!((r.max_penetration - 0.6e-3).abs() < 1e-12);
//! let total = r.particle_forces[0] + r.node_forces.iter().sum::<Vector3<f64>>();
//! assert!(total.norm() < 1e-12 * r.particle_forces[0].norm());
//! assert!(contact.stable_time_step(&m)? > 2.0 * dt);
//! # Ok::<(), contact::ContactError>(())
//! ```

// Index loops over face nodes read like the formulas; `!(x > 0.0)` comparisons are deliberate:
// they also reject NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod bench;
mod error;
pub mod geometry;
pub mod grid;
pub mod penalty;
mod surface;

pub use bench::contact_bench;
pub use error::ContactError;
pub use grid::FaceGrid;
pub use penalty::{
    ContactPair, ContactParameters, ContactResult, PenaltyContact, PenaltyStiffness,
    DEFAULT_STEPS_PER_PERIOD,
};
pub use surface::ContactSurface;

/// 2D contact (segment faces).
pub type PenaltyContact2 = PenaltyContact<2>;
/// 3D contact (quadrilateral faces).
pub type PenaltyContact3 = PenaltyContact<3>;
