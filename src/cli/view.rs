//! `stride view DIR`: writes the motion page (`motion.html`, see [`stride::view`]) of a folder of
//! `stride solve` results; `stride solve --whole-body` writes the same page itself.
//!
//! The folder needs `problem.json` and `solution.json` (or their `.failed` versions of a solve that
//! did not converge). With `wholebody.json` the page shows the robot and the swing paths; the robot's
//! model is the built-in one of the plan's class, or the `--urdf` given (the one the solve used: its
//! joint count and names are checked against the file). Without `wholebody.json` (a solve without
//! `--whole-body`, or one written before the whole-body stage existed) the page shows the contacts,
//! the CoM and the forces, and says so.
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use robotics::locomotion::{LocomotionSolution, ResolvedProblem};
use robotics::model::RobotModel;
use robotics::wholebody::report::TrackingReport;
use serde::Deserialize;
use stride::view::{PAGE_NAME, RobotMotion, Scene, SceneSettings, write_page};

use super::options::RobotArgs;
use super::output::{Inputs, failed_name, write_file};

/// Arguments of `stride view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// A folder of `stride solve` results.
    pub dir: PathBuf,
    /// The robot of `wholebody.json`, when it is not the built-in robot of the plan's class.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Where to write the page (default: DIR/motion.html).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What the page needs of `wholebody.json` (format `stride whole-body motion 1`).
#[derive(Debug, Deserialize)]
struct StoredMotion {
    robot: String,
    nq: usize,
    #[serde(default)]
    joints: Vec<StoredJoint>,
    times: Vec<f64>,
    configurations: Vec<Vec<f64>>,
    /// Read as a [`TrackingReport`] where it is one (an older file's may lack fields: then the
    /// page has no verdict).
    #[serde(default)]
    report: Option<serde_json::Value>,
}

#[derive(Debug, Deserialize)]
struct StoredJoint {
    name: String,
}

/// Runs the subcommand.
pub fn run(args: ViewArgs) -> anyhow::Result<()> {
    let dir = &args.dir;
    anyhow::ensure!(
        dir.is_dir(),
        "`{}` is not a folder of results",
        dir.display()
    );
    // A failed solve writes its files as NAME.failed.EXT: read those when the others are absent.
    let (problem_path, solution_path) = if dir.join("solution.json").is_file()
        || !dir.join(failed_name("solution.json")).is_file()
    {
        (dir.join("problem.json"), dir.join("solution.json"))
    } else {
        (
            dir.join(failed_name("problem.json")),
            dir.join(failed_name("solution.json")),
        )
    };
    for p in [&solution_path, &problem_path] {
        if !p.is_file() {
            bail!(
                "`{}` is absent: `stride view` needs the problem.json and solution.json that `stride solve` writes",
                p.display()
            );
        }
    }
    let problem = ResolvedProblem::from_json(&read(&problem_path)?)
        .with_context(|| format!("reading the problem `{}`", problem_path.display()))?;
    let solution: LocomotionSolution = serde_json::from_str(&read(&solution_path)?)
        .with_context(|| format!("reading the solution `{}`", solution_path.display()))?;
    let motion_path = dir.join("wholebody.json");
    let stored = if motion_path.is_file() {
        let m: StoredMotion = serde_json::from_str(&read(&motion_path)?).with_context(|| {
            format!(
                "reading the whole-body motion `{}` (fields robot, nq, times, configurations)",
                motion_path.display()
            )
        })?;
        Some(m)
    } else {
        None
    };
    let model = match &stored {
        Some(m) => Some(model_of(&args.robot, &problem, m, &motion_path)?),
        None => None,
    };
    let report: Option<TrackingReport> = stored
        .as_ref()
        .and_then(|m| m.report.clone())
        .and_then(|r| serde_json::from_value(r).ok());
    let motion = match (&stored, &model) {
        (Some(m), Some(model)) => Some(RobotMotion {
            model,
            times: &m.times,
            configurations: &m.configurations,
            report: report.as_ref(),
        }),
        _ => None,
    };
    let out = args.out.clone().unwrap_or_else(|| dir.join(PAGE_NAME));
    let inputs = Inputs::new(
        [
            Some(problem_path.as_path()),
            Some(solution_path.as_path()),
            Some(motion_path.as_path()),
            args.robot.urdf.as_deref(),
            args.robot.srdf.as_deref(),
        ]
        .into_iter()
        .flatten(),
    );
    let (bytes, scene) = write_motion_page(&out, &problem, &solution, motion, &inputs)?;
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "wrote {} ({:.2} MB, {} frames{})",
        out.display(),
        bytes as f64 / 1e6,
        scene.frame_count(),
        if scene.notes.is_empty() {
            String::new()
        } else {
            format!("; {}", scene.notes.join("; "))
        }
    )?;
    Ok(())
}

/// Builds the scene and writes its page to `path`; returns the page's size in bytes and the scene.
///
/// # Errors
/// When the scene cannot be built (see [`Scene::new`]) or the file cannot be written.
pub fn write_motion_page(
    path: &Path,
    problem: &ResolvedProblem,
    solution: &LocomotionSolution,
    motion: Option<RobotMotion<'_>>,
    inputs: &Inputs,
) -> anyhow::Result<(usize, Scene)> {
    let scene = Scene::new(problem, solution, motion, &SceneSettings::default())
        .with_context(|| format!("the scene of `{}`", path.display()))?;
    let page = write_page(&scene)?;
    write_file(path, page.as_bytes(), inputs)?;
    Ok((page.len(), scene))
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading `{}`", path.display()))
}

/// The model the stored motion is of: `--urdf`'s, or the built-in of the plan's class; checked
/// against the file's joint count and names.
fn model_of(
    robot: &RobotArgs,
    problem: &ResolvedProblem,
    stored: &StoredMotion,
    path: &Path,
) -> anyhow::Result<RobotModel> {
    let hint = "give the --urdf (with --srdf and --package-root) the solve used";
    let class = robot.robot.as_deref().unwrap_or(&problem.robot.name);
    let model = robot.kinematic_model(class)?.with_context(|| {
        format!(
            "`{}` is a motion of robot `{}`, and the class `{class}` has no built-in model: {hint}",
            path.display(),
            stored.robot
        )
    })?;
    if model.name != stored.robot {
        bail!(
            "`{}`: field `robot` = `{}`, but the model is `{}`: {hint}",
            path.display(),
            stored.robot,
            model.name
        );
    }
    let names: Vec<&str> = model
        .joints
        .iter()
        .filter(|j| j.kind.nq() == 1)
        .map(|j| j.name.as_str())
        .collect();
    let stored_names: Vec<&str> = stored.joints.iter().map(|j| j.name.as_str()).collect();
    if model.nq != stored.nq || (!stored_names.is_empty() && stored_names != names) {
        bail!(
            "`{}`: field `nq` = {} (robot `{}`, {} joints), but the model `{}` has nq = {} ({} joints): {hint}",
            path.display(),
            stored.nq,
            stored.robot,
            stored_names.len(),
            model.name,
            model.nq,
            names.len()
        );
    }
    if let Some((i, q)) = stored
        .configurations
        .iter()
        .enumerate()
        .find(|(_, q)| q.len() != model.nq)
    {
        bail!(
            "`{}`: field `configurations[{i}]` has {} values, the robot's nq is {}",
            path.display(),
            q.len(),
            model.nq
        );
    }
    Ok(model)
}
