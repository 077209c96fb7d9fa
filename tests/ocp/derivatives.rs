//! The derivative test factory (Crocoddyl's idea): every model of `models::factory()` and of the
//! examples, evaluated by dual numbers, against central finite differences of plain evaluations.
use ocp::{EvalRequest, HessianMode, Transcription, Workspace};

use super::models::factory;

/// Deterministic pseudo-random numbers in [-1, 1) (a tiny LCG keeps the test free of RNG crates).
pub fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn random_point(tr: &Transcription, seed: &mut u64) -> Vec<f64> {
    let mut z: Vec<f64> = (0..tr.n()).map(|_| 0.5 * lcg(seed)).collect();
    // Durations must stay positive and inside their bounds.
    for (k, lay) in tr.layout().phases.iter().enumerate() {
        if let Some(v) = lay.duration {
            z[v] = 0.8 + 0.1 * k as f64 + 0.1 * lcg(seed);
        }
    }
    let p0 = tr.layout().parameters;
    for j in 0..tr.layout().np {
        z[p0 + j] = 1.0 + 0.3 * lcg(seed);
    }
    z
}

fn dense_sym(tr: &Transcription, ws: &Workspace) -> Vec<Vec<f64>> {
    let mut h = tr.hessian_pattern().to_dense(&ws.hessian);
    let n = tr.n();
    for i in 0..n {
        for j in 0..i {
            h[i][j] = h[j][i];
        }
    }
    h
}

/// `|a - b| <= tol * max(1, |a|, |b|)`: relative for large entries, absolute near zero.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * 1f64.max(a.abs()).max(b.abs())
}

fn sweep(name: &str, tr: &Transcription, seed: &mut u64) {
    let n = tr.n();
    let m = tr.m();
    let z = random_point(tr, seed);
    let lam: Vec<f64> = (0..m).map(|_| lcg(seed)).collect();
    let mut ws = Workspace::new(tr);
    let mut wp = Workspace::new(tr);
    let mut wm = Workspace::new(tr);
    tr.evaluate(
        &z,
        &mut ws,
        EvalRequest::Derivatives {
            hessian: HessianMode::Exact,
            multipliers: Some(&lam),
        },
    )
    .unwrap();
    let jac = tr.jacobian_pattern().to_dense(&ws.jacobian);
    let hess = dense_sym(tr, &ws);
    // The first-order request gives the same gradient and Jacobian (bit for bit: same code path).
    let mut w1 = Workspace::new(tr);
    tr.evaluate(&z, &mut w1, EvalRequest::FirstOrder).unwrap();
    assert_eq!(
        (&w1.gradient, &w1.jacobian, w1.objective),
        (&ws.gradient, &ws.jacobian, ws.objective),
        "{name}: FirstOrder differs"
    );
    // Central differences: truncation O(h^2) ~ 1e-12 and round-off ~ eps/h ~ 1e-10 at h = 1e-6, far
    // below the 1e-6 tolerance on first derivatives.
    let h1 = 1e-6;
    // Second derivatives by differences of dual gradients: h = 1e-5 keeps both errors near 1e-10,
    // below the 1e-4 tolerance.
    let h2 = 1e-5;
    let lag_grad = |w: &Workspace| -> Vec<f64> {
        let jd = tr.jacobian_pattern().to_dense(&w.jacobian);
        (0..n)
            .map(|c| w.gradient[c] - (0..m).map(|r| jd[r][c] * lam[r]).sum::<f64>())
            .collect()
    };
    for j in 0..n {
        let mut zp = z.clone();
        let mut zm = z.clone();
        zp[j] += h1;
        zm[j] -= h1;
        tr.evaluate(&zp, &mut wp, EvalRequest::Values).unwrap();
        tr.evaluate(&zm, &mut wm, EvalRequest::Values).unwrap();
        let fd = (wp.objective - wm.objective) / (2.0 * h1);
        assert!(
            close(ws.gradient[j], fd, 1e-6),
            "{name}: gradient[{j}] dual {} vs fd {fd}",
            ws.gradient[j]
        );
        for r in 0..m {
            let fd = (wp.constraints[r] - wm.constraints[r]) / (2.0 * h1);
            assert!(
                close(jac[r][j], fd, 1e-6),
                "{name}: jacobian[{r}][{j}] dual {} vs fd {fd}",
                jac[r][j]
            );
        }
        let mut zp = z.clone();
        let mut zm = z.clone();
        zp[j] += h2;
        zm[j] -= h2;
        let req = EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        };
        tr.evaluate(&zp, &mut wp, req).unwrap();
        tr.evaluate(&zm, &mut wm, req).unwrap();
        let (gp, gm) = (lag_grad(&wp), lag_grad(&wm));
        for i in 0..n {
            let fd = (gp[i] - gm[i]) / (2.0 * h2);
            assert!(
                close(hess[i][j], fd, 1e-4),
                "{name}: hessian[{i}][{j}] exact {} vs fd {fd}",
                hess[i][j]
            );
        }
    }
}

#[test]
fn every_model_matches_central_differences() {
    let mut seed = 7;
    for (name, problem) in factory().into_iter().chain(super::examples::problems()) {
        let tr = Transcription::new(&problem);
        sweep(name, &tr, &mut seed);
    }
}

#[test]
fn gauss_newton_equals_exact_hessian_on_linear_least_squares() {
    // Linear dynamics, fixed duration and least-squares costs of affine residuals: the Gauss-Newton
    // Hessian is the exact one, so the two modes must agree to round-off.
    let (_, problem) = factory().remove(0);
    let tr = Transcription::new(&problem);
    let mut seed = 3;
    let z = random_point(&tr, &mut seed);
    let mut a = Workspace::new(&tr);
    let mut b = Workspace::new(&tr);
    tr.evaluate(
        &z,
        &mut a,
        EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        },
    )
    .unwrap();
    tr.evaluate(
        &z,
        &mut b,
        EvalRequest::Derivatives {
            hessian: HessianMode::Exact,
            multipliers: None,
        },
    )
    .unwrap();
    for (x, y) in a.hessian.iter().zip(&b.hessian) {
        assert!(close(*x, *y, 1e-12), "GN {x} vs exact {y}");
    }
}

#[test]
fn analytic_cost_derivatives_match_the_dual_numbers() {
    // The same problem with the cost's hand-written derivatives and with dual numbers: objective,
    // gradient, Jacobian and Gauss-Newton Hessian agree to round-off (1e-10 relative: both are exact,
    // they differ only in the order of floating-point operations).
    use super::models::{AnalyticNegLog, DeclaredNegLog, analytic_cost_problem};
    let (pa, pd) = (
        analytic_cost_problem(AnalyticNegLog),
        analytic_cost_problem(DeclaredNegLog),
    );
    let (ta, td) = (Transcription::new(&pa), Transcription::new(&pd));
    let (mut wa, mut wd) = (Workspace::new(&ta), Workspace::new(&td));
    let mut seed = 7u64;
    for _ in 0..3 {
        let z = random_point(&ta, &mut seed);
        let req = EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        };
        ta.evaluate(&z, &mut wa, req).unwrap();
        td.evaluate(&z, &mut wd, req).unwrap();
        let close = |a: &[f64], b: &[f64], what: &str| {
            let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert!((x - y).abs() <= 1e-10 * scale, "{what}[{i}]: {x} vs {y}");
            }
        };
        close(&[wa.objective], &[wd.objective], "objective");
        close(&wa.gradient, &wd.gradient, "gradient");
        close(&wa.jacobian, &wd.jacobian, "jacobian");
        close(&wa.hessian, &wd.hessian, "hessian");
    }
}

/// A curved general running cost `x0⁴ + x0 x1 u0²` (not least squares).
struct Quartic;
impl ocp::Function for Quartic {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: ocp::Scalar>(&self, x: &[D], u: &[D], _p: &[D], out: &mut [D]) {
        out[0] = x[0] * x[0] * x[0] * x[0] + x[0] * x[1] * u[0] * u[0];
    }
}

#[test]
fn generalized_gauss_newton_is_exact_for_a_general_cost_on_linear_dynamics() {
    // Linear dynamics and a fixed duration make every RK4 stage point affine in the node variables,
    // so the projected block w Sᵀ ∇²l S of the Gauss-Newton mode is the exact Hessian of the running
    // cost: the two modes agree to round-off (1e-10 relative) at a random point.
    use ocp::{Phase, Problem};
    let problem = Problem::builder()
        .phase(
            Phase::new("a", super::models::DoubleIntegrator, 5)
                .substeps(3)
                .duration(1.2)
                .running_cost("quartic", Quartic),
        )
        .initial_state(&[0.3, -0.2])
        .build()
        .unwrap();
    let tr = Transcription::new(&problem);
    let mut seed = 5;
    let z = random_point(&tr, &mut seed);
    let (mut a, mut b) = (Workspace::new(&tr), Workspace::new(&tr));
    for (ws, hessian) in [
        (&mut a, HessianMode::GaussNewton),
        (&mut b, HessianMode::Exact),
    ] {
        let req = EvalRequest::Derivatives {
            hessian,
            multipliers: None,
        };
        tr.evaluate(&z, ws, req).unwrap();
    }
    assert!(
        a.hessian.iter().any(|v| v.abs() > 1e-3),
        "the cost is curved"
    );
    for (x, y) in a.hessian.iter().zip(&b.hessian) {
        assert!(close(*x, *y, 1e-10), "GGN {x} vs exact {y}");
    }
}

/// The damped pendulum of `models::Pendulum` with its analytic Jacobian, so that an interval can take
/// the plain-`f64` sensitivity pass.
struct JacobianPendulum;
impl ocp::Dynamics for JacobianPendulum {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn np(&self) -> usize {
        1
    }
    fn eval<D: ocp::Scalar>(&self, x: &[D], u: &[D], p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = -p[0] * x[0].sin() - x[1] * 0.1 + u[0];
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], xdot: &mut [f64], jac: &mut [f64]) -> bool {
        xdot[0] = x[1];
        xdot[1] = -p[0] * x[0].sin() - 0.1 * x[1] + u[0];
        // Rows [∂/∂x0, ∂/∂x1, ∂/∂u0, ∂/∂p0].
        jac.copy_from_slice(&[
            0.0,
            1.0,
            0.0,
            0.0,
            -p[0] * x[0].cos(),
            -0.1,
            1.0,
            -x[0].sin(),
        ]);
        true
    }
}

#[test]
fn an_analytic_pass_given_up_part_way_counts_no_gradient_twice() {
    // Analytic dynamics and a general cost with analytic derivatives, then a least-squares residual
    // without a Jacobian: the plain-f64 pass adds the general cost's gradient before it meets the
    // residual and hands the interval to the dual numbers. The gradient must equal the dual-number
    // path's (1e-10 relative: the same derivatives, other rounding).
    use super::models::{AnalyticNegLog, analytic_cost_problem_on};
    let problem = analytic_cost_problem_on(JacobianPendulum, 4, AnalyticNegLog);
    let tr = Transcription::new(&problem);
    let (mut on, mut off) = (Workspace::new(&tr), Workspace::new(&tr));
    off.set_analytic_sensitivities(false);
    let mut seed = 11;
    let z = random_point(&tr, &mut seed);
    let req = EvalRequest::Derivatives {
        hessian: HessianMode::GaussNewton,
        multipliers: None,
    };
    tr.evaluate(&z, &mut on, req).unwrap();
    tr.evaluate(&z, &mut off, req).unwrap();
    assert_eq!(on.analytic_intervals(), 0, "the residual has no Jacobian");
    let scale = off.gradient.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in on.gradient.iter().zip(&off.gradient).enumerate() {
        assert!((a - b).abs() <= 1e-10 * scale, "gradient[{i}]: {a} vs {b}");
    }
    assert!((on.objective - off.objective).abs() <= 1e-12 * (1.0 + off.objective.abs()));
}
