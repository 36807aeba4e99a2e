//! Deformation-dependent porous media (paper 3.5 and 5.3: the user subroutine that gives the
//! preform's porosity and permeability from its local thickness).
//!
//! A [`GapBinding`] binds a porous region to a face set of the FE mesh and a mould wall (a
//! plane whose normal is a coordinate axis). For a point `x` the *gap* is the distance along the
//! wall normal between the wall and the deformed face set at the lateral position of `x`
//! (the coordinates of `x` other than the normal one). The gap is sampled on a regular lateral
//! grid from the current FE node positions at every refresh (faces rasterised: linear along 2D
//! segments, barycentric on the two triangles `(0,1,2)`, `(0,2,3)` of a 3D face), and looked
//! up by (multi)linear interpolation: no face search per particle.
//!
//! Porosity from the gap ([`GapLaw`]), then permeability from the porosity
//! ([`PermeabilityLaw`]), isotropic or with fixed principal ratios and orientation
//! ([`Anisotropy`]). Outside the region the medium defers to a fallback medium (the deck's
//! static preform map, or open space); across the region's borders the properties blend
//! linearly over `transition_width` (one smoothing length recommended) as in paper 4.2: at
//! signed distance `d` inside the border (`d < 0` outside) the weight of the gap properties is
//! `t = clamp(1/2 + d / transition_width, 0, 1)` and the result is
//! `(1 - t) P_fallback + t P_gap` in porosity and `K^-1`.

use std::sync::Arc;

use fem::Face;
use nalgebra::{SMatrix, SVector};
use sph::{PorousMedium, PorousProperties};

use crate::CoupledError;

/// Smallest porosity a gap law returns (a face pressed onto the wall): the SPH side needs
/// `phi > 0`.
pub const MIN_POROSITY: f64 = 1e-3;

/// Porosity as a function of the gap (m).
#[derive(Debug, Clone, PartialEq)]
pub enum GapLaw {
    /// Conservation of the fibre volume: the fibres of a preform of thickness `gap_0` (m) at
    /// fibre volume fraction `fibre_volume_fraction_0` keep their volume when it is compressed
    /// or relaxed to thickness `gap`: `phi = 1 - Vf0 gap_0 / gap`, clamped to
    /// `[MIN_POROSITY, 1)`. The physical default.
    FibreConservation {
        fibre_volume_fraction_0: f64,
        gap_0: f64,
    },
    /// Piecewise linear `phi(gap)` through the points (`gap` in m, strictly increasing;
    /// `porosity` in (0, 1], non-decreasing), clamped to the end values outside.
    Table { gap: Vec<f64>, porosity: Vec<f64> },
}

impl GapLaw {
    /// Checks the parameters; the error names the law and the offending value.
    pub fn validate(&self) -> Result<(), CoupledError> {
        let bad = |m: String| Err(CoupledError::InvalidGapMedium(m));
        match self {
            GapLaw::FibreConservation {
                fibre_volume_fraction_0: vf,
                gap_0,
            } => {
                if !(vf.is_finite() && *vf > 0.0 && *vf < 1.0) {
                    return bad(format!(
                        "fibre conservation law: fibre_volume_fraction_0 must be in (0, 1), found {vf}"
                    ));
                }
                if !(gap_0.is_finite() && *gap_0 > 0.0) {
                    return bad(format!(
                        "fibre conservation law: gap_0 must be finite and > 0, found {gap_0} m"
                    ));
                }
                Ok(())
            }
            GapLaw::Table { gap, porosity } => {
                check_table("porosity(gap) table", "gap", gap, "porosity", porosity)?;
                if let Some(p) = porosity.iter().find(|p| !(**p > 0.0 && **p <= 1.0)) {
                    return bad(format!(
                        "porosity(gap) table: porosities must be in (0, 1], found {p}"
                    ));
                }
                if porosity.windows(2).any(|w| w[1] < w[0]) {
                    return bad(format!(
                        "porosity(gap) table: porosity must not decrease with the gap, found {porosity:?}"
                    ));
                }
                Ok(())
            }
        }
    }

    /// Porosity at `gap` (m).
    pub fn porosity(&self, gap: f64) -> f64 {
        match self {
            GapLaw::FibreConservation {
                fibre_volume_fraction_0: vf,
                gap_0,
            } => {
                if gap <= 0.0 {
                    MIN_POROSITY
                } else {
                    (1.0 - vf * gap_0 / gap).clamp(MIN_POROSITY, 1.0)
                }
            }
            GapLaw::Table { gap: g, porosity } => piecewise_linear(g, porosity, gap),
        }
    }
}

/// Permeability as a function of the porosity.
#[derive(Debug, Clone, PartialEq)]
pub enum PermeabilityLaw {
    /// Kozeny-Carman: `K = constant * phi^3 / (1 - phi)^2` (m^2), `constant` in m^2
    /// (`r_f^2 / (4 k_KC)` for fibres of radius `r_f` and the Kozeny constant `k_KC`). Evaluated
    /// as `K^-1 = (1 - phi)^2 / (constant phi^3)`, which is 0 (open space) at `phi = 1`.
    KozenyCarman { constant: f64 },
    /// Log-linear table: `ln K` linear in `phi` between the points (`porosity` strictly
    /// increasing in (0, 1], `permeability` > 0 in m^2), clamped to the end values outside.
    Table {
        porosity: Vec<f64>,
        permeability: Vec<f64>,
    },
}

impl PermeabilityLaw {
    /// Checks the parameters; the error names the law and the offending value.
    pub fn validate(&self) -> Result<(), CoupledError> {
        let bad = |m: String| Err(CoupledError::InvalidGapMedium(m));
        match self {
            PermeabilityLaw::KozenyCarman { constant } => {
                if !(constant.is_finite() && *constant > 0.0) {
                    return bad(format!(
                        "Kozeny-Carman law: constant must be finite and > 0, found {constant} m^2"
                    ));
                }
                Ok(())
            }
            PermeabilityLaw::Table {
                porosity,
                permeability,
            } => {
                check_table(
                    "permeability(porosity) table",
                    "porosity",
                    porosity,
                    "permeability",
                    permeability,
                )?;
                if let Some(p) = porosity.iter().find(|p| !(**p > 0.0 && **p <= 1.0)) {
                    return bad(format!(
                        "permeability(porosity) table: porosities must be in (0, 1], found {p}"
                    ));
                }
                if let Some(k) = permeability.iter().find(|k| !(**k > 0.0)) {
                    return bad(format!(
                        "permeability(porosity) table: permeabilities must be > 0, found {k} m^2"
                    ));
                }
                Ok(())
            }
        }
    }

    /// Permeability at porosity `phi`, m^2 (infinite for Kozeny-Carman at `phi = 1`).
    pub fn permeability(&self, phi: f64) -> f64 {
        1.0 / self.inverse_permeability(phi)
    }

    /// Inverse permeability at porosity `phi`, 1/m^2.
    pub fn inverse_permeability(&self, phi: f64) -> f64 {
        match self {
            PermeabilityLaw::KozenyCarman { constant } => {
                let phi = phi.clamp(MIN_POROSITY, 1.0);
                (1.0 - phi).powi(2) / (constant * phi.powi(3))
            }
            PermeabilityLaw::Table {
                porosity,
                permeability,
            } => {
                let ln: Vec<f64> = permeability.iter().map(|k| k.ln()).collect();
                (-piecewise_linear(porosity, &ln, phi)).exp()
            }
        }
    }
}

/// Orientation of the permeability tensor.
#[derive(Debug, Clone, PartialEq)]
pub enum Anisotropy<const D: usize> {
    /// `K = K(phi) I`.
    Isotropic,
    /// `K = K(phi) R diag(ratios) R^T`, `ratios` > 0 (dimensionless; e.g. `[1, 0.25]`) and `R`
    /// from `angles` (rad) as in [`sph::PorousProperties::principal`] (2D: one angle of the
    /// first principal axis from x; 3D: z-y-x Euler angles).
    Principal { ratios: [f64; D], angles: Vec<f64> },
}

impl<const D: usize> Anisotropy<D> {
    /// `(R diag(ratios) R^T)^-1`, the matrix that multiplies `1/K(phi)`.
    fn inverse_shape(&self) -> Result<SMatrix<f64, D, D>, CoupledError> {
        match self {
            Anisotropy::Isotropic => Ok(SMatrix::identity()),
            Anisotropy::Principal { ratios, angles } => {
                if let Some(r) = ratios.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
                    return Err(CoupledError::InvalidGapMedium(format!(
                        "anisotropy ratios must be finite and > 0, found {r} in {ratios:?}"
                    )));
                }
                let p = PorousProperties::<D>::principal(0.5, *ratios, angles)
                    .map_err(|e| CoupledError::InvalidGapMedium(format!("anisotropy: {e}")))?;
                Ok(p.inverse_permeability)
            }
        }
    }
}

/// The mould wall: a plane through `point` (m) whose unit `normal` is a coordinate axis
/// (`+e_k` or `-e_k`) and points from the wall into the cavity, towards the face set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MouldWall<const D: usize> {
    pub point: SVector<f64, D>,
    pub normal: SVector<f64, D>,
}

impl<const D: usize> MouldWall<D> {
    /// (axis, sign) of the normal; fails unless it is `+-e_k`.
    fn axis(&self) -> Result<(usize, f64), CoupledError> {
        if self.point.iter().any(|x| !x.is_finite()) {
            return Err(CoupledError::InvalidGapMedium(format!(
                "mould wall point must be finite, found {:?} m",
                self.point.as_slice()
            )));
        }
        let n = self.normal;
        let norm = n.norm();
        let k = n.iamax();
        if !(norm.is_finite() && norm > 0.0) || (n[k].abs() - norm).abs() > 1e-12 * norm {
            return Err(CoupledError::InvalidGapMedium(format!(
                "mould wall normal must be a coordinate axis (+-e_k), found {:?}",
                n.as_slice()
            )));
        }
        Ok((k, n[k].signum()))
    }
}

/// Where a gap-dependent medium applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GapRegion<const D: usize> {
    /// An axis-aligned box `[min, max]` (m); transitions across all its faces.
    Box {
        min: SVector<f64, D>,
        max: SVector<f64, D>,
    },
    /// Every point whose lateral coordinates lie in `[min, max]` (m; the wall-normal components
    /// of `min` and `max` are ignored): the whole gap between wall and face over that lateral
    /// extent. Transitions across the lateral borders only.
    Lateral {
        min: SVector<f64, D>,
        max: SVector<f64, D>,
    },
}

/// A porous region bound to a face set of the FE mesh and a mould wall (plain data; validated
/// by [`GapBinding::validate`]).
#[derive(Debug, Clone)]
pub struct GapBinding<const D: usize> {
    /// The FE faces whose deformed position gives the gap (e.g.
    /// `mesh.outer_faces_on_node_set("ymax")`).
    pub faces: Vec<Face>,
    pub wall: MouldWall<D>,
    pub region: GapRegion<D>,
    pub porosity_law: GapLaw,
    pub permeability_law: PermeabilityLaw,
    pub anisotropy: Anisotropy<D>,
    /// Spacing of the lateral sample grid of the gap, m (half the particle spacing or finer
    /// recommended; the grid spans the faces' current lateral extent).
    pub sample_spacing: f64,
    /// Width of the linear transition across the region's borders, m (paper 4.2: one smoothing
    /// length; 0 gives a step).
    pub transition_width: f64,
}

impl<const D: usize> GapBinding<D> {
    /// A binding with isotropic permeability and a transition of `transition_width` (m).
    pub fn new(
        faces: Vec<Face>,
        wall: MouldWall<D>,
        region: GapRegion<D>,
        porosity_law: GapLaw,
        permeability_law: PermeabilityLaw,
        sample_spacing: f64,
        transition_width: f64,
    ) -> Self {
        Self {
            faces,
            wall,
            region,
            porosity_law,
            permeability_law,
            anisotropy: Anisotropy::Isotropic,
            sample_spacing,
            transition_width,
        }
    }

    /// Checks laws, wall, region, spacing and that the faces refer to nodes below `n_nodes`.
    pub fn validate(&self, n_nodes: usize) -> Result<(), CoupledError> {
        self.compile(n_nodes).map(|_| ())
    }

    fn compile(&self, n_nodes: usize) -> Result<Compiled<D>, CoupledError> {
        let bad = |m: String| Err(CoupledError::InvalidGapMedium(m));
        if !(2..=3).contains(&D) {
            return bad(format!("dimension must be 2 or 3, found {D}"));
        }
        self.porosity_law.validate()?;
        self.permeability_law.validate()?;
        let inverse_shape = self.anisotropy.inverse_shape()?;
        let (axis, sign) = self.wall.axis()?;
        if self.faces.is_empty() {
            return bad("the face set is empty".into());
        }
        let npf = if D == 2 { 2 } else { 4 };
        for (i, f) in self.faces.iter().enumerate() {
            if f.nodes().len() != npf {
                return bad(format!(
                    "face {i} has {} nodes, expected {npf} for D = {D}",
                    f.nodes().len()
                ));
            }
            if let Some(n) = f.nodes().iter().find(|&&n| n >= n_nodes) {
                return bad(format!(
                    "face {i} refers to node {n}, expected an index below the node count {n_nodes}"
                ));
            }
        }
        if !(self.sample_spacing.is_finite() && self.sample_spacing > 0.0) {
            return bad(format!(
                "sample_spacing must be finite and > 0, found {} m",
                self.sample_spacing
            ));
        }
        if !(self.transition_width.is_finite() && self.transition_width >= 0.0) {
            return bad(format!(
                "transition_width must be finite and >= 0, found {} m",
                self.transition_width
            ));
        }
        let (min, max) = match self.region {
            GapRegion::Box { min, max } | GapRegion::Lateral { min, max } => (min, max),
        };
        for k in 0..D {
            let lateral_only = matches!(self.region, GapRegion::Lateral { .. });
            if lateral_only && k == axis {
                continue;
            }
            if !(min[k].is_finite() && max[k].is_finite() && max[k] > min[k]) {
                return bad(format!(
                    "region needs finite min < max on axis {k}, found ({}, {}) m",
                    min[k], max[k]
                ));
            }
        }
        Ok(Compiled {
            axis,
            sign,
            inverse_shape,
        })
    }
}

/// Derived constants of a validated binding.
#[derive(Debug, Clone, Copy)]
struct Compiled<const D: usize> {
    axis: usize,
    sign: f64,
    inverse_shape: SMatrix<f64, D, D>,
}

/// The gap of one binding sampled on its lateral grid.
#[derive(Debug, Clone)]
struct GapField {
    /// Lateral axes (all but the wall normal), in order.
    lateral: [usize; 2],
    n_lateral: usize,
    origin: [f64; 2],
    spacing: [f64; 2],
    dims: [usize; 2],
    /// Gap at each node (m), node `(i, j)` at `i + dims[0] j`.
    gap: Vec<f64>,
}

impl GapField {
    fn gap_at(&self, lat: [f64; 2]) -> f64 {
        let mut base = [0usize; 2];
        let mut frac = [0.0f64; 2];
        for a in 0..self.n_lateral {
            let n = self.dims[a];
            if n < 2 {
                continue;
            }
            let s = ((lat[a] - self.origin[a]) / self.spacing[a]).clamp(0.0, (n - 1) as f64);
            let i = (s.floor() as usize).min(n - 2);
            base[a] = i;
            frac[a] = s - i as f64;
        }
        if self.n_lateral == 1 {
            let i = base[0];
            if self.dims[0] < 2 {
                return self.gap[0];
            }
            return self.gap[i] * (1.0 - frac[0]) + self.gap[i + 1] * frac[0];
        }
        let (nx, ny) = (self.dims[0], self.dims[1]);
        let at = |i: usize, j: usize| self.gap[i.min(nx - 1) + nx * j.min(ny - 1)];
        let (i, j) = (base[0], base[1]);
        let (fx, fy) = (frac[0], frac[1]);
        at(i, j) * (1.0 - fx) * (1.0 - fy)
            + at(i + 1, j) * fx * (1.0 - fy)
            + at(i, j + 1) * (1.0 - fx) * fy
            + at(i + 1, j + 1) * fx * fy
    }
}

/// Samples the gap of `binding` from the node positions (m).
fn sample_gap<const D: usize>(
    binding: &GapBinding<D>,
    c: &Compiled<D>,
    nodes: &[SVector<f64, D>],
) -> Result<GapField, CoupledError> {
    let mut lateral = [0usize; 2];
    let mut n_lateral = 0;
    for k in 0..D {
        if k != c.axis {
            lateral[n_lateral] = k;
            n_lateral += 1;
        }
    }
    let wall = binding.wall.point[c.axis];
    // normal distance from the wall of a point
    let height = |x: &SVector<f64, D>| c.sign * (x[c.axis] - wall);
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for f in &binding.faces {
        for &n in f.nodes() {
            let x = &nodes[n];
            if x.iter().any(|v| !v.is_finite()) {
                return Err(CoupledError::InvalidGapMedium(format!(
                    "node {n} of the face set has a non-finite position {:?} m",
                    x.as_slice()
                )));
            }
            for a in 0..n_lateral {
                lo[a] = lo[a].min(x[lateral[a]]);
                hi[a] = hi[a].max(x[lateral[a]]);
            }
        }
    }
    let mut dims = [1usize; 2];
    let mut spacing = [1.0f64; 2];
    for a in 0..n_lateral {
        let extent = hi[a] - lo[a];
        let n = ((extent / binding.sample_spacing).ceil() as usize).max(1) + 1;
        dims[a] = n;
        spacing[a] = if extent > 0.0 {
            extent / (n - 1) as f64
        } else {
            1.0
        };
    }
    let total = dims[0] * dims[1];
    let mut gap = vec![f64::INFINITY; total];
    let eps = 1e-12;
    let node_lat =
        |i: usize, j: usize| [lo[0] + i as f64 * spacing[0], lo[1] + j as f64 * spacing[1]];
    // index range of grid nodes within [a, b] along lateral axis `ax`
    let range = |ax: usize, a: f64, b: f64| -> (usize, usize) {
        let s0 = ((a - lo[ax]) / spacing[ax] - eps).ceil().max(0.0) as usize;
        let s1 = (((b - lo[ax]) / spacing[ax] + eps).floor().max(0.0) as usize).min(dims[ax] - 1);
        (s0, s1)
    };
    for f in &binding.faces {
        let fnodes = f.nodes();
        if n_lateral == 1 {
            let (pa, pb) = (&nodes[fnodes[0]], &nodes[fnodes[1]]);
            let (la, lb) = (pa[lateral[0]], pb[lateral[0]]);
            let (za, zb) = (height(pa), height(pb));
            let (s0, s1) = range(0, la.min(lb), la.max(lb));
            for i in s0..=s1 {
                if i >= dims[0] {
                    break;
                }
                let l = node_lat(i, 0)[0];
                let z = if (lb - la).abs() > 0.0 {
                    za + (zb - za) * ((l - la) / (lb - la)).clamp(0.0, 1.0)
                } else {
                    za.min(zb)
                };
                gap[i] = gap[i].min(z);
            }
        } else {
            for tri in [[0usize, 1, 2], [0, 2, 3]] {
                let p: Vec<([f64; 2], f64)> = tri
                    .iter()
                    .map(|&t| {
                        let x = &nodes[fnodes[t]];
                        ([x[lateral[0]], x[lateral[1]]], height(x))
                    })
                    .collect();
                let det = (p[1].0[0] - p[0].0[0]) * (p[2].0[1] - p[0].0[1])
                    - (p[2].0[0] - p[0].0[0]) * (p[1].0[1] - p[0].0[1]);
                if det.abs() <= 0.0 {
                    continue;
                }
                let bx = (
                    p.iter().map(|q| q.0[0]).fold(f64::INFINITY, f64::min),
                    p.iter().map(|q| q.0[0]).fold(f64::NEG_INFINITY, f64::max),
                );
                let by = (
                    p.iter().map(|q| q.0[1]).fold(f64::INFINITY, f64::min),
                    p.iter().map(|q| q.0[1]).fold(f64::NEG_INFINITY, f64::max),
                );
                let (i0, i1) = range(0, bx.0, bx.1);
                let (j0, j1) = range(1, by.0, by.1);
                for j in j0..=j1.min(dims[1] - 1) {
                    for i in i0..=i1.min(dims[0] - 1) {
                        let l = node_lat(i, j);
                        let u = ((l[0] - p[0].0[0]) * (p[2].0[1] - p[0].0[1])
                            - (p[2].0[0] - p[0].0[0]) * (l[1] - p[0].0[1]))
                            / det;
                        let v = ((p[1].0[0] - p[0].0[0]) * (l[1] - p[0].0[1])
                            - (l[0] - p[0].0[0]) * (p[1].0[1] - p[0].0[1]))
                            / det;
                        let tol = 1e-9;
                        if u < -tol || v < -tol || u + v > 1.0 + tol {
                            continue;
                        }
                        let z = p[0].1 + (p[1].1 - p[0].1) * u + (p[2].1 - p[0].1) * v;
                        let k = i + dims[0] * j;
                        gap[k] = gap[k].min(z);
                    }
                }
            }
        }
    }
    // nodes no face covers (holes of a non-convex face set) take a covered neighbour's value
    if gap.iter().all(|g| !g.is_finite()) {
        return Err(CoupledError::InvalidGapMedium(
            "the face set covers no sample of the lateral grid".into(),
        ));
    }
    while gap.iter().any(|g| !g.is_finite()) {
        let prev = gap.clone();
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let k = i + dims[0] * j;
                if prev[k].is_finite() {
                    continue;
                }
                let mut nb = Vec::with_capacity(4);
                if i > 0 {
                    nb.push(prev[k - 1]);
                }
                if i + 1 < dims[0] {
                    nb.push(prev[k + 1]);
                }
                if j > 0 {
                    nb.push(prev[k - dims[0]]);
                }
                if j + 1 < dims[1] {
                    nb.push(prev[k + dims[0]]);
                }
                if let Some(v) = nb.into_iter().find(|v| v.is_finite()) {
                    gap[k] = v;
                }
            }
        }
    }
    Ok(GapField {
        lateral,
        n_lateral,
        origin: lo,
        spacing,
        dims,
        gap,
    })
}

/// One sampled binding.
#[derive(Debug, Clone)]
struct SampledBinding<const D: usize> {
    binding: Arc<GapBinding<D>>,
    compiled: Compiled<D>,
    field: GapField,
}

impl<const D: usize> SampledBinding<D> {
    /// Signed distance of `x` inside the region's border (m; negative outside).
    fn inside_distance(&self, x: &SVector<f64, D>) -> f64 {
        let (min, max, skip) = match self.binding.region {
            GapRegion::Box { min, max } => (min, max, usize::MAX),
            GapRegion::Lateral { min, max } => (min, max, self.compiled.axis),
        };
        let mut d = f64::INFINITY;
        for k in 0..D {
            if k == skip {
                continue;
            }
            d = d.min(x[k] - min[k]).min(max[k] - x[k]);
        }
        d
    }

    fn gap_at(&self, x: &SVector<f64, D>) -> f64 {
        let f = &self.field;
        let mut lat = [0.0; 2];
        for a in 0..f.n_lateral {
            lat[a] = x[f.lateral[a]];
        }
        f.gap_at(lat)
    }

    fn own_properties(&self, x: &SVector<f64, D>) -> PorousProperties<D> {
        let gap = self.gap_at(x);
        let b = &self.binding;
        let phi = b.porosity_law.porosity(gap);
        let kinv = b.permeability_law.inverse_permeability(phi);
        PorousProperties {
            porosity: phi,
            inverse_permeability: self.compiled.inverse_shape * kinv,
        }
    }
}

/// A porous medium whose porosity and permeability follow the local gap between mould walls and
/// deformed FE face sets ([`GapBinding`]s), over a fallback medium; implements
/// [`sph::PorousMedium`]. Immutable once sampled: [`GapPorousMedium::resampled`] makes the
/// medium of new node positions (the coupled driver installs it in the SPH configuration).
#[derive(Debug, Clone)]
pub struct GapPorousMedium<const D: usize> {
    bindings: Vec<SampledBinding<D>>,
    fallback: Option<Arc<dyn PorousMedium<D>>>,
}

impl<const D: usize> GapPorousMedium<D> {
    /// Validates the bindings against the node count and samples their gaps at the node
    /// positions (m). `fallback`: the medium outside every region (`None`: open space). Where
    /// regions overlap, the first binding wins.
    pub fn new(
        bindings: Vec<GapBinding<D>>,
        fallback: Option<Arc<dyn PorousMedium<D>>>,
        node_positions: &[SVector<f64, D>],
    ) -> Result<Self, CoupledError> {
        let mut sampled = Vec::with_capacity(bindings.len());
        for (i, b) in bindings.into_iter().enumerate() {
            let compiled = b
                .compile(node_positions.len())
                .map_err(|e| CoupledError::InvalidGapMedium(format!("binding {i}: {e}")))?;
            let field = sample_gap(&b, &compiled, node_positions)?;
            sampled.push(SampledBinding {
                binding: Arc::new(b),
                compiled,
                field,
            });
        }
        Ok(Self {
            bindings: sampled,
            fallback,
        })
    }

    /// The same bindings and fallback sampled at new node positions (m).
    pub fn resampled(&self, node_positions: &[SVector<f64, D>]) -> Result<Self, CoupledError> {
        let mut bindings = Vec::with_capacity(self.bindings.len());
        for b in &self.bindings {
            if let Some(n) = b
                .binding
                .faces
                .iter()
                .flat_map(|f| f.nodes().iter())
                .find(|&&n| n >= node_positions.len())
            {
                return Err(CoupledError::InvalidGapMedium(format!(
                    "face node {n} is beyond the {} node positions given",
                    node_positions.len()
                )));
            }
            bindings.push(SampledBinding {
                binding: b.binding.clone(),
                compiled: b.compiled,
                field: sample_gap(&b.binding, &b.compiled, node_positions)?,
            });
        }
        Ok(Self {
            bindings,
            fallback: self.fallback.clone(),
        })
    }

    /// A copy with one more binding, sampled at `node_positions` (m).
    pub fn with_binding(
        &self,
        binding: GapBinding<D>,
        node_positions: &[SVector<f64, D>],
    ) -> Result<Self, CoupledError> {
        let extra = Self::new(vec![binding], None, node_positions)?;
        let mut out = self.clone();
        out.bindings.extend(extra.bindings);
        Ok(out)
    }

    /// Number of bindings.
    pub fn len(&self) -> usize {
        self.bindings.len()
    }

    /// True without bindings.
    pub fn is_empty(&self) -> bool {
        self.bindings.is_empty()
    }

    /// The sampled gap (m) of binding `i` at the lateral position of `x` (None: no such binding).
    pub fn gap(&self, i: usize, x: &SVector<f64, D>) -> Option<f64> {
        self.bindings.get(i).map(|b| b.gap_at(x))
    }

    /// The medium outside the regions.
    pub fn fallback(&self) -> Option<&Arc<dyn PorousMedium<D>>> {
        self.fallback.as_ref()
    }

    fn fallback_at(&self, x: &SVector<f64, D>) -> PorousProperties<D> {
        self.fallback
            .as_ref()
            .map_or_else(PorousProperties::open, |m| m.properties(x))
    }
}

impl<const D: usize> SampledBinding<D> {
    /// Weight of the binding's own properties at `x` (the linear transition across the
    /// region's borders, see [`GapBinding::transition_width`]).
    fn weight(&self, x: &SVector<f64, D>) -> f64 {
        let d = self.inside_distance(x);
        let w = self.binding.transition_width;
        if w > 0.0 {
            (0.5 + d / w).clamp(0.0, 1.0)
        } else if d >= 0.0 {
            1.0
        } else {
            0.0
        }
    }
}

impl<const D: usize> GapPorousMedium<D> {
    /// Velocity of the fibre bed at `x` (m/s), from this medium and `later`, the same bindings
    /// sampled `tau` seconds later (e.g. at `x + v tau` of the FE nodes): the bed between the
    /// mould wall and the face relaxes uniformly with the gap (the fibre conservation of the
    /// gap law), so a point at height `z` above the wall moves along the wall normal at
    /// `(z / g) dg/dt`, `g` the gap there (0 at the wall, the face's normal speed at the face;
    /// `z / g` clamped to [0, 1]). Weighted as the properties across the region's borders; zero
    /// outside every region. Darcy's law holds for the resin's motion relative to this bed.
    pub fn fibre_velocity(&self, later: &Self, tau: f64, x: &SVector<f64, D>) -> SVector<f64, D> {
        for (b, l) in self.bindings.iter().zip(&later.bindings) {
            let t = b.weight(x);
            if t <= 0.0 {
                continue;
            }
            let g = b.gap_at(x);
            if !(g > 0.0 && tau > 0.0) {
                return SVector::zeros();
            }
            let rate = (l.gap_at(x) - g) / tau;
            let c = b.compiled;
            let z = c.sign * (x[c.axis] - b.binding.wall.point[c.axis]);
            let mut v = SVector::<f64, D>::zeros();
            v[c.axis] = t * c.sign * rate * (z / g).clamp(0.0, 1.0);
            return v;
        }
        SVector::zeros()
    }
}

impl<const D: usize> PorousMedium<D> for GapPorousMedium<D> {
    fn properties(&self, x: &SVector<f64, D>) -> PorousProperties<D> {
        for b in &self.bindings {
            let t = b.weight(x);
            if t <= 0.0 {
                continue;
            }
            let own = b.own_properties(x);
            if t >= 1.0 {
                return own;
            }
            return self.fallback_at(x).lerp(&own, t);
        }
        self.fallback_at(x)
    }
}

fn check_table(
    name: &str,
    xname: &str,
    x: &[f64],
    yname: &str,
    y: &[f64],
) -> Result<(), CoupledError> {
    let bad = |m: String| Err(CoupledError::InvalidGapMedium(m));
    if x.len() < 2 || x.len() != y.len() {
        return bad(format!(
            "{name}: needs at least 2 points and as many {yname} values as {xname} values, found {} and {}",
            x.len(),
            y.len()
        ));
    }
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return bad(format!(
            "{name}: values must be finite, found {x:?} / {y:?}"
        ));
    }
    if x.windows(2).any(|w| w[1] <= w[0]) {
        return bad(format!(
            "{name}: {xname} must be strictly increasing, found {x:?}"
        ));
    }
    Ok(())
}

/// Piecewise linear interpolation through `(x, y)`, clamped to the end values.
fn piecewise_linear(x: &[f64], y: &[f64], at: f64) -> f64 {
    let n = x.len();
    if at <= x[0] {
        return y[0];
    }
    if at >= x[n - 1] {
        return y[n - 1];
    }
    let i = x.partition_point(|&v| v <= at).clamp(1, n - 1);
    let t = (at - x[i - 1]) / (x[i] - x[i - 1]);
    y[i - 1] + (y[i] - y[i - 1]) * t
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::Mesh;
    use nalgebra::Vector2;

    #[test]
    fn laws_and_validation() {
        let law = GapLaw::FibreConservation {
            fibre_volume_fraction_0: 0.5,
            gap_0: 4e-3,
        };
        assert!((law.porosity(5e-3) - 0.6).abs() < 1e-15);
        assert_eq!(law.porosity(-1.0), MIN_POROSITY);
        let t = GapLaw::Table {
            gap: vec![1e-3, 2e-3],
            porosity: vec![0.3, 0.5],
        };
        t.validate().unwrap();
        assert!((t.porosity(1.5e-3) - 0.4).abs() < 1e-15);
        assert_eq!(t.porosity(9.0), 0.5);
        let err = GapLaw::Table {
            gap: vec![2e-3, 1e-3],
            porosity: vec![0.3, 0.5],
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("strictly increasing"), "{err}");
        assert!(GapLaw::Table {
            gap: vec![1e-3, 2e-3],
            porosity: vec![0.5, 1.2],
        }
        .validate()
        .is_err());
        let kc = PermeabilityLaw::KozenyCarman { constant: 1e-9 };
        assert!((kc.permeability(0.5) - 1e-9 * 0.125 / 0.25).abs() < 1e-24);
        assert_eq!(kc.inverse_permeability(1.0), 0.0);
        let kt = PermeabilityLaw::Table {
            porosity: vec![0.4, 0.6],
            permeability: vec![1e-10, 1e-8],
        };
        assert!((kt.permeability(0.5) - 1e-9).abs() < 1e-21);
        assert!(PermeabilityLaw::Table {
            porosity: vec![0.4, 0.6],
            permeability: vec![1e-10, 0.0],
        }
        .validate()
        .is_err());
    }

    #[test]
    fn the_fibre_bed_relaxes_uniformly_with_the_gap() {
        // face at y = 0.02 (block top), wall at y = 0.03 (normal -y): gap 0.01 m; the face
        // moves away from the wall at 1e-3 m/s
        let mesh = Mesh::<2>::block([0.0, 0.0], [0.1, 0.02], [5, 2]).unwrap();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        let nodes: Vec<Vector2<f64>> = mesh.nodes().to_vec();
        let b = GapBinding::new(
            faces,
            MouldWall {
                point: Vector2::new(0.0, 0.03),
                normal: Vector2::new(0.0, -1.0),
            },
            GapRegion::Lateral {
                min: Vector2::new(0.0, 0.0),
                max: Vector2::new(0.1, 0.0),
            },
            GapLaw::FibreConservation {
                fibre_volume_fraction_0: 0.5,
                gap_0: 0.01,
            },
            PermeabilityLaw::KozenyCarman { constant: 1e-9 },
            0.003,
            0.004,
        );
        let m = GapPorousMedium::new(vec![b], None, &nodes).unwrap();
        let tau = 1e-4;
        let later: Vec<Vector2<f64>> = nodes
            .iter()
            .map(|x| Vector2::new(x[0], x[1] - 1e-3 * tau))
            .collect();
        let l = m.resampled(&later).unwrap();
        // z from the wall: 0 at the wall, the face speed at the face, linear between
        for (y, share) in [
            (0.03, 0.0),
            (0.0275, 0.25),
            (0.025, 0.5),
            (0.02, 1.0),
            (0.01, 1.0),
        ] {
            let v = m.fibre_velocity(&l, tau, &Vector2::new(0.05, y));
            assert!(
                (v[1] + 1e-3 * share).abs() < 1e-12 && v[0] == 0.0,
                "y = {y}: {v:?}"
            );
        }
        // across the lateral border the transition weight (here 1/2 at x = 0), none outside
        let v = m.fibre_velocity(&l, tau, &Vector2::new(0.0, 0.025));
        assert!((v[1] + 0.25e-3).abs() < 1e-12, "{v:?}");
        assert_eq!(
            m.fibre_velocity(&l, tau, &Vector2::new(-0.01, 0.025)),
            Vector2::zeros()
        );
        // a face at rest: no motion
        assert_eq!(
            m.fibre_velocity(&m, tau, &Vector2::new(0.05, 0.025)),
            Vector2::zeros()
        );
    }

    #[test]
    fn gap_follows_a_tilted_face() {
        let mesh = Mesh::<2>::block([0.0, 0.0], [0.1, 0.02], [5, 2]).unwrap();
        let faces = mesh.outer_faces_on_node_set("ymax").unwrap();
        // face tilted: u_y = -0.002 x / 0.1
        let nodes: Vec<Vector2<f64>> = mesh
            .nodes()
            .iter()
            .map(|x| Vector2::new(x[0], x[1] - 0.02 * x[0] * x[1] / 0.02))
            .collect();
        let wall = MouldWall {
            point: Vector2::new(0.0, 0.03),
            normal: Vector2::new(0.0, -1.0),
        };
        let b = GapBinding::new(
            faces,
            wall,
            GapRegion::Lateral {
                min: Vector2::new(-1.0, 0.0),
                max: Vector2::new(1.0, 0.0),
            },
            GapLaw::FibreConservation {
                fibre_volume_fraction_0: 0.5,
                gap_0: 0.01,
            },
            PermeabilityLaw::KozenyCarman { constant: 1e-9 },
            0.003,
            0.0,
        );
        let m = GapPorousMedium::new(vec![b], None, &nodes).unwrap();
        for &x in &[0.0, 0.013, 0.05, 0.0999] {
            let p = Vector2::new(x, 0.025);
            let gap = 0.01 + 0.02 * x;
            assert!((m.gap(0, &p).unwrap() - gap).abs() < 1e-15, "x = {x}");
            let phi = 1.0 - 0.5 * 0.01 / gap;
            assert!((m.properties(&p).porosity - phi).abs() < 1e-14);
        }
        let bad = MouldWall {
            point: Vector2::new(0.0, 0.03),
            normal: Vector2::new(1.0, -1.0),
        };
        let mut b2 = m.bindings[0].binding.as_ref().clone();
        b2.wall = bad;
        let err = b2.validate(nodes.len()).unwrap_err().to_string();
        assert!(err.contains("coordinate axis"), "{err}");
    }
}
