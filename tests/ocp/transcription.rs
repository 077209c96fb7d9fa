//! RK4 order, variable layout, bad input and the no-allocation promise of the transcription.
use std::sync::atomic::{AtomicUsize, Ordering};

use ocp::integrators::simulate;
use ocp::{
    Cone, EvalRequest, Function, Guess, HessianMode, OcpError, Phase, Problem, Scalar,
    Transcription, Workspace,
};

use super::models::{ControlResidual, DoubleIntegrator, Pendulum, factory};

/// x' = A x with A = [[0, 1], [-1, 0]]: x(t) = (cos t, -sin t) from (1, 0).
struct Rotation;
impl ocp::Dynamics for Rotation {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        0
    }
    fn eval<D: ocp::Scalar>(&self, x: &[D], _u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = -x[0];
    }
}

#[test]
fn rk4_is_fourth_order() {
    // Halving the step divides the global error by 2^4 = 16; the issue allows +-10%.
    let t: f64 = 2.0;
    let exact = [t.cos(), -t.sin()];
    let err = |steps: usize| {
        let x = simulate(&Rotation, &[1.0, 0.0], &[], &[], t, steps);
        ((x[0] - exact[0]).powi(2) + (x[1] - exact[1]).powi(2)).sqrt()
    };
    for steps in [10, 20, 40] {
        let ratio = err(steps) / err(2 * steps);
        assert!(
            (ratio - 16.0).abs() <= 1.6,
            "steps {steps}: error ratio {ratio}"
        );
    }
}

#[test]
fn two_phase_layout_is_as_documented() {
    let (_, problem) = factory().remove(2);
    let tr = Transcription::new(&problem);
    let l = tr.layout();
    // Phase 0: [T0] x0 u0 x1 u1 x2 u2 (piecewise linear: u2 exists), nx = 2, nu = 1, N = 2.
    let p0 = &l.phases[0];
    assert_eq!(p0.duration, Some(0));
    assert_eq!(
        (
            p0.state(0),
            p0.control(0),
            p0.state(1),
            p0.control(1),
            p0.state(2),
            p0.control(2)
        ),
        (1, 3, 4, 6, 7, 9)
    );
    assert_eq!(p0.end, 10);
    // Phase 1: [T1] x0 u0 x1 u1 x2 u2 x3, piecewise constant, N = 3.
    let p1 = &l.phases[1];
    assert_eq!(p1.duration, Some(10));
    assert_eq!((p1.state(0), p1.control(0), p1.state(3)), (11, 13, 20));
    assert_eq!(p1.node_control(3), p1.control(2));
    assert_eq!(p1.end, 22);
    assert_eq!((l.parameters, l.np, l.n), (22, 1, 23));
    // Packing a guess puts every entry where the layout says.
    let mut g = Guess::new(&problem);
    g.phases[1].states[3] = vec![7.0, 8.0];
    g.phases[0].duration = 0.8;
    let z = tr.pack(&g).unwrap();
    assert_eq!((z[20], z[21], z[0]), (7.0, 8.0, 0.8));
    assert_eq!(tr.unpack(&z), g);
}

#[test]
fn free_duration_sensitivity_matches_finite_differences() {
    // d x_end / d T for the pendulum phase, through the scaled vector field.
    let problem = Problem::builder()
        .phase(
            Phase::new("p", Pendulum, 1)
                .substeps(5)
                .free_duration(0.1, 5.0, 1.0),
        )
        .parameters(&[0.0], &[3.0], &[1.0])
        .build()
        .unwrap();
    let tr = Transcription::new(&problem);
    let mut ws = Workspace::new(&tr);
    let mut g = Guess::new(&problem);
    g.phases[0].states[0] = vec![0.7, -0.3];
    g.phases[0].controls[0] = vec![0.4];
    let z = tr.pack(&g).unwrap();
    tr.evaluate(
        &z,
        &mut ws,
        EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        },
    )
    .unwrap();
    let jac = tr.jacobian_pattern().to_dense(&ws.jacobian);
    let t_col = tr.layout().phases[0].duration.unwrap();
    let h = 1e-6;
    for r in 0..2 {
        let end = |dt: f64| {
            ocp::integrators::simulate(&Pendulum, &[0.7, -0.3], &[0.4], &[1.0], 1.0 + dt, 5)[r]
        };
        let fd = (end(h) - end(-h)) / (2.0 * h);
        // Gap rows are the first rows (zero cone); tolerance 1e-7 relative: central differences at
        // h = 1e-6 are accurate to ~1e-10 here.
        assert!(
            (jac[r][t_col] - fd).abs() <= 1e-7 * fd.abs().max(1.0),
            "row {r}: {} vs {fd}",
            jac[r][t_col]
        );
    }
}

fn err_of(r: ocp::Result<Problem>) -> OcpError {
    r.expect_err("build must fail")
}

#[test]
fn bad_input_is_a_typed_error_naming_the_item() {
    // A declared input outside [x, u, p] (the double integrator has 2 states and 1 control).
    struct Reaches(usize);
    impl Function for Reaches {
        fn dim(&self) -> usize {
            1
        }
        fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], out: &mut [D]) {
            out[0] = x[0] * x[0];
        }
        fn inputs(&self) -> Option<Vec<usize>> {
            Some(vec![0, self.0])
        }
    }
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).running_cost("far", Reaches(3)))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::InvalidValue { what, value, .. } if what.contains("'far'") && value == "3"),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("walk", DoubleIntegrator, 0))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::InvalidValue { what, .. } if what.contains("walk") && what.contains("intervals")),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).control_bounds(&[1.0], &[0.0]))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::InvertedBounds { what, lower, upper, .. } if what.contains("control bounds") && *lower == 1.0 && *upper == 0.0),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).state_bounds(&[f64::NAN, 0.0], &[1.0, 1.0]))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::NotFinite { what, index: 0, .. } if what.contains("state bounds")),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).state_bounds(&[0.0], &[1.0]))
            .build(),
    );
    assert!(
        matches!(
            &e,
            OcpError::DimensionMismatch {
                expected: 2,
                got: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).running_least_squares(
                "u",
                ControlResidual(1, 1),
                &[1.0, 2.0],
            ))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::DimensionMismatch { what, expected: 1, got: 2 } if what.contains("'u'")),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).path_constraint(
                "c",
                ControlResidual(1, 1),
                Cone::SecondOrder(3),
            ))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::DimensionMismatch { what, .. } if what.contains("'c'")),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3))
            .initial_state(&[0.0])
            .build(),
    );
    assert!(
        matches!(&e, OcpError::DimensionMismatch { what, .. } if what == "initial state"),
        "{e}"
    );
    let e = err_of(
        Problem::builder()
            .phase(Phase::new("a", DoubleIntegrator, 3).free_duration(2.0, 1.0, 1.5))
            .build(),
    );
    assert!(
        matches!(&e, OcpError::InvertedBounds { what, .. } if what.contains("duration")),
        "{e}"
    );
    let e = err_of(Problem::builder().build());
    assert!(matches!(e, OcpError::Structure(_)));
    // A guess with NaN or the wrong shape.
    let p = Problem::builder()
        .phase(Phase::new("a", DoubleIntegrator, 3))
        .build()
        .unwrap();
    let tr = Transcription::new(&p);
    let mut g = Guess::new(&p);
    g.phases[0].states[2][1] = f64::NAN;
    let e = tr.pack(&g).unwrap_err();
    assert!(
        matches!(&e, OcpError::NotFinite { what, index: 1, .. } if what.contains("state 2")),
        "{e}"
    );
    g.phases[0].states.pop();
    assert!(matches!(
        tr.pack(&g).unwrap_err(),
        OcpError::DimensionMismatch {
            expected: 4,
            got: 3,
            ..
        }
    ));
    // A decision vector of the wrong size.
    let mut ws = Workspace::new(&tr);
    assert!(matches!(
        tr.evaluate(&[0.0; 2], &mut ws, EvalRequest::Values),
        Err(OcpError::DimensionMismatch { .. })
    ));
}

// A counting allocator: counts the allocations of every thread of the process (the evaluation runs
// part of its intervals on a helper thread). Other tests allocate at the same time, so the tests that
// read the count run alone, in a child process of this test binary (`alone`).
struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { std::alloc::System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: std::alloc::Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { std::alloc::System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}

/// True in the child process that runs test `name` alone (one test thread, nothing else allocating
/// but the test and its helper threads); in the parent, runs that child, asserts it passed and
/// returns false.
fn alone(name: &str) -> bool {
    const CHILD: &str = "STRIDE_ALLOCATION_TEST";
    if std::env::var(CHILD).as_deref() == Ok(name) {
        return true;
    }
    let out = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args([name, "--exact", "--test-threads=1", "--nocapture"])
        .env(CHILD, name)
        .output()
        .expect("the test binary runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("1 passed"),
        "{name} alone: {}\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    false
}

#[test]
fn evaluation_does_not_allocate() {
    if !alone("ocp::transcription::evaluation_does_not_allocate") {
        return;
    }
    for (name, problem) in factory() {
        let tr = Transcription::new(&problem);
        let mut ws = Workspace::new(&tr);
        let z = tr.pack(&Guess::new(&problem)).unwrap();
        let lam = vec![0.5; tr.m()];
        for req in [
            EvalRequest::Values,
            EvalRequest::FirstOrder,
            EvalRequest::Derivatives {
                hessian: HessianMode::GaussNewton,
                multipliers: None,
            },
            EvalRequest::Derivatives {
                hessian: HessianMode::Exact,
                multipliers: Some(&lam),
            },
        ] {
            tr.evaluate(&z, &mut ws, req).unwrap(); // warm-up
            let before = allocations();
            tr.evaluate(&z, &mut ws, req).unwrap();
            let after = allocations();
            assert_eq!(
                after - before,
                0,
                "{name}: {req:?} allocated {} times",
                after - before
            );
        }
    }
}

/// The plain-f64 sensitivity path (taken when the dynamics and every running term have analytic
/// Jacobians) is a hot path too: on the locomotion OCP (centroidal dynamics, occupancy and
/// least-squares terms, all with hooks) every interval takes it, and evaluating allocates nothing.
#[test]
fn analytic_sensitivity_evaluation_does_not_allocate() {
    if !alone("ocp::transcription::analytic_sensitivity_evaluation_does_not_allocate") {
        return;
    }
    use robotics::centroidal::ControlKind;
    use robotics::locomotion::{
        LocomotionSettings, ResolvedProblem, Scenario, mixtures_from_model,
    };
    use robotics::occupancy::OccupancyModel;
    let sc = Scenario::builtin("long-steps", None).unwrap();
    let mixtures = mixtures_from_model(&OccupancyModel::builtin(&sc.robot.name).unwrap());
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let settings = LocomotionSettings {
            control,
            ..LocomotionSettings::default()
        };
        let resolved = ResolvedProblem::new(&sc, &settings, Some(&mixtures)).unwrap();
        let problem = resolved.build().unwrap();
        let tr = Transcription::new(&problem);
        let mut ws = Workspace::new(&tr);
        let z = tr.pack(&resolved.initial_guess()).unwrap();
        let req = EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        };
        tr.evaluate(&z, &mut ws, req).unwrap(); // warm-up
        let intervals: usize = tr.layout().phases.iter().map(|p| p.intervals).sum();
        assert_eq!(
            ws.analytic_intervals(),
            intervals,
            "{control:?}: analytic path"
        );
        let before = allocations();
        tr.evaluate(&z, &mut ws, req).unwrap();
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{control:?}: allocated {} times",
            after - before
        );
    }
}

#[test]
fn the_structured_qp_solve_does_not_allocate() {
    if !alone("ocp::transcription::the_structured_qp_solve_does_not_allocate") {
        return;
    }
    // The interior point's buffers are set up with the QP; refilling values and solving again must not
    // touch the heap (Clarabel is not involved: the structured backend solves these QPs itself).
    let mut checked = 0;
    for (name, problem) in factory() {
        let tr = Transcription::new(&problem);
        let mut ws = Workspace::new(&tr);
        let z = tr.pack(&Guess::new(&problem)).unwrap();
        let req = EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        };
        tr.evaluate(&z, &mut ws, req).unwrap();
        let mut qp = ocp::qp::ConicQp::new(&tr, &ocp::QpSettings::default());
        // A Levenberg shift keeps every factory QP strictly convex whatever its Gauss-Newton blocks.
        qp.load(&ws, 1e-3, 0.0);
        let first = qp.solve(); // builds the symbolic analysis
        qp.load(&ws, 1e-3, 0.0);
        let before = allocations();
        let again = qp.solve();
        let after = allocations();
        if qp.handed_to_clarabel > 0 {
            // A factory QP the structured solver leaves to Clarabel (say, an infeasible linearization)
            // is outside this test's claim.
            eprintln!(
                "{name}: QP handed to Clarabel ({:?}), skipped",
                first.status
            );
            continue;
        }
        assert_eq!(again.status, first.status, "{name}");
        assert_eq!(
            after - before,
            0,
            "{name}: the QP solve allocated {} times",
            after - before
        );
        checked += 1;
    }
    assert!(
        checked >= 3,
        "only {checked} factory QPs were solved by the structured backend"
    );
}

#[test]
fn eigenvalue_projection_is_exact_and_does_not_allocate() {
    if !alone("ocp::transcription::eigenvalue_projection_is_exact_and_does_not_allocate") {
        return;
    }
    // An indefinite 6x6 block with known eigenpairs: A = Q diag(l) Qᵀ, Q a Householder reflection.
    // Projection must give Q diag(max(l, floor)) Qᵀ (faer's eigendecomposition: 1e-12 on entries of
    // size 1) and report the largest shift; once the scratch has grown, it must not allocate.
    let n = 6;
    let v: Vec<f64> = (0..n).map(|i| 1.0 + 0.3 * i as f64).collect();
    let vv: f64 = v.iter().map(|x| x * x).sum();
    let q = |i: usize, j: usize| f64::from(u8::from(i == j)) - 2.0 * v[i] * v[j] / vv;
    let l = [2.0, -1.5, 0.7, -0.2, 3.0, 1e-4];
    let floor = 1e-3;
    let build = |vals: &[f64]| -> Vec<f64> {
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| q(i, k) * vals[k] * q(j, k)).sum();
            }
        }
        a
    };
    let block = build(&l);
    let expected = build(&l.map(|x: f64| x.max(floor)));
    let reg = ocp::Regularization::EigenProjection {
        min_eigenvalue: floor,
    };
    let mut scratch = ocp::RegularizationScratch::default();
    let mut warm = block.clone();
    reg.apply(&mut warm, n, &mut scratch);
    let mut b = block.clone();
    let before = allocations();
    let shift = reg.apply(&mut b, n, &mut scratch);
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "projection allocated {} times",
        after - before
    );
    assert!((shift - (floor + 1.5)).abs() < 1e-12, "shift {shift}");
    for (x, y) in b.iter().zip(&expected) {
        assert!((x - y).abs() < 1e-12, "{x} vs {y}");
    }
}

/// A point mass pushed by a total force `u0` that two actuators `u1, u2` must supply (`u0 = u1 + u2`,
/// each actuator in a cone that shrinks with the position): the dynamics and the running terms read
/// `(x, u0)` only. With `declared`, they say so ([`ocp::Dynamics::inputs`]), and the actuators leave
/// the continuity Jacobians and the interval Hessian blocks.
struct SplitThrust {
    declared: bool,
}
impl ocp::Dynamics for SplitThrust {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = u[0] - x[0].sin() * 0.2 - x[1] * x[1] * 0.1;
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        self.declared.then(|| vec![0, 1, 2])
    }
}

/// Effort on the total force and a nonlinear state term: `(u0, 0.3 x0 x1)`.
struct ThrustEffort {
    declared: bool,
}
impl Function for ThrustEffort {
    fn dim(&self) -> usize {
        2
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        r[0] = u[0];
        r[1] = x[0] * x[1] * 0.3;
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        self.declared.then(|| vec![0, 1, 2])
    }
}

/// `(1.5 - 0.1 x0^2, u1, u2) ∈ SOC(3)`: nonlinear, over `(x0, u1, u2)`.
struct ActuatorCone;
impl Function for ActuatorCone {
    fn dim(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], g: &mut [D]) {
        g[0] = D::from(1.5) - x[0] * x[0] * 0.1;
        g[1] = u[1];
        g[2] = u[2];
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![0, 3, 4])
    }
}

/// Two phases (the second with piecewise-linear controls), free durations: moves the mass from rest
/// at 0 to rest at 1, in `n1` and `n2` intervals. `general` adds a (nonconvex) general running cost.
fn split_thrust_over(declared: bool, general: bool, n1: usize, n2: usize) -> Problem {
    split_thrust_with(declared, general, n1, n2, true)
}

/// [`split_thrust_over`], with free durations or fixed ones (1.2 s each).
fn split_thrust_with(declared: bool, general: bool, n1: usize, n2: usize, free: bool) -> Problem {
    let phase = |name: &str, n: usize| {
        let p = Phase::new(name, SplitThrust { declared }, n).substeps(2);
        let p = if free {
            p.free_duration(0.5, 3.0, 1.2)
        } else {
            p.duration(1.2)
        };
        let p = p.running_least_squares("effort", ThrustEffort { declared }, &[1.0, 0.5]);
        let p = if general {
            p.running_cost("neglog", super::models::DeclaredNegLog)
        } else {
            p
        };
        p.path_constraint(
            "split",
            ocp::Affine::new(1, 5, vec![0.0, 0.0, 1.0, -1.0, -1.0], vec![0.0]).unwrap(),
            Cone::Zero(1),
        )
        .path_constraint("actuators", ActuatorCone, Cone::SecondOrder(3))
    };
    Problem::builder()
        .phase(phase("first", n1))
        .phase(
            phase("second", n2)
                .piecewise_linear_controls()
                .terminal_constraint(
                    "rest at 1",
                    ocp::Affine::select(5, &[(0, 1.0, -1.0), (1, 1.0, 0.0)]).unwrap(),
                    Cone::Zero(2),
                ),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .unwrap()
}

#[test]
fn declared_dynamics_inputs_drop_structural_zeros_only() {
    // The same problem with and without declared inputs: the evaluation is the same arithmetic, so
    // every Jacobian and Hessian entry agrees exactly (to 1e-14 relative, for safety); the declared
    // patterns are strictly smaller (the actuators leave the continuity rows and interval blocks, the
    // affine split row has no Hessian block in either). With fixed durations the actuators are the
    // interval's trailing variables (after `x, u0` in the first phase; interleaved between `u0` and
    // `u1`, and trailing `u1`, in the second), which the interval passes then skip altogether.
    for free in [true, false] {
        declared_inputs_agree(free);
    }
}

fn declared_inputs_agree(free: bool) {
    let (full, lean) = (
        Transcription::new(&split_thrust_with(false, true, 3, 4, free)),
        Transcription::new(&split_thrust_with(true, true, 3, 4, free)),
    );
    assert!(lean.jacobian_pattern().nnz() < full.jacobian_pattern().nnz());
    assert!(lean.hessian_pattern().nnz() < full.hessian_pattern().nnz());
    let mut z = full.pack(&Guess::new(full.problem())).unwrap();
    for (j, v) in z.iter_mut().enumerate() {
        *v += 0.3 * (1.3 * j as f64).sin();
    }
    let lam: Vec<f64> = (0..full.m()).map(|r| (0.7 * r as f64).cos()).collect();
    for mode in [
        HessianMode::GaussNewton,
        HessianMode::Mixed,
        HessianMode::Exact,
    ] {
        let req = EvalRequest::Derivatives {
            hessian: mode,
            multipliers: Some(&lam),
        };
        let (mut wf, mut wl) = (Workspace::new(&full), Workspace::new(&lean));
        full.evaluate(&z, &mut wf, req).unwrap();
        lean.evaluate(&z, &mut wl, req).unwrap();
        assert_eq!(wf.objective, wl.objective, "free durations: {free}");
        assert_eq!(wf.gradient, wl.gradient);
        assert_eq!(wf.constraints, wl.constraints);
        for (what, a, b) in [
            (
                "jacobian",
                full.jacobian_pattern().to_dense(&wf.jacobian),
                lean.jacobian_pattern().to_dense(&wl.jacobian),
            ),
            (
                "hessian",
                full.hessian_pattern().to_dense(&wf.hessian),
                lean.hessian_pattern().to_dense(&wl.hessian),
            ),
        ] {
            let scale = a.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
            for (r, (ra, rb)) in a.iter().zip(&b).enumerate() {
                for (c, (x, y)) in ra.iter().zip(rb).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-14 * scale,
                        "{mode:?} {what}[{r}, {c}]: {x} vs {y}"
                    );
                }
            }
        }
    }
    // Both solve to the same optimum (1e-7: two converged SQP runs on QPs of different sparsity).
    let solve = |p: Problem| {
        let mut sqp = ocp::Sqp::new(&p, ocp::SqpSettings::default());
        let s = sqp.solve(&Guess::new(&p)).unwrap();
        assert!(s.status.is_converged(), "{:?}: {}", s.status, s.message);
        s
    };
    let (a, b) = (
        solve(split_thrust_with(false, false, 3, 4, free)),
        solve(split_thrust_with(true, false, 3, 4, free)),
    );
    assert!((a.objective - b.objective).abs() <= 1e-7 * (1.0 + a.objective.abs()));
    for (x, y) in a.z.iter().zip(&b.z) {
        assert!((x - y).abs() <= 1e-6, "{x} vs {y}");
    }
}

/// Whether this machine offers a second core (else workspaces evaluate on one thread).
fn two_cores() -> bool {
    std::thread::available_parallelism().map_or(1, usize::from) >= 2
}

#[test]
fn two_thread_evaluation_agrees_with_one_thread() {
    // 9 + 12 intervals, so the split (half of the RK4 substeps on each side) falls inside the second
    // phase. Each interval's rows and Hessian block are the same arithmetic on either thread and are
    // copied, so they agree exactly; the objective and gradient add the helper's partial sums to the
    // caller's, a different grouping of the same terms (1e-14 relative).
    let tr = Transcription::new(&split_thrust_over(true, true, 9, 12));
    let (mut one, mut two) = (Workspace::new(&tr), Workspace::new(&tr));
    one.set_parallel(&tr, false);
    two.set_parallel(&tr, true);
    assert!(!one.parallel());
    // On one core there is no helper: both workspaces then run the same sequential pass, and the
    // comparison below still checks that the two-group sums give one thread's bits.
    assert_eq!(
        two.parallel(),
        two_cores(),
        "a helper thread starts exactly when there are two cores"
    );
    let mut z = tr.pack(&Guess::new(tr.problem())).unwrap();
    for (j, v) in z.iter_mut().enumerate() {
        *v += 0.3 * (1.3 * j as f64).sin();
    }
    let lam: Vec<f64> = (0..tr.m()).map(|r| (0.7 * r as f64).cos()).collect();
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-14 * (1.0 + a.abs()),
            "{what}: {a} vs {b}"
        );
    };
    let mut reqs = vec![EvalRequest::Values, EvalRequest::FirstOrder];
    for mode in [
        HessianMode::GaussNewton,
        HessianMode::Mixed,
        HessianMode::Exact,
    ] {
        reqs.push(EvalRequest::Derivatives {
            hessian: mode,
            multipliers: Some(&lam),
        });
    }
    // Twice over, so that nothing left in either workspace by the previous request leaks in.
    for req in reqs.iter().chain(&reqs) {
        tr.evaluate(&z, &mut one, *req).unwrap();
        tr.evaluate(&z, &mut two, *req).unwrap();
        close(one.objective, two.objective, "objective");
        assert_eq!(one.constraints, two.constraints, "{req:?}");
        if matches!(req, EvalRequest::Values) {
            continue;
        }
        for (a, b) in one.gradient.iter().zip(&two.gradient) {
            close(*a, *b, "gradient");
        }
        assert_eq!(one.jacobian, two.jacobian, "{req:?}");
        assert_eq!(one.analytic_intervals(), two.analytic_intervals());
        if !matches!(req, EvalRequest::FirstOrder) {
            assert_eq!(one.hessian, two.hessian, "{req:?}");
        }
    }
    // A clone gets its own helper and evaluates the same.
    let mut three = two.clone();
    assert_eq!(three.parallel(), two.parallel());
    tr.evaluate(&z, &mut three, reqs[2]).unwrap();
    tr.evaluate(&z, &mut two, reqs[2]).unwrap();
    assert_eq!(three.jacobian, two.jacobian);
}

/// `x' = 1 / (1 - x)`: non-finite where a node state is 1.
struct Pole;
impl ocp::Dynamics for Pole {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = (D::from(1.0) - x[0]).recip() + u[0];
    }
}

#[test]
fn a_failing_interval_is_named_on_either_thread() {
    // 40 intervals on two threads: a pole hit in the helper's share (interval 30) or in the caller's
    // (interval 3) is reported as on one thread, and the earlier one wins when both fail.
    let p = Problem::builder()
        .phase(Phase::new("pole", Pole, 40).duration(4.0))
        .build()
        .unwrap();
    let tr = Transcription::new(&p);
    let mut ws = Workspace::new(&tr);
    ws.set_parallel(&tr, true);
    // On one core both failures are found by the sequential pass, which this also checks.
    assert_eq!(ws.parallel(), two_cores());
    let state = |i: usize| tr.layout().phases[0].state(i);
    let location = |z: &[f64], ws: &mut Workspace| match tr.evaluate(z, ws, EvalRequest::FirstOrder)
    {
        Err(OcpError::NonFiniteEvaluation { location, .. }) => location,
        other => panic!("expected a non-finite evaluation, got {other:?}"),
    };
    let mut z = vec![0.0; tr.n()];
    z[state(30)] = 1.0;
    assert_eq!(location(&z, &mut ws), "interval 30");
    z[state(3)] = 1.0;
    assert_eq!(location(&z, &mut ws), "interval 3");
    ws.set_parallel(&tr, false);
    assert_eq!(location(&z, &mut ws), "interval 3");
    // And the workspace evaluates normally afterwards.
    ws.set_parallel(&tr, true);
    tr.evaluate(&vec![0.0; tr.n()], &mut ws, EvalRequest::FirstOrder)
        .unwrap();
}

/// Dynamics whose evaluation panics (a bug in user code) once the state passes 100.
struct Tripwire;
impl ocp::Dynamics for Tripwire {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        assert!(x[0].re() <= 100.0, "tripwire");
        dx[0] = u[0] - x[0];
    }
}

#[test]
fn a_panic_on_either_thread_leaves_both_threads_in_place() {
    // The panic reaches the caller, and the workspace then evaluates on two threads exactly as a
    // fresh one does (rows bit for bit: the split and the order of every sum are the same).
    let p = Problem::builder()
        .phase(Phase::new("trip", Tripwire, 40).duration(4.0))
        .build()
        .unwrap();
    let tr = Transcription::new(&p);
    let state = |i: usize| tr.layout().phases[0].state(i);
    let mut ws = Workspace::new(&tr);
    ws.set_parallel(&tr, true);
    assert_eq!(ws.parallel(), two_cores());
    if !ws.parallel() {
        // One core: no second thread whose survival of a panic could be checked.
        eprintln!("skipped: one core, so no second thread to keep");
        return;
    }
    let z: Vec<f64> = (0..tr.n()).map(|i| 0.01 * i as f64).collect();
    for tripped in [30, 3] {
        let mut bad = z.clone();
        bad[state(tripped)] = 1e3;
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            tr.evaluate(&bad, &mut ws, EvalRequest::FirstOrder)
        }));
        assert!(
            caught.is_err(),
            "interval {tripped}: the panic must reach the caller"
        );
        assert!(
            ws.parallel(),
            "interval {tripped}: the split must be back in place"
        );
    }
    let mut fresh = Workspace::new(&tr);
    fresh.set_parallel(&tr, true);
    tr.evaluate(&z, &mut ws, EvalRequest::FirstOrder).unwrap();
    tr.evaluate(&z, &mut fresh, EvalRequest::FirstOrder)
        .unwrap();
    assert_eq!(ws.constraints, fresh.constraints);
    assert_eq!(ws.jacobian, fresh.jacobian);
    assert_eq!(ws.gradient, fresh.gradient);
    assert_eq!(ws.objective.to_bits(), fresh.objective.to_bits());
}

/// Dynamics that declare `(x, u0)` but also read the actuator `u1`.
struct UndeclaredRead;
impl ocp::Dynamics for UndeclaredRead {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = x[1];
        dx[1] = u[0] + u[1] * 0.5;
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![0, 1, 2])
    }
}

#[cfg(debug_assertions)]
#[test]
#[should_panic(expected = "declared inputs")]
fn a_false_input_declaration_is_caught_in_debug_builds() {
    // Dropping a nonzero derivative would silently change the QP: debug builds check every entry the
    // declared inputs leave out.
    let p = Problem::builder()
        .phase(
            Phase::new("lying", UndeclaredRead, 2).running_least_squares(
                "effort",
                ThrustEffort { declared: true },
                &[1.0, 1.0],
            ),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .unwrap();
    let tr = Transcription::new(&p);
    let mut ws = Workspace::new(&tr);
    let z = vec![0.1; tr.n()];
    let _ = tr.evaluate(
        &z,
        &mut ws,
        EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        },
    );
}
