//! Throughput of the Darcy CV/FE filling solver: radial fills from a central hole at constant
//! pressure, on a radial-structured or an unstructured triangle mesh of a chosen size.
//!
//! Cost model: each step factorises the pressure system of the filled region (faer supernodal
//! Cholesky, AMD ordering; O(n^1.5) in 2D for n filled nodes) and solves it once. On the
//! radial-structured disc each ring of nodes fills within the fill tolerance at the same
//! instant, so a fill takes `n_radial ~ sqrt(N)` steps: total cost ~ N^2 (measured in the
//! report). On an unstructured mesh the classic one-CV-per-step rule needs ~N steps; the
//! Courant-limited step (`front_courant` c) brings this back to ~ sqrt(N) / c steps.

use std::f64::consts::PI;
use std::time::Instant;

use darcy::{
    circle, disc_with_hole, isotropic, polygon_with_holes, DarcyError, DarcyProblem, DarcySolver,
    ElementKind, Inlet, InletCondition, Mesh, Vent,
};

/// Timings and counts of one benchmark fill.
#[derive(Debug, Clone, PartialEq)]
pub struct DarcyBenchReport {
    /// Mesh kind: "structured" or "unstructured".
    pub mesh: String,
    pub nodes: usize,
    pub elements: usize,
    /// `front_courant` used (0 = classic one-CV-per-step).
    pub front_courant: f64,
    /// Time steps of the fill.
    pub steps: usize,
    /// Wall time to build the mesh, s.
    pub mesh_seconds: f64,
    /// Wall time of `DarcySolver::new` + the whole fill, s.
    pub wall_seconds: f64,
    /// Pressure solves.
    pub solves: usize,
    /// Cholesky factorisations.
    pub factorizations: usize,
    /// Solves that reused a factorisation.
    pub factorization_reuses: usize,
    /// Total / mean wall time of the pressure solves, s.
    pub total_solve_seconds: f64,
    pub mean_solve_seconds: f64,
    /// Largest number of unknowns of one solve.
    pub max_unknowns: usize,
    /// Relative error of the rim fill time against the analytic radial solution.
    pub fill_time_error: f64,
    /// Set when the run failed (then the figures are NaN / 0).
    pub error: Option<String>,
}

const K: f64 = 1e-10;
const PHI: f64 = 0.5;
const MU: f64 = 0.1;
const DP: f64 = 1e5;
const R0: f64 = 0.01;
const R1: f64 = 0.2;
const B: f64 = 0.005;

/// Radial fill on a radial-structured triangle disc of about `target_nodes` nodes
/// (`n_theta = 4 n_radial`), classic stepping (each ring fills in one step).
pub fn radial_fill_bench(target_nodes: usize) -> DarcyBenchReport {
    let n_radial = ((target_nodes as f64 / 4.0).sqrt().round() as usize).max(2);
    let t = Instant::now();
    let mesh = disc_with_hole(R0, R1, n_radial, 4 * n_radial, 1.0, ElementKind::Tri3, B);
    let mesh_seconds = t.elapsed().as_secs_f64();
    run(
        "structured",
        mesh.map(|m| (m, "inner", "outer")),
        mesh_seconds,
        0.0,
    )
}

/// Radial fill on an unstructured (constrained Delaunay) triangle disc of about
/// `target_nodes` nodes with the given `front_courant`.
pub fn unstructured_radial_fill_bench(target_nodes: usize, front_courant: f64) -> DarcyBenchReport {
    // Mean triangle area ~ 0.64 max_area for the refined mesh (measured); triangles ~ 2 nodes.
    let area = PI * (R1 * R1 - R0 * R0);
    let max_area = area / (2.0 * target_nodes.max(10) as f64) / 0.64;
    let t = Instant::now();
    let n_outline = ((2.0 * PI * R1 / max_area.sqrt()) as usize).clamp(24, 4000);
    let n_hole = ((2.0 * PI * R0 / max_area.sqrt()) as usize).clamp(12, 400);
    let mesh = polygon_with_holes(
        &circle([0.0, 0.0], R1, n_outline),
        &[circle([0.0, 0.0], R0, n_hole)],
        max_area,
        B,
    );
    let mesh_seconds = t.elapsed().as_secs_f64();
    run(
        "unstructured",
        mesh.map(|m| (m, "hole0", "outer")),
        mesh_seconds,
        front_courant,
    )
}

fn run(
    kind: &str,
    mesh: Result<(Mesh, &str, &str), DarcyError>,
    mesh_seconds: f64,
    front_courant: f64,
) -> DarcyBenchReport {
    let mut report = DarcyBenchReport {
        mesh: kind.into(),
        nodes: 0,
        elements: 0,
        front_courant,
        steps: 0,
        mesh_seconds,
        wall_seconds: f64::NAN,
        solves: 0,
        factorizations: 0,
        factorization_reuses: 0,
        total_solve_seconds: f64::NAN,
        mean_solve_seconds: f64::NAN,
        max_unknowns: 0,
        fill_time_error: f64::NAN,
        error: None,
    };
    let result = (|| -> Result<(), DarcyError> {
        let (mesh, inlet, vent) = mesh?;
        report.nodes = mesh.node_count();
        report.elements = mesh.element_count();
        let inner = mesh.node_set(inlet)?.to_vec();
        let outer = mesh.node_set(vent)?.to_vec();
        let mut p = DarcyProblem::uniform(mesh, isotropic(K), PHI, MU);
        p.inlets
            .push(Inlet::new("hole", inner, InletCondition::Pressure(DP)));
        p.vents.push(Vent {
            name: "rim".into(),
            nodes: outer,
            pressure: 0.0,
        });
        p.front_courant = front_courant;
        let t = Instant::now();
        let mut s = DarcySolver::new(p)?;
        let steps = s.run()?;
        report.wall_seconds = t.elapsed().as_secs_f64();
        let st = s.solve_stats();
        report.steps = steps.len();
        report.solves = st.solves;
        report.factorizations = st.factorizations;
        report.factorization_reuses = st.factorization_reuses;
        report.total_solve_seconds = st.total_seconds;
        report.mean_solve_seconds = st.mean_seconds();
        report.max_unknowns = st.max_unknowns;
        let t_ref =
            PHI * MU / (4.0 * K * DP) * (2.0 * R1 * R1 * (R1 / R0).ln() - R1 * R1 + R0 * R0);
        let t_fill = s
            .fill_time()
            .iter()
            .cloned()
            .filter(|t| t.is_finite())
            .fold(0.0, f64::max);
        report.fill_time_error = (t_fill - t_ref) / t_ref;
        Ok(())
    })();
    if let Err(e) = result {
        report.error = Some(e.to_string());
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_benchmarks_run_and_are_accurate() {
        let r = radial_fill_bench(2000);
        assert!(r.error.is_none(), "{:?}", r.error);
        assert!(r.steps <= 30 && r.fill_time_error.abs() < 0.02, "{r:?}");
        let u = unstructured_radial_fill_bench(2000, 0.5);
        assert!(u.error.is_none(), "{:?}", u.error);
        assert!(
            u.fill_time_error.abs() < 0.02 && u.steps < u.nodes / 4,
            "{u:?}"
        );
    }
}
