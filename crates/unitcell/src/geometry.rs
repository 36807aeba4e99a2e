//! Cell geometry -> SPH particles (paper section 5.4, Figure 5).

use crate::stl::TriangleMesh;
use crate::voxel::VoxelImage;
use crate::UnitCellError;
use nalgebra::SVector;
use rayon::prelude::*;
use sph::{ParticleKind, Particles};

/// Arrangement of a periodic cylinder array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrangement {
    /// One cylinder at the centre of a square cell `L x L`.
    Square,
    /// Hexagonal (staggered) array: cylinders at the corners and at the centre of a rectangular
    /// cell `a x a sqrt(3)` (two cylinders per cell, nearest-neighbour distance `a`).
    Hexagonal,
}

/// A solid region of the cell (coordinates in the cell frame, m). Spheres and cylinders are
/// periodic: the nearest periodic image is tested, so they may cross the cell faces.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacle {
    /// Axis-aligned box `min <= x <= max` (D entries each, m).
    Box { min: Vec<f64>, max: Vec<f64> },
    /// Sphere (3D) or disc (2D) of centre `center` (m) and radius `radius` (m).
    Sphere { center: Vec<f64>, radius: f64 },
    /// Cylinder of radius `radius` (m) along `axis` through `center` (m). In 2D the axis is the
    /// out-of-plane axis (`axis = 2`) and the cylinder is a disc.
    Cylinder {
        center: Vec<f64>,
        radius: f64,
        axis: usize,
    },
    /// A cylinder array filling the cell along `axis` at fibre (solid) volume fraction
    /// `solid_fraction` (-): square, radius `r = sqrt(Vf A / pi)`; hexagonal,
    /// `r = sqrt(Vf A / (2 pi))`, `A` the cell's cross-section (m^2). 2D: `axis = 2`.
    CylinderArray {
        arrangement: Arrangement,
        solid_fraction: f64,
        axis: usize,
    },
    /// The inside of a closed triangulated surface (3D only), cell frame.
    Mesh(TriangleMesh),
    /// The solid voxels of an image mapped onto the whole cell box.
    Voxels(VoxelImage),
}

/// A periodic unit cell (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct CellSpec {
    /// Cell extent along each axis (m); the cell is `[0, size_k]`. D entries.
    pub size: Vec<f64>,
    /// Periodic axes (D entries). A non-periodic axis is closed by wall layers outside
    /// `[0, size_k]` (a duct wall).
    pub periodic: Vec<bool>,
    /// Target particle spacing `dp` (m); each axis uses `size_k / round(size_k / dp)`.
    pub spacing: f64,
    /// Smoothing length over spacing `h / dp` (-).
    pub smoothing_ratio: f64,
    /// Solid obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Fluid density rho (kg/m^3).
    pub density: f64,
    /// Dynamic viscosity mu (Pa s).
    pub viscosity: f64,
    /// Length of the Reynolds number (m); `None`: the smallest cell extent.
    pub characteristic_length: Option<f64>,
}

impl CellSpec {
    /// An empty cell of extent `size` (m), periodic on every axis, spacing `spacing` (m),
    /// `h / dp = 1.3`, fluid of density `density` (kg/m^3) and viscosity `viscosity` (Pa s).
    pub fn new(size: Vec<f64>, spacing: f64, density: f64, viscosity: f64) -> Self {
        let d = size.len();
        Self {
            size,
            periodic: vec![true; d],
            spacing,
            smoothing_ratio: 1.3,
            obstacles: Vec::new(),
            density,
            viscosity,
            characteristic_length: None,
        }
    }

    /// The 2D cell of a cylinder array at fibre fraction `solid_fraction`: square `L x L`, or
    /// hexagonal `L x L sqrt(3)` (`L` = nearest-neighbour distance, m); `particles_across`
    /// particles along `L`.
    pub fn cylinder_array_2d(
        arrangement: Arrangement,
        solid_fraction: f64,
        side: f64,
        particles_across: usize,
        density: f64,
        viscosity: f64,
    ) -> Self {
        let height = match arrangement {
            Arrangement::Square => side,
            Arrangement::Hexagonal => side * 3f64.sqrt(),
        };
        let mut c = Self::new(
            vec![side, height],
            side / particles_across.max(1) as f64,
            density,
            viscosity,
        );
        c.obstacles.push(Obstacle::CylinderArray {
            arrangement,
            solid_fraction,
            axis: 2,
        });
        c
    }

    /// Reynolds length (m): `characteristic_length` or the smallest extent.
    pub fn reference_length(&self) -> f64 {
        self.characteristic_length
            .unwrap_or_else(|| self.size.iter().cloned().fold(f64::INFINITY, f64::min))
    }

    /// Checks the fields for a `D`-dimensional run.
    pub fn validate(&self, dim: usize) -> Result<(), UnitCellError> {
        let bad = |m: String| Err(UnitCellError::InvalidCell(m));
        if self.size.len() != dim || self.periodic.len() != dim {
            return bad(format!(
                "size and periodic need {dim} entries for a {dim}D run, found {} and {}",
                self.size.len(),
                self.periodic.len()
            ));
        }
        if self.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return bad(format!("size must be positive, found {:?} m", self.size));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return bad(format!(
                "spacing must be positive, found {} m",
                self.spacing
            ));
        }
        if let Some(k) = self.size.iter().position(|s| s / self.spacing < 1.5) {
            return bad(format!(
                "axis {k} holds fewer than 2 particles: size {} m, spacing {} m",
                self.size[k], self.spacing
            ));
        }
        if !(self.smoothing_ratio.is_finite() && (0.5..=4.0).contains(&self.smoothing_ratio)) {
            return bad(format!(
                "smoothing_ratio h/dp must be in [0.5, 4], found {}",
                self.smoothing_ratio
            ));
        }
        for (name, v) in [("density", self.density), ("viscosity", self.viscosity)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be positive, found {v}"));
            }
        }
        if let Some(l) = self.characteristic_length {
            if !(l.is_finite() && l > 0.0) {
                return bad(format!(
                    "characteristic_length must be positive, found {l} m"
                ));
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            self.validate_obstacle(i, o, dim)?;
        }
        Ok(())
    }

    fn validate_obstacle(&self, i: usize, o: &Obstacle, dim: usize) -> Result<(), UnitCellError> {
        let bad = |m: String| Err(UnitCellError::InvalidCell(format!("obstacle {i}: {m}")));
        let finite = |v: &[f64]| v.len() == dim && v.iter().all(|x| x.is_finite());
        let axis_ok = |axis: usize| if dim == 2 { axis == 2 } else { axis < dim };
        match o {
            Obstacle::Box { min, max } => {
                if !(finite(min) && finite(max)) || min.iter().zip(max).any(|(a, b)| a >= b) {
                    return bad(format!(
                        "box needs {dim} finite entries with min < max, found {min:?} and {max:?}"
                    ));
                }
            }
            Obstacle::Sphere { center, radius } => {
                if !(finite(center) && radius.is_finite() && *radius > 0.0) {
                    return bad(format!(
                        "sphere needs a {dim}-entry centre and radius > 0, found {center:?}, {radius}"
                    ));
                }
            }
            Obstacle::Cylinder {
                center,
                radius,
                axis,
            } => {
                if !(finite(center) && radius.is_finite() && *radius > 0.0 && axis_ok(*axis)) {
                    return bad(format!(
                        "cylinder needs a {dim}-entry centre, radius > 0 and axis {} , found {center:?}, {radius}, axis {axis}",
                        if dim == 2 { "2 (out of plane)" } else { "0, 1 or 2" }
                    ));
                }
            }
            Obstacle::CylinderArray {
                arrangement,
                solid_fraction,
                axis,
            } => {
                if !axis_ok(*axis) {
                    return bad(format!("cylinder array axis {axis} is not valid in {dim}D"));
                }
                let (a, b) = cross_axes(dim, *axis);
                if !(self.periodic[a] && self.periodic[b]) {
                    return bad(format!(
                        "a cylinder array needs periodic axes {a} and {b} across the cylinders"
                    ));
                }
                let (la, lb) = (self.size[a], self.size[b]);
                let want = match arrangement {
                    Arrangement::Square => 1.0,
                    Arrangement::Hexagonal => 3f64.sqrt(),
                };
                if ((lb / la) - want).abs() > 1e-6 * want {
                    return bad(format!(
                        "a {arrangement:?} array needs size[{b}] / size[{a}] = {want:.6}, found {:.6}",
                        lb / la
                    ));
                }
                let vmax = match arrangement {
                    Arrangement::Square => std::f64::consts::PI / 4.0,
                    Arrangement::Hexagonal => std::f64::consts::PI / (2.0 * 3f64.sqrt()),
                };
                if !(solid_fraction.is_finite() && *solid_fraction > 0.0 && *solid_fraction < vmax)
                {
                    return bad(format!(
                        "solid_fraction must be in (0, {vmax:.4}) (touching cylinders), found {solid_fraction}"
                    ));
                }
            }
            Obstacle::Mesh(m) => {
                if dim != 3 {
                    return bad(format!("an STL surface needs a 3D cell, found {dim}D"));
                }
                if m.triangles.is_empty() {
                    return bad("the STL surface has no triangle".into());
                }
            }
            Obstacle::Voxels(v) => v.validate(dim)?,
        }
        Ok(())
    }
}

/// The two axes across a cylinder along `axis` (in 2D: 0 and 1).
fn cross_axes(dim: usize, axis: usize) -> (usize, usize) {
    if dim == 2 {
        (0, 1)
    } else {
        match axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        }
    }
}

/// The particles of a cell and what they stand for.
#[derive(Debug, Clone)]
pub struct CellParticles<const D: usize> {
    /// Fluid and wall particles at rest, density rho, mass `rho dV`.
    pub particles: Particles<D>,
    /// Periodic axes in the form `SphConfig::periodic` wants (m).
    pub periodic: [Option<(f64, f64)>; D],
    /// Lattice spacing per axis (m).
    pub spacing: [f64; D],
    /// Smoothing length h (m).
    pub smoothing_length: f64,
    /// Fluid volume fraction of the cell `phi` (-): fluid nodes / lattice nodes inside the box.
    pub fluid_fraction: f64,
    /// Fluid particles.
    pub fluid_count: usize,
    /// Wall (solid) particles kept.
    pub wall_count: usize,
    /// Solid nodes dropped (deeper than the support 2h inside the solid).
    pub dropped_count: usize,
}

/// Minimal-image difference along axis k.
#[inline]
fn wrap(d: f64, length: f64, periodic: bool) -> f64 {
    if periodic {
        d - length * (d / length).round()
    } else {
        d
    }
}

impl CellSpec {
    /// True when the point `x` (cell frame, m) lies inside an obstacle.
    pub fn is_solid(&self, x: &[f64]) -> bool {
        let dim = x.len();
        let d = |k: usize, c: f64| wrap(x[k] - c, self.size[k], self.periodic[k]);
        self.obstacles.iter().any(|o| match o {
            Obstacle::Box { min, max } => (0..dim).all(|k| x[k] >= min[k] && x[k] <= max[k]),
            Obstacle::Sphere { center, radius } => {
                (0..dim).map(|k| d(k, center[k]).powi(2)).sum::<f64>() <= radius * radius
            }
            Obstacle::Cylinder {
                center,
                radius,
                axis,
            } => {
                (0..dim)
                    .filter(|k| k != axis)
                    .map(|k| d(k, center[k]).powi(2))
                    .sum::<f64>()
                    <= radius * radius
            }
            Obstacle::CylinderArray {
                arrangement,
                solid_fraction,
                axis,
            } => {
                let (a, b) = cross_axes(dim, *axis);
                let (la, lb) = (self.size[a], self.size[b]);
                let area = la * lb;
                let pi = std::f64::consts::PI;
                match arrangement {
                    Arrangement::Square => {
                        let r2 = solid_fraction * area / pi;
                        d(a, 0.5 * la).powi(2) + d(b, 0.5 * lb).powi(2) <= r2
                    }
                    Arrangement::Hexagonal => {
                        let r2 = solid_fraction * area / (2.0 * pi);
                        d(a, 0.0).powi(2) + d(b, 0.0).powi(2) <= r2
                            || d(a, 0.5 * la).powi(2) + d(b, 0.5 * lb).powi(2) <= r2
                    }
                }
            }
            Obstacle::Mesh(m) => dim == 3 && m.contains([x[0], x[1], x[2]]),
            Obstacle::Voxels(v) => v.is_solid(x, &self.size),
        })
    }
}

/// Fills the cell with particles on a lattice of nodes `x_k = (i + 1/2) dp_k`.
///
/// Nodes inside an obstacle, and the `ceil(2h/dp)` layers outside the box on non-periodic axes,
/// are solid: `ParticleKind::Wall`. A solid node farther than the kernel support `2h` from every
/// fluid node (periodic distance) is dropped: it would never enter a fluid particle's sum.
/// Every particle gets density `rho`, mass `rho prod_k dp_k` and smoothing length
/// `h = smoothing_ratio * dp` (dp = the target spacing).
pub fn build_cell<const D: usize>(cell: &CellSpec) -> Result<CellParticles<D>, UnitCellError> {
    cell.validate(D)?;
    let h = cell.smoothing_ratio * cell.spacing;
    let support = 2.0 * h;
    let mut n = [0usize; D];
    let mut dp = [0.0; D];
    let mut lo = [0i64; D];
    let mut count = [0usize; D];
    for k in 0..D {
        n[k] = (cell.size[k] / cell.spacing).round().max(1.0) as usize;
        dp[k] = cell.size[k] / n[k] as f64;
        let layers = if cell.periodic[k] {
            0
        } else {
            (support / dp[k] - 1e-9).ceil() as i64
        };
        lo[k] = -layers;
        count[k] = n[k] + 2 * layers as usize;
    }
    let total: usize = count.iter().product();
    if total > 50_000_000 {
        return Err(UnitCellError::InvalidCell(format!(
            "the lattice would hold {total} nodes (more than 5e7): use a coarser spacing"
        )));
    }
    let index = |flat: usize| -> [i64; D] {
        let mut r = flat;
        let mut idx = [0i64; D];
        for k in 0..D {
            idx[k] = (r % count[k]) as i64 + lo[k];
            r /= count[k];
        }
        idx
    };
    let position = |idx: &[i64; D]| -> SVector<f64, D> {
        SVector::<f64, D>::from_fn(|k, _| (idx[k] as f64 + 0.5) * dp[k])
    };
    // Classification (parallel: STL winding numbers are costly).
    let solid: Vec<bool> = (0..total)
        .into_par_iter()
        .map(|f| {
            let idx = index(f);
            let outside = (0..D).any(|k| idx[k] < 0 || idx[k] >= n[k] as i64);
            outside || cell.is_solid(position(&idx).as_slice())
        })
        .collect();
    let flat = |idx: &[i64; D]| -> Option<usize> {
        let mut f = 0usize;
        let mut stride = 1usize;
        for k in 0..D {
            let mut i = idx[k] - lo[k];
            if cell.periodic[k] {
                i = i.rem_euclid(count[k] as i64);
            } else if i < 0 || i >= count[k] as i64 {
                return None;
            }
            f += i as usize * stride;
            stride *= count[k];
        }
        Some(f)
    };
    let reach: [i64; D] = std::array::from_fn(|k| (support / dp[k] + 1e-9).floor() as i64);
    let offsets: Vec<[i64; D]> = {
        let mut v = Vec::new();
        let span: [usize; D] = std::array::from_fn(|k| (2 * reach[k] + 1) as usize);
        let m: usize = span.iter().product();
        for f in 0..m {
            let mut r = f;
            let mut o = [0i64; D];
            let mut d2 = 0.0;
            for k in 0..D {
                o[k] = (r % span[k]) as i64 - reach[k];
                r /= span[k];
                d2 += (o[k] as f64 * dp[k]).powi(2);
            }
            if d2 <= support * support * (1.0 + 1e-12) {
                v.push(o);
            }
        }
        v
    };
    let keep: Vec<bool> = (0..total)
        .into_par_iter()
        .map(|f| {
            if !solid[f] {
                return true;
            }
            let idx = index(f);
            offsets.iter().any(|o| {
                let j: [i64; D] = std::array::from_fn(|k| idx[k] + o[k]);
                flat(&j).is_some_and(|g| !solid[g])
            })
        })
        .collect();
    let volume: f64 = dp.iter().product();
    let mass = cell.density * volume;
    let mut particles = Particles::<D>::with_capacity(total);
    let (mut fluid, mut wall, mut dropped, mut inside) = (0usize, 0usize, 0usize, 0usize);
    for f in 0..total {
        let idx = index(f);
        let in_box = (0..D).all(|k| idx[k] >= 0 && idx[k] < n[k] as i64);
        if in_box {
            inside += 1;
        }
        if !keep[f] {
            dropped += 1;
            continue;
        }
        let kind = if solid[f] {
            wall += 1;
            ParticleKind::Wall
        } else {
            fluid += 1;
            ParticleKind::Fluid
        };
        particles.push(
            kind,
            position(&idx),
            SVector::zeros(),
            cell.density,
            mass,
            h,
        );
    }
    if fluid == 0 {
        return Err(UnitCellError::InvalidCell(
            "the obstacles fill the whole cell: no fluid particle".into(),
        ));
    }
    let periodic = std::array::from_fn(|k| cell.periodic[k].then_some((0.0, cell.size[k])));
    Ok(CellParticles {
        particles,
        periodic,
        spacing: dp,
        smoothing_length: h,
        fluid_fraction: fluid as f64 / inside as f64,
        fluid_count: fluid,
        wall_count: wall,
        dropped_count: dropped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duct_walls_and_fraction() {
        let mut c = CellSpec::new(vec![1.0, 2.0, 4.0], 0.2, 1.0, 1.0);
        c.periodic = vec![false, false, true];
        let p = build_cell::<3>(&c).unwrap();
        assert_eq!(p.fluid_count, 5 * 10 * 20);
        assert_eq!(p.fluid_fraction, 1.0);
        // 2h = 0.52 -> 3 layers: (11 x 16 - 5 x 10) x 20 nodes, corner nodes beyond 2h dropped.
        assert_eq!(p.wall_count + p.dropped_count, (11 * 16 - 50) * 20);
        assert!(p.dropped_count > 0);
    }

    #[test]
    fn square_array_solid_fraction_and_dropping() {
        let c = CellSpec::cylinder_array_2d(Arrangement::Square, 0.4, 1.0, 80, 1.0, 1.0);
        let p = build_cell::<2>(&c).unwrap();
        // Staircase disc: fraction within 1 % of the target.
        assert!(
            (1.0 - p.fluid_fraction - 0.4).abs() < 0.004,
            "{}",
            p.fluid_fraction
        );
        // Kept wall nodes lie within 2h of a fluid node; dropped solid nodes do not.
        let (n, dp, h2) = (80usize, 1.0 / 80.0, 2.0 * 1.3 / 80.0);
        let fluid: Vec<_> = (0..p.particles.len())
            .filter(|&i| p.particles.kind[i] == ParticleKind::Fluid)
            .map(|i| p.particles.position[i])
            .collect();
        let near = |x: &SVector<f64, 2>| {
            fluid.iter().any(|f| {
                let d = SVector::<f64, 2>::from_fn(|k, _| wrap(x[k] - f[k], 1.0, true));
                d.norm() <= h2 * (1.0 + 1e-9)
            })
        };
        let mut kept = 0;
        for j in 0..n {
            for i in 0..n {
                let x = SVector::<f64, 2>::new((i as f64 + 0.5) * dp, (j as f64 + 0.5) * dp);
                if c.is_solid(x.as_slice()) {
                    if near(&x) {
                        kept += 1;
                    } else {
                        assert!(!p.particles.position.iter().any(|y| (y - x).norm() < 1e-12));
                    }
                }
            }
        }
        assert_eq!(kept, p.wall_count);
        assert!(p.dropped_count > 0);
        assert_eq!(kept + p.dropped_count, n * n - p.fluid_count);
    }

    #[test]
    fn hexagonal_array_fraction() {
        let c = CellSpec::cylinder_array_2d(Arrangement::Hexagonal, 0.6, 1.0, 60, 1.0, 1.0);
        let p = build_cell::<2>(&c).unwrap();
        assert!(
            (1.0 - p.fluid_fraction - 0.6).abs() < 0.006,
            "{}",
            p.fluid_fraction
        );
    }

    #[test]
    fn bad_cells_are_errors() {
        let mut c = CellSpec::new(vec![1.0, 1.0], 0.1, 1.0, 1.0);
        assert!(build_cell::<3>(&c).is_err());
        c.obstacles.push(Obstacle::Box {
            min: vec![-1.0, -1.0],
            max: vec![2.0, 2.0],
        });
        let e = build_cell::<2>(&c).unwrap_err();
        assert!(e.to_string().contains("no fluid"));
        c.obstacles[0] = Obstacle::CylinderArray {
            arrangement: Arrangement::Hexagonal,
            solid_fraction: 0.3,
            axis: 2,
        };
        assert!(build_cell::<2>(&c)
            .unwrap_err()
            .to_string()
            .contains("size[1]"));
    }
}
