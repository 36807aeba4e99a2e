use unitcell::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a[1].parse().unwrap();
    let vf: f64 = a[2].parse().unwrap();
    let c0: f64 = a[3].parse().unwrap();
    let c = CellSpec::cylinder_array_2d(Arrangement::Square, vf, 1.0, n, 1.0, 1.0);
    let mut o = PermeabilityOptions::body_force(0, 1.0);
    o.sound_speed = Some(c0);
    o.steady_tolerance = a[4].parse().unwrap();
    let r = run_permeability::<2>(&c, &o).unwrap();
    println!(
        "n={n} vf={vf} c0={c0}: F/muU={:.3} steps={} dt={:.2e} {:.1}s",
        1.0 / r.permeability,
        r.steps,
        r.dt,
        r.wall_seconds
    );
}
