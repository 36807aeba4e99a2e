//! Verification cases of the `contact` crate: penalty particle-to-face contact (paper, section
//! 3.5) against the static equilibrium `k delta = m g`, exact momentum conservation of a
//! particle block hitting a free elastic FE plate, the analytic impact penetration `v sqrt(m/k)`
//! and the absence of tunnelling at resin-front speeds.

use contact::{
    ContactError, ContactParameters, ContactResult, ContactSurface, PenaltyContact,
    PenaltyStiffness,
};
use fem::{FeModel, FeSolver, FemError, LinearElastic, Mesh};
use nalgebra::SVector;

use crate::{Case, ErrorKind, Row};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "contact/static_penetration",
            description: "point masses under gravity resting on fixed FE faces (2D, 3D; mass-scaled and explicit stiffness), damped to rest: penetration vs m g / k",
            run: static_penetration,
        },
        Case {
            name: "contact/momentum",
            description: "a block of point masses hitting a free elastic FE plate (2D, 3D): total momentum of particles and nodes conserved",
            run: momentum,
        },
        Case {
            name: "contact/no_tunnelling",
            description: "particles thrown at an elastic FE plate at resin-front speeds with dt from the stable time steps: none passes through; normal impact penetration vs v sqrt(m/k)",
            run: no_tunnelling,
        },
    ]
}

#[derive(Debug)]
enum CaseError {
    Fem(FemError),
    Contact(ContactError),
}

impl std::fmt::Display for CaseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CaseError::Fem(e) => write!(f, "fem: {e}"),
            CaseError::Contact(e) => write!(f, "contact: {e}"),
        }
    }
}

impl From<FemError> for CaseError {
    fn from(e: FemError) -> Self {
        CaseError::Fem(e)
    }
}

impl From<ContactError> for CaseError {
    fn from(e: ContactError) -> Self {
        CaseError::Contact(e)
    }
}

fn failed(case: &str, quantity: &str, err: CaseError) -> Row {
    Row::with_error(
        case,
        quantity,
        f64::NAN,
        f64::NAN,
        f64::NAN,
        ErrorKind::Relative,
        0.0,
    )
    .note(format!("failed to run: {err}"))
}

/// Deterministic pseudo-random number in [0, 1) for item `i`, stream `k`.
fn uniform(i: usize, k: usize) -> f64 {
    let mut z = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((k as u64 + 11).wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

const GRAVITY: f64 = 9.81;
/// Resin density, kg/m^3 (particle masses rho dx^D).
const RESIN_DENSITY: f64 = 1100.0;

/// Name of the node set on the top (last axis max) of a block.
fn top_set<const D: usize>() -> &'static str {
    if D == 2 {
        "ymax"
    } else {
        "zmax"
    }
}

fn bottom_set<const D: usize>() -> &'static str {
    if D == 2 {
        "ymin"
    } else {
        "zmin"
    }
}

/// A plate `[0, width]^(D-1) x [0, height]` of `n` elements along the width and `n_h` through
/// the height: a foam (E = 5 MPa, nu = 0.3, rho = 100 kg/m^3), free or fixed at the bottom.
fn foam_plate<const D: usize>(
    width: f64,
    height: f64,
    n: usize,
    n_h: usize,
    fixed_bottom: bool,
) -> Result<FeSolver<D>, FemError> {
    let mut upper = [width; D];
    upper[D - 1] = height;
    let mut divisions = [n; D];
    divisions[D - 1] = n_h;
    let mesh = Mesh::<D>::block([0.0; D], upper, divisions)?;
    let mut model = FeModel::new(mesh);
    model.add_part("all", LinearElastic::new(5.0e6, 0.3, 100.0))?;
    if fixed_bottom {
        let all: Vec<usize> = (0..D).collect();
        model.fix(bottom_set::<D>(), &all)?;
    }
    FeSolver::new(model)
}

/// Leapfrog (kick-drift) update of free point masses: `v += kick (f / m + g)`, `x += dt v`,
/// with `kick = (dt_prev + dt) / 2` for a varying step (as the SPH leapfrog and the FE central
/// difference; `dt` for a constant one).
fn kick_drift<const D: usize>(
    x: &mut [SVector<f64, D>],
    v: &mut [SVector<f64, D>],
    m: &[f64],
    f: &[SVector<f64, D>],
    gravity: f64,
    kick: f64,
    dt: f64,
) {
    for p in 0..x.len() {
        let mut a = f[p] / m[p];
        a[D - 1] -= gravity;
        v[p] += a * kick;
        x[p] += v[p] * dt;
    }
}

// ------------------------------------------------------------------------------------------
// contact/static_penetration
// ------------------------------------------------------------------------------------------

struct StaticResult {
    /// max_p |delta_p - m_p g / k_p| / (m_p g / k_p)
    penetration_error: f64,
    /// |sum of node forces . up + sum m g| / sum m g
    reaction_error: f64,
    mean_penetration: f64,
    steps: usize,
    dt: f64,
}

/// Particles of different masses released at the contact distance above the top faces of a
/// fixed FE block (over a face interior, a shared edge and a shared node), damped to rest.
fn static_run<const D: usize>(stiffness: PenaltyStiffness) -> Result<StaticResult, CaseError> {
    let thickness = 1e-3;
    let (width, height) = (0.1, 0.02);
    let mut upper = [width; D];
    upper[D - 1] = height;
    let mut divisions = [4; D];
    divisions[D - 1] = 1;
    let mesh = Mesh::<D>::block([0.0; D], upper, divisions)?;
    let surface = ContactSurface::on_node_set(&mesh, top_set::<D>())?;
    let params = ContactParameters::new(thickness, stiffness).with_damping_ratio(0.5);
    let mut contact = PenaltyContact::new(surface, params)?;
    // tangential positions: inside a face, on a shared edge / node, off-centre
    let spots = [
        [0.0125, 0.0375],
        [0.025, 0.05],
        [0.061, 0.037],
        [0.05, 0.0125],
    ];
    let masses_base = [1e-3, 2.5e-3, 4e-4, 1.3e-3];
    let mut x = Vec::new();
    for s in &spots {
        let mut p = SVector::<f64, D>::zeros();
        for k in 0..D - 1 {
            p[k] = s[k];
        }
        p[D - 1] = height + thickness;
        x.push(p);
    }
    let m: Vec<f64> = masses_base.to_vec();
    let mut v = vec![SVector::<f64, D>::zeros(); x.len()];
    let still = vec![SVector::<f64, D>::zeros(); mesh.n_nodes()];
    let dt = 0.5 * contact.stable_time_step(&m)?;
    let mut steps = 0;
    let mut last = f64::INFINITY;
    let result: ContactResult<D> = loop {
        let r = contact.compute(&x, &v, &m, mesh.nodes(), &still)?;
        steps += 1;
        let total: f64 = r.pairs.iter().map(|p| p.penetration).sum();
        let settled = r.active_pairs == x.len()
            && (total - last).abs() <= 1e-15 * total
            && v.iter().all(|v| v.norm() * dt <= 1e-15 * thickness);
        if settled || steps >= 200_000 {
            break r;
        }
        last = total;
        kick_drift(&mut x, &mut v, &m, &r.particle_forces, GRAVITY, dt, dt);
    };
    let mut penetration_error = if result.active_pairs == x.len() {
        0.0_f64
    } else {
        f64::INFINITY
    };
    let mut mean_penetration = 0.0;
    for pair in &result.pairs {
        let expected = m[pair.particle] * GRAVITY / contact.stiffness(m[pair.particle]);
        penetration_error = penetration_error.max((pair.penetration - expected).abs() / expected);
        mean_penetration += pair.penetration / x.len() as f64;
    }
    let weight: f64 = m.iter().sum::<f64>() * GRAVITY;
    let reaction: f64 = result.node_forces.iter().map(|f| f[D - 1]).sum();
    Ok(StaticResult {
        penetration_error,
        reaction_error: (reaction + weight).abs() / weight,
        mean_penetration,
        steps,
        dt,
    })
}

fn static_penetration(_quick: bool) -> Vec<Row> {
    let case = "contact/static_penetration";
    let mut rows = Vec::new();
    let dt_ref = 1e-4;
    let runs: [(&str, Result<StaticResult, CaseError>); 4] = [
        (
            "2D, mass-scaled k (10 steps per period at dt_ref = 1e-4 s)",
            static_run::<2>(PenaltyStiffness::mass_scaled(dt_ref)),
        ),
        (
            "3D, mass-scaled k (10 steps per period at dt_ref = 1e-4 s)",
            static_run::<3>(PenaltyStiffness::mass_scaled(dt_ref)),
        ),
        (
            "2D, explicit k = 50 N/m",
            static_run::<2>(PenaltyStiffness::Constant(50.0)),
        ),
        (
            "3D, explicit k = 50 N/m",
            static_run::<3>(PenaltyStiffness::Constant(50.0)),
        ),
    ];
    for (what, run) in runs {
        let q = format!("{what}: max |delta - m g / k| / (m g / k) over 4 particles");
        match run {
            Ok(r) => {
                rows.push(
                    Row::with_error(
                        case,
                        &q,
                        0.0,
                        r.penetration_error,
                        r.penetration_error,
                        ErrorKind::Absolute,
                        1e-6,
                    )
                    .note(format!(
                        "damping ratio 0.5, dt = {:.3e} s (half the contact stable step), {} steps to rest; mean penetration {:.4e} m (thickness 1e-3 m); particles over a face interior, a shared edge/node and off-centre",
                        r.dt, r.steps, r.mean_penetration
                    )),
                );
                rows.push(Row::with_error(
                    case,
                    &format!("{what}: |sum of node forces + total weight| / total weight"),
                    0.0,
                    r.reaction_error,
                    r.reaction_error,
                    ErrorKind::Absolute,
                    1e-6,
                ));
            }
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// contact/momentum
// ------------------------------------------------------------------------------------------

struct MomentumResult {
    /// max_n |P_n - P_0| / |P_0|
    drift: f64,
    /// max_n |sum of contact forces| / sum of |contact forces|
    force_imbalance: f64,
    /// |P_plate(end)| / |P_0|
    transferred: f64,
    max_pairs: usize,
    max_penetration_ratio: f64,
    steps: usize,
    min_dt: f64,
    dt_fem: f64,
}

/// Total momentum of point masses and FE nodes, kg m/s.
fn total_momentum<const D: usize>(
    v: &[SVector<f64, D>],
    m: &[f64],
    solver: &FeSolver<D>,
) -> (SVector<f64, D>, SVector<f64, D>) {
    let particles = v
        .iter()
        .zip(m)
        .fold(SVector::<f64, D>::zeros(), |acc, (v, m)| acc + v * *m);
    let nodes = solver
        .velocities()
        .iter()
        .zip(solver.masses())
        .fold(SVector::<f64, D>::zeros(), |acc, (v, m)| acc + v * *m);
    (particles, nodes)
}

/// A block of free point masses (no forces but contact) thrown obliquely at a free foam plate.
fn momentum_run<const D: usize>(quick: bool) -> Result<MomentumResult, CaseError> {
    let n = if quick { 4 } else { 8 };
    let (width, height) = (0.1, 0.02);
    let mut solver = foam_plate::<D>(width, height, n, 2, false)?;
    let spacing = 0.01;
    let surface = ContactSurface::outer(solver.mesh())?;
    let dt_fem = solver.stable_time_step();
    let params = ContactParameters::new(spacing, PenaltyStiffness::mass_scaled(dt_fem));
    let mut contact = PenaltyContact::new(surface, params)?;
    // block of 5^(D-1) x 3 particles just above the contact distance
    let mass = RESIN_DENSITY * spacing.powi(D as i32);
    let mut x = Vec::new();
    let per_side: usize = 5;
    let columns = per_side.pow(D as u32 - 1);
    for layer in 0..3 {
        for c in 0..columns {
            let mut p = SVector::<f64, D>::zeros();
            let mut rest = c;
            for k in 0..D - 1 {
                p[k] = 0.031 + spacing * (rest % per_side) as f64;
                rest /= per_side;
            }
            p[D - 1] = height + spacing * (1.05 + layer as f64);
            x.push(p);
        }
    }
    let m = vec![mass; x.len()];
    let mut velocity = SVector::<f64, D>::zeros();
    velocity[0] = 0.2;
    velocity[D - 1] = -1.0;
    if D == 3 {
        velocity[1] = -0.1;
    }
    let mut v = vec![velocity; x.len()];
    let (p0, _) = total_momentum(&v, &m, &solver);
    let dt_particles = contact.stable_time_step(&m)?;
    let t_end = if quick { 0.05 } else { 0.08 };
    let (mut t, mut steps) = (0.0, 0usize);
    let mut dt_prev = 0.0;
    let mut out = MomentumResult {
        drift: 0.0,
        force_imbalance: 0.0,
        transferred: 0.0,
        max_pairs: 0,
        max_penetration_ratio: 0.0,
        steps: 0,
        min_dt: f64::INFINITY,
        dt_fem,
    };
    while t < t_end {
        let r = contact.compute(&x, &v, &m, solver.positions(), solver.velocities())?;
        let dt = dt_fem
            .min(0.9 * dt_particles)
            .min(0.9 * r.stable_time_step(solver.masses())?);
        let sum: SVector<f64, D> = r.particle_forces.iter().sum::<SVector<f64, D>>()
            + r.node_forces.iter().sum::<SVector<f64, D>>();
        let scale: f64 = r.particle_forces.iter().map(|f| f.norm()).sum();
        if scale > 0.0 {
            out.force_imbalance = out.force_imbalance.max(sum.norm() / scale);
        }
        out.max_pairs = out.max_pairs.max(r.active_pairs);
        out.max_penetration_ratio = out.max_penetration_ratio.max(r.max_penetration / spacing);
        for (f, g) in solver.external_force_mut().iter_mut().zip(&r.node_forces) {
            *f += g;
        }
        solver.step(dt)?;
        // the FE kick spans (dt_prev + dt) / 2: the particles' too (equal impulses)
        kick_drift(
            &mut x,
            &mut v,
            &m,
            &r.particle_forces,
            0.0,
            0.5 * (dt_prev + dt),
            dt,
        );
        dt_prev = dt;
        let (pp, pn) = total_momentum(&v, &m, &solver);
        out.drift = out.drift.max((pp + pn - p0).norm() / p0.norm());
        out.transferred = pn.norm() / p0.norm();
        out.min_dt = out.min_dt.min(dt);
        t += dt;
        steps += 1;
    }
    out.steps = steps;
    Ok(out)
}

fn momentum(quick: bool) -> Vec<Row> {
    let case = "contact/momentum";
    let mut rows = Vec::new();
    let runs: [(&str, Result<MomentumResult, CaseError>); 2] = [
        ("2D", momentum_run::<2>(quick)),
        ("3D", momentum_run::<3>(quick)),
    ];
    for (what, run) in runs {
        let q = format!("{what}: max |P(t) - P(0)| / |P(0)|, particles + free plate nodes");
        match run {
            Ok(r) => {
                rows.push(
                    Row::with_error(case, &q, 0.0, r.drift, r.drift, ErrorKind::Absolute, 1e-10)
                        .note(format!(
                            "{} steps, dt from {:.3e} s (FE) down to {:.3e} s (contact node side); up to {} pairs, max penetration {:.3} thickness; plate momentum at the end {:.3} |P(0)|; momentum drift {:.3e}",
                            r.steps, r.dt_fem, r.min_dt, r.max_pairs, r.max_penetration_ratio, r.transferred, r.drift
                        )),
                );
                rows.push(Row::with_error(
                    case,
                    &format!("{what}: max |sum of contact forces| / sum |particle forces|"),
                    0.0,
                    r.force_imbalance,
                    r.force_imbalance,
                    ErrorKind::Absolute,
                    1e-13,
                ));
            }
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// contact/no_tunnelling
// ------------------------------------------------------------------------------------------

struct TunnelResult {
    particles: usize,
    tunnelled: usize,
    hits: usize,
    max_penetration_ratio: f64,
    /// `speed sqrt(m / k)`, m: the largest penetration of a normal impact on a rigid face.
    rigid_impact_penetration: f64,
    thickness: f64,
    steps: usize,
    min_dt: f64,
}

/// Height of the deformed top surface of the structured plate above the reference point
/// `x` (bilinear interpolation of the top nodes), or `None` outside the footprint.
fn top_height<const D: usize>(
    solver: &FeSolver<D>,
    x: &SVector<f64, D>,
    width: f64,
    n: usize,
    n_h: usize,
) -> Option<f64> {
    let h = width / n as f64;
    let mut cell = [0usize; 2];
    let mut xi = [0.0; 2];
    for k in 0..D - 1 {
        if !(x[k] >= 0.0 && x[k] <= width) {
            return None;
        }
        let c = ((x[k] / h).floor() as usize).min(n - 1);
        cell[k] = c;
        xi[k] = x[k] / h - c as f64;
    }
    let pos = solver.positions();
    let node = |i: usize, j: usize| {
        if D == 2 {
            i + (n + 1) * n_h
        } else {
            i + (n + 1) * (j + (n + 1) * n_h)
        }
    };
    let z = |i: usize, j: usize| pos[node(i, j)][D - 1];
    Some(if D == 2 {
        z(cell[0], 0) * (1.0 - xi[0]) + z(cell[0] + 1, 0) * xi[0]
    } else {
        let (i, j) = (cell[0], cell[1]);
        z(i, j) * (1.0 - xi[0]) * (1.0 - xi[1])
            + z(i + 1, j) * xi[0] * (1.0 - xi[1])
            + z(i + 1, j + 1) * xi[0] * xi[1]
            + z(i, j + 1) * (1.0 - xi[0]) * xi[1]
    })
}

/// Particles (spacing about the contact thickness, no forces between them) thrown at `speed`
/// (m/s) at up to 45 degrees from the normal onto a foam plate fixed at its bottom, covering the
/// top and its edges; dt = min(dt_fem, contact stable steps).
/// A particle has tunnelled if it is ever found inside the plate (within the footprint, below
/// the deformed top surface).
fn tunnel_run<const D: usize>(quick: bool, speed: f64) -> Result<TunnelResult, CaseError> {
    let (width, height) = (0.1, 0.02);
    let n = if quick { 8 } else { 16 };
    let n_h = 2;
    let mut solver = foam_plate::<D>(width, height, n, n_h, true)?;
    let thickness = 0.004;
    let surface = ContactSurface::outer(solver.mesh())?;
    let dt_fem = solver.stable_time_step();
    let params = ContactParameters::new(thickness, PenaltyStiffness::mass_scaled(dt_fem));
    let mut contact = PenaltyContact::new(surface, params)?;
    // particle spacing about the contact thickness (an SPH lattice), full version twice as dense
    let per_side: usize = if quick { 28 } else { 56 };
    let count = per_side.pow(D as u32 - 1);
    let mass = RESIN_DENSITY * thickness.powi(D as i32);
    let mut x = Vec::with_capacity(count);
    let mut v = Vec::with_capacity(count);
    let gap_max = 0.01;
    for p in 0..count {
        let mut pos = SVector::<f64, D>::zeros();
        let mut rest = p;
        for k in 0..D - 1 {
            // from -0.05 width to 1.05 width: over the edges and corners too
            pos[k] = width * (-0.05 + 1.1 * (rest % per_side) as f64 / (per_side - 1) as f64);
            rest /= per_side;
        }
        pos[D - 1] = height + thickness + 1e-4 + gap_max * uniform(p, 0);
        let theta = std::f64::consts::FRAC_PI_4 * uniform(p, 1);
        let phi = 2.0 * std::f64::consts::PI * uniform(p, 2);
        let mut vel = SVector::<f64, D>::zeros();
        vel[0] = speed * theta.sin() * phi.cos();
        if D == 3 {
            vel[1] = speed * theta.sin() * phi.sin();
        }
        vel[D - 1] = -speed * theta.cos();
        x.push(pos);
        v.push(vel);
    }
    let m = vec![mass; count];
    let dt_particles = contact.stable_time_step(&m)?;
    // every particle reaches the plate and leaves it
    let t_end = (gap_max + 2.0 * thickness) / (speed * std::f64::consts::FRAC_1_SQRT_2) + 0.01;
    let mut ever_inside = vec![false; count];
    let mut ever_hit = vec![false; count];
    let (mut t, mut steps) = (0.0, 0usize);
    let mut dt_prev = 0.0;
    let mut out = TunnelResult {
        particles: count,
        tunnelled: 0,
        hits: 0,
        max_penetration_ratio: 0.0,
        rigid_impact_penetration: speed * (mass / contact.stiffness(mass)).sqrt(),
        thickness,
        steps: 0,
        min_dt: f64::INFINITY,
    };
    while t < t_end {
        let r = contact.compute(&x, &v, &m, solver.positions(), solver.velocities())?;
        let dt = dt_fem
            .min(0.9 * dt_particles)
            .min(0.9 * r.stable_time_step(solver.masses())?);
        for pair in &r.pairs {
            ever_hit[pair.particle] = true;
        }
        out.max_penetration_ratio = out.max_penetration_ratio.max(r.max_penetration / thickness);
        for (f, g) in solver.external_force_mut().iter_mut().zip(&r.node_forces) {
            *f += g;
        }
        solver.step(dt)?;
        // the FE kick spans (dt_prev + dt) / 2: the particles' too (equal impulses)
        kick_drift(
            &mut x,
            &mut v,
            &m,
            &r.particle_forces,
            0.0,
            0.5 * (dt_prev + dt),
            dt,
        );
        dt_prev = dt;
        for (p, xp) in x.iter().enumerate() {
            if let Some(top) = top_height(&solver, xp, width, n, n_h) {
                if xp[D - 1] < top && xp[D - 1] > -height {
                    ever_inside[p] = true;
                }
            }
        }
        out.min_dt = out.min_dt.min(dt);
        t += dt;
        steps += 1;
    }
    out.steps = steps;
    out.tunnelled = ever_inside.iter().filter(|&&b| b).count();
    out.hits = ever_hit.iter().filter(|&&b| b).count();
    Ok(out)
}

/// One particle hitting a fixed face along its normal at `speed` with no damping: the largest
/// penetration (beyond the contact thickness) against `speed sqrt(m / k)`; dt = dt_ref / 50.
fn impact_penetration<const D: usize>(speed: f64) -> Result<(f64, f64), CaseError> {
    let thickness = 0.004;
    let (width, height) = (0.1, 0.02);
    let mut upper = [width; D];
    upper[D - 1] = height;
    let mut divisions = [4; D];
    divisions[D - 1] = 1;
    let mesh = Mesh::<D>::block([0.0; D], upper, divisions)?;
    let surface = ContactSurface::on_node_set(&mesh, top_set::<D>())?;
    let dt_ref = 1.5e-5;
    let params = ContactParameters::new(thickness, PenaltyStiffness::mass_scaled(dt_ref));
    let mut contact = PenaltyContact::new(surface, params)?;
    let m = [RESIN_DENSITY * thickness.powi(D as i32)];
    let mut p = SVector::<f64, D>::from_element(0.037);
    p[D - 1] = height + thickness + 3.3e-7;
    let mut x = [p];
    let mut vel = SVector::<f64, D>::zeros();
    vel[D - 1] = -speed;
    let mut v = [vel];
    let still = vec![SVector::<f64, D>::zeros(); mesh.n_nodes()];
    let dt = dt_ref / 50.0;
    let mut max_pen = 0.0_f64;
    for _ in 0..2000 {
        let r = contact.compute(&x, &v, &m, mesh.nodes(), &still)?;
        max_pen = max_pen.max(r.max_penetration);
        if v[0][D - 1] > 0.0 && r.active_pairs == 0 {
            break;
        }
        kick_drift(&mut x, &mut v, &m, &r.particle_forces, 0.0, dt, dt);
    }
    let expected = speed * (m[0] / contact.stiffness(m[0])).sqrt();
    Ok((expected, max_pen))
}

fn no_tunnelling(quick: bool) -> Vec<Row> {
    let case = "contact/no_tunnelling";
    let mut rows = Vec::new();
    let mut runs: Vec<(String, Result<TunnelResult, CaseError>)> = vec![
        ("2D, 1 m/s".into(), tunnel_run::<2>(quick, 1.0)),
        ("3D, 1 m/s".into(), tunnel_run::<3>(quick, 1.0)),
    ];
    if !quick {
        runs.push(("2D, 5 m/s".into(), tunnel_run::<2>(quick, 5.0)));
        runs.push(("3D, 5 m/s".into(), tunnel_run::<3>(quick, 5.0)));
    }
    for (what, run) in runs {
        let q = format!("{what}: particles found inside the plate");
        match run {
            Ok(r) => {
                let mut row = Row::absolute(case, &q, 0.0, r.tunnelled as f64, 0.0).note(format!(
                    "{} particles thrown at up to 45 deg over the top, its edges and corners, {} touched the plate; {} steps, smallest dt {:.3e} s; max penetration {:.3} thickness",
                    r.particles, r.hits, r.steps, r.min_dt, r.max_penetration_ratio
                ));
                if r.hits < r.particles / 2 {
                    // a case where the particles miss the plate verifies nothing
                    row.error = f64::NAN;
                    row.note.push_str("; too few particles reached the plate");
                }
                rows.push(row);
                rows.push(
                    Row::with_error(
                        case,
                        &format!("{what}: max penetration / contact thickness"),
                        0.0,
                        r.max_penetration_ratio,
                        r.max_penetration_ratio,
                        ErrorKind::Absolute,
                        0.1,
                    )
                    .note(format!(
                        "a normal impact on a rigid face gives v sqrt(m/k) = {:.3} thickness; the elastic plate moving towards the particles adds to it; particles reaching the face plane (1) tunnel; a face edge without rounding gave 0.74 here",
                        r.rigid_impact_penetration / r.thickness
                    )),
                );
            }
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    for (what, run) in [
        ("2D", impact_penetration::<2>(1.0)),
        ("3D", impact_penetration::<3>(1.0)),
    ] {
        let q = format!(
            "{what}: max penetration of a 1 m/s normal impact on a fixed face vs v sqrt(m/k), m"
        );
        match run {
            Ok((expected, found)) => rows.push(
                Row::relative(case, &q, expected, found, 1e-3)
                    .note("no damping, mass-scaled k (10 steps per period at dt_ref), integrated at dt_ref / 50"),
            ),
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(rows: &[Row]) {
        for r in rows {
            println!(
                "{} | {} | ref {:e} | result {:e} | err {:e} | tol {:e} | {}",
                r.case, r.quantity, r.reference, r.result, r.error, r.tolerance, r.note
            );
        }
        for r in rows {
            assert!(
                r.passed(),
                "{} | {}: error {:e} > {:e} ({})",
                r.case,
                r.quantity,
                r.error,
                r.tolerance,
                r.note
            );
        }
    }

    #[test]
    fn static_penetration_quick() {
        check(&static_penetration(true));
    }

    #[test]
    fn momentum_quick() {
        let rows = momentum(true);
        check(&rows);
        // the plate really took momentum from the particles
        for what in ["2D", "3D"] {
            let r = momentum_run_checked(what);
            assert!(
                r.transferred > 0.05 && r.max_pairs > 0,
                "{what}: {}",
                r.transferred
            );
            assert!(r.max_penetration_ratio < 1.0);
        }
    }

    fn momentum_run_checked(what: &str) -> MomentumResult {
        match what {
            "2D" => momentum_run::<2>(true).unwrap(),
            _ => momentum_run::<3>(true).unwrap(),
        }
    }

    #[test]
    fn no_tunnelling_quick() {
        check(&no_tunnelling(true));
    }

    /// The full versions (`resinflow validate contact`); run with `--ignored`.
    #[test]
    #[ignore]
    fn full_versions() {
        check(&static_penetration(false));
        check(&momentum(false));
        check(&no_tunnelling(false));
    }
}
