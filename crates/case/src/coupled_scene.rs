//! Deck -> coupled SPH-FE scene (2D): a `[mould]` filling deck with one `[[solid]]`.
//!
//! The SPH side is the mould-filling scene of [`crate::scene`] (walls around the cavity outline,
//! preforms, inlets, vents); the solid lies inside the cavity and its outer faces are the
//! contact surface for the fluid particles. Fill-map nodes inside the solid are not cavity.
//! Preforms with `gap = {...}` become gap specifications (plain data) that the coupled driver
//! turns into gap-dependent porous media. Nothing here runs a solver.

// `!(x > 0.0)` comparisons are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::deck::{Axis, DeckError, LoadedDeck};
use crate::sandwich_model::{oedometric_modulus, SandwichModel};
use crate::scene::SphScene;
use crate::solid::{SolidCondition, SolidSection};
use fem::nalgebra::{SMatrix, Vector2};
use fem::{Face, FeModel, LinearElastic, Mesh, SolverControls};

/// Penalty contact settings of the solid (plain data for `contact::ContactParameters`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSpec {
    /// m
    pub thickness: f64,
    /// Constant stiffness, N/m per metre of depth; `None`: mass-scaled rule.
    pub stiffness: Option<f64>,
    /// Time steps per contact period of the mass-scaled rule.
    pub steps_per_period: f64,
    /// Fraction of critical damping.
    pub damping_ratio: f64,
    /// What the faces receive (`solid.contact.face_load`; default the pore pressure).
    pub face_load: coupled::FaceLoad,
}

/// Boundary particles carried by solid faces (`solid.contact.boundary_particles`).
#[derive(Debug, Clone)]
pub struct BoundaryParticlesSpec {
    /// The faces (outer faces of the named node set).
    pub faces: Vec<Face>,
    /// Rows behind the faces.
    pub layers: usize,
    /// Spacing (the particle spacing), m.
    pub spacing: f64,
    /// The mould wall particles beyond the faces' free ends (`boundary_particles.ends`).
    pub ends: coupled::FaceEnds,
}

/// A unilateral rigid stop on some nodes: along `component`, displacements may only have the
/// sign of `direction` (+1 or -1).
#[derive(Debug, Clone, PartialEq)]
pub struct SupportSpec {
    pub face: String,
    pub nodes: Vec<usize>,
    pub component: usize,
    pub direction: f64,
}

/// A preform whose porosity and permeability follow the gap between a solid face and a wall.
#[derive(Debug, Clone, PartialEq)]
pub struct GapSpec {
    pub preform: String,
    pub face: String,
    /// Outer faces of the solid on the bound node set.
    pub faces: Vec<Face>,
    /// m
    pub wall_point: [f64; 2],
    /// Unit normal, a coordinate axis, from the wall into the cavity.
    pub wall_normal: [f64; 2],
    /// Lateral extent of the region (the preform's box), m.
    pub region_min: [f64; 2],
    pub region_max: [f64; 2],
    /// Lateral extent of the gap binding, m: the region, grown over the inflow boxes (and one
    /// smoothing length behind them) of the gates that open onto it when `gate_medium` is
    /// `gap`.
    pub binding_min: [f64; 2],
    pub binding_max: [f64; 2],
    /// `preform.gap.gate_medium`.
    pub gate_medium: crate::solid::GateMedium,
    pub porosity_law: crate::sandwich_model::GapPorosityLaw,
    pub permeability_law: crate::sandwich_model::PermeabilityLaw,
    /// m
    pub sample_spacing: f64,
    /// m
    pub transition_width: f64,
    /// Gap at the start (mean over the face nodes), m.
    pub initial_gap: f64,
}

/// A ready-to-run coupled scene.
pub struct CoupledScene {
    pub sph: SphScene<2>,
    pub solid_name: String,
    pub fem_model: FeModel<2>,
    /// Outer faces of the solid: the contact surface.
    pub contact_faces: Vec<Face>,
    pub contact: ContactSpec,
    /// Boundary particles on solid faces (`None`: the fluid feels the solid through the
    /// penalty contact only).
    pub boundary_particles: Option<BoundaryParticlesSpec>,
    pub supports: Vec<SupportSpec>,
    pub gaps: Vec<GapSpec>,
    /// The 1D semi-analytic model of the case (paper 5.3), or why the deck has none.
    pub model: Result<SandwichModel, String>,
}

impl CoupledScene {
    pub fn elements(&self) -> usize {
        self.fem_model.mesh.n_elements()
    }
    pub fn nodes(&self) -> usize {
        self.fem_model.mesh.n_nodes()
    }
}

fn fem_err(d: &LoadedDeck, key: &str, e: fem::FemError) -> DeckError {
    d.invalid(key, e.to_string())
}

fn finite_positive(d: &LoadedDeck, key: &str, v: f64, unit: &str) -> Result<(), DeckError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(d.invalid(
            key,
            format!("expected a positive value in {unit}, found {v}"),
        ))
    }
}

fn pair(d: &LoadedDeck, key: &str, v: &[f64]) -> Result<[f64; 2], DeckError> {
    if v.len() != 2 || v.iter().any(|x| !x.is_finite()) {
        return Err(d.invalid(
            key,
            format!("expected 2 finite components (dimension = 2), found {v:?}"),
        ));
    }
    Ok([v[0], v[1]])
}

/// Mean outward unit normal of the outer faces on a node set, and the faces.
fn face_set(
    d: &LoadedDeck,
    key: &str,
    mesh: &Mesh<2>,
    face: &str,
) -> Result<(Vec<Face>, Vector2<f64>), DeckError> {
    let faces = mesh
        .outer_faces_on_node_set(face)
        .map_err(|e| fem_err(d, key, e))?;
    if faces.is_empty() {
        return Err(d.invalid(
            key,
            format!("the node set `{face}` holds no outer face of the mesh"),
        ));
    }
    let mut n = Vector2::zeros();
    for f in &faces {
        n += fem::face_normal(mesh.nodes(), f);
    }
    Ok((faces, n.normalize()))
}

/// The mesh of a solid: a block or a Gmsh file (relative to the deck).
fn solid_mesh(d: &LoadedDeck, key: &str, s: &SolidSection) -> Result<Mesh<2>, DeckError> {
    match (&s.mesh, &s.mesh_file) {
        (Some(b), None) => {
            let origin = pair(d, &format!("{key}.mesh.origin"), &b.origin)?;
            let size = pair(d, &format!("{key}.mesh.size"), &b.size)?;
            for (i, v) in size.iter().enumerate() {
                finite_positive(d, &format!("{key}.mesh.size[{i}]"), *v, "m")?;
            }
            if b.divisions.len() != 2 || b.divisions.iter().any(|n| *n == 0 || *n > 100_000) {
                return Err(d.invalid(
                    &format!("{key}.mesh.divisions"),
                    format!(
                        "expected 2 element counts in 1..=100000, found {:?}",
                        b.divisions
                    ),
                ));
            }
            if (b.divisions[0] as f64) * (b.divisions[1] as f64) > 2e6 {
                return Err(d.invalid(
                    &format!("{key}.mesh.divisions"),
                    format!(
                        "{:?} gives more than 2e6 elements: coarsen it",
                        b.divisions
                    ),
                ));
            }
            Mesh::block(
                origin,
                [origin[0] + size[0], origin[1] + size[1]],
                [b.divisions[0], b.divisions[1]],
            )
            .map_err(|e| fem_err(d, &format!("{key}.mesh"), e))
        }
        (None, Some(file)) => {
            let base = d.file.parent().unwrap_or(std::path::Path::new("."));
            Mesh::<2>::read_msh(&base.join(file))
                .map_err(|e| fem_err(d, &format!("{key}.mesh_file"), e))
        }
        _ => Err(d.invalid(
            key,
            "expected exactly one of mesh = { origin, size, divisions } (m) or mesh_file (Gmsh MSH 4.1)",
        )),
    }
}

/// Builds the coupled scene of a 2D `[mould]` deck with one `[[solid]]`; `sph` is the filling
/// scene already built from the same deck.
pub fn build_coupled(d: &LoadedDeck, mut sph: SphScene<2>) -> Result<CoupledScene, DeckError> {
    let deck = &d.deck;
    if deck.solid.len() != 1 {
        return Err(d.invalid(
            "solid",
            format!(
                "the coupled solver takes exactly one [[solid]], found {}",
                deck.solid.len()
            ),
        ));
    }
    let s = &deck.solid[0];
    let key = format!("solid[0] ({})", s.name);
    let mesh = solid_mesh(d, &key, s)?;
    // Material.
    let m = &s.material;
    let mkey = format!("{key}.material");
    let mut material = LinearElastic::<2>::new(m.young_modulus, m.poisson_ratio, m.density);
    if let Some(rows) = &m.initial_stress {
        if rows.len() != 2 || rows.iter().any(|r| r.len() != 2) {
            return Err(d.invalid(
                &format!("{mkey}.initial_stress"),
                format!("expected a 2 x 2 tensor [[sxx, sxy], [syx, syy]] in Pa, found {rows:?}"),
            ));
        }
        material = material.with_initial_stress(SMatrix::<f64, 2, 2>::from_fn(|i, j| rows[i][j]));
    }
    material
        .validate(&s.name)
        .map_err(|e| fem_err(d, &mkey, e))?;
    let mut model = FeModel::new(mesh.clone());
    model
        .add_part("all", material.clone())
        .map_err(|e| fem_err(d, &mkey, e))?;
    model.controls = SolverControls {
        hourglass_coefficient: s.hourglass_coefficient,
        time_step_safety: s.time_step_safety,
        mass_damping: s.damping,
        ..SolverControls::default()
    };
    // Boundary conditions.
    let mut supports = Vec::new();
    for (i, b) in s.boundary.iter().enumerate() {
        let bkey = format!("{key}.boundary[{i}]");
        let (_, normal) = face_set(d, &format!("{bkey}.face"), &mesh, &b.face)?;
        let axis = normal.iamax();
        let components: Vec<usize> = match (&b.components, b.condition) {
            (Some(c), _) => {
                if c.is_empty() {
                    return Err(d.invalid(
                        &format!("{bkey}.components"),
                        "expected at least one of \"x\", \"y\"",
                    ));
                }
                let mut out = Vec::new();
                for a in c {
                    if *a == Axis::Z {
                        return Err(d.invalid(
                            &format!("{bkey}.components"),
                            "a 2D solid has components \"x\" and \"y\" only",
                        ));
                    }
                    out.push(a.index());
                }
                out
            }
            (None, SolidCondition::Fixed) => vec![0, 1],
            (None, _) => vec![axis],
        };
        match b.condition {
            SolidCondition::Fixed | SolidCondition::Roller => {
                model
                    .fix(&b.face, &components)
                    .map_err(|e| fem_err(d, &bkey, e))?;
            }
            SolidCondition::Support => {
                let nodes = mesh
                    .node_set(&b.face)
                    .map_err(|e| fem_err(d, &format!("{bkey}.face"), e))?
                    .to_vec();
                for c in components {
                    // The face may move into the body: against its outward normal.
                    let direction = if normal[c] > 0.0 { -1.0 } else { 1.0 };
                    // a native unilateral constraint of the FE step (fem::Motion::Support)
                    model
                        .support(&b.face, c, direction)
                        .map_err(|e| fem_err(d, &bkey, e))?;
                    supports.push(SupportSpec {
                        face: b.face.clone(),
                        nodes: nodes.clone(),
                        component: c,
                        direction,
                    });
                }
            }
        }
    }
    // Contact.
    let c = &s.contact;
    let ckey = format!("{key}.contact");
    let h0 = sph
        .particles
        .smoothing_length
        .first()
        .copied()
        .unwrap_or(sph.dp);
    let boundary_particles = match &c.boundary_particles {
        None => None,
        Some(b) => {
            let bkey = format!("{ckey}.boundary_particles");
            let faces = mesh
                .outer_faces_on_node_set(&b.face)
                .map_err(|e| d.invalid(&format!("{bkey}.face"), e.to_string()))?;
            if faces.is_empty() {
                return Err(d.invalid(
                    &format!("{bkey}.face"),
                    format!(
                        "expected a node set with outer faces, found none on {:?}",
                        b.face
                    ),
                ));
            }
            let layers = b
                .layers
                .unwrap_or_else(|| ((2.0 * h0 / sph.dp).ceil() as usize).max(3));
            if layers == 0 {
                return Err(d.invalid(
                    &format!("{bkey}.layers"),
                    "expected at least 1 row, found 0".to_string(),
                ));
            }
            Some(BoundaryParticlesSpec {
                faces,
                layers,
                spacing: sph.dp,
                ends: match b.ends {
                    crate::solid::FaceEndsSection::Static => coupled::FaceEnds::Static,
                    crate::solid::FaceEndsSection::Follow => coupled::FaceEnds::Follow,
                    crate::solid::FaceEndsSection::Carry => coupled::FaceEnds::Carry,
                    crate::solid::FaceEndsSection::Gate => coupled::FaceEnds::Gate,
                    crate::solid::FaceEndsSection::GateCarry => coupled::FaceEnds::GateCarry,
                },
            })
        }
    };
    // with boundary particles the walls hold the first row dp/2 from the face: the contact
    // only guards against penetration
    let default_thickness = if boundary_particles.is_some() {
        0.25 * sph.dp
    } else {
        0.5 * sph.dp
    };
    let contact = ContactSpec {
        thickness: c.thickness.unwrap_or(default_thickness),
        stiffness: c.stiffness,
        steps_per_period: c.steps_per_period.unwrap_or(10.0),
        damping_ratio: c.damping_ratio.unwrap_or(0.0),
        face_load: match c.face_load {
            None | Some(crate::solid::FaceLoadSection::PorePressure) => {
                coupled::FaceLoad::PorePressure
            }
            Some(crate::solid::FaceLoadSection::FluidPhase) => coupled::FaceLoad::FluidPhase,
        },
    };
    finite_positive(d, &format!("{ckey}.thickness"), contact.thickness, "m")?;
    if let Some(k) = contact.stiffness {
        finite_positive(d, &format!("{ckey}.stiffness"), k, "N/m")?;
    }
    if !(contact.steps_per_period.is_finite() && contact.steps_per_period >= 4.0) {
        return Err(d.invalid(
            &format!("{ckey}.steps_per_period"),
            format!(
                "expected a number of steps >= 4 (10 recommended), found {}",
                contact.steps_per_period
            ),
        ));
    }
    if !(contact.damping_ratio >= 0.0 && contact.damping_ratio < 1.0) {
        return Err(d.invalid(
            &format!("{ckey}.damping_ratio"),
            format!(
                "expected a fraction in [0, 1), found {}",
                contact.damping_ratio
            ),
        ));
    }
    let contact_faces = mesh.outer_faces();
    // Gap-bound preforms.
    let h = sph
        .particles
        .smoothing_length
        .first()
        .copied()
        .unwrap_or(sph.dp);
    let mut gaps = Vec::new();
    for (i, p) in deck.preform.iter().enumerate() {
        let Some(g) = &p.gap else { continue };
        let gkey = format!("preform[{i}] ({}).gap", p.name);
        if g.solid != s.name {
            return Err(d.invalid(
                &format!("{gkey}.solid"),
                format!(
                    "no [[solid]] named `{}` (the deck has `{}`)",
                    g.solid, s.name
                ),
            ));
        }
        let (faces, _) = face_set(d, &format!("{gkey}.face"), &mesh, &g.face)?;
        let wall_point = pair(d, &format!("{gkey}.wall_point"), &g.wall_point)?;
        let wall_normal = pair(d, &format!("{gkey}.wall_normal"), &g.wall_normal)?;
        let axis = if wall_normal[0] == 0.0 && wall_normal[1].abs() == 1.0 {
            1
        } else if wall_normal[1] == 0.0 && wall_normal[0].abs() == 1.0 {
            0
        } else {
            return Err(d.invalid(
                &format!("{gkey}.wall_normal"),
                format!(
                    "expected a unit coordinate axis ([1, 0], [0, -1], ...), found {wall_normal:?}"
                ),
            ));
        };
        let nodes = mesh
            .node_set(&g.face)
            .map_err(|e| fem_err(d, &format!("{gkey}.face"), e))?;
        let initial_gap = nodes
            .iter()
            .map(|&n| (mesh.nodes()[n][axis] - wall_point[axis]) * wall_normal[axis])
            .sum::<f64>()
            / nodes.len() as f64;
        if !(initial_gap > 0.0) {
            return Err(d.invalid(
                &format!("{gkey}.wall_point"),
                format!("the face `{}` lies {initial_gap} m from the wall along its normal: expected it in front of the wall (> 0)", g.face),
            ));
        }
        let Some(crate::geometry::Shape::Box { min, max }) = &p.shape else {
            return Err(d.invalid(
                &format!("preform[{i}] ({}).shape", p.name),
                "a gap-bound preform needs a box shape (its lateral extent is the gap region)",
            ));
        };
        let porosity_law = g.porosity_law.to_model(initial_gap);
        let permeability_law = g.permeability_law.to_model();
        porosity_law
            .validate()
            .map_err(|e| d.invalid(&format!("{gkey}.porosity_law"), e.to_string()))?;
        permeability_law
            .validate()
            .map_err(|e| d.invalid(&format!("{gkey}.permeability_law"), e.to_string()))?;
        let sample_spacing = g.sample_spacing.unwrap_or(0.5 * sph.dp);
        finite_positive(d, &format!("{gkey}.sample_spacing"), sample_spacing, "m")?;
        let transition_width = g.transition_width.unwrap_or(h);
        if !(transition_width.is_finite() && transition_width >= 0.0) {
            return Err(d.invalid(
                &format!("{gkey}.transition_width"),
                format!("expected a width >= 0 in m, found {transition_width}"),
            ));
        }
        gaps.push(GapSpec {
            preform: p.name.clone(),
            face: g.face.clone(),
            faces,
            wall_point,
            wall_normal,
            region_min: [min[0], min[1]],
            region_max: [max[0], max[1]],
            binding_min: [min[0], min[1]],
            binding_max: [max[0], max[1]],
            gate_medium: g.gate_medium,
            porosity_law,
            permeability_law,
            sample_spacing,
            transition_width,
            initial_gap,
        });
    }
    // Fill-map nodes inside the solid are not cavity.
    if let Some(f) = &mut sph.filling {
        let (lo, hi) = bounds(&mesh);
        let g = f.fill_grid;
        let eps = 1e-9 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
        for j in 0..g.ny {
            for i in 0..g.nx {
                let p = g.point(i, j);
                if p[0] > lo[0] + eps
                    && p[0] < hi[0] - eps
                    && p[1] > lo[1] + eps
                    && p[1] < hi[1] - eps
                {
                    let k = i + g.nx * j;
                    f.cavity[k] = false;
                    f.preform_of_node[k] = None;
                }
            }
        }
    }
    carry_gap_preforms_into_gates(d, &mut sph, &mut gaps)?;
    let model_1d = sandwich_model(d, &mesh, &material, &supports, &gaps);
    Ok(CoupledScene {
        sph,
        solid_name: s.name.clone(),
        fem_model: model,
        contact_faces,
        contact,
        boundary_particles,
        supports,
        gaps,
        model: model_1d,
    })
}

/// The static medium of a coupled scene with every gate on a gap-bound preform carrying that
/// preform's deck properties, unblended, over its whole inflow box (and one smoothing length
/// behind it). A gap-bound preform fills the whole gap (its medium has no transition across the
/// thickness), so the gate's particles must not see the static map's bands at the cavity walls
/// either: they leave the gate with the skin's porosity, mass `rho0 phi dp^2`, across the
/// whole gate (paper 4.2-4.3).
#[derive(Debug)]
struct GateCarriedMedium {
    inner: std::sync::Arc<dyn sph::PorousMedium<2>>,
    gates: Vec<CarriedGate>,
}

/// A gate box of [`GateCarriedMedium`].
#[derive(Debug, Clone, Copy)]
struct CarriedGate {
    /// Exit centre, m.
    exit: Vector2<f64>,
    /// Unit inflow direction.
    direction: Vector2<f64>,
    /// Half-axis of the exit face, m.
    half_axis: Vector2<f64>,
    /// Extent behind the exit, m.
    behind: f64,
    properties: sph::PorousProperties<2>,
}

impl sph::PorousMedium<2> for GateCarriedMedium {
    fn properties(&self, x: &Vector2<f64>) -> sph::PorousProperties<2> {
        for g in &self.gates {
            let r = x - g.exit;
            let s = r.dot(&g.direction);
            let along = r.dot(&g.half_axis).abs() / g.half_axis.norm_squared();
            if s <= 0.0 && s >= -g.behind && along <= 1.0 {
                return g.properties;
            }
        }
        self.inner.properties(x)
    }
}

/// Installs [`GateCarriedMedium`] for the gates whose exit opens onto a gap-bound preform (the
/// medium before the coupled driver installs the gap medium, and with `gate_medium = "static"`
/// after), and with `gate_medium = "gap"` grows the preform's gap binding over those gates'
/// boxes (see [`GapSpec::binding_min`]).
fn carry_gap_preforms_into_gates(
    d: &LoadedDeck,
    sph: &mut SphScene<2>,
    gaps: &mut [GapSpec],
) -> Result<(), DeckError> {
    let Some(inner) = sph.config.porous.clone() else {
        return Ok(());
    };
    let h = sph
        .particles
        .smoothing_length
        .first()
        .copied()
        .unwrap_or(sph.dp);
    let mut gates = Vec::new();
    for inlet in &sph.config.inlets {
        let sph::InletGeometry::Gate {
            exit_centre,
            direction,
            face_half_axes,
            depth,
        } = &inlet.geometry
        else {
            continue;
        };
        let ahead = exit_centre + direction * (0.01 * sph.dp);
        let Some(g) = gaps
            .iter_mut()
            .find(|g| (0..2).all(|k| ahead[k] >= g.region_min[k] && ahead[k] <= g.region_max[k]))
        else {
            continue;
        };
        if g.gate_medium == crate::solid::GateMedium::Gap {
            // the box lies behind the exit, against the inflow direction (a coordinate axis
            // for a gate on a box region's border; others keep the static medium)
            for k in 0..2 {
                if direction[k] > 0.5 {
                    g.binding_min[k] = g.binding_min[k].min(exit_centre[k] - depth - h);
                } else if direction[k] < -0.5 {
                    g.binding_max[k] = g.binding_max[k].max(exit_centre[k] + depth + h);
                }
            }
        }
        let Some((i, p)) = d
            .deck
            .preform
            .iter()
            .enumerate()
            .find(|(_, p)| p.name == g.preform)
        else {
            continue;
        };
        let key = format!("preform[{i}] ({})", p.name);
        let k = p
            .permeability
            .tensor(2)
            .map_err(|e| d.invalid(&format!("{key}.permeability"), e))?;
        let props = sph::PorousProperties::from_permeability(
            p.porosity,
            SMatrix::<f64, 2, 2>::new(k[0][0], k[0][1], k[1][0], k[1][1]),
        )
        .map_err(|e| d.invalid(&key, e.to_string()))?;
        gates.push(CarriedGate {
            exit: *exit_centre,
            direction: *direction,
            half_axis: face_half_axes[0],
            behind: depth + h,
            properties: props,
        });
    }
    if !gates.is_empty() {
        sph.config.porous = Some(std::sync::Arc::new(GateCarriedMedium { inner, gates }));
    }
    Ok(())
}

fn bounds(mesh: &Mesh<2>) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for x in mesh.nodes() {
        for i in 0..2 {
            lo[i] = lo[i].min(x[i]);
            hi[i] = hi[i].max(x[i]);
        }
    }
    (lo, hi)
}

/// The 1D model of a sandwich deck: one gap-bound preform whose face carries a `support`, the
/// core thickness its extent along the wall normal, sigma0 the initial compression across it,
/// Q the total inlet flow rate per metre of depth.
fn sandwich_model(
    d: &LoadedDeck,
    mesh: &Mesh<2>,
    material: &LinearElastic<2>,
    supports: &[SupportSpec],
    gaps: &[GapSpec],
) -> Result<SandwichModel, String> {
    let deck = &d.deck;
    let [g] = gaps else {
        return Err(format!(
            "the 1D model needs exactly one gap-bound preform, found {}",
            gaps.len()
        ));
    };
    let axis = if g.wall_normal[1] != 0.0 { 1 } else { 0 };
    if !supports
        .iter()
        .any(|s| s.face == g.face && s.component == axis)
    {
        return Err(format!(
            "the 1D model needs a `support` condition on the gap face `{}`",
            g.face
        ));
    }
    let thickness = deck.mould.as_ref().map_or(1.0, |m| m.thickness);
    let mut q = 0.0;
    for i in &deck.inlet {
        match i.drive(thickness) {
            Ok(crate::mould::InletDrive::FlowRate(v)) => q += v / thickness,
            _ => return Err("the 1D model needs flow-rate inlets".into()),
        }
    }
    let (lo, hi) = bounds(mesh);
    let sigma0 = -material.initial_stress[(axis, axis)];
    if deck.fluid.rheology.is_some() {
        return Err("the 1D model is Newtonian: give fluid.viscosity, not fluid.rheology".into());
    }
    let m = SandwichModel {
        viscosity: deck.fluid.newtonian_viscosity(),
        flow_rate: q,
        skin_thickness: g.initial_gap,
        core_thickness: hi[axis] - lo[axis],
        core_oedometric_modulus: oedometric_modulus(
            material.youngs_modulus,
            material.poisson_ratio,
        ),
        core_initial_stress: sigma0.max(0.0),
        porosity_law: g.porosity_law.clone(),
        permeability_law: g.permeability_law.clone(),
    };
    m.validate().map_err(|e| e.to_string())?;
    Ok(m)
}

impl SupportSpec {
    /// Enforces the stop on the FE state after a step: a node that moved against `direction`
    /// is put back on its initial position along `component`, and its velocity component
    /// pointing against `direction` is removed.
    pub fn enforce(
        supports: &[SupportSpec],
        fem: &mut fem::FeSolver<2>,
    ) -> Result<(), fem::FemError> {
        if supports.is_empty() {
            return Ok(());
        }
        let mut u = fem.displacements().to_vec();
        let mut v = fem.velocities().to_vec();
        let mut changed = false;
        for s in supports {
            for &n in &s.nodes {
                if u[n][s.component] * s.direction < 0.0 {
                    u[n][s.component] = 0.0;
                    changed = true;
                }
                if v[n][s.component] * s.direction < 0.0 && u[n][s.component] == 0.0 {
                    v[n][s.component] = 0.0;
                    changed = true;
                }
            }
        }
        if changed {
            fem.set_displacements(&u)?;
            fem.set_velocities(&v)?;
        }
        Ok(())
    }
}

/// A coupled simulation of a scene, with the supports to enforce after every step.
pub struct CoupledRun {
    pub sim: coupled::CoupledSimulation<2>,
    pub supports: Vec<SupportSpec>,
}

impl CoupledRun {
    /// One coupled step (the supports are constraints of the FE model, enforced in its step).
    pub fn step(&mut self) -> Result<coupled::CoupledStepInfo, String> {
        self.sim.step().map_err(|e| e.to_string())
    }
}

impl GapSpec {
    /// The coupled crate's binding.
    pub fn binding(&self) -> coupled::GapBinding<2> {
        use crate::sandwich_model::{GapPorosityLaw, PermeabilityLaw};
        let porosity_law = match &self.porosity_law {
            GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0,
                gap_0,
            } => coupled::GapLaw::FibreConservation {
                fibre_volume_fraction_0: *fibre_volume_fraction_0,
                gap_0: *gap_0,
            },
            GapPorosityLaw::Table { gap, porosity } => coupled::GapLaw::Table {
                gap: gap.clone(),
                porosity: porosity.clone(),
            },
        };
        let permeability_law = match &self.permeability_law {
            PermeabilityLaw::KozenyCarman { constant } => coupled::PermeabilityLaw::KozenyCarman {
                constant: *constant,
            },
            PermeabilityLaw::Table {
                porosity,
                permeability,
            } => coupled::PermeabilityLaw::Table {
                porosity: porosity.clone(),
                permeability: permeability.clone(),
            },
        };
        coupled::GapBinding::new(
            self.faces.clone(),
            coupled::MouldWall {
                point: Vector2::new(self.wall_point[0], self.wall_point[1]),
                normal: Vector2::new(self.wall_normal[0], self.wall_normal[1]),
            },
            coupled::GapRegion::Lateral {
                min: Vector2::new(self.binding_min[0], self.binding_min[1]),
                max: Vector2::new(self.binding_max[0], self.binding_max[1]),
            },
            porosity_law,
            permeability_law,
            self.sample_spacing,
            self.transition_width,
        )
    }
}

impl CoupledScene {
    /// The coupled simulation of this scene: SPH particles and configuration, the FE model, the
    /// penalty contact on the solid's outer faces (mass-scaled stiffness referred to the
    /// smaller of the SPH and FE stable steps unless a constant is given) and the gap media.
    /// Takes the particles out of the scene.
    pub fn simulation(&mut self) -> Result<CoupledRun, String> {
        self.simulation_with(coupled::CoupledSettings::default())
    }

    /// [`CoupledScene::simulation`] with the driver settings `settings` (their `face_load` is
    /// the deck's `solid.contact.face_load`).
    pub fn simulation_with(
        &mut self,
        settings: coupled::CoupledSettings,
    ) -> Result<CoupledRun, String> {
        let settings = coupled::CoupledSettings {
            face_load: self.contact.face_load,
            ..settings
        };
        let mut particles = std::mem::replace(&mut self.sph.particles, sph::Particles::new());
        let face_particles = match &self.boundary_particles {
            Some(b) => {
                let h = particles
                    .smoothing_length
                    .first()
                    .copied()
                    .unwrap_or(b.spacing);
                // the porosity the particles will see: the gap media over the static map
                let bindings: Vec<_> = self.gaps.iter().map(|g| g.binding()).collect();
                let medium: Option<std::sync::Arc<dyn sph::PorousMedium<2>>> =
                    if bindings.is_empty() {
                        self.sph.config.porous.clone()
                    } else {
                        Some(std::sync::Arc::new(
                            coupled::GapPorousMedium::new(
                                bindings,
                                self.sph.config.porous.clone(),
                                self.fem_model.mesh.nodes(),
                            )
                            .map_err(|e| e.to_string())?,
                        ))
                    };
                let porosity = |x: &Vector2<f64>| {
                    medium.as_ref().map_or(1.0, |m| {
                        m.properties(x).porosity.clamp(f64::MIN_POSITIVE, 1.0)
                    })
                };
                let mut fp = coupled::FaceParticles::seed(
                    &b.faces,
                    self.fem_model.mesh.nodes(),
                    b.spacing,
                    b.layers,
                    self.sph.config.eos.rho0,
                    h,
                    porosity,
                    &mut particles,
                )
                .map_err(|e| e.to_string())?;
                fp.adopt_end_walls(
                    &particles,
                    self.fem_model.mesh.nodes(),
                    b.spacing,
                    b.layers,
                    2.0 * h,
                    b.ends,
                );
                Some(fp)
            }
            None => None,
        };
        let sph =
            sph::Simulation::new(particles, self.sph.config.clone()).map_err(|e| e.to_string())?;
        let fem_dt = fem::FeSolver::new(self.fem_model.clone())
            .map_err(|e| e.to_string())?
            .stable_time_step();
        let dt_ref = sph.stable_time_step().min(fem_dt);
        let stiffness = match self.contact.stiffness {
            Some(k) => contact::PenaltyStiffness::Constant(k),
            None => contact::PenaltyStiffness::MassScaled {
                reference_time_step: dt_ref,
                steps_per_period: self.contact.steps_per_period,
            },
        };
        let parameters = contact::ContactParameters::new(self.contact.thickness, stiffness)
            .with_damping_ratio(self.contact.damping_ratio);
        let surface = contact::ContactSurface::from_faces(&self.contact_faces, self.nodes())
            .map_err(|e| e.to_string())?;
        let penalty =
            contact::PenaltyContact::new(surface, parameters).map_err(|e| e.to_string())?;
        let mut sim =
            coupled::CoupledSimulation::new(sph, self.fem_model.clone(), penalty, settings)
                .map_err(|e| e.to_string())?;
        if let Some(fp) = face_particles {
            sim.set_face_particles(fp).map_err(|e| e.to_string())?;
            if self
                .boundary_particles
                .as_ref()
                .is_some_and(|b| b.ends.moves_gate())
                && sim.follow_gates() == 0
            {
                return Err("solid.contact.boundary_particles.ends = \"gate\" / \"gate_carry\": expected an [[inlet]] segment with an end at a free end of the face (within dp / 2), found none".into());
            }
        }
        for g in &self.gaps {
            sim.add_gap_medium(g.binding())
                .map_err(|e| format!("preform {}: {e}", g.preform))?;
        }
        Ok(CoupledRun {
            sim,
            supports: self.supports.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    /// `preform.gap.gate_medium`: with `gap` (the default) the skin's gap medium reaches over
    /// the gate's inflow box, the gap taken at the exit; with `static` the box keeps the deck's
    /// porosity. Core face lifted by 0.2 mm: fibre conservation gives phi = 1 - 0.5 x 2 / 2.2.
    #[test]
    fn the_gate_box_carries_the_gap_medium_at_its_exit() {
        use fem::nalgebra::Vector2;
        let text = include_str!("../../../cases/paper_5_3_sandwich.toml");
        let opened = 1.0 - 0.5 * 2.0 / 2.2;
        for (set, in_box) in [(None, opened), (Some("static"), 0.5)] {
            let mut o = vec!["solver.dp=5e-4".to_string()];
            if let Some(v) = set {
                o.push(format!("preform.0.gap.gate_medium=\"{v}\""));
            }
            let d =
                crate::parse(std::path::Path::new("paper_5_3_sandwich.toml"), text, &o).unwrap();
            let s = match crate::scene::build_with(&d, &crate::BuildOptions::default()).unwrap() {
                crate::Scene::Coupled(s) => s,
                _ => panic!("coupled scene"),
            };
            let face = s.fem_model.mesh.node_set("ymin").unwrap().to_vec();
            let mut x: Vec<Vector2<f64>> = s.fem_model.mesh.nodes().to_vec();
            for &n in &face {
                x[n][1] += 2e-4;
            }
            let m = coupled::GapPorousMedium::new(
                vec![s.gaps[0].binding()],
                s.sph.config.porous.clone(),
                &x,
            )
            .unwrap();
            use sph::PorousMedium;
            // inside the inflow box (depth 3 dp = 1.5 mm) and in the skin next to the exit
            // (with `static` the transition band reaches h/2 = 0.325 mm either side of the
            // exit: checked behind it only)
            let points: &[(f64, f64)] = if set.is_none() {
                &[(-1.25e-3, in_box), (-0.25e-3, in_box), (0.1e-3, opened)]
            } else {
                &[(-1.25e-3, in_box), (-0.5e-3, in_box)]
            };
            for &(px, want) in points {
                for &py in &[0.25e-3, 1.0e-3, 1.75e-3] {
                    let p = m.properties(&Vector2::new(px, py));
                    assert!(
                        (p.porosity - want).abs() < 1e-9,
                        "{set:?}: phi({px}, {py}) = {}, expected {want}",
                        p.porosity
                    );
                }
            }
            // the skin's length for the 1D model stays the preform's box
            assert_eq!(s.gaps[0].region_min[0], 0.0);
        }
    }

    /// `solid.contact.boundary_particles.ends = "gate"`: the gate segment [[0, 0], [0, 2 mm]]
    /// ends at the core face's free end node (0, 2 mm); with the face lifted by 0.2 mm the
    /// gate's exit spans [0, 2.2 mm] after one step, its 4 rows spread over it and its layers
    /// close by 2 / 2.2 (lattice volume m / eta). A gate that does not reach the face's end is
    /// an error that names the key.
    #[test]
    fn a_gate_at_the_face_end_follows_the_lifted_face() {
        use fem::nalgebra::Vector2;
        let text = include_str!("../../../cases/paper_5_3_sandwich.toml");
        let build = |extra: &[&str]| {
            let mut o = vec![
                "solver.dp=5e-4".to_string(),
                "solid.0.contact.boundary_particles={ face = \"ymin\", ends = \"gate\" }".into(),
            ];
            o.extend(extra.iter().map(|s| s.to_string()));
            let d =
                crate::parse(std::path::Path::new("paper_5_3_sandwich.toml"), text, &o).unwrap();
            match crate::scene::build_with(&d, &crate::BuildOptions::default()).unwrap() {
                crate::Scene::Coupled(s) => s,
                _ => panic!("coupled scene"),
            }
        };
        let mut s = build(&[]);
        let face = s.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = s.simulation().unwrap();
        let gate = |run: &super::CoupledRun| match &run.sim.sph().config.inlets[0].geometry {
            sph::InletGeometry::Gate {
                exit_centre,
                face_half_axes,
                ..
            } => (*exit_centre, face_half_axes[0]),
            _ => panic!("gate"),
        };
        let (c, a) = gate(&run);
        assert!((c - Vector2::new(0.0, 1e-3)).norm() < 1e-15 && (a.norm() - 1e-3).abs() < 1e-15);
        assert_eq!(run.sim.sph().config.inlets[0].layer_spacing(1.0), 5e-4);
        let n = run.sim.fem().positions().len();
        let mut u = vec![Vector2::zeros(); n];
        for &k in &face {
            u[k][1] = 2e-4;
        }
        run.sim.fem_mut().set_displacements(&u).unwrap();
        run.step().unwrap();
        let (c, a) = gate(&run);
        let (lo, hi) = (c - a, c + a);
        assert!(lo.norm() < 1e-15, "fixed end {lo:?}");
        assert!(
            (hi - Vector2::new(0.0, 2.2e-3)).norm() < 1e-12,
            "moving end {hi:?}"
        );
        let inlet = &run.sim.sph().config.inlets[0];
        let rows = inlet.layer(-2.5e-4, 0);
        assert_eq!(rows.len(), 4);
        assert!(
            (rows[0][1] - 2.75e-4).abs() < 1e-12,
            "first row {:?}",
            rows[0]
        );
        let spacing = inlet.layer_spacing(1.0);
        assert!(
            (spacing / (5e-4 * 2.0 / 2.2) - 1.0).abs() < 1e-9,
            "{spacing}"
        );
        // a gate whose segment does not end at the face's end
        let d = crate::parse(
            std::path::Path::new("paper_5_3_sandwich.toml"),
            text,
            &[
                "solver.dp=5e-4".to_string(),
                "solid.0.contact.boundary_particles={ face = \"ymin\", ends = \"gate\" }".into(),
                "inlet.0.segment=[[0.0, 0.0], [0.0, 0.001]]".into(),
            ],
        )
        .unwrap();
        let mut s = match crate::scene::build_with(&d, &crate::BuildOptions::default()).unwrap() {
            crate::Scene::Coupled(s) => s,
            _ => panic!("coupled scene"),
        };
        let e = s.simulation().err().expect("no gate at the face's end");
        assert!(
            e.contains("boundary_particles.ends") && e.contains("found none"),
            "{e}"
        );
    }

    #[test]
    fn the_sandwich_gate_carries_the_skin_without_bands() {
        let text = include_str!("../../../cases/paper_5_3_sandwich.toml");
        let d = crate::parse(
            std::path::Path::new("paper_5_3_sandwich.toml"),
            text,
            &["solver.dp=5e-4".into()],
        )
        .unwrap();
        let s = match crate::scene::build_with(&d, &crate::BuildOptions::default()).unwrap() {
            crate::Scene::Coupled(s) => s,
            _ => panic!("coupled scene"),
        };
        let m = s.sph.config.porous.as_ref().unwrap();
        // gate rows at y = dp/2 .. 2 mm - dp/2, from the exit to the back of the inflow box
        for &x in &[-0.25e-3, -1.25e-3, -1.9e-3] {
            for &y in &[0.25e-3, 1.0e-3, 1.75e-3] {
                let p = m.properties(&fem::nalgebra::Vector2::new(x, y));
                assert!(
                    (p.porosity - 0.5).abs() < 1e-12,
                    "phi({x}, {y}) = {}",
                    p.porosity
                );
                assert!((p.inverse_permeability[(1, 1)] - 4e7).abs() < 1e-3);
            }
        }
    }
}
