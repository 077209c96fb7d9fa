//! Cart-pole swing-up: from hanging down to upright in 2.5 s with a bounded force, least effort.
//!
//! Run with `cargo run --release --example cartpole`.
use ocp::{Cone, Dynamics, Function, Guess, HessianMode, Phase, Problem, Scalar, Sqp, SqpSettings};

/// State (cart position, pole angle from the downward vertical, their rates); control: the force.
pub struct CartPole {
    /// Cart mass (kg).
    pub cart: f64,
    /// Pole mass (kg).
    pub pole: f64,
    /// Pole length to its centre of mass (m).
    pub length: f64,
}

impl Dynamics for CartPole {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (mc, mp, l, g) = (self.cart, self.pole, self.length, 9.81);
        let (s, c) = (x[1].sin(), x[1].cos());
        let w2 = x[3] * x[3];
        let den = s * s * mp + mc;
        dx[0] = x[2];
        dx[1] = x[3];
        dx[2] = (u[0] + s * mp * (w2 * l + c * g)) / den;
        dx[3] = -(u[0] * c + w2 * c * s * (mp * l) + s * ((mc + mp) * g)) / (den * l);
    }
}

/// Effort residual.
pub struct Force;
impl Function for Force {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        r[0] = u[0];
    }
}

/// Upright and at rest, cart back at the origin.
pub struct Upright;
impl Function for Upright {
    fn dim(&self) -> usize {
        4
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0];
        g[1] = x[1] - std::f64::consts::PI;
        g[2] = x[2];
        g[3] = x[3];
    }
}

/// The swing-up problem with `intervals` shooting intervals.
pub fn problem(intervals: usize) -> Problem {
    Problem::builder()
        .phase(
            Phase::new(
                "swing-up",
                CartPole {
                    cart: 1.0,
                    pole: 0.3,
                    length: 0.5,
                },
                intervals,
            )
            .substeps(2)
            .duration(2.5)
            .running_least_squares("effort", Force, &[1.0])
            .terminal_constraint("upright", Upright, Cone::Zero(4))
            .control_bounds(&[-15.0], &[15.0])
            .state_bounds(
                &[
                    -1.0,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
                &[1.0, f64::INFINITY, f64::INFINITY, f64::INFINITY],
            ),
        )
        .initial_state(&[0.0; 4])
        .build()
        .expect("a valid problem")
}

#[allow(dead_code)]
fn main() {
    let problem = problem(50);
    let settings = SqpSettings {
        hessian: HessianMode::Exact,
        ..SqpSettings::default()
    };
    let mut solver = Sqp::new(&problem, settings);
    solver.set_log(Some(Box::new(std::io::stdout())));
    // A trivial guess: everything at rest, hanging down.
    let solution = solver
        .solve(&Guess::new(&problem))
        .expect("guess matches the problem");
    let t = &solution.timing;
    println!(
        "status {:?} in {} iterations, cost {:.6}; {:.1} ms total ({:.1} ms QP, {:.1} ms derivatives)",
        solution.status,
        solution.iterations,
        solution.objective,
        t.total * 1e3,
        t.qp * 1e3,
        t.derivatives * 1e3
    );
    let x = solution.trajectory.phases[0].states.last().expect("nodes");
    println!("final state {x:.4?}");
}
