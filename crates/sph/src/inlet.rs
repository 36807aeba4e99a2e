//! Inflow regions and vents (paper section 4.3, "non-interacting regions").
//!
//! An [`Inlet`] is a region filled with [`crate::ParticleKind::Inflow`] particles on a lattice
//! of spacing `spacing`. While the inlet is open they move with the prescribed inflow velocity
//! and feel no force; the fluid sees them as wall particles (Adami-extrapolated pressure and
//! density, prescribed velocity): a moving piston. A new layer is generated at the back of the
//! region every time the last layer has moved one spacing, and a particle that crosses the exit
//! face becomes a fluid particle (velocity: the inflow velocity; apparent density: its
//! extrapolated value). A closed inlet's particles stand still: the inlet is a wall.
//!
//! New inflow particles get the mass `rho0 phi spacing^D` and apparent density `rho0 phi`, phi
//! the porosity of the medium at their position (1 without a medium). The inflow particles'
//! apparent density is the wall-extrapolated `rho phi` at their position, so a region whose
//! medium differs from the one at its exit hands the fluid particles an apparent density that
//! does not match their mass per lattice volume: give the region the medium of its exit (the
//! filling decks do, `case::sph_filling`). Resin that leaves compressed (`rho_e > rho0`, the
//! pressure at the gate) leaves at `v rho0 / rho_e` on layers `spacing rho0 / rho_e` apart
//! ([`Inlet::compressed_speed`], [`Inlet::layer_spacing`]): the layer rate and the mass rate
//! `rho0 Q` are those of the prescribed rate, and each entering particle's lattice volume is
//! its `m / eta`.
//!
//! A [`Vent`] is a box; fluid particles entering it are removed (counted with their mass in
//! `Simulation::diagnostics`).

use crate::SphError;
use nalgebra::SVector;

/// What an inlet prescribes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InflowRate {
    /// Speed of the inflow particles (m/s) along the inflow direction.
    Velocity(f64),
    /// Volume flow rate of resin Q (m^3/s; 2D: m^2/s per unit depth): the particles move at
    /// `Q / (phi A)`, `A` the exit area (2D: length; radial: `2 pi r0`, 3D `4 pi r0^2`) and phi
    /// the porosity of the medium at the exit (1 without a medium), so that the resin volume
    /// `phi A v` entering per second is Q.
    FlowRate(f64),
}

/// Range of the compression `rho_e / rho0` an inlet follows ([`Inlet::compressed_speed`],
/// [`Inlet::layer_spacing`]); beyond it the run is far from weakly compressible anyway.
pub const COMPRESSION_RANGE: (f64, f64) = (0.5, 2.0);

fn clamp_compression(c: f64) -> f64 {
    if c.is_finite() {
        c.clamp(COMPRESSION_RANGE.0, COMPRESSION_RANGE.1)
    } else {
        1.0
    }
}

/// Shape of an inflow region.
#[derive(Debug, Clone, PartialEq)]
pub enum InletGeometry<const D: usize> {
    /// A box behind a gate: the exit face is centred at `exit_centre`, spanned by the `D - 1`
    /// half-axes `face_half_axes` (m; 2D: one vector, half the gate segment; 3D: two orthogonal
    /// vectors) and orthogonal to the unit inflow `direction` (pointing into the mould); the
    /// box extends `depth` (m, at least the kernel support 2h) behind the face.
    Gate {
        exit_centre: SVector<f64, D>,
        direction: SVector<f64, D>,
        face_half_axes: Vec<SVector<f64, D>>,
        depth: f64,
    },
    /// Central injection: a circle (2D) / sphere (3D) of radius `radius` (m) around `centre`;
    /// inflow particles fill the shell `radius - depth .. radius` (depth at least 2h and less
    /// than `radius`) on rings (2D) / shells (3D) of `round(2 pi r0 / dp)` (3D
    /// `round(4 pi r0^2 / dp^2)`, Fibonacci points) particles, spaced `dp` radially, and move
    /// radially outward at the inlet speed; a shell particle at radius r has the volume
    /// `(r / r0)^(D-1) dp^D` (mass `rho0 phi` times it, updated as it moves), so the shells
    /// tile the annulus and every particle leaves r0 with volume dp^D; particles crossing
    /// `radius` become fluid.
    Radial {
        centre: SVector<f64, D>,
        radius: f64,
        depth: f64,
    },
}

/// An inflow region (paper 4.3).
#[derive(Debug, Clone, PartialEq)]
pub struct Inlet<const D: usize> {
    pub geometry: InletGeometry<D>,
    pub rate: InflowRate,
    /// Time the inlet opens (s).
    pub open_time: f64,
    /// Time the inlet closes (s; `f64::INFINITY`: never).
    pub close_time: f64,
    /// Lattice spacing dp of the inflow particles (m).
    pub spacing: f64,
    /// Smoothing length of the inflow particles (m).
    pub smoothing_length: f64,
}

impl<const D: usize> Inlet<D> {
    /// True when the inlet is open at time `t` (s).
    pub fn is_open(&self, t: f64) -> bool {
        t >= self.open_time && t < self.close_time
    }

    /// Exit area A (m^D-1; 2D: m).
    pub fn exit_area(&self) -> f64 {
        match &self.geometry {
            InletGeometry::Gate { face_half_axes, .. } => face_half_axes
                .iter()
                .map(|a| 2.0 * a.norm())
                .product::<f64>(),
            InletGeometry::Radial { radius, .. } => {
                if D == 2 {
                    2.0 * std::f64::consts::PI * radius
                } else {
                    4.0 * std::f64::consts::PI * radius * radius
                }
            }
        }
    }

    /// Inflow particle speed (m/s) for the porosity `phi` at the exit.
    pub fn speed(&self, phi: f64) -> f64 {
        match self.rate {
            InflowRate::Velocity(v) => v,
            InflowRate::FlowRate(q) => q / (phi * self.exit_area()),
        }
    }

    /// Inflow speed (m/s) of resin leaving the exit compressed to `compression = rho_e / rho0`
    /// (`rho_e = eta / phi` of the resin at the exit, kg/m^3): `speed(phi) / compression`. The
    /// layers then enter at the fixed rate `speed(phi) / spacing` (see
    /// [`Inlet::layer_spacing`]), so the resin mass rate stays `rho0 phi A speed(phi)` (2D: per
    /// unit depth), the prescribed volume rate at the reference density, whatever the
    /// pressure at the gate: compressed resin leaves more slowly, as mass conservation (eq 1)
    /// requires. `compression` is clamped to [`COMPRESSION_RANGE`].
    pub fn compressed_speed(&self, phi: f64, compression: f64) -> f64 {
        self.speed(phi) / clamp_compression(compression)
    }

    /// Distance (m) between successive inflow layers along the inflow direction for resin at
    /// `compression = rho_e / rho0`: `spacing / compression`. A particle of mass
    /// `rho0 phi spacing^D` then occupies the lattice volume `spacing^D / compression`, which is
    /// its volume `m / eta` at the apparent density `eta = rho_e phi` it carries into the mould
    /// (the wall-extrapolated density of paper 4.3's inflow particles): the apparent density of
    /// the resin that enters matches the particles' spacing, so the kernel sums of eq 13-14
    /// stay normalised (`sum_b m_b / eta_b W_ab = 1`). Uncompressed spacing would leave every
    /// entering particle `compression - 1` short of its volume: at the 6 % of paper 5.1's gate
    /// pressure the pressure gradient of eq 14 read about 6 % low and the zeroth-order term
    /// `2 p_a sum_b (m_b / eta_b) grad W_ab` another few percent, so the inlet pressure rose
    /// above Darcy's in proportion to the compression (README, "Paper case 5.1 with SPH").
    ///
    /// A gate whose face is not a whole number of spacings wide carries its `n = round(w /
    /// spacing)` rows (per face axis) at `w / n` ([`Inlet::layer`]): the layers are then closer
    /// (farther) by `spacing^(D-1) / prod(w / n)` ([`Inlet::row_area_ratio`]), so that the
    /// lattice volume of a particle stays `spacing^D / compression` and the rate stays Q.
    pub fn layer_spacing(&self, compression: f64) -> f64 {
        self.spacing / clamp_compression(compression) / self.row_area_ratio()
    }

    /// Lattice area of a gate layer's particle over `spacing^(D-1)`: `prod(w / n) /
    /// spacing^(D-1)`, `w` a face width (`2 |half-axis|`) and `n = max(1, round(w / spacing))`
    /// its rows (1 for radial sources, and where it is within 1e-9 of 1, so that a gate of a
    /// whole number of spacings keeps exactly the spacing). A face that follows a moving
    /// boundary (the coupled driver's gate on a lifting core face) changes it.
    pub fn row_area_ratio(&self) -> f64 {
        match &self.geometry {
            InletGeometry::Gate { face_half_axes, .. } => {
                let r: f64 = face_half_axes
                    .iter()
                    .map(|a| {
                        let w = 2.0 * a.norm();
                        let n = (w / self.spacing).round().max(1.0);
                        w / (n * self.spacing)
                    })
                    .product();
                if (r - 1.0).abs() <= 1e-9 || !r.is_finite() || r <= 0.0 {
                    1.0
                } else {
                    r
                }
            }
            InletGeometry::Radial { .. } => 1.0,
        }
    }

    /// A reference point at the exit (the exit centre, or a point on the radial circle).
    pub(crate) fn exit_point(&self) -> SVector<f64, D> {
        match &self.geometry {
            InletGeometry::Gate { exit_centre, .. } => *exit_centre,
            InletGeometry::Radial { centre, radius, .. } => {
                let mut x = *centre;
                x[0] += radius;
                x
            }
        }
    }

    /// Signed distance of `x` past the exit (m; < 0 inside the region) and whether `x` lies
    /// laterally within the inlet (gate: within the face; radial: always).
    pub(crate) fn exit_coordinate(&self, x: &SVector<f64, D>) -> (f64, bool) {
        match &self.geometry {
            InletGeometry::Gate {
                exit_centre,
                direction,
                face_half_axes,
                ..
            } => {
                let r = x - exit_centre;
                let lateral = face_half_axes
                    .iter()
                    .all(|a| r.dot(a).abs() <= a.norm_squared() * (1.0 + 1e-9));
                (r.dot(direction), lateral)
            }
            InletGeometry::Radial { centre, radius, .. } => ((x - centre).norm() - radius, true),
        }
    }

    /// Region depth (m).
    pub(crate) fn depth(&self) -> f64 {
        match &self.geometry {
            InletGeometry::Gate { depth, .. } | InletGeometry::Radial { depth, .. } => *depth,
        }
    }

    /// Inflow direction at `x` (unit).
    pub(crate) fn direction_at(&self, x: &SVector<f64, D>) -> SVector<f64, D> {
        match &self.geometry {
            InletGeometry::Gate { direction, .. } => *direction,
            InletGeometry::Radial { centre, .. } => {
                let r = x - centre;
                let n = r.norm();
                if n > 0.0 {
                    r / n
                } else {
                    let mut e = SVector::zeros();
                    e[0] = 1.0;
                    e
                }
            }
        }
    }

    /// Positions of one layer of inflow particles at signed exit distance `s` (m, < 0),
    /// `layer` the layer counter (alternate layers are staggered by half a spacing).
    pub fn layer(&self, s: f64, layer: u64) -> Vec<SVector<f64, D>> {
        let dp = self.spacing;
        let mut out = Vec::new();
        match &self.geometry {
            InletGeometry::Gate {
                exit_centre,
                direction,
                face_half_axes,
                ..
            } => {
                let base = exit_centre + direction * s;
                let counts: Vec<usize> = face_half_axes
                    .iter()
                    .map(|a| ((2.0 * a.norm() / dp).round() as usize).max(1))
                    .collect();
                let total: usize = counts.iter().product();
                for c in 0..total {
                    let mut x = base;
                    let mut r = c;
                    for (a, &n) in face_half_axes.iter().zip(&counts) {
                        let i = r % n;
                        r /= n;
                        // nodes at (i + 1/2) / n of the face: -1 + (2i + 1)/n in units of a
                        let f = -1.0 + (2.0 * i as f64 + 1.0) / n as f64;
                        x += a * f;
                    }
                    out.push(x);
                }
            }
            InletGeometry::Radial { centre, radius, .. } => {
                let r = radius + s;
                if r <= 0.0 {
                    return out;
                }
                let pi = std::f64::consts::PI;
                if D == 2 {
                    let n = ((2.0 * pi * radius / dp).round() as usize).max(3);
                    let shift = if layer.is_multiple_of(2) { 0.0 } else { 0.5 };
                    for i in 0..n {
                        let a = 2.0 * pi * (i as f64 + shift) / n as f64;
                        let mut x = *centre;
                        x[0] += r * a.cos();
                        x[1] += r * a.sin();
                        out.push(x);
                    }
                } else if D == 3 {
                    let n = ((4.0 * pi * radius * radius / (dp * dp)).round() as usize).max(4);
                    let golden = pi * (3.0 - 5f64.sqrt());
                    let turn = layer as f64 * 0.5 * golden;
                    for i in 0..n {
                        let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
                        let rho = (1.0 - z * z).max(0.0).sqrt();
                        let a = golden * i as f64 + turn;
                        let mut x = *centre;
                        x[0] += r * rho * a.cos();
                        x[1] += r * rho * a.sin();
                        x[2] += r * z;
                        out.push(x);
                    }
                }
            }
        }
        out
    }

    /// Checks the geometry and the numbers.
    pub fn validate(&self) -> Result<(), SphError> {
        let bad = |m: String| Err(SphError::InvalidConfig(m));
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return bad(format!(
                "inlet spacing must be positive, found {} m",
                self.spacing
            ));
        }
        if !(self.smoothing_length.is_finite() && self.smoothing_length > 0.0) {
            return bad(format!(
                "inlet smoothing length must be positive, found {} m",
                self.smoothing_length
            ));
        }
        match self.rate {
            InflowRate::Velocity(v) | InflowRate::FlowRate(v) if v.is_finite() && v >= 0.0 => {}
            r => return bad(format!("inflow rate must be finite and >= 0, found {r:?}")),
        }
        if self.open_time.is_nan() || self.close_time.is_nan() || self.close_time < self.open_time {
            return bad(format!(
                "inlet needs open_time <= close_time, found {} s and {} s",
                self.open_time, self.close_time
            ));
        }
        let depth = self.depth();
        if !(depth.is_finite() && depth >= self.spacing) {
            return bad(format!(
                "inlet depth must be at least one spacing ({} m), found {depth} m",
                self.spacing
            ));
        }
        match &self.geometry {
            InletGeometry::Gate {
                exit_centre,
                direction,
                face_half_axes,
                ..
            } => {
                if exit_centre.iter().any(|x| !x.is_finite()) {
                    return bad("gate exit centre must be finite".into());
                }
                if ((direction.norm() - 1.0).abs()) > 1e-9 {
                    return bad(format!(
                        "gate direction must be a unit vector, found length {}",
                        direction.norm()
                    ));
                }
                if face_half_axes.len() + 1 != D {
                    return bad(format!(
                        "a {D}D gate needs {} face half-axes, found {}",
                        D - 1,
                        face_half_axes.len()
                    ));
                }
                for (i, a) in face_half_axes.iter().enumerate() {
                    let n = a.norm();
                    if !(n.is_finite() && n > 0.0) || a.dot(direction).abs() > 1e-9 * n {
                        return bad(format!(
                            "gate face half-axis {i} must be non-zero and orthogonal to the direction, found {:?}",
                            a.as_slice()
                        ));
                    }
                    for b in &face_half_axes[..i] {
                        if a.dot(b).abs() > 1e-9 * n * b.norm() {
                            return bad("gate face half-axes must be orthogonal".into());
                        }
                    }
                }
            }
            InletGeometry::Radial { centre, radius, .. } => {
                if centre.iter().any(|x| !x.is_finite()) || !(radius.is_finite() && *radius > 0.0) {
                    return bad(format!(
                        "radial inlet needs a finite centre and a positive radius, found {radius} m"
                    ));
                }
                if depth >= *radius {
                    return bad(format!(
                        "radial inlet depth ({depth} m) must be less than its radius ({radius} m)"
                    ));
                }
                if D != 2 && D != 3 {
                    return bad(format!("radial inlets need 2D or 3D, found {D}D"));
                }
            }
        }
        Ok(())
    }
}

/// A vent (outlet): fluid particles inside the box `[min, max]` (m) are removed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vent<const D: usize> {
    pub min: SVector<f64, D>,
    pub max: SVector<f64, D>,
}

impl<const D: usize> Vent<D> {
    /// True when `x` lies in the box.
    pub fn contains(&self, x: &SVector<f64, D>) -> bool {
        (0..D).all(|k| x[k] >= self.min[k] && x[k] <= self.max[k])
    }

    pub(crate) fn validate(&self) -> Result<(), SphError> {
        if (0..D).all(|k| {
            self.min[k].is_finite() && self.max[k].is_finite() && self.min[k] < self.max[k]
        }) {
            Ok(())
        } else {
            Err(SphError::InvalidConfig(format!(
                "vent box needs finite min < max, found {:?} and {:?}",
                self.min.as_slice(),
                self.max.as_slice()
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn gate() -> Inlet<2> {
        Inlet {
            geometry: InletGeometry::Gate {
                exit_centre: Vector2::new(0.0, 0.015),
                direction: Vector2::new(1.0, 0.0),
                face_half_axes: vec![Vector2::new(0.0, 0.015)],
                depth: 0.015,
            },
            rate: InflowRate::Velocity(0.1),
            open_time: 0.0,
            close_time: f64::INFINITY,
            spacing: 0.005,
            smoothing_length: 0.0065,
        }
    }

    /// Compressed resin leaves slower on closer layers: the layer rate, hence the mass rate
    /// `rho0 phi A v`, does not change, and each particle's lattice volume is its `m / eta`.
    #[test]
    fn compressed_layers_keep_the_mass_rate_and_fill_their_volume() {
        let g = gate();
        let (rho0, phi, dp) = (1000.0, 0.5, 0.005);
        for c in [1.0, 1.02, 1.06, 1.3] {
            let v = g.compressed_speed(phi, c);
            let s = g.layer_spacing(c);
            assert!(
                (v / s - 0.1 / dp).abs() < 1e-9 * 0.1 / dp,
                "layer rate at {c}"
            );
            let volume = s * dp;
            let m_over_eta = rho0 * phi * dp * dp / (c * rho0 * phi);
            assert!(
                (volume - m_over_eta).abs() < 1e-12 * volume,
                "volume at {c}"
            );
        }
        // out of range or not finite: clamped / ignored
        assert_eq!(g.layer_spacing(10.0), dp / COMPRESSION_RANGE.1);
        assert_eq!(g.compressed_speed(phi, f64::NAN), 0.1);
    }

    /// A gate 7.5 % wider than its whole rows (the sandwich gate of 4 spacings on a core face
    /// lifted by 0.15 mm at dp = 0.5 mm) spreads its 4 rows over the width and closes its
    /// layers by the same factor: each particle's lattice volume stays `dp^2 / compression`
    /// and the mass rate `rho0 Q`. A whole-spacing gate keeps the spacing exactly.
    #[test]
    fn a_gate_wider_than_its_rows_closes_its_layers_and_keeps_the_rate() {
        let (rho0, phi, dp, q) = (1000.0, 0.5, 5e-4, 1e-3);
        let mut g = Inlet {
            geometry: InletGeometry::Gate {
                exit_centre: Vector2::new(0.0, 1.075e-3),
                direction: Vector2::new(1.0, 0.0),
                face_half_axes: vec![Vector2::new(0.0, 1.075e-3)],
                depth: 1.5e-3,
            },
            rate: InflowRate::FlowRate(q),
            open_time: 0.0,
            close_time: f64::INFINITY,
            spacing: dp,
            smoothing_length: 1.3 * dp,
        };
        let rows = g.layer(-0.5 * dp, 0);
        assert_eq!(rows.len(), 4);
        let row = rows[1][1] - rows[0][1];
        assert!((row - 2.15e-3 / 4.0).abs() < 1e-15, "row spacing {row}");
        for c in [1.0, 1.003, 1.05] {
            let s = g.layer_spacing(c);
            // lattice volume of a particle = its m / eta
            let volume = s * row;
            assert!(
                (volume / (dp * dp / c) - 1.0).abs() < 1e-12,
                "volume at {c}"
            );
            // mass rate: rows x layers per second x mass
            let rate = 4.0 * g.compressed_speed(phi, c) / s * rho0 * phi * dp * dp;
            assert!(
                (rate / (rho0 * q) - 1.0).abs() < 1e-12,
                "mass rate at {c}: {rate}"
            );
        }
        if let InletGeometry::Gate { face_half_axes, .. } = &mut g.geometry {
            face_half_axes[0] = Vector2::new(0.0, 1e-3);
        }
        assert_eq!(g.row_area_ratio(), 1.0);
        assert_eq!(g.layer_spacing(1.0), dp);
    }
}
