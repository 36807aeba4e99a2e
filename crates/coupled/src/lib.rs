//! The coupled SPH-FE-contact solver of resinflow (paper 3.5 and 5.3): resin particles
//! ([`sph::Simulation`]), a deformable structure ([`fem::FeSolver`], built from its
//! [`fem::FeModel`]) and the penalty contact between them ([`contact::PenaltyContact`]) advanced
//! in one loop with one time step, plus deformation-dependent porous media whose porosity and
//! permeability follow the local gap between a mould wall and a deformed FE face set
//! ([`GapPorousMedium`], the paper's user subroutine).
//!
//! # API
//! ```text
//! CoupledSimulation::<D>::new(sph: Simulation<D>, fem_model: FeModel<D>,
//!                             contact: PenaltyContact<D>, settings: CoupledSettings)
//!     -> Result<CoupledSimulation<D>, CoupledError>
//! sim.add_gap_medium(binding: GapBinding<D>) -> Result<(), CoupledError>
//! sim.step() -> Result<CoupledStepInfo, CoupledError>
//! sim.sph() / sim.sph_mut() / sim.fem() / sim.contact() / sim.gap_medium()
//! sim.time() / sim.step_count() / sim.last_dt() / sim.momentum()
//! sim.state() -> CoupledState<D>;  sim.restore(state: CoupledState<D>) -> Result<(), CoupledError>
//! CoupledState { sph: SimulationState<D>, fem: FeState<D>, step, previous_dt, gap_positions }
//!     .to_sections() -> Vec<(String, sph::StateSection)>;  CoupledState::from_sections(&[..])
//! CoupledSettings { slaves: SlaveParticles, contact_safety, max_dt, gap_refresh_interval,
//!                   max_node_speed, face_load: FaceLoad::{PorePressure, FluidPhase},
//!                   fibre_drag }   (Default: Fluid, 0.9, None, 1, None, PorePressure, true)
//! CoupledStepInfo { step, time, dt, dt_sph, dt_fem, dt_contact, contact_pairs,
//!                   max_penetration, seconds_contact, seconds_sph, seconds_fem, seconds_gap,
//!                   fem_redone }
//! GapBinding { faces: Vec<fem::Face>, wall: MouldWall { point, normal },
//!              region: GapRegion::{Box{min,max}, Lateral{min,max}},
//!              porosity_law: GapLaw::{FibreConservation{fibre_volume_fraction_0, gap_0},
//!                                     Table{gap, porosity}},
//!              permeability_law: PermeabilityLaw::{KozenyCarman{constant}, Table{porosity,
//!                                                  permeability}},
//!              anisotropy: Anisotropy::{Isotropic, Principal{ratios, angles}},
//!              sample_spacing, transition_width }
//! ```
//!
//! # One coupled step (from `t^n` to `t^(n+1)`)
//! Both integrators are leapfrog / central difference with positions at `t^n` and velocities at
//! `t^(n-1/2)`; all forces are evaluated on the positions of `t^n`.
//! 1. Every `gap_refresh_interval` steps: the gap of every [`GapBinding`] is sampled from the FE
//!    node positions `x^n` and the new [`GapPorousMedium`] replaces `SphConfig::porous`. The
//!    porous medium in force is sampled at every particle (as the SPH step does first), so that
//!    the SPH stable step predicted in 3 is the one the SPH step takes.
//! 2. Contact (timed as "contact search"): slaves are the fluid particles (optionally also the
//!    inflow particles; wall particles never); `PenaltyContact::compute` on their positions
//!    `r^n`, velocities `u^(n-1/2)` and masses against the FE faces at `x^n`, `v^(n-1/2)`
//!    (face cell grid, counting sort, like the particles' neighbour grid). The face nodes
//!    receive the pore pressure: the contact force on a particle divided by its porosity
//!    ([`FaceLoad::PorePressure`], the default; eq 14 carries only the fluid phase's share
//!    `phi` of the pressure force, the fibre bed transmits the rest).
//! 3. `dt = min(dt_sph, dt_fem, dt_contact, max_dt)`: `dt_sph = Simulation::stable_time_step`,
//!    `dt_fem = FeSolver::stable_time_step`, `dt_contact = contact_safety * min(particle side,
//!    node side of the current contacts)`.
//! 4. FE step of `dt` (the FE state is snapshotted first) with the contact node forces. Both
//!    the SPH leapfrog and the FE central difference kick with `dt^n = (dt^(n-1/2) +
//!    dt^(n+1/2)) / 2` (`dt/2` at the first step), so both sides receive the same contact
//!    impulse `F dt^n` and the total momentum is conserved to round-off (for `phi = 1`: in a porous
//!    medium the fibre bed takes momentum, through the drag and the face load); the FE scheme is
//!    second order for the step that varies from step to step.
//! 5. SPH step with the contact particle forces (`Simulation::external_force_mut`) and
//!    `Simulation::step_with_limit(dt)`: the momentum kick (eq 24, drag implicit), continuity
//!    and positions. Should the SPH side choose a shorter step than predicted (its stable step
//!    is re-evaluated after inflow velocities are set), the FE step is redone from the snapshot
//!    with that step.
//!
//! # Failures
//! A failed step (non-finite values, a runaway particle or node, a rejected input) returns
//! [`CoupledError::Unstable`] naming the side ([`Side`]) and the reason; the SPH simulation
//! keeps its last good state itself and the FE solver is restored from the snapshot, so both
//! sides hold the state of `t^n`. Only when the FE step *redone* with a shorter SPH step fails
//! (never seen) has the SPH side already advanced; the message then says so.
//!
//! # Gap-dependent media
//! See [`gap`]: porosity `phi(gap)` by fibre-volume conservation `phi = 1 - Vf0 gap_0 / gap` or a
//! table; permeability by Kozeny-Carman `K = C phi^3 / (1 - phi)^2` (`C` in m^2) or a
//! log-linear table; isotropic or fixed principal ratios; the fallback medium outside the region
//! and the linear transition of paper 4.2 over `transition_width` at its borders.
//!
//! All quantities are SI; in 2D masses, forces, momenta and energies are per metre of thickness.

// `!(x > 0.0)` comparisons are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

mod driver;
mod error;
pub mod face_particles;
pub mod gap;
pub mod restart;

pub use driver::{CoupledSettings, CoupledSimulation, CoupledStepInfo, FaceLoad, SlaveParticles};
pub use error::{CoupledError, Side};
pub use face_particles::{FaceEnds, FaceParticles, FaceSite};
pub use gap::{
    Anisotropy, GapBinding, GapLaw, GapPorousMedium, GapRegion, MouldWall, PermeabilityLaw,
    MIN_POROSITY,
};
pub use restart::CoupledState;

/// 2D coupled simulation (plane strain FE, per metre of thickness).
pub type CoupledSimulation2 = CoupledSimulation<2>;
/// 3D coupled simulation.
pub type CoupledSimulation3 = CoupledSimulation<3>;
