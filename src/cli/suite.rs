//! `stride suite`: the standard optimal-control problems of `ocp::suite` under one or several solver
//! configurations: a table, `suite.json` (status, iterations, objective, error to the known optimum,
//! time per problem and configuration) and the Dolan-Moré performance profiles in time and in
//! iterations (`suite-profile-time.svg`, `suite-profile-iterations.svg`), optionally with the rows of
//! another solver read from a JSON of the same records (`scripts/suite_casadi.py` writes IPOPT's).
use std::fmt::Write as _;

use anyhow::{Context, bail};
use clap::Args;
use ocp::suite::{self, Configuration, Profile, RunResult, Sizes};

use super::options::OutArgs;

/// Arguments of `stride suite`.
#[derive(Debug, Args)]
pub struct SuiteArgs {
    /// Where to write `suite.json` and the profiles.
    #[command(flatten)]
    pub out: OutArgs,
    /// Solver configurations (repeatable): default, gauss-newton, clarabel, cold, tight, inertia.
    #[arg(long = "config", value_name = "NAME", default_value = "default",
          value_parser = clap::builder::PossibleValuesParser::new(Configuration::NAMES))]
    pub configs: Vec<String>,
    /// Intervals of every problem (the swept problems are also solved at 50, 200, 500 and 1000
    /// unless `--no-sweep`).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(2..=100_000))]
    pub intervals: u64,
    /// Skip the several-sizes sweep.
    #[arg(long)]
    pub no_sweep: bool,
    /// Only the problems whose name contains this text (repeatable).
    #[arg(long = "only", value_name = "TEXT")]
    pub only: Vec<String>,
    /// Records of another solver on the same problems (a JSON list in the format of `suite.json`'s
    /// `results`), added to the table and the profiles.
    #[arg(long, value_name = "FILE")]
    pub peer: Vec<std::path::PathBuf>,
}

/// What `suite.json` holds.
#[derive(serde::Serialize)]
struct Report<'a> {
    configurations: &'a [Configuration],
    problems: Vec<ProblemInfo>,
    results: &'a [RunResult],
}

#[derive(serde::Serialize)]
struct ProblemInfo {
    name: String,
    source: &'static str,
    features: &'static str,
    optimum: suite::Optimum,
}

/// Runs the suite.
pub fn run(a: SuiteArgs) -> anyhow::Result<()> {
    let sizes = Sizes {
        n: a.intervals as usize,
        sweep: if a.no_sweep {
            Vec::new()
        } else {
            Sizes::full().sweep
        },
    };
    let problems: Vec<_> = suite::all(&sizes)
        .into_iter()
        .filter(|p| a.only.is_empty() || a.only.iter().any(|o| p.name.contains(o.as_str())))
        .collect();
    if problems.is_empty() {
        bail!("--only {:?} matches no problem of the suite", a.only);
    }
    let configs: Vec<Configuration> = a
        .configs
        .iter()
        .map(|n| Configuration::named(n).expect("clap checked the name"))
        .collect();
    let mut results = Vec::new();
    for c in &configs {
        for p in &problems {
            let r = suite::solve(p, c);
            println!(
                "{:<32} {:<13} {:<16} {:>4} its  J {:>14.8}  err {:>8.1e}  {:>9.2} ms{}",
                r.problem,
                r.configuration,
                r.status,
                r.iterations,
                r.objective,
                r.error,
                r.seconds * 1e3,
                if r.solved { "" } else { "  NOT SOLVED" }
            );
            results.push(r);
        }
    }
    let mut names: Vec<String> = configs.iter().map(|c| c.name.clone()).collect();
    for path in &a.peer {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading peer results `{}`", path.display()))?;
        let peer: Vec<RunResult> = serde_json::from_str(&text)
            .with_context(|| format!("`{}`: not a list of suite records", path.display()))?;
        for mut r in peer {
            if !names.contains(&r.configuration) {
                names.push(r.configuration.clone());
            }
            // Judged by this suite's known optima, whatever the peer wrote.
            if let Some(p) = problems.iter().find(|p| p.name == r.problem) {
                r.optimum = p.optimum.value;
                r.tolerance = p.optimum.tolerance;
                r.error = p.optimum.error(r.objective);
                r.solved = r.status == "Converged" && (r.error.is_nan() || r.error <= r.tolerance);
                results.push(r);
            }
        }
    }
    let dir = a.out.create()?;
    let report = Report {
        configurations: &configs,
        problems: problems
            .iter()
            .map(|p| ProblemInfo {
                name: p.name.clone(),
                source: p.source,
                features: p.features,
                optimum: p.optimum,
            })
            .collect(),
        results: &results,
    };
    let json = dir.join("suite.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing `{}`", json.display()))?;
    println!("\n{}", table(&problems, &names, &results));
    for (what, cost) in [
        ("time", (|r: &RunResult| r.seconds) as fn(&RunResult) -> f64),
        ("iterations", |r: &RunResult| r.iterations as f64),
    ] {
        let matrix: Vec<Vec<Option<f64>>> = names
            .iter()
            .map(|s| {
                problems
                    .iter()
                    .map(|p| {
                        results
                            .iter()
                            .find(|r| r.problem == p.name && &r.configuration == s && r.solved)
                            .map(cost)
                    })
                    .collect()
            })
            .collect();
        let profile = Profile::new(names.clone(), &matrix);
        let path = dir.join(format!("suite-profile-{what}.svg"));
        std::fs::write(&path, profile_svg(&profile, what))
            .with_context(|| format!("writing `{}`", path.display()))?;
        let at1: Vec<String> = (0..names.len())
            .map(|s| format!("{} {:.0} %", names[s], 100.0 * profile.rho(s, 1.0)))
            .collect();
        println!(
            "profile in {what}: best on {} -> {}",
            at1.join(", "),
            path.display()
        );
    }
    println!("wrote {}", json.display());
    let unsolved = results.iter().filter(|r| !r.solved).count();
    if unsolved > 0 {
        return Err(
            super::Failure(format!("{unsolved} of {} runs not solved", results.len())).into(),
        );
    }
    Ok(())
}

/// The Markdown table: one row per problem, iterations / time per solver.
fn table(problems: &[suite::SuiteProblem], names: &[String], results: &[RunResult]) -> String {
    let mut s = String::from("| problem | known optimum |");
    for n in names {
        let _ = write!(s, " {n}: its / ms / rel. error |");
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---|".repeat(names.len()));
    for p in problems {
        let known = p.optimum.value.map_or("-".into(), |v| format!("{v:.7}"));
        let _ = write!(s, "\n| {} | {known} |", p.name);
        for n in names {
            match results
                .iter()
                .find(|r| r.problem == p.name && &r.configuration == n)
            {
                Some(r) if r.solved => {
                    let _ = write!(
                        s,
                        " {} / {:.1} / {:.0e} |",
                        r.iterations,
                        r.seconds * 1e3,
                        r.error
                    );
                }
                Some(r) => {
                    let _ = write!(s, " {} ({} its) |", r.status, r.iterations);
                }
                None => s.push_str(" - |"),
            }
        }
    }
    s
}

/// The profile as an SVG: `ρ_s(τ)` against `log2 τ`, one step line per solver.
fn profile_svg(p: &Profile, what: &str) -> String {
    let (w, h, m) = (640.0, 400.0, 50.0);
    let tau_max = p
        .ratios
        .iter()
        .flatten()
        .fold(2.0f64, |a, &r| a.max(r))
        .log2()
        .ceil()
        .max(1.0);
    let x = |t: f64| m + (w - 2.0 * m) * t.log2() / tau_max;
    let y = |rho: f64| h - m - (h - 2.0 * m) * rho;
    let colors = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
    ];
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"20\" text-anchor=\"middle\">Performance profile ({what}, {} problems)</text>\n\
         <line x1=\"{m}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n\
         <line x1=\"{m}\" y1=\"{m}\" x2=\"{m}\" y2=\"{}\" stroke=\"black\"/>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">log2 τ (ratio to the best)</text>\n\
         <text x=\"15\" y=\"{}\" transform=\"rotate(-90 15 {})\" text-anchor=\"middle\">fraction solved ρ(τ)</text>\n",
        w / 2.0,
        p.problems,
        h - m,
        w - m,
        h - m,
        h - m,
        w / 2.0,
        h - 12.0,
        h / 2.0,
        h / 2.0
    );
    for k in 0..=tau_max as usize {
        let xv = x(2f64.powi(k as i32));
        let _ = writeln!(
            s,
            "<text x=\"{xv}\" y=\"{}\" text-anchor=\"middle\">{k}</text>",
            h - m + 15.0
        );
    }
    for k in 0..=4 {
        let r = k as f64 / 4.0;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{r}</text>",
            m - 5.0,
            y(r) + 4.0
        );
    }
    for (i, name) in p.solvers.iter().enumerate() {
        let c = colors[i % colors.len()];
        let mut pts = format!("{},{}", x(1.0), y(0.0));
        let mut rho = 0.0;
        for &r in &p.ratios[i] {
            let xv = x(r.max(1.0));
            let _ = write!(pts, " {xv},{} ", y(rho));
            rho += 1.0 / p.problems as f64;
            let _ = write!(pts, "{xv},{}", y(rho));
        }
        let _ = write!(pts, " {},{}", w - m, y(rho));
        let _ = writeln!(
            s,
            "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"2\" points=\"{pts}\"/>\n\
             <text x=\"{}\" y=\"{}\" fill=\"{c}\">{name}</text>",
            w - m - 120.0,
            m + 15.0 * (i as f64 + 1.0)
        );
    }
    s.push_str("</svg>\n");
    s
}
