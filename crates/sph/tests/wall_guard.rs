//! The kinematic no-penetration guard on a wall surface (`SphConfig::wall_surface`,
//! `wall_guard`) and the wall masses at their lattice volume (`wall_lattice_volume`).

use nalgebra::Vector2;
use sph::{
    ArtificialViscosity, KernelKind, Murnaghan, ParticleKind, Particles, PorousProperties,
    Simulation, SphConfig, Uniform, Viscosity, WallSurface,
};
use std::sync::Arc;

const RHO: f64 = 1000.0;

/// The half plane y >= 0 is fluid; the surface is the line y = 0.
#[derive(Debug)]
struct Floor;

impl WallSurface<2> for Floor {
    fn nearest_surface_point(&self, x: &Vector2<f64>) -> Option<(Vector2<f64>, Vector2<f64>)> {
        (x[1] < 0.0).then(|| (Vector2::new(x[0], 0.0), Vector2::new(0.0, 1.0)))
    }
}

/// A loose cloud of particles falling under gravity onto y = 0 with no wall particles: only
/// the surface can stop them.
fn falling(guard: bool, velocity: bool) -> Simulation<2> {
    let dp = 0.01;
    let mut p = Particles::<2>::new();
    for i in 0..4 {
        p.push(
            ParticleKind::Fluid,
            Vector2::new(i as f64 * 3.0 * dp, 0.5 * dp),
            Vector2::new(0.1, -0.5),
            RHO,
            RHO * dp * dp,
            1.3 * dp,
        );
    }
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 10.0, 7.0).unwrap();
    let mut c = SphConfig::new(eos);
    c.gravity = Vector2::new(0.0, -9.81);
    c.wall_surface = Some(Arc::new(Floor));
    c.wall_guard = guard;
    c.wall_guard_velocity = velocity;
    Simulation::new(p, c).unwrap()
}

/// The position guard alone (`wall_guard_velocity = false`): a particle that ends a step
/// beyond the surface is put back on it at 1e-3 h with its velocity into the wall removed.
#[test]
fn the_position_guard_keeps_particles_on_the_fluid_side_and_counts_them() {
    let mut sim = falling(true, false);
    for _ in 0..200 {
        sim.step().unwrap();
        let p = &sim.particles;
        for i in 0..p.len() {
            assert!(
                p.position[i][1] >= 0.0,
                "particle {i} at {:?}",
                p.position[i]
            );
            // a particle put back (at 1e-3 h) lost its velocity into the wall, kept the
            // tangential one
            if (p.position[i][1] - 1e-3 * p.smoothing_length[i]).abs() < 1e-15 {
                assert_eq!(p.velocity[i][1], 0.0);
                assert!(
                    (p.velocity[i][0] - 0.1).abs() < 1e-12,
                    "{:?}",
                    p.velocity[i]
                );
            }
        }
    }
    let d = sim.diagnostics();
    assert!(d.wall_corrections > 0);
    assert_eq!(d.wall_velocity_corrections, 0);
    assert_eq!(d.outside_walls, 0);
}

/// The guard on the velocity (the default): a particle whose step would end beyond the surface
/// loses its normal velocity before the move, so it keeps its start-of-step wall distance and
/// its tangential move; the position guard has nothing left to do.
#[test]
fn the_velocity_guard_stops_the_approach_at_the_start_of_step_distance() {
    let mut sim = falling(true, true);
    let mut stopped = 0;
    for _ in 0..200 {
        let before: Vec<Vector2<f64>> = sim.particles.position.clone();
        let dt = sim.step().unwrap().dt;
        let p = &sim.particles;
        for i in 0..p.len() {
            let y = p.position[i][1];
            assert!(y >= 0.0, "particle {i} at {:?}", p.position[i]);
            let x0 = before[i];
            // under gravity only a held particle has no vertical velocity: it is at the
            // height of the start of the step and made its tangential move u_x dt
            if p.velocity[i][1] == 0.0 {
                stopped += 1;
                assert_eq!(y, x0[1], "particle {i}");
                assert!((p.velocity[i][0] - 0.1).abs() < 1e-12);
                assert!((p.position[i][0] - x0[0] - 0.1 * dt).abs() < 1e-15);
            }
        }
    }
    let d = sim.diagnostics();
    assert!(stopped > 0);
    assert!(d.wall_velocity_corrections > 0);
    assert_eq!(d.wall_corrections, 0);
    assert_eq!(d.outside_walls, 0);
}

#[test]
fn without_the_guard_particles_beyond_the_surface_are_counted() {
    let mut sim = falling(false, true);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let d = sim.diagnostics();
    assert_eq!(d.wall_corrections, 0);
    assert_eq!(d.wall_velocity_corrections, 0);
    assert_eq!(d.outside_walls, 4);
}

/// With `wall_lattice_volume` every wall particle keeps `m / rho` (its lattice volume) while its
/// density follows the extrapolated wall pressure.
#[test]
fn wall_masses_follow_the_wall_density_at_the_lattice_volume() {
    let dp = 0.01;
    let mut p = Particles::<2>::new();
    for i in 0..6 {
        for j in 0..3 {
            let x = Vector2::new(i as f64 * dp, (j as f64 + 0.5) * dp);
            p.push(
                ParticleKind::Fluid,
                x,
                Vector2::zeros(),
                1.2 * RHO,
                RHO * dp * dp,
                1.3 * dp,
            );
            let w = Vector2::new(i as f64 * dp, -(j as f64 + 0.5) * dp);
            p.push(
                ParticleKind::Wall,
                w,
                Vector2::zeros(),
                RHO,
                RHO * dp * dp,
                1.3 * dp,
            );
        }
    }
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 10.0, 7.0).unwrap();
    for lattice in [true, false] {
        let mut c = SphConfig::new(eos);
        c.periodic[0] = Some((-0.5 * dp, 5.5 * dp));
        c.wall_lattice_volume = lattice;
        let mut sim = Simulation::new(p.clone(), c).unwrap();
        sim.step().unwrap();
        let q = &sim.particles;
        let mut compressed = 0;
        for i in 0..q.len() {
            if q.kind[i] == ParticleKind::Wall {
                let volume = q.mass[i] / q.density[i];
                if lattice {
                    assert!((volume / (dp * dp) - 1.0).abs() < 1e-12, "volume {volume}");
                } else {
                    assert_eq!(q.mass[i], RHO * dp * dp);
                }
                if q.density[i] > 1.05 * RHO {
                    compressed += 1;
                }
            }
        }
        assert!(compressed > 0, "no wall particle saw the compressed fluid");
    }
}

/// What [`sliding_column`] measured.
#[derive(Debug)]
struct Sliding {
    /// Largest intrinsic density `eta / phi` of a fluid particle over the run, over rho0.
    max_density: f64,
    /// Eq 15 density at the face pressure `rho0 g H0` (the densest a column at rest can be),
    /// over rho0.
    face_density: f64,
    /// Lowest fluid height over the run (m).
    lowest: f64,
    /// Mean tangential speed of the fluid at the end (m/s).
    slide_speed: f64,
    /// Velocity and position corrections of the guard.
    corrections: (usize, usize),
}

/// A porous resin column sliding along a wall: the drag-dominated flow along a wall of case
/// 5.1. Periodic in x (10 dp), 10 layers on a 3-row wall, phi = 0.5, K = 1e-9 m^2, mu = 1e-3
/// Pa s (drag time `rho0 K / (mu phi)` = 2 ms, about the time step), gravity `(g, -g)`: the
/// column presses on the wall with its weight and slides along it at the Darcy speed
/// `K rho0 g / (mu phi)` = 0.02 m/s. The EOS is soft (`B = rho0 g H0 / (2^7 - 1)`: eq 15 gives
/// rho / rho0 = 2 at the wall face, as at the gates of the soft 5.1 runs); the layers start at
/// their eq 15 hydrostatic heights and densities. Wendland C2 at h = 1.3 dp, artificial
/// viscosity 0.1, the guard on the face y = 0.
fn sliding_column(velocity_guard: bool, t_end: f64) -> Sliding {
    let (dp, nx, ny, g, gamma) = (0.005, 10usize, 10usize, 9.81, 7.0);
    let (phi, k) = (0.5, 1e-9);
    let h0 = ny as f64 * dp;
    let p_face = RHO * g * h0;
    let b = p_face / (2f64.powf(gamma) - 1.0);
    let eos = Murnaghan::new(RHO, 0.0, b, gamma).unwrap();
    let hs = 1.3 * dp;
    // depth below the free surface at pressure p of eq 15 hydrostatics
    let e = (gamma - 1.0) / gamma;
    let depth = |p: f64| b / (RHO * g) / e * ((1.0 + p / b).powf(e) - 1.0);
    let mut p = Particles::<2>::new();
    // a fixed pseudo-random disorder of +-0.2 dp per axis (the resin of a filling is not a
    // lattice: its wall rows are pushed into the wall here and there)
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut jitter = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        0.4 * dp * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
    };
    for j in 0..ny {
        let pj = (j as f64 + 0.5) * RHO * g * dp;
        let y = depth(p_face) - depth(pj);
        let eta = phi * eos.density(pj);
        for i in 0..nx {
            let (jx, jy) = (jitter(), jitter());
            p.push(
                ParticleKind::Fluid,
                Vector2::new((i as f64 + 0.5) * dp + jx, (y + jy).max(0.05 * dp)),
                Vector2::zeros(),
                eta,
                phi * RHO * dp * dp,
                hs,
            );
        }
    }
    for j in 0..3 {
        for i in 0..nx {
            p.push(
                ParticleKind::Wall,
                Vector2::new((i as f64 + 0.5) * dp, -(j as f64 + 0.5) * dp),
                Vector2::zeros(),
                phi * RHO,
                phi * RHO * dp * dp,
                hs,
            );
        }
    }
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.viscosity = Viscosity::Newtonian { mu: 1e-3 };
    c.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
    c.porous = Some(Arc::new(Uniform(
        PorousProperties::isotropic(phi, k).unwrap(),
    )));
    c.gravity = Vector2::new(g, -g);
    c.periodic[0] = Some((0.0, nx as f64 * dp));
    c.wall_surface = Some(Arc::new(Floor));
    c.wall_guard_velocity = velocity_guard;
    let mut sim = Simulation::new(p, c).unwrap();
    let (mut max_density, mut lowest) = (0.0f64, f64::INFINITY);
    while sim.time() < t_end {
        sim.step().unwrap();
        let p = &sim.particles;
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid {
                max_density = max_density.max(p.density[i] / p.porosity[i] / RHO);
                lowest = lowest.min(p.position[i][1]);
            }
        }
    }
    let p = &sim.particles;
    let fluid: Vec<usize> = (0..p.len())
        .filter(|&i| p.kind[i] == ParticleKind::Fluid)
        .collect();
    let slide_speed = fluid.iter().map(|&i| p.velocity[i][0]).sum::<f64>() / fluid.len() as f64;
    let d = sim.diagnostics();
    Sliding {
        max_density,
        face_density: eos.density(p_face) / RHO,
        lowest,
        slide_speed,
        corrections: (d.wall_velocity_corrections, d.wall_corrections),
    }
}

/// The clumps of the soft 5.1 runs: with the position guard alone every correction keeps the
/// compression eq 23 gave the particle for its approach into the wall (against the walls'
/// mirrored velocity) while the approach itself is undone, so the particles sliding along the
/// wall gain density correction by correction. With the guard on the velocity no fluid particle
/// of the sliding column gets denser than eq 15 at the face pressure allows (5 %: the
/// kernel's lattice moment at h = 1.3 dp leaves the bottom row's pressure about 3 % off, see
/// `sph/compressed_column`), none crosses the face, and the column slides at the Darcy speed.
#[test]
fn a_porous_column_sliding_on_a_wall_stays_within_its_hydrostatic_density() {
    let t_end = 2.0;
    let old = sliding_column(false, t_end);
    let new = sliding_column(true, t_end);
    eprintln!("position guard only: {old:?}\nvelocity guard: {new:?}");
    assert!(new.lowest >= 0.0, "{new:?}");
    assert!(new.max_density <= 1.05 * new.face_density, "{new:?}");
    assert!(new.corrections.0 > 0, "{new:?}");
}
