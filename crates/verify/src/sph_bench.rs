//! Benchmark scenes of the SPH core: the 2D and 3D dam breaks.
//!
//! The reference 3D case: open tank 1.6 x 0.67 x 0.4 m, water column 0.4 x 0.67 x 0.3 m at one
//! end, `dp = 0.01 m` (79,200 fluid particles plus walls), rho0 = 1000 kg/m^3, c0 = 34.31 m/s,
//! gamma = 7, Wendland C2, h = sqrt(3) dp, artificial viscosity alpha = 0.1, inviscid, CFL 0.2.

use nalgebra::{SVector, Vector2, Vector3};
use sph::{
    ArtificialViscosity, InflowRate, Inlet, InletGeometry, KernelKind, Murnaghan, ParticleKind,
    Particles, PorousProperties, Simulation, SphConfig, Uniform,
};
use std::sync::Arc;
use std::time::Instant;

/// Throughput figures of one benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    pub name: String,
    /// All particles (fluid and wall).
    pub particles: usize,
    pub fluid_particles: usize,
    pub steps: usize,
    /// Wall-clock time of the timed steps (s).
    pub wall_seconds: f64,
    /// CPU time (user + system, all threads) of the timed steps from /proc/self/stat (s; 0
    /// where unavailable): on a shared machine `fluid * steps / cpu_seconds` is the
    /// per-core throughput.
    pub cpu_seconds: f64,
    /// Fluid particle-steps per wall second.
    pub particle_steps_per_second: f64,
    /// Mean number of neighbours (within the support, all kinds) per fluid particle at the start.
    pub neighbours_per_particle: f64,
    /// Resident-set growth (from /proc/self/statm) from before the scene was built to after the
    /// first timed step, divided by all particles; the static estimate
    /// `Particles::bytes_per_particle()` where /proc is not available.
    pub bytes_per_particle: f64,
    /// Where the timed steps' wall-clock time went: milliseconds per step of each phase
    /// ([`sph::phase_times::PhaseTimes::report`]).
    pub phases: String,
}

/// Resident set size in bytes (Linux), if available.
fn resident_bytes() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0)
}

/// CPU time of this process (s), from /proc/self/stat (Linux, clock ticks of 10 ms).
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Fills the box `[lo, hi)` with particles of spacing `dp` (nodes at `lo + (i + 1/2) dp`).
fn fill_box<const D: usize>(
    p: &mut Particles<D>,
    kind: ParticleKind,
    (lo, hi): (SVector<f64, D>, SVector<f64, D>),
    dp: f64,
    density: impl Fn(&SVector<f64, D>) -> f64,
    h: f64,
    skip: impl Fn(&SVector<f64, D>) -> bool,
) {
    let mut n = [0usize; D];
    for k in 0..D {
        n[k] = ((hi[k] - lo[k]) / dp).round() as usize;
    }
    let mut idx = [0usize; D];
    if n.contains(&0) {
        return;
    }
    loop {
        let mut x = lo;
        for k in 0..D {
            x[k] += (idx[k] as f64 + 0.5) * dp;
        }
        if !skip(&x) {
            let rho = density(&x);
            p.push(kind, x, SVector::zeros(), rho, rho * dp.powi(D as i32), h);
        }
        let mut k = 0;
        loop {
            idx[k] += 1;
            if idx[k] < n[k] {
                break;
            }
            idx[k] = 0;
            k += 1;
            if k == D {
                return;
            }
        }
    }
}

/// Builds a dam break: tank `[0, tank]` (open top, height `tank[D-1]`), column `[0, column]`,
/// vertical axis `D-1`, wall layers covering the support.
fn dam_break_scene<const D: usize>(
    dp: f64,
    tank: SVector<f64, D>,
    column: SVector<f64, D>,
) -> Simulation<D> {
    let rho0 = 1000.0;
    let g = 9.81;
    let h = 3f64.sqrt() * dp;
    let eos = Murnaghan::with_sound_speed(rho0, 0.0, 34.31, 7.0).expect("valid EOS");
    let mut p = Particles::<D>::new();
    let top = column[D - 1];
    fill_box(
        &mut p,
        ParticleKind::Fluid,
        (SVector::zeros(), column),
        dp,
        |x| eos.density(rho0 * g * (top - x[D - 1])),
        h,
        |_| false,
    );
    let layers = (2.0 * h / dp - 1e-9).ceil();
    let t = layers * dp;
    let mut lo = SVector::<f64, D>::repeat(-t);
    let mut hi = tank + SVector::<f64, D>::repeat(t);
    hi[D - 1] = tank[D - 1];
    lo[D - 1] = -t;
    fill_box(
        &mut p,
        ParticleKind::Wall,
        (lo, hi),
        dp,
        |_| rho0,
        h,
        |x| (0..D).all(|k| x[k] > 0.0 && (x[k] < tank[k] || k == D - 1)),
    );
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.artificial_viscosity = ArtificialViscosity::new(0.1, 0.0);
    c.cfl_factor = 0.2;
    c.xsph_epsilon = 0.0;
    let mut gravity = SVector::<f64, D>::zeros();
    gravity[D - 1] = -g;
    c.gravity = gravity;
    let mut dlo = SVector::<f64, D>::repeat(-t);
    let mut dhi = tank + SVector::<f64, D>::repeat(t);
    dlo[D - 1] = -t;
    dhi[D - 1] = 2.0 * tank[D - 1];
    c.domain = Some((dlo, dhi));
    Simulation::new(p, c).expect("valid dam break scene")
}

fn run_bench<const D: usize>(
    name: &str,
    build: impl FnOnce() -> Simulation<D>,
    steps: usize,
) -> BenchReport {
    let rss0 = resident_bytes();
    let mut sim = build();
    let n = sim.particles.len();
    let fluid = sim.particles.fluid_count();
    let neighbours = mean_neighbours(&sim);
    // One untimed step (allocates the scratch and sorts the particles).
    let _ = sim.step();
    let rss1 = resident_bytes();
    let bytes = match (rss0, rss1) {
        (Some(a), Some(b)) if b > a => (b - a) / n as f64,
        _ => Particles::<D>::bytes_per_particle() as f64,
    };
    let cpu0 = cpu_seconds();
    sim.reset_phase_times();
    let t = Instant::now();
    let mut done = 0;
    for _ in 0..steps {
        if sim.step().is_err() {
            break;
        }
        done += 1;
    }
    let wall = t.elapsed().as_secs_f64();
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    };
    BenchReport {
        cpu_seconds: cpu,
        name: name.into(),
        particles: n,
        fluid_particles: fluid,
        steps: done,
        wall_seconds: wall,
        particle_steps_per_second: if wall > 0.0 {
            (fluid * done) as f64 / wall
        } else {
            0.0
        },
        neighbours_per_particle: neighbours,
        bytes_per_particle: bytes,
        phases: sim.phase_times().report(),
    }
}

/// Mean number of particles within the support of each fluid particle (brute force on a sample).
fn mean_neighbours<const D: usize>(sim: &Simulation<D>) -> f64 {
    let p = &sim.particles;
    let fluid: Vec<usize> = (0..p.len())
        .filter(|&i| p.kind[i] == ParticleKind::Fluid)
        .collect();
    if fluid.is_empty() {
        return 0.0;
    }
    let sample: Vec<usize> = fluid
        .iter()
        .copied()
        .step_by((fluid.len() / 200).max(1))
        .collect();
    let mut total = 0usize;
    for &a in &sample {
        let xa = p.position[a];
        total += (0..p.len())
            .filter(|&b| {
                let s = 0.5 * (p.smoothing_length[a] + p.smoothing_length[b]) * 2.0;
                b != a && (p.position[b] - xa).norm_squared() < s * s
            })
            .count();
    }
    total as f64 / sample.len() as f64
}

/// The reference 3D dam break at spacing `dp` (m), timed over `steps` steps.
pub fn dam_break_3d(dp: f64, steps: usize) -> BenchReport {
    run_bench(
        "sph/dam_break_3d",
        || {
            dam_break_scene::<3>(
                dp,
                Vector3::new(1.6, 0.67, 0.4),
                Vector3::new(0.4, 0.67, 0.3),
            )
        },
        steps,
    )
}

/// The 2D section of the reference dam break (tank 1.6 x 0.4 m, column 0.4 x 0.3 m).
pub fn dam_break_2d(dp: f64, steps: usize) -> BenchReport {
    run_bench(
        "sph/dam_break_2d",
        || dam_break_scene::<2>(dp, Vector2::new(1.6, 0.4), Vector2::new(0.4, 0.3)),
        steps,
    )
}

/// A 2D porous filling of about `n_particles` fluid particles: a mould of height `a` and
/// length `2a` between two walls (y), the left half already wetted, a gate inlet over the
/// whole left side injecting at constant flow rate into a uniform preform (phi = 0.5,
/// K = 1e-6 m^2, mu = 0.1 Pa s); Wendland C2 at h = sqrt(3) dp like the dam breaks.
pub fn porous_fill_2d(n_particles: usize, steps: usize) -> BenchReport {
    run_bench("porous/fill_2d", || porous_fill_scene(n_particles), steps)
}

fn porous_fill_scene(n_particles: usize) -> Simulation<2> {
    let rho0 = 1000.0;
    let dp = 1.0e-3;
    let h = 3f64.sqrt() * dp;
    let n_side = ((n_particles as f64).sqrt().round() as usize).max(4);
    let a = n_side as f64 * dp;
    let (phi, k, mu) = (0.5, 1.0e-6, 0.1);
    let v = 0.01;
    let eos = Murnaghan::with_sound_speed(rho0, 0.0, 60.0 * v, 7.0).expect("valid EOS");
    let medium = Uniform(PorousProperties::isotropic(phi, k).expect("valid medium"));
    let mut p = Particles::<2>::new();
    fill_box(
        &mut p,
        ParticleKind::Fluid,
        (Vector2::zeros(), Vector2::new(a, a)),
        dp,
        |_| rho0,
        h,
        |_| false,
    );
    let t = (2.0 * h / dp - 1e-9).ceil() * dp;
    let depth = t;
    for (lo, hi) in [
        (Vector2::new(-depth, -t), Vector2::new(2.0 * a, 0.0)),
        (Vector2::new(-depth, a), Vector2::new(2.0 * a, a + t)),
    ] {
        fill_box(
            &mut p,
            ParticleKind::Wall,
            (lo, hi),
            dp,
            |_| rho0,
            h,
            |_| false,
        );
    }
    p.apply_porosity(&medium);
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::WendlandC2;
    c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.0);
    c.xsph_epsilon = 0.0;
    c.porous = Some(Arc::new(medium));
    c.drag_viscosity = Some(mu);
    c.inlets.push(Inlet {
        geometry: InletGeometry::Gate {
            exit_centre: Vector2::new(0.0, 0.5 * a),
            direction: Vector2::new(1.0, 0.0),
            face_half_axes: vec![Vector2::new(0.0, 0.5 * a)],
            depth,
        },
        rate: InflowRate::FlowRate(phi * v * a),
        open_time: 0.0,
        close_time: f64::INFINITY,
        spacing: dp,
        smoothing_length: h,
    });
    Simulation::new(p, c).expect("valid porous fill scene")
}

/// The porous filling and the plain dam break at the same fluid-particle count, timed in the
/// same process, alternately `repeats` times (at least once) so that both see the same load:
/// returns the fastest run of each and porous / plain particle-steps per second.
pub fn porous_vs_plain_2d(
    n_particles: usize,
    steps: usize,
    repeats: usize,
) -> (BenchReport, BenchReport, f64) {
    // dam-break column 0.4 x 0.3 m: n = 0.12 / dp^2
    let dp = (0.12 / n_particles.max(1) as f64).sqrt();
    let faster = |best: Option<BenchReport>, r: BenchReport| match best {
        Some(b) if b.particle_steps_per_second >= r.particle_steps_per_second => b,
        _ => r,
    };
    let (mut porous, mut plain) = (None, None);
    for _ in 0..repeats.max(1) {
        porous = Some(faster(porous, porous_fill_2d(n_particles, steps)));
        plain = Some(faster(plain, dam_break_2d(dp, steps)));
    }
    let (porous, plain) = (porous.expect("one run"), plain.expect("one run"));
    let ratio = porous.particle_steps_per_second / plain.particle_steps_per_second.max(1e-300);
    (porous, plain, ratio)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_benchmarks_run() {
        let r = dam_break_2d(0.02, 3);
        assert_eq!(r.fluid_particles, 20 * 15);
        assert_eq!(r.steps, 3);
        assert!(r.neighbours_per_particle > 10.0);
        let (porous, plain, ratio) = porous_vs_plain_2d(400, 3, 1);
        assert_eq!(porous.fluid_particles, 400);
        assert_eq!(porous.steps, 3);
        assert!(plain.steps == 3 && ratio > 0.0);
        let r = dam_break_3d(0.05, 2);
        assert_eq!(r.fluid_particles, 8 * 13 * 6);
        assert_eq!(r.steps, 2);
    }

    /// The figure: `cargo test -p verify --release porous_bench_ratio -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn porous_bench_ratio() {
        let (porous, plain, ratio) = porous_vs_plain_2d(100_000, 20, 3);
        println!("{porous:?}\n{plain:?}\nporous / plain particle-steps per second = {ratio:.3}");
        // issue 3: at least 70 % of the plain core (best of 3 alternate runs, same process)
        assert!(ratio >= 0.70, "porous / plain = {ratio:.3} < 0.70");
    }

    /// The porous filling alone (for a profiler):
    /// `cargo test -p verify --release --lib porous_fill_alone -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn porous_fill_alone() {
        let r = porous_fill_2d(100_000, 20);
        println!("{r:?}");
    }

    /// The plain 2D dam break of [`porous_vs_plain_2d`] alone (for a profiler):
    /// `cargo test -p verify --release --lib plain_2d_alone -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn plain_2d_alone() {
        let r = dam_break_2d((0.12f64 / 100_000.0).sqrt(), 20);
        println!("{r:?}");
    }

    /// Memory and throughput of the full bench's 3D case (1.1e6 particles), asserting the
    /// issue's limit of 300 bytes per particle (resident growth; 244.9 B on 2026-12-24):
    /// `cargo test -p verify --release --lib dam_break_memory -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn dam_break_memory() {
        let r = dam_break_3d(0.005, 2);
        println!("{r:?}");
        assert!(
            r.bytes_per_particle <= 300.0,
            "{:.1} B/particle at {} particles (limit 300)",
            r.bytes_per_particle,
            r.particles
        );
    }

    /// The reference case's throughput:
    /// `cargo test -p verify --release --lib dam_break_reference -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn dam_break_reference() {
        let r = dam_break_3d(0.01, 20);
        println!(
            "{r:?}\nsteps per wall second = {:.3}",
            r.steps as f64 / r.wall_seconds
        );
    }
}
