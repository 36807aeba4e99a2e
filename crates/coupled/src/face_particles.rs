//! Boundary particles carried by FE faces: the fluid sees a deforming solid face as an SPH wall
//! (Adami, Hu & Adams 2012, as the mould walls), and the face receives the extrapolated wall
//! pressure.
//!
//! Without them the fluid feels a solid face through the penalty contact only (paper 3.5): the
//! particles next to the face have a truncated kernel support, their continuity density and EOS
//! pressure read low and they crowd into a dense row along the face (measured on the sandwich
//! skin, paper 5.3: 1.6 particles per spacing along the face against 1 on the mould side, 13 %
//! more resin volume per skin length than the 2 mm skin holds, the probe pressure 15-24 % low).
//!
//! Layout (2D): every face segment carries `n = max(1, round(L / dp))` sites at natural
//! coordinates `s = (k + 1/2) / n` along it, each with `layers` particles at depths
//! `(l + 1/2) dp` behind the face along its inward normal, the lattice of the mould walls (the
//! wall surface dp/2 in front of the first row). [`FaceParticles::place`] puts them at the
//! deformed face position and gives them the face velocity (the no-slip and the continuity
//! terms see the moving wall); the SPH wall pass then extrapolates their pressure from the
//! fluid (Adami eq 27, with the wall acceleration neglected: the faces move at um/s-mm/s).
//!
//! Face load: the first layer's extrapolated pressure `p_w`, taken as the pressure on the face
//! segment the site represents (length `L / n`): the face nodes receive
//! `F_a = -N_a(s) p_w (L / n) n_out` (`N_a` the linear shape functions, `n_out` the outward unit
//! normal), the pore pressure on the face ([`crate::FaceLoad::PorePressure`]: total stress =
//! effective stress + pore pressure, the fibre bed carries `(1 - phi) p` to the face) or `phi_w
//! p_w` for [`crate::FaceLoad::FluidPhase`].

use nalgebra::SVector;
use sph::{Kernel, KernelKind, ParticleKind, Particles};

use crate::CoupledError;

/// One boundary particle bound to a face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceSite {
    /// Stable SPH particle id (`sph::Particles::id`).
    pub id: u32,
    /// Index into [`FaceParticles::faces`].
    pub face: usize,
    /// Natural coordinate along the face in (0, 1) (0 at the first node).
    pub s: f64,
    /// Depth behind the face along the inward normal, m.
    pub depth: f64,
    /// Layer index (0: the row next to the face, which carries the face load).
    pub layer: usize,
    /// Sites on this face (the load of one site covers `L / sites_on_face` of it).
    pub sites_on_face: usize,
    /// False for a mould wall particle beyond a face's end that only follows the face
    /// ([`FaceEnds::Follow`]): it moves with the face and passes no load to it.
    pub loaded: bool,
}

/// What the mould wall particles beyond a face's free end do ([`FaceParticles::adopt_end_walls`]):
/// those in the continuation of the face's rows (depth behind the face within the rows, up to
/// the rows' depth plus one kernel support past the end node).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaceEnds {
    /// They stay where the mould lattice put them (a lifting face leaves a step in the wall).
    #[default]
    Static,
    /// They follow the face's end (the face line extended, the end node's velocity) and pass no
    /// load to it.
    Follow,
    /// They follow the face's end and pass the fluid's reaction on them to the end node.
    Carry,
    /// As `Follow`, and a gate (inflow box) with an edge at a free end of the faces follows
    /// that end: its exit spans from its other edge to the end node's current position, so
    /// that the resin enters across the whole opened gap
    /// ([`crate::CoupledSimulation::follow_gates`]).
    Gate,
    /// As `Gate`, and the fluid's reaction on the end walls loads the end node (as `Carry`).
    GateCarry,
}

impl FaceEnds {
    /// The end walls pass the fluid's reaction on them to the end node.
    pub fn carries(self) -> bool {
        matches!(self, FaceEnds::Carry | FaceEnds::GateCarry)
    }

    /// A gate at the face's end follows it.
    pub fn moves_gate(self) -> bool {
        matches!(self, FaceEnds::Gate | FaceEnds::GateCarry)
    }
}

/// Shape-function weights `(N_0, N_1)` of a site at `s` on its segment; a site beyond an end
/// (`s` outside [0, 1], an adopted mould wall particle) hangs on the end node.
fn weights(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    (1.0 - s, s)
}

/// Boundary particles of a set of FE faces (see the module docs). Plain data: built once with
/// [`FaceParticles::seed`], then placed and read every coupled step.
#[derive(Debug, Clone)]
pub struct FaceParticles<const D: usize> {
    /// Face node pairs (2D: `[n0, n1]`, ordered so that the outward normal is the tangent
    /// turned clockwise, as `fem::Face`).
    pub faces: Vec<[usize; 2]>,
    pub sites: Vec<FaceSite>,
    /// Site index of every particle id (`usize::MAX`: not a face particle).
    site_of_id: Vec<usize>,
}

/// Outward unit normal of a 2D segment from `a` to `b` (tangent turned clockwise).
fn outward_normal<const D: usize>(a: &SVector<f64, D>, b: &SVector<f64, D>) -> SVector<f64, D> {
    let t = b - a;
    let mut n = SVector::<f64, D>::zeros();
    n[0] = t[1];
    n[1] = -t[0];
    let len = n.norm();
    if len > 0.0 {
        n / len
    } else {
        n
    }
}

impl<const D: usize> FaceParticles<D> {
    /// Seeds `layers` rows of wall particles behind `faces` (at the positions `node_positions`,
    /// m) with spacing `dp` (m) and smoothing length `smoothing_length` (m), appended to
    /// `particles`. As the mould walls of a porous deck they carry the apparent density
    /// `phi rho0` and mass `phi rho0 dp^D`, `rho0` = `density` (kg/m^3) and `phi` =
    /// `porosity(x)` at their position (1 in open space). 2D only (segment faces): a 3D face
    /// fails with an error saying so.
    #[allow(clippy::too_many_arguments)]
    pub fn seed(
        faces: &[fem::Face],
        node_positions: &[SVector<f64, D>],
        dp: f64,
        layers: usize,
        density: f64,
        smoothing_length: f64,
        porosity: impl Fn(&SVector<f64, D>) -> f64,
        particles: &mut Particles<D>,
    ) -> Result<Self, CoupledError> {
        let bad = |m: String| Err(CoupledError::InvalidInput(m));
        if D != 2 {
            return bad(format!(
                "boundary particles on FE faces are implemented in 2D only (the deck is {D}D)"
            ));
        }
        if !(dp > 0.0 && dp.is_finite()) {
            return bad(format!(
                "boundary particle spacing must be finite and > 0, found {dp} m"
            ));
        }
        if layers == 0 {
            return bad("boundary particles need at least one layer, found 0".into());
        }
        if !(density > 0.0 && density.is_finite() && smoothing_length > 0.0) {
            return bad(format!(
                "boundary particles need a density > 0 and a smoothing length > 0, found {density} kg/m^3 and {smoothing_length} m"
            ));
        }
        let mut out = FaceParticles {
            faces: Vec::with_capacity(faces.len()),
            sites: Vec::new(),
            site_of_id: Vec::new(),
        };
        for (fi, f) in faces.iter().enumerate() {
            let nodes = f.nodes();
            if nodes.len() != 2 || nodes.iter().any(|&n| n >= node_positions.len()) {
                return bad(format!(
                    "face {fi}: expected a segment of 2 nodes of a mesh of {} nodes, found nodes {nodes:?}",
                    node_positions.len()
                ));
            }
            let (a, b) = (node_positions[nodes[0]], node_positions[nodes[1]]);
            let len = (b - a).norm();
            if !(len > 0.0) {
                return bad(format!("face {fi} has zero length"));
            }
            let n = ((len / dp).round() as usize).max(1);
            let normal = outward_normal(&a, &b);
            out.faces.push([nodes[0], nodes[1]]);
            for k in 0..n {
                let s = (k as f64 + 0.5) / n as f64;
                for layer in 0..layers {
                    let depth = (layer as f64 + 0.5) * dp;
                    let x = a + (b - a) * s - normal * depth;
                    let phi = porosity(&x);
                    if !(phi > 0.0 && phi <= 1.0) {
                        return bad(format!(
                            "boundary particle at {:?} m: porosity {phi}, expected in (0, 1]",
                            x.as_slice()
                        ));
                    }
                    let index = particles.push(
                        ParticleKind::Wall,
                        x,
                        SVector::zeros(),
                        phi * density,
                        phi * density * dp.powi(D as i32),
                        smoothing_length,
                    );
                    particles.porosity[index] = phi;
                    out.sites.push(FaceSite {
                        id: particles.id[index],
                        face: fi,
                        s,
                        depth,
                        layer,
                        sites_on_face: n,
                        loaded: true,
                    });
                }
            }
        }
        out.index_ids();
        Ok(out)
    }

    /// Binds the mould wall particles beyond the free ends of the faces (a node on one face
    /// only) to those ends, as `ends` says (see [`FaceEnds`]): the static `Wall` particles of
    /// `particles` that are not face particles, whose depth behind the end segment (along its
    /// inward normal, m) lies in (0, `layers` dp) and that lie beyond the end node by at most
    /// `layers` dp + `support` (m, the kernel support) along the segment. They keep their depth
    /// and their coordinate along the segment's line (`s` outside [0, 1]), so
    /// [`FaceParticles::place`] moves them with the face line extended and the end node's
    /// velocity. Returns how many were bound.
    pub fn adopt_end_walls(
        &mut self,
        particles: &Particles<D>,
        node_positions: &[SVector<f64, D>],
        dp: f64,
        layers: usize,
        support: f64,
        ends: FaceEnds,
    ) -> usize {
        if ends == FaceEnds::Static || self.faces.is_empty() {
            return 0;
        }
        let mut count = std::collections::HashMap::<usize, usize>::new();
        for f in &self.faces {
            for &n in f {
                *count.entry(n).or_default() += 1;
            }
        }
        let depth_max = layers as f64 * dp;
        let reach = depth_max + support;
        let mut added = Vec::new();
        let mut taken = std::collections::HashSet::new();
        for (fi, &[n0, n1]) in self.faces.iter().enumerate() {
            let (a, b) = (node_positions[n0], node_positions[n1]);
            let len2 = (b - a).norm_squared();
            let inward = -outward_normal(&a, &b);
            let sites_on_face = self
                .sites
                .iter()
                .find(|s| s.face == fi)
                .map_or(1, |s| s.sites_on_face);
            for (end, other) in [(n0, n1), (n1, n0)] {
                if count[&end] != 1 {
                    continue;
                }
                let e = node_positions[end];
                let out = (e - node_positions[other]).normalize();
                for i in 0..particles.len() {
                    if particles.kind[i] != ParticleKind::Wall
                        || self.site(particles, i).is_some()
                        || taken.contains(&particles.id[i])
                    {
                        continue;
                    }
                    let r = particles.position[i] - e;
                    let (along, depth) = (r.dot(&out), r.dot(&inward));
                    if !(along > 0.0 && along <= reach && depth > 0.0 && depth < depth_max) {
                        continue;
                    }
                    let s = (particles.position[i] - a).dot(&(b - a)) / len2;
                    taken.insert(particles.id[i]);
                    added.push(FaceSite {
                        id: particles.id[i],
                        face: fi,
                        s,
                        depth,
                        layer: (depth / dp).floor() as usize,
                        sites_on_face,
                        loaded: ends.carries(),
                    });
                }
            }
        }
        let n = added.len();
        self.sites.extend(added);
        self.index_ids();
        n
    }

    /// The free end nodes of the faces (nodes on one face only), sorted.
    pub fn free_end_nodes(&self) -> Vec<usize> {
        let mut count = std::collections::BTreeMap::<usize, usize>::new();
        for f in &self.faces {
            for &n in f {
                *count.entry(n).or_default() += 1;
            }
        }
        count
            .into_iter()
            .filter_map(|(n, c)| (c == 1).then_some(n))
            .collect()
    }

    fn index_ids(&mut self) {
        let max = self
            .sites
            .iter()
            .map(|s| s.id as usize + 1)
            .max()
            .unwrap_or(0);
        self.site_of_id = vec![usize::MAX; max];
        for (k, s) in self.sites.iter().enumerate() {
            self.site_of_id[s.id as usize] = k;
        }
    }

    /// Number of boundary particles.
    pub fn len(&self) -> usize {
        self.sites.len()
    }

    /// True without boundary particles.
    pub fn is_empty(&self) -> bool {
        self.sites.is_empty()
    }

    /// Site of particle `i` of `particles`, if it is one of these boundary particles.
    fn site(&self, particles: &Particles<D>, i: usize) -> Option<&FaceSite> {
        if particles.kind[i] != ParticleKind::Wall {
            return None;
        }
        let k = *self.site_of_id.get(particles.id[i] as usize)?;
        self.sites.get(k)
    }

    /// The particles' masses lumped onto the face nodes by the shape functions at their sites,
    /// (node, kg; kg/m in 2D), one entry per node and particle.
    pub fn node_masses(&self, particles: &Particles<D>) -> Vec<(usize, f64)> {
        let mut out = Vec::with_capacity(2 * self.sites.len());
        for i in 0..particles.len() {
            let Some(site) = self.site(particles, i) else {
                continue;
            };
            let [n0, n1] = self.faces[site.face];
            let (w0, w1) = weights(site.s);
            out.push((n0, particles.mass[i] * w0));
            out.push((n1, particles.mass[i] * w1));
        }
        out
    }

    /// Puts every boundary particle at its site on the deformed faces (`node_positions`, m) with
    /// the face velocity there (`node_velocities`, m/s). Fails if a bound particle is missing
    /// from `particles` (e.g. a restart built differently).
    pub fn place(
        &self,
        particles: &mut Particles<D>,
        node_positions: &[SVector<f64, D>],
        node_velocities: &[SVector<f64, D>],
    ) -> Result<(), CoupledError> {
        let mut found = 0usize;
        for i in 0..particles.len() {
            let Some(site) = self.site(particles, i).copied() else {
                continue;
            };
            let [n0, n1] = self.faces[site.face];
            let (a, b) = (node_positions[n0], node_positions[n1]);
            let normal = outward_normal(&a, &b);
            particles.position[i] = a + (b - a) * site.s - normal * site.depth;
            let (w0, w1) = weights(site.s);
            particles.velocity[i] = node_velocities[n0] * w0 + node_velocities[n1] * w1;
            found += 1;
        }
        if found != self.sites.len() {
            return Err(CoupledError::InvalidInput(format!(
                "expected {} boundary particles on the FE faces among the SPH particles, found {found}",
                self.sites.len()
            )));
        }
        Ok(())
    }

    /// Adds the face load of the first layer (see the module docs) to `node_forces` (N; N/m in
    /// 2D): `-N_a p_f (L / n) n_out` per site, times the particle's porosity `phi_w` when
    /// `pore_pressure` is false (the fluid phase's share). `p_f = p_w + rho_w (g . n_out) d`
    /// is the pressure at the face: `p_w` the particle's pressure (Pa) as the last SPH wall
    /// pass extrapolated it to the particle's depth `d` behind the face, including the
    /// hydrostatic term `rho g . r_wf` of Adami eq 27, taken back over `d` (`rho_w` the
    /// particle's intrinsic density, `g` the gravity, m/s^2). Returns the total force on the
    /// faces.
    pub fn add_face_load(
        &self,
        particles: &Particles<D>,
        node_positions: &[SVector<f64, D>],
        gravity: &SVector<f64, D>,
        pore_pressure: bool,
        node_forces: &mut [SVector<f64, D>],
    ) -> SVector<f64, D> {
        let mut total = SVector::<f64, D>::zeros();
        for i in 0..particles.len() {
            let Some(site) = self.site(particles, i) else {
                continue;
            };
            if site.layer != 0 || !site.loaded || !(0.0..=1.0).contains(&site.s) {
                continue;
            }
            let [n0, n1] = self.faces[site.face];
            let (a, b) = (node_positions[n0], node_positions[n1]);
            let length = (b - a).norm() / site.sites_on_face as f64;
            let normal = outward_normal(&a, &b);
            let rho = particles.density[i] / particles.porosity[i];
            let mut p = particles.pressure[i] + rho * gravity.dot(&normal) * site.depth;
            if !pore_pressure {
                p *= particles.porosity[i];
            }
            let f = -normal * (p * length);
            node_forces[n0] += f * (1.0 - site.s);
            node_forces[n1] += f * site.s;
            total += f;
        }
        total
    }
}

impl<const D: usize> FaceParticles<D> {
    /// Adds the reaction of the fluid on the boundary particles to the face nodes
    /// (`node_forces`, N; N/m in 2D) and returns its total: the pressure part of the pair
    /// force of eq 14 that each boundary particle `w` exerts on each fluid particle `a`,
    /// `F_aw = -phi_a m_a m_w (p_a / eta_a^2 + p_w / eta_w^2) grad_a W_aw`, reversed onto the
    /// particle's site (all layers; the face nodes get `-N_a(s) F_aw`), so that the face
    /// receives exactly what holds the fluid (momentum is conserved). With `pore_pressure` the
    /// fluid phase's share `phi_a` is taken out (the pore pressure on the face,
    /// [`crate::FaceLoad::PorePressure`]). Pressures `p` (Pa) and apparent densities `eta`
    /// (kg/m^3) as the last SPH step left them; `kernel` the SPH kernel, support 2h. The
    /// artificial viscosity's share of the pair force is left out (a tangential friction).
    /// `periodic` are the SPH configuration's periodic axes (`(lo, hi)`, m): pairs across them
    /// count through the images of the boundary particles.
    pub fn add_reaction_load(
        &self,
        particles: &Particles<D>,
        kernel: KernelKind,
        periodic: &[Option<(f64, f64)>; D],
        pore_pressure: bool,
        node_forces: &mut [SVector<f64, D>],
    ) -> SVector<f64, D> {
        match kernel {
            KernelKind::CubicSpline => self.reaction::<sph::CubicSpline>(
                particles,
                sph::CubicSpline,
                periodic,
                pore_pressure,
                node_forces,
            ),
            KernelKind::WendlandC2 => self.reaction::<sph::WendlandC2>(
                particles,
                sph::WendlandC2,
                periodic,
                pore_pressure,
                node_forces,
            ),
        }
    }

    fn reaction<K: Kernel<D>>(
        &self,
        p: &Particles<D>,
        kernel: K,
        periodic: &[Option<(f64, f64)>; D],
        pore_pressure: bool,
        node_forces: &mut [SVector<f64, D>],
    ) -> SVector<f64, D> {
        // image shifts of the periodic axes (x and y)
        let mut shifts = vec![SVector::<f64, D>::zeros()];
        for (axis, per) in periodic.iter().enumerate().take(2) {
            if let Some((lo, hi)) = per {
                let mut more = Vec::new();
                for s in &shifts {
                    for sign in [-1.0, 1.0] {
                        let mut t = *s;
                        t[axis] += sign * (hi - lo);
                        more.push(t);
                    }
                }
                shifts.extend(more);
            }
        }
        // the boundary particles and their bounding box, grown by the support
        let walls: Vec<(usize, usize)> = (0..p.len())
            .filter_map(|i| {
                self.site(p, i)
                    .filter(|s| s.loaded)
                    .map(|_| (i, self.site_of_id[p.id[i] as usize]))
            })
            .collect();
        if walls.is_empty() {
            return SVector::zeros();
        }
        let h_max = p.smoothing_length.iter().fold(0.0f64, |a, &b| a.max(b));
        let support = 2.0 * h_max;
        let mut lo = p.position[walls[0].0];
        let mut hi = lo;
        for &(i, _) in &walls {
            for t in &shifts {
                lo = lo.inf(&(p.position[i] + t));
                hi = hi.sup(&(p.position[i] + t));
            }
        }
        let grow = SVector::<f64, D>::from_element(support);
        let (lo, hi) = (lo - grow, hi + grow);
        let nx = (((hi[0] - lo[0]) / support).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / support).ceil() as usize).max(1);
        let cell = |x: &SVector<f64, D>| -> Option<(usize, usize)> {
            let cx = ((x[0] - lo[0]) / support).floor();
            let cy = ((x[1] - lo[1]) / support).floor();
            (cx >= 0.0 && cy >= 0.0 && (cx as usize) < nx && (cy as usize) < ny)
                .then_some((cx as usize, cy as usize))
        };
        let mut start = vec![0usize; nx * ny + 1];
        let mut fluid_cell = Vec::new();
        for a in 0..p.len() {
            if p.kind[a] == ParticleKind::Fluid {
                if let Some((cx, cy)) = cell(&p.position[a]) {
                    fluid_cell.push((cy * nx + cx, a));
                    start[cy * nx + cx + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            start[c + 1] += start[c];
        }
        let mut sorted = vec![0usize; fluid_cell.len()];
        let mut fill = start.clone();
        for &(c, a) in &fluid_cell {
            sorted[fill[c]] = a;
            fill[c] += 1;
        }
        let mut total = SVector::<f64, D>::zeros();
        for &(w, k) in &walls {
            let site = self.sites[k];
            let pw = p.pressure[w] / (p.density[w] * p.density[w]);
            let mut f = SVector::<f64, D>::zeros();
            for t in &shifts {
                let xw = p.position[w] + t;
                let Some((cx, cy)) = cell(&xw) else { continue };
                for jy in cy.saturating_sub(1)..(cy + 2).min(ny) {
                    for jx in cx.saturating_sub(1)..(cx + 2).min(nx) {
                        let c = jy * nx + jx;
                        for &a in &sorted[start[c]..start[c + 1]] {
                            let r = p.position[a] - xw;
                            let d = r.norm();
                            let h = 0.5 * (p.smoothing_length[a] + p.smoothing_length[w]);
                            if d >= 2.0 * h || d == 0.0 {
                                continue;
                            }
                            let grad = r * kernel.gradient_factor(d, h);
                            let pa = p.pressure[a] / (p.density[a] * p.density[a]);
                            let share = if pore_pressure { 1.0 } else { p.porosity[a] };
                            // minus the force on a: the face's share
                            f += grad * (share * p.mass[a] * p.mass[w] * (pa + pw));
                        }
                    }
                }
            }
            let [n0, n1] = self.faces[site.face];
            let (w0, w1) = weights(site.s);
            node_forces[n0] += f * w0;
            node_forces[n1] += f * w1;
            total += f;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn block() -> fem::Mesh<2> {
        fem::Mesh::<2>::block([0.0, 0.0], [2e-3, 1e-3], [2, 1]).unwrap()
    }

    #[test]
    fn the_particles_sit_on_the_wall_lattice_behind_the_face_and_follow_it() {
        let mesh = block();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        let x: Vec<Vector2<f64>> = mesh.nodes().to_vec();
        let mut p = Particles::<2>::new();
        let dp = 2.5e-4;
        let fp = FaceParticles::seed(&faces, &x, dp, 3, 1000.0, 1.3 * dp, |_| 1.0, &mut p).unwrap();
        // 2 faces of 1 mm: 4 sites each, 3 layers
        assert_eq!(fp.len(), 24);
        let ys: Vec<f64> = p.position.iter().map(|v| v[1]).collect();
        for y in &ys {
            let depth = 1e-3 - y;
            let l = (depth / dp - 0.5).round();
            assert!((depth - (l + 0.5) * dp).abs() < 1e-15, "depth {depth}");
        }
        let mut xs: Vec<f64> = p.position.iter().map(|v| v[0]).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup_by(|a, b| (*a - *b).abs() < 1e-15);
        assert_eq!(xs.len(), 8);
        assert!((xs[0] - 0.5 * dp).abs() < 1e-15 && (xs[1] - xs[0] - dp).abs() < 1e-15);
        // move the face up by 1e-5 m with 1e-3 m/s: the particles follow
        let mut moved = x.clone();
        let mut v = vec![Vector2::zeros(); x.len()];
        for &n in mesh.node_set("ymax").unwrap() {
            moved[n][1] += 1e-5;
            v[n][1] = 1e-3;
        }
        fp.place(&mut p, &moved, &v).unwrap();
        for (i, y) in ys.iter().enumerate() {
            assert!((p.position[i][1] - y - 1e-5).abs() < 1e-15);
            assert!((p.velocity[i][1] - 1e-3).abs() < 1e-15);
        }
    }

    /// [`FaceEnds`]: the mould wall particles in the rows' continuation beyond a free end of
    /// the face follow it (`follow`: no load) or follow it and load the end node (`carry`);
    /// those deeper than the rows or beyond the reach (rows' depth + 2h) stay where they are.
    #[test]
    fn the_mould_wall_particles_beyond_a_free_end_follow_the_face_and_load_only_its_end_node() {
        let mesh = block();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        let x: Vec<Vector2<f64>> = mesh.nodes().to_vec();
        let dp = 2.5e-4;
        let h = 1.3 * dp;
        let m = 1000.0 * dp * dp;
        let end = (0..x.len())
            .find(|&n| x[n][0].abs() < 1e-12 && (x[n][1] - 1e-3).abs() < 1e-12)
            .unwrap();
        let mut end_force = Vec::new();
        for ends in [FaceEnds::Static, FaceEnds::Follow, FaceEnds::Carry] {
            let mut p = Particles::<2>::new();
            let mut fp =
                FaceParticles::seed(&faces, &x, dp, 3, 1000.0, h, |_| 1.0, &mut p).unwrap();
            // a mould wall beyond x = 0: 8 columns, 4 rows (depths 0.5 dp .. 3.5 dp)
            let mut wall = Vec::new();
            for c in 0..8 {
                for l in 0..4 {
                    let q = Vector2::new(-(c as f64 + 0.5) * dp, 1e-3 - (l as f64 + 0.5) * dp);
                    wall.push((
                        p.push(ParticleKind::Wall, q, Vector2::zeros(), 1000.0, m, h),
                        c,
                        l,
                    ));
                }
            }
            // a fluid particle above the end, at 10 kPa
            let f = p.push(
                ParticleKind::Fluid,
                Vector2::new(-0.5 * dp, 1e-3 + 0.5 * dp),
                Vector2::zeros(),
                1000.0,
                m,
                h,
            );
            p.pressure[f] = 1e4;
            let n = fp.adopt_end_walls(&p, &x, dp, 3, 2.0 * h, ends);
            // columns along <= 5.6 dp (0..=5), rows with depth < 3 dp (0..=2)
            let bound = |c: usize, l: usize| ends != FaceEnds::Static && c <= 5 && l <= 2;
            assert_eq!(n, if ends == FaceEnds::Static { 0 } else { 18 }, "{ends:?}");
            let mut moved = x.clone();
            let mut v = vec![Vector2::zeros(); x.len()];
            for &k in mesh.node_set("ymax").unwrap() {
                moved[k][1] += 1e-5;
                v[k][1] = 1e-3;
            }
            fp.place(&mut p, &moved, &v).unwrap();
            for &(i, c, l) in &wall {
                let (lift, speed) = if bound(c, l) {
                    (1e-5, 1e-3)
                } else {
                    (0.0, 0.0)
                };
                let y0 = 1e-3 - (l as f64 + 0.5) * dp;
                assert!(
                    (p.position[i][1] - y0 - lift).abs() < 1e-15,
                    "{ends:?} {c} {l}"
                );
                assert!((p.position[i][0] + (c as f64 + 0.5) * dp).abs() < 1e-15);
                assert!((p.velocity[i][1] - speed).abs() < 1e-15);
            }
            // the adopted particles' mass hangs on the end node alone
            let on_end: f64 = fp
                .node_masses(&p)
                .iter()
                .filter(|(k, _)| *k == end)
                .map(|(_, w)| w)
                .sum();
            let adopted = if ends == FaceEnds::Static {
                0.0
            } else {
                18.0 * m
            };
            assert!(
                (on_end - 6.0 * m - adopted).abs() < 1e-9 * m,
                "{ends:?} {on_end}"
            );
            let mut forces = vec![Vector2::zeros(); x.len()];
            let total =
                fp.add_reaction_load(&p, KernelKind::WendlandC2, &[None, None], true, &mut forces);
            let sum: Vector2<f64> = forces.iter().sum();
            assert!((sum - total).norm() <= 1e-12 * total.norm());
            end_force.push((forces, total));
        }
        // `static` and `follow` load the face alike; `carry` adds the adopted particles'
        // reaction (the fluid pushes them into the solid, -y) to the end node only
        let (st, fo, ca) = (&end_force[0], &end_force[1], &end_force[2]);
        for k in 0..x.len() {
            assert!((st.0[k] - fo.0[k]).norm() == 0.0);
            if k != end {
                assert!((ca.0[k] - fo.0[k]).norm() == 0.0, "node {k}");
            }
        }
        let extra = ca.0[end] - fo.0[end];
        assert!(extra[1] < 0.0, "{extra:?}");
        assert!(((ca.1 - fo.1) - extra).norm() <= 1e-12 * extra.norm());
    }

    #[test]
    fn a_uniform_wall_pressure_loads_the_face_with_p_times_its_length() {
        let mesh = block();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        let x: Vec<Vector2<f64>> = mesh.nodes().to_vec();
        let mut p = Particles::<2>::new();
        let fp = FaceParticles::seed(&faces, &x, 2.5e-4, 2, 1000.0, 3e-4, |_| 0.5, &mut p).unwrap();
        assert!(p.porosity.iter().all(|&phi| phi == 0.5));
        assert!(p.density.iter().all(|&eta| eta == 500.0));
        for i in 0..p.len() {
            p.pressure[i] = 5e4;
        }
        let mut f = vec![Vector2::zeros(); x.len()];
        let g0 = Vector2::zeros();
        let total = fp.add_face_load(&p, &x, &g0, true, &mut f);
        // 2 mm at 50 kPa: 100 N/m downwards (into the block)
        assert!((total[1] + 100.0).abs() < 1e-9 && total[0].abs() < 1e-12);
        let sum: Vector2<f64> = f.iter().sum();
        assert!((sum - total).norm() < 1e-9);
        // the middle node carries half, the end nodes a quarter each
        let top = mesh.node_set("ymax").unwrap();
        let mut loads: Vec<f64> = top.iter().map(|&n| f[n][1]).collect();
        loads.sort_by(f64::total_cmp);
        assert!((loads[0] + 50.0).abs() < 1e-9 && (loads[2] + 25.0).abs() < 1e-9);
        let mut g = vec![Vector2::zeros(); x.len()];
        let half = fp.add_face_load(&p, &x, &g0, false, &mut g);
        assert!((half[1] + 50.0).abs() < 1e-9);
        // under gravity towards the face the first row (dp/2 deep) reads rho g dp/2 more than
        // the face: 1000 * 10 * 1.25e-4 = 1.25 Pa taken back
        let down = Vector2::new(0.0, -10.0);
        let mut g2 = vec![Vector2::zeros(); x.len()];
        let heavy = fp.add_face_load(&p, &x, &down, true, &mut g2);
        assert!(
            (heavy[1] + (5e4 - 1.25) * 2e-3).abs() < 1e-9,
            "{}",
            heavy[1]
        );
        // a particle set without them fails to place
        let mut other = Particles::<2>::new();
        assert!(fp
            .place(&mut other, &x, &vec![Vector2::zeros(); x.len()])
            .is_err());
        // 3D is refused
        assert!(
            FaceParticles::<2>::seed(&faces, &x, 0.0, 1, 1000.0, 1.0, |_| 1.0, &mut p).is_err()
        );
    }

    /// The reaction's pair sum (eq 14's pressure part between the fluid and the face
    /// particles) under a uniform pore pressure on a lattice: the face receives `p L`, the
    /// closed form of a uniform pressure on the face, to the lattice moment of the pair sum
    /// (measured -2.61 % with the Wendland C2 kernel at h = 1.3 dp, +1.05 % with the cubic
    /// spline; tolerance 3 %: the pair sum does not inflate the load), whatever the porosity,
    /// and the fluid phase's share `phi p L`. Periodic along the face, so that the face's ends
    /// do not count.
    #[test]
    fn a_uniform_pore_pressure_on_the_fluid_side_loads_the_face_through_the_reaction_with_p_times_its_length(
    ) {
        let length = 2e-3;
        let mesh = fem::Mesh::<2>::block([0.0, 0.0], [length, 1e-3], [2, 1]).unwrap();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        let x: Vec<Vector2<f64>> = mesh.nodes().to_vec();
        let dp = 2.5e-4;
        let h = 1.3 * dp;
        let (phi, rho0, p0) = (0.5, 1000.0, 4e4);
        let mut p = Particles::<2>::new();
        let fp = FaceParticles::seed(&faces, &x, dp, 3, rho0, h, |_| phi, &mut p).unwrap();
        for i in 0..p.len() {
            p.pressure[i] = p0;
        }
        // fluid lattice above the face (first row dp/2 in front of it, beyond the support)
        let nx = (length / dp).round() as usize;
        for j in 0..6 {
            for k in 0..nx {
                let xa = Vector2::new((k as f64 + 0.5) * dp, 1e-3 + (j as f64 + 0.5) * dp);
                let i = p.push(
                    ParticleKind::Fluid,
                    xa,
                    Vector2::zeros(),
                    phi * rho0,
                    phi * rho0 * dp * dp,
                    h,
                );
                p.porosity[i] = phi;
                p.pressure[i] = p0;
            }
        }
        let periodic = [Some((0.0, length)), None];
        for kernel in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
            let mut f = vec![Vector2::zeros(); x.len()];
            let total = fp.add_reaction_load(&p, kernel, &periodic, true, &mut f);
            // into the block (-y): p L = 80 N/m
            let closed = -p0 * length;
            eprintln!(
                "{kernel:?}: reaction / (p L) - 1 = {:.4e}",
                total[1] / closed - 1.0
            );
            assert!(
                (total[1] / closed - 1.0).abs() < 0.03 && total[0].abs() < 1e-9 * p0 * length,
                "{kernel:?}: reaction {:?} N/m against p L = {closed} N/m",
                total
            );
            let sum: Vector2<f64> = f.iter().sum();
            assert!((sum - total).norm() < 1e-9 * p0 * length);
            let mut g = vec![Vector2::zeros(); x.len()];
            let fluid = fp.add_reaction_load(&p, kernel, &periodic, false, &mut g);
            assert!((fluid[1] - phi * total[1]).abs() < 1e-9 * p0 * length);
        }
    }
}
