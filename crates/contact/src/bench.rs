//! Throughput of the contact search and force assembly.

use std::time::Instant;

use fem::Mesh;
use nalgebra::SVector;

use crate::{ContactParameters, ContactSurface, PenaltyContact, PenaltyStiffness};

/// Times one contact evaluation on a 3D scene: the whole outer surface of a unit-square plate
/// (0.1 thick) of about `n_faces` outer faces, and `n_particles` particles in four layers of
/// spacing `s = 2 / sqrt(n_particles)` above its top, the first layer inside the contact
/// thickness `s` (about a quarter of the particles in contact), with the default (parallel,
/// mass-scaled) parameters. Returns `(active pairs, seconds of search (grid build and detection)
/// per evaluation, seconds of the whole evaluation (search and force assembly))`, averaged over
/// repeated evaluations lasting about 0.3 s; `(0, 0.0, 0.0)` if the scene cannot be built.
pub fn contact_bench(n_particles: usize, n_faces: usize) -> (usize, f64, f64) {
    if n_particles == 0 || n_faces == 0 {
        return (0, 0.0, 0.0);
    }
    let side = (((n_faces as f64) / 2.0).sqrt().round() as usize).max(1);
    let Ok(mesh) = Mesh::<3>::block([0.0; 3], [1.0, 1.0, 0.1], [side, side, 1]) else {
        return (0, 0.0, 0.0);
    };
    let spacing = 2.0 / (n_particles as f64).sqrt();
    let per_row = ((1.0 / spacing).floor() as usize).max(1);
    let mut positions = Vec::with_capacity(n_particles);
    'fill: for layer in 0..usize::MAX {
        for j in 0..per_row {
            for i in 0..per_row {
                if positions.len() == n_particles {
                    break 'fill;
                }
                positions.push(SVector::<f64, 3>::new(
                    (i as f64 + 0.5) * spacing,
                    (j as f64 + 0.5) * spacing,
                    0.1 + (layer as f64 + 0.5) * spacing,
                ));
            }
        }
    }
    let velocities = vec![SVector::<f64, 3>::new(0.0, 0.0, -0.1); n_particles];
    let masses = vec![1000.0 * spacing.powi(3); n_particles];
    let node_velocities = vec![SVector::<f64, 3>::zeros(); mesh.n_nodes()];
    let Ok(surface) = ContactSurface::outer(&mesh) else {
        return (0, 0.0, 0.0);
    };
    let params = ContactParameters::new(spacing, PenaltyStiffness::mass_scaled(1e-5));
    let Ok(mut contact) = PenaltyContact::new(surface, params) else {
        return (0, 0.0, 0.0);
    };
    let run = |contact: &mut PenaltyContact<3>| -> Option<(usize, f64, f64)> {
        let start = Instant::now();
        let pairs = contact
            .detect(
                &positions,
                &velocities,
                &masses,
                mesh.nodes(),
                &node_velocities,
            )
            .ok()?;
        let search = start.elapsed().as_secs_f64();
        let result = contact.assemble(pairs, &masses).ok()?;
        Some((result.active_pairs, search, start.elapsed().as_secs_f64()))
    };
    let Some(_) = run(&mut contact) else {
        return (0, 0.0, 0.0);
    };
    let (mut pairs, mut search, mut total, mut reps) = (0, 0.0, 0.0, 0usize);
    while reps < 3 || (total < 0.3 && reps < 1000) {
        let Some((p, s, t)) = run(&mut contact) else {
            return (0, 0.0, 0.0);
        };
        pairs = p;
        search += s;
        total += t;
        reps += 1;
    }
    (pairs, search / reps as f64, total / reps as f64)
}

#[cfg(test)]
mod tests {
    #[test]
    fn bench_runs_and_finds_the_first_layer() {
        let (pairs, search, total) = super::contact_bench(4000, 800);
        // 4 layers of 31 x 31 particles (spacing 2 / sqrt(4000)), only the first in contact
        assert_eq!(pairs, 31 * 31);
        assert!(search > 0.0 && total >= search);
        assert_eq!(super::contact_bench(0, 10), (0, 0.0, 0.0));
    }
}
