//! Verification cases of the `fem` crate: explicit one-point elements with Flanagan-Belytschko
//! hourglass control against analytic solutions (patch test, cantilever, wave speed, energy
//! balance, confined compression, variable time step, unilateral support).

use fem::{FeModel, FeSolver, FemError, LinearElastic, Mesh, SolverControls, TimeCurve};
use nalgebra::{SMatrix, SVector};

use crate::{Case, ErrorKind, Row};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "fem/patch_test",
            description: "constant-strain patch test on distorted quad4 and hex8 meshes, static by dynamic relaxation",
            run: patch_test,
        },
        Case {
            name: "fem/cantilever",
            description: "plane-strain cantilever, tip shear load, 4 elements through the thickness, vs Timoshenko beam",
            run: cantilever,
        },
        Case {
            name: "fem/wave_speed",
            description: "dilatational (1D-strain) wave speed in a laterally constrained bar",
            run: wave_speed,
        },
        Case {
            name: "fem/energy_balance",
            description: "energy balance of a loaded free vibration and of an impact on a penalty wall",
            run: energy_balance,
        },
        Case {
            name: "fem/confined_compression",
            description: "laterally confined block under top pressure and with initial stress, vs p L / E_oed",
            run: confined_compression,
        },
        Case {
            name: "fem/variable_step",
            description: "central difference with a step alternating 1 and 1/2 of a base step: convergence order of the displacement and of the energy balance (1D-strain oscillator)",
            run: variable_step,
        },
        Case {
            name: "fem/support_release",
            description: "column pressed onto a unilateral support and released: lift-off velocity p / (rho c), support held exactly, energy balance",
            run: support_release,
        },
    ]
}

fn failed(case: &str, quantity: &str, err: FemError) -> Row {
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

/// Deterministic pseudo-random number in [-1, 1] for node `i`, stream `k`.
fn jitter(i: usize, k: usize) -> f64 {
    let mut z = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((k as u64 + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// Moves the nodes strictly inside the box `[0, size]^D` by up to `amount` (m) per component.
fn distort_interior<const D: usize>(
    mesh: Mesh<D>,
    size: [f64; D],
    amount: f64,
) -> Result<Mesh<D>, FemError> {
    let interior: Vec<bool> = mesh
        .nodes()
        .iter()
        .map(|x| (0..D).all(|i| x[i] > 1e-12 && x[i] < size[i] - 1e-12))
        .collect();
    let mut moved = mesh.nodes().to_vec();
    for (n, x) in moved.iter_mut().enumerate() {
        if interior[n] {
            for i in 0..D {
                x[i] += amount * jitter(n, i);
            }
        }
    }
    mesh.with_nodes(moved)
}

fn elastic_stress<const D: usize>(
    mat: &LinearElastic<D>,
    eps: &SMatrix<f64, D, D>,
) -> SMatrix<f64, D, D> {
    let (l, m) = mat.lame();
    let mut s = eps * (2.0 * m);
    for i in 0..D {
        s[(i, i)] += l * eps.trace();
    }
    s
}

/// Dynamic relaxation: steps until `converged` (checked every `every` steps) or `max_steps`.
fn relax<const D: usize>(
    solver: &mut FeSolver<D>,
    dt: f64,
    every: usize,
    max_steps: usize,
    mut converged: impl FnMut(&FeSolver<D>) -> bool,
) -> Result<usize, FemError> {
    let mut steps = 0;
    while steps < max_steps {
        for _ in 0..every {
            solver.step(dt)?;
        }
        steps += every;
        if converged(solver) {
            break;
        }
    }
    Ok(steps)
}

// ------------------------------------------------------------------------------------------
// fem/patch_test
// ------------------------------------------------------------------------------------------

fn patch_run<const D: usize>(divisions: usize) -> Result<(f64, f64, usize), FemError> {
    let size = [1.0; D];
    let mesh = Mesh::<D>::block([0.0; D], size, [divisions; D])?;
    let h = 1.0 / divisions as f64;
    let mut mesh = distort_interior(mesh, size, 0.25 * h)?;
    let boundary: Vec<usize> = (0..mesh.n_nodes())
        .filter(|&n| (0..D).any(|i| mesh.nodes()[n][i] < 1e-12 || mesh.nodes()[n][i] > 1.0 - 1e-12))
        .collect();
    mesh.add_node_set("boundary", boundary.clone())?;
    let mat = LinearElastic::<D>::new(1.0e9, 0.3, 1000.0);
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat.clone())?;
    let all: Vec<usize> = (0..D).collect();
    model.fix("boundary", &all)?;
    // a general displacement gradient (strain + rotation), 1e-3 magnitude
    let grad = SMatrix::<f64, D, D>::from_fn(|i, j| 1e-3 * (0.3 + 0.7 * jitter(100 + i, j)));
    let offset = SVector::<f64, D>::from_fn(|i, _| 1e-4 * (i as f64 + 1.0));
    let exact = |x: &SVector<f64, D>| grad * x + offset;
    let eps = (grad + grad.transpose()) * 0.5;
    let sigma_exact = elastic_stress(&mat, &eps);
    // DR damping ~ twice the lowest frequency (shear mode of the fixed square, ~ pi sqrt(D) c_s)
    let c_s = (mat.lame().1 / mat.density).sqrt();
    model.controls.mass_damping = 2.0 * std::f64::consts::PI * (D as f64).sqrt() * c_s;
    let mut solver = FeSolver::new(model)?;
    let mut u0 = vec![SVector::<f64, D>::zeros(); solver.mesh().n_nodes()];
    for &n in &boundary {
        u0[n] = exact(&solver.mesh().nodes()[n]);
    }
    solver.set_displacements(&u0)?;
    let dt = solver.stable_time_step();
    let scale = sigma_exact.norm() * h.powi(D as i32 - 1);
    let is_boundary = {
        let mut b = vec![false; solver.mesh().n_nodes()];
        for &n in &boundary {
            b[n] = true;
        }
        b
    };
    let steps = relax(&mut solver, dt, 200, 400_000, |s| {
        s.internal_forces_last_step()
            .iter()
            .enumerate()
            .filter(|(n, _)| !is_boundary[*n])
            .all(|(_, f)| f.norm() < 1e-13 * scale)
    })?;
    let stress_err = solver
        .element_stress()
        .iter()
        .map(|s| (s - sigma_exact).norm() / sigma_exact.norm())
        .fold(0.0, f64::max);
    let disp_err = solver
        .displacements()
        .iter()
        .zip(solver.mesh().nodes())
        .map(|(u, x)| (u - exact(x)).norm())
        .fold(0.0, f64::max)
        / (grad.norm());
    Ok((stress_err, disp_err, steps))
}

fn patch_test(quick: bool) -> Vec<Row> {
    let case = "fem/patch_test";
    let n = if quick { 4 } else { 8 };
    let mut rows = Vec::new();
    for (dim, result) in [
        (2, patch_run::<2>(n)),
        (3, patch_run::<3>(if quick { 3 } else { 6 })),
    ] {
        let q = format!("{dim}D max element stress error |s - s_exact| / |s_exact|");
        match result {
            Ok((stress_err, disp_err, steps)) => rows.push(
                Row::with_error(case, &q, 0.0, stress_err, stress_err, ErrorKind::Absolute, 1e-8).note(format!(
                    "distorted mesh (interior nodes moved up to h/4), hourglass kappa = 0.1; max nodal displacement error / |grad u| = {disp_err:.2e} m; {steps} dynamic-relaxation steps"
                )),
            ),
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// fem/cantilever
// ------------------------------------------------------------------------------------------

struct CantileverResult {
    tip: f64,
    reference: f64,
    bending_only: f64,
    steps: usize,
    converged: bool,
}

/// `point_load`: the whole load on the mid-height tip node instead of a consistent uniform
/// shear traction on the tip face.
fn cantilever_run(
    nx: usize,
    kappa: f64,
    max_steps: usize,
    point_load: bool,
) -> Result<CantileverResult, FemError> {
    let (length, height) = (1.0, 0.1);
    let (e, nu, rho) = (2.0e11, 0.3, 7800.0);
    let load = 1.0e4; // N per metre of thickness
    let mesh = Mesh::<2>::block([0.0, 0.0], [length, height], [nx, 4])?;
    let tip_faces = mesh.outer_faces_on_node_set("xmax")?;
    let tip_nodes = mesh.node_set("xmax")?.to_vec();
    let mat = LinearElastic::<2>::new(e, nu, rho);
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    model.fix("xmin", &[0, 1])?;
    if point_load {
        let mid = *tip_nodes
            .iter()
            .find(|&&n| (model.mesh.nodes()[n].y - 0.5 * height).abs() < 1e-9)
            .unwrap_or(&tip_nodes[0]);
        model.mesh.add_node_set("tip_mid", vec![mid])?;
        model.add_nodal_load(
            "tip_mid",
            SVector::<f64, 2>::new(0.0, -load),
            TimeCurve::Constant,
        )?;
    } else {
        model.add_traction(
            &tip_faces,
            SVector::<f64, 2>::new(0.0, -load / height),
            TimeCurve::Constant,
        )?;
    }
    // plane strain beam: E' = E / (1 - nu^2); I = h^3 / 12 per unit thickness
    let e_plane = e / (1.0 - nu * nu);
    let inertia = height.powi(3) / 12.0;
    let g = e / (2.0 * (1.0 + nu));
    let bending_only = load * length.powi(3) / (3.0 * e_plane * inertia);
    let reference = bending_only + load * length / (5.0 / 6.0 * g * height);
    let omega1 = 1.875_f64.powi(2) * (e_plane * inertia / (rho * height * length.powi(4))).sqrt();
    model.controls = SolverControls {
        hourglass_coefficient: kappa,
        mass_damping: 2.0 * omega1,
        ..SolverControls::default()
    };
    let mut solver = FeSolver::new(model)?;
    let dt = solver.stable_time_step();
    let tip = |s: &FeSolver<2>| {
        -tip_nodes
            .iter()
            .map(|&n| s.displacements()[n].y)
            .sum::<f64>()
            / tip_nodes.len() as f64
    };
    let mut prev = f64::INFINITY;
    let mut converged = false;
    let steps = relax(&mut solver, dt, 1000, max_steps, |s| {
        let d = tip(s);
        converged = (d - prev).abs() < 1e-8 * d.abs();
        prev = d;
        converged || !d.is_finite()
    })?;
    Ok(CantileverResult {
        tip: tip(&solver),
        reference,
        bending_only,
        steps,
        converged,
    })
}

struct Cantilever3d {
    /// Mean tip deflection, m.
    tip: f64,
    /// Largest nodal displacement, m.
    max_displacement: f64,
    /// Timoshenko reference in plane stress (a thin beam: width h/4), m.
    reference: f64,
    steps: usize,
    converged: bool,
}

/// 3D cantilever of 40 x 4 x 1 hexahedra (1 m x 0.1 m x 0.025 m), clamped, with the tip load
/// either as a uniform shear traction on the tip face or on one tip corner node; dynamic
/// relaxation until the tip deflection settles or `max_steps`.
fn cantilever3d(kappa: f64, max_steps: usize, corner_load: bool) -> Result<Cantilever3d, FemError> {
    let (length, height, width) = (1.0, 0.1, 0.025);
    let (e, nu, rho) = (2.0e11, 0.3, 7800.0);
    let load = 1.0e4 * width; // N
    let mut mesh = Mesh::<3>::block([0.0; 3], [length, height, width], [40, 4, 1])?;
    let tip = mesh.node_set("xmax")?.to_vec();
    let tip_faces = mesh.outer_faces_on_node_set("xmax")?;
    let corner = *tip
        .iter()
        .find(|&&n| mesh.nodes()[n].y > height - 1e-9 && mesh.nodes()[n].z > width - 1e-9)
        .unwrap_or(&tip[0]);
    mesh.add_node_set("corner", vec![corner])?;
    let mut model = FeModel::new(mesh);
    model.add_part("all", LinearElastic::<3>::new(e, nu, rho))?;
    model.fix("xmin", &[0, 1, 2])?;
    if corner_load {
        model.add_nodal_load(
            "corner",
            SVector::<f64, 3>::new(0.0, -load, 0.0),
            TimeCurve::Constant,
        )?;
    } else {
        let traction = SVector::<f64, 3>::new(0.0, -load / (height * width), 0.0);
        model.add_traction(&tip_faces, traction, TimeCurve::Constant)?;
    }
    let inertia = width * height.powi(3) / 12.0;
    let g = e / (2.0 * (1.0 + nu));
    let reference = load * length.powi(3) / (3.0 * e * inertia)
        + load * length / (5.0 / 6.0 * g * height * width);
    let omega1 = 1.875_f64.powi(2) * (e * inertia / (rho * height * width * length.powi(4))).sqrt();
    model.controls = SolverControls {
        hourglass_coefficient: kappa,
        mass_damping: 2.0 * omega1,
        ..SolverControls::default()
    };
    let mut solver = FeSolver::new(model)?;
    let dt = solver.stable_time_step();
    let tip_w = |s: &FeSolver<3>| {
        -tip.iter().map(|&n| s.displacements()[n].y).sum::<f64>() / tip.len() as f64
    };
    let mut prev = f64::INFINITY;
    let mut converged = false;
    let steps = relax(&mut solver, dt, 1000, max_steps, |s| {
        let d = tip_w(s);
        converged = (d - prev).abs() < 1e-8 * d.abs();
        prev = d;
        converged || !d.is_finite()
    })?;
    let max_displacement = solver
        .displacements()
        .iter()
        .map(|u| u.norm())
        .fold(0.0, f64::max);
    Ok(Cantilever3d {
        tip: tip_w(&solver),
        max_displacement,
        reference,
        steps,
        converged,
    })
}

fn cantilever(quick: bool) -> Vec<Row> {
    let case = "fem/cantilever";
    let meshes: &[usize] = if quick { &[40] } else { &[40, 80] };
    let pct = |d: f64, r: f64| 100.0 * (d - r) / r;
    let mut rows = Vec::new();
    for &nx in meshes {
        let q = format!("tip deflection (m), {nx} x 4 elements, kappa = 0.1");
        let r = match cantilever_run(nx, 0.1, 200_000, false) {
            Ok(r) => r,
            Err(e) => {
                rows.push(failed(case, &q, e));
                continue;
            }
        };
        let budget = r.steps.max(1000);
        let mut notes = vec![format!(
            "reference: Timoshenko (Euler-Bernoulli {:.4e} m + shear P L / (5/6 G h)), plane strain E' = E/(1-nu^2); uniform shear traction on the tip, clamped end fully fixed; {} dynamic-relaxation steps{}",
            r.bending_only,
            r.steps,
            if r.converged { "" } else { " (NOT converged)" }
        )];
        // without hourglass control: same load, and a point load that excites hourglass modes
        for (label, point) in [
            ("tip traction", false),
            ("point load at mid-height tip node", true),
        ] {
            let runs = (
                cantilever_run(nx, 0.0, budget, point),
                cantilever_run(nx, 0.0, 2 * budget, point),
            );
            notes.push(match runs {
                (Ok(a), Ok(b)) => format!(
                    "kappa = 0, {label}: {:.4e} m ({:+.1} %) after {budget} steps, {:.4e} m ({:+.1} %) after {} ({})",
                    a.tip,
                    pct(a.tip, r.reference),
                    b.tip,
                    pct(b.tip, r.reference),
                    2 * budget,
                    if b.converged {
                        "converged: here the clamped root suppresses the zero-energy modes and the error is the one-point layers' bending deficit, about 1/(n^2 - 1) = 6.7 % for n = 4"
                    } else {
                        "not converged: zero-energy modes drift"
                    }
                ),
                (Err(e), _) | (_, Err(e)) => format!("kappa = 0, {label}: run fails: {e}"),
            });
        }
        if let Ok(p) = cantilever_run(nx, 0.1, 200_000, true) {
            notes.push(format!(
                "kappa = 0.1 with the point load: {:.4e} m ({:+.1} %)",
                p.tip,
                pct(p.tip, r.reference)
            ));
        }
        if !quick && nx == 40 {
            if let Ok(c) = cantilever_run(20, 0.1, 200_000, false) {
                notes.push(format!(
                    "20 x 4 elements (aspect 2:1): {:.4e} m ({:+.1} %): the stiffness-form hourglass springs over-stiffen elongated elements in bending",
                    c.tip,
                    pct(c.tip, r.reference)
                ));
            }
        }
        rows.push(Row::relative(case, &q, r.reference, r.tip, 0.05).note(notes.join("; ")));
    }
    let q = "3D tip deflection (m), 40 x 4 x 1 hexahedra, kappa = 0.1";
    match cantilever3d(0.1, 200_000, false) {
        Ok(r) => {
            let budget = r.steps.max(1000);
            let corner = (
                cantilever3d(0.1, budget, true),
                cantilever3d(0.0, budget, true),
            );
            let corner_note = match corner {
                (Ok(a), Ok(b)) => format!(
                    "the same load on one tip corner node, {budget} steps: kappa = 0.1 mean tip deflection {:.4e} m ({:+.1} %, max |u| {:.3e} m); kappa = 0 (no hourglass control): {:.4e} m, max |u| {:.3e} m = {:.0} x the beam deflection, {}: spurious hourglass modes run away",
                    a.tip,
                    pct(a.tip, r.reference),
                    a.max_displacement,
                    b.tip,
                    b.max_displacement,
                    b.max_displacement / r.reference,
                    if b.converged { "converged" } else { "not converged" }
                ),
                (Err(e), _) | (_, Err(e)) => format!("corner-load runs fail: {e}"),
            };
            rows.push(Row::relative(case, q, r.reference, r.tip, 0.05).note(format!(
                "reference: Timoshenko in plane stress (width h/4, free sides), uniform shear traction on the tip face; {} steps{}; {corner_note}",
                r.steps,
                if r.converged { "" } else { " (NOT converged)" }
            )));
        }
        Err(e) => rows.push(failed(case, q, e)),
    }
    rows
}

// ------------------------------------------------------------------------------------------
// fem/wave_speed
// ------------------------------------------------------------------------------------------

/// Front position (m) where the axial velocity along the bar axis crosses `level`, searched from
/// the far end.
fn front_position(xs: &[f64], vs: &[f64], level: f64) -> f64 {
    for k in (1..xs.len()).rev() {
        if vs[k - 1] >= level && vs[k] < level {
            return xs[k - 1] + (level - vs[k - 1]) / (vs[k] - vs[k - 1]) * (xs[k] - xs[k - 1]);
        }
    }
    f64::NAN
}

fn wave_run<const D: usize>(n: usize) -> Result<(f64, f64), FemError> {
    let length = 1.0;
    let h = length / n as f64;
    let mut upper = [h; D];
    upper[0] = length;
    let mut div = [1; D];
    div[0] = n;
    let mesh = Mesh::<D>::block([0.0; D], upper, div)?;
    let mat = LinearElastic::<D>::new(2.0e11, 0.3, 7800.0);
    let c = mat.dilatational_wave_speed();
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    let v0 = 1.0;
    model.prescribe_velocity("xmin", 0, v0, TimeCurve::Constant)?;
    model.fix("ymin", &[1])?;
    model.fix("ymax", &[1])?;
    if D == 3 {
        model.fix("zmin", &[2])?;
        model.fix("zmax", &[2])?;
    }
    let mut solver = FeSolver::new(model)?;
    let line: Vec<usize> = (0..solver.mesh().n_nodes())
        .filter(|&k| (1..D).all(|i| solver.mesh().nodes()[k][i].abs() < 1e-12))
        .collect();
    let xs: Vec<f64> = line.iter().map(|&k| solver.mesh().nodes()[k][0]).collect();
    let dt = solver.stable_time_step();
    let mut fronts = Vec::new();
    for frac in [0.3, 0.7] {
        let t_target = frac * length / c;
        while solver.time() + dt <= t_target {
            solver.step(dt)?;
        }
        // velocities are mid-step values: at time - dt/2
        let vs: Vec<f64> = line.iter().map(|&k| solver.velocities()[k][0]).collect();
        fronts.push((solver.time() - 0.5 * dt, front_position(&xs, &vs, 0.5 * v0)));
    }
    let measured = (fronts[1].1 - fronts[0].1) / (fronts[1].0 - fronts[0].0);
    Ok((c, measured))
}

fn wave_speed(quick: bool) -> Vec<Row> {
    let case = "fem/wave_speed";
    let n = if quick { 100 } else { 400 };
    let mut rows = Vec::new();
    for (dim, r) in [(3, wave_run::<3>(n)), (2, wave_run::<2>(n))] {
        let q = format!("{dim}D dilatational wave speed (m/s), {n} elements");
        match r {
            Ok((c, measured)) => rows.push(Row::relative(case, &q, c, measured, 0.02).note(
                "laterally constrained bar (1D strain): c = sqrt(E(1-nu)/((1+nu)(1-2nu)rho)); velocity step at x = 0, speed of the half-amplitude front between t = 0.3 L/c and 0.7 L/c",
            )),
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// fem/energy_balance
// ------------------------------------------------------------------------------------------

/// Largest |total(t) - total(0)| over the run, and the largest energy magnitude seen.
struct Balance {
    max_drift: f64,
    max_energy: f64,
    steps: usize,
    hourglass_share: f64,
}

fn track<const D: usize>(
    solver: &mut FeSolver<D>,
    dt: f64,
    steps: usize,
    mut before: impl FnMut(&mut FeSolver<D>),
) -> Result<Balance, FemError> {
    let mut e0 = None;
    let mut b = Balance {
        max_drift: 0.0,
        max_energy: 0.0,
        steps,
        hourglass_share: 0.0,
    };
    for _ in 0..steps {
        before(solver);
        solver.step(dt)?;
        let e = solver.energies();
        let total = e.total();
        let e0 = *e0.get_or_insert(total);
        b.max_drift = b.max_drift.max((total - e0).abs());
        let mag = e
            .internal
            .abs()
            .max(e.kinetic.abs())
            .max(e.external_work.abs())
            .max(e.hourglass.abs());
        b.max_energy = b.max_energy.max(mag);
        b.hourglass_share = b
            .hourglass_share
            .max(e.hourglass / mag.max(f64::MIN_POSITIVE));
    }
    Ok(b)
}

/// Distorted 2D cantilever: initial velocity, a load pulse, free vibration.
fn vibration_balance(quick: bool) -> Result<Balance, FemError> {
    let (nx, ny) = if quick { (20, 4) } else { (80, 8) };
    let mesh = Mesh::<2>::block([0.0, 0.0], [1.0, 0.1], [nx, ny])?;
    let mesh = distort_interior(mesh, [1.0, 0.1], 0.2 * 0.1 / ny as f64)?;
    let mat = LinearElastic::<2>::new(2.0e11, 0.3, 7800.0);
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    model.fix("xmin", &[0, 1])?;
    model.add_nodal_load(
        "xmax",
        SVector::<f64, 2>::new(2.0e3, -1.0e4),
        TimeCurve::Table(vec![(0.0, 0.0), (2e-4, 1.0), (4e-4, 0.0)]),
    )?;
    let mut solver = FeSolver::new(model)?;
    let v0: Vec<_> = solver
        .mesh()
        .nodes()
        .iter()
        .map(|x| SVector::<f64, 2>::new(0.0, 0.5 * x.x))
        .collect();
    solver.set_velocities(&v0)?;
    let dt = solver.stable_time_step();
    let steps = (2.0e-3 / dt) as usize;
    track(&mut solver, dt, steps, |_| {})
}

/// 3D block thrown onto a rigid penalty wall z = 0 through `external_force_mut`.
fn impact_balance(quick: bool) -> Result<Balance, FemError> {
    let n = if quick { 4 } else { 8 };
    let gap = 1e-3;
    let mesh = Mesh::<3>::block([0.0, 0.0, gap], [0.1, 0.1, 0.1 + gap], [n, n, n])?;
    let mat = LinearElastic::<3>::new(5.0e7, 0.3, 100.0);
    let c = mat.dilatational_wave_speed();
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat.clone())?;
    let mut solver = FeSolver::new(model)?;
    let speed = 5.0;
    let v0: Vec<_> = solver
        .mesh()
        .nodes()
        .iter()
        .map(|x| SVector::<f64, 3>::new(0.3 * x.y, 0.0, -speed))
        .collect();
    solver.set_velocities(&v0)?;
    // penalty stiffness ~ element stiffness: E_oed * area / length per node
    let h = 0.1 / n as f64;
    let k_wall = 0.5 * mat.oedometric_modulus() * h;
    let dt = 0.5 * solver.stable_time_step();
    let t_end = gap / speed + 8.0 * 0.1 / c;
    let steps = (t_end / dt) as usize;
    track(&mut solver, dt, steps, |s| {
        let z: Vec<f64> = s.positions().iter().map(|x| x.z).collect();
        for (f, z) in s.external_force_mut().iter_mut().zip(z) {
            if z < 0.0 {
                f.z += -k_wall * z;
            }
        }
    })
}

fn energy_balance(quick: bool) -> Vec<Row> {
    let case = "fem/energy_balance";
    let mut rows = Vec::new();
    for (what, r) in [
        (
            "2D distorted cantilever, initial velocity + load pulse",
            vibration_balance(quick),
        ),
        (
            "3D block impact on a penalty wall (external_force_mut)",
            impact_balance(quick),
        ),
    ] {
        let q = format!("{what}: max |E_int + E_kin + E_hg - W_ext - E0| / max energy");
        match r {
            Ok(b) => {
                let err = b.max_drift / b.max_energy;
                rows.push(Row::with_error(case, &q, 0.0, err, err, ErrorKind::Absolute, 0.01).note(format!(
                    "{} steps, no damping; largest energy {:.3e} J, largest hourglass share {:.2e}; W_ext includes support reactions and coupling forces (trapezoidal rule, consistent with the central difference)",
                    b.steps, b.max_energy, b.hourglass_share
                )));
            }
            Err(e) => rows.push(failed(case, &q, e)),
        }
    }
    rows
}

// ------------------------------------------------------------------------------------------
// fem/confined_compression
// ------------------------------------------------------------------------------------------

/// Confined column of height L: returns (top displacement along z, max |sigma_zz - expected|,
/// steps). `pressure` on the top face, `initial_stress_zz` in every element.
struct ConfinedResult {
    top_displacement: f64,
    stress_error: f64,
    steps: usize,
    e_oed: f64,
    /// Sum of the z reactions of the base nodes, N.
    base_reaction: f64,
    area: f64,
}

fn confined_run(
    n: usize,
    pressure: f64,
    initial_stress_zz: f64,
) -> Result<ConfinedResult, FemError> {
    let (width, length) = (0.05, 0.1);
    let mesh = Mesh::<3>::block([0.0; 3], [width, width, length], [n, n, 2 * n])?;
    let mesh = distort_interior(mesh, [width, width, length], 0.2 * width / n as f64)?;
    let mut sigma0 = SMatrix::<f64, 3, 3>::zeros();
    // lateral initial stress consistent with confinement: sigma_xx = sigma_yy = nu/(1-nu) sigma_zz
    let mat0 = LinearElastic::<3>::new(5.0e7, 0.3, 100.0);
    let lateral = mat0.poisson_ratio / (1.0 - mat0.poisson_ratio);
    sigma0[(2, 2)] = initial_stress_zz;
    sigma0[(0, 0)] = lateral * initial_stress_zz;
    sigma0[(1, 1)] = lateral * initial_stress_zz;
    let mat = mat0.with_initial_stress(sigma0);
    let e_oed = mat.oedometric_modulus();
    let c = mat.dilatational_wave_speed();
    let top_faces = mesh.outer_faces_on_node_set("zmax")?;
    let top = mesh.node_set("zmax")?.to_vec();
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    model.fix("xmin", &[0])?;
    model.fix("xmax", &[0])?;
    model.fix("ymin", &[1])?;
    model.fix("ymax", &[1])?;
    model.fix("zmin", &[2])?;
    if pressure != 0.0 {
        model.add_pressure(&top_faces, pressure, TimeCurve::Constant)?;
    }
    // lowest mode of a fixed-free column: omega = pi c / (2 L)
    model.controls.mass_damping = 2.0 * std::f64::consts::PI * c / (2.0 * length);
    let mut solver = FeSolver::new(model)?;
    let dt = solver.stable_time_step();
    let expected_szz = -pressure;
    let mut prev = f64::INFINITY;
    let top_w = |s: &FeSolver<3>| {
        top.iter().map(|&k| s.displacements()[k].z).sum::<f64>() / top.len() as f64
    };
    let steps = relax(&mut solver, dt, 500, 400_000, |s| {
        let w = top_w(s);
        let done = (w - prev).abs() < 1e-10 * w.abs();
        prev = w;
        done
    })?;
    let stress_err = solver
        .element_stress()
        .iter()
        .map(|s| (s[(2, 2)] - expected_szz).abs())
        .fold(0.0, f64::max);
    let bottom = solver.mesh().node_set("zmin")?;
    let reaction: f64 = bottom.iter().map(|&k| solver.reaction_forces()[k].z).sum();
    Ok(ConfinedResult {
        top_displacement: top_w(&solver),
        stress_error: stress_err,
        steps,
        e_oed,
        base_reaction: reaction,
        area: width * width,
    })
}

fn confined_compression(quick: bool) -> Vec<Row> {
    let case = "fem/confined_compression";
    let n = if quick { 2 } else { 4 };
    let length = 0.1;
    let p = 1.0e5;
    let mut rows = Vec::new();
    let q = "top displacement under pressure p = 0.1 MPa (m)";
    match confined_run(n, p, 0.0) {
        Ok(r) => {
            let reference = -p * length / r.e_oed;
            rows.push(Row::relative(case, q, reference, r.top_displacement, 0.01).note(format!(
                "foam-like E = 50 MPa, nu = 0.3; reference -p L / E_oed, E_oed = E(1-nu)/((1+nu)(1-2nu)) = {:.4e} Pa; distorted interior nodes; {} dynamic-relaxation steps",
                r.e_oed, r.steps
            )));
            let qs = "max |sigma_zz + p| / p over elements";
            let es = r.stress_error / p;
            rows.push(Row::with_error(
                case,
                qs,
                0.0,
                es,
                es,
                ErrorKind::Absolute,
                1e-6,
            ));
            let qr = "base reaction (N) vs p A";
            rows.push(
                Row::relative(case, qr, p * r.area, r.base_reaction, 1e-6)
                    .note("sum of the z support reactions of the fixed base nodes (FeSolver::reaction_forces)"),
            );
        }
        Err(e) => rows.push(failed(case, q, e)),
    }
    let q = "top displacement when an initial stress sigma_zz = -0.1 MPa is released (m)";
    match confined_run(n, 0.0, -p) {
        Ok(r) => {
            let reference = p * length / r.e_oed;
            rows.push(Row::relative(case, q, reference, r.top_displacement, 0.01).note(format!(
                "initial stress (confined state sigma_xx = sigma_yy = nu/(1-nu) sigma_zz) with a free top: expands by sigma_0 L / E_oed; final max |sigma_zz| / sigma_0 = {:.2e}; {} steps",
                r.stress_error / p,
                r.steps
            )));
        }
        Err(e) => rows.push(failed(case, q, e)),
    }
    rows
}

// ------------------------------------------------------------------------------------------
// fem/variable_step
// ------------------------------------------------------------------------------------------

/// One hexahedron in 1D strain whose top nodes are the only free degrees of freedom
/// (`omega = sqrt(2) c / L`), released from `u0` at rest and run one period with steps
/// alternating `base` and `base / 2` (`base = T / (1.5 pairs)`). Returns (largest
/// displacement error / u0, largest energy balance error / initial energy).
fn oscillator_run(pairs: usize) -> Result<(f64, f64), FemError> {
    let l = 0.1;
    let u0 = 1e-6;
    let mesh = Mesh::<3>::block([0.0; 3], [l; 3], [1, 1, 1])?;
    let mat = LinearElastic::<3>::new(2.0e11, 0.3, 7800.0);
    let omega = 2.0_f64.sqrt() * mat.dilatational_wave_speed() / l;
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    for (set, comp) in [
        ("xmin", 0),
        ("xmax", 0),
        ("ymin", 1),
        ("ymax", 1),
        ("zmin", 2),
    ] {
        model.fix(set, &[comp])?;
    }
    let mut s = FeSolver::new(model)?;
    let top = s.mesh().node_set("zmax")?.to_vec();
    let mut init = vec![SVector::<f64, 3>::zeros(); s.mesh().n_nodes()];
    for &n in &top {
        init[n].z = u0;
    }
    s.set_displacements(&init)?;
    let period = 2.0 * std::f64::consts::PI / omega;
    let base = period / (1.5 * pairs as f64);
    let (mut err, mut drift) = (0.0_f64, 0.0_f64);
    let mut e0 = None;
    for k in 0..2 * pairs {
        s.step(if k % 2 == 0 { base } else { 0.5 * base })?;
        let e = s.energies();
        let e0 = *e0.get_or_insert(e.internal + e.hourglass);
        drift = drift.max((e.total() - e0).abs() / e0);
        let z = s.displacements()[top[0]].z;
        err = err.max((z - u0 * (omega * s.time()).cos()).abs() / u0);
    }
    Ok((err, drift))
}

fn variable_step(quick: bool) -> Vec<Row> {
    let case = "fem/variable_step";
    let levels: &[usize] = if quick { &[20, 40] } else { &[20, 40, 80, 160] };
    let mut results = Vec::new();
    for &p in levels {
        match oscillator_run(p) {
            Ok(r) => results.push(r),
            Err(e) => return vec![failed(case, "oscillator", e)],
        }
    }
    let n = results.len();
    let (coarse, fine) = (results[n - 2], results[n - 1]);
    let steps = 3 * levels[n - 1];
    let order = (coarse.0 / fine.0).log2();
    let energy_order = (coarse.1 / fine.1).log2();
    vec![
        Row::with_error(
            case,
            "convergence order of the largest displacement error over a period",
            2.0,
            order,
            (order - 2.0).abs(),
            ErrorKind::Absolute,
            0.1,
        )
        .note(format!(
            "steps alternately dt and dt/2, {} -> {steps} steps per period: error {:.3e} -> {:.3e} of u0 (a kick with the new dt alone is first order: 1.1)",
            3 * levels[n - 2],
            coarse.0,
            fine.0
        )),
        Row::with_error(
            case,
            "convergence order of the energy balance error",
            2.0,
            energy_order,
            (energy_order - 2.0).abs(),
            ErrorKind::Absolute,
            0.2,
        )
        .note(format!(
            "max |E_total - E0| / E0 over a period: {:.3e} -> {:.3e}",
            coarse.1, fine.1
        )),
    ]
}

// ------------------------------------------------------------------------------------------
// fem/support_release
// ------------------------------------------------------------------------------------------

struct Release {
    /// Centre-of-mass velocity after lift-off, m/s.
    velocity: f64,
    expected: f64,
    /// Time from the release to lift-off, s, and `L / c`.
    separation: f64,
    transit: f64,
    /// Largest |E_total - E0| / strain energy.
    drift: f64,
    /// Largest |base reaction - load| / load while pressed, and the largest |u_base|.
    reaction_error: f64,
    base_motion: f64,
}

/// A column of `n` square elements (1D strain: rollers on both sides) on a unilateral support,
/// in the static state under a top pressure `p`, released at `t_r = 2 L / c` (the load drops to
/// zero) and followed for `2 L / c` more.
fn release_run(n: usize) -> Result<Release, FemError> {
    let (length, width) = (0.1, 0.1 / n as f64);
    let mesh = Mesh::<2>::block([0.0; 2], [width, length], [1, n])?;
    let top = mesh.outer_faces_on_node_set("ymax")?;
    let mat = LinearElastic::<2>::new(1.0e7, 0.3, 100.0);
    let (e_oed, rho, c) = (
        mat.oedometric_modulus(),
        mat.density,
        mat.dilatational_wave_speed(),
    );
    let p = 1.0e4;
    let t_release = 2.0 * length / c;
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat)?;
    model.fix("xmin", &[0])?;
    model.fix("xmax", &[0])?;
    model.support("ymin", 1, 1.0)?;
    model.add_pressure(
        &top,
        p,
        TimeCurve::Table(vec![(0.0, 1.0), (t_release, 1.0), (t_release, 0.0)]),
    )?;
    let mut s = FeSolver::new(model)?;
    let base = s.mesh().node_set("ymin")?.to_vec();
    let u: Vec<_> = s
        .mesh()
        .nodes()
        .iter()
        .map(|x| SVector::<f64, 2>::new(0.0, -p / e_oed * x.y))
        .collect();
    s.set_displacements(&u)?;
    let strain_energy = p * p / (2.0 * e_oed) * width * length;
    let dt = s.stable_time_step();
    let mut out = Release {
        velocity: 0.0,
        expected: p / (rho * c),
        separation: f64::NAN,
        transit: length / c,
        drift: 0.0,
        reaction_error: 0.0,
        base_motion: 0.0,
    };
    let mut e0 = None;
    while s.time() < t_release + 2.0 * length / c {
        let pressed = s.time() + dt <= t_release;
        s.step(dt)?;
        let e = s.energies();
        let e0 = *e0.get_or_insert(e.total());
        out.drift = out.drift.max((e.total() - e0).abs() / strain_energy);
        for &b in &base {
            // a base node below the support is an error of the constraint
            out.base_motion = out.base_motion.max((-s.displacements()[b].y).max(0.0));
        }
        if pressed {
            let reaction: f64 = base.iter().map(|&b| s.reaction_forces()[b].y).sum();
            out.reaction_error = out
                .reaction_error
                .max((reaction - p * width).abs() / (p * width));
            for &b in &base {
                out.base_motion = out.base_motion.max(s.displacements()[b].y.abs());
            }
        } else if out.separation.is_nan() && base.iter().all(|&b| s.displacements()[b].y > 0.0) {
            out.separation = s.time() - t_release;
        }
    }
    let momentum: f64 = s
        .velocities()
        .iter()
        .zip(s.masses())
        .map(|(v, m)| v.y * m)
        .sum();
    out.velocity = momentum / s.masses().iter().sum::<f64>();
    Ok(out)
}

fn support_release(quick: bool) -> Vec<Row> {
    let case = "fem/support_release";
    let n = if quick { 80 } else { 320 };
    let r = match release_run(n) {
        Ok(r) => r,
        Err(e) => return vec![failed(case, "pressed column", e)],
    };
    let err_v = (r.velocity - r.expected).abs() / r.expected;
    let note = format!(
        "{n} elements; on the lumped-mass chain the released step front spreads as (h^2 c t)^(1/3), so the error falls as h^(2/3) (measured 1.59-1.63 per halving, 20 -> 160 elements); lift-off after {:.4e} s vs L/c = {:.4e} s",
        r.separation, r.transit
    );
    vec![
        Row::with_error(
            case,
            "lift-off velocity (momentum / mass), m/s",
            r.expected,
            r.velocity,
            err_v,
            ErrorKind::Relative,
            if quick { 0.015 } else { 0.006 },
        )
        .note(note),
        Row::with_error(
            case,
            "pressed: max |sum of support reactions - load| / load",
            0.0,
            r.reaction_error,
            r.reaction_error,
            ErrorKind::Absolute,
            1e-9,
        )
        .note(format!(
            "largest base displacement into or off the support while pressed: {:.1e} m",
            r.base_motion
        )),
        Row::with_error(
            case,
            "max |E_total - E0| / strain energy (support reaction in the work)",
            0.0,
            r.drift,
            r.drift,
            ErrorKind::Absolute,
            1e-9,
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The full-resolution study (`resinflow validate fem`): `cargo test -p verify --release -- --ignored fem_cases_full --nocapture`.
    #[test]
    #[ignore]
    fn fem_cases_full() {
        for case in cases() {
            let start = std::time::Instant::now();
            let rows = (case.run)(false);
            for row in &rows {
                eprintln!(
                    "{} | {} | ref {:.6e} | result {:.6e} | err {:.3e} <= {:.1e} | {}",
                    row.case,
                    row.quantity,
                    row.reference,
                    row.result,
                    row.error,
                    row.tolerance,
                    row.note
                );
            }
            eprintln!("{}: {:.2} s", case.name, start.elapsed().as_secs_f64());
            assert!(rows.iter().all(|r| r.passed()));
        }
    }
}
