//! Prints the contact search/assembly throughput: `cargo run -p contact --release --example contact_bench`.

fn main() {
    for (particles, faces) in [(10_000, 2_000), (100_000, 20_000), (1_000_000, 200_000)] {
        let (pairs, search, total) = contact::contact_bench(particles, faces);
        println!(
            "{particles:>8} particles, {faces:>7} faces: {pairs:>7} pairs, search {:.3} ms, total {:.3} ms, {:.1} M particles/s",
            search * 1e3,
            total * 1e3,
            particles as f64 / total / 1e6
        );
    }
}
