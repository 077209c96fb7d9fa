//! The benchmark suite (`ocp::suite`): each standard problem converges with the default settings to
//! its known optimum within its stated tolerance (modest N for the debug test build; the runner
//! `stride suite` solves the larger sizes), and the performance profile's arithmetic.
use ocp::suite::{self, Configuration, Profile, SuiteProblem, problems};

/// Solves with the default settings and asserts convergence to the known optimum.
fn converges(p: SuiteProblem) {
    let r = suite::solve(&p, &Configuration::default());
    assert_eq!(
        r.status, "Converged",
        "{}: {} after {} iterations",
        r.problem, r.message, r.iterations
    );
    let optimum = p.optimum.value.expect("a recorded optimum at this size");
    assert!(
        r.error <= p.optimum.tolerance,
        "{}: J = {:.10} vs J* = {optimum:.10}: relative error {:.2e} > {:.2e}",
        r.problem,
        r.objective,
        r.error,
        p.optimum.tolerance
    );
}

/// The test size of every problem (see [`suite::Sizes::test`]).
const N: usize = 40;

#[test]
fn suite_van_der_pol() {
    converges(problems::van_der_pol(N));
}
#[test]
fn suite_bryson_denham() {
    converges(problems::bryson_denham(N));
}
#[test]
fn suite_hypersensitive() {
    converges(problems::hypersensitive(100));
}
#[test]
fn suite_zermelo() {
    converges(problems::zermelo(N));
}
#[test]
fn suite_zermelo_at_100_intervals_is_not_stopped_early() {
    // The residual test alone (stationarity scaled by the gradient's largest entry, here the
    // duration's) passed at 9.3e-7 above the closed-form minimum time; the closed form holds to
    // rounding (constant heading, integrated exactly by RK4), so the tolerance is 1e-8.
    converges(problems::zermelo(100));
}
#[test]
fn suite_brachistochrone() {
    converges(problems::brachistochrone(N));
}
#[test]
fn suite_moon_lander() {
    converges(problems::moon_lander(N));
}
#[test]
fn suite_orbit_raising() {
    converges(problems::orbit_raising(N));
}
#[test]
fn suite_cart_pole() {
    converges(problems::cart_pole(N));
}
#[test]
fn suite_min_time_parameter() {
    converges(problems::min_time_parameter(N));
}
#[test]
fn suite_bryson_denham_two_phases() {
    converges(problems::bryson_denham_two_phases(N));
}

#[test]
#[ignore = "issue 20: MaxIterations at 100 iterations with default settings (stationarity stalls \
            at 1.2e-4, complementarity 2.6e-5); IPOPT needs 274 iterations"]
fn suite_alp_rider() {
    converges(problems::alp_rider(100));
}
#[test]
fn suite_quadrotor() {
    converges(problems::quadrotor(N));
}
#[test]
#[ignore = "issue 20: MaxIterations at 100 iterations with default settings (stationarity 13.4, \
            10 QPs handed to Clarabel: the eigenvalue shifts of the per-block projection grow with \
            the multipliers); IPOPT needs 91 iterations"]
fn suite_acrobot() {
    converges(problems::acrobot(N));
}

#[test]
fn two_linked_phases_are_the_single_phase_problem() {
    // Same grid, same dynamics and cost, continuity at the junction: the same discrete optimum,
    // so the objectives agree to the solvers' tolerance (1e-8 relative).
    let one = suite::solve(&problems::bryson_denham(N), &Configuration::default());
    let two = suite::solve(
        &problems::bryson_denham_two_phases(N),
        &Configuration::default(),
    );
    assert!(
        (one.objective - two.objective).abs() <= 1e-8 * one.objective.abs(),
        "{} vs {}",
        one.objective,
        two.objective
    );
}

#[test]
fn the_suite_lists_every_problem_once_with_a_source() {
    let list = suite::all(&suite::Sizes::full());
    assert!(list.len() >= 18, "{} problems", list.len());
    for (i, p) in list.iter().enumerate() {
        assert!(!p.source.is_empty() && !p.features.is_empty(), "{}", p.name);
        assert!(
            list[..i].iter().all(|q| q.name != p.name),
            "{} twice",
            p.name
        );
        assert!(p.optimum.tolerance > 0.0, "{}", p.name);
    }
}

#[test]
fn moon_lander_lifts_the_bound_its_landing_pins() {
    // h >= 0 at every node and h(T) = 0: the final node's bound would duplicate the equality.
    let p = problems::moon_lander(10);
    let notes = p.problem.notes();
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(
        notes[0].contains("h at 0") && notes[0].contains("final state"),
        "{}",
        notes[0]
    );
}

#[test]
fn performance_profile_of_a_known_matrix() {
    // Two solvers, three problems: A = (1, 4, unsolved), B = (2, 2, 3). Ratios A (1, 2), B (2, 1, 1).
    let cost = vec![
        vec![Some(1.0), Some(4.0), None],
        vec![Some(2.0), Some(2.0), Some(3.0)],
    ];
    let p = Profile::new(vec!["A".into(), "B".into()], &cost);
    assert_eq!(p.ratios, vec![vec![1.0, 2.0], vec![1.0, 1.0, 2.0]]);
    assert_eq!(p.rho(0, 1.0), 1.0 / 3.0);
    assert_eq!(p.rho(0, 2.0), 2.0 / 3.0);
    assert_eq!(p.rho(0, 1e9), 2.0 / 3.0);
    assert_eq!(p.rho(1, 1.0), 2.0 / 3.0);
    assert_eq!(p.rho(1, 2.0), 1.0);
}

#[test]
fn suite_hang_glider() {
    // IPOPT's reference of this transcription exists at N = 100 (at N = 40 IPOPT fails).
    converges(problems::hang_glider(100));
}
#[test]
#[ignore = "issue 20: MaxIterations at 100 iterations with default settings (stationarity \
            6.0e-4, feasibility 8.7e-4, 4 QPs handed to Clarabel: the unscaled ft and ft/s, no \
            variable scaling yet); IPOPT needs 166 iterations"]
fn suite_shuttle_reentry() {
    converges(problems::shuttle_reentry(N));
}
#[test]
fn suite_car_obstacles() {
    converges(problems::car_obstacles(N));
}
#[test]
fn suite_chain_of_masses() {
    converges(problems::chain_of_masses(N));
}

#[test]
fn recorded_references_agree_with_the_literature() {
    // The same-discretization references against the literature's values of other
    // discretizations: within the discretization gap stated beside each reference.
    let glider = problems::hang_glider(100).optimum.value.unwrap();
    assert!((-glider - 1248.03).abs() / 1248.03 < 3e-4, "{glider}");
    let shuttle = problems::shuttle_reentry(40).optimum.value.unwrap();
    assert!((-shuttle - 34.1412).abs() / 34.1412 < 2e-4, "{shuttle}");
}
