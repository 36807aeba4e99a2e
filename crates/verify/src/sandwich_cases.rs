//! Sandwich moulding (paper 5.3): the coupled FE-SPH run of `cases/paper_5_3_sandwich.toml`
//! against the 1D semi-analytic model of [`case::sandwich_model`], and the model's own checks.
//!
//! * `sandwich/model`: with a rigid core (E_oed -> infinity, and sigma0 above every pressure) the
//!   quasi-steady model and the transient model ([`SandwichModel::transient`]) are the closed
//!   form `p_in = mu Q x_f / (K0 t0)`, `x_f = Q t / (phi0 t0)` to round-off; with the deforming
//!   core the Simpson quadrature of the quasi-steady model converges at fourth order, the
//!   transient model at second order (printed), conserves the resin volume, and meets the
//!   quasi-steady fill time for a stiff core; the onset estimator below moves by about the
//!   pressure error under smooth pressure errors (the hinge fit by several times it).
//! * `sandwich/inlet_pressure`: the deck run by the coupled driver: the inlet pressure over the
//!   second half of the fill vs the transient model within 10 %, the fill time within 10 %, and
//!   the onset of the core's deformation, the time at which the core face over the probe has
//!   lifted by [`SandwichModel::onset_lift`], within 10 % (until session 11: the breakpoint of
//!   a two-segment fit of `p_in(t)`, still printed; ill-conditioned, README sandwich session
//!   12). The quick version ([`short_skin`]) runs the
//!   deck's problem at half its length scale (25 mm skin, halved initial stress and core
//!   modulus) at the deck's particle spacing (dp = 0.25 mm).

use crate::{Case, Row};
use case::sandwich_model::SandwichModel;
use std::path::Path;

/// The deck of the case, as shipped in `cases/`.
pub const DECK: &str = include_str!("../../../cases/paper_5_3_sandwich.toml");
const DECK_PATH: &str = "cases/paper_5_3_sandwich.toml";
/// Filled fraction of the skin's fill-map nodes taken as the end of the fill (the last nodes at
/// the vent corners wet late).
pub const FILLED: f64 = 0.99;

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "sandwich/model",
            description: "1D sandwich model: rigid-core closed form, quadrature convergence",
            run: model_checks,
        },
        Case {
            name: "sandwich/inlet_pressure",
            description:
                "Paper 5.3 sandwich: coupled FE-SPH inlet pressure and slope change vs the 1D model",
            run: inlet_pressure,
        },
        Case {
            name: "sandwich/skin_between_walls",
            description: "the sandwich skin between two rigid Adami walls with the paper's eq 3 (Darcy drag, no viscous stress): probe pressure vs the rigid closed form mu Q (x_f - x_probe) / (K t0)",
            run: skin_between_walls,
        },
    ]
}

/// `sandwich/skin_between_walls`: the skin of the deck with its core replaced by a rigid wall
/// (the closed form of the rigid phase holds at every time), the paper's eq 3 in the skin and
/// alpha = 0.02, at dp = 0.5 mm (quick; the full version also at the deck's dp = 0.25 mm): the
/// rms relative error of the filtered probe pressure against the closed form over t in
/// [10, 22] ms (front 10-22 mm) within 5 % (session 9: 4.25 % at 0.5 mm, samples +2.8 to
/// +4.7 %; most of it is the lattice moment of eq 14, ~2.7 %). With the deck's eq 2 the same
/// skin reads +14 to +16 % (the viscous stress at no-slip walls is a Brinkman layer of width
/// sqrt(K / phi) = 0.22 mm that the 1D model does not have; ignored test
/// `between_walls::the_viscous_skin_between_two_walls_meets_the_closed_form`), with alpha = 0.1
/// +13 % (eq 3): the tolerance catches either.
fn skin_between_walls(quick: bool) -> Vec<Row> {
    let spacings: &[f64] = if quick { &[5e-4] } else { &[5e-4, 2.5e-4] };
    skin_between_walls_rows(spacings, true)
}

/// The rows of `sandwich/skin_between_walls` at each of `spacings` (m), with the paper's eq 3
/// (`darcy`) or the deck's eq 2 in the skin.
fn skin_between_walls_rows(spacings: &[f64], darcy: bool) -> Vec<Row> {
    const CASE: &str = "sandwich/skin_between_walls";
    let mut rows = Vec::new();
    for &dp in spacings {
        let quantity = format!(
            "rms of p_probe / p_closed - 1 over t = 10-22 ms, eq {}, alpha 0.02, dp = {} mm",
            if darcy { 3 } else { 2 },
            dp * 1e3
        );
        let series = match between_walls::probe_series(
            dp,
            0.024,
            &["fluid.artificial_viscosity.alpha=0.02".into()],
            darcy,
        ) {
            Ok(s) => s,
            Err(e) => {
                rows.extend(failed(CASE, &quantity, &e));
                continue;
            }
        };
        let window: Vec<f64> = series
            .iter()
            .filter(|s| s.0 >= 0.010 && s.0 <= 0.022)
            .map(|s| s.1 / s.2 - 1.0)
            .collect();
        if window.len() < 10 {
            rows.extend(failed(
                CASE,
                &quantity,
                &format!(
                    "{} filtered samples in [10, 22] ms, expected >= 10",
                    window.len()
                ),
            ));
            continue;
        }
        let rms = (window.iter().map(|x| x * x).sum::<f64>() / window.len() as f64).sqrt();
        let (lo, hi) = window
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        rows.push(
            Row::with_error(
                CASE,
                &quantity,
                0.0,
                rms,
                rms,
                crate::ErrorKind::Relative,
                0.05,
            )
            .note(format!(
                "{} filtered samples, p_probe / p_closed - 1 from {:+.2} % to {:+.2} %",
                window.len(),
                lo * 100.0,
                hi * 100.0
            )),
        );
    }
    rows
}

/// The 1D model of the shipped deck.
fn deck_model(overrides: &[String]) -> Result<case::coupled_scene::CoupledScene, String> {
    let loaded = case::parse(Path::new(DECK_PATH), DECK, overrides).map_err(|e| e.to_string())?;
    match case::scene::build_with(&loaded, &case::BuildOptions::default())
        .map_err(|e| e.to_string())?
    {
        case::Scene::Coupled(s) => Ok(*s),
        _ => Err("the sandwich deck did not build a coupled scene".into()),
    }
}

/// Length of the gap-bound skin along the flow, m (NaN without one).
fn skin_length(scene: &case::coupled_scene::CoupledScene) -> f64 {
    scene
        .gaps
        .first()
        .map_or(f64::NAN, |g| g.region_max[0] - g.region_min[0])
}

fn failed(case: &str, quantity: &str, why: &str) -> Vec<Row> {
    vec![Row::relative(case, quantity, 1.0, f64::NAN, 0.0).note(why.to_string())]
}

/// The deck's model made rigid two ways: an infinite modulus, and an initial stress above
/// every pressure.
fn rigid_cores(model: &SandwichModel) -> [(&'static str, SandwichModel); 2] {
    [
        (
            "E_oed = inf",
            SandwichModel {
                core_oedometric_modulus: f64::INFINITY,
                ..model.clone()
            },
        ),
        (
            "sigma0 = 1e12 Pa",
            SandwichModel {
                core_initial_stress: 1e12,
                ..model.clone()
            },
        ),
    ]
}

fn model_checks(_quick: bool) -> Vec<Row> {
    const CASE: &str = "sandwich/model";
    let (model, length, probe, interval): (SandwichModel, f64, f64, f64) = match deck_model(&[])
        .and_then(|s| {
            let length = skin_length(&s);
            let (x_lo, x_hi) = scene_probe_band(&s);
            let interval = s.sph.output.history_interval;
            s.model.map(|m| (m, length, 0.5 * (x_lo + x_hi), interval))
        }) {
        Ok(m) => m,
        Err(e) => return failed(CASE, "model of the deck", &e),
    };
    let mut rows = Vec::new();
    match onset_conditioning(&model, length, probe, interval) {
        Ok(r) => rows.push(r),
        Err(e) => rows.extend(failed(CASE, "onset estimators' conditioning", &e)),
    }
    // Rigid core two ways: infinite modulus, and an initial stress above every pressure.
    for (label, m) in rigid_cores(&model) {
        let (phi0, k0) = m.skin_properties(0.0);
        let t = 0.05;
        let s = m.state_at_time(t, 2);
        let xf = m.flow_rate * t / (phi0 * m.skin_thickness);
        let p = m.viscosity * m.flow_rate * xf / (k0 * m.skin_thickness);
        rows.push(Row::relative(
            CASE,
            &format!("rigid core ({label}): p_in at t = {t} s (Pa)"),
            p,
            s.inlet_pressure,
            1e-12,
        ));
        rows.push(Row::relative(
            CASE,
            &format!("rigid core ({label}): front at t = {t} s (m)"),
            xf,
            s.front,
            1e-12,
        ));
    }
    // The transient model: rigid closed form, volume balance, order, quasi-steady limit.
    for (label, m) in rigid_cores(&model) {
        let (phi0, k0) = m.skin_properties(0.0);
        match m.transient(length, 20, 20) {
            Ok(s) => {
                let (mut e_p, mut e_x) = (0.0f64, 0.0f64);
                for st in &s.states {
                    let xf = m.flow_rate * st.time / (phi0 * m.skin_thickness);
                    let p = m.viscosity * m.flow_rate * xf / (k0 * m.skin_thickness);
                    e_p = e_p.max((st.inlet_pressure - p).abs() / p);
                    e_x = e_x.max((st.front - xf).abs() / xf);
                }
                rows.push(Row::absolute(
                    CASE,
                    &format!("transient, rigid core ({label}): max relative error of p_in and x_f vs the closed form, all steps"),
                    0.0,
                    e_p.max(e_x),
                    1e-10,
                ));
            }
            Err(e) => rows.extend(failed(CASE, "transient model, rigid core", &e.to_string())),
        }
    }
    match transient_checks(&model, length) {
        Ok(r) => rows.extend(r),
        Err(e) => rows.extend(failed(CASE, "transient model of the deck", &e)),
    }
    // Convergence of the deforming-core model: time to reach p_in = 2.5 sigma0.
    let p = 2.5 * model.core_initial_stress;
    let exact = model.state_at_pressure(p, 8192).time;
    let errors: Vec<f64> = [2, 4, 8, 16]
        .iter()
        .map(|&n| (model.state_at_pressure(p, n).time - exact).abs() / exact)
        .collect();
    let order = (errors[2] / errors[3]).log2();
    rows.push(
        Row::absolute(
            CASE,
            "observed order of the Simpson quadrature (time at p_in = 2.5 sigma0), >= 3.5",
            4.0,
            order,
            0.5,
        )
        .note(format!(
            "relative errors at 2/4/8/16 panels: {:.3e} {:.3e} {:.3e} {:.3e}",
            errors[0], errors[1], errors[2], errors[3]
        )),
    );
    rows
}

/// How much the two onset estimators of `sandwich/inlet_pressure` move when the probe
/// pressure is wrong by a smooth relative error of 2 % rms: the deck's transient model sampled
/// as a run is (interval means at `interval` s, the same filter), multiplied by `1 + A sin(2 pi
/// m t / t_fill + phase)` for m = 1..4 and four phases (A = 2 sqrt 2 %). The onset-lift
/// crossing moves by about the pressure error (`dt / t = dp / p` on a nearly proportional
/// p(t)); the hinge fit's breakpoint of a gently bending curve moves by several times it
/// (printed, not asserted). Asserted: the crossing's rms shift per unit rms error <= 1.5.
fn onset_conditioning(
    model: &SandwichModel,
    length: f64,
    probe: f64,
    interval: f64,
) -> Result<Row, String> {
    const CASE: &str = "sandwich/model";
    use case::sandwich_model::{first_crossing, hinge_fit, moving_mean};
    let tr = model
        .transient(length, 160, 800)
        .map_err(|e| e.to_string())?;
    let fill = tr.fill_time;
    let k = case::sandwich_model::filter_half_width(interval);
    let t: Vec<f64> = (0..)
        .map(|i| (i as f64 + 0.5) * interval)
        .take_while(|&ti| ti <= fill)
        .collect();
    let p: Vec<f64> = t.iter().map(|&ti| tr.pressure_at(probe, ti)).collect();
    let delta = model.onset_lift();
    let tf = moving_mean(&t, k);
    let estimators = |p: &[f64]| -> Result<(f64, f64), String> {
        let hinge = hinge_fit(&tf, &moving_mean(p, k))
            .ok_or("no hinge fit")?
            .breakpoint;
        let lift: Vec<f64> = p.iter().map(|&x| model.lift(x)).collect();
        let crossing = first_crossing(&tf, &moving_mean(&lift, k), delta)
            .ok_or("the model's lift never reaches the onset lift")?;
        Ok((hinge, crossing))
    };
    let (hinge0, crossing0) = estimators(&p)?;
    let amplitude = 0.02 * std::f64::consts::SQRT_2;
    let (mut sh, mut sc, mut eps2, mut n) = (Vec::new(), Vec::new(), 0.0, 0usize);
    for m in 1..=4 {
        for j in 0..4 {
            let phase = 0.5 * std::f64::consts::PI * j as f64;
            let e: Vec<f64> = t
                .iter()
                .map(|&ti| {
                    amplitude * (2.0 * std::f64::consts::PI * m as f64 * ti / fill + phase).sin()
                })
                .collect();
            eps2 += e.iter().map(|x| x * x).sum::<f64>();
            n += e.len();
            let pp: Vec<f64> = p.iter().zip(&e).map(|(&x, &ei)| x * (1.0 + ei)).collect();
            let (h, c) = estimators(&pp)?;
            sh.push(h / hinge0 - 1.0);
            sc.push(c / crossing0 - 1.0);
        }
    }
    let rms_error = (eps2 / n as f64).sqrt();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let largest = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    Ok(Row::absolute(
        CASE,
        "onset estimators' conditioning: rms shift of the onset-lift crossing time per unit rms relative pressure error (16 smooth errors of 2 % rms over the fill), <= 1.5",
        0.0,
        rms(&sc) / rms_error,
        1.5,
    )
    .note(format!(
        "model onset-lift crossing {crossing0:.4e} s (lift {:.1} um), shifts rms {:.2} %, largest {:.2} %; hinge breakpoint {hinge0:.4e} s, shifts rms {:.2} % (x {:.2} the error), largest {:.2} %; rms error {:.2} %, {} samples, filter {} samples",
        delta * 1e6,
        100.0 * rms(&sc),
        100.0 * largest(&sc),
        100.0 * rms(&sh),
        rms(&sh) / rms_error,
        100.0 * largest(&sh),
        100.0 * rms_error,
        t.len(),
        2 * k + 1,
    )))
}

/// The transient model of the deck: volume balance, observed order (rms of the inlet pressure
/// history against a fine solution, grids 20/40/80 cells with 5 steps per cell), and the
/// quasi-steady limit (a stiffer core: the fill times of the two models differ at second order
/// in the gap opening, so their difference relative to the opening's effect falls with it).
fn transient_checks(model: &SandwichModel, length: f64) -> Result<Vec<Row>, String> {
    const CASE: &str = "sandwich/model";
    let solve =
        |m: &SandwichModel, n: usize| m.transient(length, n, 5 * n).map_err(|e| e.to_string());
    let reference = solve(model, 640)?;
    let onset = model.onset(64).time;
    let times: Vec<f64> = (0..=40)
        .map(|i| onset + (reference.fill_time - onset) * i as f64 / 40.0)
        .collect();
    let mut errors = Vec::new();
    let mut volume_error = 0.0f64;
    for n in [20, 40, 80] {
        let s = solve(model, n)?;
        for st in &s.states {
            let v = model.flow_rate * st.time;
            volume_error = volume_error.max((st.volume - v).abs() / v);
        }
        let (mut num, mut den) = (0.0, 0.0);
        for &t in &times {
            let a = s.state_at_time(t).inlet_pressure;
            let b = reference.state_at_time(t).inlet_pressure;
            num += (a - b).powi(2);
            den += b * b;
        }
        errors.push((num / den).sqrt());
    }
    let order = (errors[1] / errors[2]).log2();
    let mut rows = vec![
        Row::absolute(
            CASE,
            "transient: max |V - Q t| / (Q t) over the steps (resin volume balance)",
            0.0,
            volume_error,
            1e-9,
        ),
        Row::absolute(
            CASE,
            "transient: observed order of the inlet pressure history (rms vs 640 cells), >= 1.5",
            2.0,
            order,
            0.5,
        )
        .note(format!(
            "rms relative errors at 20/40/80 cells: {:.3e} {:.3e} {:.3e}; orders {:.2} {:.2}",
            errors[0],
            errors[1],
            errors[2],
            (errors[0] / errors[1]).log2(),
            order
        )),
    ];
    let mut ratios = Vec::new();
    for scale in [1.0, 16.0] {
        let m = SandwichModel {
            core_oedometric_modulus: model.core_oedometric_modulus * scale,
            ..model.clone()
        };
        let (phi0, _) = m.skin_properties(0.0);
        let rigid = phi0 * m.skin_thickness * length / m.flow_rate;
        let qs = m.state_at_front(length, 64).time;
        let tr = solve(&m, 160)?.fill_time;
        ratios.push((tr - qs) / (qs - rigid));
    }
    rows.push(
        Row::absolute(
            CASE,
            "transient vs quasi-steady fill time, (t_tr - t_qs) / (t_qs - t_rigid) at 16 x E_oed over the same at E_oed (< 0.5: the models meet for a stiff core)",
            0.0,
            (ratios[1] / ratios[0]).abs(),
            0.5,
        )
        .note(format!(
            "ratios {:.4} (deck E_oed), {:.4} (16 x); deck fill times: transient {:.4e} s, quasi-steady {:.4e} s, storage share of Q at the fill {:.3}",
            ratios[0],
            ratios[1],
            reference.fill_time,
            model.state_at_front(length, 64).time,
            reference.states.last().map_or(f64::NAN, |s| s.storage_flux_fraction)
        )),
    );
    Ok(rows)
}

/// The pressure probe of the comparison: the band `[2h, 2h + 4 dp]` (m) from the inlet, past the
/// zone where the inflow particles join the skin. Returns (band start, band end), m.
pub fn probe_band(h: f64, dp: f64) -> (f64, f64) {
    (2.0 * h, 2.0 * h + 4.0 * dp)
}

/// The probe band ([`probe_band`]) of a coupled scene, from its first particle's smoothing
/// length (its spacing without particles) and its spacing: (band start, band end), m.
pub fn scene_probe_band(scene: &case::coupled_scene::CoupledScene) -> (f64, f64) {
    let dp = scene.sph.dp;
    let h = scene
        .sph
        .particles
        .smoothing_length
        .first()
        .copied()
        .unwrap_or(dp);
    probe_band(h, dp)
}

/// Mean pressure (Pa) of the fluid particles whose x lies in `[x_lo, x_hi]` (m); `None` when the
/// band holds none.
pub fn band_pressure(p: &sph::Particles<2>, x_lo: f64, x_hi: f64) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..p.len() {
        if p.kind[i] == sph::ParticleKind::Fluid && (x_lo..=x_hi).contains(&p.position[i][0]) {
            sum += p.pressure[i];
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// What [`run_scene`] measured.
pub struct SceneRun {
    /// Interval mid-times, s.
    pub times: Vec<f64>,
    /// Interval means of the probe pressure, Pa.
    pub pressures: Vec<f64>,
    /// Front arrival at the skin's end: the time at which half of the skin's fill-map nodes in
    /// the last half particle spacing before the vent are wet, s (the model's fill time is its
    /// front reaching the skin's end).
    pub front_arrival: f64,
    /// Time at which [`FILLED`] of the skin's fill-map nodes are wet, s (`None` if not by the
    /// end of the run). A node is wet once the resin saturation of its kernel support reaches
    /// one half ([`sph::FillTracker`]); with the earlier 0.75 dp wetting radius this time
    /// measured the last dry holes of a disordered arrangement rather than the front.
    pub map_filled: Option<f64>,
    /// Interval means of the core face's lift over the probe (the displacement of the bound
    /// face along the mould wall's normal, linear between the two face nodes around the
    /// probe's mid-point), m, at `times`; NaN without a gap-bound face.
    pub lifts: Vec<f64>,
}

/// The core face's lift over a point: the two face nodes around it and their weights.
pub struct FaceProbe {
    nodes: [usize; 2],
    weights: [f64; 2],
    /// Unit normal of the mould wall, into the cavity: the lift direction.
    normal: nalgebra::Vector2<f64>,
}

impl FaceProbe {
    /// The probe of the lift of `scene`'s first gap-bound face at lateral position `x` (m)
    /// along the wall, from the face nodes' initial positions `positions`; `None` without a
    /// gap-bound face or if `x` lies beyond its nodes.
    pub fn new(
        scene: &case::coupled_scene::CoupledScene,
        positions: &[nalgebra::Vector2<f64>],
        x: f64,
    ) -> Option<Self> {
        let g = scene.gaps.first()?;
        let normal = nalgebra::Vector2::new(g.wall_normal[0], g.wall_normal[1]);
        let lateral = if normal[1] != 0.0 { 0 } else { 1 };
        let mut nodes: Vec<usize> = g.faces.iter().flat_map(|f| f.nodes().to_vec()).collect();
        // each node once (faces share their end nodes), then along the wall
        nodes.sort_unstable();
        nodes.dedup();
        nodes.sort_by(|&a, &b| positions[a][lateral].total_cmp(&positions[b][lateral]));
        let w = nodes
            .windows(2)
            .find(|w| (positions[w[0]][lateral]..=positions[w[1]][lateral]).contains(&x))?;
        let (a, b) = (positions[w[0]][lateral], positions[w[1]][lateral]);
        let f = if b > a { (x - a) / (b - a) } else { 0.0 };
        Some(Self {
            nodes: [w[0], w[1]],
            weights: [1.0 - f, f],
            normal,
        })
    }

    /// Lift (m) of the face over the probe for the nodal displacements `u`.
    pub fn lift(&self, u: &[nalgebra::Vector2<f64>]) -> f64 {
        self.weights[0] * u[self.nodes[0]].dot(&self.normal)
            + self.weights[1] * u[self.nodes[1]].dot(&self.normal)
    }
}

/// Runs a coupled scene until one filter window ([`case::sandwich_model::FILTER_WINDOW`])
/// after the front has reached the vent (or the end time); [`FILLED`] of the fill map is
/// recorded if it is reached by then.
pub fn run_scene(mut scene: case::coupled_scene::CoupledScene) -> Result<SceneRun, String> {
    let info = scene
        .sph
        .filling
        .clone()
        .ok_or("the scene has no filling data")?;
    let dp = scene.sph.dp;
    let g = info.fill_grid;
    let origin = nalgebra::Vector2::new(g.origin[0], g.origin[1]);
    let labels = info
        .preform_of_node
        .iter()
        .map(|l| l.unwrap_or(info.preform_names.len()))
        .collect();
    let mut tracker = sph::FillTracker::<2>::new(
        origin,
        g.spacing,
        [g.nx, g.ny],
        info.cavity.clone(),
        labels,
        dp,
    )
    .map_err(|e| e.to_string())?;
    let (x_lo, x_hi) = scene_probe_band(&scene);
    // fill-map nodes of the preforms in the last half spacing before the vent
    let x_end = (0..info.preform_of_node.len())
        .filter(|&k| info.preform_of_node[k].is_some())
        .map(|k| g.point(k % g.nx, k / g.nx)[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let vent_nodes: Vec<usize> = (0..info.preform_of_node.len())
        .filter(|&k| {
            info.preform_of_node[k].is_some() && g.point(k % g.nx, k / g.nx)[0] >= x_end - 0.5 * dp
        })
        .collect();
    let end = scene.sph.end_time;
    let every = scene.sph.output.history_interval;
    let face_probe = FaceProbe::new(&scene, scene.fem_model.mesh.nodes(), 0.5 * (x_lo + x_hi));
    let mut run = scene.simulation()?;
    // Time-weighted means of the inlet probe over each history interval, at the interval's
    // mid-time (the probe carries acoustic and particle-entry noise).
    let (mut t, mut p, mut lifts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut sum, mut span, mut start) = (0.0, 0.0, 0.0);
    let mut lift_sum = 0.0;
    let mut next = every;
    let mut fill_time = None;
    let mut front_arrival = None;
    while run.sim.time() < end {
        let info = run.step()?;
        tracker.update(info.time, &run.sim.sph().particles);
        if let Some(v) = band_pressure(&run.sim.sph().particles, x_lo, x_hi) {
            sum += v * info.dt;
            span += info.dt;
        }
        if let Some(f) = &face_probe {
            lift_sum += f.lift(run.sim.fem().displacements()) * info.dt;
        }
        if info.time >= next {
            let mid = 0.5 * (start + info.time);
            let interval = info.time - start;
            t.push(mid);
            p.push(if span > 0.0 { sum / span } else { f64::NAN });
            lifts.push(if face_probe.is_some() && interval > 0.0 {
                lift_sum / interval
            } else {
                f64::NAN
            });
            (sum, span, start, lift_sum) = (0.0, 0.0, info.time, 0.0);
            next += every;
        }
        if front_arrival.is_none() {
            let wet = vent_nodes
                .iter()
                .filter(|&&k| tracker.fill_times()[k].is_finite())
                .count();
            if 2 * wet >= vent_nodes.len() && !vent_nodes.is_empty() {
                front_arrival = Some(info.time);
            }
        }
        if fill_time.is_none() && tracker.total_filled_fraction() >= FILLED {
            fill_time = Some(info.time);
        }
        // stop one filter window after the front's arrival (the compared window ends there at
        // the latest and the centred mean needs half a window beyond it)
        if front_arrival.is_some_and(|f| info.time >= f + case::sandwich_model::FILTER_WINDOW) {
            break;
        }
    }
    let front_arrival = front_arrival.ok_or_else(|| {
        format!(
            "the front did not reach the vent by t = {} s ({:.1} % of the skin's fill map wet)",
            run.sim.time(),
            100.0 * tracker.total_filled_fraction()
        )
    })?;
    Ok(SceneRun {
        times: t,
        pressures: p,
        front_arrival,
        map_filled: fill_time,
        lifts,
    })
}

fn inlet_pressure(quick: bool) -> Vec<Row> {
    let overrides = if quick { short_skin() } else { Vec::new() };
    inlet_pressure_with(&overrides)
}

/// The quick version of the case: the deck's problem at half its length scale along the skin,
/// at the deck's dp = 0.25 mm (8 particles across the 2 mm skin; at dp = 0.5 mm the probe row
/// reads 11.27 %, README sandwich session 11). The skin and the core are 25 mm long, the
/// initial stress (20 kPa) and the core's modulus (0.5 MPa) are halved with the pressures
/// (`p ~ mu Q L / (K t0)`), so that the core starts to deform at the same fraction of the fill
/// (0.38) and opens the gap by the same amount; times are halved. A quarter of the cost of the
/// full-length skin at the same dp.
pub fn short_skin() -> Vec<String> {
    [
        "case.end_time=0.04",
        "mould.outline=[[0.0, 0.0], [0.025, 0.0], [0.025, 0.007], [0.0, 0.007]]",
        "preform.0.shape={ type = \"box\", min = [0.0, 0.0], max = [0.025, 0.002] }",
        "solid.0.mesh={ origin = [0.0, 0.002], size = [0.025, 0.005], divisions = [25, 5] }",
        "solid.0.material.young_modulus=5.0e5",
        "solid.0.material.initial_stress=[[0.0, 0.0], [0.0, -2.0e4]]",
        "vent.0.segment=[[0.025, 0.0], [0.025, 0.002]]",
        "output.frame_interval=0.002",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// The `sandwich/inlet_pressure` rows of the deck with `overrides` (diagnostics: the quick
/// short skin, dp = 0.5 mm at full length, the deck itself).
fn inlet_pressure_with(overrides: &[String]) -> Vec<Row> {
    const CASE: &str = "sandwich/inlet_pressure";
    let overrides = overrides.to_vec();
    let scene = match deck_model(&overrides) {
        Ok(s) => s,
        Err(e) => return failed(CASE, "scene of the deck", &e),
    };
    let model = match &scene.model {
        Ok(m) => m.clone(),
        Err(e) => return failed(CASE, "model of the deck", e),
    };
    let (x_lo, x_hi) = scene_probe_band(&scene);
    let dp = scene.sph.dp;
    let length = skin_length(&scene);
    let interval = scene.sph.output.history_interval;
    let c0 = scene.sph.config.eos.sound_speed(scene.sph.config.eos.rho0);
    let started = std::time::Instant::now();
    let r = match run_scene(scene) {
        Ok(x) => x,
        Err(e) => return failed(CASE, "coupled run", &e),
    };
    let (t, p, fill) = (&r.times, &r.pressures, r.front_arrival);
    let map_filled = r
        .map_filled
        .map_or("not by the end of the run".to_string(), |v| {
            format!("{v:.4e} s")
        });
    let wall = started.elapsed().as_secs_f64();
    // The reference is the transient model; the window ends when the run or the model has
    // filled the skin.
    let transient = match model.transient(length, 160, 800) {
        Ok(s) => s,
        Err(e) => return failed(CASE, "transient model of the deck", &e.to_string()),
    };
    let model_fill = transient.fill_time;
    let probe = 0.5 * (x_lo + x_hi);
    let onset = model.onset(64).time;
    let k = case::sandwich_model::filter_half_width(interval);
    let c = transient.compare_filtered(t, p, probe, fill.min(model_fill), onset, k);
    let raw = transient.compare(t, p, probe, fill.min(model_fill), onset);
    // The onset of the core's deformation: the face over the probe lifted by the model's
    // onset lift, run and model series through the same filter.
    if !r.lifts.iter().any(|l| l.is_finite()) {
        return failed(
            CASE,
            "onset of the core's deformation",
            &format!(
                "no lift recorded: the scene has no gap-bound core face over the probe at x = {} m",
                0.5 * (x_lo + x_hi)
            ),
        );
    }
    let delta = model.onset_lift();
    let t_end = fill.min(model_fill);
    let (mut lt, mut lr, mut lm) = (Vec::new(), Vec::new(), Vec::new());
    for (&ti, &li) in t.iter().zip(&r.lifts) {
        if li.is_finite() && ti <= t_end * (1.0 + 1e-9) {
            lt.push(ti);
            lr.push(li);
            lm.push(model.lift(transient.pressure_at(probe, ti)));
        }
    }
    let (lt, lr, lm) = (
        case::sandwich_model::moving_mean(&lt, k),
        case::sandwich_model::moving_mean(&lr, k),
        case::sandwich_model::moving_mean(&lm, k),
    );
    let crossing = |y: &[f64], level: f64| {
        case::sandwich_model::first_crossing(&lt, y, level).unwrap_or(f64::NAN)
    };
    let lift_note = format!(
        "onset lift {:.1} um (mu Q tc^2 / (K0 t0 E_oed)); crossings of 0.5x / 2x it: run {:.4e} / {:.4e} s, model {:.4e} / {:.4e} s; lift over the probe at the window's end {:.1} um (model {:.1} um); largest lift before the model's onset (p_in = sigma0 at {onset:.4e} s) {:.2} um; hinge fits of p_in(t) (ill-conditioned, not asserted: README sandwich session 12): run {:.4e} s, model {:.4e} s ({:+.2} %)",
        delta * 1e6,
        crossing(&lr, 0.5 * delta),
        crossing(&lr, 2.0 * delta),
        crossing(&lm, 0.5 * delta),
        crossing(&lm, 2.0 * delta),
        lr.last().copied().unwrap_or(f64::NAN) * 1e6,
        lm.last().copied().unwrap_or(f64::NAN) * 1e6,
        lt.iter()
            .zip(&lr)
            .filter(|(&ti, _)| ti < onset)
            .fold(0.0f64, |a, (_, &l)| a.max(l))
            * 1e6,
        c.onset_run.unwrap_or(f64::NAN),
        c.onset_model_fit.unwrap_or(f64::NAN),
        100.0 * (c.onset_run.unwrap_or(f64::NAN) / c.onset_model_fit.unwrap_or(f64::NAN) - 1.0),
    );
    let qs_fill = model.state_at_front(length, 64).time;
    let qs = model.compare_filtered(t, p, probe, fill.min(qs_fill), 64, k);
    let note = format!(
        "dp = {dp} m, front at the vent at {fill:.4e} s, 99 % of the fill map wet at {map_filled} (transient model {model_fill:.4e} s, quasi-steady {qs_fill:.4e} s; {wall:.1} s wall); rms error {:.2} % over {} samples (quasi-steady: max {:.2} %, rms {:.2} %); final p_in {:.4e} Pa (model {:.4e}); model onset (p_in = sigma0) {:.4e} s",
        100.0 * c.pressure_error_rms,
        c.samples,
        100.0 * qs.pressure_error_max,
        100.0 * qs.pressure_error_rms,
        c.final_pressure_run,
        c.final_pressure_model,
        c.onset_model,
    );
    let note = format!(
        "time filter: centred mean of {} intervals of {interval:.1e} s ({:.1e} s, longer than the acoustic period 4 L / c0 = {:.2e} s of the full skin, c0 = {c0:.1} m/s) on run and model alike; unfiltered interval means: max {:.2} %, rms {:.2} %, slope change {:.4e} s (model fit {:.4e} s); hinge fits on the filtered series: run {:.4e} s (residual rms {:.0} Pa), model {:.4e} s (residual rms {:.0} Pa); {note}",
        2 * k + 1,
        (2 * k + 1) as f64 * interval,
        4.0 * length / c0,
        100.0 * raw.pressure_error_max,
        100.0 * raw.pressure_error_rms,
        raw.onset_run.unwrap_or(f64::NAN),
        raw.onset_model_fit.unwrap_or(f64::NAN),
        c.onset_run.unwrap_or(f64::NAN),
        c.fit_rms_run,
        c.onset_model_fit.unwrap_or(f64::NAN),
        c.fit_rms_model,
    );
    vec![
        Row::with_error(
            CASE,
            "probe pressure near the inlet, second half of the fill: max |p - p_model| / p_model (transient model)",
            c.final_pressure_model,
            c.final_pressure_run,
            c.pressure_error_max,
            crate::ErrorKind::Relative,
            0.10,
        )
        .note(note),
        Row::relative(
            CASE,
            "fill time: front at the vent (half the skin's fill-map nodes there wet) vs the transient model's front at the skin's end, s",
            model_fill,
            fill,
            0.10,
        ),
        Row::relative(
            CASE,
            "onset of the core's deformation: time at which the core face over the probe has lifted by the onset lift (filtered run vs filtered transient model), s",
            crossing(&lm, delta),
            crossing(&lr, delta),
            0.10,
        )
        .note(lift_note),
    ]
}

/// The penalty contact of a coupled run's fluid particles with its FE faces, evaluated apart
/// from the run (diagnostics): the fluid positions and the contact result.
#[cfg(test)]
fn fluid_contact(
    sim: &coupled::CoupledSimulation<2>,
    contact: &mut contact::PenaltyContact<2>,
) -> (Vec<nalgebra::Vector2<f64>>, contact::ContactResult<2>) {
    let p = &sim.sph().particles;
    let fem = sim.fem();
    let (mut xs, mut vs, mut ms) = (vec![], vec![], vec![]);
    for i in 0..p.len() {
        if p.kind[i] == sph::ParticleKind::Fluid {
            xs.push(p.position[i]);
            vs.push(p.velocity[i]);
            ms.push(p.mass[i]);
        }
    }
    let c = contact
        .compute(&xs, &vs, &ms, fem.positions(), fem.velocities())
        .unwrap();
    (xs, c)
}

#[cfg(test)]
mod tests {
    /// The face probe of the deck interpolates the face nodes' displacement along the mould
    /// wall's normal linearly between the two nodes around the probe: exact for a field linear
    /// in x, blind to the displacement along the wall.
    #[test]
    fn the_face_probe_reads_the_lift_between_the_face_nodes() {
        let scene = super::deck_model(&[]).unwrap();
        let nodes = scene.fem_model.mesh.nodes();
        let (x_lo, x_hi) = super::scene_probe_band(&scene);
        let x = 0.5 * (x_lo + x_hi);
        let probe = super::FaceProbe::new(&scene, nodes, x).unwrap();
        // u_y = 1e-5 + 2e-3 x, u_x arbitrary: the lift over x is 1e-5 + 2e-3 x
        let u: Vec<nalgebra::Vector2<f64>> = nodes
            .iter()
            .map(|p| nalgebra::Vector2::new(7e-4 * p[1], 1e-5 + 2e-3 * p[0]))
            .collect();
        let expected = 1e-5 + 2e-3 * x;
        assert!(
            (probe.lift(&u) - expected).abs() <= 1e-15,
            "lift {} m, expected {expected} m",
            probe.lift(&u)
        );
        // beyond the face: no probe
        assert!(super::FaceProbe::new(&scene, nodes, 1.0).is_none());
    }

    /// Regression: the sandwich deck at dp = 0.5 mm must not throw particles. With tension
    /// allowed in the EOS (no `min_pressure`) the first resin rows entering the empty skin
    /// clumped (tensile instability) and moved at 5-12 m/s within 2 ms, against the 1 m/s pore
    /// speed at the gate, hammering the light core face (face nodes at 5-30 m/s); the full run
    /// went unstable at t = 0.061 s.
    #[test]
    fn the_sandwich_front_enters_without_tensile_clumping() {
        let mut scene = super::deck_model(&["solver.dp=5e-4".into()]).unwrap();
        let q = 1e-3 / (0.5 * 2e-3); // gate pore speed Q / (phi A), m/s
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = scene.simulation().unwrap();
        let (mut fluid_max, mut face_max) = (0.0f64, 0.0f64);
        while run.sim.time() < 2.5e-3 {
            run.step().unwrap();
            let p = &run.sim.sph().particles;
            for i in 0..p.len() {
                if p.kind[i] == sph::ParticleKind::Fluid {
                    fluid_max = fluid_max.max(p.velocity[i].norm());
                }
            }
            for &n in &face {
                face_max = face_max.max(run.sim.fem().velocities()[n].norm());
            }
        }
        eprintln!("max fluid speed {fluid_max} m/s, max core face node speed {face_max} m/s (pore speed {q} m/s)");
        assert!(fluid_max < 2.0 * q, "fluid particles at {fluid_max} m/s");
        assert!(face_max < 0.5 * q, "core face nodes at {face_max} m/s");
    }
}

#[cfg(test)]
mod rigid_phase {
    /// The shipped deck at dp = 0.5 mm with boundary particles on the core face
    /// (`solid.contact.boundary_particles`) and alpha = 0.02, in the rigid phase (t < 0.02 s,
    /// where the 1D model is the closed form `dp/dx = mu Q / (K0 t0)`): over x in [3, 12] mm in
    /// the last 2 ms before t = 0.016 s, the resin volume per length must fill the 2 mm skin
    /// (volume thickness within 5 %: the penalty face alone gives +13 %, a dense particle row
    /// along the face), the flux through it must be Q within 5 % and the pressure gradient the
    /// closed form within 10 %. (Earlier, over [3, 8] mm before 0.012 s, the thickness reads
    /// +6.3 %: the first 2 ms of the entry are not settled.) Known failure, not loosened:
    /// volume thickness +5.26 % (5 %), flux -1.73 %, dp/dx +6.03 % (the penalty face alone:
    /// +13 %, -1.5 %, +1.6 %).
    #[test]
    #[ignore = "known failure: volume thickness +5.26 % (5 %) with face boundary particles; penalty face +13 %"]
    fn the_rigid_skin_holds_its_thickness_and_darcy_gradient() {
        let dp = 5e-4;
        let end = 0.016;
        let mut scene = super::deck_model(&[
            format!("solver.dp={dp}"),
            "solid.0.contact.boundary_particles={face=\"ymin\"}".into(),
            "fluid.artificial_viscosity.alpha=0.02".into(),
        ])
        .unwrap();
        let mut run = scene.simulation().unwrap();
        let (x0, x1) = (3e-3, end - 4e-3);
        let mut prof = super::diagnose_rigid::Profile::default();
        let mut steps = 0u64;
        while run.sim.time() < end {
            run.step().unwrap();
            steps += 1;
            if run.sim.time() > end - 2e-3 && steps.is_multiple_of(20) {
                prof.add(&run.sim.sph().particles, x0, x1, dp);
            }
        }
        let (t_eff, flux, slope) = prof.summary(x0, x1);
        let (mu, q, k0, t0) = (0.1, 1e-3, 2.5e-8, 2e-3);
        let closed = mu * q / (k0 * t0);
        eprintln!(
            "volume thickness {:.4} mm (skin 2 mm, {:+.2} %), flux {flux:.4e} m^2/s ({:+.2} % of Q), dp/dx {slope:.4e} Pa/m ({:+.2} % of the closed form)",
            1e3 * t_eff,
            100.0 * (t_eff / t0 - 1.0),
            100.0 * (flux / q - 1.0),
            100.0 * (slope / closed - 1.0)
        );
        assert!(
            (t_eff / t0 - 1.0).abs() < 0.05,
            "volume thickness {t_eff} m"
        );
        assert!((flux / q - 1.0).abs() < 0.05, "flux {flux} m^2/s");
        assert!((slope / closed - 1.0).abs() < 0.10, "dp/dx {slope} Pa/m");
    }
}

/// The skin alone between two Adami walls (no core, no contact, no gap medium), the deck's
/// gate, probe and filter, in the rigid phase where the 1D model is the closed form
/// `p = mu Q (x_f - x) / (K0 t0)`, `x_f = Q t / (phi0 t0)` (tests and diagnostics).
/// The deck overrides of the ignored sandwich diagnostics: `SANDWICH_SHORT=1` the quick short
/// skin (at the deck's dp = 0.25 mm since session 11; `SANDWICH_SET=solver.dp=5e-4` for the
/// coarse one), else the deck at dp = 0.5 mm, plus `SANDWICH_SET` (comma-separated
/// `key=value`, applied last).
#[cfg(test)]
fn diagnostic_overrides() -> Vec<String> {
    let mut set: Vec<String> = if std::env::var("SANDWICH_SHORT").is_ok() {
        short_skin()
    } else {
        vec!["solver.dp=5e-4".into()]
    };
    if let Ok(v) = std::env::var("SANDWICH_SET") {
        set.extend(v.split(',').map(String::from));
    }
    set
}

pub mod between_walls {
    /// Runs the skin between two walls at `dp` (m) to `end` (s) with the deck `overrides`;
    /// `darcy`: the paper's eq 3 in the skin (no viscous stress, the drag keeps mu). Returns
    /// the filtered probe series `(t, p_probe, p_closed)` (s, Pa, Pa).
    pub fn probe_series(
        dp: f64,
        end: f64,
        overrides: &[String],
        darcy: bool,
    ) -> Result<Vec<(f64, f64, f64)>, String> {
        let (Some(start), Some(stop)) =
            (super::DECK.find("[[solid]]"), super::DECK.find("[[inlet]]"))
        else {
            return Err("the shipped deck has no [[solid]] / [[inlet]] table to strip".into());
        };
        let deck = format!("{}{}", &super::DECK[..start], &super::DECK[stop..])
            .replace("[0.05, 0.007], [0.0, 0.007]", "[0.05, 0.002], [0.0, 0.002]")
            .replace(
                "gap = { solid = \"core\", face = \"ymin\", wall_point = [0.0, 0.0], wall_normal = [0.0, 1.0], porosity_law = { type = \"fibre_conservation\", fibre_volume_fraction = 0.5 }, permeability_law = { type = \"kozeny_carman\", constant = 5e-8 }, gate_medium = \"gap\" }",
                "",
            );
        if deck.contains("[[solid]]")
            || deck.contains("gap = {")
            || !deck.contains("[0.05, 0.002], [0.0, 0.002]")
        {
            return Err(
                "the between-walls deck no longer strips the core from the shipped deck".into(),
            );
        }
        let mut set = vec![format!("solver.dp={dp}"), format!("case.end_time={end}")];
        set.extend(overrides.iter().cloned());
        // the paper's eq 3 (no viscous stress in the porous skin, the drag keeps mu) or eq 2,
        // whatever the shipped deck sets
        set.push(if darcy {
            "fluid.momentum=\"darcy\"".into()
        } else {
            "fluid.momentum=\"brinkman\"".into()
        });
        let loaded = case::parse(std::path::Path::new("skin.toml"), &deck, &set)
            .map_err(|e| e.to_string())?;
        let scene = match case::scene::build_with(&loaded, &case::BuildOptions::default())
            .map_err(|e| e.to_string())?
        {
            case::Scene::Sph2(s) => s,
            _ => return Err("the between-walls deck did not build a 2D SPH scene".into()),
        };
        let h = scene.particles.smoothing_length[0];
        let (a, b) = super::probe_band(h, dp);
        if matches!(scene.config.viscosity, sph::Viscosity::Inviscid) != darcy {
            return Err(format!(
                "fluid.momentum = {} did not {} the viscous stress",
                if darcy { "\"darcy\"" } else { "\"brinkman\"" },
                if darcy { "drop (eq 3)" } else { "keep (eq 2)" }
            ));
        }
        let mut sim =
            sph::Simulation::new(scene.particles, scene.config).map_err(|e| e.to_string())?;
        let (mu, q, k0, t0, phi0) = (0.1, 1e-3, 2.5e-8, 2e-3, 0.5);
        let (mut sum, mut span, mut start_t) = (0.0, 0.0, 0.0);
        let mut next = 4e-4;
        let (mut ts, mut ps) = (vec![], vec![]);
        while sim.time() < end {
            let info = sim
                .step()
                .map_err(|e| format!("step at t = {} s: {e}", sim.time()))?;
            if let Some(v) = super::band_pressure(&sim.particles, a, b) {
                sum += v * info.dt;
                span += info.dt;
            }
            if sim.time() >= next {
                ts.push(0.5 * (start_t + sim.time()));
                ps.push(if span > 0.0 { sum / span } else { f64::NAN });
                (sum, span, start_t) = (0.0, 0.0, sim.time());
                next += 4e-4;
            }
        }
        let k = case::sandwich_model::filter_half_width(4e-4);
        let ok: Vec<usize> = (0..ts.len()).filter(|&i| ps[i].is_finite()).collect();
        let t: Vec<f64> = ok.iter().map(|&i| ts[i]).collect();
        let p: Vec<f64> = ok.iter().map(|&i| ps[i]).collect();
        let (tf, pf) = (
            case::sandwich_model::moving_mean(&t, k),
            case::sandwich_model::moving_mean(&p, k),
        );
        Ok(tf
            .iter()
            .zip(&pf)
            .map(|(&t, &p)| {
                let xf = q * t / (phi0 * t0);
                (t, p, (mu * q * (xf - 0.5 * (a + b)) / (k0 * t0)).max(0.0))
            })
            .collect())
    }

    /// The between-walls skin with the deck's eq 2 (the viscous stress of mu in the porous
    /// skin, no-slip Adami walls: a Brinkman layer of width ~ sqrt(K / phi) = 0.22 mm at each
    /// wall, which the 1D Darcy model does not have), alpha = 0.02, dp = 0.5 mm, the rows of
    /// `sandwich/skin_between_walls` (eq 3, which passes: session 9 4.25 %). Known failure, not
    /// loosened: +14 to +16 % (session 9). Session 6 read +0.7 to +3.7 % only because the walls
    /// were then open space to the porous map (the 4.2 transition band straddled them: a first
    /// row of lower drag along each wall that hid the Brinkman excess); since the walls carry
    /// the preform (83b7d0d) it shows.
    #[test]
    #[ignore = "known failure: +14 to +16 % of the closed form (5 %): the viscous stress at no-slip walls (a Brinkman layer) in the porous skin"]
    fn the_viscous_skin_between_two_walls_meets_the_closed_form() {
        let rows = super::skin_between_walls_rows(&[5e-4], false);
        for r in &rows {
            eprintln!("{} {:.4} {}", r.quantity, r.error, r.note);
        }
        assert!(rows.iter().all(|r| r.passed()));
    }
}

#[cfg(test)]
mod diagnose_quick_row {
    /// The skin alone between two Adami walls (no core, no contact), the same gate, probe and
    /// filter: the probe pressure against the rigid closed form to t = 0.03 s (ignored).
    /// `SANDWICH_DP` (m), `SANDWICH_SET` (deck overrides), `SANDWICH_DARCY=1` the paper's
    /// eq 3 in the skin (no viscous stress, the drag keeps mu).
    #[test]
    #[ignore]
    fn rigid_skin_between_walls() {
        let dp: f64 = std::env::var("SANDWICH_DP")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(5e-4);
        let set: Vec<String> = std::env::var("SANDWICH_SET")
            .ok()
            .into_iter()
            .flat_map(|v| v.split(',').map(String::from).collect::<Vec<_>>())
            .collect();
        let s = super::between_walls::probe_series(
            dp,
            0.03,
            &set,
            std::env::var("SANDWICH_DARCY").is_ok(),
        )
        .unwrap();
        for x in s.iter().step_by(4) {
            eprintln!("{:.5} {:.0} {:.0} {:.4}", x.0, x.1, x.2, x.1 / x.2 - 1.0);
        }
    }

    /// The filtered probe series of the quick run against the transient model (ignored).
    #[test]
    #[ignore]
    fn sandwich_quick_series() {
        let mut set = vec!["solver.dp=5e-4".to_string()];
        if let Ok(v) = std::env::var("SANDWICH_SET") {
            set.extend(v.split(',').map(String::from));
        }
        let scene = super::deck_model(&set).unwrap();
        let model = scene.model.clone().unwrap();
        let length = super::skin_length(&scene);
        let h = scene.sph.particles.smoothing_length[0];
        let (a, b) = super::probe_band(h, scene.sph.dp);
        let tr = model.transient(length, 160, 800).unwrap();
        let r = super::run_scene(scene).unwrap();
        eprintln!(
            "front at the vent {:.4e} s (model {:.4e} s)",
            r.front_arrival, tr.fill_time
        );
        let k = case::sandwich_model::filter_half_width(4e-4);
        let ok: Vec<usize> = (0..r.times.len())
            .filter(|&i| r.pressures[i].is_finite())
            .collect();
        let t: Vec<f64> = ok.iter().map(|&i| r.times[i]).collect();
        let p: Vec<f64> = ok.iter().map(|&i| r.pressures[i]).collect();
        let pm: Vec<f64> = t
            .iter()
            .map(|&x| tr.pressure_at(0.5 * (a + b), x))
            .collect();
        let (tf, pf, mf) = (
            case::sandwich_model::moving_mean(&t, k),
            case::sandwich_model::moving_mean(&p, k),
            case::sandwich_model::moving_mean(&pm, k),
        );
        for i in 0..tf.len() {
            eprintln!(
                "{:.5} {:.0} {:.0} {:.4}",
                tf[i],
                pf[i],
                mf[i],
                pf[i] / mf[i] - 1.0
            );
        }
    }

    /// The full `sandwich/inlet_pressure` rows (the deck's dp; ignored: an hour on 2 cores).
    #[test]
    #[ignore]
    fn sandwich_full_rows() {
        let set: Vec<String> = std::env::var("SANDWICH_SET")
            .ok()
            .map(|v| v.split(',').map(String::from).collect())
            .unwrap_or_default();
        for r in super::inlet_pressure_with(&set) {
            eprintln!(
                "{} | ref {:.4e} | run {:.4e} | err {:.4} (tol {}) | {}",
                r.quantity, r.reference, r.result, r.error, r.tolerance, r.note
            );
        }
    }

    /// The `sandwich/inlet_pressure` rows at dp = 0.5 mm over the deck's full 50 mm skin
    /// (ignored: 5-7 minutes on 2 cores), or with `SANDWICH_SHORT=1` the quick short skin.
    #[test]
    #[ignore]
    fn sandwich_quick_rows() {
        let set = super::diagnostic_overrides();
        for r in super::inlet_pressure_with(&set) {
            eprintln!(
                "{} | ref {:.4e} | run {:.4e} | err {:.4} (tol {}) | {}",
                r.quantity, r.reference, r.result, r.error, r.tolerance, r.note
            );
        }
    }
}

#[cfg(test)]
mod diagnose {
    //! Interface diagnostics of the sandwich run (ignored: minutes). `SANDWICH_DP` (m, default
    //! 5e-4) and `SANDWICH_END` (s, default 0.05).
    use std::collections::BTreeMap;

    #[test]
    #[ignore]
    fn sandwich_interface_profiles() {
        let dp: f64 = std::env::var("SANDWICH_DP")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(5e-4);
        let end: f64 = std::env::var("SANDWICH_END")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.05);
        let mut set = vec![format!("solver.dp={dp}")];
        if let Ok(v) = std::env::var("SANDWICH_SET") {
            set.extend(v.split(',').map(String::from));
        }
        let mut scene = super::deck_model(&set).unwrap();
        let model = scene.model.clone().unwrap();
        let length = super::skin_length(&scene);
        let tr = model.transient(length, 160, 800).unwrap();
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = scene.simulation().unwrap();
        let nb = 20usize;
        let bw = length / nb as f64;
        let window = 2e-3;
        let samples = [0.02, 0.03, 0.04, 0.05];
        // per bin: [p all, n, p face row, n, p wall row, n, face load, face uy, k]
        let mut acc: BTreeMap<usize, [f64; 10]> = BTreeMap::new();
        let mut next = 0usize;
        let mut contact = run.sim.contact().clone();
        let mut steps = 0u64;
        let t0 = model.skin_thickness;
        while run.sim.time() < end.min(*samples.last().unwrap()) + 1e-9 {
            run.step().unwrap();
            steps += 1;
            let t = run.sim.time();
            if next >= samples.len() {
                break;
            }
            if t > samples[next] - window && steps.is_multiple_of(10) {
                let p = &run.sim.sph().particles;
                let fem = run.sim.fem();
                let (mut xs, mut vs, mut ms, mut idx, mut sl) =
                    (vec![], vec![], vec![], vec![], vec![]);
                for i in 0..p.len() {
                    if p.kind[i] == sph::ParticleKind::Fluid {
                        xs.push(p.position[i]);
                        vs.push(p.velocity[i]);
                        ms.push(p.mass[i]);
                        idx.push(i);
                        sl.push(1.0 / p.porosity[i]);
                    }
                }
                let mut c = contact
                    .compute_with_face_load(
                        &xs,
                        &vs,
                        &ms,
                        fem.positions(),
                        fem.velocities(),
                        Some(&sl),
                    )
                    .unwrap();
                if let Some(fp) = run.sim.face_particles() {
                    let k = run.sim.sph().config.kernel;
                    let per = run.sim.sph().config.periodic;
                    fp.add_reaction_load(p, k, &per, true, &mut c.node_forces);
                }
                // face height per bin: face nodes' mean y
                let mut face_y = vec![(0.0, 0usize); nb];
                for &n in &face {
                    let x = fem.positions()[n];
                    let b = ((x[0] / bw) as usize).min(nb - 1);
                    face_y[b].0 += x[1];
                    face_y[b].1 += 1;
                    let e = acc.entry(b).or_insert([0.0; 10]);
                    e[6] += c.node_forces[n][1];
                    e[7] += fem.displacements()[n][1];
                    e[9] += 1.0;
                }
                for (k, &i) in idx.iter().enumerate() {
                    let x = xs[k];
                    if !(0.0..length).contains(&x[0]) {
                        continue;
                    }
                    let b = ((x[0] / bw) as usize).min(nb - 1);
                    let fy = face_y[b].0 / face_y[b].1.max(1) as f64;
                    let e = acc.entry(b).or_insert([0.0; 10]);
                    e[0] += p.pressure[i];
                    e[1] += 1.0;
                    if x[1] > fy - dp {
                        e[2] += p.pressure[i];
                        e[3] += 1.0;
                    }
                    if x[1] < dp {
                        e[4] += p.pressure[i];
                        e[5] += 1.0;
                    }
                }
                for b in 0..nb {
                    let e = acc.entry(b).or_insert([0.0; 10]);
                    e[8] += 1.0;
                }
            }
            if t >= samples[next] {
                let ts = samples[next];
                eprintln!(
                    "t = {ts} s (window {window} s, dp {dp} m, {steps} steps); model front {:.4e} m, inlet p {:.4e} Pa",
                    tr.state_at_time(ts - 0.5 * window).front,
                    tr.state_at_time(ts - 0.5 * window).inlet_pressure
                );
                eprintln!("  x_mm  p_model  p_sph  p_facerow  p_wallrow  face_load  face_uy_um  model_open_um  open_of_face_load_um  n/sample");
                let (mut sum_load, mut sum_p) = (0.0, 0.0);
                for (b, e) in &acc {
                    let xc = (*b as f64 + 0.5) * bw;
                    let pm = tr.pressure_at(xc, ts - 0.5 * window);
                    let k = e[8].max(1.0);
                    let load = e[6] / k / bw;
                    let ps = e[0] / e[1].max(1.0);
                    if e[1] > 0.0 {
                        sum_load += load * bw;
                        sum_p += ps * bw;
                    }
                    eprintln!(
                        "  {:5.2} {:8.0} {:8.0} {:8.0} {:8.0} {:9.0} {:9.2} {:9.2} {:9.2} {:6.1}",
                        1e3 * xc,
                        pm,
                        ps,
                        e[2] / e[3].max(1.0),
                        e[4] / e[5].max(1.0),
                        load,
                        1e6 * e[7] / e[9].max(1.0),
                        1e6 * (model.gap(pm) - t0),
                        1e6 * (model.gap(load + model.core_initial_stress * 0.0) - t0),
                        e[1] / k
                    );
                }
                eprintln!("  integral: face load {sum_load:.4e} N/m, SPH p over the filled bins {sum_p:.4e} N/m");
                acc.clear();
                next += 1;
            }
        }
    }
}

#[cfg(test)]
mod diagnose_rows {
    use sph::kernel::Kernel;

    /// Per-row pressure, density, porosity and the bottom wall load at t = 0.04, 0.05 s.
    #[test]
    #[ignore]
    fn sandwich_row_profiles() {
        let dp: f64 = std::env::var("SANDWICH_DP")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(5e-4);
        let mut scene = super::deck_model(&[format!("solver.dp={dp}")]).unwrap();
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = scene.simulation().unwrap();
        let mut contact = run.sim.contact().clone();
        let samples = [0.04, 0.05];
        let window = 2e-3;
        let (x0, x1) = (0.0, 0.01); // the inlet region
        let nrows = (2.2e-3 / dp).ceil() as usize + 1;
        let mut next = 0;
        let mut steps = 0u64;
        // per row: p, eta/phi, phi, n ; loads: face, bottom wall; samples
        let mut rows = vec![[0.0f64; 4]; nrows];
        let (mut face_load, mut wall_load, mut k) = (0.0, 0.0, 0.0);
        let kernel = sph::kernel::WendlandC2;
        while next < samples.len() {
            run.step().unwrap();
            steps += 1;
            let t = run.sim.time();
            if t > samples[next] - window && steps.is_multiple_of(10) {
                let p = &run.sim.sph().particles;
                let fem = run.sim.fem();
                let (_, c) = super::fluid_contact(&run.sim, &mut contact);
                for &n in &face {
                    let x = fem.positions()[n][0];
                    if (x0..=x1).contains(&x) {
                        // trapezoid ends get half weight
                        let wgt = if x == x0 || x == x1 { 0.5 } else { 1.0 };
                        face_load += wgt * c.node_forces[n][1];
                    }
                }
                for i in 0..p.len() {
                    let xi = p.position[i];
                    if p.kind[i] == sph::ParticleKind::Fluid && (x0..x1).contains(&xi[0]) {
                        let r = ((xi[1] / dp).floor().max(0.0) as usize).min(nrows - 1);
                        rows[r][0] += p.pressure[i];
                        rows[r][1] += p.density[i] / p.porosity[i];
                        rows[r][2] += p.porosity[i];
                        rows[r][3] += 1.0;
                        // bottom wall on this particle (y component)
                        for w in 0..p.len() {
                            if p.kind[w] != sph::ParticleKind::Wall || p.position[w][1] > 0.0 {
                                continue;
                            }
                            let rab = xi - p.position[w];
                            let d = rab.norm();
                            let h = p.smoothing_length[i];
                            if d >= 2.0 * h {
                                continue;
                            }
                            let va = p.mass[i] / p.density[i];
                            let vw = p.mass[w] / p.density[w];
                            let f = <sph::WendlandC2 as Kernel<2>>::gradient_factor(&kernel, d, h);
                            // force on a: -va vw (pa + pw) grad_a W
                            wall_load += -va * vw * (p.pressure[i] + p.pressure[w]) * f * rab[1];
                        }
                    }
                }
                k += 1.0;
            }
            if t >= samples[next] {
                let len = x1 - x0;
                eprintln!(
                    "t = {} s, x in [{x0}, {x1}] m: face load {:.0} Pa, bottom wall load on the fluid {:.0} Pa",
                    samples[next],
                    -face_load / k / len,
                    wall_load / k / len
                );
                for (r, e) in rows.iter().enumerate() {
                    if e[3] > 0.0 {
                        eprintln!(
                            "  row {r} (y {:.2}-{:.2} mm): p {:.0} Pa, rho {:.3}, phi {:.4}, n {:.1}",
                            1e3 * r as f64 * dp,
                            1e3 * (r + 1) as f64 * dp,
                            e[0] / e[3],
                            e[1] / e[3],
                            e[2] / e[3],
                            e[3] / k
                        );
                    }
                }
                rows = vec![[0.0f64; 4]; nrows];
                (face_load, wall_load, k) = (0.0, 0.0, 0.0);
                next += 1;
            }
        }
    }
}

#[cfg(test)]
mod diagnose_rigid {
    //! Rigid-phase structure of the skin (ignored): the particles' volume across the skin, the
    //! flux through it, the pressure gradient along it and per row. `SANDWICH_DP` (m),
    //! `SANDWICH_END` (s, default 0.016), `SANDWICH_SET` (deck overrides, comma separated).

    /// Accumulated over samples, fluid particles with x in [x0, x1].
    #[derive(Default)]
    pub struct Profile {
        pub samples: f64,
        /// volume m/eta per y bin of dp/4 from y = -dp.
        pub vol: Vec<f64>,
        /// per row of dp from y = 0: p sum, count
        pub rows: Vec<[f64; 2]>,
        /// sum V phi u_x
        pub flux: f64,
        /// sums for the linear fit p(x): n, x, p, xx, xp
        pub fit: [f64; 5],
        pub y_max: f64,
        pub y_min: f64,
        pub eta_over_rho0: f64,
        pub n: f64,
    }

    impl Profile {
        pub fn add(&mut self, p: &sph::Particles<2>, x0: f64, x1: f64, dp: f64) {
            let nb = ((3.5e-3 / dp) * 4.0) as usize;
            if self.vol.is_empty() {
                self.vol = vec![0.0; nb];
                self.rows = vec![[0.0; 2]; (2.5e-3 / dp) as usize + 2];
                self.y_max = f64::NEG_INFINITY;
                self.y_min = f64::INFINITY;
            }
            self.samples += 1.0;
            for i in 0..p.len() {
                let x = p.position[i];
                if p.kind[i] != sph::ParticleKind::Fluid || !(x0..x1).contains(&x[0]) {
                    continue;
                }
                let v = p.mass[i] / p.density[i];
                let b = (((x[1] + dp) / (0.25 * dp)).floor().max(0.0) as usize).min(nb - 1);
                self.vol[b] += v;
                let r = ((x[1] / dp).floor().max(0.0) as usize).min(self.rows.len() - 1);
                self.rows[r][0] += p.pressure[i];
                self.rows[r][1] += 1.0;
                self.flux += v * p.porosity[i] * p.velocity[i][0];
                let pr = p.pressure[i];
                self.fit[0] += 1.0;
                self.fit[1] += x[0];
                self.fit[2] += pr;
                self.fit[3] += x[0] * x[0];
                self.fit[4] += x[0] * pr;
                self.y_max = self.y_max.max(x[1]);
                self.y_min = self.y_min.min(x[1]);
                self.eta_over_rho0 += p.density[i] / p.porosity[i] / 1000.0;
                self.n += 1.0;
            }
        }

        /// (volume thickness m, flux m^2/s, -dp/dx Pa/m) over `[x0, x1]`.
        pub fn summary(&self, x0: f64, x1: f64) -> (f64, f64, f64) {
            let len = x1 - x0;
            let k = self.samples.max(1.0);
            let [n, sx, sp, sxx, sxp] = self.fit;
            (
                self.vol.iter().sum::<f64>() / k / len,
                self.flux / k / len,
                -(n * sxp - sx * sp) / (n * sxx - sx * sx),
            )
        }

        pub fn print(&self, x0: f64, x1: f64, dp: f64, (mu, q, k0, t0): (f64, f64, f64, f64)) {
            let len = x1 - x0;
            let k = self.samples.max(1.0);
            let t_eff: f64 = self.vol.iter().sum::<f64>() / k / len;
            let flux = self.flux / k / len;
            let [n, sx, sp, sxx, sxp] = self.fit;
            let slope = (n * sxp - sx * sp) / (n * sxx - sx * sx);
            let model = mu * q / (k0 * t0);
            eprintln!(
                "x in [{:.1}, {:.1}] mm, {k} samples: volume thickness t_eff {:.4} mm (skin {:.4} mm, ratio {:.4}); flux {:.4e} m^2/s (Q {q:.1e}, ratio {:.4}); dp/dx {:.4e} Pa/m (closed form {model:.4e}, ratio {:.4}); mu flux / (K0 t_eff) / closed form {:.4}; y range [{:.4}, {:.4}] mm; mean rho/rho0 {:.5}",
                1e3 * x0,
                1e3 * x1,
                1e3 * t_eff,
                1e3 * t0,
                t_eff / t0,
                flux,
                flux / q,
                -slope,
                -slope / model,
                mu * flux / (k0 * t_eff) / model,
                1e3 * self.y_min,
                1e3 * self.y_max,
                self.eta_over_rho0 / self.n.max(1.0),
            );
            eprintln!("  y bins (dp/4): y_mm  volume fraction of the bin (1 = full)");
            for (b, v) in self.vol.iter().enumerate() {
                if *v > 0.0 {
                    let y = -dp + (b as f64 + 0.5) * 0.25 * dp;
                    eprintln!("  {:7.4} {:.3}", 1e3 * y, v / k / len / (0.25 * dp));
                }
            }
            for (r, e) in self.rows.iter().enumerate() {
                if e[1] > 0.0 {
                    eprintln!(
                        "  row {r} (y {:.2}-{:.2} mm): p {:.0} Pa, n/sample {:.1}",
                        1e3 * r as f64 * dp,
                        1e3 * (r + 1) as f64 * dp,
                        e[0] / e[1],
                        e[1] / k
                    );
                }
            }
        }
    }

    fn env(name: &str, default: f64) -> f64 {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    }

    fn sets(dp: f64) -> Vec<String> {
        let mut set = vec![format!("solver.dp={dp}")];
        if let Ok(v) = std::env::var("SANDWICH_SET") {
            set.extend(v.split(',').map(String::from));
        }
        set
    }

    #[test]
    #[ignore]
    fn sandwich_rigid_phase_structure() {
        let dp = env("SANDWICH_DP", 5e-4);
        let end = env("SANDWICH_END", 0.016);
        let mut scene = super::deck_model(&sets(dp)).unwrap();
        eprintln!(
            "contact thickness {:.3e} m ({:.3} dp), stiffness {:?}, steps/period {}",
            scene.contact.thickness,
            scene.contact.thickness / dp,
            scene.contact.stiffness,
            scene.contact.steps_per_period
        );
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = scene.simulation().unwrap();
        let mut contact = run.sim.contact().clone();
        let (x0, x1) = (3e-3, end - 4e-3);
        let mut prof = Profile::default();
        let (mut pen_sum, mut pen_max, mut pairs, mut face_y, mut nf, mut load): (
            f64,
            f64,
            f64,
            f64,
            f64,
            f64,
        ) = (0.0, 0.0f64, 0.0, 0.0, 0.0, 0.0);
        let mut steps = 0u64;
        while run.sim.time() < end {
            run.step().unwrap();
            steps += 1;
            if run.sim.time() > end - 2e-3 && steps.is_multiple_of(20) {
                let p = &run.sim.sph().particles;
                prof.add(p, x0, x1, dp);
                let fem = run.sim.fem();
                let (xs, c) = super::fluid_contact(&run.sim, &mut contact);
                for pr in &c.pairs {
                    if (x0..x1).contains(&xs[pr.particle][0]) {
                        pen_sum += pr.penetration;
                        pen_max = pen_max.max(pr.penetration);
                        pairs += 1.0;
                        load += pr.force[1];
                    }
                }
                for &n in &face {
                    if (x0..x1).contains(&fem.positions()[n][0]) {
                        face_y += fem.positions()[n][1];
                        nf += 1.0;
                    }
                }
            }
        }
        let k = prof.samples;
        eprintln!(
            "dp {dp} m, t = {end} s: contact pairs in the band per sample {:.1}, mean penetration {:.3e} m ({:.4} dp), max {:.3e} m; face y {:.5} mm; contact load on the fluid / length {:.0} Pa (phi p)",
            pairs / k,
            pen_sum / pairs.max(1.0),
            pen_sum / pairs.max(1.0) / dp,
            pen_max,
            1e3 * face_y / nf.max(1.0),
            -load / k / (x1 - x0)
        );
        prof.print(x0, x1, dp, (0.1, 1e-3, 2.5e-8, 2e-3));
    }

    #[test]
    #[ignore]
    fn walls_rigid_phase_structure() {
        let dp = env("SANDWICH_DP", 5e-4);
        let end = env("SANDWICH_END", 0.016);
        let start = super::DECK.find("[[solid]]").unwrap();
        let stop = super::DECK.find("[[inlet]]").unwrap();
        let deck = format!("{}{}", &super::DECK[..start], &super::DECK[stop..])
            .replace("[0.05, 0.007], [0.0, 0.007]", "[0.05, 0.002], [0.0, 0.002]")
            .replace(
                "gap = { solid = \"core\", face = \"ymin\", wall_point = [0.0, 0.0], wall_normal = [0.0, 1.0], porosity_law = { type = \"fibre_conservation\", fibre_volume_fraction = 0.5 }, permeability_law = { type = \"kozeny_carman\", constant = 5e-8 }, gate_medium = \"gap\" }",
                "",
            );
        let loaded = case::parse(std::path::Path::new("skin.toml"), &deck, &sets(dp)).unwrap();
        let scene = match case::scene::build_with(&loaded, &case::BuildOptions::default()).unwrap()
        {
            case::Scene::Sph2(s) => s,
            _ => panic!("expected a 2D SPH scene"),
        };
        let mut sim = sph::Simulation::new(scene.particles, scene.config).unwrap();
        let (x0, x1) = (3e-3, end - 4e-3);
        let mut prof = Profile::default();
        let mut steps = 0u64;
        while sim.time() < end {
            sim.step().unwrap();
            steps += 1;
            if sim.time() > end - 2e-3 && steps.is_multiple_of(20) {
                prof.add(&sim.particles, x0, x1, dp);
            }
        }
        eprintln!("between two Adami walls, dp {dp} m, t = {end} s");
        prof.print(x0, x1, dp, (0.1, 1e-3, 2.5e-8, 2e-3));
    }
}

#[cfg(test)]
mod diagnose_onset {
    /// Face nodes and face particles around the onset of the core's deformation (ignored).
    /// `SANDWICH_SET` as above, `SANDWICH_FROM` / `SANDWICH_END` (s).
    #[test]
    #[ignore]
    fn sandwich_face_at_onset() {
        let env = |n: &str, d: f64| {
            std::env::var(n)
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(d)
        };
        let (from, end) = (env("SANDWICH_FROM", 0.0185), env("SANDWICH_END", 0.0195));
        let mut set = vec!["solver.dp=5e-4".to_string()];
        if let Ok(v) = std::env::var("SANDWICH_SET") {
            set.extend(v.split(',').map(String::from));
        }
        let mut scene = super::deck_model(&set).unwrap();
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let mut run = scene.simulation().unwrap();
        let mut k = 0u64;
        while run.sim.time() < end {
            let info = match run.step() {
                Ok(i) => i,
                Err(e) => {
                    eprintln!("{e}");
                    break;
                }
            };
            k += 1;
            if run.sim.time() > from && k.is_multiple_of(25) {
                let fem = run.sim.fem();
                let (mut vmax, mut nmax, mut umax) = (0.0f64, 0usize, 0.0f64);
                for &n in &face {
                    let v = fem.velocities()[n].norm();
                    if v > vmax {
                        vmax = v;
                        nmax = n;
                    }
                    umax = umax.max(fem.displacements()[n][1]);
                }
                let p = &run.sim.sph().particles;
                let (mut pw_min, mut pw_max) = (f64::INFINITY, f64::NEG_INFINITY);
                if let Some(fp) = run.sim.face_particles() {
                    let ids: std::collections::HashSet<u32> = fp
                        .sites
                        .iter()
                        .filter(|s| s.layer == 0)
                        .map(|s| s.id)
                        .collect();
                    for i in 0..p.len() {
                        if ids.contains(&p.id[i]) && p.position[i][0] < 0.02 {
                            pw_min = pw_min.min(p.pressure[i]);
                            pw_max = pw_max.max(p.pressure[i]);
                        }
                    }
                }
                eprintln!(
                    "t {:.6} dt {:.2e} (sph {:.2e} fem {:.2e} contact {:.2e}) face v max {:.3e} at node {nmax} x {:.4} mm, u_y max {:.3e} m, pairs {}, p_w layer 0 (x < 20 mm) [{:.0}, {:.0}] Pa",
                    run.sim.time(),
                    info.dt,
                    info.dt_sph,
                    info.dt_fem,
                    info.dt_contact,
                    vmax,
                    1e3 * fem.positions()[nmax][0],
                    umax,
                    info.contact_pairs,
                    pw_min,
                    pw_max
                );
            }
        }
    }
}

#[cfg(test)]
mod diagnose_opening {
    /// The probe pressure and the core face's opening against the transient model through the
    /// fill (ignored: the full skin at dp = 0.5 mm, ~3 CPU minutes; `SANDWICH_SHORT=1` the
    /// quick short skin, `SANDWICH_SET` deck overrides). Per history interval: mid-time, probe
    /// interval mean, the model at the probe, and the face opening `u_y` (interval mean) at the
    /// face nodes x = 0, 1, 2, 4, 8 mm with the model's `max(0, p - sigma0) tc / E_oed` there.
    /// Written to `SANDWICH_OUT` (default `target/sandwich_opening.txt`).
    #[test]
    #[ignore]
    fn sandwich_opening_series() {
        let set = super::diagnostic_overrides();
        let mut scene = super::deck_model(&set).unwrap();
        let model = scene.model.clone().unwrap();
        let length = super::skin_length(&scene);
        let tr = model.transient(length, 160, 800).unwrap();
        let h = scene.sph.particles.smoothing_length[0];
        let (a, b) = super::probe_band(h, scene.sph.dp);
        let every = scene.sph.output.history_interval;
        let end = scene.sph.end_time.min(1.05 * tr.fill_time);
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let xs = [0.0, 1e-3, 2e-3, 4e-3, 8e-3];
        let nodes: Vec<usize> = xs
            .iter()
            .map(|&x| {
                *face
                    .iter()
                    .min_by(|&&m, &&n| {
                        let fx = |k: usize| (scene.fem_model.mesh.nodes()[k][0] - x).abs();
                        fx(m).total_cmp(&fx(n))
                    })
                    .unwrap()
            })
            .collect();
        let mut run = scene.simulation().unwrap();
        let (mut sum, mut span, mut start) = (0.0, 0.0, 0.0);
        let mut usum = [0.0; 5];
        let mut next = every;
        let mut out = String::from(
            "# t p_probe p_model_probe u0 u1 u2 u4 u8 (m, run) m0 m1 m2 m4 m8 (m, model)\n",
        );
        while run.sim.time() < end {
            let info = run.step().unwrap();
            if let Some(v) = super::band_pressure(&run.sim.sph().particles, a, b) {
                sum += v * info.dt;
                span += info.dt;
            }
            let u = run.sim.fem().displacements();
            for (k, &n) in nodes.iter().enumerate() {
                usum[k] += u[n][1] * info.dt;
            }
            if info.time >= next {
                let tm = 0.5 * (start + info.time);
                let span_all = info.time - start;
                let mut line = format!(
                    "{tm:.6} {:.1} {:.1}",
                    if span > 0.0 { sum / span } else { f64::NAN },
                    tr.pressure_at(0.5 * (a + b), tm)
                );
                for us in &usum {
                    line += &format!(" {:.4e}", us / span_all);
                }
                for &x in &xs {
                    let p = tr.pressure_at(x, tm);
                    line += &format!(" {:.4e}", model.gap(p) - model.skin_thickness);
                }
                out += &line;
                out.push('\n');
                (sum, span, start) = (0.0, 0.0, info.time);
                usum = [0.0; 5];
                next += every;
            }
        }
        let path = std::env::var("SANDWICH_OUT")
            .unwrap_or_else(|_| "../../target/sandwich_opening.txt".into());
        std::fs::write(&path, out).unwrap();
        eprintln!(
            "wrote {path}; model onset {:.5} s, fill {:.5} s",
            model.onset(64).time,
            tr.fill_time
        );
    }
}

#[cfg(test)]
mod diagnose_face_load {
    //! The load the core face receives against the pressure next to it (ignored: the full skin
    //! at dp = 0.5 mm, ~4 CPU minutes; `SANDWICH_SHORT=1` the quick short skin, `SANDWICH_SET`
    //! deck overrides, `SANDWICH_BIN` the bin length along the face, m, default 2e-3). At six
    //! times around the model's onset `t_on` (0.6, 0.8, 1, 1.25, 1.5, 2 t_on) and near the fill,
    //! means over the last `t_on / 20` (every 5th step) in bins along the face, all as pressures
    //! (N/m over the bin length, Pa; y components, up = into the core):
    //! * `pen/phi`: the penalty contact's face load (`compute_with_face_load` with `1 / phi`,
    //!   binned by the slave's x), `pen`: the same without `1 / phi` (the force that holds the
    //!   fluid, its fluid phase), `nodes`: the contact's node forces plus the face particles'
    //!   reaction (`add_reaction_load`) spread over the nodes' tributary lengths, `fp`: that
    //!   reaction alone;
    //! * `wall/phi`, `wall`: the pressure part of eq 14's pair force of the mould wall's Adami
    //!   particles (y < 0) on the fluid, `phi_a m_a m_w (p_a / eta_a^2 + p_w / eta_w^2) grad W`
    //!   (binned by the fluid particle's x; with `1 / phi_a`: the pore pressure on the wall);
    //!   `other/phi` the same of all other boundary particles (the gate's inflow box and the
    //!   mould walls beside the gate, not the face particles), `inflow/phi` its inflow share;
    //! * `p_all`, `p_face`, `p_wall`: the mean EOS pressure of the fluid particles in the bin
    //!   (the whole skin, the row within dp of the face, the row within dp of the wall), `phi`
    //!   their mean porosity, `pw_fp` the face particles' mean extrapolated pressure (layer 0);
    //! * `fibre`, `drag`: the fibre bed's share of the drag and eq 14's drag on `u_y`
    //!   (`m phi^2 mu (K^-1 u)_y / eta`), summed over the bin's fluid particles;
    //! * `f_int`, `react`: the FE internal force and the support reaction at the face nodes
    //!   (spread as `nodes`), `u_y` the face nodes' mean opening and `p_of_u` the pressure that
    //!   opens a Winkler foundation by it, `sigma0 + u_y E_oed / tc`; `p_model` the transient
    //!   model's pressure at the bin centre.
    //!
    //! Also a series every history interval of the first bin (written to `SANDWICH_OUT`,
    //! default `target/sandwich_face_load.txt`).
    use nalgebra::Vector2;
    use sph::{Kernel, KernelKind, ParticleKind};

    const NQ: usize = 24;
    // accumulator slots per bin
    const PEN_PHI: usize = 0;
    const PEN: usize = 1;
    const NODES: usize = 2;
    const FP: usize = 3;
    const WALL_PHI: usize = 4;
    const WALL: usize = 5;
    const P_ALL: usize = 6;
    const N_ALL: usize = 7;
    const P_FACE: usize = 8;
    const N_FACE: usize = 9;
    const P_WALL: usize = 10;
    const N_WALL: usize = 11;
    const PHI: usize = 12;
    const PW_FP: usize = 13;
    const N_FP: usize = 14;
    const FIBRE: usize = 15;
    const DRAG: usize = 16;
    const F_INT: usize = 17;
    const REACT: usize = 18;
    const U_Y: usize = 19;
    const N_U: usize = 20;
    const OTHER_PHI: usize = 21;
    const INFLOW_PHI: usize = 22;

    fn kernel_gradient(kind: KernelKind, d: f64, h: f64) -> f64 {
        match kind {
            KernelKind::CubicSpline => Kernel::<2>::gradient_factor(&sph::CubicSpline, d, h),
            KernelKind::WendlandC2 => Kernel::<2>::gradient_factor(&sph::WendlandC2, d, h),
        }
    }

    /// Adds `value` of a point load spread over `[lo, hi]` (m) to the bins of length `bw`.
    fn spread(acc: &mut [[f64; NQ]], slot: usize, bw: f64, lo: f64, hi: f64, value: f64) {
        let nb = acc.len();
        let len = hi - lo;
        if len.is_nan() || len <= 0.0 {
            return;
        }
        for (b, e) in acc.iter_mut().enumerate().take(nb) {
            let (a, c) = (b as f64 * bw, (b + 1) as f64 * bw);
            let overlap = (hi.min(c) - lo.max(a)).max(0.0);
            if overlap > 0.0 {
                e[slot] += value * overlap / len;
            }
        }
    }

    /// One sample of every bin (see the module docs).
    fn sample(
        run: &case::coupled_scene::CoupledRun,
        contact: &mut contact::PenaltyContact<2>,
        face: &[usize],
        bw: f64,
        dp: f64,
        acc: &mut [[f64; NQ]],
    ) {
        let nb = acc.len();
        let sim = &run.sim;
        let p = &sim.sph().particles;
        let fem = sim.fem();
        let bin = |x: f64| -> Option<usize> {
            (x >= 0.0 && x < nb as f64 * bw).then(|| ((x / bw) as usize).min(nb - 1))
        };
        // the face height at x (the face nodes are in x order)
        let mut fx: Vec<Vector2<f64>> = face.iter().map(|&n| fem.positions()[n]).collect();
        fx.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let face_y = |x: f64| -> f64 {
            match fx.iter().position(|v| v[0] >= x) {
                Some(0) => fx[0][1],
                Some(k) => {
                    let (a, b) = (fx[k - 1], fx[k]);
                    a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])
                }
                None => fx[fx.len() - 1][1],
            }
        };
        // (b) penalty contact, slaves = fluid particles, face load 1 / phi
        let (mut xs, mut vs, mut ms, mut sl, mut idx) = (vec![], vec![], vec![], vec![], vec![]);
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid {
                xs.push(p.position[i]);
                vs.push(p.velocity[i]);
                ms.push(p.mass[i]);
                sl.push(1.0 / p.porosity[i]);
                idx.push(i);
            }
        }
        let mut c = contact
            .compute_with_face_load(&xs, &vs, &ms, fem.positions(), fem.velocities(), Some(&sl))
            .unwrap();
        for pair in &c.pairs {
            if let Some(b) = bin(xs[pair.particle][0]) {
                acc[b][PEN] += pair.force[1];
                acc[b][PEN_PHI] += pair.force[1] * sl[pair.particle];
            }
        }
        // (a) the face particles' reaction
        let mut fp_forces = vec![Vector2::zeros(); fem.positions().len()];
        let cfg = &sim.sph().config;
        if let Some(fp) = sim.face_particles() {
            fp.add_reaction_load(p, cfg.kernel, &cfg.periodic, true, &mut fp_forces);
            fp.add_reaction_load(p, cfg.kernel, &cfg.periodic, true, &mut c.node_forces);
        }
        // node quantities over the tributary lengths (the face is "ymin": outward normal -y,
        // a load into the core is +y)
        for (k, v) in fx.iter().enumerate() {
            let n = *face.iter().find(|&&n| fem.positions()[n] == *v).unwrap();
            let lo = if k > 0 {
                0.5 * (fx[k - 1][0] + v[0])
            } else {
                v[0]
            };
            let hi = if k + 1 < fx.len() {
                0.5 * (v[0] + fx[k + 1][0])
            } else {
                v[0]
            };
            spread(acc, NODES, bw, lo, hi, c.node_forces[n][1]);
            spread(acc, FP, bw, lo, hi, fp_forces[n][1]);
            spread(
                acc,
                F_INT,
                bw,
                lo,
                hi,
                fem.internal_forces_last_step()[n][1],
            );
            spread(acc, REACT, bw, lo, hi, fem.reaction_forces()[n][1]);
            if let Some(b) = bin(fem.mesh().nodes()[n][0]) {
                acc[b][U_Y] += fem.displacements()[n][1];
                acc[b][N_U] += 1.0;
            }
        }
        // mould wall (y < 0) on the fluid: pressure part of eq 14's pair force
        let h_max = p.smoothing_length.iter().fold(0.0f64, |a, &b| a.max(b));
        let mut walls: Vec<usize> = (0..p.len())
            .filter(|&w| p.kind[w] == ParticleKind::Wall && p.position[w][1] < 0.0)
            .collect();
        walls.sort_by(|&a, &b| p.position[a][0].total_cmp(&p.position[b][0]));
        let wx: Vec<f64> = walls.iter().map(|&w| p.position[w][0]).collect();
        let face_ids: std::collections::HashSet<u32> = sim
            .face_particles()
            .map(|fp| fp.sites.iter().map(|s| s.id).collect())
            .unwrap_or_default();
        let mut others: Vec<usize> = (0..p.len())
            .filter(|&w| {
                p.kind[w] != ParticleKind::Fluid
                    && !(p.kind[w] == ParticleKind::Wall && p.position[w][1] < 0.0)
                    && !face_ids.contains(&p.id[w])
            })
            .collect();
        others.sort_by(|&a, &b| p.position[a][0].total_cmp(&p.position[b][0]));
        let ox: Vec<f64> = others.iter().map(|&w| p.position[w][0]).collect();
        let mu = cfg.drag_mu();
        for &a in &idx {
            let xa = p.position[a];
            let Some(b) = bin(xa[0]) else { continue };
            let e = &mut acc[b];
            let phi = p.porosity[a];
            e[P_ALL] += p.pressure[a];
            e[N_ALL] += 1.0;
            e[PHI] += phi;
            if xa[1] > face_y(xa[0]) - dp {
                e[P_FACE] += p.pressure[a];
                e[N_FACE] += 1.0;
            }
            if xa[1] < dp {
                e[P_WALL] += p.pressure[a];
                e[N_WALL] += 1.0;
            }
            if let Some(kinv) = p.inverse_permeability_at(a) {
                let f = kinv * p.velocity[a] * (p.mass[a] * phi * phi * mu / p.density[a]);
                e[DRAG] -= f[1];
            }
            // y-force on a of the boundary particles `set` (sorted by x, `set_x` their x):
            // the pressure part of eq 14's pair force, -phi_a m_a m_w (pa + pw) grad_a W, in
            // total and from the inflow particles alone
            let pair_force_y = |set: &[usize], set_x: &[f64]| {
                let pa = p.pressure[a] / (p.density[a] * p.density[a]);
                let from = set_x.partition_point(|&x| x < xa[0] - 2.0 * h_max);
                let (mut f, mut f_inflow) = (0.0, 0.0);
                for &w in set[from..].iter() {
                    let r = xa - p.position[w];
                    if r[0] < -2.0 * h_max {
                        break;
                    }
                    let d = r.norm();
                    let h = 0.5 * (p.smoothing_length[a] + p.smoothing_length[w]);
                    if d >= 2.0 * h || d == 0.0 {
                        continue;
                    }
                    let pw = p.pressure[w] / (p.density[w] * p.density[w]);
                    let fw = r[1]
                        * kernel_gradient(cfg.kernel, d, h)
                        * (phi * p.mass[a] * p.mass[w] * (pa + pw));
                    f -= fw;
                    if p.kind[w] == ParticleKind::Inflow {
                        f_inflow -= fw;
                    }
                }
                (f, f_inflow)
            };
            if xa[1] < 2.0 * h_max {
                let (f, _) = pair_force_y(&walls, &wx);
                e[WALL] += f;
                e[WALL_PHI] += f / phi;
            }
            // the other boundary particles (inflow, the mould walls beside the gate and the
            // core, not the face particles): the same pair force
            let (f, f_inflow) = pair_force_y(&others, &ox);
            e[OTHER_PHI] += f / phi;
            e[INFLOW_PHI] += f_inflow / phi;
        }
        for &(i, f) in sim.fibre_forces() {
            if let Some(b) = bin(p.position[i][0]) {
                acc[b][FIBRE] += f[1];
            }
        }
        if let Some(fp) = sim.face_particles() {
            let ids: std::collections::HashSet<u32> = fp
                .sites
                .iter()
                .filter(|s| s.layer == 0)
                .map(|s| s.id)
                .collect();
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Wall && ids.contains(&p.id[i]) {
                    if let Some(b) = bin(p.position[i][0]) {
                        acc[b][PW_FP] += p.pressure[i];
                        acc[b][N_FP] += 1.0;
                    }
                }
            }
        }
    }

    #[test]
    #[ignore]
    fn sandwich_face_load_balance() {
        let set = super::diagnostic_overrides();
        let mut scene = super::deck_model(&set).unwrap();
        let model = scene.model.clone().unwrap();
        let length = super::skin_length(&scene);
        let tr = model.transient(length, 160, 800).unwrap();
        let dp = scene.sph.dp;
        let h = scene.sph.particles.smoothing_length[0];
        let (pa, pb) = super::probe_band(h, dp);
        let every = scene.sph.output.history_interval;
        let bw: f64 = std::env::var("SANDWICH_BIN")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(2e-3);
        let nb = (length / bw).round() as usize;
        let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
        let t_on = model.onset(64).time;
        let mut samples: Vec<f64> = [0.6, 0.8, 1.0, 1.25, 1.5, 2.0]
            .iter()
            .map(|f| f * t_on)
            .filter(|&t| t < 0.95 * tr.fill_time)
            .collect();
        samples.push(0.95 * tr.fill_time);
        let window = t_on / 20.0;
        let sigma0 = model.core_initial_stress;
        let winkler = model.core_thickness / model.core_oedometric_modulus;
        let mut run = scene.simulation().unwrap();
        let mut contact = run.sim.contact().clone();
        let mut acc = vec![[0.0; NQ]; nb];
        let mut count = 0.0f64;
        let (mut probe_sum, mut probe_span) = (0.0, 0.0);
        // series of the first bin: one accumulator per history interval
        let mut series_acc = vec![[0.0; NQ]; nb];
        let mut series_count = 0.0f64;
        let mut next_hist = every;
        let mut hist_start = 0.0;
        let mut out = String::from(
            "# t p_model(x=bw/2) p_all pen/phi wall/phi nodes f_int react u_y(um) p_of_u (first bin, Pa)\n",
        );
        let mut next = 0usize;
        let mut steps = 0u64;
        let end = *samples.last().unwrap();
        let started = cpu_seconds();
        while run.sim.time() < end + 1e-9 && next < samples.len() {
            let info = run.step().unwrap();
            steps += 1;
            let t = info.time;
            if let Some(v) = super::band_pressure(&run.sim.sph().particles, pa, pb) {
                if t > samples[next] - window {
                    probe_sum += v * info.dt;
                    probe_span += info.dt;
                }
            }
            if steps.is_multiple_of(5) {
                let mut one = vec![[0.0; NQ]; nb];
                sample(&run, &mut contact, &face, bw, dp, &mut one);
                for b in 0..nb {
                    for q in 0..NQ {
                        series_acc[b][q] += one[b][q];
                        if t > samples[next] - window {
                            acc[b][q] += one[b][q];
                        }
                    }
                }
                series_count += 1.0;
                if t > samples[next] - window {
                    count += 1.0;
                }
            }
            if t >= next_hist {
                let k = series_count.max(1.0);
                let e = &series_acc[0];
                let tm = 0.5 * (hist_start + t);
                let u = e[U_Y] / e[N_U].max(1.0);
                out += &format!(
                    "{tm:.6} {:.0} {:.0} {:.0} {:.0} {:.0} {:.0} {:.0} {:.2} {:.0}\n",
                    tr.pressure_at(0.5 * bw, tm),
                    e[P_ALL] / e[N_ALL].max(1.0),
                    e[PEN_PHI] / k / bw,
                    e[WALL_PHI] / k / bw,
                    e[NODES] / k / bw,
                    e[F_INT] / k / bw,
                    e[REACT] / k / bw,
                    1e6 * u,
                    if u > 0.0 {
                        sigma0 + u / winkler
                    } else {
                        f64::NAN
                    },
                );
                series_acc = vec![[0.0; NQ]; nb];
                series_count = 0.0;
                hist_start = t;
                next_hist += every;
            }
            if t >= samples[next] {
                let ts = samples[next];
                let tm = ts - 0.5 * window;
                let k = count.max(1.0);
                let mut text = format!(
                    "t = {ts:.5} s = {:.2} t_on (means over {window:.2e} s, {count} samples, dp {dp} m, {steps} steps, {:.0} CPU s): probe {:.0} Pa (model {:.0} Pa at x = {:.2} mm), model front {:.2} mm, inlet {:.0} Pa\n",
                    ts / t_on,
                    cpu_seconds() - started,
                    probe_sum / probe_span.max(1e-300),
                    tr.pressure_at(0.5 * (pa + pb), tm),
                    0.5e3 * (pa + pb),
                    1e3 * tr.state_at_time(tm).front,
                    tr.state_at_time(tm).inlet_pressure,
                );
                text += "  x_mm p_model  p_all p_face p_wall   phi pen/phi    pen  nodes     fp wall/phi   wall  pw_fp  fibre   drag  f_int  react  u_y_um p_of_u u_model_um other/phi inflow/phi\n";
                let mut tot = [0.0f64; 8];
                for (b, e) in acc.iter().enumerate() {
                    let xc = (b as f64 + 0.5) * bw;
                    let pm = tr.pressure_at(xc, tm);
                    let n = e[N_ALL].max(1.0);
                    let u = e[U_Y] / e[N_U].max(1.0);
                    let per = |q: usize| e[q] / k / bw;
                    if e[N_ALL] > 0.0 {
                        let pall = e[P_ALL] / n;
                        for (s, v) in tot.iter_mut().zip([
                            pm,
                            pall,
                            per(PEN_PHI),
                            per(PEN),
                            per(NODES),
                            per(WALL_PHI),
                            per(WALL),
                            per(F_INT),
                        ]) {
                            *s += v * bw;
                        }
                    }
                    text += &format!(
                        "  {:5.1} {:6.0} {:6.0} {:6.0} {:6.0} {:5.3} {:7.0} {:6.0} {:6.0} {:6.0} {:8.0} {:6.0} {:6.0} {:6.0} {:6.0} {:6.0} {:6.0} {:7.2} {:6.0} {:7.2} {:8.0} {:8.0}\n",
                        1e3 * xc,
                        pm,
                        e[P_ALL] / n,
                        e[P_FACE] / e[N_FACE].max(1.0),
                        e[P_WALL] / e[N_WALL].max(1.0),
                        e[PHI] / n,
                        per(PEN_PHI),
                        per(PEN),
                        per(NODES),
                        per(FP),
                        per(WALL_PHI),
                        per(WALL),
                        e[PW_FP] / e[N_FP].max(1.0),
                        per(FIBRE),
                        per(DRAG),
                        per(F_INT),
                        per(REACT),
                        1e6 * u,
                        if u > 0.0 { sigma0 + u / winkler } else { f64::NAN },
                        1e6 * (model.gap(pm) - model.skin_thickness),
                        per(OTHER_PHI),
                        per(INFLOW_PHI),
                    );
                }
                text += &format!(
                    "  integrals over the wet bins (N/m): model {:.1}, p_all {:.1}, pen/phi {:.1}, pen {:.1}, nodes {:.1}, wall/phi {:.1}, wall {:.1}, f_int {:.1}\n",
                    tot[0], tot[1], tot[2], tot[3], tot[4], tot[5], tot[6], tot[7]
                );
                eprint!("{text}");
                out += &format!("#{}", text.replace('\n', "\n#"));
                out.push('\n');
                acc = vec![[0.0; NQ]; nb];
                count = 0.0;
                (probe_sum, probe_span) = (0.0, 0.0);
                next += 1;
            }
        }
        let path = std::env::var("SANDWICH_OUT")
            .unwrap_or_else(|_| "../../target/sandwich_face_load.txt".into());
        std::fs::write(&path, out).unwrap();
        eprintln!(
            "wrote {path}; model onset {t_on:.5} s, fill {:.5} s",
            tr.fill_time
        );
    }

    /// CPU seconds of this process (user + system).
    fn cpu_seconds() -> f64 {
        let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
        let f: Vec<&str> = s
            .rsplit_once(')')
            .map(|(_, r)| r.split_whitespace().collect())
            .unwrap_or_default();
        let tick = 100.0;
        let get = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        (get(11) + get(12)) / tick
    }
}

#[cfg(test)]
mod core_foundation {
    //! The FE core of the deck alone, loaded on its face with the transient 1D model's pressure
    //! field (no particles): does it open as the model's Winkler foundation?
    use nalgebra::Vector2;

    /// Consistent nodal loads (N/m, +y into the core) of the pressure `p(x)` on the face nodes
    /// `nodes` (sorted along x), Simpson on each linear segment.
    fn face_loads(
        x0: &[Vector2<f64>],
        nodes: &[usize],
        p: impl Fn(f64) -> f64,
        out: &mut [Vector2<f64>],
    ) {
        for w in nodes.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (xa, xb) = (x0[a][0], x0[b][0]);
            let l = xb - xa;
            let (pa, pm, pb) = (p(xa), p(0.5 * (xa + xb)), p(xb));
            out[a][1] += l / 6.0 * (pa + 2.0 * pm);
            out[b][1] += l / 6.0 * (2.0 * pm + pb);
        }
    }

    /// Returns per face node (x, FE opening, model opening) at time `t_end` after applying the
    /// model's pressure history (`history`) or its field at `t_end` held (relaxed 20 ms), with
    /// `added` kg/m^2 of undamped mass on the face.
    pub fn core_response(added: f64, history: bool) -> Vec<(f64, f64, f64)> {
        let scene = super::deck_model(&["solver.dp=5e-4".into()]).unwrap();
        let model = scene.model.clone().unwrap();
        let length = super::skin_length(&scene);
        let tr = model.transient(length, 160, 800).unwrap();
        let t_end = tr.fill_time;
        let mut fem_model = scene.fem_model.clone();
        let x0: Vec<Vector2<f64>> = fem_model.mesh.nodes().to_vec();
        let mut nodes: Vec<usize> = fem_model.mesh.node_set("ymin").unwrap().to_vec();
        nodes.sort_by(|a, b| x0[*a][0].total_cmp(&x0[*b][0]));
        if added > 0.0 {
            for w in nodes.windows(2) {
                let l = x0[w[1]][0] - x0[w[0]][0];
                fem_model.add_nodal_mass(w[0], 0.5 * added * l).unwrap();
                fem_model.add_nodal_mass(w[1], 0.5 * added * l).unwrap();
            }
        }
        let mut fem = fem::FeSolver::new(fem_model).unwrap();
        let dt = fem.stable_time_step();
        let (t_start, t_stop) = if history {
            (0.0, t_end)
        } else {
            (t_end - 0.02, t_end)
        };
        let mut t = t_start;
        let mut load = vec![Vector2::zeros(); x0.len()];
        while t < t_stop {
            let tl = if history { t } else { t_end };
            load.iter_mut().for_each(|f| *f = Vector2::zeros());
            face_loads(&x0, &nodes, |x| tr.pressure_at(x, tl), &mut load);
            for (f, g) in fem.external_force_mut().iter_mut().zip(&load) {
                *f += g;
            }
            fem.step(dt).unwrap();
            t += dt;
        }
        nodes
            .iter()
            .map(|&n| {
                let x = x0[n][0];
                (
                    x,
                    fem.displacements()[n][1],
                    model.gap(tr.pressure_at(x, t_end)) - model.skin_thickness,
                )
            })
            .collect()
    }

    /// The FE core opens as the model's foundation: under the transient model's pressure at
    /// its fill (held, relaxed 20 ms), under the model's pressure history, and with that history
    /// and the face particles' 0.75 kg/m^2 of undamped resin rows on the face (dp = 0.5 mm, 3
    /// rows at phi rho0), the face opening over the first 20 mm (where the model opens more than
    /// a quarter of its inlet opening) is the model's `(p - sigma0) tc / E_oed` within 2 %
    /// (measured: 0.999-1.007; at the inlet node 0.973, within 5 %). So neither the plane-strain
    /// layer (shear between columns, the hourglass control, the unilateral support near the
    /// lift-off point), the damping nor the added mass makes the core open less than the model
    /// in the coupled run: the cause is on the load side.
    #[test]
    fn the_fe_core_opens_as_the_model_foundation_under_the_model_pressure() {
        for (label, added, history) in [
            ("held field at the fill, relaxed 20 ms", 0.0, false),
            ("model history", 0.0, true),
            (
                "model history, 0.75 kg/m^2 undamped on the face",
                0.75,
                true,
            ),
        ] {
            eprintln!("{label}:  x_mm  fe_um  model_um  ratio");
            let r = core_response(added, history);
            for (x, u, m) in r.iter().step_by(2) {
                eprintln!(
                    "  {:5.1} {:8.2} {:8.2} {:.4}",
                    1e3 * x,
                    1e6 * u,
                    1e6 * m,
                    u / m
                );
            }
            let inlet = r[0].2;
            for &(x, u, m) in &r {
                if x == 0.0 {
                    assert!(
                        (u / m - 1.0).abs() < 0.05,
                        "{label}: inlet node {u} vs {m} m"
                    );
                } else if m > 0.25 * inlet {
                    assert!(
                        (u / m - 1.0).abs() < 0.02,
                        "{label}: x = {x} m: opening {u} m, model {m} m"
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod diagnose_gate {
    //! Where the gate-zone pressure excess sits in the rigid phase (ignored): the deck at
    //! dp = 0.5 mm to `SANDWICH_END` (s, default 0.018, before the core's onset at 0.020 s),
    //! the last 2 ms averaged in bins of dp along the skin and rows of dp across it, against
    //! the closed form `p = mu Q (x_f - x) / (K0 t0)`, `x_f = Q t / (phi0 t0)`.
    //! `SANDWICH_SET` (deck overrides, comma separated); `SANDWICH_WALLS=1`: the same skin
    //! between two Adami walls (no core, no contact, no gap medium).

    /// Bins of dp along x from `x_min`, rows of dp across the skin from y = 0.
    pub struct GateProfile {
        pub dp: f64,
        pub x_min: f64,
        pub nx: usize,
        pub nrows: usize,
        /// per (bin, row): p sum, count, volume sum, phi V u_x sum, eta/phi sum
        pub acc: Vec<[f64; 5]>,
        /// inflow particles: per row, p sum and count
        pub inflow: Vec<[f64; 2]>,
        pub samples: f64,
        pub time_sum: f64,
        pub front_sum: f64,
        /// per bin: core face y sum and count (coupled runs)
        pub face: Vec<[f64; 2]>,
    }

    impl GateProfile {
        pub fn new(dp: f64, x_min: f64, x_max: f64) -> Self {
            let nx = ((x_max - x_min) / dp).ceil() as usize;
            let nrows = (2.6e-3 / dp).ceil() as usize;
            Self {
                dp,
                x_min,
                nx,
                nrows,
                acc: vec![[0.0; 5]; nx * nrows],
                inflow: vec![[0.0; 2]; nrows],
                samples: 0.0,
                time_sum: 0.0,
                front_sum: 0.0,
                face: vec![[0.0; 2]; nx],
            }
        }

        pub fn add(&mut self, p: &sph::Particles<2>, t: f64) {
            self.samples += 1.0;
            self.time_sum += t;
            let mut front = f64::NEG_INFINITY;
            for i in 0..p.len() {
                let x = p.position[i];
                let r = ((x[1] / self.dp).floor().max(0.0) as usize).min(self.nrows - 1);
                match p.kind[i] {
                    sph::ParticleKind::Inflow => {
                        self.inflow[r][0] += p.pressure[i];
                        self.inflow[r][1] += 1.0;
                    }
                    sph::ParticleKind::Fluid => {
                        front = front.max(x[0]);
                        let b = (x[0] - self.x_min) / self.dp;
                        if b < 0.0 || b >= self.nx as f64 {
                            continue;
                        }
                        let v = p.mass[i] / p.density[i];
                        let e = &mut self.acc[b as usize * self.nrows + r];
                        e[0] += p.pressure[i];
                        e[1] += 1.0;
                        e[2] += v;
                        e[3] += p.porosity[i] * v * p.velocity[i][0];
                        e[4] += p.density[i] / p.porosity[i];
                    }
                    _ => {}
                }
            }
            self.front_sum += front;
        }

        /// Adds the deformed face node positions (m) to the bins' face heights.
        pub fn add_face(&mut self, nodes: &[nalgebra::Vector2<f64>]) {
            for x in nodes {
                let b = (x[0] - self.x_min) / self.dp;
                if b >= 0.0 && b < self.nx as f64 {
                    self.face[b as usize][0] += x[1];
                    self.face[b as usize][1] += 1.0;
                }
            }
        }

        pub fn print(&self) {
            self.print_with(&|_, _| f64::NAN);
        }

        /// As [`GateProfile::print`] with a second reference `p(x, t)` (Pa; the transient
        /// model of a deforming run) printed after the closed form.
        pub fn print_with(&self, model: &dyn Fn(f64, f64) -> f64) {
            let (mu, q, k0, t0, phi0) = (0.1, 1e-3, 2.5e-8, 2e-3, 0.5);
            let k = self.samples.max(1.0);
            let t = self.time_sum / k;
            let xf = q * t / (phi0 * t0);
            let g = mu * q / (k0 * t0);
            eprintln!(
                "mean t {t:.5} s, model front {:.3} mm, particle front {:.3} mm; G = {g:.4e} Pa/m",
                1e3 * xf,
                1e3 * self.front_sum / k
            );
            let inflow: Vec<String> = self
                .inflow
                .iter()
                .filter(|e| e[1] > 0.0)
                .map(|e| format!("{:.0}", e[0] / e[1]))
                .collect();
            eprintln!(
                "  inflow particles' pressure per row (wall to face): {}",
                inflow.join(" ")
            );
            eprintln!("  x_mm p_closed p_transient p_sph (ratio to transient, else closed) | rows p (wall..face) | n/sample vol_thick_mm flux/Q rho/rho0 face_y_mm");
            for b in 0..self.nx {
                let xc = self.x_min + (b as f64 + 0.5) * self.dp;
                let cells = &self.acc[b * self.nrows..(b + 1) * self.nrows];
                let n: f64 = cells.iter().map(|e| e[1]).sum();
                if n == 0.0 {
                    continue;
                }
                let pm = (g * (xf - xc)).max(0.0);
                let pt = model(xc, t);
                let ps = cells.iter().map(|e| e[0]).sum::<f64>() / n;
                let rows: Vec<String> = cells
                    .iter()
                    .filter(|e| e[1] > 0.0)
                    .map(|e| format!("{:6.0}", e[0] / e[1]))
                    .collect();
                let vol = cells.iter().map(|e| e[2]).sum::<f64>() / k / self.dp;
                let flux = cells.iter().map(|e| e[3]).sum::<f64>() / k / self.dp;
                let rho = cells.iter().map(|e| e[4]).sum::<f64>() / n / 1000.0;
                let fy = self.face[b];
                eprintln!(
                    "  {:6.2} {:7.0} {:7.0} {:7.0} ({:6.3}) | {} | {:5.1} {:6.4} {:6.4} {:7.5} {:7.4}",
                    1e3 * xc,
                    pm,
                    pt,
                    ps,
                    ps / if pt.is_finite() { pt } else { pm },
                    rows.join(" "),
                    n / k,
                    1e3 * vol,
                    flux / q,
                    rho,
                    if fy[1] > 0.0 { 1e3 * fy[0] / fy[1] } else { f64::NAN }
                );
            }
        }
    }

    fn sets(dp: f64) -> Vec<String> {
        let mut set = if std::env::var("SANDWICH_SHORT").is_ok() {
            super::short_skin()
        } else {
            Vec::new()
        };
        set.push(format!("solver.dp={dp}"));
        if let Ok(v) = std::env::var("SANDWICH_SET") {
            set.extend(v.split(',').map(String::from));
        }
        set
    }

    #[test]
    #[ignore]
    fn gate_zone_rigid_profile() {
        let env = |n: &str, d: f64| {
            std::env::var(n)
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(d)
        };
        let dp = env("SANDWICH_DP", 5e-4);
        let end = env("SANDWICH_END", 0.018);
        let x_max = 1e-3 * env("SANDWICH_XMAX_MM", 14.0);
        let mut prof = GateProfile::new(dp, 0.0, x_max);
        let mut steps = 0u64;
        if std::env::var("SANDWICH_WALLS").is_ok() {
            let start = super::DECK.find("[[solid]]").unwrap();
            let stop = super::DECK.find("[[inlet]]").unwrap();
            let deck = format!("{}{}", &super::DECK[..start], &super::DECK[stop..])
                .replace("[0.05, 0.007], [0.0, 0.007]", "[0.05, 0.002], [0.0, 0.002]")
                .replace(
                    "gap = { solid = \"core\", face = \"ymin\", wall_point = [0.0, 0.0], wall_normal = [0.0, 1.0], porosity_law = { type = \"fibre_conservation\", fibre_volume_fraction = 0.5 }, permeability_law = { type = \"kozeny_carman\", constant = 5e-8 }, gate_medium = \"gap\" }",
                    "",
                );
            let loaded = case::parse(std::path::Path::new("skin.toml"), &deck, &sets(dp)).unwrap();
            let scene =
                match case::scene::build_with(&loaded, &case::BuildOptions::default()).unwrap() {
                    case::Scene::Sph2(s) => s,
                    _ => panic!("expected a 2D SPH scene"),
                };
            let mut sim = sph::Simulation::new(scene.particles, scene.config).unwrap();
            while sim.time() < end {
                sim.step().unwrap();
                steps += 1;
                if sim.time() > end - 2e-3 && steps.is_multiple_of(10) {
                    prof.add(&sim.particles, sim.time());
                }
            }
            eprintln!("between two Adami walls, dp {dp} m, {steps} steps");
        } else {
            let mut scene = super::deck_model(&sets(dp)).unwrap();
            let model = scene.model.clone().unwrap();
            let tr = model
                .transient(super::skin_length(&scene), 160, 800)
                .unwrap();
            let face: Vec<usize> = scene.fem_model.mesh.node_set("ymin").unwrap().to_vec();
            let mut run = scene.simulation().unwrap();
            while run.sim.time() < end {
                run.step().unwrap();
                steps += 1;
                if run.sim.time() > end - 2e-3 && steps.is_multiple_of(10) {
                    prof.add(&run.sim.sph().particles, run.sim.time());
                    let x: Vec<_> = face.iter().map(|&n| run.sim.fem().positions()[n]).collect();
                    prof.add_face(&x);
                }
            }
            eprintln!("sandwich deck, dp {dp} m, {steps} steps");
            prof.print_with(&|x, t| tr.pressure_at(x, t));
            return;
        }
        prof.print();
    }
}
