//! Restart snapshots of a running [`Simulation`], and the runaway diagnostics of its time step.
//!
//! [`Simulation::state`] copies everything that carries over from one step to the next: every
//! particle array (positions `r^n`, leapfrog half-step velocities `u^(n-1/2)`, apparent
//! densities, pressures, masses, smoothing lengths, kinds, porosities, inverse permeabilities,
//! ids and the next id handed to new inflow particles), the time, the step counter (it sets the
//! reordering cadence), `dt^(n-1/2)` (the next kick is `(dt^(n-1/2) + dt^(n+1/2)) / 2`, eq 24),
//! the largest acceleration of the last momentum pass (the body-force time-step limit), the
//! escaped count, the progress of every inlet (exit coordinate of the newest layer, layers made,
//! current speed) and the injected / vented counters. The neighbour grid and the per-step scratch
//! are rebuilt from the particles at the start of every step, external forces and the
//! `step_with_limit` bound last one step only: none of them is stored.
//! [`Simulation::from_state`] rebuilds the simulation from the same configuration and puts the
//! snapshot back; a run split in two by `state` / `from_state` is bitwise identical to an
//! uninterrupted one (the particle loops are gather form, so this holds for any thread count and
//! for both [`crate::Execution`] policies).
//!
//! [`SimulationState::to_sections`] / [`SimulationState::from_sections`] flatten the state into
//! named `f64` / `u64` arrays for a restart file (this crate knows nothing of files).
//!
//! [`Simulation::time_step_limit`] names the particle and the criterion that set the stable
//! time step (for a run stopped because its time step collapsed).

use crate::fill::FillTracker;
use crate::particles::{ParticleKind, Particles};
use crate::simulation::{FlowCounters, InletState, Simulation};
use crate::{SphConfig, SphError};
use nalgebra::{SMatrix, SVector};

/// One named array of a flattened [`SimulationState`].
#[derive(Debug, Clone, PartialEq)]
pub enum StateSection {
    /// Floats (SI units, see [`SimulationState::to_sections`]).
    F64(Vec<f64>),
    /// Counts, ids and kinds.
    U64(Vec<u64>),
}

/// Progress of one inlet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InletProgress {
    /// Signed exit coordinate of the newest (back-most) inflow layer (m).
    pub newest: f64,
    /// Layers generated so far.
    pub layers: u64,
    /// Inflow speed of the last step (m/s; 0 while shut).
    pub speed: f64,
}

/// Everything about a running [`Simulation`] that is not rebuilt from its configuration.
#[derive(Debug, Clone)]
pub struct SimulationState<const D: usize> {
    /// Every particle (fluid, wall and inflow), with the next id to hand out.
    pub particles: Particles<D>,
    /// Simulated time (s).
    pub time: f64,
    /// Completed steps.
    pub step: u64,
    /// `dt^(n-1/2)` of the last step (s; 0 before the first: half-step start-up).
    pub previous_dt: f64,
    /// Largest fluid acceleration of the last momentum pass (m/s^2).
    pub last_max_acceleration: f64,
    /// Fluid particles outside the domain box.
    pub escaped_particles: usize,
    /// Progress of each inlet, in the order of `SphConfig::inlets`.
    pub inlets: Vec<InletProgress>,
    /// Inflow particles turned into fluid since the start.
    pub injected_particles: usize,
    /// Their mass (kg; kg/m in 2D).
    pub injected_mass: f64,
    /// Fluid particles removed by vents since the start.
    pub vented_particles: usize,
    /// Their mass (kg; kg/m in 2D).
    pub vented_mass: f64,
}

/// What can be wrong with a flattened state or with restoring it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    /// A section is missing.
    #[error("sph state: section `{section}` is missing (sections found: {found})")]
    MissingSection {
        /// The section looked for.
        section: String,
        /// The sections present.
        found: String,
    },
    /// A section holds the other element type.
    #[error("sph state: section `{section}` holds {found} values, expected {expected}")]
    Type {
        /// The section.
        section: String,
        /// The type expected.
        expected: &'static str,
        /// The type found.
        found: &'static str,
    },
    /// A section has the wrong length.
    #[error("sph state: section `{section}` has {found} values, expected {expected}")]
    Length {
        /// The section.
        section: String,
        /// Its expected length.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A value is out of its range.
    #[error("sph state: section `{section}` value {index} is {value}, expected {expected}")]
    Value {
        /// The section.
        section: String,
        /// Index of the value in the section.
        index: usize,
        /// The value found (as text: floats and integers alike).
        value: String,
        /// What was expected.
        expected: String,
    },
    /// The state does not fit the configuration or the particles are invalid.
    #[error("sph state does not fit this simulation: {0}")]
    Sph(#[from] SphError),
}

const HEADER: &str = "sph.header";
const HEADER_LEN: usize = 8;
const SCALARS: &str = "sph.scalars";
const SCALARS_LEN: usize = 5;

fn kind_code(k: ParticleKind) -> u64 {
    k as u8 as u64
}

impl<const D: usize> Simulation<D> {
    /// Copies the evolving state (see the module documentation).
    pub fn state(&self) -> SimulationState<D> {
        SimulationState {
            particles: self.particles.clone(),
            time: self.time,
            step: self.step,
            previous_dt: self.previous_dt,
            last_max_acceleration: self.last_max_acceleration,
            escaped_particles: self.escaped,
            inlets: self
                .inlet_state
                .iter()
                .map(|s| InletProgress {
                    newest: s.newest,
                    layers: s.layers,
                    speed: s.speed,
                })
                .collect(),
            injected_particles: self.counters.injected,
            injected_mass: self.counters.injected_mass,
            vented_particles: self.counters.vented,
            vented_mass: self.counters.vented_mass,
        }
    }

    /// Builds the simulation of `config` (validated as by [`Simulation::new`]) and continues it
    /// from `state`, which must come from a simulation of the same configuration: the particles
    /// are checked as by `new` (plus finite pressures), the inlet count must match
    /// `config.inlets`, time, `dt^(n-1/2)` and the last acceleration must be finite and >= 0.
    /// Nothing of the state is recomputed (no inlet filling, no EOS evaluation, no periodic
    /// wrap), so the next step is the one the interrupted run would have taken.
    pub fn from_state(config: SphConfig<D>, state: SimulationState<D>) -> Result<Self, StateError> {
        let inlets = config.inlets.len();
        // Validates the configuration and the particles; its own start-up (inlet layers, EOS,
        // porous sampling) is discarded below.
        let mut sim = Simulation::new(state.particles.clone(), config)?;
        if state.inlets.len() != inlets {
            return Err(StateError::Length {
                section: "sph.inlet_newest (inlets of the configuration)".into(),
                expected: inlets,
                found: state.inlets.len(),
            });
        }
        let non_negative = |section: &str, v: f64, unit: &str| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(StateError::Value {
                    section: section.into(),
                    index: 0,
                    value: v.to_string(),
                    expected: format!("finite and >= 0 {unit}"),
                })
            }
        };
        non_negative("time", state.time, "s")?;
        non_negative("previous_dt", state.previous_dt, "s")?;
        non_negative(
            "last_max_acceleration",
            state.last_max_acceleration,
            "m/s^2",
        )?;
        for (k, s) in state.inlets.iter().enumerate() {
            if !(s.newest.is_finite() && s.speed.is_finite()) {
                return Err(StateError::Value {
                    section: "sph.inlet_newest / sph.inlet_speed".into(),
                    index: k,
                    value: format!("{} m, {} m/s", s.newest, s.speed),
                    expected: "finite values".into(),
                });
            }
        }
        let p = &state.particles;
        if let Some(i) = p.pressure.iter().position(|x| !x.is_finite()) {
            return Err(StateError::Value {
                section: "sph.pressure".into(),
                index: i,
                value: p.pressure[i].to_string(),
                expected: "a finite pressure in Pa".into(),
            });
        }
        if let Some(i) = p
            .inverse_permeability
            .iter()
            .position(|k| k.iter().any(|x| !x.is_finite()))
        {
            return Err(StateError::Value {
                section: "sph.inverse_permeability".into(),
                index: i,
                value: format!("{:?}", p.inverse_permeability[i].as_slice()),
                expected: "finite entries in 1/m^2".into(),
            });
        }
        if let Some(&max_id) = p.id.iter().max() {
            if p.next_id <= max_id {
                return Err(StateError::Value {
                    section: HEADER.into(),
                    index: 7,
                    value: p.next_id.to_string(),
                    expected: format!("a next id above the largest id {max_id}"),
                });
            }
        }
        sim.particles = state.particles;
        sim.time = state.time;
        sim.step = state.step;
        sim.previous_dt = state.previous_dt;
        sim.last_max_acceleration = state.last_max_acceleration;
        sim.escaped = state.escaped_particles;
        sim.inlet_state = state
            .inlets
            .iter()
            .zip(&sim.config.inlets)
            .map(|(s, inlet)| InletState {
                newest: s.newest,
                layers: s.layers,
                speed: s.speed,
                // set again from the exit layer at the start of the next step, before any use
                spawn_spacing: inlet.spacing,
            })
            .collect();
        sim.counters = FlowCounters {
            injected: state.injected_particles,
            injected_mass: state.injected_mass,
            vented: state.vented_particles,
            vented_mass: state.vented_mass,
        };
        Ok(sim)
    }

    /// The particle and the criterion that set [`Simulation::stable_time_step`] for the current
    /// state (the same limits, evaluated sequentially; see there for the formulas).
    pub fn time_step_limit(&self) -> TimeStepLimit {
        let c = &self.config;
        let p = &self.particles;
        let mu = c.viscosity.max_viscosity().max(0.0);
        let acc = self.last_max_acceleration.max(c.gravity.norm());
        let mut best = TimeStepLimit {
            dt: f64::INFINITY,
            particle_id: None,
            criterion: TimeStepCriterion::MaxDt,
        };
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Wall {
                continue;
            }
            let h = p.smoothing_length[i];
            let rho = p.density[i] / p.porosity[i];
            let mut candidates = vec![(
                c.cfl_factor * h / (c.eos.sound_speed(rho) + p.velocity[i].norm()),
                TimeStepCriterion::Acoustic,
            )];
            if mu > 0.0 {
                candidates.push((
                    c.viscous_factor * h * h * rho / mu,
                    TimeStepCriterion::Viscous,
                ));
            }
            if acc > 0.0 {
                candidates.push((
                    c.force_factor * (h / acc).sqrt(),
                    TimeStepCriterion::BodyForce,
                ));
            }
            for (dt, criterion) in candidates {
                // NaN limits win: they are what collapses a step.
                if dt < best.dt || (dt.is_nan() && !best.dt.is_nan()) {
                    best = TimeStepLimit {
                        dt,
                        particle_id: Some(p.id[i]),
                        criterion,
                    };
                }
            }
        }
        if let Some(m) = c.max_dt {
            if m < best.dt {
                best = TimeStepLimit {
                    dt: m,
                    particle_id: None,
                    criterion: TimeStepCriterion::MaxDt,
                };
            }
        }
        best
    }
}

/// Which limit of the stable time step binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeStepCriterion {
    /// `cfl h / (c + |u|)`.
    Acoustic,
    /// `viscous_factor h^2 rho / mu`.
    Viscous,
    /// `force_factor sqrt(h / |a|)` (|a| the largest acceleration of the last step, >= |g|).
    BodyForce,
    /// The configured `max_dt` (or no particle sets a limit).
    MaxDt,
}

impl std::fmt::Display for TimeStepCriterion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TimeStepCriterion::Acoustic => "acoustic (CFL) limit cfl h / (c + |u|)",
            TimeStepCriterion::Viscous => "viscous limit viscous_factor h^2 rho / mu",
            TimeStepCriterion::BodyForce => {
                "body-force limit force_factor sqrt(h / |a|max) (a large acceleration)"
            }
            TimeStepCriterion::MaxDt => "the max_dt bound",
        })
    }
}

/// The binding limit of the time step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeStepLimit {
    /// The stable time step (s).
    pub dt: f64,
    /// Id of the limiting particle (`None` for the `max_dt` bound).
    pub particle_id: Option<u32>,
    /// The binding criterion.
    pub criterion: TimeStepCriterion,
}

impl<const D: usize> FillTracker<D> {
    /// Puts back the fill times of a restart file (s per node, NaN: dry), as given by
    /// [`FillTracker::fill_times`]. Fails on another node count or a negative or infinite time.
    pub fn restore_fill_times(&mut self, times: &[f64]) -> Result<(), SphError> {
        if times.len() != self.fill_time.len() {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker has {} nodes, the restart file gives {} fill times",
                self.fill_time.len(),
                times.len()
            )));
        }
        for (i, &t) in times.iter().enumerate() {
            let ok = t.is_nan() || (t.is_finite() && t >= 0.0);
            if !ok {
                return Err(SphError::InvalidConfig(format!(
                    "fill time of node {i} is {t} s, expected NaN (dry) or a finite time >= 0 s"
                )));
            }
        }
        self.fill_time.copy_from_slice(times);
        self.refresh_dry();
        Ok(())
    }

    /// What a restart file keeps of the tracker: the fill times (s per node, NaN: dry), then
    /// the evaluation schedule of [`FillTracker::update_when_moved`] (the travel since the last
    /// evaluation, m, and the time of the last call, s, NaN before the first), so that a
    /// restarted run evaluates at the same steps as an uninterrupted one.
    pub fn checkpoint_values(&self) -> Vec<f64> {
        let mut v = self.fill_time.clone();
        v.extend([self.travel, self.last_call]);
        v
    }

    /// Puts back [`FillTracker::checkpoint_values`]; also takes the fill times alone (restart
    /// files of earlier versions: the schedule then starts afresh, evaluating at the first
    /// call). Fails on another length, a bad fill time or a bad schedule.
    pub fn restore_checkpoint_values(&mut self, values: &[f64]) -> Result<(), SphError> {
        let n = self.fill_time.len();
        if values.len() == n {
            self.travel = 0.0;
            self.last_call = f64::NAN;
            return self.restore_fill_times(values);
        }
        if values.len() != n + 2 {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker of {n} nodes expects {n} fill times and 2 schedule values, the restart file gives {} values",
                values.len()
            )));
        }
        let (travel, last_call) = (values[n], values[n + 1]);
        if !(travel.is_finite() && travel >= 0.0) || last_call.is_infinite() {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker schedule is (travel {travel} m, last call {last_call} s), expected a finite travel >= 0 m and a finite (or NaN) time"
            )));
        }
        self.restore_fill_times(&values[..n])?;
        self.travel = travel;
        self.last_call = last_call;
        Ok(())
    }
}

impl<const D: usize> SimulationState<D> {
    /// The state as named arrays:
    /// - `sph.header` (u64): dimension, particle count, inlet count, step, escaped, injected
    ///   and vented particles, next id;
    /// - `sph.scalars` (f64): time (s), `dt^(n-1/2)` (s), last max acceleration (m/s^2),
    ///   injected and vented mass (kg; kg/m in 2D);
    /// - per particle (f64): `sph.position` (D per particle, m), `sph.velocity` (D, m/s),
    ///   `sph.density` (kg/m^3), `sph.pressure` (Pa), `sph.mass` (kg), `sph.smoothing_length`
    ///   (m), `sph.porosity`, `sph.inverse_permeability` (D x D column-major, 1/m^2);
    ///   (u64): `sph.kind` (0 fluid, 1 wall, 2 inflow), `sph.id`;
    /// - per inlet: `sph.inlet_newest` (m), `sph.inlet_speed` (m/s), `sph.inlet_layers` (u64).
    pub fn to_sections(&self) -> Vec<(String, StateSection)> {
        let p = &self.particles;
        let vectors = |v: &[SVector<f64, D>]| -> Vec<f64> {
            v.iter().flat_map(|x| x.iter().copied()).collect()
        };
        let header = vec![
            D as u64,
            p.len() as u64,
            self.inlets.len() as u64,
            self.step,
            self.escaped_particles as u64,
            self.injected_particles as u64,
            self.vented_particles as u64,
            u64::from(p.next_id),
        ];
        let scalars = vec![
            self.time,
            self.previous_dt,
            self.last_max_acceleration,
            self.injected_mass,
            self.vented_mass,
        ];
        let f = |name: &str, v: Vec<f64>| (name.to_string(), StateSection::F64(v));
        let u = |name: &str, v: Vec<u64>| (name.to_string(), StateSection::U64(v));
        vec![
            u(HEADER, header),
            f(SCALARS, scalars),
            f("sph.position", vectors(&p.position)),
            f("sph.velocity", vectors(&p.velocity)),
            f("sph.density", p.density.clone()),
            f("sph.pressure", p.pressure.clone()),
            f("sph.mass", p.mass.clone()),
            f("sph.smoothing_length", p.smoothing_length.clone()),
            f("sph.porosity", p.porosity.clone()),
            f(
                "sph.inverse_permeability",
                p.inverse_permeability
                    .iter()
                    .flat_map(|k| k.iter().copied())
                    .collect(),
            ),
            u("sph.kind", p.kind.iter().map(|&k| kind_code(k)).collect()),
            u("sph.id", p.id.iter().map(|&i| u64::from(i)).collect()),
            f(
                "sph.inlet_newest",
                self.inlets.iter().map(|s| s.newest).collect(),
            ),
            f(
                "sph.inlet_speed",
                self.inlets.iter().map(|s| s.speed).collect(),
            ),
            u(
                "sph.inlet_layers",
                self.inlets.iter().map(|s| s.layers).collect(),
            ),
        ]
    }

    /// Inverse of [`SimulationState::to_sections`]; other sections (e.g. of the driver in the
    /// same restart file) are ignored. Every length, kind code and id is checked, and the
    /// dimension must be `D`.
    pub fn from_sections(sections: &[(String, StateSection)]) -> Result<Self, StateError> {
        let get = |name: &str| -> Result<&StateSection, StateError> {
            sections
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, s)| s)
                .ok_or_else(|| StateError::MissingSection {
                    section: name.into(),
                    found: sections
                        .iter()
                        .map(|(n, _)| n.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                })
        };
        let len = |name: &str, found: usize, expected: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(StateError::Length {
                    section: name.into(),
                    expected,
                    found,
                })
            }
        };
        let floats = |name: &str, expected: usize| -> Result<&[f64], StateError> {
            match get(name)? {
                StateSection::F64(v) => {
                    len(name, v.len(), expected)?;
                    Ok(v)
                }
                StateSection::U64(_) => Err(StateError::Type {
                    section: name.into(),
                    expected: "f64",
                    found: "u64",
                }),
            }
        };
        let ints = |name: &str, expected: usize| -> Result<&[u64], StateError> {
            match get(name)? {
                StateSection::U64(v) => {
                    len(name, v.len(), expected)?;
                    Ok(v)
                }
                StateSection::F64(_) => Err(StateError::Type {
                    section: name.into(),
                    expected: "u64",
                    found: "f64",
                }),
            }
        };
        let count = |name: &str, index: usize, v: u64| -> Result<usize, StateError> {
            usize::try_from(v)
                .ok()
                .filter(|&n| n.checked_mul(D * D * 8).is_some())
                .ok_or_else(|| StateError::Value {
                    section: name.into(),
                    index,
                    value: v.to_string(),
                    expected: "a count that fits this machine".into(),
                })
        };
        let h = ints(HEADER, HEADER_LEN)?;
        if h[0] != D as u64 {
            return Err(StateError::Value {
                section: HEADER.into(),
                index: 0,
                value: h[0].to_string(),
                expected: format!("dimension {D} (the state of a {}D run)", h[0]),
            });
        }
        let n = count(HEADER, 1, h[1])?;
        let ni = count(HEADER, 2, h[2])?;
        let next_id = u32::try_from(h[7]).map_err(|_| StateError::Value {
            section: HEADER.into(),
            index: 7,
            value: h[7].to_string(),
            expected: "a next id below 2^32".into(),
        })?;
        let s = floats(SCALARS, SCALARS_LEN)?;
        let vectors = |name: &str| -> Result<Vec<SVector<f64, D>>, StateError> {
            Ok(floats(name, n * D)?
                .chunks_exact(D)
                .map(SVector::<f64, D>::from_column_slice)
                .collect())
        };
        let kind = ints("sph.kind", n)?
            .iter()
            .enumerate()
            .map(|(i, &k)| match k {
                0 => Ok(ParticleKind::Fluid),
                1 => Ok(ParticleKind::Wall),
                2 => Ok(ParticleKind::Inflow),
                _ => Err(StateError::Value {
                    section: "sph.kind".into(),
                    index: i,
                    value: k.to_string(),
                    expected: "0 (fluid), 1 (wall) or 2 (inflow)".into(),
                }),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let id = ints("sph.id", n)?
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                u32::try_from(v)
                    .ok()
                    .filter(|&v| v < next_id)
                    .ok_or_else(|| StateError::Value {
                        section: "sph.id".into(),
                        index: i,
                        value: v.to_string(),
                        expected: format!("an id below the next id {next_id}"),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        // K^-1 is stored by porous runs only (an empty section otherwise)
        let kinv = match get("sph.inverse_permeability")? {
            StateSection::F64(v) if v.is_empty() => &v[..],
            _ => floats("sph.inverse_permeability", n * D * D)?,
        };
        let particles = Particles {
            position: vectors("sph.position")?,
            velocity: vectors("sph.velocity")?,
            density: floats("sph.density", n)?.to_vec(),
            pressure: floats("sph.pressure", n)?.to_vec(),
            mass: floats("sph.mass", n)?.to_vec(),
            smoothing_length: floats("sph.smoothing_length", n)?.to_vec(),
            kind,
            porosity: floats("sph.porosity", n)?.to_vec(),
            inverse_permeability: kinv
                .chunks_exact(D * D)
                .map(SMatrix::<f64, D, D>::from_column_slice)
                .collect(),
            id,
            next_id,
            porous_storage: !kinv.is_empty(),
        };
        let newest = floats("sph.inlet_newest", ni)?;
        let speed = floats("sph.inlet_speed", ni)?;
        let layers = ints("sph.inlet_layers", ni)?;
        Ok(SimulationState {
            particles,
            time: s[0],
            step: h[3],
            previous_dt: s[1],
            last_max_acceleration: s[2],
            escaped_particles: count(HEADER, 4, h[4])?,
            inlets: (0..ni)
                .map(|k| InletProgress {
                    newest: newest[k],
                    layers: layers[k],
                    speed: speed[k],
                })
                .collect(),
            injected_particles: count(HEADER, 5, h[5])?,
            injected_mass: s[3],
            vented_particles: count(HEADER, 6, h[6])?,
            vented_mass: s[4],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        Execution, InflowRate, Inlet, InletGeometry, MirrorPlane, Murnaghan, PorousMedium,
        PorousProperties, Vent, Viscosity, WallVelocity,
    };
    use nalgebra::{Matrix2, Vector2};
    use std::sync::Arc;

    const RHO: f64 = 1000.0;
    const DP: f64 = 1.0e-3;

    /// A preform beyond `x0`: the porosity falls linearly from 1 to 0.8 over `ramp` (m) (the
    /// transition of paper 4.2), K = 1e-6 m^2 inside.
    #[derive(Debug)]
    struct Slab {
        x0: f64,
        ramp: f64,
    }

    impl PorousMedium<2> for Slab {
        fn properties(&self, x: &Vector2<f64>) -> PorousProperties<2> {
            let s = ((x[0] - self.x0) / self.ramp).clamp(0.0, 1.0);
            if s == 0.0 {
                return PorousProperties::open();
            }
            PorousProperties::from_permeability(1.0 - 0.2 * s, Matrix2::identity() * (1e-6 / s))
                .expect("valid permeability")
        }
    }

    fn push(p: &mut Particles<2>, kind: ParticleKind, x: f64, y: f64) {
        p.push(
            kind,
            Vector2::new(x, y),
            Vector2::zeros(),
            RHO,
            RHO * DP * DP,
            1.3 * DP,
        );
    }

    /// A gate inlet feeding a channel (bottom wall, mirror plane on top) through a porous slab
    /// into a vent; viscous, reordered every 7 steps.
    fn filling(exec: Execution) -> (Particles<2>, SphConfig<2>) {
        let w = 8.0 * DP;
        let mut p = Particles::<2>::new();
        for j in 0..8 {
            for i in 0..10 {
                push(
                    &mut p,
                    ParticleKind::Fluid,
                    (i as f64 + 0.5) * DP,
                    (j as f64 + 0.5) * DP,
                );
            }
        }
        for j in 0..3 {
            for i in -5..16 {
                push(
                    &mut p,
                    ParticleKind::Wall,
                    (i as f64 + 0.5) * DP,
                    -(j as f64 + 0.5) * DP,
                );
            }
        }
        let slab = Slab {
            x0: 4.0 * DP,
            ramp: 4.0 * DP,
        };
        p.apply_porosity(&slab);
        let eos = Murnaghan::with_sound_speed(RHO, 0.0, 1.0, 7.0).unwrap();
        let mut c = SphConfig::<2>::new(eos);
        c.viscosity = Viscosity::Newtonian { mu: 0.05 };
        c.porous = Some(Arc::new(slab));
        c.drag_viscosity = Some(0.05);
        c.reorder_interval = 7;
        c.execution = exec;
        c.mirror_planes = vec![MirrorPlane {
            point: Vector2::new(0.0, w),
            normal: Vector2::new(0.0, -3.0),
        }];
        c.inlets.push(Inlet {
            geometry: InletGeometry::Gate {
                exit_centre: Vector2::new(0.0, 0.5 * w),
                direction: Vector2::new(1.0, 0.0),
                face_half_axes: vec![Vector2::new(0.0, 0.5 * w)],
                depth: 3.0 * DP,
            },
            rate: InflowRate::Velocity(0.1),
            open_time: 0.0,
            close_time: f64::INFINITY,
            spacing: DP,
            smoothing_length: 1.3 * DP,
        });
        c.vents.push(Vent {
            min: Vector2::new(9.8 * DP, -1.0),
            max: Vector2::new(1.0, 1.0),
        });
        (p, c)
    }

    /// A wavy layer sloshing on a wall in a periodic box, with gravity, variable h, Morris wall
    /// velocity, reordering every 5 steps, a binding body-force time-step limit and a domain box
    /// the crests leave (escaped counts).
    fn sloshing(exec: Execution) -> (Particles<2>, SphConfig<2>) {
        let nx = 16;
        let l = nx as f64 * DP;
        let mut p = Particles::<2>::new();
        for i in 0..nx {
            let ny = 6 + (i * 5 / nx);
            for j in 0..ny {
                push(
                    &mut p,
                    ParticleKind::Fluid,
                    (i as f64 + 0.5) * DP,
                    (j as f64 + 0.5) * DP,
                );
            }
            for j in 0..3 {
                push(
                    &mut p,
                    ParticleKind::Wall,
                    (i as f64 + 0.5) * DP,
                    -(j as f64 + 0.5) * DP,
                );
            }
        }
        let eos = Murnaghan::for_max_velocity(RHO, 0.0, 0.3, 10.0, 7.0).unwrap();
        let mut c = SphConfig::<2>::new(eos);
        c.gravity = Vector2::new(1.0, -9.81);
        c.viscosity = Viscosity::Newtonian { mu: 1e-3 };
        c.wall_velocity = WallVelocity::Morris { max_ratio: 1.5 };
        c.variable_smoothing_length = true;
        c.periodic = [Some((0.0, l)), None];
        c.reorder_interval = 5;
        // the body-force limit binds: dt depends on the last step's largest acceleration
        c.force_factor = 0.005;
        c.domain = Some((Vector2::new(0.0, -1.0), Vector2::new(l, 9.0 * DP)));
        c.execution = exec;
        (p, c)
    }

    /// Every stored bit of a simulation's evolving state.
    fn fingerprint(sim: &Simulation<2>) -> Vec<u64> {
        let s = sim.state();
        let mut v = Vec::new();
        for (_, sec) in s.to_sections() {
            match sec {
                StateSection::F64(x) => v.extend(x.iter().map(|f| f.to_bits())),
                StateSection::U64(x) => v.extend(x),
            }
        }
        v
    }

    fn info_bits(i: &crate::StepInfo) -> [u64; 3] {
        [i.step, i.time.to_bits(), i.dt.to_bits()]
    }

    fn check_split_runs(
        name: &str,
        build: fn(Execution) -> (Particles<2>, SphConfig<2>),
        steps: usize,
    ) -> Vec<u64> {
        let mut reference: Option<Vec<u64>> = None;
        for exec in [Execution::Sequential, Execution::Parallel] {
            let (p, c) = build(exec);
            let mut whole = Simulation::new(p, c.clone()).unwrap();
            let full: Vec<[u64; 3]> = (0..steps)
                .map(|_| info_bits(&whole.step().unwrap()))
                .collect();
            let end = fingerprint(&whole);
            // Sequential and parallel runs agree bit for bit.
            match &reference {
                None => reference = Some(end.clone()),
                Some(r) => assert!(*r == end, "{name}: parallel and sequential runs differ"),
            }
            for split in [1, 6, 7, steps / 2 + 3, steps - 1] {
                let (p, c) = build(exec);
                let mut first = Simulation::new(p, c).unwrap();
                let mut history: Vec<[u64; 3]> = (0..split)
                    .map(|_| info_bits(&first.step().unwrap()))
                    .collect();
                // Through the flat form a restart file stores.
                let sections = first.state().to_sections();
                drop(first);
                let state = SimulationState::from_sections(&sections).unwrap();
                let (_, fresh_config) = build(exec);
                let mut second = Simulation::from_state(fresh_config, state).unwrap();
                history.extend((split..steps).map(|_| info_bits(&second.step().unwrap())));
                assert_eq!(history, full, "{name}: step sequence, split at {split}");
                assert!(
                    fingerprint(&second) == end,
                    "{name} ({exec:?}): state after {steps} steps differs when split at {split}"
                );
                assert_eq!(second.diagnostics(), whole.diagnostics());
            }
        }
        let (p, c) = build(Execution::Parallel);
        let mut sim = Simulation::new(p, c).unwrap();
        for _ in 0..steps {
            sim.step().unwrap();
        }
        let d = sim.diagnostics();
        vec![
            d.injected_particles as u64,
            d.vented_particles as u64,
            d.escaped_particles as u64,
        ]
    }

    #[test]
    fn split_filling_run_is_bitwise_identical() {
        let counts = check_split_runs("filling", filling, 120);
        // The run exercised what it is meant to: injection and venting.
        assert!(counts[0] > 0, "no particle injected");
        assert!(counts[1] > 0, "no particle vented: {counts:?}");
    }

    #[test]
    fn split_sloshing_run_is_bitwise_identical() {
        let counts = check_split_runs("sloshing", sloshing, 60);
        assert!(counts[2] > 0, "no particle outside the domain box");
    }

    #[test]
    fn time_step_limit_matches_the_stable_time_step() {
        for build in [filling, sloshing] {
            let (p, c) = build(Execution::Sequential);
            let mut sim = Simulation::new(p, c).unwrap();
            for _ in 0..10 {
                sim.step().unwrap();
                let lim = sim.time_step_limit();
                assert_eq!(lim.dt.to_bits(), sim.stable_time_step().to_bits());
                let id = lim.particle_id.expect("a particle limits");
                assert!(sim.particles.id.contains(&id));
            }
        }
        let (p, mut c) = sloshing(Execution::Sequential);
        c.max_dt = Some(1e-9);
        let sim = Simulation::new(p, c).unwrap();
        let lim = sim.time_step_limit();
        assert_eq!((lim.dt, lim.particle_id), (1e-9, None));
        assert_eq!(lim.criterion, TimeStepCriterion::MaxDt);
    }

    #[test]
    fn bad_sections_and_mismatched_states_are_refused() {
        let (p, c) = filling(Execution::Sequential);
        let mut sim = Simulation::new(p, c.clone()).unwrap();
        for _ in 0..3 {
            sim.step().unwrap();
        }
        let sections = sim.state().to_sections();
        let n = sim.particles.len();
        let err = |s: &[(String, StateSection)]| {
            SimulationState::<2>::from_sections(s)
                .expect_err("refused")
                .to_string()
        };
        let without: Vec<_> = sections
            .iter()
            .filter(|(name, _)| name != "sph.velocity")
            .cloned()
            .collect();
        assert!(err(&without).contains("`sph.velocity` is missing"));
        let mut short = sections.clone();
        if let StateSection::F64(v) = &mut short[4].1 {
            v.pop();
        }
        let e = err(&short);
        assert!(
            e.contains(&format!("`sph.density` has {} values, expected {n}", n - 1)),
            "{e}"
        );
        let mut kind = sections.clone();
        if let StateSection::U64(v) = &mut kind[10].1 {
            v[0] = 7;
        }
        assert!(err(&kind).contains("expected 0 (fluid), 1 (wall) or 2 (inflow)"));
        let mut typed = sections.clone();
        typed[11].1 = StateSection::F64(vec![0.0; n]);
        assert!(err(&typed).contains("`sph.id` holds f64 values, expected u64"));
        let e = SimulationState::<3>::from_sections(&sections)
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("expected dimension 3 (the state of a 2D run)"),
            "{e}"
        );
        // A configuration without the inlet does not fit.
        let state = SimulationState::<2>::from_sections(&sections).unwrap();
        let mut other = c.clone();
        other.inlets.clear();
        let e = Simulation::from_state(other, state.clone())
            .expect_err("refused")
            .to_string();
        assert!(e.contains("has 1 values, expected 0"), "{e}");
        // Corrupted particle data is refused by the same checks as Simulation::new.
        let mut bad = state.clone();
        bad.particles.density[3] = f64::NAN;
        let e = Simulation::from_state(c.clone(), bad)
            .expect_err("refused")
            .to_string();
        assert!(e.contains("density must be positive and finite"), "{e}");
        let mut bad = state;
        bad.previous_dt = -1.0;
        let e = Simulation::from_state(c, bad)
            .expect_err("refused")
            .to_string();
        assert!(e.contains("previous_dt"), "{e}");
    }

    #[test]
    fn fill_times_are_restored_and_checked() {
        let mask = vec![true, true, false, true];
        let mut t = FillTracker::<2>::new(
            Vector2::zeros(),
            1.0,
            [2, 2],
            mask.clone(),
            vec![0; 4],
            0.75,
        )
        .unwrap();
        t.restore_fill_times(&[0.5, f64::NAN, f64::NAN, 0.0])
            .unwrap();
        assert_eq!(t.fill_times()[0], 0.5);
        assert!(t.fill_times()[1].is_nan());
        assert!(t.restore_fill_times(&[0.5]).is_err());
        let e = t
            .restore_fill_times(&[0.5, f64::NAN, f64::INFINITY, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("node 2 is inf s"), "{e}");
        assert!(t.restore_fill_times(&[-1.0, 0.0, f64::NAN, 0.0]).is_err());
    }
}
