//! Uniform cell grid over the master faces (counting sort), for the particle-to-face search.
//!
//! Every face's axis-aligned bounding box, inflated by the contact reach (thickness on the
//! outer side, depth limit behind), is binned into all cells it overlaps. A particle that can be
//! in contact with a face lies inside that face's inflated box, hence in one of its cells: the
//! faces listed in the particle's own cell are a complete candidate set (never all pairs).
//! Faces are inserted in index order, so each cell lists its faces in ascending order and the
//! search is deterministic.

use nalgebra::SVector;

/// Axis-aligned box `(lower, upper)`, m.
pub type Aabb<const D: usize> = (SVector<f64, D>, SVector<f64, D>);

/// Largest number of cells per face (on average) before the cell size is increased.
const CELLS_PER_FACE: usize = 16;

/// Cell grid over inflated face boxes.
#[derive(Clone, Debug, Default)]
pub struct FaceGrid<const D: usize> {
    origin: [f64; 3],
    inv_cell: f64,
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c + 1]` indexes `entries` for cell `c` (axis 0 fastest).
    cell_start: Vec<u32>,
    entries: Vec<u32>,
}

impl<const D: usize> FaceGrid<D> {
    /// An empty grid (no candidates anywhere).
    pub fn new() -> Self {
        FaceGrid {
            origin: [0.0; 3],
            inv_cell: 1.0,
            dims: [1; 3],
            cell_start: vec![0, 0],
            entries: Vec::new(),
        }
    }

    /// Rebuilds the grid over `boxes` (one per face, already inflated; non-finite boxes are
    /// skipped). The cell edge is the mean largest box extent, enlarged if the grid would have
    /// more than 16 cells per face.
    pub fn build(&mut self, boxes: &[Aabb<D>]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut extent_sum = 0.0;
        let mut valid = 0usize;
        for (a, b) in boxes {
            if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
                continue;
            }
            let mut ext = 0.0_f64;
            for k in 0..D {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
                ext = ext.max(b[k] - a[k]);
            }
            extent_sum += ext;
            valid += 1;
        }
        self.entries.clear();
        if valid == 0 {
            *self = Self::new();
            return;
        }
        let span = (0..D).fold(0.0_f64, |m, k| m.max(hi[k] - lo[k]));
        let mut cell = extent_sum / valid as f64;
        if !(cell > 0.0) {
            cell = if span > 0.0 { span } else { 1.0 };
        }
        let max_cells = (CELLS_PER_FACE * valid).max(64);
        let mut dims = [1usize; 3];
        loop {
            let mut total = 1usize;
            for k in 0..D {
                dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1);
                total = total.saturating_mul(dims[k]);
            }
            if total <= max_cells {
                break;
            }
            cell *= (total as f64 / max_cells as f64)
                .powf(1.0 / D as f64)
                .max(1.01);
        }
        self.origin = [0.0; 3];
        self.origin[..D].copy_from_slice(&lo[..D]);
        self.inv_cell = 1.0 / cell;
        self.dims = [1; 3];
        self.dims[..D].copy_from_slice(&dims[..D]);
        let n_cells: usize = self.dims.iter().product();

        // counting sort: count, prefix sum, fill (faces in index order)
        let mut counts = vec![0u32; n_cells + 1];
        let ranges: Vec<Option<([usize; 3], [usize; 3])>> =
            boxes.iter().map(|b| self.cell_range(b)).collect();
        let dims3 = self.dims;
        for r in ranges.iter().flatten() {
            for_cells(&dims3, r, |c| counts[c + 1] += 1);
        }
        for c in 0..n_cells {
            counts[c + 1] += counts[c];
        }
        let mut fill = counts.clone();
        self.entries.resize(counts[n_cells] as usize, 0);
        let entries = &mut self.entries;
        for (face, r) in ranges.iter().enumerate() {
            if let Some(r) = r {
                for_cells(&dims3, r, |c| {
                    entries[fill[c] as usize] = face as u32;
                    fill[c] += 1;
                });
            }
        }
        self.cell_start = counts;
    }

    fn cell_range(&self, (a, b): &Aabb<D>) -> Option<([usize; 3], [usize; 3])> {
        if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
            return None;
        }
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for k in 0..D {
            let to_cell = |v: f64| {
                (((v - self.origin[k]) * self.inv_cell).floor().max(0.0) as usize)
                    .min(self.dims[k] - 1)
            };
            lo[k] = to_cell(a[k]);
            hi[k] = to_cell(b[k]);
        }
        Some((lo, hi))
    }

    /// Candidate faces (ascending indices) for a point: the faces binned in its cell; empty
    /// outside the grid or for a non-finite point.
    pub fn candidates(&self, point: &SVector<f64, D>) -> &[u32] {
        let mut c = 0usize;
        let mut stride = 1usize;
        for k in 0..D {
            let v = ((point[k] - self.origin[k]) * self.inv_cell).floor();
            if !(v >= 0.0 && v < self.dims[k] as f64) {
                return &[];
            }
            c += v as usize * stride;
            stride *= self.dims[k];
        }
        &self.entries[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cell_start.len() - 1
    }

    /// Total (face, cell) entries.
    pub fn entry_count(&self) -> usize {
        self.entries.len()
    }
}

/// Calls `f` for every cell index of the inclusive cell range `(lo, hi)` (axis 0 fastest).
fn for_cells(dims: &[usize; 3], (lo, hi): &([usize; 3], [usize; 3]), mut f: impl FnMut(usize)) {
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                f(i + dims[0] * (j + dims[1] * k));
            }
        }
    }
}

/// Whether `point` lies inside the box (bounds included).
pub fn contains<const D: usize>((a, b): &Aabb<D>, point: &SVector<f64, D>) -> bool {
    (0..D).all(|k| point[k] >= a[k] && point[k] <= b[k])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jitter(i: usize, k: usize) -> f64 {
        let mut z = (i as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add((k as u64 + 7).wrapping_mul(0xBF58_476D_1CE4_E5B9));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Every box containing a point is among the point's candidates (brute force over all
    /// boxes), for boxes of very different sizes, in 2D and 3D.
    fn grid_is_complete<const D: usize>() {
        let mut boxes = Vec::new();
        for i in 0..300 {
            let c = SVector::<f64, D>::from_fn(|k, _| jitter(i, k));
            let size = if i % 50 == 0 {
                0.5
            } else {
                0.02 + 0.05 * jitter(i, 9)
            };
            let h = SVector::<f64, D>::from_fn(|k, _| size * (0.2 + jitter(i, 10 + k)));
            boxes.push((c - h, c + h));
        }
        let mut grid = FaceGrid::<D>::new();
        grid.build(&boxes);
        assert!(grid.cell_count() > 1);
        let mut hits = 0;
        for p in 0..4000 {
            let x = SVector::<f64, D>::from_fn(|k, _| 1.2 * jitter(10_000 + p, k) - 0.1);
            let cand = grid.candidates(&x);
            assert!(cand.windows(2).all(|w| w[0] < w[1]));
            for (f, b) in boxes.iter().enumerate() {
                if contains(b, &x) {
                    hits += 1;
                    assert!(cand.contains(&(f as u32)), "face {f} missed for point {p}");
                }
            }
        }
        assert!(hits > 1000);
        // empty and non-finite inputs do not panic
        grid.build(&[]);
        assert!(grid.candidates(&SVector::<f64, D>::zeros()).is_empty());
        let nan = SVector::<f64, D>::from_element(f64::NAN);
        grid.build(&[(nan, nan)]);
        assert!(grid.candidates(&nan).is_empty());
    }

    #[test]
    fn grid_candidates_cover_brute_force_2d() {
        grid_is_complete::<2>();
    }

    #[test]
    fn grid_candidates_cover_brute_force_3d() {
        grid_is_complete::<3>();
    }
}
