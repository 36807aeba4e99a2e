//! Verification cases of porous resin filling with SPH (paper sections 3.3, 4.1-4.3, 5.1-5.2):
//! implicit Darcy drag, 1D and radial filling at constant flow rate against Darcy's law, an
//! anisotropic radial fill, a porous column at rest and the open -> porous transition; the
//! filling decks' entries through the deck path (`case::scene`): a gate on a preform strip and an
//! open resin channel in front of one.
//!
//! The cases are scaled (permeability, viscosity, length) so that a fill is cheap while the
//! flow stays drag-dominated (velocity relaxation time `tau = rho K / (phi mu)` well below the
//! fill time) and nearly incompressible (`p_in / (rho c0^2)` of a percent or two).

use crate::{failed_row, run_until, Case, ErrorKind, Row};
use nalgebra::{Matrix2, SVector, Vector2};
use sph::{
    ArtificialViscosity, InflowRate, Inlet, InletGeometry, KernelKind, Murnaghan, ParticleKind,
    Particles, PorousMap, PorousProperties, Simulation, SphConfig, Uniform, Viscosity,
};
use std::f64::consts::PI;
use std::sync::Arc;

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "porous/implicit_drag",
            description: "uniform anisotropic porous box under a body force: Darcy velocity v = rho K g / (phi mu) with dt >> explicit drag limit",
            run: implicit_drag,
        },
        Case {
            name: "porous/rect_flow_rate",
            description: "1D filling at constant flow rate: x_f = Q t / (phi A), p_in = mu Q x_f / (K A)",
            run: rect_flow_rate,
        },
        Case {
            name: "porous/radial_flow_rate",
            description: "2D radial filling at constant flow rate from a central source: r_f^2 = r0^2 + Q t/(pi b phi), p = mu Q ln(r_f/r)/(2 pi K b)",
            run: radial_flow_rate,
        },
        Case {
            name: "porous/anisotropic_radial",
            description: "radial filling of a rotated anisotropic medium (K1/K2 = 4 at 30 deg): front ellipse axis ratio sqrt(K1/K2), axes along the eigenvectors",
            run: anisotropic_radial,
        },
        Case {
            name: "porous/transition",
            description: "particles crossing an open -> porous border: with the linear transition of paper 4.2 no blow-up; the step gives a much larger peak acceleration",
            run: transition,
        },
        Case {
            name: "porous/compressibility",
            description: "1D filling with the injection pressure of paper 5.1 (dp / (rho v^2) = 7800) at sound speeds c0 = 10 ... 640 x the front speed: inlet-pressure error and cost vs c0 (paper 5.1: lower compressibility brings SPH closer to Darcy at a higher cost)",
            run: compressibility,
        },
        Case {
            name: "porous/column_at_rest",
            description: "porous column under gravity in a wall tank stays at rest, p = rho g (H - z)",
            run: column_at_rest,
        },
        Case {
            name: "porous/gate_strip",
            description: "filling-deck gate (build_sph_filling) on the end of a phi = 0.5 strip at constant flow rate: x_f = Q t/(phi A), p_in = mu Q x_f/(K A)",
            run: gate_strip,
        },
        Case {
            name: "porous/open_channel",
            description: "open resin channel (phi = 1) between a deck gate and a phi = 0.5 strip at constant flow rate: front L0 + (Q t - L0 A)/(phi A), p_in = Darcy over the filled preform + the channel's Poiseuille drop",
            run: open_channel,
        },
    ]
}

const RHO: f64 = 1000.0;
const G: f64 = 9.81;

/// Microscopic velocity of the resin relative to the apparent-density particles: mean of the
/// fluid particles' velocities.
fn mean_fluid_velocity(sim: &Simulation<2>) -> Vector2<f64> {
    let p = &sim.particles;
    let (mut s, mut n) = (Vector2::zeros(), 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            s += p.velocity[i];
            n += 1.0;
        }
    }
    s / n
}

/// A uniform porous box, periodic in x and y, driven by a body force: the implicit drag must
/// give the Darcy velocity `v = rho K g / (phi mu)` (microscopic; Darcy flux `phi v`) with a
/// time step far above the explicit drag limit `eta / (phi^2 mu |K^-1|) = rho K_min/(phi mu)`.
fn implicit_drag(_quick: bool) -> Vec<Row> {
    let name = "porous/implicit_drag";
    let (n, dp) = (10usize, 1.0e-3);
    let h = 1.3 * dp;
    let (phi, mu) = (0.4, 1.0);
    let props = PorousProperties::<2>::principal(phi, [4.0e-9, 1.0e-9], &[30f64.to_radians()])
        .expect("valid tensor");
    let k = props.inverse_permeability.try_inverse().expect("SPD");
    let g = Vector2::new(G, 0.0);
    let v_ref = k * g * (RHO / (phi * mu));
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 0.02, 7.0).expect("EOS");
    let mut p = Particles::<2>::new();
    for j in 0..n {
        for i in 0..n {
            let x = Vector2::new((i as f64 + 0.5) * dp, (j as f64 + 0.5) * dp);
            p.push(
                ParticleKind::Fluid,
                x,
                Vector2::zeros(),
                RHO,
                RHO * dp * dp,
                h,
            );
        }
    }
    let medium = Uniform(props);
    p.apply_porosity(&medium);
    let mut c = SphConfig::new(eos);
    c.gravity = g;
    c.periodic = [Some((0.0, n as f64 * dp)), Some((0.0, n as f64 * dp))];
    c.porous = Some(Arc::new(medium));
    c.drag_viscosity = Some(mu);
    let mut sim = match Simulation::new(p, c) {
        Ok(s) => s,
        Err(e) => return failed_row(name, "setup", e.to_string()),
    };
    let mut dt_min = f64::INFINITY;
    for _ in 0..40 {
        match sim.step() {
            Ok(info) => dt_min = dt_min.min(info.dt),
            Err(e) => return failed_row(name, "run", e.to_string()),
        }
    }
    let v = mean_fluid_velocity(&sim);
    let err = (v - v_ref).norm() / v_ref.norm();
    let kinv_max = {
        let e = props.inverse_permeability.symmetric_eigenvalues();
        e.max()
    };
    let dt_explicit = RHO * phi / (phi * phi * mu * kinv_max);
    let angle = |u: Vector2<f64>| u[1].atan2(u[0]).to_degrees();
    vec![Row::with_error(
        name,
        "|v - rho K g/(phi mu)| / |v| after 40 steps (K1/K2 = 4 at 30 deg, g along x)",
        v_ref.norm(),
        v.norm(),
        err,
        ErrorKind::Relative,
        0.01,
    )
    .note(format!(
        "v = ({:.4e}, {:.4e}) m/s vs ({:.4e}, {:.4e}) (direction {:.2} vs {:.2} deg); dt = {dt_min:.3e} s, explicit drag limit eta/(phi^2 mu |K^-1|) = {dt_explicit:.3e} s: dt / limit = {:.0}",
        v[0],
        v[1],
        v_ref[0],
        v_ref[1],
        angle(v),
        angle(v_ref),
        dt_min / dt_explicit
    ))]
}

/// Result of one 1D filling run.
struct RectRun {
    front_error: f64,
    pressure_error: f64,
    front: f64,
    front_ref: f64,
    pressure: f64,
    pressure_ref: f64,
    dt: f64,
    dt_explicit: f64,
    particles: usize,
    /// Largest relative error of the fill map's front (wetted nodes / nodes per section x
    /// spacing) against `Q t / (phi A)` over the second half of the fill.
    map_front_error: f64,
    /// The fill map's front at 0.9 of the fill (m).
    map_front: f64,
    /// `Q t / (phi A)` at 0.9 of the fill (m).
    map_front_ref: f64,
}

/// 1D rectilinear filling at constant flow rate: a gate inlet at x = 0 injects resin into a
/// porous strip periodic in y (width 16 dp: twice the support); all of the strip and the inlet box are porous.
/// Front `x_f = Q t / (phi A)`; pressure at the sampled particles `p = mu Q (x_f - x) / (K A)`.
fn rect_run(n_along: usize) -> Result<RectRun, String> {
    rect_run_with::<2>(n_along, 16, 3.0e-6, 80.0)
}

/// [`rect_run_with`] in 3D: a square gate (two half-axes) on a bar periodic in y and z, `n_across`
/// particles each way.
fn rect_run_3d(n_along: usize, n_across: usize) -> Result<RectRun, String> {
    rect_run_with::<3>(n_along, n_across, 3.0e-6, 80.0)
}

/// [`rect_run`] in D dimensions with `n_across` particles across each periodic direction,
/// permeability `k` (m^2) and sound speed `c0 = sound_speed_factor * v`, `v` the microscopic
/// front speed. The gate is the whole x = 0 face (area A = width^(D-1)).
fn rect_run_with<const D: usize>(
    n_along: usize,
    n_across: usize,
    k: f64,
    sound_speed_factor: f64,
) -> Result<RectRun, String> {
    let length = 0.06;
    let dp = length / n_along as f64;
    let h = 2.0 * dp;
    let ny = n_across;
    let width = ny as f64 * dp;
    let area = width.powi(D as i32 - 1);
    let (phi, mu) = (0.5, 0.1);
    let v = 0.01; // microscopic front speed (m/s)
    let q = phi * v * area; // resin flow rate (m^3/s; 2D: m^2/s per unit depth)
    let c0 = sound_speed_factor * v;
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, c0, 7.0).map_err(|e| e.to_string())?;
    let props = PorousProperties::isotropic(phi, k).map_err(|e| e.to_string())?;
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    c.xsph_epsilon = 0.0;
    c.periodic = std::array::from_fn(|d| (d > 0).then_some((0.0, width)));
    c.porous = Some(Arc::new(Uniform(props)));
    c.drag_viscosity = Some(mu);
    let depth = (2.0 * h / dp).ceil() * dp;
    let mut exit_centre = SVector::<f64, D>::repeat(0.5 * width);
    exit_centre[0] = 0.0;
    c.inlets.push(Inlet {
        geometry: InletGeometry::Gate {
            exit_centre,
            direction: SVector::<f64, D>::from_fn(|i, _| if i == 0 { 1.0 } else { 0.0 }),
            face_half_axes: (1..D)
                .map(|d| SVector::<f64, D>::from_fn(|i, _| if i == d { 0.5 * width } else { 0.0 }))
                .collect(),
            depth,
        },
        rate: InflowRate::FlowRate(q),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: h,
    });
    let mut sim = Simulation::new(Particles::new(), c).map_err(|e| e.to_string())?;
    let t_fill = phi * length * area / q;
    let front_layer = ny.pow(D as u32 - 1);
    // fill map over the strip: nodes at the centres of cells of dp / 4 (2D; dp / 2 in 3D)
    let map_spacing = if D == 2 { 0.25 * dp } else { 0.5 * dp };
    let map_dims: [usize; D] = std::array::from_fn(|k| {
        if k == 0 {
            (length / map_spacing).round() as usize
        } else {
            (width / map_spacing).round() as usize
        }
    });
    let map_nodes: usize = map_dims.iter().product();
    let per_section = map_nodes / map_dims[0];
    let mut tracker = sph::FillTracker::<D>::new(
        SVector::<f64, D>::repeat(0.5 * map_spacing),
        map_spacing,
        map_dims,
        vec![true; map_nodes],
        vec![0; map_nodes],
        dp,
    )
    .map_err(|e| e.to_string())?;
    let mut worst_map: f64 = 0.0;
    let (mut map_front, mut map_front_ref) = (0.0, 0.0);
    let mut worst_front: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    let mut last = (0.0, 0.0, 0.0, 0.0);
    let mut dt = f64::INFINITY;
    let samples = 10;
    for s in 1..=samples {
        let t = t_fill * s as f64 / samples as f64;
        run_until(&mut sim, t, |sim, d| {
            dt = dt.min(d);
            tracker.update(sim.time(), &sim.particles);
        })?;
        if 2 * s < samples {
            continue;
        }
        let wet = tracker.fill_times().iter().filter(|t| !t.is_nan()).count();
        let map_now = wet as f64 / per_section as f64 * map_spacing;
        if s < samples {
            // (at the end of the fill the map covers the whole strip)
            map_front = map_now;
            map_front_ref = q * sim.time() / (phi * area);
        }
        let p = &sim.particles;
        let mut xs: Vec<f64> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| p.position[i][0])
            .collect();
        xs.sort_by(|a, b| b.total_cmp(a));
        let front = xs[..front_layer].iter().sum::<f64>() / front_layer as f64 + 0.5 * dp;
        let front_ref = q * sim.time() / (phi * area);
        // sampled particles of inlet_pressures(): fluid within 2h past the exit face
        let (mut sx, mut sn) = (0.0, 0.0);
        for i in 0..p.len() {
            let x = p.position[i][0];
            if p.kind[i] == ParticleKind::Fluid && (0.0..=2.0 * h).contains(&x) {
                sx += x;
                sn += 1.0;
            }
        }
        let x_s = sx / sn;
        let p_ref = mu * q * (front_ref - x_s) / (k * area);
        let p_in = sim.inlet_pressures()[0];
        worst_front = worst_front.max((front - front_ref).abs() / front_ref);
        worst_map = worst_map.max((map_now - front_ref).abs() / front_ref);
        worst_p = worst_p.max((p_in - p_ref).abs() / p_ref);
        last = (front, front_ref, p_in, p_ref);
    }
    Ok(RectRun {
        front_error: worst_front,
        pressure_error: worst_p,
        front: last.0,
        front_ref: last.1,
        pressure: last.2,
        pressure_ref: last.3,
        dt,
        dt_explicit: RHO * k / (phi * mu),
        particles: sim.particles.len(),
        map_front_error: worst_map,
        map_front,
        map_front_ref,
    })
}

fn rect_flow_rate(quick: bool) -> Vec<Row> {
    let name = "porous/rect_flow_rate";
    let resolutions: &[usize] = if quick { &[40] } else { &[30, 60, 120] };
    let mut runs = Vec::new();
    for &n in resolutions {
        match rect_run(n) {
            Ok(r) => runs.push((n, r)),
            Err(e) => return failed_row(name, "run", e),
        }
    }
    let mut order_note = String::new();
    if runs.len() >= 2 {
        let orders: Vec<String> = runs
            .windows(2)
            .map(|w| {
                let o = (w[0].1.pressure_error / w[1].1.pressure_error).ln()
                    / (w[1].0 as f64 / w[0].0 as f64).ln();
                let of = (w[0].1.front_error / w[1].1.front_error).ln()
                    / (w[1].0 as f64 / w[0].0 as f64).ln();
                format!("{}->{}: pressure {o:.2}, front {of:.2}", w[0].0, w[1].0)
            })
            .collect();
        let errs: Vec<String> = runs
            .iter()
            .map(|(n, r)| {
                format!(
                    "{n}: front {:.2} %, p {:.2} %",
                    100.0 * r.front_error,
                    100.0 * r.pressure_error
                )
            })
            .collect();
        order_note = format!(
            "; errors by resolution {}; observed orders {}",
            errs.join(", "),
            orders.join(", ")
        );
    }
    let (n, r) = runs.last().expect("one run");
    let mut rows = vec![
        Row::with_error(
            name,
            &format!("max front error over the second half of the fill ({n} dp long)"),
            r.front_ref,
            r.front,
            r.front_error,
            ErrorKind::Relative,
            0.05,
        )
        .note(format!(
            "front at the end {:.5} m vs Q t/(phi A) = {:.5} m; {} particles{order_note}",
            r.front, r.front_ref, r.particles
        )),
        Row::with_error(
            name,
            "max inlet-pressure error over the second half of the fill (Pa)",
            r.pressure_ref,
            r.pressure,
            r.pressure_error,
            ErrorKind::Relative,
            0.05,
        )
        .note(format!(
            "inlet_pressures() at the end {:.3} Pa vs mu Q (x_f - x_s)/(K A) = {:.3} Pa at the sampled particles' mean x_s; dt = {:.3e} s with the implicit drag (the drag does not enter dt; explicit drag limit rho K/(phi mu) = {:.3e} s)",
            r.pressure, r.pressure_ref, r.dt, r.dt_explicit
        )),
    ];
    rows.push(
        Row::with_error(
            name,
            "max fill-map front error over the second half of the fill (saturation >= 1/2)",
            r.map_front_ref,
            r.map_front,
            r.map_front_error,
            ErrorKind::Relative,
            0.02,
        )
        .note(format!(
            "wetted nodes of the fill map (spacing dp/4) per section x spacing: {:.5} m at 0.9 of the fill vs Q t/(phi A) = {:.5} m (particle front: max error {:.2} %)",
            r.map_front,
            r.map_front_ref,
            100.0 * r.front_error
        )),
    );
    // The same filling in 3D through a square gate (the generic code path with two face
    // half-axes, periodic in y and z).
    let (n3, across3) = if quick { (20, 8) } else { (40, 8) };
    match rect_run_3d(n3, across3) {
        Ok(r) => {
            rows.push(
                Row::with_error(
                    name,
                    &format!("3D: max front error over the second half of the fill ({n3} dp long, {across3} x {across3} across)"),
                    r.front_ref,
                    r.front,
                    r.front_error,
                    ErrorKind::Relative,
                    0.05,
                )
                .note(format!(
                    "square gate on a bar periodic in y and z; front at the end {:.5} m vs Q t/(phi A) = {:.5} m; {} particles",
                    r.front, r.front_ref, r.particles
                )),
            );
            rows.push(
                Row::with_error(
                    name,
                    "3D: max inlet-pressure error over the second half of the fill (Pa)",
                    r.pressure_ref,
                    r.pressure,
                    r.pressure_error,
                    ErrorKind::Relative,
                    0.05,
                )
                .note(format!(
                    "inlet_pressures() at the end {:.3} Pa vs mu Q (x_f - x_s)/(K A) = {:.3} Pa; fill-map front at 0.9 of the fill {:.5} m, max error {:.2} %",
                    r.pressure, r.pressure_ref, r.map_front, 100.0 * r.map_front_error
                )),
            );
        }
        Err(e) => rows.extend(failed_row(name, "3D run", e)),
    }
    rows
}

/// The compressibility study of paper 5.1 (issue item: the final inlet pressure at sound speeds
/// of 10, 20 and 40 x the maximum velocity, with the run time of each) on the 1D filling, whose
/// Darcy answer is exact: the permeability is chosen so that the injection pressure is as large
/// against the dynamic pressure as in case 5.1 (dp_max / (rho v^2) = 7.8e4 Pa / (1000 kg/m^3
/// (0.1 m/s)^2) = 7800), so that the paper's rule c0 = 10 v gives the same Darcy "Mach number"
/// dp_max / (rho c0^2) = 78 as 5.1 does. The row asserts the stiffest resin; the note prints the
/// whole table (pressure error or the instability, wall time, steps).
fn compressibility(quick: bool) -> Vec<Row> {
    let name = "porous/compressibility";
    let (length, v, phi, mu) = (0.06, 0.01, 0.5, 0.1);
    // dp_max = mu (phi v) L / K = 7800 rho v^2
    let k = mu * phi * v * length / (7800.0 * RHO * v * v);
    let factors: &[f64] = if quick {
        &[640.0]
    } else {
        &[10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0]
    };
    let n_along = 30;
    let mut table = Vec::new();
    let mut last = None;
    for &f in factors {
        let t0 = std::time::Instant::now();
        let r = rect_run_with::<2>(n_along, 16, k, f);
        let wall = t0.elapsed().as_secs_f64();
        let mach = 7800.0 / (f * f);
        match r {
            Ok(r) => {
                table.push(format!(
                    "c0 = {f} v (dp/(rho c0^2) = {mach:.3}): p_in error {:.2} %, front {:.2} %, dt {:.2e} s, wall {wall:.1} s",
                    100.0 * r.pressure_error,
                    100.0 * r.front_error,
                    r.dt
                ));
                last = Some((f, r));
            }
            Err(e) => {
                let short: String = e.chars().take(80).collect();
                table.push(format!(
                    "c0 = {f} v (dp/(rho c0^2) = {mach:.3}): failed after {wall:.1} s ({short}...)"
                ));
                last = None;
            }
        }
    }
    let Some((f, r)) = last else {
        return failed_row(
            name,
            "run",
            format!("stiffest run failed: {}", table.join("; ")),
        );
    };
    vec![Row::with_error(
        name,
        &format!("max inlet-pressure error over the second half of the fill at c0 = {f} v (Pa)"),
        r.pressure_ref,
        r.pressure,
        r.pressure_error,
        ErrorKind::Relative,
        0.05,
    )
    .note(format!(
        "K = {k:.3e} m^2, {n_along} dp long; {}",
        table.join("; ")
    ))]
}

/// Adds wall particles on the lattice of spacing `dp` filling `[x0, x1] x [y0, y1]`.
#[allow(clippy::too_many_arguments)]
fn wall_block(p: &mut Particles<2>, x0: f64, x1: f64, y0: f64, y1: f64, dp: f64, h: f64) {
    crate::wall_block_2d(p, x0, x1, y0, y1, dp, RHO, h, Vector2::zeros());
}

/// A porous column (phi = 0.5, K = 1e-9 m^2, mu = 1 Pa s: tau = 1e-6 s, far below dt) in a
/// wall tank under gravity, started hydrostatic: it must stay at rest with `p = rho g (H - z)`.
/// A resin column at rest, `height` x `width` (m), `n` particles deep, in `medium` (built by
/// [`Particles::apply_porosity`] from the hydrostatic density), walls at the sides and bottom,
/// free surface on top, run to `t_end` (s). Returns the L2 pressure error against
/// `rho g (H - y)` over `rho g H`, the largest fluid speed (m/s) and the smallest dt (s).
fn column_run(
    n: usize,
    t_end: f64,
    medium: Arc<dyn sph::PorousMedium<2>>,
    mu: f64,
) -> Result<(f64, f64, f64), String> {
    let (height, width) = (0.1, 0.05);
    let dp = height / n as f64;
    let h = 2.0 * dp;
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, (2.0 * G * height).sqrt(), 10.0, 7.0)
        .map_err(|e| e.to_string())?;
    let mut p = Particles::<2>::new();
    let nx = (width / dp).round() as usize;
    for j in 0..n {
        for i in 0..nx {
            let y = (j as f64 + 0.5) * dp;
            let rho = eos.density(RHO * G * (height - y));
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
    let t = (2.0 * h / dp).ceil() * dp;
    wall_block(&mut p, -t, width + t, -t, 0.0, dp, h);
    wall_block(&mut p, -t, 0.0, 0.0, height + 4.0 * dp, dp, h);
    wall_block(&mut p, width, width + t, 0.0, height + 4.0 * dp, dp, h);
    p.apply_porosity(medium.as_ref());
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.gravity = Vector2::new(0.0, -G);
    c.porous = Some(medium);
    c.drag_viscosity = Some(mu);
    let mut sim = Simulation::new(p, c).map_err(|e| e.to_string())?;
    let mut dt = f64::INFINITY;
    let mut max_speed: f64 = 0.0;
    run_until(&mut sim, t_end, |s, d| {
        dt = dt.min(d);
        max_speed = max_speed.max(s.diagnostics().max_speed);
    })?;
    let p = &sim.particles;
    let (mut se, mut cnt) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let y = p.position[i][1];
            se += (p.pressure[i] - RHO * G * (height - y)).powi(2);
            cnt += 1.0;
        }
    }
    Ok(((se / cnt).sqrt() / (RHO * G * height), max_speed, dt))
}

fn column_at_rest(quick: bool) -> Vec<Row> {
    let name = "porous/column_at_rest";
    let height = 0.1;
    let n = if quick { 20 } else { 40 };
    let (phi, k, mu) = (0.5, 1.0e-9, 1.0);
    let t_end = if quick { 0.1 } else { 0.3 };
    let scale = RHO * G * height;
    let v_scale = (G * height).sqrt();
    let porous = match PorousProperties::isotropic(phi, k) {
        Ok(p) => p,
        Err(e) => return failed_row(name, "setup", e.to_string()),
    };
    let (e, max_speed, dt) = match column_run(n, t_end, Arc::new(Uniform(porous)), mu) {
        Ok(r) => r,
        Err(e) => return failed_row(name, "run", e),
    };
    let tau = RHO * k / (phi * mu);
    let rows = vec![
        Row::with_error(
            name,
            &format!("L2 pressure error / (rho g H) at t = {t_end} s ({n} particles deep)"),
            scale,
            scale * (1.0 + e),
            e,
            ErrorKind::Relative,
            0.02,
        ),
        Row::with_error(
            name,
            "max fluid speed during the run / sqrt(g H)",
            0.0,
            max_speed / v_scale,
            max_speed / v_scale,
            ErrorKind::Absolute,
            1e-3,
        )
        .note(format!(
            "max speed {max_speed:.3e} m/s, sqrt(g H) = {v_scale:.3} m/s; dt = {dt:.3e} s vs explicit drag limit rho K/(phi mu) = {tau:.1e} s (ratio {:.0})",
            dt / tau
        )),
    ];
    rows
}

/// Result of a radial fill.
struct RadialRun {
    sim: Simulation<2>,
    r0: f64,
    dp: f64,
    h: f64,
    q: f64,
    phi: f64,
    mu: f64,
    dt: f64,
}

/// Central injection at constant flow rate into a uniform medium until the wetted area
/// `pi (r_f^2 - r0^2)` reaches `pi (r_end^2 - r0^2)` (isotropic `r_end`).
/// `small_source`: cubic spline at h = 1.3 dp with r0 = 4 dp (inflow shell 3 dp deep) instead
/// of Wendland C2 at h = 2 dp with r0 = 6 dp (shell 4 dp), for a front farther from the
/// source in units of r0.
fn radial_run(
    props: PorousProperties<2>,
    r_end_dp: f64,
    mu: f64,
    small_source: bool,
) -> Result<RadialRun, String> {
    let dp = 1.0e-3;
    let (kernel, h, r0, depth) = if small_source {
        (KernelKind::CubicSpline, 1.3 * dp, 4.0 * dp, 3.0 * dp)
    } else {
        (KernelKind::WendlandC2, 2.0 * dp, 6.0 * dp, 4.0 * dp)
    };
    let phi = props.porosity;
    let v0 = 0.01; // microscopic speed at r0 (m/s)
    let q = phi * v0 * 2.0 * PI * r0;
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 60.0 * v0, 7.0).map_err(|e| e.to_string())?;
    let mut c = SphConfig::new(eos);
    c.kernel = kernel;
    c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    c.xsph_epsilon = 0.0;
    c.porous = Some(Arc::new(Uniform(props)));
    c.drag_viscosity = Some(mu);
    c.inlets.push(Inlet {
        geometry: InletGeometry::Radial {
            centre: Vector2::zeros(),
            radius: r0,
            depth,
        },
        rate: InflowRate::FlowRate(q),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: h,
    });
    let mut sim = Simulation::new(Particles::new(), c).map_err(|e| e.to_string())?;
    let r_end = r_end_dp * dp;
    let t_end = PI * phi * (r_end * r_end - r0 * r0) / q;
    let mut dt = f64::INFINITY;
    run_until(&mut sim, t_end, |_, d| dt = dt.min(d))?;
    Ok(RadialRun {
        sim,
        r0,
        dp,
        h,
        q,
        phi,
        mu,
        dt,
    })
}

/// Mean over 36 angular sectors of the outermost fluid radius + dp/2 (m).
fn front_radius(sim: &Simulation<2>, dp: f64) -> f64 {
    let sectors = 36;
    let mut r_max = vec![0.0f64; sectors];
    let p = &sim.particles;
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let x = p.position[i];
            let a = x[1].atan2(x[0]) + PI;
            let s = ((a / (2.0 * PI) * sectors as f64) as usize).min(sectors - 1);
            r_max[s] = r_max[s].max(x.norm());
        }
    }
    r_max.iter().sum::<f64>() / sectors as f64 + 0.5 * dp
}

fn radial_flow_rate(quick: bool) -> Vec<Row> {
    let name = "porous/radial_flow_rate";
    let (phi, k, mu) = (0.5, 1.0e-6, 0.1);
    let props = PorousProperties::isotropic(phi, k).expect("valid");
    let r_end = if quick { 20.0 } else { 40.0 };
    let run = match radial_run(props, r_end, mu, false) {
        Ok(r) => r,
        Err(e) => return failed_row(name, "run", e),
    };
    let sim = &run.sim;
    let t = sim.time();
    let rf_ref = (run.r0 * run.r0 + run.q * t / (PI * run.phi)).sqrt();
    let rf = front_radius(sim, run.dp);
    // pressure at the particles sampled by inlet_pressures() (r0 <= r <= r0 + 2h)
    let p = &sim.particles;
    let (mut p_ref, mut n) = (0.0, 0.0);
    for i in 0..p.len() {
        let r = p.position[i].norm();
        if p.kind[i] == ParticleKind::Fluid && r >= run.r0 && r <= run.r0 + 2.0 * run.h {
            p_ref += run.mu * run.q / (2.0 * PI * k) * (rf_ref / r).ln();
            n += 1.0;
        }
    }
    p_ref /= n;
    let p_in = sim.inlet_pressures()[0];
    let p_r0 = run.mu * run.q / (2.0 * PI * k) * (rf_ref / run.r0).ln();
    vec![
        Row::relative(
            name,
            &format!("front radius at t = {t:.3} s (m)"),
            rf_ref,
            rf,
            0.05,
        )
        .note(format!(
            "r0 = {} m, dp = {} m, {} particles, dt = {:.3e} s",
            run.r0,
            run.dp,
            p.len(),
            run.dt
        )),
        Row::relative(
            name,
            "injection pressure (mean within 2h of r0) vs mu Q ln(r_f/r)/(2 pi K b) at the same particles (Pa)",
            p_ref,
            p_in,
            0.05,
        )
        .note(format!("analytic p(r0) = {p_r0:.3} Pa")),
    ]
}

fn anisotropic_radial(quick: bool) -> Vec<Row> {
    let name = "porous/anisotropic_radial";
    let (phi, k2, mu) = (0.5, 1.0e-6, 0.1);
    let theta = 30f64.to_radians();
    let props = PorousProperties::principal(phi, [4.0 * k2, k2], &[theta]).expect("valid");
    let r_end = if quick { 24.0 } else { 40.0 };
    let run = match radial_run(props, r_end, mu, true) {
        Ok(r) => r,
        Err(e) => return failed_row(name, "run", e),
    };
    // second moments of the wetted area: fluid particles (area dp^2 each) plus the inlet disc
    let p = &run.sim.particles;
    let mut m = Matrix2::zeros();
    let mut area = 0.0;
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let x = p.position[i];
            m += x * x.transpose() * (run.dp * run.dp);
            area += run.dp * run.dp;
        }
    }
    let disc = PI * run.r0 * run.r0;
    m += Matrix2::identity() * (disc * run.r0 * run.r0 / 4.0);
    area += disc;
    let c = m / area;
    let e = c.symmetric_eigen();
    let (i_max, i_min) = if e.eigenvalues[0] > e.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let ratio = (e.eigenvalues[i_max] / e.eigenvalues[i_min]).sqrt();
    let axis: Vector2<f64> = e.eigenvectors.column(i_max).into_owned();
    let mut angle = axis[1].atan2(axis[0]).to_degrees();
    while angle > 90.0 {
        angle -= 180.0;
    }
    while angle <= -90.0 {
        angle += 180.0;
    }
    // front: outermost fluid particle (+ dp/2 along the ray) in each of 72 sectors; least-squares
    // ellipse x^T A x = 1 through these points
    let sectors = 72;
    let mut front = vec![Vector2::<f64>::zeros(); sectors];
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let x = p.position[i];
            let a = x[1].atan2(x[0]) + PI;
            let s = ((a / (2.0 * PI) * sectors as f64) as usize).min(sectors - 1);
            if x.norm() > front[s].norm() {
                front[s] = x;
            }
        }
    }
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for x in front.iter().filter(|x| x.norm() > 0.0) {
        let x = x * (1.0 + 0.5 * run.dp / x.norm());
        let row = nalgebra::Vector3::new(x[0] * x[0], 2.0 * x[0] * x[1], x[1] * x[1]);
        ata += row * row.transpose();
        atb += row;
    }
    let coef = ata
        .lu()
        .solve(&atb)
        .unwrap_or_else(nalgebra::Vector3::zeros);
    let a = Matrix2::new(coef[0], coef[1], coef[1], coef[2]);
    let ea = a.symmetric_eigenvalues();
    let fit_ratio = (ea.max() / ea.min()).sqrt();
    vec![
        Row::relative(name, "front ellipse axis ratio (second moments of the wetted area: fluid particles + inlet disc)", 2.0, ratio, 0.05).note(format!(
            "a least-squares ellipse through the outermost particles gives {fit_ratio:.3}; the circular source biases both low at finite r_f/r0 (a confocal-ellipse estimate gives about 1.9 at this size); t = {:.3} s; {} particles",
            run.sim.time(),
            p.len()
        )),
        Row::absolute(
            name,
            "major axis orientation (deg)",
            theta.to_degrees(),
            angle,
            3.0,
        ),
    ]
}

/// Peak fluid acceleration (m/s^2) of a run where an inlet pushes resin through open space
/// into a porous half-space `x >= x1`, the border treated with `width` (m).
fn transition_run(width: f64) -> (f64, Result<f64, String>) {
    let dp = 2.0e-3;
    let h = 2.0 * dp;
    let ny = 16usize;
    let w = ny as f64 * dp;
    let x1 = 10.0 * dp;
    let x_end = x1 + 16.0 * dp;
    let (phi, k, mu) = (0.5, 3.0e-6, 0.1);
    let u = 0.01;
    let eos = match Murnaghan::with_sound_speed(RHO, 0.0, 80.0 * u / phi, 7.0) {
        Ok(e) => e,
        Err(e) => return (f64::NAN, Err(e.to_string())),
    };
    let porous = PorousProperties::isotropic(phi, k).expect("valid");
    let depth = 2.0 * h;
    let map = match PorousMap::from_regions(
        Vector2::new(-depth - 2.0 * dp, -dp),
        0.25 * dp,
        [
            ((x_end + depth + 12.0 * dp) / (0.25 * dp)) as usize,
            ((w + 2.0 * dp) / (0.25 * dp)) as usize + 1,
        ],
        |x: &SVector<f64, 2>| if x[0] >= x1 { Some(0) } else { None },
        &[porous],
        width,
    ) {
        Ok(m) => m,
        Err(e) => return (f64::NAN, Err(e.to_string())),
    };
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    c.xsph_epsilon = 0.0;
    c.periodic = [None, Some((0.0, w))];
    c.porous = Some(Arc::new(map));
    // the resin is viscous in open space too (eq 6 stress; its time-step limit is not binding)
    c.viscosity = Viscosity::Newtonian { mu };
    c.reorder_interval = 0;
    c.inlets.push(Inlet {
        geometry: InletGeometry::Gate {
            exit_centre: Vector2::new(0.0, 0.5 * w),
            direction: Vector2::new(1.0, 0.0),
            face_half_axes: vec![Vector2::new(0.0, 0.5 * w)],
            depth,
        },
        rate: InflowRate::Velocity(u),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: h,
    });
    let mut sim = match Simulation::new(Particles::new(), c) {
        Ok(s) => s,
        Err(e) => return (f64::NAN, Err(e.to_string())),
    };
    let mut peak: f64 = 0.0;
    let mut prev: Vec<Vector2<f64>> = Vec::new();
    let mut prev_fluid: Vec<bool> = Vec::new();
    let mut prev_dt = 0.0;
    let t_end = x1 / u + (x_end - x1) * phi / u;
    while sim.time() < t_end {
        let info = match sim.step() {
            Ok(i) => i,
            Err(e) => return (peak, Err(e.to_string())),
        };
        let p = &sim.particles;
        let dt_kick = 0.5 * (prev_dt + info.dt);
        for i in 0..prev.len().min(p.len()) {
            if prev_fluid[i] && p.kind[i] == ParticleKind::Fluid && p.position[i][0] > x1 - h {
                peak = peak.max((p.velocity[i] - prev[i]).norm() / dt_kick);
            }
        }
        prev.clear();
        prev.extend_from_slice(&p.velocity);
        prev_fluid.clear();
        prev_fluid.extend(p.kind.iter().map(|k| *k == ParticleKind::Fluid));
        prev_dt = info.dt;
    }
    let max_speed = sim.diagnostics().max_speed;
    (peak, Ok(max_speed))
}

fn transition(_quick: bool) -> Vec<Row> {
    let name = "porous/transition";
    let h = 4.0e-3;
    let (peak_smooth, smooth) = transition_run(h);
    let max_speed = match smooth {
        Ok(v) => v,
        Err(e) => return failed_row(name, "run with the transition", e),
    };
    let (peak_step, step) = transition_run(0.0);
    let step_note = match &step {
        Ok(v) => format!("step run completed, max speed {v:.3e} m/s"),
        Err(e) => format!("step run failed: {e}"),
    };
    // weak compressibility needs c0 >= 10 |u| (paper 3.3): the bound of "no blow-up"
    let c0 = 80.0 * 0.01 / 0.5;
    let ratio = peak_step / peak_smooth;
    vec![
        Row::with_error(
            name,
            "with the transition: max fluid speed at the end / (c0 / 10)",
            1.0,
            max_speed / (0.1 * c0),
            max_speed / (0.1 * c0),
            ErrorKind::Absolute,
            1.0,
        )
        .note(format!(
            "peak acceleration near and past the border: transition (width h) {peak_smooth:.3e} m/s^2, step (width 0) {peak_step:.3e} m/s^2"
        )),
        Row::with_error(
            name,
            "peak acceleration ratio step / transition (error = 2 / ratio: passes when >= 2)",
            2.0,
            ratio,
            2.0 / ratio,
            ErrorKind::Absolute,
            1.0,
        )
        .note(step_note),
    ]
}

/// Shortest time over which a strip's inlet pressure is averaged before a sample (s; see
/// [`gate_strip_run`]).
const PROBE_WINDOW: f64 = 0.04;

/// The strips' decks set `solver.pressure_gradient_correction` (README, "The strips'
/// inlet-pressure offset").
const STRIP_PRESSURE_CORRECTION: bool = true;

/// The strips' decks set `solver.continuity_wall_mirror = false`: the walls enter eq 23 with
/// their own velocity. Adami's mirrored `2 u_w - u~` makes a wall move with `-u~`; where the
/// resin along a wall accelerates (the open channel's speed doubles across the phi 1 -> 0.5
/// border) these fictitious wall velocities converge on the fluid next to it and compress it
/// though it approaches nothing (README, "The open channel's lag: the walls' mirrored velocity
/// in eq 23").
const STRIP_CONTINUITY_WALL_MIRROR: bool = false;

/// Time over which [`StripRun::profile`]'s pressures are averaged (s).
const PROFILE_WINDOW: f64 = 0.04;

/// Result of one deck-built strip fill ([`gate_strip_run`]).
struct StripRun {
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// Mass and volume balance at the last sample (text).
    balance: String,
    front_error: f64,
    pressure_error: f64,
    front: f64,
    front_ref: f64,
    pressure: f64,
    pressure_ref: f64,
    /// Mean apparent density over porosity, rho = eta / phi, of the fluid particles within 2h
    /// past the gate at the end (kg/m^3).
    inlet_density: f64,
    /// Front read from the fluid's apparent volume, `sum m/eta / width` (m): where a flat
    /// front would stand if every particle's volume `m/eta` (eq 13) were the resin's.
    volume_front: f64,
    /// Mean `rho = eta/phi` of the leading particles the front is read from (kg/m^3).
    front_density: f64,
    particles: usize,
    steps: usize,
    /// Per sample: (time s, inlet pressure Pa, its reference Pa, front m, its reference m).
    samples: Vec<[f64; 5]>,
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// At the last sample, per bin of one dp along x: (bin centre m, mean pressure Pa over the
    /// last [`PROFILE_WINDOW`], the reference Darcy + Poiseuille line Pa at its mid-time, mean phi, mean eta/phi kg/m^3, mean u_x m/s,
    /// bulk volume sum m/eta / (dp width) of the bin's particles).
    profile: Vec<[f64; 7]>,
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// Every step after the channel filled: (time s, inlet pressure Pa, dt s).
    series: Vec<[f64; 3]>,
    /// Averaging window of the inlet pressure (s).
    window: f64,
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// Where the resin is (text): the mass balance with the inflow layers' crossed share,
    /// over the preform's fill, and the front read with the leading particles' own spacing.
    budget: String,
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// At the last sample, per bin of one dp along x: (mean and smallest diagonal of M_a, mean
    /// weight of the pressure-gradient correction, mean weight of the continuity correction)
    /// of the bin's fluid particles.
    moments: Vec<[f64; 4]>,
    #[cfg_attr(not(test), allow(dead_code))] // printed by the `strip_profiles` study
    /// The wall guard's work (text): its counters and, per dp bin along x, the fluid particles
    /// whose wall distance a step left exactly unchanged next to a wall (the velocity guard's
    /// `u . n = 0`, `xsph = 0`) and those it put back on the surface.
    guard: String,
}

/// Resin mass (kg/m) that has crossed the gate's exit `x = 0` of a strip `width` wide: the
/// fluid particles plus the crossed share of every inflow particle, its extent along x being
/// its volume `m / eta` over its lateral spacing `width / across`; and the number of fluid
/// particles behind the exit (flowed back into the gate).
fn crossed_mass(sim: &Simulation<2>, width: f64, across: usize) -> (f64, f64, usize) {
    let p = &sim.particles;
    let (mut fluid, mut partial, mut back) = (0.0, 0.0, 0usize);
    for i in 0..p.len() {
        match p.kind[i] {
            ParticleKind::Fluid => {
                fluid += p.mass[i];
                if p.position[i][0] < 0.0 {
                    back += 1;
                }
            }
            ParticleKind::Inflow => {
                let extent = p.mass[i] / p.density[i] / (width / across as f64);
                let share = ((p.position[i][0] + 0.5 * extent) / extent).clamp(0.0, 1.0);
                partial += share * p.mass[i];
            }
            _ => {}
        }
    }
    (fluid, partial, back)
}

/// Per fluid particle: the smallest diagonal entry of `M_a = -sum_b V_b r_ab (x) grad W_ab`
/// (all neighbours, as the solver's kernel correction), by brute force.
fn smallest_moments(sim: &Simulation<2>, h: f64) -> Vec<(usize, f64)> {
    use sph::Kernel;
    let p = &sim.particles;
    let kernel = sph::WendlandC2;
    let ih = 1.0 / h;
    let mut out = Vec::new();
    for a in 0..p.len() {
        if p.kind[a] != ParticleKind::Fluid {
            continue;
        }
        let mut m = Matrix2::zeros();
        for b in 0..p.len() {
            let r_ab = p.position[a] - p.position[b];
            let r = r_ab.norm();
            if r == 0.0 || r * ih >= 2.0 {
                continue;
            }
            let f = <sph::WendlandC2 as Kernel<2>>::gradient_factor_inv(&kernel, r, ih) * p.mass[b]
                / p.density[b];
            m -= r_ab * (r_ab * f).transpose();
        }
        out.push((a, m[(0, 0)].min(m[(1, 1)])));
    }
    out
}

/// A 2D strip `[0, length] x [0, width]` (m) built by the filling-deck path
/// (`case::scene::build_with` -> `build_sph_filling`): walls around the cavity, a gate on the
/// whole left side at constant flow rate Q (m^2/s), a vent on the right side, and a preform
/// (phi = 0.5, K = 1e-7 m^2) over `[channel, length] x [0, width]`; `channel > 0` leaves an
/// open resin channel (phi = 1, K^-1 = 0) in front of the preform. mu = 0.1 Pa s, microscopic
/// speed in the preform v = 0.1 m/s: drag relaxation time rho K / (phi mu) = 2 ms against a fill
/// time of 0.3 s per 30 mm; Brinkman layer sqrt(K) = 0.32 mm against a 20 mm strip; the EOS is
/// sized for 2 % compression at the final Darcy pressure.
///
/// Front reference (a volume balance): `x_f = Q t / A` while in the channel, then
/// `x_f = L0 + (Q t - L0 A) / (phi A)`; the SPH front is the mean x of the leading `width / dp`
/// particles plus half their row's extent along x (their mean volume `m / eta` over the
/// lateral spacing: dp on the gate's lattice, 2 dp where resin from the open channel has
/// entered the preform at twice its speed). Inlet-pressure reference at the sampled particles'
/// mean position x_s (the fluid within 2h past the gate, as `inlet_pressures()` samples it):
/// Darcy over the filled preform, `mu Q (x_f - max(L0, x_s)) / (K A)`, plus the channel's
/// plane-Poiseuille drop `12 mu (Q / A) (L0 - x_s) / A^2` (A = width; a percent of the total
/// here). Errors: the largest over 5 samples at 0.5 .. 0.9 of the fill time (of the preform);
/// the inlet pressure is the time mean of `inlet_pressures()` over a window before a sample,
/// against the reference at that window's mid-time. The gate releases a layer of particles
/// every `dp / u_gate` (20 ms at the open channel's 0.05 m/s, 10 ms in the preform's 0.1 m/s)
/// and the probe next to it pulses with that period, irregularly (+-300 Pa pulses in the open
/// channel, where no drag damps them): the window is the smallest whole number of layer
/// periods covering [`PROBE_WINDOW`] (40 ms), over every step in it (the samples' windows
/// overlap). `h_factor`: smoothing length / dp; `density_variation`: the EOS's compression at
/// the final Darcy pressure; `solver_extra`: `[solver]` lines `key = value` added to the deck,
/// replacing the strips' own keys of the same name (diagnostics; "" for the cases).
fn gate_strip_run(
    dp: f64,
    h_factor: f64,
    channel: f64,
    preform_length: f64,
    density_variation: f64,
    solver_extra: &str,
) -> Result<StripRun, String> {
    let width = 0.02;
    let length = channel + preform_length;
    let (phi, k, mu) = (0.5, 1.0e-7, 0.1);
    let v = 0.1;
    let q = phi * v * width;
    let p_end =
        mu * q * preform_length / (k * width) + 12.0 * mu * (q / width) * channel / (width * width);
    let pgc = STRIP_PRESSURE_CORRECTION;
    // the `[solver]` keys the strips set, unless `solver_extra` (lines `key = value`) sets them
    let solver = [
        ("kernel", "\"wendland_c2\"".to_string()),
        ("cfl", "0.2".to_string()),
        ("xsph", "0.0".to_string()),
        ("continuity_correction", "true".to_string()),
        ("pressure_gradient_correction", pgc.to_string()),
        (
            "continuity_wall_mirror",
            STRIP_CONTINUITY_WALL_MIRROR.to_string(),
        ),
    ]
    .iter()
    .filter(|(key, _)| {
        !solver_extra
            .lines()
            .any(|l| l.split('=').next().map(str::trim) == Some(*key))
    })
    .map(|(key, value)| format!("{key} = {value}\n"))
    .collect::<String>();
    let deck = format!(
        r#"
[case]
name = "gate_strip"
dimension = 2
end_time = 10.0

[solver]
dp = {dp}
h_factor = {h_factor}
{solver}{solver_extra}

[fluid]
density = {RHO}
viscosity = {mu}

[fluid.eos]
gamma = 7.0
max_pressure = {p_end}
density_variation = {density_variation}

[fluid.artificial_viscosity]
alpha = 0.02

[mould]
outline = [[0.0, 0.0], [{length}, 0.0], [{length}, {width}], [0.0, {width}]]
thickness = 1.0

[[preform]]
name = "mat"
shape = {{ type = "box", min = [{channel}, 0.0], max = [{length}, {width}] }}
porosity = {phi}
permeability = {{ k = {k} }}

[[inlet]]
name = "gate"
segment = [[0.0, 0.0], [0.0, {width}]]
flow_rate = {q}

[[vent]]
name = "vent"
segment = [[{length}, 0.0], [{length}, {width}]]
"#
    );
    let loaded = case::parse(std::path::Path::new("<porous/gate_strip>"), &deck, &[])
        .map_err(|e| e.to_string())?;
    let scene = match case::scene::build_with(&loaded, &case::BuildOptions::default())
        .map_err(|e| e.to_string())?
    {
        case::Scene::Sph2(s) => s,
        _ => return Err("the strip deck did not build a 2D SPH scene".into()),
    };
    let h = h_factor * dp;
    let mut sim = Simulation::new(scene.particles, scene.config).map_err(|e| e.to_string())?;
    // time to fill the channel, then the preform
    let t_channel = channel * width / q;
    let t_fill = t_channel + phi * preform_length * width / q;
    let front_ref_at = |t: f64| {
        if t <= t_channel {
            q * t / width
        } else {
            channel + (q * t - channel * width) / (phi * width)
        }
    };
    let across = (width / dp).round() as usize;
    // probe window: whole layer periods of the gate (see above)
    let u_gate = q / (width * if channel > 0.0 { 1.0 } else { phi });
    let layer_period = dp / u_gate;
    let window = layer_period * (PROBE_WINDOW / layer_period - 1e-9).ceil();
    let (mut worst_front, mut worst_p) = (0.0f64, 0.0f64);
    let mut last = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut steps = 0usize;
    let samples = 10;
    let mut sample_rows = Vec::new();
    let mut balance = String::new();
    let mut profile = Vec::new();
    let mut series = Vec::new();
    let bins = (length / dp).round() as usize;
    let (mut mean_p, mut mean_n) = (vec![0.0; bins], vec![0.0; bins]);
    // time integrals of the mass errors (fluid only, with the crossed inflow share), dt,
    // extremes of the latter, most fluid particles behind the exit
    let mut mass_track = [0.0, 0.0, 0.0, f64::INFINITY, f64::NEG_INFINITY, 0.0];
    let mut budget = String::new();
    let mut moments = Vec::new();
    // the guard's hits per dp bin: (wall distance unchanged by a step, put back on the surface)
    let mut prev_y: std::collections::HashMap<u32, f64> = std::collections::HashMap::new();
    let mut hits = vec![[0usize; 2]; bins];
    let mut hit_steps = 0usize;
    // every step's (time s, inlet pressure Pa, dt s): the probe windows of successive samples
    // overlap (30 ms apart on the strips, window 40 ms)
    let mut probe: Vec<[f64; 3]> = Vec::new();
    for s in 5..=9 {
        let t = t_channel + (t_fill - t_channel) * s as f64 / samples as f64;
        // inlet pressure: time mean over the last `window` s before the sample (acoustic
        // oscillations of a few ms ride on it), against the reference at the window's mid-time
        run_until(&mut sim, t, |sim, dt| {
            steps += 1;
            {
                let p = &sim.particles;
                let mut any = false;
                for i in 0..p.len() {
                    if p.kind[i] != ParticleKind::Fluid {
                        continue;
                    }
                    let (x, y) = (p.position[i][0], p.position[i][1]);
                    let wall = y.min(width - y);
                    if wall < 0.5 * dp && (0.0..length).contains(&x) {
                        let b = ((x / dp) as usize).min(bins - 1);
                        if prev_y.get(&p.id[i]) == Some(&y) {
                            hits[b][0] += 1;
                            any = true;
                        }
                        if (wall - 1e-3 * h).abs() < 1e-12 {
                            hits[b][1] += 1;
                        }
                    }
                    prev_y.insert(p.id[i], y);
                }
                hit_steps += any as usize;
            }
            if sim.time() > t_channel {
                series.push([sim.time(), sim.inlet_pressures()[0], dt]);
                let (fluid, partial, back) = crossed_mass(sim, width, across);
                let inflow = RHO * q * sim.time();
                let (e_f, e_c) = (fluid / inflow - 1.0, (fluid + partial) / inflow - 1.0);
                mass_track[0] += e_f * dt;
                mass_track[1] += e_c * dt;
                mass_track[2] += dt;
                mass_track[3] = mass_track[3].min(e_c);
                mass_track[4] = mass_track[4].max(e_c);
                mass_track[5] = mass_track[5].max(back as f64);
            }
            if s == 9 && sim.time() > t - PROFILE_WINDOW {
                let p = &sim.particles;
                for i in 0..p.len() {
                    let x = p.position[i][0];
                    if p.kind[i] == ParticleKind::Fluid && (0.0..length).contains(&x) {
                        let b = ((x / dp) as usize).min(bins - 1);
                        mean_p[b] += p.pressure[i] * dt;
                        mean_n[b] += dt;
                    }
                }
            }
            probe.push([sim.time(), sim.inlet_pressures()[0], dt]);
        })?;
        let (p_sum, p_span) = probe
            .iter()
            .filter(|e| e[0] > t - window)
            .fold((0.0, 0.0), |(ps, ts), e| (ps + e[1] * e[2], ts + e[2]));
        let p = &sim.particles;
        let mut lead: Vec<(f64, f64)> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| (p.position[i][0], p.mass[i] / p.density[i]))
            .collect();
        if lead.len() < across {
            return Err(format!("only {} fluid particles at t = {t} s", lead.len()));
        }
        lead.sort_by(|a, b| b.0.total_cmp(&a.0));
        let lead = &lead[..across];
        // the leading row and its own extent along x: its particles' volume m/eta over their
        // lateral spacing width/across (dp on the gate's lattice; 2 dp once resin from the
        // open channel has crossed into the phi = 0.5 preform at twice the speed)
        let x_row = lead.iter().map(|l| l.0).sum::<f64>() / across as f64;
        let extent = lead.iter().map(|l| l.1).sum::<f64>() / width;
        let front = x_row + 0.5 * extent;
        let x_lead = lead[across - 1].0;
        let (mut volume, mut lead_rho, mut lead_n) = (0.0, 0.0, 0.0);
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid {
                volume += p.mass[i] / p.density[i];
                if p.position[i][0] >= x_lead {
                    lead_rho += p.density[i] / p.porosity[i];
                    lead_n += 1.0;
                }
            }
        }
        let front_ref = front_ref_at(sim.time());
        let (mut sx, mut sn, mut srho) = (0.0, 0.0, 0.0);
        for i in 0..p.len() {
            let x = p.position[i][0];
            if p.kind[i] == ParticleKind::Fluid && (0.0..=2.0 * h).contains(&x) {
                sx += x;
                sn += 1.0;
                srho += p.density[i] / p.porosity[i];
            }
        }
        let x_s = sx / sn;
        let front_mid = front_ref_at(sim.time() - 0.5 * p_span);
        let darcy = mu * q * (front_mid - x_s.max(channel)) / (k * width);
        let poiseuille = 12.0 * mu * (q / width) * (channel - x_s).max(0.0) / (width * width);
        let p_ref = darcy + poiseuille;
        let p_in = p_sum / p_span;
        worst_front = worst_front.max((front - front_ref).abs() / front_ref);
        worst_p = worst_p.max((p_in - p_ref).abs() / p_ref);
        sample_rows.push([sim.time(), p_in, p_ref, front, front_ref]);
        if s == 9 {
            let (mut mass, mut v_channel, mut v_preform, mut m_channel, mut outside) =
                (0.0, 0.0, 0.0, 0.0, 0usize);
            for i in 0..p.len() {
                if p.kind[i] != ParticleKind::Fluid {
                    continue;
                }
                let x = p.position[i];
                mass += p.mass[i];
                if x[0] < 0.0 || x[1] < 0.0 || x[1] > width {
                    outside += 1;
                }
                if x[0] < channel {
                    v_channel += p.mass[i] / p.density[i];
                    m_channel += p.mass[i];
                } else {
                    v_preform += p.mass[i] / p.density[i];
                }
            }
            let (fluid, partial, _) = crossed_mass(&sim, width, across);
            let half_dp_front = x_row + 0.5 * dp;
            budget = format!(
                "mass error over the preform's fill (time mean): fluid only {:+.3} %, with the inflow's crossed share {:+.3} % (range {:+.3} .. {:+.3} %, now {:+.3} %); most fluid particles behind the exit {}; leading row extent along x {:.3} dp: front {:.5} m vs {:.5} m ({:+.2} %; with 0.5 dp {:.5} m, {:+.2} %)",
                100.0 * mass_track[0] / mass_track[2],
                100.0 * mass_track[1] / mass_track[2],
                100.0 * mass_track[3],
                100.0 * mass_track[4],
                100.0 * ((fluid + partial) / (RHO * q * sim.time()) - 1.0),
                mass_track[5],
                extent / dp,
                front,
                front_ref,
                100.0 * (front / front_ref - 1.0),
                half_dp_front,
                100.0 * (half_dp_front / front_ref - 1.0),
            );
            let (none_p, full_p) = sph::PRESSURE_CORRECTION_WINDOW;
            let mut acc_m = vec![[0.0f64, f64::INFINITY, 0.0, 0.0, 0.0]; bins];
            for (i, lambda) in smallest_moments(&sim, h) {
                let x = p.position[i][0];
                if !(0.0..length).contains(&x) {
                    continue;
                }
                let b = ((x / dp) as usize).min(bins - 1);
                let porous = p.inverse_permeability[i].iter().any(|&k| k != 0.0);
                let s_p = if porous {
                    ((lambda - none_p) / (full_p - none_p)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                acc_m[b][0] += lambda;
                acc_m[b][1] = acc_m[b][1].min(lambda);
                acc_m[b][2] += s_p;
                acc_m[b][3] += ((0.95 - lambda) / 0.2).clamp(0.0, 1.0);
                acc_m[b][4] += 1.0;
            }
            moments = acc_m
                .iter()
                .map(|a| {
                    let n = a[4].max(1.0);
                    [a[0] / n, a[1], a[2] / n, a[3] / n]
                })
                .collect();
            let d = sim.diagnostics();
            balance = format!(
                "fluid mass {mass:.6e} vs rho0 Q t {:.6e} ({:+.3} %); injected {} particles, mass {:.6e}; bulk volume / width: channel {:.5} m (mass / (rho0 width) {:.5} m), preform {:.5} m; fluid outside the cavity {outside}",
                RHO * q * sim.time(),
                100.0 * (mass / (RHO * q * sim.time()) - 1.0),
                d.injected_particles,
                d.injected_mass,
                v_channel / width,
                m_channel / (RHO * width),
                v_preform / width,
            );
            let mut acc = vec![[0.0f64; 6]; bins];
            for i in 0..p.len() {
                let x = p.position[i][0];
                if p.kind[i] != ParticleKind::Fluid || !(0.0..length).contains(&x) {
                    continue;
                }
                let b = ((x / dp) as usize).min(bins - 1);
                acc[b][0] += p.pressure[i];
                acc[b][1] += p.porosity[i];
                acc[b][2] += p.density[i] / p.porosity[i];
                acc[b][3] += p.velocity[i][0];
                acc[b][4] += p.mass[i] / p.density[i];
                acc[b][5] += 1.0;
            }
            let front_now = front_ref_at(sim.time() - 0.5 * PROFILE_WINDOW);
            for (b, a) in acc.iter().enumerate() {
                let x = (b as f64 + 0.5) * dp;
                let n = a[5].max(1.0);
                let line = mu * q * (front_now - x.max(channel)).max(0.0) / (k * width)
                    + 12.0 * mu * (q / width) * (channel - x).max(0.0) / (width * width);
                profile.push([
                    x,
                    mean_p[b] / mean_n[b].max(f64::MIN_POSITIVE),
                    line,
                    a[1] / n,
                    a[2] / n,
                    a[3] / n,
                    a[4] / (dp * width),
                ]);
            }
        }
        last = (
            front,
            front_ref,
            p_in,
            p_ref,
            srho / sn,
            volume / width,
            lead_rho / lead_n,
        );
    }
    Ok(StripRun {
        front_error: worst_front,
        pressure_error: worst_p,
        front: last.0,
        front_ref: last.1,
        pressure: last.2,
        pressure_ref: last.3,
        inlet_density: last.4,
        volume_front: last.5,
        front_density: last.6,
        particles: sim.particles.len(),
        steps,
        samples: sample_rows,
        profile,
        series,
        window,
        balance,
        budget,
        moments,
        guard: {
            let d = sim.diagnostics();
            let bins: Vec<String> = hits
                .iter()
                .enumerate()
                .filter(|(_, c)| c[0] + c[1] > 0)
                .map(|(b, c)| format!("{b}:{}/{}", c[0], c[1]))
                .collect();
            format!(
                "guard: position corrections {}, velocity corrections {} in {steps} steps; wall distance unchanged in {hit_steps} steps; per mm bin (unchanged / put back): {}",
                d.wall_corrections,
                d.wall_velocity_corrections,
                bins.join(" ")
            )
        },
    })
}

/// The two rows (front, inlet pressure) of a strip run.
fn strip_rows(name: &str, what: &str, r: &StripRun, tolerance: f64) -> Vec<Row> {
    vec![
        Row::with_error(
            name,
            &format!("max front error, 0.5-0.9 of the fill ({what})"),
            r.front_ref,
            r.front,
            r.front_error,
            ErrorKind::Relative,
            tolerance,
        )
        .note(format!(
            "front {:.5} m vs {:.5} m at the last sample (volume front sum m/eta / width {:.5} m, {:+.2} %; rho = eta/phi of the leading particles {:.1} kg/m^3); {} particles, {} steps",
            r.front,
            r.front_ref,
            r.volume_front,
            100.0 * (r.volume_front / r.front_ref - 1.0),
            r.front_density,
            r.particles,
            r.steps
        )),
        Row::with_error(
            name,
            &format!("max inlet-pressure error, 0.5-0.9 of the fill ({what}) (Pa)"),
            r.pressure_ref,
            r.pressure,
            r.pressure_error,
            ErrorKind::Relative,
            tolerance,
        )
        .note(format!(
            "inlet_pressures() {:.2} Pa (time mean over {:.0} ms, whole gate-layer periods) vs {:.2} Pa at the last sample; per sample {} %; resin density rho = eta/phi within 2h of the gate {:.1} kg/m^3 (rho0 = {RHO})",
            r.pressure,
            1e3 * r.window,
            r.pressure_ref,
            r.samples
                .iter()
                .map(|s| format!("{:+.2}", 100.0 * (s[1] / s[2] - 1.0)))
                .collect::<Vec<_>>()
                .join(" "),
            r.inlet_density
        )),
    ]
}

/// A deck gate on the end of a preform strip (the filling decks' entry): x_f = Q t/(phi A),
/// p_in = mu Q x_f/(K A), 5 % over the second half of the fill.
fn gate_strip(quick: bool) -> Vec<Row> {
    let name = "porous/gate_strip";
    let dp = if quick { 1.0e-3 } else { 0.5e-3 };
    match gate_strip_run(dp, 1.3, 0.0, 0.03, 0.02, "") {
        Ok(r) => strip_rows(
            name,
            &format!("gate on a phi = 0.5 strip, dp = {dp} m"),
            &r,
            0.05,
        ),
        Err(e) => failed_row(name, "run", e),
    }
}

/// An open resin channel (phi = 1, L0 = 10 mm) between the gate and a phi = 0.5 preform: the
/// genuine open -> porous transition of paper 4.2 inside the cavity. Front
/// `L0 + (Q t - L0 A)/(phi A)` once past L0; inlet pressure = Darcy over the filled preform +
/// the channel's Poiseuille drop; 5 % over the second half of the preform's fill. The walls
/// enter eq 23 with their own velocity ([`STRIP_CONTINUITY_WALL_MIRROR`]): with the mirrored one
/// the front lagged 1.16 mm at 0.9 of the fill (inlet pressure -6.8 %), now 0.58 mm.
fn open_channel(quick: bool) -> Vec<Row> {
    let name = "porous/open_channel";
    let dp = if quick { 1.0e-3 } else { 0.5e-3 };
    match gate_strip_run(dp, 1.3, 0.01, 0.03, 0.02, "") {
        Ok(r) => strip_rows(
            name,
            &format!("10 mm open channel, then a phi = 0.5 strip, dp = {dp} m"),
            &r,
            0.05,
        ),
        Err(e) => failed_row(name, "run", e),
    }
}

#[cfg(test)]
mod tests {
    /// The full rectilinear study (three resolutions):
    /// `cargo test -p verify --release --lib porous_cases::tests::rect_full -- --ignored --nocapture`.
    /// `cargo test -p verify --release --lib porous_cases::tests::compressibility_full -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn compressibility_full() {
        for r in super::compressibility(false) {
            println!("{} | {} | {:.4e} | {}", r.case, r.quantity, r.error, r.note);
        }
    }

    /// Pressure and state profiles of the strips at 0.9 of the fill, and every sample:
    /// `cargo test -p verify --release --lib porous_cases::tests::strip_profiles -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn strip_profiles() {
        let variation: f64 = std::env::var("STRIP_DENSITY_VARIATION")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.02);
        let h_factor: f64 = std::env::var("STRIP_H_FACTOR")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1.3);
        let only = std::env::var("STRIP_ONLY").unwrap_or_default();
        for (name, channel) in [("gate_strip", 0.0), ("open_channel", 0.01)] {
            if !only.is_empty() && only != name {
                continue;
            }
            // extra `[solver]` lines of the deck, e.g. `STRIP_SOLVER="wall_guard_velocity = false"`
            let extra = std::env::var("STRIP_SOLVER")
                .unwrap_or_default()
                .replace(';', "\n");
            let r =
                super::gate_strip_run(1.0e-3, h_factor, channel, 0.03, variation, &extra).unwrap();
            println!("density_variation {variation}, h_factor {h_factor}, solver extra {extra:?}");
            println!("  {}", r.guard);
            println!("  {}", r.balance);
            println!("  {}", r.budget);
            println!(
                "{name}: front {:.3} %, p_in {:.3} %",
                100.0 * r.front_error,
                100.0 * r.pressure_error
            );
            for s in &r.samples {
                println!(
                    "  t {:.4} s: p_in {:.2} Pa vs {:.2} Pa ({:+.2} %), front {:.5} vs {:.5} m ({:+.2} %)",
                    s[0], s[1], s[2], 100.0 * (s[1] / s[2] - 1.0), s[3], s[4], 100.0 * (s[3] / s[4] - 1.0)
                );
            }
            // time means of the inlet pressure over windows ending at the samples
            let q = 0.5 * 0.1 * 0.02;
            let u_gate = if channel > 0.0 { q / 0.02 } else { 0.1 };
            let period = 1.0e-3 / u_gate;
            for w in [0.01, period, 2.0 * period, 0.04] {
                let errs: Vec<String> = r
                    .samples
                    .iter()
                    .map(|smp| {
                        let (mut ps, mut ts) = (0.0, 0.0);
                        for e in &r.series {
                            if e[0] > smp[0] - w && e[0] <= smp[0] {
                                ps += e[1] * e[2];
                                ts += e[2];
                            }
                        }
                        // reference linear in time: its value at the window's mid-time
                        let slope = (r.samples[1][2] - r.samples[0][2])
                            / (r.samples[1][0] - r.samples[0][0]);
                        let pref = smp[2] - slope * 0.5 * (w - r.window);
                        format!("{:+.2}", 100.0 * (ps / ts / pref - 1.0))
                    })
                    .collect();
                println!(
                    "  window {:.1} ms (layer period {:.1} ms): p_in errors % {}",
                    1e3 * w,
                    1e3 * period,
                    errs.join(" ")
                );
            }
            // 2 ms means of the inlet pressure over the last 0.1 s
            let t_end = r.samples[4][0];
            let mut line = String::new();
            for b in 0..50 {
                let (t0, t1) = (
                    t_end - 0.1 + 0.002 * b as f64,
                    t_end - 0.1 + 0.002 * (b + 1) as f64,
                );
                let (mut ps, mut ts) = (0.0, 0.0);
                for e in &r.series {
                    if e[0] > t0 && e[0] <= t1 {
                        ps += e[1] * e[2];
                        ts += e[2];
                    }
                }
                line.push_str(&format!(" {:.0}", ps / ts));
            }
            println!("  2 ms means of p_in over the last 0.1 s: {line}");
            // mean offset of the time-averaged pressure from the line per zone
            let front = r.samples[4][4];
            let zone = |lo: f64, hi: f64| {
                let v: Vec<f64> = r
                    .profile
                    .iter()
                    .filter(|b| b[0] > lo && b[0] < hi)
                    .map(|b| b[1] - b[2])
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let h = h_factor * 1.0e-3;
            println!(
                "  mean p - line (time mean over {} ms): gate 2h {:+.1} Pa, channel {:+.1} Pa, band {:+.1} Pa, preform {:+.1} Pa",
                1e3 * super::PROFILE_WINDOW,
                zone(0.0, 2.0 * h),
                zone(2.0 * h, channel - h),
                zone(channel - h, channel + h),
                zone(channel + h, front - 3e-3)
            );
            println!("  x mm | p Pa | line Pa | p - line | phi | eta/phi | u_x | volume fraction | M mean | M min | s_pressure | s_continuity");
            for (b, m) in r.profile.iter().zip(&r.moments) {
                println!(
                    "  {:5.1} | {:8.2} | {:8.2} | {:+7.2} | {:.3} | {:7.1} | {:.4} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2}",
                    1e3 * b[0],
                    b[1],
                    b[2],
                    b[1] - b[2],
                    b[3],
                    b[4],
                    b[5],
                    b[6],
                    m[0],
                    m[1],
                    m[2],
                    m[3]
                );
            }
        }
    }

    /// The porous column with two porosities: the preform (phi = 0.5) below H/2, open resin
    /// above, the 4.2 transition (width h) between. Hydrostatic p = rho g (H - y) is continuous
    /// across the border while eta halves:
    /// `cargo test -p verify --release --lib porous_cases::tests::two_porosity_column -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn two_porosity_column() {
        let (height, n) = (0.1, 20);
        let dp = height / n as f64;
        let porous = super::PorousProperties::isotropic(0.5, 1.0e-9).unwrap();
        let spacing = 0.25 * dp;
        let dims = [
            (0.06 / spacing).round() as usize + 1,
            (0.12 / spacing).round() as usize + 1,
        ];
        let medium = super::PorousMap::from_regions(
            super::Vector2::new(-0.005, -0.01),
            spacing,
            dims,
            |x| (x[1] < 0.5 * height).then_some(0),
            &[porous],
            2.0 * dp,
        )
        .unwrap();
        let (e, speed, dt) = super::column_run(n, 0.1, std::sync::Arc::new(medium), 1.0).unwrap();
        println!(
            "two-porosity column at t = 0.1 s: L2 pressure error / (rho g H) {:.3} %, max speed {speed:.3e} m/s ({:.3e} sqrt(g H)), dt {dt:.3e} s",
            100.0 * e,
            speed / (super::G * height).sqrt()
        );
    }

    #[test]
    #[ignore]
    fn rect_full() {
        for r in super::rect_flow_rate(false) {
            println!("{} | {} | {:.4e} | {}", r.case, r.quantity, r.error, r.note);
        }
    }
}
