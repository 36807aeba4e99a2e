//! Verification cases of the wall particles under strongly compressed resin (issue 3 item 9:
//! case 5.1 with a soft EOS packs the resin at the gates to twice its rest density and, with
//! fixed wall masses, it leaked through the walls).

use crate::{failed_row, run_until, Case, ErrorKind, Row};
use nalgebra::Vector2;
use sph::{
    ArtificialViscosity, KernelKind, Murnaghan, ParticleKind, Particles, Simulation, SphConfig,
};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "sph/compressed_column",
            description: "soft-EOS column at rest on a wall, rho/rho0 = 2 at the wall: no particle crosses, p and height vs the integrated eq 15",
            run: compressed_column,
        },
        Case {
            name: "sph/wall_passage",
            description: "soft resin filling 3-dp passages around a box insert (case 5.1's clumps): no particle denser than eq 15 at the injection pressure, none beyond the walls",
            run: wall_passage,
        },
    ]
}

/// What one run of [`wall_passage_run`] measured.
struct PassageResult {
    /// Largest intrinsic density `eta / phi` of a fluid particle over the run, over rho0.
    max_density: f64,
    /// Eq 15 density at the largest injection pressure of the run, over rho0.
    gate_density: f64,
    /// Largest injection pressure (Pa) and the time of the largest density (s).
    max_inlet_pressure: f64,
    at: f64,
    /// Fluid particles beyond the walls after the last step; velocity and position corrections
    /// of the wall guard.
    outside: usize,
    /// Fluid particles outside the cavity at the end, gates included (resin pushed back into
    /// the gate behind its exit face).
    outside_cavity: usize,
    /// Smallest `eta_a / sum_b m_b W_ab` (density over the kernel sum of its neighbours and
    /// walls, self included) of a fluid particle with a wall particle in its support, at the
    /// end: 1 where eq 23 keeps the density on the packing (about 0.96 for Wendland C2 at
    /// h = 1.3 dp on a lattice, its lattice moment).
    min_packing: f64,
    corrections: (usize, usize),
    /// Time step at the start and the end (s); steps.
    dt: (f64, f64),
    steps: usize,
}

/// A small mould of case 5.1's kind, built by the filling-deck path: a 0.12 x 0.06 m cavity
/// with a 30 x 30 mm box insert leaving 15 mm (3 dp) passages above and below it, a 30 mm gate
/// on the left side (0.05 m/s into phi = 0.5, K = 1e-10 m^2, mu = 1e-3 Pa s, as 5.1), the vent
/// on the right side, dp = 5 mm, Wendland C2 at h = 1.3 dp, XSPH 0.3, artificial viscosity 0.1
/// and the soft EOS of 5.1's item-9 runs at c0 = 10 max|u| = 1 m/s (B = 143 Pa,
/// `min_pressure = 0`): the Darcy injection pressure (tens of kPa) compresses the resin to
/// twice its rest density at the gate. `extra`: deck lines added to `[solver]`.
fn wall_passage_run(t_end: f64, extra: &str) -> Result<PassageResult, String> {
    let deck = format!(
        r#"
[case]
name = "wall_passage"
dimension = 2
end_time = 10.0

[solver]
dp = 0.005
h_factor = 1.3
kernel = "wendland_c2"
cfl = 0.2
xsph = 0.3
{extra}

[fluid]
density = 1000.0
viscosity = 0.001

[fluid.eos]
gamma = 7.0
max_velocity = 0.1
sound_speed_factor = 10
min_pressure = 0.0

[fluid.artificial_viscosity]
alpha = 0.1

[mould]
outline = [[0.0, 0.0], [0.12, 0.0], [0.12, 0.06], [0.0, 0.06]]
inserts = [{{ type = "box", min = [0.05, 0.015], max = [0.08, 0.045] }}]
thickness = 0.004

[[preform]]
name = "mat"
shape = {{ type = "box", min = [0.0, 0.0], max = [0.12, 0.06] }}
porosity = 0.5
permeability = {{ k = 1e-10 }}

[[inlet]]
name = "left"
segment = [[0.0, 0.015], [0.0, 0.045]]
velocity = 0.05

[[vent]]
name = "vent"
segment = [[0.12, 0.0], [0.12, 0.06]]
"#
    );
    let loaded = case::parse(std::path::Path::new("<sph/wall_passage>"), &deck, &[])
        .map_err(|e| e.to_string())?;
    let scene = match case::scene::build_with(&loaded, &case::BuildOptions::default())
        .map_err(|e| e.to_string())?
    {
        case::Scene::Sph2(s) => s,
        _ => return Err("the passage deck did not build a 2D SPH scene".into()),
    };
    let eos = scene.config.eos;
    let mut sim = Simulation::new(scene.particles, scene.config).map_err(|e| e.to_string())?;
    let (mut max_density, mut at, mut p_in_max) = (0.0f64, 0.0, 0.0f64);
    let (mut dt0, mut dt_end, mut steps) = (f64::NAN, f64::NAN, 0usize);
    run_until(&mut sim, t_end, |s, dt| {
        steps += 1;
        if dt0.is_nan() {
            dt0 = dt;
        }
        dt_end = dt;
        let p = &s.particles;
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid {
                let r = p.density[i] / p.porosity[i] / RHO0;
                if r > max_density {
                    (max_density, at) = (r, s.time());
                }
            }
        }
        let p_in = s.inlet_pressures()[0];
        if p_in.is_finite() {
            p_in_max = p_in_max.max(p_in);
        }
    })?;
    let d = sim.diagnostics();
    let p = &sim.particles;
    let kernel = sph::WendlandC2;
    let mut min_packing = f64::INFINITY;
    let mut outside_cavity = 0;
    for a in 0..p.len() {
        if p.kind[a] != ParticleKind::Fluid {
            continue;
        }
        let x = p.position[a];
        if x[0] < 0.0 || x[0] > 0.12 || x[1] < 0.0 || x[1] > 0.06 {
            outside_cavity += 1;
        }
        let (mut sum, mut wall) = (0.0, false);
        for b in 0..p.len() {
            let r = (p.position[b] - x).norm();
            let h = 0.5 * (p.smoothing_length[a] + p.smoothing_length[b]);
            if r < 2.0 * h {
                sum += p.mass[b] * sph::Kernel::<2>::value(&kernel, r, h);
                wall |= p.kind[b] == ParticleKind::Wall;
            }
        }
        if wall {
            min_packing = min_packing.min(p.density[a] / sum);
        }
    }
    Ok(PassageResult {
        max_density,
        gate_density: eos.density(p_in_max) / RHO0,
        max_inlet_pressure: p_in_max,
        at,
        outside: d.outside_walls,
        outside_cavity,
        min_packing,
        corrections: (d.wall_velocity_corrections, d.wall_corrections),
        dt: (dt0, dt_end),
        steps,
    })
}

/// Case 5.1's clumps in a small mould (issue 3 item 9): in a Darcy fill the resin is densest at
/// the gate, where the pressure is highest, so no fluid particle should be denser than eq 15
/// at the injection pressure. The row compares the densest particle of the run with that
/// density (5 %: the inlet pressure is a mean over the fluid within 2h of the gate, and a 5 %
/// density excess is already 40 % in pressure at gamma = 7); a second row asserts that no
/// particle is beyond the walls or behind the gate's exit face at the end; a third that the
/// density of the resin next to the walls follows its packing: the smallest density over kernel
/// sum of a fluid particle with a wall particle in its support, against 1 (10 %: the lattice
/// moment of Wendland C2 at h = 1.3 dp is 0.96-0.97). The run has the walls' own velocity and
/// the XSPH move in eq 23 (`continuity_wall_mirror = false`, `xsph_continuity = true`); the
/// notes give the same run without the XSPH share (whose wall resin drifts below its packing:
/// on 5.1 at c0 = 2 m/s it reached zero pressure on the top wall and a negative density) and,
/// in the full version, with the mirrored wall velocity (which seeded the clumps).
fn wall_passage(quick: bool) -> Vec<Row> {
    let name = "sph/wall_passage";
    let t_end = if quick { 2.0 } else { 3.0 };
    let r = match wall_passage_run(
        t_end,
        "continuity_wall_mirror = false\nxsph_continuity = true",
    ) {
        Ok(r) => r,
        Err(e) => return failed_row(name, "run", e),
    };
    let describe = |r: &PassageResult| {
        format!(
            "densest particle rho/rho0 = {:.3} at t = {:.2} s vs {:.3} at the largest injection pressure {:.0} Pa; wall resin density / kernel sum >= {:.3}; {} fluid particles outside the cavity (gates included); dt {:.2e} -> {:.2e} s in {} steps; guard: {} velocity / {} position corrections",
            r.max_density,
            r.at,
            r.gate_density,
            r.max_inlet_pressure,
            r.min_packing,
            r.outside_cavity,
            r.dt.0,
            r.dt.1,
            r.steps,
            r.corrections.0,
            r.corrections.1
        )
    };
    let plain = match wall_passage_run(t_end, "continuity_wall_mirror = false") {
        Ok(m) => format!("without the XSPH share of eq 23: {}", describe(&m)),
        Err(e) => format!("without the XSPH share of eq 23: {e}"),
    };
    let mirrored = if quick {
        "mirrored wall velocity in eq 23: not run in the quick version".to_string()
    } else {
        match wall_passage_run(t_end, "continuity_wall_mirror = true") {
            Ok(m) => format!("with the mirrored wall velocity in eq 23: {}", describe(&m)),
            Err(e) => format!("with the mirrored wall velocity in eq 23: {e}"),
        }
    };
    vec![
        Row::relative(
            name,
            &format!("densest fluid particle over 0-{t_end} s, rho/rho0, vs eq 15 at the largest injection pressure"),
            r.gate_density,
            r.max_density,
            0.05,
        )
        .note(describe(&r)),
        Row::absolute(
            name,
            "fluid particles beyond the walls or behind the gate's exit face at the end",
            0.0,
            (r.outside + r.outside_cavity) as f64,
            0.0,
        )
        .note(mirrored),
        Row::relative(
            name,
            &format!("smallest density / kernel sum of the resin next to a wall at {t_end} s"),
            1.0,
            r.min_packing,
            0.1,
        )
        .note(plain),
    ]
}

const RHO0: f64 = 1000.0;
const G: f64 = 9.81;
const GAMMA: f64 = 7.0;

/// Hydrostatics of Murnaghan's eq 15 with `p0 = 0`: depth below the free surface (m) at which
/// the pressure is `p` (Pa), from `dp/dz = rho(p) g`, `rho = rho0 (1 + p/B)^(1/gamma)`:
/// `zeta(p) = B / (rho0 g) gamma / (gamma - 1) ((1 + p/B)^((gamma-1)/gamma) - 1)`.
fn depth_at_pressure(p: f64, b: f64) -> f64 {
    let e = (GAMMA - 1.0) / GAMMA;
    b / (RHO0 * G) / e * ((1.0 + p / b).powf(e) - 1.0)
}

/// Pressure (Pa) at depth `zeta` (m) below the free surface: the inverse of
/// [`depth_at_pressure`].
fn pressure_at_depth(zeta: f64, b: f64) -> f64 {
    let e = (GAMMA - 1.0) / GAMMA;
    b * ((1.0 + e * RHO0 * G * zeta.max(0.0) / b).powf(1.0 / e) - 1.0)
}

/// What one run of the column gives.
struct ColumnResult {
    /// Deepest excursion of a fluid particle below the wall face over the run (m, >= 0).
    penetration: f64,
    /// Time-averaged pressure of the bottom fluid row (Pa) and its analytic value at the row's
    /// time-averaged height (Pa).
    bottom: (f64, f64),
    /// Time-averaged density of the bottom fluid row over rho0.
    bottom_density: f64,
    /// Time-averaged height of the top row (m) and its analytic value (m).
    top: (f64, f64),
    /// Largest fluid speed at the end (m/s).
    max_speed: f64,
}

/// A periodic column of `n` layers (uncompressed height `H0 = n dp`, width `nx dp`) on a
/// 3-row wall, the EOS bulk modulus chosen so that the analytic density at the wall face is
/// `2 rho0` (`p_face = rho0 g H0 = B (2^gamma - 1)`). The layers start at their analytic
/// heights and densities (layer `k` from the top at the pressure `(k + 1/2) rho0 g dp` of the
/// mass above it, vertical spacing `dp rho0 / rho`); Wendland C2 at `h = 1.3 dp` as case 5.1,
/// artificial viscosity 0.1.
fn column_run(n: usize, lattice_volume: bool, t_end: f64) -> Result<ColumnResult, String> {
    let h0 = 0.1;
    let dp = h0 / n as f64;
    let nx = 10;
    let width = nx as f64 * dp;
    let p_face = RHO0 * G * h0;
    let b = p_face / (2f64.powf(GAMMA) - 1.0);
    let eos = Murnaghan::new(RHO0, 0.0, b, GAMMA).map_err(|e| e.to_string())?;
    let hs = 1.3 * dp;
    let zeta_face = depth_at_pressure(p_face, b);
    let mut p = Particles::<2>::new();
    for k in 0..n {
        let pk = (k as f64 + 0.5) * RHO0 * G * dp;
        let y = zeta_face - depth_at_pressure(pk, b);
        let rho = eos.density(pk);
        for i in 0..nx {
            let x = Vector2::new((i as f64 + 0.5) * dp, y);
            p.push(
                ParticleKind::Fluid,
                x,
                Vector2::zeros(),
                rho,
                RHO0 * dp * dp,
                hs,
            );
        }
    }
    crate::wall_block_2d(
        &mut p,
        0.0,
        width,
        -3.0 * dp,
        0.0,
        dp,
        RHO0,
        hs,
        Vector2::zeros(),
    );
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.gravity = Vector2::new(0.0, -G);
    c.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
    c.periodic[0] = Some((0.0, width));
    c.wall_lattice_volume = lattice_volume;
    let mut sim = Simulation::new(p, c).map_err(|e| e.to_string())?;
    let fluid_rows = |s: &Simulation<2>| {
        let p = &s.particles;
        let mut ys: Vec<(f64, usize)> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| (p.position[i][1], i))
            .collect();
        ys.sort_by(|a, b| a.0.total_cmp(&b.0));
        ys
    };
    let mut penetration = 0.0f64;
    let t_avg = 0.5 * t_end;
    let (mut samples, mut bottom_p, mut bottom_y, mut bottom_rho, mut top_y) =
        (0.0, 0.0, 0.0, 0.0, 0.0);
    let nx_f = nx as f64;
    run_until(&mut sim, t_end, |s, _| {
        let rows = fluid_rows(s);
        penetration = penetration.max(-rows[0].0);
        if s.time() >= t_avg {
            let p = &s.particles;
            samples += 1.0;
            for &(y, i) in &rows[..nx] {
                bottom_p += p.pressure[i] / nx_f;
                bottom_y += y / nx_f;
                bottom_rho += p.density[i] / RHO0 / nx_f;
            }
            for &(y, _) in &rows[rows.len() - nx..] {
                top_y += y / nx_f;
            }
        }
    })?;
    let (bp, by) = (bottom_p / samples, bottom_y / samples);
    let top = top_y / samples;
    let top_ref = zeta_face - depth_at_pressure(0.5 * RHO0 * G * dp, b);
    Ok(ColumnResult {
        penetration,
        bottom: (bp, pressure_at_depth(zeta_face - by, b)),
        bottom_density: bottom_rho / samples,
        top: (top, top_ref),
        max_speed: sim.diagnostics().max_speed,
    })
}

/// The compressed column with the walls at their lattice volume (the default), and the same
/// column with fixed wall masses for comparison (note only).
fn compressed_column(quick: bool) -> Vec<Row> {
    let name = "sph/compressed_column";
    let n = if quick { 20 } else { 40 };
    let t_end = if quick { 1.0 } else { 2.0 };
    let r = match column_run(n, true, t_end) {
        Ok(r) => r,
        Err(e) => return failed_row(name, "run", e),
    };
    let fixed = match column_run(n, false, t_end) {
        Ok(f) => format!(
            "with fixed wall masses (solver.wall_lattice_volume = false): {:.3} dp below the face, bottom row {:.0} Pa vs {:.0} Pa, rho/rho0 {:.3}",
            f.penetration * n as f64 / 0.1,
            f.bottom.0,
            f.bottom.1,
            f.bottom_density
        ),
        Err(e) => format!("with fixed wall masses (solver.wall_lattice_volume = false): {e}"),
    };
    let dp = 0.1 / n as f64;
    vec![
        Row::absolute(
            name,
            "deepest fluid particle below the wall face over the run (dp)",
            0.0,
            r.penetration / dp,
            0.0,
        )
        .note(fixed),
        Row::relative(
            name,
            &format!(
                "bottom-row pressure, {:.1}-{t_end} s, vs eq 15 hydrostatics at its height (Pa)",
                0.5 * t_end
            ),
            r.bottom.1,
            r.bottom.0,
            0.03,
        )
        .note(format!(
            "bottom row rho/rho0 = {:.3} (analytic at the face 2.0); {n} layers, h = 1.3 dp; max speed at end {:.2e} m/s",
            r.bottom_density, r.max_speed
        )),
        Row::with_error(
            name,
            "height of the top row (m) vs eq 15 hydrostatics (compressed column)",
            r.top.1,
            r.top.0,
            (r.top.0 - r.top.1).abs() / dp,
            ErrorKind::Absolute,
            0.25,
        )
        .note("error in dp; uncompressed height 0.1 m, compressed 0.0579 m".to_string()),
    ]
}
