//! Voxel images of a fabric unit cell (raw u8 labels, or VTK legacy STRUCTURED_POINTS).

use crate::UnitCellError;

/// A voxel image of labels; voxel `(i, j, k)` is `data[i + nx (j + ny k)]` and covers
/// `[i, i+1] size_x / nx` (etc.) of the cell box. Voxels whose label equals `solid_label` are
/// solid. A 2D image has `dims[2] = 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelImage {
    pub dims: [usize; 3],
    pub data: Vec<u8>,
    pub solid_label: u8,
}

impl VoxelImage {
    /// An image from raw bytes (one u8 label per voxel, x fastest).
    pub fn from_raw(
        bytes: &[u8],
        dims: [usize; 3],
        solid_label: u8,
    ) -> Result<Self, UnitCellError> {
        let n: usize = dims.iter().product();
        if n == 0 || bytes.len() != n {
            return Err(UnitCellError::Geometry(format!(
                "raw voxel image of dims {dims:?} needs {n} bytes (> 0), found {}",
                bytes.len()
            )));
        }
        Ok(Self {
            dims,
            data: bytes.to_vec(),
            solid_label,
        })
    }

    /// An image from a VTK legacy ASCII `STRUCTURED_POINTS` file with one integer scalar per
    /// point (`DIMENSIONS nx ny nz`, `POINT_DATA n`, `SCALARS name type`, `LOOKUP_TABLE`,
    /// values); each point is taken as one voxel.
    pub fn from_vtk_structured_points(text: &str, solid_label: u8) -> Result<Self, UnitCellError> {
        let bad = |m: String| UnitCellError::Geometry(format!("VTK STRUCTURED_POINTS: {m}"));
        if !text.contains("STRUCTURED_POINTS") {
            return Err(bad("the DATASET is not STRUCTURED_POINTS".into()));
        }
        if !text.contains("ASCII") {
            return Err(bad("only ASCII files are read".into()));
        }
        let mut dims = None;
        let mut values = Vec::new();
        let mut in_data = false;
        for l in text.lines() {
            let w: Vec<&str> = l.split_whitespace().collect();
            if w.is_empty() {
                continue;
            }
            if w[0].eq_ignore_ascii_case("DIMENSIONS") {
                let d: Result<Vec<usize>, _> = w[1..].iter().map(|s| s.parse()).collect();
                match d {
                    Ok(d) if d.len() == 3 => dims = Some([d[0], d[1], d[2]]),
                    _ => return Err(bad(format!("bad DIMENSIONS line `{l}`"))),
                }
            } else if w[0].eq_ignore_ascii_case("LOOKUP_TABLE") {
                in_data = true;
            } else if in_data {
                for s in w {
                    let v: f64 = s
                        .parse()
                        .map_err(|_| bad(format!("expected a number, found `{s}`")))?;
                    if !(0.0..=255.0).contains(&v) {
                        return Err(bad(format!("labels must be in 0..=255, found {v}")));
                    }
                    values.push(v as u8);
                }
            }
        }
        let dims = dims.ok_or_else(|| bad("no DIMENSIONS line".into()))?;
        Self::from_raw(&values, dims, solid_label)
    }

    pub(crate) fn validate(&self, dim: usize) -> Result<(), UnitCellError> {
        let n: usize = self.dims.iter().product();
        if n == 0 || self.data.len() != n {
            return Err(UnitCellError::InvalidCell(format!(
                "voxel image of dims {:?} needs {n} labels, found {}",
                self.dims,
                self.data.len()
            )));
        }
        if dim == 2 && self.dims[2] != 1 {
            return Err(UnitCellError::InvalidCell(format!(
                "a 2D cell needs a voxel image with dims[2] = 1, found {}",
                self.dims[2]
            )));
        }
        Ok(())
    }

    /// True when the point `x` of a cell of extent `size` (m) lies in a solid voxel.
    pub fn is_solid(&self, x: &[f64], size: &[f64]) -> bool {
        let mut idx = [0usize; 3];
        for k in 0..x.len().min(3) {
            let f = x[k] / size[k];
            if !(0.0..1.0).contains(&f) {
                return false;
            }
            idx[k] = ((f * self.dims[k] as f64) as usize).min(self.dims[k] - 1);
        }
        let [nx, ny, _] = self.dims;
        self.data[idx[0] + nx * (idx[1] + ny * idx[2])] == self.solid_label
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_and_vtk_agree() {
        // 4 x 2 x 1 image, solid label 1 in the left half.
        let raw = [1u8, 1, 0, 0, 1, 1, 0, 0];
        let a = VoxelImage::from_raw(&raw, [4, 2, 1], 1).unwrap();
        let vtk = "# vtk DataFile Version 3.0\nfabric\nASCII\nDATASET STRUCTURED_POINTS\n\
                   DIMENSIONS 4 2 1\nORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA 8\n\
                   SCALARS label unsigned_char 1\nLOOKUP_TABLE default\n1 1 0 0\n1 1 0 0\n";
        let b = VoxelImage::from_vtk_structured_points(vtk, 1).unwrap();
        assert_eq!(a, b);
        assert!(a.is_solid(&[0.4, 0.9], &[1.0, 1.0]));
        assert!(!a.is_solid(&[0.6, 0.1], &[1.0, 1.0]));
        assert!(VoxelImage::from_raw(&raw, [4, 4, 1], 1).is_err());
    }
}
