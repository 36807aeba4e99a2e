//! Verification cases of the `coupled` crate: a fluid column resting on an elastic block (static
//! compression vs `p L / E_oed`), total momentum of a particle block hitting a free elastic
//! plate, and the gap-dependent porous medium (sampled porosity / permeability vs the laws, and
//! the Darcy velocity of a particle run in a compressed gap).

use std::sync::Arc;

use contact::{ContactParameters, ContactSurface, PenaltyContact, PenaltyStiffness};
use coupled::{
    Anisotropy, CoupledError, CoupledSettings, CoupledSimulation, GapBinding, GapLaw,
    GapPorousMedium, GapRegion, MouldWall, PermeabilityLaw,
};
use fem::{FeModel, FeSolver, LinearElastic, Mesh};
use nalgebra::{SVector, Vector2};
use sph::{
    ArtificialViscosity, KernelKind, Murnaghan, ParticleKind, Particles, PorousMedium,
    PorousProperties, SphConfig, Uniform,
};

use crate::{failed_row, Case, ErrorKind, Row};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "coupled/column_on_block",
            description: "2D fluid column at rest on a laterally confined elastic block (roller sides, fixed bottom), coupled by penalty contact: static compression vs p L / E_oed",
            run: column_on_block,
        },
        Case {
            name: "coupled/block_hits_plate",
            description: "SPH fluid block (no gravity) hitting a free elastic FE plate through the coupled driver (2D, 3D): total momentum of particles and nodes conserved; energies printed",
            run: block_hits_plate,
        },
        Case {
            name: "coupled/gap_porosity",
            description: "gap-dependent porous medium: sampled porosity / permeability on a prescribed FE deformation vs the laws (2D, 3D), and the Darcy velocity of particles in a compressed gap vs K(phi(gap)) rho g / mu",
            run: gap_porosity,
        },
    ]
}

const G: f64 = 9.81;
const RESIN: f64 = 1100.0;

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Appends a block of wall particles with cell centres in `[x0, x1] x [y0, y1]` (m).
fn wall_block(p: &mut Particles<2>, x0: f64, x1: f64, y0: f64, y1: f64, dp: f64, h: f64) {
    crate::wall_block_2d(p, x0, x1, y0, y1, dp, RESIN, h, Vector2::zeros());
}

// ------------------------------------------------------------------------------------------
// coupled/column_on_block
// ------------------------------------------------------------------------------------------

struct ColumnResult {
    compression: f64,
    reference: f64,
    reaction: f64,
    weight: f64,
    steps: u64,
    dt: f64,
    dp: f64,
    mean_penetration: f64,
    thickness: f64,
}

/// Fluid column of `n` x `n` particles (spacing dp = 5 mm, width W = n dp, periodic along x: a
/// column of infinite width, so that no side wall carries part of the weight through the SPH
/// wall pressure) on a block of height L = n dp / 2 with roller sides and a fixed bottom
/// (E = 1.5e5 Pa, nu = 0.3, 2000 kg/m^3, no self-weight), one element per particle spacing
/// across. The block is loaded only by the contact forces of the fluid. Contact thickness
/// dp / 2: the fluid's bottom layer sits dp/2 above the face, exactly as above a particle wall's
/// surface, so the column height is measured from the block top. The block top settles to
/// `p L / E_oed` with `p = M g / W` (M the fluid mass, = rho g H of the settled column).
///
/// With `porosity = Some(phi)` the column is a resin-saturated porous bed (uniform porosity
/// `phi`, K = 1e-7 m^2, mu = 0.1 Pa s; the particles carry the apparent density `phi rho`).
/// Eq 14 gives the fluid phase only `phi grad p`, so the contact holds the fluid's weight
/// `M g`; the block must receive the pore pressure `p = rho g H = M g / (phi W)`
/// ([`coupled::FaceLoad::PorePressure`]: the fibre bed, anchored, transmits the rest).
///
/// With `boundary_particles` the block's top faces carry three rows of wall particles
/// ([`coupled::FaceParticles`]): the fluid rests on an Adami wall that moves with the face, the
/// face receives the rows' extrapolated pressure, and the contact (thickness dp / 4) only
/// guards against penetration.
fn column_run(
    quick: bool,
    porosity: Option<f64>,
    boundary_particles: bool,
) -> Result<ColumnResult, String> {
    let n = if quick { 16 } else { 24 };
    let dp = 0.005;
    let width = n as f64 * dp;
    let height = n as f64 * dp;
    let block = 0.5 * height;
    let (e, nu, rho_s) = (1.5e5, 0.3, 2000.0);
    let e_oed = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    // FE block, one element per dp across, n/2 through the height
    let mesh = Mesh::<2>::block([0.0, 0.0], [width, block], [n, n / 2]).map_err(err)?;
    let mut model = FeModel::new(mesh.clone());
    model
        .add_part("all", LinearElastic::new(e, nu, rho_s))
        .map_err(err)?;
    model.fix("ymin", &[0, 1]).map_err(err)?;
    model.fix("xmin", &[0]).map_err(err)?;
    model.fix("xmax", &[0]).map_err(err)?;
    // mass damping at half of critical for the first oedometric mode (omega = pi c / 2 L)
    let c_s = (e_oed / rho_s).sqrt();
    model.controls.mass_damping = std::f64::consts::PI * c_s / (2.0 * block);
    // fluid
    let h = 1.3 * dp;
    let eos = Murnaghan::for_max_velocity(RESIN, 0.0, (2.0 * G * height).sqrt(), 10.0, 7.0)
        .map_err(err)?;
    let mut p = Particles::<2>::new();
    for j in 0..n {
        for i in 0..n {
            let y = block + (j as f64 + 0.5) * dp;
            let rho = eos.density(RESIN * G * (height - (j as f64 + 0.5) * dp));
            p.push(
                ParticleKind::Fluid,
                Vector2::new((i as f64 + 0.5) * dp, y),
                Vector2::zeros(),
                rho,
                rho * dp * dp,
                h,
            );
        }
    }
    let mut config = SphConfig::new(eos);
    let phi = porosity.unwrap_or(1.0);
    if let Some(phi) = porosity {
        let medium = Uniform(PorousProperties {
            porosity: phi,
            inverse_permeability: nalgebra::Matrix2::identity() / 1e-7,
        });
        p.apply_porosity(&medium);
        config.porous = Some(Arc::new(medium));
        config.drag_viscosity = Some(0.1);
    }
    let mass: f64 = p.mass.iter().sum();
    // the wall rows lie in the porous bed as well
    let wall_phi = porosity.unwrap_or(1.0);
    let face_particles = if boundary_particles {
        let faces = mesh.outer_faces_on_node_set("ymax").map_err(err)?;
        Some(
            coupled::FaceParticles::seed(
                &faces,
                mesh.nodes(),
                dp,
                3,
                RESIN,
                h,
                |_| wall_phi,
                &mut p,
            )
            .map_err(err)?,
        )
    } else {
        None
    };
    config.kernel = KernelKind::CubicSpline;
    config.gravity = Vector2::new(0.0, -G);
    config.artificial_viscosity = ArtificialViscosity::new(0.2, 0.0);
    config.periodic[0] = Some((0.0, width));
    let sph = sph::Simulation::new(p, config).map_err(err)?;
    let dt_ref = sph.stable_time_step();
    let thickness = if boundary_particles {
        0.25 * dp
    } else {
        0.5 * dp
    };
    let surface = ContactSurface::on_node_set(&mesh, "ymax").map_err(err)?;
    let contact = PenaltyContact::new(
        surface,
        ContactParameters::new(thickness, PenaltyStiffness::mass_scaled(dt_ref))
            .with_damping_ratio(0.2),
    )
    .map_err(err)?;
    let mut sim =
        CoupledSimulation::new(sph, model, contact, CoupledSettings::default()).map_err(err)?;
    if let Some(fp) = face_particles {
        sim.set_face_particles(fp).map_err(err)?;
    }
    let top = mesh.node_set("ymax").map_err(err)?.to_vec();
    let bottom = mesh.node_set("ymin").map_err(err)?.to_vec();
    // settle, then time-average the top displacement and the bottom reaction
    let t_end = if quick { 0.6 } else { 1.0 };
    let t_avg = 0.5 * t_end;
    let (mut sum_u, mut sum_r, mut sum_pen, mut weight_t) = (0.0, 0.0, 0.0, 0.0);
    let mut dt_min = f64::INFINITY;
    while sim.time() < t_end {
        let info = sim.step().map_err(err)?;
        dt_min = dt_min.min(info.dt);
        if sim.time() >= t_avg {
            let fem = sim.fem();
            let u: f64 =
                top.iter().map(|&k| fem.displacements()[k][1]).sum::<f64>() / top.len() as f64;
            let r: f64 = bottom.iter().map(|&k| fem.reaction_forces()[k][1]).sum();
            sum_u += -u * info.dt;
            sum_r += r * info.dt;
            sum_pen += info.max_penetration * info.dt;
            weight_t += info.dt;
        }
    }
    let p_load = mass * G / (phi * width);
    Ok(ColumnResult {
        compression: sum_u / weight_t,
        reference: p_load * block / e_oed,
        reaction: sum_r / weight_t,
        weight: mass * G / phi,
        steps: sim.step_count(),
        dt: dt_min,
        dp,
        mean_penetration: sum_pen / weight_t,
        thickness,
    })
}

fn column_on_block(quick: bool) -> Vec<Row> {
    let case = "coupled/column_on_block";
    let mut rows = column_rows(case, quick, None, false);
    rows.extend(column_rows(case, quick, Some(0.5), false));
    rows.extend(column_rows(case, quick, None, true));
    rows.extend(column_rows(case, quick, Some(0.5), true));
    rows
}

fn column_rows(case: &str, quick: bool, porosity: Option<f64>, boundary: bool) -> Vec<Row> {
    let (mut q, mut qr) = match porosity {
        None => (
            "time-averaged compression of the block top vs p L / E_oed, p = M g / W (m)".to_string(),
            "time-averaged bottom reaction vs fluid weight M g (N/m)".to_string(),
        ),
        Some(phi) => (
            format!("porous column (phi = {phi}): time-averaged compression of the block top vs p L / E_oed, pore pressure p = rho g H = M g / (phi W) (m)"),
            format!("porous column (phi = {phi}): time-averaged bottom reaction vs M g / phi (N/m)"),
        ),
    };
    if boundary {
        q = format!("face boundary particles: {q}");
        qr = format!("face boundary particles: {qr}");
    }
    let q = q.as_str();
    match column_run(quick, porosity, boundary) {
        Ok(r) => vec![
            Row::relative(case, q, r.reference, r.compression, 0.03).note(format!(
                "{} steps, dt >= {:.3e} s; compression / dp = {:.3}; mean max penetration {:.2e} m (contact thickness {:.1e} m); second half of the run averaged",
                r.steps,
                r.dt,
                r.compression / r.dp,
                r.mean_penetration,
                r.thickness
            )),
            Row::relative(
                case,
                &qr,
                r.weight,
                r.reaction,
                0.03,
            ),
        ],
        Err(e) => failed_row(case, q, e),
    }
}

// ------------------------------------------------------------------------------------------
// coupled/block_hits_plate
// ------------------------------------------------------------------------------------------

struct PlateResult {
    drift: f64,
    transferred: f64,
    steps: u64,
    max_pairs: usize,
    redone: u64,
    dt_min: f64,
    dt_max: f64,
    energy_start: [f64; 3],
    energy_end: [f64; 3],
}

/// A block of fluid particles (no gravity, no walls) thrown obliquely at a free foam plate
/// (E = 5 MPa, nu = 0.3, 100 kg/m^3) whose whole outer surface is the contact surface.
fn plate_run<const D: usize>(quick: bool) -> Result<PlateResult, String> {
    let n = if quick { 8 } else { 16 };
    let (width, height) = (0.1, 0.02);
    let mut upper = [width; D];
    upper[D - 1] = height;
    let mut div = [if D == 2 { n } else { n / 2 }; D];
    div[D - 1] = 2;
    let mesh = Mesh::<D>::block([0.0; D], upper, div).map_err(err)?;
    let mut model = FeModel::new(mesh.clone());
    model
        .add_part("all", LinearElastic::new(5.0e6, 0.3, 100.0))
        .map_err(err)?;
    let dt_fem = FeSolver::new(model.clone())
        .map_err(err)?
        .stable_time_step();
    let dp: f64 = 0.005;
    let h = 1.3 * dp;
    let speed = 1.0;
    let eos = Murnaghan::for_max_velocity(RESIN, 0.0, 2.0 * speed, 10.0, 7.0).map_err(err)?;
    let mut velocity = SVector::<f64, D>::zeros();
    velocity[0] = 0.2;
    velocity[D - 1] = -speed;
    if D == 3 {
        velocity[1] = -0.1;
    }
    let mut p = Particles::<D>::new();
    let (nx, ny): (usize, usize) = match (D, quick) {
        (2, true) => (6, 4),
        (2, false) => (10, 6),
        (_, true) => (4, 3),
        (_, false) => (6, 4),
    };
    let columns = nx.pow(D as u32 - 1);
    let vol = dp.powi(D as i32);
    for j in 0..ny {
        for c in 0..columns {
            let mut x = SVector::<f64, D>::zeros();
            let mut rest = c;
            for k in 0..D - 1 {
                x[k] = 0.035 + ((rest % nx) as f64 + 0.5) * dp;
                rest /= nx;
            }
            x[D - 1] = height + 0.6 * dp + (j as f64 + 0.5) * dp;
            p.push(ParticleKind::Fluid, x, velocity, RESIN, RESIN * vol, h);
        }
    }
    let mut config = SphConfig::new(eos);
    config.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
    let sph = sph::Simulation::new(p, config).map_err(err)?;
    let surface = ContactSurface::outer(&mesh).map_err(err)?;
    let contact = PenaltyContact::new(
        surface,
        ContactParameters::new(dp, PenaltyStiffness::mass_scaled(dt_fem)),
    )
    .map_err(err)?;
    let mut sim =
        CoupledSimulation::new(sph, model, contact, CoupledSettings::default()).map_err(err)?;
    let (pp, pn) = sim.momentum();
    let p0 = pp + pn;
    let energies = |s: &CoupledSimulation<D>| {
        let e = s.fem().energies();
        [
            s.sph().diagnostics().kinetic_energy,
            e.kinetic,
            e.internal + e.hourglass,
        ]
    };
    let energy_start = energies(&sim);
    let t_end = if quick { 0.04 } else { 0.08 };
    let mut out = PlateResult {
        drift: 0.0,
        transferred: 0.0,
        steps: 0,
        max_pairs: 0,
        redone: 0,
        dt_min: f64::INFINITY,
        dt_max: 0.0,
        energy_start,
        energy_end: energy_start,
    };
    while sim.time() < t_end {
        let info = sim.step().map_err(err)?;
        let (pp, pn) = sim.momentum();
        out.drift = out.drift.max((pp + pn - p0).norm() / p0.norm());
        out.transferred = pn.norm() / p0.norm();
        out.max_pairs = out.max_pairs.max(info.contact_pairs);
        out.redone += u64::from(info.fem_redone);
        out.dt_min = out.dt_min.min(info.dt);
        out.dt_max = out.dt_max.max(info.dt);
    }
    out.steps = sim.step_count();
    out.energy_end = energies(&sim);
    Ok(out)
}

fn block_hits_plate(quick: bool) -> Vec<Row> {
    let case = "coupled/block_hits_plate";
    let mut rows = Vec::new();
    for (dim, run) in [("2D", plate_run::<2>(quick)), ("3D", plate_run::<3>(quick))] {
        let q = format!("{dim}: max |P(t) - P(0)| / |P(0)|, P = particle + FE node momentum");
        match run {
            Ok(r) => {
                let [k0, kf0, u0] = r.energy_start;
                let [k1, kf1, u1] = r.energy_end;
                let unit = if dim == "2D" { "J/m" } else { "J" };
                rows.push(
                    Row::with_error(case, &q, 0.0, r.drift, r.drift, ErrorKind::Absolute, 1e-12)
                        .note(format!(
                            "{} steps ({} with the FE step redone), dt {:.3e}-{:.3e} s, up to {} particles in contact; momentum handed to the plate {:.1} % of P(0). Energies ({unit}) start -> end: particle kinetic {:.4e} -> {:.4e}, plate kinetic {:.4e} -> {:.4e}, plate strain+hourglass {:.4e} -> {:.4e}; total {:.4e} -> {:.4e} (the rest is in the fluid's compression, the contact springs and artificial viscosity)",
                            r.steps,
                            r.redone,
                            r.dt_min,
                            r.dt_max,
                            r.max_pairs,
                            100.0 * r.transferred,
                            k0, k1, kf0, kf1, u0, u1,
                            k0 + kf0 + u0,
                            k1 + kf1 + u1
                        )),
                );
            }
            Err(e) => rows.extend(failed_row(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// coupled/gap_porosity
// ------------------------------------------------------------------------------------------

/// Largest relative errors (porosity, inverse permeability) of the sampled medium against the
/// laws over a set of points, for a block whose top face is displaced by the linear field
/// `u_n = -(a + b . lateral) * (y / L)` towards or away from the wall above it.
fn unit_errors<const D: usize>(
    porosity_law: GapLaw,
    permeability_law: PermeabilityLaw,
    anisotropy: Anisotropy<D>,
) -> Result<(f64, f64, f64), CoupledError> {
    let mut upper = [0.1; D];
    upper[D - 1] = 0.02;
    let mut div = [5; D];
    div[D - 1] = 2;
    let mesh = Mesh::<D>::block([0.0; D], upper, div)?;
    let top = if D == 2 { "ymax" } else { "zmax" };
    let faces = mesh.outer_faces_on_node_set(top)?;
    // tilted compression: top moves down by 1 mm + 4 mm * x/0.1 (+ 2 mm * y/0.1 in 3D)
    let disp = |x: &SVector<f64, D>| -> f64 {
        let mut a = 1e-3 + 4e-3 * x[0] / 0.1;
        if D == 3 {
            a += 2e-3 * x[1] / 0.1;
        }
        a
    };
    let nodes: Vec<SVector<f64, D>> = mesh
        .nodes()
        .iter()
        .map(|x| {
            let mut y = *x;
            y[D - 1] -= disp(x) * x[D - 1] / 0.02;
            y
        })
        .collect();
    let wall_height = 0.03;
    let mut point = SVector::<f64, D>::zeros();
    point[D - 1] = wall_height;
    let mut normal = SVector::<f64, D>::zeros();
    normal[D - 1] = -1.0;
    let mut rmin = SVector::<f64, D>::from_element(0.02);
    let mut rmax = SVector::<f64, D>::from_element(0.08);
    rmin[D - 1] = 0.0;
    rmax[D - 1] = wall_height;
    let transition = 0.004;
    let mut binding = GapBinding::new(
        faces,
        MouldWall { point, normal },
        GapRegion::Box {
            min: rmin,
            max: rmax,
        },
        porosity_law.clone(),
        permeability_law.clone(),
        0.0037,
        transition,
    );
    binding.anisotropy = anisotropy.clone();
    let fallback = PorousProperties::<D>::isotropic(0.8, 1e-8)?;
    let medium = GapPorousMedium::new(
        vec![binding],
        Some(Arc::new(Uniform(fallback)) as Arc<dyn PorousMedium<D>>),
        &nodes,
    )?;
    let shape = match &anisotropy {
        Anisotropy::Isotropic => nalgebra::SMatrix::<f64, D, D>::identity(),
        Anisotropy::Principal { ratios, angles } => {
            PorousProperties::<D>::principal(0.5, *ratios, angles)?.inverse_permeability
        }
    };
    let (mut e_phi, mut e_k, mut e_blend) = (0.0_f64, 0.0_f64, 0.0_f64);
    for i in 0..40 {
        let mut x = SVector::<f64, D>::zeros();
        // interior points (beyond the transition band) at scattered lateral positions
        x[0] = 0.0225 + 0.055 * ((i as f64 * 0.618_034) % 1.0);
        if D == 3 {
            x[1] = 0.0225 + 0.055 * ((i as f64 * 0.414_214) % 1.0);
        }
        x[D - 1] = 0.022 + 0.001 * (i % 3) as f64;
        let gap = wall_height - (0.02 - disp(&x));
        let phi = porosity_law.porosity(gap);
        let kinv = shape * permeability_law.inverse_permeability(phi);
        let pr = medium.properties(&x);
        e_phi = e_phi.max((pr.porosity - phi).abs() / phi);
        e_k = e_k.max((pr.inverse_permeability - kinv).abs().max() / kinv.abs().max());
        // on the border x0 = 0.02: half-way blend with the fallback (paper 4.2)
        let mut b = x;
        b[0] = 0.02;
        let gap_b = wall_height - (0.02 - disp(&b));
        let phi_b = porosity_law.porosity(gap_b);
        let want = 0.5 * (phi_b + 0.8);
        e_blend = e_blend.max((medium.properties(&b).porosity - want).abs() / want);
    }
    Ok((e_phi, e_k, e_blend))
}

/// (porosity, K^-1, border blend) errors of [`unit_errors`].
type UnitErrors = Result<(f64, f64, f64), CoupledError>;

struct DarcyResult {
    velocity: f64,
    reference: f64,
    porosity: f64,
    gap: f64,
    particles: usize,
    steps: u64,
    redone: u64,
}

/// Particles between a mould wall (wall particles above `y_w`) and the top face of a fixed FE
/// block compressed by `compression` (m, prescribed displacement), periodic along x, driven by
/// a body force `g_x` through the gap medium (fibre conservation, Kozeny-Carman); inviscid, so
/// that the flow is a uniform Darcy plug: `u = K rho g / (phi mu)` (microscopic velocity).
fn darcy_run(compression: f64, quick: bool) -> Result<DarcyResult, String> {
    let dp = 4e-4;
    let nx = if quick { 16 } else { 32 };
    let width = nx as f64 * dp;
    let block = 0.01;
    let top0 = block;
    let gap = 4e-3; // between the compressed face and the wall
    let face = top0 - compression;
    let wall = face + gap;
    let ny = (gap / dp).round() as usize;
    let h = 1.3 * dp;
    let (g, mu) = (1.0, 0.1);
    let law = GapLaw::FibreConservation {
        fibre_volume_fraction_0: 0.5,
        gap_0: gap + compression,
    };
    let perm = PermeabilityLaw::KozenyCarman { constant: 1e-8 };
    let mesh = Mesh::<2>::block([0.0, 0.0], [width, block], [nx, 4]).map_err(err)?;
    let mut model = FeModel::new(mesh.clone());
    model
        .add_part("all", LinearElastic::new(1e6, 0.3, 1000.0))
        .map_err(err)?;
    model.fix("all", &[0, 1]).map_err(err)?;
    let nodes: Vec<Vector2<f64>> = mesh
        .nodes()
        .iter()
        .map(|x| Vector2::new(x[0], x[1] - compression * x[1] / block))
        .collect();
    let binding = GapBinding::new(
        mesh.outer_faces_on_node_set("ymax").map_err(err)?,
        MouldWall {
            point: Vector2::new(0.0, wall),
            normal: Vector2::new(0.0, -1.0),
        },
        GapRegion::Lateral {
            min: Vector2::new(-1.0, 0.0),
            max: Vector2::new(1.0, 0.0),
        },
        law.clone(),
        perm.clone(),
        0.5 * dp,
        h,
    );
    let medium = GapPorousMedium::new(vec![binding.clone()], None, &nodes).map_err(err)?;
    let eos = Murnaghan::with_sound_speed(RESIN, 0.0, 0.5, 7.0).map_err(err)?;
    let mut p = Particles::<2>::new();
    for j in 0..ny {
        for i in 0..nx {
            p.push(
                ParticleKind::Fluid,
                Vector2::new((i as f64 + 0.5) * dp, face + (j as f64 + 0.5) * dp),
                Vector2::zeros(),
                RESIN,
                RESIN * dp * dp,
                h,
            );
        }
    }
    let layers = (2.0 * h / dp).ceil();
    wall_block(&mut p, 0.0, width, wall, wall + layers * dp, dp, h);
    p.apply_porosity(&medium);
    let mut config = SphConfig::new(eos);
    config.gravity = Vector2::new(g, 0.0);
    config.periodic[0] = Some((0.0, width));
    config.drag_viscosity = Some(mu);
    config.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    let sph = sph::Simulation::new(p, config).map_err(err)?;
    let dt_ref = sph.stable_time_step();
    let contact = PenaltyContact::new(
        ContactSurface::on_node_set(&mesh, "ymax").map_err(err)?,
        ContactParameters::new(0.5 * dp, PenaltyStiffness::mass_scaled(dt_ref)),
    )
    .map_err(err)?;
    let mut sim =
        CoupledSimulation::new(sph, model, contact, CoupledSettings::default()).map_err(err)?;
    let u0: Vec<Vector2<f64>> = mesh
        .nodes()
        .iter()
        .zip(&nodes)
        .map(|(x0, x)| x - x0)
        .collect();
    sim.fem_mut().set_displacements(&u0).map_err(err)?;
    sim.add_gap_medium(binding).map_err(err)?;
    let steps = if quick { 200 } else { 600 };
    let mut redone = 0;
    for _ in 0..steps {
        redone += u64::from(sim.step().map_err(err)?.fem_redone);
    }
    let phi = law.porosity(gap);
    let k = perm.permeability(phi);
    let pa = &sim.sph().particles;
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..pa.len() {
        if pa.kind[i] == ParticleKind::Fluid {
            let rho = pa.density[i] / pa.porosity[i];
            // each particle's velocity against the law at its own true density
            sum += pa.velocity[i][0] / (k * rho * g / (phi * mu));
            count += 1;
        }
    }
    Ok(DarcyResult {
        velocity: sum / count as f64,
        reference: 1.0,
        porosity: phi,
        gap,
        particles: count,
        steps: sim.step_count(),
        redone,
    })
}

fn gap_porosity(quick: bool) -> Vec<Row> {
    let case = "coupled/gap_porosity";
    let mut rows = Vec::new();
    let fibre = GapLaw::FibreConservation {
        fibre_volume_fraction_0: 0.55,
        gap_0: 0.012,
    };
    let table = GapLaw::Table {
        gap: vec![0.005, 0.008, 0.012, 0.02],
        porosity: vec![0.3, 0.42, 0.5, 0.6],
    };
    let kc = PermeabilityLaw::KozenyCarman { constant: 2e-9 };
    let ktab = PermeabilityLaw::Table {
        porosity: vec![0.2, 0.4, 0.5, 0.7],
        permeability: vec![1e-12, 3e-11, 2e-10, 5e-9],
    };
    let combos: Vec<(&str, UnitErrors)> = vec![
        (
            "2D fibre conservation + Kozeny-Carman",
            unit_errors::<2>(fibre.clone(), kc.clone(), Anisotropy::Isotropic),
        ),
        (
            "2D tables, anisotropic (ratios 1 : 0.25, 30 deg)",
            unit_errors::<2>(
                table.clone(),
                ktab.clone(),
                Anisotropy::Principal {
                    ratios: [1.0, 0.25],
                    angles: vec![30f64.to_radians()],
                },
            ),
        ),
        (
            "3D fibre conservation + table",
            unit_errors::<3>(fibre, ktab, Anisotropy::Isotropic),
        ),
        (
            "3D table + Kozeny-Carman, anisotropic",
            unit_errors::<3>(
                table,
                kc,
                Anisotropy::Principal {
                    ratios: [1.0, 0.5, 0.1],
                    angles: vec![0.3, 0.2, 0.1],
                },
            ),
        ),
    ];
    for (what, r) in combos {
        let q = format!("{what}: max rel. error of sampled porosity (40 points)");
        match r {
            Ok((e_phi, e_k, e_blend)) => {
                rows.push(Row::with_error(
                    case,
                    &q,
                    0.0,
                    e_phi,
                    e_phi,
                    ErrorKind::Absolute,
                    1e-12,
                ));
                rows.push(Row::with_error(
                    case,
                    &format!("{what}: max rel. error of sampled K^-1"),
                    0.0,
                    e_k,
                    e_k,
                    ErrorKind::Absolute,
                    1e-12,
                ));
                rows.push(
                    Row::with_error(
                        case,
                        &format!("{what}: porosity on the region border vs (phi_gap + phi_fallback) / 2"),
                        0.0,
                        e_blend,
                        e_blend,
                        ErrorKind::Absolute,
                        1e-12,
                    )
                    .note("linear transition of paper 4.2 over 4 mm; face displaced by a linear (tilted) field, so the sampled gap is exact"),
                );
            }
            Err(e) => rows.extend(failed_row(case, &q, e.to_string())),
        }
    }
    for compression in [1e-3, 2.5e-3] {
        let q = format!(
            "particles in a 4 mm gap, face compressed by {:.1} mm: mean u_x / (K(phi(gap)) rho g / (phi mu))",
            compression * 1e3
        );
        match darcy_run(compression, quick) {
            Ok(r) => rows.push(Row::relative(case, &q, r.reference, r.velocity, 1e-4).note(format!(
                "gap {:.1} mm, phi = {:.4} (fibre conservation, Vf0 = 0.5), Kozeny-Carman C = 1e-8 m^2; {} fluid particles, {} coupled steps ({} with the FE step redone), gap medium refreshed from the FE face every step",
                r.gap * 1e3,
                r.porosity,
                r.particles,
                r.steps,
                r.redone
            ))),
            Err(e) => rows.extend(failed_row(case, &q, e)),
        }
    }
    rows
}
