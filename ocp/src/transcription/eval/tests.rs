//! The evaluation's own tests: the analytic sensitivity pass against the dual numbers.
use super::*;
use crate::{Dynamics, Function, Phase, Problem, Scalar};

/// Nonlinear dynamics with a parameter: `x0' = x1`, `x1' = -p0 sin x0 + u0 x2`,
/// `x2' = u1 - x1 x2`, with its hand-written Jacobian when `analytic`.
struct Nl {
    analytic: bool,
    np: usize,
}
impl Dynamics for Nl {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn np(&self) -> usize {
        self.np
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = -(p[0] * x[0].sin()) + u[0] * x[2];
        dx[2] = u[1] - x[1] * x[2];
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], dx: &mut [f64], j: &mut [f64]) -> bool {
        if !self.analytic {
            return false;
        }
        self.eval(x, u, p, dx);
        let nn = x.len() + u.len() + p.len();
        j[..3 * nn].fill(0.0);
        j[1] = 1.0;
        j[nn] = -p[0] * x[0].cos();
        j[nn + 2] = u[0];
        j[nn + 3] = x[2];
        j[nn + 5] = -x[0].sin();
        j[2 * nn + 1] = -x[2];
        j[2 * nn + 2] = -x[1];
        j[2 * nn + 4] = 1.0;
        true
    }
}

/// Residual `(x0 x1, u0 + sin x2, u1 p0)`, with its Jacobian when `analytic`.
struct Res {
    analytic: bool,
}
impl Function for Res {
    fn dim(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], r: &mut [D]) {
        r[0] = x[0] * x[1];
        r[1] = u[0] + x[2].sin();
        r[2] = u[1] * p[0];
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], r: &mut [f64], j: &mut [f64]) -> bool {
        if !self.analytic {
            return false;
        }
        self.eval(x, u, p, r);
        let nn = x.len() + u.len() + p.len();
        j[..3 * nn].fill(0.0);
        j[0] = x[1];
        j[1] = x[0];
        j[nn + 2] = x[2].cos();
        j[nn + 3] = 1.0;
        j[2 * nn + 4] = p[0];
        j[2 * nn + 5] = u[1];
        true
    }
}

/// General cost `exp(0.3 x1) + 0.5 x2² u0` over the declared inputs `[x1, x2, u0]`, analytic.
struct Gen;
impl Function for Gen {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], o: &mut [D]) {
        o[0] = (x[1] * 0.3).exp() + x[2] * x[2] * u[0] * 0.5;
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![1, 2, 3])
    }
    fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        _p: &[f64],
        g: &mut [f64],
        h: &mut [f64],
    ) -> Option<f64> {
        let e = (0.3 * x[1]).exp();
        g[..3].copy_from_slice(&[0.3 * e, x[2] * u[0], 0.5 * x[2] * x[2]]);
        h[..9].copy_from_slice(&[0.09 * e, 0.0, 0.0, 0.0, u[0], x[2], 0.0, x[2], 0.0]);
        Some(e + 0.5 * x[2] * x[2] * u[0])
    }
}

/// One phase of `Nl` with both running terms; `extra` unused parameters widen the interval past one
/// dual chunk (16 directions).
fn problem(analytic: (bool, bool), free: bool, pwl: bool, extra: usize) -> Problem {
    let mut ph = Phase::new(
        "p",
        Nl {
            analytic: analytic.0,
            np: 1 + extra,
        },
        4,
    )
    .substeps(2)
    .running_least_squares(
        "res",
        Res {
            analytic: analytic.1,
        },
        &[1.0, 0.0, 2.5],
    )
    .running_cost("gen", Gen);
    ph = if free {
        ph.free_duration(0.5, 2.0, 1.0)
    } else {
        ph.duration(0.9)
    };
    if pwl {
        ph = ph.piecewise_linear_controls();
    }
    let np = 1 + extra;
    Problem::builder()
        .phase(ph)
        .parameters(&vec![-10.0; np], &vec![10.0; np], &vec![1.0; np])
        .build()
        .expect("valid test problem")
}

fn point(tr: &Transcription) -> Vec<f64> {
    let mut seed = 11u64;
    let mut z: Vec<f64> = (0..tr.n())
        .map(|_| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect();
    if let Some(v) = tr.layout.phases[0].duration {
        z[v] = 1.1;
    }
    z[tr.layout.parameters] = 1.3;
    z
}

/// `max |a - b| <= tol * max(1, max |b|)`.
fn agree(a: &[f64], b: &[f64], tol: f64, what: &str) {
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{i}]: {x} vs {y}");
    }
}

#[test]
fn analytic_sensitivities_match_the_dual_path() {
    // Both paths compute the same exact derivatives (RK4 and its variational equations); they
    // differ only in the order of floating-point operations, so 1e-12 relative to the largest
    // entry is round-off with margin. Every combination of free duration (T column), piecewise
    // linear controls (u1 columns) and one or two dual chunks, in every Hessian mode.
    for free in [false, true] {
        for pwl in [false, true] {
            for extra in [0, 12] {
                let tr = Transcription::new(&problem((true, true), free, pwl, extra));
                let z = point(&tr);
                let lam: Vec<f64> = (0..tr.m()).map(|r| 0.1 * r as f64 - 0.3).collect();
                for hessian in [
                    HessianMode::GaussNewton,
                    HessianMode::Mixed,
                    HessianMode::Exact,
                ] {
                    let req = EvalRequest::Derivatives {
                        hessian,
                        multipliers: Some(&lam),
                    };
                    let (mut wa, mut wd) = (Workspace::new(&tr), Workspace::new(&tr));
                    wd.set_analytic_sensitivities(false);
                    tr.evaluate(&z, &mut wa, req).unwrap();
                    tr.evaluate(&z, &mut wd, req).unwrap();
                    assert_eq!(wa.analytic_intervals(), 4, "analytic path taken");
                    assert_eq!(wd.analytic_intervals(), 0, "dual path forced");
                    let what = format!("free {free} pwl {pwl} extra {extra} {hessian:?}");
                    agree(&[wa.objective], &[wd.objective], 1e-12, &what);
                    agree(&wa.gradient, &wd.gradient, 1e-12, &what);
                    agree(&wa.constraints, &wd.constraints, 1e-12, &what);
                    agree(&wa.jacobian, &wd.jacobian, 1e-12, &what);
                    agree(&wa.hessian, &wd.hessian, 1e-12, &what);
                }
            }
        }
    }
}

#[test]
fn dual_path_is_taken_without_every_analytic_derivative() {
    // A phase whose dynamics or least-squares residual lacks the hook falls back to the dual
    // numbers (no interval counted analytic) and gives the same results as the analytic problem.
    let full = Transcription::new(&problem((true, true), true, true, 12));
    let z = point(&full);
    let req = EvalRequest::Derivatives {
        hessian: HessianMode::GaussNewton,
        multipliers: None,
    };
    let mut wf = Workspace::new(&full);
    full.evaluate(&z, &mut wf, req).unwrap();
    assert_eq!(wf.analytic_intervals(), 4);
    for missing in [(false, true), (true, false), (false, false)] {
        let tr = Transcription::new(&problem(missing, true, true, 12));
        let mut ws = Workspace::new(&tr);
        tr.evaluate(&z, &mut ws, req).unwrap();
        assert_eq!(ws.analytic_intervals(), 0, "{missing:?} falls back");
        // Same tolerance and reason as above.
        agree(&ws.gradient, &wf.gradient, 1e-12, "gradient");
        agree(&ws.jacobian, &wf.jacobian, 1e-12, "jacobian");
        agree(&ws.hessian, &wf.hessian, 1e-12, "hessian");
    }
}

#[test]
fn analytic_hooks_match_central_differences() {
    // The test models' hand-written Jacobians against central differences of `eval`, h = 1e-6:
    // truncation ~h² |f'''| ~1e-12 and rounding ~1e-10 on O(1) values, so 1e-8 is safe.
    let (x, u, p) = ([0.3, -0.7, 0.4], [0.9, -0.2], [1.3, 0.0]);
    let nn = 7;
    type Map<'a> = &'a dyn Fn(&[f64], &[f64], &[f64], &mut [f64]);
    let fd = |f: Map<'_>, d: usize, jac: &[f64]| {
        let h = 1e-6;
        for c in 0..nn {
            let mut v: Vec<f64> = x.iter().chain(&u).chain(&p).copied().collect();
            let (mut fp, mut fm) = (vec![0.0; d], vec![0.0; d]);
            v[c] += h;
            f(&v[..3], &v[3..5], &v[5..], &mut fp);
            v[c] -= 2.0 * h;
            f(&v[..3], &v[3..5], &v[5..], &mut fm);
            for r in 0..d {
                let q = (fp[r] - fm[r]) / (2.0 * h);
                assert!(
                    (q - jac[r * nn + c]).abs() < 1e-8,
                    "{r},{c}: {q} vs {}",
                    jac[r * nn + c]
                );
            }
        }
    };
    let (mut v, mut j) = ([0.0; 3], [0.0; 21]);
    let dy = Nl {
        analytic: true,
        np: 2,
    };
    assert!(dy.jacobian(&x, &u, &p, &mut v, &mut j));
    fd(&|x, u, p, o| Dynamics::eval(&dy, x, u, p, o), 3, &j);
    let r = Res { analytic: true };
    assert!(r.jacobian(&x, &u, &p, &mut v, &mut j));
    fd(&|x, u, p, o| Function::eval(&r, x, u, p, o), 3, &j);
}
