//! Degenerate and free-time problems with the default settings (issue 20): a terminal equality that
//! coincides with an active bound, two identical active path constraints, and a free-time problem
//! whose iteration count is bounded by IPOPT's on the same transcription.
use nalgebra::{DMatrix, DVector};
use ocp::suite::{self, Configuration, problems};
use ocp::{Cone, Guess, Phase, Problem, QpBackend, Sqp, SqpSettings, SqpStatus, function};

use super::models::DoubleIntegrator;

const N: usize = 20;

/// The rest-to-rest double integrator over 1 s, `min ½∫u²`, piecewise-constant controls: RK4 is
/// exact on its quadratic arcs, so the discrete optimum is a least-norm problem,
/// `min ½ h |u|²  s.t.  M u = (1, 0)`, whose value is `½ h bᵀ (M Mᵀ)⁻¹ b`.
fn rest_to_rest_optimum(n: usize) -> f64 {
    let h = 1.0 / n as f64;
    let mut m = DMatrix::<f64>::zeros(2, n);
    for k in 0..n {
        // u_k acts for h and then the velocity it gave coasts for the remaining (n - 1 - k) h.
        m[(0, k)] = h * h / 2.0 + h * h * (n - 1 - k) as f64;
        m[(1, k)] = h;
    }
    let b = DVector::from_vec(vec![1.0, 0.0]);
    let mmt = &m * m.transpose();
    let y = mmt.lu().solve(&b).expect("M has full row rank");
    0.5 * h * b.dot(&y)
}

fn effort_phase(n: usize) -> Phase {
    Phase::new("move", DoubleIntegrator, n)
        .state_names(&["x", "v"])
        .duration(1.0)
        .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[0.5])
}

fn solve_default(problem: &Problem) -> ocp::SqpSolution {
    let mut sqp = Sqp::new(problem, SqpSettings::default());
    sqp.solve(&Guess::new(problem)).expect("a matching guess")
}

#[test]
fn terminal_equality_that_duplicates_an_active_bound_converges_in_the_structured_ipm() {
    // x(1) = 1 written as x - 1 + (x - 1)³ = 0 (not a selection of x, so the build keeps it), with
    // x <= 1 at every node: at the optimum the final node's bound is active and its gradient is the
    // equality's (LICQ fails; the multipliers are not unique).
    let at_one = function!(1, |x, _u, _p| {
        let e = x[0] - 1.0;
        [e + e * e * e]
    });
    let p = Problem::builder()
        .phase(
            effort_phase(N)
                .bound("x", -f64::INFINITY, 1.0)
                .terminal_constraint("at 1", at_one, Cone::Zero(1))
                .final_value("v", 0.0),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .expect("a valid problem");
    let sol = solve_default(&p);
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let exact = rest_to_rest_optimum(N);
    // The least-norm value is exact to rounding; the SQP stops at a KKT tolerance of 1e-6.
    assert!(
        (sol.objective - exact).abs() <= 1e-7 * exact,
        "J = {} vs {exact}",
        sol.objective
    );
    assert_eq!(sol.qp_handoffs, 0, "{}", sol.message);
    let lmax = sol.multipliers.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    // The optimal costates are O(10) (u = 6 - 12 t); unbounded multipliers would show as 1e6+.
    assert!(lmax < 1e3, "largest multiplier {lmax:.3e}");
}

#[test]
fn two_identical_path_constraints_give_the_single_constraints_optimum() {
    // v <= 1.2 twice (a note, not an error): the unconstrained peak speed is 1.5, so an arc is active
    // and both rows are active along it with parallel gradients.
    let speed = || function!(1, |x, _u, _p| [x[1].rsub(1.2)]);
    let build = |twice: bool| {
        let mut ph = effort_phase(N).final_state(&[1.0, 0.0]).path_constraint(
            "speed",
            speed(),
            Cone::Nonnegative(1),
        );
        if twice {
            ph = ph.path_constraint("speed again", speed(), Cone::Nonnegative(1));
        }
        Problem::builder()
            .phase(ph)
            .initial_state(&[0.0, 0.0])
            .build()
            .expect("a valid problem")
    };
    let (once, twice) = (build(false), build(true));
    assert_eq!(twice.notes().len(), 1, "{:?}", twice.notes());
    let sol = solve_default(&twice);
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    assert_eq!(sol.qp_handoffs, 0, "{}", sol.message);
    // Reference: the single constraint, solved by Clarabel alone (an independent QP solver).
    let mut s = SqpSettings::default();
    s.qp.backend = QpBackend::Clarabel;
    let reference = Sqp::new(&once, s)
        .solve(&Guess::new(&once))
        .expect("a matching guess");
    assert_eq!(
        reference.status,
        SqpStatus::Converged,
        "{}",
        reference.message
    );
    assert!(
        reference.objective > rest_to_rest_optimum(N) + 1e-3,
        "the speed limit must be active"
    );
    assert!(
        (sol.objective - reference.objective).abs() <= 1e-7 * reference.objective,
        "{} vs {}",
        sol.objective,
        reference.objective
    );
    let lmax = sol.multipliers.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(lmax < 1e3, "largest multiplier {lmax:.3e}");
}

/// IPOPT's iterations on the suite's free-time problems at N = 40, same transcription and starting
/// point (`scripts/suite_casadi.py --n 40 --no-sweep`, IPOPT through CasADi 3.8.2, tol 1e-10).
const IPOPT_ITERATIONS_N40: &[(&str, usize)] = &[
    ("zermelo/N=40", 7),
    ("brachistochrone/N=40", 19),
    ("moon-lander/N=40", 15),
];

#[test]
fn free_time_problems_converge_within_ipopts_iterations() {
    for p in [
        problems::zermelo(40),
        problems::brachistochrone(40),
        problems::moon_lander(40),
    ] {
        let r = suite::solve(&p, &Configuration::default());
        let ipopt = IPOPT_ITERATIONS_N40
            .iter()
            .find(|(name, _)| *name == r.problem)
            .expect("a recorded IPOPT count")
            .1;
        assert!(r.solved, "{}: {} ({})", r.problem, r.status, r.message);
        // The bound: within 1.5x of IPOPT's iterations.
        assert!(
            2 * r.iterations <= 3 * ipopt,
            "{}: {} iterations vs IPOPT's {ipopt}",
            r.problem,
            r.iterations
        );
    }
}

#[test]
fn bryson_denham_at_500_intervals_is_solved_by_the_structured_ipm_alone() {
    // The state bound x <= 1/9 is active along an arc: at N = 500 its rows and the dynamics are
    // nearly dependent there, and with the interior point's regularization fixed at 1e-6 its
    // refinement stalled (primal residual 1e-7) and Clarabel failed after it (QpFailure).
    let p = problems::bryson_denham(500);
    let mut sqp = Sqp::new(&p.problem, SqpSettings::default());
    let sol = sqp.solve(&p.guess).expect("a matching guess");
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let error = p.optimum.error(sol.objective);
    assert!(
        error <= p.optimum.tolerance,
        "J = {} vs 4: error {error:.2e}",
        sol.objective
    );
    assert_eq!(sol.qp_handoffs, 0, "{}", sol.message);
}

#[test]
fn the_inertia_correction_converges_superlinearly_on_a_free_time_problem() {
    // The hang glider (free final time, so `Convexify` does not apply): with the per-block
    // projection the default converges linearly in 43 iterations (stationarity ratio ~0.73 per
    // iteration at the end); IPOPT needs 12 on the same transcription. The exact Hessian, kept
    // where the inertia is right, must stay within 1.5x of IPOPT and end quadratically: each of the
    // last two steps at least squares the stationarity's relative size (ratio <= 0.01, measured
    // 3.1e-3 and 7.7e-6).
    let p = problems::hang_glider(100);
    let settings = SqpSettings {
        regularization: ocp::Regularization::InertiaCorrection {
            min_eigenvalue: 1e-8,
        },
        ..SqpSettings::default()
    };
    let sol = Sqp::new(&p.problem, settings)
        .solve(&p.guess)
        .expect("a matching guess");
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let error = p.optimum.error(sol.objective);
    assert!(error <= p.optimum.tolerance, "error {error:.2e}");
    assert!(
        2 * sol.iterations <= 3 * 12,
        "{} iterations",
        sol.iterations
    );
    let r: Vec<f64> = sol.info.iter().map(|i| i.residuals.stationarity).collect();
    let k = r.len();
    assert!(k >= 3, "{k} rows");
    for j in [k - 2, k - 1] {
        assert!(
            r[j] <= 0.01 * r[j - 1],
            "stationarity {:.2e} -> {:.2e}: not superlinear ({r:?})",
            r[j - 1],
            r[j]
        );
    }
}

#[test]
fn the_inertia_correction_converges_on_the_brachistochrone() {
    // With a merit penalty that only grew, the penalty kept its value from the first iterations
    // (243) while the multipliers fell to 0.31: near the feasible set every step's second-order
    // violation outweighed the objective's decrease, steps of 1e-3 and MaxIterations (J 0.5844).
    // The penalty now comes down once the iterate is nearly feasible; the default regularization
    // needs 14 iterations here, IPOPT 20 (suite table at N = 100).
    let p = problems::brachistochrone(100);
    let r = suite::solve(
        &p,
        &Configuration::named("inertia").expect("a configuration"),
    );
    assert!(r.solved, "{}: {} ({})", r.problem, r.status, r.message);
    let error = p.optimum.error(r.objective);
    assert!(
        error <= p.optimum.tolerance,
        "J = {} error {error:.2e}",
        r.objective
    );
    assert!(2 * r.iterations <= 3 * 14, "{} iterations", r.iterations);
}
