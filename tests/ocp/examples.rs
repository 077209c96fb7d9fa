//! The examples' models, compiled into the test binary so the derivative sweep covers them too.
#[path = "../../examples/cartpole.rs"]
mod cartpole;
#[path = "../../examples/double_integrator.rs"]
mod double_integrator;

/// The examples' problems, small.
pub fn problems() -> Vec<(&'static str, ocp::Problem)> {
    vec![
        ("example: double integrator", double_integrator::problem()),
        ("example: cart-pole", cartpole::problem(3)),
    ]
}

/// The cart-pole swing-up of the example.
pub fn cartpole_problem(intervals: usize) -> ocp::Problem {
    cartpole::problem(intervals)
}
