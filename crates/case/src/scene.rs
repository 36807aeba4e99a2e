//! Deck -> validated scene: particles on a lattice, solver configuration, output settings.
//!
//! Every scalar key is checked before the lattice is touched, and the lattice is sized (with
//! overflow-safe arithmetic) and checked against [`MAX_LATTICE_POINTS`] and the memory limit of
//! [`BuildOptions`] before a single particle is allocated.

use crate::deck::{
    DeckError, KernelName, LoadedDeck, MaxVelocity, RegionKind, RegionSection, Side,
};
use nalgebra::SVector;
use sph::{KernelKind, Murnaghan, ParticleKind, Particles, SphConfig};

/// Largest lattice a deck may ask for, even with `--force` (points).
pub const MAX_LATTICE_POINTS: f64 = 5.0e8;

/// Fraction of the available memory a run may plan to use without `--force`.
pub const MEMORY_FRACTION: f64 = 0.9;

/// Largest lattice index along one axis (|i| <= 2^52): beyond it `origin + (i + 1/2) dp` no
/// longer resolves neighbouring lattice points.
const MAX_LATTICE_INDEX: f64 = 4.5e15;

/// How a deck is turned into a scene.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BuildOptions {
    /// Build even if the memory estimate exceeds `memory_limit_bytes` (`--force`). Lattices
    /// beyond [`MAX_LATTICE_POINTS`] are refused all the same.
    pub force: bool,
    /// Bytes the particles may take; `None`: no memory check.
    pub memory_limit_bytes: Option<u64>,
}

impl BuildOptions {
    /// No force; the limit is [`MEMORY_FRACTION`] of this machine's available memory (none if
    /// `/proc/meminfo` cannot be read).
    pub fn machine() -> Self {
        BuildOptions {
            force: false,
            memory_limit_bytes: available_memory()
                .map(|avail| (avail as f64 * MEMORY_FRACTION) as u64),
        }
    }
}

/// Bytes of memory available on this machine (`MemAvailable` of `/proc/meminfo`), if known.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// What the output writers need to know.
#[derive(Debug, Clone)]
pub struct OutputSettings {
    pub dir: std::path::PathBuf,
    /// s
    pub frame_interval: f64,
    /// s
    pub history_interval: f64,
    /// Simulated time between restart files, s.
    pub checkpoint_interval: Option<f64>,
    /// Wall-clock time between restart files, s.
    pub checkpoint_wall_interval: f64,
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
    /// Mould-filling data (fill-time grid, cavity, gates) of a `[mould]` deck.
    pub filling: Option<crate::sph_filling::FillingInfo>,
}

/// A scene of either dimension.
pub enum Scene {
    Sph2(SphScene<2>),
    Sph3(SphScene<3>),
    Darcy(Box<crate::darcy_scene::DarcyScene>),
    /// A 2D `[mould]` deck with a `[[solid]]`: SPH filling coupled with explicit FE.
    Coupled(Box<crate::coupled_scene::CoupledScene>),
}

impl Scene {
    pub fn name(&self) -> &str {
        match self {
            Scene::Sph2(s) => &s.name,
            Scene::Sph3(s) => &s.name,
            Scene::Darcy(s) => &s.name,
            Scene::Coupled(s) => &s.sph.name,
        }
    }
}

fn positive(d: &LoadedDeck, key: &str, v: f64, unit: &str) -> Result<(), DeckError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(d.invalid(
            key,
            format!("expected a positive value in {unit}, found {v}"),
        ))
    }
}

fn non_negative(d: &LoadedDeck, key: &str, v: f64, unit: &str) -> Result<(), DeckError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(d.invalid(key, format!("expected a value >= 0 in {unit}, found {v}")))
    }
}

fn factor(d: &LoadedDeck, key: &str, v: f64) -> Result<(), DeckError> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(d.invalid(key, format!("expected a factor in (0, 1], found {v}")))
    }
}

fn vector<const D: usize>(
    d: &LoadedDeck,
    key: &str,
    v: &[f64],
) -> Result<SVector<f64, D>, DeckError> {
    if v.len() != D {
        return Err(d.invalid(
            key,
            format!(
                "expected {D} components (dimension = {D}), found {}",
                v.len()
            ),
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(d.invalid(key, format!("expected finite values, found {v:?}")));
    }
    Ok(SVector::<f64, D>::from_iterator(v.iter().copied()))
}

/// Whether a name can be a file or folder name on every platform.
fn path_safe(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name
            .chars()
            .any(|c| c.is_control() || "/\\:*?\"<>|".contains(c))
}

/// Validates the deck and builds its scene: no force, memory limit from this machine
/// ([`BuildOptions::machine`]).
pub fn build(d: &LoadedDeck) -> Result<Scene, DeckError> {
    build_with(d, &BuildOptions::machine())
}

/// Validates the deck and builds its scene under `opts`. The lattice is sized and checked
/// against [`MAX_LATTICE_POINTS`] and `opts.memory_limit_bytes` before any particle is
/// allocated.
pub fn build_with(d: &LoadedDeck, opts: &BuildOptions) -> Result<Scene, DeckError> {
    if !d.deck.solid.is_empty()
        && (d.deck.mould.is_none() || d.deck.solver.method != crate::deck::SolverMethod::Sph)
    {
        return Err(d.invalid(
            "solid",
            "[[solid]] bodies are coupled with the SPH filling of a 2D [mould] deck: add a [mould] and keep solver.method = \"sph\"",
        ));
    }
    if d.deck.solver.method == crate::deck::SolverMethod::Darcy {
        return build_darcy_scene(d).map(|s| Scene::Darcy(Box::new(s)));
    }
    if d.deck.mould.is_some() {
        if d.deck.case.dimension != 2 {
            return Err(d.invalid(
                "case.dimension",
                "SPH mould-filling decks ([mould]) are 2D: set dimension = 2",
            ));
        }
        let sph = build_sph_mould(d, opts)?;
        if !d.deck.solid.is_empty() {
            return crate::coupled_scene::build_coupled(d, sph)
                .map(|s| Scene::Coupled(Box::new(s)));
        }
        return Ok(Scene::Sph2(sph));
    }
    match d.deck.case.dimension {
        2 => Ok(Scene::Sph2(build_sph::<2>(d, opts)?)),
        3 => Ok(Scene::Sph3(build_sph::<3>(d, opts)?)),
        n => Err(d.invalid("case.dimension", format!("expected 2 or 3, found {n}"))),
    }
}

/// Output folder, frame and history cadence of any deck.
pub fn output_settings(d: &LoadedDeck) -> Result<OutputSettings, DeckError> {
    let deck = &d.deck;
    positive(d, "case.end_time", deck.case.end_time, "s")?;
    run_guards(d)?;
    let frame_interval = deck
        .output
        .frame_interval
        .unwrap_or(deck.case.end_time / 50.0);
    positive(d, "output.frame_interval", frame_interval, "s")?;
    let history_interval = deck
        .output
        .history_interval
        .unwrap_or(frame_interval / 10.0);
    positive(d, "output.history_interval", history_interval, "s")?;
    if let Some(dir) = &deck.output.dir {
        if dir.trim().is_empty() || dir.contains('\0') {
            return Err(d.invalid(
                "output.dir",
                format!("expected a folder path, found {dir:?}"),
            ));
        }
    }
    if !path_safe(&deck.case.name) {
        return Err(d.invalid(
            "case.name",
            format!(
                "expected a plain name usable as a folder, found {:?}",
                deck.case.name
            ),
        ));
    }
    let dir = deck
        .output
        .dir
        .clone()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new("out").join(&deck.case.name));
    if let Some(c) = deck.output.checkpoint_interval {
        positive(d, "output.checkpoint_interval", c, "s")?;
    }
    let checkpoint_wall_interval = deck.output.checkpoint_wall_interval.unwrap_or(600.0);
    positive(
        d,
        "output.checkpoint_wall_interval",
        checkpoint_wall_interval,
        "s",
    )?;
    Ok(OutputSettings {
        dir,
        frame_interval,
        history_interval,
        checkpoint_interval: deck.output.checkpoint_interval,
        checkpoint_wall_interval,
    })
}

/// Runaway guards of a particle run (`[solver]` keys `min_dt`, `min_dt_fraction`,
/// `mass_tolerance`, `on_mass_drift`), applied by the run driver after every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunGuards {
    /// Absolute time-step floor, s.
    pub min_dt: Option<f64>,
    /// Floor as a fraction of the first step's dt (0: none).
    pub min_dt_fraction: f64,
    /// Largest relative fluid mass drift (dimensionless).
    pub mass_tolerance: f64,
    /// Whether a drift beyond the tolerance stops the run (else: one warning).
    pub stop_on_mass_drift: bool,
}

impl RunGuards {
    /// The time-step floor (s) of a run whose first step took `first_dt` (s): the larger of
    /// `min_dt` and `min_dt_fraction * first_dt`.
    pub fn dt_floor(&self, first_dt: f64) -> f64 {
        let fraction = if first_dt.is_finite() {
            self.min_dt_fraction * first_dt
        } else {
            0.0
        };
        self.min_dt.unwrap_or(0.0).max(fraction)
    }
}

/// The validated runaway guards of a deck.
pub fn run_guards(d: &LoadedDeck) -> Result<RunGuards, DeckError> {
    let s = &d.deck.solver;
    if let Some(m) = s.min_dt {
        positive(d, "solver.min_dt", m, "s")?;
    }
    let f = s.min_dt_fraction;
    if !(f.is_finite() && (0.0..1.0).contains(&f)) {
        return Err(d.invalid(
            "solver.min_dt_fraction",
            format!("expected a fraction of the first time step in [0, 1), found {f}"),
        ));
    }
    let tol = s.mass_tolerance;
    if !(tol.is_finite() && tol > 0.0) {
        return Err(d.invalid(
            "solver.mass_tolerance",
            format!("expected a positive relative mass drift (dimensionless), found {tol}"),
        ));
    }
    Ok(RunGuards {
        min_dt: s.min_dt,
        min_dt_fraction: f,
        mass_tolerance: s.mass_tolerance,
        stop_on_mass_drift: s.on_mass_drift == crate::deck::MassDriftAction::Stop,
    })
}

/// Shapes and porosities of the `[[preform]]`s of a `[mould]` deck.
fn validate_preforms(d: &LoadedDeck) -> Result<(), DeckError> {
    for (i, p) in d.deck.preform.iter().enumerate() {
        let key = format!("preform[{i}] ({})", p.name);
        let shape = p.shape.as_ref().ok_or_else(|| {
            d.invalid(
                &format!("{key}.shape"),
                "a preform of a [mould] deck needs a shape (m)",
            )
        })?;
        shape
            .validate(2)
            .map_err(|e| d.invalid(&format!("{key}.shape{}", e.path), e.message))?;
        if p.gap.is_some() && d.deck.solid.is_empty() {
            return Err(d.invalid(
                &format!("{key}.gap"),
                "a gap-bound preform needs the [[solid]] whose face it follows",
            ));
        }
        if !(p.porosity.is_finite() && p.porosity > 0.0 && p.porosity <= 1.0) {
            return Err(d.invalid(
                &format!("{key}.porosity"),
                format!("expected a porosity in (0, 1], found {}", p.porosity),
            ));
        }
    }
    Ok(())
}

/// The SPH filling scene of a 2D deck with a `[mould]`.
fn build_sph_mould(d: &LoadedDeck, opts: &BuildOptions) -> Result<SphScene<2>, DeckError> {
    let deck = &d.deck;
    if !deck.region.is_empty() {
        return Err(d.invalid(
            "region",
            "a [mould] deck builds its walls itself: remove the [[region]] sections",
        ));
    }
    let gravity = check_scalars::<2>(d)?;
    let output = output_settings(d)?;
    let mould = deck.mould.as_ref().expect("checked by the caller");
    mould.validate().map_err(|(k, m)| d.invalid(&k, m))?;
    validate_preforms(d)?;
    let s = &deck.solver;
    let dp = s.dp.unwrap_or(f64::NAN);
    let h = s.h_factor * dp;
    let (lo, hi) = crate::darcy_scene::bbox(&mould.outline);
    let cells = ((hi[0] - lo[0]) / dp + 10.0) * ((hi[1] - lo[1]) / dp + 10.0);
    let bytes = Particles::<2>::bytes_per_particle() as f64;
    if let (Some(limit), false) = (opts.memory_limit_bytes, opts.force) {
        if cells * bytes > limit as f64 {
            return Err(d.invalid("solver.dp", format!("spacing {dp} m fills the mould with about {cells:.3e} particles ({:.3} GiB), more than the memory limit of {:.3} GiB: coarsen solver.dp or pass --force", cells * bytes / GIB, limit as f64 / GIB)));
        }
    }
    let f = &deck.fluid;
    let b = bulk_modulus::<2>(d, gravity)?;
    let e = eos_section(d)?;
    let eos = Murnaghan::new(f.density, e.p0, b, e.gamma)
        .map_err(|err| d.invalid("fluid.eos", err.to_string()))?;
    let eos = with_tension_limit(d, eos, e)?;
    let mut config = make_config::<2>(d, eos, gravity)?;
    let scale = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let spacing = deck.output.fill_map_spacing.unwrap_or(scale / 200.0);
    positive(d, "output.fill_map_spacing", spacing, "m")?;
    let grid = crate::darcy_scene::FillGrid::over(&mould.outline, spacing);
    let mut filling = crate::sph_filling::build_sph_filling(d, mould, dp, h, f.density, grid)?;
    let medium = crate::sph_filling::medium(filling.porous);
    // Particles carry the apparent density eta = rho phi and mass rho0 phi dp^2 (eq 13-14).
    filling.particles.apply_porosity(medium.as_ref());
    config.porous = Some(medium);
    config.wall_surface = crate::mould::MouldWalls::new(mould)
        .map(|w| std::sync::Arc::new(w) as std::sync::Arc<dyn sph::WallSurface<2>>);
    // Darcy drag: the Newtonian viscosity, or a law's zero-shear value (None: mu_law(0))
    config.drag_viscosity = match f.rheology {
        Some(_) => None,
        None => Some(f.newtonian_viscosity()),
    };
    if f.momentum == crate::deck::MomentumForm::Darcy {
        // eq 3: no viscous stress; the drag keeps the viscosity (a law's zero-shear value)
        config.drag_viscosity = Some(config.drag_mu());
        config.viscosity = sph::Viscosity::Inviscid;
    }
    config.inlets = filling.inlets;
    config.vents = filling.vents;
    Ok(SphScene {
        name: deck.case.name.clone(),
        particles: filling.particles,
        config,
        end_time: deck.case.end_time,
        output,
        regions: vec![RegionCount {
            name: "mould walls".into(),
            kind: RegionKind::Wall,
            particles: filling.wall_particles,
        }],
        dp,
        filling: Some(filling.info),
    })
}

/// The Darcy filling scene of a deck with `solver.method = "darcy"`.
fn build_darcy_scene(d: &LoadedDeck) -> Result<crate::darcy_scene::DarcyScene, DeckError> {
    let deck = &d.deck;
    let output = output_settings(d)?;
    if deck.darcy.as_ref().is_some_and(|s| s.mesh_file.is_some()) {
        if let Some(s) = deck.output.fill_map_spacing {
            positive(d, "output.fill_map_spacing", s, "m")?;
        }
        return crate::darcy_scene::build_darcy_mesh(d, output, deck.output.fill_map_spacing);
    }
    let mould = deck.mould.as_ref().ok_or_else(|| {
        d.invalid(
            "mould",
            "the Darcy solver needs a [mould] section (outline, inserts, thickness)",
        )
    })?;
    mould.validate().map_err(|(k, m)| d.invalid(&k, m))?;
    validate_preforms(d)?;
    let (lo, hi) = crate::darcy_scene::bbox(&mould.outline);
    let scale = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let spacing = deck.output.fill_map_spacing.unwrap_or(scale / 200.0);
    positive(d, "output.fill_map_spacing", spacing, "m")?;
    if scale / spacing > 4000.0 {
        return Err(d.invalid(
            "output.fill_map_spacing",
            format!("{spacing} m gives more than 4000 grid nodes along the mould: coarsen it"),
        ));
    }
    let grid = crate::darcy_scene::FillGrid::over(&mould.outline, spacing);
    crate::darcy_scene::build_darcy(d, mould, output, grid)
}

/// Number of lattice points in the bounding box of all regions (an upper bound on the particle
/// count), without generating them; infinite when the deck's spacing or geometry is not usable.
pub fn lattice_point_estimate(d: &LoadedDeck) -> f64 {
    fn estimate<const D: usize>(d: &LoadedDeck) -> f64 {
        let Some(dp) = d.deck.solver.dp else {
            return f64::INFINITY;
        };
        let origin = match &d.deck.solver.lattice_origin {
            Some(o) if o.len() == D => SVector::<f64, D>::from_iterator(o.iter().copied()),
            Some(_) => return f64::INFINITY,
            None => SVector::<f64, D>::zeros(),
        };
        let (lo, hi) = regions_bounding_box(&d.deck.region, D);
        match Lattice::<D>::new(origin, dp, &lo, &hi) {
            Ok(l) => l.points,
            Err(_) => f64::INFINITY,
        }
    }
    match d.deck.case.dimension {
        2 => estimate::<2>(d),
        3 => estimate::<3>(d),
        _ => f64::INFINITY,
    }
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

/// The particle lattice `origin + (first + k + 1/2) dp`, `0 <= k < count`, over a bounding box.
struct Lattice<const D: usize> {
    origin: SVector<f64, D>,
    dp: f64,
    first: [i64; D],
    count: [u64; D],
    /// Product of the counts, as a float so that it cannot overflow.
    points: f64,
}

impl<const D: usize> Lattice<D> {
    /// Err: the axis whose index range does not fit (non-finite or beyond 2^52 steps).
    fn new(origin: SVector<f64, D>, dp: f64, lo: &[f64], hi: &[f64]) -> Result<Self, usize> {
        let mut first = [0i64; D];
        let mut count = [0u64; D];
        let mut points = 1.0;
        for i in 0..D {
            if lo[i] > hi[i] {
                // Empty box (e.g. an intersection of disjoint shapes).
                count = [0; D];
                points = 0.0;
                break;
            }
            let a = ((lo[i] - origin[i]) / dp - 0.5).floor();
            let b = ((hi[i] - origin[i]) / dp - 0.5).ceil();
            if !(a.is_finite()
                && b.is_finite()
                && a.abs() <= MAX_LATTICE_INDEX
                && b.abs() <= MAX_LATTICE_INDEX)
            {
                return Err(i);
            }
            first[i] = a as i64;
            let n = (b - a + 1.0).max(0.0);
            count[i] = n as u64;
            points *= n;
        }
        Ok(Lattice {
            origin,
            dp,
            first,
            count,
            points,
        })
    }

    /// Visits every lattice point (only call when `points` is small enough to loop over).
    fn for_each<E>(&self, mut f: impl FnMut(&[f64; D]) -> Result<(), E>) -> Result<(), E> {
        let total = self.points as u64;
        let mut point = [0.0f64; D];
        for flat in 0..total {
            let mut rest = flat;
            for (i, x) in point.iter_mut().enumerate() {
                let k = rest % self.count[i];
                rest /= self.count[i];
                *x = self.origin[i] + ((self.first[i] + k as i64) as f64 + 0.5) * self.dp;
            }
            f(&point)?;
        }
        Ok(())
    }
}

/// Key naming region `i` in messages: `region[i] (name)`.
fn region_key(i: usize, r: &RegionSection) -> String {
    format!("region[{i}] ({})", r.name)
}

fn priority(r: &RegionSection) -> i32 {
    r.priority.unwrap_or(match r.kind {
        RegionKind::Wall => 1,
        RegionKind::Fluid => 0,
    })
}

/// The region that owns `point`: the highest priority among those containing it, the first
/// of them on ties of one kind; a tie between a fluid and a wall region is an error.
fn owner(d: &LoadedDeck, point: &[f64]) -> Result<Option<usize>, DeckError> {
    let regions = &d.deck.region;
    let mut best: Option<(usize, i32)> = None;
    for (ri, r) in regions.iter().enumerate() {
        if !r.shape.contains(point) {
            continue;
        }
        let p = priority(r);
        match best {
            None => best = Some((ri, p)),
            Some((bi, bp)) => {
                if p > bp {
                    best = Some((ri, p));
                } else if p == bp && regions[bi].kind != r.kind {
                    return Err(d.invalid(
                        &region_key(ri, r),
                        format!(
                            "this {:?} region overlaps the {:?} region {} at {point:?} m with the same priority {p}: set `priority` on one of them",
                            r.kind,
                            regions[bi].kind,
                            region_key(bi, &regions[bi])
                        ),
                    ));
                }
            }
        }
    }
    Ok(best.map(|b| b.0))
}

/// The viscosity law of `fluid.viscosity` (Newtonian; absent or 0: inviscid) or
/// `fluid.rheology` (exclusive): the keys of the model are required, others are errors.
pub fn viscosity_law(d: &LoadedDeck) -> Result<sph::Viscosity, DeckError> {
    use crate::deck::RheologyModel;
    let f = &d.deck.fluid;
    let Some(r) = &f.rheology else {
        let mu = f.newtonian_viscosity();
        return Ok(if mu > 0.0 {
            sph::Viscosity::Newtonian { mu }
        } else {
            sph::Viscosity::Inviscid
        });
    };
    if f.viscosity.is_some() {
        return Err(d.invalid(
            "fluid.viscosity",
            "give either fluid.viscosity (a Newtonian fluid) or fluid.rheology, not both",
        ));
    }
    let given: [(&str, Option<f64>); 10] = [
        ("mu", r.mu),
        ("mu_0", r.mu_0),
        ("mu_inf", r.mu_inf),
        ("xi", r.xi),
        ("alpha", r.alpha),
        ("beta", r.beta),
        ("consistency", r.consistency),
        ("n", r.n),
        ("mu_max", r.mu_max),
        ("m", r.m),
    ];
    let (name, keys): (&str, &[&str]) = match r.model {
        RheologyModel::Newtonian => ("newtonian", &["mu"]),
        RheologyModel::Carreau => ("carreau", &["mu_0", "mu_inf", "xi", "alpha", "beta"]),
        RheologyModel::PowerLaw => ("power_law", &["consistency", "n", "mu_max"]),
        RheologyModel::Cross => ("cross", &["mu_0", "mu_inf", "xi", "m"]),
    };
    for (key, v) in given {
        let wanted = keys.contains(&key);
        match (wanted, v) {
            (true, None) => {
                return Err(d.invalid(
                    &format!("fluid.rheology.{key}"),
                    format!(
                        "required key is missing for model \"{name}\" (needs {})",
                        keys.join(", ")
                    ),
                ))
            }
            (false, Some(_)) => {
                return Err(d.invalid(
                    &format!("fluid.rheology.{key}"),
                    format!(
                        "not a parameter of model \"{name}\" (expected {})",
                        keys.join(", ")
                    ),
                ))
            }
            (true, Some(x)) if !x.is_finite() => {
                return Err(d.invalid(
                    &format!("fluid.rheology.{key}"),
                    format!("expected a finite value, found {x}"),
                ))
            }
            _ => {}
        }
    }
    let v = |x: Option<f64>| x.unwrap_or(f64::NAN);
    let law = match r.model {
        RheologyModel::Newtonian => {
            non_negative(d, "fluid.rheology.mu", v(r.mu), "Pa s")?;
            sph::Viscosity::Newtonian { mu: v(r.mu) }
        }
        RheologyModel::Carreau => sph::Viscosity::Carreau(sph::Carreau {
            mu_0: v(r.mu_0),
            mu_inf: v(r.mu_inf),
            xi: v(r.xi),
            alpha: v(r.alpha),
            beta: v(r.beta),
        }),
        RheologyModel::PowerLaw => sph::Viscosity::PowerLaw(sph::PowerLaw {
            consistency: v(r.consistency),
            n: v(r.n),
            mu_max: v(r.mu_max),
        }),
        RheologyModel::Cross => sph::Viscosity::Cross(sph::Cross {
            mu_0: v(r.mu_0),
            mu_inf: v(r.mu_inf),
            xi: v(r.xi),
            m: v(r.m),
        }),
    };
    law.validate()
        .map_err(|e| d.invalid("fluid.rheology", e.to_string()))?;
    Ok(law)
}

/// The start-up ramp of `solver.start_up` (paper 3.4); `final_av` is the artificial viscosity
/// at the end of the ramp (used at t = 0 too when no `artificial_viscosity` is given).
pub fn start_up_ramp(
    d: &LoadedDeck,
    final_av: &sph::ArtificialViscosity,
) -> Result<Option<sph::StartUpRamp>, DeckError> {
    let Some(r) = &d.deck.solver.start_up else {
        return Ok(None);
    };
    positive(d, "solver.start_up.duration", r.duration, "s")?;
    let initial = match &r.artificial_viscosity {
        Some(av) => {
            let key = "solver.start_up.artificial_viscosity";
            non_negative(d, &format!("{key}.alpha"), av.alpha, "(dimensionless)")?;
            non_negative(d, &format!("{key}.beta"), av.beta, "(dimensionless)")?;
            sph::ArtificialViscosity {
                alpha: av.alpha,
                beta: av.beta,
                epsilon: final_av.epsilon,
            }
        }
        None => *final_av,
    };
    Ok(Some(sph::StartUpRamp {
        duration: r.duration,
        initial_artificial_viscosity: initial,
    }))
}

/// Checks the keys that do not need the lattice; returns gravity.
fn check_scalars<const D: usize>(d: &LoadedDeck) -> Result<SVector<f64, D>, DeckError> {
    let deck = &d.deck;
    let s = &deck.solver;
    if !path_safe(&deck.case.name) {
        return Err(d.invalid(
            "case.name",
            format!(
                "expected a non-empty name usable as a folder name (no / \\ : * ? \" < > | or control characters), found {:?}",
                deck.case.name
            ),
        ));
    }
    positive(d, "case.end_time", deck.case.end_time, "s")?;
    let gravity = match &deck.case.gravity {
        Some(g) => vector::<D>(d, "case.gravity", g)?,
        None => SVector::<f64, D>::zeros(),
    };
    if !gravity.norm().is_finite() {
        return Err(d.invalid(
            "case.gravity",
            format!(
                "expected a finite magnitude in m/s^2, found {:?}",
                gravity.as_slice()
            ),
        ));
    }
    let Some(dp) = s.dp else {
        return Err(d.invalid(
            "solver.dp",
            "required key is missing: the initial particle spacing in m",
        ));
    };
    positive(d, "solver.dp", dp, "m")?;
    positive(d, "solver.h_factor", s.h_factor, "(dimensionless)")?;
    let h = s.h_factor * dp;
    if !(h.is_finite() && h > 0.0) {
        return Err(d.invalid(
            "solver.h_factor",
            format!(
                "h = h_factor * dp = {} * {dp} m = {h} m is not a usable smoothing length",
                s.h_factor
            ),
        ));
    }
    factor(d, "solver.cfl", s.cfl)?;
    factor(d, "solver.viscous_factor", s.viscous_factor)?;
    factor(d, "solver.force_factor", s.force_factor)?;
    if let Some(m) = s.max_dt {
        positive(d, "solver.max_dt", m, "s")?;
    }
    non_negative(d, "solver.xsph", s.xsph, "(dimensionless)")?;
    if s.xsph > 1.0 {
        return Err(d.invalid(
            "solver.xsph",
            format!("expected epsilon in [0, 1], found {}", s.xsph),
        ));
    }
    if let Some(v) = s.max_speed {
        positive(d, "solver.max_speed", v, "m/s")?;
    }
    if let Some(o) = &s.lattice_origin {
        vector::<D>(d, "solver.lattice_origin", o)?;
    }
    let f = &deck.fluid;
    positive(d, "fluid.density", f.density, "kg/m^3")?;
    let mass = f.density * dp.powi(D as i32);
    if !(mass.is_finite() && mass > 0.0) {
        return Err(d.invalid(
            "solver.dp",
            format!("the particle mass density * dp^{D} = {} kg/m^3 * ({dp} m)^{D} = {mass} kg is not a usable mass", f.density),
        ));
    }
    if let Some(mu) = f.viscosity {
        non_negative(d, "fluid.viscosity", mu, "Pa s")?;
    }
    viscosity_law(d)?;
    start_up_ramp(d, &sph::ArtificialViscosity::new(0.0, 0.0))?;
    non_negative(
        d,
        "fluid.artificial_viscosity.alpha",
        f.artificial_viscosity.alpha,
        "(dimensionless)",
    )?;
    non_negative(
        d,
        "fluid.artificial_viscosity.beta",
        f.artificial_viscosity.beta,
        "(dimensionless)",
    )?;
    if let Some(e) = &f.eos {
        positive(d, "fluid.eos.gamma", e.gamma, "(dimensionless)")?;
        positive(
            d,
            "fluid.eos.sound_speed_factor",
            e.sound_speed_factor,
            "(dimensionless)",
        )?;
        if !e.p0.is_finite() {
            return Err(d.invalid(
                "fluid.eos.p0",
                format!("expected a finite pressure in Pa, found {}", e.p0),
            ));
        }
    }

    if deck.region.is_empty() && deck.mould.is_none() {
        return Err(d.invalid(
            "region",
            "expected at least one [[region]] (or a [mould] to fill)",
        ));
    }
    let mut names = std::collections::HashMap::new();
    for (i, r) in deck.region.iter().enumerate() {
        let key = region_key(i, r);
        if r.name.trim().is_empty() {
            return Err(d.invalid(&format!("region[{i}].name"), "expected a non-empty name"));
        }
        if let Some(j) = names.insert(r.name.clone(), i) {
            return Err(d.invalid(
                &format!("{key}.name"),
                format!("region names must be unique: region[{j}] has the same name"),
            ));
        }
        r.shape
            .validate(D)
            .map_err(|e| d.invalid(&format!("{key}.shape{}", e.path), e.message))?;
        if let Some(v) = &r.velocity {
            vector::<D>(d, &format!("{key}.velocity"), v)?;
        }
        if let Some(h) = r.hydrostatic_surface {
            let key = format!("{key}.hydrostatic_surface");
            if !h.is_finite() {
                return Err(d.invalid(&key, format!("expected a finite level in m, found {h}")));
            }
            if r.kind != RegionKind::Fluid {
                return Err(d.invalid(&key, "only fluid regions start hydrostatic"));
            }
            if gravity.norm() == 0.0 {
                return Err(d.invalid(&key, "needs a non-zero case.gravity"));
            }
        }
    }
    if deck.mould.is_none() && !deck.region.iter().any(|r| r.kind == RegionKind::Fluid) {
        return Err(d.invalid("region", "expected at least one region of kind \"fluid\""));
    }

    let mut periodic_axes = [false; 3];
    for (i, p) in deck.boundaries.periodic.iter().enumerate() {
        let key = format!("boundaries.periodic[{i}]");
        let a = p.axis.index();
        if a >= D {
            return Err(d.invalid(
                &format!("{key}.axis"),
                format!("axis {:?} does not exist in {D}D", p.axis),
            ));
        }
        if std::mem::replace(&mut periodic_axes[a], true) {
            return Err(d.invalid(
                &format!("{key}.axis"),
                format!("axis {:?} is periodic twice", p.axis),
            ));
        }
        if !(p.min.is_finite() && p.max.is_finite() && p.max > p.min && (p.max - p.min).is_finite())
        {
            return Err(d.invalid(
                &key,
                format!(
                    "expected finite min < max in m, found {} and {}",
                    p.min, p.max
                ),
            ));
        }
        if p.max - p.min < 4.0 * h {
            return Err(d.invalid(
                &key,
                format!(
                    "period {} m is shorter than two kernel supports (4 h = {} m)",
                    p.max - p.min,
                    4.0 * h
                ),
            ));
        }
    }
    for (i, m) in deck.boundaries.mirror.iter().enumerate() {
        let key = format!("boundaries.mirror[{i}]");
        let a = m.axis.index();
        if a >= D {
            return Err(d.invalid(
                &format!("{key}.axis"),
                format!("axis {:?} does not exist in {D}D", m.axis),
            ));
        }
        if periodic_axes[a] {
            return Err(d.invalid(
                &format!("{key}.axis"),
                format!("axis {:?} is already periodic", m.axis),
            ));
        }
        if !m.position.is_finite() {
            return Err(d.invalid(
                &format!("{key}.position"),
                format!("expected a finite position in m, found {}", m.position),
            ));
        }
    }
    if let Some(dom) = &deck.boundaries.domain {
        let lo = vector::<D>(d, "boundaries.domain.min", &dom.min)?;
        let hi = vector::<D>(d, "boundaries.domain.max", &dom.max)?;
        if (0..D).any(|i| hi[i] <= lo[i]) {
            return Err(d.invalid(
                "boundaries.domain",
                format!(
                    "expected max > min on every axis, found min = {:?}, max = {:?}",
                    dom.min, dom.max
                ),
            ));
        }
    }
    // Output keys are checked with the rest of the scalars, before any lattice is built.
    output_settings(d)?;
    Ok(gravity)
}

/// The EOS with the deck's tension limit `fluid.eos.min_pressure` (Pa), if any.
fn with_tension_limit(
    d: &LoadedDeck,
    eos: Murnaghan,
    e: &crate::deck::EosSection,
) -> Result<Murnaghan, DeckError> {
    match e.min_pressure {
        None => Ok(eos),
        Some(m) => eos.with_min_pressure(m).map_err(|_| {
            d.invalid(
                "fluid.eos.min_pressure",
                format!(
                    "expected a pressure in Pa at most p0 = {} Pa, found {m}",
                    e.p0
                ),
            )
        }),
    }
}

/// `[fluid.eos]`, which every SPH run needs (Darcy decks may leave it out).
pub(crate) fn eos_section(d: &LoadedDeck) -> Result<&crate::deck::EosSection, DeckError> {
    d.deck.fluid.eos.as_ref().ok_or_else(|| {
        d.invalid(
            "fluid.eos",
            "required key is missing: an SPH run needs the Murnaghan equation of state (gamma and one of bulk_modulus, sound_speed, max_velocity, max_pressure; see docs/deck.md); only Darcy decks may leave it out",
        )
    })
}

/// The bulk modulus B (Pa) of the Murnaghan EOS (eq 15) from the one key that fixes it.
fn bulk_modulus<const D: usize>(
    d: &LoadedDeck,
    gravity: SVector<f64, D>,
) -> Result<f64, DeckError> {
    let f = &d.deck.fluid;
    let e = eos_section(d)?;
    let given = [
        e.bulk_modulus.is_some(),
        e.sound_speed.is_some(),
        e.max_velocity.is_some(),
        e.max_pressure.is_some(),
    ]
    .iter()
    .filter(|x| **x)
    .count();
    if given != 1 {
        return Err(d.invalid(
            "fluid.eos",
            format!("expected exactly one of bulk_modulus (Pa), sound_speed (m/s), max_velocity (m/s or \"auto\") or max_pressure (Pa), found {given}"),
        ));
    }
    let rho0 = f.density;
    let (b, key) = if let Some(b) = e.bulk_modulus {
        positive(d, "fluid.eos.bulk_modulus", b, "Pa")?;
        (b, "fluid.eos.bulk_modulus")
    } else if let Some(c) = e.sound_speed {
        positive(d, "fluid.eos.sound_speed", c, "m/s")?;
        (rho0 * c * c / e.gamma, "fluid.eos.sound_speed")
    } else if let Some(p) = e.max_pressure {
        positive(d, "fluid.eos.max_pressure", p, "Pa")?;
        let dv = e.density_variation;
        if !(dv.is_finite() && dv > 0.0 && dv < 1.0) {
            return Err(d.invalid(
                "fluid.eos.density_variation",
                format!("expected a fraction in (0, 1), found {dv}"),
            ));
        }
        (
            p / ((1.0 + dv).powf(e.gamma) - 1.0),
            "fluid.eos.max_pressure",
        )
    } else {
        let vmax = match &e.max_velocity {
            Some(MaxVelocity::Value(v)) => {
                positive(d, "fluid.eos.max_velocity", *v, "m/s")?;
                *v
            }
            Some(MaxVelocity::Auto(s)) if s == "auto" => auto_max_velocity::<D>(d, gravity)?,
            other => {
                return Err(d.invalid(
                    "fluid.eos.max_velocity",
                    format!("expected a speed in m/s or \"auto\", found {other:?}"),
                ))
            }
        };
        let c = e.sound_speed_factor * vmax;
        (rho0 * c * c / e.gamma, "fluid.eos.max_velocity")
    };
    if !(b.is_finite() && b > 0.0) {
        return Err(d.invalid(key, format!("gives the bulk modulus B = {b} Pa (with density {rho0} kg/m^3, gamma {}), expected a finite B > 0", e.gamma)));
    }
    Ok(b)
}

/// The solver configuration of a particle deck (everything but porous media and inlets).
fn make_config<const D: usize>(
    d: &LoadedDeck,
    eos: Murnaghan,
    gravity: SVector<f64, D>,
) -> Result<SphConfig<D>, DeckError> {
    let deck = &d.deck;
    let s = &deck.solver;
    let f = &deck.fluid;
    let mut config = SphConfig::<D>::new(eos);
    config.kernel = match s.kernel {
        KernelName::CubicSpline => KernelKind::CubicSpline,
        KernelName::WendlandC2 => KernelKind::WendlandC2,
    };
    config.viscosity = viscosity_law(d)?;
    config.artificial_viscosity =
        sph::ArtificialViscosity::new(f.artificial_viscosity.alpha, f.artificial_viscosity.beta);
    config.start_up = start_up_ramp(d, &config.artificial_viscosity)?;
    config.xsph_epsilon = s.xsph;
    config.gravity = gravity;
    config.cfl_factor = s.cfl;
    config.viscous_factor = s.viscous_factor;
    config.force_factor = s.force_factor;
    config.max_dt = s.max_dt;
    config.variable_smoothing_length = s.variable_h;
    config.kernel_gradient_correction = s.kernel_gradient_correction;
    config.continuity_correction = s.continuity_correction;
    config.pressure_gradient_correction = s.pressure_gradient_correction;
    config.wall_lattice_volume = s.wall_lattice_volume;
    config.wall_guard = s.wall_guard;
    config.wall_guard_velocity = s.wall_guard_velocity;
    config.continuity_wall_mirror = s.continuity_wall_mirror;
    config.xsph_continuity = s.xsph_continuity;
    config.reorder_interval = s.reorder_interval as u64;
    if let Some(v) = s.max_speed {
        config.max_speed = v;
    }
    for p in &deck.boundaries.periodic {
        config.periodic[p.axis.index()] = Some((p.min, p.max));
    }
    for m in &deck.boundaries.mirror {
        let a = m.axis.index();
        let mut point = SVector::<f64, D>::zeros();
        point[a] = m.position;
        let mut normal = SVector::<f64, D>::zeros();
        normal[a] = if m.fluid_side == Side::Above {
            1.0
        } else {
            -1.0
        };
        config
            .mirror_planes
            .push(sph::MirrorPlane { point, normal });
    }
    if let Some(dom) = &deck.boundaries.domain {
        let lo = vector::<D>(d, "boundaries.domain.min", &dom.min)?;
        let hi = vector::<D>(d, "boundaries.domain.max", &dom.max)?;
        config.domain = Some((lo, hi));
    }

    Ok(config)
}

fn build_sph<const D: usize>(
    d: &LoadedDeck,
    opts: &BuildOptions,
) -> Result<SphScene<D>, DeckError> {
    let deck = &d.deck;
    let s = &deck.solver;
    let f = &deck.fluid;
    if f.momentum == crate::deck::MomentumForm::Darcy {
        return Err(d.invalid(
            "fluid.momentum",
            "\"darcy\" (eq 3: the viscosity acts through the preforms' drag only) needs a [mould] filling deck with preforms; found a [[region]] deck, which has no drag: remove the key or use \"brinkman\"",
        ));
    }
    let gravity = check_scalars::<D>(d)?;
    let dp = s.dp.unwrap_or(f64::NAN);
    let h = s.h_factor * dp;
    let rho0 = f.density;
    let e = eos_section(d)?;
    let b = bulk_modulus::<D>(d, gravity)?;
    let eos = Murnaghan::new(rho0, e.p0, b, e.gamma)
        .map_err(|err| d.invalid("fluid.eos", err.to_string()))?;
    let eos = with_tension_limit(d, eos, e)?;

    // Lattice: size it before allocating anything.
    let origin = match &s.lattice_origin {
        Some(o) => vector::<D>(d, "solver.lattice_origin", o)?,
        None => SVector::<f64, D>::zeros(),
    };
    let (lo, hi) = regions_bounding_box(&deck.region, D);
    let lattice = Lattice::<D>::new(origin, dp, &lo, &hi).map_err(|axis| {
        d.invalid(
            if s.lattice_origin.is_some() { "solver.lattice_origin" } else { "solver.dp" },
            format!(
                "the lattice index overflows on axis {axis}: the regions span {} to {} m, the lattice origin is {} m and the spacing {dp} m (at most {MAX_LATTICE_INDEX:e} steps)",
                lo[axis], hi[axis], origin[axis]
            ),
        )
    })?;
    if lattice.points.is_nan() || lattice.points > MAX_LATTICE_POINTS {
        return Err(d.invalid(
            "solver.dp",
            format!(
                "spacing {dp} m gives about {:.3e} lattice points over the regions' bounding box, more than the {MAX_LATTICE_POINTS:.0e} any deck may ask for (even with --force)",
                lattice.points
            ),
        ));
    }
    let bytes = Particles::<D>::bytes_per_particle() as f64;
    let mut exact_count = None;
    if let (Some(limit), false) = (opts.memory_limit_bytes, opts.force) {
        if lattice.points * bytes > limit as f64 {
            // The bounding box over-counts (tanks, CSG): count exactly, still without allocating.
            let mut n = 0usize;
            lattice.for_each(|p| {
                if owner(d, p)?.is_some() {
                    n += 1;
                }
                Ok::<(), DeckError>(())
            })?;
            if n as f64 * bytes > limit as f64 {
                return Err(d.invalid(
                    "solver.dp",
                    format!(
                        "spacing {dp} m gives {n} particles, about {:.3} GiB at {bytes} B/particle, more than the memory limit of {:.3} GiB: coarsen solver.dp, or pass --force to run anyway",
                        n as f64 * bytes / GIB,
                        limit as f64 / GIB,
                    ),
                ));
            }
            exact_count = Some(n);
        }
    }

    let mut particles = match exact_count {
        Some(n) => Particles::<D>::with_capacity(n),
        None => Particles::<D>::new(),
    };
    let mut counts = vec![0usize; deck.region.len()];
    let gdir = if gravity.norm() > 0.0 {
        gravity / gravity.norm()
    } else {
        gravity
    };
    lattice.for_each(|point| {
        let Some(ri) = owner(d, point)? else {
            return Ok(());
        };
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
                if !(rho.is_finite() && rho > 0.0) {
                    return Err(d.invalid(
                        &format!("{}.hydrostatic_surface", region_key(ri, r)),
                        format!("the hydrostatic density at {point:?} m is {rho} kg/m^3: the surface level is too far from the region"),
                    ));
                }
                (ParticleKind::Fluid, rho)
            }
        };
        let mass = density * dp.powi(D as i32);
        particles.push(kind, x, v, density, mass, h);
        counts[ri] += 1;
        Ok(())
    })?;
    if let Some((i, r)) = deck
        .region
        .iter()
        .enumerate()
        .find(|(i, _)| counts[*i] == 0)
    {
        return Err(d.invalid(
            &format!("{}.shape", region_key(i, r)),
            format!("no lattice point at spacing solver.dp = {dp} m falls inside this region (or all are taken by regions of higher priority): the shape is thinner than dp or outside the lattice"),
        ));
    }

    let config = make_config::<D>(d, eos, gravity)?;

    let output = output_settings(d)?;

    Ok(SphScene {
        name: deck.case.name.clone(),
        particles,
        config,
        end_time: deck.case.end_time,
        output,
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
        filling: None,
    })
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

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
    let v = (2.0 * g * (hi - lo)).sqrt();
    if !(v.is_finite() && v > 0.0) {
        return Err(d.invalid(
            "fluid.eos.max_velocity",
            format!("\"auto\" gives the free-fall speed sqrt(2 |g| H) = {v} m/s over a fluid height H = {} m: give a speed in m/s", hi - lo),
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const DECK: &str = r#"
[case]
name = "t"
dimension = 2
end_time = 1.0
[solver]
dp = 0.01
[fluid]
density = 1000.0
[fluid.eos]
sound_speed = 20.0
[[region]]
name = "water"
kind = "fluid"
shape = { type = "box", min = [0.0, 0.0], max = [0.1, 0.1] }
"#;

    fn err(text: &str, opts: &BuildOptions) -> String {
        let d = crate::parse(Path::new("t.toml"), text, &[]).unwrap();
        match build_with(&d, opts) {
            Ok(_) => panic!("expected an error for\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    fn no_limit() -> BuildOptions {
        BuildOptions::default()
    }

    fn sph2(text: &str) -> SphScene<2> {
        let d = crate::parse(Path::new("t.toml"), text, &[]).unwrap();
        match build_with(&d, &no_limit()).unwrap() {
            Scene::Sph2(s) => s,
            _ => panic!("2D SPH"),
        }
    }

    /// `fluid.momentum = "darcy"` (eq 3): no viscous stress, the drag keeps the deck's mu; a
    /// `[[region]]` deck (no drag) refuses it, naming the key.
    #[test]
    fn darcy_momentum_drops_the_viscous_stress_and_keeps_the_drag_viscosity() {
        let text = include_str!("../../../cases/paper_5_1_isotropic.toml");
        let build = |set: &[String]| {
            let d = crate::parse(Path::new("5_1.toml"), text, set).unwrap();
            match build_with(&d, &no_limit()).unwrap() {
                Scene::Sph2(s) => s.config,
                _ => panic!("2D SPH"),
            }
        };
        let brinkman = build(&[]);
        assert!(matches!(brinkman.viscosity, sph::Viscosity::Newtonian { mu } if mu == 0.001));
        assert_eq!(brinkman.drag_mu(), 0.001);
        let darcy = build(&["fluid.momentum=\"darcy\"".to_string()]);
        assert!(matches!(darcy.viscosity, sph::Viscosity::Inviscid));
        assert_eq!(darcy.drag_mu(), 0.001);
        let e = err(
            &DECK.replace("density = 1000.0", "density = 1000.0\nmomentum = \"darcy\""),
            &no_limit(),
        );
        assert!(e.contains("fluid.momentum") && e.contains("[mould]"), "{e}");
        let d = crate::parse(
            Path::new("t.toml"),
            &DECK.replace(
                "density = 1000.0",
                "density = 1000.0\nmomentum = \"stokes\"",
            ),
            &[],
        );
        let Err(e) = d else {
            panic!("an unknown momentum form is an error")
        };
        let e = e.to_string();
        assert!(e.contains("momentum") || e.contains("stokes"), "{e}");
    }

    #[test]
    fn rheology_keys_map_to_the_laws_and_the_ramp() {
        let carreau = DECK.replace(
            "density = 1000.0",
            "density = 1000.0\nrheology = { model = \"carreau\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, alpha = 2.0, beta = 0.3 }",
        );
        let s = sph2(&carreau);
        assert_eq!(
            s.config.viscosity,
            sph::Viscosity::Carreau(sph::Carreau {
                mu_0: 2.0,
                mu_inf: 0.1,
                xi: 0.5,
                alpha: 2.0,
                beta: 0.3
            })
        );
        assert_eq!(s.config.start_up, None);
        let ramped = carreau.replace(
            "dp = 0.01",
            "dp = 0.01\nstart_up = { duration = 0.2, artificial_viscosity = { alpha = 1.0, beta = 0.5 } }",
        );
        let s = sph2(&ramped);
        let r = s.config.start_up.expect("ramp");
        assert_eq!(r.duration, 0.2);
        assert_eq!(r.initial_artificial_viscosity.alpha, 1.0);
        assert_eq!(r.initial_artificial_viscosity.beta, 0.5);
        let power = DECK.replace(
            "density = 1000.0",
            "density = 1000.0\nrheology = { model = \"power_law\", consistency = 0.3, n = 0.6, mu_max = 5.0 }",
        );
        assert_eq!(
            sph2(&power).config.viscosity,
            sph::Viscosity::PowerLaw(sph::PowerLaw {
                consistency: 0.3,
                n: 0.6,
                mu_max: 5.0
            })
        );
        let cross = DECK.replace(
            "density = 1000.0",
            "density = 1000.0\nrheology = { model = \"cross\", mu_0 = 2.0, mu_inf = 0.0, xi = 1.0, m = 0.8 }",
        );
        assert!(matches!(
            sph2(&cross).config.viscosity,
            sph::Viscosity::Cross(_)
        ));
        let newt = DECK.replace(
            "density = 1000.0",
            "density = 1000.0\nrheology = { model = \"newtonian\", mu = 0.01 }",
        );
        assert_eq!(
            sph2(&newt).config.viscosity,
            sph::Viscosity::Newtonian { mu: 0.01 }
        );
    }

    #[test]
    fn bad_rheology_keys_are_errors_naming_the_key() {
        let with = |r: &str| DECK.replace("density = 1000.0", &format!("density = 1000.0\n{r}"));
        for (text, needle) in [
            (
                with("viscosity = 0.1\nrheology = { model = \"newtonian\", mu = 0.1 }"),
                "fluid.viscosity: give either",
            ),
            (
                with("rheology = { model = \"carreau\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, alpha = 2.0 }"),
                "fluid.rheology.beta: required key is missing for model \"carreau\"",
            ),
            (
                with("rheology = { model = \"cross\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, m = 1.0, n = 1.0 }"),
                "fluid.rheology.n: not a parameter of model \"cross\"",
            ),
            (
                with("rheology = { model = \"carreau\", mu_0 = 1.0, mu_inf = 2.0, xi = 0.5, alpha = 2.0, beta = 0.3 }"),
                "fluid.rheology: invalid SPH configuration: Carreau mu_inf must be in",
            ),
            (
                with("rheology = { model = \"power_law\", consistency = 1.0, n = 0.5, mu_max = -1.0 }"),
                "fluid.rheology: invalid SPH configuration: power-law mu_max",
            ),
            (
                with("rheology = { model = \"bingham\", mu = 1.0 }"),
                "fluid.rheology.model",
            ),
            (
                with("rheology = { model = \"newtonian\", mu = 1.0, tau_y = 2.0 }"),
                "fluid.rheology.tau_y: unknown key",
            ),
            (
                DECK.replace("dp = 0.01", "dp = 0.01\nstart_up = { duration = -1.0 }"),
                "solver.start_up.duration: expected a positive value in s",
            ),
            (
                DECK.replace(
                    "dp = 0.01",
                    "dp = 0.01\nstart_up = { duration = 1.0, artificial_viscosity = { alpha = -1.0, beta = 0.0 } }",
                ),
                "solver.start_up.artificial_viscosity.alpha: expected a value >= 0",
            ),
            (
                DECK.replace("dp = 0.01", "dp = 0.01\nstart_up = 1.0"),
                "solver.start_up: invalid type",
            ),
        ] {
            let e = match crate::parse(Path::new("t.toml"), &text, &[]) {
                Err(e) => e.to_string(),
                Ok(_) => err(&text, &no_limit()),
            };
            assert!(e.contains(needle), "{e:?} should contain {needle:?}");
            assert!(e.starts_with("t.toml"), "{e}");
        }
    }

    #[test]
    fn valid_deck_builds_and_counts() {
        let d = crate::parse(Path::new("t.toml"), DECK, &[]).unwrap();
        let Scene::Sph2(s) = build_with(&d, &no_limit()).unwrap() else {
            panic!("2D")
        };
        assert_eq!(s.particles.len(), 100);
        // The bounding-box lattice is an upper bound: 12 candidate points per axis for 10 inside.
        assert_eq!(lattice_point_estimate(&d), 12.0 * 12.0);
    }

    #[test]
    fn kernel_gradient_correction_key_reaches_the_solver() {
        for (set, on) in [
            (None, false),
            (Some("solver.kernel_gradient_correction=true"), true),
        ] {
            let sets: Vec<String> = set.into_iter().map(String::from).collect();
            let d = crate::parse(Path::new("t.toml"), DECK, &sets).unwrap();
            let Scene::Sph2(s) = build_with(&d, &no_limit()).unwrap() else {
                panic!("2D")
            };
            assert_eq!(s.config.kernel_gradient_correction, on);
        }
    }

    #[test]
    fn memory_limit_refuses_before_allocating_unless_forced() {
        let text = DECK.replace("dp = 0.01", "dp = 0.001");
        // 1e4 particles; a limit of 1 kB refuses them, naming the key and --force.
        let tight = BuildOptions {
            force: false,
            memory_limit_bytes: Some(1000),
        };
        let e = err(&text, &tight);
        assert!(
            e.contains("solver.dp") && e.contains("--force") && e.contains("10000 particles"),
            "{e}"
        );
        let d = crate::parse(Path::new("t.toml"), &text, &[]).unwrap();
        let forced = BuildOptions {
            force: true,
            ..tight
        };
        let Scene::Sph2(s) = build_with(&d, &forced).unwrap() else {
            panic!("2D")
        };
        assert_eq!(s.particles.len(), 10000);
        // Loose bounding box (a tank), tight count: the exact count decides.
        let bpp = Particles::<2>::bytes_per_particle() as u64;
        let just_enough = BuildOptions {
            force: false,
            memory_limit_bytes: Some(10000 * bpp),
        };
        let with_far_wall = format!(
            "{text}\n[[region]]\nname = \"far\"\nkind = \"wall\"\nshape = {{ type = \"box\", min = [0.5, 0.5], max = [0.501, 0.501] }}\n"
        );
        let d = crate::parse(Path::new("t.toml"), &with_far_wall, &[]).unwrap();
        assert!(lattice_point_estimate(&d) * bpp as f64 > (10000 * bpp) as f64);
        let e = build_with(&d, &just_enough).err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("10001 particles"));
        let enough = BuildOptions {
            memory_limit_bytes: Some(10001 * bpp),
            ..just_enough
        };
        assert!(build_with(&d, &enough).is_ok());
    }

    #[test]
    fn huge_lattice_is_refused_even_with_force() {
        let forced = BuildOptions {
            force: true,
            memory_limit_bytes: None,
        };
        for dp in ["1e-7", "1e-300", "5e-324"] {
            let e = err(&DECK.replace("dp = 0.01", &format!("dp = {dp}")), &forced);
            assert!(e.contains("t.toml") && e.contains("solver.dp"), "{e}");
        }
        let far = DECK.replace("max = [0.1, 0.1]", "max = [1e300, 0.1]");
        let e = err(&far, &forced);
        assert!(e.contains("solver.dp") && e.contains("lattice"), "{e}");
        let origin = DECK.replace("dp = 0.01", "dp = 0.01\nlattice_origin = [1e300, 0.0]");
        let e = err(&origin, &forced);
        assert!(e.contains("solver.lattice_origin"), "{e}");
    }

    #[test]
    fn overflowing_products_are_errors() {
        // h = h_factor dp overflows; mass = rho dp^D underflows / overflows.
        let e = err(
            &DECK.replace("dp = 0.01", "dp = 1e300\nh_factor = 1e10"),
            &no_limit(),
        );
        assert!(e.contains("solver.h_factor"), "{e}");
        let e = err(&DECK.replace("dp = 0.01", "dp = 1e200"), &no_limit());
        assert!(e.contains("solver.dp") && e.contains("mass"), "{e}");
        let e = err(
            &DECK.replace("density = 1000.0", "density = 1e308"),
            &no_limit(),
        );
        assert!(
            e.contains("fluid.eos.sound_speed") && e.contains("bulk modulus"),
            "{e}"
        );
        let e = err(
            &DECK.replace("end_time = 1.0", "end_time = 1.0\ngravity = [1e200, 1e200]"),
            &no_limit(),
        );
        assert!(e.contains("case.gravity"), "{e}");
    }

    #[test]
    fn missing_dp_says_missing() {
        let e = err(&DECK.replace("dp = 0.01", ""), &no_limit());
        assert!(e.contains("solver.dp") && e.contains("missing"), "{e}");
    }

    #[test]
    fn factors_above_one_are_errors_naming_the_key() {
        for key in ["cfl", "viscous_factor", "force_factor"] {
            let e = err(
                &DECK.replace("dp = 0.01", &format!("dp = 0.01\n{key} = 1.5")),
                &no_limit(),
            );
            assert!(e.contains(&format!("solver.{key}")), "{e}");
        }
    }

    #[test]
    fn equal_priority_overlap_names_both_regions() {
        let text = format!("{DECK}\n[[region]]\nname = \"w\"\nkind = \"wall\"\npriority = 0\nshape = {{ type = \"box\", min = [0.05, 0.05], max = [0.2, 0.2] }}\n");
        let e = err(&text, &no_limit());
        assert!(
            e.contains("region[1] (w)")
                && e.contains("region[0] (water)")
                && e.contains("priority"),
            "{e}"
        );
    }

    #[test]
    fn region_without_particles_is_an_error() {
        let text = format!("{DECK}\n[[region]]\nname = \"thin\"\nkind = \"wall\"\nshape = {{ type = \"box\", min = [0.5, 0.5], max = [0.501, 0.501] }}\n");
        let e = err(&text, &no_limit());
        assert!(
            e.contains("region[1] (thin).shape") && e.contains("no lattice point"),
            "{e}"
        );
    }

    #[test]
    fn shape_errors_name_the_nested_key() {
        let text = DECK.replace(
            "shape = { type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }",
            "shape = { type = \"difference\", base = { type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }, minus = [ { type = \"circle\", center = [0.0, 0.0], radius = -1.0 } ] }",
        );
        let e = err(&text, &no_limit());
        assert!(e.contains("region[0] (water).shape.minus[0].radius"), "{e}");
    }

    #[test]
    fn hydrostatic_level_far_away_is_an_error() {
        let text = DECK
            .replace("end_time = 1.0", "end_time = 1.0\ngravity = [0.0, -9.81]")
            .replace(
                "kind = \"fluid\"",
                "kind = \"fluid\"\nhydrostatic_surface = 1e306",
            );
        let e = err(&text, &no_limit());
        assert!(e.contains("hydrostatic_surface"), "{e}");
    }

    #[test]
    fn periodic_and_mirror_conflicts_are_errors() {
        let text = format!("{DECK}\n[boundaries]\nperiodic = [{{ axis = \"x\", min = 0.0, max = 0.1 }}, {{ axis = \"x\", min = 0.0, max = 0.1 }}]\n");
        assert!(err(&text, &no_limit()).contains("boundaries.periodic[1].axis"));
        let text = format!("{DECK}\n[boundaries]\nperiodic = [{{ axis = \"x\", min = 0.0, max = 0.1 }}]\nmirror = [{{ axis = \"x\", position = 0.0, fluid_side = \"above\" }}]\n");
        assert!(err(&text, &no_limit()).contains("boundaries.mirror[0].axis"));
    }

    #[test]
    fn unsafe_case_name_is_an_error() {
        for name in ["", "../up", "a/b", "nul\\u0000"] {
            let e = err(
                &DECK.replace("name = \"t\"", &format!("name = \"{name}\"")),
                &no_limit(),
            );
            assert!(e.contains("case.name"), "{e}");
        }
    }

    #[test]
    fn machine_options_have_a_limit_below_available_memory() {
        let o = BuildOptions::machine();
        assert!(!o.force);
        if let (Some(limit), Some(avail)) = (o.memory_limit_bytes, available_memory()) {
            assert!(limit < avail && limit as f64 >= 0.89 * avail as f64);
        }
    }
}
