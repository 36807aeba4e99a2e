//! Cell-linked-list neighbour search (counting sort), with periodic wrap and separate fluid and
//! wall blocks.
//!
//! Particles are sorted by `(group, cell)` with a stable counting sort; `cell_start` gives the
//! begin offset of each cell of each group in `sorted`. Cells are numbered with axis 0 fastest, so
//! the three cells `c-1, c, c+1` of a row along axis 0 are one contiguous range of `sorted`:
//! a neighbour walk visits `3^(D-1)` contiguous ranges per group.

use crate::particles::ParticleKind;
use crate::SphError;
use nalgebra::SVector;

/// Which particle blocks a neighbour walk visits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Groups {
    /// Fluid particles only.
    Fluid,
    /// Wall particles only.
    Wall,
    /// Fluid, then wall particles.
    All,
}

/// Cell-linked list over particle positions, cell size >= the largest kernel support.
#[derive(Debug, Clone, Default)]
pub struct NeighbourGrid<const D: usize> {
    origin: Vec<f64>,
    inv_cell: Vec<f64>,
    dims: Vec<usize>,
    strides: Vec<usize>,
    period: Vec<f64>,
    any_periodic: bool,
    ncells: usize,
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    cell_of: Vec<u32>,
    counts: Vec<u32>,
    /// `(x - origin, h)` of the particles in sorted order, single precision, one array per
    /// component: the cheap (vectorised) candidate test of the neighbour walk.
    soa: [Vec<f32>; 4],
    period32: [f32; 3],
    /// Largest smoothing length of the particles (m).
    h_max: f64,
    /// Cells per kernel support along each axis (1 or 2): the walk covers +-reach_cells cells.
    reach_cells: usize,
}

/// How a [`NeighbourGrid`] lays out its cells.
#[derive(Debug, Clone, Copy)]
pub struct GridLayout<'a, const D: usize> {
    /// Largest kernel support `2 h_max` (m).
    pub support: f64,
    /// Cells per support along each axis (1 or 2).
    pub cells_per_support: usize,
    /// Periodic axes `Some((lo, hi))` (m).
    pub periodic: &'a [Option<(f64, f64)>; D],
    /// Optional domain box `(min, max)` (m) clipping the grid on non-periodic axes.
    pub bounds: Option<&'a (SVector<f64, D>, SVector<f64, D>)>,
}

/// Largest number of cells per support the grid supports.
pub const MAX_REACH: usize = 2;

impl<const D: usize> NeighbourGrid<D> {
    /// An empty grid (call [`NeighbourGrid::build`]).
    pub fn new() -> Self {
        Self {
            origin: vec![0.0; D],
            inv_cell: vec![1.0; D],
            dims: vec![1; D],
            strides: vec![1; D],
            period: vec![0.0; D],
            reach_cells: 1,
            ..Default::default()
        }
    }

    /// Sorts `positions` into cells of size >= `support / cells_per_support` (m, see
    /// [`GridLayout`]); a neighbour
    /// walk then covers `cells_per_support` cells on each side (1 or 2; 2 halves the candidates
    /// tested in 3D).
    ///
    /// `periodic[k] = Some((lo, hi))` makes axis `k` periodic with period `hi - lo`, which must be
    /// at least `2 support` (so that a pair interacts through one image only); positions on that
    /// axis are expected in `[lo, hi)` (others are clamped to the edge cells, still correct but
    /// slower). On other axes the grid spans the particles' bounding box, clipped to `bounds`
    /// (expanded by one support) when given; particles outside fall into the edge cells.
    pub fn build(
        &mut self,
        positions: &[SVector<f64, D>],
        smoothing_lengths: &[f64],
        kinds: &[ParticleKind],
        layout: &GridLayout<'_, D>,
    ) -> Result<(), SphError> {
        let GridLayout {
            support,
            cells_per_support,
            periodic,
            bounds,
        } = *layout;
        if !(1..=MAX_REACH).contains(&cells_per_support) {
            return Err(SphError::InvalidConfig(format!(
                "cells per support must be 1..={MAX_REACH}, found {cells_per_support}"
            )));
        }
        self.reach_cells = cells_per_support;
        if !(support.is_finite() && support > 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "kernel support must be positive and finite, found {support} m"
            )));
        }
        if kinds.len() != positions.len() || smoothing_lengths.len() != positions.len() {
            return Err(SphError::InvalidParticles(format!(
                "{} kinds and {} smoothing lengths for {} positions",
                kinds.len(),
                smoothing_lengths.len(),
                positions.len()
            )));
        }
        if D > 3 {
            return Err(SphError::InvalidConfig(format!(
                "dimension must be at most 3, found {D}"
            )));
        }
        let n = positions.len();
        self.origin.resize(D, 0.0);
        self.inv_cell.resize(D, 1.0);
        self.dims.resize(D, 1);
        self.strides.resize(D, 1);
        self.period.resize(D, 0.0);
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for x in positions {
            for k in 0..D {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        if n == 0 {
            lo = [0.0; D];
            hi = [0.0; D];
        }
        if let Some((blo, bhi)) = bounds {
            for k in 0..D {
                lo[k] = lo[k].max(blo[k] - support);
                hi[k] = hi[k].min(bhi[k] + support);
                if hi[k] < lo[k] {
                    hi[k] = lo[k];
                }
            }
        }
        let mut cell = support / cells_per_support as f64;
        self.any_periodic = false;
        loop {
            let mut total: usize = 1;
            for k in 0..D {
                if let Some((plo, phi)) = periodic[k] {
                    let len = phi - plo;
                    if !(len.is_finite() && len >= 2.0 * support) {
                        return Err(SphError::InvalidConfig(format!(
                            "periodic axis {k} has length {len} m, needs at least twice the kernel support ({} m)",
                            2.0 * support
                        )));
                    }
                    let m = ((len / cell).floor() as usize).max(1);
                    self.origin[k] = plo;
                    self.dims[k] = m;
                    self.inv_cell[k] = m as f64 / len;
                    self.period[k] = len;
                    self.any_periodic = true;
                } else {
                    let span = hi[k] - lo[k];
                    if !span.is_finite() {
                        return Err(SphError::InvalidParticles(format!(
                            "non-finite particle coordinate on axis {k}"
                        )));
                    }
                    self.origin[k] = lo[k];
                    self.dims[k] = (span / cell).floor() as usize + 1;
                    self.inv_cell[k] = 1.0 / cell;
                    self.period[k] = 0.0;
                }
                total = total.saturating_mul(self.dims[k]);
            }
            if total <= 4 * n + 64 {
                self.ncells = total;
                break;
            }
            cell *= 1.5; // sparse scene: coarser cells (still correct, cells >= support)
        }
        let mut s = 1;
        for k in 0..D {
            self.strides[k] = s;
            s *= self.dims[k];
        }
        // Cell of each particle (group offset included).
        self.cell_of.resize(n, 0);
        let ncells = self.ncells;
        for (i, x) in positions.iter().enumerate() {
            let c = self.cell_index(x);
            let g = if kinds[i] == ParticleKind::Fluid {
                0
            } else {
                ncells
            };
            self.cell_of[i] = (c + g) as u32;
        }
        // Stable counting sort by key.
        self.counts.clear();
        self.counts.resize(2 * ncells + 1, 0);
        for &c in &self.cell_of {
            self.counts[c as usize + 1] += 1;
        }
        for i in 1..self.counts.len() {
            self.counts[i] += self.counts[i - 1];
        }
        self.cell_start.clear();
        self.cell_start.extend_from_slice(&self.counts);
        self.sorted.resize(n, 0);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.counts[c as usize];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
        for v in &mut self.soa {
            v.resize(n, 0.0);
        }
        for (k, &i) in self.sorted.iter().enumerate() {
            let x = &positions[i as usize];
            let mut q = [0.0f32; 4];
            for d in 0..D {
                q[d] = (x[d] - self.origin[d]) as f32;
            }
            q[3] = smoothing_lengths[i as usize] as f32;
            for (v, qd) in self.soa.iter_mut().zip(q) {
                v[k] = qd;
            }
        }
        for d in 0..D {
            self.period32[d] = self.period[d] as f32;
        }
        self.h_max = smoothing_lengths.iter().fold(0.0, |m, &h| m.max(h));
        Ok(())
    }

    #[inline(always)]
    fn coord(&self, x: f64, k: usize) -> usize {
        let c = ((x - self.origin[k]) * self.inv_cell[k]).floor();
        if c <= 0.0 {
            0
        } else {
            (c as usize).min(self.dims[k] - 1)
        }
    }

    #[inline(always)]
    fn cell_index(&self, x: &SVector<f64, D>) -> usize {
        let mut c = 0;
        for k in 0..D {
            c += self.coord(x[k], k) * self.strides[k];
        }
        c
    }

    /// Particle indices sorted by (group, cell): fluid first, then walls.
    pub fn sorted(&self) -> &[u32] {
        &self.sorted
    }

    /// Number of cells (per group).
    pub fn cell_count(&self) -> usize {
        self.ncells
    }

    /// `r_a - r_b` with the minimum-image convention on periodic axes (m).
    #[inline(always)]
    pub fn separation(&self, xa: &SVector<f64, D>, xb: &SVector<f64, D>) -> SVector<f64, D> {
        let mut d = xa - xb;
        if self.any_periodic {
            for k in 0..D {
                let l = self.period[k];
                if l > 0.0 {
                    if d[k] > 0.5 * l {
                        d[k] -= l;
                    } else if d[k] < -0.5 * l {
                        d[k] += l;
                    }
                }
            }
        }
        d
    }

    /// Calls `f(b)` for every particle `b` of the chosen groups with `|r_ab| < h_a + h_b`
    /// (the support `2 h_ab` of the mean smoothing length), tested in single precision with a
    /// relative margin of 1e-4: the caller re-tests exactly. Each particle is visited at most
    /// once. `h` is the smoothing length h_a of the particle at `x`.
    ///
    /// Cells whose box lies farther than `h_a + h_max` from `x` are skipped; the cells of a row
    /// along axis 0 are one contiguous range of the sorted particles (two across a periodic seam).
    #[inline(always)]
    pub fn for_each_neighbour<F: FnMut(usize)>(
        &self,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        mut f: F,
    ) {
        let mut xa = [0.0f32; 3];
        for d in 0..D {
            xa[d] = (x[d] - self.origin[d]) as f32;
        }
        let ha = h as f32;
        let periodic = self.any_periodic;
        let per = self.period32;
        let reach = (h + self.h_max) * (1.0 + 1e-4);
        let reach2 = reach * reach;
        let r = self.reach_cells as isize;
        let mut coords = [0usize; D];
        // Lower bounds of the squared distance from x to the cell at offset o, o = -r..=r.
        let mut offset_d2 = [[0.0f64; 2 * MAX_REACH + 1]; D];
        for k in 0..D {
            let c = self.coord(x[k], k);
            coords[k] = c;
            let cs = 1.0 / self.inv_cell[k];
            let xr = x[k] - self.origin[k];
            let gl = (xr - c as f64 * cs).max(0.0);
            let gh = ((c + 1) as f64 * cs - xr).max(0.0);
            for o in -r..=r {
                let d = match o.cmp(&0) {
                    std::cmp::Ordering::Less => gl + (-o - 1) as f64 * cs,
                    std::cmp::Ordering::Equal => 0.0,
                    std::cmp::Ordering::Greater => gh + (o - 1) as f64 * cs,
                };
                offset_d2[k][(o + r) as usize] = d * d;
            }
        }
        // Cells along axes 1.. with their distance bounds (all cells of short periodic axes).
        let mut lists = [[0usize; 2 * MAX_REACH + 1]; D];
        let mut dist2 = [[0.0f64; 2 * MAX_REACH + 1]; D];
        let mut counts = [0usize; D];
        for k in 1..D {
            let n = self.dims[k] as isize;
            let c = coords[k] as isize;
            let mut m = 0;
            if self.period[k] > 0.0 && n < 2 * r + 1 {
                for j in 0..n as usize {
                    lists[k][m] = j;
                    dist2[k][m] = 0.0;
                    m += 1;
                }
            } else {
                for o in -r..=r {
                    let d2 = offset_d2[k][(o + r) as usize];
                    if d2 >= reach2 {
                        continue;
                    }
                    let mut j = c + o;
                    if self.period[k] > 0.0 {
                        j = j.rem_euclid(n);
                    } else if j < 0 || j >= n {
                        continue;
                    }
                    lists[k][m] = j as usize;
                    dist2[k][m] = d2;
                    m += 1;
                }
            }
            counts[k] = m;
        }
        let n0 = self.dims[0] as isize;
        let c0 = coords[0] as isize;
        let periodic0 = self.period[0] > 0.0;
        let (g0, g1) = match groups {
            Groups::Fluid => (0, 1),
            Groups::Wall => (1, 2),
            Groups::All => (0, 2),
        };
        let mut idx = [0usize; D];
        loop {
            let mut base = 0;
            let mut d2 = 0.0;
            for k in 1..D {
                base += lists[k][idx[k]] * self.strides[k];
                d2 += dist2[k][idx[k]];
            }
            // The contiguous cell range of this row along axis 0.
            let rest = reach2 - d2;
            let mut lo = 0;
            while lo > -r && offset_d2[0][(lo - 1 + r) as usize] < rest {
                lo -= 1;
            }
            let mut hi = 0;
            while hi < r && offset_d2[0][(hi + 1 + r) as usize] < rest {
                hi += 1;
            }
            let mut ranges = [(0usize, 0usize); 2];
            let mut nr = 1;
            if periodic0 && n0 < 2 * r + 1 {
                ranges[0] = (0, n0 as usize - 1);
            } else if periodic0 {
                let (a, b) = (c0 + lo, c0 + hi);
                if a < 0 {
                    ranges[0] = (0, b as usize);
                    ranges[1] = ((a + n0) as usize, n0 as usize - 1);
                    nr = 2;
                } else if b >= n0 {
                    ranges[0] = (a as usize, n0 as usize - 1);
                    ranges[1] = (0, (b - n0) as usize);
                    nr = 2;
                } else {
                    ranges[0] = (a as usize, b as usize);
                }
            } else {
                ranges[0] = ((c0 + lo).max(0) as usize, (c0 + hi).min(n0 - 1) as usize);
            }
            for g in g0..g1 {
                let off = g * self.ncells + base;
                for &(lo, hi) in &ranges[..nr] {
                    let s = self.cell_start[off + lo] as usize;
                    let e = self.cell_start[off + hi + 1] as usize;
                    if periodic {
                        for k in s..e {
                            let mut r2 = 0.0f32;
                            for (d, &xd) in xa.iter().enumerate().take(D) {
                                let mut dd = xd - self.soa[d][k];
                                if per[d] > 0.0 {
                                    if dd > 0.5 * per[d] {
                                        dd -= per[d];
                                    } else if dd < -0.5 * per[d] {
                                        dd += per[d];
                                    }
                                }
                                r2 += dd * dd;
                            }
                            let sh = ha + self.soa[3][k];
                            if r2 < sh * sh * 1.0002 {
                                f(self.sorted[k] as usize);
                            }
                        }
                    } else {
                        // Vectorisable: squared distances of a chunk, then the accepted ones.
                        const CHUNK: usize = 16;
                        let mut k = s;
                        while k < e {
                            let m = (e - k).min(CHUNK);
                            let mut r2 = [0.0f32; CHUNK];
                            let mut lim = [0.0f32; CHUNK];
                            let hs = &self.soa[3][k..k + m];
                            for j in 0..m {
                                let sh = ha + hs[j];
                                lim[j] = sh * sh * 1.0002;
                            }
                            for (d, &xd) in xa.iter().enumerate().take(D) {
                                let xs = &self.soa[d][k..k + m];
                                for j in 0..m {
                                    let dd = xd - xs[j];
                                    r2[j] += dd * dd;
                                }
                            }
                            for j in 0..m {
                                if r2[j] < lim[j] {
                                    f(self.sorted[k + j] as usize);
                                }
                            }
                            k += m;
                        }
                    }
                }
            }
            let mut k = 1;
            loop {
                if k >= D {
                    return;
                }
                idx[k] += 1;
                if idx[k] < counts[k] {
                    break;
                }
                idx[k] = 0;
                k += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    /// Deterministic pseudo-random numbers in [0, 1).
    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn check<const D: usize>(
        pos: &[SVector<f64, D>],
        kinds: &[ParticleKind],
        support: f64,
        periodic: [Option<(f64, f64)>; D],
    ) {
        let mut grid = NeighbourGrid::<D>::new();
        // Variable smoothing lengths in [0.3, 0.5] support; pairs interact within h_a + h_b.
        let mut seed = 3;
        let h: Vec<f64> = (0..pos.len())
            .map(|_| support * (0.3 + 0.2 * lcg(&mut seed)))
            .collect();
        for cps in [1, 2] {
            let layout = GridLayout {
                support,
                cells_per_support: cps,
                periodic: &periodic,
                bounds: None,
            };
            grid.build(pos, &h, kinds, &layout).unwrap();
            for a in 0..pos.len() {
                for groups in [Groups::All, Groups::Fluid, Groups::Wall] {
                    let mut found = Vec::new();
                    grid.for_each_neighbour(&pos[a], h[a], groups, |b| {
                        if grid.separation(&pos[a], &pos[b]).norm() < h[a] + h[b] {
                            found.push(b);
                        }
                    });
                    let n_found = found.len();
                    found.sort();
                    found.dedup();
                    assert_eq!(found.len(), n_found, "a particle was visited twice");
                    let mut brute = Vec::new();
                    for b in 0..pos.len() {
                        let want = match groups {
                            Groups::All => true,
                            Groups::Fluid => kinds[b] == ParticleKind::Fluid,
                            Groups::Wall => kinds[b] == ParticleKind::Wall,
                        };
                        let mut d = pos[a] - pos[b];
                        for k in 0..D {
                            if let Some((lo, hi)) = periodic[k] {
                                let l = hi - lo;
                                d[k] -= l * (d[k] / l).round();
                            }
                        }
                        if want && d.norm() < h[a] + h[b] {
                            brute.push(b);
                        }
                    }
                    assert_eq!(found, brute, "particle {a}, {cps} cells per support");
                }
            }
        }
    }

    #[test]
    fn grid_finds_the_brute_force_neighbours_2d_periodic() {
        let mut seed = 7;
        let n = 600;
        let pos: Vec<_> = (0..n)
            .map(|_| Vector2::new(lcg(&mut seed) * 1.0, lcg(&mut seed) * 0.6 - 0.1))
            .collect();
        let kinds: Vec<_> = (0..n)
            .map(|i| {
                if i % 3 == 0 {
                    ParticleKind::Wall
                } else {
                    ParticleKind::Fluid
                }
            })
            .collect();
        check::<2>(&pos, &kinds, 0.09, [Some((0.0, 1.0)), None]);
        check::<2>(&pos, &kinds, 0.09, [None, None]);
        // Short periodic axis (fewer than 3 cells): no double visits.
        check::<2>(&pos, &kinds, 0.4, [Some((0.0, 1.0)), None]);
        // Periodic along the second axis.
        let pos2: Vec<_> = pos.iter().map(|p| Vector2::new(p[0], p[1] + 0.1)).collect();
        check::<2>(&pos2, &kinds, 0.07, [None, Some((0.0, 0.6))]);
    }

    #[test]
    fn grid_finds_the_brute_force_neighbours_3d() {
        let mut seed = 11;
        let n = 800;
        let pos: Vec<_> = (0..n)
            .map(|_| Vector3::new(lcg(&mut seed), lcg(&mut seed) * 0.5, lcg(&mut seed) * 0.8))
            .collect();
        let kinds: Vec<_> = (0..n)
            .map(|i| {
                if i % 4 == 0 {
                    ParticleKind::Wall
                } else {
                    ParticleKind::Fluid
                }
            })
            .collect();
        check::<3>(
            &pos,
            &kinds,
            0.12,
            [Some((0.0, 1.0)), None, Some((0.0, 0.8))],
        );
        check::<3>(&pos, &kinds, 0.12, [None, None, None]);
    }

    #[test]
    fn rejects_too_short_periodic_axis() {
        let pos = vec![Vector2::new(0.1, 0.1)];
        let mut grid = NeighbourGrid::<2>::new();
        let r = grid.build(
            &pos,
            &[0.3],
            &[ParticleKind::Fluid],
            &GridLayout {
                support: 0.6,
                cells_per_support: 1,
                periodic: &[Some((0.0, 1.0)), None],
                bounds: None,
            },
        );
        assert!(r.is_err());
    }
}
