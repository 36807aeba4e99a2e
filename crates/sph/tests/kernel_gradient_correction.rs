//! The kernel gradient correction of the viscous terms (`SphConfig::kernel_gradient_correction`)
//! on the steady plane Poiseuille flow (Morris, Fox & Zhu 1997), u(y) = F/(2 nu) y (L - y):
//! without it the lattice moment of the cubic spline at h = 1.3 dp gives a resolution-independent
//! +1 % effective viscosity, so the error stops falling with refinement.

mod common;

use common::{profile_errors, run_channel, L, NU};
use sph::SphError;

/// Body force, m/s^2.
const F: f64 = 2e-4;

/// Runs the periodic channel with `n` particles across (walls: 3 layers of the default Adami
/// wall) to t = L^2/nu (the slowest mode is down to exp(-pi^2) = 5e-5) and returns the L2
/// profile error / u_max.
fn steady_error(n: usize, corrected: bool) -> Result<f64, SphError> {
    let sim = run_channel(n, F, L * L / NU, |c| {
        c.kernel_gradient_correction = corrected
    })?;
    Ok(profile_errors(&sim, F).1)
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
