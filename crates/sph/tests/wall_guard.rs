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
fn falling(guard: bool) -> Simulation<2> {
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
    Simulation::new(p, c).unwrap()
}

#[test]
fn the_guard_keeps_particles_on_the_fluid_side_and_counts_them() {
    let mut sim = falling(true);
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
    assert_eq!(d.outside_walls, 0);
}

#[test]
fn without_the_guard_particles_beyond_the_surface_are_counted() {
    let mut sim = falling(false);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let d = sim.diagnostics();
    assert_eq!(d.wall_corrections, 0);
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
