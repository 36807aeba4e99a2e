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
    let (model, c) = one_element_column(l);
    let mut solver = FeSolver::new(model).unwrap();
    let top = solver.mesh().node_set("zmax").unwrap().to_vec();
    let mut u0 = vec![Vector3::zeros(); solver.mesh().n_nodes()];
    for &n in &top {
        u0[n].z = 1e-6;
    }
    solver.set_displacements(&u0).unwrap();
    let (period, expected) = column_periods(&mut solver, top[0], 2.0_f64.sqrt() * c / l);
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

/// One hexahedron under 1D strain whose top nodes are the only free degrees of freedom: an
/// undamped oscillator `u'' = -omega^2 u` with `omega = sqrt(2) c / L`, released from `u0` at
/// rest. Returns the solver and the top node numbers.
fn column_oscillator() -> (FeSolver<3>, Vec<usize>, f64) {
    let l = 0.1;
    let mesh = Mesh::<3>::block([0.0; 3], [l; 3], [1, 1, 1]).unwrap();
    let mat = steel::<3>();
    let omega = 2.0_f64.sqrt() * mat.dilatational_wave_speed() / l;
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
    let solver = FeSolver::new(model).unwrap();
    let top = solver.mesh().node_set("zmax").unwrap().to_vec();
    (solver, top, omega)
}

/// The central difference with a deliberately varying step (alternately 1 and 1/2 of a base
/// step, as the coupled driver's `min(dt_sph, dt_fem, dt_contact)` varies) is second order:
/// released from `u0` at rest, the oscillator's displacement over one period matches
/// `u0 cos(omega t)` (largest error over the period, i.e. the phase error) with an error
/// falling as `dt^2`, and the energy balance (reaction work included) holds to `O(dt^2)` as
/// well.
#[test]
fn variable_step_is_second_order_with_energy_balance() {
    let u0 = 1e-6;
    let run = |pairs: usize| {
        let (mut s, top, omega) = column_oscillator();
        let mut init = vec![Vector3::zeros(); s.mesh().n_nodes()];
        for &n in &top {
            init[n].z = u0;
        }
        s.set_displacements(&init).unwrap();
        let t_end = 2.0 * std::f64::consts::PI / omega;
        let base = t_end / (1.5 * pairs as f64);
        assert!(base <= s.stable_time_step());
        let mut drift: f64 = 0.0;
        let mut e_first = None;
        let mut u_max: f64 = 0.0;
        let mut err: f64 = 0.0;
        for k in 0..2 * pairs {
            let dt = if k % 2 == 0 { base } else { 0.5 * base };
            s.step(dt).unwrap();
            let e = s.energies();
            let e0 = *e_first.get_or_insert(e.internal + e.hourglass);
            drift = drift.max((e.total() - e0).abs() / e0);
            let z = s.displacements()[top[0]].z;
            u_max = u_max.max(z.abs());
            err = err.max((z - u0 * (omega * s.time()).cos()).abs() / u0);
        }
        assert!((s.time() - t_end).abs() < 1e-12 * t_end);
        assert!(u_max <= 1.01 * u0);
        (err, drift)
    };
    let levels = [10, 20, 40, 80];
    let results: Vec<(f64, f64)> = levels.iter().map(|&p| run(p)).collect();
    for w in results.windows(2).zip(levels.windows(2)) {
        let ((a, b), l) = ((w.0[0], w.0[1]), w.1);
        let order = (a.0 / b.0).log2();
        let energy_order = (a.1 / b.1).log2();
        println!(
            "variable step {} -> {} steps per period: displacement error {:.3e} -> {:.3e} (order {order:.3}), energy balance error {:.3e} -> {:.3e} (order {energy_order:.3})",
            3 * l[0], 3 * l[1], a.0, b.0, a.1, b.1
        );
        assert!(order > 1.9 && order < 2.2, "displacement order {order}");
        assert!(energy_order > 1.8, "energy order {energy_order}");
    }
    let finest = results[results.len() - 1];
    assert!(
        finest.0 < 5e-3,
        "error {:e} at 240 steps per period",
        finest.0
    );
    assert!(finest.1 < 5e-3, "energy error {:e}", finest.1);
}

/// A column (1D strain: both sides on rollers) pressed by a pressure `p` onto a unilateral
/// support at its base and released at `t_r`. While pressed the support holds the base exactly
/// at `u = 0` and its reaction balances the load; after the release the unloading wave reaches
/// the base at `L / c` and the column leaves the support with the rigid velocity
/// `v = p / (rho c)` (all the strain energy `p^2 L / (2 E_oed)` becomes kinetic: momentum
/// `M v` = the support's impulse `p L / c`). The energy balance, support reaction included,
/// holds throughout. On the lumped-mass chain the released step front spreads as
/// `(h^2 c t)^(1/3)` (the Airy front of a discrete lattice), so the velocity and separation-time
/// errors fall as `h^(2/3)`: ratio `2^(2/3) = 1.59` per mesh halving.
/// Returns the errors of (rigid velocity, separation time, energy balance).
fn pressed_column(n: usize) -> (f64, f64, f64) {
    let (length, width) = (0.1, 0.1 / n as f64);
    let mesh = Mesh::<2>::block([0.0; 2], [width, length], [1, n]).unwrap();
    let top = mesh.outer_faces_on_node_set("ymax").unwrap();
    let mat = LinearElastic::<2>::new(1.0e7, 0.3, 100.0);
    let (e_oed, rho, c) = (
        mat.oedometric_modulus(),
        mat.density,
        mat.dilatational_wave_speed(),
    );
    let p = 1.0e4;
    let t_release = 2.0 * length / c;
    let mut model = FeModel::new(mesh);
    model.add_part("all", mat).unwrap();
    model.fix("xmin", &[0]).unwrap();
    model.fix("xmax", &[0]).unwrap();
    model.support("ymin", 1, 1.0).unwrap();
    model
        .add_pressure(
            &top,
            p,
            TimeCurve::Table(vec![(0.0, 1.0), (t_release, 1.0), (t_release, 0.0)]),
        )
        .unwrap();
    let mut s = FeSolver::new(model).unwrap();
    let base = s.mesh().node_set("ymin").unwrap().to_vec();
    // the static state under p: eps_yy = -p / E_oed, u_y = eps_yy y
    let u: Vec<_> = s
        .mesh()
        .nodes()
        .iter()
        .map(|x| Vector2::new(0.0, -p / e_oed * x.y))
        .collect();
    s.set_displacements(&u).unwrap();
    let strain_energy = p * p / (2.0 * e_oed) * width * length;
    let total_mass: f64 = s.masses().iter().sum();
    let dt = s.stable_time_step();
    let mut e0 = None;
    let mut drift: f64 = 0.0;
    let mut separation = None;
    while s.time() < t_release + 2.0 * length / c {
        let pressed = s.time() + dt <= t_release;
        s.step(dt).unwrap();
        let e = s.energies();
        let e0 = *e0.get_or_insert(e.total());
        drift = drift.max((e.total() - e0).abs() / strain_energy);
        let reaction: f64 = base.iter().map(|&n| s.reaction_forces()[n].y).sum();
        assert!(base.iter().all(|&n| s.displacements()[n].y >= 0.0));
        if pressed {
            assert!(base.iter().all(|&n| s.displacements()[n].y == 0.0));
            assert!(
                (reaction - p * width).abs() < 1e-9 * p * width,
                "reaction {reaction} N/m vs the load {} N/m",
                p * width
            );
        } else if separation.is_none() && base.iter().all(|&n| s.displacements()[n].y > 0.0) {
            separation = Some(s.time() - t_release);
        }
    }
    let momentum: f64 = s
        .velocities()
        .iter()
        .zip(s.masses())
        .map(|(v, m)| v.y * m)
        .sum();
    let v_rigid = momentum / total_mass;
    let expected = p / (rho * c);
    let err_v = (v_rigid - expected).abs() / expected;
    let t_sep = separation.expect("the column must leave the support");
    let err_t = (t_sep - length / c).abs() / (length / c);
    let reaction: f64 = base.iter().map(|&n| s.reaction_forces()[n].y).sum();
    println!(
        "support release, {n} elements: rigid velocity {v_rigid:.5e} m/s vs p/(rho c) = {expected:.5e} (error {err_v:.2e}); separation after {t_sep:.4e} s vs L/c = {:.4e} s (error {err_t:.2e}); energy balance error {drift:.2e} of the strain energy",
        length / c
    );
    assert_eq!(reaction, 0.0, "the column has left the support");
    (err_v, err_t, drift)
}

#[test]
fn block_pressed_onto_a_support_and_released() {
    let mut prev: Option<(f64, f64, f64)> = None;
    for n in [20, 40, 80, 160] {
        let r = pressed_column(n);
        assert!(r.2 < 1e-12, "energy balance error {:e}", r.2);
        if let Some(q) = prev {
            let (ratio_v, ratio_t) = (q.0 / r.0, q.1 / r.1);
            println!(
                "  ratios to the coarser mesh: velocity error {ratio_v:.2}, separation error {ratio_t:.2} (h^(2/3): 1.59)"
            );
            assert!(
                (1.45..1.8).contains(&ratio_v),
                "velocity error ratio {ratio_v}"
            );
            assert!(
                (1.45..2.0).contains(&ratio_t),
                "separation error ratio {ratio_t}"
            );
        }
        prev = Some(r);
    }
    let finest = prev.unwrap();
    assert!(finest.0 < 0.01, "rigid velocity error {:e}", finest.0);
    assert!(finest.1 < 0.02, "separation time error {:e}", finest.1);
}

/// Support inputs: a direction other than +1 / -1 and two opposite supports on one component
/// are refused; a support on a fixed component (a corner node) is absorbed by the fixing.
#[test]
fn support_inputs_are_checked() {
    let mesh = Mesh::<2>::block([0.0; 2], [1.0, 1.0], [2, 2]).unwrap();
    let build = |f: &dyn Fn(&mut FeModel<2>)| {
        let mut model = FeModel::new(mesh.clone());
        model.add_part("all", steel::<2>()).unwrap();
        f(&mut model);
        FeSolver::new(model).map(|_| ())
    };
    assert!(matches!(
        build(&|m| m.support("ymin", 1, 0.5).unwrap()),
        Err(FemError::InvalidParameter {
            what: "support direction",
            ..
        })
    ));
    assert!(matches!(
        build(&|m| {
            m.support("ymin", 1, 1.0).unwrap();
            m.support("xmin", 1, -1.0).unwrap();
        }),
        Err(FemError::ConflictingConstraint { component: 1, .. })
    ));
    assert!(build(&|m| {
        m.support("ymin", 1, 1.0).unwrap();
        m.fix("xmin", &[0, 1]).unwrap();
        m.support("ymin", 1, 1.0).unwrap();
    })
    .is_ok());
    let mut model = FeModel::new(mesh.clone());
    assert!(matches!(
        model.support("ymin", 2, 1.0),
        Err(FemError::BadComponent { .. })
    ));
}

/// Extra nodal masses (`FeModel::add_nodal_mass`): the one-element column's top nodes carry
/// `rho V / 2 + M`, so the period of the same exact oscillator grows by
/// `sqrt((rho V / 2 + M) / (rho V / 2))` (to 1e-4); bad input is refused with the node named.
#[test]
fn nodal_masses_join_the_lumped_masses() {
    let l = 0.1;
    let (mut model, c) = one_element_column(l);
    let top = model.mesh.node_set("zmax").unwrap().to_vec();
    let lumped = 7800.0 * l * l * l / 8.0;
    for &n in &top {
        model.add_nodal_mass(n, 3.0 * lumped).unwrap();
    }
    assert!(matches!(
        model.clone().add_nodal_mass(8, 1.0),
        Err(FemError::BadNodalMass { node: 8, .. })
    ));
    assert!(model.clone().add_nodal_mass(0, -1.0).is_err());
    let mut solver = FeSolver::new(model).unwrap();
    for &n in &top {
        assert!((solver.masses()[n] - 4.0 * lumped).abs() < 1e-12 * lumped);
    }
    let mut u0 = vec![Vector3::zeros(); solver.mesh().n_nodes()];
    for &n in &top {
        u0[n].z = 1e-6;
    }
    solver.set_displacements(&u0).unwrap();
    // omega^2 = 2 c^2 / L^2 with the element's own mass, 4 times the mass here
    let (period, expected) = column_periods(&mut solver, top[0], 2.0_f64.sqrt() * c / l / 2.0);
    assert!(
        ((period - expected) / expected).abs() < 1e-4,
        "period {period:e} vs {expected:e}"
    );
}

/// One steel hexahedron of side `l` (m) under 1D strain: rollers on the sides, base fixed.
/// Returns the model and the dilatational wave speed (m/s).
fn one_element_column(l: f64) -> (FeModel<3>, f64) {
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
    (model, c)
}

/// Runs the displaced column at half its stable step for 10 periods of node `top`'s
/// displacement and returns (measured period, the central difference's discrete period for
/// `omega`) in s: sin(Omega dt / 2) = omega dt / 2.
fn column_periods(solver: &mut FeSolver<3>, top: usize, omega: f64) -> (f64, f64) {
    let dt = 0.5 * solver.stable_time_step();
    let omega_cd = 2.0 / dt * (omega * dt / 2.0).asin();
    // zero crossings of the top displacement, linearly interpolated between the two samples
    let mut crossings = Vec::new();
    let mut prev = solver.displacements()[top].z;
    while crossings.len() < 21 {
        solver.step(dt).unwrap();
        let z = solver.displacements()[top].z;
        if prev > 0.0 && z <= 0.0 || prev < 0.0 && z >= 0.0 {
            crossings.push(solver.time() - dt * z / (z - prev));
        }
        prev = z;
    }
    let period = 2.0 * (crossings[20] - crossings[0]) / 20.0;
    (period, 2.0 * std::f64::consts::PI / omega_cd)
}
