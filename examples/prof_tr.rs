use ocp::benchmarks::centroidal_problem;
use ocp::{EvalRequest, Guess, Transcription, Workspace};
fn main() {
    let problem = centroidal_problem(80);
    let tr = Transcription::new(&problem);
    let mut ws = Workspace::new(&tr);
    let z = tr.pack(&Guess::new(&problem)).expect("guess");
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(20);
    let t = std::time::Instant::now();
    for _ in 0..n {
        tr.evaluate(&z, &mut ws, EvalRequest::FirstOrder).unwrap();
    }
    println!("{:.3} ms/eval", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}
