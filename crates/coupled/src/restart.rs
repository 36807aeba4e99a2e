//! Restart snapshots of a running [`CoupledSimulation`].
//!
//! What carries over from one coupled step to the next is the state of both sides and of the
//! driver: the SPH state ([`sph::SimulationState`]: particles, `dt^(n-1/2)`, inlets,
//! counters), the FE state ([`fem::state::FeState`]: `u^n`, `v^(n-1/2)`, the previous step and
//! the energy bookkeeping), the coupled step counter (it sets the gap-refresh cadence), the
//! coupled `dt^(n-1/2)` and, with gap-dependent porous media, the FE node positions of the last
//! gap refresh (between refreshes the particles see the medium sampled then; it is resampled
//! from them, bit for bit). The penalty contact keeps nothing between steps (its face grid is
//! rebuilt by every `compute`), the slave lists are per-step scratch.
//!
//! [`CoupledSimulation::state`] copies it; [`CoupledSimulation::restore`] puts it into a
//! simulation built exactly as the interrupted one was (same scene, same settings, same gap
//! bindings): a run split in two by `state` / `restore` is bitwise identical to an
//! uninterrupted one. [`CoupledState::to_sections`] / [`CoupledState::from_sections`] flatten
//! it into named arrays (`sph.*`, `fem.*`, `coupled.*`) for a restart file; this crate knows
//! nothing of files.

use std::sync::Arc;

use fem::state::FeState;
use nalgebra::SVector;
use sph::{SimulationState, StateSection};

use crate::driver::CoupledSimulation;
use crate::error::CoupledError;

/// Everything about a running [`CoupledSimulation`] that is not rebuilt from its scene.
#[derive(Debug, Clone)]
pub struct CoupledState<const D: usize> {
    /// The particles' state.
    pub sph: SimulationState<D>,
    /// The elements' state.
    pub fem: FeState<D>,
    /// Completed coupled steps.
    pub step: u64,
    /// Length of the last coupled step, s (0 before the first).
    pub previous_dt: f64,
    /// FE node positions of the last gap-medium refresh, m (empty without gap media).
    pub gap_positions: Vec<SVector<f64, D>>,
}

const STEP: &str = "coupled.step";
const TIMES: &str = "coupled.times";
const GAP_POSITIONS: &str = "coupled.gap_positions";

impl<const D: usize> CoupledState<D> {
    /// The state as named arrays: the SPH sections (`sph.*`, see
    /// [`SimulationState::to_sections`]), the FE sections (`fem.*`, see
    /// [`FeState::to_sections`]), `coupled.step` (u64: the step counter), `coupled.times`
    /// (f64: `dt^(n-1/2)` in s) and `coupled.gap_positions` (f64, node-major, D per node, m).
    pub fn to_sections(&self) -> Vec<(String, StateSection)> {
        let mut out = self.sph.to_sections();
        out.extend(
            self.fem
                .to_sections()
                .into_iter()
                .map(|(n, v)| (n, StateSection::F64(v))),
        );
        out.push((STEP.into(), StateSection::U64(vec![self.step])));
        out.push((TIMES.into(), StateSection::F64(vec![self.previous_dt])));
        out.push((
            GAP_POSITIONS.into(),
            StateSection::F64(
                self.gap_positions
                    .iter()
                    .flat_map(|x| x.iter().copied())
                    .collect(),
            ),
        ));
        out
    }

    /// Inverse of [`CoupledState::to_sections`]; other sections are ignored. Fails naming the
    /// section that is missing or malformed.
    pub fn from_sections(sections: &[(String, StateSection)]) -> Result<Self, CoupledError> {
        let bad = |m: String| CoupledError::InvalidInput(format!("coupled restart state: {m}"));
        let sph = SimulationState::<D>::from_sections(sections).map_err(|e| bad(e.to_string()))?;
        let floats: Vec<(String, Vec<f64>)> = sections
            .iter()
            .filter_map(|(n, s)| match s {
                StateSection::F64(v) if n.starts_with("fem.") => Some((n.clone(), v.clone())),
                _ => None,
            })
            .collect();
        let fem = FeState::<D>::from_sections(&floats).map_err(|e| bad(e.to_string()))?;
        let find = |name: &str| {
            sections
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, s)| s)
                .ok_or_else(|| bad(format!("section `{name}` is missing")))
        };
        let step = match find(STEP)? {
            StateSection::U64(v) if v.len() == 1 => v[0],
            other => {
                return Err(bad(format!(
                    "section `{STEP}` must hold one u64, found {other:?}"
                )))
            }
        };
        let previous_dt = match find(TIMES)? {
            StateSection::F64(v) if v.len() == 1 => v[0],
            other => {
                return Err(bad(format!(
                    "section `{TIMES}` must hold one f64 (s), found {other:?}"
                )))
            }
        };
        let gap_positions = match find(GAP_POSITIONS)? {
            StateSection::F64(v) if v.len() % D == 0 => v
                .chunks_exact(D)
                .map(SVector::<f64, D>::from_column_slice)
                .collect(),
            StateSection::F64(v) => {
                return Err(bad(format!(
                    "section `{GAP_POSITIONS}` has {} values, expected a multiple of {D} (D components per node)",
                    v.len()
                )))
            }
            other => {
                return Err(bad(format!(
                    "section `{GAP_POSITIONS}` must hold f64 positions (m), found {other:?}"
                )))
            }
        };
        Ok(CoupledState {
            sph,
            fem,
            step,
            previous_dt,
            gap_positions,
        })
    }
}

impl<const D: usize> CoupledSimulation<D> {
    /// Copies the evolving state (see the module documentation).
    pub fn state(&self) -> CoupledState<D> {
        CoupledState {
            sph: self.sph.state(),
            fem: fem::state::snapshot(&self.fem),
            step: self.step,
            previous_dt: self.previous_dt,
            gap_positions: self.gap_positions.clone(),
        }
    }

    /// Continues this simulation, built exactly as the one `state` came from (same scene,
    /// settings and gap bindings, no step taken), from `state`. Fails, leaving `self` as it
    /// was, if this simulation has stepped, if the step counters of the two sides and of the
    /// driver disagree, if `dt^(n-1/2)` differs between the driver and the sides, if the gap
    /// positions do not match the FE nodes (or gap media are present on one side only) or if
    /// either side refuses its state.
    pub fn restore(&mut self, state: CoupledState<D>) -> Result<(), CoupledError> {
        let bad = |m: String| CoupledError::InvalidInput(format!("coupled restart state: {m}"));
        if self.step != 0 {
            return Err(bad(format!(
                "restore into a fresh simulation (this one has done {} steps)",
                self.step
            )));
        }
        if state.sph.step != state.step || state.fem.steps != state.step {
            return Err(bad(format!(
                "step counters disagree: coupled {}, SPH {}, FE {}",
                state.step, state.sph.step, state.fem.steps
            )));
        }
        if !(state.previous_dt.is_finite() && state.previous_dt >= 0.0) {
            return Err(bad(format!(
                "dt^(n-1/2) must be finite and >= 0 s, found {}",
                state.previous_dt
            )));
        }
        if state.sph.previous_dt != state.previous_dt || state.fem.dt_prev != state.previous_dt {
            return Err(bad(format!(
                "dt^(n-1/2) disagrees: coupled {} s, SPH {} s, FE {} s",
                state.previous_dt, state.sph.previous_dt, state.fem.dt_prev
            )));
        }
        let n_nodes = self.fem.positions().len();
        let expected = if self.gap.is_some() { n_nodes } else { 0 };
        if state.gap_positions.len() != expected {
            return Err(bad(format!(
                "{} gap-refresh positions, expected {expected} ({})",
                state.gap_positions.len(),
                if self.gap.is_some() {
                    "one per FE node: this simulation has gap media"
                } else {
                    "none: this simulation has no gap media"
                }
            )));
        }
        if let Some(i) = state
            .gap_positions
            .iter()
            .position(|x| !x.iter().all(|c| c.is_finite()))
        {
            return Err(bad(format!(
                "gap-refresh position of node {i} is not finite"
            )));
        }
        let gap = match &self.gap {
            Some(g) => Some(
                g.resampled(&state.gap_positions)
                    .map_err(|e| bad(format!("resampling the gap media: {e}")))?,
            ),
            None => None,
        };
        let fem = fem::state::restore(self.fem_model.clone(), &state.fem)
            .map_err(|e| bad(e.to_string()))?;
        let mut config = self.sph.config.clone();
        if let Some(g) = &gap {
            config.porous = Some(Arc::new(g.clone()));
        }
        let sph = sph::Simulation::from_state(config, state.sph).map_err(|e| bad(e.to_string()))?;
        self.sph = sph;
        self.fem = fem;
        self.gap = gap;
        self.gap_positions = state.gap_positions;
        self.step = state.step;
        self.previous_dt = state.previous_dt;
        Ok(())
    }
}
