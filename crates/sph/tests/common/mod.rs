//! The steady plane Poiseuille channel (Morris, Fox & Zhu 1997) shared by the channel tests:
//! u(y) = F/(2 nu) y (L - y), mean F L^2 / (12 nu), on the [`sph::channel::PlaneChannel`]
//! lattice with 3 wall layers of the default Adami wall and 8 columns along the periodic axis.

use sph::channel::PlaneChannel;
use sph::{Murnaghan, ParticleKind, Simulation, SphConfig, SphError, Viscosity};

/// Channel width (m), kinematic viscosity (m^2/s), density (kg/m^3).
pub const L: f64 = 1e-3;
pub const NU: f64 = 1e-6;
pub const RHO: f64 = 1e3;

/// Steady Poiseuille velocity (m/s) at height y (m) under the body force `f` (m/s^2).
pub fn poiseuille(f: f64, y: f64) -> f64 {
    f / (2.0 * NU) * y * (L - y)
}

/// Runs the channel with `n` particles across under the body force `f` (m/s^2) from rest to
/// `t_end` (s); `adjust` changes the configuration (wall velocity, corrections) first.
pub fn run_channel(
    n: usize,
    f: f64,
    t_end: f64,
    adjust: impl FnOnce(&mut SphConfig<2>),
) -> Result<Simulation<2>, SphError> {
    let channel = PlaneChannel {
        width: L,
        across: n,
        along: 8,
        wall_layers: 3,
        smoothing_ratio: 1.3,
        density: RHO,
    };
    let u_max = f * L * L / (8.0 * NU);
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, u_max, 10.0, 7.0)?;
    let mut c = channel.config(eos, Viscosity::Newtonian { mu: NU * RHO }, f);
    adjust(&mut c);
    let mut sim = Simulation::new(channel.particles()?, c)?;
    while sim.time() < t_end {
        sim.step()?;
    }
    Ok(sim)
}

/// (mean fluid velocity / exact mean - 1, L2 error of the profile (both components) / u_max)
/// of a channel run under the body force `f` (m/s^2).
pub fn profile_errors(sim: &Simulation<2>, f: f64) -> (f64, f64) {
    let p = &sim.particles;
    let (mut sum_u, mut se, mut cnt) = (0.0, 0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let u = p.velocity[i];
            sum_u += u[0];
            se += (u[0] - poiseuille(f, p.position[i][1])).powi(2) + u[1].powi(2);
            cnt += 1.0;
        }
    }
    let u_max = f * L * L / (8.0 * NU);
    let mean_exact = f * L * L / (12.0 * NU);
    (sum_u / cnt / mean_exact - 1.0, (se / cnt).sqrt() / u_max)
}
