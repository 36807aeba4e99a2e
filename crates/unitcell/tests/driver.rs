//! Driver behaviour: flow-rate control, tensor assembly, warnings, imported geometry.

use unitcell::{
    build_cell, run_permeability, run_permeability_tensor, Arrangement, CellSpec, Drive, Obstacle,
    PermeabilityOptions, TriangleMesh, VoxelImage,
};

fn square(vf: f64, n: usize) -> CellSpec {
    CellSpec::cylinder_array_2d(Arrangement::Square, vf, 1.0, n, 1.0, 1.0)
}

/// Eq 27 (imposed flow rate) and eq 28 (body force) give the same K, and the controller
/// reaches the target mean velocity.
#[test]
fn flow_rate_drive_matches_body_force() {
    let cell = square(0.2, 20);
    let body = run_permeability::<2>(&cell, &PermeabilityOptions::body_force(0, 1.0)).unwrap();
    let target = 2e-3;
    let mut o = PermeabilityOptions::body_force(0, 1.0);
    o.drive = Drive::FlowRate {
        mean_velocity: target,
    };
    let flow = run_permeability::<2>(&cell, &o).unwrap();
    assert!(flow.converged && body.converged);
    assert!((flow.mean_velocity[0] / target - 1.0).abs() < 2e-3);
    let rel = (flow.permeability / body.permeability - 1.0).abs();
    assert!(
        rel < 0.01,
        "K flow rate {} vs body force {}",
        flow.permeability,
        body.permeability
    );
}

/// A square array is isotropic: K_xx = K_yy, K_xy = 0.
#[test]
fn square_array_tensor_is_isotropic() {
    let t =
        run_permeability_tensor::<2>(&square(0.2, 20), &PermeabilityOptions::body_force(0, 1.0))
            .unwrap()
            .tensor;
    assert!((t[(0, 0)] / t[(1, 1)] - 1.0).abs() < 1e-3, "{t}");
    assert!(
        t[(0, 1)].abs() < 1e-3 * t[(0, 0)] && t[(1, 0)].abs() < 1e-3 * t[(0, 0)],
        "{t}"
    );
}

/// Plane Poiseuille at Re ~ 8: K = W^2 / 12 still holds (no inertia in fully developed flow)
/// and the run warns that Darcy's law assumes creeping flow.
#[test]
fn warns_above_unit_reynolds() {
    let mut c = CellSpec::new(vec![2.0, 1.0], 0.1, 1.0, 0.1);
    c.periodic = vec![true, false];
    c.characteristic_length = Some(1.0);
    let r = run_permeability::<2>(&c, &PermeabilityOptions::body_force(0, 1.0)).unwrap();
    assert!(r.reynolds > 1.0);
    assert!(
        r.warnings.iter().any(|w| w.contains("Reynolds")),
        "{:?}",
        r.warnings
    );
    assert!(
        (r.permeability * 12.0 - 1.0).abs() < 0.02,
        "{}",
        r.permeability
    );
}

#[test]
fn rejects_a_walled_drive_axis() {
    let mut c = CellSpec::new(vec![2.0, 1.0], 0.1, 1.0, 1.0);
    c.periodic = vec![true, false];
    let e = run_permeability::<2>(&c, &PermeabilityOptions::body_force(1, 1.0)).unwrap_err();
    assert!(e.to_string().contains("periodic axis"), "{e}");
}

/// An STL cuboid and a voxel image fill the same nodes as the equivalent box.
#[test]
fn stl_and_voxels_match_a_box() {
    let size = vec![1.0, 1.0, 1.0];
    let (lo, hi) = ([0.3, 0.25, 0.0], [0.7, 0.75, 1.0]);
    let mut boxed = CellSpec::new(size.clone(), 0.05, 1.0, 1.0);
    boxed.obstacles.push(Obstacle::Box {
        min: lo.to_vec(),
        max: hi.to_vec(),
    });
    let a = build_cell::<3>(&boxed).unwrap();
    let mut stl = boxed.clone();
    let mesh = TriangleMesh::cuboid([0.3, 0.25, -0.5], [0.7, 0.75, 1.5]);
    stl.obstacles = vec![Obstacle::Mesh(
        TriangleMesh::from_stl(&mesh.to_binary_stl()).unwrap(),
    )];
    let b = build_cell::<3>(&stl).unwrap();
    assert_eq!(
        (a.fluid_count, a.wall_count, a.dropped_count),
        (b.fluid_count, b.wall_count, b.dropped_count)
    );
    // 10 x 10 x 1 voxels: x in [0.3, 0.7], y in [0.3, 0.7] solid.
    let mut data = vec![0u8; 100];
    for j in 3..7 {
        for i in 3..7 {
            data[i + 10 * j] = 7;
        }
    }
    let mut vox = boxed.clone();
    vox.obstacles = vec![Obstacle::Voxels(
        VoxelImage::from_raw(&data, [10, 10, 1], 7).unwrap(),
    )];
    let mut boxed2 = boxed.clone();
    boxed2.obstacles = vec![Obstacle::Box {
        min: vec![0.3, 0.3, -1.0],
        max: vec![0.7, 0.7, 2.0],
    }];
    let c = build_cell::<3>(&vox).unwrap();
    let d = build_cell::<3>(&boxed2).unwrap();
    assert_eq!(c.fluid_count, d.fluid_count);
    assert!((c.fluid_fraction - 0.84).abs() < 1e-12);
}

/// A 3D square array of cylinders along z (periodic slab of 6 spacings) gives the 2D K.
#[test]
fn cylinders_along_z_in_3d_match_2d() {
    let c2 = square(0.2, 20);
    let k2 = run_permeability::<2>(&c2, &PermeabilityOptions::body_force(0, 1.0))
        .unwrap()
        .permeability;
    let mut c3 = CellSpec::new(vec![1.0, 1.0, 0.3], 0.05, 1.0, 1.0);
    c3.obstacles.push(Obstacle::CylinderArray {
        arrangement: Arrangement::Square,
        solid_fraction: 0.2,
        axis: 2,
    });
    let r3 = run_permeability::<3>(&c3, &PermeabilityOptions::body_force(0, 1.0)).unwrap();
    assert!(
        (r3.permeability / k2 - 1.0).abs() < 0.01,
        "3D {} vs 2D {k2}",
        r3.permeability
    );
    assert!(r3.mean_velocity[2].abs() < 1e-6 * r3.mean_velocity[0]);
}
