//! Verification cases of the `sph` crate: hydrostatics, Poiseuille and Couette start-up (Morris,
//! Fox & Zhu 1997), the Martin & Moyce dam break, mass conservation and mirror symmetry.

use crate::{failed_row, run_until, Case, ErrorKind, Row};
use nalgebra::{Vector2, Vector3};
use sph::{
    ArtificialViscosity, KernelKind, MirrorPlane, Murnaghan, ParticleKind, Particles, Simulation,
    SphConfig, Viscosity,
};
use std::f64::consts::PI;

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "sph/hydrostatic",
            description: "2D water column at rest in a wall tank: p = rho g (H - z)",
            run: hydrostatic,
        },
        Case {
            name: "sph/poiseuille",
            description: "plane Poiseuille start-up vs series solution (Morris, Fox & Zhu 1997)",
            run: poiseuille,
        },
        Case {
            name: "sph/couette",
            description: "plane Couette start-up vs series solution (Morris, Fox & Zhu 1997)",
            run: couette,
        },
        Case {
            name: "sph/dam_break",
            description: "2D dam break, front position vs Martin & Moyce (1952), n^2 = 2",
            run: dam_break,
        },
        Case {
            name: "sph/mass_conservation",
            description: "sloshing in a closed box: total mass exact, no particle leaks",
            run: mass_conservation,
        },
        Case {
            name: "sph/mirror",
            description: "symmetric collapse: half domain with a mirror plane equals the full one",
            run: mirror,
        },
        Case {
            name: "sph/poiseuille_3d",
            description: "3D plane Poiseuille (periodic in x and z), steady profile",
            run: poiseuille_3d,
        },
    ]
}

/// Number of wall layers covering the kernel support `2h`.
fn wall_layers(h: f64, dp: f64) -> usize {
    (2.0 * h / dp - 1e-9).ceil() as usize
}

// ---------------------------------------------------------------------------------------------
// Channel flows (Morris, Fox & Zhu 1997)
// ---------------------------------------------------------------------------------------------

/// Channel width L (m), kinematic viscosity nu (m^2/s), density (kg/m^3) of Morris et al.
const CH_L: f64 = 1.0e-3;
const CH_NU: f64 = 1.0e-6;
const CH_RHO: f64 = 1000.0;
/// Poiseuille body force F (m/s^2) and Couette plate speed v0 (m/s) of Morris et al.
const CH_F: f64 = 2.0e-4;
const CH_V0: f64 = 1.25e-5;

/// Plane Poiseuille start-up, walls at y = 0 and L (Morris et al. 1997 eq 21):
/// `u(y,t) = F/(2 nu) y (L - y) - sum_n 4 F L^2/(nu pi^3 (2n+1)^3) sin(pi y (2n+1)/L)
///           exp(-(2n+1)^2 pi^2 nu t / L^2)`.
pub fn poiseuille_series(y: f64, t: f64) -> f64 {
    let mut u = CH_F / (2.0 * CH_NU) * y * (CH_L - y);
    for n in 0..200 {
        let k = (2 * n + 1) as f64;
        u -= 4.0 * CH_F * CH_L * CH_L / (CH_NU * PI.powi(3) * k.powi(3))
            * (PI * y * k / CH_L).sin()
            * (-k * k * PI * PI * CH_NU * t / (CH_L * CH_L)).exp();
    }
    u
}

/// Plane Couette start-up, lower wall at rest, upper wall (y = L) at v0 (Morris et al. eq 22):
/// `u(y,t) = v0 y/L + sum_n 2 v0/(n pi) (-1)^n sin(n pi y/L) exp(-nu n^2 pi^2 t/L^2)`.
pub fn couette_series(y: f64, t: f64) -> f64 {
    let mut u = CH_V0 * y / CH_L;
    for n in 1..400 {
        let k = n as f64;
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        u += 2.0 * CH_V0 / (k * PI)
            * sign
            * (k * PI * y / CH_L).sin()
            * (-CH_NU * k * k * PI * PI * t / (CH_L * CH_L)).exp();
    }
    u
}

#[derive(Clone, Copy, PartialEq)]
enum Channel {
    Poiseuille,
    Couette,
}

/// Smoothing length over particle spacing used by the channel cases.
const CH_H_FACTOR: f64 = 1.3;

/// Builds the periodic 2D channel with `n` particles across; `corrected`: the kernel gradient
/// correction of the viscous terms ([`SphConfig::kernel_gradient_correction`]).
fn channel_2d(n: usize, kind: Channel, corrected: bool) -> Simulation<2> {
    let dp = CH_L / n as f64;
    let h = CH_H_FACTOR * dp;
    let nx = ((4.0 * 2.0 * h / dp).ceil() as usize).max(8);
    let lx = nx as f64 * dp;
    let layers = wall_layers(h, dp);
    let mut p = Particles::<2>::new();
    for j in 0..n {
        for i in 0..nx {
            let x = Vector2::new((i as f64 + 0.5) * dp, (j as f64 + 0.5) * dp);
            p.push(
                ParticleKind::Fluid,
                x,
                Vector2::zeros(),
                CH_RHO,
                CH_RHO * dp * dp,
                h,
            );
        }
    }
    let wall_top = if kind == Channel::Couette {
        Vector2::new(CH_V0, 0.0)
    } else {
        Vector2::zeros()
    };
    let t = layers as f64 * dp;
    crate::wall_block_2d(&mut p, 0.0, lx, -t, 0.0, dp, CH_RHO, h, Vector2::zeros());
    crate::wall_block_2d(&mut p, 0.0, lx, CH_L, CH_L + t, dp, CH_RHO, h, wall_top);
    let u_max = match kind {
        Channel::Poiseuille => CH_F * CH_L * CH_L / (8.0 * CH_NU),
        Channel::Couette => CH_V0,
    };
    let eos = Murnaghan::for_max_velocity(CH_RHO, 0.0, u_max, 10.0, 7.0).expect("valid EOS");
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::CubicSpline;
    c.viscosity = Viscosity::Newtonian { mu: CH_NU * CH_RHO };
    c.artificial_viscosity = ArtificialViscosity::none();
    c.xsph_epsilon = 0.0;
    if kind == Channel::Poiseuille {
        c.gravity = Vector2::new(CH_F, 0.0);
    }
    c.periodic = [Some((0.0, lx)), None];
    c.kernel_gradient_correction = corrected;
    Simulation::new(p, c).expect("valid channel scene")
}

/// L2 error of the fluid velocity profile against `exact(y, t)`, relative to the largest exact
/// velocity at that time; `t` is the time of the half-step velocities.
fn profile_error(sim: &Simulation<2>, t: f64, exact: fn(f64, f64) -> f64) -> (f64, f64) {
    let p = &sim.particles;
    let mut se = 0.0;
    let mut n = 0.0;
    let mut umax: f64 = 0.0;
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let y = p.position[i][1];
            let ue = exact(y, t);
            se += (p.velocity[i][0] - ue).powi(2) + p.velocity[i][1].powi(2);
            n += 1.0;
            umax = umax.max(ue.abs());
        }
    }
    ((se / n).sqrt() / umax, umax)
}

/// Runs the channel and returns (time, error, max exact speed) at each comparison time.
fn channel_errors(
    n: usize,
    kind: Channel,
    times: &[f64],
    corrected: bool,
) -> Result<Vec<(f64, f64, f64)>, String> {
    let mut sim = channel_2d(n, kind, corrected);
    let exact = match kind {
        Channel::Poiseuille => poiseuille_series,
        Channel::Couette => couette_series,
    };
    let mut out = Vec::new();
    let mut last_dt = 0.0;
    for &t in times {
        run_until(&mut sim, t, |_, dt| last_dt = dt)?;
        let t_vel = sim.time() - 0.5 * last_dt;
        let (e, umax) = profile_error(&sim, t_vel, exact);
        out.push((t_vel, e, umax));
    }
    Ok(out)
}

/// Mean over the comparison times of the L2 errors of one run.
fn mean_error(r: &[(f64, f64, f64)]) -> f64 {
    r.iter().map(|x| x.1).sum::<f64>() / r.len() as f64
}

/// Channel start-up at several resolutions with the kernel gradient correction of the viscous
/// terms (`corrected`; without it the lattice moment of the cubic spline at h = 1.3 dp leaves a
/// resolution-independent +1 % effective viscosity and the error stops falling at ~0.5 %).
/// Rows: the L2 error at each time at the finest resolution (2 %), and for each refinement the
/// ratio of the time-mean errors, which must be below 1 (observed order > 0).
fn channel_case(name: &str, kind: Channel, quick: bool, corrected: bool) -> Vec<Row> {
    let times = [0.0225, 0.045, 0.1125, 0.225, 1.0];
    // Quick: 10 and 20 particles across; full: 10, 20 and 40. Same 2 % tolerance (the
    // 20-across error is below 1 %; the even-odd decoupling of a nested gradient operator
    // gives 10-20 %).
    let (resolutions, tol): (&[usize], f64) = if quick {
        (&[10, 20], 0.02)
    } else {
        (&[10, 20, 40], 0.02)
    };
    let mut results = Vec::new();
    for &n in resolutions {
        match channel_errors(n, kind, &times, corrected) {
            Ok(r) => results.push((n, r)),
            Err(e) => return failed_row(name, "run", e),
        }
    }
    let (n_fine, fine) = results.last().expect("one resolution");
    let mut note = String::new();
    for (n, r) in &results {
        let e: Vec<String> = r.iter().map(|x| format!("{:.3}", 100.0 * x.1)).collect();
        note.push_str(&format!("{n} across: L2 errors (%) [{}]; ", e.join(", ")));
    }
    let mut ratio_rows = Vec::new();
    for w in results.windows(2) {
        let ((n0, r0), (n1, r1)) = (&w[0], &w[1]);
        let ln_n = ((*n1 as f64) / (*n0 as f64)).ln();
        let orders: Vec<String> = r0
            .iter()
            .zip(r1)
            .map(|(a, b)| format!("{:.2}", (a.1 / b.1).ln() / ln_n))
            .collect();
        let (e0, e1) = (mean_error(r0), mean_error(r1));
        let order = (e0 / e1).ln() / ln_n;
        note.push_str(&format!(
            "{n0} -> {n1} across: observed order per time [{}], of the mean error {:.3} % -> \
             {:.3} %: {order:.2}; ",
            orders.join(", "),
            100.0 * e0,
            100.0 * e1
        ));
        ratio_rows.push(Row::absolute(
            name,
            &format!(
                "mean L2 error ratio {n1}/{n0} across (observed order {order:.2}; < 1: falls \
                 with refinement)"
            ),
            0.0,
            e1 / e0,
            1.0,
        ));
    }
    let mut rows: Vec<Row> = fine
        .iter()
        .map(|&(t, e, umax)| {
            Row::with_error(
                name,
                &format!("L2 velocity error / max u at t = {t:.4} s ({n_fine} across)"),
                umax,
                umax * (1.0 + e),
                e,
                ErrorKind::Relative,
                tol,
            )
            .note(note.clone())
        })
        .collect();
    rows.extend(ratio_rows);
    rows
}

fn poiseuille(quick: bool) -> Vec<Row> {
    channel_case("sph/poiseuille", Channel::Poiseuille, quick, true)
}

fn couette(quick: bool) -> Vec<Row> {
    channel_case("sph/couette", Channel::Couette, quick, true)
}

/// 3D Poiseuille between plates y = 0, L (periodic in x and z): the start-up profile at t = 1 s
/// through the 3D code path.
fn poiseuille_3d(quick: bool) -> Vec<Row> {
    let name = "sph/poiseuille_3d";
    let n = if quick { 10 } else { 20 };
    let dp = CH_L / n as f64;
    let h = CH_H_FACTOR * dp;
    let nx = ((2.0 * 2.0 * h / dp).ceil() as usize).max(6);
    let lx = nx as f64 * dp;
    let layers = wall_layers(h, dp);
    let mut p = Particles::<3>::new();
    let m = CH_RHO * dp * dp * dp;
    for j in 0..(n + 2 * layers) {
        let y = (j as f64 + 0.5) * dp - layers as f64 * dp;
        let kind = if y > 0.0 && y < CH_L {
            ParticleKind::Fluid
        } else {
            ParticleKind::Wall
        };
        for k in 0..nx {
            for i in 0..nx {
                let x = Vector3::new((i as f64 + 0.5) * dp, y, (k as f64 + 0.5) * dp);
                p.push(kind, x, Vector3::zeros(), CH_RHO, m, h);
            }
        }
    }
    let u_max = CH_F * CH_L * CH_L / (8.0 * CH_NU);
    let eos = Murnaghan::for_max_velocity(CH_RHO, 0.0, u_max, 10.0, 7.0).expect("valid EOS");
    let mut c = SphConfig::new(eos);
    c.viscosity = Viscosity::Newtonian { mu: CH_NU * CH_RHO };
    c.artificial_viscosity = ArtificialViscosity::none();
    c.xsph_epsilon = 0.0;
    c.gravity = Vector3::new(CH_F, 0.0, 0.0);
    c.periodic = [Some((0.0, lx)), None, Some((0.0, lx))];
    c.kernel_gradient_correction = true;
    let mut sim = Simulation::new(p, c).expect("valid scene");
    let mut last_dt = 0.0;
    if let Err(e) = run_until(&mut sim, 1.0, |_, dt| last_dt = dt) {
        return failed_row(name, "run", e);
    }
    let t = sim.time() - 0.5 * last_dt;
    let p = &sim.particles;
    let (mut se, mut cnt, mut umax) = (0.0, 0.0, 0.0f64);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let ue = poiseuille_series(p.position[i][1], t);
            let u = p.velocity[i];
            se += (u[0] - ue).powi(2) + u[1].powi(2) + u[2].powi(2);
            cnt += 1.0;
            umax = umax.max(ue);
        }
    }
    let e = (se / cnt).sqrt() / umax;
    vec![Row::with_error(
        name,
        &format!("L2 velocity error / max u at t = {t:.3} s ({n} across)"),
        umax,
        umax * (1.0 + e),
        e,
        ErrorKind::Relative,
        0.02,
    )]
}

// ---------------------------------------------------------------------------------------------
// Free-surface cases
// ---------------------------------------------------------------------------------------------

const G: f64 = 9.81;
const WATER: f64 = 1000.0;

/// A 2D open (or closed) tank with inner floor y = 0 and inner side walls x = 0 and `width`,
/// walls up to `wall_height`; the fluid block `[fx0, fx0 + fw] x [0, fh]` on the lattice of
/// spacing `dp` with hydrostatic initial density `rho(y) = EOS^-1(rho0 g (fh - y))` and mass
/// `rho dp^2`.
#[allow(clippy::too_many_arguments)]
fn tank_2d(
    width: f64,
    wall_height: f64,
    fx0: f64,
    fw: f64,
    fh: f64,
    dp: f64,
    h: f64,
    eos: &Murnaghan,
    closed: bool,
) -> Particles<2> {
    let mut p = Particles::<2>::new();
    let nfx = (fw / dp).round() as usize;
    let nfy = (fh / dp).round() as usize;
    for j in 0..nfy {
        for i in 0..nfx {
            let y = (j as f64 + 0.5) * dp;
            let x = fx0 + (i as f64 + 0.5) * dp;
            let rho = eos.density(eos.p0 + WATER * G * (fh - y));
            let pos = Vector2::new(x, y);
            p.push(
                ParticleKind::Fluid,
                pos,
                Vector2::zeros(),
                rho,
                rho * dp * dp,
                h,
            );
        }
    }
    let t = wall_layers(h, dp) as f64 * dp;
    let z = Vector2::zeros();
    crate::wall_block_2d(&mut p, -t, width + t, -t, 0.0, dp, WATER, h, z);
    crate::wall_block_2d(&mut p, -t, 0.0, 0.0, wall_height, dp, WATER, h, z);
    crate::wall_block_2d(&mut p, width, width + t, 0.0, wall_height, dp, WATER, h, z);
    if closed {
        crate::wall_block_2d(
            &mut p,
            -t,
            width + t,
            wall_height,
            wall_height + t,
            dp,
            WATER,
            h,
            z,
        );
    }
    p
}

fn hydrostatic(quick: bool) -> Vec<Row> {
    let name = "sph/hydrostatic";
    let height = 0.4;
    let width = 0.2;
    let n = if quick { 20 } else { 40 };
    let dp = height / n as f64;
    // Wendland C2 at h = 2 dp: its lattice moment sum_b V_b x_b dW/dx is within 0.1 % of 1,
    // so the discrete pressure gradient balances rho g with the exact slope (at h = 1.3 dp the
    // moment is 0.974 and the settled pressure is 2.7 % too steep).
    let h = 2.0 * dp;
    let c0_over = (2.0 * G * height).sqrt();
    let eos = Murnaghan::for_max_velocity(WATER, 0.0, c0_over, 10.0, 7.0).expect("EOS");
    let p = tank_2d(
        width,
        height + 4.0 * dp,
        0.0,
        width,
        height,
        dp,
        h,
        &eos,
        false,
    );
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.gravity = Vector2::new(0.0, -G);
    c.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
    let mut sim = Simulation::new(p, c).expect("valid tank");
    let top0 = top_of_fluid(&sim);
    // Settle (sqrt(H/g) = 0.2 s, H/c = 0.014 s), then average each particle's pressure and
    // height over the last quarter of the run (residual acoustic and sloshing oscillations).
    let t_end = if quick { 1.0 } else { 2.0 };
    let t_avg = 0.75 * t_end;
    if let Err(e) = run_until(&mut sim, t_avg, |_, _| {}) {
        return failed_row(name, "run", e);
    }
    let top_mid = top_of_fluid(&sim);
    let np = sim.particles.len();
    let mut mean_p = vec![0.0; np];
    let mut mean_y = vec![0.0; np];
    let mut samples = 0.0;
    // Ids are the insertion indices: accumulate by id (the store is reordered).
    if let Err(e) = run_until(&mut sim, t_end, |s, _| {
        let p = &s.particles;
        for i in 0..p.len() {
            let id = p.id[i] as usize;
            mean_p[id] += p.pressure[i];
            mean_y[id] += p.position[i][1];
        }
        samples += 1.0;
    }) {
        return failed_row(name, "run", e);
    }
    let top = top_of_fluid(&sim);
    // Pressure vs rho0 g (H - z) with H the free surface: top particle + dp/2.
    let surface = top + 0.5 * dp;
    let p = &sim.particles;
    let (mut se, mut cnt) = (0.0, 0.0);
    let scale = WATER * G * height;
    let (mut bottom_sph, mut bottom_n) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let id = p.id[i] as usize;
            let (pm, y) = (mean_p[id] / samples, mean_y[id] / samples);
            se += (pm - WATER * G * (surface - y)).powi(2);
            cnt += 1.0;
            if y < dp {
                bottom_sph += pm;
                bottom_n += 1.0;
            }
        }
    }
    let e = (se / cnt).sqrt() / scale;
    let bottom_ref = WATER * G * (surface - 0.5 * dp);
    let bottom = bottom_sph / bottom_n;
    let d = sim.diagnostics();
    vec![
        Row::with_error(
            name,
            &format!(
                "L2 error of time-averaged pressure / (rho g H), {t_avg}-{t_end} s ({n} particles deep)"
            ),
            scale,
            scale * (1.0 + e),
            e,
            ErrorKind::Relative,
            0.02,
        )
        .note(format!(
            "bottom fluid row: {bottom:.1} Pa vs rho g (H - z) = {bottom_ref:.1} Pa ({:+.2} %)",
            100.0 * (bottom - bottom_ref) / bottom_ref
        )),
        Row::absolute(
            name,
            "free-surface drift between 0.75 t_end and t_end (m)",
            top_mid,
            top,
            0.1 * dp,
        )
        .note(format!(
            "top particle at t=0: {top0:.5} m, 0.75 t_end: {top_mid:.5} m, t_end: {top:.5} m; dp = {dp} m; max speed at end {:.2e} m/s",
            d.max_speed
        )),
    ]
}

fn top_of_fluid(sim: &Simulation<2>) -> f64 {
    let p = &sim.particles;
    (0..p.len())
        .filter(|&i| p.kind[i] == ParticleKind::Fluid)
        .map(|i| p.position[i][1])
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Time-origin correction of the Martin & Moyce clock (dimensionless T): the experiment's
/// release is not instantaneous, and the simulation is compared at `T - 0.175` (the correction
/// applied by the Lethe CFD code to the same data, chaos-polymtl/lethe,
/// examples/multiphysics/dam-break/dam-break-2d.py, `time_correction = 0.175`).
pub const GATE_TIME_CORRECTION: f64 = 0.175;

/// Martin & Moyce (1952), n^2 = 2: (T = t sqrt(2g/a), Z = x/a).
pub const MARTIN_MOYCE: [(f64, f64); 4] = [
    (1.212, 1.443),
    (1.602, 1.884),
    (2.283, 2.689),
    (2.950, 3.728),
];

/// Settings of one Martin & Moyce dam-break run (column a x 2a in a tank 5a x 2.5a).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DamBreak {
    /// Particles across the column width a.
    pub n: usize,
    /// Smoothing length over spacing h / dp.
    pub h_ratio: f64,
    pub kernel: KernelKind,
    /// Artificial viscosity alpha.
    pub alpha: f64,
    /// Dynamic viscosity (Pa s); 0: inviscid.
    pub mu: f64,
    /// Reference sound speed over the Ritter front speed `sqrt(2 g 2a)` (paper 3.3: >= 10).
    pub sound_factor: f64,
}

/// Front histories `(T, Z)` of one dam-break run, one per front definition.
#[derive(Debug, Clone, Default)]
pub(crate) struct FrontHistory {
    /// Leading fluid particle (+ dp/2), any particle.
    pub tip: Vec<(f64, f64)>,
    /// Surge leading edge: walking from the wall x = 0 in windows of 3 dp, the right edge of the
    /// last window (contiguous run) whose fluid depth, particle area / window width, is at least
    /// 2/3 dp (at least two particles in the window): detached spray excluded.
    pub contiguous: Vec<(f64, f64)>,
    /// Same with a depth of at least 5/3 dp (five particles): film thicker than one particle
    /// layer (1 dp thin-film threshold).
    pub film2: Vec<(f64, f64)>,
    pub escaped: usize,
    pub steps: u64,
}

/// Column width a of the dam break (m) and the water properties.
const DB_A: f64 = 0.1;

pub(crate) fn dam_break_run(d: &DamBreak, t_end_scaled: f64) -> Result<FrontHistory, String> {
    let a = DB_A;
    let dp = a / d.n as f64;
    let h = d.h_ratio * dp;
    let eos =
        Murnaghan::for_max_velocity(WATER, 0.0, (2.0 * G * 2.0 * a).sqrt(), d.sound_factor, 7.0)
            .map_err(|e| e.to_string())?;
    let p = tank_2d(5.0 * a, 2.5 * a, 0.0, a, 2.0 * a, dp, h, &eos, false);
    let mut c = SphConfig::new(eos);
    c.kernel = d.kernel;
    c.gravity = Vector2::new(0.0, -G);
    c.artificial_viscosity = ArtificialViscosity::new(d.alpha, 0.0);
    if d.mu > 0.0 {
        c.viscosity = Viscosity::Newtonian { mu: d.mu };
    }
    c.domain = Some((
        Vector2::new(-0.1 * a, -0.1 * a),
        Vector2::new(5.1 * a, 3.0 * a),
    ));
    let mut sim = Simulation::new(p, c).map_err(|e| e.to_string())?;
    let t_scale = (a / (2.0 * G)).sqrt();
    let t_end = t_end_scaled * t_scale;
    let mut f = FrontHistory {
        tip: vec![(0.0, 1.0)],
        contiguous: vec![(0.0, 1.0)],
        film2: vec![(0.0, 1.0)],
        ..Default::default()
    };
    let ncol = (5.0 * a / dp).ceil() as usize + 1;
    let mut count = vec![0usize; ncol];
    run_until(&mut sim, t_end, |s, _| {
        let p = &s.particles;
        let mut tip = f64::NEG_INFINITY;
        count.iter_mut().for_each(|c| *c = 0);
        for i in 0..p.len() {
            if p.kind[i] != ParticleKind::Fluid {
                continue;
            }
            let x = p.position[i];
            tip = tip.max(x[0]);
            if x[0] >= 0.0 {
                let k = ((x[0] / dp) as usize).min(ncol - 1);
                count[k] += 1;
            }
        }
        // Windows of 3 columns: the first (from the wall) holding fewer than `min` particles.
        let edge = |min: usize| {
            let k = (0..ncol - 2)
                .position(|k| count[k] + count[k + 1] + count[k + 2] < min)
                .unwrap_or(ncol - 3);
            // Its left edge plus the particles it still holds, as a depth-weighted length.
            let held = count[k] + count[k + 1] + count[k + 2];
            (k as f64 + held as f64 / min as f64) * dp / a
        };
        let t = s.time() / t_scale;
        f.tip.push((t, (tip + 0.5 * dp) / a));
        f.contiguous.push((t, edge(2)));
        f.film2.push((t, edge(5)));
    })?;
    f.escaped = sim.diagnostics().escaped_particles;
    f.steps = sim.step_count();
    Ok(f)
}

/// Signed errors (%) of a front history against the Martin & Moyce points, the simulation read
/// at `T - shift`.
fn dam_break_errors(history: &[(f64, f64)], shift: f64) -> Vec<f64> {
    MARTIN_MOYCE
        .iter()
        .map(|&(t, z)| 100.0 * (interpolate(history, t - shift) - z) / z)
        .collect()
}

fn format_errors(e: &[f64]) -> String {
    e.iter()
        .map(|x| format!("{x:+.1}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Martin & Moyce dam break. The compared front is the leading fluid particle (+ dp/2) read at
/// `T - GATE_TIME_CORRECTION` (the experiment's release time); the note prints, for every run,
/// the signed errors without that correction and for two surge-edge definitions that ignore
/// spray and the one-particle film. Quick: 25 particles across the column; full: 25 and 50
/// (the rows use the finest).
fn dam_break(quick: bool) -> Vec<Row> {
    let name = "sph/dam_break";
    let resolutions: &[usize] = if quick { &[25] } else { &[25, 50] };
    let mut note = String::from("signed errors (%) at T = 1.212, 1.602, 2.283, 2.950; ");
    let mut last = None;
    for &n in resolutions {
        let d = DamBreak {
            n,
            h_ratio: 1.3,
            kernel: KernelKind::WendlandC2,
            alpha: 0.05,
            mu: 0.0,
            sound_factor: 10.0,
        };
        let f = match dam_break_run(&d, 3.05) {
            Ok(f) => f,
            Err(e) => return failed_row(name, "run", e),
        };
        let c = GATE_TIME_CORRECTION;
        note.push_str(&format!(
            "{n} across: leading particle at T - {c}: [{}], at T (no release correction): [{}]; \
             surge edge (depth >= 2/3 dp) at T - {c}: [{}], at T: [{}]; \
             film thicker than 1 dp at T - {c}: [{}], at T: [{}]; ",
            format_errors(&dam_break_errors(&f.tip, c)),
            format_errors(&dam_break_errors(&f.tip, 0.0)),
            format_errors(&dam_break_errors(&f.contiguous, c)),
            format_errors(&dam_break_errors(&f.contiguous, 0.0)),
            format_errors(&dam_break_errors(&f.film2, c)),
            format_errors(&dam_break_errors(&f.film2, 0.0)),
        ));
        last = Some(f);
    }
    let f = last.expect("one resolution");
    let mut rows: Vec<Row> = MARTIN_MOYCE
        .iter()
        .enumerate()
        .map(|(k, &(t, z))| {
            let zs = interpolate(&f.tip, t - GATE_TIME_CORRECTION);
            Row::relative(
                name,
                &format!("front Z = x/a at T = {t} (simulation at T - {GATE_TIME_CORRECTION})"),
                z,
                zs,
                0.10,
            )
            .note(if k == 0 {
                note.clone()
            } else {
                "see the note of T = 1.212".to_string()
            })
        })
        .collect();
    rows.push(Row::absolute(
        name,
        "escaped fluid particles",
        0.0,
        f.escaped as f64,
        0.0,
    ));
    rows
}

fn interpolate(h: &[(f64, f64)], t: f64) -> f64 {
    for w in h.windows(2) {
        if w[1].0 >= t {
            let s = (t - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + s * (w[1].1 - w[0].1);
        }
    }
    f64::NAN
}

fn mass_conservation(quick: bool) -> Vec<Row> {
    let name = "sph/mass_conservation";
    let a = 0.1;
    let n = if quick { 16 } else { 32 };
    let dp = a / n as f64;
    let h = 1.3 * dp;
    // Largest speed: the Ritter front speed 2 sqrt(g H0) of the collapsing column.
    let u_max = 2.0 * (G * 2.0 * a).sqrt();
    let eos = Murnaghan::for_max_velocity(WATER, 0.0, u_max, 10.0, 7.0).expect("EOS");
    let width = 2.0 * a;
    let height = 2.5 * a;
    let p = tank_2d(width, height, 0.0, a, 2.0 * a, dp, h, &eos, true);
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::CubicSpline;
    c.gravity = Vector2::new(0.0, -G);
    c.artificial_viscosity = ArtificialViscosity::new(0.05, 0.0);
    // A fluid particle beyond the outer face of the wall layers has leaked out of the box; the
    // deepest excursion beyond the inner face is reported in the note.
    let e = wall_layers(h, dp) as f64 * dp;
    c.domain = Some((Vector2::new(-e, -e), Vector2::new(width + e, height + e)));
    let mut sim = Simulation::new(p, c).expect("valid box");
    let m0 = sim.diagnostics().fluid_mass;
    let t_end = if quick { 0.3 } else { 1.0 };
    let mut max_escaped = 0usize;
    let mut max_pen: f64 = 0.0;
    let mut pen_at = (0.0, 0.0, 0.0);
    if let Err(e) = run_until(&mut sim, t_end, |s, _| {
        max_escaped = max_escaped.max(s.diagnostics().escaped_particles);
        let p = &s.particles;
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid {
                let x = p.position[i];
                let pen = (-x[0]).max(x[0] - width).max(-x[1]).max(x[1] - height);
                if pen > max_pen {
                    max_pen = pen;
                    pen_at = (x[0], x[1], s.time());
                }
            }
        }
    }) {
        return failed_row(name, "run", e);
    }
    let d = sim.diagnostics();
    vec![
        Row::relative(name, "total fluid mass (kg/m)", m0, d.fluid_mass, 1e-12),
        Row::absolute(
            name,
            "fluid particles beyond the outer wall face (max over steps)",
            0.0,
            max_escaped as f64,
            0.0,
        )
        .note(format!(
            "{} steps to t = {t_end} s; deepest excursion beyond the inner wall face {:.3} dp at ({:.4}, {:.4}) m, t = {:.4} s",
            sim.step_count(),
            max_pen / dp,
            pen_at.0,
            pen_at.1,
            pen_at.2
        )),
    ]
}

/// A column collapsing symmetrically in the middle of a tank, full width vs the right half with
/// a mirror plane x = 0: every particle of the half run must match its twin.
fn mirror(quick: bool) -> Vec<Row> {
    let name = "sph/mirror";
    let a = 0.05;
    let n = if quick { 10 } else { 20 };
    let dp = a / n as f64;
    let h = 1.3 * dp;
    let eos =
        Murnaghan::for_max_velocity(WATER, 0.0, (2.0 * G * a).sqrt(), 10.0, 7.0).expect("EOS");
    // Full: tank [-2a, 2a], column [-a/2, a/2] x [0, a]. Half: [0, 2a] with mirror at x = 0.
    let full = tank_2d(4.0 * a, 1.5 * a, 1.5 * a, a, a, dp, h, &eos, false);
    let shift = |mut p: Particles<2>| {
        for x in &mut p.position {
            x[0] -= 2.0 * a;
        }
        p
    };
    let full = shift(full);
    let mut half = Particles::<2>::new();
    for i in 0..full.len() {
        if full.position[i][0] > 0.0 {
            half.push(
                full.kind[i],
                full.position[i],
                full.velocity[i],
                full.density[i],
                full.mass[i],
                full.smoothing_length[i],
            );
        }
    }
    let mut c = SphConfig::new(eos);
    c.gravity = Vector2::new(0.0, -G);
    c.viscosity = Viscosity::Newtonian { mu: 1e-3 };
    c.artificial_viscosity = ArtificialViscosity::new(0.05, 0.0);
    let mut c_half = c.clone();
    c_half.mirror_planes = vec![MirrorPlane {
        point: Vector2::zeros(),
        normal: Vector2::new(1.0, 0.0),
    }];
    let steps = if quick { 300 } else { 1000 };
    let mut sf = Simulation::new(full, c).expect("full scene");
    let mut sh = Simulation::new(half, c_half).expect("half scene");
    for _ in 0..steps {
        if let Err(e) = sf.step() {
            return failed_row(name, "full run", e.to_string());
        }
        if let Err(e) = sh.step() {
            return failed_row(name, "half run", e.to_string());
        }
    }
    // Match twins through the stable ids: the half store holds the full store's right-half
    // particles in the same order, so match by position at t = 0 recorded via id order.
    let pos_by_id = |s: &Simulation<2>| {
        let p = &s.particles;
        let mut v: Vec<(u32, Vector2<f64>, Vector2<f64>, ParticleKind)> = (0..p.len())
            .map(|i| (p.id[i], p.position[i], p.velocity[i], p.kind[i]))
            .collect();
        v.sort_by_key(|x| x.0);
        v
    };
    let f = pos_by_id(&sf);
    let hf = pos_by_id(&sh);
    // Right-half particles of the full run, in id order = order of the half run's ids.
    let right: Vec<_> = {
        let init = shift(tank_2d(4.0 * a, 1.5 * a, 1.5 * a, a, a, dp, h, &eos, false));
        (0..init.len())
            .filter(|&i| init.position[i][0] > 0.0)
            .collect()
    };
    let mut max_dx: f64 = 0.0;
    let mut max_du: f64 = 0.0;
    let mut umax: f64 = 0.0;
    for (k, &i) in right.iter().enumerate() {
        if f[i].3 != ParticleKind::Fluid {
            continue;
        }
        max_dx = max_dx.max((f[i].1 - hf[k].1).norm());
        max_du = max_du.max((f[i].2 - hf[k].2).norm());
        umax = umax.max(f[i].2.norm());
    }
    vec![
        Row::absolute(
            name,
            "max position difference / dp, full vs mirrored half",
            0.0,
            max_dx / dp,
            1e-8,
        ),
        Row::absolute(
            name,
            "max velocity difference / max speed",
            0.0,
            max_du / umax,
            1e-8,
        )
        .note(format!(
            "{steps} steps to t = {:.4} s, max speed {umax:.3} m/s",
            sf.time()
        )),
    ]
}

#[cfg(test)]
mod dam_break_study {
    use super::*;

    fn errors(h: &[(f64, f64)]) -> String {
        format!(
            "{} | shifted {}",
            errors_at(h, 0.0),
            errors_at(h, GATE_TIME_CORRECTION)
        )
    }

    fn errors_at(h: &[(f64, f64)], shift: f64) -> String {
        [(0.849, 1.245)]
            .iter()
            .chain(MARTIN_MOYCE.iter())
            .chain([(3.598, 4.528)].iter())
            .map(|&(t, z)| format!("{:+6.1}", 100.0 * (interpolate(h, t - shift) - z) / z))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Study of the front error (run with `--ignored --nocapture`): one line per setting, the
    /// signed errors (%) at T = 0.849, 1.212, 1.602, 2.283, 2.950, 3.598 for each front
    /// definition.
    #[test]
    #[ignore = "study"]
    fn study() {
        let spec = std::env::var("DB_STUDY").unwrap_or_else(|_| "25,1.3,w,0.05,0".into());
        for item in spec.split(';') {
            let v: Vec<&str> = item.split(',').collect();
            let d = DamBreak {
                n: v[0].parse().unwrap(),
                h_ratio: v[1].parse().unwrap(),
                kernel: if v[2] == "w" {
                    KernelKind::WendlandC2
                } else {
                    KernelKind::CubicSpline
                },
                alpha: v[3].parse().unwrap(),
                mu: v[4].parse().unwrap(),
                sound_factor: v.get(5).map_or(10.0, |x| x.parse().unwrap()),
            };
            let clock = std::time::Instant::now();
            let f = dam_break_run(&d, 3.7).unwrap();
            println!(
                "{d:?} steps {} escaped {} ({:.0} s)\n  tip        {}\n  contiguous {}\n  film2      {}",
                f.steps,
                f.escaped,
                clock.elapsed().as_secs_f64(),
                errors(&f.tip),
                errors(&f.contiguous),
                errors(&f.film2)
            );
        }
    }
}

#[cfg(test)]
mod channel_study {
    use super::*;
    use sph::{ViscousOperator, WallVelocity};

    fn env(k: &str, d: &str) -> String {
        std::env::var(k).unwrap_or_else(|_| d.into())
    }

    /// Least-squares quadratic `u = c0 + c1 y + c2 y^2` through the points.
    fn fit_quadratic(pts: &[(f64, f64)]) -> [f64; 3] {
        let mut a = nalgebra::Matrix3::<f64>::zeros();
        let mut r = nalgebra::Vector3::<f64>::zeros();
        for &(y, u) in pts {
            let v = nalgebra::Vector3::new(1.0, y / CH_L, (y / CH_L).powi(2));
            a += v * v.transpose();
            r += v * u;
        }
        let c = a.lu().solve(&r).expect("fit");
        [c[0], c[1] / CH_L, c[2] / (CH_L * CH_L)]
    }

    /// README table rows (format of `resinflow validate`) of the cases named in CH_CASES
    /// (comma-separated), quick unless CH_FULL=1 (run with `--ignored --nocapture`).
    #[test]
    #[ignore = "study"]
    fn readme_rows() {
        let names = env("CH_CASES", "sph/poiseuille,sph/couette,sph/poiseuille_3d");
        let quick = env("CH_FULL", "0") != "1";
        for c in crate::all_cases() {
            if !names.split(',').any(|n| n == c.name) {
                continue;
            }
            for r in (c.run)(quick) {
                let (e, t) = match r.kind {
                    ErrorKind::Relative => (
                        format!("{:.3} %", 100.0 * r.error),
                        format!("{:.3} %", 100.0 * r.tolerance),
                    ),
                    ErrorKind::Absolute => {
                        (format!("{:.3e}", r.error), format!("{:.3e}", r.tolerance))
                    }
                };
                println!(
                    "ROW {:<28} {:<44} {:>13.6e} {:>13.6e} {:>11} {:>11}  {}",
                    r.case,
                    r.quantity,
                    r.reference,
                    r.result,
                    e,
                    t,
                    if r.passed() { "PASS" } else { "FAIL" }
                );
                if !r.note.is_empty() {
                    println!("NOTE {}: {}", r.quantity, r.note);
                }
            }
        }
    }

    /// Full-mode start-up rows with and without the kernel gradient correction (run with
    /// `--ignored --nocapture`).
    #[test]
    #[ignore = "study"]
    fn start_up_rows() {
        for corrected in [false, true] {
            for (name, kind) in [
                ("poiseuille", Channel::Poiseuille),
                ("couette", Channel::Couette),
            ] {
                for r in channel_case(name, kind, false, corrected) {
                    println!(
                        "corrected {corrected} {name}: {} error {:.4e} tol {:.1e}",
                        r.quantity, r.error, r.tolerance
                    );
                }
                let r = channel_case(name, kind, true, corrected);
                println!("   note: {}", r[0].note);
            }
        }
    }

    /// Steady Poiseuille study (run with `--ignored --nocapture`): CH_N resolutions, CH_T end
    /// time, CH_WALL adami|morris|curv, CH_OP stress|laplacian.
    #[test]
    #[ignore = "study"]
    fn poiseuille_steady() {
        let ns: Vec<usize> = env("CH_N", "10,20,40")
            .split(',')
            .map(|x| x.parse().unwrap())
            .collect();
        let t_end: f64 = env("CH_T", "1.0").parse().unwrap();
        for n in ns {
            let clock = std::time::Instant::now();
            let mut sim = channel_2d(n, Channel::Poiseuille, env("CH_KGC", "0") == "1");
            match env("CH_WALL", "adami").as_str() {
                "morris" => sim.config.wall_velocity = WallVelocity::Morris { max_ratio: 3.0 },
                "curv" => {
                    sim.config.wall_velocity = WallVelocity::Morris { max_ratio: 3.0 };
                    sim.config.wall_curvature_correction = true;
                }
                _ => {}
            }
            if env("CH_OP", "stress") == "laplacian" {
                sim.config.viscous_operator = ViscousOperator::MorrisLaplacian;
            }
            let mut last_dt = 0.0;
            let mut max_drho: f64 = 0.0;
            run_until(&mut sim, t_end, |s, dt| {
                last_dt = dt;
                let p = &s.particles;
                for i in 0..p.len() {
                    if p.kind[i] == ParticleKind::Fluid {
                        max_drho = max_drho.max((p.density[i] / CH_RHO - 1.0).abs());
                    }
                }
            })
            .unwrap();
            let t = sim.time() - 0.5 * last_dt;
            let (e, umax) = profile_error(&sim, t, poiseuille_series);
            let p = &sim.particles;
            let mut pts = Vec::new();
            let (mut su, mut sue, mut svy2, mut sdy2) = (0.0, 0.0, 0.0, 0.0);
            let dp = CH_L / n as f64;
            let mut layer = vec![(0.0, 0.0, 0.0); n];
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Fluid {
                    let y = p.position[i][1];
                    let u = p.velocity[i][0];
                    pts.push((y, u));
                    su += u;
                    sue += poiseuille_series(y, t);
                    svy2 += p.velocity[i][1].powi(2);
                    let j = ((y / dp).floor().max(0.0) as usize).min(n - 1);
                    sdy2 += (y - (j as f64 + 0.5) * dp).powi(2);
                    layer[j].0 += u;
                    layer[j].1 += poiseuille_series(y, t);
                    layer[j].2 += 1.0;
                }
            }
            let cnt = pts.len() as f64;
            let c = fit_quadratic(&pts);
            let nu_eff = -CH_F / (2.0 * c[2]);
            let disc = (c[1] * c[1] - 4.0 * c[2] * c[0]).sqrt();
            let (y0, y1) = ((-c[1] + disc) / (2.0 * c[2]), (-c[1] - disc) / (2.0 * c[2]));
            let fit_rms = (pts
                .iter()
                .map(|&(y, u)| (u - (c[0] + c[1] * y + c[2] * y * y)).powi(2))
                .sum::<f64>()
                / cnt)
                .sqrt();
            println!(
                "n {n}: t {t:.4} steps {} dt {last_dt:.3e} ({:.0} s) L2 {:.4} % | mean u err {:+.4} % of mean | fit: nu_eff/nu - 1 {:+.4} %, walls at {:+.4} dp, {:+.4} dp (L + ...), fit rms {:.4} % | rms u_y {:.2e} of umax | rms y-offset {:.3} dp | max |rho/rho0-1| {:.2e} c0 {:.3e}",
                sim.step_count(),
                clock.elapsed().as_secs_f64(),
                100.0 * e,
                100.0 * (su - sue) / sue,
                100.0 * (nu_eff / CH_NU - 1.0),
                y0.min(y1) / dp,
                (y0.max(y1) - CH_L) / dp,
                100.0 * fit_rms / umax,
                (svy2 / cnt).sqrt() / umax,
                (sdy2 / cnt).sqrt() / dp,
                max_drho,
                sim.config.eos.sound_speed(CH_RHO),
            );
            let show: Vec<String> = layer
                .iter()
                .take(4)
                .map(|l| format!("{:+.3} %", 100.0 * (l.0 - l.1) / l.1))
                .collect();
            println!("   first layers: u/u_exact - 1 = {}", show.join(", "));
        }
    }
}
