//! The kernel gradient correction of the viscous terms (`SphConfig::kernel_gradient_correction`)
//! on the steady plane Poiseuille flow (Morris, Fox & Zhu 1997), u(y) = F/(2 nu) y (L - y):
//! without it the lattice moment of the cubic spline at h = 1.3 dp gives a resolution-independent
//! +1 % effective viscosity, so the error stops falling with refinement.

use nalgebra::Vector2;
use sph::{
    ArtificialViscosity, KernelKind, Murnaghan, ParticleKind, Particles, Simulation, SphConfig,
    SphError, Viscosity,
};

/// Channel width (m), kinematic viscosity (m^2/s), density (kg/m^3), body force (m/s^2).
const L: f64 = 1e-3;
const NU: f64 = 1e-6;
const RHO: f64 = 1e3;
const F: f64 = 2e-4;

/// Steady Poiseuille velocity (m/s) at height y (m).
fn exact(y: f64) -> f64 {
    F / (2.0 * NU) * y * (L - y)
}

/// Runs the periodic channel with `n` particles across (walls: 3 layers of the default Adami
/// wall) to t = L^2/nu (the slowest mode is down to exp(-pi^2) = 5e-5) and returns the L2
/// profile error / u_max.
fn steady_error(n: usize, corrected: bool) -> Result<f64, SphError> {
    let dp = L / n as f64;
    let h = 1.3 * dp;
    let nx = 8;
    let lx = nx as f64 * dp;
    let layers = 3;
    let mut p = Particles::<2>::new();
    for j in 0..(n + 2 * layers) {
        let y = (j as f64 + 0.5 - layers as f64) * dp;
        let kind = if y > 0.0 && y < L {
            ParticleKind::Fluid
        } else {
            ParticleKind::Wall
        };
        for i in 0..nx {
            let x = Vector2::new((i as f64 + 0.5) * dp, y);
            p.push(kind, x, Vector2::zeros(), RHO, RHO * dp * dp, h);
        }
    }
    let u_max = F * L * L / (8.0 * NU);
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, u_max, 10.0, 7.0)?;
    let mut c = SphConfig::new(eos);
    c.kernel = KernelKind::CubicSpline;
    c.viscosity = Viscosity::Newtonian { mu: NU * RHO };
    c.artificial_viscosity = ArtificialViscosity::none();
    c.xsph_epsilon = 0.0;
    c.gravity = Vector2::new(F, 0.0);
    c.periodic = [Some((0.0, lx)), None];
    c.kernel_gradient_correction = corrected;
    let mut sim = Simulation::new(p, c)?;
    while sim.time() < L * L / NU {
        sim.step()?;
    }
    let p = &sim.particles;
    let (mut se, mut cnt) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let u = p.velocity[i];
            se += (u[0] - exact(p.position[i][1])).powi(2) + u[1].powi(2);
            cnt += 1.0;
        }
    }
    Ok((se / cnt).sqrt() / u_max)
}

/// Reached (L2 error / u_max at 10, 20 across): corrected 1.10 %, 0.230 % (order 2.3; 0.054 %
/// at 40, 0.039 % at 80 where the transverse velocity noise, 3.9e-4 u_max, dominates);
/// uncorrected 0.57 %, 0.52 % (0.67 % at 40, 0.70 % at 80: the +1 % viscosity floor).
#[test]
fn corrected_viscous_terms_converge_in_a_plane_channel() {
    let c10 = steady_error(10, true).expect("runs");
    let c20 = steady_error(20, true).expect("runs");
    let u20 = steady_error(20, false).expect("runs");
    let order = (c10 / c20).ln() / 2f64.ln();
    println!(
        "corrected: {:.3} % -> {:.3} % (order {order:.2}); uncorrected at 20: {:.3} %",
        100.0 * c10,
        100.0 * c20,
        100.0 * u20
    );
    assert!(order > 1.8, "observed order {order}");
    assert!(c20 < 0.003, "corrected error at 20 across {c20}");
    assert!(
        u20 > 0.004,
        "the uncorrected floor is gone? {u20}: update the doc"
    );
}
