//! Point-to-face projection without allocation (the hot loop of the contact search).
//!
//! Segments (2D) are projected exactly; bilinear quadrilaterals (3D) by Gauss-Newton iterations
//! on the natural coordinates `(s, t)`, unconstrained: the contact only uses feet of the
//! perpendicular that fall on the face (or on its edges), so no clamping is needed.

use nalgebra::SVector;

/// Tolerance on the natural coordinates (in [-1, 1]) of a foot that still counts as on the
/// face: feet on a shared edge belong to both faces.
pub const EDGE_TOLERANCE: f64 = 1e-9;

/// Foot of the perpendicular from a point onto a face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection<const D: usize> {
    /// Foot of the perpendicular (closest point when it lies on the face), m.
    pub foot: SVector<f64, D>,
    /// `(point - foot) . normal`, m: negative behind the face (inside the solid).
    pub signed_distance: f64,
    /// Outward unit normal at the foot.
    pub normal: SVector<f64, D>,
    /// Face shape functions at the foot (sum 1); entries past the face's node count are 0.
    pub weights: [f64; 4],
    /// Natural coordinates of the foot (only the first `D - 1` used).
    pub natural: [f64; 2],
    /// Whether the foot lies on the face, edges included (|natural| <= 1 + [`EDGE_TOLERANCE`]).
    pub on_face: bool,
}

const CORNERS: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];

fn cross<const D: usize>(a: &SVector<f64, D>, b: &SVector<f64, D>) -> SVector<f64, D> {
    let mut c = SVector::<f64, D>::zeros();
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
    c
}

/// Bilinear point, tangents d/ds, d/dt and shape functions at `(s, t)` (3D faces).
fn bilinear<const D: usize>(
    x: &[SVector<f64, D>; 4],
    s: f64,
    t: f64,
) -> (SVector<f64, D>, SVector<f64, D>, SVector<f64, D>, [f64; 4]) {
    let mut w = [0.0; 4];
    let mut p = SVector::<f64, D>::zeros();
    let mut ts = SVector::<f64, D>::zeros();
    let mut tt = SVector::<f64, D>::zeros();
    for a in 0..4 {
        let [ca, cb] = CORNERS[a];
        w[a] = 0.25 * (1.0 + ca * s) * (1.0 + cb * t);
        p += x[a] * w[a];
        ts += x[a] * (0.25 * ca * (1.0 + cb * t));
        tt += x[a] * (0.25 * cb * (1.0 + ca * s));
    }
    (p, ts, tt, w)
}

/// Projects `point` onto the face with corner positions `x` (the first 2 used in 2D, all 4 in
/// 3D; node order of [`crate::ContactSurface`]). Returns `None` for a degenerate face (zero
/// length or area) or non-finite data.
pub fn project<const D: usize>(
    x: &[SVector<f64, D>; 4],
    point: &SVector<f64, D>,
) -> Option<Projection<D>> {
    if D == 2 {
        let t = x[1] - x[0];
        let len2 = t.norm_squared();
        if !(len2 > 0.0 && len2.is_finite()) {
            return None;
        }
        let s = 2.0 * (point - x[0]).dot(&t) / len2 - 1.0;
        let weights = [0.5 * (1.0 - s), 0.5 * (1.0 + s), 0.0, 0.0];
        let foot = x[0] * weights[0] + x[1] * weights[1];
        let mut normal = SVector::<f64, D>::zeros();
        let inv = 1.0 / len2.sqrt();
        normal[0] = t[1] * inv;
        normal[1] = -t[0] * inv;
        let signed_distance = (point - foot).dot(&normal);
        if !(s.is_finite() && signed_distance.is_finite()) {
            return None;
        }
        return Some(Projection {
            foot,
            signed_distance,
            normal,
            weights,
            natural: [s, 0.0],
            on_face: s.abs() <= 1.0 + EDGE_TOLERANCE,
        });
    }
    let (mut s, mut t) = (0.0_f64, 0.0_f64);
    for _ in 0..25 {
        let (xp, ts, tt, _) = bilinear(x, s, t);
        let r = point - xp;
        let (a11, a12, a22) = (ts.dot(&ts), ts.dot(&tt), tt.dot(&tt));
        let (b1, b2) = (r.dot(&ts), r.dot(&tt));
        let det = a11 * a22 - a12 * a12;
        if !(det > 0.0 && det.is_finite()) {
            return None;
        }
        let ds = (b1 * a22 - b2 * a12) / det;
        let dt = (a11 * b2 - a12 * b1) / det;
        s += ds;
        t += dt;
        // far outside the face the foot is irrelevant: stop early
        if s.abs() > 3.0 || t.abs() > 3.0 {
            break;
        }
        if ds.abs() + dt.abs() < 1e-13 {
            break;
        }
    }
    let (foot, ts, tt, weights) = bilinear(x, s, t);
    let n = cross(&ts, &tt);
    let nn = n.norm();
    if !(nn > 0.0 && nn.is_finite()) {
        return None;
    }
    let normal = n / nn;
    let signed_distance = (point - foot).dot(&normal);
    if !signed_distance.is_finite() {
        return None;
    }
    Some(Projection {
        foot,
        signed_distance,
        normal,
        weights,
        natural: [s, t],
        on_face: s.abs() <= 1.0 + EDGE_TOLERANCE && t.abs() <= 1.0 + EDGE_TOLERANCE,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::{project_onto_face, Mesh};

    fn jitter(i: usize, k: usize) -> f64 {
        let mut z = (i as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add((k as u64 + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    fn corners<const D: usize>(pos: &[SVector<f64, D>], nodes: &[usize]) -> [SVector<f64, D>; 4] {
        let mut x = [SVector::<f64, D>::zeros(); 4];
        for (k, &n) in nodes.iter().enumerate() {
            x[k] = pos[n];
        }
        x
    }

    /// Agrees with `fem::project_onto_face` (independent implementation) wherever the foot
    /// lies on the face, on a warped (non-planar) hexahedral surface and on segments.
    #[test]
    fn matches_fem_projection_on_warped_faces() {
        let m = Mesh::<3>::block([0.0; 3], [1.0, 1.0, 0.5], [3, 3, 1])
            .unwrap()
            .map_nodes(|x| {
                let mut y = *x;
                y.z += 0.05 * (3.0 * x.x).sin() * (2.0 * x.y).cos();
                y.x += 0.02 * x.y * x.z;
                y
            })
            .unwrap();
        let faces = m.outer_faces();
        let mut compared = 0;
        for (i, f) in faces.iter().enumerate() {
            let x = corners(m.nodes(), f.nodes());
            for k in 0..20 {
                let c = fem::face_centroid(m.nodes(), f);
                let n = fem::face_normal(m.nodes(), f);
                let p = c
                    + n * (0.1 * jitter(i, 3 * k))
                    + SVector::<f64, 3>::from_fn(|d, _| 0.2 * jitter(100 * i + k, d));
                let ours = project(&x, &p).unwrap();
                let theirs = project_onto_face(m.nodes(), f, &p);
                if ours.on_face && theirs.inside {
                    compared += 1;
                    assert!((ours.foot - theirs.closest_point).norm() < 1e-10);
                    assert!((ours.signed_distance - theirs.signed_distance).abs() < 1e-10);
                    assert!((ours.normal - theirs.normal).norm() < 1e-9);
                    for a in 0..4 {
                        assert!((ours.weights[a] - theirs.weights[a]).abs() < 1e-9);
                    }
                    assert!((ours.weights.iter().sum::<f64>() - 1.0).abs() < 1e-14);
                }
                // the foot really is the foot of the perpendicular
                if ours.on_face {
                    let (_, ts, tt, _) = bilinear(&x, ours.natural[0], ours.natural[1]);
                    let r = p - ours.foot;
                    assert!(r.dot(&ts).abs() < 1e-11 && r.dot(&tt).abs() < 1e-11);
                }
            }
        }
        assert!(compared > 200, "only {compared} projections compared");

        let m2 = Mesh::<2>::block([0.0; 2], [1.0, 0.3], [4, 2])
            .unwrap()
            .map_nodes(|x| SVector::<f64, 2>::new(x.x + 0.03 * x.y, x.y + 0.02 * (5.0 * x.x).sin()))
            .unwrap();
        for (i, f) in m2.outer_faces().iter().enumerate() {
            let x = corners(m2.nodes(), f.nodes());
            for k in 0..20 {
                let p = fem::face_centroid(m2.nodes(), f)
                    + SVector::<f64, 2>::from_fn(|d, _| 0.3 * jitter(50 * i + k, d));
                let ours = project(&x, &p).unwrap();
                let theirs = project_onto_face(m2.nodes(), f, &p);
                assert_eq!(ours.on_face, theirs.inside);
                if ours.on_face {
                    assert!((ours.foot - theirs.closest_point).norm() < 1e-14);
                    assert!((ours.signed_distance - theirs.signed_distance).abs() < 1e-14);
                    assert!((ours.normal - theirs.normal).norm() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn degenerate_faces_give_none() {
        let z = SVector::<f64, 2>::zeros();
        assert!(project(&[z; 4], &SVector::<f64, 2>::new(1.0, 1.0)).is_none());
        let z3 = SVector::<f64, 3>::zeros();
        assert!(project(&[z3; 4], &SVector::<f64, 3>::new(1.0, 1.0, 1.0)).is_none());
        let nan = SVector::<f64, 2>::new(f64::NAN, 0.0);
        assert!(project(&[z, SVector::<f64, 2>::x(), z, z], &nan).is_none());
    }
}
