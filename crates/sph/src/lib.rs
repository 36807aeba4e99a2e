//! Weakly compressible SPH core of resinflow (paper sections 3-4).
//!
//! One generic code path serves 2D and 3D (`const D: usize`). Particles live in a
//! structure-of-arrays store ([`Particles`]); a cell-linked list ([`grid::NeighbourGrid`]) finds
//! neighbours; the [`Simulation`] driver advances the leapfrog scheme of eq 20-25 with fused
//! gather-form neighbour passes (parallel with rayon, deterministic).
//!
//! Physics: Murnaghan EOS (eq 15), continuity (eq 16/23), momentum with total stress
//! `sigma = -p I + tau` (eq 17/18/24), viscous stress (eq 6) from the Libersky velocity gradient
//! (eq 19) through the [`Rheology`] interface: Newtonian, Carreau (eq 7), capped power law and
//! Cross laws ([`Viscosity`]) with the start-up ramp of 3.4 ([`StartUpRamp`]: artificial
//! viscosity reduced and the law activated linearly), Monaghan artificial viscosity, XSPH
//! (eq 26), variable smoothing length, solid walls (Adami, Hu & Adams 2012), mirror planes
//! (Morris 1997), periodic axes and body forces.
//!
//! Porous resin filling (paper 3.3, 4.1-4.3): a [`PorousMedium`] ([`Uniform`], [`PorousMap`]
//! with the linear transition of 4.2) sets per-particle porosity phi and K^-1 each step; fluid
//! particles carry the apparent density `eta = rho phi` in `Particles::density` (eta = rho in
//! open space) and move with the microscopic velocity; the EOS is evaluated on `eta / phi`, the
//! SPH force sum is scaled by phi_a (eq 14/21) and the Darcy drag
//! `-phi^2 mu K^-1 u / eta` is integrated implicitly with `u~ = u^(n+1/2)` (a D x D solve per
//! particle), so it never limits the time step. [`Inlet`]s (gate boxes, radial sources) feed
//! non-interacting [`ParticleKind::Inflow`] particles that the fluid sees as moving walls;
//! [`Vent`]s remove fluid; [`FillTracker`] records fill times and dry spots on a background grid.
//!
//! Choices worth knowing:
//! - The viscous stress of the momentum equation is eq 6 evaluated with a *pair* velocity
//!   gradient: the mean of the two particles' eq 19 (Libersky) gradients with its component along
//!   the pair replaced by the pair's finite difference ([`terms::pair_velocity_gradient`]). The
//!   plain nested eq 19 + eq 17 operator has an even-odd null mode that leaves 10-20 % errors in
//!   Poiseuille flow; the pair form is exact for linear fields and damps that mode.
//! - Strain-rate dependent laws ([`Viscosity::is_shear_dependent`]: Carreau, Cross, power
//!   law) are evaluated per pair in the momentum equation, `mu_ab = mu(E(L_ab))` with the pair
//!   gradient, and a wall partner's eq 19 gradient in `L_ab` is replaced by the fluid particle's
//!   own (its mirror image). The mean of the particles' viscosities and the wall particles' own
//!   gradients (poor in the deeper wall layers) left the steady Carreau channel 8-20 % slow
//!   near the walls: the shear-thinning law amplifies a stress error by 1/beta in the shear
//!   rate. Newtonian (and degenerate, e.g. Carreau with mu_0 = mu_inf) runs keep the mean of the
//!   particles' constant viscosity, bitwise as before.
//! - Wall particles: pressure `p_w = (sum_f p_f W + g . sum_f rho_f r_wf W) / sum_f W`, density
//!   from the inverse EOS (clamped at `p0` by default: no suction), velocity `2 u_w - u~` in the
//!   viscous stress and in the continuity equation (a fluid particle approaching a wall then
//!   compresses as against its mirror image: no penetration); the wall acceleration is taken as
//!   zero (walls move at constant prescribed velocity). The artificial viscosity uses the
//!   prescribed wall velocity.
//! - The neighbour grid uses cells of half the largest support by default
//!   ([`SphConfig::cells_per_support`] = 2; 1 gives cells of the full support) and tests
//!   candidates on a single-precision copy of the positions before the exact f64 test.

pub mod channel;
pub mod config;
pub mod eos;
mod exec;
pub mod fill;
pub mod grid;
pub mod inlet;
pub mod kernel;
pub mod particles;
pub mod phase_times;
pub mod porous;
pub mod restart;
pub mod simulation;
pub mod terms;
pub mod viscous_operator;
pub mod wall;

pub use config::{
    Execution, MirrorPlane, SphConfig, StartUpRamp, WallVelocity, PRESSURE_CORRECTION_WINDOW,
};
pub use eos::Murnaghan;
pub use fill::{DrySpot, FillTracker};
pub use grid::{GridLayout, Groups, NeighbourGrid};
pub use inlet::{InflowRate, Inlet, InletGeometry, Vent};
pub use kernel::{CubicSpline, Kernel, KernelKind, WendlandC2};
pub use particles::{ParticleKind, Particles};
pub use porous::{PorousMap, PorousMedium, PorousProperties, Uniform};
pub use restart::{
    InletProgress, SimulationState, StateError, StateSection, TimeStepCriterion, TimeStepLimit,
};
pub use simulation::{Diagnostics, Simulation, StepInfo};
pub use terms::{
    strain_rate, viscous_stress, ArtificialViscosity, Carreau, Continuity, Cross,
    GeneralisedNewtonian, PowerLaw, Rheology, Viscosity, Xsph,
};
pub use viscous_operator::ViscousOperator;
pub use wall::WallSurface;

/// 2D particle store.
pub type Particles2 = Particles<2>;
/// 3D particle store.
pub type Particles3 = Particles<3>;
/// 2D simulation.
pub type Simulation2 = Simulation<2>;
/// 3D simulation.
pub type Simulation3 = Simulation<3>;

/// Errors of the SPH crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SphError {
    /// A configuration value is out of range.
    #[error("invalid SPH configuration: {0}")]
    InvalidConfig(String),
    /// The particle data are inconsistent or out of range.
    #[error("invalid particles: {0}")]
    InvalidParticles(String),
    /// The run blew up; the particles hold the last good state.
    #[error("SPH run unstable at step {step} (t = {time} s): {reason}")]
    Unstable {
        step: u64,
        time: f64,
        reason: String,
    },
}
