use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use stride::robotics::cwc::*;
fn main() {
    for (d, n, seed) in [(5, 32, 1), (5, 48, 2), (3, 20, 3), (2, 12, 4)] {
        let mut rng = StdRng::seed_from_u64(seed);
        let z = nalgebra::DMatrix::from_fn(d, n, |i, _| {
            (1.0 + i as f64) * rng.random_range(-1.0..1.0) + 0.3 * i as f64
        });
        let mut s = MveeSolver::default();
        println!(
            "{d} {n} general {:?}",
            s.general(&z).map(|e| e.log_volume_ratio())
        );
        println!(
            "{d} {n} centered {:?}",
            s.centered(&z).map(|e| e.log_volume_ratio())
        );
    }
}
