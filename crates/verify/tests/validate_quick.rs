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
const KNOWN_FAILURES: [&str; 0] = [];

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
    // Open resin channel (phi = 1, 10 mm) in front of a phi = 0.5 strip, SPH vs Darcy + the
    // channel's Poiseuille drop (5 %). Session 8: the inlet probe averages its whole 40 ms
    // window (2 gate-layer periods; 30 ms before) and the strips' decks set
    // `continuity_wall_mirror = false` (the walls' mirrored velocity in eq 23 compressed the
    // resin along the side walls where it accelerates across the porosity border: the front's
    // lag was 1.16 mm, now 0.58 mm, about the resin's compression). Front 1.58 %, inlet
    // pressure -2.43 / +0.12 / +0.64 / -1.11 / -3.50 % over 0.5-0.9 of the fill (2026-12-23).
    // README section "The open channel's lag: the walls' mirrored velocity in eq 23".
    porous_open_channel => "porous/open_channel",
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
    // Paper 5.3 sandwich, coupled FE-SPH vs the transient 1D model (10 % tolerance), quick
    // version (`sandwich_cases::short_skin`: the deck's problem at half its length scale, 25 mm
    // skin, at the deck's dp = 0.25 mm; ~104 CPU s). Since session 11 the deck is the paper's
    // eq 3 in the skin, alpha 0.02, boundary particles on the core face and the gate following
    // the face's end (`solid.contact.boundary_particles = { face = "ymin", ends = "gate" }`):
    // this quick case 6.56 % / +0.55 % / +4.42 % (probe max / fill / onset of the core's
    // deformation: the core face over the probe lifted by the onset lift), the full deck
    // (dp = 0.25 mm, 50 mm skin) 3.61 % / +2.31 % / +3.41 %. Until session 11 the third row
    // was the breakpoint of a two-segment fit of p_in(t) (short skin -2.13 %, full deck
    // +9.26 %, -15.62 % at dp = 0.35 mm): it moves by 6.8 times a smooth pressure error, the
    // onset-lift crossing by 1.3 times (`sandwich/model`), see the README section "Sandwich
    // moulding (paper 5.3)", sessions 9-12. Until session 10 the deck (eq 2, alpha 0.1,
    // penalty face) passed this case at dp = 0.5 mm (9.19 % / +7.24 % / -2.17 %) but failed
    // the full skin's slope change.
    sandwich_inlet_pressure => "sandwich/inlet_pressure",
    // The sandwich skin between two rigid walls with the paper's eq 3 (rms within 5 % of the
    // rigid closed form; session 9: 4.25 %, 17 CPU s). Eq 2 (the deck's until session 10)
    // reads +14 to +16 % (the
    // ignored `between_walls::the_viscous_skin_between_two_walls_meets_the_closed_form`).
    sandwich_skin_between_walls => "sandwich/skin_between_walls",
    permeability_cylinders_square => "permeability/cylinders_square",
    permeability_gebart_hexagonal => "permeability/gebart_hexagonal",
    permeability_steady_state => "permeability/steady_state",
}
