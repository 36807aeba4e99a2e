//! The kinematic no-penetration guard on a wall surface (`SphConfig::wall_surface`,
//! `wall_guard`) and the wall masses at their lattice volume (`wall_lattice_volume`).

use nalgebra::Vector2;
use sph::{Murnaghan, ParticleKind, Particles, Simulation, SphConfig, WallSurface};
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
        for (i, x0) in before.iter().enumerate() {
            let y = p.position[i][1];
            assert!(y >= 0.0, "particle {i} at {:?}", p.position[i]);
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

/// One fluid particle `0.005 dp` above a 3-row wall, moving into it at 0.5 m/s (it would
/// cross the face within the step), no gravity, inviscid; the guard on the face y = 0.
/// Returns its height and density change over one step.
fn one_step_into_the_wall(velocity_guard: bool) -> (f64, f64, f64) {
    let dp = 0.01;
    let hs = 1.3 * dp;
    let mut p = Particles::<2>::new();
    let y0 = 0.005 * dp;
    p.push(
        ParticleKind::Fluid,
        Vector2::new(0.0, y0),
        Vector2::new(0.0, -0.5),
        RHO,
        RHO * dp * dp,
        hs,
    );
    for j in 0..3 {
        for i in -4..=4 {
            p.push(
                ParticleKind::Wall,
                Vector2::new(i as f64 * dp, -(j as f64 + 0.5) * dp),
                Vector2::zeros(),
                RHO,
                RHO * dp * dp,
                hs,
            );
        }
    }
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 10.0, 7.0).unwrap();
    let mut c = SphConfig::new(eos);
    c.wall_surface = Some(Arc::new(Floor));
    c.wall_guard_velocity = velocity_guard;
    let mut sim = Simulation::new(p, c).unwrap();
    let dt = sim.step().unwrap().dt;
    assert!(0.5 * dt > y0, "the step must cross the face: dt = {dt} s");
    let p = &sim.particles;
    let i = (0..p.len())
        .find(|&i| p.kind[i] == ParticleKind::Fluid)
        .unwrap();
    (p.position[i][1], p.density[i] - RHO, p.velocity[i][1])
}

/// The seed of the clumps of the soft 5.1 runs. With the position guard alone the particle is
/// put back at 1e-3 h, but it keeps the compression eq 23 gave it for the approach into the
/// wall (against the walls' mirrored velocity `2 u_w - u~`): a particle that slides along a
/// wall and is corrected step after step gains density at every correction. With the guard on
/// the velocity its approach is stopped before eq 23 runs: it stays at its start-of-step
/// height and its density does not change (no relative normal motion against the walls).
#[test]
fn the_velocity_guard_gives_no_compression_for_an_approach_it_stops() {
    let (y_pos, drho_pos, v_pos) = one_step_into_the_wall(false);
    let (y_vel, drho_vel, v_vel) = one_step_into_the_wall(true);
    let dp = 0.01;
    // position guard: moved back to 1e-3 h, but compressed as if it had gone in
    assert!((y_pos - 1.3e-3 * dp).abs() < 1e-15, "{y_pos}");
    assert_eq!(v_pos, 0.0);
    assert!(drho_pos > 1e-3 * RHO, "density change {drho_pos} kg/m^3");
    // velocity guard: held at its height, no compression
    assert_eq!(y_vel, 0.005 * dp);
    assert_eq!(v_vel, 0.0);
    assert!(
        drho_vel.abs() < 1e-9 * RHO,
        "density change {drho_vel} kg/m^3"
    );
}
