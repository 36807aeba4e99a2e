//! Structure-of-arrays particle store.

use crate::SphError;
use nalgebra::{SMatrix, SVector};

/// What a particle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ParticleKind {
    /// A fluid particle, moved by the SPH equations (paper eq 16-17, 23-25).
    Fluid = 0,
    /// A solid wall particle (Adami, Hu & Adams 2012): moves with its prescribed `velocity`;
    /// its pressure, density and no-slip velocity are extrapolated from the fluid every step.
    Wall = 1,
    /// A particle of an inflow region ([`crate::Inlet`], paper 4.3): it moves with the inlet's
    /// prescribed velocity, feels no force and, like a wall particle, shows the fluid an
    /// Adami-extrapolated pressure (a moving piston); it becomes `Fluid` when it leaves the
    /// region on the mould side.
    Inflow = 2,
}

/// Particles of a `D`-dimensional simulation, one `Vec` per field (SI units).
///
/// All fields have the same length; [`Particles::permute`] reorders all of them together.
/// `id` is a stable identifier that survives reordering.
#[derive(Debug, Clone, Default)]
pub struct Particles<const D: usize> {
    /// Position r_a (m).
    pub position: Vec<SVector<f64, D>>,
    /// Velocity u_a (m/s). Fluid: the leapfrog half-step velocity u^(n-1/2) (paper eq 21);
    /// wall: the prescribed wall velocity (the wall moves with it).
    pub velocity: Vec<SVector<f64, D>>,
    /// Apparent density eta_a = rho_a phi_a (kg/m^3, paper eq 13; in open regions, phi = 1,
    /// it is the density rho_a). Wall and inflow particles: the value extrapolated at the last
    /// step, `rho(p_w) phi_w`.
    pub density: Vec<f64>,
    /// Pressure p_a (Pa), from the equation of state (eq 15) for fluid, extrapolated for walls.
    pub pressure: Vec<f64>,
    /// Mass m_a (kg); constant.
    pub mass: Vec<f64>,
    /// Smoothing length h_a (m).
    pub smoothing_length: Vec<f64>,
    /// Fluid, wall or inflow.
    pub kind: Vec<ParticleKind>,
    /// Porosity phi_a (0 < phi <= 1; 1 in open space), refreshed every step from
    /// `SphConfig::porous`.
    pub porosity: Vec<f64>,
    /// Inverse permeability K_a^-1 (1/m^2; zero in open space), refreshed every step from
    /// `SphConfig::porous`. Porous scenes only: EMPTY (every K^-1 zero, 72 B per particle in
    /// 3D not allocated) until [`Particles::enable_inverse_permeability`] (called by
    /// [`Particles::apply_porosity`] and by `Simulation` when `SphConfig::porous` is set);
    /// afterwards one entry per particle. Read it through
    /// [`Particles::inverse_permeability_at`] where it may be absent.
    pub inverse_permeability: Vec<SMatrix<f64, D, D>>,
    /// Stable identifier (assigned by `push` in insertion order).
    pub id: Vec<u32>,
    pub(crate) next_id: u32,
    /// Whether `inverse_permeability` is stored (one entry per particle).
    pub(crate) porous_storage: bool,
}

impl<const D: usize> Particles<D> {
    /// An empty store.
    pub fn new() -> Self {
        Self {
            position: Vec::new(),
            velocity: Vec::new(),
            density: Vec::new(),
            pressure: Vec::new(),
            mass: Vec::new(),
            smoothing_length: Vec::new(),
            kind: Vec::new(),
            porosity: Vec::new(),
            inverse_permeability: Vec::new(),
            id: Vec::new(),
            next_id: 0,
            porous_storage: false,
        }
    }

    /// An empty store with room for `n` particles.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            position: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            density: Vec::with_capacity(n),
            pressure: Vec::with_capacity(n),
            mass: Vec::with_capacity(n),
            smoothing_length: Vec::with_capacity(n),
            kind: Vec::with_capacity(n),
            porosity: Vec::with_capacity(n),
            inverse_permeability: Vec::new(),
            id: Vec::with_capacity(n),
            next_id: 0,
            porous_storage: false,
        }
    }

    /// Appends a particle (pressure 0 until the simulation evaluates the EOS) and returns its
    /// index. Ids are handed out in insertion order (0 for the first).
    pub fn push(
        &mut self,
        kind: ParticleKind,
        position: SVector<f64, D>,
        velocity: SVector<f64, D>,
        density: f64,
        mass: f64,
        smoothing_length: f64,
    ) -> usize {
        let id = self.next_id;
        self.push_with_id(
            kind,
            position,
            velocity,
            density,
            mass,
            smoothing_length,
            id,
        )
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push_with_id(
        &mut self,
        kind: ParticleKind,
        position: SVector<f64, D>,
        velocity: SVector<f64, D>,
        density: f64,
        mass: f64,
        smoothing_length: f64,
        id: u32,
    ) -> usize {
        self.position.push(position);
        self.velocity.push(velocity);
        self.density.push(density);
        self.pressure.push(0.0);
        self.mass.push(mass);
        self.smoothing_length.push(smoothing_length);
        self.kind.push(kind);
        self.porosity.push(1.0);
        if self.porous_storage {
            self.inverse_permeability.push(SMatrix::zeros());
        }
        self.id.push(id);
        self.next_id = self.next_id.max(id.saturating_add(1));
        self.position.len() - 1
    }

    /// Number of particles (fluid and wall).
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there is no particle.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Number of fluid particles.
    pub fn fluid_count(&self) -> usize {
        self.kind
            .iter()
            .filter(|k| **k == ParticleKind::Fluid)
            .count()
    }

    /// Checks that every field has `len()` entries.
    pub fn check_consistent(&self) -> Result<(), SphError> {
        let n = self.len();
        let lens = [
            ("velocity", self.velocity.len()),
            ("density", self.density.len()),
            ("pressure", self.pressure.len()),
            ("mass", self.mass.len()),
            ("smoothing_length", self.smoothing_length.len()),
            ("kind", self.kind.len()),
            ("porosity", self.porosity.len()),
            ("id", self.id.len()),
        ];
        let kinv = self.inverse_permeability.len();
        if (kinv != 0 || self.porous_storage) && kinv != n {
            return Err(SphError::InvalidParticles(format!(
                "field `inverse_permeability` has {kinv} entries, expected {n} (the number of \
                 positions) or none (no porous medium)"
            )));
        }
        for (name, l) in lens {
            if l != n {
                return Err(SphError::InvalidParticles(format!(
                    "field `{name}` has {l} entries, expected {n} (the number of positions)"
                )));
            }
        }
        Ok(())
    }

    /// Reorders every field: afterwards particle `i` is the former particle `perm[i]`.
    ///
    /// `perm` must be a permutation of `0..len()`.
    pub fn permute(&mut self, perm: &[u32]) -> Result<(), SphError> {
        let n = self.len();
        if perm.len() != n {
            return Err(SphError::InvalidParticles(format!(
                "permutation has {} entries, expected {n}",
                perm.len()
            )));
        }
        let mut seen = vec![false; n];
        for &p in perm {
            let p = p as usize;
            if p >= n || seen[p] {
                return Err(SphError::InvalidParticles(format!(
                    "not a permutation of 0..{n}: index {p} out of range or repeated"
                )));
            }
            seen[p] = true;
        }
        self.permute_unchecked(perm);
        Ok(())
    }

    /// In place (cycle by cycle, no copy of a field): the step's reordering must not raise the
    /// peak memory by a field.
    pub(crate) fn permute_unchecked(&mut self, perm: &[u32]) {
        let mut done = vec![false; perm.len()];
        permute_in_place(&mut self.position, perm, &mut done);
        permute_in_place(&mut self.velocity, perm, &mut done);
        permute_in_place(&mut self.density, perm, &mut done);
        permute_in_place(&mut self.pressure, perm, &mut done);
        permute_in_place(&mut self.mass, perm, &mut done);
        permute_in_place(&mut self.smoothing_length, perm, &mut done);
        permute_in_place(&mut self.kind, perm, &mut done);
        permute_in_place(&mut self.porosity, perm, &mut done);
        permute_in_place(&mut self.inverse_permeability, perm, &mut done);
        permute_in_place(&mut self.id, perm, &mut done);
    }

    /// Removes every particle with index >= `n`.
    pub(crate) fn truncate(&mut self, n: usize) {
        self.position.truncate(n);
        self.velocity.truncate(n);
        self.density.truncate(n);
        self.pressure.truncate(n);
        self.mass.truncate(n);
        self.smoothing_length.truncate(n);
        self.kind.truncate(n);
        self.porosity.truncate(n);
        self.inverse_permeability.truncate(n);
        self.id.truncate(n);
    }

    /// Keeps the particles with `keep[i]` true, in their order (ids are not reused).
    pub(crate) fn retain(&mut self, keep: &[bool]) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap_or(&true));
        }
        filter(&mut self.position, keep);
        filter(&mut self.velocity, keep);
        filter(&mut self.density, keep);
        filter(&mut self.pressure, keep);
        filter(&mut self.mass, keep);
        filter(&mut self.smoothing_length, keep);
        filter(&mut self.kind, keep);
        filter(&mut self.porosity, keep);
        filter(&mut self.inverse_permeability, keep);
        filter(&mut self.id, keep);
    }

    /// Whether the inverse permeabilities are stored (porous scenes; see
    /// [`Particles::inverse_permeability`]).
    #[inline]
    pub fn has_inverse_permeability(&self) -> bool {
        self.porous_storage
    }

    /// Stores the inverse permeabilities from now on (zero for every particle that has none
    /// yet); nothing happens if they are stored already.
    pub fn enable_inverse_permeability(&mut self) {
        self.porous_storage = true;
        self.inverse_permeability
            .resize(self.position.len(), SMatrix::zeros());
    }

    /// K_a^-1 of particle `i` (1/m^2), or `None` in a scene without porous storage (every
    /// K^-1 zero).
    #[inline]
    pub fn inverse_permeability_at(&self, i: usize) -> Option<&SMatrix<f64, D, D>> {
        self.inverse_permeability.get(i)
    }

    /// The next id `push` hands out.
    pub fn next_id(&self) -> u32 {
        self.next_id
    }

    /// Apparent-density start of a porous run (paper eq 13): multiplies the mass and density of
    /// every particle by the porosity of `medium` at its position, so that particles laid out
    /// with the open-space values `m = rho0 dp^D`, `rho = rho0` get `m = rho0 phi dp^D` and
    /// `eta = rho0 phi`. Call it once, on particles built with open-space values (walls
    /// included: their `m / eta` stays the lattice volume); `Simulation::new` does not.
    pub fn apply_porosity(&mut self, medium: &dyn crate::PorousMedium<D>) {
        self.enable_inverse_permeability();
        for i in 0..self.len() {
            let pr = medium.properties(&self.position[i]);
            self.mass[i] *= pr.porosity;
            self.density[i] *= pr.porosity;
            self.porosity[i] = pr.porosity;
            self.inverse_permeability[i] = pr.inverse_permeability;
        }
    }

    /// Estimated memory per particle in bytes of an inviscid run without XSPH and without a
    /// porous medium (f64 storage): the stored fields (position, velocity, density, pressure,
    /// mass, smoothing length, kind, porosity, id; K^-1 is stored in porous scenes only, +D^2 x 8
    /// bytes), the step's scratch (new velocity and density, and the 48-byte grid-order record
    /// of the vectorised pair loops: velocity, mass, `p/rho^2`, density, in 2D and 3D alike)
    /// and the neighbour grid (sorted index, sorted position and h, about 8 bytes of cell
    /// arrays). 3D: 217 bytes, 2D: 185.
    /// Not counted: the phase-1 support masks shared by the two symmetric pair passes (2 bytes
    /// per 16 half-shell candidates, about 44 bytes per fluid particle in the 3D dam break, 25
    /// per particle at the 1.1e6-particle bench). See [`Particles::bytes_per_particle_viscous`].
    pub const fn bytes_per_particle() -> usize {
        let v = D * 8;
        let stored = 2 * v + 5 * 8 + 1 + 4;
        let scratch = v + 8 + 48;
        let grid = 4 + v + 8 + 8;
        stored + scratch + grid
    }

    /// Upper estimate of the memory per particle (bytes) of a viscous run:
    /// [`Particles::bytes_per_particle`] plus the viscous scratch (sound speed, 1/rho^2,
    /// no-slip velocity, velocity gradient, viscosity), the Morris wall normal, distance and
    /// curvature Laplacian, and the XSPH correction. 3D: 217 + 200 bytes.
    pub const fn bytes_per_particle_viscous() -> usize {
        let v = D * 8;
        let viscous = 8 + 8 + v + D * D * 8 + 8;
        let morris = 8 + v + v;
        Self::bytes_per_particle() + viscous + morris + v
    }
}

/// `v[i] = v_old[perm[i]]` for every i, following the cycles of the permutation `perm` (of
/// `0..v.len()`); `done` is a work array of `v.len()` entries (any content on entry).
pub(crate) fn permute_in_place<T: Copy>(v: &mut [T], perm: &[u32], done: &mut [bool]) {
    done.fill(false);
    for start in 0..v.len() {
        if done[start] {
            continue;
        }
        let first = v[start];
        let mut j = start;
        loop {
            done[j] = true;
            let k = perm[j] as usize;
            if k == start {
                v[j] = first;
                break;
            }
            v[j] = v[k];
            j = k;
        }
    }
}

/// Reflection matrix `I - 2 n n^T` of a unit normal `n`.
pub(crate) fn reflection<const D: usize>(n: &SVector<f64, D>) -> SMatrix<f64, D, D> {
    SMatrix::<f64, D, D>::identity() - 2.0 * n * n.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn permute_keeps_every_field_consistent() {
        let mut p = Particles::<2>::new();
        for i in 0..7 {
            let f = i as f64;
            let kind = if i % 2 == 0 {
                ParticleKind::Fluid
            } else {
                ParticleKind::Wall
            };
            p.push(
                kind,
                Vector2::new(f, -f),
                Vector2::new(2.0 * f, 1.0),
                1000.0 + f,
                0.1 * f,
                0.01 + f,
            );
            p.pressure[i] = 10.0 * f;
        }
        let perm = [3u32, 0, 6, 1, 5, 2, 4];
        p.permute(&perm).unwrap();
        for (i, &old) in perm.iter().enumerate() {
            let f = old as f64;
            assert_eq!(p.id[i], old);
            assert_eq!(p.position[i], Vector2::new(f, -f));
            assert_eq!(p.velocity[i], Vector2::new(2.0 * f, 1.0));
            assert_eq!(p.density[i], 1000.0 + f);
            assert_eq!(p.pressure[i], 10.0 * f);
            assert_eq!(p.mass[i], 0.1 * f);
            assert_eq!(p.smoothing_length[i], 0.01 + f);
            let kind = if old % 2 == 0 {
                ParticleKind::Fluid
            } else {
                ParticleKind::Wall
            };
            assert_eq!(p.kind[i], kind);
        }
        assert!(p.permute(&[0, 0, 1, 2, 3, 4, 5]).is_err());
        assert!(p.permute(&[0, 1]).is_err());
        // A new particle gets a fresh id.
        assert_eq!(
            p.push(
                ParticleKind::Fluid,
                Vector2::zeros(),
                Vector2::zeros(),
                1.0,
                1.0,
                1.0
            ),
            7
        );
        assert_eq!(p.id[7], 7);
    }

    #[test]
    fn memory_estimate_is_within_budget() {
        // the limit at 1e6 particles (inviscid 3D dam break), and the figures of the
        // doc comments
        assert_eq!(Particles::<3>::bytes_per_particle(), 217);
        assert!(Particles::<3>::bytes_per_particle() <= 300);
        assert_eq!(Particles::<2>::bytes_per_particle(), 185);
        assert_eq!(Particles::<3>::bytes_per_particle_viscous(), 217 + 200);
        assert!(Particles::<2>::bytes_per_particle() < Particles::<3>::bytes_per_particle());
    }
}
