//! Closed-loop NMPC with real-time iterations on a nonlinear system: the chain of masses.
//!
//! The plant is the same nonlinear chain, integrated finely with RK4; it starts perturbed and is
//! pushed sideways for 1 s. Each control step does one SQP iteration (linearize, one QP,
//! full step) from the shifted previous solution, applies the first control, and measures the time.
//!
//! Run with `cargo run --release --example chain_mpc`.
use std::time::Instant;

use ocp::benchmarks::{Chain, chain_line, chain_problem};
use ocp::integrators::simulate;
use ocp::{Guess, HessianMode, Sqp, SqpSettings};

fn main() {
    let chain = Chain::benchmark();
    let reference = chain_line(&chain, [1.0, 0.0, 0.0]);
    let mut x = chain_line(&chain, [0.8, 0.4, -0.3]);
    let problem = chain_problem(&x);
    let settings = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    let mut sqp = Sqp::new(&problem, settings);
    // Converge once from the initial state, then run real-time iterations.
    let first = sqp.solve(&Guess::new(&problem)).expect("guess");
    println!(
        "initial solve: {:?} in {} iterations",
        first.status, first.iterations
    );
    let ts = 0.2;
    let mut times = Vec::new();
    println!(
        "{:>5} {:>10} {:>10} {:>10}",
        "t[s]", "dist[m]", "min y[m]", "step[ms]"
    );
    for k in 0..60 {
        sqp.set_initial_state(&x).expect("state size");
        let t0 = Instant::now();
        let (status, _info) = sqp.rti_step();
        times.push(t0.elapsed().as_secs_f64());
        assert!(
            matches!(status, ocp::SqpStatus::Converged),
            "RTI step failed: {status:?}"
        );
        let u = sqp.current().phases[0].controls[0].clone();
        // Plant: the nonlinear chain plus a sideways push on the end (an extra velocity) for t in [2, 3).
        let t = k as f64 * ts;
        let mut u_plant = u.clone();
        if (2.0..3.0).contains(&t) {
            u_plant[1] += 0.3;
        }
        x = simulate(&chain, &x, &u_plant, &[], ts, 20);
        sqp.shift();
        let dist = x
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let ymin = (0..chain.masses - 1)
            .map(|j| {
                if j < chain.masses - 2 {
                    x[3 * j + 1]
                } else {
                    x[6 * (chain.masses - 2) + 1]
                }
            })
            .fold(f64::INFINITY, f64::min);
        if k % 5 == 0 {
            println!(
                "{t:>5.1} {dist:>10.4} {ymin:>10.4} {:>10.3}",
                times[k] * 1e3
            );
        }
    }
    times.sort_by(|a, b| a.total_cmp(b));
    println!(
        "real-time iteration: median {:.3} ms, worst {:.3} ms over {} steps",
        times[times.len() / 2] * 1e3,
        times[times.len() - 1] * 1e3,
        times.len()
    );
}
