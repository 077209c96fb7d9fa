//! Where the time of an SQP iteration goes on one problem of the benchmark suite (default settings):
//! medians over repeated solves of the solve time per iteration and of its parts (derivatives, QP
//! solves, line-search evaluations, the rest: Hessian modification, QP assembly, residuals), beside
//! IPOPT's time per iteration on the same problem when a peer file of `scripts/suite_casadi.py` is
//! given.
//!
//! ```text
//! cargo run --release --example iteration_cost -- [PROBLEM] [N] [--peer ipopt.json] [--log] [--watchdog]
//! ```
//! `PROBLEM` is a part of a suite problem's name (default `quadrotor`), `N` its intervals (100).
use std::time::Instant;

use ocp::Sqp;
use ocp::suite::{self, Configuration, Sizes};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name);
    let peer = flag("--peer").and_then(|i| args.get(i + 1)).cloned();
    let positional: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|&(i, a)| !a.starts_with("--") && flag("--peer").is_none_or(|p| i != p + 1))
        .map(|(_, a)| a)
        .collect();
    let name = positional.first().map_or("quadrotor", |s| s.as_str());
    let n: usize = positional.get(1).map_or(100, |s| s.parse().expect("N"));
    let problems = suite::all(&Sizes {
        n,
        sweep: Vec::new(),
    });
    let Some(p) = problems.iter().find(|p| p.name.contains(name)) else {
        eprintln!("no suite problem matches {name:?}");
        std::process::exit(2);
    };
    let mut config = Configuration::default();
    config.settings.watchdog = flag("--watchdog").is_some();
    let mut sqp = Sqp::new(&p.problem, config.settings.clone());
    if flag("--log").is_some() {
        sqp.set_log(Some(Box::new(std::io::stderr())));
        let sol = sqp.solve(&p.guess).expect("guess");
        sqp.set_log(None);
        eprintln!("{:?}: {}", sol.status, sol.message);
    }
    let repeats = 11;
    let mut rows: Vec<[f64; 6]> = Vec::new();
    let mut iterations = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        let sol = sqp.solve(&p.guess).expect("guess");
        let wall = t.elapsed().as_secs_f64();
        iterations = sol.iterations.max(1);
        let k = iterations as f64;
        let s = sol.timing;
        let rest = s.total - s.qp - s.derivatives - s.line_search;
        rows.push([
            wall,
            s.total / k,
            s.derivatives / k,
            s.qp / k,
            s.line_search / k,
            rest / k,
        ]);
    }
    let col = |j: usize| median(rows.iter().map(|r| r[j]).collect());
    println!(
        "{} ({} variables, {} rows): {iterations} SQP iterations, solve {:.2} ms (median of {repeats})",
        p.name,
        sqp.transcription().n(),
        sqp.transcription().m(),
        col(0) * 1e3
    );
    println!(
        "per iteration [ms]: total {:.3} = derivatives {:.3} + QP solves {:.3} + line search {:.3} + rest {:.3} (Hessian modification, QP assembly, residuals)",
        col(1) * 1e3,
        col(2) * 1e3,
        col(3) * 1e3,
        col(4) * 1e3,
        col(5) * 1e3
    );
    if let Some(path) = peer {
        let text = std::fs::read_to_string(&path).expect("peer file");
        let records: Vec<serde_json::Value> = serde_json::from_str(&text).expect("a JSON list");
        match records.iter().find(|r| r["problem"] == p.name.as_str()) {
            Some(r) => {
                let (s, its) = (
                    r["seconds"].as_f64().unwrap_or(f64::NAN),
                    r["iterations"].as_f64().unwrap_or(f64::NAN),
                );
                let per = s / its.max(1.0);
                println!(
                    "IPOPT ({path}): {its} iterations, {:.2} ms, {:.3} ms per iteration; stride/IPOPT per iteration {:.2}, per solve {:.2}",
                    s * 1e3,
                    per * 1e3,
                    col(1) / per,
                    col(0) / s
                );
            }
            None => println!("IPOPT: no record of {} in {path}", p.name),
        }
    }
}
