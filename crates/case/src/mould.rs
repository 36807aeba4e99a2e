//! Mould-filling sections of a deck, shared by the SPH and the Darcy solvers: the cavity with its
//! inserts, fibre preforms (porosity, permeability tensor), inlets and vents.
//!
//! ```toml
//! [mould]
//! outline = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1]]   # m, 2D cavity polygon
//! inserts = [ { type = "circle", center = [0.08, 0.05], radius = 0.015 } ]
//! thickness = 0.004                                            # m, cavity thickness (2D)
//!
//! [[preform]]
//! name = "mat"
//! shape = { type = "box", min = [0.0, 0.0], max = [0.2, 0.1] }
//! porosity = 0.5
//! permeability = { k = 1e-10 }                                 # m^2
//!
//! [[inlet]]
//! name = "gate"
//! segment = [[0.0, 0.02], [0.0, 0.05]]                         # m, on the outline
//! velocity = 0.05                                              # m/s into the cavity
//!
//! [[vent]]
//! name = "vent"
//! segment = [[0.2, 0.08], [0.2, 0.1]]
//! ```

use crate::geometry::{Shape, ShapeError};
use serde::Deserialize;

/// `[mould]`: the cavity (2D): an outline polygon minus inserts.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MouldSection {
    /// Cavity outline, m, counter-clockwise or clockwise.
    pub outline: Vec<[f64; 2]>,
    /// Solid inserts inside the cavity (circles, boxes, polygons), m.
    #[serde(default)]
    pub inserts: Vec<Shape>,
    /// Cavity thickness, m: turns 2D flow rates (m^2/s per unit depth) into m^3/s. Default 1.
    #[serde(default = "one")]
    pub thickness: f64,
    /// Thickness of the wall-particle band generated around the cavity (SPH), m.
    /// Default: 3 particle spacings.
    pub wall_thickness: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// A permeability tensor given in one of three ways (m^2; angles in degrees):
/// isotropic `{ k = 1e-10 }`; principal values along the fibre direction `angle` (degrees from x,
/// counter-clockwise) and across it `{ k1 = 4e-9, k2 = 1e-9, angle = 30.0 }` (2D); components
/// `{ kxx, kyy, kxy }` (2D) with `kzz, kxz, kyz` in 3D.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a permeability table: { k = .. } (isotropic), { k1 = .., k2 = .., angle = .. } (principal, degrees) or { kxx = .., kyy = .., kxy = .. } (components), all in m^2"
)]
pub enum PermeabilitySpec {
    Isotropic(IsotropicK),
    Principal(PrincipalK),
    Components(ComponentsK),
}

/// `{ k = .. }`, m^2.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IsotropicK {
    pub k: f64,
}

/// `{ k1 = .., k2 = .., angle = .. }`: m^2, m^2, degrees.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PrincipalK {
    pub k1: f64,
    pub k2: f64,
    pub angle: f64,
}

/// Components, m^2.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComponentsK {
    pub kxx: f64,
    pub kyy: f64,
    #[serde(default)]
    pub kxy: f64,
    pub kzz: Option<f64>,
    #[serde(default)]
    pub kxz: f64,
    #[serde(default)]
    pub kyz: f64,
}

impl PermeabilitySpec {
    /// The full tensor (row-major 3x3, m^2; zeros outside the plane in 2D), checked symmetric
    /// positive definite in `dim` dimensions.
    pub fn tensor(&self, dim: usize) -> Result<[[f64; 3]; 3], String> {
        let k = match *self {
            PermeabilitySpec::Isotropic(IsotropicK { k }) => [
                [k, 0.0, 0.0],
                [0.0, k, 0.0],
                [0.0, 0.0, if dim == 3 { k } else { 0.0 }],
            ],
            PermeabilitySpec::Principal(PrincipalK { k1, k2, angle }) => {
                if dim != 2 {
                    return Err("principal values with one angle are for 2D decks; give components kxx ... kyz in 3D".into());
                }
                if !(k1 > 0.0 && k2 > 0.0 && k1.is_finite() && k2.is_finite()) {
                    return Err(format!("principal permeabilities must be positive and finite, found k1 = {k1}, k2 = {k2} m^2"));
                }
                if !angle.is_finite() {
                    return Err(format!("angle must be finite degrees, found {angle}"));
                }
                let (s, c) = angle.to_radians().sin_cos();
                let kxx = k1 * c * c + k2 * s * s;
                let kyy = k1 * s * s + k2 * c * c;
                let kxy = (k1 - k2) * s * c;
                [[kxx, kxy, 0.0], [kxy, kyy, 0.0], [0.0, 0.0, 0.0]]
            }
            PermeabilitySpec::Components(ComponentsK {
                kxx,
                kyy,
                kxy,
                kzz,
                kxz,
                kyz,
            }) => {
                if dim == 2 {
                    if kzz.is_some() || kxz != 0.0 || kyz != 0.0 {
                        return Err(
                            "kzz, kxz, kyz are 3D components; a 2D deck gives kxx, kyy, kxy".into(),
                        );
                    }
                    [[kxx, kxy, 0.0], [kxy, kyy, 0.0], [0.0, 0.0, 0.0]]
                } else {
                    let kzz = kzz.ok_or("a 3D deck needs kzz")?;
                    [[kxx, kxy, kxz], [kxy, kyy, kyz], [kxz, kyz, kzz]]
                }
            }
        };
        check_spd(&k, dim)?;
        Ok(k)
    }
}

/// Symmetric positive definite check by the eigenvalues of the leading `dim` block.
pub fn check_spd(k: &[[f64; 3]; 3], dim: usize) -> Result<(), String> {
    if k.iter().flatten().any(|x| !x.is_finite()) {
        return Err(format!(
            "permeability components must be finite, found {k:?}"
        ));
    }
    let eig: Vec<f64> = if dim == 2 {
        let m = nalgebra::Matrix2::new(k[0][0], k[0][1], k[1][0], k[1][1]);
        m.symmetric_eigenvalues().iter().copied().collect()
    } else {
        let m = nalgebra::Matrix3::from_fn(|i, j| k[i][j]);
        m.symmetric_eigenvalues().iter().copied().collect()
    };
    if eig.iter().any(|e| *e <= 0.0) {
        return Err(format!(
            "permeability tensor is not positive definite: eigenvalues {eig:?} m^2 (all must be > 0)"
        ));
    }
    Ok(())
}

/// `[[preform]]`: a fibre reinforcement region.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreformSection {
    pub name: String,
    /// Where the reinforcement lies (built-in geometry), m.
    pub shape: Option<Shape>,
    /// Or: the physical group (element set) of a `darcy.mesh_file` mesh.
    pub group: Option<String>,
    /// Fluid volume fraction phi in (0, 1] (1 - fibre volume fraction).
    pub porosity: f64,
    /// Permeability tensor, m^2.
    pub permeability: PermeabilitySpec,
    /// Where preforms overlap, the higher priority wins; overlapping preforms of equal priority
    /// are an error.
    pub priority: Option<i32>,
    /// Porosity and permeability from the local gap between a solid's face and a mould wall
    /// (coupled decks, see [`crate::solid::PreformGapSection`]); `porosity` and `permeability`
    /// then hold until the first refresh and outside the gap region.
    pub gap: Option<crate::solid::PreformGapSection>,
}

/// The preform containing `p`: the highest priority wins; two overlapping preforms of equal
/// priority are an error naming both.
pub fn preform_at(
    preforms: &[PreformSection],
    p: &[f64],
) -> Result<Option<usize>, (String, String)> {
    let mut best: Option<(usize, i32)> = None;
    for (i, f) in preforms.iter().enumerate() {
        if !f.shape.as_ref().is_some_and(|s| s.contains(p)) {
            continue;
        }
        let pr = f.priority.unwrap_or(0);
        match best {
            None => best = Some((i, pr)),
            Some((_, bp)) if pr > bp => best = Some((i, pr)),
            Some((bi, bp)) if pr == bp => {
                return Err((
                    format!("preform {} / preform {}", preforms[bi].name, f.name),
                    format!("the preforms overlap at {p:?} with the same priority {pr}: set `priority` on one of them"),
                ))
            }
            _ => {}
        }
    }
    Ok(best.map(|(i, _)| i))
}

/// `[[inlet]]`: an injection gate on the cavity outline.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InletSection {
    pub name: String,
    /// A gate on the outline: a segment, m.
    pub segment: Option<[[f64; 2]; 2]>,
    /// A central injection port: a circle of the cavity, m (its inside is not cavity).
    pub port: Option<PortSection>,
    /// Or: the physical group (node set) of a `darcy.mesh_file` mesh.
    pub group: Option<String>,
    /// Inflow speed normal to the gate, m/s (superficial speed at the gate).
    pub velocity: Option<f64>,
    /// Volume flow rate, m^3/s (divided by the mould thickness in 2D).
    pub flow_rate: Option<f64>,
    /// Injection pressure, Pa (Darcy solver only).
    pub pressure: Option<f64>,
    /// Opening time, s.
    #[serde(default)]
    pub open: f64,
    /// Closing time, s (default: never).
    pub close: Option<f64>,
}

/// `port = { center = [x, y], radius = r0 }`: a circular injection port, m.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PortSection {
    pub center: [f64; 2],
    pub radius: f64,
}

/// What an inlet imposes, after validation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InletDrive {
    /// Volume flow rate, m^3/s.
    FlowRate(f64),
    /// Pressure, Pa.
    Pressure(f64),
}

impl InletSection {
    /// Gate length (segment) or port circumference, m.
    pub fn width(&self) -> f64 {
        match (self.segment, self.port) {
            (Some([a, b]), _) => ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt(),
            (None, Some(p)) => 2.0 * std::f64::consts::PI * p.radius,
            (None, None) => 0.0,
        }
    }

    /// Checks that exactly one of `segment` / `port` is given, with sane values.
    pub fn validate_geometry(&self) -> Result<(), String> {
        match (self.segment, self.port) {
            (Some(seg), None) => {
                if seg.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(format!("segment: expected finite coordinates in m, found {seg:?}"));
                }
                if self.width() <= 0.0 {
                    return Err("segment: the two end points coincide".into());
                }
                Ok(())
            }
            (None, Some(p)) => {
                if p.center.iter().any(|x| !x.is_finite()) || !(p.radius.is_finite() && p.radius > 0.0) {
                    return Err(format!("port: expected a finite center and a positive radius in m, found {p:?}"));
                }
                Ok(())
            }
            _ => Err("expected exactly one of segment (a gate on the outline) or port (a circular injection port); `group` names a mesh-file group instead".into()),
        }
    }

    /// The drive as a flow rate (m^3/s) or pressure, given the mould thickness (m).
    pub fn drive(&self, thickness: f64) -> Result<InletDrive, String> {
        self.validate_geometry()?;
        let given = [
            self.velocity.is_some(),
            self.flow_rate.is_some(),
            self.pressure.is_some(),
        ]
        .iter()
        .filter(|x| **x)
        .count();
        if given != 1 {
            return Err(format!(
                "expected exactly one of velocity (m/s), flow_rate (m^3/s) or pressure (Pa), found {given}"
            ));
        }
        if let Some(v) = self.velocity {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "velocity: expected a positive speed in m/s, found {v}"
                ));
            }
            return Ok(InletDrive::FlowRate(v * self.width() * thickness));
        }
        if let Some(q) = self.flow_rate {
            if !(q.is_finite() && q > 0.0) {
                return Err(format!(
                    "flow_rate: expected a positive rate in m^3/s, found {q}"
                ));
            }
            return Ok(InletDrive::FlowRate(q));
        }
        let p = self.pressure.unwrap_or(f64::NAN);
        if !(p.is_finite() && p > 0.0) {
            return Err(format!(
                "pressure: expected a positive gauge pressure in Pa, found {p}"
            ));
        }
        Ok(InletDrive::Pressure(p))
    }
}

/// `[[vent]]`: an air vent on the outline.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VentSection {
    pub name: String,
    /// A segment on the outline, m.
    pub segment: Option<[[f64; 2]; 2]>,
    /// Or: the physical group (node set) of a `darcy.mesh_file` mesh.
    pub group: Option<String>,
    /// Vent pressure, Pa (gauge). Default 0.
    #[serde(default)]
    pub pressure: f64,
}

/// `[darcy]`: controls of the Eulerian Darcy filling solver.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DarcySection {
    /// Target element size of the built-in mesher, m.
    pub mesh_size: Option<f64>,
    /// `tri` (unstructured) or `quad` (structured; box outline without inserts only).
    pub element: String,
    /// A control volume within this fraction of full counts as filled.
    pub fill_tolerance: f64,
    /// Fraction of the fastest control-volume fill time a step may last (0: one CV per step).
    pub front_courant: f64,
    /// A region cut off from the vents is reported (and left unfilled) as a dry spot only if
    /// its unfilled volume is at least this many mean control volumes (-); smaller pockets keep
    /// filling. 0: every cut-off region is a dry spot.
    pub dry_spot_threshold: f64,
    /// Permeability given to open (non-preform) parts of the cavity, m^2: Darcy needs one.
    pub open_permeability: Option<f64>,
    /// Cavity thickness of 2D and shell meshes read from `mesh_file`, m. Default: `mould.thickness`
    /// or 1.
    pub thickness: Option<f64>,
    /// A Gmsh MSH 4.1 mesh (path relative to the deck): triangles, quadrilaterals (also shells
    /// in 3D) or tetrahedra, with physical groups naming the preform zones, gates and vents.
    pub mesh_file: Option<String>,
}

impl Default for DarcySection {
    fn default() -> Self {
        DarcySection {
            mesh_size: None,
            element: "tri".into(),
            fill_tolerance: 0.01,
            front_courant: 0.5,
            dry_spot_threshold: 0.5,
            open_permeability: None,
            mesh_file: None,
            thickness: None,
        }
    }
}

/// Distance from point `p` to segment `[a, b]`, m.
pub fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let [cx, cy] = closest_point_on_segment(p, a, b);
    ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt()
}

/// The point of segment `[a, b]` closest to `p` (m).
fn closest_point_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [a[0] + t * dx, a[1] + t * dy]
}

impl MouldSection {
    /// Checks the outline, inserts and thickness.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let outline = Shape::Polygon {
            points: self.outline.clone(),
        };
        outline.validate(2).map_err(|e: ShapeError| {
            (
                format!("mould.outline{}", e.path.trim_start_matches(".points")),
                e.message,
            )
        })?;
        for (i, s) in self.inserts.iter().enumerate() {
            s.validate(2)
                .map_err(|e: ShapeError| (format!("mould.inserts[{i}]{}", e.path), e.message))?;
        }
        if !(self.thickness.is_finite() && self.thickness > 0.0) {
            return Err((
                "mould.thickness".into(),
                format!(
                    "expected a positive thickness in m, found {}",
                    self.thickness
                ),
            ));
        }
        if let Some(t) = self.wall_thickness {
            if !(t.is_finite() && t > 0.0) {
                return Err((
                    "mould.wall_thickness".into(),
                    format!("expected a positive thickness in m, found {t}"),
                ));
            }
        }
        Ok(())
    }

    /// Whether `p` lies in the cavity (inside the outline, outside every insert).
    pub fn in_cavity(&self, p: [f64; 2]) -> bool {
        Shape::Polygon {
            points: self.outline.clone(),
        }
        .contains(&p)
            && !self.inserts.iter().any(|s| s.contains(&p))
    }

    /// Distance (m) from a point outside the cavity to the cavity boundary, approximately for
    /// curved inserts (circles exact, boxes and polygons by their edges).
    pub fn distance_to_cavity(&self, p: [f64; 2]) -> f64 {
        let mut d = f64::INFINITY;
        let outline_inside = Shape::Polygon {
            points: self.outline.clone(),
        }
        .contains(&p);
        if !outline_inside {
            d = d.min(polyline_distance(&self.outline, p));
        }
        for s in &self.inserts {
            if s.contains(&p) {
                d = d.min(shape_boundary_distance(s, p));
            }
        }
        if outline_inside && !self.inserts.iter().any(|s| s.contains(&p)) {
            0.0
        } else {
            d
        }
    }

    /// Inserts as polygons (circles with `segments` sides) for meshing.
    pub fn insert_polygons(&self, segments: usize) -> Result<Vec<Vec<[f64; 2]>>, String> {
        self.inserts
            .iter()
            .map(|s| match s {
                Shape::Polygon { points } => Ok(points.clone()),
                Shape::Box { min, max } => Ok(vec![
                    [min[0], min[1]],
                    [max[0], min[1]],
                    [max[0], max[1]],
                    [min[0], max[1]],
                ]),
                Shape::Circle { center, radius } => Ok((0..segments)
                    .map(|k| {
                        let a = 2.0 * std::f64::consts::PI * k as f64 / segments as f64;
                        [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
                    })
                    .collect()),
                other => Err(format!(
                    "the mesher takes circle, box or polygon inserts, found {other:?}"
                )),
            })
            .collect()
    }
}

fn polyline_distance(points: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| segment_distance(p, points[i], points[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

fn shape_boundary_distance(s: &Shape, p: [f64; 2]) -> f64 {
    match s {
        Shape::Circle { center, radius } => {
            (((p[0] - center[0]).powi(2) + (p[1] - center[1]).powi(2)).sqrt() - radius).abs()
        }
        Shape::Box { min, max } => polyline_distance(
            &[
                [min[0], min[1]],
                [max[0], min[1]],
                [max[0], max[1]],
                [min[0], max[1]],
            ],
            p,
        ),
        Shape::Polygon { points } => polyline_distance(points, p),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permeability_forms_agree() {
        let a = PermeabilitySpec::Components(ComponentsK {
            kxx: 1e-9,
            kyy: 4e-9,
            kxy: 0.5e-9,
            kzz: None,
            kxz: 0.0,
            kyz: 0.0,
        })
        .tensor(2)
        .unwrap();
        // The same tensor from its principal values.
        let m = nalgebra::Matrix2::new(a[0][0], a[0][1], a[1][0], a[1][1]);
        let e = m.symmetric_eigen();
        let (i1, i2) = if e.eigenvalues[0] > e.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let v = e.eigenvectors.column(i1);
        let angle = v[1].atan2(v[0]).to_degrees();
        let b = PermeabilitySpec::Principal(PrincipalK {
            k1: e.eigenvalues[i1],
            k2: e.eigenvalues[i2],
            angle,
        })
        .tensor(2)
        .unwrap();
        for i in 0..2 {
            for j in 0..2 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-21, "{a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn non_spd_is_rejected() {
        let e = PermeabilitySpec::Components(ComponentsK {
            kxx: 1e-9,
            kyy: 1e-9,
            kxy: 2e-9,
            kzz: None,
            kxz: 0.0,
            kyz: 0.0,
        })
        .tensor(2)
        .unwrap_err();
        assert!(e.contains("not positive definite"), "{e}");
        assert!(PermeabilitySpec::Isotropic(IsotropicK { k: -1.0 })
            .tensor(2)
            .is_err());
    }

    #[test]
    fn inlet_drive() {
        let i = InletSection {
            name: "g".into(),
            segment: Some([[0.0, 0.0], [0.0, 0.02]]),
            port: None,
            group: None,
            velocity: Some(0.05),
            flow_rate: None,
            pressure: None,
            open: 0.0,
            close: None,
        };
        assert_eq!(
            i.drive(0.004).unwrap(),
            InletDrive::FlowRate(0.05 * 0.02 * 0.004)
        );
        let mut j = i.clone();
        j.pressure = Some(1e5);
        assert!(j.drive(1.0).is_err());
    }

    #[test]
    fn cavity_and_distances() {
        let m = MouldSection {
            outline: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            inserts: vec![Shape::Circle {
                center: [0.5, 0.5],
                radius: 0.1,
            }],
            thickness: 1.0,
            wall_thickness: None,
        };
        assert!(m.in_cavity([0.2, 0.2]));
        assert!(!m.in_cavity([0.5, 0.5]));
        assert!((m.distance_to_cavity([-0.1, 0.5]) - 0.1).abs() < 1e-12);
        assert!((m.distance_to_cavity([0.5, 0.45]) - 0.05).abs() < 1e-12);
        assert_eq!(m.distance_to_cavity([0.2, 0.2]), 0.0);
    }
}

/// The cavity's wall surface for the SPH no-penetration guard (`sph::SphConfig::wall_surface`):
/// the outline polygon and the inserts (circles exact, boxes and polygons by their edges), m.
#[derive(Debug, Clone)]
pub struct MouldWalls {
    outline: Shape,
    inserts: Vec<Shape>,
    /// Straight boundary edges (outline, boxes, polygons), m.
    edges: Vec<([f64; 2], [f64; 2])>,
    /// Circle boundaries: centre (m), radius (m).
    circles: Vec<([f64; 2], f64)>,
}

impl MouldWalls {
    /// The walls of `mould`; `None` when an insert is not a circle, box or polygon (the guard
    /// then stays off).
    pub fn new(mould: &MouldSection) -> Option<Self> {
        let mut edges = Vec::new();
        let mut push_loop = |points: &[[f64; 2]]| {
            let n = points.len();
            for i in 0..n {
                edges.push((points[i], points[(i + 1) % n]));
            }
        };
        push_loop(&mould.outline);
        let mut circles = Vec::new();
        for s in &mould.inserts {
            match s {
                Shape::Circle { center, radius } => circles.push((*center, *radius)),
                Shape::Box { min, max } => push_loop(&[
                    [min[0], min[1]],
                    [max[0], min[1]],
                    [max[0], max[1]],
                    [min[0], max[1]],
                ]),
                Shape::Polygon { points } => push_loop(points),
                _ => return None,
            }
        }
        Some(Self {
            outline: Shape::Polygon {
                points: mould.outline.clone(),
            },
            inserts: mould.inserts.clone(),
            edges,
            circles,
        })
    }

    /// Whether `p` (m) lies in the cavity (inside the outline, outside every insert).
    fn in_cavity(&self, p: [f64; 2]) -> bool {
        self.outline.contains(&p) && !self.inserts.iter().any(|s| s.contains(&p))
    }
}

impl sph::WallSurface<2> for MouldWalls {
    fn nearest_surface_point(
        &self,
        x: &nalgebra::Vector2<f64>,
    ) -> Option<(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)> {
        let p = [x[0], x[1]];
        if self.in_cavity(p) {
            return None;
        }
        let mut best = (f64::INFINITY, *x);
        for &(a, b) in &self.edges {
            let c = nalgebra::Vector2::from(closest_point_on_segment(p, a, b));
            let d2 = (c - x).norm_squared();
            if d2 < best.0 {
                best = (d2, c);
            }
        }
        for &(c, r) in &self.circles {
            let c = nalgebra::Vector2::new(c[0], c[1]);
            let rel = x - c;
            let len = rel.norm();
            if len == 0.0 {
                continue;
            }
            let s = c + rel * (r / len);
            let d2 = (s - x).norm_squared();
            if d2 < best.0 {
                best = (d2, s);
            }
        }
        let (d2, s) = best;
        if !(d2.is_finite() && d2 > 0.0) {
            return None;
        }
        Some((s, (s - x) / d2.sqrt()))
    }
}

#[cfg(test)]
mod wall_surface_tests {
    use super::*;
    use nalgebra::Vector2;
    use sph::WallSurface;

    fn mould() -> MouldSection {
        MouldSection {
            outline: vec![[0.0, 0.0], [0.3, 0.0], [0.3, 0.15], [0.0, 0.15]],
            inserts: vec![
                Shape::Circle {
                    center: [0.1, 0.05],
                    radius: 0.02,
                },
                Shape::Box {
                    min: vec![0.13, 0.015],
                    max: vec![0.16, 0.07],
                },
            ],
            thickness: 0.004,
            wall_thickness: None,
        }
    }

    #[test]
    fn points_beyond_the_walls_go_to_the_nearest_surface_point() {
        let w = MouldWalls::new(&mould()).unwrap();
        // in the cavity: nothing to do
        assert!(w.nearest_surface_point(&Vector2::new(0.05, 0.1)).is_none());
        // below the bottom wall
        let (s, n) = w
            .nearest_surface_point(&Vector2::new(0.05, -0.004))
            .unwrap();
        assert!((s - Vector2::new(0.05, 0.0)).norm() < 1e-12 && (n - Vector2::y()).norm() < 1e-12);
        // beyond a corner: the corner, normal along the diagonal
        let (s, n) = w
            .nearest_surface_point(&Vector2::new(-0.001, -0.001))
            .unwrap();
        assert!(s.norm() < 1e-12);
        assert!((n - Vector2::new(1.0, 1.0).normalize()).norm() < 1e-12);
        // inside the circle insert: out along the radius, exactly on the circle
        let (s, n) = w.nearest_surface_point(&Vector2::new(0.1, 0.035)).unwrap();
        assert!((s - Vector2::new(0.1, 0.03)).norm() < 1e-12);
        assert!((n + Vector2::y()).norm() < 1e-12);
        // inside the box insert near its left face
        let (s, n) = w.nearest_surface_point(&Vector2::new(0.132, 0.04)).unwrap();
        assert!((s - Vector2::new(0.13, 0.04)).norm() < 1e-12);
        assert!((n + Vector2::x()).norm() < 1e-12);
        // the corrected point plus a small step along n is in the cavity
        let moved = s + n * 1e-6;
        assert!(w.nearest_surface_point(&moved).is_none());
    }

    #[test]
    fn unsupported_insert_shapes_give_no_surface() {
        let mut m = mould();
        m.inserts.push(Shape::Union { shapes: vec![] });
        assert!(MouldWalls::new(&m).is_none());
    }
}
