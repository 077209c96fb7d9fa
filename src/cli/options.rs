//! Option groups shared by several subcommands (flattened into their `Args` with
//! `#[command(flatten)]`), each with the code that turns it into what the libraries take.
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use robotics::locomotion::{BUILTIN_SCENARIOS, RobotSpec, Scenario};
use robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};

/// The robot: a built-in class, or a URDF (with its SRDF).
#[derive(Debug, Clone, Default, Args)]
pub struct RobotArgs {
    /// Built-in robot class: hrp2 or talos (default: the scenario's own). With `--urdf`, for the
    /// locomotion commands, the class whose sole size and (height-scaled) kinematic box the URDF
    /// robot takes.
    #[arg(long)]
    pub robot: Option<String>,
    /// Build the robot from a URDF file: mass and CoM height above the soles at the reference
    /// posture (SRDF `half_sitting`, else the neutral configuration) come from the model.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// SRDF of the `--urdf` robot (reference postures, disabled collision pairs).
    #[arg(long, requires = "urdf")]
    pub srdf: Option<PathBuf>,
    /// Package root for `package://` URIs of the URDF (repeatable; the URDF's ancestor folders are
    /// tried after these).
    #[arg(long = "package-root", requires = "urdf")]
    pub package_roots: Vec<PathBuf>,
}

impl RobotArgs {
    /// The centroidal description for the locomotion commands: the URDF's (class `--robot`, default
    /// talos), a built-in class, or `None` for the scenario's own.
    pub fn spec(&self) -> anyhow::Result<Option<RobotSpec>> {
        let class = self.robot.as_deref().map(RobotSpec::builtin).transpose()?;
        Ok(match &self.urdf {
            Some(path) => Some(RobotSpec::from_urdf_file(
                path,
                self.srdf.as_deref(),
                &self.package_roots,
                &class.unwrap_or_else(RobotSpec::talos),
            )?),
            None => class,
        })
    }

    /// The kinematic model for the model commands (`inspect`, `learn`): the URDF's (with its SRDF)
    /// or a built-in's, with the standard frame aliases added. One of the two must be given.
    pub fn model(&self, root: RootJoint) -> anyhow::Result<RobotModel> {
        let mut model = match (&self.urdf, &self.robot) {
            (Some(_), Some(_)) => bail!("give --urdf FILE or --robot hrp2|talos, not both"),
            (Some(urdf), None) => {
                let resolver = PackageResolver::new(self.package_roots.iter().cloned());
                let mut m = RobotModel::from_urdf_file(urdf, &resolver, root)?;
                if let Some(srdf) = &self.srdf {
                    m.apply_srdf(&Srdf::from_file(srdf)?)?;
                }
                m
            }
            (None, Some(name)) => RobotModel::builtin(
                name.parse::<HumanoidPreset>()
                    .with_context(|| format!("--robot {name}: not a built-in robot"))?,
            )?,
            (None, None) => bail!("give --urdf FILE or --robot hrp2|talos"),
        };
        model.add_standard_frame_aliases();
        Ok(model)
    }
}

/// The scenario of the locomotion commands and the settings that modify it.
#[derive(Debug, Clone, Default, Args)]
pub struct ScenarioArgs {
    /// A bundled scenario (walk, long-steps, stairs-10cm, stairs-handrail-15cm) or a scenario JSON
    /// file (default: the command's own).
    pub scenario: Option<String>,
    /// Friction coefficient of the floor and treads (bundled scenarios only).
    #[arg(long)]
    pub mu: Option<f64>,
    /// Shooting intervals per second of motion.
    #[arg(long)]
    pub intervals_per_second: Option<f64>,
}

impl ScenarioArgs {
    /// The scenario named (`default` when none is), on `robot` where given.
    pub fn load(&self, default: &str, robot: Option<RobotSpec>) -> anyhow::Result<Scenario> {
        let name = self.scenario.as_deref().unwrap_or(default);
        let mut s = load_scenario(name, robot, self.mu)?;
        if let Some(n) = self.intervals_per_second {
            s.intervals_per_second = n;
        }
        Ok(s)
    }
}

/// Loads a bundled scenario by name, or a scenario JSON file.
pub fn load_scenario(
    name: &str,
    robot: Option<RobotSpec>,
    mu: Option<f64>,
) -> anyhow::Result<Scenario> {
    if BUILTIN_SCENARIOS.contains(&name) {
        let robot_or = |r: Option<RobotSpec>, d: fn() -> RobotSpec| r.unwrap_or_else(d);
        let mu = mu.unwrap_or(0.7);
        return Ok(match name {
            "stairs-10cm" => Scenario::stairs_10cm(robot_or(robot, RobotSpec::hrp2), mu)?,
            "stairs-handrail-15cm" => {
                Scenario::stairs_handrail_15cm(robot_or(robot, RobotSpec::talos), mu)?
            }
            _ => Scenario::builtin(name, robot)?,
        });
    }
    let text = std::fs::read_to_string(name)
        .with_context(|| format!("reading scenario `{name}` (not a bundled name either)"))?;
    let mut s = Scenario::from_json(&text)?;
    if let Some(r) = robot {
        s.robot = r;
    }
    Ok(s)
}

/// How many threads the solves use.
#[derive(Debug, Clone, Copy, Default, Args)]
pub struct ThreadArgs {
    /// Run on one thread: the transcription's evaluation and the QP solves (by default both are
    /// split over two where the machine has two cores; on a busy machine the QP's share stays on
    /// the calling thread).
    #[arg(long)]
    pub single_thread: bool,
}

impl ThreadArgs {
    /// Sets the thread switches of `sqp`.
    pub fn apply(self, sqp: &mut ocp::SqpSettings) {
        sqp.parallel_evaluation = !self.single_thread;
        sqp.qp.parallel = !self.single_thread;
    }
}

/// Where a command writes its results.
#[derive(Debug, Clone, Args)]
pub struct OutArgs {
    /// Output directory (created if absent).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

impl OutArgs {
    /// Creates the output directory.
    pub fn create(&self) -> anyhow::Result<&std::path::Path> {
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating `{}`", self.out.display()))?;
        Ok(&self.out)
    }
}
