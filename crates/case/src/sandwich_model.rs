//! 1D semi-analytic model of sandwich moulding at constant flow rate (paper 5.3).
//!
//! A porous skin of initial thickness `t0` lies between the rigid mould wall and an impermeable
//! elastic foam core of thickness `tc` (from the skin face to a fixed face or a plane of
//! symmetry), modulus `E`, Poisson ratio `nu`, pre-compressed by `sigma0` (Pa, compressive
//! positive) which the fibre bed carries. Resin enters at `x = 0` at the constant flow rate `Q`
//! (m^2/s per metre of width, 2D).
//!
//! **Core as a Winkler foundation.** A core strip loaded by the resin pressure `p` on the skin
//! face and held on its far face deforms in uniaxial strain (laterally confined, the thickness
//! small against the length over which `p` varies): `eps_yy = d(sigma_yy) / E_oed` with the
//! oedometric modulus `E_oed = E (1 - nu) / ((1 + nu)(1 - 2 nu))`. The fibre bed carries the
//! initial stress until `p` exceeds it, so the face moves by `(p - sigma0) tc / E_oed` once
//! `p > sigma0`: a foundation of stiffness `E_oed / tc` (Pa/m) with a threshold, and the local
//! skin gap is
//!
//! `t(x) = t0 + max(0, p(x) - sigma0) tc / E_oed`.
//!
//! **Skin properties** follow the gap through the deck's laws ([`GapPorosityLaw`],
//! [`PermeabilityLaw`]): porosity `phi(t)`, permeability `K(phi)`.
//!
//! **Flow** (Darcy, paper eq 14 in its drag-dominated limit): quasi-steady behind the front,
//! the flow rate per width is `Q` everywhere in the filled part, so
//! `dp/dx = -mu Q / (K(t) t)`, `p(x_f) = 0`. Integrating in `p` instead of `x` gives the front
//! and the stored resin volume per width as explicit integrals of the inlet pressure:
//!
//! `x_f(p_in) = 1/(mu Q) int_0^p_in T(p) dp`,  `V(p_in) = 1/(mu Q) int_0^p_in phi t T(p) dp`,
//!
//! with the transmissivity `T = K t` (m^3). The stored volume includes the opening of the gap
//! (`phi t` is the resin volume per area). Volume balance gives the time: `t = V / Q`. The
//! integrands are smooth between the pressures where the gap starts to open (`sigma0`) and where
//! the tables have breakpoints; the integrals use composite Simpson rules on each smooth piece
//! (fourth order). With a rigid core the model is the closed form `p_in = mu Q x_f / (K0 t0)`,
//! `x_f = Q t / (phi0 t0)`.
//!
//! The quasi-steady assumption neglects the rate at which the gap opens behind the front against
//! `Q`; [`SandwichModel::storage_flux_fraction`] estimates that share.

// `!(x > 0.0)` comparisons are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

/// A model-input error: which parameter and what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{parameter}: {message}")]
pub struct ModelError {
    pub parameter: String,
    pub message: String,
}

fn err(parameter: &str, message: impl Into<String>) -> ModelError {
    ModelError {
        parameter: parameter.into(),
        message: message.into(),
    }
}

/// Porosity of the skin as a function of its local gap (thickness), m -> dimensionless.
#[derive(Debug, Clone, PartialEq)]
pub enum GapPorosityLaw {
    /// Fibre volume conserved: `phi = 1 - Vf0 gap0 / gap` (a preform of fibre volume fraction
    /// `Vf0` at gap `gap0`, m).
    FibreConservation {
        fibre_volume_fraction_0: f64,
        gap_0: f64,
    },
    /// Piecewise linear `phi(gap)`, clamped at the ends; gaps in m, increasing; porosity in
    /// (0, 1], non-decreasing.
    Table { gap: Vec<f64>, porosity: Vec<f64> },
}

/// Permeability of the skin as a function of its porosity, dimensionless -> m^2.
#[derive(Debug, Clone, PartialEq)]
pub enum PermeabilityLaw {
    /// Kozeny-Carman: `K = constant * phi^3 / (1 - phi)^2`, constant in m^2.
    KozenyCarman { constant: f64 },
    /// Log-linear interpolation of `(porosity, permeability)` pairs, clamped at the ends;
    /// porosity increasing, permeability (m^2) positive.
    Table {
        porosity: Vec<f64>,
        permeability: Vec<f64>,
    },
}

fn check_table(name: &str, x: &[f64], y: &[f64]) -> Result<(), ModelError> {
    if x.len() != y.len() || x.len() < 2 {
        return Err(err(
            name,
            format!(
                "expected two arrays of the same length >= 2, found {} and {}",
                x.len(),
                y.len()
            ),
        ));
    }
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return Err(err(name, "expected finite values"));
    }
    if x.windows(2).any(|w| !(w[1] > w[0])) {
        return Err(err(
            name,
            format!("expected strictly increasing abscissae, found {x:?}"),
        ));
    }
    Ok(())
}

/// Piecewise-linear interpolation, clamped.
fn interp(x: &[f64], y: &[f64], v: f64) -> f64 {
    if v <= x[0] {
        return y[0];
    }
    let n = x.len();
    if v >= x[n - 1] {
        return y[n - 1];
    }
    let i = x.partition_point(|xi| *xi <= v) - 1;
    let s = (v - x[i]) / (x[i + 1] - x[i]);
    y[i] + s * (y[i + 1] - y[i])
}

impl GapPorosityLaw {
    /// Checks the law's parameters.
    pub fn validate(&self) -> Result<(), ModelError> {
        match self {
            GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0: vf,
                gap_0,
            } => {
                if !(*vf > 0.0 && *vf < 1.0) {
                    return Err(err(
                        "fibre_volume_fraction",
                        format!("expected a fraction in (0, 1), found {vf}"),
                    ));
                }
                if !(gap_0.is_finite() && *gap_0 > 0.0) {
                    return Err(err(
                        "gap_0",
                        format!("expected a positive gap in m, found {gap_0}"),
                    ));
                }
                Ok(())
            }
            GapPorosityLaw::Table { gap, porosity } => {
                check_table("porosity_law", gap, porosity)?;
                if porosity.iter().any(|p| !(*p > 0.0 && *p <= 1.0)) {
                    return Err(err(
                        "porosity_law.porosity",
                        format!("expected porosities in (0, 1], found {porosity:?}"),
                    ));
                }
                if porosity.windows(2).any(|w| w[1] < w[0]) {
                    return Err(err(
                        "porosity_law.porosity",
                        format!(
                            "expected porosity non-decreasing with the gap, found {porosity:?}"
                        ),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Porosity at gap `gap` (m). Fibre conservation is clamped to [0, 1].
    pub fn porosity(&self, gap: f64) -> f64 {
        match self {
            GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0: vf,
                gap_0,
            } => (1.0 - vf * gap_0 / gap).clamp(0.0, 1.0),
            GapPorosityLaw::Table { gap: g, porosity } => interp(g, porosity, gap),
        }
    }

    /// Gaps (m) where the law has a kink.
    fn breakpoints(&self) -> Vec<f64> {
        match self {
            GapPorosityLaw::FibreConservation { .. } => Vec::new(),
            GapPorosityLaw::Table { gap, .. } => gap.clone(),
        }
    }

    /// The gaps (m) at which the porosity takes each value of `targets` (for breakpoints of the
    /// permeability table); values outside the law's range are skipped.
    fn gaps_of_porosity(&self, targets: &[f64]) -> Vec<f64> {
        let mut out = Vec::new();
        match self {
            GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0: vf,
                gap_0,
            } => {
                for &phi in targets {
                    if phi > 0.0 && phi < 1.0 {
                        out.push(vf * gap_0 / (1.0 - phi));
                    }
                }
            }
            GapPorosityLaw::Table { gap, porosity } => {
                for &phi in targets {
                    for i in 0..gap.len() - 1 {
                        let (a, b) = (porosity[i], porosity[i + 1]);
                        if b > a && phi > a && phi < b {
                            out.push(gap[i] + (phi - a) / (b - a) * (gap[i + 1] - gap[i]));
                        }
                    }
                }
            }
        }
        out
    }
}

impl PermeabilityLaw {
    /// Checks the law's parameters.
    pub fn validate(&self) -> Result<(), ModelError> {
        match self {
            PermeabilityLaw::KozenyCarman { constant } => {
                if !(constant.is_finite() && *constant > 0.0) {
                    return Err(err(
                        "permeability_law.constant",
                        format!("expected a positive constant in m^2, found {constant}"),
                    ));
                }
                Ok(())
            }
            PermeabilityLaw::Table {
                porosity,
                permeability,
            } => {
                check_table("permeability_law", porosity, permeability)?;
                if permeability.iter().any(|k| *k <= 0.0) {
                    return Err(err(
                        "permeability_law.permeability",
                        format!("expected positive permeabilities in m^2, found {permeability:?}"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Permeability (m^2) at porosity `phi`.
    pub fn permeability(&self, phi: f64) -> f64 {
        match self {
            PermeabilityLaw::KozenyCarman { constant } => {
                let phi = phi.clamp(0.0, 1.0 - 1e-12);
                constant * phi.powi(3) / (1.0 - phi).powi(2)
            }
            PermeabilityLaw::Table {
                porosity,
                permeability,
            } => {
                let logk: Vec<f64> = permeability.iter().map(|k| k.ln()).collect();
                interp(porosity, &logk, phi).exp()
            }
        }
    }
}

/// The sandwich moulding parameters (SI units, 2D: per metre of width).
#[derive(Debug, Clone, PartialEq)]
pub struct SandwichModel {
    /// Resin viscosity mu, Pa s.
    pub viscosity: f64,
    /// Injected flow rate Q per metre of width, m^2/s.
    pub flow_rate: f64,
    /// Initial skin gap t0, m.
    pub skin_thickness: f64,
    /// Core thickness tc from the skin face to its held face, m.
    pub core_thickness: f64,
    /// Oedometric modulus E_oed of the core, Pa (`f64::INFINITY`: rigid core).
    pub core_oedometric_modulus: f64,
    /// Initial compressive stress sigma0 of the core (positive), Pa.
    pub core_initial_stress: f64,
    pub porosity_law: GapPorosityLaw,
    pub permeability_law: PermeabilityLaw,
}

/// One state of the model: given the inlet pressure, where the front is and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelState {
    /// Time since the start of the injection, s.
    pub time: f64,
    /// Inlet pressure (gauge), Pa.
    pub inlet_pressure: f64,
    /// Front position, m.
    pub front: f64,
    /// Resin volume per width in the skin, m^2.
    pub volume: f64,
    /// Skin gap at the inlet, m.
    pub inlet_gap: f64,
}

/// A point of a gap profile behind the front.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePoint {
    /// Distance from the inlet, m.
    pub x: f64,
    /// Pressure, Pa.
    pub pressure: f64,
    /// Skin gap, m.
    pub gap: f64,
    pub porosity: f64,
    /// Permeability, m^2.
    pub permeability: f64,
}

/// Oedometric (uniaxial-strain) modulus `E (1 - nu) / ((1 + nu)(1 - 2 nu))`, Pa, of a material
/// of Young's modulus `e` (Pa) and Poisson ratio `nu`.
pub fn oedometric_modulus(e: f64, nu: f64) -> f64 {
    e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
}

impl SandwichModel {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(
                    name,
                    format!("expected a positive finite value, found {v}"),
                ))
            }
        };
        positive("viscosity", self.viscosity)?;
        positive("flow_rate", self.flow_rate)?;
        positive("skin_thickness", self.skin_thickness)?;
        positive("core_thickness", self.core_thickness)?;
        if !(self.core_oedometric_modulus > 0.0) {
            return Err(err(
                "core_oedometric_modulus",
                format!(
                    "expected a positive modulus in Pa (or infinity), found {}",
                    self.core_oedometric_modulus
                ),
            ));
        }
        if !(self.core_initial_stress >= 0.0) {
            return Err(err(
                "core_initial_stress",
                format!(
                    "expected a compressive stress >= 0 in Pa, found {}",
                    self.core_initial_stress
                ),
            ));
        }
        self.porosity_law.validate()?;
        self.permeability_law.validate()?;
        let phi0 = self.porosity_law.porosity(self.skin_thickness);
        if !(phi0 > 0.0) {
            return Err(err(
                "porosity_law",
                format!(
                    "the porosity at the initial gap {} m is {phi0}: expected > 0",
                    self.skin_thickness
                ),
            ));
        }
        Ok(())
    }

    /// Winkler stiffness of the core `E_oed / tc`, Pa/m.
    pub fn foundation_stiffness(&self) -> f64 {
        self.core_oedometric_modulus / self.core_thickness
    }

    /// Skin gap (m) under the local pressure `p` (Pa): `t0 + max(0, p - sigma0) tc / E_oed`.
    pub fn gap(&self, p: f64) -> f64 {
        self.skin_thickness + (p - self.core_initial_stress).max(0.0) / self.foundation_stiffness()
    }

    /// Pressure (Pa) at which the gap reaches `gap` (m), for gaps above `t0`.
    fn pressure_of_gap(&self, gap: f64) -> f64 {
        self.core_initial_stress + (gap - self.skin_thickness) * self.foundation_stiffness()
    }

    /// Porosity and permeability (m^2) at pressure `p` (Pa).
    pub fn skin_properties(&self, p: f64) -> (f64, f64) {
        let phi = self.porosity_law.porosity(self.gap(p));
        (phi, self.permeability_law.permeability(phi))
    }

    /// Transmissivity `K t` (m^3) at pressure `p`.
    fn transmissivity(&self, p: f64) -> f64 {
        let g = self.gap(p);
        let phi = self.porosity_law.porosity(g);
        self.permeability_law.permeability(phi) * g
    }

    /// Resin volume per area `phi t` (m) at pressure `p`.
    fn content(&self, p: f64) -> f64 {
        let g = self.gap(p);
        self.porosity_law.porosity(g) * g
    }

    /// Pressures in (0, p_max) where the integrands have kinks, sorted, with 0 and p_max.
    fn segments(&self, p_max: f64) -> Vec<f64> {
        let mut cuts = vec![0.0, p_max];
        if self.core_oedometric_modulus.is_finite() {
            cuts.push(self.core_initial_stress);
            let mut gaps = self.porosity_law.breakpoints();
            if let PermeabilityLaw::Table { porosity, .. } = &self.permeability_law {
                gaps.extend(self.porosity_law.gaps_of_porosity(porosity));
            }
            for g in gaps {
                if g > self.skin_thickness {
                    cuts.push(self.pressure_of_gap(g));
                }
            }
        }
        cuts.retain(|c| c.is_finite() && *c >= 0.0 && *c <= p_max);
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|a, b| (*a - *b).abs() <= 1e-14 * p_max.max(1.0));
        cuts
    }

    /// Composite Simpson integrals over [0, p_max] of `T` and `phi t T` with `panels` (even)
    /// sub-intervals on each smooth piece: (int T dp, int phi t T dp), m^3 Pa and m^4 Pa.
    fn integrals(&self, p_max: f64, panels: usize) -> (f64, f64) {
        let n = panels.max(2).div_ceil(2) * 2;
        let cuts = self.segments(p_max);
        let (mut a_t, mut a_v) = (0.0, 0.0);
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b <= a {
                continue;
            }
            let h = (b - a) / n as f64;
            for k in 0..=n {
                let p = a + k as f64 * h;
                let weight = if k == 0 || k == n {
                    1.0
                } else if k % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                let t = self.transmissivity(p);
                a_t += weight * h / 3.0 * t;
                a_v += weight * h / 3.0 * t * self.content(p);
            }
        }
        (a_t, a_v)
    }

    /// The model's state when the inlet pressure is `inlet_pressure` (Pa), with `panels`
    /// Simpson panels per smooth piece of the integrands.
    pub fn state_at_pressure(&self, inlet_pressure: f64, panels: usize) -> ModelState {
        let p = inlet_pressure.max(0.0);
        let mq = self.viscosity * self.flow_rate;
        let (a_t, a_v) = self.integrals(p, panels);
        let volume = a_v / mq;
        ModelState {
            time: volume / self.flow_rate,
            inlet_pressure: p,
            front: a_t / mq,
            volume,
            inlet_gap: self.gap(p),
        }
    }

    /// The state at time `time` (s): the inlet pressure solving `V(p_in) = Q t` by bisection.
    pub fn state_at_time(&self, time: f64, panels: usize) -> ModelState {
        let target = self.flow_rate * time.max(0.0);
        if target <= 0.0 {
            return self.state_at_pressure(0.0, panels);
        }
        // Bracket: the rigid estimate is an upper bound (the gap only opens).
        let phi0 = self.porosity_law.porosity(self.skin_thickness);
        let k0 = self.permeability_law.permeability(phi0);
        let mut hi = self.viscosity * self.flow_rate * target
            / (phi0 * self.skin_thickness * k0 * self.skin_thickness);
        while self.state_at_pressure(hi, panels).volume < target {
            hi *= 2.0;
        }
        let mut lo = 0.0;
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.state_at_pressure(mid, panels).volume < target {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-15 * hi {
                break;
            }
        }
        let mut s = self.state_at_pressure(0.5 * (lo + hi), panels);
        s.time = time;
        s
    }

    /// The state when the front reaches `front` (m), by bisection on the inlet pressure.
    pub fn state_at_front(&self, front: f64, panels: usize) -> ModelState {
        let phi0 = self.porosity_law.porosity(self.skin_thickness);
        let k0 = self.permeability_law.permeability(phi0);
        let mut hi = self.viscosity * self.flow_rate * front / (k0 * self.skin_thickness);
        let mut lo = 0.0;
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.state_at_pressure(mid, panels).front < front {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-15 * hi.max(1e-300) {
                break;
            }
        }
        self.state_at_pressure(0.5 * (lo + hi), panels)
    }

    /// The state at which the core starts to deform (inlet pressure = sigma0).
    pub fn onset(&self, panels: usize) -> ModelState {
        self.state_at_pressure(self.core_initial_stress, panels)
    }

    /// Lift of the core face (m) under the local pressure `p` (Pa): `gap(p) - t0`.
    pub fn lift(&self, p: f64) -> f64 {
        self.gap(p) - self.skin_thickness
    }

    /// The face lift (m) that marks the start of the core's deformation in a comparison with
    /// an elastic (FE) core: the lift at the inlet once the zone where the pressure exceeds
    /// sigma0 is one core thickness wide at the rigid skin's pressure gradient
    /// `mu Q / (K0 t0)`, i.e. `mu Q tc^2 / (K0 t0 E_oed)`. A narrower loaded zone is held
    /// down by the core's shear, which the Winkler model (no shear) does not have, so the two
    /// lift at first at different rates whatever the pressures; from this lift on they can
    /// agree. Infinite for a rigid core.
    pub fn onset_lift(&self) -> f64 {
        if !self.core_oedometric_modulus.is_finite() {
            return f64::INFINITY;
        }
        let (_, k0) = self.skin_properties(0.0);
        let gradient = self.viscosity * self.flow_rate / (k0 * self.skin_thickness);
        gradient * self.core_thickness / self.foundation_stiffness()
    }

    /// `n + 1` states from the start to the front at `front_end` (m), evenly spaced in time.
    pub fn history(&self, front_end: f64, n: usize, panels: usize) -> Vec<ModelState> {
        let end = self.state_at_front(front_end, panels);
        (0..=n.max(1))
            .map(|i| self.state_at_time(end.time * i as f64 / n.max(1) as f64, panels))
            .collect()
    }

    /// Pressure, gap and properties at `n + 1` points from the inlet to the front, for the
    /// inlet pressure `inlet_pressure` (Pa): `x(p) = x_f - 1/(mu Q) int_0^p T`.
    pub fn profile(&self, inlet_pressure: f64, n: usize, panels: usize) -> Vec<ProfilePoint> {
        let front = self.state_at_pressure(inlet_pressure, panels).front;
        (0..=n.max(1))
            .map(|i| {
                let p = inlet_pressure * (1.0 - i as f64 / n.max(1) as f64);
                let x = front - self.state_at_pressure(p, panels).front;
                let (porosity, permeability) = self.skin_properties(p);
                ProfilePoint {
                    x,
                    pressure: p,
                    gap: self.gap(p),
                    porosity,
                    permeability,
                }
            })
            .collect()
    }

    /// Share of the injected flow that the quasi-steady model neglects: the rate at which the
    /// gap opens behind the front, `(dV_gap/dt) / Q` with `V_gap = int (phi t - phi0 t0) dx`,
    /// at the state of inlet pressure `inlet_pressure`, by a central difference in time.
    pub fn storage_flux_fraction(&self, inlet_pressure: f64, panels: usize) -> f64 {
        let phi0t0 = self.content(0.0);
        let opened = |p: f64| {
            let s = self.state_at_pressure(p, panels);
            (s.volume - phi0t0 * s.front, s.time)
        };
        let dp = 1e-3 * inlet_pressure.max(1e-30);
        let (v1, t1) = opened(inlet_pressure - dp);
        let (v2, t2) = opened(inlet_pressure + dp);
        if t2 <= t1 {
            return 0.0;
        }
        (v2 - v1) / (t2 - t1) / self.flow_rate
    }
}

/// Continuous two-segment (hinge) least-squares fit `p = a + b t + c max(0, t - t_b)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeFit {
    /// Time of the change of slope, s.
    pub breakpoint: f64,
    /// Slope before, Pa/s.
    pub slope_before: f64,
    /// Slope after, Pa/s.
    pub slope_after: f64,
    /// Root-mean-square residual, Pa.
    pub rms: f64,
}

fn hinge_lsq(t: &[f64], p: &[f64], tb: f64) -> Option<([f64; 3], f64)> {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (&ti, &pi) in t.iter().zip(p) {
        let row = nalgebra::Vector3::new(1.0, ti, (ti - tb).max(0.0));
        ata += row * row.transpose();
        atb += row * pi;
    }
    let x = ata.lu().solve(&atb)?;
    let ss: f64 = t
        .iter()
        .zip(p)
        .map(|(&ti, &pi)| (x[0] + x[1] * ti + x[2] * (ti - tb).max(0.0) - pi).powi(2))
        .sum();
    Some(([x[0], x[1], x[2]], ss))
}

/// The hinge fit of the series `(t, p)` whose breakpoint minimises the squared residual, with
/// the breakpoint kept between the 10th and the 90th percentile of the times. `None` for fewer
/// than 5 points.
pub fn hinge_fit(t: &[f64], p: &[f64]) -> Option<HingeFit> {
    if t.len() < 5 || t.len() != p.len() {
        return None;
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let (lo, hi) = (t0 + 0.1 * (t1 - t0), t0 + 0.9 * (t1 - t0));
    let cost = |tb: f64| hinge_lsq(t, p, tb).map_or(f64::INFINITY, |x| x.1);
    // Coarse scan, then golden-section refinement around the best sample.
    let n = 200;
    let mut best = (lo, f64::INFINITY);
    for i in 0..=n {
        let tb = lo + (hi - lo) * i as f64 / n as f64;
        let c = cost(tb);
        if c < best.1 {
            best = (tb, c);
        }
    }
    let step = (hi - lo) / n as f64;
    let (mut a, mut b) = ((best.0 - step).max(lo), (best.0 + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if cost(c) < cost(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let tb = 0.5 * (a + b);
    let (x, ss) = hinge_lsq(t, p, tb)?;
    Some(HingeFit {
        breakpoint: tb,
        slope_before: x[1],
        slope_after: x[1] + x[2],
        rms: (ss / t.len() as f64).sqrt(),
    })
}

/// A coupled run's inlet pressure against the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// End of the compared window (the run's fill time or its last time), s.
    pub fill_time: f64,
    /// Largest `|p_run - p_model| / p_model` over the second half of the fill.
    pub pressure_error_max: f64,
    /// `sqrt(sum (p_run - p_model)^2 / sum p_model^2)` over the second half of the fill.
    pub pressure_error_rms: f64,
    /// Samples in the second half.
    pub samples: usize,
    /// Change of slope of the run's `p_in(t)` (hinge fit over the fill), s.
    pub onset_run: Option<f64>,
    /// Change of slope of the model's `p_in(t)` by the same fit on the same times, s.
    pub onset_model_fit: Option<f64>,
    /// Exact onset of the model (inlet pressure = sigma0), s.
    pub onset_model: f64,
    /// Pressures at `fill_time`, Pa.
    pub final_pressure_run: f64,
    pub final_pressure_model: f64,
    /// Half-width `k` of the centred moving mean applied to both series before they are
    /// compared (`2k + 1` samples; 0: raw samples).
    pub filter_half_width: usize,
    /// Root-mean-square residuals of the two hinge fits (run, model), Pa.
    pub fit_rms_run: f64,
    pub fit_rms_model: f64,
}

impl SandwichModel {
    /// Model pressure (Pa) at time `time` (s) at distance `probe` (m) from the inlet (where a run
    /// measures its inlet pressure): the inlet pressure of the state whose front lies `probe`
    /// behind the current one.
    pub fn probe_pressure(&self, time: f64, probe: f64, panels: usize) -> f64 {
        let s = self.state_at_time(time, panels);
        if probe <= 0.0 {
            return s.inlet_pressure;
        }
        if s.front <= probe {
            return 0.0;
        }
        self.state_at_front(s.front - probe, panels).inlet_pressure
    }

    /// Compares a run's inlet pressure `(times, pressures)` (s, Pa; NaN samples skipped),
    /// measured at `probe` (m) from the inlet, with the model up to `fill_time` (s).
    pub fn compare(
        &self,
        times: &[f64],
        pressures: &[f64],
        probe: f64,
        fill_time: f64,
        panels: usize,
    ) -> Comparison {
        compare_series(
            times,
            pressures,
            fill_time,
            self.onset(panels).time,
            0,
            |t| self.probe_pressure(t, probe, panels),
        )
    }

    /// [`Self::compare`] after a centred moving mean of `2 half_width + 1` samples applied to
    /// the run's and the model's series alike (see [`moving_mean`]).
    pub fn compare_filtered(
        &self,
        times: &[f64],
        pressures: &[f64],
        probe: f64,
        fill_time: f64,
        panels: usize,
        half_width: usize,
    ) -> Comparison {
        compare_series(
            times,
            pressures,
            fill_time,
            self.onset(panels).time,
            half_width,
            |t| self.probe_pressure(t, probe, panels),
        )
    }
}

/// Time window of the comparison's filter, s: longer than the lowest acoustic period of the
/// filled skin of the sandwich deck (`4 L / c0` = 1.6 ms; the probe's interval means scatter
/// with it, the drag damps it in about 0.5 ms only).
pub const FILTER_WINDOW: f64 = 2e-3;

/// Half-width `k` (samples) of the centred moving mean ([`moving_mean`]) whose window
/// `(2k + 1) interval` is at least [`FILTER_WINDOW`], for samples `interval` (s) apart.
pub fn filter_half_width(interval: f64) -> usize {
    if !(interval > 0.0) {
        return 0;
    }
    ((FILTER_WINDOW / interval - 1.0) / 2.0).ceil().max(0.0) as usize
}

/// The first time (s) at which the series `(t, y)` reaches `level`, linear between the two
/// samples around the crossing (`t[0]` if the first sample is already at or above it; NaN
/// samples skipped); `None` if it never does.
pub fn first_crossing(t: &[f64], y: &[f64], level: f64) -> Option<f64> {
    let mut before: Option<(f64, f64)> = None;
    for (&ti, &yi) in t.iter().zip(y) {
        if !yi.is_finite() {
            continue;
        }
        if yi >= level {
            return Some(match before {
                Some((ta, ya)) if yi > ya => ta + (ti - ta) * (level - ya) / (yi - ya),
                Some(_) => ti,
                None => ti,
            });
        }
        before = Some((ti, yi));
    }
    None
}

/// Centred moving mean of `2 k + 1` samples: entry `i` of the result is the mean of
/// `v[i - k ..= i + k]` for `k <= i < len - k` (the ends, where the window does not fit, are
/// dropped: the result has `len - 2 k` entries, none if the series is shorter than a window).
/// Exact for a linear series; for a sampled sinusoid of period `T` over a window of length
/// `(2k + 1) dt` the amplitude falls by `|sin(pi W / T) / ((2k + 1) sin(pi dt / T))|`.
pub fn moving_mean(v: &[f64], k: usize) -> Vec<f64> {
    let w = 2 * k + 1;
    if v.len() < w {
        return Vec::new();
    }
    (k..v.len() - k)
        .map(|i| v[i - k..=i + k].iter().sum::<f64>() / w as f64)
        .collect()
}

/// A run's series `(times, pressures)` (s, Pa; NaN samples skipped) up to `fill_time` (s)
/// against the model pressures `model(t)` (Pa); `onset_model` (s) is the model's exact onset.
/// With `half_width > 0` both series (the run's and the model's at the same times) go through
/// [`moving_mean`] first; the compared times are then the window centres.
fn compare_series(
    times: &[f64],
    pressures: &[f64],
    fill_time: f64,
    onset_model: f64,
    half_width: usize,
    model: impl Fn(f64) -> f64,
) -> Comparison {
    let (mut t, mut pr, mut pm) = (Vec::new(), Vec::new(), Vec::new());
    for (&ti, &pi) in times.iter().zip(pressures) {
        if pi.is_finite() && ti <= fill_time * (1.0 + 1e-9) {
            t.push(ti);
            pr.push(pi);
            pm.push(model(ti));
        }
    }
    if half_width > 0 {
        t = moving_mean(&t, half_width);
        pr = moving_mean(&pr, half_width);
        pm = moving_mean(&pm, half_width);
    }
    let (mut emax, mut num, mut den, mut n) = (0.0f64, 0.0, 0.0, 0usize);
    for k in 0..t.len() {
        if t[k] >= 0.5 * fill_time && pm[k] > 0.0 {
            emax = emax.max((pr[k] - pm[k]).abs() / pm[k]);
            num += (pr[k] - pm[k]).powi(2);
            den += pm[k] * pm[k];
            n += 1;
        }
    }
    let fit_run = hinge_fit(&t, &pr);
    let fit_model = hinge_fit(&t, &pm);
    Comparison {
        fill_time,
        pressure_error_max: if n > 0 { emax } else { f64::NAN },
        pressure_error_rms: if n > 0 { (num / den).sqrt() } else { f64::NAN },
        samples: n,
        onset_run: fit_run.map(|f| f.breakpoint),
        onset_model_fit: fit_model.map(|f| f.breakpoint),
        onset_model,
        final_pressure_run: pr.last().copied().unwrap_or(f64::NAN),
        final_pressure_model: pm.last().copied().unwrap_or(f64::NAN),
        filter_half_width: half_width,
        fit_rms_run: fit_run.map_or(f64::NAN, |f| f.rms),
        fit_rms_model: fit_model.map_or(f64::NAN, |f| f.rms),
    }
}

/// One state of the transient model ([`SandwichModel::transient`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransientState {
    /// Time since the start of the injection, s.
    pub time: f64,
    /// Inlet pressure (gauge), Pa.
    pub inlet_pressure: f64,
    /// Front position, m.
    pub front: f64,
    /// Resin volume per width in the skin, m^2 (`Q t` to round-off: the scheme conserves it).
    pub volume: f64,
    /// Skin gap at the inlet, m.
    pub inlet_gap: f64,
    /// Share of `Q` that goes into opening the gap behind the front, `1 - phi0 t0 (dx_f/dt) / Q`.
    pub storage_flux_fraction: f64,
}

/// The transient 1D model solved from the start of the injection to the fill of a skin of
/// length `length` ([`SandwichModel::transient`]): every time step's state and pressure field.
#[derive(Debug, Clone, PartialEq)]
pub struct TransientSolution {
    /// Skin length, m.
    pub length: f64,
    /// Cells of the moving grid.
    pub cells: usize,
    /// Time step, s.
    pub time_step: f64,
    /// States at the step times, from the (exact, pre-onset) start state to the first step
    /// whose front is at or past `length`.
    pub states: Vec<TransientState>,
    /// Cell-centre pressures (Pa) of each state, `cells` values per state, cell `i` at
    /// `x = (i + 1/2) x_f / cells`.
    pressures: Vec<f64>,
    /// Time at which the front reaches `length` (linear between the last two steps), s.
    pub fill_time: f64,
}

impl TransientSolution {
    /// Pressure (Pa) at distance `x` (m) from the inlet at time `time` (s): linear in space
    /// between the cell centres (the inlet face value before the first centre, 0 at the front)
    /// and linear in time between the step states; 0 ahead of the front. Before the first stored
    /// state the rigid-core closed form holds (the start lies before the onset).
    pub fn pressure_at(&self, x: f64, time: f64) -> f64 {
        let s = &self.states;
        if time < s[0].time {
            return self.before_start(x, time);
        }
        let k = s
            .iter()
            .position(|st| st.time >= time)
            .unwrap_or(s.len() - 1);
        let at = |j: usize| self.field_at(j, x);
        if k == 0 {
            return at(0);
        }
        let (ta, tb) = (s[k - 1].time, s[k].time);
        let w = ((time - ta) / (tb - ta)).clamp(0.0, 1.0);
        (1.0 - w) * at(k - 1) + w * at(k)
    }

    /// Rigid-core closed form before the first state: `p = p_in(t) (1 - x / x_f)`.
    fn before_start(&self, x: f64, time: f64) -> f64 {
        let s0 = &self.states[0];
        let scale = (time / s0.time).max(0.0);
        let (front, p_in) = (s0.front * scale, s0.inlet_pressure * scale);
        if x >= front || front <= 0.0 {
            0.0
        } else {
            p_in * (1.0 - x.max(0.0) / front)
        }
    }

    fn field_at(&self, j: usize, x: f64) -> f64 {
        let st = &self.states[j];
        let n = self.cells;
        let p = &self.pressures[j * n..(j + 1) * n];
        if x >= st.front {
            return 0.0;
        }
        let s = (x.max(0.0) / st.front) * n as f64 - 0.5;
        if s < 0.0 {
            let w = s + 0.5; // 0 at the inlet face, 0.5 at the first centre
            return st.inlet_pressure + (p[0] - st.inlet_pressure) * (w / 0.5);
        }
        let i = s.floor() as usize;
        if i + 1 >= n {
            let w = (s - (n - 1) as f64) / 0.5;
            return p[n - 1] * (1.0 - w.clamp(0.0, 1.0));
        }
        let f = s - i as f64;
        p[i] * (1.0 - f) + p[i + 1] * f
    }

    /// Compares a run's pressure `(times, pressures)` (s, Pa; NaN samples skipped), measured at
    /// `probe` (m) from the inlet, with this solution up to `fill_time` (s); `onset` (s) is the
    /// time at which the inlet pressure reaches sigma0 (the model's onset, before which the
    /// solution is the rigid closed form).
    pub fn compare(
        &self,
        times: &[f64],
        pressures: &[f64],
        probe: f64,
        fill_time: f64,
        onset: f64,
    ) -> Comparison {
        compare_series(times, pressures, fill_time, onset, 0, |t| {
            self.pressure_at(probe, t)
        })
    }

    /// [`Self::compare`] after a centred moving mean of `2 half_width + 1` samples applied to
    /// the run's and the model's series alike ([`moving_mean`]).
    pub fn compare_filtered(
        &self,
        times: &[f64],
        pressures: &[f64],
        probe: f64,
        fill_time: f64,
        onset: f64,
        half_width: usize,
    ) -> Comparison {
        compare_series(times, pressures, fill_time, onset, half_width, |t| {
            self.pressure_at(probe, t)
        })
    }

    /// The state at time `time` (s), linear between the step states.
    pub fn state_at_time(&self, time: f64) -> TransientState {
        let s = &self.states;
        let k = s
            .iter()
            .position(|st| st.time >= time)
            .unwrap_or(s.len() - 1);
        if k == 0 {
            return s[0];
        }
        let (a, b) = (&s[k - 1], &s[k]);
        let w = ((time - a.time) / (b.time - a.time)).clamp(0.0, 1.0);
        let l = |x: f64, y: f64| (1.0 - w) * x + w * y;
        TransientState {
            time,
            inlet_pressure: l(a.inlet_pressure, b.inlet_pressure),
            front: l(a.front, b.front),
            volume: l(a.volume, b.volume),
            inlet_gap: l(a.inlet_gap, b.inlet_gap),
            storage_flux_fraction: l(a.storage_flux_fraction, b.storage_flux_fraction),
        }
    }
}

/// Solves the tridiagonal system `lower[i] x[i-1] + diag[i] x[i] + upper[i] x[i+1] = rhs[i]`
/// (Thomas algorithm, no pivoting: the systems here are diagonally dominant); `None` on a zero
/// pivot.
fn solve_tridiagonal(lower: &[f64], diag: &[f64], upper: &[f64], rhs: &[f64]) -> Option<Vec<f64>> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut piv = diag[0];
    if piv == 0.0 || !piv.is_finite() {
        return None;
    }
    c[0] = upper[0] / piv;
    d[0] = rhs[0] / piv;
    for i in 1..n {
        piv = diag[i] - lower[i] * c[i - 1];
        if piv == 0.0 || !piv.is_finite() {
            return None;
        }
        c[i] = if i + 1 < n { upper[i] / piv } else { 0.0 };
        d[i] = (rhs[i] - lower[i] * d[i - 1]) / piv;
    }
    for i in (0..n - 1).rev() {
        d[i] -= c[i] * d[i + 1];
    }
    Some(d)
}

/// Saved levels of the transient time integration.
struct Levels {
    /// Cell contents `c_i` times `1/N` (the cell's resin volume divided by `x_f`) would mix
    /// levels; the cell volumes `M_i = c_i x_f / N` (m^2) are kept instead.
    volume_now: Vec<f64>,
    volume_before: Vec<f64>,
    front_now: f64,
    front_before: f64,
}

impl SandwichModel {
    /// Resin flux per width `q` (m^2/s) across a face with pressures `pa` (upstream) and `pb`
    /// (Pa) a distance `dx` (m) apart: Darcy, `q = T((pa + pb)/2) (pa - pb) / (mu dx)`.
    fn face_flux(&self, pa: f64, pb: f64, dx: f64) -> f64 {
        self.transmissivity(0.5 * (pa + pb)) * (pa - pb) / (self.viscosity * dx)
    }

    /// Residuals (scaled by `1/Q`) of the transient scheme for the unknowns `p` (cells) and
    /// `front`, with the BDF coefficients `a` (`dy/dt = (a0 y + a1 y^n + a2 y^{n-1}) / dt`).
    fn transient_residual(
        &self,
        p: &[f64],
        front: f64,
        lv: &Levels,
        a: [f64; 3],
        dt: f64,
        out: &mut [f64],
    ) {
        let n = p.len();
        let h = 1.0 / n as f64;
        let q = self.flow_rate;
        let c0 = self.content(0.0);
        let front_rate = (a[0] * front + a[1] * lv.front_now + a[2] * lv.front_before) / dt;
        let content: Vec<f64> = p.iter().map(|&v| self.content(v)).collect();
        // F_{i+1/2} = q - c w: the flux through the moving face (w = xi ẋ_f)
        let mut inflow = q;
        for i in 0..n {
            let outflow = if i + 1 < n {
                let w = (i + 1) as f64 * h * front_rate;
                self.face_flux(p[i], p[i + 1], h * front) - 0.5 * (content[i] + content[i + 1]) * w
            } else {
                self.face_flux(p[i], 0.0, 0.5 * h * front) - c0 * front_rate
            };
            let m = content[i] * h * front;
            let rate = (a[0] * m + a[1] * lv.volume_now[i] + a[2] * lv.volume_before[i]) / dt;
            out[i] = (rate - (inflow - outflow)) / q;
            inflow = outflow;
        }
        // the front moves with the resin: phi0 t0 ẋ_f = q(x_f)
        out[n] = (c0 * front_rate - self.face_flux(p[n - 1], 0.0, 0.5 * h * front)) / q;
    }

    /// Inlet face pressure (Pa) that carries `Q` into the first cell of pressure `p0` (Pa) half
    /// a cell `half` (m) away: `Q = T((p_in + p0)/2) (p_in - p0) / (mu half)` by fixed point.
    fn inlet_face_pressure(&self, p0: f64, half: f64) -> f64 {
        let mq = self.viscosity * self.flow_rate * half;
        let mut p = p0 + mq / self.transmissivity(p0);
        for _ in 0..100 {
            let next = p0 + mq / self.transmissivity(0.5 * (p + p0));
            if (next - p).abs() <= 1e-15 * next.abs() {
                return next;
            }
            p = next;
        }
        p
    }

    /// The transient 1D model: Darcy flow in the skin with the gap `t(p)` of
    /// [`SandwichModel::gap`], the storage `d(phi t)/dt` of the opening gap included and the
    /// front moving with the resin (`phi0 t0 dx_f/dt = q(x_f)`), at the constant inlet flow
    /// rate `Q`, from the start of the injection until the front reaches `length` (m):
    ///
    /// `d(phi t)/dt + dq/dx = 0`,  `q = -(K t / mu) dp/dx`,  `q(0) = Q`,  `p(x_f) = 0`.
    ///
    /// Finite volumes of equal size on the moving grid `x = xi x_f(t)`, `xi in [0, 1]` (`cells`
    /// cells; fluxes through the moving faces include `-phi t w`, `w = xi dx_f/dt`), implicit
    /// BDF2 in time (backward Euler for the first step) with `steps` steps of equal length
    /// between the start and the quasi-steady model's fill time (stepping goes on until the
    /// front reaches `length`), Newton on the pressures and the front. The scheme conserves
    /// the resin volume (`Q t`) to round-off, and with a rigid core it reproduces the closed
    /// form `p_in = mu Q x_f / (K0 t0)`, `x_f = Q t / (phi0 t0)` to round-off. It starts at
    /// the rigid closed form at half the onset time (before the core yields the model is that
    /// closed form); with `sigma0 = 0` at 1e-3 of the rigid fill time (then the start is not
    /// exact).
    pub fn transient(
        &self,
        length: f64,
        cells: usize,
        steps: usize,
    ) -> Result<TransientSolution, ModelError> {
        self.validate()?;
        if !(length.is_finite() && length > 0.0) {
            return Err(err(
                "length",
                format!("expected a positive skin length in m, found {length}"),
            ));
        }
        if cells < 2 {
            return Err(err(
                "cells",
                format!("expected at least 2 cells, found {cells}"),
            ));
        }
        if steps < 2 {
            return Err(err(
                "steps",
                format!("expected at least 2 time steps, found {steps}"),
            ));
        }
        let n = cells;
        let q = self.flow_rate;
        let c0 = self.content(0.0);
        let t0_transmissivity = self.transmissivity(0.0);
        let rigid_fill = c0 * length / q;
        // rigid closed form: x_f = Q t / c0, p_in = mu Q x_f / T0
        let onset = self.core_initial_stress * t0_transmissivity * c0 / (self.viscosity * q * q);
        let start = if self.core_oedometric_modulus.is_finite() && onset > 0.0 {
            (0.5 * onset).min(0.5 * rigid_fill)
        } else if self.core_oedometric_modulus.is_finite() {
            1e-3 * rigid_fill
        } else {
            0.5 * rigid_fill
        };
        let end_guess = self.state_at_front(length, 64).time.max(rigid_fill);
        let dt = (end_guess - start) / steps as f64;
        let mut front = q * start / c0;
        let p_in = self.viscosity * q * front / t0_transmissivity;
        let h = 1.0 / n as f64;
        let mut p: Vec<f64> = (0..n)
            .map(|i| p_in * (1.0 - (i as f64 + 0.5) * h))
            .collect();
        let volumes = |p: &[f64], front: f64| -> Vec<f64> {
            p.iter().map(|&v| self.content(v) * h * front).collect()
        };
        let mut lv = Levels {
            volume_now: volumes(&p, front),
            volume_before: volumes(&p, front),
            front_now: front,
            front_before: front,
        };
        let state = |p: &[f64], front: f64, rate: f64, time: f64| -> TransientState {
            let inlet = self.inlet_face_pressure(p[0], 0.5 * h * front);
            TransientState {
                time,
                inlet_pressure: inlet,
                front,
                volume: p.iter().map(|&v| self.content(v)).sum::<f64>() * h * front,
                inlet_gap: self.gap(inlet),
                storage_flux_fraction: 1.0 - c0 * rate / q,
            }
        };
        let mut states = vec![state(&p, front, q / c0, start)];
        let mut pressures = p.clone();
        let p_scale = p_in.max(self.core_initial_stress).max(1.0);
        let mut r = vec![0.0; n + 1];
        let mut r2 = vec![0.0; n + 1];
        let max_steps = 20 * steps;
        let mut k = 0;
        while front < length {
            if k >= max_steps {
                return Err(err(
                    "steps",
                    format!("the front reached only {front} m of {length} m after {k} steps"),
                ));
            }
            let a = if k == 0 {
                [1.0, -1.0, 0.0]
            } else {
                [1.5, -2.0, 0.5]
            };
            // predictor: linear extrapolation of the front
            let mut x = if k == 0 {
                front + dt * q / c0
            } else {
                2.0 * front - lv.front_before
            };
            let mut converged = false;
            for iteration in 0..60 {
                self.transient_residual(&p, x, &lv, a, dt, &mut r);
                // Jacobian by coloured forward differences: tridiagonal in p, a dense column
                // for the front, the front row touching p_{N-1} only.
                let (mut lower, mut diag, mut upper) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                let mut last_row_p = 0.0;
                for colour in 0..3 {
                    let mut pp = p.clone();
                    let mut steps_h = vec![0.0; n];
                    for (j, step) in steps_h.iter_mut().enumerate().skip(colour).step_by(3) {
                        *step = 1e-7 * (p[j].abs() + p_scale);
                        pp[j] += *step;
                    }
                    self.transient_residual(&pp, x, &lv, a, dt, &mut r2);
                    for i in 0..n {
                        let near = steps_h
                            .iter()
                            .enumerate()
                            .take((i + 2).min(n))
                            .skip(i.saturating_sub(1));
                        for (j, &step) in near {
                            if j % 3 == colour {
                                let d = (r2[i] - r[i]) / step;
                                match j as isize - i as isize {
                                    -1 => lower[i] = d,
                                    0 => diag[i] = d,
                                    _ => upper[i] = d,
                                }
                            }
                        }
                    }
                    if (n - 1) % 3 == colour {
                        last_row_p = (r2[n] - r[n]) / steps_h[n - 1];
                    }
                }
                let hx = 1e-7 * x;
                self.transient_residual(&p, x + hx, &lv, a, dt, &mut r2);
                let column: Vec<f64> = (0..n).map(|i| (r2[i] - r[i]) / hx).collect();
                let corner = (r2[n] - r[n]) / hx;
                // bordered solve: T y = r, T z = b; dx = (r_N - c y) / (d - c z)
                let rhs: Vec<f64> = r[..n].iter().map(|v| -v).collect();
                let (Some(y), Some(z)) = (
                    solve_tridiagonal(&lower, &diag, &upper, &rhs),
                    solve_tridiagonal(&lower, &diag, &upper, &column),
                ) else {
                    return Err(err("cells", format!("singular Newton matrix at step {k}")));
                };
                let dx = (-r[n] - last_row_p * y[n - 1]) / (corner - last_row_p * z[n - 1]);
                let mut change = (dx / x).abs();
                for i in 0..n {
                    let dp = y[i] - z[i] * dx;
                    p[i] += dp;
                    change = change.max(dp.abs() / p_scale);
                }
                x += dx;
                if !(x.is_finite() && x > 0.0) {
                    return Err(err(
                        "steps",
                        format!("the Newton iteration diverged at step {k}"),
                    ));
                }
                // round-off in the difference Jacobian can keep the last digits moving
                if change < 1e-13 || (iteration >= 10 && change < 1e-10) {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(err(
                    "steps",
                    format!("the Newton iteration did not converge at step {k} (time step {dt} s)"),
                ));
            }
            let rate = (a[0] * x + a[1] * lv.front_now + a[2] * lv.front_before) / dt;
            lv.volume_before = std::mem::replace(&mut lv.volume_now, volumes(&p, x));
            lv.front_before = lv.front_now;
            lv.front_now = x;
            front = x;
            k += 1;
            states.push(state(&p, front, rate, start + k as f64 * dt));
            pressures.extend_from_slice(&p);
        }
        let (a, b) = (&states[states.len() - 2], &states[states.len() - 1]);
        let fill_time = a.time + (b.time - a.time) * (length - a.front) / (b.front - a.front);
        Ok(TransientSolution {
            length,
            cells: n,
            time_step: dt,
            states,
            pressures,
            fill_time,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> SandwichModel {
        SandwichModel {
            viscosity: 0.1,
            flow_rate: 1e-3,
            skin_thickness: 2e-3,
            core_thickness: 5e-3,
            core_oedometric_modulus: 1e6,
            core_initial_stress: 3e4,
            porosity_law: GapPorosityLaw::FibreConservation {
                fibre_volume_fraction_0: 0.5,
                gap_0: 2e-3,
            },
            permeability_law: PermeabilityLaw::KozenyCarman { constant: 2e-8 },
        }
    }

    #[test]
    fn first_crossing_interpolates_between_the_samples_around_it() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let y = [0.0, f64::NAN, 1.0, 3.0];
        // NaN skipped: between (0, 0) and (2, 1), then between (2, 1) and (3, 3)
        assert_eq!(first_crossing(&t, &y, 0.5), Some(1.0));
        assert_eq!(first_crossing(&t, &y, 2.0), Some(2.5));
        assert_eq!(first_crossing(&t, &y, -1.0), Some(0.0));
        assert_eq!(first_crossing(&t, &y, 3.5), None);
    }

    #[test]
    fn onset_lift_is_the_lift_of_a_loaded_zone_one_core_thickness_wide() {
        let m = model();
        let (_, k0) = m.skin_properties(0.0);
        let gradient = m.viscosity * m.flow_rate / (k0 * m.skin_thickness);
        // the lift under sigma0 + gradient tc: the loaded zone's width at the rigid gradient
        let p = m.core_initial_stress + gradient * m.core_thickness;
        assert!((m.onset_lift() - m.lift(p)).abs() <= 1e-15 * m.lift(p));
        assert_eq!(m.lift(0.5 * m.core_initial_stress), 0.0);
        let rigid = SandwichModel {
            core_oedometric_modulus: f64::INFINITY,
            ..model()
        };
        assert_eq!(rigid.onset_lift(), f64::INFINITY);
    }

    #[test]
    fn rigid_core_is_the_closed_form() {
        for m in [
            SandwichModel {
                core_oedometric_modulus: f64::INFINITY,
                ..model()
            },
            SandwichModel {
                core_initial_stress: 1e12,
                ..model()
            },
        ] {
            m.validate().unwrap();
            let (phi0, k0) = m.skin_properties(0.0);
            for t in [0.01, 0.1, 1.0] {
                let s = m.state_at_time(t, 2);
                let xf = m.flow_rate * t / (phi0 * m.skin_thickness);
                let p = m.viscosity * m.flow_rate * xf / (k0 * m.skin_thickness);
                assert!((s.front - xf).abs() <= 1e-12 * xf, "{s:?} {xf}");
                assert!((s.inlet_pressure - p).abs() <= 1e-12 * p, "{s:?} {p}");
            }
        }
    }

    #[test]
    fn simpson_converges_at_fourth_order() {
        let m = model();
        let p = 8e4;
        let exact = m.state_at_pressure(p, 4096);
        let e: Vec<f64> = [4, 8, 16]
            .iter()
            .map(|&n| (m.state_at_pressure(p, n).time - exact.time).abs() / exact.time)
            .collect();
        let order = (e[1] / e[2]).log2();
        assert!(order > 3.5, "errors {e:?}, order {order}");
    }

    #[test]
    fn deforming_core_lowers_the_pressure_after_the_onset() {
        let m = model();
        let onset = m.onset(64);
        let rigid = SandwichModel {
            core_oedometric_modulus: f64::INFINITY,
            ..model()
        };
        let t = 3.0 * onset.time;
        let a = m.state_at_time(t, 64);
        let b = rigid.state_at_time(t, 64);
        assert!(a.inlet_pressure < b.inlet_pressure && a.inlet_gap > m.skin_thickness);
        // Volume balance: the profile integrates to the stored volume.
        let prof = m.profile(a.inlet_pressure, 2000, 64);
        let v: f64 = prof
            .windows(2)
            .map(|w| {
                0.5 * (w[0].porosity * w[0].gap + w[1].porosity * w[1].gap) * (w[1].x - w[0].x)
            })
            .sum();
        assert!((v - a.volume).abs() < 1e-4 * a.volume, "{v} {}", a.volume);
    }

    #[test]
    fn transient_rigid_core_is_the_closed_form() {
        for m in [
            SandwichModel {
                core_oedometric_modulus: f64::INFINITY,
                ..model()
            },
            SandwichModel {
                core_initial_stress: 1e12,
                ..model()
            },
        ] {
            let (phi0, k0) = m.skin_properties(0.0);
            let s = m.transient(0.05, 20, 20).unwrap();
            for st in &s.states {
                let xf = m.flow_rate * st.time / (phi0 * m.skin_thickness);
                let p = m.viscosity * m.flow_rate * xf / (k0 * m.skin_thickness);
                assert!((st.front - xf).abs() <= 1e-10 * xf, "{st:?} {xf}");
                assert!((st.inlet_pressure - p).abs() <= 1e-10 * p, "{st:?} {p}");
            }
            let fill = phi0 * m.skin_thickness * 0.05 / m.flow_rate;
            assert!((s.fill_time - fill).abs() <= 1e-10 * fill);
        }
    }

    #[test]
    fn transient_conserves_volume_and_converges() {
        let m = model();
        let reference = m.transient(0.05, 640, 3200).unwrap();
        let onset = m.onset(64).time;
        let times: Vec<f64> = (0..=40)
            .map(|i| onset + (reference.fill_time - onset) * i as f64 / 40.0)
            .collect();
        let mut errors = Vec::new();
        for (n, k) in [(20, 100), (40, 200), (80, 400)] {
            let s = m.transient(0.05, n, k).unwrap();
            for st in &s.states {
                let v = m.flow_rate * st.time;
                assert!((st.volume - v).abs() <= 1e-9 * v, "{st:?}");
            }
            let (mut num, mut den) = (0.0, 0.0);
            for &t in &times {
                let a = s.state_at_time(t).inlet_pressure;
                let b = reference.state_at_time(t).inlet_pressure;
                num += (a - b).powi(2);
                den += b * b;
            }
            errors.push((num / den).sqrt());
        }
        let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("errors {errors:?} orders {orders:?}");
        assert!(
            orders.iter().all(|&o| o > 1.5),
            "errors {errors:?}, orders {orders:?}"
        );
    }

    #[test]
    fn transient_solves_the_deck_parameters_finely() {
        // cases/paper_5_3_sandwich.toml: sigma0 = 40 kPa, K = 5e-8 phi^3 / (1 - phi)^2
        let m = SandwichModel {
            core_initial_stress: 4e4,
            core_oedometric_modulus: oedometric_modulus(1e6, 0.05),
            permeability_law: PermeabilityLaw::KozenyCarman { constant: 5e-8 },
            ..model()
        };
        let s = m.transient(0.05, 640, 3200).unwrap();
        let last = s.states.last().unwrap();
        eprintln!(
            "deck: transient fill {:.5} s, p_in {:.4e} Pa, inlet gap {:.4e} m, storage share {:.3}; quasi-steady fill {:.5} s",
            s.fill_time,
            last.inlet_pressure,
            last.inlet_gap,
            last.storage_flux_fraction,
            m.state_at_front(0.05, 64).time
        );
        assert!(s.fill_time > 0.05 && s.fill_time < m.state_at_front(0.05, 64).time);
    }

    #[test]
    fn transient_tends_to_the_quasi_steady_fill_time_for_a_stiff_core() {
        // fill times of the two models differ at second order in the gap opening
        let mut ratios = Vec::new();
        for scale in [1.0, 4.0, 16.0] {
            let m = SandwichModel {
                core_oedometric_modulus: model().core_oedometric_modulus * scale,
                ..model()
            };
            let rigid = m.content(0.0) * 0.05 / m.flow_rate;
            let qs = m.state_at_front(0.05, 64).time;
            let tr = m.transient(0.05, 160, 800).unwrap().fill_time;
            ratios.push((tr - qs) / (qs - rigid));
            eprintln!("E x {scale}: rigid {rigid} qs {qs} transient {tr}");
        }
        eprintln!("ratios {ratios:?}");
        assert!(ratios[2].abs() < 0.3 * ratios[0].abs(), "{ratios:?}");
    }

    #[test]
    fn moving_mean_is_exact_on_a_line_and_damps_a_sinusoid() {
        let v: Vec<f64> = (0..20).map(|i| 3.0 + 0.5 * i as f64).collect();
        let m = moving_mean(&v, 2);
        assert_eq!(m.len(), 16);
        for (i, x) in m.iter().enumerate() {
            assert!((x - v[i + 2]).abs() < 1e-12);
        }
        // period 5 samples, window 5: the mean of a full period vanishes
        let s: Vec<f64> = (0..40)
            .map(|i| (2.0 * std::f64::consts::PI * i as f64 / 5.0).sin())
            .collect();
        assert!(moving_mean(&s, 2).iter().all(|x| x.abs() < 1e-12));
        assert!(moving_mean(&v[..4], 2).is_empty());
    }

    #[test]
    fn hinge_fit_finds_a_kink() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.01).collect();
        let p: Vec<f64> = t
            .iter()
            .map(|&x| 2.0 * x - 1.5 * (x - 0.37).max(0.0))
            .collect();
        let f = hinge_fit(&t, &p).unwrap();
        assert!((f.breakpoint - 0.37).abs() < 1e-6, "{f:?}");
        assert!((f.slope_after - 0.5).abs() < 1e-6);
    }

    #[test]
    fn bad_laws_are_errors() {
        let mut m = model();
        m.porosity_law = GapPorosityLaw::Table {
            gap: vec![1e-3, 2e-3],
            porosity: vec![0.5, 1.2],
        };
        assert!(m.validate().is_err());
        m.porosity_law = GapPorosityLaw::Table {
            gap: vec![2e-3, 1e-3],
            porosity: vec![0.5, 0.6],
        };
        assert!(m.validate().is_err());
        let mut m = model();
        m.permeability_law = PermeabilityLaw::Table {
            porosity: vec![0.4, 0.6],
            permeability: vec![1e-9, -1.0],
        };
        assert!(m.validate().unwrap_err().to_string().contains("positive"));
    }
}
