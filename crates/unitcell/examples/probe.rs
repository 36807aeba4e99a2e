//! Development probe: duct and cylinder-array permeabilities at a few resolutions.
use unitcell::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("duct");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let x: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    match what {
        "duct" => {
            let mut c = CellSpec::new(vec![1.0, 2.0, 4.0], 1.0 / n as f64, 1.0, x);
            c.periodic = vec![false, false, true];
            if n > 5 {
                c.size[2] = 8.0 / n as f64;
            }
            c.smoothing_ratio = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1.3);
            let mut o = PermeabilityOptions::body_force(2, 1.0);
            if args.get(5).map(String::as_str) == Some("w") {
                o.kernel = sph::KernelKind::WendlandC2;
            }
            let r = run_permeability::<3>(&c, &o).unwrap();
            let k = analytic::duct_permeability(1.0, 2.0);
            println!(
                "duct n={n} mu={x}: K={:.5} ref={k:.5} err={:.2}% steps={} t={:.3} dt={:.2e} fluid={} wall={} {:.2}s conv={} {:?}",
                r.permeability, 100.0 * (r.permeability / k - 1.0), r.steps, r.time, r.dt,
                r.fluid_particles, r.wall_particles, r.wall_seconds, r.converged, r.warnings
            );
        }
        "sq" | "hex" => {
            let arr = if what == "sq" {
                Arrangement::Square
            } else {
                Arrangement::Hexagonal
            };
            let c = CellSpec::cylinder_array_2d(arr, x, 1.0, n, 1.0, 1.0);
            let o = PermeabilityOptions::body_force(0, 1.0);
            let r = run_permeability::<2>(&c, &o).unwrap();
            let area = c.size[0] * c.size[1];
            let f = area / r.permeability;
            if std::env::var("HIST").is_ok() {
                for (i, (t, u)) in r.history.iter().enumerate() {
                    if i % 25 == 0 {
                        println!("  t={t:.4} u={u:.6e}");
                    }
                }
                println!("dt={:.3e}", r.dt);
            }
            let reference = if what == "sq" {
                analytic::SANGANI_ACRIVOS_SQUARE
                    .iter()
                    .find(|p| (p.0 - x).abs() < 1e-9)
                    .map(|p| p.1)
                    .unwrap_or(f64::NAN)
            } else {
                let rr = (x * area / (2.0 * std::f64::consts::PI)).sqrt();
                area / analytic::gebart_hexagonal(x, rr)
            };
            println!(
                "{what} n={n} vf={x}: phi={:.4} K={:.4e} F/muU={f:.3} ref={reference:.3} err={:.2}% steps={} t={:.3} {:.2}s conv={}",
                r.fluid_fraction, r.permeability, 100.0 * (f / reference - 1.0), r.steps, r.time, r.wall_seconds, r.converged
            );
        }
        "plane" => {
            let mut c = CellSpec::new(vec![2.0, 1.0], 1.0 / n as f64, 1.0, 1.0);
            c.periodic = vec![true, false];
            c.smoothing_ratio = x;
            let o = PermeabilityOptions::body_force(0, 1.0);
            let r = run_permeability::<2>(&c, &o).unwrap();
            let k = 1.0 / 12.0;
            println!(
                "plane n={n}: K={:.5} err={:.2}%",
                r.permeability,
                100.0 * (r.permeability / k - 1.0)
            );
            let mut prof: Vec<(f64, f64)> = r
                .positions
                .iter()
                .zip(&r.velocities)
                .filter(|(p, _)| p[0] < 1.0 / n as f64)
                .map(|(p, v)| (p[1], v[0]))
                .collect();
            prof.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
            for (y, u) in prof {
                println!("  y={y:.3} u={u:.5} exact={:.5}", 0.5 * y * (1.0 - y));
            }
        }
        _ => {}
    }
}
