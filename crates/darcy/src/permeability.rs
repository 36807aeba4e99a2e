//! Permeability tensors (m^2) from principal values and fibre orientation angles.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A symmetric permeability tensor in the global frame, m^2.
pub type PermeabilityTensor = [[f64; 3]; 3];

/// Isotropic in-plane/in-volume permeability `K I` (m^2).
pub fn isotropic(k: f64) -> PermeabilityTensor {
    [[k, 0.0, 0.0], [0.0, k, 0.0], [0.0, 0.0, k]]
}

/// In-plane (x-y) orthotropic permeability: principal values `k1` along the fibre direction at
/// angle `angle` (rad, from the x axis, counter-clockwise) and `k2` across it, m^2.
/// `K = R diag(k1, k2) R^T`; the out-of-plane component is 0 (unused by surface elements).
pub fn from_principal_2d(k1: f64, k2: f64, angle: f64) -> PermeabilityTensor {
    let (s, c) = angle.sin_cos();
    let kxx = k1 * c * c + k2 * s * s;
    let kyy = k1 * s * s + k2 * c * c;
    let kxy = (k1 - k2) * s * c;
    [[kxx, kxy, 0.0], [kxy, kyy, 0.0], [0.0, 0.0, 0.0]]
}

/// 3D orthotropic permeability from principal values `k = [k1, k2, k3]` (m^2) and the
/// orientation of the principal axes given by intrinsic z-y-x (yaw, pitch, roll) angles in rad:
/// `K = R diag(k) R^T`, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn from_principal_3d(k: [f64; 3], angles: [f64; 3]) -> PermeabilityTensor {
    let r = Rotation3::from_euler_angles(angles[2], angles[1], angles[0]);
    let d = Matrix3::from_diagonal(&Vector3::new(k[0], k[1], k[2]));
    let m = r.matrix() * d * r.matrix().transpose();
    to_array(&m)
}

/// `R K R^T`: the tensor seen in a frame rotated by `rotation` (row-major 3x3 orthogonal).
pub fn rotate(k: &PermeabilityTensor, rotation: &[[f64; 3]; 3]) -> PermeabilityTensor {
    let r = Matrix3::from_fn(|i, j| rotation[i][j]);
    let km = Matrix3::from_fn(|i, j| k[i][j]);
    to_array(&(r * km * r.transpose()))
}

fn to_array(m: &Matrix3<f64>) -> PermeabilityTensor {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    out
}

/// Checks that the `dim` x `dim` leading block of `k` is symmetric positive definite; returns a
/// description of the failure otherwise.
pub(crate) fn check_spd(k: &PermeabilityTensor, dim: usize) -> Result<(), String> {
    let scale = (0..dim).map(|i| k[i][i].abs()).fold(0.0, f64::max);
    if !k.iter().flatten().all(|v| v.is_finite()) {
        return Err("non-finite component".into());
    }
    for i in 0..dim {
        for j in 0..i {
            if (k[i][j] - k[j][i]).abs() > 1e-9 * scale {
                return Err(format!(
                    "K[{i}][{j}] = {:e} != K[{j}][{i}] = {:e}",
                    k[i][j], k[j][i]
                ));
            }
        }
    }
    // Sylvester's criterion on leading minors.
    let m1 = k[0][0];
    let m2 = k[0][0] * k[1][1] - k[0][1] * k[1][0];
    let tol = 1e-12;
    if !(m1 > 0.0) {
        return Err(format!("leading minor 1 = {m1:e} m^2, expected > 0"));
    }
    if !(m2 > tol * scale * scale) {
        return Err(format!("leading minor 2 = {m2:e} m^4, expected > 0"));
    }
    if dim == 3 {
        let m = Matrix3::from_fn(|i, j| k[i][j]);
        let m3 = m.determinant();
        if !(m3 > tol * scale * scale * scale) {
            return Err(format!("determinant = {m3:e} m^6, expected > 0"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_2d_eigen() {
        let k = from_principal_2d(4.0, 1.0, 30f64.to_radians());
        // Fibre direction is an eigenvector with eigenvalue 4.
        let (s, c) = 30f64.to_radians().sin_cos();
        let v = [k[0][0] * c + k[0][1] * s, k[1][0] * c + k[1][1] * s];
        assert!((v[0] - 4.0 * c).abs() < 1e-14 && (v[1] - 4.0 * s).abs() < 1e-14);
        assert!(check_spd(&k, 2).is_ok());
        assert!(check_spd(&k, 3).is_err());
    }

    #[test]
    fn principal_3d_trace_and_spd() {
        let k = from_principal_3d([3.0, 2.0, 1.0], [0.3, 0.2, 0.1]);
        assert!((k[0][0] + k[1][1] + k[2][2] - 6.0).abs() < 1e-13);
        assert!(check_spd(&k, 3).is_ok());
        let bad = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(check_spd(&bad, 2).is_err());
    }
}
