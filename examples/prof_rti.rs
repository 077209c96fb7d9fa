use ocp::benchmarks::centroidal_problem;
use ocp::*;
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(80);
    let reps: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(50);
    let problem = centroidal_problem(n);
    let settings = SqpSettings {
        hessian: HessianMode::GaussNewton,
        ..SqpSettings::default()
    };
    let mut sqp = Sqp::new(&problem, settings);
    let sol = sqp.solve(&Guess::new(&problem)).expect("guess");
    println!(
        "solve {:?} {} its {:.1} ms (qp {:.1})",
        sol.status,
        sol.iterations,
        sol.timing.total * 1e3,
        sol.timing.qp * 1e3
    );
    let mut ts = vec![];
    let mut qpit = 0;
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let (_, info) = sqp.rti_step();
        ts.push(t.elapsed().as_secs_f64() * 1e3);
        qpit = info.qp_iterations;
    }
    ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "rti N={n}: median {:.2} ms, qp its {qpit}",
        ts[ts.len() / 2]
    );
}
