//! The periodic plane channel of the viscous verification cases (Morris, Fox & Zhu 1997): fluid
//! between two walls of fixed particles, periodic along x, driven by a body force along x.
//!
//! One set-up for the crate's channel tests and the verification harness (plane Poiseuille,
//! wall-velocity and kernel-gradient-correction studies, the non-Newtonian channels), so that
//! they all run the same lattice.

use crate::config::SphConfig;
use crate::eos::Murnaghan;
use crate::kernel::KernelKind;
use crate::particles::{ParticleKind, Particles};
use crate::terms::{ArtificialViscosity, Viscosity};
use crate::SphError;
use nalgebra::Vector2;

/// A 2D plane channel lattice: `across` fluid rows of spacing `dp = width / across` between
/// `wall_layers` rows of wall particles on each side, `along` columns along the periodic x
/// axis, all at rest with density `density` and mass `density dp^2` (kg/m), points at
/// `((i + 1/2) dp, (j + 1/2) dp)` with the fluid in `0 < y < width`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneChannel {
    /// Distance between the walls' faces, m.
    pub width: f64,
    /// Fluid particles across the channel.
    pub across: usize,
    /// Particle columns along the periodic axis.
    pub along: usize,
    /// Rows of wall particles below and above the fluid.
    pub wall_layers: usize,
    /// Smoothing length over particle spacing, h / dp (-).
    pub smoothing_ratio: f64,
    /// Rest density of fluid and walls, kg/m^3.
    pub density: f64,
}

impl PlaneChannel {
    /// Particle spacing dp = width / across, m.
    pub fn spacing(&self) -> f64 {
        self.width / self.across as f64
    }

    /// Length of the periodic cell along x, `along dp`, m.
    pub fn length(&self) -> f64 {
        self.along as f64 * self.spacing()
    }

    /// The particles, row by row from the lowest wall layer up.
    pub fn particles(&self) -> Result<Particles<2>, SphError> {
        let ok = self.width.is_finite()
            && self.width > 0.0
            && self.across > 0
            && self.along > 0
            && self.smoothing_ratio.is_finite()
            && self.smoothing_ratio > 0.0
            && self.density.is_finite()
            && self.density > 0.0;
        if !ok {
            return Err(SphError::InvalidParticles(format!(
                "plane channel: expected a positive finite width, smoothing ratio and density \
                 and at least one particle across and along, found {self:?}"
            )));
        }
        let dp = self.spacing();
        let h = self.smoothing_ratio * dp;
        let mut p = Particles::<2>::new();
        for j in 0..(self.across + 2 * self.wall_layers) {
            let y = (j as f64 + 0.5 - self.wall_layers as f64) * dp;
            let kind = if y > 0.0 && y < self.width {
                ParticleKind::Fluid
            } else {
                ParticleKind::Wall
            };
            for i in 0..self.along {
                let x = Vector2::new((i as f64 + 0.5) * dp, y);
                p.push(
                    kind,
                    x,
                    Vector2::zeros(),
                    self.density,
                    self.density * dp * dp,
                    h,
                );
            }
        }
        Ok(p)
    }

    /// The channel's solver configuration: cubic spline kernel, the viscosity law, no
    /// artificial viscosity, no XSPH, the body force `body_force` (m/s^2) along x and x
    /// periodic over [`PlaneChannel::length`]; everything else the [`SphConfig::new`] defaults.
    pub fn config(&self, eos: Murnaghan, viscosity: Viscosity, body_force: f64) -> SphConfig<2> {
        let mut c = SphConfig::new(eos);
        c.kernel = KernelKind::CubicSpline;
        c.viscosity = viscosity;
        c.artificial_viscosity = ArtificialViscosity::none();
        c.xsph_epsilon = 0.0;
        c.gravity = Vector2::new(body_force, 0.0);
        c.periodic = [Some((0.0, self.length())), None];
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel() -> PlaneChannel {
        PlaneChannel {
            width: 1e-3,
            across: 4,
            along: 3,
            wall_layers: 2,
            smoothing_ratio: 1.3,
            density: 1e3,
        }
    }

    #[test]
    fn lattice_has_the_fluid_between_the_walls() {
        let c = channel();
        let p = c.particles().unwrap();
        assert_eq!(p.len(), 3 * (4 + 4));
        let fluid: Vec<_> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .collect();
        assert_eq!(fluid.len(), 12);
        for &i in &fluid {
            let y = p.position[i][1];
            assert!(y > 0.0 && y < 1e-3, "{y}");
        }
        let dp = 0.25e-3;
        assert!((p.mass[0] - 1e3 * dp * dp).abs() < 1e-18);
        assert!((p.smoothing_length[0] - 1.3 * dp).abs() < 1e-18);
        assert!((p.position[0][1] + 1.5 * dp).abs() < 1e-18);
        assert!((c.length() - 3.0 * dp).abs() < 1e-18);
        let eos = Murnaghan::for_max_velocity(1e3, 0.0, 1e-2, 10.0, 7.0).unwrap();
        let cfg = c.config(eos, Viscosity::Newtonian { mu: 1e-3 }, 2e-4);
        assert_eq!(cfg.periodic[0], Some((0.0, c.length())));
        assert_eq!(cfg.gravity, Vector2::new(2e-4, 0.0));
    }

    #[test]
    fn bad_channels_are_errors() {
        for bad in [
            PlaneChannel {
                across: 0,
                ..channel()
            },
            PlaneChannel {
                width: f64::NAN,
                ..channel()
            },
            PlaneChannel {
                density: -1.0,
                ..channel()
            },
        ] {
            let e = bad.particles().unwrap_err().to_string();
            assert!(e.contains("plane channel: expected"), "{e}");
        }
    }
}
