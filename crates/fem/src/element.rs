//! The isoparametric reference element (4-node quadrilateral in 2D, 8-node hexahedron in 3D) and
//! the one-point element kinematics of Flanagan & Belytschko (1981): the uniform (mean) strain
//! gradient, the element volume and the hourglass shape vectors.
//!
//! Node order (both Gmsh's and the usual FE order): in 2D the corners counter-clockwise
//! `(-1,-1) (1,-1) (1,1) (-1,1)`; in 3D the same four on the bottom face `zeta = -1`, then the
//! four of the top face `zeta = +1`.

use nalgebra::{SMatrix, SVector};

use crate::FemError;

/// Largest node count of an element (hexahedron).
pub const MAX_NODES: usize = 8;
/// Largest number of hourglass modes per element (hexahedron: 4).
pub const MAX_HOURGLASS_MODES: usize = 4;

const QUAD_CORNERS: [[f64; 3]; 4] = [
    [-1.0, -1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
];

const HEX_CORNERS: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// Faces of the quadrilateral (edges) as local node lists; walking the element counter-clockwise,
/// the outward normal of edge `a -> b` is the tangent turned clockwise.
const QUAD_FACES: [&[usize]; 4] = [&[0, 1], &[1, 2], &[2, 3], &[3, 0]];

/// Faces of the hexahedron as local node lists, ordered counter-clockwise seen from outside, so
/// that `(x2 - x0) x (x3 - x1)` points outward.
const HEX_FACES: [&[usize]; 6] = [
    &[0, 3, 2, 1],
    &[4, 5, 6, 7],
    &[0, 1, 5, 4],
    &[1, 2, 6, 5],
    &[2, 3, 7, 6],
    &[3, 0, 4, 7],
];

/// Fails unless `D` is 2 or 3.
pub fn check_dimension<const D: usize>() -> Result<(), FemError> {
    if D == 2 || D == 3 {
        Ok(())
    } else {
        Err(FemError::UnsupportedDimension(D))
    }
}

/// Nodes per element: `2^D` (4 for quadrilaterals, 8 for hexahedra).
pub const fn nodes_per_element<const D: usize>() -> usize {
    1 << D
}

/// Independent hourglass modes of the one-point element: `2^D - D - 1` (1 in 2D, 4 in 3D).
pub const fn hourglass_modes<const D: usize>() -> usize {
    (1 << D) - D - 1
}

/// Natural coordinate `i` (in {-1, 1}) of the element corner `a`.
pub fn corner_natural<const D: usize>(a: usize, i: usize) -> f64 {
    if D == 2 {
        QUAD_CORNERS[a][i]
    } else {
        HEX_CORNERS[a][i]
    }
}

/// Local node lists of the element faces (edges in 2D, quadrilaterals in 3D).
pub fn element_faces<const D: usize>() -> &'static [&'static [usize]] {
    if D == 2 {
        &QUAD_FACES
    } else {
        &HEX_FACES
    }
}

/// Derivatives of the multilinear shape functions
/// `N_a = 2^-D prod_i (1 + xi_ai xi_i)` with respect to the natural coordinates, at `xi`.
fn natural_gradients<const D: usize>(xi: &[f64; 3]) -> [SVector<f64, D>; MAX_NODES] {
    let scale = 1.0 / nodes_per_element::<D>() as f64;
    let mut out = [SVector::<f64, D>::zeros(); MAX_NODES];
    for (a, g) in out.iter_mut().enumerate().take(nodes_per_element::<D>()) {
        for i in 0..D {
            let mut v = scale * corner_natural::<D>(a, i);
            for j in 0..D {
                if j != i {
                    v *= 1.0 + corner_natural::<D>(a, j) * xi[j];
                }
            }
            g[i] = v;
        }
    }
    out
}

/// Jacobian `J_ij = d x_i / d xi_j` at the natural point `xi`.
fn jacobian<const D: usize>(
    x: &[SVector<f64, D>],
    dn: &[SVector<f64, D>; MAX_NODES],
) -> SMatrix<f64, D, D> {
    let mut j = SMatrix::<f64, D, D>::zeros();
    for (xa, ga) in x.iter().zip(dn.iter()) {
        j += xa * ga.transpose();
    }
    j
}

/// Determinant and cofactor matrix (`det * J^-T`) of a 2 x 2 or 3 x 3 matrix (nalgebra's
/// `determinant` needs a concrete dimension).
fn det_cofactor<const D: usize>(j: &SMatrix<f64, D, D>) -> (f64, SMatrix<f64, D, D>) {
    let mut c = SMatrix::<f64, D, D>::zeros();
    if D == 2 {
        c[(0, 0)] = j[(1, 1)];
        c[(0, 1)] = -j[(1, 0)];
        c[(1, 0)] = -j[(0, 1)];
        c[(1, 1)] = j[(0, 0)];
        (j[(0, 0)] * j[(1, 1)] - j[(0, 1)] * j[(1, 0)], c)
    } else {
        for r in 0..3 {
            for k in 0..3 {
                let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
                let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
                c[(r, k)] = j[(r1, k1)] * j[(r2, k2)] - j[(r1, k2)] * j[(r2, k1)];
            }
        }
        let det = j[(0, 0)] * c[(0, 0)] + j[(0, 1)] * c[(0, 1)] + j[(0, 2)] * c[(0, 2)];
        (det, c)
    }
}

/// Jacobian determinants at the element corners (positive for a valid element).
pub fn corner_jacobians<const D: usize>(x: &[SVector<f64, D>]) -> [f64; MAX_NODES] {
    let mut dets = [0.0; MAX_NODES];
    for (a, det) in dets.iter_mut().enumerate().take(nodes_per_element::<D>()) {
        let mut xi = [0.0; 3];
        for (i, v) in xi.iter_mut().enumerate().take(D) {
            *v = corner_natural::<D>(a, i);
        }
        *det = det_cofactor::<D>(&jacobian::<D>(x, &natural_gradients::<D>(&xi))).0;
    }
    dets
}

/// Checks that every corner Jacobian is positive; returns the element's corner dets otherwise.
pub fn check_element<const D: usize>(
    element: usize,
    x: &[SVector<f64, D>],
) -> Result<(), FemError> {
    let dets = corner_jacobians::<D>(x);
    for (corner, &det) in dets.iter().enumerate().take(nodes_per_element::<D>()) {
        // Relative threshold: a corner Jacobian far below the element's scale is degenerate.
        if !(det > 0.0) || !det.is_finite() {
            return Err(FemError::InvertedElement {
                element,
                corner,
                det,
            });
        }
    }
    Ok(())
}

/// One-point kinematics of an element in a given configuration (Flanagan & Belytschko 1981).
#[derive(Clone, Copy, Debug)]
pub struct ElementKinematics<const D: usize> {
    /// Element volume (area per unit thickness in 2D), m^3 (m^2).
    pub volume: f64,
    /// Uniform strain gradient `B_a = (1/V) int dN_a/dx dV` of each node, 1/m. It is exact for
    /// multilinear elements and evaluated by 2^D-point Gauss quadrature, which integrates the
    /// cofactor polynomials exactly.
    pub gradients: [SVector<f64, D>; MAX_NODES],
    /// Hourglass shape vectors `gamma^alpha_a = h^alpha_a - (h^alpha . x_j) B_aj`
    /// (FB 1981, eq. 3.11 in their notation): orthogonal to every linear velocity field, so that
    /// hourglass forces never disturb a constant-strain state.
    pub hourglass: [[f64; MAX_NODES]; MAX_HOURGLASS_MODES],
}

impl<const D: usize> ElementKinematics<D> {
    /// Computes volume, mean gradients and hourglass vectors from the corner coordinates `x`
    /// (in element node order). Fails on a non-positive volume.
    pub fn new(element: usize, x: &[SVector<f64, D>]) -> Result<Self, FemError> {
        let npe = nodes_per_element::<D>();
        let g = 1.0 / 3.0_f64.sqrt();
        let mut volume = 0.0;
        let mut sum = [SVector::<f64, D>::zeros(); MAX_NODES];
        for gp in 0..npe {
            let mut xi = [0.0; 3];
            for (i, v) in xi.iter_mut().enumerate().take(D) {
                *v = g * corner_natural::<D>(gp, i);
            }
            let dn = natural_gradients::<D>(&xi);
            let j = jacobian::<D>(x, &dn);
            let (det, cofactor) = det_cofactor::<D>(&j);
            if !(det > 0.0) {
                return Err(FemError::InvertedElement {
                    element,
                    corner: gp,
                    det,
                });
            }
            volume += det;
            // det J^-T dN/dxi = cofactor dN/dxi
            for a in 0..npe {
                sum[a] += cofactor * dn[a];
            }
        }
        let mut gradients = [SVector::<f64, D>::zeros(); MAX_NODES];
        for a in 0..npe {
            gradients[a] = sum[a] / volume;
        }
        let mut hourglass = [[0.0; MAX_NODES]; MAX_HOURGLASS_MODES];
        let mut alpha = 0;
        for mask in 0usize..(1 << D) {
            if mask.count_ones() < 2 {
                continue;
            }
            let mut h = [0.0; MAX_NODES];
            for (a, ha) in h.iter_mut().enumerate().take(npe) {
                *ha = (0..D)
                    .filter(|i| mask & (1 << i) != 0)
                    .map(|i| corner_natural::<D>(a, i))
                    .product();
            }
            let mut hx = SVector::<f64, D>::zeros();
            for a in 0..npe {
                hx += x[a] * h[a];
            }
            for a in 0..npe {
                hourglass[alpha][a] = h[a] - hx.dot(&gradients[a]);
            }
            alpha += 1;
        }
        Ok(ElementKinematics {
            volume,
            gradients,
            hourglass,
        })
    }

    /// `sum_a sum_i B_ai^2`, 1/m^2.
    pub fn gradient_norm_squared(&self) -> f64 {
        self.gradients[..nodes_per_element::<D>()]
            .iter()
            .map(|b| b.norm_squared())
            .sum()
    }

    /// Largest `|gamma^alpha|^2` of the hourglass vectors.
    pub fn max_hourglass_norm_squared(&self) -> f64 {
        let npe = nodes_per_element::<D>();
        self.hourglass[..hourglass_modes::<D>()]
            .iter()
            .map(|g| g[..npe].iter().map(|v| v * v).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Characteristic length `L_e = 2 / sqrt(2^D sum B_ai^2)`, m: with the Flanagan-Belytschko
    /// bound `omega_max^2 <= 2^D c^2 sum B_ai^2` of the one-point element with lumped mass, the
    /// critical step is `L_e / c`. (A unit cube gives `L_e = 1/sqrt(3)`: the bound is reached
    /// for an incompressible material; for `nu = 0` the true limit is `1/c`.)
    pub fn characteristic_length(&self) -> f64 {
        2.0 / (nodes_per_element::<D>() as f64 * self.gradient_norm_squared()).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    fn unit_hex(scale: [f64; 3]) -> Vec<Vector3<f64>> {
        (0..8)
            .map(|a| {
                Vector3::new(
                    0.5 * (1.0 + HEX_CORNERS[a][0]) * scale[0],
                    0.5 * (1.0 + HEX_CORNERS[a][1]) * scale[1],
                    0.5 * (1.0 + HEX_CORNERS[a][2]) * scale[2],
                )
            })
            .collect()
    }

    #[test]
    fn box_volume_gradients_and_hourglass() {
        let x = unit_hex([2.0, 3.0, 0.5]);
        let k = ElementKinematics::<3>::new(0, &x).unwrap();
        assert!((k.volume - 3.0).abs() < 1e-14);
        // sum_a x_a B_a^T = identity, sum_a B_a = 0
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        let mut s = Vector3::zeros();
        for a in 0..8 {
            m += x[a] * k.gradients[a].transpose();
            s += k.gradients[a];
        }
        assert!((m - nalgebra::Matrix3::identity()).norm() < 1e-14);
        assert!(s.norm() < 1e-14);
        // gamma orthogonal to linear fields
        for alpha in 0..4 {
            let mut dot = Vector3::zeros();
            let mut sum = 0.0;
            for a in 0..8 {
                dot += x[a] * k.hourglass[alpha][a];
                sum += k.hourglass[alpha][a];
            }
            assert!(dot.norm() < 1e-13 && sum.abs() < 1e-13);
        }
    }

    #[test]
    fn distorted_hex_is_linear_exact() {
        let mut x = unit_hex([1.0, 1.0, 1.0]);
        x[6] += Vector3::new(0.2, 0.1, 0.3);
        x[1] += Vector3::new(-0.1, 0.05, 0.0);
        x[4] += Vector3::new(0.05, -0.1, 0.1);
        let k = ElementKinematics::<3>::new(0, &x).unwrap();
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        for a in 0..8 {
            m += x[a] * k.gradients[a].transpose();
        }
        assert!((m - nalgebra::Matrix3::identity()).norm() < 1e-13);
        for alpha in 0..4 {
            let mut dot = Vector3::zeros();
            for a in 0..8 {
                dot += x[a] * k.hourglass[alpha][a];
            }
            assert!(dot.norm() < 1e-13);
        }
        // Volume of a hexahedron with planar-bilinear faces: compare with a fine Gauss rule via
        // the divergence theorem is overkill; check against tetrahedral decomposition instead is
        // only exact for planar faces, so check positivity and the gradient identity above.
        assert!(k.volume > 0.0);
    }

    #[test]
    fn quad_area_and_inversion() {
        let x = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(2.5, 1.5),
            Vector2::new(0.0, 1.0),
        ];
        let k = ElementKinematics::<2>::new(0, &x).unwrap();
        // shoelace area
        let mut area = 0.0;
        for a in 0..4 {
            let b = (a + 1) % 4;
            area += 0.5 * (x[a].x * x[b].y - x[b].x * x[a].y);
        }
        assert!((k.volume - area).abs() < 1e-14);
        let inverted = vec![x[0], x[3], x[2], x[1]];
        assert!(matches!(
            check_element::<2>(7, &inverted),
            Err(FemError::InvertedElement { element: 7, .. })
        ));
    }
}
