//! Prints the figures of the ocp issues in release mode: transcription sensitivity time, time per SQP
//! iteration against the horizon, and the chain-of-masses NMPC benchmark.
//!
//! Run with `cargo run --release --example sqp_report`. Medians of repeated runs (noisy machines).
use std::time::Instant;

use ocp::benchmarks::{Chain, centroidal_problem, chain_line, chain_problem};
use ocp::{
    EvalRequest, Guess, HessianMode, Regularization, Sqp, SqpSettings, Transcription, Workspace,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn time_it(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn main() {
    let gn = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    // Transcription: 9 states, 6 controls, 80 intervals, 4 RK4 substeps.
    let problem = centroidal_problem(80);
    let tr = Transcription::new(&problem);
    let mut ws = Workspace::new(&tr);
    let z = tr.pack(&Guess::new(&problem)).expect("guess");
    let req = EvalRequest::Derivatives {
        hessian: HessianMode::GaussNewton,
        multipliers: None,
    };
    let t_first = time_it(200, || {
        tr.evaluate(&z, &mut ws, EvalRequest::FirstOrder)
            .expect("evaluation")
    });
    let t_eval = time_it(200, || tr.evaluate(&z, &mut ws, req).expect("evaluation"));
    println!(
        "transcription, 80 intervals x 4 RK4 substeps: first-order sensitivities {:.3} ms, with the Gauss-Newton Hessian {:.3} ms (medians)",
        t_first * 1e3,
        t_eval * 1e3
    );

    println!("\nSQP iteration (linearize + QP + step) against the horizon, one 6-D SOC per node:");
    println!(
        "{:>6} {:>12} {:>8} {:>14} {:>14}",
        "N", "rti[ms]", "qp_it", "solve iters", "solve[ms]"
    );
    let mut per_iter = Vec::new();
    for n in [50, 80, 100, 200, 400, 800] {
        let problem = centroidal_problem(n);
        let mut sqp = Sqp::new(&problem, gn.clone());
        let sol = sqp.solve(&Guess::new(&problem)).expect("guess");
        let reps = if n >= 400 { 10 } else { 30 };
        let mut its = 0;
        // One real-time iteration at the converged point: a full linearization, QP and step.
        let t = time_it(reps, || {
            let (_, info) = sqp.rti_step();
            its = info.qp_iterations;
        });
        println!(
            "{n:>6} {:>12.3} {its:>8} {:>14} {:>14.1}",
            t * 1e3,
            sol.iterations,
            sol.timing.total * 1e3
        );
        per_iter.push((n, t, sol.timing));
    }
    let t100 = per_iter
        .iter()
        .find(|p| p.0 == 100)
        .map(|p| p.1)
        .unwrap_or(f64::NAN);
    let t800 = per_iter
        .iter()
        .find(|p| p.0 == 800)
        .map(|p| p.1)
        .unwrap_or(f64::NAN);
    println!(
        "time(800) / time(100) = {:.2} (linear growth would be 8)",
        t800 / t100
    );
    for (n, _, timing) in &per_iter {
        println!(
            "  full solve N = {n}: {:.1} ms total, {:.0}% QP, {:.0}% sensitivities",
            timing.total * 1e3,
            100.0 * timing.qp / timing.total,
            100.0 * timing.derivatives / timing.total
        );
    }

    // Chain of masses.
    let chain = Chain::benchmark();
    let x0 = chain_line(&chain, [0.8, 0.4, -0.3]);
    let problem = chain_problem(&x0);
    let mut sqp = Sqp::new(&problem, gn.clone());
    let guess = Guess::new(&problem);
    let mut last = None;
    let t_full = time_it(10, || last = Some(sqp.solve(&guess).expect("guess")));
    let sol = last.expect("ran");
    println!(
        "\nchain of masses (4 masses, N = 50, Ts = 0.2 s, RK4 x 2, GN): full solve {:.2} ms ({:?}, {} iterations)",
        t_full * 1e3,
        sol.status,
        sol.iterations
    );
    let t_rti = time_it(50, || {
        sqp.rti_step();
    });
    println!(
        "chain of masses: one real-time iteration {:.3} ms (median)",
        t_rti * 1e3
    );

    // What the default convexification costs against per-block projection (same problems, GN).
    let projected = SqpSettings {
        regularization: Regularization::EigenProjection {
            min_eigenvalue: 1e-8,
        },
        ..gn.clone()
    };
    println!(
        "\nregularization: convexify (default) vs per-block eigenvalue projection, RTI medians"
    );
    for (name, problem) in [
        ("centroidal N = 80", centroidal_problem(80)),
        ("chain of masses", chain_problem(&x0)),
    ] {
        let mut row = Vec::new();
        for settings in [&gn, &projected] {
            let mut sqp = Sqp::new(&problem, settings.clone());
            let sol = sqp.solve(&Guess::new(&problem)).expect("guess");
            let mut its = 0;
            let t = time_it(30, || its = sqp.rti_step().1.qp_iterations);
            row.push(format!(
                "{:.3} ms ({} QP its; full solve {} its)",
                t * 1e3,
                its,
                sol.iterations
            ));
        }
        println!("  {name:<18} {} | {}", row[0], row[1]);
    }

    // The structured interior point (default) against Clarabel on the same QPs.
    let clarabel = {
        let mut s = gn.clone();
        s.qp.backend = ocp::QpBackend::Clarabel;
        s
    };
    println!("\nQP backend: structured interior point (default) vs Clarabel, RTI medians");
    for (name, problem) in [
        ("centroidal N = 80", centroidal_problem(80)),
        ("centroidal N = 400", centroidal_problem(400)),
        ("chain of masses", chain_problem(&x0)),
    ] {
        let mut times = Vec::new();
        let mut row = Vec::new();
        for settings in [&gn, &clarabel] {
            let mut sqp = Sqp::new(&problem, settings.clone());
            let sol = sqp.solve(&Guess::new(&problem)).expect("guess");
            let mut its = 0;
            let t = time_it(30, || its = sqp.rti_step().1.qp_iterations);
            times.push(t);
            row.push(format!(
                "{:.3} ms ({} QP its; full solve {:.1} ms)",
                t * 1e3,
                its,
                sol.timing.total * 1e3
            ));
        }
        println!(
            "  {name:<18} {} | {}  (ratio {:.2})",
            row[0],
            row[1],
            times[1] / times[0]
        );
    }
}
