//! Median solve time of every problem of the benchmark suite (N = 100, default settings), for
//! comparing build profiles: `cargo run --release --example suite_timing` uses the workspace's fat-LTO
//! profile; a user crate with Cargo's default release profile runs this same file (see the README,
//! "Build profile of a user crate").
use ocp::suite::{self, Configuration, Sizes};

pub fn main() {
    let repeats = 7;
    let problems = suite::all(&Sizes {
        n: 100,
        sweep: Vec::new(),
    });
    let config = Configuration::default();
    let mut total = 0.0;
    for p in &problems {
        let mut times: Vec<f64> = (0..repeats)
            .map(|_| suite::solve(p, &config).seconds)
            .collect();
        times.sort_by(f64::total_cmp);
        let median = times[repeats / 2];
        total += median;
        println!("{:<32} median {:>9.3} ms", p.name, median * 1e3);
    }
    println!("sum of medians {:.3} ms", total * 1e3);
}
