//! Murnaghan (Tait) equation of state, paper eq 15.

use crate::SphError;

/// Murnaghan equation of state (paper eq 15):
///
/// `p = p0 + B [ (rho / rho0)^gamma - 1 ]`, limited below at `min_pressure`,
///
/// with reference density `rho0` (kg/m^3), reference pressure `p0` (Pa), artificial bulk modulus
/// `b` = B (Pa) and exponent `gamma` (-). The sound speed is
/// `c = sqrt(dp/drho) = sqrt(gamma B / rho0 (rho/rho0)^(gamma-1))`, so `c0 = sqrt(gamma B / rho0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Murnaghan {
    pub rho0: f64,
    pub p0: f64,
    pub b: f64,
    pub gamma: f64,
    /// Tension limit, Pa: the EOS never returns less (`f64::NEG_INFINITY`, the default: no
    /// limit; eq 15 alone reaches `p0 - B` in tension). A filling front is a free surface at
    /// the vent pressure; a weakly compressible fluid pulled below it clumps (tensile
    /// instability) and throws particles at many times the flow speed, so filling decks set
    /// it to `p0`.
    pub min_pressure: f64,
}

impl Murnaghan {
    /// An EOS from its four constants; all must be finite, `rho0`, `b`, `gamma` positive.
    pub fn new(rho0: f64, p0: f64, b: f64, gamma: f64) -> Result<Self, SphError> {
        let eos = Self {
            rho0,
            p0,
            b,
            gamma,
            min_pressure: f64::NEG_INFINITY,
        };
        eos.validate()?;
        Ok(eos)
    }

    /// The same EOS with the tension limit `min_pressure` (Pa, at most `p0`; `f64::NEG_INFINITY`
    /// for none).
    pub fn with_min_pressure(mut self, min_pressure: f64) -> Result<Self, SphError> {
        self.min_pressure = min_pressure;
        self.validate()?;
        Ok(self)
    }

    /// The EOS with reference sound speed `c0` (m/s): `B = rho0 c0^2 / gamma`.
    pub fn with_sound_speed(rho0: f64, p0: f64, c0: f64, gamma: f64) -> Result<Self, SphError> {
        if !(c0.is_finite() && c0 > 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "sound speed must be positive and finite, found {c0} m/s"
            )));
        }
        Self::new(rho0, p0, rho0 * c0 * c0 / gamma, gamma)
    }

    /// The EOS whose reference sound speed is `factor` times the expected maximum fluid speed
    /// `max_velocity` (m/s), so that density variations stay about `1/factor^2` (paper section 3.3:
    /// factor >= 10, see [`Murnaghan::DEFAULT_SPEED_FACTOR`]).
    pub fn for_max_velocity(
        rho0: f64,
        p0: f64,
        max_velocity: f64,
        factor: f64,
        gamma: f64,
    ) -> Result<Self, SphError> {
        if !(max_velocity.is_finite() && max_velocity > 0.0 && factor.is_finite() && factor > 0.0) {
            return Err(SphError::InvalidConfig(format!(
                "maximum velocity and speed factor must be positive, found {max_velocity} m/s and {factor}"
            )));
        }
        Self::with_sound_speed(rho0, p0, factor * max_velocity, gamma)
    }

    /// Ratio of sound speed to maximum fluid speed recommended by the paper (section 3.3).
    pub const DEFAULT_SPEED_FACTOR: f64 = 10.0;

    pub(crate) fn validate(&self) -> Result<(), SphError> {
        let ok = self.rho0.is_finite()
            && self.rho0 > 0.0
            && self.p0.is_finite()
            && self.b.is_finite()
            && self.b > 0.0
            && self.gamma.is_finite()
            && self.gamma > 0.0
            && !self.min_pressure.is_nan()
            && self.min_pressure <= self.p0;
        if ok {
            Ok(())
        } else {
            Err(SphError::InvalidConfig(format!(
                "Murnaghan EOS needs finite rho0 > 0, B > 0, gamma > 0, finite p0 and min_pressure <= p0; found rho0 = {}, p0 = {}, B = {}, gamma = {}, min_pressure = {}",
                self.rho0, self.p0, self.b, self.gamma, self.min_pressure
            )))
        }
    }

    /// Pressure (Pa) at density `rho` (kg/m^3), eq 15, not below `min_pressure`.
    #[inline(always)]
    pub fn pressure(&self, rho: f64) -> f64 {
        (self.p0 + self.b * (powf_fast(rho / self.rho0, self.gamma) - 1.0)).max(self.min_pressure)
    }

    /// Density (kg/m^3) at pressure `p` (Pa): the inverse of eq 15,
    /// `rho = rho0 ((p - p0)/B + 1)^(1/gamma)`. Tension beyond `p0 - B` (where eq 15 has no
    /// inverse) is clamped to a density of `1e-3 rho0`.
    #[inline]
    pub fn density(&self, p: f64) -> f64 {
        let raw = (p - self.p0) / self.b + 1.0;
        // the floor 1e-3^gamma (< 1) only matters below 1: no `powf` for it at p >= p0
        let base = if raw >= 1.0 {
            raw
        } else {
            raw.max(1e-3f64.powf(self.gamma))
        };
        if base == 1.0 {
            // the reference pressure (every wall particle away from the fluid): 1^(1/gamma)
            // is exactly 1, without the cost of `powf`
            return self.rho0;
        }
        self.rho0 * base.powf(1.0 / self.gamma)
    }

    /// Sound speed (m/s) at density `rho`: `c = sqrt(gamma B / rho0 (rho/rho0)^(gamma-1))`.
    #[inline(always)]
    pub fn sound_speed(&self, rho: f64) -> f64 {
        (self.gamma * self.b / self.rho0 * powf_fast(rho / self.rho0, self.gamma - 1.0))
            .max(0.0)
            .sqrt()
    }

    /// Reference sound speed `c0 = sqrt(gamma B / rho0)` (m/s).
    pub fn reference_sound_speed(&self) -> f64 {
        (self.gamma * self.b / self.rho0).sqrt()
    }
}

/// `x^y` with a fast path for the small integer exponents of common EOS choices (gamma = 7, 1).
#[inline(always)]
fn powf_fast(x: f64, y: f64) -> f64 {
    if y == 7.0 {
        let x2 = x * x;
        let x3 = x2 * x;
        x3 * x3 * x
    } else if y == 6.0 {
        let x3 = x * x * x;
        x3 * x3
    } else if y == 1.0 {
        x
    } else if y == 0.0 {
        1.0
    } else {
        x.powf(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_sound_speed() {
        for gamma in [1.0, 7.0, 2.5] {
            let eos = Murnaghan::with_sound_speed(1000.0, 1.0e3, 34.31, gamma).unwrap();
            for rho in [950.0, 1000.0, 1003.7, 1040.0] {
                let p = eos.pressure(rho);
                assert!((eos.density(p) - rho).abs() < 1e-9 * rho);
                let d = 1e-4;
                let c2 = (eos.pressure(rho + d) - eos.pressure(rho - d)) / (2.0 * d);
                assert!((eos.sound_speed(rho) - c2.sqrt()).abs() < 1e-6 * c2.sqrt());
            }
            assert!((eos.pressure(1000.0) - 1.0e3).abs() < 1e-9);
            assert!((eos.reference_sound_speed() - 34.31).abs() < 1e-12);
        }
        let eos = Murnaghan::for_max_velocity(1000.0, 0.0, 2.0, 10.0, 7.0).unwrap();
        assert!((eos.reference_sound_speed() - 20.0).abs() < 1e-12);
        assert!(Murnaghan::new(-1.0, 0.0, 1.0, 7.0).is_err());
        assert!(Murnaghan::new(1.0, f64::NAN, 1.0, 7.0).is_err());
        assert!(Murnaghan::with_sound_speed(1.0, 0.0, 0.0, 7.0).is_err());
    }

    #[test]
    fn density_shortcuts_give_the_formula() {
        for gamma in [0.5, 1.0, 7.0, 2.5] {
            let eos = Murnaghan::new(1000.0, 1.0e3, 2.0e5, gamma).unwrap();
            let formula = |p: f64| {
                let base = ((p - eos.p0) / eos.b + 1.0).max(1e-3f64.powf(gamma));
                eos.rho0 * base.powf(1.0 / gamma)
            };
            // at p0 (no powf), above it (no floor), below it, and beyond the tension limit
            for p in [1.0e3, 1.0e3 + 1e-9, 5.0e4, 1.0e3 - 1.0, -1.0e5, -1.0e6] {
                assert_eq!(eos.density(p).to_bits(), formula(p).to_bits(), "p = {p}");
            }
            assert_eq!(eos.density(eos.p0), eos.rho0);
        }
    }

    #[test]
    fn tension_limit() {
        let eos = Murnaghan::new(1000.0, 0.0, 1e6, 7.0).unwrap();
        assert!(eos.pressure(900.0) < -5e5);
        let limited = eos.with_min_pressure(0.0).unwrap();
        assert_eq!(limited.pressure(900.0), 0.0);
        assert_eq!(limited.pressure(1010.0), eos.pressure(1010.0));
        assert!(eos.with_min_pressure(1.0).is_err());
        assert!(eos.with_min_pressure(f64::NAN).is_err());
    }
}
