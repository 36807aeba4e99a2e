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

/// Resin pushed back into a gate (case 5.1 at c0 = 1 m/s, the bottom gate's end): the guard
/// holds a fluid particle at the inlet's exit face as at a wall, so that it cannot go back
/// among the inflow particles (where, outside the guard and the preform, it expanded to zero
/// pressure and drew more resin back until the run blew up). One fluid particle `0.005 dp`
/// past the exit of a gate in the floor y = 0, moving back into it at 0.5 m/s (it would cross
/// the face within the step). Returns its height after one step, its vertical velocity and
/// whether it is still a fluid particle.
fn one_step_back_into_a_gate(velocity_guard: bool) -> (f64, f64, bool) {
    use sph::{InflowRate, Inlet, InletGeometry};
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
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 10.0, 7.0).unwrap();
    let mut c = SphConfig::new(eos);
    c.wall_surface = Some(Arc::new(Floor));
    c.wall_guard_velocity = velocity_guard;
    c.inlets.push(Inlet {
        geometry: InletGeometry::Gate {
            exit_centre: Vector2::zeros(),
            direction: Vector2::new(0.0, 1.0),
            face_half_axes: vec![Vector2::new(3.0 * dp, 0.0)],
            depth: 3.0 * dp,
        },
        rate: InflowRate::Velocity(0.05),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: hs,
    });
    let mut sim = Simulation::new(p, c).unwrap();
    let dt = sim.step().unwrap().dt;
    assert!(0.5 * dt > y0, "the step must cross the face: dt = {dt} s");
    let p = &sim.particles;
    let i = (0..p.len()).find(|&i| p.id[i] == 0).unwrap();
    (
        p.position[i][1],
        p.velocity[i][1],
        p.kind[i] == ParticleKind::Fluid,
    )
}

#[test]
fn the_guard_holds_resin_at_a_gates_exit_face() {
    let dp = 0.01;
    // the velocity guard (default): held at its start-of-step height
    let (y, v, fluid) = one_step_back_into_a_gate(true);
    assert!(fluid);
    assert_eq!(y, 0.005 * dp);
    assert_eq!(v, 0.0);
    // the position guard alone: put back on the exit face at 1e-3 h
    let (y, v, fluid) = one_step_back_into_a_gate(false);
    assert!(fluid);
    assert!((y - 1.3e-3 * dp).abs() < 1e-15, "{y}");
    assert!(v >= 0.0, "{v}");
}

/// Kernel sum `sum_b m_b W_ab` (kg/m^3, Wendland C2 at the particles' h) of particle `a`.
fn kernel_sum(p: &Particles<2>, a: usize) -> f64 {
    use sph::{Kernel, WendlandC2};
    (0..p.len())
        .map(|b| {
            let r = (p.position[a] - p.position[b]).norm();
            let h = 0.5 * (p.smoothing_length[a] + p.smoothing_length[b]);
            p.mass[b] * Kernel::<2>::value(&WendlandC2, r, h)
        })
        .sum()
}

/// Two fluid rows over a 3-row wall (periodic in x), the upper row moving down at 0.05 m/s
/// onto the lower one at rest, XSPH 0.3: the XSPH moves (the lower row pulled toward the wall,
/// the upper one held back) do not cancel against the wall particles, which do not move.
/// Returns, over one step, the largest `|d eta - d(kernel sum)|` of the lower row and the
/// largest `|d(kernel sum)|` (kg/m^3).
fn xsph_next_to_a_wall(xsph_continuity: bool) -> (f64, f64) {
    let dp = 0.01;
    let hs = 1.3 * dp;
    let n = 8;
    let mut p = Particles::<2>::new();
    for i in 0..n {
        let x = (i as f64 + 0.5) * dp;
        for (j, v) in [(0, 0.0), (1, -0.05)] {
            p.push(
                ParticleKind::Fluid,
                Vector2::new(x, (j as f64 + 0.5) * dp),
                Vector2::new(0.0, v),
                RHO,
                RHO * dp * dp,
                hs,
            );
        }
        for j in 0..3 {
            p.push(
                ParticleKind::Wall,
                Vector2::new(x, -(j as f64 + 0.5) * dp),
                Vector2::zeros(),
                RHO,
                RHO * dp * dp,
                hs,
            );
        }
    }
    let eos = Murnaghan::with_sound_speed(RHO, 0.0, 10.0, 7.0).unwrap();
    let mut c = SphConfig::new(eos);
    c.kernel = sph::KernelKind::WendlandC2;
    c.periodic[0] = Some((0.0, n as f64 * dp));
    c.xsph_epsilon = 0.3;
    c.xsph_continuity = xsph_continuity;
    c.continuity_wall_mirror = false;
    c.wall_surface = Some(Arc::new(Floor));
    let mut sim = Simulation::new(p, c).unwrap();
    let mut before = sim.particles.clone();
    sim.step().unwrap();
    let after = &sim.particles;
    // the step may reorder the store: line `before` up with `after` by id
    let order: Vec<usize> = after
        .id
        .iter()
        .map(|id| before.id.iter().position(|b| b == id).unwrap())
        .collect();
    before.position = order.iter().map(|&k| before.position[k]).collect();
    before.density = order.iter().map(|&k| before.density[k]).collect();
    before.kind = order.iter().map(|&k| before.kind[k]).collect();
    before.smoothing_length = order.iter().map(|&k| before.smoothing_length[k]).collect();
    // the kernel sums before and after the move with the masses of the step (the wall pass
    // set the wall masses before eq 23)
    let mut moved = before.clone();
    moved.mass.clone_from(&after.mass);
    let mut at_start = before.clone();
    at_start.mass.clone_from(&after.mass);
    moved.position.clone_from(&after.position);
    let (mut err, mut change) = (0.0f64, 0.0f64);
    for a in 0..after.len() {
        if after.kind[a] != ParticleKind::Fluid || before.position[a][1] > dp {
            continue;
        }
        // periodic images: shift the whole store so that `a` is mid-strip
        let shift = |q: &Particles<2>| {
            let mut q = q.clone();
            let w = n as f64 * dp;
            let xa = q.position[a][0];
            for x in q.position.iter_mut() {
                x[0] = (x[0] - xa + 1.5 * w).rem_euclid(w) - 0.5 * w;
            }
            q
        };
        let dk = kernel_sum(&shift(&moved), a) - kernel_sum(&shift(&at_start), a);
        let drho = after.density[a] - before.density[a];
        err = err.max((drho - dk).abs());
        change = change.max(dk.abs());
    }
    (err, change)
}

/// With `xsph_continuity` eq 23 compresses the particle by the move it makes (eq 25 with
/// XSPH), so its density follows its kernel sum to second order in dt; without it the XSPH
/// part of the move next to the wall is missing from eq 23 (case 5.1's resin on the top wall
/// reached 0.2-0.005 of the density of its packing).
#[test]
fn the_xsph_share_of_continuity_keeps_the_density_on_the_packing_next_to_a_wall() {
    let (err_with, change) = xsph_next_to_a_wall(true);
    let (err_without, _) = xsph_next_to_a_wall(false);
    eprintln!("with: {err_with:e}, without: {err_without:e}, kernel-sum change {change:e} kg/m^3");
    assert!(change > 0.0);
    assert!(err_without > 0.05 * change, "{err_without} vs {change}");
    // measured: 3.6e-4 with, 3.9e-2 without, for a kernel-sum change of 0.64 kg/m^3 (the
    // rest with the XSPH share is the O(dt^2) of eq 23's gradients at r^n)
    assert!(err_with < 0.02 * err_without, "{err_with} vs {err_without}");
}
