//! Flow-front tracking on a background grid of the cavity (fill times, filled fractions, dry
//! spots).
//!
//! A node of the grid is *wetted* once the resin saturation of its kernel support reaches one
//! half (the iso-line of the SPH colour function that a flat front's nominal surface lies
//! on): with the particles' bulk volumes `V_b = m_b / eta_b` (m^D; eta the apparent density of
//! eq 13, so that `V_b` is the bulk, fibre-and-pore volume a particle stands for),
//!
//! `S(x) = sum_b V_b W(|x - x_b|, h_w)` (the Shepard sum of the fluid particles, 1 in a filled
//! region and 1/2 on a flat free surface), and the node is wet when `S(x) >= 1/2 A(x)`,
//!
//! where `A(x)` is the fraction of the node's support inside the cavity (1 in the interior,
//! about 1/2 on a mould wall, a symmetry plane or the edge of the map, so that resin reaching
//! a wall wets it; computed once from the cavity mask on the grid). The measurement kernel is
//! Wendland C2 with `h_w = 1.5 dp` (dp the particle spacing): its Shepard sum stays within 6 %
//! of 1 on a lattice stretched to twice the spacing along one axis (resin entering a preform
//! of half the porosity from an open channel), so that a filled region has no dry holes,
//! while a node half a spacing ahead of a flat front reads 0.3 and stays dry. This replaces the
//! wetting radius of earlier versions (a node within 0.75 dp of a particle), which left dry
//! holes behind a disordered front and wetted ahead of the resin behind sparse particles.
//!
//! Each evaluation computes `S` only at the cavity nodes still dry, gathering the fluid
//! particles within `2 h_w` through a [`NeighbourGrid`] of the fluid (no particle-node pairs
//! are searched); the first wetting time is kept (NaN: never wetted).
//!
//! [`FillTracker::update`] evaluates at every call. [`FillTracker::update_when_moved`] (what a
//! run calls after every step) evaluates only once the fluid may have moved by
//! [`EVALUATION_TRAVEL`] times the smaller of the node spacing and dp since the last
//! evaluation (the largest fluid speed times the time elapsed, summed over the calls): a fill
//! time is then late by at most the time the fastest particle takes to travel that far, a
//! tenth of a node spacing for the front itself.

use crate::grid::{GridLayout, Groups, NeighbourGrid};
use crate::kernel::{Kernel, WendlandC2, SUPPORT_FACTOR};
use crate::particles::{ParticleKind, Particles};
use crate::SphError;
use nalgebra::SVector;

/// Smoothing length of the measurement kernel over the particle spacing, `h_w / dp`.
pub const WETTING_SMOOTHING_FACTOR: f64 = 1.5;

/// Saturation `S / A` at which a node counts as wet (the default of [`FillTracker::new`]).
pub const WETTING_SATURATION: f64 = 0.5;

/// Travel of the fastest fluid particle, in units of `min(node spacing, dp)`, after which
/// [`FillTracker::update_when_moved`] evaluates the fill map again.
pub const EVALUATION_TRAVEL: f64 = 0.1;

/// A connected set of cavity nodes never wetted.
#[derive(Debug, Clone, PartialEq)]
pub struct DrySpot<const D: usize> {
    /// Number of nodes.
    pub nodes: usize,
    /// `nodes * spacing^D` (m^2 in 2D, m^3 in 3D).
    pub area: f64,
    /// Mean node position (m).
    pub centroid: SVector<f64, D>,
}

/// Work arrays of [`FillTracker::update`] (not part of the tracker's state).
#[derive(Debug, Clone, Default)]
struct Scratch<const D: usize> {
    grid: NeighbourGrid<D>,
    position: Vec<SVector<f64, D>>,
    volume: Vec<f64>,
    smoothing_length: Vec<f64>,
    kind: Vec<ParticleKind>,
}

/// Fill-time map of a cavity.
#[derive(Debug, Clone)]
pub struct FillTracker<const D: usize> {
    origin: SVector<f64, D>,
    spacing: f64,
    dims: [usize; D],
    mask: Vec<bool>,
    labels: Vec<usize>,
    /// Smoothing length of the measurement kernel h_w (m).
    smoothing_length: f64,
    /// Saturation at which a node is wet.
    threshold: f64,
    /// Per node: the fraction `A` of its kernel support inside the cavity (0 outside it).
    cavity_fraction: Vec<f64>,
    pub(crate) fill_time: Vec<f64>,
    /// The cavity nodes still dry, ascending (derived from `fill_time` and `mask`).
    dry: Vec<usize>,
    /// Number of cavity nodes.
    cavity_nodes: usize,
    /// Distance the fluid may have moved since the last evaluation (m), and the time of the
    /// last call (s; NaN before the first).
    pub(crate) travel: f64,
    pub(crate) last_call: f64,
    scratch: Scratch<D>,
}

impl<const D: usize> PartialEq for FillTracker<D> {
    /// Equal grids, cavities, criteria and fill times (the work arrays are not compared).
    fn eq(&self, other: &Self) -> bool {
        self.origin == other.origin
            && self.spacing == other.spacing
            && self.dims == other.dims
            && self.mask == other.mask
            && self.labels == other.labels
            && self.smoothing_length == other.smoothing_length
            && self.threshold == other.threshold
            && self
                .fill_time
                .iter()
                .zip(&other.fill_time)
                .all(|(a, b)| a.to_bits() == b.to_bits() || a == b)
    }
}

impl<const D: usize> FillTracker<D> {
    /// A tracker over the grid with node `(i0, i1, ..)` at `origin + i * spacing` (m), flat
    /// index `i0 + dims0 (i1 + dims1 i2)`; `mask[i]` true for nodes in the mould cavity,
    /// `labels[i]` the region label of each node; `particle_spacing` (m) the particle spacing
    /// dp, which sets the measurement kernel `h_w = 1.5 dp` ([`WETTING_SMOOTHING_FACTOR`]).
    /// Nodes are wet at the saturation [`WETTING_SATURATION`] (see the module documentation).
    pub fn new(
        origin: SVector<f64, D>,
        spacing: f64,
        dims: [usize; D],
        mask: Vec<bool>,
        labels: Vec<usize>,
        particle_spacing: f64,
    ) -> Result<Self, SphError> {
        let n: usize = dims.iter().product();
        if origin.iter().any(|x| !x.is_finite()) || !(spacing.is_finite() && spacing > 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker needs a finite origin and a positive spacing, found {spacing} m"
            )));
        }
        if !(particle_spacing.is_finite() && particle_spacing > 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker particle spacing must be positive, found {particle_spacing} m"
            )));
        }
        if n == 0 || mask.len() != n || labels.len() != n {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker of dims {dims:?} needs {n} mask and label entries, found {} and {}",
                mask.len(),
                labels.len()
            )));
        }
        let smoothing_length = WETTING_SMOOTHING_FACTOR * particle_spacing;
        let cavity_fraction = cavity_fraction(&dims, spacing, &mask, smoothing_length);
        let cavity_nodes = mask.iter().filter(|&&m| m).count();
        let mut tracker = Self {
            origin,
            spacing,
            dims,
            mask,
            labels,
            smoothing_length,
            threshold: WETTING_SATURATION,
            cavity_fraction,
            fill_time: vec![f64::NAN; n],
            dry: Vec::new(),
            cavity_nodes,
            travel: 0.0,
            last_call: f64::NAN,
            scratch: Scratch::default(),
        };
        tracker.refresh_dry();
        Ok(tracker)
    }

    /// Rebuilds the list of dry cavity nodes from the fill times.
    pub(crate) fn refresh_dry(&mut self) {
        self.dry.clear();
        self.dry
            .extend((0..self.mask.len()).filter(|&i| self.mask[i] && self.fill_time[i].is_nan()));
    }

    /// The same tracker wetting nodes at the saturation `threshold` (0 < threshold < 1)
    /// instead of [`WETTING_SATURATION`].
    pub fn with_threshold(mut self, threshold: f64) -> Result<Self, SphError> {
        if !(threshold > 0.0 && threshold < 1.0) {
            return Err(SphError::InvalidConfig(format!(
                "fill tracker wetting saturation must be in (0, 1), found {threshold}"
            )));
        }
        self.threshold = threshold;
        Ok(self)
    }

    /// Smoothing length of the measurement kernel h_w (m).
    pub fn smoothing_length(&self) -> f64 {
        self.smoothing_length
    }

    /// Position of node `flat` (m).
    pub fn node(&self, flat: usize) -> SVector<f64, D> {
        let mut x = self.origin;
        let mut rest = flat;
        for k in 0..D {
            x[k] += (rest % self.dims[k]) as f64 * self.spacing;
            rest /= self.dims[k];
        }
        x
    }

    /// Fraction of node `flat`'s kernel support inside the cavity (1 in the interior; 0 for
    /// nodes outside the cavity).
    pub fn cavity_fraction(&self, flat: usize) -> f64 {
        self.cavity_fraction[flat]
    }

    /// Saturation `S(x) = sum_b (m_b / eta_b) W(|x - x_b|, h_w)` of the fluid particles at
    /// `x` (m), by a walk over all particles (for checks; [`FillTracker::update`] uses the
    /// neighbour grid).
    pub fn saturation_at(&self, x: &SVector<f64, D>, particles: &Particles<D>) -> f64 {
        let ih = 1.0 / self.smoothing_length;
        (0..particles.len())
            .filter(|&b| particles.kind[b] == ParticleKind::Fluid)
            .map(|b| {
                let vol = particles.mass[b] / particles.density[b];
                let r = (x - particles.position[b]).norm();
                if vol.is_finite() && vol > 0.0 {
                    vol * Kernel::<D>::value_inv(&WendlandC2, r, ih)
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// [`FillTracker::update`] once the fluid may have moved by [`EVALUATION_TRAVEL`] times
    /// `min(node spacing, dp)` since the last evaluation (the largest fluid speed of each call
    /// times the time since the previous call, summed), and at the first call; returns whether
    /// it evaluated. Call it after every step with the time after the step (s).
    pub fn update_when_moved(&mut self, time: f64, particles: &Particles<D>) -> bool {
        if self.dry.is_empty() {
            self.last_call = time;
            return false;
        }
        if self.last_call.is_nan() {
            self.update(time, particles);
            return true;
        }
        let max_speed = (0..particles.len())
            .filter(|&b| particles.kind[b] == ParticleKind::Fluid)
            .map(|b| particles.velocity[b].norm())
            .fold(0.0f64, |a, u| if u.is_finite() { a.max(u) } else { a });
        self.travel += max_speed * (time - self.last_call).max(0.0);
        self.last_call = time;
        let dp = self.smoothing_length / WETTING_SMOOTHING_FACTOR;
        if self.travel >= EVALUATION_TRAVEL * self.spacing.min(dp) {
            self.update(time, particles);
            true
        } else {
            false
        }
    }

    /// Marks the dry cavity nodes whose saturation has reached the threshold wetted at `time`
    /// (s). Fluid particles with a non-finite position or volume are ignored.
    pub fn update(&mut self, time: f64, particles: &Particles<D>) {
        self.travel = 0.0;
        self.last_call = time;
        if self.dry.is_empty() {
            return;
        }
        let h = self.smoothing_length;
        let s = &mut self.scratch;
        s.position.clear();
        s.volume.clear();
        for b in 0..particles.len() {
            if particles.kind[b] != ParticleKind::Fluid {
                continue;
            }
            let x = particles.position[b];
            let vol = particles.mass[b] / particles.density[b];
            if x.iter().all(|c| c.is_finite()) && vol.is_finite() && vol > 0.0 {
                s.position.push(x);
                s.volume.push(vol);
            }
        }
        if s.position.is_empty() {
            return;
        }
        s.smoothing_length.clear();
        s.smoothing_length.resize(s.position.len(), h);
        s.kind.clear();
        s.kind.resize(s.position.len(), ParticleKind::Fluid);
        let support = SUPPORT_FACTOR * h;
        let mut hi = self.origin;
        for k in 0..D {
            hi[k] += (self.dims[k] - 1) as f64 * self.spacing;
        }
        let margin = SVector::<f64, D>::repeat(support);
        let bounds = (self.origin - margin, hi + margin);
        let layout = GridLayout {
            support,
            cells_per_support: 2,
            periodic: &[None; D],
            bounds: Some(&bounds),
        };
        if s.grid
            .build(&s.position, &s.smoothing_length, &s.kind, &layout)
            .is_err()
        {
            // only on a non-positive support or mismatched arrays, excluded above
            return;
        }
        let ih = 1.0 / h;
        let support2 = support * support;
        let mut dry = std::mem::take(&mut self.dry);
        dry.retain(|&i| {
            let x = self.node(i);
            let s = &self.scratch;
            if !s.grid.near_fluid(&x) {
                return true;
            }
            let mut sat = 0.0;
            s.grid.for_each_neighbour(&x, h, Groups::Fluid, |b| {
                let r2 = (x - s.position[b]).norm_squared();
                if r2 < support2 {
                    sat += s.volume[b] * Kernel::<D>::value_inv(&WendlandC2, r2.sqrt(), ih);
                }
            });
            if sat >= self.threshold * self.cavity_fraction[i] {
                self.fill_time[i] = time;
                false
            } else {
                true
            }
        });
        self.dry = dry;
    }

    /// First wetting time of every node (s; NaN: never wetted or not in the cavity).
    pub fn fill_times(&self) -> &[f64] {
        &self.fill_time
    }

    /// Time the last cavity node was wetted (s); NaN while a cavity node is dry.
    pub fn fill_time(&self) -> f64 {
        if !self.dry.is_empty() {
            return f64::NAN;
        }
        let mut t: f64 = 0.0;
        for (i, &m) in self.mask.iter().enumerate() {
            if m {
                if self.fill_time[i].is_nan() {
                    return f64::NAN;
                }
                t = t.max(self.fill_time[i]);
            }
        }
        t
    }

    /// Fraction of the cavity nodes of region `label` that are wetted (NaN: no such node).
    pub fn filled_fraction(&self, label: usize) -> f64 {
        let (mut wet, mut all) = (0usize, 0usize);
        for i in 0..self.mask.len() {
            if self.mask[i] && self.labels[i] == label {
                all += 1;
                if !self.fill_time[i].is_nan() {
                    wet += 1;
                }
            }
        }
        if all == 0 {
            f64::NAN
        } else {
            wet as f64 / all as f64
        }
    }

    /// Fraction of all cavity nodes that are wetted.
    pub fn total_filled_fraction(&self) -> f64 {
        (self.cavity_nodes - self.dry.len()) as f64 / self.cavity_nodes.max(1) as f64
    }

    /// Connected components (face neighbours: 4 in 2D, 6 in 3D) of dry cavity nodes (the
    /// nodes the wetting criterion of [`FillTracker::update`] never marked).
    pub fn dry_spots(&self) -> Vec<DrySpot<D>> {
        let n = self.mask.len();
        let dry = |i: usize| self.mask[i] && self.fill_time[i].is_nan();
        let mut seen = vec![false; n];
        let mut spots = Vec::new();
        let mut stack = Vec::new();
        for start in 0..n {
            if seen[start] || !dry(start) {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            let mut count = 0usize;
            let mut sum = SVector::<f64, D>::zeros();
            while let Some(i) = stack.pop() {
                count += 1;
                sum += self.node(i);
                let mut stride = 1usize;
                let mut rest = i;
                for k in 0..D {
                    let c = rest % self.dims[k];
                    rest /= self.dims[k];
                    if c > 0 && !seen[i - stride] && dry(i - stride) {
                        seen[i - stride] = true;
                        stack.push(i - stride);
                    }
                    if c + 1 < self.dims[k] && !seen[i + stride] && dry(i + stride) {
                        seen[i + stride] = true;
                        stack.push(i + stride);
                    }
                    stride *= self.dims[k];
                }
            }
            spots.push(DrySpot {
                nodes: count,
                area: count as f64 * self.spacing.powi(D as i32),
                centroid: sum / count as f64,
            });
        }
        spots
    }
}

/// Per node, the fraction `A` of the measurement kernel's support (smoothing length `h`, m)
/// inside the cavity: `sum_j mask_j W(|x_i - x_j|) / sum_j W(|x_i - x_j|)` over the lattice
/// nodes `j` within `2 h` (nodes beyond the grid count as outside). 1 where the whole support
/// is cavity (found by a separable box erosion of the mask), 0 outside the cavity.
fn cavity_fraction<const D: usize>(
    dims: &[usize; D],
    spacing: f64,
    mask: &[bool],
    h: f64,
) -> Vec<f64> {
    let n = mask.len();
    let reach = (SUPPORT_FACTOR * h / spacing).ceil() as usize;
    // near[i]: a node outside the cavity (or beyond the grid) lies in the box of half-width
    // `reach` around i
    let mut near: Vec<bool> = mask.iter().map(|&m| !m).collect();
    let mut stride = 1usize;
    for &len in dims {
        let mut prefix = vec![0usize; len + 1];
        let mut out = near.clone();
        for start in 0..n {
            if !(start / stride).is_multiple_of(len) {
                continue;
            }
            for c in 0..len {
                prefix[c + 1] = prefix[c] + usize::from(near[start + c * stride]);
            }
            for c in 0..len {
                let edge = c < reach || c + reach >= len;
                let lo = c.saturating_sub(reach);
                let hi = (c + reach + 1).min(len);
                out[start + c * stride] = edge || prefix[hi] > prefix[lo];
            }
        }
        near = out;
        stride *= len;
    }
    // kernel weights of the box offsets
    let ih = 1.0 / h;
    let side = 2 * reach + 1;
    let mut offsets: Vec<([i64; D], f64)> = Vec::new();
    let mut total = 0.0;
    for c in 0..side.pow(D as u32) {
        let mut o = [0i64; D];
        let mut rest = c;
        let mut r2 = 0.0;
        for ok in o.iter_mut() {
            *ok = (rest % side) as i64 - reach as i64;
            rest /= side;
            r2 += (*ok as f64 * spacing).powi(2);
        }
        let w = Kernel::<D>::value_inv(&WendlandC2, r2.sqrt(), ih);
        if w > 0.0 {
            offsets.push((o, w));
            total += w;
        }
    }
    let mut fraction = vec![0.0; n];
    for i in 0..n {
        if !mask[i] {
            continue;
        }
        if !near[i] {
            fraction[i] = 1.0;
            continue;
        }
        let mut idx = [0i64; D];
        let mut rest = i;
        for k in 0..D {
            idx[k] = (rest % dims[k]) as i64;
            rest /= dims[k];
        }
        let mut inside = 0.0;
        for (o, w) in &offsets {
            let mut flat = 0usize;
            let mut st = 1usize;
            let mut ok = true;
            for k in 0..D {
                let j = idx[k] + o[k];
                if j < 0 || j >= dims[k] as i64 {
                    ok = false;
                    break;
                }
                flat += j as usize * st;
                st *= dims[k];
            }
            if ok && mask[flat] {
                inside += w;
            }
        }
        fraction[i] = inside / total;
    }
    fraction
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Deterministic uniform numbers in [-1, 1) (a 64-bit LCG).
    fn jitter(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Fluid particles of apparent density `eta` on the lattice of spacing `dp` filling
    /// `[0, nx dp] x [0, ny dp]` (centres at half spacings), each moved by up to `amp dp` per
    /// axis; `skip(i, j)` leaves a lattice site empty.
    fn block(
        nx: usize,
        ny: usize,
        dp: f64,
        eta: f64,
        amp: f64,
        skip: impl Fn(usize, usize) -> bool,
    ) -> Particles<2> {
        let mut p = Particles::<2>::new();
        let mut s = 12345u64;
        for j in 0..ny {
            for i in 0..nx {
                let d = Vector2::new(jitter(&mut s), jitter(&mut s)) * (amp * dp);
                if skip(i, j) {
                    continue;
                }
                let x = Vector2::new((i as f64 + 0.5) * dp, (j as f64 + 0.5) * dp) + d;
                p.push(
                    ParticleKind::Fluid,
                    x,
                    Vector2::zeros(),
                    eta,
                    eta * dp * dp,
                    1.3 * dp,
                );
            }
        }
        p
    }

    /// A tracker of spacing `dp / 4` with the nodes at the centres of the cells of `[lo, hi]^2`
    /// (m; each node stands for the area `spacing^2`); `mask` gives the cavity.
    fn tracker(
        lo: [f64; 2],
        hi: [f64; 2],
        dp: f64,
        mask: impl Fn(&Vector2<f64>) -> bool,
    ) -> FillTracker<2> {
        let s = 0.25 * dp;
        let dims = [
            ((hi[0] - lo[0]) / s).round() as usize,
            ((hi[1] - lo[1]) / s).round() as usize,
        ];
        let n = dims[0] * dims[1];
        let node = |k: usize| {
            Vector2::new(
                lo[0] + ((k % dims[0]) as f64 + 0.5) * s,
                lo[1] + ((k / dims[0]) as f64 + 0.5) * s,
            )
        };
        FillTracker::new(
            Vector2::new(lo[0] + 0.5 * s, lo[1] + 0.5 * s),
            s,
            dims,
            (0..n).map(|k| mask(&node(k))).collect(),
            vec![0; n],
            dp,
        )
        .unwrap()
    }

    /// Wetted area of a tracker (m^2) and its nodes' wet flags.
    fn wet_area(t: &FillTracker<2>) -> f64 {
        t.fill_times().iter().filter(|x| !x.is_nan()).count() as f64 * t.spacing * t.spacing
    }

    /// A block of resin on a lattice in open space: the wetted area equals the block's within
    /// a small fraction of dp along its perimeter; every node 0.5 dp inside is wet, every node
    /// 0.5 dp outside dry. The same block filling a cavity of its own size (walls all round)
    /// wets every node.
    #[test]
    fn lattice_block_wets_its_area() {
        let (dp, nx, ny) = (1e-3, 16, 12);
        let (a, b) = (nx as f64 * dp, ny as f64 * dp);
        let p = block(nx, ny, dp, 500.0, 0.0, |_, _| false);
        let mut t = tracker(
            [-8.0 * dp, -8.0 * dp],
            [a + 8.0 * dp, b + 8.0 * dp],
            dp,
            |_| true,
        );
        t.update(1.0, &p);
        let area = wet_area(&t);
        let perimeter = 2.0 * (a + b);
        let err = (area - a * b) / (perimeter * dp);
        println!("lattice block: wetted area {area:.4e} m^2 vs {:.4e} m^2, (error / perimeter) = {err:+.4} dp", a * b);
        assert!(
            err.abs() < 0.05,
            "wetted area off by {err} dp along the perimeter"
        );
        for k in 0..t.fill_times().len() {
            let x = t.node(k);
            let inside = (x[0] - 0.5 * dp)
                .min(a - 0.5 * dp - x[0])
                .min(x[1] - 0.5 * dp)
                .min(b - 0.5 * dp - x[1]);
            let outside = (-0.5 * dp - x[0])
                .max(x[0] - a - 0.5 * dp)
                .max(-0.5 * dp - x[1])
                .max(x[1] - b - 0.5 * dp);
            let wet = !t.fill_times()[k].is_nan();
            assert!(inside < 0.0 || wet, "node {x:?} inside the block is dry");
            assert!(outside < 0.0 || !wet, "node {x:?} outside the block is wet");
        }
        // the cavity is the block: the walls' share of each support is not missing resin
        let mut walled = tracker([0.0, 0.0], [a, b], dp, |_| true);
        assert!(
            (0.2..0.4).contains(&walled.cavity_fraction(0)),
            "corner {}",
            walled.cavity_fraction(0)
        );
        walled.update(1.0, &p);
        assert_eq!(
            walled.fill_time(),
            1.0,
            "dry spots {:?}",
            walled.dry_spots()
        );
    }

    /// A disordered block (each particle moved by up to 0.3 dp per axis): no dry node inside
    /// (farther than 1 dp from the edge) and the area within 0.15 dp along the perimeter.
    #[test]
    fn jittered_block_has_no_interior_dry_nodes() {
        let (dp, nx, ny) = (1e-3, 20, 14);
        let (a, b) = (nx as f64 * dp, ny as f64 * dp);
        let p = block(nx, ny, dp, 1000.0, 0.3, |_, _| false);
        let mut t = tracker(
            [-6.0 * dp, -6.0 * dp],
            [a + 6.0 * dp, b + 6.0 * dp],
            dp,
            |_| true,
        );
        t.update(1.0, &p);
        let mut interior_dry = 0;
        for k in 0..t.fill_times().len() {
            let x = t.node(k);
            let inside = (x[0] - dp)
                .min(a - dp - x[0])
                .min(x[1] - dp)
                .min(b - dp - x[1]);
            if inside >= 0.0 && t.fill_times()[k].is_nan() {
                interior_dry += 1;
            }
        }
        let err = (wet_area(&t) - a * b) / (2.0 * (a + b) * dp);
        println!("jittered block: {interior_dry} interior dry nodes, (area error / perimeter) = {err:+.4} dp");
        assert_eq!(interior_dry, 0);
        assert!(
            err.abs() < 0.15,
            "wetted area off by {err} dp along the perimeter"
        );
    }

    #[test]
    fn wetting_fill_time_and_dry_spots() {
        let (dp, nx, ny) = (1e-3, 24, 16);
        let (a, b) = (nx as f64 * dp, ny as f64 * dp);
        // the cavity is the block; left half label 0, right half label 1
        let mk = |labels: bool| {
            let s = 0.25 * dp;
            let dims = [(a / s).round() as usize + 1, (b / s).round() as usize + 1];
            let n = dims[0] * dims[1];
            FillTracker::new(
                Vector2::zeros(),
                s,
                dims,
                vec![true; n],
                (0..n)
                    .map(|k| usize::from(labels && (k % dims[0]) as f64 * s > 0.5 * a))
                    .collect(),
                dp,
            )
            .unwrap()
        };
        let mut t = mk(true);
        // a single missing particle is no dry spot (the resin around it fills more than half
        // of every support); a 4 x 4 hole in the right half is one
        let hole = |i: usize, j: usize| (16..20).contains(&i) && (6..10).contains(&j);
        let p = block(nx, ny, dp, 1000.0, 0.0, |i, j| {
            (i, j) == (5, 5) || hole(i, j)
        });
        t.update(1.5, &p);
        assert!(t.fill_time().is_nan());
        let spots = t.dry_spots();
        assert_eq!(spots.len(), 1, "{spots:?}");
        let want = 16.0 * dp * dp;
        println!(
            "4 x 4 hole: dry spot {:.3e} m^2 vs {want:.3e} m^2",
            spots[0].area
        );
        assert!(
            spots[0].area > 0.6 * want && spots[0].area < want,
            "{spots:?}"
        );
        assert!((spots[0].centroid - Vector2::new(18.0 * dp, 8.0 * dp)).norm() < 0.1 * dp);
        assert_eq!(t.filled_fraction(0), 1.0);
        assert!(t.filled_fraction(1) < 1.0 && t.filled_fraction(1) > 0.9);
        assert!(t.filled_fraction(2).is_nan());
        // the hole fills: the map is complete, earlier times kept
        let full = block(nx, ny, dp, 1000.0, 0.0, |_, _| false);
        t.update(2.5, &full);
        assert_eq!(t.fill_time(), 2.5);
        assert!(t.dry_spots().is_empty());
        assert_eq!(t.fill_times()[0], 1.5);
        // the neighbour-grid gather agrees with the direct sum
        let x = Vector2::new(17.3 * dp, 7.9 * dp);
        let direct = t.saturation_at(&x, &p);
        assert!(direct > 0.0 && direct < 0.5, "{direct}");
        assert!(FillTracker::<2>::new(
            Vector2::zeros(),
            1.0,
            [2, 2],
            vec![true; 4],
            vec![0; 4],
            0.0
        )
        .is_err());
        assert!(mk(false).with_threshold(1.0).is_err());
    }

    /// A block of resin moving at speed `u` along x into an empty channel: evaluated only once
    /// the fluid may have travelled a tenth of the node spacing (`update_when_moved`), every
    /// node gets a fill time no earlier than with an evaluation at every step, and later by at
    /// most that travel over `u` plus one step; most steps skip the evaluation. The tracker's
    /// checkpoint values restore the schedule, so that a restarted tracker evaluates at the
    /// same steps and ends with bitwise the same fill times.
    #[test]
    fn scheduled_evaluation_lags_the_front_by_a_tenth_of_a_node_spacing_at_most() {
        let (dp, u, dt) = (1e-3, 0.05, 1e-4);
        let base = block(8, 6, dp, 1000.0, 0.1, |_, _| false);
        let mut every = tracker([0.0, 0.0], [30.0 * dp, 6.0 * dp], dp, |_| true);
        let mut scheduled = every.clone();
        let mut restarted: Option<FillTracker<2>> = None;
        let steps = 2000;
        let mut evaluations = 0;
        let mut p = base.clone();
        for k in 1..=steps {
            let t = k as f64 * dt;
            for b in 0..p.len() {
                p.position[b][0] = base.position[b][0] + u * t;
                p.velocity[b] = Vector2::new(u, 0.0);
            }
            every.update(t, &p);
            if scheduled.update_when_moved(t, &p) {
                evaluations += 1;
            }
            if let Some(r) = &mut restarted {
                r.update_when_moved(t, &p);
            }
            if k == steps / 3 {
                // a restart from the checkpoint values of this step
                let mut r = tracker([0.0, 0.0], [30.0 * dp, 6.0 * dp], dp, |_| true);
                r.restore_checkpoint_values(&scheduled.checkpoint_values())
                    .unwrap();
                restarted = Some(r);
            }
        }
        let bound = EVALUATION_TRAVEL * every.spacing.min(dp) / u + dt;
        let (mut wet, mut worst) = (0, 0.0f64);
        for (a, b) in every.fill_times().iter().zip(scheduled.fill_times()) {
            assert_eq!(a.is_nan(), b.is_nan());
            if a.is_nan() {
                continue;
            }
            wet += 1;
            assert!(b >= a, "scheduled {b} s before every-step {a} s");
            worst = worst.max(b - a);
        }
        println!(
            "scheduled fill map: {evaluations} evaluations in {steps} steps, {wet} wet nodes, largest delay {worst:.3e} s (bound {bound:.3e} s)"
        );
        assert!(wet > 1000, "{wet}");
        assert!(worst <= bound * (1.0 + 1e-9), "{worst} > {bound}");
        assert!(evaluations < steps / 4, "{evaluations}");
        let r = restarted.unwrap();
        assert!(r
            .fill_times()
            .iter()
            .zip(scheduled.fill_times())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(r.total_filled_fraction(), scheduled.total_filled_fraction());
        // restart values: the fill times alone (earlier files) or with a sound schedule
        let mut v = scheduled.checkpoint_values();
        let n = v.len() - 2;
        let mut fresh = tracker([0.0, 0.0], [30.0 * dp, 6.0 * dp], dp, |_| true);
        fresh.restore_checkpoint_values(&v[..n]).unwrap();
        assert!(fresh
            .fill_times()
            .iter()
            .zip(scheduled.fill_times())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        v[n] = -1.0;
        let e = fresh.restore_checkpoint_values(&v).unwrap_err().to_string();
        assert!(e.contains("expected a finite travel >= 0 m"), "{e}");
        let e = fresh
            .restore_checkpoint_values(&v[..n + 1])
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 schedule values"), "{e}");
    }
}
