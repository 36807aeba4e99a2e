//! The physical terms of the SPH equations, one small struct per term.
//!
//! Each term holds its constants (worked out once in `new`) and evaluates its pair or particle
//! contribution; the fused neighbour loops in `step.rs` call them with pair geometry computed
//! once per neighbour.

use crate::SphError;
use nalgebra::{SMatrix, SVector};

/// Monaghan & Gingold (1983) artificial viscosity, the `Pi_ab` of paper eq 14, 17, 21, 24:
///
/// `Pi_ab = (-alpha c_ab mu_ab + beta mu_ab^2) / rho_ab` if `u_ab . r_ab < 0`, else 0, with
/// `mu_ab = h_ab u_ab . r_ab / (|r_ab|^2 + epsilon h_ab^2)`, `epsilon = 0.01`, mean sound speed
/// `c_ab` and mean density `rho_ab`. It enters the momentum equation as
/// `du_a/dt += -sum_b m_b Pi_ab grad_a W_ab` (the paper's `+Pi_ab I` with its sign absorbed in
/// the definition of `Pi`). `alpha = beta = 0` disables it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArtificialViscosity {
    pub alpha: f64,
    pub beta: f64,
    /// The `epsilon` guarding `mu_ab` at small separation (default 0.01).
    pub epsilon: f64,
}

impl ArtificialViscosity {
    /// Artificial viscosity with the usual `epsilon = 0.01`.
    pub fn new(alpha: f64, beta: f64) -> Self {
        Self {
            alpha,
            beta,
            epsilon: 0.01,
        }
    }

    /// No artificial viscosity.
    pub fn none() -> Self {
        Self::new(0.0, 0.0)
    }

    /// True when both coefficients are zero.
    pub fn is_off(&self) -> bool {
        self.alpha == 0.0 && self.beta == 0.0
    }

    /// `Pi_ab` (units of p/rho^2: m^5 kg^-1 s^-2) for a pair
    /// with `u_ab . r_ab = vr`, `|r_ab|^2 = r2`, mean smoothing length `h`, mean sound speed `c`
    /// and mean density `rho`.
    #[inline(always)]
    pub fn pi_ab(&self, vr: f64, r2: f64, h: f64, c: f64, rho: f64) -> f64 {
        if vr >= 0.0 {
            return 0.0;
        }
        let mu = h * vr / (r2 + self.epsilon * h * h);
        (-self.alpha * c * mu + self.beta * mu * mu) / rho
    }
}

/// A viscosity law: dynamic viscosity (Pa s) as a function of the total strain rate
/// `E = sqrt(2 D:D)` (1/s), `D` the strain-rate tensor (paper eq 7 uses E).
pub trait Rheology: Sync {
    /// Dynamic viscosity mu(E) in Pa s.
    fn viscosity(&self, strain_rate: f64) -> f64;
}

/// The viscosity laws the solver knows. The viscous stress (eq 6) is evaluated through
/// [`Viscosity::viscosity`], so new laws (Carreau eq 7, power law) plug in here.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Viscosity {
    /// No physical viscosity (the stress is `-p I`; only artificial viscosity dissipates).
    #[default]
    Inviscid,
    /// Newtonian fluid of dynamic viscosity `mu` (Pa s).
    Newtonian { mu: f64 },
}

impl Viscosity {
    /// True when there is no physical viscous stress.
    pub fn is_inviscid(&self) -> bool {
        match self {
            Viscosity::Inviscid => true,
            Viscosity::Newtonian { mu } => *mu == 0.0,
        }
    }

    /// Largest viscosity (Pa s) the law can give (bounds the viscous time step).
    pub fn max_viscosity(&self) -> f64 {
        match self {
            Viscosity::Inviscid => 0.0,
            Viscosity::Newtonian { mu } => *mu,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), SphError> {
        match self {
            Viscosity::Inviscid => Ok(()),
            Viscosity::Newtonian { mu } if mu.is_finite() && *mu >= 0.0 => Ok(()),
            Viscosity::Newtonian { mu } => Err(SphError::InvalidConfig(format!(
                "Newtonian viscosity must be finite and >= 0, found {mu} Pa s"
            ))),
        }
    }
}

impl Rheology for Viscosity {
    #[inline]
    fn viscosity(&self, _strain_rate: f64) -> f64 {
        match self {
            Viscosity::Inviscid => 0.0,
            Viscosity::Newtonian { mu } => *mu,
        }
    }
}

/// Viscous stress of paper eq 6 from the velocity gradient `L_ij = d u_i / d x_j` (eq 19):
///
/// `tau = mu(E) (L + L^T) - (2 mu / 3) tr(L) I`, `E = sqrt(2 D:D)`, `D = (L + L^T)/2`.
///
/// The 2/3 is the paper's (three-dimensional, Stokes) value, also used in plane 2D flow.
/// Returns `(tau, E)` with tau in Pa.
#[inline]
pub fn viscous_stress<const D: usize, R: Rheology + ?Sized>(
    rheology: &R,
    velocity_gradient: &SMatrix<f64, D, D>,
) -> (SMatrix<f64, D, D>, f64) {
    let e = strain_rate(velocity_gradient);
    let mu = rheology.viscosity(e);
    (stress_with_viscosity(mu, velocity_gradient), e)
}

/// Newtonian-form stress of eq 6 for a given viscosity `mu` (Pa s):
/// `tau = mu (L + L^T) - (2 mu / 3) tr(L) I` (Pa).
#[inline(always)]
pub fn stress_with_viscosity<const D: usize>(
    mu: f64,
    l: &SMatrix<f64, D, D>,
) -> SMatrix<f64, D, D> {
    let mut tau = (l + l.transpose()) * mu;
    let d = 2.0 * mu / 3.0 * l.trace();
    for i in 0..D {
        tau[(i, i)] -= d;
    }
    tau
}

/// Total strain rate `E = sqrt(2 D:D)` (1/s) of a velocity gradient `L`, `D = (L + L^T)/2`.
#[inline]
pub fn strain_rate<const D: usize>(l: &SMatrix<f64, D, D>) -> f64 {
    let s = l + l.transpose();
    (0.5 * s.component_mul(&s).sum()).sqrt()
}

/// Velocity gradient of the pair a-b used in the viscous stress of the momentum equation:
///
/// `L_ab = Lbar + [(u_b - u_a) - Lbar (r_b - r_a)] (r_b - r_a)^T / |r_ab|^2`,
/// `Lbar = (L_a + L_b)/2`,
///
/// i.e. the mean of the particles' eq 19 gradients with its derivative along the pair replaced
/// by the pair's finite difference. For a linear velocity field it equals the exact gradient
/// (the correction vanishes); for the even-odd (zigzag) mode, which the nested eq 19 + eq 17
/// operator cannot see, it restores the dissipation (a Morris-like term along the pair).
#[inline(always)]
pub fn pair_velocity_gradient<const D: usize>(
    l_a: &SMatrix<f64, D, D>,
    l_b: &SMatrix<f64, D, D>,
    u_ab: &SVector<f64, D>,
    r_ab: &SVector<f64, D>,
    r2: f64,
) -> SMatrix<f64, D, D> {
    let lbar = (l_a + l_b) * 0.5;
    // (u_b - u_a) - Lbar (r_b - r_a) = -(u_ab - Lbar r_ab)
    let jump = lbar * r_ab - u_ab;
    lbar + jump * (r_ab.transpose() * (-1.0 / r2))
}

/// XSPH correction of paper eq 26 (Monaghan 1994), written with the density:
///
/// `dr_a/dt = u_a + epsilon sum_b m_b (u_b - u_a) / ((rho_a + rho_b)/2) W_ab`.
///
/// `epsilon = 0` disables it (default 0.3 in [`crate::SphConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xsph {
    pub epsilon: f64,
}

impl Xsph {
    pub fn new(epsilon: f64) -> Self {
        Self { epsilon }
    }

    /// The pair term `m_b (u_b - u_a) / ((rho_a + rho_b)/2) W_ab` (m/s), before `epsilon`.
    #[inline(always)]
    pub fn pair<const D: usize>(
        m_b: f64,
        u_ba: &SVector<f64, D>,
        rho_a: f64,
        rho_b: f64,
        w: f64,
    ) -> SVector<f64, D> {
        u_ba * (2.0 * m_b * w / (rho_a + rho_b))
    }
}

/// Continuity equation (paper eq 16 / 23): `drho_a/dt = sum_b m_b (u_a - u_b) . grad_a W_ab`.
pub struct Continuity;

impl Continuity {
    /// The pair term `m_b (u_a - u_b) . grad_a W_ab` (kg m^-3 s^-1).
    #[inline(always)]
    pub fn pair<const D: usize>(m_b: f64, u_ab: &SVector<f64, D>, grad_w: &SVector<f64, D>) -> f64 {
        m_b * u_ab.dot(grad_w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn newtonian_stress_of_simple_shear_and_dilatation() {
        let mu = 0.2;
        let law = Viscosity::Newtonian { mu };
        // simple shear u_x = G y: tau_xy = mu G, E = G.
        let g = 3.0;
        let mut l = Matrix3::zeros();
        l[(0, 1)] = g;
        let (tau, e) = viscous_stress(&law, &l);
        assert!((tau[(0, 1)] - mu * g).abs() < 1e-15);
        assert!((tau[(1, 0)] - mu * g).abs() < 1e-15);
        assert!(tau[(0, 0)].abs() < 1e-15);
        assert!((e - g).abs() < 1e-14);
        // isotropic dilatation L = k I: tau = 2 mu k I - 2 mu k I = 0.
        let (tau, _) = viscous_stress(&law, &(Matrix3::identity() * 1.7));
        assert!(tau.norm() < 1e-14);
    }

    #[test]
    fn pair_gradient_is_exact_for_linear_fields_and_sees_zigzag() {
        let g = SMatrix::<f64, 2, 2>::new(0.3, -1.2, 0.7, 0.1);
        let r_ab = SVector::<f64, 2>::new(0.01, -0.02);
        let u_ab = g * r_ab;
        let l = pair_velocity_gradient(&g, &g, &u_ab, &r_ab, r_ab.norm_squared());
        assert!((l - g).norm() < 1e-14);
        // zigzag: particle gradients zero, velocities differ.
        let z = SMatrix::<f64, 2, 2>::zeros();
        let r_ab = SVector::<f64, 2>::new(0.0, -0.01);
        let u_ab = SVector::<f64, 2>::new(2.0, 0.0);
        let l = pair_velocity_gradient(&z, &z, &u_ab, &r_ab, 1e-4);
        // du_x/dy = (u_b - u_a)/(y_b - y_a) = -2 / 0.01
        assert!((l[(0, 1)] + 200.0).abs() < 1e-9);
    }

    #[test]
    fn artificial_viscosity_only_for_approaching_pairs() {
        let av = ArtificialViscosity::new(0.1, 0.0);
        assert_eq!(av.pi_ab(1.0, 1.0, 0.1, 10.0, 1000.0), 0.0);
        let pi = av.pi_ab(-1.0, 0.01, 0.1, 10.0, 1000.0);
        let mu = -0.1 / (0.01 + 0.01 * 0.01);
        assert!((pi - (-0.1 * 10.0 * mu / 1000.0)).abs() < 1e-15);
        assert!(pi > 0.0);
    }
}
