//! Solver behaviour: discrete frequencies, hourglass resistance, rigid motions, stability,
//! coupling forces, determinism and input errors.

use fem::{FeModel, FeSolver, FemError, LinearElastic, Mesh, SolverControls, TimeCurve};
use nalgebra::{Matrix3, SVector, Vector2, Vector3};

fn steel<const D: usize>() -> LinearElastic<D> {
    LinearElastic::new(2.0e11, 0.3, 7800.0)
}

/// One hexahedron under 1D strain (rollers on the sides, base fixed): the top nodes carry
/// m = rho V / 2 and the stiffness is E_oed A / L, so omega = sqrt(2) c / L; the central
/// difference oscillates with sin(Omega dt / 2) = omega dt / 2. The measured period must match
/// the discrete one to 1e-4.
#[test]
fn single_element_column_frequency_is_exact() {
    let l = 0.1;
    let mesh = Mesh::<3>::block([0.0; 3], [l; 3], [1, 1, 1]).unwrap();
    let mat = steel::<3>();
    let c = mat.dilatational_wave_speed();
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat).unwrap();
    for (set, comp) in [
        ("xmin", 0),
        ("xmax", 0),
        ("ymin", 1),
        ("ymax", 1),
        ("zmin", 2),
    ] {
        model.fix(set, &[comp]).unwrap();
    }
    let mut solver = FeSolver::new(model).unwrap();
    let top = solver.mesh().node_set("zmax").unwrap().to_vec();
    let mut u0 = vec![Vector3::zeros(); solver.mesh().n_nodes()];
    for &n in &top {
        u0[n].z = 1e-6;
    }
    solver.set_displacements(&u0).unwrap();
    let omega = 2.0_f64.sqrt() * c / l;
    let dt = 0.5 * solver.stable_time_step();
    let omega_cd = 2.0 / dt * (omega * dt / 2.0).asin();
    // zero crossings of the top displacement
    let mut crossings = Vec::new();
    let mut prev = 1e-6;
    while crossings.len() < 21 {
        solver.step(dt).unwrap();
        let z = solver.displacements()[top[0]].z;
        if prev > 0.0 && z <= 0.0 || prev < 0.0 && z >= 0.0 {
            // time of z: solver.time(); linear interpolation between the two samples
            let t = solver.time() - dt * z / (z - prev);
            crossings.push(t);
        }
        prev = z;
    }
    let period = 2.0 * (crossings[20] - crossings[0]) / 20.0;
    let expected = 2.0 * std::f64::consts::PI / omega_cd;
    assert!(
        ((period - expected) / expected).abs() < 1e-4,
        "period {period:e} vs {expected:e}"
    );
}

/// The hourglass mode of a square is resisted only by the hourglass springs, with energy
/// K q^2 / 2; rigid translations and infinitesimal rotations give no force at all.
#[test]
fn hourglass_and_rigid_modes() {
    let mesh = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [1, 1]).unwrap();
    let h: Vec<f64> = mesh
        .nodes()
        .iter()
        .map(|x| (2.0 * x.x - 1.0) * (2.0 * x.y - 1.0))
        .collect();
    let run = |kappa: f64, u: &dyn Fn(usize, &Vector2<f64>) -> Vector2<f64>| {
        let mut model = FeModel::new(mesh.clone());
        model.add_part("all", steel::<2>()).unwrap();
        model.controls.hourglass_coefficient = kappa;
        let mut s = FeSolver::new(model).unwrap();
        let disp: Vec<_> = s
            .mesh()
            .nodes()
            .iter()
            .enumerate()
            .map(|(n, x)| u(n, x))
            .collect();
        s.set_displacements(&disp).unwrap();
        s.step(1e-9).unwrap();
        (s.energies(), s.internal_forces_last_step().to_vec())
    };
    let amp = 1e-4;
    let hg = |n: usize, _: &Vector2<f64>| Vector2::new(amp * h[n], 0.0);
    let (e, f) = run(0.1, &hg);
    assert!(
        e.internal.abs() < 1e-20,
        "hourglass mode carries no mean strain"
    );
    let mat = steel::<2>();
    // K = kappa E_oed V sum B^2 / 4, sum B^2 = 2 for a unit square; q = sum h^2 amp = 4 amp
    let k = 0.1 * mat.oedometric_modulus() * 1.0 * 2.0 / 4.0;
    let expected = 0.5 * k * (4.0 * amp).powi(2);
    assert!(((e.hourglass - expected) / expected).abs() < 1e-12);
    for (n, fa) in f.iter().enumerate() {
        assert!((fa.x - k * 4.0 * amp * h[n]).abs() < 1e-9 * k * amp);
    }
    let (e0, f0) = run(0.0, &hg);
    assert_eq!(e0.hourglass, 0.0);
    assert!(f0.iter().all(|v| v.norm() < 1e-12 * k * amp));
    let theta = 1e-9;
    let rigid = |_: usize, x: &Vector2<f64>| Vector2::new(0.3 - theta * x.y, -0.2 + theta * x.x);
    let (er, fr) = run(0.1, &rigid);
    // round-off level: the force of a strain of 1e-14 (the translation is 0.3 m)
    let scale = mat.oedometric_modulus() * 1e-14;
    assert!(er.internal.abs() < 1e-20 && er.hourglass.abs() < 1e-20);
    assert!(
        fr.iter().all(|v| v.norm() < scale),
        "rigid motion gives no force"
    );
}

fn distorted_block() -> FeModel<3> {
    let mesh = Mesh::<3>::block([0.0; 3], [0.3, 0.2, 0.1], [3, 2, 2])
        .unwrap()
        .map_nodes(|x| {
            Vector3::new(
                x.x + 0.01 * (7.0 * x.y + 3.0 * x.z).sin(),
                x.y + 0.01 * (5.0 * x.x).cos() * x.z * 10.0,
                x.z + 0.005 * (9.0 * x.x * x.y).sin(),
            )
        })
        .unwrap();
    let mut model = FeModel::new(mesh);
    model
        .add_part("all", LinearElastic::new(1.0e7, 0.45, 50.0))
        .unwrap();
    model.fix("xmin", &[0, 1, 2]).unwrap();
    model
}

fn random_velocities(n: usize) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|i| {
            let f = |k: f64| ((i as f64 + 1.0) * 12.9898 * k).sin() * 43758.5453 % 1.0;
            Vector3::new(f(1.0), f(2.0), f(3.0))
        })
        .collect()
}

/// At the stable step the energy of a random vibration of a distorted, nearly incompressible
/// block stays constant; at 2.5 times the stable step the solver reports the instability.
#[test]
fn stable_time_step_bounds_the_spectrum() {
    let mut s = FeSolver::new(distorted_block()).unwrap();
    let v = random_velocities(s.mesh().n_nodes());
    s.set_velocities(&v).unwrap();
    let dt = s.stable_time_step() / 0.9; // safety factor 1
    let mut e0 = None;
    for _ in 0..5000 {
        s.step(dt).unwrap();
        let e = s.energies();
        let e0 = *e0.get_or_insert(e.total());
        assert!((e.total() - e0).abs() < 1e-9 * e0.abs().max(e.kinetic));
        assert!(e.kinetic < 10.0 * e0.abs());
    }
    let mut s = FeSolver::new(distorted_block()).unwrap();
    s.set_velocities(&v).unwrap();
    let dt = 2.5 * s.stable_time_step();
    let mut outcome = Ok(());
    let mut grew = false;
    for _ in 0..5000 {
        outcome = s.step(dt);
        if outcome.is_err() {
            break;
        }
        grew |= s.energies().kinetic > 1e6;
    }
    assert!(
        grew || matches!(outcome, Err(FemError::Unstable { .. })),
        "2.5 x the stable step must blow up"
    );
}

/// A free block pushed through `external_force_mut`: the force is used once and zeroed, and the
/// kinetic energy equals the work done; momentum equals the impulse (the first kick is half a
/// step).
#[test]
fn coupling_force_is_used_once_and_does_work() {
    let mesh = Mesh::<3>::block([0.0; 3], [0.1; 3], [2, 2, 2]).unwrap();
    let mut model = FeModel::new(mesh);
    model
        .add_part("all", LinearElastic::new(1.0e6, 0.3, 100.0))
        .unwrap();
    let mut s = FeSolver::new(model).unwrap();
    let dt = s.stable_time_step();
    let n = s.mesh().n_nodes();
    let mut e0 = 0.0;
    for step in 0..200 {
        if step < 100 {
            for f in s.external_force_mut().iter_mut() {
                *f += Vector3::new(0.0, 0.0, 1.0 / n as f64);
            }
        }
        s.step(dt).unwrap();
        if step == 0 {
            // the discrete energy the central difference conserves starts at
            // -sum m dt^2 |a^0|^2 / 8 (half-step start from rest with a force)
            e0 = s.energies().total();
        }
        assert!(s.external_force_mut().iter().all(|f| f.norm() == 0.0));
    }
    let total_mass: f64 = s.masses().iter().sum();
    assert!((total_mass - 100.0 * 1e-3).abs() < 1e-15);
    let momentum: Vector3<f64> = s
        .velocities()
        .iter()
        .zip(s.masses())
        .map(|(v, m)| v * *m)
        .sum();
    // impulse: the force of steps 0..100 times their kicks, dt / 2 for the first
    assert!((momentum.z - 99.5 * dt).abs() < 1e-12);
    let e = s.energies();
    assert!(e0 < 0.0 && e0.abs() < 1e-3 * e.external_work, "{e0}");
    assert!(
        (e.kinetic + e.internal + e.hourglass - e.external_work - e0).abs()
            < 1e-12 * e.external_work,
        "{e:?}"
    );
}

#[test]
fn parallel_and_sequential_agree_bitwise() {
    let run = |parallel: bool| {
        let mut model = distorted_block();
        model.controls = SolverControls {
            parallel,
            mass_damping: 10.0,
            ..SolverControls::default()
        };
        model
            .add_nodal_load(
                "xmax",
                Vector3::new(0.0, 1.0, -2.0),
                TimeCurve::Ramp { duration: 1e-3 },
            )
            .unwrap();
        let mut s = FeSolver::new(model).unwrap();
        let dt = s.stable_time_step();
        for _ in 0..300 {
            s.step(dt).unwrap();
        }
        (s.displacements().to_vec(), s.energies())
    };
    let (a, ea) = run(true);
    let (b, eb) = run(false);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
    assert!(ea.damping > 0.0);
}

#[test]
fn input_errors_are_reported() {
    let mesh = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [2, 2]).unwrap();
    // missing material
    let model = FeModel::new(mesh.clone());
    assert!(matches!(
        FeSolver::new(model),
        Err(FemError::MissingMaterial { element: 0 })
    ));
    // duplicate material
    let mut m2 = mesh.clone();
    m2.add_element_set("left", vec![0, 2]).unwrap();
    let mut model = FeModel::new(m2);
    model.add_part("all", steel::<2>()).unwrap();
    model.add_part("left", steel::<2>()).unwrap();
    assert!(matches!(
        FeSolver::new(model),
        Err(FemError::DuplicateMaterial { element: 0, .. })
    ));
    // invalid material and unknown sets
    let mut model = FeModel::new(mesh.clone());
    assert!(matches!(
        model.add_part("all", LinearElastic::new(1e6, 0.7, 1.0)),
        Err(FemError::InvalidMaterial { .. })
    ));
    assert!(matches!(
        model.add_part("core", steel::<2>()),
        Err(FemError::UnknownElementSet { .. })
    ));
    assert!(matches!(
        model.fix("top", &[0]),
        Err(FemError::UnknownNodeSet { .. })
    ));
    assert!(matches!(
        model.fix("xmin", &[2]),
        Err(FemError::BadComponent { component: 2, .. })
    ));
    // conflicting constraints: fixed and moving
    model.add_part("all", steel::<2>()).unwrap();
    model.fix("xmin", &[0]).unwrap();
    model.fix("ymin", &[0]).unwrap(); // repeated Fixed on the corner is fine
    model
        .prescribe_velocity("ymin", 1, 1.0, TimeCurve::Constant)
        .unwrap();
    let mut bad = model.clone();
    bad.prescribe_velocity("xmin", 0, 1.0, TimeCurve::Constant)
        .unwrap();
    assert!(matches!(
        FeSolver::new(bad),
        Err(FemError::ConflictingConstraint { component: 0, .. })
    ));
    // bad controls
    let mut bad = model.clone();
    bad.controls.time_step_safety = 1.5;
    assert!(matches!(
        FeSolver::new(bad),
        Err(FemError::InvalidParameter { .. })
    ));
    let mut s = FeSolver::new(model).unwrap();
    assert!(matches!(
        s.step(0.0),
        Err(FemError::InvalidParameter { .. })
    ));
    assert!(matches!(
        s.step(f64::NAN),
        Err(FemError::InvalidParameter { .. })
    ));
    assert!(matches!(
        s.set_velocities(&[Vector2::zeros()]),
        Err(FemError::LengthMismatch { .. })
    ));
    // prescribed velocity is honoured
    let dt = s.stable_time_step();
    s.step(dt).unwrap();
    for &n in s.mesh().node_set("ymin").unwrap() {
        assert_eq!(s.velocities()[n].y, 1.0);
    }
}

/// Initial stress with matching boundary tractions is an equilibrium state: nothing moves.
#[test]
fn balanced_initial_stress_stays_at_rest() {
    let mesh = Mesh::<3>::block([0.0; 3], [0.1; 3], [2, 2, 2]).unwrap();
    let top = mesh.outer_faces_on_node_set("zmax").unwrap();
    let side = mesh.outer_faces_on_node_set("xmax").unwrap();
    let sigma0 = Matrix3::from_diagonal(&Vector3::new(-2e4, 0.0, -1e5));
    let mut model = FeModel::new(mesh);
    model
        .add_part(
            "all",
            LinearElastic::new(5e7, 0.3, 100.0).with_initial_stress(sigma0),
        )
        .unwrap();
    model.fix("zmin", &[2]).unwrap();
    model.fix("xmin", &[0]).unwrap();
    model.fix("ymin", &[1]).unwrap();
    model.add_pressure(&top, 1e5, TimeCurve::Constant).unwrap();
    model
        .add_traction(
            &side,
            SVector::<f64, 3>::new(-2e4, 0.0, 0.0),
            TimeCurve::Constant,
        )
        .unwrap();
    let mut s = FeSolver::new(model).unwrap();
    let dt = s.stable_time_step();
    for _ in 0..200 {
        s.step(dt).unwrap();
    }
    let umax = s
        .displacements()
        .iter()
        .map(|u| u.norm())
        .fold(0.0, f64::max);
    assert!(umax < 1e-15, "max displacement {umax:e}");
    let stress = s.element_stress();
    assert!(stress.iter().all(|t| (t - sigma0).norm() < 1e-6));
}
