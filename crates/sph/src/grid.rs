//! Cell-linked-list neighbour search (counting sort), with periodic wrap and separate fluid and
//! wall blocks.
//!
//! Particles are sorted by `(group, cell)` with a stable counting sort; `cell_start` gives the
//! begin offset of each cell of each group in `sorted`. Cells are numbered with axis 0 fastest, so
//! the three cells `c-1, c, c+1` of a row along axis 0 are one contiguous range of `sorted`:
//! a neighbour walk visits `3^(D-1)` contiguous ranges per group.

use crate::config::Execution;
use crate::particles::ParticleKind;
use crate::SphError;
use nalgebra::SVector;
use rayon::prelude::*;

/// Fewest particles for which [`NeighbourGrid::build_with`] runs in parallel.
const PARALLEL_MIN: usize = 4096;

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
    /// Positions of the particles in sorted order, one array per axis (m), padded with
    /// `LANES` zeros: the vectorised pair loops read them in chunks.
    pos: [Vec<f64>; 3],
    /// Smoothing lengths in sorted order (m), padded like `pos`.
    h_sorted: Vec<f64>,
    /// Per cell: whether a fluid particle lies in a cell a walk from it visits.
    fluid_near: Vec<bool>,
    /// Second buffer of the dilation that fills `fluid_near` (kept to reuse its memory).
    fluid_near_tmp: Vec<bool>,
    /// Largest smoothing length of the particles (m).
    h_max: f64,
    /// Cells per kernel support along each axis (1 or 2): the walk covers +-reach_cells cells.
    reach_cells: usize,
    /// The axis of the largest cell stride (see [`NeighbourGrid::fluid_slabs`]).
    slow_axis: usize,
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

/// Cells along axis 0 are this many times finer than along the other axes: the row ranges
/// of a walk then follow the support sphere more closely (fewer candidates).
const SUB0: usize = 1;

/// Length of the per-axis offset tables of a walk.
const MAX_OFF: usize = 2 * MAX_REACH * SUB0 + 1;

/// Width of the chunks of the vectorised pair loops (the sorted arrays are padded by it).
pub const LANES: usize = 16;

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
        self.build_with(
            positions,
            smoothing_lengths,
            kinds,
            layout,
            Execution::Sequential,
        )
    }

    /// [`NeighbourGrid::build`] under the execution policy `exec`: in parallel, the bounding
    /// box, the counting sort (per-chunk histograms, a blocked prefix sum, a scatter of each
    /// chunk into its own slots), the sorted copies and the fluid neighbourhood run on the
    /// rayon pool. The sort is stable, so the result is the same under either policy.
    #[allow(clippy::needless_range_loop)] // per-axis / per-lane index loops
    pub fn build_with(
        &mut self,
        positions: &[SVector<f64, D>],
        smoothing_lengths: &[f64],
        kinds: &[ParticleKind],
        layout: &GridLayout<'_, D>,
        exec: Execution,
    ) -> Result<(), SphError> {
        let parallel = exec == Execution::Parallel && positions.len() >= PARALLEL_MIN;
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
        // bounding box (min / max: exact in any order)
        let bbox = |(mut lo, mut hi): ([f64; D], [f64; D]), x: &SVector<f64, D>| {
            for k in 0..D {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
            (lo, hi)
        };
        let empty = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        let (mut lo, mut hi) = if parallel {
            positions.par_iter().fold(|| empty, bbox).reduce(
                || empty,
                |(mut l0, mut h0), (l1, h1)| {
                    for k in 0..D {
                        l0[k] = l0[k].min(l1[k]);
                        h0[k] = h0[k].max(h1[k]);
                    }
                    (l0, h0)
                },
            )
        } else {
            positions.iter().fold(empty, bbox)
        };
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
            let cell_k = |k: usize| if k == 0 { cell / SUB0 as f64 } else { cell };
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
                    let m = ((len / cell_k(k)).floor() as usize).max(1);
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
                    self.dims[k] = (span / cell_k(k)).floor() as usize + 1;
                    self.inv_cell[k] = 1.0 / cell_k(k);
                    self.period[k] = 0.0;
                }
                total = total.saturating_mul(self.dims[k]);
            }
            if total <= SUB0 * (4 * n + 64) {
                self.ncells = total;
                break;
            }
            cell *= 1.5; // sparse scene: coarser cells (still correct, cells >= support)
        }
        // Axis 0 fastest (contiguous rows); the slowest axis is the non-periodic axis with the
        // most cells among the others (the slabs of the symmetric pair sums run along it: the
        // more layers, the more slabs to share out).
        let mut order = [0usize; D];
        for (k, o) in order.iter_mut().enumerate() {
            *o = k;
        }
        order[1..].sort_by_key(|&k| (self.period[k] == 0.0, self.dims[k], k));
        let mut s = 1;
        for &k in &order {
            self.strides[k] = s;
            s *= self.dims[k];
        }
        self.slow_axis = order[D - 1];
        // Stable counting sort by (group, cell); the key is evaluated twice rather than stored.
        self.counting_sort(positions, kinds, parallel);
        for d in 0..3 {
            if d >= D {
                self.pos[d].clear();
            } else {
                // every entry below n is written: only the padding is zeroed
                self.pos[d].resize(n + LANES, 0.0);
                self.pos[d][n..].fill(0.0);
                let sorted = &self.sorted;
                let out = &mut self.pos[d][..n];
                if parallel {
                    out.par_iter_mut()
                        .zip(sorted.par_iter())
                        .for_each(|(o, &i)| *o = positions[i as usize][d]);
                } else {
                    for (o, &i) in out.iter_mut().zip(sorted) {
                        *o = positions[i as usize][d];
                    }
                }
            }
        }
        self.h_sorted.resize(n + LANES, 0.0);
        self.h_sorted[n..].fill(0.0);
        {
            let sorted = &self.sorted;
            let out = &mut self.h_sorted[..n];
            if parallel {
                out.par_iter_mut()
                    .zip(sorted.par_iter())
                    .for_each(|(o, &i)| *o = smoothing_lengths[i as usize]);
            } else {
                for (o, &i) in out.iter_mut().zip(sorted) {
                    *o = smoothing_lengths[i as usize];
                }
            }
        }
        self.mark_fluid_neighbourhood(parallel);
        self.h_max = if parallel {
            smoothing_lengths
                .par_iter()
                .copied()
                .reduce(|| 0.0, f64::max)
        } else {
            smoothing_lengths.iter().fold(0.0, |m, &h| m.max(h))
        };
        Ok(())
    }

    /// Fills `sorted` and `cell_start`: particle indices sorted by `(group, cell)` (fluid group
    /// first), stable (by index within a key). Sequentially the key is evaluated twice rather
    /// than stored. In parallel the keys are evaluated once, in parallel, into `sorted`; the
    /// count and the stable scatter then run on them (cheap passes: no extra memory, the
    /// scatter writes the indices into the `h_sorted` buffer, exact as f64, which the caller
    /// overwrites next), and the indices are copied back into `sorted` in parallel.
    fn counting_sort(
        &mut self,
        positions: &[SVector<f64, D>],
        kinds: &[ParticleKind],
        parallel: bool,
    ) {
        let n = positions.len();
        let ncells = self.ncells;
        let nkeys = 2 * ncells;
        let mut sorted = std::mem::take(&mut self.sorted);
        sorted.resize(n, 0);
        let mut cell_start = std::mem::take(&mut self.cell_start);
        cell_start.clear();
        cell_start.resize(nkeys + 1, 0);
        let key = |i: usize| {
            let group = if kinds[i] == ParticleKind::Fluid {
                0
            } else {
                ncells
            };
            self.cell_index(&positions[i]) + group
        };
        if !parallel {
            for i in 0..n {
                cell_start[key(i) + 1] += 1;
            }
        } else {
            sorted
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, k)| *k = key(i) as u32);
            for &k in &sorted {
                cell_start[k as usize + 1] += 1;
            }
        }
        for i in 1..cell_start.len() {
            cell_start[i] += cell_start[i - 1];
        }
        // Scatter with cell_start[key] as the running slot: afterwards cell_start[key] is the
        // start of key + 1, shifted back by one place.
        if !parallel {
            for i in 0..n {
                let k = key(i);
                let slot = cell_start[k];
                sorted[slot as usize] = i as u32;
                cell_start[k] = slot + 1;
            }
        } else {
            let slots = &mut self.h_sorted;
            slots.resize(n + LANES, 0.0);
            for (i, &k) in sorted.iter().enumerate() {
                let slot = cell_start[k as usize];
                slots[slot as usize] = i as f64;
                cell_start[k as usize] = slot + 1;
            }
            sorted
                .par_iter_mut()
                .zip(slots.par_iter())
                .for_each(|(o, &i)| *o = i as u32);
        }
        cell_start.rotate_right(1);
        cell_start[0] = 0;
        self.cell_start = cell_start;
        self.sorted = sorted;
    }

    /// Fills `fluid_near`: every cell within the walk reach (per axis) of a cell holding fluid.
    /// The box `-reach..=reach` is a product of intervals, so the marking is three 1D
    /// dilations (one per axis, wrapped on periodic axes), each a gather over the cells.
    fn mark_fluid_neighbourhood(&mut self, parallel: bool) {
        let ncells = self.ncells;
        let mut cur = std::mem::take(&mut self.fluid_near);
        cur.clear();
        cur.extend((0..ncells).map(|c| self.cell_start[c + 1] != self.cell_start[c]));
        let mut next = std::mem::take(&mut self.fluid_near_tmp);
        next.clear();
        next.resize(ncells, false);
        let r = self.reach_cells as isize;
        for k in 0..D {
            let reach = if k == 0 { r * SUB0 as isize } else { r };
            let (n, stride, periodic) =
                (self.dims[k] as isize, self.strides[k], self.period[k] > 0.0);
            // the cells are blocks of `n` rows of `stride` cells along axis k (c = b n stride
            // + j stride + i): a row of the output is the OR of the rows j - reach ..= j +
            // reach of its block, without a division per cell. A task takes one row, or a
            // whole block along the axis of stride 1.
            let nu = n as usize;
            let rows = if stride == 1 { nu } else { 1 };
            let src = &cur;
            let dilate = |q: usize, out: &mut [bool]| {
                let first = q * rows;
                let (b, j0) = (first / nu, first % nu);
                let block = &src[b * nu * stride..(b + 1) * nu * stride];
                for (jr, o) in out.chunks_mut(stride).enumerate() {
                    let j = (j0 + jr) as isize;
                    o.fill(false);
                    for d in -reach..=reach {
                        let mut jj = j + d;
                        if periodic {
                            jj = jj.rem_euclid(n);
                        } else if jj < 0 || jj >= n {
                            continue;
                        }
                        let row = &block[jj as usize * stride..(jj as usize + 1) * stride];
                        for (x, &y) in o.iter_mut().zip(row) {
                            *x |= y;
                        }
                    }
                }
            };
            if parallel {
                next.par_chunks_mut(rows * stride)
                    .enumerate()
                    .for_each(|(q, out)| dilate(q, out));
            } else {
                next.chunks_mut(rows * stride)
                    .enumerate()
                    .for_each(|(q, out)| dilate(q, out));
            }
            std::mem::swap(&mut cur, &mut next);
        }
        self.fluid_near = cur;
        self.fluid_near_tmp = next;
    }

    /// False when no fluid particle can be a neighbour of a particle at `x` (m): the walk from
    /// `x` visits no fluid. (True is only a hint.)
    #[inline]
    pub fn near_fluid(&self, x: &SVector<f64, D>) -> bool {
        self.fluid_near
            .get(self.cell_index(x))
            .copied()
            .unwrap_or(true)
    }

    #[inline(always)]
    fn coord(&self, x: f64, k: usize) -> usize {
        // floor without the libm call: for c > 0 the truncating cast is the floor (NaN casts
        // to 0, +inf saturates), and c <= 0 is cell 0 either way
        let c = (x - self.origin[k]) * self.inv_cell[k];
        if c <= 0.0 {
            0
        } else {
            (c as usize).min(self.dims[k] - 1)
        }
    }

    /// The cell number of `x` (for the walk statistics of the tests).
    #[cfg(test)]
    pub(crate) fn cell_of(&self, x: &SVector<f64, D>) -> usize {
        self.cell_index(x)
    }

    #[inline(always)]
    fn cell_index(&self, x: &SVector<f64, D>) -> usize {
        let mut c = 0;
        for k in 0..D {
            c += self.coord(x[k], k) * self.strides[k];
        }
        c
    }

    /// Slabs of the fluid block for the symmetric (half-shell) pair sums: `bounds` receives
    /// the sorted-index bounds `b_0 = 0 <= b_1 <= ... <= b_S = wall_block_start()` of S slabs,
    /// slab `s` holding the fluid particles of the cell layers `s t..(s + 1) t` along the
    /// slowest axis of the cell numbering (axis 0 when D = 1, else the non-periodic axis
    /// with the most cells among axes 1..D), `t` the walk reach in cells along that axis. A
    /// particle's neighbours after it in the sorted order (the half shell) then lie in its
    /// own slab or the next one. Returns false (and leaves `bounds` empty) when that axis is
    /// periodic: a half shell may then wrap into the first slab.
    pub fn fluid_slabs(&self, bounds: &mut Vec<usize>) -> bool {
        bounds.clear();
        let k = self.slow_axis;
        if self.period.get(k).is_none_or(|&l| l > 0.0) || self.cell_start.is_empty() {
            return false;
        }
        let thick = if k == 0 {
            self.reach_cells * SUB0
        } else {
            self.reach_cells
        };
        let stride = self.strides[k];
        let mut layer = 0;
        while layer < self.dims[k] {
            bounds.push(self.cell_start[layer * stride] as usize);
            layer += thick;
        }
        bounds.push(self.wall_block_start());
        true
    }

    /// Particle indices sorted by (group, cell): fluid first, then walls.
    pub fn sorted(&self) -> &[u32] {
        &self.sorted
    }

    /// Index in [`NeighbourGrid::sorted`] of the first wall (non-fluid) particle: the fluid
    /// block is `0..wall_block_start()`, the wall block the rest.
    pub fn wall_block_start(&self) -> usize {
        self.cell_start
            .get(self.ncells)
            .map_or(self.sorted.len(), |&s| s as usize)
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
    /// (the support `2 h_ab` of the mean smoothing length), tested in double precision with a
    /// relative margin of 1e-4: the caller re-tests exactly. Each particle is visited at most
    /// once. `h` is the smoothing length h_a of the particle at `x`.
    ///
    /// Cells whose box lies farther than `h_a + h_max` from `x` are skipped; the cells of a row
    /// along axis 0 are one contiguous range of the sorted particles (see
    /// [`NeighbourGrid::for_each_range`]).
    #[inline(always)]
    pub fn for_each_neighbour<F: FnMut(usize)>(
        &self,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        mut f: F,
    ) {
        let xa = *x;
        self.for_each_range(x, h, groups, |s, e, _group, shift| {
            // Vectorisable: squared distances of a chunk, then the accepted ones.
            let mut k = s;
            while k < e {
                let m = (e - k).min(LANES);
                let mut r2 = [0.0f64; LANES];
                let mut lim = [0.0f64; LANES];
                let hs = &self.h_sorted[k..k + LANES];
                for j in 0..LANES {
                    let sh = h + hs[j];
                    lim[j] = sh * sh * 1.0002;
                }
                for d in 0..D {
                    let xs = &self.pos[d][k..k + LANES];
                    let xd = xa[d] - shift[d];
                    for j in 0..LANES {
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
        });
    }

    /// Sorted position arrays (m), one per axis, indexed like [`NeighbourGrid::sorted`] and
    /// padded with [`LANES`] zeros at the end (so that a chunk of `LANES` starting inside
    /// `0..n` can always be read).
    pub fn sorted_positions(&self) -> &[Vec<f64>; 3] {
        &self.pos
    }

    /// Sorted smoothing lengths (m), padded like [`NeighbourGrid::sorted_positions`].
    pub fn sorted_smoothing_lengths(&self) -> &[f64] {
        &self.h_sorted
    }

    /// Calls `f(start, end, group, shift)` for every contiguous range `start..end` of sorted
    /// particles (indices into [`NeighbourGrid::sorted`]) of the chosen groups (0 fluid, 1 wall)
    /// that may hold a neighbour of the particle at `x` with smoothing length `h`, i.e. every
    /// particle `b` with `|r_ab| < h + h_b` lies in exactly one range. `shift` (m) is the
    /// periodic image offset of the range: the separation is `x - (x_b + shift)`.
    ///
    /// Cells whose box lies farther than `h + h_max` from `x` are skipped; the cells of a row
    /// along axis 0 are one contiguous range (split at a periodic seam). The rows come in the
    /// order of the cell numbering (along the axis of the smaller stride first), the fluid
    /// range of a row before its wall range.
    #[inline(always)]
    pub fn for_each_range<F: FnMut(usize, usize, usize, &[f64; 3])>(
        &self,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        mut f: F,
    ) {
        let (reach2, coords, offset_d2) = self.offset_bounds(x, h);
        let r = self.reach_cells as isize;
        let reach_of = |k: usize| if k == 0 { r * SUB0 as isize } else { r };
        // Cells along axes 1.. with their distance bounds and periodic image shifts.
        let mut lists = [[0usize; MAX_OFF]; D];
        let mut dist2 = [[0.0f64; MAX_OFF]; D];
        let mut shifts = [[0.0f64; MAX_OFF]; D];
        let mut counts = [0usize; D];
        for k in 1..D {
            let n = self.dims[k] as isize;
            let mut m = 0;
            for o in -r..=r {
                let d2 = offset_d2[k][(o + r) as usize];
                if d2 >= reach2 {
                    continue;
                }
                let j = coords[k] + o;
                let (j, w) = if self.period[k] > 0.0 {
                    (j.rem_euclid(n), j.div_euclid(n))
                } else if j < 0 || j >= n {
                    continue;
                } else {
                    (j, 0)
                };
                lists[k][m] = j as usize;
                dist2[k][m] = d2;
                shifts[k][m] = w as f64 * self.period[k];
                m += 1;
            }
            counts[k] = m;
            if m == 0 {
                return;
            }
        }
        let n0 = self.dims[0] as isize;
        let c0 = coords[0];
        let periodic0 = self.period[0] > 0.0;
        let (g0, g1) = match groups {
            Groups::Fluid => (0, 1),
            Groups::Wall => (1, 2),
            Groups::All => (0, 2),
        };
        let mut idx = [0usize; D];
        let mut shift = [0.0f64; 3];
        // rows in cell-number order: the axis of the smaller stride steps fastest, so that
        // consecutive ranges of a group lie close in the sorted order (short phase-1 records)
        let mut order = [0usize; D];
        for (k, o) in order.iter_mut().enumerate() {
            *o = k;
        }
        if D == 3 && self.strides[2] < self.strides[1] {
            order.swap(1, 2);
        }
        loop {
            let mut base = 0;
            let mut d2 = 0.0;
            for k in 1..D {
                base += lists[k][idx[k]] * self.strides[k];
                d2 += dist2[k][idx[k]];
                shift[k] = shifts[k][idx[k]];
            }
            // The contiguous cell range of this row along axis 0.
            let (lo, hi) = row_extent(&offset_d2[0], reach2 - d2, reach_of(0));
            // Segments (first cell, last cell, image index) of the row, split at seams.
            let mut segs = [(0usize, 0usize, 0isize); MAX_OFF];
            let mut ns = 0;
            if periodic0 {
                let (mut j, b) = (c0 + lo, c0 + hi);
                while j <= b {
                    let w = j.div_euclid(n0);
                    let end = b.min((w + 1) * n0 - 1);
                    segs[ns] = ((j - w * n0) as usize, (end - w * n0) as usize, w);
                    ns += 1;
                    j = end + 1;
                }
            } else {
                let (a, b) = ((c0 + lo).max(0), (c0 + hi).min(n0 - 1));
                if a <= b {
                    segs[0] = (a as usize, b as usize, 0);
                    ns = 1;
                }
            }
            for g in g0..g1 {
                let off = g * self.ncells + base;
                for &(lo, hi, w) in &segs[..ns] {
                    let s = self.cell_start[off + lo] as usize;
                    let e = self.cell_start[off + hi + 1] as usize;
                    if s < e {
                        shift[0] = w as f64 * self.period[0];
                        f(s, e, g, &shift);
                    }
                }
            }
            let mut q = 1;
            loop {
                if q >= D {
                    return;
                }
                let k = order[q];
                idx[k] += 1;
                if idx[k] < counts[k] {
                    break;
                }
                idx[k] = 0;
                q += 1;
            }
        }
    }

    /// The squared reach `((h + h_max) (1 + 1e-4))^2` of a walk from `x` (m^2), the cell
    /// coordinates of `x` and, per axis, lower bounds of the squared distance from `x` to the
    /// cells at offsets `o = -r..=r` (index `o + r`; `r` the walk reach in cells, `SUB0`
    /// times more along axis 0), as [`NeighbourGrid::for_each_range`] prunes with them.
    #[inline(always)]
    fn offset_bounds(&self, x: &SVector<f64, D>, h: f64) -> (f64, [isize; D], [[f64; MAX_OFF]; D]) {
        self.offset_bounds_r(x, h, self.reach_cells as isize)
    }

    /// [`NeighbourGrid::offset_bounds`] for the walk reach `r` (cells; `self.reach_cells`,
    /// passed as a constant by the callers specialised on it, so that the loops unroll).
    #[inline(always)]
    fn offset_bounds_r(
        &self,
        x: &SVector<f64, D>,
        h: f64,
        r: isize,
    ) -> (f64, [isize; D], [[f64; MAX_OFF]; D]) {
        debug_assert_eq!(r, self.reach_cells as isize);
        let reach = (h + self.h_max) * (1.0 + 1e-4);
        let reach2 = reach * reach;
        // axis 0 has SUB0 times finer cells
        let reach_of = |k: usize| if k == 0 { r * SUB0 as isize } else { r };
        let mut coords = [0isize; D];
        // Lower bounds of the squared distance from x to the cell at offset o, o = -r..=r.
        let mut offset_d2 = [[0.0f64; MAX_OFF]; D];
        for k in 0..D {
            let r = reach_of(k);
            let c = self.coord(x[k], k);
            coords[k] = c as isize;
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
        (reach2, coords, offset_d2)
    }

    /// [`NeighbourGrid::for_each_range`] through the rows of `walk`, the cell of `x` prepared
    /// once for the particles of that cell (rebuilt here when `x` lies in another cell): the
    /// same ranges in the same order, except that, on a grid without periodic axes, fluid
    /// ranges that end at or before `clip` (the caller's lower bound for fluid partners, e.g.
    /// `a + 1` for a half shell) may be left out, and rows empty for the whole cell are never
    /// visited. With a periodic axis it is [`NeighbourGrid::for_each_range`]. `walk` holds
    /// cell starts of this grid: a new one (or [`CellWalk::reset`]) after every build.
    #[inline(always)]
    pub fn for_each_range_cached<F: FnMut(usize, usize, usize, &[f64; 3])>(
        &self,
        walk: &mut CellWalk,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        clip: usize,
        mut f: F,
    ) {
        self.cell_walk_ranges(walk, x, h, groups, clip);
        // one call site, so that the caller's visitor is inlined here
        for r in &walk.ranges[..walk.nr] {
            f(r.start as usize, r.end as usize, r.group as usize, &r.shift);
        }
    }

    /// The ranges of [`NeighbourGrid::for_each_range_cached`] into `walk.ranges[..walk.nr]`.
    #[inline]
    fn cell_walk_ranges(
        &self,
        walk: &mut CellWalk,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        clip: usize,
    ) {
        if self.any_periodic || D < 2 {
            walk.nr = 0;
            let (out, nr) = (&mut walk.ranges, &mut walk.nr);
            self.for_each_range(x, h, groups, |s, e, g, shift| {
                let r = WalkRange {
                    start: s as u32,
                    end: e as u32,
                    group: g as u32,
                    shift: *shift,
                };
                if *nr < out.len() {
                    out[*nr] = r;
                } else {
                    out.push(r);
                }
                *nr += 1;
            });
            return;
        }
        // specialised on the reach (1 or 2 cells), so that the offset loops unroll
        if self.reach_cells == 2 {
            self.cell_walk_ranges_r::<2>(walk, x, h, groups, clip);
        } else {
            self.cell_walk_ranges_r::<1>(walk, x, h, groups, clip);
        }
    }

    /// [`NeighbourGrid::cell_walk_ranges`] without periodic axes, for the reach `R` (cells).
    #[inline(always)]
    fn cell_walk_ranges_r<const R: usize>(
        &self,
        walk: &mut CellWalk,
        x: &SVector<f64, D>,
        h: f64,
        groups: Groups,
        clip: usize,
    ) {
        let (reach2, coords, offset_d2) = self.offset_bounds_r(x, h, R as isize);
        let mut cell = 0;
        for (&c, &stride) in coords.iter().zip(&self.strides) {
            cell += c as usize * stride;
        }
        // fluid rows ending at or before the cell's first fluid particle are skipped when the
        // caller clips there or later
        let first = self.cell_start[cell] as usize;
        let floor = if clip >= first { first } else { 0 };
        let key = (cell, floor, groups);
        if walk.key != Some(key) {
            self.build_cell_walk::<R>(walk, &coords, floor, groups);
            walk.key = Some(key);
        }
        let r0 = R as isize * SUB0 as isize;
        let CellWalk {
            rows, n, ranges, ..
        } = walk;
        debug_assert!(ranges.len() >= *n);
        let mut nr = 0;
        for row in &rows[..*n] {
            // the range is written either way and kept (counted) without a branch
            let (s, e, out) = row.candidates::<D>(&offset_d2, reach2, r0);
            ranges[nr] = WalkRange {
                start: s,
                end: e,
                group: row.group as u32,
                shift: [0.0; 3],
            };
            nr += (!out & (s < e)) as usize;
        }
        walk.nr = nr;
    }

    /// Whether an axis is periodic.
    #[inline(always)]
    pub(crate) fn has_periodic_axis(&self) -> bool {
        self.any_periodic
    }

    /// The fluid block's particles of the cell of `x`, if the particle at sorted index `k`
    /// (at `x`) lies in it: the end of that cell's fluid range (a cell block of the blocked
    /// phase 1 runs from `k` to it).
    #[inline(always)]
    pub(crate) fn fluid_cell_end(&self, x: &SVector<f64, D>, k: usize) -> Option<usize> {
        let c = self.cell_index(x);
        let (s, e) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
        (s <= k && k < e).then_some(e)
    }

    /// The walk rows of a block of particles of one cell (positions `xs`, smoothing lengths
    /// `hs`), for the blocked phase 1: the cell's [`CellWalk`] table (built here when `walk`
    /// holds another cell) and, per row `i` of it and particle `p`, the particle's own range
    /// of that row into `windows[i * xs.len() + p]` as `[start, end]`, fluid ranges starting at
    /// `clips[p]` or later (the half shell), `start >= end` where the particle's walk has no
    /// range in that row. The non-empty windows of a particle are exactly the ranges that
    /// [`NeighbourGrid::for_each_range_cached`] gives it (clipped at `clips[p]`), in the same
    /// order. Returns the number of rows, or `None` (nothing written) with a periodic axis,
    /// in 1D, or when the particles do not share one table (another cell or fluid floor).
    pub(crate) fn cell_block_windows(
        &self,
        walk: &mut CellWalk,
        xs: &[SVector<f64, D>],
        hs: &[f64],
        groups: Groups,
        clips: &[usize],
        windows: &mut [[u32; 2]],
    ) -> Option<usize> {
        if self.any_periodic || D < 2 || xs.is_empty() {
            return None;
        }
        if self.reach_cells == 2 {
            self.cell_block_windows_r::<2>(walk, xs, hs, groups, clips, windows)
        } else {
            self.cell_block_windows_r::<1>(walk, xs, hs, groups, clips, windows)
        }
    }

    /// [`NeighbourGrid::cell_block_windows`] for the reach `R` (cells).
    #[inline(always)]
    fn cell_block_windows_r<const R: usize>(
        &self,
        walk: &mut CellWalk,
        xs: &[SVector<f64, D>],
        hs: &[f64],
        groups: Groups,
        clips: &[usize],
        windows: &mut [[u32; 2]],
    ) -> Option<usize> {
        let np = xs.len();
        let r0 = R as isize * SUB0 as isize;
        let mut key = None;
        for p in 0..np {
            // the arithmetic of `cell_walk_ranges_r`, row by row
            let (reach2, coords, offset_d2) = self.offset_bounds_r(&xs[p], hs[p], R as isize);
            let mut cell = 0;
            for (&c, &stride) in coords.iter().zip(&self.strides) {
                cell += c as usize * stride;
            }
            let first = self.cell_start[cell] as usize;
            let floor = if clips[p] >= first { first } else { 0 };
            let k = (cell, floor, groups);
            if p == 0 {
                key = Some(k);
                if walk.key != key {
                    self.build_cell_walk::<R>(walk, &coords, floor, groups);
                    walk.key = key;
                }
                if windows.len() < walk.n * np {
                    return None;
                }
            } else if key != Some(k) {
                return None;
            }
            let clip = clips[p].min(u32::MAX as usize) as u32;
            for (i, row) in walk.rows[..walk.n].iter().enumerate() {
                let (mut s, e, out) = row.candidates::<D>(&offset_d2, reach2, r0);
                if row.group == 0 {
                    s = s.max(clip);
                }
                windows[i * np + p] = [s, if out { s } else { e }];
            }
        }
        Some(walk.n)
    }

    /// The rows of the walks from the cell at `coords` into `walk` (see
    /// [`NeighbourGrid::for_each_range_cached`]; no periodic axis): every row of offsets
    /// `-r..=r` along axes 1.. inside the grid, in the order of `for_each_range`, with the
    /// cell starts of the cells `c_0 - r ..= c_0 + r + 1` of each group (clamped to the row),
    /// less the groups whose whole row is empty or, for the fluid, ends at or before `floor`.
    #[inline(never)]
    fn build_cell_walk<const R: usize>(
        &self,
        walk: &mut CellWalk,
        coords: &[isize; D],
        floor: usize,
        groups: Groups,
    ) {
        debug_assert_eq!(R, self.reach_cells);
        let r = R as isize;
        let r0 = r * SUB0 as isize;
        // the cells c_0 - r ..= c_0 + r + 1 of a row lie inside it (no clamping): one copy
        let whole = c0_whole(coords[0], r0, self.dims[0] as isize);
        let n0 = self.dims[0] as isize;
        let c0 = coords[0];
        let (g0, g1) = match groups {
            Groups::Fluid => (0, 1),
            Groups::Wall => (1, 2),
            Groups::All => (0, 2),
        };
        // the axis of the smaller stride steps fastest (as in `for_each_range`)
        let (fast, slow) = if D == 3 && self.strides[2] < self.strides[1] {
            (2, 1)
        } else {
            (1, 2)
        };
        let span = |k: usize| if k < D { r } else { 0 };
        let inside =
            |k: usize, o: isize| k >= D || (0..self.dims[k] as isize).contains(&(coords[k] + o));
        walk.n = 0;
        for os in -span(slow)..=span(slow) {
            if !inside(slow, os) {
                continue;
            }
            for of in -span(fast)..=span(fast) {
                if !inside(fast, of) {
                    continue;
                }
                let mut off = [0isize; 3];
                off[fast] = of;
                if slow < D {
                    off[slow] = os;
                }
                let mut base = 0;
                let mut offsets = [0u8; 2];
                for k in 1..D {
                    base += (coords[k] + off[k]) as usize * self.strides[k];
                    offsets[k - 1] = (off[k] + r) as u8;
                }
                // the fluid range of the row before its wall range (as `for_each_range`)
                for g in g0..g1 {
                    let row = &mut walk.rows[walk.n];
                    row.offsets = offsets;
                    row.group = g as u8;
                    let o = g * self.ncells + base;
                    let w = (2 * r0 + 2) as usize;
                    if whole {
                        let a = o + (c0 - r0) as usize;
                        row.starts[..w].copy_from_slice(&self.cell_start[a..a + w]);
                    } else {
                        for (j, t) in row.starts[..w].iter_mut().enumerate() {
                            let c = (c0 - r0 + j as isize).clamp(0, n0) as usize;
                            *t = self.cell_start[o + c];
                        }
                    }
                    let (s, e) = (row.starts[0], row.starts[(2 * r0 + 1) as usize]);
                    let end = if g == 0 {
                        floor.max(s as usize)
                    } else {
                        s as usize
                    };
                    if end < e as usize {
                        walk.n += 1;
                    }
                }
            }
        }
    }
}

/// Whether the cells `c0 - r0 ..= c0 + r0 + 1` along axis 0 (the cell-start entries of a
/// [`CellWalk`] row) all lie in `0..=n0` (no clamping to the row's ends).
#[inline(always)]
fn c0_whole(c0: isize, r0: isize, n0: isize) -> bool {
    c0 >= r0 && c0 + r0 < n0
}

/// The extent `lo..=hi` (cell offsets along axis 0, `-r <= lo <= 0 <= hi <= r`) of a walk's
/// row with `rest` (m^2) of the squared reach left after the offsets along the other axes:
/// the cells whose lower distance bound `offset_d2[o + r]` is below it, outwards from the
/// centre.
///
/// The bounds grow with `|o|` (`g + (|o| - 1) cs`, squared, rounding is monotone), so the
/// cells below `rest` are those counted outwards until the first one that is not: counted
/// without branches.
#[inline(always)]
fn row_extent(offset_d2: &[f64; MAX_OFF], rest: f64, r: isize) -> (isize, isize) {
    let (mut lo, mut hi) = (0, 0);
    for o in 1..=r {
        lo -= (offset_d2[(r - o) as usize] < rest) as isize;
        hi += (offset_d2[(r + o) as usize] < rest) as isize;
    }
    (lo, hi)
}

/// Most rows of a walk along the axes other than 0 (3D, [`MAX_REACH`] cells per support).
const MAX_ROWS: usize = (2 * MAX_REACH + 1) * (2 * MAX_REACH + 1);

/// One row of one group of a [`CellWalk`].
#[derive(Debug, Clone, Copy, Default)]
struct CellRow {
    /// Offsets along axes 1 and 2, plus the reach (indices of the offset distance tables).
    offsets: [u8; 2],
    /// The group (0 fluid, 1 wall).
    group: u8,
    /// The starts of the cells `c_0 - r ..= c_0 + r + 1` of the row in the sorted order.
    starts: [u32; MAX_OFF + 1],
}

impl CellRow {
    /// The sorted indices `start..end` of the row's candidates within the squared reach
    /// `reach2` (m^2) of a particle whose offset distance tables are `offset_d2` (the per-axis
    /// pruning of `for_each_range`, then the row's extent along axis 0, `r0` cells each way),
    /// and whether the row lies wholly beyond the reach across axes 1 and 2.
    #[inline(always)]
    fn candidates<const D: usize>(
        &self,
        offset_d2: &[[f64; MAX_OFF]; D],
        reach2: f64,
        r0: isize,
    ) -> (u32, u32, bool) {
        let mut d2 = 0.0;
        let mut out = false;
        for k in 1..D {
            let o = offset_d2[k][self.offsets[k - 1] as usize];
            out |= o >= reach2;
            d2 += o;
        }
        let (lo, hi) = row_extent(&offset_d2[0], reach2 - d2, r0);
        let (i, j) = ((lo + r0) as usize, (hi + r0) as usize + 1);
        (self.starts[i], self.starts[j], out)
    }
}

/// One range of a walk: sorted indices `start..end` of `group` (0 fluid, 1 wall), image
/// shift `shift` (m).
#[derive(Debug, Clone, Copy, Default)]
struct WalkRange {
    start: u32,
    end: u32,
    group: u32,
    shift: [f64; 3],
}

/// The rows of the neighbour walks from one cell, shared by the particles of that cell
/// ([`NeighbourGrid::for_each_range_cached`]): the cell starts of the rows are read once per
/// cell, and the rows that are empty for the whole cell are not visited.
#[derive(Debug, Clone)]
pub struct CellWalk {
    /// The cell, fluid floor and groups it holds the rows of (`None`: none yet).
    key: Option<(usize, usize, Groups)>,
    n: usize,
    rows: [CellRow; 2 * MAX_ROWS],
    /// The ranges of the last walk: `ranges[..nr]` (at least `2 MAX_ROWS` entries, written
    /// in place; a walk with periodic images, up to 2 per row and group, may append).
    ranges: Vec<WalkRange>,
    nr: usize,
}

impl Default for CellWalk {
    fn default() -> Self {
        Self {
            key: None,
            n: 0,
            rows: [CellRow::default(); 2 * MAX_ROWS],
            ranges: vec![WalkRange::default(); 4 * MAX_ROWS],
            nr: 0,
        }
    }
}

impl CellWalk {
    /// Forgets the cell (call when the grid was rebuilt).
    pub fn reset(&mut self) {
        self.key = None;
    }

    /// The group (0 fluid, 1 wall) of row `i` of the table.
    #[inline(always)]
    pub(crate) fn row_group(&self, i: usize) -> usize {
        self.rows[i].group as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    /// Deterministic pseudo-random numbers in [0, 1).
    /// `n` particle kinds, every `k`-th a wall and the rest fluid.
    fn every_kth_a_wall(n: usize, k: usize) -> Vec<ParticleKind> {
        (0..n)
            .map(|i| {
                if i % k == 0 {
                    ParticleKind::Wall
                } else {
                    ParticleKind::Fluid
                }
            })
            .collect()
    }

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
                    if groups == Groups::Fluid && !grid.near_fluid(&pos[a]) {
                        assert!(brute.is_empty(), "particle {a}: fluid near a cell without");
                    }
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
        let kinds = every_kth_a_wall(n, 3);
        check::<2>(&pos, &kinds, 0.09, [Some((0.0, 1.0)), None]);
        check::<2>(&pos, &kinds, 0.09, [None, None]);
        // Short periodic axis (fewer than 3 cells): no double visits.
        check::<2>(&pos, &kinds, 0.4, [Some((0.0, 1.0)), None]);
        // Periodic along the second axis.
        let pos2: Vec<_> = pos.iter().map(|p| Vector2::new(p[0], p[1] + 0.1)).collect();
        check::<2>(&pos2, &kinds, 0.07, [None, Some((0.0, 0.6))]);
    }

    /// `n` random points in the box [0, 1] x [0, 0.5] x [0, 0.8] (m), every `wall_every`-th a
    /// wall particle.
    fn random_box_3d(
        seed: u64,
        n: usize,
        wall_every: usize,
    ) -> (Vec<Vector3<f64>>, Vec<ParticleKind>) {
        let mut seed = seed;
        let pos = (0..n)
            .map(|_| Vector3::new(lcg(&mut seed), lcg(&mut seed) * 0.5, lcg(&mut seed) * 0.8))
            .collect();
        let kinds = (0..n)
            .map(|i| {
                if i % wall_every == 0 {
                    ParticleKind::Wall
                } else {
                    ParticleKind::Fluid
                }
            })
            .collect();
        (pos, kinds)
    }

    #[test]
    fn grid_finds_the_brute_force_neighbours_3d() {
        let (pos, kinds) = random_box_3d(11, 800, 4);
        check::<3>(
            &pos,
            &kinds,
            0.12,
            [Some((0.0, 1.0)), None, Some((0.0, 0.8))],
        );
        check::<3>(&pos, &kinds, 0.12, [None, None, None]);
    }

    /// The ranges of `for_each_range_cached` against those of `for_each_range`, for every
    /// particle in the sorted order (one cell walk reused along it) and in a scrambled order
    /// (rebuilt at every cell change): identical without a clip; with the half-shell clip
    /// `k + 1` of the sorted fluid particle `k`, identical once clipped (empty ranges dropped).
    fn check_cached<const D: usize>(
        pos: &[SVector<f64, D>],
        kinds: &[ParticleKind],
        h: &[f64],
        support: f64,
        periodic: [Option<(f64, f64)>; D],
    ) {
        let mut grid = NeighbourGrid::<D>::new();
        for cps in [1, 2] {
            let layout = GridLayout {
                support,
                cells_per_support: cps,
                periodic: &periodic,
                bounds: None,
            };
            grid.build(pos, h, kinds, &layout).unwrap();
            let n = pos.len();
            let fluid = grid.wall_block_start();
            let mut order: Vec<usize> = (0..n).collect();
            let mut seed = 17;
            let scrambled: Vec<usize> = {
                let mut o = order.clone();
                for i in (1..n).rev() {
                    o.swap(i, (lcg(&mut seed) * (i + 1) as f64) as usize % (i + 1));
                }
                o
            };
            for pass in 0..2 {
                if pass == 1 {
                    order.clone_from(&scrambled);
                }
                let mut walk = CellWalk::default();
                for &k in &order {
                    let i = grid.sorted()[k] as usize;
                    for groups in [Groups::All, Groups::Fluid, Groups::Wall] {
                        for clip in [0, if k < fluid { k + 1 } else { 0 }] {
                            let mut want = Vec::new();
                            grid.for_each_range(&pos[i], h[i], groups, |s, e, g, sh| {
                                let s = if g == 0 { s.max(clip) } else { s };
                                if s < e {
                                    want.push((s, e, g, *sh));
                                }
                            });
                            let mut got = Vec::new();
                            grid.for_each_range_cached(
                                &mut walk,
                                &pos[i],
                                h[i],
                                groups,
                                clip,
                                |s, e, g, sh| {
                                    let s = if g == 0 { s.max(clip) } else { s };
                                    if s < e {
                                        got.push((s, e, g, *sh));
                                    }
                                },
                            );
                            assert_eq!(got, want, "sorted particle {k}, {cps} cells, clip {clip}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn cell_walks_give_the_ranges_of_the_particle_walks() {
        let (pos, kinds) = random_box_3d(13, 3000, 4);
        let mut seed = 5;
        let uniform = vec![0.05; pos.len()];
        let variable: Vec<f64> = (0..pos.len())
            .map(|_| 0.03 + 0.02 * lcg(&mut seed))
            .collect();
        for h in [&uniform, &variable] {
            check_cached::<3>(&pos, &kinds, h, 0.1, [None, None, None]);
            check_cached::<3>(&pos, &kinds, h, 0.1, [Some((0.0, 1.0)), None, None]);
        }
        let pos2: Vec<_> = (0..1500)
            .map(|_| Vector2::new(lcg(&mut seed), 0.6 * lcg(&mut seed)))
            .collect();
        let kinds2 = every_kth_a_wall(pos2.len(), 5);
        check_cached::<2>(&pos2, &kinds2, &vec![0.04; pos2.len()], 0.08, [None, None]);
    }

    #[test]
    fn parallel_build_matches_the_sequential_build() {
        let n = 30_000;
        let (pos, kinds) = random_box_3d(5, n, 3);
        // fluid only in part of the box, so that the fluid neighbourhood is a real subset
        let kinds: Vec<_> = kinds
            .iter()
            .zip(&pos)
            .map(|(&k, x)| if x[0] > 0.6 { ParticleKind::Wall } else { k })
            .collect();
        let h = vec![0.02; n];
        for periodic in [
            [None, None, None],
            [Some((0.0, 1.0)), None, Some((0.0, 0.8))],
        ] {
            for cps in [1, 2] {
                let layout = GridLayout {
                    support: 0.04,
                    cells_per_support: cps,
                    periodic: &periodic,
                    bounds: None,
                };
                let mut seq = NeighbourGrid::<3>::new();
                seq.build(&pos, &h, &kinds, &layout).unwrap();
                let mut par = NeighbourGrid::<3>::new();
                par.build_with(&pos, &h, &kinds, &layout, Execution::Parallel)
                    .unwrap();
                assert_eq!(seq.sorted, par.sorted);
                assert_eq!(seq.cell_start, par.cell_start);
                assert_eq!(seq.fluid_near, par.fluid_near);
                // the neighbourhood directly: a fluid cell in the box of +-cps cells
                let r = cps as isize;
                for c in 0..par.ncells {
                    let x: [isize; 3] =
                        std::array::from_fn(|k| ((c / par.strides[k]) % par.dims[k]) as isize);
                    let mut near = false;
                    for o in 0..(2 * r + 1).pow(3) {
                        let off = [
                            o % (2 * r + 1) - r,
                            (o / (2 * r + 1)) % (2 * r + 1) - r,
                            o / (2 * r + 1).pow(2) - r,
                        ];
                        let mut cell = 0;
                        let mut inside = true;
                        for k in 0..3 {
                            let n = par.dims[k] as isize;
                            let mut j = x[k] + off[k];
                            if par.period[k] > 0.0 {
                                j = j.rem_euclid(n);
                            }
                            inside &= (0..n).contains(&j);
                            cell += j.clamp(0, n - 1) as usize * par.strides[k];
                        }
                        near |= inside && par.cell_start[cell + 1] > par.cell_start[cell];
                    }
                    assert_eq!(par.fluid_near[c], near, "cell {c}, {cps} cells per support");
                }
                assert_eq!(seq.pos, par.pos);
                assert_eq!(seq.h_sorted, par.h_sorted);
                let near = par.fluid_near.iter().filter(|&&x| x).count();
                assert!(near > 0 && near < par.ncells, "{near} of {}", par.ncells);
                // the sort is stable: indices ascend within each key
                for key in 0..2 * par.ncells {
                    let (a, b) = (
                        par.cell_start[key] as usize,
                        par.cell_start[key + 1] as usize,
                    );
                    assert!(par.sorted[a..b].windows(2).all(|w| w[0] < w[1]));
                }
            }
        }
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
