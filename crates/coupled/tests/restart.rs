//! A coupled run split by `state` / `to_sections` / `from_sections` / `restore` continues
//! bitwise as the uninterrupted one (particles, FE state, energy bookkeeping, gap media, step
//! lengths); restoring into a stepped simulation or one without the gap media is refused.

use contact::{ContactParameters, ContactSurface, PenaltyContact, PenaltyStiffness};
use coupled::{
    CoupledSettings, CoupledSimulation, CoupledState, GapBinding, GapLaw, GapRegion, MouldWall,
    PermeabilityLaw,
};
use fem::{FeModel, LinearElastic, Mesh};
use nalgebra::Vector2;
use sph::{Murnaghan, ParticleKind, Particles, SphConfig};

/// A damped elastic block on a unilateral support, top face a gap-bound preform under a wall,
/// a fluid block falling onto it; the gap media are refreshed every 3 steps.
fn scene(gap: bool) -> CoupledSimulation<2> {
    let mesh = Mesh::<2>::block([0.0, 0.0], [0.1, 0.02], [10, 2]).unwrap();
    let mut model = FeModel::new(mesh.clone());
    model
        .add_part(
            "all",
            LinearElastic::new(1e6, 0.3, 500.0)
                .with_initial_stress(nalgebra::Matrix2::new(0.0, 0.0, 0.0, -50.0)),
        )
        .unwrap();
    model.fix("xmin", &[0]).unwrap();
    model.support("ymin", 1, 1.0).unwrap();
    model.controls.mass_damping = 20.0;
    let dp = 0.005;
    let eos = Murnaghan::with_sound_speed(1000.0, 0.0, 10.0, 7.0).unwrap();
    let mut p = Particles::<2>::new();
    for j in 0..3 {
        for i in 0..4 {
            p.push(
                ParticleKind::Fluid,
                Vector2::new(0.04 + i as f64 * dp, 0.02 + 0.6 * dp + j as f64 * dp),
                Vector2::new(0.0, -0.5),
                1000.0,
                1000.0 * dp * dp,
                1.3 * dp,
            );
        }
    }
    let mut config = SphConfig::new(eos);
    config.gravity = Vector2::new(0.0, -9.81);
    let sph = sph::Simulation::new(p, config).unwrap();
    let dt_ref = sph.stable_time_step();
    let contact = PenaltyContact::new(
        ContactSurface::on_node_set(&mesh, "ymax").unwrap(),
        ContactParameters::new(dp, PenaltyStiffness::mass_scaled(dt_ref)),
    )
    .unwrap();
    let settings = CoupledSettings {
        gap_refresh_interval: 3,
        ..CoupledSettings::default()
    };
    let mut sim = CoupledSimulation::new(sph, model, contact, settings).unwrap();
    if gap {
        let binding = GapBinding::new(
            mesh.outer_faces_on_node_set("ymax").unwrap(),
            MouldWall {
                point: Vector2::new(0.0, 0.05),
                normal: Vector2::new(0.0, -1.0),
            },
            GapRegion::Lateral {
                min: Vector2::new(0.0, 0.0),
                max: Vector2::new(0.1, 0.0),
            },
            GapLaw::FibreConservation {
                fibre_volume_fraction_0: 0.3,
                gap_0: 0.03,
            },
            PermeabilityLaw::KozenyCarman { constant: 1e-9 },
            0.002,
            0.0065,
        );
        sim.add_gap_medium(binding).unwrap();
    }
    sim
}

fn bits(v: &[Vector2<f64>]) -> Vec<[u64; 2]> {
    v.iter().map(|x| [x.x.to_bits(), x.y.to_bits()]).collect()
}

/// Everything observable of a simulation, as bits.
fn fingerprint(sim: &CoupledSimulation<2>) -> Vec<Vec<[u64; 2]>> {
    let p = &sim.sph().particles;
    let e = sim.fem().energies();
    vec![
        bits(&p.position),
        bits(&p.velocity),
        p.density
            .iter()
            .zip(&p.porosity)
            .map(|(a, b)| [a.to_bits(), b.to_bits()])
            .collect(),
        bits(sim.fem().displacements()),
        bits(sim.fem().velocities()),
        bits(sim.fem().reaction_forces()),
        vec![
            [e.kinetic.to_bits(), e.internal.to_bits()],
            [e.external_work.to_bits(), e.damping.to_bits()],
            [sim.time().to_bits(), sim.last_dt().to_bits()],
        ],
    ]
}

#[test]
fn a_split_run_continues_bitwise() {
    let (total, split) = (120, 47);
    assert!(split < total);
    let mut whole = scene(true);
    let mut dts = Vec::new();
    let mut pairs = 0;
    for _ in 0..total {
        let info = whole.step().unwrap();
        dts.push(info.dt.to_bits());
        pairs = pairs.max(info.contact_pairs);
    }
    assert!(pairs > 0, "the particles never touched the block");
    assert!(
        dts.windows(2).any(|w| w[0] != w[1]),
        "the step length should vary"
    );
    let mut first = scene(true);
    for _ in 0..split {
        first.step().unwrap();
    }
    let sections = first.state().to_sections();
    assert!(sections.iter().any(|(n, _)| n.starts_with("sph.")));
    assert!(sections.iter().any(|(n, _)| n.starts_with("fem.")));
    let state = CoupledState::<2>::from_sections(&sections).unwrap();
    let mut second = scene(true);
    second.restore(state.clone()).unwrap();
    assert_eq!(second.step_count(), split as u64);
    for (k, dt) in dts.iter().enumerate().skip(split) {
        let info = second.step().unwrap();
        assert_eq!(info.dt.to_bits(), *dt, "dt of step {k}");
    }
    assert_eq!(fingerprint(&second), fingerprint(&whole));
    let x = Vector2::new(0.043, 0.025);
    assert_eq!(
        second.gap_medium().unwrap().gap(0, &x).map(f64::to_bits),
        whole.gap_medium().unwrap().gap(0, &x).map(f64::to_bits)
    );

    // refusals
    let e = first.restore(state.clone()).unwrap_err().to_string();
    assert!(e.contains("fresh simulation"), "{e}");
    let e = scene(false).restore(state.clone()).unwrap_err().to_string();
    assert!(e.contains("no gap media"), "{e}");
    let mut wrong = state;
    wrong.previous_dt *= 2.0;
    let e = scene(true).restore(wrong).unwrap_err().to_string();
    assert!(e.contains("disagrees"), "{e}");
    let missing: Vec<_> = sections
        .iter()
        .filter(|(n, _)| n != "coupled.step")
        .cloned()
        .collect();
    let e = CoupledState::<2>::from_sections(&missing)
        .unwrap_err()
        .to_string();
    assert!(e.contains("coupled.step"), "{e}");
}
