//! Explicit central-difference solver for one-point elements with Flanagan-Belytschko hourglass
//! control.
//!
//! # Formulation
//! Small-strain (geometrically linear) total form: the uniform strain gradient `B`, the volume
//! and the hourglass vectors of every element are computed once in the reference configuration;
//! the stress is `sigma = sigma_0 + C : eps(u)` with `eps = sym(sum_a u_a (x) B_a)`. This is
//! the paper's setting for the foam core of section 5.3 (linear elastic, initial internal
//! compressive stress, limited compression): for strains of a few percent the rate form adds
//! nothing but an error of the order of the strain, whereas the total small-strain form keeps
//! the constant-strain patch test and the energy balance exact to round-off. Rigid translations
//! (a shifting core) are exact; finite rotations are not represented (no co-rotational frame),
//! so the crate is not meant for large rotations. Positions reported for contact are `X + u`.
//!
//! # Time integration (central difference: the explicit scheme of the paper's section 4.1, whose
//! eq. 20-23 give its SPH form)
//! With forces evaluated at the positions of time `t^n` and a step length that may change from
//! step to step (`dt_{n+1/2} = t^{n+1} - t^n`, the coupled driver's `min(dt_sph, dt_fem,
//! dt_contact)`):
//! `m (v^{n+1/2} - v^{n-1/2}) / dt_n = f_ext^n - f_int^n - alpha m v^n`,
//! `dt_n = (dt_{n-1/2} + dt_{n+1/2}) / 2`, `v^n = (dt_{n+1/2} v^{n-1/2} + dt_{n-1/2} v^{n+1/2})
//! / (2 dt_n)`, `u^{n+1} = u^n + dt_{n+1/2} v^{n+1/2}`: second order for any step sequence (the
//! kick spans the two half steps around `t^n`, as the SPH leapfrog's eq. 21). At the first step
//! `dt_{-1/2} = 0`: the initial velocities are `v^0` and the first kick is half a step. Fixed
//! and prescribed-velocity components override the velocity; their reaction forces follow from
//! the same equation and enter the external work. A unilateral support ([`Motion::Support`])
//! acts in the same place: a component that would cross its support at `t^{n+1}` gets the
//! velocity that puts it exactly on it, and the (pushing) reaction follows from the equation.
//!
//! # Energy bookkeeping
//! At `t^n`: internal (strain) energy `sum_e V (sigma_0 : eps + eps : C : eps / 2)`, hourglass
//! energy `sum_e K |q|^2 / 2`, kinetic energy `sum m (|v^n|^2 - dt_{n-1/2} dt_{n+1/2} |a^n|^2
//! / 4) / 2` with `a^n = (v^{n+1/2} - v^{n-1/2}) / dt_n` (for a constant step
//! `sum m v^{n-1/2} . v^{n+1/2} / 2`, the quantity the central difference conserves exactly for
//! linear systems; with a varying step the balance holds to second order), external work
//! (loads, coupling forces and support reactions, trapezoidal in the displacement increments)
//! and the energy dissipated by mass damping. The kinetic term of the first step uses
//! `dt_{-1/2} dt_{1/2} = dt^2`, so that [`Energies::total`] is constant from the first step on
//! for a constant step; it then starts at `-sum m dt^2 |a^0|^2 / 8` (zero when the initial
//! forces balance), the O(dt^2) difference between the discrete conserved energy and the
//! physical one after a half-step start.

use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;

use crate::element::{hourglass_modes, nodes_per_element, ElementKinematics, MAX_NODES};
use crate::mesh::Mesh;
use crate::model::{FeModel, Motion, NodalLoad, SolverControls, TimeCurve};
use crate::FemError;

/// Energy balance at the time level `time` (J in 3D, J/m per unit thickness in 2D).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    /// Time of the balance, s (the start of the last step).
    pub time: f64,
    /// Strain energy including the work of the initial stress.
    pub internal: f64,
    /// Energy stored in the hourglass springs.
    pub hourglass: f64,
    /// Kinetic energy.
    pub kinetic: f64,
    /// Work done on the body by loads, coupling forces and support reactions since the start.
    pub external_work: f64,
    /// Energy dissipated by mass-proportional damping since the start.
    pub damping: f64,
}

impl Energies {
    /// `internal + hourglass + kinetic + damping - external_work`: constant in time for a
    /// consistent solution.
    pub fn total(&self) -> f64 {
        self.internal + self.hourglass + self.kinetic + self.damping - self.external_work
    }
}

#[derive(Clone, Copy, Debug)]
struct ElementData<const D: usize> {
    nodes: [usize; MAX_NODES],
    kinematics: ElementKinematics<D>,
    /// Hourglass stiffness K = kappa (lambda + 2 mu) V sum B^2 / 2^D, N/m.
    hourglass_stiffness: f64,
    material: usize,
}

#[derive(Clone, Copy, Debug)]
struct MaterialConstants<const D: usize> {
    lambda: f64,
    mu: f64,
    initial_stress: SMatrix<f64, D, D>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Dof {
    Free,
    Fixed,
    Velocity(usize),
    /// Unilateral stop at the reference position: `u direction >= 0` (direction +1 or -1).
    Support(f64),
}

/// Nodes per chunk of the node update (fixed, so that sums do not depend on the thread count).
const NODE_CHUNK: usize = 1024;

/// The explicit solver: owns the model data and the state `u^n`, `v^{n-1/2}`.
pub struct FeSolver<const D: usize> {
    mesh: Mesh<D>,
    controls: SolverControls,
    elements: Vec<ElementData<D>>,
    materials: Vec<MaterialConstants<D>>,
    mass: Vec<f64>,
    /// Mass-proportional damping factor of each node, 1/s: `alpha` times the share of the
    /// elements' lumped mass in the node's mass (extra nodal masses are not damped).
    damping_rate: Vec<f64>,
    dofs: Vec<[Dof; D]>,
    velocity_bcs: Vec<(f64, TimeCurve)>,
    loads: Vec<NodalLoad<D>>,
    slot_offsets: Vec<usize>,
    slots: Vec<usize>,
    // The run state marked `pub(crate)` is read and written by `crate::state` (snapshots).
    pub(crate) displacement: Vec<SVector<f64, D>>,
    pub(crate) position: Vec<SVector<f64, D>>,
    pub(crate) velocity: Vec<SVector<f64, D>>,
    pub(crate) internal_force: Vec<SVector<f64, D>>,
    load_force: Vec<SVector<f64, D>>,
    pub(crate) coupling_force: Vec<SVector<f64, D>>,
    element_forces: Vec<SVector<f64, D>>,
    element_energy: Vec<[f64; 2]>,
    pub(crate) work_force_prev: Vec<SVector<f64, D>>,
    pub(crate) reaction_force: Vec<SVector<f64, D>>,
    pub(crate) damping_force_prev: Vec<SVector<f64, D>>,
    pub(crate) dt_prev: f64,
    pub(crate) time: f64,
    pub(crate) steps: u64,
    stable_dt: f64,
    pub(crate) energies: Energies,
}

impl<const D: usize> FeSolver<D> {
    /// Validates the model (materials, one material per element, constraints, loads, controls)
    /// and builds the element data, lumped masses and the node-to-element gather lists.
    pub fn new(model: FeModel<D>) -> Result<Self, FemError> {
        crate::element::check_dimension::<D>()?;
        let FeModel {
            mesh,
            parts,
            constraints,
            loads,
            controls,
            nodal_masses,
        } = model;
        controls.validate()?;
        let npe = nodes_per_element::<D>();
        let n_el = mesh.n_elements();
        let n_nodes = mesh.n_nodes();

        // materials
        let mut element_material: Vec<Option<usize>> = vec![None; n_el];
        let mut materials = Vec::with_capacity(parts.len());
        for (p, part) in parts.iter().enumerate() {
            part.material.validate(&part.element_set)?;
            let (lambda, mu) = part.material.lame();
            materials.push(MaterialConstants {
                lambda,
                mu,
                initial_stress: part.material.initial_stress,
            });
            for &e in mesh.element_set(&part.element_set)? {
                if let Some(q) = element_material[e] {
                    return Err(FemError::DuplicateMaterial {
                        element: e,
                        first: parts[q].element_set.clone(),
                        second: part.element_set.clone(),
                    });
                }
                element_material[e] = Some(p);
            }
        }

        // elements and lumped masses
        let mut elements = Vec::with_capacity(n_el);
        let mut mass = vec![0.0; n_nodes];
        for (e, material) in element_material.iter().enumerate() {
            let material = material.ok_or(FemError::MissingMaterial { element: e })?;
            let conn = mesh.element_nodes(e);
            let x: Vec<_> = conn.iter().map(|&n| mesh.nodes()[n]).collect();
            let kinematics = ElementKinematics::<D>::new(e, &x)?;
            let mat = &parts[material].material;
            let hourglass_stiffness = controls.hourglass_coefficient
                * mat.oedometric_modulus()
                * kinematics.volume
                * kinematics.gradient_norm_squared()
                / npe as f64;
            let mut nodes = [0; MAX_NODES];
            nodes[..npe].copy_from_slice(conn);
            for &n in conn {
                mass[n] += mat.density * kinematics.volume / npe as f64;
            }
            elements.push(ElementData {
                nodes,
                kinematics,
                hourglass_stiffness,
                material,
            });
        }

        let element_mass = mass.clone();
        let alpha = controls.mass_damping;
        for &(n, m) in &nodal_masses {
            if n >= n_nodes || !(m >= 0.0 && m.is_finite()) {
                return Err(FemError::BadNodalMass {
                    node: n,
                    mass: m,
                    n_nodes,
                });
            }
            mass[n] += m;
        }

        // stable time step (Flanagan-Belytschko element bound, plus hourglass springs)
        let mut stable_dt = f64::INFINITY;
        for el in &elements {
            let mat = &parts[el.material].material;
            let c2 = mat.oedometric_modulus() / mat.density;
            let k = &el.kinematics;
            let node_mass = mat.density * k.volume / npe as f64;
            let omega2 = npe as f64 * c2 * k.gradient_norm_squared()
                + el.hourglass_stiffness * k.max_hourglass_norm_squared() / node_mass;
            stable_dt = stable_dt.min(2.0 / omega2.sqrt());
        }
        stable_dt *= controls.time_step_safety;

        // constraints
        let mut dofs = vec![[Dof::Free; D]; n_nodes];
        let mut velocity_bcs = Vec::new();
        for c in &constraints {
            if c.component >= D {
                return Err(FemError::BadComponent {
                    what: "constraint component",
                    component: c.component,
                    dim: D,
                });
            }
            let kind = match &c.motion {
                Motion::Fixed => Dof::Fixed,
                Motion::Velocity { value, curve } => {
                    if !value.is_finite() {
                        return Err(FemError::InvalidParameter {
                            what: "prescribed velocity (m/s)",
                            expected: "finite",
                            found: *value,
                        });
                    }
                    velocity_bcs.push((*value, curve.clone()));
                    Dof::Velocity(velocity_bcs.len() - 1)
                }
                Motion::Support { direction } => {
                    if !(*direction == 1.0 || *direction == -1.0) {
                        return Err(FemError::InvalidParameter {
                            what: "support direction",
                            expected: "+1 or -1 (the sign the displacement may have)",
                            found: *direction,
                        });
                    }
                    Dof::Support(*direction)
                }
            };
            for &n in &c.nodes {
                if n >= n_nodes {
                    return Err(FemError::BadSetIndex {
                        set: "<constraint>".into(),
                        kind: "node",
                        index: n,
                        count: n_nodes,
                    });
                }
                let existing = dofs[n][c.component];
                if existing == kind && matches!(kind, Dof::Fixed | Dof::Support(_)) {
                    continue;
                }
                // a fixed component satisfies any support on it
                match (existing, kind) {
                    (Dof::Fixed, Dof::Support(_)) => continue,
                    (Dof::Support(_), Dof::Fixed) => {
                        dofs[n][c.component] = Dof::Fixed;
                        continue;
                    }
                    _ => {}
                }
                if existing != Dof::Free {
                    return Err(FemError::ConflictingConstraint {
                        node: n,
                        component: c.component,
                    });
                }
                dofs[n][c.component] = kind;
            }
        }
        for load in &loads {
            if load.nodes.len() != load.forces.len() {
                return Err(FemError::LengthMismatch {
                    what: "nodal load forces",
                    expected: load.nodes.len(),
                    found: load.forces.len(),
                });
            }
            if let Some(&index) = load.nodes.iter().find(|&&n| n >= n_nodes) {
                return Err(FemError::BadSetIndex {
                    set: "<nodal load>".into(),
                    kind: "node",
                    index,
                    count: n_nodes,
                });
            }
        }

        // node -> element-slot gather lists (CSR)
        let mut slot_offsets = vec![0usize; n_nodes + 1];
        for &n in mesh.connectivity() {
            slot_offsets[n + 1] += 1;
        }
        for i in 0..n_nodes {
            slot_offsets[i + 1] += slot_offsets[i];
        }
        let mut fill = slot_offsets.clone();
        let mut slots = vec![0usize; mesh.connectivity().len()];
        for (slot, &n) in mesh.connectivity().iter().enumerate() {
            slots[fill[n]] = slot;
            fill[n] += 1;
        }

        let zeros = vec![SVector::<f64, D>::zeros(); n_nodes];
        Ok(FeSolver {
            position: mesh.nodes().to_vec(),
            mesh,
            controls,
            elements,
            materials,
            damping_rate: mass
                .iter()
                .zip(&element_mass)
                .map(|(&m, &me)| {
                    if m > 0.0 && me != m {
                        alpha * (me / m)
                    } else {
                        alpha
                    }
                })
                .collect(),
            mass,
            dofs,
            velocity_bcs,
            loads,
            slot_offsets,
            slots,
            displacement: zeros.clone(),
            velocity: zeros.clone(),
            internal_force: zeros.clone(),
            load_force: zeros.clone(),
            coupling_force: zeros.clone(),
            element_forces: vec![SVector::zeros(); n_el * npe],
            element_energy: vec![[0.0; 2]; n_el],
            work_force_prev: zeros.clone(),
            reaction_force: zeros.clone(),
            damping_force_prev: zeros,
            dt_prev: 0.0,
            time: 0.0,
            steps: 0,
            stable_dt,
            energies: Energies::default(),
        })
    }

    /// Stable time step, s: `safety * min_e 2 / omega_e` with the element bound
    /// `omega_e^2 = 2^D c^2 sum B_ai^2 + K_hg max|gamma|^2 / m_node` (Flanagan & Belytschko
    /// 1981), i.e. `safety * L_e / c` without hourglass springs, `L_e` the characteristic length
    /// of [`ElementKinematics::characteristic_length`] and `c` the dilatational wave speed.
    pub fn stable_time_step(&self) -> f64 {
        self.stable_dt
    }

    /// Advances one central-difference step of `dt` seconds (any length; the kick spans
    /// `(dt_prev + dt) / 2`, see the module docs), using the forces at the current positions:
    /// internal forces, loads at the current time, and whatever was accumulated in
    /// [`FeSolver::external_force_mut`] (zeroed afterwards). Unilateral supports are enforced
    /// in the step. Fails on a non-positive `dt` or when the solution becomes non-finite.
    pub fn step(&mut self, dt: f64) -> Result<(), FemError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(FemError::InvalidParameter {
                what: "time step (s)",
                expected: "finite and > 0",
                found: dt,
            });
        }
        let t = self.time;
        let (internal, hourglass) = self.internal_forces();

        for f in &mut self.load_force {
            *f = SVector::zeros();
        }
        for load in &self.loads {
            let factor = load.curve.factor(t);
            for (&n, f) in load.nodes.iter().zip(load.forces.iter()) {
                self.load_force[n] += f * factor;
            }
        }
        let prescribed: Vec<f64> = self
            .velocity_bcs
            .iter()
            .map(|(v, c)| v * c.factor(t + 0.5 * dt))
            .collect();

        let damping_rate = &self.damping_rate;
        let dt_prev = self.dt_prev;
        // the kick of time level n spans the two half steps around it (dt/2 at the first)
        let kick = 0.5 * (dt_prev + dt);
        // v^n = w_old v^{n-1/2} + w_new v^{n+1/2} (velocity at time level n, for damping)
        let (w_old, w_new) = if dt_prev == dt {
            (0.5, 0.5)
        } else {
            (dt / (dt_prev + dt), dt_prev / (dt_prev + dt))
        };
        // the factor dt_{n-1/2} dt_{n+1/2} of the kinetic-energy correction (dt^2 at the first)
        let dt_before = if dt_prev > 0.0 { dt_prev } else { dt };
        let mass = &self.mass;
        let dofs = &self.dofs;
        let f_int = &self.internal_force;
        let f_load = &self.load_force;
        let f_cpl = &self.coupling_force;
        let reference = self.mesh.nodes();
        let update = |ci: usize,
                      u: &mut [SVector<f64, D>],
                      v: &mut [SVector<f64, D>],
                      x: &mut [SVector<f64, D>],
                      wp: &mut [SVector<f64, D>],
                      dp: &mut [SVector<f64, D>],
                      rf: &mut [SVector<f64, D>]|
         -> [f64; 3] {
            let mut sums = [0.0; 3];
            for k in 0..u.len() {
                let n = ci * NODE_CHUNK + k;
                let m = mass[n];
                let alpha = damping_rate[n];
                let f_ext = f_load[n] + f_cpl[n];
                let f = f_ext - f_int[n];
                let v_old = v[k];
                let mut v_new = SVector::<f64, D>::zeros();
                let mut reaction = SVector::<f64, D>::zeros();
                let mut held = [false; D];
                for i in 0..D {
                    // m (v+ - v-) / kick = f - alpha m (w_old v- + w_new v+)
                    let free = if m > 0.0 {
                        ((1.0 - 0.5 * alpha * dt) * v_old[i] + kick * f[i] / m)
                            / (1.0 + 0.5 * alpha * dt_prev)
                    } else {
                        0.0
                    };
                    v_new[i] = match dofs[n][i] {
                        Dof::Free => free,
                        Dof::Fixed => 0.0,
                        Dof::Velocity(b) => prescribed[b],
                        Dof::Support(direction) => {
                            // unilateral stop at u = 0: u^{n+1} direction >= 0
                            if (u[k][i] + dt * free) * direction < 0.0 {
                                held[i] = true;
                                -u[k][i] / dt
                            } else {
                                free
                            }
                        }
                    };
                    if dofs[n][i] != Dof::Free {
                        // the force that makes the component follow v+: m (v+ - v-) / kick
                        // = f + r - alpha m v^n (zero on a support that is not in contact)
                        reaction[i] = m * (v_new[i] - v_old[i]) / kick - f[i]
                            + alpha * m * (w_old * v_old[i] + w_new * v_new[i]);
                        if matches!(dofs[n][i], Dof::Support(_)) && !held[i] {
                            reaction[i] = 0.0;
                        }
                    }
                }
                let f_damp = (v_old * w_old + v_new * w_new) * (-alpha * m);
                let f_work = f_ext + reaction;
                let du_prev = v_old * dt_prev;
                sums[0] += if dt_prev == dt {
                    0.5 * m * v_old.dot(&v_new)
                } else {
                    // 0.5 m (|v^n|^2 - dt_{n-1/2} dt_{n+1/2} |a^n|^2 / 4)
                    let v_n = v_old * w_old + v_new * w_new;
                    let a_n = (v_new - v_old) / kick;
                    0.5 * m * (v_n.norm_squared() - 0.25 * dt_before * dt * a_n.norm_squared())
                };
                sums[1] += 0.5 * (wp[k] + f_work).dot(&du_prev);
                sums[2] -= 0.5 * (dp[k] + f_damp).dot(&du_prev);
                wp[k] = f_work;
                dp[k] = f_damp;
                rf[k] = reaction;
                v[k] = v_new;
                u[k] += v_new * dt;
                for i in 0..D {
                    if held[i] {
                        u[k][i] = 0.0;
                    }
                }
                x[k] = reference[n] + u[k];
            }
            sums
        };
        let partial: Vec<[f64; 3]> = if self.controls.parallel {
            self.displacement
                .par_chunks_mut(NODE_CHUNK)
                .zip(self.velocity.par_chunks_mut(NODE_CHUNK))
                .zip(self.position.par_chunks_mut(NODE_CHUNK))
                .zip(self.work_force_prev.par_chunks_mut(NODE_CHUNK))
                .zip(self.damping_force_prev.par_chunks_mut(NODE_CHUNK))
                .zip(self.reaction_force.par_chunks_mut(NODE_CHUNK))
                .enumerate()
                .map(|(ci, (((((u, v), x), wp), dp), rf))| update(ci, u, v, x, wp, dp, rf))
                .collect()
        } else {
            self.displacement
                .chunks_mut(NODE_CHUNK)
                .zip(self.velocity.chunks_mut(NODE_CHUNK))
                .zip(self.position.chunks_mut(NODE_CHUNK))
                .zip(self.work_force_prev.chunks_mut(NODE_CHUNK))
                .zip(self.damping_force_prev.chunks_mut(NODE_CHUNK))
                .zip(self.reaction_force.chunks_mut(NODE_CHUNK))
                .enumerate()
                .map(|(ci, (((((u, v), x), wp), dp), rf))| update(ci, u, v, x, wp, dp, rf))
                .collect()
        };
        let mut sums = [0.0; 3];
        for p in &partial {
            for i in 0..3 {
                sums[i] += p[i];
            }
        }
        self.energies = Energies {
            time: t,
            internal,
            hourglass,
            kinetic: sums[0],
            external_work: self.energies.external_work + sums[1],
            damping: self.energies.damping + sums[2],
        };
        for f in &mut self.coupling_force {
            *f = SVector::zeros();
        }
        self.time += dt;
        self.dt_prev = dt;
        self.steps += 1;
        if !self.energies.total().is_finite() {
            return Err(FemError::Unstable {
                step: self.steps,
                time: t,
                dt,
                stable: self.stable_dt,
            });
        }
        Ok(())
    }

    /// Element forces into the per-element buffer (parallel over elements), then a lock-free
    /// node-to-element gather into `internal_force`. Returns (strain, hourglass) energy.
    fn internal_forces(&mut self) -> (f64, f64) {
        let npe = nodes_per_element::<D>();
        let u = &self.displacement;
        let materials = &self.materials;
        let kernel = |(out, energy): (&mut [SVector<f64, D>], &mut [f64; 2]),
                      el: &ElementData<D>| {
            *energy = element_force::<D>(el, &materials[el.material], u, out);
        };
        if self.controls.parallel {
            self.element_forces
                .par_chunks_mut(npe)
                .zip(self.element_energy.par_iter_mut())
                .zip(self.elements.par_iter())
                .with_min_len(64)
                .for_each(|(pair, el)| kernel(pair, el));
        } else {
            self.element_forces
                .chunks_mut(npe)
                .zip(self.element_energy.iter_mut())
                .zip(self.elements.iter())
                .for_each(|(pair, el)| kernel(pair, el));
        }
        let (offsets, slots, ef) = (&self.slot_offsets, &self.slots, &self.element_forces);
        let gather = |(n, f): (usize, &mut SVector<f64, D>)| {
            let mut s = SVector::<f64, D>::zeros();
            for &slot in &slots[offsets[n]..offsets[n + 1]] {
                s += ef[slot];
            }
            *f = s;
        };
        if self.controls.parallel {
            self.internal_force
                .par_iter_mut()
                .enumerate()
                .with_min_len(256)
                .for_each(gather);
        } else {
            self.internal_force.iter_mut().enumerate().for_each(gather);
        }
        self.element_energy
            .iter()
            .fold((0.0, 0.0), |(a, b), e| (a + e[0], b + e[1]))
    }

    /// Current positions `X + u`, m.
    pub fn positions(&self) -> &[SVector<f64, D>] {
        &self.position
    }

    /// Current displacements `u^n`, m.
    pub fn displacements(&self) -> &[SVector<f64, D>] {
        &self.displacement
    }

    /// Velocities of the last step `v^{n-1/2}` (mid-step), m/s; before the first step the
    /// initial velocities.
    pub fn velocities(&self) -> &[SVector<f64, D>] {
        &self.velocity
    }

    /// Lumped nodal masses, kg (kg/m in 2D).
    pub fn masses(&self) -> &[f64] {
        &self.mass
    }

    /// The mesh (reference configuration, node and element sets, outer faces).
    pub fn mesh(&self) -> &Mesh<D> {
        &self.mesh
    }

    /// Time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Number of steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Energy balance at the start of the last step.
    pub fn energies(&self) -> Energies {
        self.energies
    }

    /// Internal (resisting) nodal forces of the last step, N.
    pub fn internal_forces_last_step(&self) -> &[SVector<f64, D>] {
        &self.internal_force
    }

    /// Support reactions of the last step (N): the force the fixed and prescribed-velocity
    /// components need to follow their motion, from the equation of motion at the time of the
    /// last force evaluation; zero on free components.
    pub fn reaction_forces(&self) -> &[SVector<f64, D>] {
        &self.reaction_force
    }

    /// Nodal forces from outside (e.g. penalty contact with SPH particles), N: add to it before
    /// [`FeSolver::step`], which uses and then zeroes it.
    pub fn external_force_mut(&mut self) -> &mut [SVector<f64, D>] {
        &mut self.coupling_force
    }

    /// One-point stress `sigma = sigma_0 + C : eps` of every element, Pa.
    pub fn element_stress(&self) -> Vec<SMatrix<f64, D, D>> {
        self.elements
            .iter()
            .map(|el| {
                let eps = element_strain::<D>(el, &self.displacement);
                stress::<D>(&self.materials[el.material], &eps)
            })
            .collect()
    }

    /// Sets the displacements (m) of all nodes, e.g. an initial or prescribed field; call
    /// before the first step (the energy balance starts from the state of the first step).
    pub fn set_displacements(&mut self, displacements: &[SVector<f64, D>]) -> Result<(), FemError> {
        if displacements.len() != self.displacement.len() {
            return Err(FemError::LengthMismatch {
                what: "displacements",
                expected: self.displacement.len(),
                found: displacements.len(),
            });
        }
        self.displacement.copy_from_slice(displacements);
        for ((x, x0), u) in self
            .position
            .iter_mut()
            .zip(self.mesh.nodes())
            .zip(&self.displacement)
        {
            *x = x0 + u;
        }
        Ok(())
    }

    /// Sets the velocities (m/s) of all nodes, taken as the initial velocities `v^0` (the first
    /// step kicks half a step from them); call before the first step.
    pub fn set_velocities(&mut self, velocities: &[SVector<f64, D>]) -> Result<(), FemError> {
        if velocities.len() != self.velocity.len() {
            return Err(FemError::LengthMismatch {
                what: "velocities",
                expected: self.velocity.len(),
                found: velocities.len(),
            });
        }
        self.velocity.copy_from_slice(velocities);
        Ok(())
    }
}

fn element_strain<const D: usize>(
    el: &ElementData<D>,
    u: &[SVector<f64, D>],
) -> SMatrix<f64, D, D> {
    let mut h = SMatrix::<f64, D, D>::zeros();
    for a in 0..nodes_per_element::<D>() {
        h += u[el.nodes[a]] * el.kinematics.gradients[a].transpose();
    }
    (h + h.transpose()) * 0.5
}

fn stress<const D: usize>(
    mat: &MaterialConstants<D>,
    eps: &SMatrix<f64, D, D>,
) -> SMatrix<f64, D, D> {
    let mut s = mat.initial_stress + eps * (2.0 * mat.mu);
    let lt = mat.lambda * eps.trace();
    for i in 0..D {
        s[(i, i)] += lt;
    }
    s
}

/// Internal nodal forces `f_a = V sigma B_a + K sum_alpha gamma^alpha_a q^alpha` of one element
/// into `out`; returns (strain energy, hourglass energy). `q^alpha = sum_a gamma^alpha_a u_a` is
/// the hourglass mode amplitude (stiffness form of Flanagan & Belytschko 1981).
fn element_force<const D: usize>(
    el: &ElementData<D>,
    mat: &MaterialConstants<D>,
    u: &[SVector<f64, D>],
    out: &mut [SVector<f64, D>],
) -> [f64; 2] {
    let npe = nodes_per_element::<D>();
    let k = &el.kinematics;
    let mut ue = [SVector::<f64, D>::zeros(); MAX_NODES];
    for a in 0..npe {
        ue[a] = u[el.nodes[a]];
    }
    let mut h = SMatrix::<f64, D, D>::zeros();
    for a in 0..npe {
        h += ue[a] * k.gradients[a].transpose();
    }
    let eps = (h + h.transpose()) * 0.5;
    let sigma = stress::<D>(mat, &eps);
    let v_sigma = sigma * k.volume;
    for a in 0..npe {
        out[a] = v_sigma * k.gradients[a];
    }
    let tr = eps.trace();
    let strain_energy = k.volume
        * (mat.initial_stress.dot(&eps)
            + 0.5 * (mat.lambda * tr * tr + 2.0 * mat.mu * eps.dot(&eps)));
    let mut hourglass_energy = 0.0;
    if el.hourglass_stiffness > 0.0 {
        for gamma in &k.hourglass[..hourglass_modes::<D>()] {
            let mut q = SVector::<f64, D>::zeros();
            for a in 0..npe {
                q += ue[a] * gamma[a];
            }
            let kq = q * el.hourglass_stiffness;
            for a in 0..npe {
                out[a] += kq * gamma[a];
            }
            hourglass_energy += 0.5 * kq.dot(&q);
        }
    }
    [strain_energy, hourglass_energy]
}
