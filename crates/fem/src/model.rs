//! The FE model: mesh, one material per element set, boundary conditions, loads and controls.

use nalgebra::SVector;

use crate::material::LinearElastic;
use crate::mesh::Mesh;
use crate::surface::{face_node_areas, face_normal, Face};
use crate::FemError;

/// Dimensionless time function multiplying a load or a prescribed velocity.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeCurve {
    /// Factor 1 at all times.
    Constant,
    /// Linear rise from 0 at t = 0 to 1 at t = `duration` (s), then 1.
    Ramp { duration: f64 },
    /// Piecewise linear through `(time s, factor)` points sorted by time; held constant outside.
    Table(Vec<(f64, f64)>),
}

impl TimeCurve {
    /// The factor at time `t` (s).
    pub fn factor(&self, t: f64) -> f64 {
        match self {
            TimeCurve::Constant => 1.0,
            TimeCurve::Ramp { duration } => {
                if *duration <= 0.0 {
                    1.0
                } else {
                    (t / duration).clamp(0.0, 1.0)
                }
            }
            TimeCurve::Table(points) => {
                let Some(first) = points.first() else {
                    return 0.0;
                };
                if t <= first.0 {
                    return first.1;
                }
                for w in points.windows(2) {
                    let ((t0, f0), (t1, f1)) = (w[0], w[1]);
                    if t <= t1 {
                        return if t1 > t0 {
                            f0 + (f1 - f0) * (t - t0) / (t1 - t0)
                        } else {
                            f1
                        };
                    }
                }
                points[points.len() - 1].1
            }
        }
    }

    fn validate(&self) -> Result<(), FemError> {
        match self {
            TimeCurve::Constant => Ok(()),
            TimeCurve::Ramp { duration } if duration.is_finite() && *duration >= 0.0 => Ok(()),
            TimeCurve::Ramp { duration } => Err(FemError::InvalidParameter {
                what: "ramp duration (s)",
                expected: "finite and >= 0",
                found: *duration,
            }),
            TimeCurve::Table(points) => {
                if points.is_empty() {
                    return Err(FemError::InvalidParameter {
                        what: "time table length",
                        expected: "at least one (time, factor) point",
                        found: 0.0,
                    });
                }
                for w in points.windows(2) {
                    if !(w[1].0 >= w[0].0) {
                        return Err(FemError::InvalidParameter {
                            what: "time table",
                            expected: "times in increasing order",
                            found: w[1].0,
                        });
                    }
                }
                Ok(())
            }
        }
    }
}

/// Motion imposed on one velocity component of a group of nodes.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// Velocity (and hence displacement increment) zero.
    Fixed,
    /// Velocity `value * curve.factor(t)`, m/s.
    Velocity { value: f64, curve: TimeCurve },
    /// Unilateral rigid support at the reference position: the displacement component may
    /// only have the sign of `direction` (+1 or -1), i.e. the node may leave the support but
    /// not pass through it. Enforced in the step before the velocity update (a node that
    /// would cross gets the velocity that brings it exactly onto the support); the reaction,
    /// which only pushes, enters [`crate::FeSolver::reaction_forces`] and the external work.
    Support { direction: f64 },
}

/// A constraint on component `component` (0 = x, 1 = y, 2 = z) of the nodes `nodes`.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    pub nodes: Vec<usize>,
    pub component: usize,
    pub motion: Motion,
}

/// Nodal forces `force_a * curve.factor(t)` (N; N per unit thickness in 2D) on the nodes
/// `nodes`, fixed in direction (not follower forces).
#[derive(Clone, Debug, PartialEq)]
pub struct NodalLoad<const D: usize> {
    pub nodes: Vec<usize>,
    pub forces: Vec<SVector<f64, D>>,
    pub curve: TimeCurve,
}

/// An element set with its material.
#[derive(Clone, Debug, PartialEq)]
pub struct Part<const D: usize> {
    pub element_set: String,
    pub material: LinearElastic<D>,
}

/// Solver controls.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverControls {
    /// Flanagan-Belytschko hourglass stiffness coefficient kappa (dimensionless, typically
    /// 0.05-0.15; 0 switches hourglass control off).
    pub hourglass_coefficient: f64,
    /// Safety factor on the critical time step (0 < s <= 1; typically 0.9).
    pub time_step_safety: f64,
    /// Mass-proportional damping coefficient alpha, 1/s: damping force `-alpha m v`
    /// (for dynamic relaxation to a static state choose about twice the lowest eigenfrequency).
    pub mass_damping: f64,
    /// Run element and node loops on the rayon thread pool (false: sequential, same results).
    pub parallel: bool,
}

impl Default for SolverControls {
    fn default() -> Self {
        SolverControls {
            hourglass_coefficient: 0.1,
            time_step_safety: 0.9,
            mass_damping: 0.0,
            parallel: true,
        }
    }
}

impl SolverControls {
    pub(crate) fn validate(&self) -> Result<(), FemError> {
        if !(self.hourglass_coefficient >= 0.0 && self.hourglass_coefficient.is_finite()) {
            return Err(FemError::InvalidParameter {
                what: "hourglass coefficient",
                expected: "finite and >= 0 (typically 0.05-0.15)",
                found: self.hourglass_coefficient,
            });
        }
        if !(self.time_step_safety > 0.0 && self.time_step_safety <= 1.0) {
            return Err(FemError::InvalidParameter {
                what: "time step safety factor",
                expected: "in (0, 1]",
                found: self.time_step_safety,
            });
        }
        if !(self.mass_damping >= 0.0 && self.mass_damping.is_finite()) {
            return Err(FemError::InvalidParameter {
                what: "mass-proportional damping (1/s)",
                expected: "finite and >= 0",
                found: self.mass_damping,
            });
        }
        Ok(())
    }
}

/// Mesh + materials + boundary conditions + loads: everything [`crate::FeSolver::new`] needs.
#[derive(Clone, Debug)]
pub struct FeModel<const D: usize> {
    pub mesh: Mesh<D>,
    pub parts: Vec<Part<D>>,
    pub constraints: Vec<Constraint>,
    pub loads: Vec<NodalLoad<D>>,
    pub controls: SolverControls,
    /// Extra lumped masses on nodes, (node, kg; kg/m in 2D), added to the elements' lumped
    /// masses (e.g. the boundary particles a face carries). They do not lower the stable step and
    /// are not damped (the mass-proportional damping acts on the elements' masses only).
    pub nodal_masses: Vec<(usize, f64)>,
}

fn check_component<const D: usize>(what: &'static str, component: usize) -> Result<(), FemError> {
    if component < D {
        Ok(())
    } else {
        Err(FemError::BadComponent {
            what,
            component,
            dim: D,
        })
    }
}

impl<const D: usize> FeModel<D> {
    /// A model with no parts, constraints or loads and default controls.
    pub fn new(mesh: Mesh<D>) -> Self {
        FeModel {
            mesh,
            parts: Vec::new(),
            constraints: Vec::new(),
            loads: Vec::new(),
            controls: SolverControls::default(),
            nodal_masses: Vec::new(),
        }
    }

    /// Adds a lumped mass `mass` (kg; kg/m in 2D) to node `node`. Fails on a node outside the
    /// mesh or a negative or non-finite mass.
    pub fn add_nodal_mass(&mut self, node: usize, mass: f64) -> Result<(), FemError> {
        if node >= self.mesh.n_nodes() || !(mass >= 0.0 && mass.is_finite()) {
            return Err(FemError::BadNodalMass {
                node,
                mass,
                n_nodes: self.mesh.n_nodes(),
            });
        }
        self.nodal_masses.push((node, mass));
        Ok(())
    }

    /// Assigns `material` to the named element set (validated here and in the solver).
    pub fn add_part(
        &mut self,
        element_set: &str,
        material: LinearElastic<D>,
    ) -> Result<(), FemError> {
        self.mesh.element_set(element_set)?;
        material.validate(element_set)?;
        self.parts.push(Part {
            element_set: element_set.into(),
            material,
        });
        Ok(())
    }

    /// Fixes the listed velocity components of the named node set.
    pub fn fix(&mut self, node_set: &str, components: &[usize]) -> Result<(), FemError> {
        let nodes = self.mesh.node_set(node_set)?.to_vec();
        for &c in components {
            check_component::<D>("fixed component", c)?;
            self.constraints.push(Constraint {
                nodes: nodes.clone(),
                component: c,
                motion: Motion::Fixed,
            });
        }
        Ok(())
    }

    /// A unilateral support of component `component` of the named node set (see
    /// [`Motion::Support`]): displacements along it may only have the sign of `direction`
    /// (+1 or -1).
    pub fn support(
        &mut self,
        node_set: &str,
        component: usize,
        direction: f64,
    ) -> Result<(), FemError> {
        check_component::<D>("support component", component)?;
        let nodes = self.mesh.node_set(node_set)?.to_vec();
        self.constraints.push(Constraint {
            nodes,
            component,
            motion: Motion::Support { direction },
        });
        Ok(())
    }

    /// Prescribes velocity component `component` (m/s, times `curve`) of the named node set.
    pub fn prescribe_velocity(
        &mut self,
        node_set: &str,
        component: usize,
        value: f64,
        curve: TimeCurve,
    ) -> Result<(), FemError> {
        check_component::<D>("prescribed velocity component", component)?;
        curve.validate()?;
        let nodes = self.mesh.node_set(node_set)?.to_vec();
        self.constraints.push(Constraint {
            nodes,
            component,
            motion: Motion::Velocity { value, curve },
        });
        Ok(())
    }

    /// The same force (N per node) on every node of the named node set.
    pub fn add_nodal_load(
        &mut self,
        node_set: &str,
        force_per_node: SVector<f64, D>,
        curve: TimeCurve,
    ) -> Result<(), FemError> {
        curve.validate()?;
        let nodes = self.mesh.node_set(node_set)?.to_vec();
        let forces = vec![force_per_node; nodes.len()];
        self.loads.push(NodalLoad {
            nodes,
            forces,
            curve,
        });
        Ok(())
    }

    /// Consistent nodal forces of a uniform traction `traction` (Pa; N/m in 2D per unit
    /// thickness, i.e. Pa times 1 m) on `faces` in the reference configuration:
    /// `f_a = t int N_a dA`, integrated by 2 x 2 Gauss points (exact for planar faces).
    pub fn add_traction(
        &mut self,
        faces: &[Face],
        traction: SVector<f64, D>,
        curve: TimeCurve,
    ) -> Result<(), FemError> {
        self.add_face_load(faces, curve, |_| traction)
    }

    /// Uniform pressure `p` (Pa, positive pushing into the body) on `faces`, in the reference
    /// configuration (traction `-p n` with `n` the outward normal of each face).
    pub fn add_pressure(
        &mut self,
        faces: &[Face],
        pressure: f64,
        curve: TimeCurve,
    ) -> Result<(), FemError> {
        let nodes = self.mesh.nodes().to_vec();
        self.add_face_load(faces, curve, |f| -face_normal(&nodes, f) * pressure)
    }

    fn add_face_load(
        &mut self,
        faces: &[Face],
        curve: TimeCurve,
        traction: impl Fn(&Face) -> SVector<f64, D>,
    ) -> Result<(), FemError> {
        curve.validate()?;
        let mut nodes = Vec::new();
        let mut forces = Vec::new();
        let x = self.mesh.nodes();
        for f in faces {
            if let Some(&index) = f.nodes().iter().find(|&&n| n >= x.len()) {
                return Err(FemError::BadSetIndex {
                    set: "<face list>".into(),
                    kind: "node",
                    index,
                    count: x.len(),
                });
            }
            let areas = face_node_areas(x, f);
            let t = traction(f);
            for (&n, &a) in f.nodes().iter().zip(areas.iter()) {
                nodes.push(n);
                forces.push(t * a);
            }
        }
        self.loads.push(NodalLoad {
            nodes,
            forces,
            curve,
        });
        Ok(())
    }
}
