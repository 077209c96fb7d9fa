//! The SQP on problems with known answers, failure statuses and warm starts.
use nalgebra::{DMatrix, DVector};
use ocp::{
    Cone, Dynamics, Function, Guess, HessianMode, Phase, Problem, Scalar, Sqp, SqpSettings,
    SqpStatus,
};

use super::models::{DoubleIntegrator, One};

/// A solver with default settings; environment switches help diagnose a failing run by hand
/// (`SQP_LOG`, `SQP_MIRROR`, `SQP_PROJECT`, `SQP_NOSOC`, `SQP_NOADAPT`) without changing what the
/// tests assert.
fn diagnostic_solver(problem: &Problem) -> Sqp {
    diagnostic_solver_with(problem, SqpSettings::default())
}

fn diagnostic_solver_with(problem: &Problem, mut settings: SqpSettings) -> Sqp {
    if std::env::var("SQP_MIRROR").is_ok() {
        settings.regularization = ocp::Regularization::Mirror {
            min_eigenvalue: 1e-8,
        };
    }
    if std::env::var("SQP_PROJECT").is_ok() {
        settings.regularization = ocp::Regularization::EigenProjection {
            min_eigenvalue: 1e-8,
        };
    }
    if std::env::var("SQP_NOSOC").is_ok() {
        settings.second_order_correction = false;
    }
    if std::env::var("SQP_NOADAPT").is_ok() {
        settings.qp.adaptive_tolerance = false;
    }
    let mut sqp = Sqp::new(problem, settings);
    if std::env::var("SQP_LOG").is_ok() {
        sqp.set_log(Some(Box::new(std::io::stderr())));
    }
    sqp
}

/// x' = A x + B u with a lightly damped oscillator plus an integrator (3 states, 2 controls).
struct Linear;
const A: [[f64; 3]; 3] = [[0.0, 1.0, 0.0], [-2.0, -0.3, 0.5], [0.0, 0.0, -0.1]];
const B: [[f64; 2]; 3] = [[0.0, 0.0], [1.0, 0.0], [0.2, 1.0]];
impl Dynamics for Linear {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        for i in 0..3 {
            let mut s = D::from(0.0);
            for j in 0..3 {
                s += x[j] * A[i][j];
            }
            for j in 0..2 {
                s += u[j] * B[i][j];
            }
            dx[i] = s;
        }
    }
}
/// Residual (x, u): the running cost is ∫ x'Qx + u'Ru with Q, R the LS weights.
struct StateControl;
impl Function for StateControl {
    fn dim(&self) -> usize {
        5
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        r[..3].copy_from_slice(&x[..3]);
        r[3..].copy_from_slice(&u[..2]);
    }
}
struct StateOnly;
impl Function for StateOnly {
    fn dim(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], r: &mut [D]) {
        r.copy_from_slice(&x[..3]);
    }
}

#[test]
fn lqr_converges_in_one_iteration_and_matches_riccati() {
    let (n, m, steps, t_total) = (10usize, 2usize, 3usize, 2.0);
    let q = [1.0, 0.5, 2.0];
    let r = [0.3, 0.7];
    let qf = [5.0, 1.0, 3.0];
    let x0 = [1.0, -0.5, 0.8];
    let mut w = q.to_vec();
    w.extend_from_slice(&r);
    let problem = Problem::builder()
        .phase(
            Phase::new("lq", Linear, n)
                .substeps(steps)
                .duration(t_total)
                .running_least_squares("xu", StateControl, &w)
                .terminal_least_squares("xf", StateOnly, &qf),
        )
        .initial_state(&x0)
        .build()
        .unwrap();
    // The QP is asked for full accuracy (no tolerance adaptation): the one step must be exact.
    let mut settings = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    settings.qp.adaptive_tolerance = false;
    let mut sqp = Sqp::new(&problem, settings);
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    assert_eq!(sol.iterations, 1);

    // Independent truth: the RK4 step as a linear map of (x, u) written out by hand, with the stage
    // points' quadrature giving the stage cost as a quadratic form, then a discrete Riccati recursion.
    let a = DMatrix::from_fn(3, 3, |i, j| A[i][j]);
    let b = DMatrix::from_fn(3, 2, |i, j| B[i][j]);
    let h = t_total / (n * steps) as f64;
    // Each stage point X_s = Mx x + Mu u (affine in (x, u)); k_s = A X_s + B u.
    let id = DMatrix::<f64>::identity(3, 3);
    let zero_u = DMatrix::<f64>::zeros(3, 2);
    let (x1, u1) = (id.clone(), zero_u.clone());
    let k = |mx: &DMatrix<f64>, mu: &DMatrix<f64>| (&a * mx, &a * mu + &b);
    let (k1x, k1u) = k(&x1, &u1);
    let (x2, u2) = (&id + &k1x * (h / 2.0), &zero_u + &k1u * (h / 2.0));
    let (k2x, k2u) = k(&x2, &u2);
    let (x3, u3) = (&id + &k2x * (h / 2.0), &zero_u + &k2u * (h / 2.0));
    let (k3x, k3u) = k(&x3, &u3);
    let (x4, u4) = (&id + &k3x * h, &zero_u + &k3u * h);
    let (k4x, k4u) = k(&x4, &u4);
    let ad = &id + (&k1x + &k2x * 2.0 + &k3x * 2.0 + &k4x) * (h / 6.0);
    let bd = (&k1u + &k2u * 2.0 + &k3u * 2.0 + &k4u) * (h / 6.0);
    // Stage cost over one RK4 step: sum_s w_s (X_s'QX_s + u'Ru), as [x;u]' C [x;u].
    let qm = DMatrix::from_diagonal(&DVector::from_row_slice(&q));
    let rm = DMatrix::from_diagonal(&DVector::from_row_slice(&r));
    let mut c = DMatrix::<f64>::zeros(5, 5);
    for (wgt, mx, mu) in [
        (h / 6.0, &x1, &u1),
        (h / 3.0, &x2, &u2),
        (h / 3.0, &x3, &u3),
        (h / 6.0, &x4, &u4),
    ] {
        let mut s = DMatrix::<f64>::zeros(3, 5);
        s.view_mut((0, 0), (3, 3)).copy_from(mx);
        s.view_mut((0, 3), (3, 2)).copy_from(mu);
        c += (s.transpose() * &qm * &s) * wgt;
        let mut e = DMatrix::<f64>::zeros(5, 5);
        e.view_mut((3, 3), (2, 2)).copy_from(&rm);
        c += e * wgt;
    }
    // Compose `steps` RK4 steps under a constant control into one interval map and cost.
    let (mut fa, mut fb) = (id.clone(), DMatrix::<f64>::zeros(3, 2));
    let mut cint = DMatrix::<f64>::zeros(5, 5);
    for _ in 0..steps {
        // current state as affine map of (x, u): [fa fb]
        let mut s = DMatrix::<f64>::zeros(5, 5);
        s.view_mut((0, 0), (3, 3)).copy_from(&fa);
        s.view_mut((0, 3), (3, 2)).copy_from(&fb);
        s.view_mut((3, 3), (2, 2))
            .copy_from(&DMatrix::<f64>::identity(2, 2));
        cint += s.transpose() * &c * &s;
        let nfa = &ad * &fa;
        let nfb = &ad * &fb + &bd;
        fa = nfa;
        fb = nfb;
    }
    let (qq, ss, rr) = (
        cint.view((0, 0), (3, 3)).into_owned(),
        cint.view((0, 3), (3, 2)).into_owned(),
        cint.view((3, 3), (2, 2)).into_owned(),
    );
    let mut p = DMatrix::from_diagonal(&DVector::from_row_slice(&qf));
    for _ in 0..n {
        let g = &rr + fb.transpose() * &p * &fb;
        let hcross = ss.transpose() + fb.transpose() * &p * &fa;
        let kgain = g.clone().cholesky().unwrap().solve(&hcross);
        p = &qq + fa.transpose() * &p * &fa - hcross.transpose() * kgain;
        p = (&p + p.transpose()) * 0.5;
    }
    let xv = DVector::from_row_slice(&x0);
    let riccati = (xv.transpose() * &p * &xv)[(0, 0)];
    let _ = m;
    // 1e-9 relative: both sides are exact up to round-off; the QP is solved to 1e-10.
    assert!(
        ((sol.objective - riccati) / riccati).abs() < 1e-9,
        "SQP {} vs Riccati {riccati}",
        sol.objective
    );
}

struct Rest1D;
impl Function for Rest1D {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0] - 1.0;
        g[1] = x[1];
    }
}

#[test]
fn minimum_time_double_integrator() {
    let problem = Problem::builder()
        .phase(
            Phase::new("go", DoubleIntegrator, 20)
                .free_duration(0.5, 10.0, 3.0)
                .running_cost("time", One)
                .terminal_constraint("rest at 1", Rest1D, Cone::Zero(2))
                .control_bounds(&[-1.0], &[1.0]),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .unwrap();
    let mut sqp = Sqp::new(&problem, SqpSettings::default());
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let t = sol.trajectory.phases[0].duration;
    // Bang-bang with the switch on a node: RK4 is exact for this quadratic motion, so T = 2 exactly.
    assert!((t - 2.0).abs() < 1e-6, "T = {t}");
}

/// 3-D double integrator: x = (p, v), u = a.
struct Point3;
impl Dynamics for Point3 {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[..3].copy_from_slice(&x[3..6]);
        dx[3..6].copy_from_slice(&u[..3]);
    }
}
struct UnitBall;
impl Function for UnitBall {
    fn dim(&self) -> usize {
        4
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = D::from(1.0);
        g[1..4].copy_from_slice(&u[..3]);
    }
}
struct Rest3D([f64; 3]);
impl Function for Rest3D {
    fn dim(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        for i in 0..3 {
            g[i] = x[i] - self.0[i];
            g[3 + i] = x[3 + i];
        }
    }
}

/// Rest to rest in minimum time to the unit-distance point `d` (a skew direction), `||u|| <= 1`.
fn minimum_time_soc_problem() -> ([f64; 3], Problem) {
    let d = [1.0 / 3.0, 2.0 / 3.0, -2.0 / 3.0];
    let problem = Problem::builder()
        .phase(
            Phase::new("go", Point3, 20)
                .free_duration(0.5, 10.0, 3.0)
                .running_cost("time", One)
                .path_constraint("|u| <= 1", UnitBall, Cone::SecondOrder(4))
                .terminal_constraint("rest at target", Rest3D(d), Cone::Zero(6)),
        )
        .initial_state(&[0.0; 6])
        .build()
        .unwrap();
    (d, problem)
}

#[test]
fn minimum_time_in_a_second_order_cone() {
    let (d, problem) = minimum_time_soc_problem();
    let mut sqp = Sqp::new(&problem, SqpSettings::default());
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let t = sol.trajectory.phases[0].duration;
    assert!((t - 2.0).abs() < 1e-6, "T = {t}");
    for u in &sol.trajectory.phases[0].controls {
        let norm = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        assert!(norm <= 1.0 + 1e-8, "|u| = {norm}");
        // Direction constant: parallel to ±d.
        let dot = (u[0] * d[0] + u[1] * d[1] + u[2] * d[2]) / norm;
        assert!((dot.abs() - 1.0).abs() < 1e-6, "direction {u:?}");
    }
}

/// Brachistochrone: state (x, y, v), control θ; x' = v sin θ, y' = -v cos θ, v' = g cos θ.
struct Brachistochrone;
const G: f64 = 9.81;
impl Dynamics for Brachistochrone {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (s, c) = (u[0].sin(), u[0].cos());
        dx[0] = x[2] * s;
        dx[1] = -x[2] * c;
        dx[2] = c * G;
    }
}
struct Reach(f64, f64);
impl Function for Reach {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0] - self.0;
        g[1] = x[1] - self.1;
    }
}

#[test]
fn brachistochrone_matches_the_cycloid() {
    let (xf, yf) = (1.0, -0.6);
    // Analytic truth: the cycloid x = R(φ - sin φ), y = -R(1 - cos φ) through (xf, yf); solve
    // (φ - sin φ) / (1 - cos φ) = xf / -yf for φ by bisection, then T = φ sqrt(R / g).
    let ratio = xf / -yf;
    let (mut lo, mut hi) = (1e-6, 2.0 * std::f64::consts::PI - 1e-6);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (mid - mid.sin()) / (1.0 - mid.cos()) < ratio {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let phi = 0.5 * (lo + hi);
    let radius = -yf / (1.0 - phi.cos());
    let t_exact = phi * (radius / G).sqrt();
    let problem = Problem::builder()
        .phase(
            Phase::new("slide", Brachistochrone, 40)
                .substeps(2)
                .piecewise_linear_controls()
                .free_duration(0.1, 5.0, 1.0)
                .running_cost("time", One)
                .terminal_constraint("reach", Reach(xf, yf), Cone::Zero(2))
                .control_bounds(&[0.0], &[std::f64::consts::PI]),
        )
        .initial_state(&[0.0, 0.0, 0.0])
        .build()
        .unwrap();
    let mut guess = Guess::new(&problem);
    for u in &mut guess.phases[0].controls {
        u[0] = 1.0;
    }
    let mut sqp = diagnostic_solver(&problem);
    let sol = sqp.solve(&guess).unwrap();
    assert_eq!(sol.status, SqpStatus::Converged, "{}", sol.message);
    let t = sol.trajectory.phases[0].duration;
    // 1e-4 relative: the discretization error of 40 piecewise-linear intervals is far smaller.
    assert!(
        ((t - t_exact) / t_exact).abs() < 1e-4,
        "T = {t}, cycloid {t_exact}"
    );
}

#[test]
fn cart_pole_swings_up_from_a_trivial_guess() {
    // Least effort from hanging at rest to upright at rest, |F| <= 15 N, |x| <= 1 m, everything
    // starting at zero (the controls too, so the first linearization sees no swing at all).
    let problem = super::examples::cartpole_problem(40);
    let settings = SqpSettings {
        max_iter: 150,
        ..SqpSettings::default()
    };
    let mut sqp = diagnostic_solver_with(&problem, settings);
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    assert_eq!(
        sol.status,
        SqpStatus::Converged,
        "{} after {} iterations",
        sol.message,
        sol.iterations
    );
    // The terminal constraint is an equality of the transcription: met to the feasibility tolerance.
    let xf = sol.trajectory.phases[0].states.last().unwrap();
    assert!((xf[1] - std::f64::consts::PI).abs() < 1e-8, "{xf:?}");
    assert!(xf[0].abs() < 1e-8 && xf[2].abs() < 1e-8 && xf[3].abs() < 1e-8);
    // The force bound holds (linear bounds are met by every QP step, up to Clarabel's tolerance).
    for u in &sol.trajectory.phases[0].controls {
        assert!(u[0].abs() <= 15.0 + 1e-7, "force {}", u[0]);
    }
    // Newton's local rate is back (per-block projection converged only linearly here): the last two
    // iterations cut the stationarity residual by at least three orders of magnitude.
    let info = &sol.info;
    let k = info.len() - 1;
    assert!(
        info[k].residuals.stationarity <= 1e-3 * info[k - 2].residuals.stationarity.max(1e-300),
        "stationarity {:.2e} -> {:.2e}",
        info[k - 2].residuals.stationarity,
        info[k].residuals.stationarity
    );
}

#[test]
fn convexification_keeps_the_qp_solution_and_its_multipliers() {
    // An LQ problem whose QP is convex as it stands: the convexified QP (curvature moved between
    // stages by the Riccati recursion) must give the same step and, once converted back, the same
    // multipliers as the per-block projection (which changes nothing on PSD blocks). Started away
    // from the dynamics (nonzero gaps) so that the gradient correction is exercised too.
    let mut w = vec![1.0, 0.5, 2.0];
    w.extend_from_slice(&[0.3, 0.7]);
    let problem = Problem::builder()
        .phase(
            Phase::new("lq", Linear, 8)
                .substeps(2)
                .duration(1.6)
                .running_least_squares("xu", StateControl, &w)
                .terminal_least_squares("xf", StateOnly, &[5.0, 1.0, 3.0])
                .control_bounds(&[-0.4, -0.4], &[0.4, 0.4]),
        )
        .initial_state(&[1.0, -0.5, 0.8])
        .build()
        .unwrap();
    let mut guess = Guess::new(&problem);
    for (i, x) in guess.phases[0].states.iter_mut().enumerate() {
        *x = vec![0.3 * i as f64, -0.1, 0.05 * i as f64];
    }
    let run = |regularization| {
        let mut settings = SqpSettings {
            hessian: HessianMode::GaussNewton,
            regularization,
            max_iter: 1,
            ..SqpSettings::default()
        };
        settings.qp.adaptive_tolerance = false;
        let mut sqp = Sqp::new(&problem, settings);
        sqp.solve(&guess).unwrap()
    };
    let plain = run(ocp::Regularization::EigenProjection {
        min_eigenvalue: 1e-8,
    });
    let convex = run(ocp::Regularization::Convexify {
        min_eigenvalue: 1e-8,
    });
    // Both are one exact Newton step on an LQ problem: converged after it, with the bound active.
    for (name, s) in [("projection", &plain), ("convexification", &convex)] {
        assert_eq!(s.status, SqpStatus::Converged, "{name}: {}", s.message);
        assert_eq!(s.iterations, 1);
    }
    // Clarabel solves each QP to ~1e-10 (no refinement): agreement to 1e-7 absolute on O(1) values.
    let zdiff = plain
        .z
        .iter()
        .zip(&convex.z)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let ldiff = plain
        .multipliers
        .iter()
        .zip(&convex.multipliers)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let lmax = plain.multipliers.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    assert!(zdiff < 1e-7, "steps differ by {zdiff:.2e}");
    assert!(
        ldiff < 1e-7 * (1.0 + lmax),
        "multipliers differ by {ldiff:.2e} (max {lmax:.2e})"
    );
    assert!(lmax > 1e-3, "the dynamics multipliers are not trivial");
}

struct Below(f64);
impl Function for Below {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = -x[0] + self.0;
    }
}

#[test]
fn contradicting_constraints_are_locally_infeasible() {
    // Terminal position must be 1 (equality) and below 0.5 (inequality): no point satisfies both.
    let problem = Problem::builder()
        .phase(
            Phase::new("go", DoubleIntegrator, 10)
                .duration(2.0)
                .running_least_squares("u", super::models::ControlResidual(1, 1), &[1.0])
                .terminal_constraint("rest at 1", Rest1D, Cone::Zero(2))
                .terminal_constraint("stay below 0.5", Below(0.5), Cone::Nonnegative(1)),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .unwrap();
    let mut sqp = Sqp::new(&problem, SqpSettings::default());
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    assert_eq!(sol.status, SqpStatus::LocallyInfeasible, "{}", sol.message);
    assert!(
        sol.message.contains("rest at 1") || sol.message.contains("stay below 0.5"),
        "{}",
        sol.message
    );
}

struct SqrtDynamics;
impl Dynamics for SqrtDynamics {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = x[0].sqrt() + u[0];
    }
}

#[test]
fn nan_in_user_dynamics_is_a_numerical_error_naming_phase_and_interval() {
    let problem = Problem::builder()
        .phase(Phase::new("root", SqrtDynamics, 5).running_least_squares(
            "u",
            super::models::ControlResidual(1, 1),
            &[1.0],
        ))
        .build()
        .unwrap();
    let mut guess = Guess::new(&problem);
    for x in &mut guess.phases[0].states {
        x[0] = 1.0;
    }
    guess.phases[0].states[3][0] = -1.0;
    let mut sqp = diagnostic_solver(&problem);
    let sol = sqp.solve(&guess).unwrap();
    assert_eq!(sol.status, SqpStatus::NumericalError);
    assert!(
        sol.message.contains("phase 0")
            && sol.message.contains("interval 3")
            && sol.message.contains("dynamics"),
        "{}",
        sol.message
    );
}

#[test]
fn controls_are_read_in_place_after_a_solve() {
    // `Sqp::control` (the allocation-free read of MPC loops) returns exactly the solution's controls.
    let (_, problem) = minimum_time_soc_problem();
    let mut sqp = Sqp::new(&problem, SqpSettings::default());
    let sol = sqp.solve(&Guess::new(&problem)).unwrap();
    for (i, u) in sol.trajectory.phases[0].controls.iter().enumerate() {
        assert_eq!(sqp.control(0, i), Some(&u[..]));
    }
    assert_eq!(
        sqp.control(0, sol.trajectory.phases[0].controls.len()),
        None
    );
    assert_eq!(sqp.control(1, 0), None);
}

#[test]
fn warm_start_from_a_converged_solution_takes_at_most_one_iteration() {
    let d = [1.0 / 3.0, 2.0 / 3.0, -2.0 / 3.0];
    let problem = Problem::builder()
        .phase(
            Phase::new("go", Point3, 10)
                .free_duration(0.5, 10.0, 3.0)
                .running_cost("time", One)
                .path_constraint("|u| <= 1", UnitBall, Cone::SecondOrder(4))
                .terminal_constraint("rest", Rest3D(d), Cone::Zero(6)),
        )
        .initial_state(&[0.0; 6])
        .build()
        .unwrap();
    let mut sqp = Sqp::new(&problem, SqpSettings::default());
    let first = sqp.solve(&Guess::new(&problem)).unwrap();
    assert!(first.status.is_converged());
    let again = sqp.solve_warm(&first).unwrap();
    assert!(again.status.is_converged());
    assert!(again.iterations <= 1, "{} iterations", again.iterations);
}

#[test]
fn qp_fallback_solves_the_same_qp_and_restores_the_settings() {
    // `ConicQp::retry_safe` (the fallback after a Clarabel breakdown) must solve the *same* QP: on the
    // first QP of the second-order-cone minimum-time problem its step agrees with the plain solve to
    // 1e-5 relative (the only changes are iterative refinement and a 1e-7 static regularization of the
    // KKT diagonal, which perturb the step by that order at most; QP tolerance 1e-8). The next plain
    // solve runs with the configured settings again: same data, same settings, so Clarabel repeats
    // the first solve bit for bit.
    let (_, problem) = minimum_time_soc_problem();
    // Cold starts throughout: a warm start from the first solve would not repeat it bit for bit.
    let mut settings = SqpSettings::default();
    settings.qp.warm_start = false;
    let tr = ocp::Transcription::new(&problem);
    let mut ws = ocp::Workspace::new(&tr);
    let z = tr.pack(&Guess::new(&problem)).unwrap();
    tr.evaluate(
        &z,
        &mut ws,
        ocp::EvalRequest::Derivatives {
            hessian: HessianMode::Exact,
            multipliers: None,
        },
    )
    .unwrap();
    let mut scratch = ocp::RegularizationScratch::default();
    let reg = settings.regularization;
    tr.assemble_hessian(&mut ws, |b, n| reg.apply(b, n, &mut scratch));
    let mut qp = ocp::qp::ConicQp::new(&tr, &settings.qp);
    qp.set_tolerance(1e-8, settings.qp.refine_below);
    // A unit Levenberg shift makes the QP strongly convex, so its step is unique and comparable.
    qp.load(&ws, 1.0, 0.0);
    let first = qp.solve();
    // Clarabel is not a dependency of the test crate: its status compared by name.
    assert_eq!(format!("{:?}", first.status), "Solved");
    let x0 = qp.primal().to_vec();
    let safe = qp.retry_safe(settings.qp.retry_static_regularization);
    assert_eq!(format!("{:?}", safe.status), "Solved");
    let scale = x0.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let diff = x0
        .iter()
        .zip(qp.primal())
        .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
    eprintln!("fallback vs plain step: max difference {diff:.3e} (scale {scale:.3e})");
    assert!(diff <= 1e-5 * scale, "fallback step differs by {diff:.3e}");
    let again = qp.solve();
    assert_eq!(again.status, first.status);
    assert_eq!(again.iterations, first.iterations);
    assert_eq!(qp.primal(), &x0[..]);
}

/// The structured interior point (default backend) and Clarabel reach the same optimum on a
/// free-duration problem with a second-order cone and on the cart-pole swing-up, and the structured
/// one solves every QP itself (no hand-off to Clarabel). The SQP stops at 1e-6 stationarity and both
/// backends solve each QP to 1e-10, so duration and objective agree to 1e-6.
#[test]
fn qp_backends_reach_the_same_optimum() {
    let problems = [
        ("minimum-time SOC", minimum_time_soc_problem().1),
        ("cart-pole", super::examples::cartpole_problem(40)),
    ];
    for (name, problem) in &problems {
        let run = |backend: ocp::QpBackend| {
            let mut settings = SqpSettings {
                max_iter: 150,
                ..SqpSettings::default()
            };
            settings.qp.backend = backend;
            let mut sqp = diagnostic_solver_with(problem, settings);
            let sol = sqp.solve(&Guess::new(problem)).unwrap();
            assert_eq!(
                sol.status,
                SqpStatus::Converged,
                "{name} {backend:?}: {}",
                sol.message
            );
            sol
        };
        let a = run(ocp::QpBackend::Structured);
        let b = run(ocp::QpBackend::Clarabel);
        assert_eq!(a.qp_handoffs, 0, "{name}: {}", a.message);
        assert!(
            (a.objective - b.objective).abs() < 1e-6 * (1.0 + b.objective.abs()),
            "{name}: objective {} vs {}",
            a.objective,
            b.objective
        );
        let (ta, tb) = (&a.trajectory.phases[0], &b.trajectory.phases[0]);
        assert!((ta.duration - tb.duration).abs() < 1e-6, "{name}: duration");
    }
}

/// The cart-pole swing-up (nonlinear, many iterations from the trivial guess) with `settings`.
fn cart_pole_with(settings: SqpSettings) -> ocp::SqpSolution {
    let problem = super::examples::cartpole_problem(40);
    let mut sqp = diagnostic_solver_with(&problem, settings);
    sqp.solve(&Guess::new(&problem)).unwrap()
}

#[test]
fn the_iteration_limit_is_a_status_with_the_residuals() {
    // The swing-up needs tens of iterations from the trivial guess: three are not enough.
    let sol = cart_pole_with(SqpSettings {
        max_iter: 3,
        ..SqpSettings::default()
    });
    assert_eq!(sol.status, SqpStatus::MaxIterations, "{}", sol.message);
    assert_eq!(sol.iterations, 3);
    assert!(
        sol.message.starts_with("3 iterations without convergence"),
        "{}",
        sol.message
    );
    assert_eq!(sol.info.len(), 4, "iterations 0..=3 in the table");
}

#[test]
fn a_zero_time_limit_stops_before_the_first_step() {
    // `time_limit: 0.0` is reached at the first check, after the first linearization: no timing needed.
    let sol = cart_pole_with(SqpSettings {
        time_limit: 0.0,
        ..SqpSettings::default()
    });
    assert_eq!(sol.status, SqpStatus::TimeLimit, "{}", sol.message);
    assert_eq!(sol.iterations, 0);
    assert!(sol.message.contains("time limit of 0 s"), "{}", sol.message);
}

#[test]
fn a_qp_clarabel_cannot_solve_is_a_qp_failure_with_its_status() {
    // Clarabel alone, one interior-point iteration per QP: the first QP ends in Clarabel's
    // `MaxIterations`, which the SQP reports as it is (no retry: that is for breakdowns).
    let mut settings = SqpSettings::default();
    settings.qp.backend = ocp::QpBackend::Clarabel;
    settings.qp.max_iter = 1;
    let sol = cart_pole_with(settings);
    assert_eq!(
        sol.status,
        SqpStatus::QpFailure {
            qp_status: "MaxIterations".into()
        },
        "{}",
        sol.message
    );
    assert!(
        sol.message
            .contains("Clarabel could not solve the QP: MaxIterations"),
        "{}",
        sol.message
    );
    assert_eq!(sol.qp_retries, 0);
}

#[test]
fn a_line_search_without_an_acceptable_step_is_a_numerical_error() {
    // Only full steps allowed (`min_step` 0.9, no second-order correction): on the swing-up, far from
    // the solution, some full step does not decrease the merit function enough, and the line search
    // gives up rather than take a step it cannot justify.
    let sol = cart_pole_with(SqpSettings {
        min_step: 0.9,
        second_order_correction: false,
        max_iter: 150,
        ..SqpSettings::default()
    });
    assert_eq!(sol.status, SqpStatus::NumericalError, "{}", sol.message);
    assert!(
        sol.message.starts_with("line search failed"),
        "{}",
        sol.message
    );
    // Every step taken before was a full one.
    assert!(
        sol.info.iter().all(|r| r.step == 0.0 || r.step == 1.0),
        "{:?}",
        sol.info.iter().map(|r| r.step).collect::<Vec<_>>()
    );
}

#[test]
fn the_watchdog_reaches_the_swing_ups_optimum_of_the_monotone_search() {
    // The swing-up from the trivial guess takes runs of short steps, which arm the watchdog: its
    // relaxed full steps and returns must end at the same local optimum as the monotone line search,
    // to the solver's tolerance (1e-8 relative on the objective, as `tol_objective_change`).
    let monotone = cart_pole_with(SqpSettings::default());
    let watched = cart_pole_with(SqpSettings {
        watchdog: true,
        ..SqpSettings::default()
    });
    assert_eq!(
        monotone.status,
        SqpStatus::Converged,
        "{}",
        monotone.message
    );
    assert_eq!(watched.status, SqpStatus::Converged, "{}", watched.message);
    assert!(
        (watched.objective - monotone.objective).abs() <= 1e-8 * monotone.objective.abs(),
        "{} vs {}",
        watched.objective,
        monotone.objective
    );
    // It was exercised: a relaxed step (a full step after three short ones) was taken.
    let steps: Vec<f64> = watched.info.iter().map(|r| r.step).collect();
    let relaxed = steps
        .windows(4)
        .any(|w| w[..3].iter().all(|&a| a > 0.0 && a < 0.1) && w[3] == 1.0);
    assert!(relaxed, "{steps:?}");
}
