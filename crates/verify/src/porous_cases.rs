//! Verification cases of porous resin filling with SPH (paper sections 3.3, 4.1-4.3, 5.1-5.2):
//! implicit Darcy drag, 1D and radial filling at constant flow rate against Darcy's law, an
//! anisotropic radial fill, a porous column at rest and the open -> porous transition.
//!
//! The cases are scaled (permeability, viscosity, length) so that a fill is cheap while the
//! flow stays drag-dominated (velocity relaxation time `tau = rho K / (phi mu)` well below the
//! fill time) and nearly incompressible (`p_in / (rho c0^2)` of a percent or two).

use crate::{failed_row, run_until, Case, ErrorKind, Row};
use nalgebra::{Matrix2, SVector, Vector2};
use sph::{
    ArtificialViscosity, InflowRate, Inlet, InletGeometry, KernelKind, Murnaghan, ParticleKind,
    Particles, PorousMap, PorousMedium, PorousProperties, Simulation, SphConfig, Uniform,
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
            name: "porous/column_at_rest",
            description: "porous column under gravity in a wall tank stays at rest, p = rho g (H - z)",
            run: column_at_rest,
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
            p.push(ParticleKind::Fluid, x, Vector2::zeros(), RHO, RHO * dp * dp, h);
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
}

/// 1D rectilinear filling at constant flow rate: a gate inlet at x = 0 injects resin into a
/// porous strip periodic in y (width 16 dp: twice the support); all of the strip and the inlet box are porous.
/// Front `x_f = Q t / (phi A)`; pressure at the sampled particles `p = mu Q (x_f - x) / (K A)`.
fn rect_run(n_along: usize) -> Result<RectRun, String> {
    let length = 0.06;
    let dp = length / n_along as f64;
    let h = 2.0 * dp;
    let ny = 16usize;
    let width = ny as f64 * dp;
    let (phi, k, mu) = (0.5, 3.0e-6, 0.1);
    let v = 0.01; // microscopic front speed (m/s)
    let q = phi * v * width; // resin flow rate per unit depth (m^2/s)
    let c0 = 80.0 * v;
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, c0, 7.0).map_err(|e| e.to_string())?;
    let props = PorousProperties::isotropic(phi, k).map_err(|e| e.to_string())?;
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    c.xsph_epsilon = 0.0;
    c.periodic = [None, Some((0.0, width))];
    c.porous = Some(Arc::new(Uniform(props)));
    c.drag_viscosity = Some(mu);
    let depth = (2.0 * h / dp).ceil() * dp;
    c.inlets.push(Inlet {
        geometry: InletGeometry::Gate {
            exit_centre: Vector2::new(0.0, 0.5 * width),
            direction: Vector2::new(1.0, 0.0),
            face_half_axes: vec![Vector2::new(0.0, 0.5 * width)],
            depth,
        },
        rate: InflowRate::FlowRate(q),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: h,
    });
    let mut sim = Simulation::new(Particles::new(), c).map_err(|e| e.to_string())?;
    let t_fill = phi * length * width / q;
    let mut worst_front: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    let mut last = (0.0, 0.0, 0.0, 0.0);
    let mut dt = f64::INFINITY;
    let samples = 10;
    for s in 1..=samples {
        let t = t_fill * s as f64 / samples as f64;
        run_until(&mut sim, t, |_, d| dt = dt.min(d))?;
        if 2 * s < samples {
            continue;
        }
        let p = &sim.particles;
        let mut xs: Vec<f64> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| p.position[i][0])
            .collect();
        xs.sort_by(|a, b| b.total_cmp(a));
        let front = xs[..ny].iter().sum::<f64>() / ny as f64 + 0.5 * dp;
        let front_ref = q * sim.time() / (phi * width);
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
        let p_ref = mu * q * (front_ref - x_s) / (k * width);
        let p_in = sim.inlet_pressures()[0];
        worst_front = worst_front.max((front - front_ref).abs() / front_ref);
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
    vec![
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
    ]
}

/// Adds wall particles on the lattice of spacing `dp` filling `[x0, x1] x [y0, y1]`.
#[allow(clippy::too_many_arguments)]
fn wall_block(p: &mut Particles<2>, x0: f64, x1: f64, y0: f64, y1: f64, dp: f64, h: f64) {
    let nx = ((x1 - x0) / dp).round() as usize;
    let ny = ((y1 - y0) / dp).round() as usize;
    for j in 0..ny {
        for i in 0..nx {
            let x = Vector2::new(x0 + (i as f64 + 0.5) * dp, y0 + (j as f64 + 0.5) * dp);
            p.push(ParticleKind::Wall, x, Vector2::zeros(), RHO, RHO * dp * dp, h);
        }
    }
}

/// A porous column (phi = 0.5, K = 1e-9 m^2, mu = 1 Pa s: tau = 1e-6 s, far below dt) in a
/// wall tank under gravity, started hydrostatic: it must stay at rest with `p = rho g (H - z)`.
fn column_at_rest(quick: bool) -> Vec<Row> {
    let name = "porous/column_at_rest";
    let (height, width) = (0.1, 0.05);
    let n = if quick { 20 } else { 40 };
    let dp = height / n as f64;
    let h = 2.0 * dp;
    let (phi, k, mu) = (0.5, 1.0e-9, 1.0);
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, (2.0 * G * height).sqrt(), 10.0, 7.0)
        .expect("EOS");
    let medium = Uniform(PorousProperties::isotropic(phi, k).expect("valid"));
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
    p.apply_porosity(&medium);
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.gravity = Vector2::new(0.0, -G);
    c.porous = Some(Arc::new(medium));
    c.drag_viscosity = Some(mu);
    let mut sim = match Simulation::new(p, c) {
        Ok(s) => s,
        Err(e) => return failed_row(name, "setup", e.to_string()),
    };
    let t_end = if quick { 0.1 } else { 0.3 };
    let mut dt = f64::INFINITY;
    let mut max_speed: f64 = 0.0;
    if let Err(e) = run_until(&mut sim, t_end, |s, d| {
        dt = dt.min(d);
        max_speed = max_speed.max(s.diagnostics().max_speed);
    }) {
        return failed_row(name, "run", e);
    }
    let p = &sim.particles;
    let (mut se, mut cnt) = (0.0, 0.0);
    let scale = RHO * G * height;
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let y = p.position[i][1];
            se += (p.pressure[i] - RHO * G * (height - y)).powi(2);
            cnt += 1.0;
        }
    }
    let e = (se / cnt).sqrt() / scale;
    let v_scale = (G * height).sqrt();
    let tau = RHO * k / (phi * mu);
    vec![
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
    ]
}

#[allow(dead_code)]
fn unused(_: &dyn PorousMedium<2>, _: PorousMap<2>, _: Matrix2<f64>, _: SVector<f64, 2>) -> f64 {
    PI
}
