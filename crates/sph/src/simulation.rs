//! The driver: leapfrog time stepping of paper eq 20-25 with the fused neighbour passes.
//!
//! One step from `t^n` (positions `r^n`, densities `rho^n`, velocities `u^(n-1/2)`):
//!
//! 0. every `reorder_interval` steps, particles are permuted into cell order;
//! 1. mirror ghosts are appended (reflected copies of the particles near each symmetry plane);
//! 2. the neighbour grid is built on `r^n`;
//! 3. EOS (eq 15): `p^n`, `c^n` of the fluid;
//! 4. wall pass (Adami, Hu & Adams 2012): wall pressure, density and no-slip velocity from the
//!    fluid neighbours; wall masses follow the wall density at the lattice volume
//!    ([`SphConfig::wall_lattice_volume`]);
//! 5. (viscous runs) velocity gradient (eq 19) and viscous stress (eq 6) of every particle;
//! 6. time step `dt^(n+1/2)` = [`Simulation::stable_time_step`];
//! 7. momentum (eq 24): `u^(n+1/2) = u^(n-1/2) + dt^n a^n`, `dt^n = (dt^(n-1/2) + dt^(n+1/2))/2`,
//!    then the wall velocity seen by continuity, `2 u_w - u~^(n+1/2)` (new fluid velocities);
//! 8. continuity (eq 23) with `u^(n+1/2)` and `grad W^n`, and XSPH (eq 26);
//! 9. finiteness and runaway checks, THEN commit: positions (eq 25) in place, velocities and
//!    densities swapped in (the particles are untouched on error).
//!
//! Start-up: the initial velocities are taken as `u^0` and the first kick uses half a step,
//! `u^(1/2) = u^0 + (dt^(1/2) / 2) a^0` (i.e. `dt^(-1/2) = 0`).

use crate::config::{MirrorPlane, SphConfig, WallVelocity};
use crate::exec::{
    fill2_chunks, fill2_max, fill_chunks, fill_max, for_each_slab, min_over, SlabAccumulators,
};
use crate::grid::{CellWalk, GridLayout, Groups, NeighbourGrid, LANES, MAX_REACH};
use crate::inlet::{Inlet, InletGeometry};
use crate::kernel::{CubicSpline, Kernel, KernelKind, WendlandC2, SUPPORT_FACTOR};
use crate::particles::{reflection, ParticleKind, Particles};
use crate::terms::{pair_velocity_gradient, strain_rate, stress_with_viscosity, Rheology};
use crate::viscous_operator::{
    laplacian_weight, morris_laplacian_pair, wall_curvature_coefficient, ViscousOperator,
};
use crate::wall::WallSurface;
use crate::SphError;
use nalgebra::{SMatrix, SVector};

/// Squared support radius in units of h.
const SUPPORT2: f64 = SUPPORT_FACTOR * SUPPORT_FACTOR;

/// Morris, Fox & Zhu (1997) velocity of wall particle `b` seen by fluid particle `a`:
/// `u_b = u_w - min(d_b / d_a, max_ratio) (u_a - u_w)` (m/s), `d` the distances to the wall
/// surface (m).
/// `d_a` is the distance of `a` to the wall plane of `b`, `r_ab . n_b - d_b` (`n_b` the unit
/// normal of `b` towards the fluid), floored at `1e-3 h` so that a particle on the wall face
/// gets the capped ratio.
#[inline(always)]
fn morris_wall_velocity<const D: usize>(
    u_a: &SVector<f64, D>,
    u_w: &SVector<f64, D>,
    r_ab: &SVector<f64, D>,
    n_b: &SVector<f64, D>,
    d_b: f64,
    h: f64,
    max_ratio: f64,
) -> SVector<f64, D> {
    let d_a = (r_ab.dot(n_b) - d_b).max(1e-3 * h);
    let ratio = (d_b / d_a).min(max_ratio);
    u_w - (u_a - u_w) * ratio
}

/// Spacing `dp = (m / rho)^(1/D)` (m) of a particle from its volume.
#[inline(always)]
fn particle_spacing<const D: usize>(mass: f64, density: f64) -> f64 {
    (mass / density).powf(1.0 / D as f64)
}

/// Mean smoothing length `h_ab = (h_a + h_b)/2` of a pair and its inverse (`uniform_ih` > 0:
/// every particle has the smoothing length `1/uniform_ih`, no division needed).
#[inline(always)]
fn pair_h(ha: f64, hb: f64, uniform_ih: f64) -> (f64, f64) {
    let h = 0.5 * (ha + hb);
    let ih = if uniform_ih > 0.0 {
        uniform_ih
    } else {
        1.0 / h
    };
    (h, ih)
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Number of completed steps after this one.
    pub step: u64,
    /// Time after this step (s).
    pub time: f64,
    /// The step's time increment `dt^(n+1/2)` (s).
    pub dt: f64,
}

/// Global figures of the fluid (velocities are the leapfrog half-step values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    pub fluid_particles: usize,
    /// Total fluid mass (kg; kg/m in 2D).
    pub fluid_mass: f64,
    /// `sum 1/2 m |u|^2` of the fluid (J; J/m in 2D).
    pub kinetic_energy: f64,
    /// Largest fluid speed (m/s).
    pub max_speed: f64,
    pub min_density: f64,
    pub max_density: f64,
    /// Fluid particles outside the configured domain box (0 without a box).
    pub escaped_particles: usize,
    /// Particles currently inside inflow regions.
    pub inflow_particles: usize,
    /// Inflow particles turned into fluid since the start.
    pub injected_particles: usize,
    /// Their mass (kg; kg/m in 2D).
    pub injected_mass: f64,
    /// Fluid particles removed by vents since the start.
    pub vented_particles: usize,
    /// Their mass (kg; kg/m in 2D).
    pub vented_mass: f64,
    /// Fluid particles put back on the wall surface by the no-penetration guard since the
    /// start of this run ([`SphConfig::wall_guard`]; not carried by restart files).
    pub wall_corrections: usize,
    /// Fluid particles whose velocity into the wall surface the guard removed before the
    /// continuity equation since the start of this run ([`SphConfig::wall_guard_velocity`];
    /// not carried by restart files).
    pub wall_velocity_corrections: usize,
    /// Fluid particles beyond the wall surface after the last step (outside inlet regions and
    /// vents; 0 with the guard on or without a [`SphConfig::wall_surface`]).
    pub outside_walls: usize,
}

/// Running state of one inlet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct InletState {
    /// Signed exit coordinate of the newest (back-most) layer (m).
    pub(crate) newest: f64,
    /// Layers generated so far.
    pub(crate) layers: u64,
    /// Speed used by the current step (m/s; 0 when closed).
    pub(crate) speed: f64,
    /// Distance between the layers made at the end of the current step (m):
    /// [`Inlet::layer_spacing`] of the resin compression at the exit (set with `speed`).
    pub(crate) spawn_spacing: f64,
}

/// Counters of particles created and removed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct FlowCounters {
    pub(crate) injected: usize,
    pub(crate) injected_mass: f64,
    pub(crate) vented: usize,
    pub(crate) vented_mass: f64,
}

/// Per-particle work arrays of a step (sized to particles + ghosts).
#[derive(Debug, Clone, Default)]
struct Scratch<const D: usize> {
    /// `u^(n+1/2)` of every particle (m/s), committed by a swap; before the kick the
    /// symmetric momentum pass accumulates the pair sums in it (m/s^2).
    new_velocity: Vec<SVector<f64, D>>,
    /// Apparent density `eta^(n+1)` (kg/m^3) written by the continuity pass, committed by a
    /// swap; before it the buffer holds the wall pressures of the wall pass (Pa, particle
    /// order) and then (inviscid runs) the sound speeds in grid order read by the vectorised
    /// momentum pass (m/s), and the symmetric continuity sums (kg m^-3 s^-1) before eq 23's
    /// update: one array for all four.
    new_density: Vec<f64>,
    /// XSPH correction of eq 26 (m/s, before epsilon) of each fluid particle (XSPH runs only):
    /// the positions are updated in place after the stability check.
    xsph: Vec<SVector<f64, D>>,
    /// XSPH move `eps xsph` (m/s) of every particle, ghosts included, read by the XSPH share
    /// of eq 23 ([`SphConfig::xsph_continuity`] only).
    xsph_move: Vec<SVector<f64, D>>,
    /// The XSPH share of eq 23 (kg m^-3 s^-1) of every particle ([`SphConfig::xsph_continuity`]
    /// only).
    xsph_drho: Vec<f64>,
    /// Sound speed (m/s) of every particle (viscous runs only).
    sound_speed: Vec<f64>,
    /// `1 / rho^2` of every particle (after the wall pass; viscous runs only).
    inv_rho2: Vec<f64>,
    /// Velocity seen by the viscous stress: fluid `u`, wall `2 u_w - u~` (viscous runs only).
    noslip_velocity: Vec<SVector<f64, D>>,
    /// Distance `d_b` (m) of each wall particle to the wall surface (Morris wall velocity only):
    /// its distance to the nearest fluid particle minus dp/2.
    wall_distance: Vec<f64>,
    /// Unit normal of each wall particle towards the fluid (Morris wall velocity only): the
    /// normalised kernel-weighted sum of `r_f - r_b` over the fluid neighbours.
    wall_normal: Vec<SVector<f64, D>>,
    /// Velocity gradient L (eq 19) of each particle (viscous runs only).
    velocity_gradient: Vec<SMatrix<f64, D, D>>,
    /// Kernel gradient correction `B_a = M_a^-1` of each particle
    /// ([`SphConfig::kernel_gradient_correction`] only).
    kernel_correction: Vec<SMatrix<f64, D, D>>,
    /// Porosity variation within each particle's support, `sum_b V_b W_ab |phi_b - phi_a| /
    /// phi_a` ([`SphConfig::pressure_gradient_correction`] only; see
    /// [`crate::porous::uniform_porosity_weight`]).
    porosity_variation: Vec<f64>,
    /// Laplacian of the velocity of each fluid particle (1/(m s); Morris walls with the
    /// curvature correction only), consistent with the corrected wall velocities.
    wall_laplacian: Vec<SVector<f64, D>>,
    /// Viscosity mu(E_a) of each particle (Pa s; viscous runs only).
    viscosity: Vec<f64>,
    /// For each ghost (index `n_real + g`): (source index, plane index).
    ghost_source: Vec<(u32, u32)>,
    /// The fields of the vectorised pair loops in grid (sorted) order, one 48-byte
    /// [`PairRecord`] per particle, padded by [`LANES`] zeroed records (session 13: replaces
    /// the grid-order velocity, mass, density and `p/rho^2` arrays).
    sorted_record: Vec<PairRecord>,
    /// Sorted-index bounds of the fluid slabs of the symmetric pair sums
    /// ([`NeighbourGrid::fluid_slabs`]; empty: the gather form is used).
    slabs: Vec<usize>,
    /// Forces the gather form of the pair sums (the A/B timing of the tests; false in runs).
    gather_only: bool,
    /// The support masks of the symmetric momentum pass's phase 1, read back by the
    /// continuity pass of the same step ([`Phase1Masks`]).
    phase1: Phase1Masks,
    /// Whether `phase1` holds the masks of this step's positions and slabs (set by the
    /// symmetric momentum pass, cleared when read and at every step's momentum pass).
    phase1_valid: bool,
    /// The continuity pass does its own phase 1 (the A/B timing and the bitwise check of the
    /// tests; false in runs).
    unshared_phase1: bool,
    /// The wall pass's compact lists and kernel weights, one stream per chunk of
    /// [`WALL_CHUNK`] particles, read back by pass 7b of the same step ([`WallStream`]).
    wall_lists: Vec<WallStream>,
    /// Whether `wall_lists` holds the lists of this step's wall pass (set by the wall pass
    /// when pass 7b will read them, cleared at every step's wall pass and by pass 7b).
    wall_lists_valid: bool,
    /// Pass 7b walks and tests its candidates itself (the A/B timing and the bitwise check of
    /// the tests; false in runs).
    unshared_wall_lists: bool,
}

/// Particles per chunk of the wall pass and of pass 7b (fixed chunk boundaries: one
/// [`WallStream`] per chunk, written by the chunk's task in index order).
const WALL_CHUNK: usize = 2048;

/// Marker of a [`WallStream`]: the compact list was evaluated here (a flush of [`wall_sums`]:
/// the next entry goes to lane 0).
const WALL_SEGMENT: u32 = u32::MAX - 1;
/// Marker of a [`WallStream`]: the end of one wall particle's entries.
const WALL_END: u32 = u32::MAX;

/// Marker of a [`WallStream`]: the walk moved to another periodic image shift, whose three
/// f64 follow as six words (low word first).
const WALL_SHIFT: u32 = u32::MAX - 2;

/// Phase 1 of the wall pass ([`wall_sums`] on `r^n`), kept for the Shepard velocity of pass
/// 7b on the same positions and grid: for every wall (or inflow) particle near the fluid, in
/// index order, the entries of every compact list the walk evaluated (sorted indices of the
/// fluid partners) each followed by a [`WALL_SEGMENT`], a [`WALL_SHIFT`] where the walk moved
/// to another image shift, and a [`WALL_END`] after the particle. Pass 7b
/// ([`wall_sums_replay`]) rebuilds the same lists with the same flush points and evaluates
/// them with the same phase 2 ([`wall_eval`]): bitwise the sums of its own walk, without the
/// walk and the support test. 4 bytes per entry.
#[derive(Debug, Clone, Default)]
struct WallStream {
    /// Sorted indices of the fluid partners, and the markers.
    idx: Vec<u32>,
}

impl WallStream {
    fn clear(&mut self) {
        self.idx.clear();
    }
}

/// Range records of [`Phase1Masks`]. A short record is one word, `(chunks - 1) << 12 |
/// group << 11 | (s - base)`, for a range of at most 8 chunks of 16 candidates (group 0
/// fluid, 1 wall) starting less than 2048 candidates after `base`, the first candidate of the
/// last chunk of the previous record of its group (`ka + 1` and the wall block's start before
/// the first), with no image-shift flush since the previous record. Any other range takes a
/// long record, `RANGE_LONG | shifted | group | near | chunks`, then with [`RANGE_NEAR`]
/// (no shift flush, `s - base < 65536`) `s - base` as one word, otherwise the start as two
/// words and after a shift flush ([`RANGE_SHIFTED`]) the shift's three f64 as 12 words.
/// [`RANGE_END`] ends a particle.
const RANGE_LONG: u16 = 1 << 15;
/// See [`RANGE_LONG`].
const RANGE_SHIFTED: u16 = 1 << 14;
/// See [`RANGE_LONG`]: a long record of a wall range.
const RANGE_WALL: u16 = 1 << 13;
/// See [`RANGE_LONG`]: a long record of a start near `base` (never with [`RANGE_SHIFTED`]).
const RANGE_NEAR: u16 = 1 << 12;
/// Most chunks of one long record (longer ranges take several records).
const RANGE_CHUNKS: usize = (RANGE_NEAR - 1) as usize;
/// See [`RANGE_LONG`].
const RANGE_END: u16 = u16::MAX;

/// Phase 1 of the symmetric momentum pass, kept for the continuity pass of the same step
/// (eq 23 and eq 24 are summed over the same pairs on the same positions `r^n`), one stream
/// of `u16` per slab in the slab's index order: for every particle, for every non-empty
/// clipped walk range, a record of its start, chunk count and image shift ([`RANGE_LONG`]:
/// mostly one word) and one mask per 16-candidate chunk with a bit per candidate inside the
/// support; [`RANGE_END`] ends the particle. The continuity pass reads the
/// ranges back instead of walking (session 10) and rebuilds each compact list from the bits
/// (no separations, no support test), with the same entries and flush points, so its sums
/// are bitwise those of its own phase 1. ~44 bytes of masks and ~34 bytes of records per
/// fluid particle in the reference dam break.
#[derive(Debug, Clone, Default)]
struct Phase1Masks {
    /// One stream per slab of [`NeighbourGrid::fluid_slabs`].
    slabs: Vec<Vec<u16>>,
}

impl Phase1Masks {
    /// Number of recorded words, masks and range records (entries of every stream).
    #[cfg(test)]
    fn len(&self) -> usize {
        self.slabs.iter().map(Vec::len).sum()
    }
}

/// `f(order[k], &mut rec[k])` for every k: the slots of each grid-order record that `f` sets
/// from the particle `order[k]` (the other slots keep their values), `rec` sized to
/// `order.len()` records plus [`LANES`] zeroed padding records (each record written by one
/// task: the same result under either execution policy).
fn fill_records(
    exec: crate::config::Execution,
    order: &[u32],
    rec: &mut Vec<PairRecord>,
    f: impl Fn(usize, &mut [f64; REC_SLOTS]) + Sync + Send,
) {
    // no clearing pass: only the padding zeroed
    rec.resize(order.len() + LANES, PairRecord::default());
    rec[order.len()..].fill(PairRecord::default());
    fill_max(exec, &mut rec[..order.len()], 0.0, |k, r| {
        f(order[k] as usize, &mut r.0);
        0.0
    });
}

/// Whether the running CPU has POPCNT (the blocked phase 1 counts with it).
#[inline]
fn have_popcnt() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the running CPU has AVX2 (the vectorised pair loops are compiled for it too).
#[inline]
fn have_avx2() -> bool {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
    {
        false
    }
}

/// A weakly compressible SPH simulation of `D` dimensions.
#[derive(Debug, Clone)]
pub struct Simulation<const D: usize> {
    pub particles: Particles<D>,
    pub config: SphConfig<D>,
    grid: NeighbourGrid<D>,
    scratch: Scratch<D>,
    pub(crate) time: f64,
    pub(crate) step: u64,
    /// dt^(n-1/2) of the previous step (0 before the first step: half-step start-up).
    pub(crate) previous_dt: f64,
    /// Largest fluid acceleration of the last momentum pass (m/s^2).
    pub(crate) last_max_acceleration: f64,
    pub(crate) escaped: usize,
    pub(crate) inlet_state: Vec<InletState>,
    pub(crate) counters: FlowCounters,
    /// External force on each particle for the next step (N; empty: none), e.g. contact
    /// forces of a coupled structure; cleared after every step.
    external_force: Vec<SVector<f64, D>>,
    /// Upper bound of the next step's dt set by [`Simulation::step_with_limit`] (s).
    dt_limit: f64,
    /// Corrections of the wall guard since the start (see [`Diagnostics::wall_corrections`]).
    wall_corrections: usize,
    /// Velocity corrections of the guard since the start (see
    /// [`Diagnostics::wall_velocity_corrections`]).
    wall_velocity_corrections: usize,
    /// Fluid particles beyond the wall surface after the last step.
    outside_walls: usize,
    /// Wall-clock seconds of each phase of the steps.
    phase_times: crate::phase_times::PhaseTimes,
}

impl<const D: usize> Simulation<D> {
    /// Validates the configuration and the particles and evaluates the initial pressures.
    pub fn new(particles: Particles<D>, mut config: SphConfig<D>) -> Result<Self, SphError> {
        config.validate()?;
        for m in &mut config.mirror_planes {
            m.normal = m.normal.normalize();
        }
        particles.check_consistent()?;
        for i in 0..particles.len() {
            let bad = |what: &str, v: String| {
                Err(SphError::InvalidParticles(format!(
                    "particle {i} (id {}): {what} must be {v}",
                    particles.id[i]
                )))
            };
            let phi = particles.porosity[i];
            if !(phi.is_finite() && phi > 0.0 && phi <= 1.0) {
                return bad("porosity", format!("in (0, 1], found {phi}"));
            }
            if particles.position[i].iter().any(|x| !x.is_finite()) {
                return bad("position", "finite".into());
            }
            if particles.velocity[i].iter().any(|x| !x.is_finite()) {
                return bad("velocity", "finite".into());
            }
            let rho = particles.density[i];
            if !(rho.is_finite() && rho > 0.0) {
                return bad(
                    "density",
                    format!("positive and finite, found {rho} kg/m^3"),
                );
            }
            let m = particles.mass[i];
            if !(m.is_finite() && m > 0.0) {
                return bad("mass", format!("positive and finite, found {m} kg"));
            }
            let h = particles.smoothing_length[i];
            if !(h.is_finite() && h > 0.0) {
                return bad(
                    "smoothing length",
                    format!("positive and finite, found {h} m"),
                );
            }
        }
        let mut sim = Self {
            particles,
            config,
            grid: NeighbourGrid::new(),
            scratch: Scratch::default(),
            time: 0.0,
            step: 0,
            previous_dt: 0.0,
            last_max_acceleration: 0.0,
            escaped: 0,
            inlet_state: Vec::new(),
            counters: FlowCounters::default(),
            external_force: Vec::new(),
            dt_limit: f64::INFINITY,
            wall_corrections: 0,
            wall_velocity_corrections: 0,
            outside_walls: 0,
            phase_times: Default::default(),
        };
        sim.wrap_periodic();
        sim.fill_inlets();
        sim.refresh_porous();
        let eos = sim.config.eos;
        for i in 0..sim.particles.len() {
            match sim.particles.kind[i] {
                ParticleKind::Fluid => {
                    sim.particles.pressure[i] =
                        eos.pressure(sim.particles.density[i] / sim.particles.porosity[i]);
                }
                ParticleKind::Inflow => sim.particles.pressure[i] = eos.p0,
                ParticleKind::Wall => {}
            }
        }
        sim.escaped = sim.count_escaped();
        Ok(sim)
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Number of completed steps.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Largest smoothing length of all particles (m).
    pub fn max_smoothing_length(&self) -> f64 {
        self.particles
            .smoothing_length
            .iter()
            .fold(0.0, |a, &b| a.max(b))
    }

    /// The stable time step (s) of the current state, a reduction over the fluid and inflow
    /// particles:
    ///
    /// `dt = min_a [ C_cfl h_a / (c_a + |u_a|),  C_visc h_a^2 rho_a / mu_max,
    ///               C_force sqrt(h_a / |a|_max) ]`, capped by `max_dt`,
    ///
    /// with `c_a` the EOS sound speed, `|a|_max` the largest acceleration of the last momentum
    /// pass (at least |g|) and `mu_max` the largest viscosity of the law.
    pub fn stable_time_step(&self) -> f64 {
        let c = &self.config;
        let p = &self.particles;
        let mu = c.viscosity.max_viscosity().max(0.0);
        let acc = self.last_max_acceleration.max(c.gravity.norm());
        let eos = c.eos;
        let n = p.len();
        let dt = min_over(c.execution, n, f64::INFINITY, |i| {
            // fluid and inflow particles (an inflow region alone still sets a step)
            if p.kind[i] == ParticleKind::Wall {
                return f64::INFINITY;
            }
            let h = p.smoothing_length[i];
            let rho = p.density[i] / p.porosity[i];
            let mut dt = c.cfl_factor * h / (eos.sound_speed(rho) + p.velocity[i].norm());
            if mu > 0.0 {
                dt = dt.min(c.viscous_factor * h * h * rho / mu);
            }
            if acc > 0.0 {
                dt = dt.min(c.force_factor * (h / acc).sqrt());
            }
            dt
        });
        match c.max_dt {
            Some(m) => dt.min(m),
            None => dt,
        }
    }

    /// Global figures of the fluid (sequential sums: reproducible).
    pub fn diagnostics(&self) -> Diagnostics {
        let p = &self.particles;
        let mut d = Diagnostics {
            fluid_particles: 0,
            fluid_mass: 0.0,
            kinetic_energy: 0.0,
            max_speed: 0.0,
            min_density: f64::INFINITY,
            max_density: f64::NEG_INFINITY,
            escaped_particles: self.escaped,
            inflow_particles: 0,
            injected_particles: self.counters.injected,
            injected_mass: self.counters.injected_mass,
            vented_particles: self.counters.vented,
            vented_mass: self.counters.vented_mass,
            wall_corrections: self.wall_corrections,
            wall_velocity_corrections: self.wall_velocity_corrections,
            outside_walls: self.outside_walls,
        };
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Inflow {
                d.inflow_particles += 1;
            }
            if p.kind[i] != ParticleKind::Fluid {
                continue;
            }
            d.fluid_particles += 1;
            d.fluid_mass += p.mass[i];
            let u2 = p.velocity[i].norm_squared();
            d.kinetic_energy += 0.5 * p.mass[i] * u2;
            d.max_speed = d.max_speed.max(u2.sqrt());
            d.min_density = d.min_density.min(p.density[i]);
            d.max_density = d.max_density.max(p.density[i]);
        }
        if d.fluid_particles == 0 {
            d.min_density = 0.0;
            d.max_density = 0.0;
        }
        d
    }

    /// Advances one leapfrog step (see the module documentation).
    ///
    /// On `Err(SphError::Unstable)` the particles keep the state of the last good step (only
    /// the derived wall pressures and densities may have been refreshed).
    pub fn step(&mut self) -> Result<StepInfo, SphError> {
        match self.config.kernel {
            KernelKind::CubicSpline => self.step_with(CubicSpline),
            KernelKind::WendlandC2 => self.step_with(WendlandC2),
        }
    }

    /// Advances one step with `dt = min(stable_time_step, dt_limit)`: the coupled drivers'
    /// single time step `min(dt_sph, dt_fem, dt_contact)`.
    pub fn step_with_limit(&mut self, dt_limit: f64) -> Result<StepInfo, SphError> {
        if dt_limit.is_nan() || dt_limit <= 0.0 {
            return Err(SphError::InvalidConfig(format!(
                "time-step limit must be positive, found {dt_limit} s"
            )));
        }
        self.dt_limit = dt_limit;
        let result = self.step();
        self.dt_limit = f64::INFINITY;
        result
    }

    /// External force on every particle (N), applied to the fluid particles in the momentum
    /// update of the next step (with gravity, before the implicit drag) and reset to zero after
    /// it; indexed like [`Simulation::particles`] at the time of the call (the step's own
    /// reordering carries the forces along).
    pub fn external_force_mut(&mut self) -> &mut [SVector<f64, D>] {
        self.external_force
            .resize(self.particles.len(), SVector::zeros());
        &mut self.external_force
    }

    /// Number of fluid particles outside the domain box.
    fn count_escaped(&self) -> usize {
        let Some((lo, hi)) = &self.config.domain else {
            return 0;
        };
        let p = &self.particles;
        let outside = |i: usize| {
            p.kind[i] == ParticleKind::Fluid
                && (0..D).any(|k| p.position[i][k] < lo[k] || p.position[i][k] > hi[k])
        };
        match self.config.execution {
            crate::config::Execution::Sequential => (0..p.len()).filter(|&i| outside(i)).count(),
            crate::config::Execution::Parallel => {
                use rayon::prelude::*;
                (0..p.len()).into_par_iter().filter(|&i| outside(i)).count()
            }
        }
    }

    fn wrap_periodic(&mut self) {
        for k in 0..D {
            if let Some((lo, hi)) = self.config.periodic[k] {
                let l = hi - lo;
                for x in &mut self.particles.position {
                    if x[k] < lo || x[k] >= hi {
                        x[k] -= l * ((x[k] - lo) / l).floor();
                        if x[k] >= hi {
                            x[k] = lo;
                        }
                    }
                }
            }
        }
    }

    /// Appends mirror ghosts of every particle (including earlier ghosts, for corners) lying
    /// within `support` on the fluid side of each plane.
    fn append_ghosts(&mut self, support: f64) {
        self.scratch.ghost_source.clear();
        let planes: Vec<MirrorPlane<D>> = self.config.mirror_planes.clone();
        let p = &mut self.particles;
        for (k, plane) in planes.iter().enumerate() {
            let n = plane.normal;
            let r = reflection(&n);
            let count = p.len();
            for i in 0..count {
                let d = (p.position[i] - plane.point).dot(&n);
                if d > 1e-9 * support && d < support {
                    let x = p.position[i] - n * (2.0 * d);
                    let u = r * p.velocity[i];
                    let (kind, rho, m, h, id) = (
                        p.kind[i],
                        p.density[i],
                        p.mass[i],
                        p.smoothing_length[i],
                        p.id[i],
                    );
                    let g = p.push_with_id(kind, x, u, rho, m, h, id);
                    p.pressure[g] = p.pressure[i];
                    p.porosity[g] = p.porosity[i];
                    if p.porous_storage {
                        p.inverse_permeability[g] = r * p.inverse_permeability[i] * r;
                    }
                    self.scratch.ghost_source.push((i as u32, k as u32));
                }
            }
        }
    }

    fn step_with<K: Kernel<D>>(&mut self, kernel: K) -> Result<StepInfo, SphError> {
        let n_real = self.particles.len();
        let result = self.step_inner(kernel, n_real);
        self.particles.truncate(n_real);
        if let Ok(info) = &result {
            // inflow -> fluid, new inflow layers, vents (after the ghosts are gone)
            self.advance_inlets(info.dt);
            self.apply_vents();
            self.escaped = self.count_escaped();
        }
        self.phase_times.mark("inlets and vents");
        result
    }

    /// Wall-clock seconds of each phase of the steps since the start (or the last
    /// [`Simulation::reset_phase_times`]).
    pub fn phase_times(&self) -> &crate::phase_times::PhaseTimes {
        &self.phase_times
    }

    /// Forgets the phase times so far (e.g. after warm-up steps).
    pub fn reset_phase_times(&mut self) {
        self.phase_times.reset();
    }

    fn step_inner<K: Kernel<D>>(&mut self, kernel: K, n_real: usize) -> Result<StepInfo, SphError> {
        self.phase_times.start_step();
        let support = SUPPORT_FACTOR * self.max_smoothing_length();
        let exec = self.config.execution;
        let h_min = self
            .particles
            .smoothing_length
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let uniform_ih = if h_min == 0.5 * support {
            1.0 / h_min
        } else {
            0.0
        };
        // 0. locality: reorder by cell.
        if self.config.reorder_interval > 0
            && self.step.is_multiple_of(self.config.reorder_interval)
        {
            let p = &self.particles;
            self.grid.build_with(
                &p.position,
                &p.smoothing_length,
                &p.kind,
                &GridLayout {
                    support,
                    cells_per_support: self.config.cells_per_support,
                    periodic: &self.config.periodic,
                    bounds: self.config.domain.as_ref(),
                },
                exec,
            )?;
            let perm = self.grid.sorted();
            self.particles.permute_unchecked(perm);
            if !self.external_force.is_empty() {
                self.external_force.resize(perm.len(), SVector::zeros());
                let mut done = vec![false; perm.len()];
                crate::particles::permute_in_place(&mut self.external_force, perm, &mut done);
            }
        }
        self.phase_times.mark("reorder");
        // porous fields and inflow velocities at t^n.
        self.refresh_porous();
        self.set_inflow_velocities();
        // 6 (computed first: it only needs the state at t^n).
        let dt = self.stable_time_step().min(self.dt_limit);
        if !(dt.is_finite() && dt > 0.0) {
            return Err(self.unstable(format!("no finite positive stable time step (dt = {dt} s)")));
        }
        let dt_kick = 0.5 * (self.previous_dt + dt);
        self.phase_times.mark("time step");
        // 1. mirror ghosts, 2. grid.
        self.append_ghosts(support);
        let n_total = self.particles.len();
        {
            let p = &self.particles;
            self.grid.build_with(
                &p.position,
                &p.smoothing_length,
                &p.kind,
                &GridLayout {
                    support,
                    cells_per_support: self.config.cells_per_support,
                    periodic: &self.config.periodic,
                    bounds: self.config.domain.as_ref(),
                },
                exec,
            )?;
        }
        self.phase_times.mark("grid");
        let viscous = !self.config.viscosity.is_inviscid();
        let s = &mut self.scratch;
        s.new_velocity.resize(n_total, SVector::zeros());
        s.new_density.resize(n_total, 0.0);
        if viscous {
            s.sound_speed.resize(n_total, 0.0);
            s.inv_rho2.resize(n_total, 0.0);
            s.noslip_velocity.resize(n_total, SVector::zeros());
        } else {
            // inviscid runs never read them
            for v in [&mut s.sound_speed, &mut s.inv_rho2] {
                *v = Vec::new();
            }
            s.noslip_velocity = Vec::new();
        }
        if self.config.xsph_epsilon > 0.0 {
            s.xsph.resize(n_total, SVector::zeros());
        } else {
            s.xsph = Vec::new();
        }
        let morris = match self.config.wall_velocity {
            WallVelocity::Morris { max_ratio } if viscous => Some(max_ratio),
            _ => None,
        };
        if morris.is_some() {
            s.wall_distance.resize(n_total, 0.0);
            s.wall_normal.resize(n_total, SVector::zeros());
        }
        if viscous {
            s.velocity_gradient.resize(n_total, SMatrix::zeros());
            s.viscosity.resize(n_total, 0.0);
        }

        // 3. EOS of the fluid (ghost copies included: same density).
        let eos = self.config.eos;
        {
            let p = &mut self.particles;
            let (pressure, density, kind, phi) =
                (&mut p.pressure, &p.density, &p.kind, &p.porosity);
            if viscous {
                fill2_max(
                    exec,
                    pressure,
                    &mut self.scratch.sound_speed,
                    0.0,
                    |i, pr, c| {
                        if kind[i] == ParticleKind::Fluid {
                            let rho = density[i] / phi[i];
                            *pr = eos.pressure(rho);
                            *c = eos.sound_speed(rho);
                        }
                        0.0
                    },
                );
            } else {
                // the vectorised momentum pass evaluates the sound speeds itself
                fill_max(exec, pressure, 0.0, |i, pr| {
                    if kind[i] == ParticleKind::Fluid {
                        *pr = eos.pressure(density[i] / phi[i]);
                    }
                    0.0
                });
            }
        }

        self.phase_times.mark("eos");
        // 4. wall pass (Adami et al. 2012, eq 27-28 there). The fluid fields are read in grid
        // order: velocity (also read by the momentum pass), pressure and rho = eta / phi (in
        // the p/rho^2 and density slots of the records, reset by the momentum pass); the wall
        // pressures go to the new-density buffer (particle order) until copied.
        let gravity = self.config.gravity;
        let clamp = self.config.clamp_wall_pressure;
        let drag_mu = self.config.porous.as_ref().map(|_| self.config.drag_mu());
        let avx2 = have_avx2();
        {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            // the records' velocity (u^(n-1/2), also read by the momentum pass), pressure and
            // density rho = eta / phi (the last two reset by the momentum pass)
            fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
                for d in 0..D {
                    r[REC_U + d] = p.velocity[i][d];
                }
                r[REC_P_RHO2] = p.pressure[i];
                r[REC_RHO] = p.density[i] / p.porosity[i];
            });
            let ctx = PairArrays {
                x: grid.sorted_positions(),
                h: grid.sorted_smoothing_lengths(),
                rec: &s.sorted_record,
                c: &[],
                record32: None,
            };
            // pass 7b reads this pass's lists and weights back (same positions and grid)
            let record = self.config.continuity_wall_mirror && !s.unshared_wall_lists;
            let mut lists = std::mem::take(&mut s.wall_lists);
            lists.resize_with(n_real.div_ceil(WALL_CHUNK), WallStream::default);
            let wall = |w: usize,
                        pw: &mut f64,
                        uw: &mut SVector<f64, D>,
                        st: &mut WallStream,
                        walk: &mut CellWalk,
                        list: &mut CompactList| {
                if p.kind[w] == ParticleKind::Fluid {
                    return;
                }
                let xw = p.position[w];
                if !grid.near_fluid(&xw) {
                    // no fluid in the support: what the empty sums below give
                    *pw = eos.p0;
                    *uw = p.velocity[w];
                    return;
                }
                let hw = p.smoothing_length[w];
                let rec = record.then_some(st);
                let (sum_w, sum_p, sum_rr, sum_u) = if viscous {
                    wall_sums_dispatch::<D, K, true, true>(
                        avx2, grid, &ctx, &xw, hw, kernel, uniform_ih, rec, walk, list,
                    )
                } else {
                    wall_sums_dispatch::<D, K, true, false>(
                        avx2, grid, &ctx, &xw, hw, kernel, uniform_ih, rec, walk, list,
                    )
                };
                if sum_w > 0.0 {
                    // an inflow particle moves resin through the preform of its exit: the
                    // pressure behind the exit rises at the Darcy gradient (eq 14's drag)
                    let body = match (drag_mu, p.inverse_permeability_at(w)) {
                        (Some(mu), Some(kinv)) if p.kind[w] == ParticleKind::Inflow => {
                            gravity
                                - crate::porous::drag_acceleration(
                                    p.porosity[w],
                                    kinv,
                                    mu,
                                    p.density[w] / p.porosity[w],
                                    &p.velocity[w],
                                )
                        }
                        _ => gravity,
                    };
                    *pw = (sum_p + body.dot(&sum_rr)) / sum_w;
                    if clamp {
                        *pw = pw.max(eos.p0);
                    }
                    *uw = p.velocity[w] * 2.0 - sum_u / sum_w;
                } else {
                    *pw = eos.p0;
                    *uw = p.velocity[w];
                }
            };
            fill2_chunks(
                exec,
                &mut s.new_density[..n_real],
                &mut s.new_velocity[..n_real],
                WALL_CHUNK,
                &mut lists,
                |lo, pws, uws, st| {
                    st.clear();
                    // the walk's rows, built once per cell for the chunk's particles there
                    let mut walk = CellWalk::default();
                    // one compact list per chunk (each wall sum leaves it empty): no 2 KB of
                    // zeros per wall particle
                    let mut list = CompactList::new();
                    for (j, (pw, uw)) in pws.iter_mut().zip(uws.iter_mut()).enumerate() {
                        wall(lo + j, pw, uw, st, &mut walk, &mut list);
                    }
                },
            );
            s.wall_lists = lists;
            s.wall_lists_valid = record;
        }
        {
            let p = &mut self.particles;
            let s = &mut self.scratch;
            {
                // one EOS inversion per wall particle for its density and (with the lattice
                // volume) its mass: wall particles keep their lattice volume V_w = m_w / eta_w,
                // m_w = eta_w V_w with the new eta_w = phi rho(p_w) (from the old density)
                let lattice = self.config.wall_lattice_volume;
                let (mass, density, kind, phi) =
                    (&mut p.mass, &mut p.density, &p.kind, &p.porosity);
                let wall_p = &s.new_density;
                fill2_max(
                    exec,
                    &mut mass[..n_real],
                    &mut density[..n_real],
                    0.0,
                    |w, m, rho_out| {
                        if kind[w] != ParticleKind::Fluid {
                            let rho = eos.density(wall_p[w]);
                            if lattice && kind[w] == ParticleKind::Wall {
                                *m *= rho * phi[w] / *rho_out;
                            }
                            *rho_out = rho * phi[w];
                        }
                        0.0
                    },
                );
                let pressure = &mut p.pressure;
                fill_max(exec, &mut pressure[..n_real], 0.0, |w, pr| {
                    if kind[w] != ParticleKind::Fluid {
                        *pr = wall_p[w];
                    }
                    0.0
                });
            }
            if viscous {
                let (kind, wall_p) = (&p.kind, &s.new_density);
                fill_max(exec, &mut s.sound_speed[..n_real], 0.0, |w, c| {
                    if kind[w] != ParticleKind::Fluid {
                        *c = eos.sound_speed(eos.density(wall_p[w]));
                    }
                    0.0
                });
            }
            if viscous {
                for i in 0..n_real {
                    s.noslip_velocity[i] = if p.kind[i] != ParticleKind::Fluid {
                        s.new_velocity[i]
                    } else {
                        p.velocity[i]
                    };
                }
            }
            // Ghost copies of the wall values (sources precede their ghosts).
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let (g, src) = (n_real + g, src as usize);
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                p.pressure[g] = p.pressure[src];
                p.density[g] = p.density[src];
                p.mass[g] = p.mass[src];
                if viscous {
                    s.sound_speed[g] = s.sound_speed[src];
                    s.noslip_velocity[g] = r * s.noslip_velocity[src];
                }
            }
        }

        // 4b. (Morris wall velocity) wall normals and distances to the wall surface.
        if morris.is_some() {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            fill2_max(
                exec,
                &mut s.wall_distance[..n_real],
                &mut s.wall_normal[..n_real],
                0.0,
                |w, d_out, n_out| {
                    if p.kind[w] == ParticleKind::Fluid {
                        return 0.0;
                    }
                    let xw = p.position[w];
                    let hw = p.smoothing_length[w];
                    let mut d2 = f64::INFINITY;
                    let mut towards_fluid = SVector::<f64, D>::zeros();
                    grid.for_each_neighbour(&xw, hw, Groups::Fluid, |f| {
                        let r_fw = grid.separation(&p.position[f], &xw);
                        let r2 = r_fw.norm_squared();
                        let (_, ih) = pair_h(hw, p.smoothing_length[f], uniform_ih);
                        if r2 * ih * ih >= SUPPORT2 {
                            return;
                        }
                        d2 = d2.min(r2);
                        towards_fluid += r_fw * kernel.value_inv(r2.sqrt(), ih);
                    });
                    let norm = towards_fluid.norm();
                    if d2.is_finite() && norm > 0.0 {
                        let dp = particle_spacing::<D>(p.mass[w], p.density[w]);
                        *d_out = (d2.sqrt() - 0.5 * dp).max(0.0);
                        *n_out = towards_fluid / norm;
                    } else {
                        *d_out = 0.0;
                        *n_out = SVector::zeros();
                    }
                    0.0
                },
            );
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                s.wall_distance[n_real + g] = s.wall_distance[src as usize];
                s.wall_normal[n_real + g] = r * s.wall_normal[src as usize];
            }
        }

        self.phase_times.mark("wall pass");
        if viscous {
            let rho = &self.particles.density;
            fill_max(exec, &mut self.scratch.inv_rho2, 0.0, |i, out| {
                *out = 1.0 / (rho[i] * rho[i]);
                0.0
            });
        }

        // 5a. (kernel gradient correction) B_a = M_a^-1, M_a = sum_b V_b r_ba (x) grad_a W_ab.
        let corrected = viscous && self.config.kernel_gradient_correction;
        if corrected || (viscous && self.config.pressure_gradient_correction) {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            s.kernel_correction.resize(n_total, SMatrix::identity());
            s.porosity_variation.resize(n_total, 0.0);
            fill2_max(
                exec,
                &mut s.kernel_correction[..n_real],
                &mut s.porosity_variation[..n_real],
                0.0,
                |a, out, variation| {
                    let xa = p.position[a];
                    let ha = p.smoothing_length[a];
                    let phi_a = p.porosity[a];
                    let mut m = SMatrix::<f64, D, D>::zeros();
                    let mut dphi = 0.0;
                    grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
                        let r_ab = grid.separation(&xa, &p.position[b]);
                        let r2 = r_ab.norm_squared();
                        let (_, ih) = pair_h(ha, p.smoothing_length[b], uniform_ih);
                        if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                            return;
                        }
                        let (w, f) = kernel.value_and_gradient_factor_inv(r2.sqrt(), ih);
                        let vb = p.mass[b] / p.density[b];
                        m -= r_ab * (r_ab * (f * vb)).transpose();
                        dphi += vb * w * (p.porosity[b] - phi_a).abs();
                    });
                    // identity where some direction has less than half a support of neighbours
                    let supported = (0..D).all(|i| m[(i, i)] >= 0.5);
                    *out = match m.try_inverse() {
                        Some(b) if supported => b,
                        _ => SMatrix::identity(),
                    };
                    *variation = dphi / phi_a;
                    0.0
                },
            );
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                s.kernel_correction[n_real + g] = r * s.kernel_correction[src as usize] * r;
                s.porosity_variation[n_real + g] = s.porosity_variation[src as usize];
            }
        }

        // 5. velocity gradient (eq 19) and viscous stress (eq 6).
        if viscous {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            let law = self.config.viscosity_at(self.time);
            let vel = &s.noslip_velocity;
            let kc = &s.kernel_correction;
            let (dist, normal) = (&s.wall_distance, &s.wall_normal);
            fill2_max(
                exec,
                &mut s.velocity_gradient[..n_real],
                &mut s.viscosity[..n_real],
                0.0,
                |a, l_out, mu_out| {
                    let xa = p.position[a];
                    let ha = p.smoothing_length[a];
                    let ua = vel[a];
                    let fluid_a = p.kind[a] == ParticleKind::Fluid;
                    let mut l = SMatrix::<f64, D, D>::zeros();
                    grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
                        let r_ab = grid.separation(&xa, &p.position[b]);
                        let r2 = r_ab.norm_squared();
                        let (h, ih) = pair_h(ha, p.smoothing_length[b], uniform_ih);
                        if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                            return;
                        }
                        let f =
                            kernel.gradient_factor_inv(r2.sqrt(), ih) * p.mass[b] / p.density[b];
                        let ub = match morris {
                            Some(max_ratio) if fluid_a && p.kind[b] != ParticleKind::Fluid => {
                                morris_wall_velocity(
                                    &ua,
                                    &p.velocity[b],
                                    &r_ab,
                                    &normal[b],
                                    dist[b],
                                    h,
                                    max_ratio,
                                )
                            }
                            _ => vel[b],
                        };
                        let du = ub - ua;
                        l += du * (r_ab * f).transpose();
                    });
                    if corrected {
                        l *= kc[a];
                    }
                    *mu_out = law.viscosity(strain_rate(&l));
                    *l_out = l;
                    0.0
                },
            );
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                s.velocity_gradient[n_real + g] = r * s.velocity_gradient[src as usize] * r;
                s.viscosity[n_real + g] = s.viscosity[src as usize];
            }
        }

        // 5c. (Morris walls, curvature correction) Laplacian of each fluid particle's velocity,
        // lap_a = L0_a / (1 + S_a): L0 the Morris-Laplacian sum with linearly extrapolated wall
        // velocities, S_a = sum_walls w_ab c_ab the weight of the curvature terms of the walls.
        if let (Some(max_ratio), true) = (morris, self.config.wall_curvature_correction) {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            s.wall_laplacian.resize(n_total, SVector::zeros());
            let vel = &s.noslip_velocity;
            let (dist, normal) = (&s.wall_distance, &s.wall_normal);
            fill_max(exec, &mut s.wall_laplacian[..n_real], 0.0, |a, out| {
                *out = SVector::zeros();
                if p.kind[a] != ParticleKind::Fluid {
                    return 0.0;
                }
                let xa = p.position[a];
                let ha = p.smoothing_length[a];
                let ua = vel[a];
                let mut l0 = SVector::<f64, D>::zeros();
                let mut s_a = 0.0;
                grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
                    let r_ab = grid.separation(&xa, &p.position[b]);
                    let r2 = r_ab.norm_squared();
                    let (h, ih) = pair_h(ha, p.smoothing_length[b], uniform_ih);
                    if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                        return;
                    }
                    let grad = r_ab * kernel.gradient_factor_inv(r2.sqrt(), ih);
                    let w = laplacian_weight(p.mass[b] / p.density[b], &r_ab, &grad, r2, h);
                    let ub = if p.kind[b] == ParticleKind::Fluid {
                        vel[b]
                    } else {
                        let d_a = (r_ab.dot(&normal[b]) - dist[b]).max(1e-3 * h);
                        s_a += w * wall_curvature_coefficient(d_a, dist[b]);
                        morris_wall_velocity(
                            &ua,
                            &p.velocity[b],
                            &r_ab,
                            &normal[b],
                            dist[b],
                            h,
                            max_ratio,
                        )
                    };
                    l0 += (ua - ub) * w;
                });
                // The curvature terms may at most halve the denominator (a particle almost
                // surrounded by wall keeps the linear extrapolation).
                let den = 1.0 + s_a;
                *out = if den >= 0.5 {
                    l0 / den
                } else {
                    SVector::zeros()
                };
                0.0
            });
        }

        self.phase_times.mark("viscous");
        // 7. momentum (eq 24).
        self.scratch.phase1_valid = false;
        let max_acc = if viscous {
            self.momentum_pass::<K, true>(kernel, n_real, dt_kick, uniform_ih)
        } else {
            self.momentum_pass_inviscid(kernel, n_real, dt_kick, uniform_ih)
        };
        self.phase_times.mark("momentum");
        // 7a. the wall guard on u^(n+1/2), before eq 23 and eq 25 read it.
        if self.config.wall_guard && self.config.wall_guard_velocity {
            if let Some(surface) = self.config.wall_surface.clone() {
                self.constrain_wall_velocity(surface.as_ref(), n_real, dt);
            }
        }
        {
            let s = &mut self.scratch;
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                s.new_velocity[n_real + g] = r * s.new_velocity[src as usize];
            }
        }

        self.phase_times.mark("wall guard");
        // 7b. wall velocity at n+1/2 for the continuity equation: 2 u_w - u~^(n+1/2), u~ the
        // Shepard average of the new fluid velocities (a fluid particle approaching a wall
        // compresses as against its mirror image). The fluid velocities are read from the
        // velocity slots of the grid-order records (also read by the continuity pass), so
        // that the wall entries can be written in place.
        {
            let p = &self.particles;
            let grid = &self.grid;
            let s = &mut self.scratch;
            let v = &s.new_velocity;
            fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
                for d in 0..D {
                    r[REC_U + d] = v[i][d];
                }
            });
            let ctx = PairArrays {
                x: grid.sorted_positions(),
                h: grid.sorted_smoothing_lengths(),
                rec: &s.sorted_record,
                c: &[],
                record32: None,
            };
            let mirrored = self.config.continuity_wall_mirror;
            // the wall pass's lists and weights of the same positions when it kept them
            let replay = mirrored && s.wall_lists_valid;
            let shepard = |w: usize,
                           out: &mut SVector<f64, D>,
                           st: Option<(&WallStream, &mut usize)>,
                           list: &mut CompactList| {
                if p.kind[w] == ParticleKind::Fluid {
                    return;
                }
                let xw = p.position[w];
                if !mirrored || !grid.near_fluid(&xw) {
                    // no fluid within the support: what the empty sums below give
                    *out = p.velocity[w];
                    return;
                }
                let (sum_w, sum_u) = match st {
                    Some((st, cursor)) => wall_sums_replay::<D, K>(
                        avx2,
                        &ctx,
                        &xw,
                        p.smoothing_length[w],
                        kernel,
                        uniform_ih,
                        &st.idx,
                        cursor,
                        list,
                    ),
                    None => {
                        let hw = p.smoothing_length[w];
                        let (sum_w, _, _, sum_u) = wall_sums_dispatch::<D, K, false, true>(
                            avx2,
                            grid,
                            &ctx,
                            &xw,
                            hw,
                            kernel,
                            uniform_ih,
                            None,
                            &mut CellWalk::default(),
                            list,
                        );
                        (sum_w, sum_u)
                    }
                };
                *out = if sum_w > 0.0 {
                    p.velocity[w] * 2.0 - sum_u / sum_w
                } else {
                    p.velocity[w]
                };
            };
            if replay {
                fill_chunks(
                    exec,
                    &mut s.new_velocity[..n_real],
                    WALL_CHUNK,
                    &s.wall_lists,
                    |lo, outs, st| {
                        let mut cursor = 0;
                        // one compact list per chunk (see the wall pass)
                        let mut list = CompactList::new();
                        for (j, out) in outs.iter_mut().enumerate() {
                            shepard(lo + j, out, Some((st, &mut cursor)), &mut list);
                        }
                        assert_eq!(
                            cursor,
                            st.idx.len(),
                            "the wall pass's lists of this chunk read to their end"
                        );
                    },
                );
            } else {
                fill_max(exec, &mut s.new_velocity[..n_real], 0.0, |w, out| {
                    shepard(w, out, None, &mut CompactList::new());
                    0.0
                });
            }
            s.wall_lists_valid = false;
            for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
                let src = src as usize;
                if p.kind[src] != ParticleKind::Fluid {
                    let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                    s.new_velocity[n_real + g] = r * s.new_velocity[src];
                }
            }
            // the wall block of the grid-order records gets the new wall velocities
            let (sorted, wb) = (grid.sorted(), grid.wall_block_start());
            let v = &s.new_velocity;
            let out = &mut s.sorted_record[wb..sorted.len()];
            fill_max(exec, out, 0.0, |k, o| {
                let vw = &v[sorted[wb + k] as usize];
                for d in 0..D {
                    o.0[REC_U + d] = vw[d];
                }
                0.0
            });
        }

        self.phase_times.mark("wall velocity");
        // 8. continuity (eq 23) and XSPH (eq 26); the positions (eq 25) follow the checks.
        if self.config.xsph_epsilon > 0.0 {
            self.continuity_pass_fast::<K, true>(kernel, n_real, dt, uniform_ih, !viscous);
        } else {
            self.continuity_pass_fast::<K, false>(kernel, n_real, dt, uniform_ih, !viscous);
        }
        // 8a. eq 23 with the velocity of eq 25: the XSPH share (`SphConfig::xsph_continuity`).
        if self.config.xsph_epsilon > 0.0 && self.config.xsph_continuity {
            if self.config.wall_guard {
                if let Some(surface) = self.config.wall_surface.clone() {
                    self.constrain_wall_xsph(surface.as_ref(), n_real, dt);
                }
            }
            self.xsph_continuity_pass(kernel, n_real, dt, uniform_ih);
        }

        // Walls keep their prescribed velocity.
        {
            let p = &self.particles;
            let s = &mut self.scratch;
            fill_max(exec, &mut s.new_velocity[..n_real], 0.0, |w, u| {
                if p.kind[w] != ParticleKind::Fluid {
                    *u = p.velocity[w];
                }
                0.0
            });
        }

        self.phase_times.mark("continuity");
        // 9. checks before commit.
        let max_speed = self.config.max_speed;
        let eps = self.config.xsph_epsilon;
        let bad = {
            let p = &self.particles;
            let s = &self.scratch;
            min_over(exec, n_real, f64::INFINITY, |i| {
                if p.kind[i] != ParticleKind::Fluid {
                    return f64::INFINITY;
                }
                let u = s.new_velocity[i];
                let x = Self::new_position(p, s, i, eps, dt);
                let ok = u.iter().all(|x| x.is_finite())
                    && x.iter().all(|x| x.is_finite())
                    && s.new_density[i].is_finite()
                    && s.new_density[i] > 0.0
                    && u.norm() <= max_speed;
                if ok {
                    f64::INFINITY
                } else {
                    i as f64
                }
            })
        };
        if bad.is_finite() {
            let i = bad as usize;
            let s = &self.scratch;
            let reason = format!(
                "fluid particle id {} would get velocity {:?} m/s (limit {max_speed} m/s), position {:?} m, density {} kg/m^3",
                self.particles.id[i],
                s.new_velocity[i].as_slice(),
                Self::new_position(&self.particles, s, i, eps, dt).as_slice(),
                s.new_density[i]
            );
            return Err(self.unstable(reason));
        }

        // Commit: positions in place (eq 25), velocities and densities by swapping buffers.
        let variable_h = self.config.variable_smoothing_length;
        {
            let p = &mut self.particles;
            let s = &mut self.scratch;
            if variable_h {
                let inv_d = 1.0 / D as f64;
                for i in 0..n_real {
                    if p.kind[i] == ParticleKind::Fluid {
                        p.smoothing_length[i] *= (p.density[i] / s.new_density[i]).powf(inv_d);
                    }
                }
            }
            {
                // eq 25 as in `Simulation::new_position`, in place
                let (position, kind, velocity) = (&mut p.position, &p.kind, &p.velocity);
                let (u_new, xsph) = (&s.new_velocity, &s.xsph);
                fill_max(exec, &mut position[..n_real], 0.0, |i, x| {
                    *x = Self::position_update(
                        x,
                        kind[i],
                        &velocity[i],
                        &u_new[i],
                        xsph.get(i),
                        eps,
                        dt,
                    );
                    0.0
                });
            }
            std::mem::swap(&mut p.velocity, &mut s.new_velocity);
            std::mem::swap(&mut p.density, &mut s.new_density);
        }
        self.particles.truncate(n_real);
        self.external_force.clear();
        self.wrap_periodic();
        if let Some(surface) = self.config.wall_surface.clone() {
            self.apply_wall_surface(surface.as_ref());
        }
        self.previous_dt = dt;
        self.last_max_acceleration = max_acc;
        self.time += dt;
        self.step += 1;
        self.phase_times.mark("checks and commit");
        self.escaped = self.count_escaped();
        Ok(StepInfo {
            step: self.step,
            time: self.time,
            dt,
        })
    }

    /// Injection pressure of every inlet (Pa): the mean pressure of the fluid particles within
    /// one kernel support (2h of the inlet) past the exit face (gate: laterally within the
    /// face; radial: `r0 <= r <= r0 + 2h`); NaN when no fluid particle is there.
    pub fn inlet_pressures(&self) -> Vec<f64> {
        let p = &self.particles;
        self.config
            .inlets
            .iter()
            .map(|inlet| {
                let reach = SUPPORT_FACTOR * inlet.smoothing_length;
                let (mut sum, mut n) = (0.0, 0usize);
                for i in 0..p.len() {
                    if p.kind[i] != ParticleKind::Fluid {
                        continue;
                    }
                    let (s, lateral) = inlet.exit_coordinate(&p.position[i]);
                    if lateral && (0.0..=reach).contains(&s) {
                        sum += p.pressure[i];
                        n += 1;
                    }
                }
                if n > 0 {
                    sum / n as f64
                } else {
                    f64::NAN
                }
            })
            .collect()
    }

    /// Samples the porous medium at every particle (no-op without a medium).
    fn refresh_porous(&mut self) {
        let Some(medium) = self.config.porous.clone() else {
            return;
        };
        let exec = self.config.execution;
        let p = &mut self.particles;
        p.enable_inverse_permeability();
        let pos = &p.position;
        let kinv = &mut p.inverse_permeability;
        fill2_max(exec, &mut p.porosity, kinv, 0.0, |i, phi, k| {
            let pr = medium.properties(&pos[i]);
            *phi = pr.porosity.clamp(f64::MIN_POSITIVE, 1.0);
            *k = pr.inverse_permeability;
            0.0
        });
    }

    /// The kinematic no-penetration guard ([`SphConfig::wall_guard`]) on the committed
    /// positions and velocities `u^(n+1/2)`: a fluid particle beyond `surface` (outside inlet
    /// regions and vents, which handle their own particles) is moved to the nearest surface
    /// point plus `1e-3 h` along the normal `n` into the fluid, and `u -= min(u . n, 0) n`.
    /// Without the guard the particles beyond the surface are only counted.
    fn apply_wall_surface(&mut self, surface: &dyn WallSurface<D>) {
        let guard = self.config.wall_guard;
        let (inlets, vents) = (&self.config.inlets, &self.config.vents);
        // the surface test (a point-in-cavity test per fluid particle) runs in parallel; the
        // few particles beyond it are corrected in index order
        let p = &self.particles;
        let beyond_surface = |i: usize| {
            if p.kind[i] != ParticleKind::Fluid {
                return None;
            }
            let (xs, n) = Self::guarded_surface_point(surface, inlets, vents, &p.position[i])?;
            Some((i, xs, n))
        };
        let found: Vec<(usize, SVector<f64, D>, SVector<f64, D>)> = match self.config.execution {
            crate::config::Execution::Sequential => {
                (0..p.len()).filter_map(beyond_surface).collect()
            }
            crate::config::Execution::Parallel => {
                use rayon::prelude::*;
                (0..p.len())
                    .into_par_iter()
                    .filter_map(beyond_surface)
                    .collect()
            }
        };
        let beyond = found.len();
        let p = &mut self.particles;
        for (i, xs, n) in found {
            if guard {
                p.position[i] = xs + n * (1e-3 * p.smoothing_length[i]);
                let un = p.velocity[i].dot(&n);
                if un < 0.0 {
                    p.velocity[i] -= n * un;
                }
            }
        }
        if guard {
            self.wall_corrections += beyond;
            self.outside_walls = 0;
        } else {
            self.outside_walls = beyond;
        }
    }

    /// The guard's constraint on the velocities `u^(n+1/2)` of the step (in
    /// `scratch.new_velocity`, [`SphConfig::wall_guard_velocity`]): a fluid particle whose
    /// move `x + dt u` (eq 25 without the XSPH term) ends beyond `surface` (outside inlet
    /// regions and vents) gets `u -= (u . n) n` where `u . n < 0`, `n` the surface normal into
    /// the fluid at the nearest surface point of the end point; repeated (at most three times)
    /// while the new end point is still beyond, for corners. Its wall distance then stays that
    /// of the start of the step and its tangential move is kept; the continuity equation
    /// (eq 23), which runs after it, compresses it only for the move it makes.
    fn constrain_wall_velocity(&mut self, surface: &dyn WallSurface<D>, n_real: usize, dt: f64) {
        let (inlets, vents) = (&self.config.inlets, &self.config.vents);
        let p = &self.particles;
        let u_new = &self.scratch.new_velocity;
        let zero = SVector::<f64, D>::zeros();
        let found = self.guard_pass(n_real, |i| {
            let guarded = |x: &SVector<f64, D>| {
                Self::guarded_surface_point(surface, inlets, vents, x).map(|(_, n)| n)
            };
            Self::strip_wall_approach(guarded, &p.position[i], &zero, u_new[i], 1.0, dt)
                .map(|u| (i, u))
        });
        self.wall_velocity_corrections += found.len();
        let u_new = &mut self.scratch.new_velocity;
        for (i, u) in found {
            u_new[i] = u;
        }
    }

    /// The guard on the XSPH part of the move (`SphConfig::xsph_continuity` with
    /// `wall_guard`): a fluid particle whose full move `x + dt (u + eps xsph)` (eq 25-26) ends
    /// beyond the guarded surface loses the XSPH component into it (at most three times, for
    /// corners), so that eq 23's XSPH share counts the move it makes and the position guard
    /// has nothing left to undo. `u` is the velocity already guarded by
    /// [`Simulation::constrain_wall_velocity`].
    fn constrain_wall_xsph(&mut self, surface: &dyn WallSurface<D>, n_real: usize, dt: f64) {
        let (inlets, vents) = (&self.config.inlets, &self.config.vents);
        let eps = self.config.xsph_epsilon;
        let p = &self.particles;
        let (u_new, xsph) = (&self.scratch.new_velocity, &self.scratch.xsph);
        let found = self.guard_pass(n_real, |i| {
            let guarded = |x: &SVector<f64, D>| {
                Self::guarded_surface_point(surface, inlets, vents, x).map(|(_, n)| n)
            };
            Self::strip_wall_approach(guarded, &p.position[i], &u_new[i], xsph[i], eps, dt)
                .map(|m| (i, m))
        });
        self.wall_velocity_corrections += found.len();
        for (i, m) in found {
            self.scratch.xsph[i] = m;
        }
    }

    /// The fluid particles among the first `n_real` for which `constrained` returns a
    /// correction, in index order (parallel or sequential as the configuration says).
    fn guard_pass<F>(&self, n_real: usize, constrained: F) -> Vec<(usize, SVector<f64, D>)>
    where
        F: Fn(usize) -> Option<(usize, SVector<f64, D>)> + Sync + Send,
    {
        let kind = &self.particles.kind;
        let fluid = |i: usize| {
            if kind[i] != ParticleKind::Fluid {
                return None;
            }
            constrained(i)
        };
        match self.config.execution {
            crate::config::Execution::Sequential => (0..n_real).filter_map(fluid).collect(),
            crate::config::Execution::Parallel => {
                use rayon::prelude::*;
                (0..n_real).into_par_iter().filter_map(fluid).collect()
            }
        }
    }

    /// The wall guard's projection: `v` loses its component into the guarded surface while
    /// the move `x + dt (base + scale v)` ends beyond it (at most three times, for corners);
    /// `Some(v)` if it changed. `normal_beyond` gives the surface normal into the fluid at the
    /// nearest surface point of a point beyond the surface, `None` elsewhere.
    fn strip_wall_approach(
        normal_beyond: impl Fn(&SVector<f64, D>) -> Option<SVector<f64, D>>,
        x: &SVector<f64, D>,
        base: &SVector<f64, D>,
        mut v: SVector<f64, D>,
        scale: f64,
        dt: f64,
    ) -> Option<SVector<f64, D>> {
        let mut changed = false;
        for _ in 0..3 {
            let end = x + (base + v * scale) * dt;
            let Some(n) = normal_beyond(&end) else {
                break;
            };
            let vn = v.dot(&n);
            if vn >= 0.0 {
                break;
            }
            v -= n * vn;
            changed = true;
        }
        changed.then_some(v)
    }

    /// The XSPH share of eq 23 (`SphConfig::xsph_continuity`): eq 23 with the velocity
    /// `u + eps xsph` the particles move with (eq 25-26) is the plain sum over `u` (the
    /// continuity pass) plus `eps sum_b m_b (xsph_a - xsph_b) . grad_a W_ab`, added here to
    /// `eta^(n+1)` of every fluid particle (walls and inflow particles make no XSPH move;
    /// mirror ghosts the reflected move of their source), on the positions `r^n` of the pass:
    /// symmetric half-shell sums where the grid has slabs ([`Simulation::xsph_continuity_sums`]).
    fn xsph_continuity_pass<K: Kernel<D>>(
        &mut self,
        kernel: K,
        n_real: usize,
        dt: f64,
        uniform_ih: f64,
    ) {
        let exec = self.config.execution;
        let eps = self.config.xsph_epsilon;
        let p = &self.particles;
        let s = &mut self.scratch;
        let n_total = p.len();
        let mut moves = std::mem::take(&mut s.xsph_move);
        moves.clear();
        moves.resize(n_total, SVector::zeros());
        for (i, m) in moves.iter_mut().enumerate().take(n_real) {
            if p.kind[i] == ParticleKind::Fluid {
                *m = s.xsph[i] * eps;
            }
        }
        for (g, &(src, plane)) in s.ghost_source.iter().enumerate() {
            let src = src as usize;
            if p.kind[src] == ParticleKind::Fluid {
                let r = reflection(&self.config.mirror_planes[plane as usize].normal);
                moves[n_real + g] = r * moves[src];
            }
        }
        s.xsph_move = moves;
        let mut sums = std::mem::take(&mut self.scratch.xsph_drho);
        let symmetric = !self.scratch.gather_only;
        self.xsph_continuity_sums(kernel, uniform_ih, symmetric, &mut sums);
        let (kind, sums_ref) = (&self.particles.kind, &sums);
        fill_max(
            exec,
            &mut self.scratch.new_density[..n_real],
            0.0,
            |a, rho| {
                if kind[a] == ParticleKind::Fluid {
                    *rho += dt * sums_ref[a];
                }
                0.0
            },
        );
        self.scratch.xsph_drho = sums;
    }

    /// The sums `sum_b m_b (v_a - v_b) . grad_a W_ab` (kg m^-3 s^-1, eq 23's form) of the XSPH
    /// moves `v = eps xsph` (`Scratch::xsph_move`, m/s) of every fluid particle into `out`
    /// (particle order, ghosts included; other entries unspecified) on the grid's positions.
    /// `symmetric`: each fluid pair once, through the symmetric continuity sums
    /// ([`continuity_sums_symmetric`], its own phase 1, slab order; the masses of the
    /// grid-order records set by the continuity pass, their velocity slots take the moves), where
    /// the grid has slabs; otherwise (and without slabs) the gather form over the full shell.
    /// The two agree to round-off, not bitwise (another order of summation).
    #[allow(clippy::needless_range_loop)] // per-axis gathers
    fn xsph_continuity_sums<K: Kernel<D>>(
        &mut self,
        kernel: K,
        uniform_ih: f64,
        symmetric: bool,
        out: &mut Vec<f64>,
    ) {
        let exec = self.config.execution;
        let p = &self.particles;
        let grid = &self.grid;
        let s = &mut self.scratch;
        let n_total = p.len();
        out.resize(n_total, 0.0);
        let moves = &s.xsph_move;
        if symmetric && grid.fluid_slabs(&mut s.slabs) {
            // the records' velocity slots take the moves (their masses: the continuity pass's)
            fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
                for d in 0..D {
                    r[REC_U + d] = moves[i][d];
                }
            });
            let ctx = PairArrays {
                x: grid.sorted_positions(),
                h: grid.sorted_smoothing_lengths(),
                rec: &s.sorted_record,
                c: &[],
                record32: None,
            };
            let particle = |k: usize| continuity_particle(grid, p, moves, k);
            continuity_sums_symmetric::<D, K, false>(
                exec,
                Isa::detect(),
                grid,
                &ctx,
                &s.slabs,
                particle,
                kernel,
                uniform_ih,
                out,
                &mut [],
                None,
            );
            return;
        }
        fill_max(exec, out, 0.0, |a, sum_out| {
            if p.kind[a] != ParticleKind::Fluid {
                return 0.0;
            }
            let xa = p.position[a];
            let ha = p.smoothing_length[a];
            let va = moves[a];
            let mut sum = 0.0;
            grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
                let r_ab = grid.separation(&xa, &p.position[b]);
                let r2 = r_ab.norm_squared();
                let (_, ih) = pair_h(ha, p.smoothing_length[b], uniform_ih);
                if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                    return;
                }
                let f = kernel.gradient_factor_inv(r2.sqrt(), ih);
                sum += p.mass[b] * f * (va - moves[b]).dot(&r_ab);
            });
            *sum_out = sum;
            0.0
        });
    }

    /// Where the wall guard puts a fluid particle at `x` (m) back, and the unit normal into the
    /// fluid there: `None` for a point in the cavity, in a vent, or in an inflow region at or
    /// past its exit face (released resin, `0 <= s < 2 dp`); for a point behind an inlet's exit
    /// face (`s < 0` within the region) the exit face (`x - s n`, `n` the inflow direction):
    /// the inflow particles are a piston moving into the mould (paper 4.3) and resin cannot
    /// flow back through it; otherwise the nearest point of the wall surface. Without the
    /// exit face, resin pushed back into a gate (case 5.1 at c0 = 1 m/s, at the bottom gate's
    /// end: a lateral pressure drop toward the dead corner beside it) lay among the inflow
    /// particles, where the preform's drag and the guard do not hold it: it expanded to zero
    /// pressure, the inflow particles extrapolated that pressure and drew more resin back, and
    /// the run ended unstable with resin at 2 m/s 13 mm deep in the gate.
    fn guarded_surface_point(
        surface: &dyn WallSurface<D>,
        inlets: &[Inlet<D>],
        vents: &[crate::inlet::Vent<D>],
        x: &SVector<f64, D>,
    ) -> Option<(SVector<f64, D>, SVector<f64, D>)> {
        if vents.iter().any(|v| v.contains(x)) {
            return None;
        }
        if let Some(j) = Self::owner(inlets, x) {
            let (s, _) = inlets[j].exit_coordinate(x);
            if s >= 0.0 {
                return None;
            }
            let n = inlets[j].direction_at(x);
            return Some((x - n * s, n));
        }
        surface.nearest_surface_point(x)
    }

    /// Porosity of the medium at `x` (1 without a medium).
    fn porosity_at(&self, x: &SVector<f64, D>) -> f64 {
        self.config
            .porous
            .as_ref()
            .map_or(1.0, |m| m.properties(x).porosity)
    }

    /// The inlet an inflow particle at `x` belongs to.
    fn owner(inlets: &[Inlet<D>], x: &SVector<f64, D>) -> Option<usize> {
        inlets.iter().position(|inlet| {
            let (s, lateral) = inlet.exit_coordinate(x);
            lateral && s >= -inlet.depth() - inlet.spacing && s < 2.0 * inlet.spacing
        })
    }

    /// Fills every inlet region with its initial layers (at `-(k + 1/2) dp` behind the exit).
    fn fill_inlets(&mut self) {
        let inlets = self.config.inlets.clone();
        self.inlet_state.clear();
        for inlet in &inlets {
            let dp = inlet.spacing;
            let n = ((inlet.depth() / dp).round() as u64).max(1);
            for k in 0..n {
                self.spawn_layer(inlet, -(k as f64 + 0.5) * dp, k);
            }
            self.inlet_state.push(InletState {
                newest: -(n as f64 - 0.5) * dp,
                layers: n,
                speed: 0.0,
                spawn_spacing: dp,
            });
        }
    }

    /// Appends one layer of inflow particles at exit coordinate `s`.
    fn spawn_layer(&mut self, inlet: &Inlet<D>, s: f64, layer: u64) {
        let rho0 = self.config.eos.rho0;
        let vol = inlet.spacing.powi(D as i32);
        for x in inlet.layer(s, layer) {
            let phi = self.porosity_at(&x);
            let i = self.particles.push(
                ParticleKind::Inflow,
                x,
                SVector::zeros(),
                rho0 * phi,
                rho0 * phi * vol,
                inlet.smoothing_length,
            );
            self.particles.pressure[i] = self.config.eos.p0;
            self.particles.porosity[i] = phi;
        }
    }

    /// Sets the velocity of every inflow particle for this step (zero when its inlet is shut).
    fn set_inflow_velocities(&mut self) {
        if self.config.inlets.is_empty() {
            return;
        }
        let t = self.time;
        // Porosity carried by the resin about to leave each gate: its particles' mass per
        // lattice volume, m / (rho0 dp^D), over the layer within one spacing of the exit. A
        // flow-rate gate moves them at Q / (phi_c A), so that the resin volume crossing the exit
        // is Q exactly even where the exit lies in a 4.2 transition band (the porosity at the
        // exit point would give Q phi_c / phi_exit). Radial sources refresh their particles'
        // mass from the porosity at their position every step (below): they use phi at the exit.
        //
        // Compression of the resin leaving each inlet (gates and radial sources alike): the
        // mean `rho / rho0 = eta / (phi rho0)` of the same layer, whose densities are the ones
        // the wall pass extrapolated from the fluid at the last step; the layers then enter at
        // the matching spacing and speed (`Inlet::layer_spacing`, `Inlet::compressed_speed`).
        let rho0 = self.config.eos.rho0;
        let n_inlets = self.config.inlets.len();
        let mut carried = vec![(0.0f64, 0usize); n_inlets];
        let mut compressed = vec![(0.0f64, 0usize); n_inlets];
        {
            let p = &self.particles;
            let inlets = &self.config.inlets;
            for i in 0..p.len() {
                if p.kind[i] != ParticleKind::Inflow {
                    continue;
                }
                let x = &p.position[i];
                let Some(j) = Self::owner(inlets, x) else {
                    continue;
                };
                let (s, _) = inlets[j].exit_coordinate(x);
                if !(s >= -inlets[j].spacing && s < 0.0) {
                    continue;
                }
                compressed[j].0 += p.density[i] / (p.porosity[i] * rho0);
                compressed[j].1 += 1;
                if matches!(inlets[j].geometry, InletGeometry::Gate { .. }) {
                    carried[j].0 += p.mass[i] / (rho0 * inlets[j].spacing.powi(D as i32));
                    carried[j].1 += 1;
                }
            }
        }
        let speeds: Vec<(f64, f64)> = self
            .config
            .inlets
            .iter()
            .zip(carried.iter().zip(&compressed))
            .map(|(inlet, (&(sum, n), &(c_sum, c_n)))| {
                let compression = if c_n > 0 { c_sum / c_n as f64 } else { 1.0 };
                let spacing = inlet.layer_spacing(compression);
                if inlet.is_open(t) {
                    let phi = if n > 0 {
                        sum / n as f64
                    } else {
                        self.porosity_at(&inlet.exit_point())
                    };
                    (inlet.compressed_speed(phi, compression), spacing)
                } else {
                    (0.0, spacing)
                }
            })
            .collect();
        for (st, &(v, spacing)) in self.inlet_state.iter_mut().zip(&speeds) {
            st.speed = v;
            st.spawn_spacing = spacing;
        }
        let inlets = &self.config.inlets;
        let p = &mut self.particles;
        for i in 0..p.len() {
            if p.kind[i] != ParticleKind::Inflow {
                continue;
            }
            let x = p.position[i];
            let owner = Self::owner(inlets, &x);
            p.velocity[i] = match owner {
                Some(j) => inlets[j].direction_at(&x) * speeds[j].0,
                None => SVector::zeros(),
            };
            // radial shells: the particle volume grows with the shell area, (r / r0)^(D-1)
            // dp^D, so that the shells tile the annulus and leave r0 with volume dp^D.
            if let Some(j) = owner {
                if let InletGeometry::Radial { centre, radius, .. } = &inlets[j].geometry {
                    let r = (x - centre).norm();
                    let vol = inlets[j].spacing.powi(D as i32) * (r / radius).powi(D as i32 - 1);
                    p.mass[i] = rho0 * p.porosity[i] * vol;
                }
            }
        }
    }

    /// After a step: inflow particles past their exit become fluid, new layers enter at the
    /// back of every open inlet.
    fn advance_inlets(&mut self, dt: f64) {
        if self.config.inlets.is_empty() {
            return;
        }
        let inlets = self.config.inlets.clone();
        {
            let p = &mut self.particles;
            for i in 0..p.len() {
                if p.kind[i] != ParticleKind::Inflow {
                    continue;
                }
                let x = p.position[i];
                let crossed = match Self::owner(&inlets, &x) {
                    Some(j) => inlets[j].exit_coordinate(&x).0 >= 0.0,
                    None => true,
                };
                if crossed {
                    p.kind[i] = ParticleKind::Fluid;
                    self.counters.injected += 1;
                    self.counters.injected_mass += p.mass[i];
                }
            }
        }
        // A layer enters each time the newest has moved one layer spacing (the nominal
        // spacing compressed as the resin at the exit, `InletState::spawn_spacing`).
        for (j, inlet) in inlets.iter().enumerate() {
            let dp = inlet.spacing;
            let n = (inlet.depth() / dp).round().max(1.0);
            let start = -(n - 0.5) * dp;
            let gap = self.inlet_state[j].spawn_spacing;
            self.inlet_state[j].newest += self.inlet_state[j].speed * dt;
            while self.inlet_state[j].newest - gap >= start - 1e-9 * dp {
                let st = self.inlet_state[j];
                self.spawn_layer(inlet, st.newest - gap, st.layers);
                self.inlet_state[j].newest -= gap;
                self.inlet_state[j].layers += 1;
            }
        }
    }

    /// Removes the fluid particles inside a vent.
    fn apply_vents(&mut self) {
        if self.config.vents.is_empty() {
            return;
        }
        let p = &self.particles;
        let keep: Vec<bool> = (0..p.len())
            .map(|i| {
                p.kind[i] != ParticleKind::Fluid
                    || !self.config.vents.iter().any(|v| v.contains(&p.position[i]))
            })
            .collect();
        if keep.iter().all(|&k| k) {
            return;
        }
        for (i, &k) in keep.iter().enumerate() {
            if !k {
                self.counters.vented += 1;
                self.counters.vented_mass += p.mass[i];
            }
        }
        self.particles.retain(&keep);
    }

    fn unstable(&self, reason: String) -> SphError {
        SphError::Unstable {
            step: self.step,
            time: self.time,
            reason,
        }
    }

    /// Momentum equation (eq 24 with eq 18): for each fluid particle
    /// `a_a = sum_b m_b [ -(p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) I + tau_ab (1/rho_a^2 + 1/rho_b^2) ]
    ///        grad_a W_ab + g`,
    /// with `tau_ab` the eq 6 stress of the pair velocity gradient
    /// [`crate::terms::pair_velocity_gradient`] (the particles' eq 19 gradients, pair-corrected)
    /// and the pair viscosity `(mu_a + mu_b)/2`; for a strain-rate dependent law
    /// ([`crate::Viscosity::is_shear_dependent`]) the pair viscosity is the law at the pair's
    /// strain rate, `mu(E(L_ab))`, and a wall partner's gradient in `L_ab` is `L_a`; writes `u^(n+1/2) = u^(n-1/2) + dt a_a` into the scratch (walls:
    /// their prescribed velocity) and returns the largest |a_a|.
    fn momentum_pass<K: Kernel<D>, const VISCOUS: bool>(
        &mut self,
        kernel: K,
        n_real: usize,
        dt: f64,
        uniform_ih: f64,
    ) -> f64 {
        let p = &self.particles;
        let grid = &self.grid;
        let s = &mut self.scratch;
        let inv_rho2 = &s.inv_rho2;
        let (c, grad_u, visc, uv) = (
            &s.sound_speed,
            &s.velocity_gradient,
            &s.viscosity,
            &s.noslip_velocity,
        );
        let av = self.config.artificial_viscosity_at(self.time);
        let law = self.config.viscosity_at(self.time);
        let shear_dependent = law.is_shear_dependent();
        let use_av = !av.is_off();
        let f_ext = &self.external_force;
        let gravity = self.config.gravity;
        let mu_drag = self.config.drag_mu();
        let morris = match self.config.wall_velocity {
            WallVelocity::Morris { max_ratio } => Some(max_ratio),
            WallVelocity::Adami => None,
        };
        let (dist, normal) = (&s.wall_distance, &s.wall_normal);
        let laplacian = self.config.viscous_operator == ViscousOperator::MorrisLaplacian;
        let curvature = morris.is_some() && self.config.wall_curvature_correction;
        let wall_lap = &s.wall_laplacian;
        let corrected = self.config.kernel_gradient_correction;
        let pressure_corrected = self.config.pressure_gradient_correction;
        let kc = &s.kernel_correction;
        let dphi = &s.porosity_variation;
        fill_max(
            self.config.execution,
            &mut s.new_velocity[..n_real],
            0.0,
            |a, out| {
                if p.kind[a] != ParticleKind::Fluid {
                    *out = p.velocity[a];
                    return 0.0;
                }
                let xa = p.position[a];
                let ua = p.velocity[a];
                let ha = p.smoothing_length[a];
                let rho_a = p.density[a];
                let ca = c[a];
                let pa = p.pressure[a] / (rho_a * rho_a);
                let inv_rho_a2 = 1.0 / (rho_a * rho_a);
                let mut acc = SVector::<f64, D>::zeros();
                let mut acc_p = SVector::<f64, D>::zeros();
                grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
                    let r_ab = grid.separation(&xa, &p.position[b]);
                    let r2 = r_ab.norm_squared();
                    let (h, ih) = pair_h(ha, p.smoothing_length[b], uniform_ih);
                    if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                        return;
                    }
                    let grad = r_ab * kernel.gradient_factor_inv(r2.sqrt(), ih);
                    let rho_b = p.density[b];
                    let mb = p.mass[b];
                    let mut coef = pa + p.pressure[b] * inv_rho2[b];
                    if use_av {
                        let vr = (ua - p.velocity[b]).dot(&r_ab);
                        if vr < 0.0 {
                            coef += av.pi_ab(vr, r2, h, 0.5 * (ca + c[b]), 0.5 * (rho_a + rho_b));
                        }
                    }
                    acc_p -= grad * (mb * coef);
                    if VISCOUS {
                        let (ub, l_b) = match morris {
                            Some(max_ratio) if p.kind[b] != ParticleKind::Fluid => {
                                let mut ub = morris_wall_velocity(
                                    &uv[a],
                                    &p.velocity[b],
                                    &r_ab,
                                    &normal[b],
                                    dist[b],
                                    h,
                                    max_ratio,
                                );
                                if curvature {
                                    let d_a = (r_ab.dot(&normal[b]) - dist[b]).max(1e-3 * h);
                                    ub += wall_lap[a] * wall_curvature_coefficient(d_a, dist[b]);
                                }
                                (ub, &grad_u[b])
                            }
                            _ => (uv[b], &grad_u[b]),
                        };
                        if laplacian {
                            acc += morris_laplacian_pair(
                                mb,
                                visc[a],
                                visc[b],
                                rho_a,
                                rho_b,
                                &r_ab,
                                &grad,
                                r2,
                                h,
                                &(uv[a] - ub),
                            );
                        } else {
                            // strain-rate dependent law: a wall partner mirrors a's gradient
                            let l_b = if shear_dependent && p.kind[b] != ParticleKind::Fluid {
                                &grad_u[a]
                            } else {
                                l_b
                            };
                            let l_ab =
                                pair_velocity_gradient(&grad_u[a], l_b, &(uv[a] - ub), &r_ab, r2);
                            let mu_ab = if shear_dependent {
                                law.viscosity(strain_rate(&l_ab))
                            } else {
                                0.5 * (visc[a] + visc[b])
                            };
                            let tau = stress_with_viscosity(mu_ab, &l_ab);
                            let grad_c = if corrected {
                                kc[a].transpose() * grad
                            } else {
                                grad
                            };
                            acc += tau * grad_c * (mb * (inv_rho_a2 + inv_rho2[b]));
                        }
                    }
                });
                if pressure_corrected
                    && p.inverse_permeability_at(a)
                        .is_some_and(|k| k.iter().any(|&k| k != 0.0))
                {
                    let uniform = crate::porous::uniform_porosity_weight(dphi[a]);
                    acc += crate::porous::corrected_pressure_sum(&kc[a], &acc_p, uniform);
                } else {
                    acc += acc_p;
                }
                let impulse = f_ext.get(a).map(|f| f * (dt / p.mass[a]));
                let u_new = implicit_drag_kick(
                    &ua,
                    &(acc * p.porosity[a] + gravity),
                    impulse.as_ref(),
                    p.porosity[a],
                    p.inverse_permeability_at(a),
                    mu_drag,
                    rho_a,
                    dt,
                );
                *out = u_new;
                // net acceleration (drag included) for the body-force time-step limit
                ((u_new - ua) / dt).norm()
            },
        )
    }

    /// Momentum equation (eq 24 with eq 18) of an inviscid run, the vectorised form of
    /// [`Simulation::momentum_pass`] without the viscous stress: for each fluid particle
    /// `a_a = -sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) grad_a W_ab + g`, the pairs
    /// evaluated in chunks of [`LANES`] contiguous particles of the grid order (branch-free,
    /// one accumulator per lane: the sum order is fixed, so parallel and sequential runs agree
    /// bitwise). Writes `u^(n+1/2)` into the scratch and returns the largest |a_a| (m/s^2).
    fn momentum_pass_inviscid<K: Kernel<D>>(
        &mut self,
        kernel: K,
        n_real: usize,
        dt: f64,
        uniform_ih: f64,
    ) -> f64 {
        let exec = self.config.execution;
        let p = &self.particles;
        let grid = &self.grid;
        let s = &mut self.scratch;
        // the records' mass, density and p/rho^2, and the sound speeds (eq 15's c(rho), from
        // rho = eta / phi: walls and inflow hold the density of their extrapolated pressure
        // since the wall pass, no second inversion of eq 15); the velocities u^(n-1/2) were set
        // by the wall pass
        let eos = self.config.eos;
        let sound_speed = |i: usize| eos.sound_speed(p.density[i] / p.porosity[i]);
        fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
            r[REC_M] = p.mass[i];
            r[REC_RHO] = p.density[i];
            r[REC_P_RHO2] = p.pressure[i] * (1.0 / (p.density[i] * p.density[i]));
        });
        // the sound speeds in grid order in the new-density buffer (see `Scratch::new_density`)
        let sorted = grid.sorted();
        fill_max(exec, &mut s.new_density[..sorted.len()], 0.0, |k, c| {
            *c = sound_speed(sorted[k] as usize);
            0.0
        });
        let ctx = PairArrays {
            x: grid.sorted_positions(),
            h: grid.sorted_smoothing_lengths(),
            rec: &s.sorted_record,
            c: &s.new_density,
            record32: None,
        };
        let av = self.config.artificial_viscosity_at(self.time);
        let use_av = !av.is_off();
        let f_ext = &self.external_force;
        let gravity = self.config.gravity;
        let mu_drag = self.config.drag_mu();
        let isa = Isa::detect();
        if !s.gather_only && grid.fluid_slabs(&mut s.slabs) {
            // symmetric sums: each fluid pair once, the sums of every particle (ghosts too)
            // accumulated in the new-velocity buffer, then the kick of eq 24 in place
            let (x, h, rec, c) = (ctx.x, ctx.h, ctx.rec, ctx.c);
            let particle = |k: usize| {
                let r = &rec[k].0;
                PairParticle {
                    x: SVector::from_fn(|d, _| x[d][k]),
                    u: SVector::from_fn(|d, _| r[REC_U + d]),
                    h: h[k],
                    m: r[REC_M],
                    rho: r[REC_RHO],
                    p_rho2: r[REC_P_RHO2],
                    c: c[k],
                }
            };
            let recorded = pressure_sums_symmetric(
                exec,
                isa,
                grid,
                &ctx,
                &s.slabs,
                particle,
                kernel,
                &av,
                use_av,
                uniform_ih,
                &mut s.new_velocity,
                &mut s.phase1,
                BLOCKED_RECORDS,
            );
            s.phase1_valid = recorded && !s.unshared_phase1;
            return fill_max(exec, &mut s.new_velocity[..n_real], 0.0, |a, out| {
                if p.kind[a] != ParticleKind::Fluid {
                    *out = p.velocity[a];
                    return 0.0;
                }
                let ua = p.velocity[a];
                let impulse = f_ext.get(a).map(|f| f * (dt / p.mass[a]));
                let u_new = implicit_drag_kick(
                    &ua,
                    &(*out * p.porosity[a] + gravity),
                    impulse.as_ref(),
                    p.porosity[a],
                    p.inverse_permeability_at(a),
                    mu_drag,
                    p.density[a],
                    dt,
                );
                *out = u_new;
                ((u_new - ua) / dt).norm()
            });
        }
        fill_max(
            self.config.execution,
            &mut s.new_velocity[..n_real],
            0.0,
            |a, out| {
                if p.kind[a] != ParticleKind::Fluid {
                    *out = p.velocity[a];
                    return 0.0;
                }
                let ua = p.velocity[a];
                let rho_a = p.density[a];
                let pa = PairParticle {
                    x: p.position[a],
                    u: ua,
                    h: p.smoothing_length[a],
                    m: p.mass[a],
                    rho: rho_a,
                    p_rho2: p.pressure[a] / (rho_a * rho_a),
                    c: sound_speed(a),
                };
                let acc = pressure_sum_isa(isa, grid, &ctx, &pa, kernel, &av, use_av, uniform_ih);
                let impulse = f_ext.get(a).map(|f| f * (dt / p.mass[a]));
                let u_new = implicit_drag_kick(
                    &ua,
                    &(acc * p.porosity[a] + gravity),
                    impulse.as_ref(),
                    p.porosity[a],
                    p.inverse_permeability_at(a),
                    mu_drag,
                    rho_a,
                    dt,
                );
                *out = u_new;
                ((u_new - ua) / dt).norm()
            },
        )
    }

    /// Continuity (eq 23) with `u^(n+1/2)` on `r^n` and the XSPH correction (eq 26, fluid
    /// neighbours; stored for the position update, eq 25, after the checks); walls keep their
    /// density. The pairs are evaluated in chunks of [`LANES`] contiguous particles of the grid
    /// order (see [`Simulation::momentum_pass_inviscid`]). The grid-order velocities are those
    /// that pass 7b set in the records; `gathered`: the momentum pass has set the records'
    /// masses and densities (inviscid runs).
    #[allow(clippy::needless_range_loop)] // per-axis / per-lane index loops
    fn continuity_pass_fast<K: Kernel<D>, const XSPH: bool>(
        &mut self,
        kernel: K,
        n_real: usize,
        dt: f64,
        uniform_ih: f64,
        gathered: bool,
    ) {
        let exec = self.config.execution;
        let p = &self.particles;
        let grid = &self.grid;
        let s = &mut self.scratch;
        if !gathered {
            fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
                r[REC_M] = p.mass[i];
                if XSPH {
                    r[REC_RHO] = p.density[i];
                }
            });
        }
        let v = &s.new_velocity;
        let ctx = PairArrays {
            x: grid.sorted_positions(),
            h: grid.sorted_smoothing_lengths(),
            rec: &s.sorted_record,
            c: &[],
            record32: None,
        };
        let isa = Isa::detect();
        let continuity_correction = self.config.continuity_correction;
        let window = self.config.continuity_correction_window;
        if !continuity_correction && !s.gather_only && grid.fluid_slabs(&mut s.slabs) {
            // symmetric sums (see `momentum_pass_inviscid`), accumulated in the new-density
            // and XSPH buffers, then eq 23's update in place
            let particle = |k: usize| continuity_particle(grid, p, v, k);
            // the momentum pass's phase 1 (same positions, same slabs) when it was symmetric
            let masks = s.phase1_valid.then_some(&s.phase1);
            continuity_sums_symmetric::<D, K, XSPH>(
                exec,
                isa,
                grid,
                &ctx,
                &s.slabs,
                particle,
                kernel,
                uniform_ih,
                &mut s.new_density,
                &mut s.xsph,
                masks,
            );
            s.phase1_valid = false;
            fill_max(exec, &mut s.new_density[..n_real], 0.0, |a, rho_out| {
                *rho_out = if p.kind[a] == ParticleKind::Fluid {
                    p.density[a] + dt * *rho_out
                } else {
                    p.density[a]
                };
                0.0
            });
            return;
        }
        let body = |a: usize| -> (f64, SVector<f64, D>) {
            if p.kind[a] != ParticleKind::Fluid {
                return (p.density[a], SVector::zeros());
            }
            if continuity_correction {
                let (drho, xsph) = crate::porous::corrected_continuity_sum::<D, K, XSPH>(
                    p, grid, v, a, kernel, uniform_ih, window,
                );
                return (p.density[a] + dt * drho, xsph);
            }
            let pa = PairParticle {
                x: p.position[a],
                u: v[a],
                h: p.smoothing_length[a],
                m: p.mass[a],
                rho: p.density[a],
                p_rho2: 0.0,
                c: 0.0,
            };
            let (drho, xsph) =
                continuity_sum_isa::<D, K, XSPH>(isa, grid, &ctx, &pa, kernel, uniform_ih);
            (pa.rho + dt * drho, xsph)
        };
        let new_density = &mut s.new_density[..n_real];
        if XSPH {
            fill2_max(
                self.config.execution,
                new_density,
                &mut s.xsph[..n_real],
                0.0,
                |a, rho_out, x_out| {
                    (*rho_out, *x_out) = body(a);
                    0.0
                },
            );
        } else {
            fill_max(self.config.execution, new_density, 0.0, |a, rho_out| {
                *rho_out = body(a).0;
                0.0
            });
        }
    }

    /// Position `r^(n+1)` of particle `i` (m, eq 25): fluid `r^n + (u^(n+1/2) + eps xsph) dt`
    /// (XSPH, eq 26, when `eps > 0`), walls and inflow `r^n + u dt` with their prescribed
    /// velocity.
    #[inline]
    fn new_position(
        p: &Particles<D>,
        s: &Scratch<D>,
        i: usize,
        eps: f64,
        dt: f64,
    ) -> SVector<f64, D> {
        Self::position_update(
            &p.position[i],
            p.kind[i],
            &p.velocity[i],
            &s.new_velocity[i],
            s.xsph.get(i),
            eps,
            dt,
        )
    }

    /// Eq 25 for one particle at `x` (m) of kind `kind`: see [`Simulation::new_position`]
    /// (`u` the prescribed velocity, `u_new` `u^(n+1/2)`, `xsph` the XSPH sum, m/s).
    #[inline(always)]
    fn position_update(
        x: &SVector<f64, D>,
        kind: ParticleKind,
        u: &SVector<f64, D>,
        u_new: &SVector<f64, D>,
        xsph: Option<&SVector<f64, D>>,
        eps: f64,
        dt: f64,
    ) -> SVector<f64, D> {
        if kind != ParticleKind::Fluid {
            x + u * dt
        } else if let (true, Some(xs)) = (eps > 0.0, xsph) {
            x + (u_new + xs * eps) * dt
        } else {
            x + u_new * dt
        }
    }
}

/// Slots of a [`PairRecord`].
const REC_SLOTS: usize = 6;
/// [`PairRecord`] slots `REC_U..REC_U + D`: velocity (m/s; the momentum pass and the wall
/// pass read `u^(n-1/2)`, pass 7b and the continuity pass `u^(n+1/2)`, the XSPH share of eq
/// 23 the XSPH moves).
const REC_U: usize = 0;
/// [`PairRecord`] slot: mass (kg).
const REC_M: usize = 3;
/// [`PairRecord`] slot: `p / rho^2` (Pa m^6 kg^-2); in the wall pass the pressure (Pa).
const REC_P_RHO2: usize = 4;
/// [`PairRecord`] slot: apparent density eta (kg/m^3); in the wall pass rho = eta / phi.
const REC_RHO: usize = 5;

/// The fields of one particle that phase 2 of the pair loops reads, in grid (sorted) order:
/// `[u_x u_y u_z m | p/rho^2 rho]` (see [`REC_U`] and the other slots; 2D leaves `u_z`), 48
/// bytes aligned to 16, so that the AVX2 phase 2 loads a partner with one 256-bit and one
/// 128-bit load and transposes four partners in registers ([`record_quad`],
/// [`record_pair`]) instead of assembling each field lane by lane. The positions stay in the
/// grid's own arrays, which phase 1 reads contiguously.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(16))]
struct PairRecord([f64; REC_SLOTS]);

/// The sorted (grid-order) fields read by the vectorised pair loops: the grid's positions and
/// smoothing lengths, one [`PairRecord`] per particle, and the sound speeds (m/s; momentum
/// pass only).
struct PairArrays<'a> {
    x: &'a [Vec<f64>; 3],
    h: &'a [f64],
    rec: &'a [PairRecord],
    c: &'a [f64],
    /// `Some(origin)`: `rec` holds the mixed-precision layout [`PairRecord32`], its positions
    /// relative to `origin` (m), read by [`pressure_eval_half_mixed_avx2`]. `None` in every
    /// run: the mixed phase 2 was measured (test `mixed_momentum_pass`, session 14) and not
    /// built into the step (1.08-1.21x on the momentum pass).
    record32: Option<[f64; 3]>,
}

/// The particle `a` of a pair loop.
struct PairParticle<const D: usize> {
    x: SVector<f64, D>,
    u: SVector<f64, D>,
    h: f64,
    /// Mass (kg; read by the symmetric sums only).
    m: f64,
    rho: f64,
    p_rho2: f64,
    c: f64,
}

/// The particle at sorted index `k` for the continuity-form symmetric sums (eq 23, and the XSPH
/// share of pass 8a): its sorted position, the velocity `u` (m/s, particle order) that the sum
/// differences, and its h, mass and density.
fn continuity_particle<const D: usize>(
    grid: &NeighbourGrid<D>,
    p: &Particles<D>,
    u: &[SVector<f64, D>],
    k: usize,
) -> PairParticle<D> {
    let a = grid.sorted()[k] as usize;
    let sorted_x = grid.sorted_positions();
    PairParticle {
        x: SVector::from_fn(|d, _| sorted_x[d][k]),
        u: u[a],
        h: p.smoothing_length[a],
        m: p.mass[a],
        rho: p.density[a],
        p_rho2: 0.0,
        c: 0.0,
    }
}

/// `LANES` zeros then `LANES` infinities: the slice `LANES - m..2 LANES - m` masks the lanes
/// from `m` on.
const TAIL_MASK: [f64; 2 * LANES] = {
    let mut t = [0.0; 2 * LANES];
    let mut j = LANES;
    while j < 2 * LANES {
        t[j] = f64::INFINITY;
        j += 1;
    }
    t
};

/// [`chunk_separation`] from `xd = r_a - shift` (m).
#[inline(always)]
fn chunk_separation_from<const D: usize>(
    x: &[Vec<f64>; 3],
    xd: &[f64; 3],
    k: usize,
    end: usize,
) -> ([[f64; LANES]; 3], [f64; LANES]) {
    let mut r = [[0.0f64; LANES]; 3];
    let mut r2 = [0.0f64; LANES];
    for d in 0..D {
        let xs = &x[d][k..k + LANES];
        for j in 0..LANES {
            r[d][j] = xd[d] - xs[j];
            r2[j] += r[d][j] * r[d][j];
        }
    }
    let m = (end - k).min(LANES);
    let tail = &TAIL_MASK[LANES - m..2 * LANES - m];
    for j in 0..LANES {
        r2[j] += tail[j];
    }
    (r, r2)
}

/// Separations `r_ab = r_a - (r_b + shift)` (m) of the chunk `k..k + LANES` and their squares;
/// lanes at or past `end` get an infinite square (outside every support). (Test builds only:
/// the f32 precision measurement; the wall sums are two-phase since session 8.)
#[cfg(test)]
#[inline(always)]
fn chunk_separation<const D: usize>(
    x: &[Vec<f64>; 3],
    xa: &SVector<f64, D>,
    shift: &[f64; 3],
    k: usize,
    end: usize,
) -> ([[f64; LANES]; 3], [f64; LANES]) {
    let mut r = [[0.0f64; LANES]; 3];
    let mut r2 = [0.0f64; LANES];
    for d in 0..D {
        let xs = &x[d][k..k + LANES];
        let xd = xa[d] - shift[d];
        for j in 0..LANES {
            r[d][j] = xd - xs[j];
            r2[j] += r[d][j] * r[d][j];
        }
    }
    // branch-free tail mask: + 0 for the lanes before `end`, + infinity after
    let m = (end - k).min(LANES);
    let tail = &TAIL_MASK[LANES - m..2 * LANES - m];
    for j in 0..LANES {
        r2[j] += tail[j];
    }
    (r, r2)
}

/// Mean smoothing lengths `h_ab` (m) and their inverses of the chunk (`uniform_ih` > 0: all
/// particles have `h = 1/uniform_ih`).
#[inline(always)]
fn chunk_h(ha: f64, hs: &[f64], uniform_ih: f64) -> ([f64; LANES], [f64; LANES]) {
    let mut h = [0.0f64; LANES];
    let mut ih = [0.0f64; LANES];
    if uniform_ih > 0.0 {
        h = [1.0 / uniform_ih; LANES];
        ih = [uniform_ih; LANES];
    } else {
        for j in 0..LANES {
            h[j] = 0.5 * (ha + hs[j]);
            ih[j] = 1.0 / h[j];
        }
    }
    (h, ih)
}

/// Lanes of a chunk inside the pair support, `|r_ab| < 2 h_ab`, self excluded.
#[inline(always)]
fn chunk_inside(r2: &[f64; LANES], ih: &[f64; LANES]) -> [bool; LANES] {
    chunk_inside_from(r2, ih, 0.0)
}

/// Lanes of a chunk inside the pair support with `r2 > floor` (m^2; see
/// [`compact_range_from`]).
#[inline(always)]
fn chunk_inside_from(r2: &[f64; LANES], ih: &[f64; LANES], floor: f64) -> [bool; LANES] {
    let mut inside = [false; LANES];
    for j in 0..LANES {
        inside[j] = (r2[j] * ih[j] * ih[j] < SUPPORT2) & (r2[j] > floor);
    }
    inside
}

/// Instruction set of the vectorised pair loops, detected once per pass (the same source is
/// compiled for each; no FMA contraction, so every variant gives bitwise the same sums).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    /// Whatever the build target allows.
    Portable,
    /// AVX2 (4 f64 lanes).
    Avx2,
    /// AVX-512F and POPCNT (8 f64 lanes, compress instructions for the neighbour compaction).
    Avx512,
}

impl Isa {
    /// The instruction set of the pair loops (chosen once): AVX2 where the CPU has it, also
    /// on CPUs with AVX-512: the AVX2 path has the cell-blocked phase 1 and the hand-written
    /// phase 2, and on the one AVX-512 CPU measured (AMD EPYC, Zen 4, session 15) its
    /// momentum and continuity passes took 0.75-0.80 of the AVX-512 path's time. The
    /// environment variable `RESINFLOW_SIMD` (`portable`, `avx2`, `avx512`) asks for another
    /// one; one the CPU lacks, or an unknown name, keeps the default (with a warning).
    #[inline]
    pub(crate) fn detect() -> Self {
        static CHOSEN: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let default = if Isa::Avx2.supported() {
                Isa::Avx2
            } else {
                Isa::Portable
            };
            let asked = match std::env::var("RESINFLOW_SIMD") {
                Err(_) => return default,
                Ok(v) => v,
            };
            let isa = match asked.as_str() {
                "portable" => Some(Isa::Portable),
                "avx2" => Some(Isa::Avx2),
                "avx512" => Some(Isa::Avx512),
                _ => None,
            };
            match isa {
                Some(i) if i.supported() => i,
                _ => {
                    eprintln!(
                        "warning: RESINFLOW_SIMD={asked:?}: expected one of portable, avx2, avx512 that this CPU supports; using {default:?}"
                    );
                    default
                }
            }
        })
    }

    /// Whether the blocked phase 1 of the AVX2 loops tests its words with AVX-512F
    /// ([`block_word_avx512`]): where the CPU has it, unless `RESINFLOW_SIMD=avx2` asks for AVX2
    /// throughout (read once).
    #[inline]
    pub(crate) fn wide_words() -> bool {
        static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *WIDE.get_or_init(|| {
            Isa::Avx512.supported() && std::env::var("RESINFLOW_SIMD").map_or(true, |v| v != "avx2")
        })
    }

    /// Whether the running CPU supports this instruction set.
    pub(crate) fn supported(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("popcnt")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// Capacity of the compact neighbour list of the two-phase pair loops (entries; flushed when
/// full).
const COMPACT: usize = 512;

/// The compact neighbour list of one particle's walk: sorted indices of the candidates inside
/// the support (phase 1), evaluated [`LANES`] at a time by the full interaction (phase 2).
/// Entries past `n` hold earlier valid indices (or 0): every entry can be read.
struct CompactList {
    idx: [u32; COMPACT + LANES],
    n: usize,
}

impl CompactList {
    #[inline(always)]
    fn new() -> Self {
        Self {
            idx: [0; COMPACT + LANES],
            n: 0,
        }
    }

    /// Whether a chunk of [`LANES`] more entries may not fit.
    #[inline(always)]
    fn full(&self) -> bool {
        self.n + LANES > COMPACT
    }

    /// Appends `k + j` for the lanes `j` with `inside[j]`, in lane order.
    #[inline(always)]
    fn append<const SIMD: u8>(&mut self, k: usize, inside: &[bool; LANES]) {
        #[cfg(target_arch = "x86_64")]
        if SIMD == SIMD_AVX512 && LANES == 16 {
            let mut bits = 0u32;
            for (j, &x) in inside.iter().enumerate() {
                bits |= (x as u32) << j;
            }
            // SAFETY: SIMD_AVX512 is only set by the AVX-512 instantiations, run after
            // detection; `n + LANES <= COMPACT + LANES` (the caller flushes when full).
            unsafe { compress_indices(&mut self.idx, self.n, k as u32, bits as u16) };
            self.n += bits.count_ones() as usize;
            return;
        }
        let mut n = self.n;
        for (j, &x) in inside.iter().enumerate() {
            self.idx[n] = (k + j) as u32;
            n += x as usize;
        }
        self.n = n;
    }

    /// Appends `k + j` for the set bits `j` of `mask` (a 16-chunk's support mask), in order:
    /// the entries [`CompactList::append`] gives for the same lanes. Entries past `n` may be
    /// overwritten with indices of the chunk (readable, as the contract of the list asks).
    #[inline(always)]
    fn append_mask<const SIMD: u8>(&mut self, k: usize, mask: u16) {
        debug_assert!(!self.full());
        #[cfg(target_arch = "x86_64")]
        if SIMD == SIMD_AVX512 && LANES == 16 {
            // SAFETY: SIMD_AVX512 is only set by the AVX-512 instantiations, run after
            // detection; the list is not full (n + 16 <= COMPACT + LANES).
            unsafe { compress_indices(&mut self.idx, self.n, k as u32, mask) };
            self.n += mask.count_ones() as usize;
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if LANES == 16 {
            // SSE2 (x86-64 baseline): each quad left-packed through PACK4, one 128-bit store
            use std::arch::x86_64::*;
            let mut m = mask as usize;
            let mut o = k;
            // the length in a register (see `compact_chunk_avx2`)
            let mut n = self.n;
            let out = self.idx.as_mut_ptr();
            while m != 0 {
                let bits = m & 15;
                // SAFETY: PACK4 rows are 4 u32; the list is not full: n + 16 <= COMPACT +
                // LANES, and at most 16 entries are appended.
                unsafe {
                    let pos = _mm_loadu_si128(PACK4[bits].as_ptr() as *const __m128i);
                    let idx = _mm_add_epi32(pos, _mm_set1_epi32(o as i32));
                    _mm_storeu_si128(out.add(n) as *mut __m128i, idx);
                }
                n += PACK4_COUNT[bits] as usize;
                m >>= 4;
                o += 4;
            }
            self.n = n;
            return;
        }
        let mut m = mask;
        while m != 0 {
            self.idx[self.n] = (k + m.trailing_zeros() as usize) as u32;
            self.n += 1;
            m &= m - 1;
        }
    }
}

/// Instruction-set levels of the vectorised pair loops (the `SIMD` const parameter): what the
/// build target allows, AVX2, AVX-512F (see [`Isa`]).
const SIMD_PORTABLE: u8 = 0;
/// See [`SIMD_PORTABLE`].
const SIMD_AVX2: u8 = 1;
/// See [`SIMD_PORTABLE`].
const SIMD_AVX512: u8 = 2;

/// For each 4-bit mask, the positions of its set bits in order (the rest 0): the
/// left-packing table of the AVX2 neighbour compaction ([`compact_chunk_avx2`]).
const PACK4: [[u32; 4]; 16] = pack_table::<4, 16>();

/// For each `W`-bit mask `m < N = 2^W`, the positions of its set bits in order (the rest 0):
/// the left-packing tables [`PACK4`] and [`PACK8`].
const fn pack_table<const W: usize, const N: usize>() -> [[u32; W]; N] {
    let mut t = [[0u32; W]; N];
    let mut m = 0;
    while m < N {
        let (mut n, mut j) = (0, 0);
        while j < W {
            if m & (1 << j) != 0 {
                t[m][n] = j as u32;
                n += 1;
            }
            j += 1;
        }
        m += 1;
    }
    t
}

/// Stores `k + j` for the set bits `j` of `mask`, in order, at `idx[n..]` (16 entries written).
///
/// # Safety
/// The CPU must support AVX-512F; `n + 16 <= idx.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt")]
#[inline]
unsafe fn compress_indices(idx: &mut [u32; COMPACT + LANES], n: usize, k: u32, mask: u16) {
    use std::arch::x86_64::*;
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let v = _mm512_add_epi32(iota, _mm512_set1_epi32(k as i32));
    let c = _mm512_maskz_compress_epi32(mask, v);
    debug_assert!(n + 16 <= idx.len());
    // SAFETY: n + 16 <= idx.len() (see above).
    unsafe { _mm512_storeu_si512(idx.as_mut_ptr().add(n) as *mut _, c) };
}

/// `src[idx[j]]` for the lanes of a chunk of the compact list.
///
/// # Safety
/// Every `idx[j]` must be `< src.len()`.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // per-lane index loops
unsafe fn gather_lanes(src: &[f64], idx: &[u32]) -> [f64; LANES] {
    let mut out = [0.0f64; LANES];
    for j in 0..LANES {
        // SAFETY: the caller guarantees idx[j] < src.len().
        out[j] = unsafe { *src.get_unchecked(*idx.get_unchecked(j) as usize) };
    }
    out
}

/// Slot `slot` of the records `rec[idx[j]]` for the lanes of a chunk of the compact list.
///
/// # Safety
/// Every `idx[j]` must be `< rec.len()`; `slot < REC_SLOTS`.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // per-lane index loops
unsafe fn gather_rec(rec: &[PairRecord], idx: &[u32], slot: usize) -> [f64; LANES] {
    let mut out = [0.0f64; LANES];
    for j in 0..LANES {
        // SAFETY: the caller guarantees idx[j] < rec.len() and slot < REC_SLOTS.
        out[j] = unsafe {
            *rec.get_unchecked(*idx.get_unchecked(j) as usize)
                .0
                .get_unchecked(slot)
        };
    }
    out
}

/// Number of set bits of each 4-bit mask (see [`PACK4`]).
const PACK4_COUNT: [u8; 16] = [0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4];

/// Phase 1 of a two-phase walk: the sorted indices of the candidates of the range `s..e`
/// (separations from `xd = r_a - shift`, computed once per periodic image by the caller)
/// inside the support of `a` (`|r_ab| < 2 h_ab`, self excluded; the same test as
/// [`chunk_inside`]) appended to `list`, flushed through `flush` whenever it fills.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn compact_range<const D: usize, const SIMD: u8>(
    f: &PairArrays<'_>,
    xd: &[f64; 3],
    ha: f64,
    s: usize,
    e: usize,
    uniform_ih: f64,
    list: &mut CompactList,
    flush: impl FnMut(&mut CompactList),
) {
    compact_range_from::<D, SIMD>(f, xd, ha, s, e, uniform_ih, 0.0, list, flush, |_| {})
}

/// [`compact_range`] that also hands the support mask of every 16-chunk, in order, to
/// `record` (bit `j`: candidate `k + j` inside; see [`Phase1Masks`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn compact_range_recorded<const D: usize, const SIMD: u8>(
    f: &PairArrays<'_>,
    xd: &[f64; 3],
    ha: f64,
    s: usize,
    e: usize,
    uniform_ih: f64,
    list: &mut CompactList,
    flush: impl FnMut(&mut CompactList),
    record: impl FnMut(u16),
) {
    compact_range_from::<D, SIMD>(f, xd, ha, s, e, uniform_ih, 0.0, list, flush, record)
}

/// The compact list of the range `s..e` rebuilt from the masks that
/// [`compact_range_recorded`] gave for it (read from `masks[*cursor..]`, `cursor` advanced):
/// the same entries, appended chunk by chunk with the same flush points.
#[inline(always)]
fn replay_range<const SIMD: u8>(
    masks: &[u16],
    cursor: &mut usize,
    s: usize,
    e: usize,
    list: &mut CompactList,
    mut flush: impl FnMut(&mut CompactList),
) {
    let mut k = s;
    while k < e {
        if list.full() {
            flush(list);
        }
        let m = masks[*cursor];
        *cursor += 1;
        list.append_mask::<SIMD>(k, m);
        k += LANES;
    }
}

/// [`compact_range`] with the lower bound `floor` of the squared separations kept (m^2):
/// `r2 > floor` and inside the support; 0 excludes self (the pair sums), a negative floor
/// keeps coincident particles (the wall sums).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn compact_range_from<const D: usize, const SIMD: u8>(
    f: &PairArrays<'_>,
    xd: &[f64; 3],
    ha: f64,
    s: usize,
    e: usize,
    uniform_ih: f64,
    floor: f64,
    list: &mut CompactList,
    mut flush: impl FnMut(&mut CompactList),
    mut record: impl FnMut(u16),
) {
    #[cfg(target_arch = "x86_64")]
    if SIMD != SIMD_PORTABLE && LANES == 16 && D == 3 && uniform_ih > 0.0 {
        let mut k = s;
        while k < e {
            if list.full() {
                flush(list);
            }
            // SAFETY: SIMD is set to AVX2 / AVX-512 only by the instantiations of that
            // instruction set (detected CPU); the sorted arrays are padded by LANES past every
            // range end; list has room.
            let mask = unsafe {
                if SIMD == SIMD_AVX512 {
                    compact_chunk_avx512(f.x, xd, uniform_ih, floor, k, e, list)
                } else {
                    compact_chunk_avx2(f.x, xd, uniform_ih, floor, k, e, list)
                }
            };
            record(mask as u16);
            k += LANES;
        }
        return;
    }
    let mut k = s;
    while k < e {
        let (_, r2) = chunk_separation_from::<D>(f.x, xd, k, e);
        let (_, ih) = chunk_h(ha, &f.h[k..k + LANES], uniform_ih);
        let inside = chunk_inside_from(&r2, &ih, floor);
        if list.full() {
            flush(list);
        }
        list.append::<SIMD>(k, &inside);
        let mut mask = 0u16;
        for (j, &x) in inside.iter().enumerate() {
            mask |= (x as u16) << j;
        }
        record(mask);
        k += LANES;
    }
}

/// Phase 1 of [`compact_range`] for one chunk `k..min(k + 16, e)` in AVX2 (3D, uniform
/// smoothing length): the separations, squares and support test of [`compact_chunk_avx512`]
/// four lanes at a time, only for the quads that hold candidates (a range of 22 candidates
/// costs 24 lanes, not 32), the inside lanes left-packed into `list` through [`PACK4`]. The
/// list gets the same entries as from the 16-lane chunks of the other instruction sets.
///
/// Compiled for AVX2 alone (no POPCNT: the counts come from [`PACK4_COUNT`]), so that it is
/// inlined into the AVX2 pair loops.
///
/// # Safety
/// The CPU must support AVX2; `x[d]` must be readable at `k..k + 16`; `list` not full.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn compact_chunk_avx2(
    x: &[Vec<f64>; 3],
    xd: &[f64; 3],
    ih: f64,
    floor: f64,
    k: usize,
    e: usize,
    list: &mut CompactList,
) -> u32 {
    use std::arch::x86_64::*;
    debug_assert!(k + 16 <= x[0].len() && k + 16 <= x[1].len() && k + 16 <= x[2].len());
    let vih = _mm256_set1_pd(ih);
    let s2 = _mm256_set1_pd(SUPPORT2);
    let zero = _mm256_set1_pd(floor);
    let (c0, c1, c2) = (
        _mm256_set1_pd(xd[0]),
        _mm256_set1_pd(xd[1]),
        _mm256_set1_pd(xd[2]),
    );
    let end = e.min(k + 16);
    let mut o = k;
    let mut mask = 0u32;
    // the list length in a register across the quads: `list.n` written back once (through
    // memory, each quad's store into `list.idx` chained its length through a store and a
    // reload: the stores may alias `list.n` as far as the compiler knows)
    let mut n = list.n;
    let out = list.idx.as_mut_ptr();
    while o < end {
        // SAFETY: o + 4 <= k + 16 <= x[d].len() (see the contract).
        let (x0, x1, x2) = unsafe {
            (
                _mm256_loadu_pd(x[0].as_ptr().add(o)),
                _mm256_loadu_pd(x[1].as_ptr().add(o)),
                _mm256_loadu_pd(x[2].as_ptr().add(o)),
            )
        };
        let r0 = _mm256_sub_pd(c0, x0);
        let r1 = _mm256_sub_pd(c1, x1);
        let r2v = _mm256_sub_pd(c2, x2);
        // ((r0^2 + r1^2) + r2^2), as the scalar sum (0 + r0^2 = r0^2 exactly)
        let qv = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(r0, r0), _mm256_mul_pd(r1, r1)),
            _mm256_mul_pd(r2v, r2v),
        );
        let t = _mm256_mul_pd(_mm256_mul_pd(qv, vih), vih);
        let m = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(t, s2),
            _mm256_cmp_pd::<_CMP_GT_OQ>(qv, zero),
        );
        let valid = end - o;
        let tail = if valid >= 4 { 15 } else { (1u32 << valid) - 1 };
        let bits = (_mm256_movemask_pd(m) as u32 & tail) as usize;
        // SAFETY: PACK4 rows are 4 u32; list not full: n + 4 <= COMPACT + LANES.
        unsafe {
            let pos = _mm_loadu_si128(PACK4[bits].as_ptr() as *const __m128i);
            let idx = _mm_add_epi32(pos, _mm_set1_epi32(o as i32));
            _mm_storeu_si128(out.add(n) as *mut __m128i, idx);
        }
        n += PACK4_COUNT[bits] as usize;
        mask |= (bits as u32) << (o - k);
        o += 4;
    }
    list.n = n;
    mask
}

/// Phase 1 of [`compact_range`] for one chunk `k..k + 16` in AVX-512 (3D, uniform smoothing
/// length): the same separations, squares and support test as [`chunk_separation`] and
/// [`chunk_inside`] (lanes at or past `e` excluded), the inside lanes compressed into `list`.
///
/// # Safety
/// The CPU must support AVX-512F; `x[d]` must be readable at `k..k + 16`; `list` not full.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt")]
#[inline]
unsafe fn compact_chunk_avx512(
    x: &[Vec<f64>; 3],
    xd: &[f64; 3],
    ih: f64,
    floor: f64,
    k: usize,
    e: usize,
    list: &mut CompactList,
) -> u32 {
    use std::arch::x86_64::*;
    debug_assert!(k + 16 <= x[0].len() && k + 16 <= x[1].len() && k + 16 <= x[2].len());
    let vih = _mm512_set1_pd(ih);
    let s2 = _mm512_set1_pd(SUPPORT2);
    let zero = _mm512_set1_pd(floor);
    let mut mask: u32 = 0;
    for half in 0..2 {
        let o = k + 8 * half;
        // SAFETY: o + 8 <= x[d].len() (see the contract).
        let (x0, x1, x2) = unsafe {
            (
                _mm512_loadu_pd(x[0].as_ptr().add(o)),
                _mm512_loadu_pd(x[1].as_ptr().add(o)),
                _mm512_loadu_pd(x[2].as_ptr().add(o)),
            )
        };
        let r0 = _mm512_sub_pd(_mm512_set1_pd(xd[0]), x0);
        let r1 = _mm512_sub_pd(_mm512_set1_pd(xd[1]), x1);
        let r2v = _mm512_sub_pd(_mm512_set1_pd(xd[2]), x2);
        // ((r0^2 + r1^2) + r2^2), as the scalar sum (0 + r0^2 = r0^2 exactly)
        let q = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(r0, r0), _mm512_mul_pd(r1, r1)),
            _mm512_mul_pd(r2v, r2v),
        );
        let t = _mm512_mul_pd(_mm512_mul_pd(q, vih), vih);
        let m = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(t, s2) & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(q, zero);
        mask |= (m as u32) << (8 * half);
    }
    let valid = (e - k).min(16);
    let tail = if valid >= 16 {
        u32::MAX
    } else {
        (1u32 << valid) - 1
    };
    let mask = mask & tail;
    // SAFETY: list not full: n + 16 <= COMPACT + LANES.
    unsafe { compress_indices(&mut list.idx, list.n, k as u32, mask as u16) };
    list.n += mask.count_ones() as usize;
    mask
}

/// Most particles of one cell block of the blocked phase 1 ([`block_phase1`]): a cell with
/// more particles is taken in blocks of this many (they share the cell's walk table).
const BLOCK: usize = 16;

/// Whether the blocked momentum pass records its phase 1 for the continuity pass's replay
/// ([`Phase1Masks`]) or leaves the continuity pass its own blocked phase 1.
const BLOCKED_RECORDS: bool = true;

/// Most rows of a cell's walk table (both groups; 3D, [`MAX_REACH`] cells per support).
const BLOCK_ROWS: usize = 2 * (2 * MAX_REACH + 1) * (2 * MAX_REACH + 1);

/// Most 64-candidate words of the rows' unions of a recorded cell block (a block with more
/// takes the per-particle walks).
const BLOCK_WORDS: usize = 4 * BLOCK_ROWS;

/// Scratch of the blocked phase 1 of one slab: the block's particles, their walk windows
/// ([`NeighbourGrid::cell_block_windows`]) and their compact lists.
struct BlockScratch<const D: usize> {
    /// [`support_threshold`] of the uniform `1/h` (m^2).
    q_support: f64,
    xs: [SVector<f64, D>; BLOCK],
    hs: [f64; BLOCK],
    clips: [usize; BLOCK],
    windows: Vec<[u32; 2]>,
    lists: Vec<CompactList>,
    /// The inside bits of the records ([`block_phase1_avx2`]): [`BLOCK`] words per 64
    /// candidates of the rows' unions (at most [`BLOCK_WORDS`], plus two), and per row its
    /// first word and candidate.
    bits: Vec<u64>,
    rows: Vec<(u32, u32)>,
}

/// The least squared separation `q >= 0` (m^2) with `(q ih) ih >= SUPPORT2` in floating
/// point. The rounded products grow with `q`, so the support test of [`compact_chunk_avx2`],
/// `(q ih) ih < SUPPORT2`, holds exactly where `q < support_threshold(ih)` (both false for a
/// NaN): the blocked phase 1 tests without the two products.
fn support_threshold(ih: f64) -> f64 {
    let outside = |q: f64| q * ih * ih >= SUPPORT2;
    // bisection over the bit patterns of the non-negative doubles (ordered as integers)
    let (mut lo, mut hi) = (0u64, f64::INFINITY.to_bits());
    debug_assert!(!outside(0.0) && outside(f64::INFINITY));
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if outside(f64::from_bits(mid)) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    f64::from_bits(hi)
}

impl<const D: usize> BlockScratch<D> {
    /// Scratch for the uniform inverse smoothing length `ih` (1/m).
    fn new(ih: f64) -> Self {
        Self {
            q_support: support_threshold(ih),
            xs: [SVector::zeros(); BLOCK],
            hs: [0.0; BLOCK],
            clips: [0; BLOCK],
            windows: vec![[0, 0]; BLOCK * BLOCK_ROWS],
            lists: (0..BLOCK).map(|_| CompactList::new()).collect(),
            bits: vec![0; BLOCK * (BLOCK_WORDS + 2)],
            rows: vec![(0, 0); BLOCK_ROWS],
        }
    }
}

/// Whether the symmetric passes take the blocked phase 1 ([`block_phase1`]) on this grid
/// with this instruction set: AVX2 (not AVX-512, whose per-particle phase 1 is 16 lanes
/// wide), 3D, uniform smoothing length, no periodic axis (the walks keep the per-particle
/// phase 1 there: [`NeighbourGrid::cell_block_windows`] declines such a grid).
#[inline(always)]
fn blocked_phase1<const D: usize>(isa: Isa, grid: &NeighbourGrid<D>, uniform_ih: f64) -> bool {
    have_popcnt()
        && isa == Isa::Avx2
        && D == 3
        && LANES == 16
        && uniform_ih > 0.0
        && !grid.has_periodic_axis()
}

/// Phase 1 of the half-shell walks of a cell block (the fluid particles `k0..k0 + np` of one
/// cell, consecutive in the sorted order, positions and smoothing lengths in `sc.xs`,
/// `sc.hs`), all of them at once: their windows of the cell's walk rows (fluid partners
/// after each particle), then [`block_phase1_avx2`]. Returns the number of walk rows and the
/// bit set of the particles
/// whose compact list `sc.lists[p]` now holds exactly the entries, in the same order, of
/// the per-particle phase 1 of [`pressure_sum_half`] without a flush (its list never full:
/// at most `COMPACT - LANES` entries), as `(bits, rows)`; the others (more candidates than a list holds, or
/// more entries than fit without a flush) take the per-particle walk, their lists left
/// empty. `None` (every list empty) where the block does not share one walk table.
///
/// # Safety
/// The CPU must support AVX2 and POPCNT; `uniform_ih > 0`; 3D; `np <= BLOCK`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn block_phase1<const D: usize>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    k0: usize,
    np: usize,
    uniform_ih: f64,
    walk: &mut CellWalk,
    sc: &mut BlockScratch<D>,
    record: bool,
) -> Option<(u32, usize)> {
    debug_assert!(D == 3 && np <= BLOCK && uniform_ih > 0.0);
    for p in 0..np {
        sc.clips[p] = k0 + p + 1;
    }
    let nrows = grid.cell_block_windows(
        walk,
        &sc.xs[..np],
        &sc.hs[..np],
        Groups::All,
        &sc.clips[..np],
        &mut sc.windows,
    )?;
    let windows = &mut sc.windows[..nrows * np];
    // a particle with more candidates than its list holds keeps the per-particle walk (its
    // list could overflow): its windows emptied here
    let mut ok = (1u32 << np) - 1;
    let mut total = [0usize; BLOCK];
    for row in windows.chunks_exact(np) {
        for (t, &[s, e]) in total.iter_mut().zip(row) {
            *t += e.saturating_sub(s) as usize;
        }
    }
    for (p, &t) in total[..np].iter().enumerate() {
        if t > COMPACT {
            ok &= !(1 << p);
            for row in windows.chunks_exact_mut(np) {
                row[p][1] = row[p][0];
            }
        }
    }
    let mut xa = [[0.0f64; 3]; BLOCK];
    for p in 0..np {
        for d in 0..D {
            xa[p][d] = sc.xs[p][d];
        }
    }
    let bits = if record {
        // the words of the rows' unions: the records' bits must fit
        let mut words = 0;
        for row in windows.chunks_exact(np) {
            let (mut us, mut ue) = (u32::MAX, 0u32);
            for &[s, e] in row {
                if s < e {
                    us = us.min(s);
                    ue = ue.max(e);
                }
            }
            words += ue.saturating_sub(us).div_ceil(64) as usize;
        }
        if words > BLOCK_WORDS {
            return Some((0, nrows));
        }
        Some((&mut sc.bits[..], &mut sc.rows[..]))
    } else {
        None
    };
    // SAFETY: AVX2 (the contract); every window lies in the sorted arrays (padded by LANES);
    // the lists are empty and each particle's windows hold at most COMPACT candidates; the
    // bits fit (above).
    unsafe {
        if Isa::wide_words() {
            block_phase1_avx512(
                f.x,
                &xa[..np],
                sc.q_support,
                windows,
                &mut sc.lists[..np],
                bits,
            )
        } else {
            block_phase1_avx2(
                f.x,
                &xa[..np],
                sc.q_support,
                windows,
                &mut sc.lists[..np],
                bits,
            )
        }
    };
    for p in 0..np {
        // a list the per-particle phase 1 would have flushed: that particle walks again
        if sc.lists[p].n > COMPACT - LANES {
            ok &= !(1 << p);
        }
        if ok & (1 << p) == 0 {
            sc.lists[p].n = 0;
        }
    }
    Some((ok, nrows))
}

/// The inside bits of a recorded blocked phase 1 and its rows' first words and candidates
/// (see [`block_phase1_rows`]).
type RecordBits<'a> = (&'a mut [u64], &'a mut [(u32, u32)]);

/// For each 8-bit mask, the positions of its set bits in order (the rest 0): the
/// left-packing table of the blocked phase 1 ([`block_word_avx2`]).
const PACK8: [[u32; 8]; 256] = pack_table::<8, 256>();

/// The blocked phase 1 (3D, uniform smoothing length, no image shift) of the particles
/// at `xa` (one cell) against the rows of their walk: each row's candidates (the union of the
/// particles' windows `windows[row * np + p]`) taken 64 at a time, and for each particle of
/// the block, its position in registers, every candidate of those 64 tested in one loop of
/// the same length for every particle and the inside lanes of the particle's own window
/// left-packed into its list ([`block_word_avx2`], [`block_word_avx512`]). A list thus gets the inside candidates of its windows in row order, then
/// candidate order: the entries of the per-particle phase 1, in the same order. With
/// `bits`, each particle's windowed inside bits of every 64 candidates are kept there too
/// (`bits[w * BLOCK + p]`, word `w` of the block, row `r`'s words from `rows[r].0`, its
/// candidates from `rows[r].1`), for the records ([`record_block_masks`]).
///
/// # Safety
/// The CPU must support AVX-512F (`WIDE`) or AVX2, and POPCNT; `x[d]` readable 8 past every
/// window end (the sorted arrays are padded by [`LANES`]); the lists empty and each
/// particle's windows hold at most `COMPACT` candidates in all; `bits` (if any) holds `BLOCK`
/// words per 64 candidates of the rows' unions.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::needless_range_loop)]
unsafe fn block_phase1_rows<const WIDE: bool>(
    x: &[Vec<f64>; 3],
    xa: &[[f64; 3]],
    q_support: f64,
    windows: &[[u32; 2]],
    lists: &mut [CompactList],
    mut bits: Option<RecordBits<'_>>,
) {
    let np = xa.len();
    debug_assert!(np <= BLOCK && lists.len() == np && windows.len().is_multiple_of(np.max(1)));
    let mut n = [0usize; BLOCK];
    let mut word = 0usize;
    for (r, row) in windows.chunks_exact(np).enumerate() {
        let (mut us, mut ue) = (u32::MAX, 0u32);
        for &[s, e] in row {
            if s < e {
                us = us.min(s);
                ue = ue.max(e);
            }
        }
        if let Some((_, rows)) = bits.as_mut() {
            rows[r] = (word as u32, us);
        }
        let (mut b, ue) = (us as usize, ue as usize);
        while b < ue {
            let be = (b + 64).min(ue);
            for p in 0..np {
                let [s, e] = row[p];
                let (lo, hi) = ((s as usize).max(b), (e as usize).min(be));
                if lo >= hi {
                    if let Some((w, _)) = bits.as_mut() {
                        w[word * BLOCK + p] = 0;
                    }
                    continue;
                }
                let wm = (u64::MAX >> (64 - (hi - lo))) << (lo - b);
                let k = n[p];
                let out = lists[p].idx.as_mut_ptr();
                // SAFETY: the contract (AVX-512F with WIDE, AVX2 otherwise; the windows
                // readable 8 past their ends; the list holds 16 entries past COMPACT).
                let m = unsafe {
                    if WIDE {
                        block_word_avx512(x, &xa[p], q_support, b, be, wm, k, out)
                    } else {
                        block_word_avx2(x, &xa[p], q_support, b, be, wm, k, out)
                    }
                };
                if let Some((w, _)) = bits.as_mut() {
                    w[word * BLOCK + p] = m;
                }
                n[p] = k + m.count_ones() as usize;
            }
            word += 1;
            b = be;
        }
    }
    for p in 0..np {
        lists[p].n = n[p];
    }
}

/// One 64-candidate word `b..be` of a row for one particle at `xa` of the blocked phase 1
/// (AVX2): every candidate quad tested (the separations and squares of [`compact_chunk_avx2`]
/// operation for operation, its support test as `q < q_support` ([`support_threshold`]):
/// bitwise the same inside lanes), the inside bits masked by the particle's window `wm` and
/// left-packed 8 at a time through [`PACK8`] into `out` from entry `k` (each step's place
/// counted from the word: no chain through the list length). Returns the masked bits.
///
/// # Safety
/// The CPU must support AVX2 and POPCNT; `x[d]` readable at `b..be + 4`; `out` writable at
/// `k..k + (be - b) + 8`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn block_word_avx2(
    x: &[Vec<f64>; 3],
    xa: &[f64; 3],
    q_support: f64,
    b: usize,
    be: usize,
    wm: u64,
    k: usize,
    out: *mut u32,
) -> u64 {
    use std::arch::x86_64::*;
    let vq = _mm256_set1_pd(q_support);
    let zero = _mm256_setzero_pd();
    let nq = (be - b).div_ceil(4);
    let (c0, c1, c2) = (
        _mm256_set1_pd(xa[0]),
        _mm256_set1_pd(xa[1]),
        _mm256_set1_pd(xa[2]),
    );
    let mut m = 0u64;
    for q in 0..nq {
        let o = b + 4 * q;
        // SAFETY: o < be: readable at o..o + 4 (the contract).
        let (x0, x1, x2) = unsafe {
            (
                _mm256_loadu_pd(x[0].as_ptr().add(o)),
                _mm256_loadu_pd(x[1].as_ptr().add(o)),
                _mm256_loadu_pd(x[2].as_ptr().add(o)),
            )
        };
        let r0 = _mm256_sub_pd(c0, x0);
        let r1 = _mm256_sub_pd(c1, x1);
        let r2v = _mm256_sub_pd(c2, x2);
        // ((r0^2 + r1^2) + r2^2), as `compact_chunk_avx2`
        let qv = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(r0, r0), _mm256_mul_pd(r1, r1)),
            _mm256_mul_pd(r2v, r2v),
        );
        // (qv ih) ih < SUPPORT2 exactly where qv < q_support
        let inside = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(qv, vq),
            _mm256_cmp_pd::<_CMP_GT_OQ>(qv, zero),
        );
        m |= (_mm256_movemask_pd(inside) as u64) << (4 * q);
    }
    m &= wm;
    for q in 0..nq.div_ceil(2) {
        let byte = ((m >> (8 * q)) & 255) as usize;
        let at = k + (m & ((1u64 << (8 * q)) - 1)).count_ones() as usize;
        // SAFETY: PACK8 rows are 8 u32; `out` writable at at..at + 8 (the contract).
        unsafe {
            let pos = _mm256_loadu_si256(PACK8[byte].as_ptr() as *const __m256i);
            let idx = _mm256_add_epi32(pos, _mm256_set1_epi32((b + 8 * q) as i32));
            _mm256_storeu_si256(out.add(at) as *mut __m256i, idx);
        }
    }
    m
}

/// [`block_word_avx2`] with AVX-512F: eight candidates per test (the same operations lane for
/// lane: bitwise the same bits) and 16 inside lanes left-packed by one `vpcompressd` (the same
/// entries in the same order; the unused entries written past them are 0, not candidates).
///
/// # Safety
/// The CPU must support AVX-512F and POPCNT; `x[d]` readable at `b..be + 8`; `out` writable at
/// `k..k + (be - b) + 16`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn block_word_avx512(
    x: &[Vec<f64>; 3],
    xa: &[f64; 3],
    q_support: f64,
    b: usize,
    be: usize,
    wm: u64,
    k: usize,
    out: *mut u32,
) -> u64 {
    use std::arch::x86_64::*;
    let vq = _mm512_set1_pd(q_support);
    let zero = _mm512_setzero_pd();
    let no = (be - b).div_ceil(8);
    let (c0, c1, c2) = (
        _mm512_set1_pd(xa[0]),
        _mm512_set1_pd(xa[1]),
        _mm512_set1_pd(xa[2]),
    );
    let mut m = 0u64;
    for q in 0..no {
        let o = b + 8 * q;
        // SAFETY: o < be: readable at o..o + 8 (the contract).
        let (x0, x1, x2) = unsafe {
            (
                _mm512_loadu_pd(x[0].as_ptr().add(o)),
                _mm512_loadu_pd(x[1].as_ptr().add(o)),
                _mm512_loadu_pd(x[2].as_ptr().add(o)),
            )
        };
        let r0 = _mm512_sub_pd(c0, x0);
        let r1 = _mm512_sub_pd(c1, x1);
        let r2v = _mm512_sub_pd(c2, x2);
        let qv = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(r0, r0), _mm512_mul_pd(r1, r1)),
            _mm512_mul_pd(r2v, r2v),
        );
        let inside =
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(qv, vq) & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(qv, zero);
        m |= (inside as u64) << (8 * q);
    }
    m &= wm;
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    for q in 0..no.div_ceil(2) {
        let at = k + (m & ((1u64 << (16 * q)) - 1)).count_ones() as usize;
        let idx = _mm512_add_epi32(iota, _mm512_set1_epi32((b + 16 * q) as i32));
        let packed = _mm512_maskz_compress_epi32((m >> (16 * q)) as u16, idx);
        // SAFETY: `out` writable at at..at + 16 (the contract).
        unsafe { _mm512_storeu_si512(out.add(at) as *mut _, packed) };
    }
    m
}

/// The blocked phase 1 with AVX2 ([`block_phase1_rows`], [`block_word_avx2`]).
///
/// # Safety
/// The CPU must support AVX2 and POPCNT; the contract of [`block_phase1_rows`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn block_phase1_avx2(
    x: &[Vec<f64>; 3],
    xa: &[[f64; 3]],
    q_support: f64,
    windows: &[[u32; 2]],
    lists: &mut [CompactList],
    bits: Option<RecordBits<'_>>,
) {
    // SAFETY: the contract.
    unsafe { block_phase1_rows::<false>(x, xa, q_support, windows, lists, bits) }
}

/// The blocked phase 1 with AVX-512F ([`block_phase1_rows`], [`block_word_avx512`]): on Zen 4,
/// 0.96-0.98x the momentum pass's time of [`block_phase1_avx2`] (session 15).
///
/// # Safety
/// The CPU must support AVX-512F and POPCNT; the contract of [`block_phase1_rows`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,popcnt")]
unsafe fn block_phase1_avx512(
    x: &[Vec<f64>; 3],
    xa: &[[f64; 3]],
    q_support: f64,
    windows: &[[u32; 2]],
    lists: &mut [CompactList],
    bits: Option<RecordBits<'_>>,
) {
    // SAFETY: the contract.
    unsafe { block_phase1_rows::<true>(x, xa, q_support, windows, lists, bits) }
}

/// The [`Phase1Masks`] records of particle `p` (sorted index `ka`) of a blocked phase 1 (see
/// [`block_phase1`]): its non-empty windows `windows[row * np + p]` of the walk rows (group
/// of each row from `walk`), each 16-chunk's mask taken from the particle's inside bits
/// (`bits`, `rows` of [`block_phase1_avx2`]): the records that [`pressure_sum_half`] writes
/// for the same ranges and entries (no image shift, no flush).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn record_block_masks(
    masks: &mut Vec<u16>,
    windows: &[[u32; 2]],
    np: usize,
    p: usize,
    walk: &CellWalk,
    bits: &[u64],
    rows: &[(u32, u32)],
    ka: usize,
    wall_start: usize,
) {
    // the records of one particle: at most 3 header words per window and one mask per 16
    // of at most COMPACT candidates and per window, and a spare mask of the short form
    let mut rec = [0u16; 4 * BLOCK_ROWS + COMPACT / LANES + 8];
    let mut n = 0;
    let mut base = [ka + 1, wall_start];
    for (row, w) in windows.chunks_exact(np).enumerate() {
        let [s, e] = w[p];
        if s >= e {
            continue;
        }
        let group = walk.row_group(row);
        let (word0, us) = (rows[row].0 as usize, rows[row].1 as usize);
        // the 16 (at most) bits of `width` candidates from candidate k of this row
        let chunk = |k: usize, width: usize| {
            let rel = k - us;
            let (w, sh) = (word0 + rel / 64, rel % 64);
            let lo = bits[w * BLOCK + p] >> sh;
            let hi = if sh > 48 {
                bits[(w + 1) * BLOCK + p] << (64 - sh)
            } else {
                0
            };
            ((lo | hi) & ((1u64 << width) - 1)) as u16
        };
        let (mut s, e) = (s as usize, e as usize);
        let b = base[group];
        if e - s <= 2 * LANES && s >= b && s - b < 2048 {
            // one short record of one or two chunks (nearly every window): both masks
            // written, the second kept for two chunks only
            let chunks = (e - s).div_ceil(LANES);
            rec[n] = ((chunks - 1) << 12 | group << 11 | (s - b)) as u16;
            rec[n + 1] = chunk(s, (e - s).min(LANES));
            rec[n + 2] = chunk(s + LANES, (e - s).saturating_sub(LANES));
            n += 1 + chunks;
            base[group] = s + (chunks - 1) * LANES;
            continue;
        }
        while s < e {
            // the records of `pressure_sum_half` (no shift: never RANGE_SHIFTED)
            let chunks = (e - s).div_ceil(LANES).min(RANGE_CHUNKS);
            let end = e.min(s + chunks * LANES);
            let b = base[group];
            if chunks <= 8 && s >= b && s - b < 2048 {
                rec[n] = ((chunks - 1) << 12 | group << 11 | (s - b)) as u16;
                n += 1;
            } else {
                let near = s >= b && s - b < 1 << 16;
                let flags =
                    if group == 1 { RANGE_WALL } else { 0 } | if near { RANGE_NEAR } else { 0 };
                rec[n] = RANGE_LONG | flags | chunks as u16;
                if near {
                    rec[n + 1] = (s - b) as u16;
                    n += 2;
                } else {
                    rec[n + 1] = s as u16;
                    rec[n + 2] = (s >> 16) as u16;
                    n += 3;
                }
            }
            base[group] = s + (chunks - 1) * LANES;
            let mut k = s;
            while k < end {
                rec[n] = chunk(k, (end - k).min(LANES));
                n += 1;
                k += LANES;
            }
            s = end;
        }
    }
    rec[n] = RANGE_END;
    masks.extend_from_slice(&rec[..n + 1]);
}

/// The symmetric momentum walks ([`pressure_sum_half`]) of the cell block `k0..k0 + np`
/// (`particle(k)` the particle at sorted index `k`), phase 1 blocked ([`block_phase1`]):
/// each particle's records, phase 2 and own sum in the particle order, bitwise those of its
/// own walk; a particle whose list the blocked phase 1 does not give takes its own walk.
///
/// # Safety
/// The CPU must support AVX2 and POPCNT; 3D, `uniform_ih > 0`, `np <= BLOCK`; the slab
/// discipline holds
/// ([`pressure_sums_symmetric`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn pressure_block_avx2<const D: usize, K: Kernel<D>>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    particle: &impl Fn(usize) -> PairParticle<D>,
    k0: usize,
    np: usize,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    out: &HalfTargets<'_, D>,
    masks: &mut Vec<u16>,
    list: &mut CompactList,
    walk: &mut CellWalk,
    sc: &mut BlockScratch<D>,
    record: bool,
) {
    for p in 0..np {
        let a = particle(k0 + p);
        sc.xs[p] = a.x;
        sc.hs[p] = a.h;
    }
    // SAFETY: the contract.
    let (ok, nrows) =
        unsafe { block_phase1(grid, f, k0, np, uniform_ih, walk, sc, record) }.unwrap_or((0, 0));
    for p in 0..np {
        let k = k0 + p;
        let a = particle(k);
        let own = if ok & (1 << p) != 0 {
            if record {
                record_block_masks(
                    masks,
                    &sc.windows[..nrows * np],
                    np,
                    p,
                    walk,
                    &sc.bits,
                    &sc.rows,
                    k,
                    out.wall_start,
                );
            }
            let mut acc = [[0.0f64; LANES]; 3];
            let mut xd = [0.0f64; 3];
            for d in 0..D {
                xd[d] = a.x[d];
            }
            // SAFETY: the contract; the list holds sorted indices of the walk's ranges.
            unsafe {
                pressure_eval_half::<D, K, SIMD_AVX2>(
                    f,
                    &a,
                    &xd,
                    kernel,
                    av,
                    use_av,
                    uniform_ih,
                    &mut sc.lists[p],
                    &mut acc,
                    out,
                )
            };
            let mut sum = SVector::<f64, D>::zeros();
            for d in 0..D {
                sum[d] = acc[d].iter().sum();
            }
            sum
        } else {
            // SAFETY: the contract.
            unsafe {
                pressure_sum_half::<D, K, SIMD_AVX2>(
                    grid, f, &a, k, kernel, av, use_av, uniform_ih, out, masks, list, walk,
                )
            }
        };
        // SAFETY: the slab discipline (the contract).
        unsafe { *out.vector.get(out.sorted[k] as usize) += own };
    }
}

/// The symmetric continuity walks ([`continuity_sum_half`], phase 1 tested) of the cell block
/// `k0..k0 + np`, phase 1 blocked as in [`pressure_block_avx2`]: each particle's sums
/// bitwise those of its own walk.
///
/// # Safety
/// As [`pressure_block_avx2`] ([`continuity_sums_symmetric`]'s slab discipline).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn continuity_block_avx2<const D: usize, K: Kernel<D>, const XSPH: bool>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    particle: &impl Fn(usize) -> PairParticle<D>,
    k0: usize,
    np: usize,
    kernel: K,
    uniform_ih: f64,
    out: &HalfTargets<'_, D>,
    list: &mut CompactList,
    walk: &mut CellWalk,
    sc: &mut BlockScratch<D>,
) {
    for p in 0..np {
        let a = particle(k0 + p);
        sc.xs[p] = a.x;
        sc.hs[p] = a.h;
    }
    // SAFETY: the contract.
    let (ok, _) =
        unsafe { block_phase1(grid, f, k0, np, uniform_ih, walk, sc, false) }.unwrap_or((0, 0));
    for p in 0..np {
        let k = k0 + p;
        let a = particle(k);
        let (own, own_x) = if ok & (1 << p) != 0 {
            let mut drho = [0.0f64; LANES];
            let mut xsph = [[0.0f64; LANES]; 3];
            let mut xd = [0.0f64; 3];
            for d in 0..D {
                xd[d] = a.x[d];
            }
            // SAFETY: the contract; the list holds sorted indices of the walk's ranges.
            unsafe {
                continuity_eval_half::<D, K, XSPH, SIMD_AVX2>(
                    f,
                    &a,
                    &xd,
                    kernel,
                    uniform_ih,
                    &mut sc.lists[p],
                    &mut drho,
                    &mut xsph,
                    out,
                )
            };
            let mut x = SVector::<f64, D>::zeros();
            for d in 0..D {
                x[d] = -xsph[d].iter().sum::<f64>();
            }
            (drho.iter().sum(), x)
        } else {
            // SAFETY: the contract.
            unsafe {
                continuity_sum_half::<D, K, XSPH, SIMD_AVX2, false>(
                    grid,
                    f,
                    &a,
                    k,
                    kernel,
                    uniform_ih,
                    out,
                    &[],
                    &mut 0,
                    list,
                )
            }
        };
        let i = out.sorted[k] as usize;
        // SAFETY: the slab discipline (the contract).
        unsafe {
            *out.scalar.get(i) += own;
            if XSPH {
                *out.vector.get(i) += own_x;
            }
        }
    }
}

/// Separations `r_ab = (r_a - shift) - r_b` (m) and their squares of the compact-list chunk
/// `idx` (lanes from `m` on get an infinite square), as [`chunk_separation`] computes them.
///
/// # Safety
/// Every `idx[j]` must index the sorted arrays.
#[inline(always)]
unsafe fn compact_separation<const D: usize>(
    x: &[Vec<f64>; 3],
    xd: &[f64; 3],
    idx: &[u32],
    m: usize,
) -> ([[f64; LANES]; 3], [f64; LANES]) {
    let mut r = [[0.0f64; LANES]; 3];
    let mut r2 = [0.0f64; LANES];
    for d in 0..D {
        // SAFETY: see the function's contract.
        let xs = unsafe { gather_lanes(&x[d], idx) };
        for j in 0..LANES {
            r[d][j] = xd[d] - xs[j];
            r2[j] += r[d][j] * r[d][j];
        }
    }
    let tail = &TAIL_MASK[LANES - m..2 * LANES - m];
    for j in 0..LANES {
        r2[j] += tail[j];
    }
    (r, r2)
}

/// Smoothing lengths of a compact-list chunk (see [`chunk_h`]).
///
/// # Safety
/// Every `idx[j]` must index the sorted arrays.
#[inline(always)]
unsafe fn compact_h(
    ha: f64,
    hs: &[f64],
    idx: &[u32],
    uniform_ih: f64,
) -> ([f64; LANES], [f64; LANES]) {
    if uniform_ih > 0.0 {
        ([1.0 / uniform_ih; LANES], [uniform_ih; LANES])
    } else {
        // SAFETY: see the function's contract.
        let hb = unsafe { gather_lanes(hs, idx) };
        chunk_h(ha, &hb, uniform_ih)
    }
}

/// One chunk `idx` (`m` entries) of the portable momentum phase 2 ([`pressure_eval`],
/// [`pressure_eval_half`]): the separations from `xd`, their squares, the inverse smoothing
/// lengths, the support mask, the partners' masses and the bracket
/// `p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab` of eq 24 per lane (`Pi_ab` of
/// [`crate::terms::ArtificialViscosity::pi_ab`] in a branch-free form with one division).
///
/// # Safety
/// Every `idx[j]` must index the sorted arrays (the compact list's contract).
#[inline(always)]
#[allow(
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    clippy::type_complexity
)]
unsafe fn pressure_chunk<const D: usize>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    idx: &[u32],
    m: usize,
) -> (
    [[f64; LANES]; 3],
    [f64; LANES],
    [f64; LANES],
    [bool; LANES],
    [f64; LANES],
    [f64; LANES],
) {
    let (alpha, beta, eps) = (av.alpha, av.beta, av.epsilon);
    // SAFETY: the contract.
    let ((r, r2), (h, ih), ms, ps) = unsafe {
        (
            compact_separation::<D>(f.x, xd, idx, m),
            compact_h(a.h, f.h, idx, uniform_ih),
            gather_rec(f.rec, idx, REC_M),
            gather_rec(f.rec, idx, REC_P_RHO2),
        )
    };
    let inside = chunk_inside(&r2, &ih);
    let mut coef = [0.0f64; LANES];
    for j in 0..LANES {
        coef[j] = a.p_rho2 + ps[j];
    }
    if use_av {
        // SAFETY: as above.
        let (rhos, cs) = unsafe { (gather_rec(f.rec, idx, REC_RHO), gather_lanes(f.c, idx)) };
        let mut vr = [0.0f64; LANES];
        for d in 0..D {
            // SAFETY: as above.
            let vs = unsafe { gather_rec(f.rec, idx, REC_U + d) };
            for j in 0..LANES {
                vr[j] += (a.u[d] - vs[j]) * r[d][j];
            }
        }
        for j in 0..LANES {
            let q2 = r2[j] + eps * h[j] * h[j];
            let c_ab = 0.5 * (a.c + cs[j]);
            let rho_ab = 0.5 * (a.rho + rhos[j]);
            let hv = h[j] * vr[j];
            let pi = hv * (beta * hv - alpha * c_ab * q2) / (q2 * q2 * rho_ab);
            coef[j] += if vr[j] < 0.0 { pi } else { 0.0 };
        }
    }
    (r, r2, ih, inside, ms, coef)
}

/// Phase 2 of the two-phase momentum sum: the entries of `list` (separations from
/// `xd = r_a - shift`) added to the lane sums `acc`: for each pair
/// `-m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) grad_a W_ab` (eq 24 without the viscous stress,
/// `Pi_ab` of [`crate::terms::ArtificialViscosity::pi_ab`] in a branch-free form with one
/// division); empties the list.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
fn pressure_eval<const D: usize, K: Kernel<D>>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut [[f64; LANES]; 3],
) {
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let idx = &list.idx[o..o + LANES];
        // SAFETY: the list holds indices of sorted particles (or 0), and every sorted array
        // is padded beyond them.
        let (r, r2, ih, inside, ms, coef) =
            unsafe { pressure_chunk::<D>(f, a, xd, av, use_av, uniform_ih, idx, m) };
        let mut w = [0.0f64; LANES];
        for j in 0..LANES {
            let fw = kernel.gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
            w[j] = if inside[j] { fw * ms[j] * coef[j] } else { 0.0 };
        }
        for d in 0..D {
            for j in 0..LANES {
                acc[d][j] -= r[d][j] * w[j];
            }
        }
        o += LANES;
    }
    list.n = 0;
}

/// `sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab) (-grad_a W_ab)` over the neighbours of `a`
/// (m/s^2; eq 24 without the viscous stress) as a two-phase walk: phase 1
/// ([`compact_range`]) keeps the candidates inside the support, phase 2 ([`pressure_eval`])
/// evaluates the full pair interaction on [`LANES`] of them at a time, one accumulator per
/// lane (a fixed order of summation: every instruction set gives bitwise the same sum).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // per-axis index loops
fn pressure_sum_compact<const D: usize, K: Kernel<D>, const SIMD: u8>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
) -> SVector<f64, D> {
    let mut acc = [[0.0f64; LANES]; 3];
    let mut list = CompactList::new();
    let mut xd = [0.0f64; 3];
    for d in 0..D {
        xd[d] = a.x[d];
    }
    let mut cur = [0.0f64; 3];
    grid.for_each_range(&a.x, a.h, Groups::All, |s, e, _group, shift| {
        if *shift != cur {
            pressure_eval(
                f, a, &xd, kernel, av, use_av, uniform_ih, &mut list, &mut acc,
            );
            cur = *shift;
            for d in 0..D {
                xd[d] = a.x[d] - shift[d];
            }
        }
        compact_range::<D, SIMD>(f, &xd, a.h, s, e, uniform_ih, &mut list, |l| {
            pressure_eval(f, a, &xd, kernel, av, use_av, uniform_ih, l, &mut acc)
        });
    });
    pressure_eval(
        f, a, &xd, kernel, av, use_av, uniform_ih, &mut list, &mut acc,
    );
    let mut out = SVector::<f64, D>::zeros();
    for d in 0..D {
        out[d] = acc[d].iter().sum();
    }
    out
}

/// Phase 2 of the two-phase continuity sum: `m_b (u_a - u_b) . grad_a W_ab` per pair and, when
/// `with_xsph`, `m_b (u_a - u_b) W_ab / rho_ab` (negated by the caller); empties the list.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
fn continuity_eval<const D: usize, K: Kernel<D>>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    uniform_ih: f64,
    with_xsph: bool,
    list: &mut CompactList,
    drho: &mut [f64; LANES],
    xsph: &mut [[f64; LANES]; 3],
) {
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let idx = &list.idx[o..o + LANES];
        // SAFETY: see `pressure_eval`.
        let ((r, r2), (_, ih), ms) = unsafe {
            (
                compact_separation::<D>(f.x, xd, idx, m),
                compact_h(a.h, f.h, idx, uniform_ih),
                gather_rec(f.rec, idx, REC_M),
            )
        };
        let inside = chunk_inside(&r2, &ih);
        let mut du = [[0.0f64; LANES]; 3];
        let mut dot = [0.0f64; LANES];
        for d in 0..D {
            // SAFETY: as above.
            let vs = unsafe { gather_rec(f.rec, idx, REC_U + d) };
            for j in 0..LANES {
                du[d][j] = a.u[d] - vs[j];
                dot[j] += du[d][j] * r[d][j];
            }
        }
        if with_xsph {
            // SAFETY: as above.
            let rhos = unsafe { gather_rec(f.rec, idx, REC_RHO) };
            let mut xw = [0.0f64; LANES];
            for j in 0..LANES {
                let (wk, fw) = kernel.value_and_gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
                xw[j] = if inside[j] {
                    2.0 * ms[j] * wk / (a.rho + rhos[j])
                } else {
                    0.0
                };
                drho[j] += if inside[j] { ms[j] * fw * dot[j] } else { 0.0 };
            }
            for d in 0..D {
                for j in 0..LANES {
                    xsph[d][j] += du[d][j] * xw[j];
                }
            }
        } else {
            for j in 0..LANES {
                let fw = kernel.gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
                drho[j] += if inside[j] { ms[j] * fw * dot[j] } else { 0.0 };
            }
        }
        o += LANES;
    }
    list.n = 0;
}

/// Continuity sum `sum_b m_b (u_a - u_b) . grad_a W_ab` (kg m^-3 s^-1, eq 23) over all
/// neighbours and, with `XSPH`, the eq 26 sum `sum_b m_b (u_b - u_a) W_ab / rho_ab` over the
/// fluid neighbours (m/s, before epsilon), as a two-phase walk like
/// [`pressure_sum_compact`]. The list is flushed where the periodic image or (with XSPH) the
/// group changes.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // per-axis index loops
fn continuity_sum_compact<const D: usize, K: Kernel<D>, const XSPH: bool, const SIMD: u8>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    kernel: K,
    uniform_ih: f64,
) -> (f64, SVector<f64, D>) {
    let mut drho = [0.0f64; LANES];
    let mut xsph = [[0.0f64; LANES]; 3];
    let mut list = CompactList::new();
    let mut xd = [0.0f64; 3];
    for d in 0..D {
        xd[d] = a.x[d];
    }
    let mut cur = [0.0f64; 3];
    let mut cur_xsph = XSPH;
    grid.for_each_range(&a.x, a.h, Groups::All, |s, e, group, shift| {
        let with_xsph = XSPH && group == 0;
        if *shift != cur || with_xsph != cur_xsph {
            continuity_eval(
                f, a, &xd, kernel, uniform_ih, cur_xsph, &mut list, &mut drho, &mut xsph,
            );
            cur = *shift;
            cur_xsph = with_xsph;
            for d in 0..D {
                xd[d] = a.x[d] - shift[d];
            }
        }
        compact_range::<D, SIMD>(f, &xd, a.h, s, e, uniform_ih, &mut list, |l| {
            continuity_eval(
                f, a, &xd, kernel, uniform_ih, with_xsph, l, &mut drho, &mut xsph,
            )
        });
    });
    continuity_eval(
        f, a, &xd, kernel, uniform_ih, cur_xsph, &mut list, &mut drho, &mut xsph,
    );
    let mut x = SVector::<f64, D>::zeros();
    for d in 0..D {
        x[d] = -xsph[d].iter().sum::<f64>();
    }
    (drho.iter().sum(), x)
}

/// [`pressure_sum_compact`] compiled for the instruction set `isa` (detected on this CPU).
#[inline]
#[allow(clippy::too_many_arguments)]
fn pressure_sum_isa<const D: usize, K: Kernel<D>>(
    isa: Isa,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
) -> SVector<f64, D> {
    /// # Safety
    /// The CPU must support AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    unsafe fn v512<const D: usize, K: Kernel<D>>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        kernel: K,
        av: &crate::terms::ArtificialViscosity,
        use_av: bool,
        uniform_ih: f64,
    ) -> SVector<f64, D> {
        pressure_sum_compact::<D, K, SIMD_AVX512>(grid, f, a, kernel, av, use_av, uniform_ih)
    }
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn v256<const D: usize, K: Kernel<D>>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        kernel: K,
        av: &crate::terms::ArtificialViscosity,
        use_av: bool,
        uniform_ih: f64,
    ) -> SVector<f64, D> {
        pressure_sum_compact::<D, K, SIMD_AVX2>(grid, f, a, kernel, av, use_av, uniform_ih)
    }
    match isa {
        // SAFETY: `isa` was detected on this CPU.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { v512(grid, f, a, kernel, av, use_av, uniform_ih) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { v256(grid, f, a, kernel, av, use_av, uniform_ih) },
        _ => {
            pressure_sum_compact::<D, K, SIMD_PORTABLE>(grid, f, a, kernel, av, use_av, uniform_ih)
        }
    }
}

/// [`continuity_sum_compact`] compiled for the instruction set `isa` (detected on this CPU).
#[inline]
fn continuity_sum_isa<const D: usize, K: Kernel<D>, const XSPH: bool>(
    isa: Isa,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    kernel: K,
    uniform_ih: f64,
) -> (f64, SVector<f64, D>) {
    /// # Safety
    /// The CPU must support AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    unsafe fn v512<const D: usize, K: Kernel<D>, const XSPH: bool>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        kernel: K,
        uniform_ih: f64,
    ) -> (f64, SVector<f64, D>) {
        continuity_sum_compact::<D, K, XSPH, SIMD_AVX512>(grid, f, a, kernel, uniform_ih)
    }
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn v256<const D: usize, K: Kernel<D>, const XSPH: bool>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        kernel: K,
        uniform_ih: f64,
    ) -> (f64, SVector<f64, D>) {
        continuity_sum_compact::<D, K, XSPH, SIMD_AVX2>(grid, f, a, kernel, uniform_ih)
    }
    match isa {
        // SAFETY: `isa` was detected on this CPU.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { v512::<D, K, XSPH>(grid, f, a, kernel, uniform_ih) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { v256::<D, K, XSPH>(grid, f, a, kernel, uniform_ih) },
        _ => continuity_sum_compact::<D, K, XSPH, SIMD_PORTABLE>(grid, f, a, kernel, uniform_ih),
    }
}

/// Where the symmetric (half-shell) pair sums add the partner's share of each pair: the
/// accumulators of every particle (particle order, reached through `sorted`, the grid order).
struct HalfTargets<'a, const D: usize> {
    sorted: &'a [u32],
    /// Start of the wall block in the grid order: partners from there on (walls, inflow)
    /// take no share.
    wall_start: usize,
    /// Momentum sums (m/s^2) or, in the continuity pass, the XSPH sums (m/s; empty without
    /// XSPH).
    vector: SlabAccumulators<SVector<f64, D>>,
    /// Continuity sums (kg m^-3 s^-1; continuity pass only).
    scalar: SlabAccumulators<f64>,
}

/// Phase 2 of the symmetric momentum sum on the half-shell list of `a` (fluid partners `b`
/// after `a` in the grid order): each pair's `-m_b (p_a/rho_a^2 + p_b/rho_b^2 + Pi_ab)
/// grad_a W_ab` goes to the lane sums `acc` of `a` and the opposite-gradient share
/// `+m_a (...) grad_a W_ab` (`grad_b W_ba = -grad_a W_ab`; the bracket and `Pi_ab` are
/// symmetric, eq 24) to `b`'s accumulator, one pair evaluation for both particles. The pair
/// arithmetic is that of [`pressure_eval`]; empties the list.
///
/// # Safety
/// The caller holds the slab discipline of [`for_each_slab`] for the partners' accumulators.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
unsafe fn pressure_eval_half<const D: usize, K: Kernel<D>, const SIMD: u8>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut [[f64; LANES]; 3],
    out: &HalfTargets<'_, D>,
) {
    #[cfg(target_arch = "x86_64")]
    if SIMD == SIMD_AVX2 && D == 3 && LANES == 16 && uniform_ih > 0.0 {
        // SAFETY: SIMD_AVX2 only in the AVX2 instantiations (detected CPU); the caller's
        // contract for the rest (`record32`: the records are `PairRecord32`s).
        unsafe {
            if f.record32.is_some() {
                pressure_eval_half_mixed_avx2(
                    f, a, xd, kernel, av, use_av, uniform_ih, list, acc, out,
                )
            } else {
                pressure_eval_half_avx2(f, a, xd, kernel, av, use_av, uniform_ih, list, acc, out)
            }
        };
        return;
    }
    debug_assert!(
        f.record32.is_none(),
        "mixed records only on the AVX2 3D uniform-h path"
    );
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let idx = &list.idx[o..o + LANES];
        // SAFETY: the list holds indices of sorted particles (or 0), and every sorted array
        // is padded beyond them.
        let (r, r2, ih, inside, ms, coef) =
            unsafe { pressure_chunk::<D>(f, a, xd, av, use_av, uniform_ih, idx, m) };
        let mut t = [0.0f64; LANES];
        for j in 0..LANES {
            let fw = kernel.gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
            t[j] = if inside[j] { fw * coef[j] } else { 0.0 };
        }
        for d in 0..D {
            for j in 0..LANES {
                acc[d][j] -= r[d][j] * (t[j] * ms[j]);
            }
        }
        for j in 0..m {
            let kb = idx[j] as usize;
            if kb >= out.wall_start {
                continue;
            }
            // SAFETY: kb indexes `sorted` (a sorted fluid particle); its accumulator is
            // this slab's or the next slab's (the caller's discipline).
            unsafe {
                let b = *out.sorted.get_unchecked(kb) as usize;
                let w = t[j] * a.m;
                let v = out.vector.get(b);
                for d in 0..D {
                    v[d] += r[d][j] * w;
                }
            }
        }
        o += LANES;
    }
    list.n = 0;
}

#[cfg(target_arch = "x86_64")]
impl CompactList {
    /// The four list entries from `l` (the quad of an AVX2 phase-2 step) as indices.
    #[inline(always)]
    fn quad(&self, l: usize) -> [usize; 4] {
        [
            self.idx[l] as usize,
            self.idx[l + 1] as usize,
            self.idx[l + 2] as usize,
            self.idx[l + 3] as usize,
        ]
    }
}

/// One quad of list entries in the AVX2 phase 2 of the symmetric sums: the separations
/// `x_a - x_b`, their squared length (the lanes beyond the list pushed out of the support by
/// `TAIL_MASK[tail..]`) and the support mask (inside 2h and beyond the coincidence floor `zero`).
///
/// # Safety
/// As [`gather4`] for every `x[d]`; `tail + 4 <= TAIL_MASK.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn quad_separation(
    c: &[std::arch::x86_64::__m256d; 3],
    x: &[Vec<f64>; 3],
    i: &[usize; 4],
    tail: usize,
    vih: std::arch::x86_64::__m256d,
    s2: std::arch::x86_64::__m256d,
    zero: std::arch::x86_64::__m256d,
) -> (
    [std::arch::x86_64::__m256d; 3],
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
) {
    use std::arch::x86_64::*;
    // SAFETY: the contract.
    unsafe {
        let r = [
            _mm256_sub_pd(c[0], gather4(&x[0], i)),
            _mm256_sub_pd(c[1], gather4(&x[1], i)),
            _mm256_sub_pd(c[2], gather4(&x[2], i)),
        ];
        let mut r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(r[0], r[0]), _mm256_mul_pd(r[1], r[1])),
            _mm256_mul_pd(r[2], r[2]),
        );
        r2 = _mm256_add_pd(r2, _mm256_loadu_pd(TAIL_MASK.as_ptr().add(tail)));
        let inside = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_mul_pd(_mm256_mul_pd(r2, vih), vih), s2),
            _mm256_cmp_pd::<_CMP_GT_OQ>(r2, zero),
        );
        (r, r2, inside)
    }
}

/// The four sorted-order values `src[i[0..4]]` as one AVX2 vector (lane j = `src[i[j]]`).
///
/// # Safety
/// The CPU must support AVX2; every `i[j] < src.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gather4(src: &[f64], i: &[usize; 4]) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    // SAFETY: the contract.
    unsafe {
        let p = src.as_ptr();
        _mm256_set_pd(*p.add(i[3]), *p.add(i[2]), *p.add(i[1]), *p.add(i[0]))
    }
}

/// The first four slots `[u_x u_y u_z m]` of the four records `rec[i[0..4]]`, transposed:
/// vector `s` holds slot `s` of the four records (lane j from `rec[i[j]]`). Four 256-bit
/// loads, four `unpacklo/hi_pd` and four `permute2f128_pd` (the lead's measurement: 2.25 ns
/// per partner for such records against 5.2 ns for the fields assembled lane by lane).
///
/// # Safety
/// The CPU must support AVX2; every `i[j] < rec.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn record_quad(rec: &[PairRecord], i: &[usize; 4]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    // SAFETY: the contract (a quarter of the 48-byte records straddle a cache line).
    unsafe {
        let p = rec.as_ptr() as *const f64;
        let load = |j: usize| _mm256_loadu_pd(p.add(i[j] * REC_SLOTS));
        let (a0, a1, a2, a3) = (load(0), load(1), load(2), load(3));
        // t0 = [a0.0 a1.0 a0.2 a1.2], t1 = [a0.1 a1.1 a0.3 a1.3], t2, t3 likewise for a2, a3
        let (t0, t1) = (_mm256_unpacklo_pd(a0, a1), _mm256_unpackhi_pd(a0, a1));
        let (t2, t3) = (_mm256_unpacklo_pd(a2, a3), _mm256_unpackhi_pd(a2, a3));
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }
}

/// The two adjacent slots `slot, slot + 1` (`slot` even) of the four records `rec[i[0..4]]`
/// as two vectors (lane j from `rec[i[j]]`): four 128-bit loads, two inserts, two unpacks.
///
/// # Safety
/// The CPU must support AVX2; every `i[j] < rec.len()`; `slot` even and `< REC_SLOTS - 1`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn record_pair(
    rec: &[PairRecord],
    i: &[usize; 4],
    slot: usize,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    // SAFETY: the contract (16-byte aligned pairs).
    unsafe {
        let p = rec.as_ptr() as *const f64;
        let load = |j: usize| _mm_load_pd(p.add(i[j] * REC_SLOTS + slot));
        // [s0 t0 s2 t2] and [s1 t1 s3 t3]
        let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(load(0)), load(2));
        let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(load(1)), load(3));
        (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b))
    }
}

/// Slot `slot` of the four records `rec[i[0..4]]` as one vector (lane j from `rec[i[j]]`).
///
/// # Safety
/// The CPU must support AVX2; every `i[j] < rec.len()`; `slot < REC_SLOTS`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn record_gather4(
    rec: &[PairRecord],
    i: &[usize; 4],
    slot: usize,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    // SAFETY: the contract.
    unsafe {
        let p = (rec.as_ptr() as *const f64).add(slot);
        _mm256_set_pd(
            *p.add(i[3] * REC_SLOTS),
            *p.add(i[2] * REC_SLOTS),
            *p.add(i[1] * REC_SLOTS),
            *p.add(i[0] * REC_SLOTS),
        )
    }
}

/// [`pressure_eval_half`] in AVX2 (3D, uniform smoothing length): the same per-lane
/// arithmetic, in the same order and without FMA contraction (so bitwise the same lane sums
/// and partner shares as the portable form), four lanes at a time in registers, only over the
/// quads of a 16-chunk that hold list entries; the neighbour fields are loaded lane by lane
/// into the vectors (no stack round trip of 16-lane arrays).
///
/// # Safety
/// The CPU must support AVX2; `D == 3`; the contract of [`pressure_eval_half`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn pressure_eval_half_avx2<const D: usize, K: Kernel<D>>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut [[f64; LANES]; 3],
    out: &HalfTargets<'_, D>,
) {
    use std::arch::x86_64::*;
    debug_assert!(D == 3 && uniform_ih > 0.0);
    let (alpha, beta, eps) = (av.alpha, av.beta, av.epsilon);
    let h = 1.0 / uniform_ih;
    let (vh, vih) = (_mm256_set1_pd(h), _mm256_set1_pd(uniform_ih));
    let (zero, half, s2) = (
        _mm256_setzero_pd(),
        _mm256_set1_pd(0.5),
        _mm256_set1_pd(SUPPORT2),
    );
    let c = [
        _mm256_set1_pd(xd[0]),
        _mm256_set1_pd(xd[1]),
        _mm256_set1_pd(xd[2]),
    ];
    let u = [
        _mm256_set1_pd(a.u[0]),
        _mm256_set1_pd(a.u[1]),
        _mm256_set1_pd(a.u[2]),
    ];
    let (pa, ca, rhoa, ma) = (
        _mm256_set1_pd(a.p_rho2),
        _mm256_set1_pd(a.c),
        _mm256_set1_pd(a.rho),
        _mm256_set1_pd(a.m),
    );
    // (eps h) h as the portable `eps * h[j] * h[j]`
    let eps_hh = _mm256_set1_pd(eps * h * h);
    let (vbeta, valpha) = (_mm256_set1_pd(beta), _mm256_set1_pd(alpha));
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let mut q = 0;
        while q < m {
            let l = o + q;
            let i = list.quad(l);
            // SAFETY: the list holds sorted indices (or 0) and every sorted array is padded
            // beyond them; TAIL_MASK has 2 LANES entries and LANES - m + q + 4 <= 2 LANES.
            unsafe {
                let (r, r2, inside) = quad_separation(&c, f.x, &i, LANES - m + q, vih, s2, zero);
                // the partners' records: [u_x u_y u_z m] and [p/rho^2 rho]
                let lo = record_quad(f.rec, &i);
                let (ps, rhos) = record_pair(f.rec, &i, REC_P_RHO2);
                let mut coef = _mm256_add_pd(pa, ps);
                if use_av {
                    let cs = gather4(f.c, &i);
                    let mut vr = zero;
                    for d in 0..3 {
                        let du = _mm256_sub_pd(u[d], lo[d]);
                        vr = _mm256_add_pd(vr, _mm256_mul_pd(du, r[d]));
                    }
                    let q2 = _mm256_add_pd(r2, eps_hh);
                    let c_ab = _mm256_mul_pd(half, _mm256_add_pd(ca, cs));
                    let rho_ab = _mm256_mul_pd(half, _mm256_add_pd(rhoa, rhos));
                    let hv = _mm256_mul_pd(vh, vr);
                    let pi = _mm256_div_pd(
                        _mm256_mul_pd(
                            hv,
                            _mm256_sub_pd(
                                _mm256_mul_pd(vbeta, hv),
                                _mm256_mul_pd(_mm256_mul_pd(valpha, c_ab), q2),
                            ),
                        ),
                        _mm256_mul_pd(_mm256_mul_pd(q2, q2), rho_ab),
                    );
                    coef = _mm256_add_pd(
                        coef,
                        _mm256_and_pd(pi, _mm256_cmp_pd::<_CMP_LT_OQ>(vr, zero)),
                    );
                }
                let fw = kernel.gradient_factor_inv_avx2(_mm256_sqrt_pd(r2), uniform_ih);
                let t = _mm256_and_pd(_mm256_mul_pd(fw, coef), inside);
                let tm = _mm256_mul_pd(t, lo[3]);
                for d in 0..3 {
                    let p = acc[d].as_mut_ptr().add(q);
                    _mm256_storeu_pd(
                        p,
                        _mm256_sub_pd(_mm256_loadu_pd(p), _mm256_mul_pd(r[d], tm)),
                    );
                }
                // the partner's share, in lane order (as the portable form): the products
                // r_d (t m_a) of the four lanes as vectors, (x, y) added as one 128-bit pair
                let w = _mm256_mul_pd(t, ma);
                let (s0, s1) = (_mm256_mul_pd(r[0], w), _mm256_mul_pd(r[1], w));
                let mut sz = [0.0f64; 4];
                _mm256_storeu_pd(sz.as_mut_ptr(), _mm256_mul_pd(r[2], w));
                // lanes 0, 2 and 1, 3 of (s0, s1)
                let (even, odd) = (_mm256_unpacklo_pd(s0, s1), _mm256_unpackhi_pd(s0, s1));
                let xy = [
                    _mm256_castpd256_pd128(even),
                    _mm256_castpd256_pd128(odd),
                    _mm256_extractf128_pd::<1>(even),
                    _mm256_extractf128_pd::<1>(odd),
                ];
                let share = |j: usize| {
                    let kb = i[j];
                    if kb >= out.wall_start {
                        return;
                    }
                    // SAFETY: as in `pressure_eval_half`; D == 3: three contiguous f64.
                    let b = *out.sorted.get_unchecked(kb) as usize;
                    let v = out.vector.get(b).as_mut_slice().as_mut_ptr();
                    _mm_storeu_pd(v, _mm_add_pd(_mm_loadu_pd(v), xy[j]));
                    *v.add(2) += sz[j];
                };
                let lanes = (m - q).min(4);
                share(0);
                if lanes > 1 {
                    share(1);
                }
                if lanes > 2 {
                    share(2);
                }
                if lanes > 3 {
                    share(3);
                }
            }
            q += 4;
        }
        o += LANES;
    }
    list.n = 0;
}

#[cfg(test)]
/// f32 slots of a [`PairRecord32`]: position relative to the record's origin (m, 3 slots).
const R32_X: usize = 0;
#[cfg(test)]
/// [`PairRecord32`] slots `R32_U..R32_U + 3`: velocity (m/s; as [`REC_U`]).
const R32_U: usize = 3;
#[cfg(test)]
/// [`PairRecord32`] slot: mass (kg).
const R32_M: usize = 6;
#[cfg(test)]
/// [`PairRecord32`] slot: `p / rho^2` (Pa m^6 kg^-2).
const R32_P_RHO2: usize = 7;
/// [`PairRecord32`] slot: apparent density eta (kg/m^3).
const R32_RHO: usize = 8;
#[cfg(test)]
/// [`PairRecord32`] slot: sound speed (m/s, eq 15).
const R32_C: usize = 9;

/// The mixed-precision grid-order record of the momentum pass (session 14's experiment, see
/// [`PairArrays::record32`]): 12 f32 `[x y z u_x u_y u_z m p/rho^2 | rho c - -]` (positions relative to an
/// origin near the centre of the particles, so that the rounding is at most ~6e-8 m for a
/// domain under 1 m from it), in the same 48-byte, 16-aligned slot as the [`PairRecord`] it
/// overwrites (the same allocation, no memory added): one 256-bit load per partner and an 8x8
/// transpose give the first eight fields, so the positions need no lane-by-lane gathers.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(16))]
struct PairRecord32([f32; 2 * REC_SLOTS]);

const _: () = assert!(
    std::mem::size_of::<PairRecord32>() == std::mem::size_of::<PairRecord>()
        && std::mem::align_of::<PairRecord32>() == std::mem::align_of::<PairRecord>()
);

#[cfg(test)]
/// The records of `rec` read as [`PairRecord32`]s (the same bytes).
fn records32(rec: &[PairRecord]) -> &[PairRecord32] {
    // SAFETY: both are plain `repr(C)` arrays of floats of the same size and alignment
    // (asserted above); every bit pattern is a valid f32.
    unsafe { std::slice::from_raw_parts(rec.as_ptr() as *const PairRecord32, rec.len()) }
}

#[cfg(test)]
/// The centre of the bounding box of the grid-order positions `x` (m; zero if empty): the
/// origin of the [`PairRecord32`] positions.
fn record32_origin(x: &[Vec<f64>; 3], n: usize) -> [f64; 3] {
    std::array::from_fn(|d| {
        let (lo, hi) = x[d][..n]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if lo <= hi {
            0.5 * (lo + hi)
        } else {
            0.0
        }
    })
}

#[cfg(test)]
/// Overwrites every f64 [`PairRecord`] of `rec` (its velocity, mass, `p/rho^2` and density
/// slots, the momentum pass's) in place with the [`PairRecord32`] of the same particle: the
/// grid-order position `x` relative to `origin` and the sound speed `c(k)` of grid index `k`
/// added, every field rounded to f32. The padding records stay zero.
fn convert_records32(
    exec: crate::config::Execution,
    x: &[Vec<f64>; 3],
    origin: [f64; 3],
    c: impl Fn(usize) -> f64 + Sync + Send,
    n: usize,
    rec: &mut [PairRecord],
) {
    fill_max(exec, &mut rec[..n], 0.0, |k, r| {
        let f = r.0;
        let mut o = [0.0f32; 2 * REC_SLOTS];
        for d in 0..3 {
            o[R32_X + d] = (x[d][k] - origin[d]) as f32;
            o[R32_U + d] = f[REC_U + d] as f32;
        }
        o[R32_M] = f[REC_M] as f32;
        o[R32_P_RHO2] = f[REC_P_RHO2] as f32;
        o[R32_RHO] = f[REC_RHO] as f32;
        o[R32_C] = c(k) as f32;
        // SAFETY: the same size and alignment (asserted with `PairRecord32`).
        *r = unsafe { std::mem::transmute::<PairRecord32, PairRecord>(PairRecord32(o)) };
        0.0
    });
}

#[cfg(test)]
/// The particle `a` at grid index `k` of the mixed-precision momentum pass: its f64 grid
/// position (phase 1 and the walk) and the other fields from its [`PairRecord32`] (so that
/// `a`'s share of each pair uses the same rounded mass as its partners' do).
fn particle32<const D: usize>(
    x: &[Vec<f64>; 3],
    h: &[f64],
    r: &PairRecord32,
    k: usize,
) -> PairParticle<D> {
    let r = &r.0;
    PairParticle {
        x: SVector::from_fn(|d, _| x[d][k]),
        u: SVector::from_fn(|d, _| r[R32_U + d] as f64),
        h: h[k],
        m: r[R32_M] as f64,
        rho: r[R32_RHO] as f64,
        p_rho2: r[R32_P_RHO2] as f64,
        c: r[R32_C] as f64,
    }
}

/// All ones in the first 8 lanes, then 8 zeros: the slice `8 - v..16 - v` keeps the first `v`
/// lanes of an octet.
const OCTET_VALID: [i32; 16] = [-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0];

/// [`pressure_eval_half_avx2`] in mixed precision (3D, uniform smoothing length; reached
/// only with [`PairArrays::record32`] set, i.e. from the test `mixed_momentum_pass`): the pair arithmetic of eq 24's pressure term and of `Pi_ab` in
/// eight f32 lanes (`vsqrtps`, `vdivps`, the f32 Wendland gradient factor) on the partners'
/// [`PairRecord32`]s, eight list entries at a time (one 256-bit load per partner and an 8x8
/// transpose); each pair's `g = (r_a - r_b) t` (f32) is widened to f64 and multiplied by
/// `m_b` into `a`'s lane sums and by `m_a` into `b`'s share, both accumulated in f64. The
/// pairs are those of the f64 phase 1 (the list); lanes beyond the list are masked. Both
/// shares of a pair come from the same f64 `g` and the same (f32-rounded) masses: the pair
/// forces `m_a m_b g` cancel to f64 rounding (eq 24's symmetric form). Empties the list.
///
/// # Safety
/// The CPU must support AVX2; `D == 3`; `f.record32` is set (`f.rec` holds
/// [`PairRecord32`]s); the contract of [`pressure_eval_half`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn pressure_eval_half_mixed_avx2<const D: usize, K: Kernel<D>>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut [[f64; LANES]; 3],
    out: &HalfTargets<'_, D>,
) {
    use std::arch::x86_64::*;
    debug_assert!(D == 3 && uniform_ih > 0.0);
    let origin = f.record32.unwrap_or_default();
    let rec = f.rec.as_ptr() as *const f32;
    let (alpha, beta, eps) = (av.alpha, av.beta, av.epsilon);
    let h = 1.0 / uniform_ih;
    let vh = _mm256_set1_ps(h as f32);
    let zero = _mm256_setzero_ps();
    let c = [
        _mm256_set1_ps((xd[0] - origin[0]) as f32),
        _mm256_set1_ps((xd[1] - origin[1]) as f32),
        _mm256_set1_ps((xd[2] - origin[2]) as f32),
    ];
    let u = [
        _mm256_set1_ps(a.u[0] as f32),
        _mm256_set1_ps(a.u[1] as f32),
        _mm256_set1_ps(a.u[2] as f32),
    ];
    let pa = _mm256_set1_ps(a.p_rho2 as f32);
    // Pi_ab = hv (beta hv - alpha c_ab q2) / (q2^2 rho_ab), c_ab = (c_a + c_b) / 2,
    // rho_ab = (rho_a + rho_b) / 2: the halves folded into the constants
    let (ca, rhoa) = (_mm256_set1_ps(a.c as f32), _mm256_set1_ps(a.rho as f32));
    let (vbeta2, valpha) = (
        _mm256_set1_ps((2.0 * beta) as f32),
        _mm256_set1_ps(alpha as f32),
    );
    let eps_hh = _mm256_set1_ps((eps * h * h) as f32);
    let ma = _mm256_set1_pd(a.m);
    let mut l = 0;
    while l < list.n {
        let v = (list.n - l).min(8);
        // SAFETY: the list holds sorted indices (or 0) and the records are padded beyond
        // them; 8 - v + 8 <= 16 = OCTET_VALID.len(); l + 8 <= COMPACT + LANES.
        unsafe {
            let ix: [usize; 8] = std::array::from_fn(|j| list.idx[l + j] as usize);
            let row = |j: usize| _mm256_loadu_ps(rec.add(ix[j] * 2 * REC_SLOTS));
            // the 8x8 transpose of [x y z u_x u_y u_z m p/rho^2]
            let (a0, a1, a2, a3) = (row(0), row(1), row(2), row(3));
            let (a4, a5, a6, a7) = (row(4), row(5), row(6), row(7));
            let (t0, t1) = (_mm256_unpacklo_ps(a0, a1), _mm256_unpackhi_ps(a0, a1));
            let (t2, t3) = (_mm256_unpacklo_ps(a2, a3), _mm256_unpackhi_ps(a2, a3));
            let (t4, t5) = (_mm256_unpacklo_ps(a4, a5), _mm256_unpackhi_ps(a4, a5));
            let (t6, t7) = (_mm256_unpacklo_ps(a6, a7), _mm256_unpackhi_ps(a6, a7));
            let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let x = [
                _mm256_permute2f128_ps::<0x20>(s0, s4),
                _mm256_permute2f128_ps::<0x20>(s1, s5),
                _mm256_permute2f128_ps::<0x20>(s2, s6),
            ];
            let ub = [
                _mm256_permute2f128_ps::<0x20>(s3, s7),
                _mm256_permute2f128_ps::<0x31>(s0, s4),
                _mm256_permute2f128_ps::<0x31>(s1, s5),
            ];
            let mb = _mm256_permute2f128_ps::<0x31>(s2, s6);
            let pb = _mm256_permute2f128_ps::<0x31>(s3, s7);
            let valid = _mm256_loadu_ps(OCTET_VALID.as_ptr().add(8 - v) as *const f32);
            let r = [
                _mm256_sub_ps(c[0], x[0]),
                _mm256_sub_ps(c[1], x[1]),
                _mm256_sub_ps(c[2], x[2]),
            ];
            let r2 = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(r[0], r[0]), _mm256_mul_ps(r[1], r[1])),
                _mm256_mul_ps(r[2], r[2]),
            );
            let mut coef = _mm256_add_ps(pa, pb);
            if use_av {
                // [rho c] of the eight partners: X = [q0 q1 | q4 q5], Y = [q2 q3 | q6 q7]
                let q = |j: usize| rec.add(ix[j] * 2 * REC_SLOTS + R32_RHO) as *const f64;
                let v01 = _mm_loadh_pd(_mm_load_sd(q(0)), q(1));
                let v23 = _mm_loadh_pd(_mm_load_sd(q(2)), q(3));
                let v45 = _mm_loadh_pd(_mm_load_sd(q(4)), q(5));
                let v67 = _mm_loadh_pd(_mm_load_sd(q(6)), q(7));
                let xx =
                    _mm256_castpd_ps(_mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(v01), v45));
                let yy =
                    _mm256_castpd_ps(_mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(v23), v67));
                let rhob = _mm256_shuffle_ps::<0x88>(xx, yy);
                let cb = _mm256_shuffle_ps::<0xDD>(xx, yy);
                let mut vr = _mm256_mul_ps(_mm256_sub_ps(u[0], ub[0]), r[0]);
                vr = _mm256_add_ps(vr, _mm256_mul_ps(_mm256_sub_ps(u[1], ub[1]), r[1]));
                vr = _mm256_add_ps(vr, _mm256_mul_ps(_mm256_sub_ps(u[2], ub[2]), r[2]));
                let q2 = _mm256_add_ps(r2, eps_hh);
                let hv = _mm256_mul_ps(vh, vr);
                // Pi_ab = hv (2 beta hv - alpha (c_a + c_b) q2) / (q2^2 (rho_a + rho_b))
                let pi = _mm256_div_ps(
                    _mm256_mul_ps(
                        hv,
                        _mm256_sub_ps(
                            _mm256_mul_ps(vbeta2, hv),
                            _mm256_mul_ps(_mm256_mul_ps(valpha, _mm256_add_ps(ca, cb)), q2),
                        ),
                    ),
                    _mm256_mul_ps(_mm256_mul_ps(q2, q2), _mm256_add_ps(rhoa, rhob)),
                );
                coef = _mm256_add_ps(
                    coef,
                    _mm256_and_ps(pi, _mm256_cmp_ps::<_CMP_LT_OQ>(vr, zero)),
                );
            }
            let fw = kernel.gradient_factor_inv_avx2_f32(_mm256_sqrt_ps(r2), uniform_ih);
            let t = _mm256_and_ps(_mm256_mul_ps(fw, coef), valid);
            // g = r t widened to f64: the low and high quads
            let g = [
                _mm256_mul_ps(r[0], t),
                _mm256_mul_ps(r[1], t),
                _mm256_mul_ps(r[2], t),
            ];
            let lo = |v: __m256| _mm256_cvtps_pd(_mm256_castps256_ps128(v));
            let hi = |v: __m256| _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v));
            let (mlo, mhi) = (lo(mb), hi(mb));
            let q = l % LANES;
            let mut gw = [[zero_pd(); 2]; 3];
            for d in 0..3 {
                let (gl, gh) = (lo(g[d]), hi(g[d]));
                let p = acc[d].as_mut_ptr().add(q);
                _mm256_storeu_pd(p, _mm256_sub_pd(_mm256_loadu_pd(p), _mm256_mul_pd(gl, mlo)));
                let p = p.add(4);
                _mm256_storeu_pd(p, _mm256_sub_pd(_mm256_loadu_pd(p), _mm256_mul_pd(gh, mhi)));
                gw[d] = [_mm256_mul_pd(gl, ma), _mm256_mul_pd(gh, ma)];
            }
            // the partners' shares m_a g, (x, y) as one 128-bit pair and z as a scalar
            for half in 0..2 {
                let (s0, s1) = (gw[0][half], gw[1][half]);
                let mut sz = [0.0f64; 4];
                _mm256_storeu_pd(sz.as_mut_ptr(), gw[2][half]);
                let (even, odd) = (_mm256_unpacklo_pd(s0, s1), _mm256_unpackhi_pd(s0, s1));
                let xy = [
                    _mm256_castpd256_pd128(even),
                    _mm256_castpd256_pd128(odd),
                    _mm256_extractf128_pd::<1>(even),
                    _mm256_extractf128_pd::<1>(odd),
                ];
                for j in 0..4 {
                    let lane = 4 * half + j;
                    let kb = ix[lane];
                    if lane >= v {
                        break;
                    }
                    if kb >= out.wall_start {
                        continue;
                    }
                    // SAFETY: as in `pressure_eval_half`; D == 3: three contiguous f64.
                    let b = *out.sorted.get_unchecked(kb) as usize;
                    let w = out.vector.get(b).as_mut_slice().as_mut_ptr();
                    _mm_storeu_pd(w, _mm_add_pd(_mm_loadu_pd(w), xy[j]));
                    *w.add(2) += sz[j];
                }
            }
        }
        l += 8;
    }
    list.n = 0;
}

/// A zero AVX2 f64 vector (for array initialisers).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn zero_pd() -> std::arch::x86_64::__m256d {
    // SAFETY: `_mm256_setzero_pd` needs AVX, implied by every caller's AVX2.
    unsafe { std::arch::x86_64::_mm256_setzero_pd() }
}

/// Phase 2 of the symmetric continuity sum (see [`pressure_eval_half`]): per pair
/// `m_b (u_a - u_b) . grad_a W_ab` to `a` and `m_a (u_a - u_b) . grad_a W_ab` to `b` (eq 23,
/// the same sign: `(u_b - u_a) . grad_b W_ba` is the same product); with `XSPH`, the eq 26
/// shares `-m_b (u_a - u_b) W_ab / rho_ab` (lane sums `xsph` hold the sum before the sign)
/// and `+m_a (u_a - u_b) W_ab / rho_ab`. Empties the list.
///
/// # Safety
/// As [`pressure_eval_half`].
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
unsafe fn continuity_eval_half<const D: usize, K: Kernel<D>, const XSPH: bool, const SIMD: u8>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    uniform_ih: f64,
    list: &mut CompactList,
    drho: &mut [f64; LANES],
    xsph: &mut [[f64; LANES]; 3],
    out: &HalfTargets<'_, D>,
) {
    #[cfg(target_arch = "x86_64")]
    if SIMD == SIMD_AVX2 && D == 3 && LANES == 16 && uniform_ih > 0.0 {
        // SAFETY: SIMD_AVX2 only in the AVX2 instantiations (detected CPU); the caller's
        // contract for the rest.
        unsafe {
            continuity_eval_half_avx2::<D, K, XSPH>(
                f, a, xd, kernel, uniform_ih, list, drho, xsph, out,
            )
        };
        return;
    }
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let idx = &list.idx[o..o + LANES];
        // SAFETY: see `pressure_eval_half`.
        let ((r, r2), (_, ih), ms) = unsafe {
            (
                compact_separation::<D>(f.x, xd, idx, m),
                compact_h(a.h, f.h, idx, uniform_ih),
                gather_rec(f.rec, idx, REC_M),
            )
        };
        let inside = chunk_inside(&r2, &ih);
        let mut du = [[0.0f64; LANES]; 3];
        let mut dot = [0.0f64; LANES];
        for d in 0..D {
            // SAFETY: as above.
            let vs = unsafe { gather_rec(f.rec, idx, REC_U + d) };
            for j in 0..LANES {
                du[d][j] = a.u[d] - vs[j];
                dot[j] += du[d][j] * r[d][j];
            }
        }
        let mut t = [0.0f64; LANES];
        let mut xw = [0.0f64; LANES];
        if XSPH {
            // SAFETY: as above.
            let rhos = unsafe { gather_rec(f.rec, idx, REC_RHO) };
            for j in 0..LANES {
                let (wk, fw) = kernel.value_and_gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
                // eq 26 over the fluid partners only
                xw[j] = if inside[j] & ((idx[j] as usize) < out.wall_start) {
                    2.0 * wk / (a.rho + rhos[j])
                } else {
                    0.0
                };
                t[j] = if inside[j] { fw * dot[j] } else { 0.0 };
            }
            for d in 0..D {
                for j in 0..LANES {
                    xsph[d][j] += du[d][j] * (xw[j] * ms[j]);
                }
            }
        } else {
            for j in 0..LANES {
                let fw = kernel.gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
                t[j] = if inside[j] { fw * dot[j] } else { 0.0 };
            }
        }
        for j in 0..LANES {
            drho[j] += t[j] * ms[j];
        }
        for j in 0..m {
            let kb = idx[j] as usize;
            if kb >= out.wall_start {
                continue;
            }
            // SAFETY: as in `pressure_eval_half`.
            unsafe {
                let b = *out.sorted.get_unchecked(kb) as usize;
                *out.scalar.get(b) += t[j] * a.m;
                if XSPH {
                    let w = xw[j] * a.m;
                    let v = out.vector.get(b);
                    for d in 0..D {
                        v[d] += du[d][j] * w;
                    }
                }
            }
        }
        o += LANES;
    }
    list.n = 0;
}

/// [`continuity_eval_half`] in AVX2 (3D, uniform smoothing length; see
/// [`pressure_eval_half_avx2`]): the same per-lane arithmetic in the same order, bitwise the
/// same lane sums and partner shares as the portable form.
///
/// # Safety
/// The CPU must support AVX2; `D == 3`; the contract of [`pressure_eval_half`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
unsafe fn continuity_eval_half_avx2<const D: usize, K: Kernel<D>, const XSPH: bool>(
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    xd: &[f64; 3],
    kernel: K,
    uniform_ih: f64,
    list: &mut CompactList,
    drho: &mut [f64; LANES],
    xsph: &mut [[f64; LANES]; 3],
    out: &HalfTargets<'_, D>,
) {
    use std::arch::x86_64::*;
    debug_assert!(D == 3 && uniform_ih > 0.0);
    let vih = _mm256_set1_pd(uniform_ih);
    let (zero, s2, two) = (
        _mm256_setzero_pd(),
        _mm256_set1_pd(SUPPORT2),
        _mm256_set1_pd(2.0),
    );
    let c = [
        _mm256_set1_pd(xd[0]),
        _mm256_set1_pd(xd[1]),
        _mm256_set1_pd(xd[2]),
    ];
    let u = [
        _mm256_set1_pd(a.u[0]),
        _mm256_set1_pd(a.u[1]),
        _mm256_set1_pd(a.u[2]),
    ];
    let (rhoa, ma) = (_mm256_set1_pd(a.rho), _mm256_set1_pd(a.m));
    let wall_start = _mm_set1_epi32(out.wall_start.min(i32::MAX as usize) as i32);
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let mut q = 0;
        while q < m {
            let l = o + q;
            let i = list.quad(l);
            // SAFETY: as in `pressure_eval_half_avx2`.
            unsafe {
                let (r, r2, inside) = quad_separation(&c, f.x, &i, LANES - m + q, vih, s2, zero);
                // the partners' [u_x u_y u_z m]
                let lo = record_quad(f.rec, &i);
                let ms = lo[3];
                let mut du = [zero; 3];
                let mut dot = zero;
                for d in 0..3 {
                    du[d] = _mm256_sub_pd(u[d], lo[d]);
                    dot = _mm256_add_pd(dot, _mm256_mul_pd(du[d], r[d]));
                }
                let t;
                let mut xw = zero;
                if XSPH {
                    let mut rs = [0.0f64; 4];
                    _mm256_storeu_pd(rs.as_mut_ptr(), _mm256_sqrt_pd(r2));
                    let mut wk = [0.0f64; 4];
                    let mut fw = [0.0f64; 4];
                    for j in 0..4 {
                        (wk[j], fw[j]) =
                            kernel.value_and_gradient_factor_inv_branchless(rs[j], uniform_ih);
                    }
                    // eq 26 over the fluid partners only
                    let iv = _mm_loadu_si128(list.idx.as_ptr().add(l) as *const __m128i);
                    let fluid =
                        _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpgt_epi32(wall_start, iv)));
                    let rhos = record_gather4(f.rec, &i, REC_RHO);
                    xw = _mm256_and_pd(
                        _mm256_div_pd(
                            _mm256_mul_pd(two, _mm256_loadu_pd(wk.as_ptr())),
                            _mm256_add_pd(rhoa, rhos),
                        ),
                        _mm256_and_pd(inside, fluid),
                    );
                    t = _mm256_and_pd(_mm256_mul_pd(_mm256_loadu_pd(fw.as_ptr()), dot), inside);
                    let xm = _mm256_mul_pd(xw, ms);
                    for d in 0..3 {
                        let p = xsph[d].as_mut_ptr().add(q);
                        _mm256_storeu_pd(
                            p,
                            _mm256_add_pd(_mm256_loadu_pd(p), _mm256_mul_pd(du[d], xm)),
                        );
                    }
                } else {
                    let fw = kernel.gradient_factor_inv_avx2(_mm256_sqrt_pd(r2), uniform_ih);
                    t = _mm256_and_pd(_mm256_mul_pd(fw, dot), inside);
                }
                let p = drho.as_mut_ptr().add(q);
                _mm256_storeu_pd(p, _mm256_add_pd(_mm256_loadu_pd(p), _mm256_mul_pd(t, ms)));
                // the partner's share, in lane order (as the portable form)
                let mut tb = [0.0f64; 4];
                _mm256_storeu_pd(tb.as_mut_ptr(), _mm256_mul_pd(t, ma));
                let mut wb = [0.0f64; 4];
                let mut ub = [[0.0f64; 4]; 3];
                if XSPH {
                    _mm256_storeu_pd(wb.as_mut_ptr(), _mm256_mul_pd(xw, ma));
                    for d in 0..3 {
                        _mm256_storeu_pd(ub[d].as_mut_ptr(), du[d]);
                    }
                }
                for j in 0..(m - q).min(4) {
                    let kb = i[j];
                    if kb >= out.wall_start {
                        continue;
                    }
                    // SAFETY: as in `pressure_eval_half`.
                    let b = *out.sorted.get_unchecked(kb) as usize;
                    *out.scalar.get(b) += tb[j];
                    if XSPH {
                        let v = out.vector.get(b);
                        for d in 0..3 {
                            v[d] += ub[d][j] * wb[j];
                        }
                    }
                }
            }
            q += 4;
        }
        o += LANES;
    }
    list.n = 0;
}

/// The symmetric momentum walk of the fluid particle `a` at sorted index `ka`: the fluid
/// partners after `a` in the grid order (the half shell, both shares) and every wall and
/// inflow partner (`a`'s share only: walls take no momentum) in one compact list through
/// [`pressure_eval_half`]. Returns `a`'s own lane sums, summed (m/s^2). `list` is the caller's
/// (one per slab), empty, and left empty.
///
/// # Safety
/// As [`pressure_eval_half`].
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
unsafe fn pressure_sum_half<const D: usize, K: Kernel<D>, const SIMD: u8>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    ka: usize,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    out: &HalfTargets<'_, D>,
    masks: &mut Vec<u16>,
    list: &mut CompactList,
    walk: &mut CellWalk,
) -> SVector<f64, D> {
    debug_assert_eq!(list.n, 0);
    let mut acc = [[0.0f64; LANES]; 3];
    let mut xd = [0.0f64; 3];
    for d in 0..D {
        xd[d] = a.x[d];
    }
    let mut cur = [0.0f64; 3];
    // a flush at a new image shift since the last recorded range (see `Phase1Masks`)
    let mut shifted = false;
    let mut base = [ka + 1, grid.wall_block_start()];
    // the rows of a's cell, shared with the particles before it in the same cell; fluid
    // ranges ending at or before a are left out (the half shell starts after a)
    grid.for_each_range_cached(
        walk,
        &a.x,
        a.h,
        Groups::All,
        ka + 1,
        |s, e, group, shift| {
            if *shift != cur {
                // SAFETY: the caller's contract.
                unsafe {
                    pressure_eval_half::<D, K, SIMD>(
                        f, a, &xd, kernel, av, use_av, uniform_ih, list, &mut acc, out,
                    )
                };
                cur = *shift;
                shifted = true;
                for d in 0..D {
                    xd[d] = a.x[d] - shift[d];
                }
            }
            // fluid partners after a (the half shell), every wall partner
            let mut s = if group == 0 { s.max(ka + 1) } else { s };
            while s < e {
                // one record per at most RANGE_CHUNKS chunks (the same chunks and flush points)
                let chunks = (e - s).div_ceil(LANES).min(RANGE_CHUNKS);
                let end = e.min(s + chunks * LANES);
                let b = base[group];
                if !shifted && chunks <= 8 && s >= b && s - b < 2048 {
                    masks.push(((chunks - 1) << 12 | group << 11 | (s - b)) as u16);
                } else {
                    let near = !shifted && s >= b && s - b < 1 << 16;
                    let flags = if shifted { RANGE_SHIFTED } else { 0 }
                        | if group == 1 { RANGE_WALL } else { 0 }
                        | if near { RANGE_NEAR } else { 0 };
                    masks.push(RANGE_LONG | flags | chunks as u16);
                    if near {
                        masks.push((s - b) as u16);
                    } else {
                        masks.push(s as u16);
                        masks.push((s >> 16) as u16);
                    }
                    if shifted {
                        for d in 0..3 {
                            let b = cur[d].to_bits();
                            for q in 0..4 {
                                masks.push((b >> (16 * q)) as u16);
                            }
                        }
                        shifted = false;
                    }
                }
                base[group] = s + (chunks - 1) * LANES;
                compact_range_recorded::<D, SIMD>(
                    f,
                    &xd,
                    a.h,
                    s,
                    end,
                    uniform_ih,
                    list,
                    |l| {
                        // SAFETY: the caller's contract.
                        unsafe {
                            pressure_eval_half::<D, K, SIMD>(
                                f, a, &xd, kernel, av, use_av, uniform_ih, l, &mut acc, out,
                            )
                        }
                    },
                    |m| masks.push(m),
                );
                s = end;
            }
        },
    );
    masks.push(RANGE_END);
    // SAFETY: the caller's contract.
    unsafe {
        pressure_eval_half::<D, K, SIMD>(
            f, a, &xd, kernel, av, use_av, uniform_ih, list, &mut acc, out,
        )
    };
    let mut sum = SVector::<f64, D>::zeros();
    for d in 0..D {
        sum[d] = acc[d].iter().sum();
    }
    sum
}

/// The symmetric continuity walk of the fluid particle `a` at sorted index `ka` (see
/// [`pressure_sum_half`]): returns `a`'s own continuity sum (kg m^-3 s^-1) and, with `XSPH`,
/// its own XSPH sum (m/s, fluid partners only). `list` as in [`pressure_sum_half`].
///
/// # Safety
/// As [`pressure_eval_half`].
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
unsafe fn continuity_sum_half<
    const D: usize,
    K: Kernel<D>,
    const XSPH: bool,
    const SIMD: u8,
    const REPLAY: bool,
>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    a: &PairParticle<D>,
    ka: usize,
    kernel: K,
    uniform_ih: f64,
    out: &HalfTargets<'_, D>,
    masks: &[u16],
    cursor: &mut usize,
    list: &mut CompactList,
) -> (f64, SVector<f64, D>) {
    debug_assert_eq!(list.n, 0);
    let mut drho = [0.0f64; LANES];
    let mut xsph = [[0.0f64; LANES]; 3];
    let mut xd = [0.0f64; 3];
    for d in 0..D {
        xd[d] = a.x[d];
    }
    if REPLAY {
        // the momentum pass's ranges and support masks (no walk, no separations)
        let mut base = [ka + 1, grid.wall_block_start()];
        loop {
            let head = masks[*cursor];
            *cursor += 1;
            if head == RANGE_END {
                break;
            }
            let (s, group, chunks) = if head & RANGE_LONG == 0 {
                let group = (head >> 11) as usize & 1;
                let s = base[group] + (head & 0x7ff) as usize;
                (s, group, (head >> 12) as usize + 1)
            } else if head & RANGE_NEAR != 0 {
                let group = (head & RANGE_WALL != 0) as usize;
                let s = base[group] + masks[*cursor] as usize;
                *cursor += 1;
                (s, group, (head & (RANGE_NEAR - 1)) as usize)
            } else {
                let group = (head & RANGE_WALL != 0) as usize;
                let s = masks[*cursor] as usize | (masks[*cursor + 1] as usize) << 16;
                *cursor += 2;
                (s, group, (head & (RANGE_NEAR - 1)) as usize)
            };
            base[group] = s + (chunks - 1) * LANES;
            if head & RANGE_LONG != 0 && head & RANGE_SHIFTED != 0 {
                // SAFETY: the caller's contract.
                unsafe {
                    continuity_eval_half::<D, K, XSPH, SIMD>(
                        f, a, &xd, kernel, uniform_ih, list, &mut drho, &mut xsph, out,
                    )
                };
                for d in 0..3 {
                    let mut b = 0u64;
                    for q in 0..4 {
                        b |= (masks[*cursor + 4 * d + q] as u64) << (16 * q);
                    }
                    if d < D {
                        xd[d] = a.x[d] - f64::from_bits(b);
                    }
                }
                *cursor += 12;
            }
            replay_range::<SIMD>(masks, cursor, s, s + chunks * LANES, list, |l| {
                // SAFETY: the caller's contract.
                unsafe {
                    continuity_eval_half::<D, K, XSPH, SIMD>(
                        f, a, &xd, kernel, uniform_ih, l, &mut drho, &mut xsph, out,
                    )
                }
            });
        }
    } else {
        let mut cur = [0.0f64; 3];
        grid.for_each_range(&a.x, a.h, Groups::All, |s, e, group, shift| {
            if *shift != cur {
                // SAFETY: the caller's contract.
                unsafe {
                    continuity_eval_half::<D, K, XSPH, SIMD>(
                        f, a, &xd, kernel, uniform_ih, list, &mut drho, &mut xsph, out,
                    )
                };
                cur = *shift;
                for d in 0..D {
                    xd[d] = a.x[d] - shift[d];
                }
            }
            let s = if group == 0 { s.max(ka + 1) } else { s };
            if s < e {
                compact_range::<D, SIMD>(f, &xd, a.h, s, e, uniform_ih, list, |l| {
                    // SAFETY: the caller's contract.
                    unsafe {
                        continuity_eval_half::<D, K, XSPH, SIMD>(
                            f, a, &xd, kernel, uniform_ih, l, &mut drho, &mut xsph, out,
                        )
                    }
                });
            }
        });
    }
    // SAFETY: the caller's contract.
    unsafe {
        continuity_eval_half::<D, K, XSPH, SIMD>(
            f, a, &xd, kernel, uniform_ih, list, &mut drho, &mut xsph, out,
        )
    };
    let mut x = SVector::<f64, D>::zeros();
    for d in 0..D {
        x[d] = -xsph[d].iter().sum::<f64>();
    }
    (drho.iter().sum(), x)
}

/// The symmetric momentum sums of eq 24 without the viscous stress (m/s^2) of every fluid
/// particle of the grid, into `out` (particle order, zeroed first; ghosts included): each
/// fluid-fluid pair evaluated once ([`pressure_sum_half`]), the slabs `slabs` of
/// [`NeighbourGrid::fluid_slabs`] run by [`for_each_slab`] (even slabs, then odd ones), so
/// that the sums are lock-free and their order of summation fixed: bitwise the same under
/// either policy, any thread count and every instruction set. `particle(k)` is the particle
/// at sorted index `k`. The support masks of phase 1 are kept in `masks` (one stream per
/// slab, [`Phase1Masks`]) for [`continuity_sums_symmetric`], except where phase 1 is blocked
/// ([`blocked_phase1`]) and `record` is false (the continuity pass then does its own blocked
/// phase 1): returns whether `masks` holds the records.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn pressure_sums_symmetric<const D: usize, K: Kernel<D>>(
    exec: crate::config::Execution,
    isa: Isa,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    slabs: &[usize],
    particle: impl Fn(usize) -> PairParticle<D> + Sync + Send,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
    out: &mut [SVector<f64, D>],
    masks: &mut Phase1Masks,
    record: bool,
) -> bool {
    let sorted = grid.sorted();
    assert!(out.len() >= sorted.len(), "one accumulator per particle");
    out.fill(SVector::zeros());
    masks
        .slabs
        .resize_with(slabs.len().saturating_sub(1), Vec::new);
    let streams = SlabAccumulators::new(&mut masks.slabs);
    let targets = HalfTargets {
        sorted,
        wall_start: grid.wall_block_start(),
        vector: SlabAccumulators::new(out),
        scalar: SlabAccumulators::new(&mut []),
    };
    /// # Safety
    /// The CPU must support AVX-512F; the slab discipline holds.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn v512<const D: usize, K: Kernel<D>>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        ka: usize,
        kernel: K,
        av: &crate::terms::ArtificialViscosity,
        use_av: bool,
        uniform_ih: f64,
        out: &HalfTargets<'_, D>,
        masks: &mut Vec<u16>,
        list: &mut CompactList,
        walk: &mut CellWalk,
    ) -> SVector<f64, D> {
        // SAFETY: the contract.
        unsafe {
            pressure_sum_half::<D, K, SIMD_AVX512>(
                grid, f, a, ka, kernel, av, use_av, uniform_ih, out, masks, list, walk,
            )
        }
    }
    /// # Safety
    /// The CPU must support AVX2; the slab discipline holds.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn v256<const D: usize, K: Kernel<D>>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        ka: usize,
        kernel: K,
        av: &crate::terms::ArtificialViscosity,
        use_av: bool,
        uniform_ih: f64,
        out: &HalfTargets<'_, D>,
        masks: &mut Vec<u16>,
        list: &mut CompactList,
        walk: &mut CellWalk,
    ) -> SVector<f64, D> {
        // SAFETY: the contract.
        unsafe {
            pressure_sum_half::<D, K, SIMD_AVX2>(
                grid, f, a, ka, kernel, av, use_av, uniform_ih, out, masks, list, walk,
            )
        }
    }
    let t = &targets;
    let streams = &streams;
    let blocked = blocked_phase1(isa, grid, uniform_ih);
    let record = record || !blocked;
    for_each_slab(exec, slabs, |slab, lo, hi| {
        // SAFETY: each slab runs once per call: its stream is written by this call only.
        let m = unsafe { streams.get(slab) };
        m.clear();
        // one compact list per slab (each walk leaves it empty): no 2 KB of zeros per walk
        let mut list = CompactList::new();
        let l = &mut list;
        // the walk's rows, built once per cell for its particles (consecutive in the slab)
        let mut walk = CellWalk::default();
        let w = &mut walk;
        // the cell blocks of the blocked phase 1 (AVX2, 3D, uniform h)
        let mut block = blocked.then(|| BlockScratch::<D>::new(uniform_ih));
        let mut k = lo;
        while k < hi {
            #[cfg(target_arch = "x86_64")]
            if let Some(sc) = block.as_mut() {
                let x = particle(k).x;
                let end = grid
                    .fluid_cell_end(&x, k)
                    .map_or(k + 1, |e| e.min(hi).min(k + BLOCK));
                // SAFETY: `blocked` holds only with AVX2 and POPCNT detected, 3D and uniform
                // h; the slab discipline as below.
                unsafe {
                    pressure_block_avx2(
                        grid,
                        f,
                        &particle,
                        k,
                        end - k,
                        kernel,
                        av,
                        use_av,
                        uniform_ih,
                        t,
                        m,
                        l,
                        w,
                        sc,
                        record,
                    )
                };
                if !record {
                    // the walks of declined particles recorded: not kept
                    m.clear();
                }
                k = end;
                continue;
            }
            let _ = &mut block;
            let a = particle(k);
            // SAFETY: `isa` was detected on this CPU; the particles of this slab and their
            // half shells (this slab and the next) are written by this call only
            // (`for_each_slab`); `k` is a sorted fluid index.
            unsafe {
                let own = match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => v512(grid, f, &a, k, kernel, av, use_av, uniform_ih, t, m, l, w),
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => v256(grid, f, &a, k, kernel, av, use_av, uniform_ih, t, m, l, w),
                    _ => pressure_sum_half::<D, K, SIMD_PORTABLE>(
                        grid, f, &a, k, kernel, av, use_av, uniform_ih, t, m, l, w,
                    ),
                };
                *t.vector.get(sorted[k] as usize) += own;
            }
            k += 1;
        }
    });
    record
}

/// The symmetric continuity sums of eq 23 (kg m^-3 s^-1, into `drho`) and, with `XSPH`, the
/// eq 26 sums over the fluid partners (m/s, into `xsph`) of every fluid particle of the grid
/// (particle order, zeroed first): see [`pressure_sums_symmetric`]. With `masks` (those that
/// [`pressure_sums_symmetric`] recorded on the same grid, positions and slabs) phase 1 is
/// rebuilt from them instead of testing the candidates: bitwise the same sums.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn continuity_sums_symmetric<const D: usize, K: Kernel<D>, const XSPH: bool>(
    exec: crate::config::Execution,
    isa: Isa,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    slabs: &[usize],
    particle: impl Fn(usize) -> PairParticle<D> + Sync + Send,
    kernel: K,
    uniform_ih: f64,
    drho: &mut [f64],
    xsph: &mut [SVector<f64, D>],
    masks: Option<&Phase1Masks>,
) {
    match masks {
        Some(m) => {
            assert_eq!(
                m.slabs.len(),
                slabs.len().saturating_sub(1),
                "one mask stream per slab"
            );
            continuity_sums_symmetric_with::<D, K, XSPH, true>(
                exec, isa, grid, f, slabs, particle, kernel, uniform_ih, drho, xsph, &m.slabs,
            )
        }
        None => continuity_sums_symmetric_with::<D, K, XSPH, false>(
            exec,
            isa,
            grid,
            f,
            slabs,
            particle,
            kernel,
            uniform_ih,
            drho,
            xsph,
            &[],
        ),
    }
}

/// [`continuity_sums_symmetric`], phase 1 from the mask streams `masks` (`REPLAY`) or tested.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn continuity_sums_symmetric_with<
    const D: usize,
    K: Kernel<D>,
    const XSPH: bool,
    const REPLAY: bool,
>(
    exec: crate::config::Execution,
    isa: Isa,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    slabs: &[usize],
    particle: impl Fn(usize) -> PairParticle<D> + Sync + Send,
    kernel: K,
    uniform_ih: f64,
    drho: &mut [f64],
    xsph: &mut [SVector<f64, D>],
    masks: &[Vec<u16>],
) {
    let sorted = grid.sorted();
    assert!(drho.len() >= sorted.len(), "one accumulator per particle");
    assert!(
        !XSPH || xsph.len() >= sorted.len(),
        "one XSPH sum per particle"
    );
    drho.fill(0.0);
    if XSPH {
        xsph.fill(SVector::zeros());
    }
    let targets = HalfTargets {
        sorted,
        wall_start: grid.wall_block_start(),
        vector: SlabAccumulators::new(if XSPH { xsph } else { &mut [] }),
        scalar: SlabAccumulators::new(drho),
    };
    /// # Safety
    /// The CPU must support AVX-512F; the slab discipline holds.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn v512<const D: usize, K: Kernel<D>, const XSPH: bool, const REPLAY: bool>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        ka: usize,
        kernel: K,
        uniform_ih: f64,
        out: &HalfTargets<'_, D>,
        masks: &[u16],
        cursor: &mut usize,
        list: &mut CompactList,
    ) -> (f64, SVector<f64, D>) {
        // SAFETY: the contract.
        unsafe {
            continuity_sum_half::<D, K, XSPH, SIMD_AVX512, REPLAY>(
                grid, f, a, ka, kernel, uniform_ih, out, masks, cursor, list,
            )
        }
    }
    /// # Safety
    /// The CPU must support AVX2; the slab discipline holds.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn v256<const D: usize, K: Kernel<D>, const XSPH: bool, const REPLAY: bool>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        a: &PairParticle<D>,
        ka: usize,
        kernel: K,
        uniform_ih: f64,
        out: &HalfTargets<'_, D>,
        masks: &[u16],
        cursor: &mut usize,
        list: &mut CompactList,
    ) -> (f64, SVector<f64, D>) {
        // SAFETY: the contract.
        unsafe {
            continuity_sum_half::<D, K, XSPH, SIMD_AVX2, REPLAY>(
                grid, f, a, ka, kernel, uniform_ih, out, masks, cursor, list,
            )
        }
    }
    let t = &targets;
    // phase 1 tested: blocked where it applies (see `pressure_sums_symmetric`)
    let blocked = !REPLAY && blocked_phase1(isa, grid, uniform_ih);
    for_each_slab(exec, slabs, |slab, lo, hi| {
        let m: &[u16] = if REPLAY { &masks[slab] } else { &[] };
        let mut cur = 0usize;
        let c = &mut cur;
        // one compact list per slab (see `pressure_sums_symmetric`)
        let mut list = CompactList::new();
        let l = &mut list;
        let mut walk = CellWalk::default();
        let mut block = blocked.then(|| BlockScratch::<D>::new(uniform_ih));
        let mut k = lo;
        while k < hi {
            #[cfg(target_arch = "x86_64")]
            if let Some(sc) = block.as_mut() {
                let x = particle(k).x;
                let end = grid
                    .fluid_cell_end(&x, k)
                    .map_or(k + 1, |e| e.min(hi).min(k + BLOCK));
                // SAFETY: as in `pressure_sums_symmetric`.
                unsafe {
                    continuity_block_avx2::<D, K, XSPH>(
                        grid,
                        f,
                        &particle,
                        k,
                        end - k,
                        kernel,
                        uniform_ih,
                        t,
                        l,
                        &mut walk,
                        sc,
                    )
                };
                k = end;
                continue;
            }
            let _ = (&mut block, &mut walk);
            let a = particle(k);
            // SAFETY: as in `pressure_sums_symmetric`.
            unsafe {
                let (own, own_x) = match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => {
                        v512::<D, K, XSPH, REPLAY>(grid, f, &a, k, kernel, uniform_ih, t, m, c, l)
                    }
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => {
                        v256::<D, K, XSPH, REPLAY>(grid, f, &a, k, kernel, uniform_ih, t, m, c, l)
                    }
                    _ => continuity_sum_half::<D, K, XSPH, SIMD_PORTABLE, REPLAY>(
                        grid, f, &a, k, kernel, uniform_ih, t, m, c, l,
                    ),
                };
                let i = sorted[k] as usize;
                *t.scalar.get(i) += own;
                if XSPH {
                    *t.vector.get(i) += own_x;
                }
            }
            k += 1;
        }
        assert!(
            !REPLAY || cur == m.len(),
            "slab {slab}: {cur} of {} phase-1 masks read (not the momentum pass's walk)",
            m.len()
        );
    });
}

/// Lane sums of [`wall_sums`]: `sum W`, `sum p W`, `sum r rho W`, `sum u W`, one accumulator
/// per lane of the compact-list chunks.
struct WallLanes {
    w: [f64; LANES],
    p: [f64; LANES],
    rr: [[f64; LANES]; 3],
    u: [[f64; LANES]; 3],
}

impl WallLanes {
    fn new() -> Self {
        Self {
            w: [0.0; LANES],
            p: [0.0; LANES],
            rr: [[0.0; LANES]; 3],
            u: [[0.0; LANES]; 3],
        }
    }

    /// The lanes added up, in lane order: `(sum W, sum p W, sum r rho W, sum u W)`.
    fn totals<const D: usize>(&self) -> (f64, f64, SVector<f64, D>, SVector<f64, D>) {
        let mut rr = SVector::<f64, D>::zeros();
        let mut u = SVector::<f64, D>::zeros();
        for d in 0..D {
            rr[d] = self.rr[d].iter().sum();
            u[d] = self.u[d].iter().sum();
        }
        (self.w.iter().sum(), self.p.iter().sum(), rr, u)
    }
}

/// A wall particle's position in the 3-lane layout of the pair loops (zero beyond D).
fn lane_position<const D: usize>(x: &SVector<f64, D>) -> [f64; 3] {
    let mut xd = [0.0f64; 3];
    for d in 0..D {
        xd[d] = x[d];
    }
    xd
}

/// Phase 2 of [`wall_sums`]: the kernel-weighted terms of the list entries (separations from
/// `xd = x_w - shift`) added to the lane sums; empties the list. The AVX2 form
/// ([`wall_eval_avx2`]) gives bitwise the same lane sums.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
fn wall_eval<
    const D: usize,
    K: Kernel<D>,
    const WITH_P: bool,
    const WITH_U: bool,
    const SIMD: u8,
>(
    f: &PairArrays<'_>,
    xd: &[f64; 3],
    hw: f64,
    kernel: K,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut WallLanes,
    record: Option<&mut WallStream>,
) {
    if list.n == 0 {
        return;
    }
    if let Some(r) = record {
        r.idx.extend_from_slice(&list.idx[..list.n]);
        r.idx.push(WALL_SEGMENT);
    }
    #[cfg(target_arch = "x86_64")]
    if SIMD == SIMD_AVX2 && D == 3 && LANES == 16 && uniform_ih > 0.0 {
        // SAFETY: SIMD_AVX2 only in the AVX2 instantiation (detected CPU); the list holds
        // sorted indices and the sorted arrays are padded beyond them.
        unsafe { wall_eval_avx2::<D, K, WITH_P, WITH_U>(f, xd, kernel, uniform_ih, list, acc) };
        return;
    }
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let idx = &list.idx[o..o + LANES];
        // SAFETY: the list holds indices of sorted particles (or 0), and every sorted array
        // is padded beyond them.
        let ((r, r2), (_, ih)) = unsafe {
            (
                compact_separation::<D>(f.x, xd, idx, m),
                compact_h(hw, f.h, idx, uniform_ih),
            )
        };
        let mut w = [0.0f64; LANES];
        for j in 0..LANES {
            let inside = r2[j] * ih[j] * ih[j] < SUPPORT2;
            let (wk, _) = kernel.value_and_gradient_factor_inv_branchless(r2[j].sqrt(), ih[j]);
            w[j] = if inside { wk } else { 0.0 };
        }
        for j in 0..LANES {
            acc.w[j] += w[j];
        }
        if WITH_P {
            // SAFETY: as above.
            let (ps, rhos) = unsafe {
                (
                    gather_rec(f.rec, idx, REC_P_RHO2),
                    gather_rec(f.rec, idx, REC_RHO),
                )
            };
            let mut rw = [0.0f64; LANES];
            for j in 0..LANES {
                acc.p[j] += ps[j] * w[j];
                rw[j] = rhos[j] * w[j];
            }
            for d in 0..D {
                for j in 0..LANES {
                    acc.rr[d][j] += r[d][j] * rw[j];
                }
            }
        }
        if WITH_U {
            for d in 0..D {
                // SAFETY: as above.
                let vs = unsafe { gather_rec(f.rec, idx, REC_U + d) };
                for j in 0..LANES {
                    acc.u[d][j] += vs[j] * w[j];
                }
            }
        }
        o += LANES;
    }
    list.n = 0;
}

/// [`wall_eval`] in AVX2 (3D, uniform smoothing length), four lanes at a time over the quads
/// holding list entries: the same per-lane arithmetic in the same order.
///
/// # Safety
/// The CPU must support AVX2; `D == 3`; the list holds sorted indices and the sorted arrays
/// are padded beyond them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::needless_range_loop)]
unsafe fn wall_eval_avx2<const D: usize, K: Kernel<D>, const WITH_P: bool, const WITH_U: bool>(
    f: &PairArrays<'_>,
    xd: &[f64; 3],
    kernel: K,
    uniform_ih: f64,
    list: &mut CompactList,
    acc: &mut WallLanes,
) {
    use std::arch::x86_64::*;
    let vih = _mm256_set1_pd(uniform_ih);
    let s2 = _mm256_set1_pd(SUPPORT2);
    let c = [
        _mm256_set1_pd(xd[0]),
        _mm256_set1_pd(xd[1]),
        _mm256_set1_pd(xd[2]),
    ];
    let add_to = |dst: &mut [f64; LANES], q: usize, v: __m256d| {
        // SAFETY: q + 4 <= LANES; AVX2 (the enclosing function's contract).
        unsafe {
            let p = dst.as_mut_ptr().add(q);
            _mm256_storeu_pd(p, _mm256_add_pd(_mm256_loadu_pd(p), v));
        }
    };
    let mut o = 0;
    while o < list.n {
        let m = (list.n - o).min(LANES);
        let mut q = 0;
        while q < m {
            let l = o + q;
            let i = list.quad(l);
            // SAFETY: the contract; TAIL_MASK has 2 LANES entries, LANES - m + q + 4 <= 2 LANES.
            unsafe {
                let r = [
                    _mm256_sub_pd(c[0], gather4(&f.x[0], &i)),
                    _mm256_sub_pd(c[1], gather4(&f.x[1], &i)),
                    _mm256_sub_pd(c[2], gather4(&f.x[2], &i)),
                ];
                let mut r2 = _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(r[0], r[0]), _mm256_mul_pd(r[1], r[1])),
                    _mm256_mul_pd(r[2], r[2]),
                );
                r2 = _mm256_add_pd(r2, _mm256_loadu_pd(TAIL_MASK.as_ptr().add(LANES - m + q)));
                let inside =
                    _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_mul_pd(_mm256_mul_pd(r2, vih), vih), s2);
                let mut rs = [0.0f64; 4];
                _mm256_storeu_pd(rs.as_mut_ptr(), _mm256_sqrt_pd(r2));
                let mut wk = [0.0f64; 4];
                for j in 0..4 {
                    wk[j] = kernel
                        .value_and_gradient_factor_inv_branchless(rs[j], uniform_ih)
                        .0;
                }
                let w = _mm256_and_pd(_mm256_loadu_pd(wk.as_ptr()), inside);
                add_to(&mut acc.w, q, w);
                if WITH_P {
                    // the pressure and density slots, adjacent
                    let (ps, rhos) = record_pair(f.rec, &i, REC_P_RHO2);
                    add_to(&mut acc.p, q, _mm256_mul_pd(ps, w));
                    let rw = _mm256_mul_pd(rhos, w);
                    for d in 0..3 {
                        add_to(&mut acc.rr[d], q, _mm256_mul_pd(r[d], rw));
                    }
                }
                if WITH_U {
                    let lo = record_quad(f.rec, &i);
                    for d in 0..3 {
                        add_to(&mut acc.u[d], q, _mm256_mul_pd(lo[d], w));
                    }
                }
            }
            q += 4;
        }
        o += LANES;
    }
    list.n = 0;
}

/// Kernel-weighted sums over the fluid neighbours `f` of a wall (or inflow) particle at `xw`
/// with smoothing length `hw` (m), for the Adami et al. (2012) extrapolation: `sum W_wf`
/// (m^-D), with `WITH_P` `sum p_f W_wf` (Pa m^-D) and `sum r_wf rho_f W_wf` (kg m^-2D+1 ...,
/// `r_wf = x_w - x_f`), with `WITH_U` `sum u_f W_wf` (m^(1-D)/s). The fluid fields are read in
/// grid order (`p` pressure, `rho` density rho = eta / phi, `v` velocity). A two-phase walk
/// as the pair sums: phase 1 ([`compact_range_from`], coincident particles kept) lists the
/// fluid candidates inside the support, phase 2 ([`wall_eval`]) weights them [`LANES`] at a
/// time, one accumulator per lane (every instruction set bitwise the same sums). With
/// `record` the entries and weights of every evaluated list go to the stream, then a
/// [`WALL_END`] ([`WallStream`]).
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn wall_sums<
    const D: usize,
    K: Kernel<D>,
    const WITH_P: bool,
    const WITH_U: bool,
    const SIMD: u8,
>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    xw: &SVector<f64, D>,
    hw: f64,
    kernel: K,
    uniform_ih: f64,
    mut record: Option<&mut WallStream>,
    walk: &mut CellWalk,
    list: &mut CompactList,
) -> (f64, f64, SVector<f64, D>, SVector<f64, D>) {
    debug_assert_eq!(list.n, 0);
    let mut acc = WallLanes::new();
    let mut xd = lane_position(xw);
    let mut cur = [0.0f64; 3];
    // r2 > -1 m^2: every candidate inside the support, a coincident one included
    let floor = -1.0;
    let visit = |s: usize, e: usize, _group: usize, shift: &[f64; 3]| {
        if *shift != cur {
            wall_eval::<D, K, WITH_P, WITH_U, SIMD>(
                f,
                &xd,
                hw,
                kernel,
                uniform_ih,
                list,
                &mut acc,
                record.as_deref_mut(),
            );
            cur = *shift;
            for d in 0..D {
                xd[d] = xw[d] - shift[d];
            }
            if let Some(r) = record.as_deref_mut() {
                r.idx.push(WALL_SHIFT);
                for v in shift {
                    let b = v.to_bits();
                    r.idx.extend_from_slice(&[b as u32, (b >> 32) as u32]);
                }
            }
        }
        compact_range_from::<D, SIMD>(
            f,
            &xd,
            hw,
            s,
            e,
            uniform_ih,
            floor,
            list,
            |l| {
                wall_eval::<D, K, WITH_P, WITH_U, SIMD>(
                    f,
                    &xd,
                    hw,
                    kernel,
                    uniform_ih,
                    l,
                    &mut acc,
                    record.as_deref_mut(),
                )
            },
            |_| {},
        );
    };
    // the rows of the wall particle's cell, shared with the particles before it there
    grid.for_each_range_cached(walk, xw, hw, Groups::Fluid, 0, visit);
    wall_eval::<D, K, WITH_P, WITH_U, SIMD>(
        f,
        &xd,
        hw,
        kernel,
        uniform_ih,
        list,
        &mut acc,
        record.as_deref_mut(),
    );
    if let Some(r) = record {
        r.idx.push(WALL_END);
    }
    acc.totals()
}

/// [`wall_sums`], compiled for AVX2 where the CPU has it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn wall_sums_dispatch<const D: usize, K: Kernel<D>, const WITH_P: bool, const WITH_U: bool>(
    avx2: bool,
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    xw: &SVector<f64, D>,
    hw: f64,
    kernel: K,
    uniform_ih: f64,
    record: Option<&mut WallStream>,
    walk: &mut CellWalk,
    list: &mut CompactList,
) -> (f64, f64, SVector<f64, D>, SVector<f64, D>) {
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn avx2_version<const D: usize, K: Kernel<D>, const P: bool, const U: bool>(
        grid: &NeighbourGrid<D>,
        f: &PairArrays<'_>,
        xw: &SVector<f64, D>,
        hw: f64,
        kernel: K,
        uniform_ih: f64,
        record: Option<&mut WallStream>,
        walk: &mut CellWalk,
        list: &mut CompactList,
    ) -> (f64, f64, SVector<f64, D>, SVector<f64, D>) {
        wall_sums::<D, K, P, U, SIMD_AVX2>(grid, f, xw, hw, kernel, uniform_ih, record, walk, list)
    }
    if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2.
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        unsafe {
            return avx2_version::<D, K, WITH_P, WITH_U>(
                grid, f, xw, hw, kernel, uniform_ih, record, walk, list,
            );
        }
    }
    wall_sums::<D, K, WITH_P, WITH_U, SIMD_PORTABLE>(
        grid, f, xw, hw, kernel, uniform_ih, record, walk, list,
    )
}

/// The Shepard sums of pass 7b (`sum W_wf`, m^-D, and `sum u_f W_wf`, m^(1-D)/s, `u` the
/// grid-order velocities of `f`) of the wall particle at `xw` (m) with smoothing length `hw`
/// (m), the next one of `stream` (from `*cursor`, advanced past its [`WALL_END`]): the compact
/// lists of the wall pass's walk on the same positions rebuilt from the record and evaluated
/// by the same phase 2 ([`wall_eval`]) with the same flush points and image shifts, so bitwise
/// the sums of [`wall_sums`]; compiled for AVX2 where the CPU has it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn wall_sums_replay<const D: usize, K: Kernel<D>>(
    avx2: bool,
    f: &PairArrays<'_>,
    xw: &SVector<f64, D>,
    hw: f64,
    kernel: K,
    uniform_ih: f64,
    stream: &[u32],
    cursor: &mut usize,
    list: &mut CompactList,
) -> (f64, SVector<f64, D>) {
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn replay<const D: usize, K: Kernel<D>, const SIMD: u8>(
        f: &PairArrays<'_>,
        xw: &SVector<f64, D>,
        hw: f64,
        kernel: K,
        uniform_ih: f64,
        stream: &[u32],
        cursor: &mut usize,
        list: &mut CompactList,
    ) -> (f64, SVector<f64, D>) {
        debug_assert_eq!(list.n, 0);
        let mut acc = WallLanes::new();
        let mut xd = lane_position(xw);
        let mut c = *cursor;
        loop {
            let i = stream[c];
            c += 1;
            match i {
                WALL_END => break,
                WALL_SEGMENT => wall_eval::<D, K, false, true, SIMD>(
                    f, &xd, hw, kernel, uniform_ih, list, &mut acc, None,
                ),
                WALL_SHIFT => {
                    for d in 0..3 {
                        let b = stream[c + 2 * d] as u64 | (stream[c + 2 * d + 1] as u64) << 32;
                        if d < D {
                            xd[d] = xw[d] - f64::from_bits(b);
                        }
                    }
                    c += 6;
                }
                _ => {
                    list.idx[list.n] = i;
                    list.n += 1;
                }
            }
        }
        *cursor = c;
        // the record ends every list with a segment: the list is empty again
        debug_assert_eq!(list.n, 0);
        let (w, _, _, u) = acc.totals::<D>();
        (w, u)
    }
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn avx2_version<const D: usize, K: Kernel<D>>(
        f: &PairArrays<'_>,
        xw: &SVector<f64, D>,
        hw: f64,
        kernel: K,
        uniform_ih: f64,
        stream: &[u32],
        cursor: &mut usize,
        list: &mut CompactList,
    ) -> (f64, SVector<f64, D>) {
        replay::<D, K, SIMD_AVX2>(f, xw, hw, kernel, uniform_ih, stream, cursor, list)
    }
    if avx2 {
        // SAFETY: the caller checked that the CPU has AVX2.
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        unsafe {
            return avx2_version::<D, K>(f, xw, hw, kernel, uniform_ih, stream, cursor, list);
        }
    }
    replay::<D, K, SIMD_PORTABLE>(f, xw, hw, kernel, uniform_ih, stream, cursor, list)
}

/// The velocity update of eq 21: the SPH sum already scaled by phi_a plus gravity (`accel`,
/// m/s^2), the velocity change of an external force over the step (`impulse`, m/s), and the drag
/// `-phi_a^2 mu K_a^-1 u^(n+1/2) / eta_a` taken implicitly, one small linear solve per particle:
/// `(I + dt phi^2 mu K^-1 / eta) u^(n+1/2) = u^(n-1/2) + dt accel + impulse`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn implicit_drag_kick<const D: usize>(
    u_old: &SVector<f64, D>,
    accel: &SVector<f64, D>,
    impulse: Option<&SVector<f64, D>>,
    porosity: f64,
    inverse_permeability: Option<&SMatrix<f64, D, D>>,
    drag_viscosity: f64,
    apparent_density: f64,
    dt: f64,
) -> SVector<f64, D> {
    let mut rhs = u_old + accel * dt;
    if let Some(j) = impulse {
        rhs += j;
    }
    let Some(inverse_permeability) = inverse_permeability else {
        return rhs;
    };
    if drag_viscosity > 0.0 && inverse_permeability.iter().any(|&k| k != 0.0) {
        let m = SMatrix::<f64, D, D>::identity()
            + inverse_permeability * (dt * porosity * porosity * drag_viscosity / apparent_density);
        match m.try_inverse() {
            Some(mi) => mi * rhs,
            None => rhs,
        }
    } else {
        rhs
    }
}

/// The momentum sum of [`pressure_sum_compact`], single-phase, with f32 pair arithmetic: the separations `r_ab` are formed in f64 from the
/// f64 positions (relative to the pair, so that rounding them to f32 keeps 7 significant digits
/// of `|r_ab| < 2h`), the kernel, the pressure and artificial-viscosity terms in f32, the lane
/// sums in f64. Kept for the precision measurement of the README's benchmark section (the
/// step itself uses [`pressure_sum_compact`]; test builds only).
#[cfg(test)]
#[inline(always)]
#[allow(clippy::needless_range_loop)] // per-axis / per-lane index loops
#[allow(clippy::too_many_arguments)]
fn pressure_sum_f32<const D: usize, K: Kernel<D>>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    x32: Option<&[Vec<f32>; 3]>,
    a: &PairParticle<D>,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
) -> SVector<f64, D> {
    let mut acc = [[0.0f64; LANES]; 3];
    let (alpha, beta, eps) = (av.alpha as f32, av.beta as f32, av.epsilon as f32);
    let (ua, pa, ca, rhoa) = (
        a.u.map(|x| x as f32),
        a.p_rho2 as f32,
        a.c as f32,
        a.rho as f32,
    );
    let support2 = SUPPORT2 as f32;
    grid.for_each_range(&a.x, a.h, Groups::All, |s, e, _group, shift| {
        let mut k = s;
        while k < e {
            let mut r = [[0.0f32; LANES]; 3];
            let mut r2 = [0.0f32; LANES];
            match x32 {
                // f32 positions: the separation in f32 too
                Some(x32) => {
                    for d in 0..D {
                        let xs = &x32[d][k..k + LANES];
                        let xd = (a.x[d] - shift[d]) as f32;
                        for j in 0..LANES {
                            r[d][j] = xd - xs[j];
                            r2[j] += r[d][j] * r[d][j];
                        }
                    }
                    let m = (e - k).min(LANES);
                    for j in m..LANES {
                        r2[j] = f32::INFINITY;
                    }
                }
                None => {
                    let (r64, r2_64) = chunk_separation(f.x, &a.x, shift, k, e);
                    for d in 0..D {
                        for j in 0..LANES {
                            r[d][j] = r64[d][j] as f32;
                        }
                    }
                    for j in 0..LANES {
                        r2[j] = r2_64[j] as f32;
                    }
                }
            }
            let (h64, ih64) = chunk_h(a.h, &f.h[k..k + LANES], uniform_ih);
            let mut h = [0.0f32; LANES];
            let mut ih = [0.0f32; LANES];
            let mut inside = [false; LANES];
            for j in 0..LANES {
                h[j] = h64[j] as f32;
                ih[j] = ih64[j] as f32;
                inside[j] = (r2[j] * ih[j] * ih[j] < support2) & (r2[j] > 0.0);
            }
            if !inside.iter().any(|&x| x) {
                k += LANES;
                continue;
            }
            let slot = |sl: usize| -> [f64; LANES] { std::array::from_fn(|j| f.rec[k + j].0[sl]) };
            let ms = slot(REC_M);
            let ps = slot(REC_P_RHO2);
            let mut coef = [0.0f32; LANES];
            for j in 0..LANES {
                coef[j] = pa + ps[j] as f32;
            }
            if use_av {
                let rhos = slot(REC_RHO);
                let cs = &f.c[k..k + LANES];
                let mut vr = [0.0f32; LANES];
                for d in 0..D {
                    let vs = slot(REC_U + d);
                    for j in 0..LANES {
                        vr[j] += (ua[d] - vs[j] as f32) * r[d][j];
                    }
                }
                for j in 0..LANES {
                    let q2 = r2[j] + eps * h[j] * h[j];
                    let c_ab = 0.5 * (ca + cs[j] as f32);
                    let rho_ab = 0.5 * (rhoa + rhos[j] as f32);
                    let hv = h[j] * vr[j];
                    let pi = hv * (beta * hv - alpha * c_ab * q2) / (q2 * q2 * rho_ab);
                    coef[j] += if vr[j] < 0.0 { pi } else { 0.0 };
                }
            }
            let mut w = [0.0f32; LANES];
            for j in 0..LANES {
                let fw = kernel.gradient_factor_inv_branchless_f32(r2[j].sqrt(), ih[j]);
                w[j] = if inside[j] {
                    fw * ms[j] as f32 * coef[j]
                } else {
                    0.0
                };
            }
            for d in 0..D {
                for j in 0..LANES {
                    acc[d][j] -= (r[d][j] * w[j]) as f64;
                }
            }
            k += LANES;
        }
    });
    let mut out = SVector::<f64, D>::zeros();
    for d in 0..D {
        out[d] = acc[d].iter().sum();
    }
    out
}

/// [`pressure_sum_f32`] compiled for AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(all(test, any(target_arch = "x86", target_arch = "x86_64")))]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn pressure_sum_f32_avx2<const D: usize, K: Kernel<D>>(
    grid: &NeighbourGrid<D>,
    f: &PairArrays<'_>,
    x32: Option<&[Vec<f32>; 3]>,
    a: &PairParticle<D>,
    kernel: K,
    av: &crate::terms::ArtificialViscosity,
    use_av: bool,
    uniform_ih: f64,
) -> SVector<f64, D> {
    pressure_sum_f32(grid, f, x32, a, kernel, av, use_av, uniform_ih)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ArtificialViscosity, Murnaghan};
    use nalgebra::Vector3;
    use std::time::Instant;

    /// The inviscid vectorised passes (wall pass, momentum, wall velocity, continuity with
    /// XSPH, in-place positions) give bitwise the same run sequentially and in parallel.
    #[test]
    fn inviscid_xsph_sequential_and_parallel_runs_are_identical() {
        let run = |exec| {
            let (p, mut c) = dam_break_3d(0.04);
            c.xsph_epsilon = 0.5;
            c.reorder_interval = 7;
            c.execution = exec;
            let mut sim = Simulation::new(p, c).unwrap();
            for _ in 0..25 {
                sim.step().unwrap();
            }
            sim
        };
        let a = run(crate::config::Execution::Sequential);
        let b = run(crate::config::Execution::Parallel);
        assert!(a.particles.fluid_count() > 100);
        assert_eq!(a.particles.position, b.particles.position);
        assert_eq!(a.particles.velocity, b.particles.velocity);
        assert_eq!(a.particles.density, b.particles.density);
        assert_eq!(a.particles.pressure, b.particles.pressure);
        assert_eq!(a.time(), b.time());
    }

    /// The continuity pass on the momentum pass's phase 1 (session 9) and pass 7b on the
    /// wall pass's lists (session 10) give bitwise the steps of their own phase 1: dam break
    /// with XSPH, sequential and parallel.
    #[test]
    fn shared_phase1_steps_are_bitwise_identical() {
        for exec in [
            crate::config::Execution::Sequential,
            crate::config::Execution::Parallel,
        ] {
            let run = |unshared: bool, unshared_walls: bool| {
                let (p, mut c) = dam_break_3d(0.02);
                c.execution = exec;
                c.xsph_epsilon = 0.3;
                assert!(c.continuity_wall_mirror);
                let mut sim = Simulation::new(p, c).unwrap();
                sim.scratch.unshared_phase1 = unshared;
                sim.scratch.unshared_wall_lists = unshared_walls;
                for _ in 0..4 {
                    sim.step().unwrap();
                }
                assert!(!sim.scratch.phase1.slabs.is_empty());
                let entries: usize = sim.scratch.wall_lists.iter().map(|l| l.idx.len()).sum();
                assert_eq!(
                    entries > 1000,
                    !unshared_walls,
                    "{entries} wall list entries"
                );
                sim
            };
            let a = run(false, false);
            for b in [run(true, false), run(false, true)] {
                assert_eq!(a.particles.position, b.particles.position, "{exec:?}");
                assert_eq!(a.particles.velocity, b.particles.velocity, "{exec:?}");
                assert_eq!(a.particles.density, b.particles.density, "{exec:?}");
                assert_eq!(a.particles.pressure, b.particles.pressure, "{exec:?}");
            }
        }
    }

    /// Pass 7b on the wall pass's lists, and the continuity pass on the momentum pass's
    /// records, give bitwise the steps of their own walks where the walks cross periodic
    /// images (the dam break made periodic along y, without its y walls; sequential).
    #[test]
    fn shared_wall_lists_with_periodic_images_are_bitwise_identical() {
        let run = |unshared: bool, unshared_walls: bool| {
            let (p0, mut c) = dam_break_3d(0.04);
            let mut p = Particles::<3>::new();
            for i in 0..p0.len() {
                let x = p0.position[i];
                if x[1] > 0.0 && x[1] < 0.67 {
                    let (rho, m, h) = (p0.density[i], p0.mass[i], p0.smoothing_length[i]);
                    p.push(p0.kind[i], x, p0.velocity[i], rho, m, h);
                }
            }
            // 17 layers of 0.04 m
            c.periodic[1] = Some((0.0, 0.68));
            c.xsph_epsilon = 0.3;
            let mut sim = Simulation::new(p, c).unwrap();
            sim.scratch.unshared_phase1 = unshared;
            sim.scratch.unshared_wall_lists = unshared_walls;
            for _ in 0..4 {
                sim.step().unwrap();
            }
            let shifts = sim
                .scratch
                .wall_lists
                .iter()
                .flat_map(|l| l.idx.iter())
                .filter(|&&i| i == WALL_SHIFT)
                .count();
            assert_eq!(
                shifts > 0,
                !unshared_walls,
                "{shifts} image shifts recorded"
            );
            sim
        };
        let a = run(false, false);
        for b in [run(true, false), run(false, true)] {
            assert_eq!(a.particles.position, b.particles.position);
            assert_eq!(a.particles.velocity, b.particles.velocity);
            assert_eq!(a.particles.density, b.particles.density);
            assert_eq!(a.particles.pressure, b.particles.pressure);
        }
    }

    /// The XSPH share of eq 23 in symmetric form (each fluid pair once, session 10) agrees
    /// with the gather form over the full shell to round-off (not bitwise: another order of
    /// summation), sequential and parallel, uniform and per-particle h, on the dam break after
    /// 3 steps of XSPH, the grid rebuilt on the current positions.
    #[test]
    fn symmetric_xsph_continuity_matches_the_gather_form() {
        for exec in [
            crate::config::Execution::Sequential,
            crate::config::Execution::Parallel,
        ] {
            let (p, mut c) = dam_break_3d(0.04);
            c.execution = exec;
            c.xsph_epsilon = 0.3;
            c.xsph_continuity = true;
            let mut sim = Simulation::new(p, c).unwrap();
            for _ in 0..3 {
                sim.step().unwrap();
            }
            let support = SUPPORT_FACTOR * sim.max_smoothing_length();
            let pr = &sim.particles;
            sim.grid
                .build_with(
                    &pr.position,
                    &pr.smoothing_length,
                    &pr.kind,
                    &GridLayout {
                        support,
                        cells_per_support: sim.config.cells_per_support,
                        periodic: &sim.config.periodic,
                        bounds: sim.config.domain.as_ref(),
                    },
                    exec,
                )
                .unwrap();
            let (grid, s) = (&sim.grid, &mut sim.scratch);
            fill_records(exec, grid.sorted(), &mut s.sorted_record, |i, r| {
                r[REC_M] = pr.mass[i];
                r[REC_RHO] = pr.density[i];
            });
            let eps = sim.config.xsph_epsilon;
            s.xsph_move = s.xsph.iter().map(|x| x * eps).collect();
            for (i, k) in pr.kind.iter().enumerate() {
                if *k != ParticleKind::Fluid {
                    s.xsph_move[i] = Vector3::zeros();
                }
            }
            for uniform_ih in [1.0 / (3f64.sqrt() * 0.04), 0.0] {
                let (mut sym, mut gather) = (Vec::new(), Vec::new());
                sim.xsph_continuity_sums(WendlandC2, uniform_ih, true, &mut sym);
                sim.xsph_continuity_sums(WendlandC2, uniform_ih, false, &mut gather);
                let (mut worst, mut largest, mut fluid) = (0.0f64, 0.0f64, 0);
                for (i, k) in sim.particles.kind.iter().enumerate() {
                    if *k == ParticleKind::Fluid {
                        fluid += 1;
                        worst = worst.max((sym[i] - gather[i]).abs());
                        largest = largest.max(gather[i].abs());
                    }
                }
                let rel = worst / largest;
                println!(
                    "{exec:?}, 1/h {uniform_ih:.1}: {fluid} fluid particles, largest XSPH share {largest:.3e} kg/m^3/s, difference {rel:.2e} relative"
                );
                assert!(largest > 1.0, "an XSPH share to compare: {largest:e}");
                assert!(rel < 1e-13, "symmetric XSPH share differs by {rel:.2e}");
            }
        }
    }

    /// The inputs of the pair sums for the fluid particle at sorted index `k` after a step.
    fn sorted_particle(sim: &Simulation<3>, c: &[f64], k: usize) -> PairParticle<3> {
        let r = &sim.scratch.sorted_record[k].0;
        let x = sim.grid.sorted_positions();
        PairParticle {
            x: Vector3::new(x[0][k], x[1][k], x[2][k]),
            u: Vector3::new(r[REC_U], r[REC_U + 1], r[REC_U + 2]),
            h: sim.grid.sorted_smoothing_lengths()[k],
            m: r[REC_M],
            rho: r[REC_RHO],
            p_rho2: r[REC_P_RHO2],
            c: c[k],
        }
    }

    /// The pair sums of particle `a`, the plain per-pair form (scalar, one pair at a time, the
    /// branching kernel forms and `ArtificialViscosity::pi_ab`): the independent reference of
    /// the two-phase sums. Returns (momentum sum of eq 24 without the viscous stress, m/s^2;
    /// continuity sum of eq 23, kg m^-3 s^-1; XSPH sum of eq 26 over fluid neighbours, m/s).
    fn reference_sums(
        grid: &NeighbourGrid<3>,
        f: &PairArrays<'_>,
        a: &PairParticle<3>,
        av: &ArtificialViscosity,
        uniform_ih: f64,
    ) -> (Vector3<f64>, f64, Vector3<f64>) {
        let kernel = WendlandC2;
        let (mut acc, mut drho, mut xsph) = (Vector3::zeros(), 0.0, Vector3::zeros());
        grid.for_each_range(&a.x, a.h, Groups::All, |s, e, group, shift| {
            for b in s..e {
                let xb = Vector3::new(
                    f.x[0][b] + shift[0],
                    f.x[1][b] + shift[1],
                    f.x[2][b] + shift[2],
                );
                let r_ab = a.x - xb;
                let r2 = r_ab.norm_squared();
                let (h, ih) = pair_h(a.h, f.h[b], uniform_ih);
                if r2 * ih * ih >= SUPPORT2 || r2 == 0.0 {
                    continue;
                }
                let r = r2.sqrt();
                let grad = r_ab * Kernel::<3>::gradient_factor_inv(&kernel, r, ih);
                let fb = &f.rec[b].0;
                let ub = Vector3::new(fb[REC_U], fb[REC_U + 1], fb[REC_U + 2]);
                let u_ab = a.u - ub;
                let (mb, rhob) = (fb[REC_M], fb[REC_RHO]);
                let pi = av.pi_ab(
                    u_ab.dot(&r_ab),
                    r2,
                    h,
                    0.5 * (a.c + f.c[b]),
                    0.5 * (a.rho + rhob),
                );
                acc -= grad * (mb * (a.p_rho2 + fb[REC_P_RHO2] + pi));
                drho += mb * u_ab.dot(&grad);
                if group == 0 {
                    let w = Kernel::<3>::value_inv(&kernel, r, ih);
                    xsph -= u_ab * (mb * w / (0.5 * (a.rho + rhob)));
                }
            }
        });
        (acc, drho, xsph)
    }

    /// The pair sums' inputs of `sim` (the grid-order records of its last step) with the
    /// sound speeds `c`.
    fn sorted_pair_arrays<'a>(sim: &'a Simulation<3>, c: &'a [f64]) -> PairArrays<'a> {
        PairArrays {
            x: sim.grid.sorted_positions(),
            h: sim.grid.sorted_smoothing_lengths(),
            rec: &sim.scratch.sorted_record,
            c,
            record32: None,
        }
    }

    /// The symmetric passes of the speed tests on one scene (sequential, Wendland C2, inviscid
    /// momentum with the artificial viscosity `av`, continuity without XSPH).
    struct SymmetricPasses<'a, P> {
        isa: Isa,
        grid: &'a NeighbourGrid<3>,
        ctx: &'a PairArrays<'a>,
        slabs: &'a [usize],
        particle: P,
        av: ArtificialViscosity,
        uniform_ih: f64,
    }

    impl<P: Fn(usize) -> PairParticle<3> + Sync + Send> SymmetricPasses<'_, P> {
        /// The symmetric momentum pass into `acc`, recording its phase 1 into `masks`.
        fn momentum(&self, acc: &mut [Vector3<f64>], masks: &mut Phase1Masks) {
            assert!(self.momentum_recorded(acc, masks, true));
        }

        /// The symmetric momentum pass into `acc`, its phase 1 into `masks` with `record`
        /// (see [`pressure_sums_symmetric`]): whether `masks` holds it.
        fn momentum_recorded(
            &self,
            acc: &mut [Vector3<f64>],
            masks: &mut Phase1Masks,
            record: bool,
        ) -> bool {
            pressure_sums_symmetric(
                crate::config::Execution::Sequential,
                self.isa,
                self.grid,
                self.ctx,
                self.slabs,
                &self.particle,
                WendlandC2,
                &self.av,
                true,
                self.uniform_ih,
                acc,
                masks,
                record,
            )
        }

        /// The symmetric continuity pass into `drho`, with its own phase 1 (`None`) or
        /// replaying the momentum pass's `masks`.
        fn continuity(&self, drho: &mut [f64], masks: Option<&Phase1Masks>) {
            continuity_sums_symmetric::<3, _, false>(
                crate::config::Execution::Sequential,
                self.isa,
                self.grid,
                self.ctx,
                self.slabs,
                &self.particle,
                WendlandC2,
                self.uniform_ih,
                drho,
                &mut [],
                masks,
            );
        }
    }

    /// On-CPU time of this thread (s), robust to the time slicing of a loaded machine.
    fn thread_cpu_seconds() -> f64 {
        // clock_gettime(CLOCK_THREAD_CPUTIME_ID): to the nanosecond (the scheduler's
        // /proc/thread-self/schedstat moves in ticks of a few milliseconds)
        #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
        {
            #[repr(C)]
            struct Timespec {
                tv_sec: i64,
                tv_nsec: i64,
            }
            unsafe extern "C" {
                fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
            }
            const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
            let mut t = Timespec {
                tv_sec: 0,
                tv_nsec: 0,
            };
            // SAFETY: a valid pointer to a timespec of the platform's layout (64-bit Linux).
            if unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0 {
                return t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9;
            }
        }
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
            .map_or_else(|| Instant::now().elapsed().as_secs_f64(), |ns| ns * 1e-9)
    }

    /// Largest differences of the two-phase pair sums from the per-pair reference
    /// ([`reference_sums`]) over the fluid of `sim` (after a step), relative to the largest
    /// reference value: (momentum, continuity, XSPH). Asserts that every instruction set gives
    /// bitwise the same two-phase sums.
    #[allow(clippy::needless_range_loop)]
    fn compare_pair_sums(sim: &Simulation<3>, uniform_ih: f64) -> (f64, f64, f64) {
        let n = sim.grid.sorted().len();
        // sound speeds varying per particle
        let c: Vec<f64> = (0..n + LANES).map(|k| 30.0 + (k % 7) as f64).collect();
        let ctx = sorted_pair_arrays(sim, &c);
        let av = ArtificialViscosity::new(0.1, 0.0);
        let isas = [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|&i| match i {
                Isa::Portable => true,
                Isa::Avx2 => have_avx2(),
                Isa::Avx512 => Isa::Avx512.supported(),
            })
            .collect::<Vec<_>>();
        let (mut da, mut dr, mut dx) = (0.0f64, 0.0f64, 0.0f64);
        let (mut ma, mut mr, mut mx) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..sim.grid.wall_block_start() {
            let a = sorted_particle(sim, &c, k);
            let (acc, drho, xsph) = reference_sums(&sim.grid, &ctx, &a, &av, uniform_ih);
            let mut first = None;
            for &isa in &isas {
                let acc2 =
                    pressure_sum_isa(isa, &sim.grid, &ctx, &a, WendlandC2, &av, true, uniform_ih);
                let (drho2, xsph2) = continuity_sum_isa::<3, _, true>(
                    isa, &sim.grid, &ctx, &a, WendlandC2, uniform_ih,
                );
                let (drho3, _) = continuity_sum_isa::<3, _, false>(
                    isa, &sim.grid, &ctx, &a, WendlandC2, uniform_ih,
                );
                dr = dr.max((drho3 - drho).abs());
                match first {
                    None => first = Some((acc2, drho2, xsph2)),
                    Some(f) => assert_eq!(f, (acc2, drho2, xsph2), "{isa:?} differs"),
                }
                da = da.max((acc2 - acc).norm());
                dr = dr.max((drho2 - drho).abs());
                dx = dx.max((xsph2 - xsph).norm());
            }
            ma = ma.max(acc.norm());
            mr = mr.max(drho.abs());
            mx = mx.max(xsph.norm());
        }
        // the symmetric (half-shell) sums, where the grid has slabs: every instruction set
        // and both policies bitwise equal, each particle's sums against the reference
        let mut slabs = Vec::new();
        if sim.grid.fluid_slabs(&mut slabs) {
            assert!(slabs.len() > 3, "{} slabs", slabs.len() - 1);
            let particle = |k: usize| sorted_particle(sim, &c, k);
            let mut first = None;
            for &isa in &isas {
                for exec in [
                    crate::config::Execution::Sequential,
                    crate::config::Execution::Parallel,
                ] {
                    let mut acc = vec![Vector3::zeros(); n];
                    let (mut drho, mut xsph) = (vec![0.0; n], vec![Vector3::zeros(); n]);
                    let (mut drho2, mut none) = (vec![0.0; n], Vec::new());
                    let mut masks = Phase1Masks::default();
                    assert!(pressure_sums_symmetric(
                        exec, isa, &sim.grid, &ctx, &slabs, particle, WendlandC2, &av, true,
                        uniform_ih, &mut acc, &mut masks, true,
                    ));
                    continuity_sums_symmetric::<3, _, true>(
                        exec, isa, &sim.grid, &ctx, &slabs, particle, WendlandC2, uniform_ih,
                        &mut drho, &mut xsph, None,
                    );
                    continuity_sums_symmetric::<3, _, false>(
                        exec, isa, &sim.grid, &ctx, &slabs, particle, WendlandC2, uniform_ih,
                        &mut drho2, &mut none, None,
                    );
                    // phase 1 shared: the momentum pass's masks give bitwise the same sums
                    assert!(masks.len() > 0);
                    let (mut drho_s, mut xsph_s) = (vec![0.0; n], vec![Vector3::zeros(); n]);
                    let mut drho2_s = vec![0.0; n];
                    continuity_sums_symmetric::<3, _, true>(
                        exec,
                        isa,
                        &sim.grid,
                        &ctx,
                        &slabs,
                        particle,
                        WendlandC2,
                        uniform_ih,
                        &mut drho_s,
                        &mut xsph_s,
                        Some(&masks),
                    );
                    continuity_sums_symmetric::<3, _, false>(
                        exec,
                        isa,
                        &sim.grid,
                        &ctx,
                        &slabs,
                        particle,
                        WendlandC2,
                        uniform_ih,
                        &mut drho2_s,
                        &mut none,
                        Some(&masks),
                    );
                    assert!(
                        drho_s == drho && xsph_s == xsph && drho2_s == drho2,
                        "{isa:?} {exec:?}: the shared phase 1 differs"
                    );
                    match &first {
                        None => first = Some((acc, drho, xsph, drho2)),
                        Some(f) => assert!(
                            f.0 == acc && f.1 == drho && f.2 == xsph && f.3 == drho2,
                            "{isa:?} {exec:?} differs"
                        ),
                    }
                }
            }
            let (acc, drho, xsph, drho2) = first.expect("one instruction set");
            let sorted = sim.grid.sorted();
            let (mut sa, mut sr, mut sx) = (0.0f64, 0.0f64, 0.0f64);
            for k in 0..sim.grid.wall_block_start() {
                let a = sorted_particle(sim, &c, k);
                let (ra, rr, rx) = reference_sums(&sim.grid, &ctx, &a, &av, uniform_ih);
                let i = sorted[k] as usize;
                sa = sa.max((acc[i] - ra).norm());
                sr = sr.max((drho[i] - rr).abs()).max((drho2[i] - rr).abs());
                sx = sx.max((xsph[i] - rx).norm());
            }
            println!(
                "symmetric sums ({} slabs): relative differences momentum {:.2e}, continuity {:.2e}, xsph {:.2e}",
                slabs.len() - 1,
                sa / ma,
                sr / mr,
                sx / mx
            );
            da = da.max(sa);
            dr = dr.max(sr);
            dx = dx.max(sx);
        }
        (da / ma, dr / mr, dx / mx)
    }

    /// The two-phase wall sums (Adami extrapolation of the wall pass, the Shepard velocity of
    /// pass 7b) agree with a plain per-pair sum to round-off on the dam break after 3 steps,
    /// the portable and AVX2 builds give bitwise the same sums and the same recorded lists,
    /// and the Shepard sums replayed from the wall pass's record ([`wall_sums_replay`]) are
    /// bitwise those of pass 7b's own walk.
    #[test]
    #[allow(clippy::needless_range_loop)] // per-sum index loops
    fn two_phase_wall_sums_match_the_per_pair_sums() {
        let (p, c) = dam_break_3d(0.02);
        let mut sim = Simulation::new(p, c).unwrap();
        for _ in 0..3 {
            sim.step().unwrap();
        }
        let g = &sim.grid;
        let s = &sim.scratch;
        let ctx = PairArrays {
            x: g.sorted_positions(),
            h: g.sorted_smoothing_lengths(),
            rec: &s.sorted_record,
            c: &[],
            record32: None,
        };
        let uniform_ih = 1.0 / (3f64.sqrt() * 0.02);
        let (x, h) = (ctx.x, ctx.h);
        let (mut worst, mut largest, mut walls) = ([0.0f64; 4], [0.0f64; 4], 0);
        let mut entries = 0usize;
        // one cell walk along the wall block (as the wall pass's chunks reuse theirs)
        let (mut walk, mut walk_avx2) = (CellWalk::default(), CellWalk::default());
        // one compact list for the cached, recorded and replayed sums (as the passes keep one
        // per chunk): entries past its length are earlier particles' indices
        let mut list = CompactList::new();
        for k in g.wall_block_start()..g.sorted().len() {
            let xw = Vector3::new(x[0][k], x[1][k], x[2][k]);
            if !g.near_fluid(&xw) {
                continue;
            }
            walls += 1;
            let got = wall_sums_dispatch::<3, _, true, true>(
                false,
                g,
                &ctx,
                &xw,
                h[k],
                WendlandC2,
                uniform_ih,
                None,
                &mut CellWalk::default(),
                &mut CompactList::new(),
            );
            // the cell walk's ranges: bitwise the same sums and record
            let mut s1 = WallStream::default();
            let cached = wall_sums_dispatch::<3, _, true, true>(
                false,
                g,
                &ctx,
                &xw,
                h[k],
                WendlandC2,
                uniform_ih,
                Some(&mut s1),
                &mut walk,
                &mut list,
            );
            assert_eq!(cached, got, "cell walk at sorted index {k}");
            // recorded as the wall pass does: the same sums, and the replay gives pass 7b's
            let mut stream = WallStream::default();
            let recorded = wall_sums_dispatch::<3, _, true, false>(
                false,
                g,
                &ctx,
                &xw,
                h[k],
                WendlandC2,
                uniform_ih,
                Some(&mut stream),
                &mut CellWalk::default(),
                &mut CompactList::new(),
            );
            assert_eq!(
                (recorded.0, recorded.1),
                (got.0, got.1),
                "at sorted index {k}"
            );
            assert_eq!(recorded.2, got.2, "at sorted index {k}");
            let mut cursor = 0;
            let replayed = wall_sums_replay::<3, _>(
                false,
                &ctx,
                &xw,
                h[k],
                WendlandC2,
                uniform_ih,
                &stream.idx,
                &mut cursor,
                &mut list,
            );
            assert_eq!(cursor, stream.idx.len(), "one wall particle's record");
            let own = wall_sums_dispatch::<3, _, false, true>(
                false,
                g,
                &ctx,
                &xw,
                h[k],
                WendlandC2,
                uniform_ih,
                None,
                &mut CellWalk::default(),
                &mut CompactList::new(),
            );
            assert_eq!(replayed, (own.0, own.3), "replay at sorted index {k}");
            assert_eq!(replayed, (got.0, got.3), "replay at sorted index {k}");
            assert_eq!(s1.idx, stream.idx, "cell-walk record at sorted index {k}");
            entries += stream.idx.len();
            if have_avx2() {
                let avx2 = wall_sums_dispatch::<3, _, true, true>(
                    true,
                    g,
                    &ctx,
                    &xw,
                    h[k],
                    WendlandC2,
                    uniform_ih,
                    None,
                    &mut CellWalk::default(),
                    &mut CompactList::new(),
                );
                assert_eq!(got, avx2, "AVX2 differs at sorted index {k}");
                let mut s2 = WallStream::default();
                wall_sums_dispatch::<3, _, true, false>(
                    true,
                    g,
                    &ctx,
                    &xw,
                    h[k],
                    WendlandC2,
                    uniform_ih,
                    Some(&mut s2),
                    &mut CellWalk::default(),
                    &mut CompactList::new(),
                );
                assert_eq!(s2.idx, stream.idx, "AVX2 record at sorted index {k}");
                let mut s3 = WallStream::default();
                let cached_avx2 = wall_sums_dispatch::<3, _, true, false>(
                    true,
                    g,
                    &ctx,
                    &xw,
                    h[k],
                    WendlandC2,
                    uniform_ih,
                    Some(&mut s3),
                    &mut walk_avx2,
                    &mut list,
                );
                assert_eq!(
                    s3.idx, stream.idx,
                    "AVX2 cell-walk record at sorted index {k}"
                );
                assert_eq!(
                    (cached_avx2.0, cached_avx2.1, cached_avx2.2),
                    (got.0, got.1, got.2),
                    "AVX2 cell walk at sorted index {k}"
                );
                let mut cursor = 0;
                let replayed_avx2 = wall_sums_replay::<3, _>(
                    true,
                    &ctx,
                    &xw,
                    h[k],
                    WendlandC2,
                    uniform_ih,
                    &stream.idx,
                    &mut cursor,
                    &mut list,
                );
                assert_eq!(replayed_avx2, replayed, "AVX2 replay at sorted index {k}");
            }
            // plain per-pair reference
            let (mut sw, mut sp, mut rr, mut su) = (0.0, 0.0, Vector3::zeros(), Vector3::zeros());
            g.for_each_range(&xw, h[k], Groups::Fluid, |s0, e, _, shift| {
                for b in s0..e {
                    let r = xw
                        - Vector3::new(x[0][b] + shift[0], x[1][b] + shift[1], x[2][b] + shift[2]);
                    let r2 = r.norm_squared();
                    if r2 * uniform_ih * uniform_ih >= SUPPORT2 {
                        continue;
                    }
                    let w = Kernel::<3>::value_inv(&WendlandC2, r2.sqrt(), uniform_ih);
                    let fb = &ctx.rec[b].0;
                    sw += w;
                    sp += fb[REC_P_RHO2] * w;
                    rr += r * (fb[REC_RHO] * w);
                    su += Vector3::new(fb[REC_U], fb[REC_U + 1], fb[REC_U + 2]) * w;
                }
            });
            let d = [
                (got.0 - sw).abs(),
                (got.1 - sp).abs(),
                (got.2 - rr).norm(),
                (got.3 - su).norm(),
            ];
            let m = [sw.abs(), sp.abs(), rr.norm(), su.norm()];
            for i in 0..4 {
                worst[i] = worst[i].max(d[i]);
                largest[i] = largest[i].max(m[i]);
            }
        }
        assert!(walls > 100, "{walls} walls near the fluid");
        println!("{entries} recorded entries (markers included) for {walls} walls");
        assert!(entries > 10 * walls, "{entries} recorded entries");
        for i in 0..4 {
            let rel = worst[i] / largest[i].max(f64::MIN_POSITIVE);
            println!("wall sum {i}: largest difference {rel:.2e} relative ({walls} walls)");
            assert!(rel < 1e-12, "wall sum {i}: {rel:.2e}");
        }
    }

    /// The two-phase pair sums (compact neighbour list, then the full interaction, 16 lane
    /// sums) agree with the plain per-pair sums to round-off, on the dam break (walls) and on
    /// a periodic box (image shifts, variable h), and every instruction set gives bitwise the
    /// same result.
    #[test]
    fn two_phase_pair_sums_match_the_per_pair_sums() {
        let (p, mut c) = dam_break_3d(0.04);
        c.xsph_epsilon = 0.5;
        let mut sim = Simulation::new(p, c).unwrap();
        for _ in 0..8 {
            sim.step().unwrap();
        }
        // uniform h (the fast path) and the general path (h per pair)
        for uniform_ih in [1.0 / (3f64.sqrt() * 0.04), 0.0] {
            let (da, dr, dx) = compare_pair_sums(&sim, uniform_ih);
            println!("dam break (uniform 1/h = {uniform_ih:.1} 1/m): relative differences momentum {da:.2e}, continuity {dr:.2e}, xsph {dx:.2e}");
            assert!(
                da < 1e-12 && dr < 1e-12 && dx < 1e-12,
                "{da:.2e} {dr:.2e} {dx:.2e}"
            );
        }

        // periodic box, perturbed lattice, swirling flow, variable h
        let dp = 0.01;
        let eos = Murnaghan::with_sound_speed(1000.0, 0.0, 20.0, 7.0).unwrap();
        let mut p = Particles::<3>::new();
        let l = 12;
        let mut seed = 5u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for i in 0..l {
            for j in 0..l {
                for k in 0..l {
                    let x = Vector3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * dp
                        + Vector3::new(rnd(), rnd(), rnd()) * (0.2 * dp);
                    let u = Vector3::new((x[1] * 50.0).sin(), (x[2] * 50.0).cos(), rnd() * 0.1);
                    let rho = 1000.0 * (1.0 + 0.01 * rnd());
                    let h = 1.3 * dp * (1.0 + 0.1 * rnd());
                    p.push(ParticleKind::Fluid, x, u, rho, 1000.0 * dp.powi(3), h);
                }
            }
        }
        let mut c = SphConfig::new(eos);
        c.kernel = KernelKind::WendlandC2;
        c.xsph_epsilon = 0.3;
        c.execution = crate::config::Execution::Sequential;
        let side = l as f64 * dp;
        // periodic on every axis (gather form), then on x and y only with a free top and
        // bottom (symmetric sums across the x/y seams)
        for periodic_z in [true, false] {
            let mut c = c.clone();
            let z = if periodic_z { Some((0.0, side)) } else { None };
            c.periodic = [Some((0.0, side)), Some((0.0, side)), z];
            let mut sim = Simulation::new(p.clone(), c).unwrap();
            for _ in 0..3 {
                sim.step().unwrap();
            }
            let (da, dr, dx) = compare_pair_sums(&sim, 0.0);
            println!("periodic box (periodic z: {periodic_z}): relative differences momentum {da:.2e}, continuity {dr:.2e}, xsph {dx:.2e}");
            assert!(
                da < 1e-12 && dr < 1e-12 && dx < 1e-12,
                "{da:.2e} {dr:.2e} {dx:.2e}"
            );
        }
    }

    /// The two words of the blocked phase 1 give bitwise the same inside bits and the same
    /// list entries, in order, on windows of 1 to 64 candidates (random positions, some
    /// coincident, some exactly at the support threshold), and the bits are the support test
    /// of the per-pair sums.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn blocked_phase1_words_agree() {
        #[cfg(target_arch = "x86_64")]
        {
            if !(have_avx2() && have_popcnt()) {
                return;
            }
            let wide = Isa::Avx512.supported();
            let ih = 1.0 / (3f64.sqrt() * 0.01);
            let q_support = support_threshold(ih);
            let n = 4096;
            let mut seed = 0x2545f4914f6cdd1du64;
            let mut rnd = || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            let xa = [0.02, 0.03, 0.04];
            let mut x: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; n + LANES]);
            for i in 0..n {
                for d in 0..3 {
                    x[d][i] = xa[d] + (rnd() - 0.5) * 0.08;
                }
                match i % 97 {
                    0 => (0..3).for_each(|d| x[d][i] = xa[d]),
                    1 => {
                        x[0][i] = xa[0] - q_support.sqrt();
                        x[1][i] = xa[1];
                        x[2][i] = xa[2];
                    }
                    _ => {}
                }
            }
            let (mut words, mut entries) = (0, 0);
            let mut b = 0;
            while b + 64 <= n {
                let len = 1 + (rnd() * 64.0) as usize % 64;
                let be = b + len;
                let lo = b + (rnd() * len as f64) as usize % len;
                let hi = lo + 1 + (rnd() * (be - lo) as f64) as usize % (be - lo);
                let wm = (u64::MAX >> (64 - (hi - lo))) << (lo - b);
                let k = (rnd() * 100.0) as usize;
                let mut l2 = CompactList::new();
                let mut l5 = CompactList::new();
                // SAFETY: AVX2 and POPCNT detected; x readable 16 past n; the lists hold
                // k + 64 + 16 entries.
                let m2 = unsafe {
                    block_word_avx2(&x, &xa, q_support, b, be, wm, k, l2.idx.as_mut_ptr())
                };
                for i in b..be {
                    let q = (0..3).map(|d| (xa[d] - x[d][i]).powi(2)).sum::<f64>();
                    let want = i >= lo && i < hi && q > 0.0 && q * ih * ih < SUPPORT2;
                    assert_eq!(m2 >> (i - b) & 1 == 1, want, "candidate {i}, q = {q:e}");
                }
                let c = m2.count_ones() as usize;
                let want: Vec<u32> = (b..be)
                    .filter(|&i| m2 >> (i - b) & 1 == 1)
                    .map(|i| i as u32)
                    .collect();
                assert_eq!(&l2.idx[k..k + c], &want[..]);
                if wide {
                    // SAFETY: as above, AVX-512F detected.
                    let m5 = unsafe {
                        block_word_avx512(&x, &xa, q_support, b, be, wm, k, l5.idx.as_mut_ptr())
                    };
                    assert_eq!(m5, m2, "word at {b}");
                    assert_eq!(&l5.idx[k..k + c], &want[..]);
                }
                words += 1;
                entries += c;
                b = be;
            }
            assert!(
                words > 100 && entries > 100,
                "{words} words, {entries} entries"
            );
        }
    }

    /// The blocked phase 1 ([`block_phase1`]) gives every particle of a cell block exactly the
    /// compact list of its own half-shell walk (entries and order; `for_each_range`, fluid
    /// ranges clipped after the particle, then `compact_range` as the per-particle phase 1),
    /// or declines it (per-particle walk) where that walk would flush; and the symmetric
    /// passes through it give bitwise the sums and the phase-1 records of the per-particle
    /// phase 1 (the portable instruction set). Fixtures: the dam break at dp = 0.04 m (about
    /// 5 particles per cell, walls) and a dense box over a wall floor with h = 3.2 dp
    /// (cells of more than [`BLOCK`] particles, half shells of more than a list holds).
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn blocked_phase1_gives_the_per_particle_lists() {
        if !have_avx2() || !have_popcnt() {
            println!("no AVX2 or POPCNT: the blocked phase 1 is not used");
            return;
        }
        let dense = {
            let dp = 0.01;
            let eos = Murnaghan::with_sound_speed(1000.0, 0.0, 20.0, 7.0).unwrap();
            let mut p = Particles::<3>::new();
            let mut seed = 11u64;
            let mut rnd = || {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let (l, floor) = (16, 4);
            for i in 0..l {
                for j in 0..l {
                    for k in 0..l + floor {
                        let wall = k < floor;
                        let jitter = if wall { 0.0 } else { 0.2 * dp };
                        let x = Vector3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * dp
                            + Vector3::new(rnd(), rnd(), rnd()) * jitter;
                        let kind = if wall {
                            ParticleKind::Wall
                        } else {
                            ParticleKind::Fluid
                        };
                        let u = Vector3::new(rnd(), rnd(), rnd()) * 0.1;
                        p.push(kind, x, u, 1000.0, 1000.0 * dp.powi(3), 3.2 * dp);
                    }
                }
            }
            let mut c = SphConfig::new(eos);
            c.kernel = KernelKind::WendlandC2;
            c.execution = crate::config::Execution::Sequential;
            let mut sim = Simulation::new(p, c).unwrap();
            sim.step().unwrap();
            (sim, 1.0 / (3.2 * dp))
        };
        // the threshold of the support test: the same answer as the products on both sides
        for ih in [
            1.0 / (3f64.sqrt() * 0.04),
            1.0 / (3.2 * 0.01),
            1.0 / 3e-4,
            7.0,
        ] {
            let q = support_threshold(ih);
            let below = f64::from_bits(q.to_bits() - 1);
            assert!(
                q * ih * ih >= SUPPORT2 && below * ih * ih < SUPPORT2,
                "1/h = {ih}"
            );
            let mut seed = 3u64;
            for _ in 0..10_000 {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let x = q * (1.0 + ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1e-12);
                assert_eq!(x < q, x * ih * ih < SUPPORT2, "1/h = {ih}, q = {x:e}");
            }
        }
        let dam = (dam_break_3d_after(0.04, 3), 1.0 / (3f64.sqrt() * 0.04));
        for (name, (sim, uniform_ih)) in [("dam break", dam), ("dense box", dense)] {
            let g = &sim.grid;
            let n = g.sorted().len();
            let c: Vec<f64> = (0..n + LANES).map(|k| 30.0 + (k % 7) as f64).collect();
            let ctx = sorted_pair_arrays(&sim, &c);
            let fluid = g.wall_block_start();
            let mut walk = CellWalk::default();
            let mut sc = BlockScratch::<3>::new(uniform_ih);
            let (mut blocks, mut shared, mut full, mut ok_n, mut declined) = (0, 0, 0, 0, 0);
            let (mut entries_n, mut wall_entries, mut cut) = (0usize, 0usize, 0usize);
            let mut k = 0;
            while k < fluid {
                let end = g
                    .fluid_cell_end(&sorted_particle(&sim, &c, k).x, k)
                    .expect("a fluid particle in its cell")
                    .min(k + BLOCK);
                let np = end - k;
                for p in 0..np {
                    let a = sorted_particle(&sim, &c, k + p);
                    sc.xs[p] = a.x;
                    sc.hs[p] = a.h;
                }
                // SAFETY: AVX2 and POPCNT detected; 3D, uniform h, np <= BLOCK.
                let (ok, _) = unsafe {
                    block_phase1(g, &ctx, k, np, uniform_ih, &mut walk, &mut sc, false)
                        .expect("the particles of one cell share its walk table")
                };
                blocks += 1;
                shared += (np > 1) as usize;
                full += (np == BLOCK) as usize;
                for p in 0..np {
                    let ka = k + p;
                    let a = sorted_particle(&sim, &c, ka);
                    // the per-particle phase 1, its flushes appended in order
                    let (mut want, mut flushes, mut candidates) = (Vec::new(), 0, 0);
                    let mut list = CompactList::new();
                    let xd = [a.x[0], a.x[1], a.x[2]];
                    g.for_each_range(&a.x, a.h, Groups::All, |s, e, group, _| {
                        let s0 = if group == 0 { s.max(ka + 1) } else { s };
                        cut += (group == 0 && s < ka + 1 && s0 < e) as usize;
                        if s0 < e {
                            candidates += e - s0;
                            compact_range::<3, SIMD_AVX2>(
                                &ctx,
                                &xd,
                                a.h,
                                s0,
                                e,
                                uniform_ih,
                                &mut list,
                                |l| {
                                    want.extend_from_slice(&l.idx[..l.n]);
                                    l.n = 0;
                                    flushes += 1;
                                },
                            );
                        }
                    });
                    want.extend_from_slice(&list.idx[..list.n]);
                    let got = &sc.lists[p].idx[..sc.lists[p].n];
                    if ok & (1 << p) != 0 {
                        assert_eq!(flushes, 0, "{name}: particle {ka} flushed");
                        assert_eq!(got, &want[..], "{name}: particle {ka} of block at {k}");
                        ok_n += 1;
                        entries_n += want.len();
                        wall_entries += want.iter().filter(|&&b| b as usize >= fluid).count();
                    } else {
                        assert!(got.is_empty(), "{name}: a declined list is left empty");
                        // more candidates than a list holds, or a list that would flush
                        assert!(
                            candidates > COMPACT || want.len() > COMPACT - LANES,
                            "{name}: particle {ka} declined with {} entries of {candidates}",
                            want.len()
                        );
                        declined += 1;
                    }
                    sc.lists[p].n = 0;
                }
                k = end;
            }
            println!(
                "{name}: {fluid} fluid in {blocks} blocks ({shared} of several particles, {full} full), {ok_n} blocked lists ({:.1} entries each, {wall_entries} wall entries, {cut} ranges cut by the half shell), {declined} declined",
                entries_n as f64 / ok_n.max(1) as f64
            );
            assert!(shared > blocks / 2 && ok_n > 0 && wall_entries > 0 && cut > 0);
            if name == "dense box" {
                assert!(declined > 0, "a half shell longer than a list");
                assert!(full > 0, "cells of more than BLOCK particles");
            }

            // the passes: bitwise the per-particle (portable) sums and records
            let mut slabs = Vec::new();
            assert!(g.fluid_slabs(&mut slabs));
            let av = ArtificialViscosity::new(0.1, 0.0);
            let mut results = Vec::new();
            for isa in [Isa::Portable, Isa::Avx2] {
                let passes = SymmetricPasses {
                    isa,
                    grid: g,
                    ctx: &ctx,
                    slabs: &slabs,
                    particle: |k: usize| sorted_particle(&sim, &c, k),
                    av,
                    uniform_ih,
                };
                let mut acc = vec![Vector3::zeros(); n];
                let (mut drho, mut drho_r) = (vec![0.0; n], vec![0.0; n]);
                let mut masks = Phase1Masks::default();
                passes.momentum(&mut acc, &mut masks);
                passes.continuity(&mut drho, None);
                passes.continuity(&mut drho_r, Some(&masks));
                assert!(drho == drho_r, "{name} {isa:?}: the replay differs");
                results.push((acc, drho, masks.slabs));
            }
            assert!(results[0].2 == results[1].2, "{name}: the records differ");
            assert!(
                results[0].0 == results[1].0 && results[0].1 == results[1].1,
                "{name}: the blocked sums differ"
            );
        }
    }

    /// Candidate statistics of the walk on the reference 3D dam break (per fluid particle):
    /// `cargo test -p sph --release --lib walk_statistics -- --ignored --nocapture`.
    #[test]
    #[ignore]
    #[allow(clippy::needless_range_loop)]
    fn walk_statistics() {
        let dp = 0.01;
        let sim = dam_break_3d_after(dp, 1);
        let g = &sim.grid;
        let x = g.sorted_positions();
        let fluid = g.wall_block_start();
        let (mut ranges, mut cand, mut lanes, mut busy, mut inside) =
            (0usize, 0usize, 0usize, 0usize, 0usize);
        let mut busy_w = [0usize; 3];
        let support2 = (2.0 * 3f64.sqrt() * dp).powi(2);
        for k in 0..fluid {
            let xa = Vector3::new(x[0][k], x[1][k], x[2][k]);
            g.for_each_range(&xa, 3f64.sqrt() * dp, Groups::All, |s, e, _, _| {
                ranges += 1;
                cand += e - s;
                let mut q = s;
                while q < e {
                    lanes += LANES;
                    let mut any = 0;
                    for j in q..(q + LANES).min(e) {
                        let r2 = (0..3).map(|d| (xa[d] - x[d][j]).powi(2)).sum::<f64>();
                        if r2 < support2 && r2 > 0.0 {
                            any += 1;
                        }
                    }
                    if any > 0 {
                        busy += LANES;
                    }
                    inside += any;
                    q += LANES;
                }
                for (wi, w) in [4usize, 8, 16].into_iter().enumerate() {
                    let mut q = s;
                    while q < e {
                        let any = (q..(q + w).min(e)).any(|j| {
                            let r2 = (0..3).map(|d| (xa[d] - x[d][j]).powi(2)).sum::<f64>();
                            r2 < support2 && r2 > 0.0
                        });
                        if any {
                            busy_w[wi] += w;
                        }
                        q += w;
                    }
                }
            });
        }
        let f = fluid as f64;
        println!(
            "per fluid particle: {:.1} ranges, {:.1} candidates, {:.1} lanes, {:.1} lanes in chunks with a neighbour, {:.1} neighbours",
            ranges as f64 / f, cand as f64 / f, lanes as f64 / f, busy as f64 / f, inside as f64 / f
        );
        println!(
            "busy lanes for chunks of 4, 8, 16: {:.1} {:.1} {:.1}",
            busy_w[0] as f64 / f,
            busy_w[1] as f64 / f,
            busy_w[2] as f64 / f
        );
    }

    /// Candidates of a cluster-pair phase 1 on the reference 3D dam break (dp = 0.01 m) after
    /// one step: the support tests of the symmetric momentum walk per particle (its half-shell
    /// ranges, fluid clipped after it, and every wall range), in candidates and in AVX2 quads
    /// (a range's 16-chunks tested by quads up to its end), against those of one walk per
    /// cell testing every fluid particle of the cell against the union of their ranges
    /// (clipped after the cell's first particle): `cargo test -p sph --release --lib
    /// cluster_statistics -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn cluster_statistics() {
        let dp = 0.01;
        let sim = dam_break_3d_after(dp, 1);
        let g = &sim.grid;
        let x = g.sorted_positions();
        let fluid = g.wall_block_start();
        let pos = |k: usize| Vector3::new(x[0][k], x[1][k], x[2][k]);
        let h = 3f64.sqrt() * dp;
        let (mut own, mut own_quads, mut cluster, mut cells) = (0usize, 0usize, 0usize, 0usize);
        let mut k = 0;
        while k < fluid {
            let cell = g.cell_of(&pos(k));
            let mut end = k + 1;
            while end < fluid && g.cell_of(&pos(end)) == cell {
                end += 1;
            }
            let mut union: Vec<(usize, usize)> = Vec::new();
            for a in k..end {
                g.for_each_range(&pos(a), h, Groups::All, |s, e, group, _| {
                    let s0 = if group == 0 { s.max(a + 1) } else { s };
                    if s0 < e {
                        own += e - s0;
                        own_quads += (e - s0).div_ceil(LANES) * LANES / 4
                            - (LANES * (e - s0).div_ceil(LANES) - (e - s0)) / 4;
                    }
                    let s1 = if group == 0 { s.max(k + 1) } else { s };
                    if s1 < e {
                        union.push((s1, e));
                    }
                });
            }
            union.sort_unstable();
            let (mut covered, mut last) = (0usize, 0usize);
            for (s, e) in union {
                let s = s.max(last);
                if s < e {
                    covered += e - s;
                    last = e;
                }
            }
            cluster += (end - k) * covered;
            cells += 1;
            k = end;
        }
        let f = fluid as f64;
        println!(
            "{fluid} fluid particles in {cells} cells ({:.2} per cell): per-particle walks {:.1} candidates ({:.1} quads) per particle; cluster walks {:.1} target-candidate tests per particle ({:.2}x)",
            f / cells as f64,
            own as f64 / f,
            own_quads as f64 / f,
            cluster as f64 / f,
            cluster as f64 / own as f64
        );
    }

    /// Time of the two-phase pair sums on the reference 3D dam break (dp = 0.01 m) after 5
    /// steps, sequential, same inputs, best of 5 for each instruction set, with the walk alone
    /// and the walk with phase 1 alone:
    /// `cargo test -p sph --release --lib pair_sum_speed -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn pair_sum_speed() {
        let dp = 0.01;
        let sim = dam_break_3d_after(dp, 5);
        let n = sim.grid.sorted().len();
        let c: Vec<f64> = vec![34.31; n + LANES];
        let ctx = sorted_pair_arrays(&sim, &c);
        let av = ArtificialViscosity::new(0.1, 0.0);
        let uniform_ih = 1.0 / (3f64.sqrt() * dp);
        let fluid = sim.grid.wall_block_start();
        // on-CPU time of this thread (s), robust to the time slicing of a loaded machine
        let cpu = thread_cpu_seconds;
        let time = |f: &dyn Fn(usize) -> f64| {
            let mut best = f64::INFINITY;
            let mut sum = 0.0;
            for _ in 0..5 {
                let t = cpu();
                sum = (0..fluid).map(f).sum::<f64>();
                best = best.min(cpu() - t);
            }
            (best, sum)
        };
        let g = &sim.grid;
        let (t_w, _) = time(&|k| {
            let a = sorted_particle(&sim, &c, k);
            let mut n = 0usize;
            g.for_each_range(&a.x, a.h, Groups::All, |s, e, _, _| n += e - s);
            n as f64
        });
        /// Entries of the compact lists of `a`'s walk (phase 1 only).
        ///
        /// # Safety
        /// The CPU must support the instruction set `SIMD`.
        #[inline(always)]
        unsafe fn phase1<const SIMD: u8>(
            g: &NeighbourGrid<3>,
            ctx: &PairArrays<'_>,
            a: &PairParticle<3>,
            uniform_ih: f64,
        ) -> f64 {
            let mut list = CompactList::new();
            let mut n = 0usize;
            g.for_each_range(&a.x, a.h, Groups::All, |s, e, _, shift| {
                let xd = [a.x[0] - shift[0], a.x[1] - shift[1], a.x[2] - shift[2]];
                compact_range::<3, SIMD>(ctx, &xd, a.h, s, e, uniform_ih, &mut list, |l| {
                    n += l.n;
                    l.n = 0
                });
            });
            (n + list.n) as f64
        }
        /// # Safety
        /// The CPU must support AVX-512F.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,popcnt")]
        unsafe fn phase1_512(
            g: &NeighbourGrid<3>,
            ctx: &PairArrays<'_>,
            a: &PairParticle<3>,
            uniform_ih: f64,
        ) -> f64 {
            // SAFETY: the contract.
            unsafe { phase1::<SIMD_AVX512>(g, ctx, a, uniform_ih) }
        }
        /// # Safety
        /// The CPU must support AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,popcnt")]
        unsafe fn phase1_256(
            g: &NeighbourGrid<3>,
            ctx: &PairArrays<'_>,
            a: &PairParticle<3>,
            uniform_ih: f64,
        ) -> f64 {
            // SAFETY: the contract.
            unsafe { phase1::<SIMD_AVX2>(g, ctx, a, uniform_ih) }
        }
        let detected = Isa::detect();
        let isa = detected;
        let (t_1, n_1) = time(&|k| {
            let a = sorted_particle(&sim, &c, k);
            // SAFETY: each instruction set only when detected.
            unsafe {
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => phase1_512(g, &ctx, &a, uniform_ih),
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => phase1_256(g, &ctx, &a, uniform_ih),
                    _ => phase1::<SIMD_PORTABLE>(g, &ctx, &a, uniform_ih),
                }
            }
        });
        println!(
            "{fluid} fluid particles, {:.1} neighbours each: walk alone {t_w:.4} s, walk and phase 1 ({:?}) {t_1:.4} s",
            n_1 / fluid as f64,
            isa
        );
        for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
            if !isa.supported() {
                continue;
            }
            let (t_p, _) = time(&|k| {
                pressure_sum_isa(
                    isa,
                    g,
                    &ctx,
                    &sorted_particle(&sim, &c, k),
                    WendlandC2,
                    &av,
                    true,
                    uniform_ih,
                )[0]
            });
            let (t_c, _) = time(&|k| {
                continuity_sum_isa::<3, _, false>(
                    isa,
                    g,
                    &ctx,
                    &sorted_particle(&sim, &c, k),
                    WendlandC2,
                    uniform_ih,
                )
                .0
            });
            let mut slabs = Vec::new();
            let mut acc = vec![Vector3::zeros(); n];
            let mut drho = vec![0.0; n];
            let (t_sp, t_sc) = if g.fluid_slabs(&mut slabs) {
                let passes = SymmetricPasses {
                    isa,
                    grid: g,
                    ctx: &ctx,
                    slabs: &slabs,
                    particle: |k: usize| sorted_particle(&sim, &c, k),
                    av,
                    uniform_ih,
                };
                let mut best = (f64::INFINITY, f64::INFINITY);
                let mut masks = Phase1Masks::default();
                let mut best_shared = f64::INFINITY;
                for _ in 0..5 {
                    let t = cpu();
                    passes.momentum(&mut acc, &mut masks);
                    let t1 = cpu();
                    // the continuity pass with its own phase 1, then replaying the masks
                    passes.continuity(&mut drho, None);
                    let t2 = cpu();
                    passes.continuity(&mut drho, Some(&masks));
                    best = (best.0.min(t1 - t), best.1.min(t2 - t1));
                    best_shared = best_shared.min(cpu() - t2);
                }
                println!(
                    "{isa:?}: symmetric continuity with the momentum pass's phase 1 {best_shared:.4} s ({} masks, {:.1} B per fluid particle)",
                    masks.len(),
                    2.0 * masks.len() as f64 / g.wall_block_start() as f64
                );
                best
            } else {
                (f64::NAN, f64::NAN)
            };
            println!("two phase {isa:?}: momentum {t_p:.4} s, continuity {t_c:.4} s; symmetric: momentum {t_sp:.4} s, continuity {t_sc:.4} s");
        }
    }

    /// On-CPU time of one thread (best of 7) of the symmetric momentum pass (walk, phase 1,
    /// records, phase 2) and of the continuity pass replaying its records, and of the two
    /// passes without records (where phase 1 is blocked: the continuity pass with its own
    /// blocked phase 1; the same sums asserted), on the reference 3D
    /// dam break after 5 steps (detected instruction set, sequential), and a fingerprint of
    /// the bits of both passes' sums and of the records (equal fingerprints: bitwise the same
    /// sums and streams): `cargo test -p sph --release --lib symmetric_pass_speed -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn symmetric_pass_speed() {
        let dp = 0.01;
        let sim = dam_break_3d_after(dp, 5);
        let n = sim.grid.sorted().len();
        let c: Vec<f64> = vec![34.31; n + LANES];
        let ctx = sorted_pair_arrays(&sim, &c);
        let av = ArtificialViscosity::new(0.1, 0.0);
        let uniform_ih = 1.0 / (3f64.sqrt() * dp);
        let cpu = thread_cpu_seconds;
        let g = &sim.grid;
        let isa = Isa::detect();
        let mut slabs = Vec::new();
        assert!(g.fluid_slabs(&mut slabs));
        let passes = SymmetricPasses {
            isa,
            grid: g,
            ctx: &ctx,
            slabs: &slabs,
            particle: |k: usize| sorted_particle(&sim, &c, k),
            av,
            uniform_ih,
        };
        let mut acc = vec![Vector3::zeros(); n];
        let mut drho = vec![0.0; n];
        let mut masks = Phase1Masks::default();
        let (mut t_p, mut t_c) = (f64::INFINITY, f64::INFINITY);
        // the momentum pass without records (where phase 1 is blocked), the continuity pass
        // with its own phase 1
        let (mut acc_n, mut drho_n) = (vec![Vector3::zeros(); n], vec![0.0; n]);
        let mut masks_n = Phase1Masks::default();
        let (mut t_pn, mut t_cn) = (f64::INFINITY, f64::INFINITY);
        let mut recorded = true;
        let repeats = std::env::var("RESINFLOW_REPEATS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(7);
        for _ in 0..repeats {
            let t0 = cpu();
            passes.momentum(&mut acc, &mut masks);
            let t1 = cpu();
            passes.continuity(&mut drho, Some(&masks));
            let t2 = cpu();
            recorded = passes.momentum_recorded(&mut acc_n, &mut masks_n, false);
            let t3 = cpu();
            passes.continuity(&mut drho_n, None);
            let t4 = cpu();
            t_p = t_p.min(t1 - t0);
            t_c = t_c.min(t2 - t1);
            t_pn = t_pn.min(t3 - t2);
            t_cn = t_cn.min(t4 - t3);
        }
        assert!(
            acc_n == acc && drho_n == drho,
            "the sums without records differ"
        );
        println!(
            "without records ({}): symmetric momentum {t_pn:.4} s, continuity (own phase 1) {t_cn:.4} s",
            if recorded { "recorded all the same" } else { "none kept" }
        );
        // FNV-1a over the bits
        let mix = |hash: u64, x: u64| {
            x.to_le_bytes()
                .iter()
                .fold(hash, |h, &b| (h ^ b as u64).wrapping_mul(0x100000001b3))
        };
        let mut hash = 0xcbf29ce484222325u64;
        for v in &acc {
            for d in 0..3 {
                hash = mix(hash, v[d].to_bits());
            }
        }
        for r in &drho {
            hash = mix(hash, r.to_bits());
        }
        let sums = hash;
        for m in masks.slabs.iter().flatten() {
            hash = mix(hash, *m as u64);
        }
        println!(
            "{isa:?}, {} fluid: symmetric momentum {t_p:.4} s, continuity (replay) {t_c:.4} s; fingerprint sums {sums:016x}, with records {hash:016x} ({} words)",
            g.wall_block_start(),
            masks.len()
        );
    }

    /// CPU seconds per 20 steps of the reference 3D dam break (dp = 0.01 m, 2 threads), the
    /// symmetric pair sums against the gather form, alternately in one process (best of 3
    /// each), and the step's results of the two forms after 20 steps:
    /// `cargo test -p sph --release --lib symmetric_step_speed -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn symmetric_step_speed() {
        // RESINFLOW_UNSHARED_PHASE1=1: the continuity pass does its own phase 1 (the code
        // before session 9), for the A/B of the shared phase 1
        let unshared = std::env::var("RESINFLOW_UNSHARED_PHASE1").is_ok_and(|v| v == "1");
        println!(
            "continuity phase 1 shared with the momentum pass: {}",
            !unshared
        );
        let cpu = || {
            let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
            let f: Vec<f64> = s
                .rsplit_once(')')
                .map_or("", |r| r.1)
                .split_whitespace()
                .skip(11)
                .take(2)
                .filter_map(|x| x.parse().ok())
                .collect();
            f.iter().sum::<f64>() / 100.0
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        // RESINFLOW_XSPH_CONTINUITY=1: with the XSPH share of eq 23 (`xsph_continuity`)
        let xsph_continuity = std::env::var("RESINFLOW_XSPH_CONTINUITY").is_ok_and(|v| v == "1");
        println!("xsph_continuity: {xsph_continuity}");
        let run = |gather: bool| {
            let (p, mut c) = dam_break_3d(0.01);
            c.execution = crate::config::Execution::Parallel;
            c.xsph_continuity = xsph_continuity;
            let mut sim = Simulation::new(p, c).unwrap();
            sim.scratch.gather_only = gather;
            sim.scratch.unshared_phase1 = unshared;
            pool.install(|| sim.step().unwrap());
            let (t0, w0) = (cpu(), Instant::now());
            pool.install(|| {
                for _ in 0..20 {
                    sim.step().unwrap();
                }
            });
            (cpu() - t0, w0.elapsed().as_secs_f64(), sim)
        };
        let (mut best_s, mut best_g) = ((f64::INFINITY, 0.0), (f64::INFINITY, 0.0));
        let mut last = None;
        for _ in 0..3 {
            let (cs, ws, a) = run(false);
            let (cg, wg, b) = run(true);
            println!(
                "symmetric {cs:.2} CPU s ({:.2} steps/s), gather {cg:.2} CPU s ({:.2} steps/s)",
                20.0 / ws,
                20.0 / wg
            );
            if cs < best_s.0 {
                best_s = (cs, ws);
            }
            if cg < best_g.0 {
                best_g = (cg, wg);
            }
            last = Some((a, b));
        }
        let (a, b) = last.unwrap();
        let n = a.particles.len();
        let (mut dx, mut du) = (0.0f64, 0.0f64);
        for i in 0..n {
            dx = dx.max((a.particles.position[i] - b.particles.position[i]).norm());
            du = du.max((a.particles.velocity[i] - b.particles.velocity[i]).norm());
        }
        println!(
            "best: symmetric {:.2} CPU s per 20 steps, gather {:.2} (ratio {:.3}); after 20 steps largest differences: position {dx:.2e} m, velocity {du:.2e} m/s",
            best_s.0,
            best_g.0,
            best_s.0 / best_g.0
        );
        assert!(dx < 1e-9 && du < 1e-6, "{dx:.2e} m {du:.2e} m/s");
    }

    /// [`dam_break_3d`] after `steps` steps (sorted, scratch allocated), for the statistics and
    /// speed tests.
    fn dam_break_3d_after(dp: f64, steps: usize) -> Simulation<3> {
        let (p, c) = dam_break_3d(dp);
        let mut sim = Simulation::new(p, c).unwrap();
        for _ in 0..steps {
            sim.step().unwrap();
        }
        sim
    }

    /// The reference 3D dam break of the benchmarks at spacing `dp` (m), sequential.
    fn dam_break_3d(dp: f64) -> (Particles<3>, SphConfig<3>) {
        let h = 3f64.sqrt() * dp;
        let eos = Murnaghan::with_sound_speed(1000.0, 0.0, 34.31, 7.0).unwrap();
        let mut p = Particles::<3>::new();
        let (tank, column) = (Vector3::new(1.6, 0.67, 0.4), Vector3::new(0.4, 0.67, 0.3));
        let t = (2.0 * h / dp - 1e-9).ceil() * dp;
        let n = |l: f64| (l / dp).round() as usize;
        for i in 0..n(tank[0] + 2.0 * t) {
            for j in 0..n(tank[1] + 2.0 * t) {
                for k in 0..n(tank[2] + t) {
                    let x = Vector3::new(
                        -t + (i as f64 + 0.5) * dp,
                        -t + (j as f64 + 0.5) * dp,
                        -t + (k as f64 + 0.5) * dp,
                    );
                    let fluid = (0..3).all(|a| x[a] > 0.0 && x[a] < column[a]);
                    let inside = (0..2).all(|a| x[a] > 0.0 && x[a] < tank[a]) && x[2] > 0.0;
                    let (kind, rho) = if fluid {
                        (
                            ParticleKind::Fluid,
                            eos.density(1000.0 * 9.81 * (column[2] - x[2])),
                        )
                    } else if !inside {
                        (ParticleKind::Wall, 1000.0)
                    } else {
                        continue;
                    };
                    p.push(kind, x, SVector::zeros(), rho, rho * dp.powi(3), h);
                }
            }
        }
        let mut c = SphConfig::new(eos);
        c.kernel = KernelKind::WendlandC2;
        c.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
        c.cfl_factor = 0.2;
        c.gravity = Vector3::new(0.0, 0.0, -9.81);
        c.execution = crate::config::Execution::Sequential;
        (p, c)
    }

    /// The mixed-precision records and particle closure of `sim`'s last step (sound speeds
    /// `c`): the f64 records converted in place as a mixed-precision momentum pass would do,
    /// and their origin.
    fn mixed_records(sim: &Simulation<3>, c: &[f64]) -> (Vec<PairRecord>, [f64; 3]) {
        let n = sim.grid.sorted().len();
        let x = sim.grid.sorted_positions();
        let origin = record32_origin(x, n);
        let mut rec = sim.scratch.sorted_record.clone();
        convert_records32(
            crate::config::Execution::Sequential,
            x,
            origin,
            |k| c[k],
            n,
            &mut rec,
        );
        (rec, origin)
    }

    /// Session 14 (helper mixed), step 1: the symmetric momentum pass (walk, f64 phase 1,
    /// records, phase 2) with the mixed-precision phase 2 ([`pressure_eval_half_mixed_avx2`])
    /// against the f64 one on the reference 3D dam break after 5 steps (sound speeds varying
    /// per particle), one thread, on-CPU, best of 5 alternate samples of 4 passes; the largest
    /// difference of the accelerations from the f64 sums and from the per-pair reference,
    /// relative to the largest |a|: `cargo test -p sph --release --lib mixed_momentum_pass --
    /// --ignored --nocapture`. Not built for the runs (session 14: 1.08-1.21x on this pass, the
    /// brief asked >= 1.4x; README, Benchmarks, "Session 14 (helper mixed)").
    #[test]
    #[ignore]
    #[allow(clippy::needless_range_loop)]
    fn mixed_momentum_pass() {
        assert!(have_avx2(), "the measurement needs AVX2");
        let dp = 0.01;
        let sim = dam_break_3d_after(dp, 5);
        let n = sim.grid.sorted().len();
        let c: Vec<f64> = (0..n + LANES).map(|k| 30.0 + (k % 7) as f64).collect();
        let ctx = sorted_pair_arrays(&sim, &c);
        let (rec32, origin) = mixed_records(&sim, &c);
        let ctx32 = PairArrays {
            rec: &rec32,
            record32: Some(origin),
            ..sorted_pair_arrays(&sim, &c)
        };
        let r32 = records32(&rec32);
        let (x, h) = (
            sim.grid.sorted_positions(),
            sim.grid.sorted_smoothing_lengths(),
        );
        let av = ArtificialViscosity::new(0.1, 0.0);
        let uniform_ih = 1.0 / (3f64.sqrt() * dp);
        let g = &sim.grid;
        let mut slabs = Vec::new();
        assert!(g.fluid_slabs(&mut slabs));
        let passes = SymmetricPasses {
            isa: Isa::Avx2,
            grid: g,
            ctx: &ctx,
            slabs: &slabs,
            particle: |k: usize| sorted_particle(&sim, &c, k),
            av,
            uniform_ih,
        };
        let passes32 = SymmetricPasses {
            isa: Isa::Avx2,
            grid: g,
            ctx: &ctx32,
            slabs: &slabs,
            particle: |k: usize| particle32(x, h, &r32[k], k),
            av,
            uniform_ih,
        };
        let (mut acc, mut acc32) = (vec![Vector3::zeros(); n], vec![Vector3::zeros(); n]);
        let mut masks = Phase1Masks::default();
        let cpu = thread_cpu_seconds;
        let (mut t64, mut t32) = (f64::INFINITY, f64::INFINITY);
        let mut ratios = Vec::new();
        // each sample 4 passes (the on-CPU clock ticks in 4 ms here)
        for _ in 0..5 {
            let t0 = cpu();
            for _ in 0..4 {
                passes.momentum(&mut acc, &mut masks);
            }
            let t1 = cpu();
            for _ in 0..4 {
                passes32.momentum(&mut acc32, &mut masks);
            }
            let t2 = cpu();
            t64 = t64.min(0.25 * (t1 - t0));
            t32 = t32.min(0.25 * (t2 - t1));
            ratios.push((t1 - t0) / (t2 - t1));
        }
        let sorted = g.sorted();
        let fluid = g.wall_block_start();
        let (mut amax, mut d32, mut d64, mut d32r, mut rmax) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for k in 0..fluid {
            let i = sorted[k] as usize;
            let (reference, _, _) =
                reference_sums(g, &ctx, &sorted_particle(&sim, &c, k), &av, uniform_ih);
            amax = amax.max(acc[i].norm());
            rmax = rmax.max(reference.norm());
            d32 = d32.max((acc32[i] - acc[i]).norm());
            d64 = d64.max((acc[i] - reference).norm());
            d32r = d32r.max((acc32[i] - reference).norm());
        }
        println!(
            "{fluid} fluid, load {}: symmetric momentum pass f64 {t64:.4} s, mixed {t32:.4} s (best of 5: f64/mixed {:.3}; pair ratios {ratios:.3?}); largest |a| {amax:.3e} m/s^2 ({:.1} g); |a_mixed - a_f64| {:.2e} of the largest |a|; against the per-pair reference: mixed {:.2e}, f64 {:.2e}",
            std::fs::read_to_string("/proc/loadavg").unwrap_or_default().split_whitespace().next().unwrap_or("?"),
            t64 / t32,
            amax / 9.81,
            d32 / amax,
            d32r / rmax,
            d64 / rmax,
        );
        // measured 5.45e-6 (2026-12-24): f32 rounding of the positions (~3e-8 m at 0.8 m from
        // the origin against separations of 0.01-0.035 m) and of the fields; a wrong field,
        // lane or share gives O(1)
        assert!(d32 / amax < 2e-5, "mixed differs by {:.2e}", d32 / amax);
        assert!(
            d32r / rmax < 2e-5,
            "mixed differs from the reference by {:.2e}",
            d32r / rmax
        );
    }

    /// f64 vs f32 pair arithmetic of the momentum pass on the reference 3D dam break
    /// (dp = 0.01 m, Wendland, h = sqrt(3) dp, alpha = 0.1) after 5 steps, sequential, same
    /// inputs: prints the time ratio and the largest difference of the accelerations relative
    /// to gravity. `cargo test -p sph --release --lib f32_pair_arithmetic -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn f32_pair_arithmetic() {
        let dp = 0.01;
        let h = 3f64.sqrt() * dp;
        let sim = dam_break_3d_after(dp, 5);
        let uniform_ih = 1.0 / h;
        let s = &sim.scratch;
        let sound: Vec<f64> = vec![34.31; s.sorted_record.len()];
        let ctx = sorted_pair_arrays(&sim, &sound);
        let av = ArtificialViscosity::new(0.1, 0.0);
        let pp = &sim.particles;
        let fluid: Vec<usize> = (0..pp.len())
            .filter(|&i| pp.kind[i] == ParticleKind::Fluid)
            .collect();
        let particle = |a: usize| PairParticle {
            x: pp.position[a],
            u: pp.velocity[a],
            h,
            m: pp.mass[a],
            rho: pp.density[a],
            p_rho2: pp.pressure[a] / (pp.density[a] * pp.density[a]),
            c: 34.31,
        };
        assert!(have_avx2(), "the measurement needs AVX2");
        let x32: [Vec<f32>; 3] =
            std::array::from_fn(|d| ctx.x[d].iter().map(|&x| x as f32).collect());
        let (mut t64, mut t32, mut t32s) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let (mut max_diff, mut max_diff_s) = (0.0f64, 0.0f64);
        for _ in 0..3 {
            let start = Instant::now();
            let a32s: Vec<_> = fluid
                .iter()
                .map(|&a| unsafe {
                    pressure_sum_f32_avx2(
                        &sim.grid,
                        &ctx,
                        Some(&x32),
                        &particle(a),
                        WendlandC2,
                        &av,
                        true,
                        uniform_ih,
                    )
                })
                .collect();
            t32s = t32s.min(start.elapsed().as_secs_f64());
            let start = Instant::now();
            let a64: Vec<_> = fluid
                .iter()
                .map(|&a| {
                    pressure_sum_isa(
                        Isa::Avx2,
                        &sim.grid,
                        &ctx,
                        &particle(a),
                        WendlandC2,
                        &av,
                        true,
                        uniform_ih,
                    )
                })
                .collect();
            t64 = t64.min(start.elapsed().as_secs_f64());
            let start = Instant::now();
            let a32: Vec<_> = fluid
                .iter()
                .map(|&a| unsafe {
                    pressure_sum_f32_avx2(
                        &sim.grid,
                        &ctx,
                        None,
                        &particle(a),
                        WendlandC2,
                        &av,
                        true,
                        uniform_ih,
                    )
                })
                .collect();
            t32 = t32.min(start.elapsed().as_secs_f64());
            for ((x, y), z) in a64.iter().zip(&a32).zip(&a32s) {
                max_diff = max_diff.max((x - y).norm() / 9.81);
                max_diff_s = max_diff_s.max((x - z).norm() / 9.81);
            }
        }
        println!(
            "momentum pair sum over {} fluid particles: f64 {t64:.4} s; f32 arithmetic on f64 separations {t32:.4} s (f64/f32 time {:.3}, max |a64 - a32| / g = {max_diff:.2e}); f32 positions too {t32s:.4} s (f64/f32 time {:.3}, max |a64 - a32| / g = {max_diff_s:.2e})",
            fluid.len(),
            t64 / t32,
            t64 / t32s
        );
        assert!(
            max_diff < 1e-2,
            "f32 pair arithmetic differs by {max_diff:.2e} g"
        );
    }
}
