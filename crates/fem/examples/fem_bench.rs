//! `cargo run -p fem --release --example fem_bench [n_elements...]`: element-steps per second.

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1_000, 32_768, 262_144]
    } else {
        sizes
    };
    println!("threads: {}", rayon::current_num_threads());
    println!("elements      steps   wall_s   element-steps/s");
    for n in sizes {
        let (elements, steps, wall, rate) = fem::fem_bench(n);
        println!("{elements:>8} {steps:>10} {wall:>8.3} {rate:>14.3e}");
    }
}
