//! The coupled driver: one loop for particles, elements and contact with a single time step.
//!
//! See the crate docs for the step order.

use std::sync::Arc;
use std::time::Instant;

use contact::PenaltyContact;
use fem::{FeModel, FeSolver};
use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;
use sph::{Execution, ParticleKind, PorousMedium, Simulation};

use crate::error::{CoupledError, Side};
use crate::face_particles::FaceParticles;
use crate::gap::{GapBinding, GapPorousMedium};

/// Which particles are contact slaves (wall particles never are).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SlaveParticles {
    /// Fluid particles only (the default).
    #[default]
    Fluid,
    /// Fluid and inflow particles.
    FluidAndInflow,
}

/// What the FE faces receive from the particles in contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaceLoad {
    /// The pore pressure (the default): the face nodes receive the contact force divided by the
    /// particle's porosity `phi`. The particle's momentum equation (paper eq 14) carries only the
    /// fluid phase's share `phi grad p` of the pressure force, so the contact force that holds a
    /// particle at a face is the fluid phase's load `phi p`; the fibre bed transmits the rest,
    /// `(1 - phi) p`, to the face (Terzaghi: total stress = effective stress + pore pressure).
    /// The same as [`FaceLoad::FluidPhase`] for `phi = 1`.
    #[default]
    PorePressure,
    /// The contact force itself (`phi p` in a porous medium): the faces see only the fluid
    /// phase, as if the fibres carried nothing to them.
    FluidPhase,
}

/// Settings of a [`CoupledSimulation`] (plain data, SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledSettings {
    /// Contact slaves.
    pub slaves: SlaveParticles,
    /// Safety factor on the contact oscillator's stable step, in (0, 1] (default 0.9):
    /// `dt_contact = contact_safety * min(particle side, node side)`.
    pub contact_safety: f64,
    /// Upper bound of the coupled step, s (`None`: none).
    pub max_dt: Option<f64>,
    /// Refresh the gap-dependent porous media every this many steps (>= 1; default 1).
    pub gap_refresh_interval: u64,
    /// An FE node faster than this (m/s) stops the run as unstable (`None`: the SPH runaway
    /// speed `SphConfig::max_speed`).
    pub max_node_speed: Option<f64>,
    /// What the faces receive ([`FaceLoad::PorePressure`] by default).
    pub face_load: FaceLoad,
    /// Darcy drag on the resin's motion relative to the fibre bed of the gap media (default
    /// true): the bed relaxes with the gap ([`GapPorousMedium::fibre_velocity`]), and each
    /// fluid particle in a gap medium receives the force `m phi^2 mu K^-1 v_s / eta` that turns
    /// eq 14's drag on `u` into the drag on `u - v_s`. False: the fibres stay fixed (the drag
    /// on `u`), and the resin flowing across the skin to fill an opening gap is braked as if it
    /// crossed a fixed bed.
    pub fibre_drag: bool,
}

impl Default for CoupledSettings {
    fn default() -> Self {
        Self {
            slaves: SlaveParticles::Fluid,
            contact_safety: 0.9,
            max_dt: None,
            gap_refresh_interval: 1,
            max_node_speed: None,
            face_load: FaceLoad::PorePressure,
            fibre_drag: true,
        }
    }
}

impl CoupledSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), CoupledError> {
        let bad = |m: String| Err(CoupledError::InvalidInput(m));
        if !(self.contact_safety > 0.0 && self.contact_safety <= 1.0) {
            return bad(format!(
                "contact_safety must be in (0, 1], found {}",
                self.contact_safety
            ));
        }
        if let Some(dt) = self.max_dt {
            if !(dt.is_finite() && dt > 0.0) {
                return bad(format!("max_dt must be finite and > 0, found {dt} s"));
            }
        }
        if self.gap_refresh_interval == 0 {
            return bad("gap_refresh_interval must be >= 1, found 0".into());
        }
        if let Some(v) = self.max_node_speed {
            if !(v > 0.0) {
                return bad(format!("max_node_speed must be > 0, found {v} m/s"));
            }
        }
        Ok(())
    }
}

/// What one coupled step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoupledStepInfo {
    /// Completed coupled steps after this one.
    pub step: u64,
    /// Time after this step, s.
    pub time: f64,
    /// The step's time increment, s: `min(dt_sph, dt_fem, dt_contact, max_dt)`.
    pub dt: f64,
    /// SPH stable step (acoustic, viscous, body force) at the start of the step, s.
    pub dt_sph: f64,
    /// FE stable step, s.
    pub dt_fem: f64,
    /// Contact stable step times `contact_safety` (infinite without slaves), s.
    pub dt_contact: f64,
    /// Slave particles in contact.
    pub contact_pairs: usize,
    /// Largest penetration `thickness - d`, m.
    pub max_penetration: f64,
    /// Wall-clock seconds of the contact search and force assembly.
    pub seconds_contact: f64,
    /// Wall-clock seconds of the SPH step.
    pub seconds_sph: f64,
    /// Wall-clock seconds of the FE step.
    pub seconds_fem: f64,
    /// Wall-clock seconds of the gap-medium refresh and of sampling the porous medium at the
    /// particles (0 without porous media).
    pub seconds_gap: f64,
    /// True when the SPH side took a shorter step than predicted and the FE step was redone
    /// with it (rare: an inlet opening).
    pub fem_redone: bool,
}

/// Particles (`sph::Simulation`), elements (`fem::FeSolver`) and the penalty contact between
/// them, advanced together with one time step; optional gap-dependent porous media.
pub struct CoupledSimulation<const D: usize> {
    pub(crate) sph: Simulation<D>,
    pub(crate) fem: FeSolver<D>,
    pub(crate) fem_model: FeModel<D>,
    contact: PenaltyContact<D>,
    settings: CoupledSettings,
    pub(crate) gap: Option<GapPorousMedium<D>>,
    /// FE node positions of the last gap refresh (empty without gap media), m.
    pub(crate) gap_positions: Vec<SVector<f64, D>>,
    /// The SPH configuration's porous medium before any gap binding (the gap media's fallback).
    base_porous: Option<Arc<dyn PorousMedium<D>>>,
    pub(crate) previous_dt: f64,
    pub(crate) step: u64,
    /// Work arrays: slave indices and their positions, velocities and masses.
    slave_index: Vec<usize>,
    slave_position: Vec<SVector<f64, D>>,
    slave_velocity: Vec<SVector<f64, D>>,
    slave_mass: Vec<f64>,
    /// Face load factor of each slave, `1 / phi` ([`FaceLoad::PorePressure`]).
    slave_load: Vec<f64>,
    /// Boundary particles carried by FE faces (see [`crate::face_particles`]).
    face_particles: Option<FaceParticles<D>>,
    /// Work array: the fibre bed's share of the drag, (particle, force N).
    fibre_force: Vec<(usize, SVector<f64, D>)>,
    /// Gate edges that follow a free end of the faces ([`CoupledSimulation::follow_gates`]).
    gate_edges: Vec<GateEdge<D>>,
}

/// A gate (SPH inflow box) edge bound to a free end node of the FE faces: the exit spans from
/// the fixed edge `anchor` along `tangent` (unit, towards the node) to the node's position
/// projected on that line.
#[derive(Debug, Clone, Copy)]
struct GateEdge<const D: usize> {
    inlet: usize,
    node: usize,
    anchor: SVector<f64, D>,
    tangent: SVector<f64, D>,
}

impl<const D: usize> CoupledSimulation<D> {
    /// Couples a fresh SPH simulation (no step taken yet: the driver owns the leapfrog
    /// staggering), the FE model (the solver is built here; the model is kept to restore the FE
    /// state after a failed step) and a contact on a surface of that mesh.
    pub fn new(
        sph: Simulation<D>,
        fem_model: FeModel<D>,
        contact: PenaltyContact<D>,
        settings: CoupledSettings,
    ) -> Result<Self, CoupledError> {
        settings.validate()?;
        if sph.step_count() != 0 {
            return Err(CoupledError::InvalidInput(format!(
                "the SPH simulation must not have stepped before coupling (it did {} steps): the coupled driver owns the time staggering",
                sph.step_count()
            )));
        }
        let fem = FeSolver::new(fem_model.clone())?;
        if contact.surface().n_nodes() != fem.positions().len() {
            return Err(CoupledError::InvalidInput(format!(
                "the contact surface refers to a mesh of {} nodes, the FE model has {}",
                contact.surface().n_nodes(),
                fem.positions().len()
            )));
        }
        let base_porous = sph.config.porous.clone();
        Ok(Self {
            sph,
            fem,
            fem_model,
            contact,
            settings,
            gap: None,
            gap_positions: Vec::new(),
            base_porous,
            previous_dt: 0.0,
            step: 0,
            slave_index: Vec::new(),
            slave_position: Vec::new(),
            slave_velocity: Vec::new(),
            slave_mass: Vec::new(),
            slave_load: Vec::new(),
            face_particles: None,
            fibre_force: Vec::new(),
            gate_edges: Vec::new(),
        })
    }

    /// Binds boundary particles carried by FE faces ([`FaceParticles::seed`] appended them to
    /// the SPH particles before the SPH simulation was built): every step puts them at the
    /// deformed faces with the face velocity, and the faces receive their extrapolated
    /// pressure (pore pressure or fluid phase share, as [`CoupledSettings::face_load`]) on
    /// top of the penalty contact. Fails if the particles are not all among the SPH particles.
    pub fn set_face_particles(
        &mut self,
        face_particles: FaceParticles<D>,
    ) -> Result<(), CoupledError> {
        if let Some(&[a, b]) = face_particles
            .faces
            .iter()
            .find(|f| f.iter().any(|&n| n >= self.fem.positions().len()))
        {
            return Err(CoupledError::InvalidInput(format!(
                "boundary particle face [{a}, {b}] refers to nodes beyond the {} of the FE mesh",
                self.fem.positions().len()
            )));
        }
        if self.step != 0 {
            return Err(CoupledError::InvalidInput(format!(
                "boundary particles must be bound before the first step (step {})",
                self.step
            )));
        }
        face_particles.place(
            &mut self.sph.particles,
            self.fem.positions(),
            self.fem.velocities(),
        )?;
        // the particles move with the face: their mass joins the face nodes' (the added mass
        // of the resin layer; without it the light foam nodes, 20 times lighter than the
        // resin rows they carry, go unstable in the explicit partitioned step)
        for (node, mass) in face_particles.node_masses(&self.sph.particles) {
            self.fem_model.add_nodal_mass(node, mass)?;
        }
        self.fem = FeSolver::new(self.fem_model.clone())?;
        self.face_particles = Some(face_particles);
        Ok(())
    }

    /// Binds every SPH gate (2D inflow box) with an edge at a free end node of the boundary
    /// particles' faces (within half a particle spacing) to that node: from then on, every step
    /// sets the gate's exit to span from its other edge to the node's position projected on the
    /// gate's line, so that a face that lifts off the mould (the sandwich core at the gate) does
    /// not leave a strip of the opened gap beside the exit that the inflow box does not feed.
    /// The gate keeps `round(width / dp)` rows spread over its width and closes its layers to
    /// match ([`sph::Inlet::layer_spacing`]): the resin enters at Q with the lattice volume of
    /// its mass. Returns the number of gate edges bound (call after
    /// [`CoupledSimulation::set_face_particles`]).
    pub fn follow_gates(&mut self) -> usize {
        self.gate_edges.clear();
        let Some(fp) = &self.face_particles else {
            return 0;
        };
        if D != 2 {
            return 0;
        }
        let ends = fp.free_end_nodes();
        let x = self.fem.positions();
        for (j, inlet) in self.sph.config.inlets.iter().enumerate() {
            let sph::InletGeometry::Gate {
                exit_centre,
                face_half_axes,
                ..
            } = &inlet.geometry
            else {
                continue;
            };
            let Some(a) = face_half_axes.first() else {
                continue;
            };
            for sign in [1.0, -1.0] {
                let edge = exit_centre + a * sign;
                let anchor = exit_centre - a * sign;
                if let Some(&node) = ends
                    .iter()
                    .find(|&&n| (x[n] - edge).norm() <= 0.5 * inlet.spacing)
                {
                    let tangent = (edge - anchor).normalize();
                    self.gate_edges.push(GateEdge {
                        inlet: j,
                        node,
                        anchor,
                        tangent,
                    });
                    break;
                }
            }
        }
        self.place_gates();
        self.gate_edges.len()
    }

    /// Sets the bound gates' exits from the FE node positions (see
    /// [`CoupledSimulation::follow_gates`]).
    fn place_gates(&mut self) {
        let x = self.fem.positions();
        for g in &self.gate_edges {
            let edge = g.anchor + g.tangent * (x[g.node] - g.anchor).dot(&g.tangent);
            if let sph::InletGeometry::Gate {
                exit_centre,
                face_half_axes,
                ..
            } = &mut self.sph.config.inlets[g.inlet].geometry
            {
                *exit_centre = (g.anchor + edge) * 0.5;
                face_half_axes[0] = (edge - g.anchor) * 0.5;
            }
        }
    }

    /// The boundary particles carried by FE faces, if any.
    pub fn face_particles(&self) -> Option<&FaceParticles<D>> {
        self.face_particles.as_ref()
    }

    /// The fibre bed's share of the drag applied in the last step, (particle index, force N;
    /// N/m in 2D), `m phi^2 mu K^-1 v_s / eta` per fluid particle in a gap medium (see
    /// [`CoupledSettings::fibre_drag`]; empty when it is off or the bed is at rest). Read-only,
    /// for diagnostics of the face load balance.
    pub fn fibre_forces(&self) -> &[(usize, SVector<f64, D>)] {
        &self.fibre_force
    }

    /// Adds a gap-dependent porous medium (sampled now on the current FE positions and then at
    /// every refresh). Its fallback is the SPH configuration's medium at construction.
    pub fn add_gap_medium(&mut self, binding: GapBinding<D>) -> Result<(), CoupledError> {
        let medium = match &self.gap {
            Some(g) => g.with_binding(binding, self.fem.positions())?,
            None => GapPorousMedium::new(
                vec![binding],
                self.base_porous.clone(),
                self.fem.positions(),
            )?,
        };
        self.gap_positions = self.fem.positions().to_vec();
        self.install_gap(medium);
        Ok(())
    }

    /// Puts `medium` into the SPH configuration and samples it at every particle.
    fn install_gap(&mut self, medium: GapPorousMedium<D>) {
        self.sph.config.porous = Some(Arc::new(medium.clone()));
        self.gap = Some(medium);
        self.sample_porosity();
    }

    /// Samples the SPH configuration's porous medium at every particle, as the SPH step does
    /// first, so that the stable step predicted before the step is the one the SPH step takes.
    fn sample_porosity(&mut self) {
        let Some(medium) = self.sph.config.porous.clone() else {
            return;
        };
        let p = &mut self.sph.particles;
        p.enable_inverse_permeability();
        let sample = |((x, phi), kinv): ((&SVector<f64, D>, &mut f64), &mut SMatrix<f64, D, D>)| {
            let pr = medium.properties(x);
            *phi = pr.porosity.clamp(f64::MIN_POSITIVE, 1.0);
            *kinv = pr.inverse_permeability;
        };
        match self.sph.config.execution {
            Execution::Parallel => p
                .position
                .par_iter()
                .zip(p.porosity.par_iter_mut())
                .zip(p.inverse_permeability.par_iter_mut())
                .with_min_len(1024)
                .for_each(sample),
            Execution::Sequential => p
                .position
                .iter()
                .zip(p.porosity.iter_mut())
                .zip(p.inverse_permeability.iter_mut())
                .for_each(sample),
        }
    }

    /// The particles.
    pub fn sph(&self) -> &Simulation<D> {
        &self.sph
    }

    /// The particles, mutable (e.g. to change the configuration between steps).
    pub fn sph_mut(&mut self) -> &mut Simulation<D> {
        &mut self.sph
    }

    /// The elements.
    pub fn fem(&self) -> &FeSolver<D> {
        &self.fem
    }

    /// The elements, mutable: e.g. initial displacements or velocities
    /// (`FeSolver::set_displacements`) before the first step. The FE state is snapshotted at
    /// every step, so changes made between steps are kept.
    pub fn fem_mut(&mut self) -> &mut FeSolver<D> {
        &mut self.fem
    }

    /// The contact.
    pub fn contact(&self) -> &PenaltyContact<D> {
        &self.contact
    }

    /// The settings.
    pub fn settings(&self) -> &CoupledSettings {
        &self.settings
    }

    /// The gap-dependent porous medium in force (None without bindings).
    pub fn gap_medium(&self) -> Option<&GapPorousMedium<D>> {
        self.gap.as_ref()
    }

    /// Time, s.
    pub fn time(&self) -> f64 {
        self.sph.time()
    }

    /// Completed coupled steps.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Length of the last step, s (0 before the first).
    pub fn last_dt(&self) -> f64 {
        self.previous_dt
    }

    /// Total momentum `sum m u` of the particles (fluid and inflow; mid-step velocities) and
    /// of the FE nodes, kg m/s (per metre in 2D).
    pub fn momentum(&self) -> (SVector<f64, D>, SVector<f64, D>) {
        let p = &self.sph.particles;
        let mut particles = SVector::<f64, D>::zeros();
        for i in 0..p.len() {
            if p.kind[i] != ParticleKind::Wall {
                particles += p.velocity[i] * p.mass[i];
            }
        }
        let nodes = self
            .fem
            .velocities()
            .iter()
            .zip(self.fem.masses())
            .fold(SVector::<f64, D>::zeros(), |acc, (v, m)| acc + v * *m);
        (particles, nodes)
    }

    fn unstable(&self, side: Side, reason: String) -> CoupledError {
        CoupledError::Unstable {
            side,
            step: self.step,
            time: self.sph.time(),
            reason,
        }
    }

    /// Puts the FE solver back to `state` (rebuilt from the kept model).
    fn restore_fem(&mut self, state: &fem::state::FeState<D>) -> Result<(), CoupledError> {
        self.fem = fem::state::restore(self.fem_model.clone(), state).map_err(|e| {
            CoupledError::InvalidInput(format!("restoring the FE state failed: {e}"))
        })?;
        Ok(())
    }

    /// One FE step of `dt` with the contact node forces (the FE kick, like the SPH one, spans
    /// `(dt_prev + dt) / 2`: both sides receive the same impulse); checks finiteness and the
    /// runaway speed.
    fn fem_step(&mut self, node_forces: &[SVector<f64, D>], dt: f64) -> Result<(), String> {
        for (f, g) in self.fem.external_force_mut().iter_mut().zip(node_forces) {
            *f += g;
        }
        self.fem.step(dt).map_err(|e| e.to_string())?;
        let limit = self
            .settings
            .max_node_speed
            .unwrap_or(self.sph.config.max_speed);
        let fast = self
            .fem
            .velocities()
            .iter()
            .zip(self.fem.positions())
            .position(|(v, x)| !(v.norm() <= limit) || x.iter().any(|c| !c.is_finite()));
        if let Some(n) = fast {
            return Err(format!(
                "node {n} has speed {} m/s (limit {limit} m/s) at position {:?} m",
                self.fem.velocities()[n].norm(),
                self.fem.positions()[n].as_slice()
            ));
        }
        Ok(())
    }

    /// Advances one coupled step (see the crate docs for the order). On error both sides keep
    /// the state they had before the step and the error says which side failed and why.
    pub fn step(&mut self) -> Result<CoupledStepInfo, CoupledError> {
        // 0. boundary particles of the FE faces at the face positions and velocities of t^n
        if let Some(fp) = &self.face_particles {
            fp.place(
                &mut self.sph.particles,
                self.fem.positions(),
                self.fem.velocities(),
            )
            .map_err(|e| self.unstable(Side::Contact, e.to_string()))?;
        }
        // 0b. gates bound to a face's end span the gap as the face has opened it
        self.place_gates();
        // 1. gap media from the FE positions at t^n, porous fields at the particles
        let t0 = Instant::now();
        match &self.gap {
            Some(g) if self.step.is_multiple_of(self.settings.gap_refresh_interval) => {
                let fresh = g
                    .resampled(self.fem.positions())
                    .map_err(|e| self.unstable(Side::Gap, e.to_string()))?;
                self.gap_positions.clear();
                self.gap_positions.extend_from_slice(self.fem.positions());
                self.install_gap(fresh);
            }
            _ => self.sample_porosity(),
        }
        // 1b. the drag acts on the resin's motion relative to the fibre bed (Darcy's law in a
        // deforming preform): the bed's velocity from the gap media sampled at t^n and at the
        // FE positions a short time tau later
        self.fibre_force.clear();
        if let (true, Some(g)) = (self.settings.fibre_drag, &self.gap) {
            let tau = if self.previous_dt > 0.0 {
                self.previous_dt
            } else {
                1e-6
            };
            let later_x: Vec<SVector<f64, D>> = self
                .fem
                .positions()
                .iter()
                .zip(self.fem.velocities())
                .map(|(x, v)| x + v * tau)
                .collect();
            let later = g
                .resampled(&later_x)
                .map_err(|e| self.unstable(Side::Gap, e.to_string()))?;
            let mu = self.sph.config.drag_mu();
            let p = &self.sph.particles;
            for i in 0..p.len() {
                if p.kind[i] != ParticleKind::Fluid {
                    continue;
                }
                let vs = g.fibre_velocity(&later, tau, &p.position[i]);
                if vs.iter().all(|&c| c == 0.0) || !(p.density[i] > 0.0) {
                    continue;
                }
                // eq 14's implicit drag acts on u: this adds m (phi mu / rho) K^-1 v_s
                let f = p.inverse_permeability[i]
                    * vs
                    * (p.mass[i] * p.porosity[i] * p.porosity[i] * mu / p.density[i]);
                self.fibre_force.push((i, f));
            }
        }
        let seconds_gap = t0.elapsed().as_secs_f64();
        // 2. slaves and contact forces at t^n
        let t0 = Instant::now();
        {
            let p = &self.sph.particles;
            let all = self.settings.slaves == SlaveParticles::FluidAndInflow;
            self.slave_index.clear();
            self.slave_position.clear();
            self.slave_velocity.clear();
            self.slave_mass.clear();
            self.slave_load.clear();
            let pore = self.settings.face_load == FaceLoad::PorePressure;
            for i in 0..p.len() {
                let slave = match p.kind[i] {
                    ParticleKind::Fluid => true,
                    ParticleKind::Inflow => all,
                    ParticleKind::Wall => false,
                };
                if slave {
                    self.slave_index.push(i);
                    self.slave_position.push(p.position[i]);
                    self.slave_velocity.push(p.velocity[i]);
                    self.slave_mass.push(p.mass[i]);
                    if pore {
                        // porosity sampled in 1. (clamped to (0, 1] there)
                        self.slave_load.push(1.0 / p.porosity[i]);
                    }
                }
            }
        }
        let mut contact = self
            .contact
            .compute_with_face_load(
                &self.slave_position,
                &self.slave_velocity,
                &self.slave_mass,
                self.fem.positions(),
                self.fem.velocities(),
                (self.settings.face_load == FaceLoad::PorePressure)
                    .then_some(self.slave_load.as_slice()),
            )
            .map_err(|e| self.unstable(Side::Contact, e.to_string()))?;
        let dt_contact = self.settings.contact_safety
            * self
                .contact
                .stable_time_step(&self.slave_mass)
                .and_then(|a| {
                    contact
                        .stable_time_step(self.fem.masses())
                        .map(|b| a.min(b))
                })
                .map_err(|e| self.unstable(Side::Contact, e.to_string()))?;
        // the faces' boundary particles: their pressure of the last wall pass on the faces
        if let Some(fp) = &self.face_particles {
            fp.add_reaction_load(
                &self.sph.particles,
                self.sph.config.kernel,
                &self.sph.config.periodic,
                self.settings.face_load == FaceLoad::PorePressure,
                &mut contact.node_forces,
            );
        }
        let seconds_contact = t0.elapsed().as_secs_f64();
        // 3. the single time step
        let dt_sph = self.sph.stable_time_step();
        let dt_fem = self.fem.stable_time_step();
        let mut dt = dt_sph.min(dt_fem).min(dt_contact);
        if let Some(m) = self.settings.max_dt {
            dt = dt.min(m);
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(self.unstable(
                Side::Sph,
                format!("no finite positive time step: dt_sph = {dt_sph} s, dt_fem = {dt_fem} s, dt_contact = {dt_contact} s"),
            ));
        }
        // 4. FE step (central difference) with the contact node forces, state kept
        let saved = fem::state::snapshot(&self.fem);
        let t1 = Instant::now();
        if let Err(reason) = self.fem_step(&contact.node_forces, dt) {
            self.restore_fem(&saved)?;
            return Err(self.unstable(Side::Fem, reason));
        }
        let mut seconds_fem = t1.elapsed().as_secs_f64();
        // 5. SPH step (leapfrog) with the contact particle forces
        let t2 = Instant::now();
        {
            let f = self.sph.external_force_mut();
            for (&i, g) in self.slave_index.iter().zip(&contact.particle_forces) {
                f[i] += g;
            }
            for &(i, g) in &self.fibre_force {
                f[i] += g;
            }
        }
        let info = match self.sph.step_with_limit(dt) {
            Ok(info) => info,
            Err(e) => {
                for f in self.sph.external_force_mut() {
                    *f = SVector::zeros();
                }
                self.restore_fem(&saved)?;
                return Err(self.unstable(Side::Sph, e.to_string()));
            }
        };
        let seconds_sph = t2.elapsed().as_secs_f64();
        // 6. the SPH side took a shorter step: redo the FE step with it
        let mut fem_redone = false;
        if info.dt != dt {
            let t3 = Instant::now();
            self.restore_fem(&saved)?;
            if let Err(reason) = self.fem_step(&contact.node_forces, info.dt) {
                self.restore_fem(&saved)?;
                return Err(self.unstable(
                    Side::Fem,
                    format!("{reason} (FE step redone with the SPH step; the SPH side has advanced to t = {} s)", self.sph.time()),
                ));
            }
            seconds_fem += t3.elapsed().as_secs_f64();
            fem_redone = true;
        }
        self.previous_dt = info.dt;
        self.step += 1;
        Ok(CoupledStepInfo {
            step: self.step,
            time: self.sph.time(),
            dt: info.dt,
            dt_sph,
            dt_fem,
            dt_contact,
            contact_pairs: contact.active_pairs,
            max_penetration: contact.max_penetration,
            seconds_contact,
            seconds_sph,
            seconds_fem,
            seconds_gap,
            fem_redone,
        })
    }
}
