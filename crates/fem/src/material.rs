//! Linear elastic material with an initial internal stress state.

use nalgebra::SMatrix;

use crate::FemError;

/// Isotropic linear elastic material (SI units) with a constant initial stress, e.g. the
/// initial compression of a foam core (paper, section 5.3: "a linear-elastic material behavior
/// with initial internal compressive stress is assumed since the compression remains limited").
/// The stress of an element is `sigma = sigma_0 + lambda tr(eps) I + 2 mu eps`.
/// In 2D the state is plane strain (`eps_zz = 0`) and only the in-plane stress is modelled.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearElastic<const D: usize> {
    /// Young's modulus E, Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio nu, in (-1, 0.5).
    pub poisson_ratio: f64,
    /// Mass density rho, kg/m^3.
    pub density: f64,
    /// Initial (pre-)stress sigma_0, Pa, symmetric; tension positive.
    pub initial_stress: SMatrix<f64, D, D>,
}

impl<const D: usize> LinearElastic<D> {
    /// Stress-free material.
    pub fn new(youngs_modulus: f64, poisson_ratio: f64, density: f64) -> Self {
        LinearElastic {
            youngs_modulus,
            poisson_ratio,
            density,
            initial_stress: SMatrix::zeros(),
        }
    }

    /// Same material with the initial stress `sigma_0` (Pa, tension positive).
    pub fn with_initial_stress(mut self, initial_stress: SMatrix<f64, D, D>) -> Self {
        self.initial_stress = initial_stress;
        self
    }

    /// Checks E > 0, rho > 0, -1 < nu < 0.5 and a finite symmetric initial stress; `set` names
    /// the element set in the error.
    pub fn validate(&self, set: &str) -> Result<(), FemError> {
        let bad = |field, expected, found| {
            Err(FemError::InvalidMaterial {
                set: set.into(),
                field,
                expected,
                found,
            })
        };
        if !(self.youngs_modulus > 0.0 && self.youngs_modulus.is_finite()) {
            return bad(
                "Young's modulus (Pa)",
                "finite and > 0",
                self.youngs_modulus,
            );
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return bad("Poisson's ratio", "in (-1, 0.5)", self.poisson_ratio);
        }
        if !(self.density > 0.0 && self.density.is_finite()) {
            return bad("density (kg/m^3)", "finite and > 0", self.density);
        }
        let s = &self.initial_stress;
        if let Some(v) = s.iter().find(|v| !v.is_finite()) {
            return bad("initial stress (Pa)", "finite", *v);
        }
        let asym = (s - s.transpose()).abs().max();
        if asym > 1e-12 * s.abs().max() {
            return bad(
                "initial stress asymmetry |s - s^T| (Pa)",
                "0 (a symmetric tensor)",
                asym,
            );
        }
        Ok(())
    }

    /// Lame constants (lambda, mu), Pa.
    pub fn lame(&self) -> (f64, f64) {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        (
            e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
            e / (2.0 * (1.0 + nu)),
        )
    }

    /// P-wave (oedometric, constrained) modulus `lambda + 2 mu = E (1-nu) / ((1+nu)(1-2nu))`, Pa.
    pub fn oedometric_modulus(&self) -> f64 {
        let (l, m) = self.lame();
        l + 2.0 * m
    }

    /// Dilatational wave speed `c = sqrt((lambda + 2 mu) / rho)`, m/s.
    pub fn dilatational_wave_speed(&self) -> f64 {
        (self.oedometric_modulus() / self.density).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        let ok = LinearElastic::<3>::new(1e6, 0.3, 100.0);
        assert!(ok.validate("core").is_ok());
        let e = LinearElastic::<3>::new(-1.0, 0.3, 100.0).validate("core");
        assert!(
            matches!(e, Err(FemError::InvalidMaterial { field, .. }) if field.starts_with("Young"))
        );
        let nu = LinearElastic::<2>::new(1e6, 0.5, 100.0).validate("core");
        assert!(
            matches!(nu, Err(FemError::InvalidMaterial { field, .. }) if field.starts_with("Poisson"))
        );
        let rho = LinearElastic::<2>::new(1e6, 0.2, 0.0).validate("skin");
        assert!(
            matches!(rho, Err(FemError::InvalidMaterial { ref set, field, .. }) if field.starts_with("density") && set == "skin")
        );
        let mut s = SMatrix::<f64, 2, 2>::zeros();
        s[(0, 1)] = 1.0;
        let asym = LinearElastic::<2>::new(1e6, 0.2, 1.0)
            .with_initial_stress(s)
            .validate("a");
        assert!(asym.is_err());
        let m = LinearElastic::<3>::new(2.0e11, 0.25, 7800.0);
        let eoed = 2.0e11 * 0.75 / (1.25 * 0.5);
        assert!((m.oedometric_modulus() - eoed).abs() < 1e-3);
    }
}
