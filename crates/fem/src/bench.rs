//! Throughput of the explicit solver.

use std::time::Instant;

use nalgebra::SVector;

use crate::{FeModel, FeSolver, LinearElastic, Mesh, TimeCurve};

/// Runs a free-vibration problem on a cube of about `n_elements` hexahedra (side
/// `round(cbrt(n))` elements, steel-like material, bottom fixed, a ramped load on the top) for
/// enough steps to last roughly half a second, with the default (parallel) controls. Returns
/// `(elements, steps, wall_s, element_steps_per_s)`; `(0, 0, 0.0, 0.0)` if the problem could
/// not be built (n_elements = 0).
pub fn fem_bench(n_elements: usize) -> (usize, usize, f64, f64) {
    let side = ((n_elements as f64).cbrt().round() as usize).max(1);
    let build = || -> Result<FeSolver<3>, crate::FemError> {
        let mesh = Mesh::<3>::block([0.0; 3], [1.0; 3], [side; 3])?;
        let mut model = FeModel::new(mesh);
        model.add_part("all", LinearElastic::new(2.0e11, 0.3, 7800.0))?;
        model.fix("zmin", &[0, 1, 2])?;
        model.add_nodal_load(
            "zmax",
            SVector::<f64, 3>::new(1.0e3, 0.0, -1.0e3),
            TimeCurve::Ramp { duration: 1e-4 },
        )?;
        FeSolver::new(model)
    };
    if n_elements == 0 {
        return (0, 0, 0.0, 0.0);
    }
    let Ok(mut solver) = build() else {
        return (0, 0, 0.0, 0.0);
    };
    let elements = side * side * side;
    let dt = solver.stable_time_step();
    // warm-up and calibration
    let start = Instant::now();
    let mut steps = 0usize;
    while start.elapsed().as_secs_f64() < 0.05 || steps < 5 {
        if solver.step(dt).is_err() {
            return (elements, steps, start.elapsed().as_secs_f64(), 0.0);
        }
        steps += 1;
    }
    let per_step = start.elapsed().as_secs_f64() / steps as f64;
    let target = ((0.5 / per_step) as usize).clamp(5, 1_000_000);
    let start = Instant::now();
    for _ in 0..target {
        if solver.step(dt).is_err() {
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    (elements, target, wall, (elements * target) as f64 / wall)
}
