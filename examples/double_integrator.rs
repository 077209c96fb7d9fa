//! The smallest complete OCP: move a unit mass by 1 m in 2 s, from rest to rest, with least effort.
//!
//! Run with `cargo run --release --example double_integrator`.
use ocp::{Guess, Phase, Problem, Sqp, SqpSettings, dynamics, function};

/// The problem: position and velocity driven by an acceleration `u`, 20 intervals over 2 s,
/// least `∫ u² dt`, at rest at position 1 in the end, `|u| <= 2`.
pub fn problem() -> Problem {
    Problem::builder()
        .phase(
            Phase::new("move", dynamics!(2, 1, |x, u, _p| [x[1], u[0]]), 20)
                .duration(2.0)
                .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[1.0])
                .final_state(&[1.0, 0.0])
                .control_bounds(&[-2.0], &[2.0]),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .expect("a valid problem")
}

#[allow(dead_code)]
fn main() {
    let problem = problem();
    let mut solver = Sqp::new(&problem, SqpSettings::default());
    solver.set_log(Some(Box::new(std::io::stdout())));
    let solution = solver
        .solve(&Guess::new(&problem))
        .expect("guess matches the problem");
    // The continuous optimum is u(t) = 1.5 (1 - t): cost ∫ u² = 1.5.
    println!(
        "status {:?}, cost {:.9} (continuous optimum 1.5)",
        solution.status, solution.objective
    );
    let u = &solution.trajectory.phases[0].controls;
    println!("u(0) = {:.4}, u(T) = {:.4}", u[0][0], u[u.len() - 1][0]);
}
