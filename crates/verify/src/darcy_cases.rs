//! Verification cases of the `darcy` crate: the CV/FE filling solver against the analytic
//! Darcy fills (rectilinear and radial, constant pressure and constant flow rate, anisotropic
//! radial, shells in 3D, tetrahedra). Each case runs three mesh sizes (two in quick mode) and
//! prints the convergence table in its row notes; the rows compare the finest mesh.

use std::f64::consts::PI;

use darcy::{
    box_tets, circle, disc_with_hole, from_principal_2d, isotropic, polygon_with_holes, rectangle,
    rotate, sample_on_grid, DarcyError, DarcyProblem, DarcySolver, ElementKind, Inlet,
    InletCondition, StepInfo, Vent,
};

use crate::{Case, ErrorKind, Row};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "darcy/rect_const_pressure",
            description: "1D rectilinear fill at constant pressure: x_f = sqrt(2 K dp t / (phi mu))",
            run: rect_const_pressure,
        },
        Case {
            name: "darcy/rect_const_flow",
            description: "1D rectilinear fill at constant flow rate: x_f = Q t / (phi A), p_in = mu Q x_f / (K A)",
            run: rect_const_flow,
        },
        Case {
            name: "darcy/radial_const_pressure",
            description: "radial fill from a hole r0 at constant pressure: t(r_f) = phi mu (2 r_f^2 ln(r_f/r0) - r_f^2 + r0^2) / (4 K dp)",
            run: radial_const_pressure,
        },
        Case {
            name: "darcy/radial_const_flow",
            description: "radial fill at constant flow rate: r_f^2 = r0^2 + Q t / (pi b phi), p_in = mu Q ln(r_f/r0) / (2 pi K b)",
            run: radial_const_flow,
        },
        Case {
            name: "darcy/anisotropic_radial",
            description: "point injection in a rotated orthotropic preform: elliptic front, axis ratio sqrt(K1/K2) along K's eigenvectors",
            run: anisotropic_radial,
        },
        Case {
            name: "darcy/shell_3d",
            description: "a flat anisotropic shell rotated into 3D fills exactly like the 2D one (in-plane projection of K)",
            run: shell_3d,
        },
        Case {
            name: "darcy/tet_1d",
            description: "1D constant-pressure fill on a tetrahedral box mesh: fill time phi mu L^2 / (2 K dp)",
            run: tet_1d,
        },
    ]
}

// Material and process data shared by the cases (typical RTM values).
const K: f64 = 1e-10; // m^2
const PHI: f64 = 0.5;
const MU: f64 = 0.1; // Pa s
const DP: f64 = 1e5; // Pa

/// Runs a problem to completion.
fn fill(problem: DarcyProblem) -> Result<(DarcySolver, Vec<StepInfo>), DarcyError> {
    let mut s = DarcySolver::new(problem)?;
    let steps = s.run()?;
    Ok((s, steps))
}

/// Largest finite fill time, s.
fn last_fill_time(s: &DarcySolver) -> f64 {
    s.fill_time()
        .iter()
        .cloned()
        .filter(|t| t.is_finite())
        .fold(f64::NAN, f64::max)
}

/// A failed run: one row with a NaN result (never passes) naming the error.
fn failed(case: &str, quantity: &str, reference: f64, tol: f64, err: &DarcyError) -> Vec<Row> {
    vec![Row::relative(case, quantity, reference, f64::NAN, tol).note(format!("run failed: {err}"))]
}

/// "label: h = .. err = .. ; ..., observed order p" for a convergence table.
fn convergence(label: &str, h: &[f64], e: &[f64]) -> String {
    let mut s = format!("{label}:");
    for (k, (hk, ek)) in h.iter().zip(e).enumerate() {
        s.push_str(&format!(" h={hk:.3e} err={ek:.3e}"));
        if k > 0 && ek.abs() > 0.0 && e[k - 1].abs() > 0.0 {
            s.push_str(&format!(
                " (order {:.2})",
                (e[k - 1].abs() / ek.abs()).ln() / (h[k - 1] / hk).ln()
            ));
        }
        s.push(';');
    }
    s
}

fn sizes(quick: bool, full: [usize; 3]) -> Vec<usize> {
    if quick {
        full[..2].to_vec()
    } else {
        full.to_vec()
    }
}

// ---------------------------------------------------------------------------------------------

const RECT_L: f64 = 0.5; // m
const RECT_W: f64 = 0.05; // m
const RECT_B: f64 = 0.005; // m

fn channel(nx: usize, condition: InletCondition) -> Result<DarcyProblem, DarcyError> {
    let mesh = rectangle(RECT_L, RECT_W, nx, 2, ElementKind::Tri3, RECT_B)?;
    let left = mesh.node_set("left")?.to_vec();
    let right = mesh.node_set("right")?.to_vec();
    let mut p = DarcyProblem::uniform(mesh, isotropic(K), PHI, MU);
    p.inlets.push(Inlet::new("gate", left, condition));
    p.vents.push(Vent {
        name: "vent".into(),
        nodes: right,
        pressure: 0.0,
    });
    Ok(p)
}

fn rect_const_pressure(quick: bool) -> Vec<Row> {
    let case = "darcy/rect_const_pressure";
    let t_ref = PHI * MU * RECT_L * RECT_L / (2.0 * K * DP);
    let x_ref = |t: f64| (2.0 * K * DP * t / (PHI * MU)).sqrt();
    let (mut h, mut e_fill, mut e_front) = (vec![], vec![], vec![]);
    let mut last = (f64::NAN, f64::NAN, f64::NAN);
    for nx in sizes(quick, [100, 200, 400]) {
        let run = channel(nx, InletCondition::Pressure(DP)).and_then(fill);
        let (s, steps) = match run {
            Ok(r) => r,
            Err(err) => return failed(case, "fill time (s)", t_ref, 0.01, &err),
        };
        let t_fill = last_fill_time(&s);
        // Front from the resin volume at t_ref / 4 (interpolated between steps).
        let tq = 0.25 * t_ref;
        let a = PHI * RECT_W * RECT_B;
        let total = s.pore_volume().iter().sum::<f64>();
        let mut x_f = f64::NAN;
        let mut prev = (0.0, 0.0);
        for st in &steps {
            let v = st.filled_fraction * total;
            if st.time >= tq {
                let w = (tq - prev.0) / (st.time - prev.0);
                x_f = (prev.1 + w * (v - prev.1)) / a;
                break;
            }
            prev = (st.time, v);
        }
        h.push(RECT_L / nx as f64);
        e_fill.push((t_fill - t_ref) / t_ref);
        e_front.push((x_f - x_ref(tq)) / x_ref(tq));
        last = (t_fill, x_f, x_ref(tq));
    }
    let note_fill = convergence("fill time rel. error", &h, &e_fill);
    let note_front = convergence("front x_f(t_fill/4) rel. error", &h, &e_front);
    vec![
        Row::relative(case, "fill time (s), L = 0.5 m", t_ref, last.0, 0.01).note(note_fill),
        Row::relative(case, "front x_f (m) at t = t_fill/4", last.2, last.1, 0.01).note(note_front),
    ]
}

fn rect_const_flow(quick: bool) -> Vec<Row> {
    let case = "darcy/rect_const_flow";
    let q = 1e-6; // m^3/s
    let a = RECT_W * RECT_B;
    let t_ref = PHI * a * RECT_L / q;
    let p_end_ref = MU * q * RECT_L / (K * a);
    let (mut h, mut e_fill, mut e_pend, mut e_pfront) = (vec![], vec![], vec![], vec![]);
    let mut last = (f64::NAN, f64::NAN, f64::NAN);
    for nx in sizes(quick, [100, 200, 400]) {
        let (s, steps) = match channel(nx, InletCondition::FlowRate(q)).and_then(fill) {
            Ok(r) => r,
            Err(err) => return failed(case, "fill time (s)", t_ref, 0.01, &err),
        };
        let t_fill = last_fill_time(&s);
        let p_end = steps
            .last()
            .map(|st| st.inlet_pressures[0])
            .unwrap_or(f64::NAN);
        // Time average of the (piecewise constant) p_in over [0.45, 0.55] t_ref against that of
        // mu Q x_f(t) / (K A), x_f = Q t / (phi A), i.e. its value at t_ref / 2.
        let (w0, w1) = (0.45 * t_ref, 0.55 * t_ref);
        let mut integral = 0.0;
        let mut t_prev: f64 = 0.0;
        for st in &steps {
            let overlap = (st.time.min(w1) - t_prev.max(w0)).max(0.0);
            integral += overlap * st.inlet_pressures[0];
            t_prev = st.time;
        }
        let p_half = integral / (w1 - w0);
        let p_half_ref = MU * q * (q * 0.5 * t_ref / (PHI * a)) / (K * a);
        let worst = (p_half - p_half_ref) / p_half_ref;
        h.push(RECT_L / nx as f64);
        e_fill.push((t_fill - t_ref) / t_ref);
        e_pend.push((p_end - p_end_ref) / p_end_ref);
        e_pfront.push(worst);
        last = (t_fill, p_end, p_half);
    }
    vec![
        Row::relative(case, "fill time (s) = phi A L / Q", t_ref, last.0, 0.01).note(convergence(
            "fill time rel. error",
            &h,
            &e_fill,
        )),
        Row::relative(
            case,
            "inlet pressure at end of fill (Pa) = mu Q L / (K A)",
            p_end_ref,
            last.1,
            0.01,
        )
        .note(convergence("p_in(L) rel. error", &h, &e_pend)),
        Row::relative(
            case,
            "mean inlet pressure (Pa) over t in [0.45, 0.55] t_fill = mu Q x_f(t_fill/2) / (K A)",
            0.5 * p_end_ref,
            last.2,
            0.01,
        )
        .note(convergence("p_in(t_fill/2) rel. error", &h, &e_pfront)),
    ]
}

// ---------------------------------------------------------------------------------------------

const R0: f64 = 0.01; // m, inlet hole radius
const R1: f64 = 0.2; // m, mould radius
const DISC_B: f64 = 0.005; // m, thickness

fn disc(n_radial: usize, condition: InletCondition) -> Result<DarcyProblem, DarcyError> {
    // Grading 1.03 refines toward the hole where the log pressure profile bends most.
    let mesh = disc_with_hole(
        R0,
        R1,
        n_radial,
        4 * n_radial,
        1.03,
        ElementKind::Tri3,
        DISC_B,
    )?;
    let inner = mesh.node_set("inner")?.to_vec();
    let outer = mesh.node_set("outer")?.to_vec();
    let mut p = DarcyProblem::uniform(mesh, isotropic(K), PHI, MU);
    p.inlets.push(Inlet::new("hole", inner, condition));
    p.vents.push(Vent {
        name: "rim".into(),
        nodes: outer,
        pressure: 0.0,
    });
    Ok(p)
}

fn radial_time(r: f64) -> f64 {
    PHI * MU / (4.0 * K * DP) * (2.0 * r * r * (r / R0).ln() - r * r + R0 * R0)
}

fn radial_const_pressure(quick: bool) -> Vec<Row> {
    let case = "darcy/radial_const_pressure";
    let t_ref = radial_time(R1);
    let (mut h, mut e_fill, mut e_half) = (vec![], vec![], vec![]);
    let mut last = (f64::NAN, f64::NAN, f64::NAN);
    for nr in sizes(quick, [20, 40, 80]) {
        let (s, _) = match disc(nr, InletCondition::Pressure(DP)).and_then(fill) {
            Ok(r) => r,
            Err(err) => return failed(case, "fill time (s)", t_ref, 0.02, &err),
        };
        let t_fill = last_fill_time(&s);
        // Fill time of the ring nearest R1/2 against t(r) at the outer edge of its CV.
        let mesh = &s.problem().mesh;
        let nt = 4 * nr;
        let radius = |i: usize| {
            let x = mesh.nodes[i * nt];
            (x[0] * x[0] + x[1] * x[1]).sqrt()
        };
        let ring = (0..=nr)
            .min_by(|&a, &b| {
                (radius(a) - 0.5 * R1)
                    .abs()
                    .total_cmp(&(radius(b) - 0.5 * R1).abs())
            })
            .unwrap_or(0);
        let r_edge = 0.5 * (radius(ring) + radius(ring + 1));
        let t_half: f64 = (0..nt).map(|j| s.fill_time()[ring * nt + j]).sum::<f64>() / nt as f64;
        let t_half_ref = radial_time(r_edge);
        h.push((R1 - R0) / nr as f64);
        e_fill.push((t_fill - t_ref) / t_ref);
        e_half.push((t_half - t_half_ref) / t_half_ref);
        last = (t_fill, t_half, t_half_ref);
    }
    let mut rows = vec![
        Row::relative(
            case,
            "fill time (s) of the rim r = 0.2 m",
            t_ref,
            last.0,
            0.02,
        )
        .note(convergence("fill time rel. error", &h, &e_fill)),
        Row::relative(
            case,
            "fill time (s) of the ring near r = 0.1 m",
            last.2,
            last.1,
            0.02,
        )
        .note(convergence("mid-ring fill time rel. error", &h, &e_half)),
    ];
    // The same fill on unstructured meshes with the Courant-limited step.
    rows.extend(radial_courant(quick));
    rows
}

fn radial_const_flow(quick: bool) -> Vec<Row> {
    let case = "darcy/radial_const_flow";
    let q = 1e-6; // m^3/s
    let t_ref = PI * DISC_B * PHI * (R1 * R1 - R0 * R0) / q;
    let p_ref = |r: f64| MU * q / (2.0 * PI * K * DISC_B) * (r / R0).ln();
    let (mut h, mut e_fill, mut e_p, mut e_pmid) = (vec![], vec![], vec![], vec![]);
    let mut last = (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    for nr in sizes(quick, [20, 40, 80]) {
        let (s, steps) = match disc(nr, InletCondition::FlowRate(q)).and_then(fill) {
            Ok(r) => r,
            Err(err) => return failed(case, "fill time (s)", t_ref, 0.02, &err),
        };
        let t_fill = last_fill_time(&s);
        let p_end = steps
            .last()
            .map(|st| st.inlet_pressures[0])
            .unwrap_or(f64::NAN);
        // p_in during the step in which the front passes r = R1/2 (from the resin volume).
        let total = s.pore_volume().iter().sum::<f64>();
        let gate: f64 = s.problem().inlets[0]
            .nodes
            .iter()
            .map(|&n| s.pore_volume()[n])
            .sum();
        let mut v_prev = gate;
        let mut pmid = (f64::NAN, f64::NAN);
        for st in &steps {
            let v = st.filled_fraction * total;
            let v_mid = 0.5 * (v + v_prev);
            v_prev = v;
            let r_mid = (R0 * R0 + v_mid / (PI * DISC_B * PHI)).sqrt();
            if r_mid >= 0.5 * R1 {
                pmid = (st.inlet_pressures[0], p_ref(r_mid));
                break;
            }
        }
        h.push((R1 - R0) / nr as f64);
        e_fill.push((t_fill - t_ref) / t_ref);
        e_p.push((p_end - p_ref(R1)) / p_ref(R1));
        e_pmid.push((pmid.0 - pmid.1) / pmid.1);
        last = (t_fill, p_end, pmid.0, pmid.1);
    }
    vec![
        Row::relative(
            case,
            "fill time (s) = pi b phi (R^2 - r0^2) / Q",
            t_ref,
            last.0,
            0.02,
        )
        .note(convergence("fill time rel. error", &h, &e_fill)),
        Row::relative(
            case,
            "inlet pressure (Pa) when the front reaches the rim",
            p_ref(R1),
            last.1,
            0.02,
        )
        .note(convergence("p_in(R) rel. error", &h, &e_p)),
        Row::relative(
            case,
            "inlet pressure (Pa) when the front passes r = 0.1 m",
            last.3,
            last.2,
            0.02,
        )
        .note(convergence("p_in(R/2) rel. error", &h, &e_pmid)),
    ]
}

/// Unstructured disc (constrained Delaunay) with the same data as the radial cases.
fn unstructured_disc(max_area: f64, front_courant: f64) -> Result<DarcyProblem, DarcyError> {
    let n_outline = ((2.0 * PI * R1 / max_area.sqrt()) as usize).clamp(24, 4000);
    let n_hole = ((2.0 * PI * R0 / max_area.sqrt()) as usize).clamp(12, 400);
    let mesh = polygon_with_holes(
        &circle([0.0, 0.0], R1, n_outline),
        &[circle([0.0, 0.0], R0, n_hole)],
        max_area,
        DISC_B,
    )?;
    let inner = mesh.node_set("hole0")?.to_vec();
    let outer = mesh.node_set("outer")?.to_vec();
    let mut p = DarcyProblem::uniform(mesh, isotropic(K), PHI, MU);
    p.inlets
        .push(Inlet::new("hole", inner, InletCondition::Pressure(DP)));
    p.vents.push(Vent {
        name: "rim".into(),
        nodes: outer,
        pressure: 0.0,
    });
    p.front_courant = front_courant;
    Ok(p)
}

/// Rows of `darcy/radial_const_pressure` on unstructured meshes with `front_courant = 0.5`
/// (several CVs per step, overflow passed on), the classic step's result in the note.
fn radial_courant(quick: bool) -> Vec<Row> {
    let case = "darcy/radial_const_pressure";
    let t_ref = radial_time(R1);
    let areas = if quick {
        vec![1.6e-4, 4e-5]
    } else {
        vec![1.6e-4, 4e-5, 1e-5]
    };
    let (mut h, mut e_c, mut notes) = (vec![], vec![], vec![]);
    let mut last = f64::NAN;
    for &area in &areas {
        let (s, steps) = match unstructured_disc(area, 0.5).and_then(fill) {
            Ok(r) => r,
            Err(err) => {
                return failed(
                    case,
                    "fill time (s), front_courant = 0.5",
                    t_ref,
                    0.02,
                    &err,
                )
            }
        };
        let t = last_fill_time(&s);
        h.push(area.sqrt());
        e_c.push((t - t_ref) / t_ref);
        notes.push(format!(
            "{} nodes: {} steps;",
            s.pore_volume().len(),
            steps.len()
        ));
        last = t;
    }
    // The classic one-CV-per-step fill of the coarsest mesh, for comparison.
    let classic = unstructured_disc(areas[0], 0.0).and_then(fill);
    let classic_note = match classic {
        Ok((s, steps)) => format!(
            " classic (front_courant = 0) on the coarsest mesh: {} steps, fill time rel. error {:.3e}",
            steps.len(),
            (last_fill_time(&s) - t_ref) / t_ref
        ),
        Err(err) => format!(" classic run failed: {err}"),
    };
    vec![Row::relative(
        case,
        "fill time (s) of the rim, unstructured mesh, front_courant = 0.5",
        t_ref,
        last,
        0.02,
    )
    .note(format!(
        "{} {}{classic_note}",
        convergence("fill time rel. error", &h, &e_c),
        notes.join(" ")
    ))]
}

// ---------------------------------------------------------------------------------------------

fn anisotropic_radial(quick: bool) -> Vec<Row> {
    let case = "darcy/anisotropic_radial";
    let (k1, k2, angle) = (4.0 * K, K, 30f64.to_radians());
    let ratio_ref = (k1 / k2).sqrt();
    let (r_out, r_hole) = (0.2, 0.004);
    let (mut h, mut e_ratio, mut e_angle) = (vec![], vec![], vec![]);
    let mut last = (f64::NAN, f64::NAN);
    let areas = if quick {
        vec![4e-5, 2e-5]
    } else {
        vec![4e-5, 2e-5, 1e-5]
    };
    for max_area in areas {
        let result = (|| -> Result<(f64, f64), DarcyError> {
            let mesh = polygon_with_holes(
                &circle([0.0, 0.0], r_out, 160),
                &[circle([0.0, 0.0], r_hole, 12)],
                max_area,
                DISC_B,
            )?;
            let hole = mesh.node_set("hole0")?.to_vec();
            let mut p = DarcyProblem::uniform(mesh, from_principal_2d(k1, k2, angle), PHI, MU);
            p.inlets
                .push(Inlet::new("centre", hole, InletCondition::Pressure(DP)));
            // Stop before the major semi-axis (~ 0.75 r_out) reaches the rim.
            let a_stop: f64 = 0.75 * r_out;
            // Equivalent isotropic radius in the stretched frame: r' = a / sqrt(K1 / Kg).
            let kg = (k1 * k2).sqrt();
            let r_eq = a_stop / (k1 / kg).sqrt();
            let r0_eq = r_hole; // the hole is circular; its image is nearly a point for r >> r0
            p.end_time = PHI * MU / (4.0 * kg * DP)
                * (2.0 * r_eq * r_eq * (r_eq / r0_eq).ln() - r_eq * r_eq + r0_eq * r0_eq);
            p.front_courant = 0.0;
            let (s, _) = fill(p)?;
            let t_c = s.time();
            // Fill-time iso-line t = t_c by sampling onto a grid; region moments.
            let n = 400;
            let dx = 2.0 * r_out / n as f64;
            let times = sample_on_grid(
                &s.problem().mesh,
                s.fill_time(),
                [-r_out + 0.5 * dx, -r_out + 0.5 * dx, 0.0],
                [dx, dx],
                n,
                n,
            )?;
            let (mut m, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0);
            for j in 0..n {
                for i in 0..n {
                    let (x, y) = (
                        -r_out + (i as f64 + 0.5) * dx,
                        -r_out + (j as f64 + 0.5) * dx,
                    );
                    let inside_hole = x * x + y * y < r_hole * r_hole;
                    let tv = times[j * n + i];
                    if inside_hole || (tv.is_finite() && tv <= t_c) {
                        m += 1.0;
                        sxx += x * x;
                        syy += y * y;
                        sxy += x * y;
                    }
                }
            }
            let (sxx, syy, sxy) = (sxx / m, syy / m, sxy / m);
            let tr = 0.5 * (sxx + syy);
            let d = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
            let (l1, l2) = (tr + d, tr - d);
            let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
            Ok(((l1 / l2).sqrt(), theta))
        })();
        let (ratio, theta) = match result {
            Ok(v) => v,
            Err(err) => return failed(case, "front axis ratio", ratio_ref, 0.03, &err),
        };
        h.push(max_area.sqrt());
        e_ratio.push((ratio - ratio_ref) / ratio_ref);
        e_angle.push((theta - angle).to_degrees());
        last = (ratio, theta.to_degrees());
    }
    vec![
        Row::relative(
            case,
            "front ellipse axis ratio (second moments)",
            ratio_ref,
            last.0,
            0.03,
        )
        .note(convergence("axis ratio rel. error", &h, &e_ratio)),
        Row::absolute(
            case,
            "front major-axis angle (deg)",
            angle.to_degrees(),
            last.1,
            2.0,
        )
        .note(convergence("angle error (deg)", &h, &e_angle)),
    ]
}

// ---------------------------------------------------------------------------------------------

fn shell_3d(quick: bool) -> Vec<Row> {
    let case = "darcy/shell_3d";
    // Rotation about the unit axis (1, 2, 3)/sqrt(14) by 50 degrees (Rodrigues).
    let axis = {
        let n = 14f64.sqrt();
        [1.0 / n, 2.0 / n, 3.0 / n]
    };
    let th = 50f64.to_radians();
    let (s, c) = th.sin_cos();
    let mut rot = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let kron = if i == j { 1.0 } else { 0.0 };
            let cross = match (i, j) {
                (0, 1) => -axis[2],
                (0, 2) => axis[1],
                (1, 0) => axis[2],
                (1, 2) => -axis[0],
                (2, 0) => -axis[1],
                (2, 1) => axis[0],
                _ => 0.0,
            };
            rot[i][j] = c * kron + s * cross + (1.0 - c) * axis[i] * axis[j];
        }
    }
    let k2d = from_principal_2d(3.0 * K, K, 20f64.to_radians());
    let mut notes = Vec::new();
    let mut worst: f64 = 0.0;
    let mut t_last = (f64::NAN, f64::NAN);
    let kinds = [ElementKind::Tri3, ElementKind::Quad4];
    for kind in kinds {
        for nx in sizes(quick, [10, 20, 40]) {
            let run = (|| -> Result<(f64, f64, f64), DarcyError> {
                let mesh = rectangle(0.4, 0.2, nx, nx / 2, kind, 0.004)?;
                let corner = vec![0usize];
                let far = vec![mesh.nodes.len() - 1];
                let mut flat = DarcyProblem::uniform(mesh.clone(), k2d, PHI, MU);
                flat.inlets.push(Inlet::new(
                    "corner",
                    corner.clone(),
                    InletCondition::Pressure(DP),
                ));
                flat.vents.push(Vent {
                    name: "far".into(),
                    nodes: far.clone(),
                    pressure: 0.0,
                });
                let mut mesh3 = mesh;
                for x in &mut mesh3.nodes {
                    let y = [0, 1, 2].map(|i| {
                        rot[i][0] * x[0] + rot[i][1] * x[1] + rot[i][2] * x[2] + 0.1 * i as f64
                    });
                    *x = y;
                }
                // The 3D tensor: the rotated in-plane tensor plus a large out-of-plane component,
                // which the projection onto the shell plane must discard.
                let mut k3 = k2d;
                k3[2][2] = 50.0 * K;
                let k3 = rotate(&k3, &rot);
                let mut shell = DarcyProblem::uniform(mesh3, k3, PHI, MU);
                shell.inlets = flat.inlets.clone();
                shell.vents = flat.vents.clone();
                let (a, _) = fill(flat)?;
                let (b, _) = fill(shell)?;
                let mut diff: f64 = 0.0;
                for (ta, tb) in a.fill_time().iter().zip(b.fill_time()) {
                    if ta.is_finite() && *ta > 0.0 {
                        diff = diff.max(((ta - tb) / ta).abs());
                    } else if ta.is_finite() != tb.is_finite() {
                        diff = f64::INFINITY;
                    }
                }
                Ok((diff, last_fill_time(&a), last_fill_time(&b)))
            })();
            match run {
                Ok((d, ta, tb)) => {
                    worst = worst.max(d);
                    notes.push(format!(
                        "{} nx={nx}: max rel. fill-time difference {d:.2e};",
                        kind.name()
                    ));
                    t_last = (ta, tb);
                }
                Err(err) => {
                    return failed(
                        case,
                        "max rel. nodal fill-time difference 3D vs 2D",
                        0.0,
                        1e-6,
                        &err,
                    )
                }
            }
        }
    }
    vec![
        Row::with_error(
            case,
            "max rel. nodal fill-time difference, shell in 3D vs flat 2D",
            0.0,
            worst,
            worst,
            ErrorKind::Absolute,
            1e-6,
        )
        .note(notes.join(" ")),
        Row::relative(
            case,
            "fill time (s), shell in 3D vs flat 2D (finest quad mesh)",
            t_last.0,
            t_last.1,
            1e-6,
        ),
    ]
}

fn tet_1d(quick: bool) -> Vec<Row> {
    let case = "darcy/tet_1d";
    let (l, w) = (0.5, 0.05);
    let t_ref = PHI * MU * l * l / (2.0 * K * DP);
    let (mut h, mut e) = (vec![], vec![]);
    let mut last = f64::NAN;
    for nx in sizes(quick, [20, 40, 80]) {
        let run = (|| -> Result<f64, DarcyError> {
            let mesh = box_tets([l, w, w], [nx, 2, 2])?;
            let left = mesh.node_set("left")?.to_vec();
            let right = mesh.node_set("right")?.to_vec();
            let mut p = DarcyProblem::uniform(mesh, isotropic(K), PHI, MU);
            p.inlets
                .push(Inlet::new("face", left, InletCondition::Pressure(DP)));
            p.vents.push(Vent {
                name: "outlet".into(),
                nodes: right,
                pressure: 0.0,
            });
            let (s, _) = fill(p)?;
            Ok(last_fill_time(&s))
        })();
        let t = match run {
            Ok(t) => t,
            Err(err) => return failed(case, "fill time (s)", t_ref, 0.02, &err),
        };
        h.push(l / nx as f64);
        e.push((t - t_ref) / t_ref);
        last = t;
    }
    vec![Row::relative(
        case,
        "fill time (s), L = 0.5 m, tet4 box",
        t_ref,
        last,
        0.02,
    )
    .note(convergence("fill time rel. error", &h, &e))]
}
