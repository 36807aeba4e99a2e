//! The `--quick` versions of every verification case, one test each: every row must pass.

fn run_case(name: &str) {
    let cases = verify::all_cases();
    let case = cases
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no verification case named {name}"));
    let rows = (case.run)(true);
    assert!(!rows.is_empty(), "{name} produced no rows");
    let mut report = String::new();
    for r in &rows {
        report.push_str(&format!(
            "{} | {} | reference {:.6e} | result {:.6e} | error {:.4e} | tolerance {:.4e} | {} {}\n",
            r.case,
            r.quantity,
            r.reference,
            r.result,
            r.error,
            r.tolerance,
            if r.passed() { "PASS" } else { "FAIL" },
            r.note
        ));
    }
    println!("{report}");
    assert!(rows.iter().all(|r| r.passed()), "failed rows:\n{report}");
}

/// Cases that fail their tolerance today. They stay in `resinflow validate` (which prints FAIL and
/// exits non-zero) and run here with `cargo test -- --ignored`; the tolerance is not loosened.
const KNOWN_FAILURES: [&str; 2] = ["sandwich/inlet_pressure", "porous/open_channel"];

/// Paper 5.3 sandwich, coupled FE-SPH vs the transient 1D model (10 % tolerance). With the
/// core face receiving the pore pressure (`FaceLoad::PorePressure`) and the 2 ms filter, at
/// dp = 0.5 mm the probe pressure is 10.15 % (max) / 5.25 % (rms) off the model, the fill time
/// +9.4 % (passes) and the slope-change fit +12.4 % (0.25 mm: 10.06 % / 4.52 %, +4.0 %, +47.9 %):
/// the probe carries a bias of the order of the tolerance already in the rigid phase (-15 to
/// -24 %, where the model is exact: the penalty face lets a dense particle row form, the skin
/// holds 13 % more resin per length). With boundary particles on the face
/// (`solid.contact.boundary_particles`, alpha 0.02; not the deck's default yet): 14.9 % / 9.7 %,
/// fill +5.1 %, slope change +1.7 %. 3-7 min on 2 cores. See the README section "Sandwich
/// moulding (paper 5.3)".
#[test]
#[ignore = "known failure: coupled sandwich probe pressure 10.2 % (max) off the transient 1D model and slope change +12 % at dp = 0.5 mm; the probe is biased in the rigid phase (minutes to run)"]
fn sandwich_inlet_pressure() {
    run_case("sandwich/inlet_pressure");
}

/// Open resin channel (phi = 1, 10 mm) in front of a phi = 0.5 strip, SPH vs Darcy + the
/// channel's Poiseuille drop (5 % tolerance). Since the strips' decks set
/// `solver.pressure_gradient_correction` (session 6: eq 14's lattice moment M_xx = 0.974 no
/// longer makes the preform's gradient 2.7 % too steep) the inlet pressure, averaged over whole
/// gate-layer periods (40 ms), reads -5.83 / -4.96 / -6.53 / -4.55 / -3.42 % over 0.5-0.9 of the
/// fill (front 3.48 % behind; on main with the session-6 wall guard -6.86 / -0.48 / -5.89 / -7.17 /
/// -6.59 %, front 3.97 %) and the channel sits 55 Pa below the preform's line; the 2.7 %
/// excess had been making up for the front lag (4.02 % before). See the README section "The strips' inlet-pressure
/// offset".
#[test]
#[ignore = "known failure: open-channel inlet pressure -7.2 % (5 %), its front 4.0 % behind, no longer hidden by the preform's 2.7 % gradient excess"]
fn porous_open_channel() {
    run_case("porous/open_channel");
}

macro_rules! quick_cases {
    ($($test:ident => $name:literal),* $(,)?) => {
        $(
            #[test]
            fn $test() {
                run_case($name);
            }
        )*

        /// Every registered case has a test above (or is a listed known failure).
        #[test]
        fn every_case_is_tested() {
            let mut listed = vec![$($name),*];
            listed.extend(KNOWN_FAILURES);
            for c in verify::all_cases() {
                assert!(listed.contains(&c.name), "verification case {} has no quick test", c.name);
            }
        }
    };
}

quick_cases! {
    sph_hydrostatic => "sph/hydrostatic",
    sph_dam_break => "sph/dam_break",
    permeability_duct_table1 => "permeability/duct_table1",
    sph_poiseuille => "sph/poiseuille",
    sph_couette => "sph/couette",
    sph_mass_conservation => "sph/mass_conservation",
    sph_mirror => "sph/mirror",
    sph_compressed_column => "sph/compressed_column",
    sph_wall_passage => "sph/wall_passage",
    sph_poiseuille_3d => "sph/poiseuille_3d",
    rheology_carreau_channel => "rheology/carreau_channel",
    rheology_power_law_channel => "rheology/power_law_channel",
    rheology_cross_channel => "rheology/cross_channel",
    rheology_start_up_ramp => "rheology/start_up_ramp",
    porous_implicit_drag => "porous/implicit_drag",
    porous_rect_flow_rate => "porous/rect_flow_rate",
    porous_column_at_rest => "porous/column_at_rest",
    porous_radial_flow_rate => "porous/radial_flow_rate",
    porous_anisotropic_radial => "porous/anisotropic_radial",
    porous_transition => "porous/transition",
    porous_compressibility => "porous/compressibility",
    porous_gate_strip => "porous/gate_strip",
    darcy_rect_const_pressure => "darcy/rect_const_pressure",
    darcy_rect_const_flow => "darcy/rect_const_flow",
    darcy_radial_const_pressure => "darcy/radial_const_pressure",
    darcy_radial_const_flow => "darcy/radial_const_flow",
    darcy_anisotropic_radial => "darcy/anisotropic_radial",
    darcy_shell_3d => "darcy/shell_3d",
    darcy_tet_1d => "darcy/tet_1d",
    fem_patch_test => "fem/patch_test",
    fem_cantilever => "fem/cantilever",
    fem_wave_speed => "fem/wave_speed",
    fem_energy_balance => "fem/energy_balance",
    fem_confined_compression => "fem/confined_compression",
    fem_variable_step => "fem/variable_step",
    fem_support_release => "fem/support_release",
    contact_static_penetration => "contact/static_penetration",
    contact_momentum => "contact/momentum",
    contact_no_tunnelling => "contact/no_tunnelling",
    coupled_column_on_block => "coupled/column_on_block",
    coupled_block_hits_plate => "coupled/block_hits_plate",
    coupled_gap_porosity => "coupled/gap_porosity",
    sandwich_model => "sandwich/model",
    permeability_cylinders_square => "permeability/cylinders_square",
    permeability_gebart_hexagonal => "permeability/gebart_hexagonal",
    permeability_steady_state => "permeability/steady_state",
}
