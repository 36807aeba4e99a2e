//! Verification cases for every physics capability of resinflow.
//!
//! Each case builds its scene through the physics crates' plain-data APIs, runs it and compares a
//! quantity with a reference (analytic solution, published table or the other solver). A case
//! returns one [`Row`] per compared quantity; `resinflow validate` prints them as a table and the
//! test suite asserts `passed` on the `--quick` versions.

mod contact_cases;
pub mod coupled_bench;
mod coupled_cases;
pub mod darcy_bench;
mod darcy_cases;
pub mod duct_bench;
mod fem_cases;
mod permeability_cases;
mod porous_cases;
mod rheology_cases;
pub mod sandwich_cases;
pub mod sph_bench;
mod sph_cases;
mod wall_cases;

/// How the error of a row is measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ErrorKind {
    /// |result - reference| / |reference| (a fraction; printed as percent).
    Relative,
    /// |result - reference| in the quantity's own unit (e.g. degrees, Pa).
    Absolute,
}

/// One compared quantity of a verification case.
#[derive(Debug, Clone)]
pub struct Row {
    /// Case name, e.g. `sph/poiseuille`.
    pub case: String,
    /// What is compared, with its unit, e.g. `L2 velocity error at t=0.1 s`.
    pub quantity: String,
    pub reference: f64,
    pub result: f64,
    /// The error as defined by `kind` (a fraction for relative errors).
    pub error: f64,
    pub kind: ErrorKind,
    /// Largest accepted `error`.
    pub tolerance: f64,
    /// Free-form extra information printed under the table (convergence order, dt, ...).
    pub note: String,
}

impl Row {
    /// Relative-error row: error = |result - reference| / |reference|.
    pub fn relative(
        case: &str,
        quantity: &str,
        reference: f64,
        result: f64,
        tolerance: f64,
    ) -> Row {
        let error = (result - reference).abs() / reference.abs().max(f64::MIN_POSITIVE);
        Row {
            case: case.into(),
            quantity: quantity.into(),
            reference,
            result,
            error,
            kind: ErrorKind::Relative,
            tolerance,
            note: String::new(),
        }
    }

    /// Absolute-error row: error = |result - reference|.
    pub fn absolute(
        case: &str,
        quantity: &str,
        reference: f64,
        result: f64,
        tolerance: f64,
    ) -> Row {
        Row {
            case: case.into(),
            quantity: quantity.into(),
            reference,
            result,
            error: (result - reference).abs(),
            kind: ErrorKind::Absolute,
            tolerance,
            note: String::new(),
        }
    }

    /// A row whose error is computed by the case itself (e.g. an L2 norm over a profile).
    pub fn with_error(
        case: &str,
        quantity: &str,
        reference: f64,
        result: f64,
        error: f64,
        kind: ErrorKind,
        tolerance: f64,
    ) -> Row {
        Row {
            case: case.into(),
            quantity: quantity.into(),
            reference,
            result,
            error,
            kind,
            tolerance,
            note: String::new(),
        }
    }

    pub fn note(mut self, note: impl Into<String>) -> Row {
        self.note = note.into();
        self
    }

    /// NaN errors never pass.
    pub fn passed(&self) -> bool {
        self.error.is_finite() && self.error <= self.tolerance
    }
}

/// A named verification case. `quick` selects the coarse version the test suite runs.
pub struct Case {
    pub name: &'static str,
    pub description: &'static str,
    pub run: fn(quick: bool) -> Vec<Row>,
}

/// Every verification case, in the order the table prints them.
pub fn all_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    cases.extend(sph_cases::cases());
    cases.extend(rheology_cases::cases());
    cases.extend(porous_cases::cases());
    cases.extend(darcy_cases::cases());
    cases.extend(fem_cases::cases());
    cases.extend(contact_cases::cases());
    cases.extend(coupled_cases::cases());
    cases.extend(sandwich_cases::cases());
    cases.extend(permeability_cases::cases());
    cases.extend(wall_cases::cases());
    cases
}

/// Cases whose name contains `filter` (all when `filter` is empty).
pub fn select(filter: &str) -> Vec<Case> {
    all_cases()
        .into_iter()
        .filter(|c| filter.is_empty() || c.name.contains(filter))
        .collect()
}

/// Runs `sim` until `t_end` (s), calling `observe(sim, dt)` after every step; returns the error of
/// the first failed step as a string.
pub(crate) fn run_until<const D: usize>(
    sim: &mut sph::Simulation<D>,
    t_end: f64,
    mut observe: impl FnMut(&sph::Simulation<D>, f64),
) -> Result<(), String> {
    while sim.time() < t_end {
        let info = sim.step().map_err(|e| e.to_string())?;
        observe(sim, info.dt);
    }
    Ok(())
}

/// The row of a case that could not run: NaN error, so it fails, with the reason in the note.
pub(crate) fn failed_row(case: &str, what: &str, err: String) -> Vec<Row> {
    vec![Row::with_error(
        case,
        what,
        0.0,
        f64::NAN,
        f64::NAN,
        ErrorKind::Absolute,
        0.0,
    )
    .note(err)]
}

/// Adds `layers` rows of wall particles filling the 2D rectangle `[x0, x1] x [y0, y1]` on a
/// lattice of spacing `dp` with nodes at `x0 + (i + 1/2) dp`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn wall_block_2d(
    p: &mut sph::Particles<2>,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    dp: f64,
    rho0: f64,
    h: f64,
    velocity: nalgebra::Vector2<f64>,
) {
    let nx = ((x1 - x0) / dp).round() as usize;
    let ny = ((y1 - y0) / dp).round() as usize;
    for j in 0..ny {
        for i in 0..nx {
            let x = nalgebra::Vector2::new(x0 + (i as f64 + 0.5) * dp, y0 + (j as f64 + 0.5) * dp);
            p.push(
                sph::ParticleKind::Wall,
                x,
                velocity,
                rho0,
                rho0 * dp * dp,
                h,
            );
        }
    }
}
