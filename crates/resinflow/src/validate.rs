//! `resinflow validate` and `resinflow bench`.

use std::process::ExitCode;
use verify::{ErrorKind, Row};

fn format_error(r: &Row) -> String {
    match r.kind {
        ErrorKind::Relative => format!("{:.3} %", 100.0 * r.error),
        ErrorKind::Absolute => format!("{:.3e}", r.error),
    }
}

fn format_tolerance(r: &Row) -> String {
    match r.kind {
        ErrorKind::Relative => format!("{:.3} %", 100.0 * r.tolerance),
        ErrorKind::Absolute => format!("{:.3e}", r.tolerance),
    }
}

/// The verification table as text, one row per compared quantity.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<28} {:<44} {:>13} {:>13} {:>11} {:>11}  {}\n",
        "case", "quantity", "reference", "result", "error", "tolerance", "status"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:<44} {:>13.6e} {:>13.6e} {:>11} {:>11}  {}\n",
            r.case,
            r.quantity,
            r.reference,
            r.result,
            format_error(r),
            format_tolerance(r),
            if r.passed() { "PASS" } else { "FAIL" }
        ));
    }
    let notes: Vec<&Row> = rows.iter().filter(|r| !r.note.is_empty()).collect();
    if !notes.is_empty() {
        s.push_str("\nnotes:\n");
        for r in notes {
            s.push_str(&format!("  {} / {}: {}\n", r.case, r.quantity, r.note));
        }
    }
    s
}

pub fn main(quick: bool, name: Option<&str>, list: bool) -> ExitCode {
    let cases = verify::select(name.unwrap_or(""));
    if list {
        for c in &cases {
            crate::out!("{:<28} {}", c.name, c.description);
        }
        return ExitCode::SUCCESS;
    }
    if cases.is_empty() {
        eprintln!(
            "error: no verification case matches {:?} (see `resinflow validate --list`)",
            name.unwrap_or("")
        );
        return ExitCode::from(crate::EXIT_INPUT);
    }
    let mut rows = Vec::new();
    for c in &cases {
        let t = std::time::Instant::now();
        eprintln!("running {} ...", c.name);
        let r = (c.run)(quick);
        eprintln!("  {} done in {:.1} s", c.name, t.elapsed().as_secs_f64());
        rows.extend(r);
    }
    crate::out!("{}", table(&rows).trim_end());
    let failed = rows.iter().filter(|r| !r.passed()).count();
    crate::out!("\n{} passed, {} failed", rows.len() - failed, failed);
    if failed > 0 {
        ExitCode::from(crate::EXIT_RUNTIME)
    } else {
        ExitCode::SUCCESS
    }
}

/// Throughput benchmarks: SPH dam breaks (particle-steps/s, neighbours, memory per particle),
/// the periodic 3D duct of Table 1 (particle-steps/s, steps to steady state),
/// the Darcy radial fill (time per pressure solve), the explicit FE block (element-steps/s) and
/// the coupled SPH-FE-contact column on a block (particle- and element-steps/s, share of the
/// contact search).
pub fn bench(quick: bool, name: Option<&str>) -> ExitCode {
    let filter = name.unwrap_or("");
    let wanted = |n: &str| filter.is_empty() || n.contains(filter);
    let threads = rayon::current_num_threads();
    crate::out!("resinflow bench: {threads} threads; figures depend on the machine and its load");
    if wanted("sph") {
        crate::out!(
            "\n{:<22} {:>10} {:>10} {:>7} {:>9} {:>16} {:>11} {:>10}",
            "sph case",
            "particles",
            "fluid",
            "steps",
            "wall s",
            "fluid p-steps/s",
            "neighbours",
            "B/particle"
        );
        let mut runs: Vec<(&str, f64, usize)> = vec![
            ("2d", 0.01, 200),
            ("2d", 0.005, 100),
            ("3d", 0.02, 50),
            ("3d", 0.01, 30),
        ];
        if !quick {
            runs.push(("2d", 0.0025, 50));
            runs.push(("3d", 0.005, 10));
            runs.push(("3d", 0.004, 5));
        }
        for (dim, dp, steps) in runs {
            let r = if dim == "2d" {
                verify::sph_bench::dam_break_2d(dp, steps)
            } else {
                verify::sph_bench::dam_break_3d(dp, steps)
            };
            crate::out!(
                "{:<22} {:>10} {:>10} {:>7} {:>9.2} {:>16.3e} {:>11.1} {:>10.0}",
                format!("{} dp={}", r.name, dp),
                r.particles,
                r.fluid_particles,
                r.steps,
                r.wall_seconds,
                r.particle_steps_per_second,
                r.neighbours_per_particle,
                r.bytes_per_particle
            );
            crate::out!("    per step: {}", r.phases);
        }
    }
    if wanted("duct") {
        // Paper Table 1 duct (5 x 10 x 20 lattice), body force to steady state, at the default
        // viscous factor 0.125 and (full) larger ones: dt is the viscous limit in this
        // creeping flow, so steps to steady state scale as 1 / factor while stable.
        crate::out!(
            "\n{:<22} {:>9} {:>8} {:>7} {:>10} {:>8} {:>9} {:>16} {:>10} {:>8}",
            "duct case",
            "particles",
            "fluid",
            "C_visc",
            "dt s",
            "steps",
            "wall s",
            "all p-steps/s",
            "K err",
            "steady"
        );
        // (viscous factor, c0): the unit-cell default c0 = 20 m/s (acoustic limit binds), then
        // c0 = 10 u_max = 1.25 m/s (the viscous limit binds)
        let mut runs: Vec<(f64, Option<f64>)> = vec![(0.125, None), (0.125, Some(1.25))];
        if !quick {
            runs.extend([(0.25, Some(1.25)), (0.375, Some(1.25)), (0.5, Some(1.25))]);
        }
        for (f, c0) in runs {
            let r = verify::duct_bench::duct_bench(5, f, c0);
            crate::out!(
                "{:<22} {:>9} {:>8} {:>7.3} {:>10.3e} {:>8} {:>9.2} {:>16.3e} {:>9.2} % {:>8}",
                format!("duct 5x10x20 c0={}", r.sound_speed),
                r.fluid_particles + r.wall_particles,
                r.fluid_particles,
                f,
                r.dt,
                r.steps,
                r.wall_seconds,
                r.particle_steps_per_second,
                100.0 * r.permeability_error,
                match (&r.failure, r.converged) {
                    (Some(_), _) => "unstable",
                    (None, true) => "yes",
                    (None, false) => "no",
                }
            );
        }
    }
    if wanted("darcy") {
        crate::out!(
            "\n{:<22} {:>10} {:>8} {:>9} {:>8} {:>14} {:>14}",
            "darcy case",
            "nodes",
            "steps",
            "wall s",
            "solves",
            "s per solve",
            "fill-time err"
        );
        let sizes: &[usize] = if quick {
            &[10_000, 30_000]
        } else {
            &[10_000, 30_000, 100_000]
        };
        for &n in sizes {
            let r = verify::darcy_bench::radial_fill_bench(n);
            crate::out!(
                "{:<22} {:>10} {:>8} {:>9.2} {:>8} {:>14.3e} {:>13.3} %",
                format!("radial {}", r.mesh),
                r.nodes,
                r.steps,
                r.wall_seconds,
                r.solves,
                r.mean_solve_seconds,
                100.0 * r.fill_time_error
            );
        }
    }
    if wanted("fem") {
        crate::out!(
            "\n{:<22} {:>10} {:>8} {:>9} {:>18}",
            "fem case",
            "elements",
            "steps",
            "wall s",
            "element-steps/s"
        );
        let sizes: &[usize] = if quick {
            &[8_000]
        } else {
            &[8_000, 64_000, 216_000]
        };
        for &n in sizes {
            let (elements, steps, wall, rate) = fem::bench::fem_bench(n);
            crate::out!(
                "{:<22} {:>10} {:>8} {:>9.2} {:>18.3e}",
                "hex8 block",
                elements,
                steps,
                wall,
                rate
            );
        }
    }
    if wanted("coupled") {
        crate::out!(
            "\n{:<22} {:>10} {:>9} {:>7} {:>9} {:>16} {:>16} {:>9} {:>7} {:>7}",
            "coupled case",
            "fluid",
            "elements",
            "steps",
            "wall s",
            "fluid p-steps/s",
            "element-steps/s",
            "contact",
            "sph",
            "fem"
        );
        let mut runs: Vec<(usize, usize, u64)> = vec![(2, 40, 100), (2, 100, 30), (3, 12, 20)];
        if !quick {
            runs.push((2, 200, 20));
            runs.push((3, 24, 10));
        }
        for (dim, n, steps) in runs {
            let r = if dim == 2 {
                verify::coupled_bench::column_bench::<2>(n, steps)
            } else {
                verify::coupled_bench::column_bench::<3>(n, steps)
            };
            match r {
                Ok(r) => crate::out!(
                    "{:<22} {:>10} {:>9} {:>7} {:>9.2} {:>16.3e} {:>16.3e} {:>8.1}% {:>6.1}% {:>6.1}%",
                    r.name,
                    r.fluid_particles,
                    r.elements,
                    r.steps,
                    r.wall_seconds,
                    r.particle_steps_per_second,
                    r.element_steps_per_second,
                    100.0 * r.contact_share,
                    100.0 * r.sph_share,
                    100.0 * r.fem_share
                ),
                Err(e) => crate::out!("{:<22} failed: {e}", format!("{dim}d column n={n}")),
            }
        }
        crate::out!(
            "(coupled: fluid column resting on an elastic block, laterally periodic; shares of the summed stage times of a coupled step: contact search + forces, SPH step, FE step)"
        );
    }
    ExitCode::SUCCESS
}
