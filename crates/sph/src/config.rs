//! Simulation configuration: a plain struct with public fields.

use crate::eos::Murnaghan;
use crate::inlet::{Inlet, Vent};
use crate::kernel::KernelKind;
use crate::porous::PorousMedium;
use crate::terms::{ArtificialViscosity, Viscosity};
use crate::wall::WallSurface;
use crate::SphError;
use nalgebra::SVector;
use std::sync::Arc;

/// Support window `(none, full)` of [`SphConfig::pressure_gradient_correction`] (fractions of a
/// full neighbourhood: the smallest diagonal entry of `M_a`, 1 for a full support, about 1/2 at
/// a flat free surface): plain symmetric sum below `none`, fully corrected above `full`.
pub const PRESSURE_CORRECTION_WINDOW: (f64, f64) = (0.75, 0.9);

/// A plane of symmetry treated with mirror particles (Morris 1997, paper section 4.3).
///
/// Every particle within the kernel support on the fluid side of the plane gets a ghost at the
/// reflected position `r' = r - 2 ((r - point) . n) n` with reflected velocity
/// `u' = u - 2 (u . n) n` (and reflected viscous stress `R tau R`, `R = I - 2 n n^T`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MirrorPlane<const D: usize> {
    /// A point of the plane (m).
    pub point: SVector<f64, D>,
    /// Normal pointing into the fluid (normalised by `Simulation::new`).
    pub normal: SVector<f64, D>,
}

/// How the particle loops run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Execution {
    /// rayon parallel loops (gather form: results are identical to `Sequential`).
    #[default]
    Parallel,
    /// Plain sequential loops.
    Sequential,
}

/// Velocity given to the wall particles in the viscous stress (the no-slip condition).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallVelocity {
    /// Adami, Hu & Adams 2012: every wall particle takes `2 u_w - u~`, `u~` the kernel
    /// (Shepard) average of the fluid velocities around it. One value per wall particle.
    Adami,
    /// Morris, Fox & Zhu 1997 (Takeda et al. 1994): for each fluid particle `a` the wall
    /// particle `b` it sees takes `u_b = u_w - min(d_b / d_a, max_ratio) (u_a - u_w)`, the
    /// linear extrapolation of the fluid velocity through the wall surface. `d_b` (m) is the
    /// distance of the wall particle to the wall surface (its distance to the nearest fluid
    /// particle minus `dp/2`, `dp = (m / rho)^(1/D)`), `d_a = r_ab . n_b - d_b` (m) that of the
    /// fluid particle to the wall plane of `b` (`n_b`: the kernel-weighted direction from `b`
    /// to its fluid neighbours), floored at `1e-3 h`. `max_ratio` (> 0, dimensionless) bounds
    /// the extrapolation (Morris: 1 + d_b/d_a <= 1.5; the second wall layer seen by the first
    /// fluid layer has d_b/d_a = 3, so 3 is the unbounded lattice value). Used in the velocity
    /// gradient (eq 19) and the pair gradient of the momentum equation; the continuity
    /// equation keeps the Adami velocity, and wall particles' own eq 19 gradients use it too.
    Morris { max_ratio: f64 },
}

/// Start-up ramp of paper 3.4: over `[0, duration]` the artificial viscosity is reduced
/// linearly from `initial_artificial_viscosity` to [`SphConfig::artificial_viscosity`] and a
/// strain-rate dependent law is activated linearly from its zero-shear value, with the ramp
/// fraction `s(t) = t / duration`:
///
/// `alpha(t) = alpha_i + s (alpha - alpha_i)`, `beta(t) = beta_i + s (beta - beta_i)`,
/// `mu(E, t) = (1 - s) mu_law(0) + s mu_law(E)` (see [`Viscosity::StartUp`]);
///
/// for `t >= duration` both are exactly the final values. A Newtonian or inviscid law is not
/// ramped (only the artificial viscosity is).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartUpRamp {
    /// Ramp interval (s), > 0.
    pub duration: f64,
    /// Artificial viscosity at `t = 0` (its `epsilon` is not ramped: the final one is used).
    pub initial_artificial_viscosity: ArtificialViscosity,
}

impl StartUpRamp {
    /// The ramp fraction `s(t) = clamp(t / duration, 0, 1)`.
    pub fn fraction(&self, t: f64) -> f64 {
        (t / self.duration).clamp(0.0, 1.0)
    }
}

/// Everything a [`crate::Simulation`] needs besides the particles (SI units).
#[derive(Debug, Clone)]
pub struct SphConfig<const D: usize> {
    /// Smoothing kernel (support 2h).
    pub kernel: KernelKind,
    /// Equation of state (eq 15).
    pub eos: Murnaghan,
    /// Physical viscosity law for the stress of eq 6 / 18 (inviscid: `-p I` only).
    pub viscosity: Viscosity,
    /// Wall velocity of the no-slip condition in the viscous stress (default Adami).
    pub wall_velocity: WallVelocity,
    /// Discrete viscous term (default: the eq 17/18 stress divergence).
    pub viscous_operator: crate::viscous_operator::ViscousOperator,
    /// With [`WallVelocity::Morris`]: extrapolate through the wall with a quadratic instead of a
    /// line, `u_b += d_b (d_a + d_b)/2 lap(u)_a` in the momentum equation, `lap(u)_a` the
    /// Morris-Laplacian estimate of each fluid particle solved consistently with these wall
    /// values (see [`crate::viscous_operator::wall_curvature_coefficient`]). Removes the
    /// first-order wall-shear error of the linear extrapolation in curved profiles. Default off.
    pub wall_curvature_correction: bool,
    /// Kernel gradient correction (Bonet & Lok 1999; Randles & Libersky 1996) of the viscous
    /// terms: each particle's eq 19 gradient becomes `L_a = [sum_b V_b (u_b - u_a) (x)
    /// grad_a W_ab] B_a` and the eq 17/18 stress divergence uses `B_a^T grad_a W_ab`, with
    /// `B_a = M_a^-1`, `M_a = sum_b V_b (r_b - r_a) (x) grad_a W_ab` (dimensionless; identity
    /// where a diagonal entry of `M_a` is below 1/2: less than half a support along an axis).
    /// Exact gradients of linear fields and, where `sum_b V_b grad_a W_ab = 0` (a full
    /// support), an exact divergence of linear stresses on any particle arrangement: without
    /// it the lattice moment `M` (1.01-1.02 for the cubic spline at h = 1.3 dp, 0.97 for
    /// Wendland C2) leaves a resolution-independent viscosity error (+1 % in a plane
    /// Poiseuille channel). Pressure, continuity and the Morris Laplacian are unchanged.
    /// Default off.
    pub kernel_gradient_correction: bool,
    /// Kernel-normalised pressure gradient (eq 14 / 21) of fluid particles with a full support:
    /// the symmetric sum `g_a = -sum_b m_b (p_a/eta_a^2 + p_b/eta_b^2 + Pi_ab) grad_a W_ab`
    /// becomes `B_s^T g_a`, `B_a = M_a^-1`, `M_a = -sum_b (m_b/eta_b) r_ab (x) grad_a W_ab`,
    /// `B_s = I + s (B_a - I)` with `s` rising from 0 to 1 as the smallest diagonal entry of
    /// `M_a` goes from [`PRESSURE_CORRECTION_WINDOW`]`.0` to `.1`. Where the support is full
    /// (`sum_b V_b grad W_ab = 0`) the corrected sum is the exact gradient of a linear pressure
    /// on any particle arrangement; without it the lattice moment (`M_xx` = 0.974 for Wendland
    /// C2 at h = 1.3 dp on a square lattice) leaves the gradient 2.6 % low, so that a
    /// drag-dominated (Darcy) flow needs a pressure gradient 2.7 % steeper than Darcy's to move
    /// at its speed. Particles with a truncated support (a flow front) keep the plain symmetric
    /// sum, whose zeroth-order term is the free-surface condition, and so do particles whose
    /// support straddles a porosity change (the 4.2 transition; `s` is scaled by
    /// [`crate::porous::uniform_porosity_weight`]), where that term's dipole must stay
    /// balanced. Momentum is no longer
    /// conserved to round-off (the drag of a porous medium does not conserve it either).
    /// Viscous runs only (the filling decks always have a viscosity). Default off.
    pub pressure_gradient_correction: bool,
    /// First-order consistent (kernel-normalised) continuity divergence (eq 13 / 20):
    /// `d eta_a/dt = sum_b m_b (u_a - u_b) . (B_a grad_a W_ab)`, `B_a = M_a^-1`,
    /// `M_a = -sum_b (m_b / eta_b) r_ab (x) grad_a W_ab`, so that the expansion of a particle
    /// whose support is truncated (the free surface of a flow front) is not underestimated.
    /// Identity where M_a is too poorly supported. Default off.
    pub continuity_correction: bool,
    /// Support window `(full, none)` of [`SphConfig::continuity_correction`]: with `lambda` the
    /// smallest diagonal entry of `M_a` (1 for a full support, about 1/2 at a flat free
    /// surface), the correction is `B_s = I + s (B_a - I)`, `s = (none - lambda)/(none - full)`
    /// clamped to [0, 1]: full below `full`, none above `none` (an interior particle keeps the
    /// plain, pairwise-antisymmetric sum).
    pub continuity_correction_window: (f64, f64),
    /// Monaghan artificial viscosity `alpha`, `beta`.
    /// Monaghan artificial viscosity `alpha`, `beta` (the final value when a start-up ramp is
    /// set).
    pub artificial_viscosity: ArtificialViscosity,
    /// Start-up ramp of the artificial viscosity and the viscosity law (paper 3.4); `None`: the
    /// final values from `t = 0`.
    pub start_up: Option<StartUpRamp>,
    /// XSPH `epsilon` (eq 26); 0 disables.
    pub xsph_epsilon: f64,
    /// Body force per unit mass (m/s^2), e.g. gravity.
    pub gravity: SVector<f64, D>,
    /// Acoustic CFL factor: `dt <= cfl_factor * h / (c + |u|)`.
    pub cfl_factor: f64,
    /// Viscous factor: `dt <= viscous_factor * h^2 rho / mu`.
    pub viscous_factor: f64,
    /// Body-force factor: `dt <= force_factor * sqrt(h / |a|)`.
    pub force_factor: f64,
    /// Upper bound of the time step (s).
    pub max_dt: Option<f64>,
    /// Periodic axes: `Some((lo, hi))` (m).
    pub periodic: [Option<(f64, f64)>; D],
    /// Planes of symmetry (mirror particles).
    pub mirror_planes: Vec<MirrorPlane<D>>,
    /// Evolve `h = h0 (rho0 / rho)^(1/D)` per fluid particle.
    pub variable_smoothing_length: bool,
    /// Clamp the extrapolated wall pressure at the EOS reference pressure `p0` (no suction):
    /// a wall then never pulls fluid towards it, which keeps violent free-surface impacts from
    /// drawing particles into the wall layers (with tension allowed, a 2D sloshing box at
    /// dp = a/32 had particles 0.83 dp beyond the wall face; clamped 0.27 dp). Default on.
    pub clamp_wall_pressure: bool,
    /// Wall particles keep the volume of their lattice, `V_w = m_w / eta_w` (m^3; m^2 in 2D):
    /// the wall pass sets the wall mass `m_w = eta_w V_w` (kg) with the apparent density
    /// `eta_w = phi rho(p_w)` of the extrapolated wall pressure (Adami, Hu & Adams 2012 use the
    /// wall's volume, not a mass, in the pair sums). With a fixed mass `rho0 phi V_w` a wall
    /// next to resin compressed to `rho` weighs `rho0 / rho` of its volume in the momentum
    /// (eq 24) and continuity (eq 23) sums: its repulsion and the compression it causes fall
    /// short by that factor and compressed resin leaks through it (case 5.1 with a soft EOS,
    /// rho / rho0 ~ 2). Default on; off: fixed wall masses (the earlier behaviour).
    pub wall_lattice_volume: bool,
    /// The geometric surface of the walls (a mould's outline and inserts, m); `None`: none.
    /// With it the fluid particles beyond the surface after a step (outside inlet regions and
    /// vents) are counted ([`crate::Diagnostics::outside_walls`]) and, with `wall_guard`, put
    /// back.
    pub wall_surface: Option<Arc<dyn WallSurface<D>>>,
    /// Kinematic no-penetration guard on `wall_surface`: a fluid particle that ends a step
    /// beyond it is moved to the nearest surface point plus `1e-3 h` along the normal into the
    /// fluid and loses its velocity component into the wall (counted in
    /// [`crate::Diagnostics::wall_corrections`]). Default on (no effect without a surface).
    pub wall_guard: bool,
    /// With `wall_guard`, the guard also acts on the velocity `u^(n+1/2)` before the continuity
    /// equation (eq 23) and the position update (eq 25): a fluid particle whose move `x + dt u`
    /// would end beyond the surface loses its velocity component into the wall first, so that
    /// the density change of the step follows the move the particle makes (counted in
    /// [`crate::Diagnostics::wall_velocity_corrections`]). Without it the guard only moves the
    /// particle back after the step, and the compression eq 23 gave it for the approach into
    /// the wall (against the walls' mirrored velocity) is kept while the approach is undone: a
    /// particle sliding along a wall gains density at every correction. Default on.
    pub wall_guard_velocity: bool,
    /// Velocity of the wall particles in the continuity equation (eq 23): true, the mirrored
    /// `2 u_w - u~` of Adami, Hu & Adams (`u~` the Shepard average of the fluid velocities
    /// around the wall particle: a fluid particle approaching a wall compresses as against its
    /// mirror image); false, the wall's own velocity `u_w`, so that the wall terms of eq 23
    /// change a fluid particle's density only by its motion relative to the wall particles
    /// (the change of its kernel sum). The mirrored velocity makes a wall "move" with `-u~`
    /// where it does not: next to a stagnation point on a wall or in a corner, where the fluid
    /// flowing along the wall converges or diverges, it compresses a fluid particle that does
    /// not approach anything. Default true.
    pub continuity_wall_mirror: bool,
    /// Continuity (eq 23) with the velocity the particles move with (eq 25): with XSPH
    /// (`xsph_epsilon > 0`) a fluid particle moves by `u + eps xsph` (eq 26) but eq 23 alone
    /// compresses it by `u`, so its density drifts from its packing (its kernel sum) wherever
    /// the XSPH moves do not cancel pairwise. The interior keeps them balanced; next to a wall,
    /// whose particles do not move, they do not cancel, and case 5.1 at c0 = 2 m/s piled resin
    /// on the top wall at 0.2-0.005 of the density of its packing, at zero pressure, until a
    /// density went negative. True adds the XSPH share `eps sum_b m_b (xsph_a - xsph_b) .
    /// grad_a W_ab` (walls and inflow particles: no XSPH move) to eq 23, and, with
    /// `wall_guard`, removes the part of the XSPH move into the wall surface of a particle
    /// whose full move would end beyond it (counted with the velocity corrections). Default
    /// false (as before).
    pub xsph_continuity: bool,
    /// Neighbour-grid cells per kernel support (1: cells of the support `2 h_max`; 2: cells of
    /// `h_max`, fewer candidates per particle; the default).
    pub cells_per_support: usize,
    /// Reorder particles by cell every this many steps (0: never).
    pub reorder_interval: u64,
    /// A fluid speed above this (m/s) stops the run with `SphError::Unstable`.
    pub max_speed: f64,
    /// Optional box `(min, max)` (m); fluid particles outside it are counted as escaped.
    pub domain: Option<(SVector<f64, D>, SVector<f64, D>)>,
    /// Parallel or sequential loops.
    pub execution: Execution,
    /// Porous medium sampled at every particle each step (paper 3.3); `None`: no porous media
    /// (phi = 1, K^-1 = 0 everywhere).
    pub porous: Option<Arc<dyn PorousMedium<D>>>,
    /// Viscosity of the Darcy drag `phi^2 mu K^-1 u / eta` (Pa s, eq 14); `None`: the
    /// viscosity law at zero strain rate.
    pub drag_viscosity: Option<f64>,
    /// Inflow regions (paper 4.3).
    pub inlets: Vec<Inlet<D>>,
    /// Vents: fluid entering them is removed.
    pub vents: Vec<Vent<D>>,
}

impl<const D: usize> SphConfig<D> {
    /// Defaults around an equation of state: cubic spline, inviscid, artificial viscosity
    /// `alpha = 0.01, beta = 0`, XSPH 0.3, no body force, time-step factors 0.25 (acoustic),
    /// 0.125 (viscous), 0.25 (body force), no periodic axis or mirror, fixed h, reordering every
    /// 20 steps, Adami wall velocity, grid cells of half the support, wall pressure clamped at
    /// p0, runaway speed = the reference sound speed, no domain box, parallel loops, no porous
    /// medium, inlet or vent, no start-up ramp.
    pub fn new(eos: Murnaghan) -> Self {
        Self {
            kernel: KernelKind::CubicSpline,
            eos,
            viscosity: Viscosity::Inviscid,
            wall_velocity: WallVelocity::Adami,
            viscous_operator: Default::default(),
            wall_curvature_correction: false,
            kernel_gradient_correction: false,
            pressure_gradient_correction: false,
            continuity_correction: false,
            continuity_correction_window: (0.75, 0.95),
            artificial_viscosity: ArtificialViscosity::new(0.01, 0.0),
            start_up: None,
            xsph_epsilon: 0.3,
            gravity: SVector::zeros(),
            cfl_factor: 0.25,
            viscous_factor: 0.125,
            force_factor: 0.25,
            max_dt: None,
            periodic: [None; D],
            mirror_planes: Vec::new(),
            variable_smoothing_length: false,
            clamp_wall_pressure: true,
            wall_lattice_volume: true,
            wall_surface: None,
            wall_guard: true,
            wall_guard_velocity: true,
            continuity_wall_mirror: true,
            xsph_continuity: false,
            cells_per_support: 2,
            reorder_interval: 20,
            max_speed: eos.reference_sound_speed(),
            domain: None,
            execution: Execution::Parallel,
            porous: None,
            drag_viscosity: None,
            inlets: Vec::new(),
            vents: Vec::new(),
        }
    }

    /// Artificial viscosity in force at time `t` (s): during a start-up ramp (paper 3.4)
    /// `alpha(t) = alpha_i + s (alpha - alpha_i)` and the same for `beta`, `s = t / duration`
    /// ([`StartUpRamp`]); the configured value otherwise (exactly, from `t >= duration` on).
    pub fn artificial_viscosity_at(&self, t: f64) -> ArtificialViscosity {
        match &self.start_up {
            Some(r) if t < r.duration => {
                let s = r.fraction(t);
                let (i, f) = (&r.initial_artificial_viscosity, &self.artificial_viscosity);
                ArtificialViscosity {
                    alpha: i.alpha + s * (f.alpha - i.alpha),
                    beta: i.beta + s * (f.beta - i.beta),
                    epsilon: f.epsilon,
                }
            }
            _ => self.artificial_viscosity,
        }
    }

    /// Viscosity law in force at time `t` (s): during a start-up ramp (paper 3.4) a
    /// strain-rate dependent law is blended from its zero-shear value,
    /// `mu(E, t) = (1 - s) mu_law(0) + s mu_law(E)`, `s = t / duration` ([`Viscosity::StartUp`]);
    /// the configured law otherwise (exactly, from `t >= duration` on, and always for a
    /// Newtonian or inviscid law).
    pub fn viscosity_at(&self, t: f64) -> Viscosity {
        match (&self.start_up, self.viscosity.generalised_newtonian()) {
            (Some(r), Some(law)) if t < r.duration => Viscosity::StartUp {
                law,
                activation: r.fraction(t),
            },
            _ => self.viscosity,
        }
    }

    /// Checks every field; returns the first problem found.
    pub fn validate(&self) -> Result<(), SphError> {
        let bad = |msg: String| Err(SphError::InvalidConfig(msg));
        if !(1..=3).contains(&D) {
            return bad(format!("dimension must be 1, 2 or 3, found {D}"));
        }
        self.eos.validate()?;
        self.viscosity.validate()?;
        if let WallVelocity::Morris { max_ratio } = self.wall_velocity {
            if !(max_ratio.is_finite() && max_ratio > 0.0) {
                return bad(format!(
                    "Morris wall velocity needs a finite max_ratio > 0, found {max_ratio}"
                ));
            }
        }
        let av = &self.artificial_viscosity;
        if !(av.alpha.is_finite() && av.alpha >= 0.0 && av.beta.is_finite() && av.beta >= 0.0) {
            return bad(format!(
                "artificial viscosity alpha and beta must be finite and >= 0, found {} and {}",
                av.alpha, av.beta
            ));
        }
        if !(av.epsilon.is_finite() && av.epsilon > 0.0) {
            return bad(format!(
                "artificial viscosity epsilon must be > 0, found {}",
                av.epsilon
            ));
        }
        if self.pressure_gradient_correction && self.viscosity.is_inviscid() {
            return bad(
                "pressure_gradient_correction needs a viscous fluid (the inviscid momentum pass \
                 does not apply it), found an inviscid one"
                    .to_string(),
            );
        }
        let (full, none) = self.continuity_correction_window;
        if !(full.is_finite() && none.is_finite() && 0.0 < full && full < none && none <= 1.0) {
            return bad(format!(
                "continuity correction window must satisfy 0 < full < none <= 1 (fractions of a \
                 full neighbourhood), found ({full}, {none})"
            ));
        }
        if let Some(r) = &self.start_up {
            if !(r.duration.is_finite() && r.duration > 0.0) {
                return bad(format!(
                    "start-up ramp duration must be finite and > 0, found {} s",
                    r.duration
                ));
            }
            let i = &r.initial_artificial_viscosity;
            if !(i.alpha.is_finite() && i.alpha >= 0.0 && i.beta.is_finite() && i.beta >= 0.0) {
                return bad(format!(
                    "start-up artificial viscosity alpha and beta must be finite and >= 0, \
                     found {} and {}",
                    i.alpha, i.beta
                ));
            }
            if matches!(self.viscosity, Viscosity::StartUp { .. }) {
                return bad(
                    "the configured viscosity must be the final law, not a StartUp blend \
                     (the ramp builds the blend)"
                        .into(),
                );
            }
        }
        if !(self.xsph_epsilon.is_finite() && (0.0..=1.0).contains(&self.xsph_epsilon)) {
            return bad(format!(
                "XSPH epsilon must be in [0, 1], found {}",
                self.xsph_epsilon
            ));
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return bad(format!(
                "gravity must be finite, found {:?}",
                self.gravity.as_slice()
            ));
        }
        for (name, f) in [
            ("cfl_factor", self.cfl_factor),
            ("viscous_factor", self.viscous_factor),
            ("force_factor", self.force_factor),
        ] {
            if !(f.is_finite() && f > 0.0 && f <= 1.0) {
                return bad(format!("{name} must be in (0, 1], found {f}"));
            }
        }
        if let Some(dt) = self.max_dt {
            if !(dt.is_finite() && dt > 0.0) {
                return bad(format!("max_dt must be positive, found {dt} s"));
            }
        }
        for (k, p) in self.periodic.iter().enumerate() {
            if let Some((lo, hi)) = p {
                if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                    return bad(format!(
                        "periodic axis {k} needs finite lo < hi, found ({lo}, {hi})"
                    ));
                }
            }
        }
        for (i, m) in self.mirror_planes.iter().enumerate() {
            let n = m.normal.norm();
            if !(n.is_finite() && n > 0.0) || m.point.iter().any(|x| !x.is_finite()) {
                return bad(format!(
                    "mirror plane {i} needs a finite point and a non-zero normal"
                ));
            }
        }
        if !(1..=crate::grid::MAX_REACH).contains(&self.cells_per_support) {
            return bad(format!(
                "cells_per_support must be 1 or 2, found {}",
                self.cells_per_support
            ));
        }
        if !(self.max_speed.is_finite() && self.max_speed > 0.0) {
            return bad(format!(
                "max_speed must be positive, found {} m/s",
                self.max_speed
            ));
        }
        if let Some((lo, hi)) = &self.domain {
            for k in 0..D {
                if !(lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]) {
                    return bad(format!(
                        "domain box needs finite min < max on axis {k}, found ({}, {})",
                        lo[k], hi[k]
                    ));
                }
            }
        }
        if let Some(mu) = self.drag_viscosity {
            if !(mu.is_finite() && mu >= 0.0) {
                return bad(format!(
                    "drag viscosity must be finite and >= 0, found {mu} Pa s"
                ));
            }
        }
        for (i, inlet) in self.inlets.iter().enumerate() {
            inlet
                .validate()
                .map_err(|e| SphError::InvalidConfig(format!("inlet {i}: {e}")))?;
        }
        for (i, v) in self.vents.iter().enumerate() {
            v.validate()
                .map_err(|e| SphError::InvalidConfig(format!("vent {i}: {e}")))?;
        }
        Ok(())
    }

    /// Viscosity of the drag term (Pa s): `drag_viscosity`, else the law at zero strain rate.
    pub fn drag_mu(&self) -> f64 {
        use crate::terms::Rheology;
        self.drag_viscosity
            .unwrap_or_else(|| self.viscosity.viscosity(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terms::{Carreau, GeneralisedNewtonian, Rheology};
    use crate::{ParticleKind, Particles, Simulation};
    use nalgebra::Vector2;

    fn eos() -> Murnaghan {
        Murnaghan::for_max_velocity(1000.0, 0.0, 0.1, 10.0, 7.0).unwrap()
    }

    fn carreau() -> Carreau {
        Carreau {
            mu_0: 2.0,
            mu_inf: 0.2,
            xi: 0.3,
            alpha: 2.0,
            beta: 0.4,
        }
    }

    #[test]
    fn ramps_follow_the_stated_linear_blends() {
        let mut c = SphConfig::<2>::new(eos());
        c.artificial_viscosity = ArtificialViscosity::new(0.02, 0.01);
        c.viscosity = Viscosity::Carreau(carreau());
        c.start_up = Some(StartUpRamp {
            duration: 0.5,
            initial_artificial_viscosity: ArtificialViscosity::new(1.0, 2.0),
        });
        c.validate().unwrap();
        for t in [0.0, 0.1, 0.25, 0.4999] {
            let s = t / 0.5;
            let av = c.artificial_viscosity_at(t);
            assert_eq!(av.alpha, 1.0 + s * (0.02 - 1.0));
            assert_eq!(av.beta, 2.0 + s * (0.01 - 2.0));
            let v = c.viscosity_at(t);
            for e in [0.0, 1.0, 30.0] {
                let expect = (1.0 - s) * 2.0 + s * carreau().viscosity(e);
                assert!((v.viscosity(e) - expect).abs() <= 1e-15 * expect);
            }
        }
        // t >= duration: exactly the final values
        for t in [0.5, 0.7] {
            assert_eq!(c.artificial_viscosity_at(t), c.artificial_viscosity);
            assert_eq!(c.viscosity_at(t), c.viscosity);
        }
        // t = 0: the zero-shear Newtonian value whatever the strain rate
        assert_eq!(c.viscosity_at(0.0).viscosity(50.0), 2.0);
        // a Newtonian law is never blended; no ramp: constant
        c.viscosity = Viscosity::Newtonian { mu: 0.3 };
        assert_eq!(c.viscosity_at(0.1), c.viscosity);
        c.start_up = None;
        c.viscosity = Viscosity::Carreau(carreau());
        assert_eq!(c.viscosity_at(0.0), c.viscosity);
        assert_eq!(c.artificial_viscosity_at(0.0), c.artificial_viscosity);
    }

    #[test]
    fn continuity_correction_window_is_validated() {
        let mut c = SphConfig::<2>::new(eos());
        c.validate().unwrap();
        for w in [
            (0.95, 0.75),
            (0.0, 0.9),
            (0.5, 1.5),
            (f64::NAN, 0.9),
            (0.8, 0.8),
        ] {
            c.continuity_correction_window = w;
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains("continuity correction window"), "{e}");
        }
    }

    #[test]
    fn ramp_is_validated() {
        let mut c = SphConfig::<2>::new(eos());
        let ramp = StartUpRamp {
            duration: 0.0,
            initial_artificial_viscosity: ArtificialViscosity::new(1.0, 0.0),
        };
        c.start_up = Some(ramp);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("duration must be finite and > 0"), "{e}");
        c.start_up = Some(StartUpRamp {
            duration: 1.0,
            initial_artificial_viscosity: ArtificialViscosity::new(-1.0, 0.0),
        });
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("start-up artificial viscosity"), "{e}");
        c.start_up = Some(StartUpRamp {
            duration: 1.0,
            ..ramp
        });
        c.viscosity = Viscosity::StartUp {
            law: GeneralisedNewtonian::Carreau(carreau()),
            activation: 0.5,
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("final law"), "{e}");
    }

    /// A small periodic wall-bounded channel driven by a body force.
    fn channel(viscosity: Viscosity) -> Simulation<2> {
        let (n, nx, dp) = (8usize, 8usize, 1e-3 / 8.0);
        let h = 1.3 * dp;
        let mut p = Particles::<2>::new();
        for j in 0..(n + 6) {
            for i in 0..nx {
                let y = (j as f64 - 2.5) * dp;
                let kind = if y > 0.0 && y < 1e-3 {
                    ParticleKind::Fluid
                } else {
                    ParticleKind::Wall
                };
                let x = Vector2::new((i as f64 + 0.5) * dp, y);
                p.push(kind, x, Vector2::zeros(), 1000.0, 1000.0 * dp * dp, h);
            }
        }
        let mut c = SphConfig::new(eos());
        c.viscosity = viscosity;
        c.gravity = Vector2::new(5.0, 0.0);
        c.periodic = [Some((0.0, nx as f64 * dp)), None];
        Simulation::new(p, c).unwrap()
    }

    #[test]
    fn carreau_with_equal_viscosities_is_bitwise_newtonian() {
        let newt = Viscosity::Newtonian { mu: 0.05 };
        let car = Viscosity::Carreau(Carreau {
            mu_0: 0.05,
            mu_inf: 0.05,
            ..carreau()
        });
        let (mut a, mut b) = (channel(newt), channel(car));
        for _ in 0..40 {
            let (sa, sb) = (a.step().unwrap(), b.step().unwrap());
            assert_eq!(sa.dt.to_bits(), sb.dt.to_bits());
        }
        assert!(a.particles.velocity.iter().any(|u| u.norm() > 0.0));
        for (ua, ub) in a.particles.velocity.iter().zip(&b.particles.velocity) {
            assert_eq!(ua[0].to_bits(), ub[0].to_bits());
            assert_eq!(ua[1].to_bits(), ub[1].to_bits());
        }
        for (ra, rb) in a.particles.density.iter().zip(&b.particles.density) {
            assert_eq!(ra.to_bits(), rb.to_bits());
        }
    }
}
