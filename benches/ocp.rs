//! Benches of the `ocp` crate: transcription sensitivities, SQP iterations against the horizon, and
//! the chain-of-masses NMPC benchmark.
use criterion::{BenchmarkId, Criterion};
use ocp::benchmarks::{Chain, centroidal_problem, chain_line, chain_problem};
use ocp::{EvalRequest, Guess, HessianMode, Sqp, SqpSettings, Transcription, Workspace};

fn transcription(c: &mut Criterion) {
    // 9 states, 6 controls, cross-product dynamics, 80 intervals, 4 RK4 substeps (issue 2's figure).
    let problem = centroidal_problem(80);
    let tr = Transcription::new(&problem);
    let mut ws = Workspace::new(&tr);
    let z = tr.pack(&Guess::new(&problem)).expect("guess");
    c.bench_function("transcription/first_order_80x4", |b| {
        b.iter(|| {
            tr.evaluate(&z, &mut ws, EvalRequest::FirstOrder)
                .expect("evaluation")
        })
    });
    c.bench_function("transcription/gauss_newton_80x4", |b| {
        b.iter(|| {
            tr.evaluate(
                &z,
                &mut ws,
                EvalRequest::Derivatives {
                    hessian: HessianMode::GaussNewton,
                    multipliers: None,
                },
            )
            .expect("evaluation")
        })
    });
    c.bench_function("transcription/values_80x4", |b| {
        b.iter(|| {
            tr.evaluate(&z, &mut ws, EvalRequest::Values)
                .expect("evaluation")
        })
    });
}

/// A solver positioned at the converged solution, so that each real-time iteration is a full
/// linearization + QP + step of representative cost.
pub fn converged_solver(intervals: usize) -> Sqp {
    let problem = centroidal_problem(intervals);
    let settings = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    let mut sqp = Sqp::new(&problem, settings);
    let sol = sqp.solve(&Guess::new(&problem)).expect("guess");
    assert!(sol.status.is_converged(), "{}", sol.message);
    sqp
}

fn sqp_iteration(c: &mut Criterion) {
    let mut g = c.benchmark_group("sqp_iteration");
    g.sample_size(20);
    for n in [50, 100, 200, 400, 800] {
        let mut sqp = converged_solver(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| sqp.rti_step())
        });
    }
    g.finish();
}

fn chain(c: &mut Criterion) {
    let chain = Chain::benchmark();
    let x0 = chain_line(&chain, [0.8, 0.4, -0.3]);
    let problem = chain_problem(&x0);
    let settings = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    let mut sqp = Sqp::new(&problem, settings.clone());
    let guess = Guess::new(&problem);
    let mut g = c.benchmark_group("chain");
    g.sample_size(10);
    g.bench_function("full_solve", |b| {
        b.iter(|| sqp.solve(&guess).expect("guess"))
    });
    let mut rti = Sqp::new(&problem, settings);
    rti.solve(&guess).expect("guess");
    g.bench_function("rti_step", |b| b.iter(|| rti.rti_step()));
    g.finish();
}

/// Every `ocp` bench.
pub fn benches(c: &mut Criterion) {
    transcription(c);
    sqp_iteration(c);
    chain(c);
}
