//! Snapshots of a running [`DarcySolver`] for restart files.
//!
//! [`snapshot`] copies everything that evolves during a fill (time, step counter, fill factors
//! `f_a` of the control volumes, fill times, nodal pressures, which gates have opened, the dry
//! spots found so far, why the fill ended and the solve statistics); [`restore`] rebuilds the
//! solver from the problem (conductances and control volumes are recomputed, bit for bit, from
//! the same problem) and puts the snapshot back. A fill split in two by snapshot / restore is
//! bitwise identical to an uninterrupted one: the only thing not carried over is the cached
//! Cholesky factorisation, which is recomputed from the same matrix and ordering.
//!
//! [`DarcyState::to_sections`] / [`DarcyState::from_sections`] flatten the state into named
//! `f64` arrays (flags as 0/1, counts as exact integers below 2^53) for the checkpoint
//! container of the `output` crate.

use crate::problem::DarcyProblem;
use crate::solver::{Completion, DarcySolver, DrySpot, SolveStats};
use crate::DarcyError;

/// Everything about a fill in progress that is not recomputed from the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct DarcyState {
    /// Time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: usize,
    /// Fill factor of each node's control volume, in [0, 1].
    pub fill_factor: Vec<f64>,
    /// Whether each node counts as filled.
    pub filled: Vec<bool>,
    /// Whether each node lies in a dry spot.
    pub trapped: Vec<bool>,
    /// Fill time of each node, s (NaN until filled).
    pub fill_time: Vec<f64>,
    /// Nodal pressure of the last solve, Pa.
    pub pressure: Vec<f64>,
    /// Whether each inlet gate has opened (its CVs were filled when it did).
    pub inlet_activated: Vec<bool>,
    /// Dry spots found so far.
    pub dry_spots: Vec<DrySpot>,
    /// Why the fill ended, if it did.
    pub completion: Option<Completion>,
    /// Pressure-solve statistics so far.
    pub stats: SolveStats,
}

/// What can be wrong with a snapshot.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// A section is missing.
    #[error("darcy state: section `{section}` is missing (sections found: {found})")]
    MissingSection {
        /// The section looked for.
        section: String,
        /// The sections present.
        found: String,
    },
    /// A section has the wrong length.
    #[error("darcy state: section `{section}` has {found} values, expected {expected}")]
    Length {
        /// The section.
        section: String,
        /// Its expected length.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A value is out of its range.
    #[error("darcy state: section `{section}` value {index} is {value}, expected {expected}")]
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
    /// The problem handed to [`restore`] is invalid.
    #[error(transparent)]
    Solver(#[from] DarcyError),
}

/// Copies the evolving state of `solver`.
pub fn snapshot(solver: &DarcySolver) -> DarcyState {
    DarcyState {
        time: solver.time,
        steps: solver.steps,
        fill_factor: solver.fill.clone(),
        filled: solver.filled.clone(),
        trapped: solver.trapped.clone(),
        fill_time: solver.fill_time.clone(),
        pressure: solver.pressure.clone(),
        inlet_activated: solver.activated.clone(),
        dry_spots: solver.dry_spots.clone(),
        completion: solver.completion,
        stats: solver.stats,
    }
}

/// Builds the solver of `problem` (see [`DarcySolver::new`]) and continues it from `state`.
/// Fails if the problem is invalid or the state does not fit it (node or inlet count, node
/// indices of the dry spots).
pub fn restore(problem: DarcyProblem, state: &DarcyState) -> Result<DarcySolver, StateError> {
    let mut s = DarcySolver::new(problem)?;
    let nn = s.fill.len();
    let ni = s.activated.len();
    let len = |section: &str, expected: usize, found: usize| {
        if expected == found {
            Ok(())
        } else {
            Err(StateError::Length {
                section: section.into(),
                expected,
                found,
            })
        }
    };
    len("fill_factor", nn, state.fill_factor.len())?;
    len("filled", nn, state.filled.len())?;
    len("trapped", nn, state.trapped.len())?;
    len("fill_time", nn, state.fill_time.len())?;
    len("pressure", nn, state.pressure.len())?;
    len("inlet_activated", ni, state.inlet_activated.len())?;
    for (k, spot) in state.dry_spots.iter().enumerate() {
        if let Some(&a) = spot.nodes.iter().find(|&&a| a >= nn) {
            return Err(StateError::Value {
                section: format!("dry spot {k} nodes"),
                index: a,
                value: a as f64,
                expected: "a node index below the node count",
            });
        }
    }
    if !(state.time.is_finite() && state.time >= 0.0) {
        return Err(StateError::Value {
            section: "time".into(),
            index: 0,
            value: state.time,
            expected: "finite and >= 0 s",
        });
    }
    s.time = state.time;
    s.steps = state.steps;
    s.fill.clone_from(&state.fill_factor);
    s.filled.clone_from(&state.filled);
    s.trapped.clone_from(&state.trapped);
    s.fill_time.clone_from(&state.fill_time);
    s.pressure.clone_from(&state.pressure);
    s.activated.clone_from(&state.inlet_activated);
    s.dry_spots.clone_from(&state.dry_spots);
    s.completion = state.completion;
    s.stats = state.stats;
    s.system = None;
    Ok(s)
}

fn completion_code(c: Option<Completion>) -> f64 {
    match c {
        None => 0.0,
        Some(Completion::Filled) => 1.0,
        Some(Completion::FilledWithDrySpots) => 2.0,
        Some(Completion::EndTime) => 3.0,
        Some(Completion::MaxSteps) => 4.0,
        Some(Completion::Stalled) => 5.0,
    }
}

const HEADER: &str = "darcy.header";
const HEADER_LEN: usize = 11;

impl DarcyState {
    /// The state as named `f64` arrays: `darcy.header` (time, steps, completion code, the
    /// solve statistics, node / inlet / dry-spot counts), the nodal arrays `darcy.fill_factor`,
    /// `darcy.filled`, `darcy.trapped`, `darcy.fill_time`, `darcy.pressure`, the gate flags
    /// `darcy.inlet_activated`, and the dry spots `darcy.dry_spots` (node count, measure,
    /// centroid x y z, time per spot) and `darcy.dry_spot_nodes` (all their nodes).
    pub fn to_sections(&self) -> Vec<(String, Vec<f64>)> {
        let flags = |v: &[bool]| v.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
        let header = vec![
            self.time,
            self.steps as f64,
            completion_code(self.completion),
            self.stats.solves as f64,
            self.stats.factorizations as f64,
            self.stats.factorization_reuses as f64,
            self.stats.total_seconds,
            self.stats.max_unknowns as f64,
            self.fill_factor.len() as f64,
            self.inlet_activated.len() as f64,
            self.dry_spots.len() as f64,
        ];
        let mut spots = Vec::with_capacity(6 * self.dry_spots.len());
        let mut spot_nodes = Vec::new();
        for d in &self.dry_spots {
            spots.extend([
                d.nodes.len() as f64,
                d.measure,
                d.centroid[0],
                d.centroid[1],
                d.centroid[2],
                d.time,
            ]);
            spot_nodes.extend(d.nodes.iter().map(|&a| a as f64));
        }
        vec![
            (HEADER.into(), header),
            ("darcy.fill_factor".into(), self.fill_factor.clone()),
            ("darcy.filled".into(), flags(&self.filled)),
            ("darcy.trapped".into(), flags(&self.trapped)),
            ("darcy.fill_time".into(), self.fill_time.clone()),
            ("darcy.pressure".into(), self.pressure.clone()),
            ("darcy.inlet_activated".into(), flags(&self.inlet_activated)),
            ("darcy.dry_spots".into(), spots),
            ("darcy.dry_spot_nodes".into(), spot_nodes),
        ]
    }

    /// Inverse of [`DarcyState::to_sections`]; other sections (e.g. of another solver in the
    /// same checkpoint) are ignored. Every length, flag and count is checked.
    pub fn from_sections(sections: &[(String, Vec<f64>)]) -> Result<DarcyState, StateError> {
        let get = |name: &str| -> Result<&[f64], StateError> {
            sections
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
                })
        };
        let exact = |name: &str, expected: usize| -> Result<&[f64], StateError> {
            let v = get(name)?;
            if v.len() != expected {
                return Err(StateError::Length {
                    section: name.into(),
                    expected,
                    found: v.len(),
                });
            }
            Ok(v)
        };
        let int = |name: &str, index: usize, value: f64| -> Result<usize, StateError> {
            if value >= 0.0 && value.fract() == 0.0 && value < 9.007_199_254_740_992e15 {
                Ok(value as usize)
            } else {
                Err(StateError::Value {
                    section: name.into(),
                    index,
                    value,
                    expected: "a non-negative integer below 2^53",
                })
            }
        };
        let flags = |name: &str, v: &[f64]| -> Result<Vec<bool>, StateError> {
            v.iter()
                .enumerate()
                .map(|(i, &x)| {
                    if x == 0.0 || x == 1.0 {
                        Ok(x == 1.0)
                    } else {
                        Err(StateError::Value {
                            section: name.into(),
                            index: i,
                            value: x,
                            expected: "0 or 1",
                        })
                    }
                })
                .collect()
        };
        let h = exact(HEADER, HEADER_LEN)?;
        let completion = match int(HEADER, 2, h[2])? {
            0 => None,
            1 => Some(Completion::Filled),
            2 => Some(Completion::FilledWithDrySpots),
            3 => Some(Completion::EndTime),
            4 => Some(Completion::MaxSteps),
            5 => Some(Completion::Stalled),
            _ => {
                return Err(StateError::Value {
                    section: HEADER.into(),
                    index: 2,
                    value: h[2],
                    expected: "a completion code 0..=5",
                })
            }
        };
        let nn = int(HEADER, 8, h[8])?;
        let ni = int(HEADER, 9, h[9])?;
        let nd = int(HEADER, 10, h[10])?;
        let spots = exact(
            "darcy.dry_spots",
            nd.checked_mul(6).ok_or(StateError::Value {
                section: HEADER.into(),
                index: 10,
                value: h[10],
                expected: "a dry-spot count",
            })?,
        )?;
        let spot_nodes = get("darcy.dry_spot_nodes")?;
        let mut dry_spots = Vec::with_capacity(nd);
        let mut offset = 0usize;
        for k in 0..nd {
            let s = &spots[6 * k..6 * k + 6];
            let count = int("darcy.dry_spots", 6 * k, s[0])?;
            let end = offset
                .checked_add(count)
                .filter(|&e| e <= spot_nodes.len())
                .ok_or(StateError::Length {
                    section: "darcy.dry_spot_nodes".into(),
                    expected: offset.saturating_add(count),
                    found: spot_nodes.len(),
                })?;
            let nodes = spot_nodes[offset..end]
                .iter()
                .enumerate()
                .map(|(i, &a)| int("darcy.dry_spot_nodes", offset + i, a))
                .collect::<Result<Vec<_>, _>>()?;
            offset = end;
            dry_spots.push(DrySpot {
                node_count: nodes.len(),
                nodes,
                measure: s[1],
                centroid: [s[2], s[3], s[4]],
                time: s[5],
            });
        }
        if offset != spot_nodes.len() {
            return Err(StateError::Length {
                section: "darcy.dry_spot_nodes".into(),
                expected: offset,
                found: spot_nodes.len(),
            });
        }
        Ok(DarcyState {
            time: h[0],
            steps: int(HEADER, 1, h[1])?,
            completion,
            stats: SolveStats {
                solves: int(HEADER, 3, h[3])?,
                factorizations: int(HEADER, 4, h[4])?,
                factorization_reuses: int(HEADER, 5, h[5])?,
                total_seconds: h[6],
                max_unknowns: int(HEADER, 7, h[7])?,
            },
            fill_factor: exact("darcy.fill_factor", nn)?.to_vec(),
            filled: flags("darcy.filled", exact("darcy.filled", nn)?)?,
            trapped: flags("darcy.trapped", exact("darcy.trapped", nn)?)?,
            fill_time: exact("darcy.fill_time", nn)?.to_vec(),
            pressure: exact("darcy.pressure", nn)?.to_vec(),
            inlet_activated: flags("darcy.inlet_activated", exact("darcy.inlet_activated", ni)?)?,
            dry_spots,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{isotropic, rectangle, ElementKind, Inlet, InletCondition, StepInfo, Vent};

    /// The dry-spot problem of `tests/filling.rs` (two gates, one vent, a race-tracking strip),
    /// with the east gate opening late: exercises gate activation, dry spots and completion.
    fn pocket() -> DarcyProblem {
        let mut mesh = rectangle(1.0, 1.0, 12, 12, ElementKind::Quad4, 0.01).unwrap();
        mesh.element_sets
            .insert("top_strip".into(), (132..144).collect());
        let left = mesh.node_set("left").unwrap().to_vec();
        let right = mesh.node_set("right").unwrap().to_vec();
        let mut p = DarcyProblem::uniform(mesh, isotropic(1e-10), 0.5, 0.1);
        p.set_permeability_in("top_strip", isotropic(3e-9)).unwrap();
        p.inlets
            .push(Inlet::new("west", left, InletCondition::Pressure(1e5)));
        let mut east = Inlet::new("east", right, InletCondition::FlowRate(2e-6));
        east.open_time = 1.0;
        p.inlets.push(east);
        p.vents.push(Vent {
            name: "vent".into(),
            nodes: vec![12 * 13 + 6],
            pressure: 0.0,
        });
        p
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn info_bits(h: &[StepInfo]) -> Vec<Vec<u64>> {
        h.iter()
            .map(|s| {
                let mut v = vec![
                    s.time.to_bits(),
                    s.dt.to_bits(),
                    s.filled_fraction.to_bits(),
                ];
                v.extend(bits(&s.inlet_pressures));
                v.extend(bits(&s.inlet_flow_rates));
                v.push(s.newly_filled as u64);
                v
            })
            .collect()
    }

    #[test]
    fn split_run_is_bitwise_identical() {
        for parallel in [false, true] {
            let mut whole = DarcySolver::new(pocket()).unwrap();
            whole.set_parallel(parallel);
            let full = whole.run().unwrap();
            assert!(full.len() >= 10, "{} steps", full.len());
            assert_eq!(whole.completion(), Some(Completion::FilledWithDrySpots));
            for split in [1, full.len() / 3, full.len() - 1] {
                let mut first = DarcySolver::new(pocket()).unwrap();
                first.set_parallel(parallel);
                let mut history: Vec<StepInfo> =
                    (0..split).map(|_| first.step().unwrap()).collect();
                // Through the flat form the checkpoint stores.
                let sections = snapshot(&first).to_sections();
                drop(first);
                let state = DarcyState::from_sections(&sections).unwrap();
                let mut second = restore(pocket(), &state).unwrap();
                second.set_parallel(parallel);
                history.extend(second.run().unwrap());
                assert_eq!(info_bits(&history), info_bits(&full), "split at {split}");
                assert_eq!(bits(second.fill_time()), bits(whole.fill_time()));
                assert_eq!(bits(second.pressure()), bits(whole.pressure()));
                assert_eq!(bits(second.fill_factor()), bits(whole.fill_factor()));
                assert_eq!(second.dry_spots(), whole.dry_spots());
                assert_eq!(second.completion(), whole.completion());
                assert_eq!(second.steps(), whole.steps());
                assert_eq!(second.time().to_bits(), whole.time().to_bits());
            }
        }
    }

    #[test]
    fn sections_round_trip_and_bad_sections_are_refused() {
        let mut s = DarcySolver::new(pocket()).unwrap();
        s.run().unwrap();
        let state = snapshot(&s);
        assert!(!state.dry_spots.is_empty());
        let sections = state.to_sections();
        let back = DarcyState::from_sections(&sections).unwrap();
        // NaN fill times compare unequal: compare bits.
        assert_eq!(bits(&back.fill_time), bits(&state.fill_time));
        assert_eq!(back.dry_spots, state.dry_spots);
        assert_eq!(back.filled, state.filled);
        assert_eq!(back.stats, state.stats);

        let without: Vec<_> = sections
            .iter()
            .filter(|(n, _)| n != "darcy.pressure")
            .cloned()
            .collect();
        let e = DarcyState::from_sections(&without).unwrap_err().to_string();
        assert!(e.contains("`darcy.pressure` is missing"), "{e}");
        let mut short = sections.clone();
        short[1].1.pop();
        let e = DarcyState::from_sections(&short).unwrap_err().to_string();
        assert!(
            e.contains("`darcy.fill_factor` has 168 values, expected 169"),
            "{e}"
        );
        let mut flag = sections.clone();
        flag[2].1[0] = 0.5;
        let e = DarcyState::from_sections(&flag).unwrap_err().to_string();
        assert!(
            e.contains("`darcy.filled` value 0 is 0.5, expected 0 or 1"),
            "{e}"
        );
        // A state of another mesh is refused by restore.
        let other = rectangle(1.0, 1.0, 4, 4, ElementKind::Quad4, 0.01).unwrap();
        let left = other.node_set("left").unwrap().to_vec();
        let mut p = DarcyProblem::uniform(other, isotropic(1e-10), 0.5, 0.1);
        p.inlets
            .push(Inlet::new("west", left, InletCondition::Pressure(1e5)));
        let e = restore(p, &state).err().expect("refused").to_string();
        assert!(
            e.contains("`fill_factor` has 169 values, expected 25"),
            "{e}"
        );
    }
}
