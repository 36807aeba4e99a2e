//! Solver-level checks against analytic Darcy fills (the full convergence studies live in the
//! `verify` crate's `darcy/*` cases).

use darcy::*;

fn channel(nx: usize, kind: ElementKind) -> DarcyProblem {
    let mesh = rectangle(1.0, 0.1, nx, 2, kind, 0.01).unwrap();
    let left = mesh.node_set("left").unwrap().to_vec();
    let right = mesh.node_set("right").unwrap().to_vec();
    let mut p = DarcyProblem::uniform(mesh, isotropic(1e-10), 0.5, 0.1);
    p.inlets
        .push(Inlet::new("gate", left, InletCondition::Pressure(1e5)));
    p.vents.push(Vent {
        name: "vent".into(),
        nodes: right,
        pressure: 0.0,
    });
    p
}

#[test]
fn one_d_constant_pressure_fill_time() {
    for kind in [ElementKind::Tri3, ElementKind::Quad4] {
        let mut s = DarcySolver::new(channel(100, kind)).unwrap();
        s.run().unwrap();
        // t = phi mu L^2 / (2 K dp)
        let t_ref = 0.5 * 0.1 * 1.0 / (2.0 * 1e-10 * 1e5);
        let t_fill = s.fill_time().iter().cloned().fold(0.0, f64::max);
        let err = (t_fill - t_ref).abs() / t_ref;
        assert!(
            err < 0.01,
            "{kind:?}: fill time {t_fill} vs {t_ref} ({err})"
        );
        assert!(s.dry_spots().is_empty());
        assert!((s.filled_fraction() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn mass_is_conserved_at_constant_flow() {
    let mut p = channel(40, ElementKind::Tri3);
    let q = 1e-6;
    p.inlets[0].condition = InletCondition::FlowRate(q);
    p.front_courant = 0.5;
    p.fill_tolerance = 1e-12;
    let mut s = DarcySolver::new(p).unwrap();
    let v0 = s.resin_volume();
    // The gate CVs are filled at t = 0; after that the volume grows by q t.
    let v_gate: f64 = s
        .problem()
        .mesh
        .node_set("left")
        .unwrap()
        .iter()
        .map(|&a| s.pore_volume()[a])
        .sum();
    assert_eq!(v0, 0.0);
    let mut last = None;
    while !s.is_complete() {
        let info = s.step().unwrap();
        if info.filled_fraction < 0.99 {
            last = Some(info);
        }
    }
    let info = last.unwrap();
    let v = info.filled_fraction * s.pore_volume().iter().sum::<f64>();
    assert!(
        ((v - v_gate) - q * info.time).abs() < 1e-9 * v,
        "{} vs {}",
        v - v_gate,
        q * info.time
    );
}

#[test]
fn closed_pocket_becomes_a_dry_spot() {
    // Square with inlets on left and right, vent on the bottom-middle node: the top-middle
    // region is cut off from the vent before it fills.
    let mesh = rectangle(1.0, 1.0, 20, 20, ElementKind::Quad4, 0.01).unwrap();
    let left = mesh.node_set("left").unwrap().to_vec();
    let right = mesh.node_set("right").unwrap().to_vec();
    let bottom_mid = vec![10usize];
    let mut p = DarcyProblem::uniform(mesh, isotropic(1e-10), 0.5, 0.1);
    p.inlets
        .push(Inlet::new("west", left, InletCondition::Pressure(1e5)));
    p.inlets
        .push(Inlet::new("east", right, InletCondition::Pressure(1e5)));
    p.vents.push(Vent {
        name: "vent".into(),
        nodes: bottom_mid,
        pressure: 0.0,
    });
    let mut s = DarcySolver::new(p).unwrap();
    s.run().unwrap();
    let spots = s.dry_spots();
    assert_eq!(spots.len(), 1, "{spots:?}");
    let d = &spots[0];
    assert!(
        d.centroid[1] > 0.5 && (d.centroid[0] - 0.5).abs() < 1e-9,
        "{d:?}"
    );
    assert!(d.measure > 0.0 && d.node_count > 0);
    assert!(s.filled_fraction() < 1.0);
}

#[test]
fn inlet_opens_late_and_closes() {
    let mut p = channel(20, ElementKind::Quad4);
    p.inlets[0].open_time = 10.0;
    p.inlets[0].close_time = 100.0;
    let mut s = DarcySolver::new(p).unwrap();
    let first = s.step().unwrap();
    assert_eq!(first.time, 10.0);
    assert_eq!(first.inlet_flow_rates[0], 0.0);
    let mut times = vec![];
    loop {
        match s.step() {
            Ok(info) => times.push(info.time),
            Err(DarcyError::Stalled { time }) => {
                assert_eq!(time, 100.0);
                break;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert!(times.contains(&100.0));
    assert!(s.is_complete() && s.filled_fraction() < 1.0);
    assert!(matches!(s.step(), Err(DarcyError::Finished { .. })));
}

#[test]
fn input_validation_names_the_culprit() {
    let mut p = channel(4, ElementKind::Tri3);
    p.porosity[3] = 1.5;
    assert!(matches!(
        DarcySolver::new(p),
        Err(DarcyError::Porosity { element: 3, .. })
    ));
    let mut p = channel(4, ElementKind::Tri3);
    p.permeability[2] = [[1e-10, 2e-10, 0.0], [2e-10, 1e-10, 0.0], [0.0; 3]];
    assert!(matches!(
        DarcySolver::new(p),
        Err(DarcyError::NonSpdPermeability { element: 2, .. })
    ));
    let mut p = channel(4, ElementKind::Tri3);
    p.viscosity = 0.0;
    assert!(matches!(
        DarcySolver::new(p),
        Err(DarcyError::Parameter { .. })
    ));
    let mut p = channel(4, ElementKind::Tri3);
    p.inlets[0].nodes.clear();
    assert!(matches!(
        DarcySolver::new(p),
        Err(DarcyError::EmptyNodeSet { .. })
    ));
    let mut p = channel(4, ElementKind::Tri3);
    p.vents[0].nodes.push(10_000);
    assert!(matches!(
        DarcySolver::new(p),
        Err(DarcyError::NodeOutOfRange { node: 10_000, .. })
    ));
}
