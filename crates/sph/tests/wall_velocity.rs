//! The no-slip wall velocity options on the steady plane Poiseuille flow (Morris, Fox & Zhu
//! 1997): u(y) = F/(2 nu) y (L - y), mean F L^2 / (12 nu), at a coarse 5 and 10 particles across.

mod common;

use common::{profile_errors, run_channel, L, NU, RHO};
use sph::{Murnaghan, SphConfig, SphError, WallVelocity};

/// Body force, m/s^2.
const F: f64 = 1e-4;

/// Runs the periodic channel with `n` particles across to t = 2 L^2/nu (steady within 1e-8)
/// and returns (mean fluid velocity / exact mean - 1, L2 profile error / u_max).
fn steady_channel(n: usize, wall_velocity: WallVelocity) -> Result<(f64, f64), SphError> {
    let sim = run_channel(n, F, 2.0 * L * L / NU, |c| c.wall_velocity = wall_velocity)?;
    Ok(profile_errors(&sim, F))
}

/// Steady channel at 5 and 10 particles across. Reached (L2 profile error / u_max):
/// Adami 0.0417 and 0.0057, Morris (max_ratio 3) 0.0353 and 0.0032; mean velocity vs
/// F L^2/(12 nu) (the midpoint sampling of the parabola alone gives +2.0 % and +0.5 %): Adami
/// +8.2 % and +1.2 %, Morris +7.3 % and +0.79 %. With Morris's tighter clamp (max_ratio 1.5,
/// d_b/d_a of the second wall layer is 3) the result was worse than Adami.
#[test]
fn morris_wall_velocity_reduces_the_coarse_wall_slip() {
    let morris = WallVelocity::Morris { max_ratio: 3.0 };
    for (n, tol_adami, tol_morris) in [(5, 0.045, 0.039), (10, 0.0062, 0.0037)] {
        let (adami_mean, adami_l2) = steady_channel(n, WallVelocity::Adami).expect("runs");
        let (morris_mean, morris_l2) = steady_channel(n, morris).expect("runs");
        assert!(
            adami_l2 < tol_adami,
            "n = {n}: Adami L2 error {adami_l2:.4} (mean {adami_mean:+.4}) over {tol_adami}"
        );
        assert!(
            morris_l2 < tol_morris,
            "n = {n}: Morris L2 error {morris_l2:.4} (mean {morris_mean:+.4}) over {tol_morris}"
        );
        assert!(
            morris_mean.abs() < adami_mean.abs(),
            "n = {n}: Morris mean error {morris_mean:+.4} not below Adami {adami_mean:+.4}"
        );
    }
}

#[test]
fn morris_wall_velocity_rejects_a_bad_ratio() {
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, 1.0, 10.0, 7.0).expect("valid EOS");
    let mut c = SphConfig::<2>::new(eos);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        c.wall_velocity = WallVelocity::Morris { max_ratio: bad };
        match c.validate() {
            Err(SphError::InvalidConfig(msg)) => assert!(msg.contains("max_ratio"), "{msg}"),
            other => panic!("max_ratio {bad} accepted: {other:?}"),
        }
    }
    c.wall_velocity = WallVelocity::Morris { max_ratio: 1.5 };
    assert!(c.validate().is_ok());
}
