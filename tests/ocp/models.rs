//! Test models: one of every dynamics, cost and constraint kind the ocp crate offers, and the
//! problems built from them (the derivative test factory sweeps all of them).
#![allow(dead_code)]
use ocp::{Affine, Cone, Dynamics, Function, Phase, Problem, Scalar, terminal};

/// x' = v, v' = u (linear): the example's model, as a named type.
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

/// Damped pendulum with a parameter: θ'' = -p0 sin θ - 0.1 θ' + u (nonlinear, global parameter).
pub struct Pendulum;
impl Dynamics for Pendulum {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn np(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = -p[0] * x[0].sin() - x[1] * 0.1 + u[0];
    }
}

/// Quadratic residual of all controls.
pub struct ControlResidual(pub usize, pub usize);
impl Function for ControlResidual {
    fn dim(&self) -> usize {
        self.1
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        let _ = self.0;
        r.copy_from_slice(&u[..self.1]);
    }
}

/// Nonlinear residual mixing states and controls: (x0 * u0, sin(x1) + p).
pub struct MixedResidual;
impl Function for MixedResidual {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], r: &mut [D]) {
        r[0] = x[0] * u[0];
        r[1] = x[1].sin() + p.first().copied().unwrap_or(D::from(0.0));
    }
}

/// A general scalar cost: the negative log-density of a 2-D Gaussian mixture at (x0, x1), plus u0^4.
pub struct NegLogMixture;
impl Function for NegLogMixture {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], out: &mut [D]) {
        let comp = |mx: f64, my: f64, s: f64| {
            let dx = x[0] - mx;
            let dy = x[1] - my;
            -(dx * dx + dy * dy) * (0.5 / (s * s))
        };
        let a = comp(0.0, 0.0, 1.0);
        let b = comp(1.0, -0.5, 0.7);
        let m = if a.re() > b.re() { a } else { b };
        let lse = m + ((a - m).exp() * 0.6 + (b - m).exp() * 0.4).ln();
        out[0] = -lse + u[0].powi(4);
    }
}

/// [`NegLogMixture`] declaring the inputs it depends on, `(x0, x1, u0)` of a 2-state, 1-control phase
/// (its Hessian blocks are then formed over those inputs only).
pub struct DeclaredNegLog;
impl Function for DeclaredNegLog {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        NegLogMixture.eval(x, u, p, out)
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![0, 1, 2])
    }
}

/// [`DeclaredNegLog`] with hand-written derivatives ([`Function::derivatives`]): the transcription then
/// builds its sensitivities by the chain rule instead of dual numbers.
pub struct AnalyticNegLog;
impl Function for AnalyticNegLog {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        NegLogMixture.eval(x, u, p, out)
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![0, 1, 2])
    }
    fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        _p: &[f64],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        // -log(0.6 e^a + 0.4 e^b) + u^4 with a, b the Gaussian exponents: responsibilities r_k,
        // exponent gradients g_k = -(x - m_k)/s_k^2 and Hessians -I/s_k^2.
        let comps = [(0.6, [0.0, 0.0], 1.0f64), (0.4, [1.0, -0.5], 0.7)];
        // Arrays, not vectors: the no-allocation test evaluates this model too.
        let e = comps
            .map(|(_, m, s)| -((x[0] - m[0]).powi(2) + (x[1] - m[1]).powi(2)) * (0.5 / (s * s)));
        let emax = e[0].max(e[1]);
        let terms = [0, 1].map(|k| comps[k].0 * (e[k] - emax).exp());
        let sum: f64 = terms.iter().sum();
        let lse = emax + sum.ln();
        let mut gbar = [0.0; 2];
        let mut h = [[0.0; 2]; 2];
        let mut outer = [[0.0; 2]; 2];
        for (k, (_, m, s)) in comps.iter().enumerate() {
            let r = terms[k] / sum;
            let g = [-(x[0] - m[0]) / (s * s), -(x[1] - m[1]) / (s * s)];
            for a in 0..2 {
                gbar[a] += r * g[a];
                h[a][a] += -r / (s * s);
                for b in 0..2 {
                    outer[a][b] += r * g[a] * g[b];
                }
            }
        }
        grad[0] = -gbar[0];
        grad[1] = -gbar[1];
        grad[2] = 4.0 * u[0].powi(3);
        hess.fill(0.0);
        for a in 0..2 {
            for b in 0..2 {
                hess[a * 3 + b] = -(h[a][b] + outer[a][b] - gbar[a] * gbar[b]);
            }
        }
        hess[8] = 12.0 * u[0] * u[0];
        Some(-lse + u[0].powi(4))
    }
}

/// The constant 1: as a running cost, its integral is the phase duration (minimum time).
pub struct One;
impl Function for One {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, _x: &[D], _u: &[D], _p: &[D], out: &mut [D]) {
        out[0] = D::from(1.0);
    }
}

/// A nonlinear second-order cone on the state: (1 + x0^2, x1, u0) in SOC(3).
pub struct NonlinearSoc;
impl Function for NonlinearSoc {
    fn dim(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0] * x[0] + 1.0;
        g[1] = x[1];
        g[2] = u[0];
    }
}

/// A nonlinear inequality: 4 - x0^2 - x1^2 >= 0.
pub struct Disk;
impl Function for Disk {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = -(x[0] * x[0]) - x[1] * x[1] + 4.0;
    }
}

/// A transition map between phases: (x0 + 0.1 x1^2, 0.5 x1).
pub struct Bounce;
impl Function for Bounce {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = x[0] + x[1] * x[1] * 0.1;
        g[1] = x[1] * 0.5;
    }
}

/// The wrench-cone-like SOC on the centroidal control: (2 + f_z, f_x, f_y, tau) in SOC(6) (affine).
pub fn centroidal_soc() -> Affine {
    // [x (9); u (6)] -> 6 rows.
    let cols = 15;
    let mut a = vec![0.0; 6 * cols];
    a[11] = 1.0; // row 0: f_z
    a[cols + 9] = 1.0; // row 1: f_x
    a[2 * cols + 10] = 1.0; // row 2: f_y
    a[3 * cols + 12] = 0.5;
    a[4 * cols + 13] = 0.5;
    a[5 * cols + 14] = 0.5;
    Affine::new(6, cols, a, vec![2.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap()
}

/// Every kind in one list: (name, problem). Small sizes so finite differences are cheap.
pub fn factory() -> Vec<(&'static str, Problem)> {
    vec![
        (
            "double integrator, LS, terminal equality, bounds",
            Problem::builder()
                .phase(
                    Phase::new("a", DoubleIntegrator, 4)
                        .substeps(2)
                        .duration(1.5)
                        .running_least_squares("u", ControlResidual(1, 1), &[2.0])
                        .terminal_constraint(
                            "rest",
                            Affine::select(3, &[(0, 1.0, -1.0), (1, 1.0, 0.0)]).unwrap(),
                            Cone::Zero(2),
                        )
                        .control_bounds(&[-1.0], &[1.0]),
                )
                .initial_state(&[0.0, 0.0])
                .build()
                .unwrap(),
        ),
        (
            "pendulum, free duration, parameter, general cost, nonlinear SOC and inequality",
            Problem::builder()
                .phase(
                    Phase::new("swing", Pendulum, 3)
                        .substeps(2)
                        .free_duration(0.5, 4.0, 1.3)
                        .running_cost("neglog", NegLogMixture)
                        .running_least_squares("mixed", MixedResidual, &[1.0, 0.5])
                        .path_constraint("soc", NonlinearSoc, Cone::SecondOrder(3))
                        .path_constraint("disk", Disk, Cone::Nonnegative(1))
                        .terminal_cost("final", NegLogMixture)
                        .terminal_least_squares("final ls", MixedResidual, &[0.3, 0.7]),
                )
                .parameters(&[0.5], &[2.0], &[1.2])
                .build()
                .unwrap(),
        ),
        (
            "two phases, piecewise-linear controls, mapped transition, free durations",
            Problem::builder()
                .phase(
                    Phase::new("first", Pendulum, 2)
                        .free_duration(0.2, 3.0, 0.8)
                        .piecewise_linear_controls()
                        .running_least_squares("mixed", MixedResidual, &[1.0, 1.0])
                        .running_cost("neglog", NegLogMixture),
                )
                .phase(
                    Phase::new("second", Pendulum, 3)
                        .substeps(3)
                        .free_duration(0.2, 3.0, 1.1)
                        .transition(Bounce)
                        .running_cost("neglog", NegLogMixture)
                        .terminal_constraint("disk", Disk, Cone::Nonnegative(1)),
                )
                .parameters(&[0.5], &[2.0], &[0.9])
                .initial_state(&[0.3, -0.2])
                .build()
                .unwrap(),
        ),
        (
            "centroidal cross-product dynamics with a 6-D SOC on the control",
            Problem::builder()
                .phase(
                    Phase::new("stance", ocp::benchmarks::CentroidalLike, 3)
                        .substeps(2)
                        .free_duration(0.5, 2.0, 0.9)
                        .running_least_squares("effort", ControlResidual(6, 6), &[1.0; 6])
                        .path_constraint("wrench cone", centroidal_soc(), Cone::SecondOrder(6)),
                )
                .initial_state(&[0.0, 0.0, 0.9, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
                .build()
                .unwrap(),
        ),
        (
            "a general cost with analytic derivatives (free duration, parameter)",
            analytic_cost_problem(AnalyticNegLog),
        ),
        (
            "general costs and a constraint declaring their inputs (free duration, parameter)",
            Problem::builder()
                .phase(
                    Phase::new("swing", Pendulum, 3)
                        .substeps(2)
                        .free_duration(0.5, 4.0, 1.3)
                        .running_cost("neglog declared", DeclaredNegLog)
                        .terminal_cost("final declared", DeclaredNegLog)
                        .path_constraint("disk", Disk, Cone::Nonnegative(1)),
                )
                .parameters(&[0.5], &[2.0], &[1.2])
                .build()
                .unwrap(),
        ),
        (
            "terminal costs and constraints of the duration and parameters (free and fixed T)",
            Problem::builder()
                .phase(
                    Phase::new("free", Pendulum, 3)
                        .substeps(2)
                        .free_duration(0.5, 4.0, 1.3)
                        .running_least_squares("mixed", MixedResidual, &[1.0, 0.5])
                        // Nonlinear in T, p and x_N together: every cross derivative is nonzero.
                        .final_cost(
                            "T p",
                            terminal!(1, |x, u, t, p| [t * t * p[0]
                                + (x[0] * t).sin()
                                + u[0] * t.exp() / p[0]]),
                        )
                        .final_constraint(
                            "T cone",
                            terminal!(3, |x, _u, t, p| [
                                t * p[0] + 2.0,
                                x[0] * t,
                                (x[1] / t).sin()
                            ]),
                            Cone::SecondOrder(3),
                        )
                        .final_constraint(
                            "T ineq",
                            terminal!(1, |x, _u, t, _p| [x[1].rsub(3.0) - t.powi(2)]),
                            Cone::Nonnegative(1),
                        ),
                )
                .phase(
                    Phase::new("fixed", Pendulum, 2)
                        .duration(0.7)
                        .running_least_squares("mixed", MixedResidual, &[1.0, 0.5])
                        .final_cost("T fixed", terminal!(1, |x, _u, t, p| [x[0] * t * p[0]])),
                )
                .parameters(&[0.5], &[2.0], &[1.2])
                .build()
                .unwrap(),
        ),
    ]
}

/// A pendulum phase whose running cost is `cost` (a [`NegLogMixture`] variant): the same problem with
/// [`AnalyticNegLog`] and with [`DeclaredNegLog`] must evaluate identically.
pub fn analytic_cost_problem<F: Function>(cost: F) -> Problem {
    analytic_cost_problem_on(Pendulum, 3, cost)
}

/// [`analytic_cost_problem`] with other pendulum dynamics (`np = 1`) and `intervals` intervals.
pub fn analytic_cost_problem_on<Dy: Dynamics, F: Function>(
    dynamics: Dy,
    intervals: usize,
    cost: F,
) -> Problem {
    Problem::builder()
        .phase(
            Phase::new("swing", dynamics, intervals)
                .substeps(2)
                .free_duration(0.5, 4.0, 1.3)
                .running_cost("neglog", cost)
                .running_least_squares("mixed", MixedResidual, &[1.0, 0.5]),
        )
        .parameters(&[0.5], &[2.0], &[1.2])
        .build()
        .unwrap()
}
