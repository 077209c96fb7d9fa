//! `stride batch`: solves many scenarios (a folder of scenario JSON files, a JSONL file with one
//! scenario per line, or a generated family) on all cores, one result folder each, and prints a
//! summary table. `stride generate` writes a generated family as JSONL.
//!
//! A case is finished once its `record.json` exists: it is written last, through a temporary file
//! renamed into place, so an interrupted batch resumes where it stopped and never takes a half-written
//! case for a finished one. `--shard K/N` keeps every N-th case (from the K-th) for array jobs.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use robotics::locomotion::batch::{BatchSummary, CaseRecord, Shard, solve_scenario};
use robotics::locomotion::family::FamilySpec;
use robotics::locomotion::{LocomotionSettings, Scenario, report};
use robotics::occupancy::ShippedMixtures;

use super::options::{LimitArgs, PlanArgs};
use super::output::{Inputs, write_file};

/// The file that marks a finished case (written last, atomically).
pub const RECORD_FILE: &str = "record.json";

/// Arguments of `stride batch`.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// A folder of scenario JSON files or a JSONL file (one scenario per line).
    #[arg(required_unless_present = "generate", conflicts_with = "generate")]
    pub input: Option<PathBuf>,
    /// Solve a generated family instead, `KIND:COUNT` (walk:100, stairs:50).
    #[arg(long, value_name = "KIND:COUNT")]
    pub generate: Option<String>,
    /// Seed of the generated family.
    #[arg(long, default_value_t = 1, requires = "generate")]
    pub seed: u64,
    /// Output folder: one folder per case, and the summary.
    #[arg(long)]
    pub out: PathBuf,
    /// Solves at once (default: the machine's cores). With more than one, each solve runs on one
    /// thread.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Solve only part K of N of the set (1-based), for array jobs.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Solve again the finished cases that did not converge.
    #[arg(long)]
    pub retry_failed: bool,
    /// Control formulation: wrench or forces.
    #[arg(long, default_value = "wrench")]
    pub control: String,
    /// Drop the occupancy term (by default the built-in robots' shipped mixtures are used).
    #[arg(long)]
    pub no_occupancy: bool,
    /// Size, time and iteration limits of each solve.
    #[command(flatten)]
    pub limits: LimitArgs,
    /// The plan's kinematic terms.
    #[command(flatten)]
    pub plan: PlanArgs,
}

/// Arguments of `stride generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The family, `KIND:COUNT` (walk:100, stairs:50).
    pub family: String,
    /// Seed of the draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The JSONL file to write (one scenario per line).
    #[arg(long)]
    pub out: PathBuf,
}

/// One case of a batch: its identifier (the result folder's name) and its scenario, or the error of
/// an input that could not be read.
pub struct Case {
    /// Folder name.
    pub id: String,
    /// The scenario, or why there is none.
    pub scenario: Result<Scenario, String>,
}

/// Runs `stride generate`.
pub fn run_generate(args: GenerateArgs) -> anyhow::Result<()> {
    let spec: FamilySpec = args.family.parse()?;
    let lib = spec.generate(args.seed)?;
    let mut text = String::new();
    for s in &lib {
        text.push_str(&serde_json::to_string(s)?);
        text.push('\n');
    }
    write_file(&args.out, text.as_bytes(), &Inputs::new([]))?;
    println!("wrote {} scenarios to {}", lib.len(), args.out.display());
    Ok(())
}

/// Reads the cases of `input`: the `*.json` files of a folder (by name) or the lines of a JSONL file.
/// A case that does not parse is kept with its error (it is reported, the others are solved).
pub fn read_cases(input: &Path) -> anyhow::Result<Vec<Case>> {
    let parse = |text: &str| Scenario::from_json(text).map_err(|e| e.to_string());
    if input.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(input)
            .with_context(|| format!("reading the folder `{}`", input.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .collect();
        files.sort();
        return Ok(files
            .iter()
            .map(|f| Case {
                id: f
                    .file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
                scenario: std::fs::read_to_string(f)
                    .map_err(|e| e.to_string())
                    .and_then(|t| parse(&t))
                    .map_err(|e| format!("{}: {e}", f.display())),
            })
            .collect());
    }
    let text =
        std::fs::read_to_string(input).with_context(|| format!("reading `{}`", input.display()))?;
    Ok(text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let scenario = parse(l).map_err(|e| format!("{} line {}: {e}", input.display(), i + 1));
            let name = scenario.as_ref().map_or("invalid", |s| s.name.as_str());
            Case {
                id: format!("{:05}-{}", i + 1, sanitize(name)),
                scenario,
            }
        })
        .collect())
}

/// A name fit for a folder: letters, digits, `-`, `_` and `.` kept, anything else `_`.
fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The record of a finished case in `dir`, if there is one that reads.
fn finished(dir: &Path) -> Option<CaseRecord> {
    let text = std::fs::read_to_string(dir.join(RECORD_FILE)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Runs `stride batch`.
pub fn run(args: BatchArgs) -> anyhow::Result<()> {
    let shard: Shard = match &args.shard {
        Some(s) => s.parse()?,
        None => Shard::ALL,
    };
    let mut settings = LocomotionSettings {
        control: args.control.parse().map_err(anyhow::Error::msg)?,
        occupancy: !args.no_occupancy,
        ..LocomotionSettings::default()
    };
    args.limits.apply(&mut settings.limits, &mut settings.sqp)?;
    args.plan.apply(&mut settings)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!("--jobs 0: at least one job");
    }
    if jobs > 1 {
        // The solves already fill the cores; a helper thread each would only compete.
        settings.sqp.parallel_evaluation = false;
        settings.sqp.qp.parallel = false;
    }
    let (cases, inputs) = match (&args.input, &args.generate) {
        (Some(input), _) => (read_cases(input)?, Inputs::new([input.as_path()])),
        (None, Some(family)) => {
            let spec: FamilySpec = family.parse()?;
            let cases = spec
                .generate(args.seed)?
                .into_iter()
                .map(|s| Case {
                    id: sanitize(&s.name),
                    scenario: Ok(s),
                })
                .collect();
            (cases, Inputs::new([]))
        }
        (None, None) => bail!("give a scenario folder or JSONL file, or --generate KIND:COUNT"),
    };
    let mut ids = std::collections::BTreeSet::new();
    if let Some(dup) = cases.iter().find(|c| !ids.insert(c.id.as_str())) {
        bail!(
            "two cases share the result folder `{}`: rename one of the files",
            dup.id
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating `{}`", args.out.display()))?;
    let mine: Vec<&Case> = cases
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.contains(*i))
        .map(|(_, c)| c)
        .collect();
    // Finished cases are read back, not solved again.
    let mut done: Vec<CaseRecord> = Vec::new();
    let mut todo: Vec<&Case> = Vec::new();
    for c in mine {
        match finished(&args.out.join(&c.id)) {
            Some(r) if r.converged || !args.retry_failed => done.push(r),
            _ => todo.push(c),
        }
    }
    println!(
        "stride batch: {} cases{}, {} finished earlier, {} to solve on {jobs} job(s)",
        done.len() + todo.len(),
        if shard == Shard::ALL {
            String::new()
        } else {
            format!(
                " (shard {}/{} of {})",
                shard.index,
                shard.count,
                cases.len()
            )
        },
        done.len(),
        todo.len()
    );
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(ProgressStyle::with_template(
        "{bar:30} {pos}/{len} solved, {msg} [{elapsed}, eta {eta}]",
    )?);
    let failures = Mutex::new(0usize);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker threads")?;
    let start = std::time::Instant::now();
    let solved: Vec<anyhow::Result<CaseRecord>> = pool.install(|| {
        todo.par_iter()
            .map(|c| {
                let r = solve_case(c, &settings, args.plan.shipped(), &args.out, &inputs);
                if !r.as_ref().is_ok_and(|r| r.converged) {
                    let mut f = failures.lock().unwrap_or_else(|e| e.into_inner());
                    *f += 1;
                    bar.set_message(format!("{f} failed"));
                }
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let mut records = done;
    for r in solved {
        records.push(r?);
    }
    records.sort_by(|a, b| a.id.cmp(&b.id));
    let summary = BatchSummary::new(&records);
    let mut out = std::io::stdout().lock();
    summary.write_table(&mut out)?;
    writeln!(
        out,
        "solved {} case(s) in {wall:.2} s wall time on {jobs} job(s)",
        todo.len()
    )?;
    let name = if shard == Shard::ALL {
        "summary.json".to_string()
    } else {
        format!("summary.shard-{}-of-{}.json", shard.index, shard.count)
    };
    write_file(
        &args.out.join(&name),
        serde_json::to_string_pretty(&serde_json::json!({
            "summary": summary,
            "cases": records,
        }))?
        .as_bytes(),
        &inputs,
    )?;
    writeln!(out, "wrote {}", args.out.join(&name).display())?;
    if !summary.all_converged() {
        return Err(super::Failure(format!(
            "{} of {} case(s) did not converge (listed above)",
            summary.failed.len(),
            summary.cases
        ))
        .into());
    }
    Ok(())
}

/// Solves one case and writes its folder: `solution.json`, `trajectory.csv` (converged or not),
/// then `record.json` last.
fn solve_case(
    case: &Case,
    settings: &LocomotionSettings,
    shipped: ShippedMixtures,
    out: &Path,
    inputs: &Inputs,
) -> anyhow::Result<CaseRecord> {
    let dir = out.join(&case.id);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating `{}`", dir.display()))?;
    let record = match &case.scenario {
        Err(e) => CaseRecord::error(&case.id, "", "", e),
        Ok(s) => match solve_scenario(s, settings, shipped) {
            Err(e) => CaseRecord::error(&case.id, &s.name, &s.robot.name, &e),
            Ok((problem, sol)) => {
                write_file(
                    &dir.join("solution.json"),
                    serde_json::to_string(&sol)?.as_bytes(),
                    inputs,
                )?;
                let mut csv = Vec::new();
                report::write_csv(&problem, &sol, &mut csv)?;
                write_file(&dir.join("trajectory.csv"), &csv, inputs)?;
                CaseRecord::solved(&case.id, &problem, &sol)
            }
        },
    };
    write_file(
        &dir.join(RECORD_FILE),
        serde_json::to_string_pretty(&record)?.as_bytes(),
        inputs,
    )?;
    Ok(record)
}
