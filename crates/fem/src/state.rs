//! Snapshots of a running [`FeSolver`] for restart files.
//!
//! The central-difference state at time level `t^n` is `u^n`, `v^{n-1/2}` and the previous
//! step length; the energy bookkeeping also needs the previous step's work and damping forces
//! (trapezoidal rule) and its accumulated external work and damping. [`snapshot`] copies all of
//! them (plus the last internal forces and reactions, which are outputs, and any coupling force
//! already added for the next step); [`restore`] rebuilds the solver from the model (element
//! data, masses and the stable step are recomputed bit for bit from the same model) and puts
//! the snapshot back, positions as `X + u` exactly as the step computes them. A run split in
//! two by snapshot / restore is therefore bitwise identical to an uninterrupted one.
//!
//! [`FeState::to_sections`] / [`FeState::from_sections`] flatten the state into named `f64`
//! arrays (vectors node-major, `D` components each) for the checkpoint container of the
//! `output` crate.

use nalgebra::SVector;

use crate::model::FeModel;
use crate::solver::{Energies, FeSolver};
use crate::FemError;

/// Everything about an explicit FE run in progress that is not recomputed from the model.
#[derive(Debug, Clone, PartialEq)]
pub struct FeState<const D: usize> {
    /// Time `t^n`, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Length of the last step, s (0 before the first).
    pub dt_prev: f64,
    /// Displacements `u^n`, m.
    pub displacement: Vec<SVector<f64, D>>,
    /// Velocities at the half step `v^{n-1/2}`, m/s.
    pub velocity: Vec<SVector<f64, D>>,
    /// External plus reaction force of the last step (trapezoidal work), N.
    pub work_force_prev: Vec<SVector<f64, D>>,
    /// Mass-damping force of the last step, N.
    pub damping_force_prev: Vec<SVector<f64, D>>,
    /// Support reactions of the last step, N.
    pub reaction_force: Vec<SVector<f64, D>>,
    /// Internal forces of the last step, N.
    pub internal_force: Vec<SVector<f64, D>>,
    /// Coupling forces already accumulated for the next step, N.
    pub coupling_force: Vec<SVector<f64, D>>,
    /// Energy balance of the last step (external work and damping are running sums), J.
    pub energies: Energies,
}

/// What can be wrong with a snapshot.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// A section is missing.
    #[error("fem state: section `{section}` is missing (sections found: {found})")]
    MissingSection {
        /// The section looked for.
        section: String,
        /// The sections present.
        found: String,
    },
    /// A section has the wrong length.
    #[error("fem state: section `{section}` has {found} values, expected {expected}")]
    Length {
        /// The section.
        section: String,
        /// Its expected length.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A value is out of its range.
    #[error("fem state: section `{section}` value {index} is {value}, expected {expected}")]
    Value {
        /// The section.
        section: String,
        /// Index of the value in the section.
        index: usize,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The model handed to [`restore`] is invalid.
    #[error(transparent)]
    Solver(#[from] FemError),
}

/// Copies the evolving state of `solver`.
pub fn snapshot<const D: usize>(solver: &FeSolver<D>) -> FeState<D> {
    FeState {
        time: solver.time,
        steps: solver.steps,
        dt_prev: solver.dt_prev,
        displacement: solver.displacement.clone(),
        velocity: solver.velocity.clone(),
        work_force_prev: solver.work_force_prev.clone(),
        damping_force_prev: solver.damping_force_prev.clone(),
        reaction_force: solver.reaction_force.clone(),
        internal_force: solver.internal_force.clone(),
        coupling_force: solver.coupling_force.clone(),
        energies: solver.energies,
    }
}

/// Builds the solver of `model` (see [`FeSolver::new`]) and continues it from `state`. Fails
/// if the model is invalid or the state has another node count or non-finite values.
pub fn restore<const D: usize>(
    model: FeModel<D>,
    state: &FeState<D>,
) -> Result<FeSolver<D>, StateError> {
    let mut s = FeSolver::new(model)?;
    let nn = s.displacement.len();
    let fields: [(&str, &Vec<SVector<f64, D>>); 7] = [
        ("displacement", &state.displacement),
        ("velocity", &state.velocity),
        ("work_force_prev", &state.work_force_prev),
        ("damping_force_prev", &state.damping_force_prev),
        ("reaction_force", &state.reaction_force),
        ("internal_force", &state.internal_force),
        ("coupling_force", &state.coupling_force),
    ];
    for (name, v) in fields {
        if v.len() != nn {
            return Err(StateError::Length {
                section: name.into(),
                expected: nn,
                found: v.len(),
            });
        }
        if let Some(i) = v.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
            return Err(StateError::Value {
                section: name.into(),
                index: i,
                value: v[i].iter().copied().find(|c| !c.is_finite()).unwrap_or(0.0),
                expected: "finite values",
            });
        }
    }
    for (name, value) in [("time", state.time), ("dt_prev", state.dt_prev)] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(StateError::Value {
                section: name.into(),
                index: 0,
                value,
                expected: "finite and >= 0 s",
            });
        }
    }
    s.time = state.time;
    s.steps = state.steps;
    s.dt_prev = state.dt_prev;
    s.displacement.clone_from(&state.displacement);
    s.velocity.clone_from(&state.velocity);
    s.work_force_prev.clone_from(&state.work_force_prev);
    s.damping_force_prev.clone_from(&state.damping_force_prev);
    s.reaction_force.clone_from(&state.reaction_force);
    s.internal_force.clone_from(&state.internal_force);
    s.coupling_force.clone_from(&state.coupling_force);
    s.energies = state.energies;
    let reference = s.mesh().nodes().to_vec();
    for ((x, x0), u) in s.position.iter_mut().zip(&reference).zip(&s.displacement) {
        *x = x0 + u;
    }
    Ok(s)
}

const HEADER: &str = "fem.header";
const HEADER_LEN: usize = 11;
const VECTORS: [&str; 7] = [
    "fem.displacement",
    "fem.velocity",
    "fem.work_force_prev",
    "fem.damping_force_prev",
    "fem.reaction_force",
    "fem.internal_force",
    "fem.coupling_force",
];

impl<const D: usize> FeState<D> {
    fn vectors(&self) -> [&Vec<SVector<f64, D>>; 7] {
        [
            &self.displacement,
            &self.velocity,
            &self.work_force_prev,
            &self.damping_force_prev,
            &self.reaction_force,
            &self.internal_force,
            &self.coupling_force,
        ]
    }

    /// The state as named `f64` arrays: `fem.header` (D, time, steps, dt_prev, node count and
    /// the six [`Energies`] fields) and the nodal vectors `fem.displacement`, `fem.velocity`,
    /// `fem.work_force_prev`, `fem.damping_force_prev`, `fem.reaction_force`,
    /// `fem.internal_force`, `fem.coupling_force` (node-major, D components per node).
    pub fn to_sections(&self) -> Vec<(String, Vec<f64>)> {
        let e = &self.energies;
        let mut out = vec![(
            HEADER.to_string(),
            vec![
                D as f64,
                self.time,
                self.steps as f64,
                self.dt_prev,
                self.displacement.len() as f64,
                e.time,
                e.internal,
                e.hourglass,
                e.kinetic,
                e.external_work,
                e.damping,
            ],
        )];
        for (name, v) in VECTORS.iter().zip(self.vectors()) {
            out.push((
                name.to_string(),
                v.iter().flat_map(|x| x.iter().copied()).collect(),
            ));
        }
        out
    }

    /// Inverse of [`FeState::to_sections`]; other sections are ignored. Lengths, the
    /// dimension and the counts are checked.
    pub fn from_sections(sections: &[(String, Vec<f64>)]) -> Result<FeState<D>, StateError> {
        let get = |name: &str, expected: usize| -> Result<&[f64], StateError> {
            let v = sections
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.as_slice())
                .ok_or_else(|| StateError::MissingSection {
                    section: name.into(),
                    found: sections
                        .iter()
                        .map(|(n, _)| n.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                })?;
            if v.len() != expected {
                return Err(StateError::Length {
                    section: name.into(),
                    expected,
                    found: v.len(),
                });
            }
            Ok(v)
        };
        let int = |index: usize, value: f64| -> Result<u64, StateError> {
            if value >= 0.0 && value.fract() == 0.0 && value < 9.007_199_254_740_992e15 {
                Ok(value as u64)
            } else {
                Err(StateError::Value {
                    section: HEADER.into(),
                    index,
                    value,
                    expected: "a non-negative integer below 2^53",
                })
            }
        };
        let h = get(HEADER, HEADER_LEN)?;
        if h[0] != D as f64 {
            return Err(StateError::Value {
                section: HEADER.into(),
                index: 0,
                value: h[0],
                expected: if D == 2 {
                    "dimension 2 (this model is 2D)"
                } else {
                    "dimension 3 (this model is 3D)"
                },
            });
        }
        let nn = int(4, h[4])? as usize;
        let len = nn.checked_mul(D).ok_or(StateError::Value {
            section: HEADER.into(),
            index: 4,
            value: h[4],
            expected: "a node count",
        })?;
        let mut vectors: Vec<Vec<SVector<f64, D>>> = Vec::with_capacity(VECTORS.len());
        for name in VECTORS {
            let flat = get(name, len)?;
            vectors.push(
                flat.chunks_exact(D)
                    .map(SVector::<f64, D>::from_column_slice)
                    .collect(),
            );
        }
        let mut it = vectors.into_iter();
        let mut next = || it.next().expect("seven vectors");
        Ok(FeState {
            time: h[1],
            steps: int(2, h[2])?,
            dt_prev: h[3],
            displacement: next(),
            velocity: next(),
            work_force_prev: next(),
            damping_force_prev: next(),
            reaction_force: next(),
            internal_force: next(),
            coupling_force: next(),
            energies: Energies {
                time: h[5],
                internal: h[6],
                hourglass: h[7],
                kinetic: h[8],
                external_work: h[9],
                damping: h[10],
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LinearElastic, Mesh, TimeCurve};
    use nalgebra::Vector3;

    /// A damped foam block, base fixed, top pressed by a ramped pressure, one side pushed at a
    /// prescribed velocity, plus a coupling force every step: every term of the update and of
    /// the energy balance is active.
    fn model() -> FeModel<3> {
        let mesh = Mesh::<3>::block([0.0; 3], [0.1, 0.1, 0.2], [3, 3, 5]).unwrap();
        let top = mesh.outer_faces_on_node_set("zmax").unwrap();
        let mut m = FeModel::new(mesh);
        m.add_part("all", LinearElastic::new(5e7, 0.3, 100.0))
            .unwrap();
        m.fix("zmin", &[0, 1, 2]).unwrap();
        m.prescribe_velocity("zmax", 0, -0.01, TimeCurve::Ramp { duration: 2e-4 })
            .unwrap();
        m.add_pressure(&top, 1e4, TimeCurve::Ramp { duration: 1e-3 })
            .unwrap();
        m.controls.mass_damping = 50.0;
        m
    }

    fn push(s: &mut FeSolver<3>) {
        let n = s.mesh().node_set("ymax").unwrap()[0];
        let t = s.time();
        s.external_force_mut()[n] += Vector3::new(0.0, -1.0 + 1e3 * t, 0.5);
    }

    fn bits(v: &[SVector<f64, 3>]) -> Vec<u64> {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()))
            .collect()
    }

    fn energy_bits(e: Energies) -> [u64; 6] {
        [
            e.time.to_bits(),
            e.internal.to_bits(),
            e.hourglass.to_bits(),
            e.kinetic.to_bits(),
            e.external_work.to_bits(),
            e.damping.to_bits(),
        ]
    }

    #[test]
    fn split_run_is_bitwise_identical() {
        for parallel in [false, true] {
            let mut mdl = model();
            mdl.controls.parallel = parallel;
            let mut whole = FeSolver::new(mdl.clone()).unwrap();
            let dt = 0.9 * whole.stable_time_step();
            let n = 300;
            let mut history = Vec::new();
            for _ in 0..n {
                push(&mut whole);
                whole.step(dt).unwrap();
                history.push(energy_bits(whole.energies()));
            }
            // The run does something: work done, energy balanced.
            let e = whole.energies();
            assert!(e.external_work.abs() > 0.0 && e.damping > 0.0 && e.kinetic > 0.0);
            for split in [1, 137, n - 1] {
                let mut first = FeSolver::new(mdl.clone()).unwrap();
                let mut h = Vec::new();
                for _ in 0..split {
                    push(&mut first);
                    first.step(dt).unwrap();
                    h.push(energy_bits(first.energies()));
                }
                // A coupling force already added before the snapshot must survive it too.
                push(&mut first);
                let sections = snapshot(&first).to_sections();
                drop(first);
                let state = FeState::<3>::from_sections(&sections).unwrap();
                let mut second = restore(mdl.clone(), &state).unwrap();
                second.step(dt).unwrap();
                h.push(energy_bits(second.energies()));
                for _ in split + 1..n {
                    push(&mut second);
                    second.step(dt).unwrap();
                    h.push(energy_bits(second.energies()));
                }
                assert_eq!(h, history, "split at {split}, parallel {parallel}");
                assert_eq!(bits(second.positions()), bits(whole.positions()));
                assert_eq!(bits(second.displacements()), bits(whole.displacements()));
                assert_eq!(bits(second.velocities()), bits(whole.velocities()));
                assert_eq!(
                    bits(second.reaction_forces()),
                    bits(whole.reaction_forces())
                );
                assert_eq!(second.steps(), whole.steps());
                assert_eq!(second.time().to_bits(), whole.time().to_bits());
            }
        }
    }

    #[test]
    fn bad_sections_are_refused() {
        let mut s = FeSolver::new(model()).unwrap();
        let dt = s.stable_time_step();
        for _ in 0..5 {
            s.step(dt).unwrap();
        }
        let sections = snapshot(&s).to_sections();
        let back = FeState::<3>::from_sections(&sections).unwrap();
        assert_eq!(back, snapshot(&s));
        let e = FeState::<2>::from_sections(&sections)
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected dimension 2"), "{e}");
        let without: Vec<_> = sections[..3].to_vec();
        let e = FeState::<3>::from_sections(&without)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`fem.work_force_prev` is missing"), "{e}");
        let mut short = sections.clone();
        short[2].1.truncate(5);
        let e = FeState::<3>::from_sections(&short).unwrap_err().to_string();
        assert!(
            e.contains("`fem.velocity` has 5 values, expected 288"),
            "{e}"
        );
        // A state of another mesh is refused by restore.
        let mut small = FeModel::new(Mesh::<3>::block([0.0; 3], [0.1; 3], [1, 1, 1]).unwrap());
        small
            .add_part("all", LinearElastic::new(5e7, 0.3, 100.0))
            .unwrap();
        let e = restore(small, &back).err().expect("refused").to_string();
        assert!(
            e.contains("`displacement` has 96 values, expected 8"),
            "{e}"
        );
        let mut nan = back.clone();
        nan.velocity[3].y = f64::NAN;
        let e = restore(model(), &nan).err().expect("refused").to_string();
        assert!(e.contains("`velocity` value 3 is NaN"), "{e}");
    }
}
