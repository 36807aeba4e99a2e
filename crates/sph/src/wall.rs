//! The geometric wall surface of a mould cavity, for the kinematic no-penetration guard of
//! [`crate::SphConfig::wall_surface`].
//!
//! Wall particles (Adami, Hu & Adams 2012) repel the fluid only through the pair sums of eq 23-24:
//! a soft force over a kernel support. In a drag-dominated porous fill (eq 14) any unbalanced
//! part of that force becomes a drift velocity `K / (mu phi) f` rather than an acceleration, and
//! the resin next to the walls creeps into them (case 5.1 with a soft EOS: particles a few mm
//! into the bottom and left walls within 1.5 s, some through the 3-dp wall band). The guard
//! puts a fluid particle that ends a step beyond the wall surface back on it, with the velocity
//! component into the wall removed.

use nalgebra::SVector;

/// The surface bounding the fluid domain (m): the mould outline and its inserts.
///
/// `Debug` is required so that [`crate::SphConfig`] stays printable.
pub trait WallSurface<const D: usize>: Send + Sync + std::fmt::Debug {
    /// For a point `x` (m) beyond the surface (inside a wall or an insert): the nearest point
    /// of the surface (m) and the unit normal there pointing into the fluid domain; `None` for
    /// a point in the fluid domain or on the surface.
    fn nearest_surface_point(
        &self,
        x: &SVector<f64, D>,
    ) -> Option<(SVector<f64, D>, SVector<f64, D>)>;
}
