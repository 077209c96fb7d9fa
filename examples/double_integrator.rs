//! The smallest complete OCP: move a unit mass by 1 m in 2 s, from rest to rest, with least effort.
//!
//! Run with `cargo run --release --example double_integrator`.
use ocp::{Cone, Dynamics, Function, Guess, Phase, Problem, Scalar, Sqp, SqpSettings};

/// Position and velocity, driven by an acceleration.
pub struct DoubleIntegrator;
impl Dynamics for DoubleIntegrator {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = u[0];
    }
}

/// The effort residual `u`: the running cost is ∫ u² dt.
pub struct Effort;
impl Function for Effort {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        r[0] = u[0];
    }
}

/// At rest at position 1.
pub struct AtTarget;
impl Function for AtTarget {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0] - 1.0;
        g[1] = x[1];
    }
}

/// The problem: 20 intervals over 2 s, |u| <= 2.
pub fn problem() -> Problem {
    Problem::builder()
        .phase(
            Phase::new("move", DoubleIntegrator, 20)
                .duration(2.0)
                .running_least_squares("effort", Effort, &[1.0])
                .terminal_constraint("at target", AtTarget, Cone::Zero(2))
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
