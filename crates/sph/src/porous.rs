//! Porous media seen by the particles (paper sections 2.1, 3.3 and 4.2).
//!
//! A [`PorousMedium`] gives the porosity `phi` (fluid volume fraction, 0 < phi <= 1) and the
//! inverse permeability tensor `K^-1` (1/m^2) at any point; open space is `phi = 1`,
//! `K^-1 = 0`. The simulation samples the medium at every particle position each step
//! (`Particles::porosity`, `Particles::inverse_permeability`) and uses them in the
//! apparent-density equations 13-14 / 20-22.

use crate::grid::{Groups, NeighbourGrid};
use crate::kernel::{Kernel, SUPPORT_FACTOR};
use crate::particles::{ParticleKind, Particles};
use crate::SphError;
use nalgebra::{DMatrix, SMatrix, SVector};

/// Porosity and inverse permeability at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PorousProperties<const D: usize> {
    /// Porosity phi (fluid volume fraction), 0 < phi <= 1 (1 in open space).
    pub porosity: f64,
    /// Inverse permeability K^-1 (1/m^2), symmetric positive semi-definite; zero in open space.
    pub inverse_permeability: SMatrix<f64, D, D>,
}

impl<const D: usize> PorousProperties<D> {
    /// Open space: phi = 1, K^-1 = 0.
    pub fn open() -> Self {
        Self {
            porosity: 1.0,
            inverse_permeability: SMatrix::zeros(),
        }
    }

    /// Properties from the porosity `phi` and the permeability tensor `K` (m^2), which must be
    /// symmetric positive definite (the error lists its eigenvalues otherwise).
    pub fn from_permeability(
        porosity: f64,
        permeability: SMatrix<f64, D, D>,
    ) -> Result<Self, SphError> {
        check_porosity(porosity)?;
        if permeability.iter().any(|k| !k.is_finite()) {
            return Err(SphError::InvalidConfig(format!(
                "permeability must be finite, found {:?} m^2",
                permeability.as_slice()
            )));
        }
        let scale = permeability.abs().max();
        let asym = (permeability - permeability.transpose()).abs().max();
        if asym > 1e-12 * scale {
            return Err(SphError::InvalidConfig(format!(
                "permeability tensor must be symmetric, found K - K^T with largest entry {asym} m^2 (K = {:?} m^2, column-major)",
                permeability.as_slice()
            )));
        }
        let eig = eigenvalues(&permeability);
        if eig.iter().any(|&l| l <= 0.0) || scale == 0.0 {
            return Err(SphError::InvalidConfig(format!(
                "permeability tensor must be positive definite, found eigenvalues {eig:?} m^2"
            )));
        }
        let inverse = permeability.try_inverse().ok_or_else(|| {
            SphError::InvalidConfig(format!(
                "permeability tensor is singular (eigenvalues {eig:?} m^2)"
            ))
        })?;
        Ok(Self {
            porosity,
            inverse_permeability: (inverse + inverse.transpose()) * 0.5,
        })
    }

    /// Isotropic medium of permeability `k` (m^2).
    pub fn isotropic(porosity: f64, permeability: f64) -> Result<Self, SphError> {
        Self::from_permeability(porosity, SMatrix::identity() * permeability)
    }

    /// Properties from principal permeabilities `k_values` (m^2) and their orientation:
    /// `K = R diag(k) R^T`. 2D: `angles = [theta]`, the angle (rad) of the first principal axis
    /// from x, counter-clockwise. 3D: `angles = [a, b, c]`, intrinsic z-y-x Euler angles (rad),
    /// `R = Rz(a) Ry(b) Rx(c)`; the columns of R are the principal axes.
    pub fn principal(porosity: f64, k_values: [f64; D], angles: &[f64]) -> Result<Self, SphError> {
        let r = rotation::<D>(angles)?;
        let k = SMatrix::<f64, D, D>::from_diagonal(&SVector::from(k_values));
        let kt = r * k * r.transpose();
        Self::from_permeability(porosity, (kt + kt.transpose()) * 0.5)
    }

    /// Blend `(1 - t) self + t other` of porosity and inverse permeability (paper 4.2).
    pub fn lerp(&self, other: &Self, t: f64) -> Self {
        Self {
            porosity: self.porosity + (other.porosity - self.porosity) * t,
            inverse_permeability: self.inverse_permeability
                + (other.inverse_permeability - self.inverse_permeability) * t,
        }
    }

    /// Checks phi in (0, 1] and a finite K^-1.
    pub fn validate(&self) -> Result<(), SphError> {
        check_porosity(self.porosity)?;
        if self.inverse_permeability.iter().any(|k| !k.is_finite()) {
            return Err(SphError::InvalidConfig(format!(
                "inverse permeability must be finite, found {:?} 1/m^2",
                self.inverse_permeability.as_slice()
            )));
        }
        Ok(())
    }
}

fn check_porosity(phi: f64) -> Result<(), SphError> {
    if phi.is_finite() && phi > 0.0 && phi <= 1.0 {
        Ok(())
    } else {
        Err(SphError::InvalidConfig(format!(
            "porosity must be in (0, 1], found {phi}"
        )))
    }
}

/// Eigenvalues of a symmetric matrix (ascending).
fn eigenvalues<const D: usize>(m: &SMatrix<f64, D, D>) -> Vec<f64> {
    let dm = DMatrix::from_iterator(D, D, m.iter().copied());
    let mut e: Vec<f64> = dm.symmetric_eigenvalues().iter().copied().collect();
    e.sort_by(f64::total_cmp);
    e
}

/// Rotation matrix of [`PorousProperties::principal`].
fn rotation<const D: usize>(angles: &[f64]) -> Result<SMatrix<f64, D, D>, SphError> {
    let want = match D {
        1 => 0,
        2 => 1,
        _ => 3,
    };
    if angles.len() != want || angles.iter().any(|a| !a.is_finite()) {
        return Err(SphError::InvalidConfig(format!(
            "a {D}D principal orientation needs {want} finite angle(s), found {angles:?}"
        )));
    }
    let mut r = SMatrix::<f64, D, D>::identity();
    if D == 2 {
        let (s, c) = angles[0].sin_cos();
        r[(0, 0)] = c;
        r[(0, 1)] = -s;
        r[(1, 0)] = s;
        r[(1, 1)] = c;
    } else if D == 3 {
        let rz = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), angles[0]);
        let ry = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), angles[1]);
        let rx = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), angles[2]);
        let m = (rz * ry * rx).into_inner();
        for i in 0..3 {
            for j in 0..3 {
                r[(i, j)] = m[(i, j)];
            }
        }
    }
    Ok(r)
}

/// Drag acceleration `(phi^2 mu / eta) K^-1 u = (phi mu / rho) K^-1 u` (m/s^2) of resin of
/// density `rho = eta / phi` (kg/m^3) moving at `u` (m/s, microscopic) through a medium of
/// porosity `phi` and inverse permeability `inverse_permeability` (1/m^2) with the viscosity
/// `mu` (Pa s): the Darcy term of eq 14 / 21. In steady flow the pressure gradient balances it,
/// `grad p = rho (g - a_drag)` (Darcy's law `grad p = -phi mu K^-1 u`, `phi u` the superficial
/// velocity), which is what the Adami extrapolation of an inflow particle's pressure needs
/// besides gravity (paper 4.3: the inflow region moves the resin at the prescribed speed through
/// the preform of its exit, so the pressure behind the exit keeps rising at the Darcy gradient).
/// Zero for `rho <= 0` or a non-finite state.
pub(crate) fn drag_acceleration<const D: usize>(
    porosity: f64,
    inverse_permeability: &SMatrix<f64, D, D>,
    mu: f64,
    rho: f64,
    u: &SVector<f64, D>,
) -> SVector<f64, D> {
    let a = inverse_permeability * u * (porosity * mu / rho);
    if rho > 0.0 && a.iter().all(|x| x.is_finite()) {
        a
    } else {
        SVector::zeros()
    }
}

/// The pressure sum of eq 14 / 21 of one particle, kernel-normalised where its support is full
/// ([`crate::SphConfig::pressure_gradient_correction`]): `B_s^T g`, `g` the symmetric sum
/// (m/s^2), `B_s = I + s (B - I)`, `B = M^-1` the particle's kernel correction (`correction`,
/// dimensionless; identity where its support is too poor) and `s` rising linearly from 0 to 1
/// as the smallest diagonal entry of `M` goes from [`crate::config::PRESSURE_CORRECTION_WINDOW`]
/// `.0` to `.1`: a particle at a free surface (about 1/2) keeps the plain sum. `uniform` (0 to
/// 1, [`uniform_porosity_weight`]) scales `s` further: a particle whose support straddles a
/// porosity change (the 4.2 transition) keeps the plain sum.
pub(crate) fn corrected_pressure_sum<const D: usize>(
    correction: &SMatrix<f64, D, D>,
    g: &SVector<f64, D>,
    uniform: f64,
) -> SVector<f64, D> {
    let (none, full) = crate::config::PRESSURE_CORRECTION_WINDOW;
    let Some(m) = correction.try_inverse() else {
        return *g;
    };
    let lambda = (0..D).map(|i| m[(i, i)]).fold(f64::INFINITY, f64::min);
    let s = ((lambda - none) / (full - none)).clamp(0.0, 1.0) * uniform.clamp(0.0, 1.0);
    if s.is_nan() || s <= 0.0 {
        return *g;
    }
    let b = SMatrix::<f64, D, D>::identity() + (correction - SMatrix::<f64, D, D>::identity()) * s;
    b.transpose() * g
}

/// Porosity variation `sum_b V_b W_ab |phi_b - phi_a| / phi_a` (dimensionless) above which
/// [`crate::SphConfig::pressure_gradient_correction`] is off (see [`uniform_porosity_weight`]).
pub const PRESSURE_CORRECTION_POROSITY_VARIATION: f64 = 0.02;

/// Weight (0 to 1) of the pressure-gradient correction for a particle whose support holds the
/// porosity variation `variation = sum_b V_b W_ab |phi_b - phi_a| / phi_a`: 1 in a uniform
/// medium, falling linearly to 0 at [`PRESSURE_CORRECTION_POROSITY_VARIATION`]. Across a
/// porosity change the symmetric sum of eq 14 holds a zeroth-order dipole: for a uniform p,
/// `-phi_a sum_b m_b (p/eta_a^2 + p/eta_b^2) grad W` pushes the open side back and the porous
/// side forward by equal and opposite amounts (`p (eta_2 - eta_1)(eta_1 + eta_2) / (2 eta_1
/// eta_2)` per unit area on each side), a net zero only while both sides are summed alike.
/// Scaling the porous side by `B^T = M^-T` (M is 0.86-0.87 in the band of `porous/open_channel`,
/// whose particle volumes do not match their spacing) leaves a net force proportional to p,
/// which the flow balances by a pressure step at the border: that channel sat 76 Pa below the
/// preform's line at 1.25 kPa, 28 Pa with this weight (README, "The open channel's lag").
pub(crate) fn uniform_porosity_weight(variation: f64) -> f64 {
    if variation.is_finite() {
        (1.0 - variation / PRESSURE_CORRECTION_POROSITY_VARIATION).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// A porous medium: porosity and inverse permeability as a function of position.
///
/// `Debug` is required so that [`crate::SphConfig`] stays printable.
pub trait PorousMedium<const D: usize>: Send + Sync + std::fmt::Debug {
    /// Properties at the point `x` (m).
    fn properties(&self, x: &SVector<f64, D>) -> PorousProperties<D>;
}

/// The same properties everywhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uniform<const D: usize>(pub PorousProperties<D>);

impl<const D: usize> PorousMedium<D> for Uniform<D> {
    fn properties(&self, _x: &SVector<f64, D>) -> PorousProperties<D> {
        self.0
    }
}

/// Properties sampled on a regular background grid (node `i` at `origin + i * spacing`),
/// multilinearly interpolated; points outside the grid take the value of the nearest border
/// (the coordinates are clamped).
#[derive(Debug, Clone, PartialEq)]
pub struct PorousMap<const D: usize> {
    origin: SVector<f64, D>,
    spacing: f64,
    dims: [usize; D],
    porosity: Vec<f64>,
    inverse_permeability: Vec<SMatrix<f64, D, D>>,
}

/// Internal label of open space in [`PorousMap::from_regions`].
const OPEN: usize = usize::MAX;

impl<const D: usize> PorousMap<D> {
    /// A map from node values, node `(i0, i1, ..)` at flat index `i0 + dims0 (i1 + dims1 i2)`.
    pub fn new(
        origin: SVector<f64, D>,
        spacing: f64,
        dims: [usize; D],
        porosity: Vec<f64>,
        inverse_permeability: Vec<SMatrix<f64, D, D>>,
    ) -> Result<Self, SphError> {
        check_grid(&origin, spacing, &dims)?;
        let n: usize = dims.iter().product();
        if porosity.len() != n || inverse_permeability.len() != n {
            return Err(SphError::InvalidConfig(format!(
                "porous map of dims {dims:?} needs {n} node values, found {} porosities and {} inverse permeabilities",
                porosity.len(),
                inverse_permeability.len()
            )));
        }
        for (i, (&phi, kinv)) in porosity.iter().zip(&inverse_permeability).enumerate() {
            PorousProperties {
                porosity: phi,
                inverse_permeability: *kinv,
            }
            .validate()
            .map_err(|e| SphError::InvalidConfig(format!("porous map node {i}: {e}")))?;
        }
        Ok(Self {
            origin,
            spacing,
            dims,
            porosity,
            inverse_permeability,
        })
    }

    /// A map of labelled regions with the linear transition of paper section 4.2.
    ///
    /// `label_at(x)` names the region at `x` (`Some(i)`: `regions[i]`; `None`: open space,
    /// phi = 1, K^-1 = 0). Within `transition_width / 2` (m; one smoothing length recommended)
    /// of a border, phi and K^-1 blend linearly across the border: a node at distance `d` from
    /// the nearest border takes `f P_own + (1 - f) P_other`, `f = 1/2 + d / transition_width`
    /// (`P_other` the region across that border). The border is located by bisection of
    /// `label_at` between the node and the nearest node of another label within reach.
    /// `transition_width = 0` gives a step (smeared over one grid spacing by the interpolation).
    pub fn from_regions(
        origin: SVector<f64, D>,
        spacing: f64,
        dims: [usize; D],
        label_at: impl Fn(&SVector<f64, D>) -> Option<usize>,
        regions: &[PorousProperties<D>],
        transition_width: f64,
    ) -> Result<Self, SphError> {
        check_grid(&origin, spacing, &dims)?;
        if !(transition_width.is_finite() && transition_width >= 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "transition width must be finite and >= 0, found {transition_width} m"
            )));
        }
        for (i, r) in regions.iter().enumerate() {
            r.validate()
                .map_err(|e| SphError::InvalidConfig(format!("porous region {i}: {e}")))?;
        }
        let n: usize = dims.iter().product();
        let node = |flat: usize| -> SVector<f64, D> {
            let mut x = origin;
            let mut rest = flat;
            for k in 0..D {
                x[k] += (rest % dims[k]) as f64 * spacing;
                rest /= dims[k];
            }
            x
        };
        let mut labels = Vec::with_capacity(n);
        for i in 0..n {
            let l = label_at(&node(i)).unwrap_or(OPEN);
            if l != OPEN && l >= regions.len() {
                return Err(SphError::InvalidConfig(format!(
                    "label_at returned region {l} at {:?} m, but only {} regions are given",
                    node(i).as_slice(),
                    regions.len()
                )));
            }
            labels.push(l);
        }
        let props = |l: usize| {
            if l == OPEN {
                PorousProperties::open()
            } else {
                regions[l]
            }
        };
        let half = 0.5 * transition_width;
        let reach = (half / spacing).ceil() as i64 + 1;
        let mut porosity = Vec::with_capacity(n);
        let mut kinv = Vec::with_capacity(n);
        for i in 0..n {
            let own = labels[i];
            let x = node(i);
            let mut value = props(own);
            if half > 0.0 {
                // nearest node of another label within reach
                let mut best: Option<(f64, usize)> = None;
                let mut idx = [0i64; D];
                let mut rest = i;
                for k in 0..D {
                    idx[k] = (rest % dims[k]) as i64;
                    rest /= dims[k];
                }
                let side = (2 * reach + 1) as usize;
                let total = side.pow(D as u32);
                for c in 0..total {
                    let mut r = c;
                    let mut flat = 0usize;
                    let mut stride = 1usize;
                    let mut inside = true;
                    let mut d2 = 0.0;
                    for k in 0..D {
                        let o = (r % side) as i64 - reach;
                        r /= side;
                        let j = idx[k] + o;
                        if j < 0 || j >= dims[k] as i64 {
                            inside = false;
                            break;
                        }
                        flat += j as usize * stride;
                        stride *= dims[k];
                        d2 += (o * o) as f64;
                    }
                    if inside && labels[flat] != own && best.is_none_or(|(b, _)| d2 < b) {
                        best = Some((d2, flat));
                    }
                }
                if let Some((_, j)) = best {
                    let y = node(j);
                    // bisection for the first label change on [x, y]
                    let (mut a, mut b) = (0.0, 1.0);
                    for _ in 0..40 {
                        let m = 0.5 * (a + b);
                        if label_at(&(x + (y - x) * m)).unwrap_or(OPEN) == own {
                            a = m;
                        } else {
                            b = m;
                        }
                    }
                    let d = (y - x).norm() * 0.5 * (a + b);
                    if d < half {
                        let mut other = label_at(&(x + (y - x) * b)).unwrap_or(OPEN);
                        if other == own || (other != OPEN && other >= regions.len()) {
                            other = labels[j];
                        }
                        let f = 0.5 + d / transition_width;
                        value = props(other).lerp(&props(own), f);
                    }
                }
            }
            porosity.push(value.porosity);
            kinv.push(value.inverse_permeability);
        }
        Self::new(origin, spacing, dims, porosity, kinv)
    }

    /// Node spacing (m).
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// Nodes per axis.
    pub fn dims(&self) -> [usize; D] {
        self.dims
    }
}

fn check_grid<const D: usize>(
    origin: &SVector<f64, D>,
    spacing: f64,
    dims: &[usize; D],
) -> Result<(), SphError> {
    if origin.iter().any(|x| !x.is_finite()) || !(spacing.is_finite() && spacing > 0.0) {
        return Err(SphError::InvalidConfig(format!(
            "porous map needs a finite origin and a positive spacing, found {:?} m and {spacing} m",
            origin.as_slice()
        )));
    }
    if dims.iter().any(|&d| d < 2) {
        return Err(SphError::InvalidConfig(format!(
            "porous map needs at least 2 nodes per axis, found {dims:?}"
        )));
    }
    Ok(())
}

impl<const D: usize> PorousMedium<D> for PorousMap<D> {
    fn properties(&self, x: &SVector<f64, D>) -> PorousProperties<D> {
        let mut base = [0usize; D];
        let mut frac = [0.0f64; D];
        for k in 0..D {
            let s = ((x[k] - self.origin[k]) / self.spacing).clamp(0.0, (self.dims[k] - 1) as f64);
            let i = (s.floor() as usize).min(self.dims[k] - 2);
            base[k] = i;
            frac[k] = s - i as f64;
        }
        let mut phi = 0.0;
        let mut kinv = SMatrix::<f64, D, D>::zeros();
        for corner in 0..(1usize << D) {
            let mut w = 1.0;
            let mut flat = 0usize;
            let mut stride = 1usize;
            for k in 0..D {
                let bit = (corner >> k) & 1;
                w *= if bit == 1 { frac[k] } else { 1.0 - frac[k] };
                flat += (base[k] + bit) * stride;
                stride *= self.dims[k];
            }
            if w != 0.0 {
                phi += w * self.porosity[flat];
                kinv += self.inverse_permeability[flat] * w;
            }
        }
        PorousProperties {
            porosity: phi,
            inverse_permeability: kinv,
        }
    }
}

/// Support measure (smallest diagonal entry of `M_a`) below which
/// [`corrected_continuity_sum`] keeps the plain sum: a particle with less than 0.3 of a
/// support along some axis (spray, a corner of the front) is not corrected.
const MIN_SUPPORT: f64 = 0.3;

/// Floor of the support measure in the inverse: `B_a = (M_a + max(0, FLOOR - lambda) I)^-1`,
/// so that the correction at most about doubles the plain sum (a flat free surface, lambda
/// near 1/2, is corrected exactly; a sparser support is not over-expanded).
const FLOOR: f64 = 0.45;

/// The kernel-normalised continuity sum of particle `a` (kg m^-3 s^-1, eq 13 / 20 with a
/// first-order consistent gradient):
/// `sum_b m_b (u_a - u_b) . (B_a grad_a W_ab)`, `B_a = M_a^-1`,
/// `M_a = -sum_b (m_b / eta_b) r_ab (x) grad_a W_ab` (`r_ab = r_a - r_b`), over all neighbours
/// (walls and mirror ghosts included), with the velocities `velocity` (m/s, particle order,
/// ghosts included). Where the support is truncated (a free surface) the plain sum
/// underestimates the divergence by the missing fraction of M; B_a restores it (its inverse
/// regularised by [`FLOOR`]). `B_a = I` where some diagonal entry of `M_a` is below
/// [`MIN_SUPPORT`] or M_a is singular. With `XSPH`
/// also the eq 26 sum `sum_b m_b (u_b - u_a) W_ab / ((eta_a + eta_b)/2)` over the fluid
/// neighbours (m/s, before epsilon). `uniform_ih` > 0: every particle has the smoothing length
/// `1 / uniform_ih` (m).
pub(crate) fn corrected_continuity_sum<const D: usize, K: Kernel<D>, const XSPH: bool>(
    p: &Particles<D>,
    grid: &NeighbourGrid<D>,
    velocity: &[SVector<f64, D>],
    a: usize,
    kernel: K,
    uniform_ih: f64,
    window: (f64, f64),
) -> (f64, SVector<f64, D>) {
    let xa = p.position[a];
    let ha = p.smoothing_length[a];
    let ua = velocity[a];
    let eta_a = p.density[a];
    let support2 = SUPPORT_FACTOR * SUPPORT_FACTOR;
    let mut m = SMatrix::<f64, D, D>::zeros();
    let mut g = SMatrix::<f64, D, D>::zeros();
    let mut xsph = SVector::<f64, D>::zeros();
    grid.for_each_neighbour(&xa, ha, Groups::All, |b| {
        let r_ab = grid.separation(&xa, &p.position[b]);
        let r2 = r_ab.norm_squared();
        let ih = if uniform_ih > 0.0 {
            uniform_ih
        } else {
            2.0 / (ha + p.smoothing_length[b])
        };
        if r2 * ih * ih >= support2 || r2 == 0.0 {
            return;
        }
        let (w, f) = kernel.value_and_gradient_factor_inv(r2.sqrt(), ih);
        let grad = r_ab * f;
        let mb = p.mass[b];
        m -= r_ab * (grad * (mb / p.density[b])).transpose();
        g += (ua - velocity[b]) * (grad * mb).transpose();
        if XSPH && p.kind[b] == ParticleKind::Fluid {
            xsph += (velocity[b] - ua) * (2.0 * mb * w / (eta_a + p.density[b]));
        }
    });
    let lambda = (0..D).fold(f64::INFINITY, |l, i| l.min(m[(i, i)]));
    let (full, none) = window;
    let s = if none > full {
        ((none - lambda) / (none - full)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let shift = (FLOOR - lambda).max(0.0);
    let b_a = match (m + SMatrix::<f64, D, D>::identity() * shift).try_inverse() {
        Some(b) if lambda >= MIN_SUPPORT && s > 0.0 => {
            SMatrix::identity() + (b - SMatrix::identity()) * s
        }
        _ => SMatrix::identity(),
    };
    // sum_b m_b (u_a - u_b) . (B_a grad) = trace(G B_a^T), G = sum_b m_b (u_a - u_b) (x) grad
    let drho = (g * b_a.transpose()).trace();
    (drho, xsph)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    /// `M_a`, `B_a = M_a^-1` and the symmetric pressure sum `-sum_b V_b (p_a + p_b) grad_a W_ab`
    /// (unit density) of the particle at the origin of a square lattice (spacing 1, h = 1.3,
    /// Wendland C2) holding rows `i >= -4` and `i <= last` along x, pressure `p = 7 - 3 x + 2 y`.
    fn lattice_pressure_sum(last: i32) -> (Matrix2<f64>, Vector2<f64>) {
        let (kernel, ih) = (crate::WendlandC2, 1.0 / 1.3);
        let p = |x: &Vector2<f64>| 7.0 - 3.0 * x[0] + 2.0 * x[1];
        let (mut m, mut g) = (Matrix2::zeros(), Vector2::zeros());
        for i in -4..=last {
            for j in -4..=4 {
                let xb = Vector2::new(i as f64, j as f64);
                let r_ab = -xb;
                let r = r_ab.norm();
                if r == 0.0 || r * ih >= 2.0 {
                    continue;
                }
                let grad =
                    r_ab * <crate::WendlandC2 as Kernel<2>>::gradient_factor_inv(&kernel, r, ih);
                m -= r_ab * grad.transpose();
                g -= grad * (p(&Vector2::zeros()) + p(&xb));
            }
        }
        (m, g)
    }

    #[test]
    fn corrected_pressure_sum_is_exact_inside_a_lattice_and_plain_at_a_front() {
        // full support: the plain symmetric sum is M_xx = 0.974 of -grad p, the corrected exact
        let (m, g) = lattice_pressure_sum(4);
        let exact = Vector2::new(3.0, -2.0); // -grad p
        let b = m.try_inverse().unwrap();
        assert!((m[(0, 0)] - 0.9739).abs() < 1e-3, "M_xx {}", m[(0, 0)]);
        assert!((g[0] / exact[0] - m[(0, 0)]).abs() < 1e-12);
        let c = corrected_pressure_sum(&b, &g, 1.0);
        assert!((c - exact).norm() < 1e-12 * exact.norm(), "{c:?}");
        // a support straddling a porosity change: the plain sum, half-way between at half
        // the variation limit
        assert_eq!(corrected_pressure_sum(&b, &g, 0.0), g);
        let half = uniform_porosity_weight(0.5 * PRESSURE_CORRECTION_POROSITY_VARIATION);
        assert!((half - 0.5).abs() < 1e-12);
        let c = corrected_pressure_sum(&b, &g, half);
        let expected = (Matrix2::identity() + (b - Matrix2::identity()) * 0.5).transpose() * g;
        assert!((c - expected).norm() < 1e-12 * g.norm(), "{c:?}");
        assert_eq!(uniform_porosity_weight(0.0), 1.0);
        assert_eq!(
            uniform_porosity_weight(PRESSURE_CORRECTION_POROSITY_VARIATION),
            0.0
        );
        assert_eq!(uniform_porosity_weight(f64::NAN), 0.0);
        // the leading row of a front (no neighbours ahead): smallest diagonal of M about 1/2,
        // below the window: the plain sum (the free-surface condition) is kept
        let (m, g) = lattice_pressure_sum(0);
        assert!(m[(0, 0)] < crate::config::PRESSURE_CORRECTION_WINDOW.0);
        assert_eq!(
            corrected_pressure_sum(&m.try_inverse().unwrap(), &g, 1.0),
            g
        );
        // a singular correction leaves the sum alone
        assert_eq!(corrected_pressure_sum(&Matrix2::zeros(), &g, 1.0), g);
    }

    #[test]
    fn drag_acceleration_is_the_darcy_term() {
        // (phi mu / rho) K^-1 u: phi 0.5, mu 0.1 Pa s, rho 1000, K = 1e-7 m^2, u = 0.1 m/s
        let kinv = Matrix2::identity() * 1.0e7;
        let a = drag_acceleration(0.5, &kinv, 0.1, 1000.0, &Vector2::new(0.1, 0.0));
        assert!((a[0] - 50.0).abs() < 1e-12 && a[1] == 0.0, "{a:?}");
        // rho times it is the Darcy gradient mu u_superficial / K = 5e4 Pa/m
        assert!((1000.0 * a[0] - 0.1 * 0.05 / 1.0e-7).abs() < 1e-6);
        assert_eq!(
            drag_acceleration(0.5, &kinv, 0.1, 0.0, &Vector2::new(0.1, 0.0)),
            Vector2::zeros()
        );
    }

    #[test]
    fn principal_tensor_and_validation() {
        let p =
            PorousProperties::<2>::principal(0.5, [4e-10, 1e-10], &[30f64.to_radians()]).unwrap();
        let k = p.inverse_permeability.try_inverse().unwrap();
        let e1 = Vector2::new(30f64.to_radians().cos(), 30f64.to_radians().sin());
        assert!(((k * e1) - e1 * 4e-10).norm() < 1e-20);
        assert!(PorousProperties::<2>::from_permeability(1.5, Matrix2::identity()).is_err());
        let err = PorousProperties::<2>::from_permeability(0.5, Matrix2::new(1.0, 2.0, 2.0, 1.0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("eigenvalues"), "{err}");
        assert!(
            PorousProperties::<2>::from_permeability(0.5, Matrix2::new(1.0, 0.5, 0.0, 1.0))
                .is_err()
        );
        assert!(PorousProperties::<3>::principal(0.5, [1.0, 2.0, 3.0], &[0.1]).is_err());
        let p3 = PorousProperties::<3>::principal(0.5, [1.0, 2.0, 3.0], &[0.1, 0.2, 0.3]).unwrap();
        let k3 = p3.inverse_permeability.try_inverse().unwrap();
        assert!((k3.trace() - 6.0).abs() < 1e-12);
    }

    #[test]
    fn region_map_blends_linearly_across_the_border() {
        let porous = PorousProperties::<2>::isotropic(0.5, 1e-8).unwrap();
        let w = 0.2;
        let map = PorousMap::from_regions(
            Vector2::new(0.0, 0.0),
            0.01,
            [101, 5],
            |x| if x[0] >= 0.5 { Some(0) } else { None },
            &[porous],
            w,
        )
        .unwrap();
        for &x in &[0.3, 0.42, 0.45, 0.5, 0.53, 0.58, 0.7] {
            let phi = map.properties(&Vector2::new(x, 0.02)).porosity;
            let t = ((x - 0.5) / w + 0.5).clamp(0.0, 1.0);
            let want = 1.0 - 0.5 * t;
            assert!((phi - want).abs() < 1e-9, "x = {x}: {phi} vs {want}");
            let kinv = map.properties(&Vector2::new(x, 0.02)).inverse_permeability[(0, 0)];
            assert!((kinv - t * 1e8).abs() < 1e-9 * 1e8);
        }
        let step = PorousMap::from_regions(
            Vector2::zeros(),
            0.01,
            [101, 5],
            |x| if x[0] >= 0.5 { Some(0) } else { None },
            &[porous],
            0.0,
        )
        .unwrap();
        assert!((step.properties(&Vector2::new(0.49, 0.0)).porosity - 1.0).abs() < 1e-9);
        assert!((step.properties(&Vector2::new(0.5, 0.0)).porosity - 0.5).abs() < 1e-9);
    }
    /// A free surface: a lattice filling x <= 0 moving with u = (alpha x, 0) (div u = alpha).
    /// The plain continuity sum (eq 13) at the surface row sees half a support and returns about
    /// half of -eta alpha; the corrected one returns -eta alpha.
    #[test]
    fn corrected_continuity_restores_the_divergence_at_a_free_surface() {
        use crate::grid::GridLayout;
        use crate::kernel::WendlandC2;
        let (dp, eta, alpha) = (0.01, 500.0, 2.0);
        let h = 1.3 * dp;
        let mut p = Particles::<2>::new();
        let mut velocity = Vec::new();
        for i in 0..12 {
            for j in 0..24 {
                let x = Vector2::new(-(i as f64) * dp, j as f64 * dp);
                p.push(
                    ParticleKind::Fluid,
                    x,
                    Vector2::zeros(),
                    eta,
                    eta * dp * dp,
                    h,
                );
                velocity.push(Vector2::new(alpha * x[0], 0.0));
            }
        }
        let mut grid = NeighbourGrid::<2>::new();
        grid.build(
            &p.position,
            &p.smoothing_length,
            &p.kind,
            &GridLayout {
                support: SUPPORT_FACTOR * h,
                cells_per_support: 1,
                periodic: &[None, Some((0.0, 24.0 * dp))],
                bounds: None,
            },
        )
        .unwrap();
        let want = -eta * alpha;
        // particle (i, j) = (0, 12): the surface row; (6, 12): the interior
        let (surface, interior) = (12, 6 * 24 + 12);
        let sum = |a: usize, window| {
            corrected_continuity_sum::<2, _, false>(
                &p,
                &grid,
                &velocity,
                a,
                WendlandC2,
                1.0 / h,
                window,
            )
            .0
        };
        let plain = sum(surface, (-1.0, -0.5));
        let corrected = sum(surface, (0.75, 0.95));
        // an interior particle (full support) keeps the plain, pairwise-antisymmetric sum
        let inner = sum(interior, (0.75, 0.95));
        assert_eq!(inner, sum(interior, (-1.0, -0.5)));
        let e_plain = (plain - want).abs() / want.abs();
        let e_corr = (corrected - want).abs() / want.abs();
        assert!(e_plain > 0.3, "plain sum at the surface: {plain} vs {want}");
        assert!(
            e_corr < 1e-6,
            "corrected sum at the surface: {corrected} vs {want} ({e_corr})"
        );
    }
}
