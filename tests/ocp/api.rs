//! The modelling helpers: constants on the left of a generic scalar, closure-syntax functions,
//! minimum time, final values and bounds by name, unbounded free durations, guesses checked against
//! bounds, duplicated constraints found at build, terminal terms that read the duration.
use ocp::{
    Cone, Dynamics, Function, Guess, OcpError, Phase, Problem, Scalar, dynamics, function, terminal,
};

use super::models::DoubleIntegrator;

fn eval_dual<F: Fn(num_dual::Dual64) -> num_dual::Dual64>(f: F, x: f64) -> (f64, f64) {
    let d = f(num_dual::Dual64::from_re(x).derivative());
    (d.re, d.eps)
}

#[test]
fn constants_on_the_left_match_f64_and_their_derivatives() {
    fn g<D: Scalar>(x: D) -> D {
        x.rsub(5.0) * x.powi(2).rdiv(3.0) // (5 - x) * 3 / x²
    }
    let x = 1.7;
    let (v, dv) = eval_dual(g, x);
    assert_eq!(v, (5.0 - x) * 3.0 / (x * x));
    // d/dx (5 - x) 3 x^-2 = -3 x^-2 - 6 (5 - x) x^-3, to rounding.
    let exact = -3.0 / (x * x) - 6.0 * (5.0 - x) / (x * x * x);
    assert!((dv - exact).abs() < 1e-13, "{dv} vs {exact}");
}

#[test]
fn closure_syntax_functions_evaluate_their_body() {
    let xf = 2.5;
    let f = function!(2, |x, u, p| [x[0] * u[0] - xf, p[0].exp()], { xf: f64 = xf });
    assert_eq!(f.dim(), 2);
    let mut out = [0.0; 2];
    f.eval(&[2.0], &[3.0], &[0.0], &mut out);
    assert_eq!(out, [3.5, 1.0]);
    let d = dynamics!(2, 1, np = 1, |x, u, p| [x[1] * p[0], u[0]]);
    assert_eq!((d.nx(), d.nu(), d.np()), (2, 1, 1));
    let mut dx = [0.0; 2];
    d.eval(&[1.0, 2.0], &[-1.0], &[3.0], &mut dx);
    assert_eq!(dx, [6.0, -1.0]);
}

fn builder(phase: Phase) -> ocp::Result<Problem> {
    Problem::builder()
        .phase(phase)
        .initial_state(&[0.0, 0.0])
        .build()
}

fn message(e: OcpError) -> String {
    e.to_string()
}

#[test]
fn unknown_names_and_twice_given_final_values_are_errors() {
    let named = || Phase::new("move", DoubleIntegrator, 4).state_names(&["x", "v"]);
    let e = message(builder(named().bound("speed", -1.0, 1.0)).unwrap_err());
    assert!(e.contains("speed") && e.contains("x, v"), "{e}");
    let e = message(builder(named().final_value("v", 0.0).final_value("v", 1.0)).unwrap_err());
    assert!(e.contains("final value of v") && e.contains("twice"), "{e}");
    let e = message(builder(named().state_names(&["x"])).unwrap_err());
    assert!(e.contains("state names"), "{e}");
}

#[test]
fn duplicated_equalities_are_errors_and_inequalities_notes_naming_both() {
    let disk = || function!(1, |x, _u, _p| [-(x[0] * x[0]) - x[1] * x[1] + 4.0]);
    let p = builder(
        Phase::new("move", DoubleIntegrator, 4)
            .path_constraint("disk", disk(), Cone::Nonnegative(1))
            .path_constraint("disk again", disk(), Cone::Nonnegative(1)),
    )
    .unwrap();
    assert_eq!(p.notes().len(), 1, "{:?}", p.notes());
    let n = &p.notes()[0];
    assert!(n.contains("'disk again' row 0 repeats 'disk' row 0"), "{n}");
    let e = message(
        builder(
            Phase::new("move", DoubleIntegrator, 4)
                .path_constraint("disk", disk(), Cone::Zero(1))
                .path_constraint("disk again", disk(), Cone::Zero(1)),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("'disk again' row 0") && e.contains("same as 'disk' row 0"),
        "{e}"
    );
    // A terminal equality given by a function and again by the helper.
    let at = function!(1, |x, _u, _p| [x[0] - 1.0]);
    let e = message(
        builder(
            Phase::new("move", DoubleIntegrator, 4)
                .terminal_constraint("at 1", at, Cone::Zero(1))
                .final_state(&[1.0, 0.0]),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("'final state' row 0") && e.contains("'at 1' row 0"),
        "{e}"
    );
    // Different rows are not flagged.
    let ok = builder(
        Phase::new("move", DoubleIntegrator, 4)
            .path_constraint("disk", disk(), Cone::Nonnegative(1))
            .path_constraint(
                "x <= 1",
                function!(1, |x, _u, _p| [x[0].rsub(1.0)]),
                Cone::Nonnegative(1),
            ),
    );
    assert!(ok.is_ok());
}

#[test]
fn a_bound_pinned_by_a_final_value_is_lifted_at_the_last_node_only() {
    let p = builder(
        Phase::new("move", DoubleIntegrator, 4)
            .state_names(&["x", "v"])
            .bound("x", -1.0, 1.0)
            .final_value("x", 1.0),
    )
    .unwrap();
    assert_eq!(p.notes().len(), 1, "{:?}", p.notes());
    let tr = ocp::Transcription::new(&p);
    // Bounds x in [-1, 1] at nodes 1..=3 (node 0 is pinned by x0, node 4 by the final value): 6
    // rows, plus 2 initial-state rows, 4 x 2 gap rows and the final value.
    assert_eq!(tr.m(), 6 + 2 + 8 + 1);
    // A final value outside the bounds is an error naming the state.
    let e = message(
        builder(
            Phase::new("move", DoubleIntegrator, 4)
                .state_names(&["x", "v"])
                .bound("x", -1.0, 1.0)
                .final_value("x", 2.0),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("x = 2") && e.contains("outside the bounds [-1, 1] of x"),
        "{e}"
    );
}

#[test]
fn guesses_outside_their_bounds_name_the_variable_and_the_node() {
    let p = builder(
        Phase::new("move", DoubleIntegrator, 4)
            .free_duration(0.5, f64::INFINITY, 1.0)
            .state_names(&["x", "v"])
            .control_names(&["a"])
            .bound("v", -1.0, 1.0)
            .bound("a", -2.0, 2.0),
    )
    .unwrap();
    let mut g = Guess::new(&p);
    assert!(g.validate(&p).is_ok());
    g.phases[0].states[3][1] = 1.5;
    let e = message(g.validate(&p).unwrap_err());
    assert!(
        e.contains("v at node 3") && e.contains("1.5") && e.contains("[-1, 1]"),
        "{e}"
    );
    let mut g = Guess::new(&p);
    g.phases[0].controls[2][0] = -3.0;
    let e = message(g.validate(&p).unwrap_err());
    assert!(e.contains("a at node 2"), "{e}");
    let mut g = Guess::new(&p);
    g.phases[0].duration = 0.1;
    let e = message(g.validate(&p).unwrap_err());
    assert!(e.contains("T duration") && e.contains("[0.5, inf]"), "{e}");
}

#[test]
fn minimum_time_with_an_unbounded_duration_is_the_bang_bang_time() {
    // Rest to rest over a distance 1 with |u| <= 1: T = 2. N even puts the switch on a node, so
    // the discrete optimum is exact (to the solver's tolerance).
    let p = builder(
        Phase::new("move", DoubleIntegrator, 10)
            .free_duration(0.1, f64::INFINITY, 3.0)
            .minimize_time()
            .control_bounds(&[-1.0], &[1.0])
            .final_state(&[1.0, 0.0]),
    )
    .unwrap();
    let mut sqp = ocp::Sqp::new(&p, ocp::SqpSettings::default());
    let sol = sqp.solve(&Guess::new(&p)).unwrap();
    assert!(sol.status.is_converged(), "{}", sol.message);
    assert!((sol.objective - 2.0).abs() < 1e-6, "{}", sol.objective);
    assert!((sol.trajectory.phases[0].duration - 2.0).abs() < 1e-6);
}

/// Solves with the default settings, asserting convergence; returns the objective and the duration.
fn solve_ok(p: &Problem) -> (f64, f64, Vec<f64>) {
    let mut sqp = ocp::Sqp::new(p, ocp::SqpSettings::default());
    let sol = sqp.solve(&Guess::new(p)).unwrap();
    assert!(
        sol.status.is_converged(),
        "{:?}: {}",
        sol.status,
        sol.message
    );
    let t = sol.trajectory.phases[0].duration;
    (sol.objective, t, sol.trajectory.parameters.clone())
}

#[test]
fn a_final_cost_of_the_duration_is_minimum_time() {
    // The bang-bang problem above with the Mayer cost T instead of the running cost 1: T = 2.
    let p = builder(
        Phase::new("move", DoubleIntegrator, 10)
            .free_duration(0.1, f64::INFINITY, 3.0)
            .final_cost("time", terminal!(1, |_x, _u, t, _p| [t]))
            .control_bounds(&[-1.0], &[1.0])
            .final_state(&[1.0, 0.0]),
    )
    .unwrap();
    let (j, t, _) = solve_ok(&p);
    assert!(
        (j - 2.0).abs() < 1e-6 && (t - 2.0).abs() < 1e-6,
        "J {j}, T {t}"
    );
}

/// Rest to rest over a distance 1 in a free time `T`, cost `∫u² + c T` (`c = 36/16`): the effort
/// of the continuous problem is `12 / T³`, so `T* = (36 / c)^¼ = 2`. Written with the time cost on
/// a parameter tied to the duration by a final equality `T = 2 p`, both read at the final node.
fn effort_and_time(n: usize, extra: impl FnOnce(Phase) -> Phase) -> Problem {
    let c = 36.0 / 16.0;
    let phase = Phase::new("move", dynamics!(2, 1, np = 1, |x, u, _p| [x[1], u[0]]), n)
        .free_duration(0.1, f64::INFINITY, 1.0)
        .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[1.0])
        .final_cost(
            "c 2p",
            terminal!(1, |_x, _u, _t, p| [p[0] * (2.0 * c)], { c: f64 = c }),
        )
        .final_constraint(
            "T = 2p",
            terminal!(1, |_x, _u, t, p| [t - p[0] * 2.0]),
            Cone::Zero(1),
        )
        .final_state(&[1.0, 0.0]);
    Problem::builder()
        .phase(extra(phase))
        .parameters(&[0.01], &[10.0], &[0.7])
        .initial_state(&[0.0, 0.0])
        .build()
        .unwrap()
}

#[test]
fn final_terms_of_the_duration_and_parameters_reach_the_closed_form_optimum() {
    // The discrete problem has a closed form too: the least effort of a zero-order-hold control
    // over N steps is 12 κ / T³ with κ = N² / (N² - 1) (IPOPT on the README's example, N = 20,
    // T = 2: 1.5037593985 = 1.5 · 400/399), so T* = 2 κ^¼. Tolerances 1e-6 on T and J: the
    // solver's KKT tolerance (1e-8) moves them by less.
    let n = 40;
    let kappa = (n * n) as f64 / (n * n - 1) as f64;
    let c = 36.0 / 16.0;
    let (j, t, p) = solve_ok(&effort_and_time(n, |ph| ph));
    let t_star = 2.0 * kappa.powf(0.25);
    assert!((t - t_star).abs() < 1e-6, "T {t} vs {t_star}");
    assert!(
        (p[0] - t / 2.0).abs() < 1e-8,
        "p {} vs T/2 {}",
        p[0],
        t / 2.0
    );
    let exact = 12.0 * kappa / t_star.powi(3) + c * t_star;
    assert!((j - exact).abs() / exact < 1e-6, "J {j} vs {exact}");
    // An active final inequality on T: T <= 1.5 binds (the unconstrained optimum is 2).
    let (j, t, _) = solve_ok(&effort_and_time(n, |ph| {
        ph.final_constraint(
            "T <= 1.5",
            terminal!(1, |_x, _u, t, _p| [t.rsub(1.5)]),
            Cone::Nonnegative(1),
        )
    }));
    assert!((t - 1.5).abs() < 1e-7, "T {t}");
    let exact = 12.0 * kappa / 1.5f64.powi(3) + c * 1.5;
    assert!((j - exact).abs() / exact < 1e-6, "J {j} vs {exact}");
}

#[test]
fn a_final_cost_of_a_fixed_duration_reads_that_constant() {
    // Adding the Mayer cost 3 T x_N(0) to a fixed 2 s phase ending at x = 1 adds exactly 6.
    let base = |extra: bool| {
        let ph = Phase::new("move", DoubleIntegrator, 8)
            .duration(2.0)
            .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[1.0])
            .final_state(&[1.0, 0.0]);
        let ph = if extra {
            ph.final_cost("3 T x", terminal!(1, |x, _u, t, _p| [t * x[0] * 3.0]))
        } else {
            ph
        };
        builder(ph).unwrap()
    };
    let ((j0, _, _), (j1, _, _)) = (solve_ok(&base(false)), solve_ok(&base(true)));
    assert!((j1 - j0 - 6.0).abs() < 1e-8, "{j1} - {j0} != 6");
}

#[test]
fn a_final_constraint_of_the_wrong_dimension_names_itself() {
    let e = builder(
        Phase::new("move", DoubleIntegrator, 4)
            .free_duration(0.1, 5.0, 1.0)
            .final_constraint(
                "late",
                terminal!(2, |_x, _u, t, _p| [t, t]),
                Cone::Nonnegative(1),
            ),
    )
    .unwrap_err();
    let e = message(e);
    assert!(e.contains("'late'") && e.contains("phase 0"), "{e}");
}
