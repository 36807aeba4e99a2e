//! Deck -> validated scene: particles on a lattice, solver configuration, output settings.

use crate::deck::{
    DeckError, KernelName, LoadedDeck, MaxVelocity, RegionKind, RegionSection, Side,
};
use nalgebra::SVector;
use sph::{KernelKind, Murnaghan, ParticleKind, Particles, SphConfig};

/// Largest lattice a deck may ask for before any memory check (points).
pub const MAX_LATTICE_POINTS: f64 = 5.0e8;

/// What the output writers need to know.
#[derive(Debug, Clone)]
pub struct OutputSettings {
    pub dir: std::path::PathBuf,
    /// s
    pub frame_interval: f64,
    /// s
    pub history_interval: f64,
}

/// Particle counts of one region.
#[derive(Debug, Clone)]
pub struct RegionCount {
    pub name: String,
    pub kind: RegionKind,
    pub particles: usize,
}

/// A ready-to-run particle scene in `D` dimensions.
pub struct SphScene<const D: usize> {
    pub name: String,
    pub particles: Particles<D>,
    pub config: SphConfig<D>,
    /// s
    pub end_time: f64,
    pub output: OutputSettings,
    pub regions: Vec<RegionCount>,
    /// Initial particle spacing, m.
    pub dp: f64,
}

/// A scene of either dimension.
pub enum Scene {
    Sph2(SphScene<2>),
    Sph3(SphScene<3>),
}

impl Scene {
    pub fn name(&self) -> &str {
        match self {
            Scene::Sph2(s) => &s.name,
            Scene::Sph3(s) => &s.name,
        }
    }
}

fn positive(d: &LoadedDeck, key: &str, v: f64, unit: &str) -> Result<(), DeckError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(d.invalid(key, format!("expected a positive value in {unit}, found {v}")))
    }
}

fn non_negative(d: &LoadedDeck, key: &str, v: f64, unit: &str) -> Result<(), DeckError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(d.invalid(key, format!("expected a value >= 0 in {unit}, found {v}")))
    }
}

fn vector<const D: usize>(
    d: &LoadedDeck,
    key: &str,
    v: &[f64],
) -> Result<SVector<f64, D>, DeckError> {
    if v.len() != D {
        return Err(d.invalid(key, format!("expected {D} components, found {}", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(d.invalid(key, format!("expected finite values, found {v:?}")));
    }
    Ok(SVector::<f64, D>::from_iterator(v.iter().copied()))
}

/// Validates the deck and builds its scene.
pub fn build(d: &LoadedDeck) -> Result<Scene, DeckError> {
    match d.deck.case.dimension {
        2 => Ok(Scene::Sph2(build_sph::<2>(d)?)),
        3 => Ok(Scene::Sph3(build_sph::<3>(d)?)),
        n => Err(d.invalid("case.dimension", format!("expected 2 or 3, found {n}"))),
    }
}

/// Number of lattice points a deck would generate, without generating them.
pub fn lattice_point_estimate(d: &LoadedDeck) -> f64 {
    let dim = d.deck.case.dimension;
    let (lo, hi) = regions_bounding_box(&d.deck.region, dim);
    (0..dim)
        .map(|i| ((hi[i] - lo[i]) / d.deck.solver.dp).max(0.0) + 1.0)
        .product()
}

fn regions_bounding_box(regions: &[RegionSection], dim: usize) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for r in regions {
        let (a, b) = r.shape.bounding_box(dim);
        for i in 0..dim {
            lo[i] = lo[i].min(a[i]);
            hi[i] = hi[i].max(b[i]);
        }
    }
    (lo, hi)
}

fn build_sph<const D: usize>(d: &LoadedDeck) -> Result<SphScene<D>, DeckError> {
    let deck = &d.deck;
    let s = &deck.solver;
    positive(d, "case.end_time", deck.case.end_time, "s")?;
    if deck.case.name.trim().is_empty() {
        return Err(d.invalid("case.name", "expected a non-empty name"));
    }
    positive(d, "solver.dp", s.dp, "m")?;
    positive(d, "solver.h_factor", s.h_factor, "(dimensionless)")?;
    positive(d, "solver.cfl", s.cfl, "(dimensionless)")?;
    if s.cfl > 1.0 {
        return Err(d.invalid("solver.cfl", format!("expected a Courant factor <= 1, found {}", s.cfl)));
    }
    positive(d, "solver.viscous_factor", s.viscous_factor, "(dimensionless)")?;
    positive(d, "solver.force_factor", s.force_factor, "(dimensionless)")?;
    if let Some(m) = s.max_dt {
        positive(d, "solver.max_dt", m, "s")?;
    }
    non_negative(d, "solver.xsph", s.xsph, "(dimensionless)")?;
    if s.xsph > 1.0 {
        return Err(d.invalid("solver.xsph", format!("expected epsilon in [0, 1], found {}", s.xsph)));
    }
    let f = &deck.fluid;
    positive(d, "fluid.density", f.density, "kg/m^3")?;
    non_negative(d, "fluid.viscosity", f.viscosity, "Pa s")?;
    non_negative(d, "fluid.artificial_viscosity.alpha", f.artificial_viscosity.alpha, "(dimensionless)")?;
    non_negative(d, "fluid.artificial_viscosity.beta", f.artificial_viscosity.beta, "(dimensionless)")?;
    positive(d, "fluid.eos.gamma", f.eos.gamma, "(dimensionless)")?;
    if !f.eos.p0.is_finite() {
        return Err(d.invalid("fluid.eos.p0", format!("expected a finite pressure in Pa, found {}", f.eos.p0)));
    }
    let gravity = match &deck.case.gravity {
        Some(g) => vector::<D>(d, "case.gravity", g)?,
        None => SVector::<f64, D>::zeros(),
    };
    if deck.region.is_empty() {
        return Err(d.invalid("region", "expected at least one [[region]]"));
    }
    let mut names = std::collections::HashSet::new();
    for (i, r) in deck.region.iter().enumerate() {
        let key = format!("region[{i}] ({})", r.name);
        if !names.insert(r.name.clone()) {
            return Err(d.invalid(&key, "region names must be unique"));
        }
        r.shape
            .validate(D)
            .map_err(|e| d.invalid(&format!("{key}.shape"), e.0))?;
        if let Some(v) = &r.velocity {
            vector::<D>(d, &format!("{key}.velocity"), v)?;
        }
        if let Some(h) = r.hydrostatic_surface {
            if !h.is_finite() {
                return Err(d.invalid(&format!("{key}.hydrostatic_surface"), "expected a finite level in m"));
            }
            if r.kind != RegionKind::Fluid {
                return Err(d.invalid(&format!("{key}.hydrostatic_surface"), "only fluid regions start hydrostatic"));
            }
            if gravity.norm() == 0.0 {
                return Err(d.invalid(&format!("{key}.hydrostatic_surface"), "needs case.gravity"));
            }
        }
    }
    if !deck.region.iter().any(|r| r.kind == RegionKind::Fluid) {
        return Err(d.invalid("region", "expected at least one region of kind \"fluid\""));
    }

    // Equation of state: exactly one way of fixing B.
    let e = &f.eos;
    let given = [e.bulk_modulus.is_some(), e.sound_speed.is_some(), e.max_velocity.is_some()]
        .iter()
        .filter(|x| **x)
        .count();
    if given != 1 {
        return Err(d.invalid(
            "fluid.eos",
            format!("expected exactly one of bulk_modulus (Pa), sound_speed (m/s) or max_velocity (m/s or \"auto\"), found {given}"),
        ));
    }
    let rho0 = f.density;
    let bulk_modulus = if let Some(b) = e.bulk_modulus {
        positive(d, "fluid.eos.bulk_modulus", b, "Pa")?;
        b
    } else if let Some(c) = e.sound_speed {
        positive(d, "fluid.eos.sound_speed", c, "m/s")?;
        rho0 * c * c / e.gamma
    } else {
        positive(d, "fluid.eos.sound_speed_factor", e.sound_speed_factor, "(dimensionless)")?;
        let vmax = match e.max_velocity.as_ref().expect("counted above") {
            MaxVelocity::Value(v) => {
                positive(d, "fluid.eos.max_velocity", *v, "m/s")?;
                *v
            }
            MaxVelocity::Auto(s) if s == "auto" => auto_max_velocity::<D>(d, gravity)?,
            MaxVelocity::Auto(s) => {
                return Err(d.invalid("fluid.eos.max_velocity", format!("expected a speed in m/s or \"auto\", found \"{s}\"")))
            }
        };
        let c = e.sound_speed_factor * vmax;
        rho0 * c * c / e.gamma
    };
    let eos = Murnaghan::new(rho0, e.p0, bulk_modulus, e.gamma)
        .map_err(|err| d.invalid("fluid.eos", err.to_string()))?;

    // Lattice.
    let points_estimate = lattice_point_estimate(d);
    if points_estimate > MAX_LATTICE_POINTS {
        return Err(d.invalid(
            "solver.dp",
            format!("spacing {} m gives about {points_estimate:.3e} lattice points, more than the {MAX_LATTICE_POINTS:.0e} any deck may ask for", s.dp),
        ));
    }
    let origin = match &s.lattice_origin {
        Some(o) => vector::<D>(d, "solver.lattice_origin", o)?,
        None => SVector::<f64, D>::zeros(),
    };
    let dp = s.dp;
    let h = s.h_factor * dp;
    let (lo, hi) = regions_bounding_box(&deck.region, D);
    let mut first = [0i64; D];
    let mut count = [0usize; D];
    for i in 0..D {
        first[i] = ((lo[i] - origin[i]) / dp - 0.5).floor() as i64;
        let last = ((hi[i] - origin[i]) / dp - 0.5).ceil() as i64;
        count[i] = (last - first[i] + 1).max(0) as usize;
    }
    let priority = |r: &RegionSection| {
        r.priority.unwrap_or(match r.kind {
            RegionKind::Wall => 1,
            RegionKind::Fluid => 0,
        })
    };
    let mut particles = Particles::<D>::new();
    let mut counts = vec![0usize; deck.region.len()];
    let total: usize = count.iter().product();
    let gdir = if gravity.norm() > 0.0 {
        gravity / gravity.norm()
    } else {
        gravity
    };
    let mut point = [0.0f64; D];
    for flat in 0..total {
        let mut rest = flat;
        for i in 0..D {
            let k = rest % count[i];
            rest /= count[i];
            point[i] = origin[i] + ((first[i] + k as i64) as f64 + 0.5) * dp;
        }
        // The winning region at this point.
        let mut best: Option<(usize, i32)> = None;
        for (ri, r) in deck.region.iter().enumerate() {
            if !r.shape.contains(&point) {
                continue;
            }
            let p = priority(r);
            match best {
                None => best = Some((ri, p)),
                Some((bi, bp)) => {
                    if p > bp {
                        best = Some((ri, p));
                    } else if p == bp && deck.region[bi].kind != r.kind {
                        return Err(d.invalid(
                            &format!("region {} / region {}", deck.region[bi].name, r.name),
                            format!("a {:?} and a {:?} region overlap at {point:?} with the same priority {p}: set `priority` on one of them", deck.region[bi].kind, r.kind),
                        ));
                    }
                }
            }
        }
        let Some((ri, _)) = best else { continue };
        let r = &deck.region[ri];
        let x = SVector::<f64, D>::from_iterator(point.iter().copied());
        let v = match &r.velocity {
            Some(v) => SVector::<f64, D>::from_iterator(v.iter().copied()),
            None => SVector::<f64, D>::zeros(),
        };
        let (kind, density) = match r.kind {
            RegionKind::Wall => (ParticleKind::Wall, rho0),
            RegionKind::Fluid => {
                let rho = match r.hydrostatic_surface {
                    Some(level) => {
                        let height = -gdir.dot(&x);
                        let depth = (level - height).max(0.0);
                        eos.density(e.p0 + rho0 * gravity.norm() * depth)
                    }
                    None => rho0,
                };
                (ParticleKind::Fluid, rho)
            }
        };
        let mass = density * dp.powi(D as i32);
        particles.push(kind, x, v, density, mass, h);
        counts[ri] += 1;
    }
    if particles.len() == 0 {
        return Err(d.invalid("region", format!("no lattice point at spacing {dp} m falls inside any region")));
    }

    let mut config = SphConfig::<D>::new(eos);
    config.kernel = match s.kernel {
        KernelName::CubicSpline => KernelKind::CubicSpline,
        KernelName::WendlandC2 => KernelKind::WendlandC2,
    };
    config.viscosity = if f.viscosity > 0.0 {
        sph::Viscosity::Newtonian { mu: f.viscosity }
    } else {
        sph::Viscosity::Inviscid
    };
    config.artificial_viscosity =
        sph::ArtificialViscosity::new(f.artificial_viscosity.alpha, f.artificial_viscosity.beta);
    config.xsph_epsilon = s.xsph;
    config.gravity = gravity;
    config.cfl_factor = s.cfl;
    config.viscous_factor = s.viscous_factor;
    config.force_factor = s.force_factor;
    config.max_dt = s.max_dt;
    config.variable_smoothing_length = s.variable_h;
    config.reorder_interval = s.reorder_interval as u64;
    if let Some(v) = s.max_speed {
        positive(d, "solver.max_speed", v, "m/s")?;
        config.max_speed = v;
    }
    for (i, p) in deck.boundaries.periodic.iter().enumerate() {
        let key = format!("boundaries.periodic[{i}]");
        let a = p.axis.index();
        if a >= D {
            return Err(d.invalid(&key, format!("axis {:?} does not exist in {D}D", p.axis)));
        }
        if !(p.min.is_finite() && p.max.is_finite() && p.max > p.min) {
            return Err(d.invalid(&key, format!("expected finite min < max in m, found {} and {}", p.min, p.max)));
        }
        if p.max - p.min < 4.0 * h {
            return Err(d.invalid(&key, format!("period {} m is shorter than two kernel supports (4 h = {} m)", p.max - p.min, 4.0 * h)));
        }
        config.periodic[a] = Some((p.min, p.max));
    }
    for (i, m) in deck.boundaries.mirror.iter().enumerate() {
        let key = format!("boundaries.mirror[{i}]");
        let a = m.axis.index();
        if a >= D {
            return Err(d.invalid(&key, format!("axis {:?} does not exist in {D}D", m.axis)));
        }
        if !m.position.is_finite() {
            return Err(d.invalid(&key, "expected a finite position in m"));
        }
        let mut point = SVector::<f64, D>::zeros();
        point[a] = m.position;
        let mut normal = SVector::<f64, D>::zeros();
        normal[a] = if m.fluid_side == Side::Above { 1.0 } else { -1.0 };
        config.mirror_planes.push(sph::MirrorPlane { point, normal });
    }
    if let Some(dom) = &deck.boundaries.domain {
        let lo = vector::<D>(d, "boundaries.domain.min", &dom.min)?;
        let hi = vector::<D>(d, "boundaries.domain.max", &dom.max)?;
        if (0..D).any(|i| hi[i] <= lo[i]) {
            return Err(d.invalid("boundaries.domain", "expected max > min on every axis"));
        }
        config.domain = Some((lo, hi));
    }

    let frame_interval = deck.output.frame_interval.unwrap_or(deck.case.end_time / 50.0);
    positive(d, "output.frame_interval", frame_interval, "s")?;
    let history_interval = deck.output.history_interval.unwrap_or(frame_interval / 10.0);
    positive(d, "output.history_interval", history_interval, "s")?;
    let dir = deck
        .output
        .dir
        .clone()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new("out").join(&deck.case.name));

    Ok(SphScene {
        name: deck.case.name.clone(),
        particles,
        config,
        end_time: deck.case.end_time,
        output: OutputSettings {
            dir,
            frame_interval,
            history_interval,
        },
        regions: deck
            .region
            .iter()
            .zip(&counts)
            .map(|(r, &n)| RegionCount {
                name: r.name.clone(),
                kind: r.kind,
                particles: n,
            })
            .collect(),
        dp,
    })
}

/// Free-fall speed sqrt(2 |g| H) over the height H of the fluid regions along gravity.
fn auto_max_velocity<const D: usize>(
    d: &LoadedDeck,
    gravity: SVector<f64, D>,
) -> Result<f64, DeckError> {
    let g = gravity.norm();
    if g == 0.0 {
        return Err(d.invalid(
            "fluid.eos.max_velocity",
            "\"auto\" derives the velocity from gravity and fluid height, but case.gravity is zero: give a speed in m/s",
        ));
    }
    let dir = gravity / g;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in d.deck.region.iter().filter(|r| r.kind == RegionKind::Fluid) {
        let (a, b) = r.shape.bounding_box(D);
        // Project the box corners on the gravity direction.
        for corner in 0..(1usize << D) {
            let s: f64 = (0..D)
                .map(|i| if corner >> i & 1 == 1 { b[i] } else { a[i] } * dir[i])
                .sum();
            lo = lo.min(s);
            hi = hi.max(s);
        }
    }
    Ok((2.0 * g * (hi - lo)).sqrt())
}
