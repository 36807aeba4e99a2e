//! Point-to-face geometry without allocation (the hot loop of the contact search).
//!
//! Segments (2D) are projected exactly; bilinear quadrilaterals (3D) by Gauss-Newton iterations
//! on the natural coordinates `(s, t)`, unconstrained. When the foot of the perpendicular falls
//! off the face, the closest point is on the face boundary (an end point in 2D, one of the
//! four straight edges in 3D), found exactly ([`closest_on_boundary`]).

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

/// Closest point of the face boundary to `point`: an end point of the segment (2D) or the
/// closest point of the four straight edges of the quadrilateral (3D). Returns the point, its
/// face shape functions and its natural coordinates.
pub fn closest_on_boundary<const D: usize>(
    x: &[SVector<f64, D>; 4],
    point: &SVector<f64, D>,
) -> (SVector<f64, D>, [f64; 4], [f64; 2]) {
    if D == 2 {
        let (d0, d1) = ((point - x[0]).norm_squared(), (point - x[1]).norm_squared());
        return if d0 <= d1 {
            (x[0], [1.0, 0.0, 0.0, 0.0], [-1.0, 0.0])
        } else {
            (x[1], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0])
        };
    }
    let mut best = (f64::INFINITY, x[0], [1.0, 0.0, 0.0, 0.0], CORNERS[0]);
    for a in 0..4 {
        let b = (a + 1) % 4;
        let e = x[b] - x[a];
        let len2 = e.norm_squared();
        let u = if len2 > 0.0 {
            ((point - x[a]).dot(&e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let c = x[a] + e * u;
        let d2 = (point - c).norm_squared();
        if d2 < best.0 {
            let mut w = [0.0; 4];
            w[a] = 1.0 - u;
            w[b] = u;
            let nat = [
                CORNERS[a][0] + u * (CORNERS[b][0] - CORNERS[a][0]),
                CORNERS[a][1] + u * (CORNERS[b][1] - CORNERS[a][1]),
            ];
            best = (d2, c, w, nat);
        }
    }
    (best.1, best.2, best.3)
}

/// Where a point stands against a face for the contact law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactGeometry<const D: usize> {
    /// Signed normal distance (foot on the face: negative behind it) or, off the face, the
    /// distance to the closest boundary point (only reported on the outer side), m.
    pub distance: f64,
    /// Direction of the contact force on the point: the outward face normal at the foot, or
    /// off the face the unit vector from the closest boundary point to the point (the face is
    /// rounded at its edges by the contact thickness, so that the contact surface around convex
    /// corners is continuous).
    pub normal: SVector<f64, D>,
    /// Face shape functions of the contact point (sum 1).
    pub weights: [f64; 4],
    /// Whether the foot of the perpendicular lies on the face.
    pub on_face: bool,
}

/// Contact geometry of `point` against the face with corners `x`: the foot of the
/// perpendicular when it lies on the face, else the closest boundary point provided the point
/// is on the outer side of the face there (`None` behind an edge, for a degenerate face or for
/// non-finite data).
pub fn contact_geometry<const D: usize>(
    x: &[SVector<f64, D>; 4],
    point: &SVector<f64, D>,
) -> Option<ContactGeometry<D>> {
    let pr = project(x, point)?;
    if pr.on_face {
        return Some(ContactGeometry {
            distance: pr.signed_distance,
            normal: pr.normal,
            weights: pr.weights,
            on_face: true,
        });
    }
    let (c, weights, nat) = closest_on_boundary(x, point);
    let face_normal = if D == 2 {
        pr.normal
    } else {
        let (_, ts, tt, _) = bilinear(x, nat[0], nat[1]);
        let n = cross(&ts, &tt);
        let nn = n.norm();
        if !(nn > 0.0) {
            return None;
        }
        n / nn
    };
    let r = point - c;
    let distance = r.norm();
    if !(r.dot(&face_normal) > 0.0 && distance > 0.0 && distance.is_finite()) {
        return None;
    }
    Some(ContactGeometry {
        distance,
        normal: r / distance,
        weights,
        on_face: false,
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

    /// Off the face, the contact point is the closest point of the boundary (checked against a
    /// dense sampling of the edges) and the point is only reported on the outer side.
    #[test]
    fn boundary_contact_points() {
        let m = Mesh::<3>::block([0.0; 3], [1.0, 1.0, 0.5], [2, 2, 1])
            .unwrap()
            .map_nodes(|x| {
                let mut y = *x;
                y.z += 0.1 * x.x * x.y;
                y
            })
            .unwrap();
        let mut checked = 0;
        for (i, f) in m.outer_faces().iter().enumerate() {
            let x = corners(m.nodes(), f.nodes());
            let c0 = fem::face_centroid(m.nodes(), f);
            let n0 = fem::face_normal(m.nodes(), f);
            for k in 0..30 {
                let p = c0
                    + n0 * (0.1 * jitter(i, 40 + k))
                    + SVector::<f64, 3>::from_fn(|d, _| 0.8 * jitter(1000 * i + k, d));
                let Some(g) = contact_geometry(&x, &p) else {
                    continue;
                };
                if g.on_face {
                    continue;
                }
                checked += 1;
                let mut best = f64::INFINITY;
                for a in 0..4 {
                    let b = (a + 1) % 4;
                    for s in 0..=2000 {
                        let u = s as f64 / 2000.0;
                        best = best.min((p - (x[a] + (x[b] - x[a]) * u)).norm());
                    }
                }
                assert!(g.distance <= best + 1e-12 && g.distance >= best - 1e-3);
                let c = p - g.normal * g.distance;
                let cw: SVector<f64, 3> = (0..4).map(|a| x[a] * g.weights[a]).sum();
                assert!((c - cw).norm() < 1e-12);
                assert!((g.weights.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            }
        }
        assert!(checked > 50, "{checked}");
        // 2D: beyond the end point of a segment, on the outer side only
        let x = [
            SVector::<f64, 2>::new(0.0, 0.0),
            SVector::<f64, 2>::new(1.0, 0.0),
            SVector::<f64, 2>::zeros(),
            SVector::<f64, 2>::zeros(),
        ];
        // segment (0,0)-(1,0): outward normal (0,-1)
        let g = contact_geometry(&x, &SVector::<f64, 2>::new(1.3, -0.4)).unwrap();
        assert!(!g.on_face && (g.distance - 0.5).abs() < 1e-15);
        assert!((g.normal - SVector::<f64, 2>::new(0.6, -0.8)).norm() < 1e-15);
        assert_eq!(g.weights, [0.0, 1.0, 0.0, 0.0]);
        assert!(contact_geometry(&x, &SVector::<f64, 2>::new(1.3, 0.4)).is_none());
        let g = contact_geometry(&x, &SVector::<f64, 2>::new(0.3, 0.4)).unwrap();
        assert!(g.on_face && (g.distance + 0.4).abs() < 1e-15);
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
