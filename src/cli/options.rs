//! Option groups shared by several subcommands (flattened into their `Args` with
//! `#[command(flatten)]`), each with the code that turns it into what the libraries take.
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use std::io::Write;

use robotics::contact::FootSize;
use robotics::locomotion::{
    BUILTIN_SCENARIOS, LocomotionSettings, Mixtures, OccupancyCostKind, RobotSpec, Scenario,
    mixtures_from_model,
};
use robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};
use robotics::occupancy::{OccupancyModel, ShippedMixtures};
use robotics::wholebody::{MomentumTask, WholeBodySettings};

/// The robot: a built-in class, or a URDF (with its SRDF).
#[derive(Debug, Clone, Default, Args)]
pub struct RobotArgs {
    /// Built-in robot class: hrp2 or talos (default: the scenario's own). With `--urdf`, for the
    /// locomotion commands, the class whose sole size the URDF robot takes (its kinematic box comes
    /// from its own legs).
    #[arg(long)]
    pub robot: Option<String>,
    /// Build the robot from a URDF file: mass, CoM height above the soles at the reference posture
    /// (SRDF `half_sitting`, else the neutral configuration), straight-leg height and kinematic box
    /// come from the model. Collision meshes are optional (a warning names those missing; collision
    /// checks leave them out).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// SRDF of the `--urdf` robot (reference postures, disabled collision pairs; entries for joints
    /// the URDF lacks are skipped with a warning).
    #[arg(long, requires = "urdf")]
    pub srdf: Option<PathBuf>,
    /// Package root for `package://` URIs of the URDF (repeatable; the URDF's ancestor folders are
    /// searched after these). Mesh paths resolve inside the roots only.
    #[arg(long = "package-root", requires = "urdf")]
    pub package_roots: Vec<PathBuf>,
    /// The robot's contact frames and sole size.
    #[command(flatten)]
    pub contacts: ContactArgs,
}

/// Contact frames and sole size of a robot whose URDF names them otherwise.
#[derive(Debug, Clone, Default, Args)]
pub struct ContactArgs {
    /// Frame (URDF link) of the left sole, when the URDF has no `left_foot` frame nor a sole link
    /// the standard aliases know (`left_sole_link`, `l_sole`, `LLEG_LINK5`).
    #[arg(long, value_name = "FRAME", requires = "urdf")]
    pub left_foot: Option<String>,
    /// Frame of the right sole (see `--left-foot`).
    #[arg(long, value_name = "FRAME", requires = "urdf")]
    pub right_foot: Option<String>,
    /// Frame of the left hand (`left_hand` contacts).
    #[arg(long, value_name = "FRAME", requires = "urdf")]
    pub left_hand: Option<String>,
    /// Frame of the right hand (`right_hand` contacts).
    #[arg(long, value_name = "FRAME", requires = "urdf")]
    pub right_hand: Option<String>,
    /// Sole size `LENGTH,WIDTH` in metres (default: the robot class's, TALOS 0.21,0.13).
    #[arg(long, value_name = "LENGTH,WIDTH", value_delimiter = ',')]
    pub foot_size: Option<Vec<f64>>,
}

impl ContactArgs {
    /// Adds the named contact frames (`left_foot` at `--left-foot FRAME`, ...) to `model`.
    fn add_frames(&self, model: &mut RobotModel) -> anyhow::Result<()> {
        let frames = [
            ("left_foot", &self.left_foot),
            ("right_foot", &self.right_foot),
            ("left_hand", &self.left_hand),
            ("right_hand", &self.right_hand),
        ];
        for (alias, frame) in frames {
            let Some(frame) = frame else { continue };
            if model.frame_id(alias).is_ok() {
                bail!(
                    "--{}: the URDF has a frame `{alias}` already",
                    alias.replace('_', "-")
                );
            }
            model
                .add_frame(alias, frame, robotics::model::Placement::identity())
                .with_context(|| {
                    format!(
                        "--{} {frame}: not a frame of the URDF",
                        alias.replace('_', "-")
                    )
                })?;
        }
        Ok(())
    }

    /// The sole size of `--foot-size`, checked.
    pub fn foot_size(&self) -> anyhow::Result<Option<FootSize>> {
        let Some(v) = &self.foot_size else {
            return Ok(None);
        };
        match v.as_slice() {
            &[length, width]
                if length.is_finite() && width.is_finite() && length > 0.0 && width > 0.0 =>
            {
                Ok(Some(FootSize { length, width }))
            }
            _ => bail!("--foot-size wants LENGTH,WIDTH, two lengths > 0 in metres, got {v:?}"),
        }
    }
}

/// Prints the warnings of a robot's loading on stderr.
fn print_warnings(model: &RobotModel) {
    let mut err = std::io::stderr().lock();
    for w in &model.warnings {
        let _ = writeln!(err, "warning: {w}");
    }
}

impl RobotArgs {
    /// The centroidal description for the locomotion commands: the URDF's (class `--robot`, default
    /// talos), a built-in class, or `None` for the scenario's own; `--foot-size` replaces the sole.
    pub fn spec(&self) -> anyhow::Result<Option<RobotSpec>> {
        let class = self.robot.as_deref().map(RobotSpec::builtin).transpose()?;
        let mut spec = match &self.urdf {
            Some(path) => {
                let model = self.load_urdf(path, RootJoint::FreeFlyer)?;
                Some(
                    RobotSpec::from_model(&model, &class.unwrap_or_else(RobotSpec::talos))
                        .with_context(|| {
                            format!(
                                "--urdf {} (name the soles with --left-foot FRAME --right-foot FRAME)",
                                path.display()
                            )
                        })?,
                )
            }
            None => class,
        };
        if let Some(foot) = self.contacts.foot_size()? {
            match &mut spec {
                Some(s) => s.foot = foot,
                None => {
                    bail!("--foot-size needs --robot or --urdf (the robot whose soles it sizes)")
                }
            }
        }
        Ok(spec)
    }

    /// A URDF robot with its SRDF and the contact frames of the command line; its warnings are
    /// printed.
    fn load_urdf(&self, urdf: &std::path::Path, root: RootJoint) -> anyhow::Result<RobotModel> {
        let resolver = PackageResolver::new(self.package_roots.iter().cloned());
        let mut m = RobotModel::from_urdf_file(urdf, &resolver, root)?;
        if let Some(srdf) = &self.srdf {
            m.apply_srdf(&Srdf::from_file(srdf)?)?;
        }
        self.contacts.add_frames(&mut m)?;
        print_warnings(&m);
        Ok(m)
    }

    /// The kinematic model of a locomotion run's robot, for its posture report: the URDF's (with its
    /// SRDF) when given, else the built-in model named `name`; `None` for a robot of another name.
    pub fn kinematic_model(&self, name: &str) -> anyhow::Result<Option<RobotModel>> {
        Ok(match &self.urdf {
            Some(urdf) => {
                // As `load_urdf`, without printing its warnings a second time.
                let resolver = PackageResolver::new(self.package_roots.iter().cloned());
                let mut m = RobotModel::from_urdf_file(urdf, &resolver, RootJoint::FreeFlyer)?;
                if let Some(srdf) = &self.srdf {
                    m.apply_srdf(&Srdf::from_file(srdf)?)?;
                }
                self.contacts.add_frames(&mut m)?;
                Some(m)
            }
            None => name
                .parse::<HumanoidPreset>()
                .ok()
                .map(RobotModel::builtin)
                .transpose()?,
        })
    }

    /// The kinematic model for the model commands (`inspect`, `learn`): the URDF's (with its SRDF)
    /// or a built-in's, with the standard frame aliases added. One of the two must be given.
    pub fn model(&self, root: RootJoint) -> anyhow::Result<RobotModel> {
        let mut model = match (&self.urdf, &self.robot) {
            (Some(_), Some(_)) => bail!("give --urdf FILE or --robot hrp2|talos, not both"),
            (Some(urdf), None) => self.load_urdf(urdf, root)?,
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

/// How a plan treats the robot's kinematics: the defaults (stance-conditioned mixtures, the
/// occupancy barrier, the nominal-height term) or, one flag away, the thesis's variant.
#[derive(Debug, Clone, Default, Args)]
pub struct PlanArgs {
    /// The thesis's variant (§4.3, eq. 4.20): the built-in robots' mixtures learned by uniform
    /// sampling, the -Σ log p_i(c) occupancy term, no nominal-height term.
    #[arg(long)]
    pub thesis: bool,
    /// The occupancy term: `barrier` (zero inside the region holding --barrier-mass of each
    /// mixture, the default) or `log-density` (the thesis's -Σ log p_i(c)).
    #[arg(long, value_parser = ["barrier", "log-density"])]
    pub occupancy_cost: Option<String>,
    /// Probability mass of the barrier's region (default 0.8).
    #[arg(long)]
    pub barrier_mass: Option<f64>,
    /// Weight of the nominal-height term Σ_f (z_f(c) - com_height)² over the stance feet (0: off).
    #[arg(long)]
    pub height_weight: Option<f64>,
}

impl PlanArgs {
    /// Which of a built-in robot's shipped mixtures the plan uses.
    pub fn shipped(&self) -> ShippedMixtures {
        if self.thesis {
            ShippedMixtures::Uniform
        } else {
            ShippedMixtures::Stance
        }
    }

    /// The shipped mixtures of the built-in robot `name` (none for another robot).
    pub fn builtin_mixtures(&self, name: &str) -> Option<Mixtures> {
        OccupancyModel::builtin_variant(name, self.shipped())
            .ok()
            .map(|m| mixtures_from_model(&m))
    }

    /// Writes the options into `settings`.
    pub fn apply(&self, settings: &mut LocomotionSettings) -> anyhow::Result<()> {
        if self.thesis {
            settings.occupancy_cost = OccupancyCostKind::LogDensity;
            settings.w_height = 0.0;
        }
        match self.occupancy_cost.as_deref() {
            Some("log-density") => settings.occupancy_cost = OccupancyCostKind::LogDensity,
            Some(_) => settings.occupancy_cost = OccupancyCostKind::default(),
            None => {}
        }
        if let Some(m) = self.barrier_mass {
            match &mut settings.occupancy_cost {
                OccupancyCostKind::Barrier { mass, .. } => *mass = m,
                OccupancyCostKind::LogDensity => {
                    bail!("--barrier-mass {m}: the occupancy term is not the barrier")
                }
            }
        }
        if let Some(w) = self.height_weight {
            settings.w_height = w;
        }
        Ok(())
    }
}

/// The whole-body stage after a centroidal solve (`stride solve --whole-body`).
#[derive(Debug, Clone, Args)]
pub struct WholeBodyArgs {
    /// Also compute the whole-body motion (second-order hierarchical inverse kinematics tracking the
    /// plan) and write wholebody.csv, wholebody.json and wholebody.svg.
    #[arg(long)]
    pub whole_body: bool,
    /// Control rate of the whole-body motion (Hz).
    #[arg(long, default_value_t = 200.0, requires = "whole_body")]
    pub ik_rate: f64,
    /// Height of a foot swing above the higher of its two surfaces (m).
    #[arg(long, default_value_t = 0.05, requires = "whole_body")]
    pub clearance: f64,
    /// Also track the plan's angular momentum (level 2, through A_g) with this weight, relative to
    /// the CoM task's (the plans' momentum is often more than the robot makes upright: around 0.01
    /// it helps without costing CoM tracking; 0.1 or more trades the CoM for it).
    #[arg(long, requires = "whole_body")]
    pub track_angular_momentum: Option<f64>,
    /// Check self-collision at every N-th sample (0: not at all).
    #[arg(long, default_value_t = 1, requires = "whole_body")]
    pub collision_stride: usize,
}

impl WholeBodyArgs {
    /// The settings these options give.
    pub fn settings(&self) -> WholeBodySettings {
        let mut s = WholeBodySettings {
            rate: self.ik_rate,
            angular_momentum: self.track_angular_momentum.map(|weight| MomentumTask {
                weight,
                damping: 10.0,
            }),
            ..WholeBodySettings::default()
        };
        s.swings.surface_clearance = self.clearance;
        s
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
    /// The scenario file, when the scenario is not a bundled name.
    pub fn file(&self) -> Option<&std::path::Path> {
        self.scenario
            .as_deref()
            .filter(|s| !BUILTIN_SCENARIOS.contains(s))
            .map(std::path::Path::new)
    }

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
        return Ok(Scenario::builtin_with_friction(name, robot, mu)?);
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

/// Limits of a solve: the sizes derived from the input (checked before anything is allocated), time
/// and iterations.
#[derive(Debug, Clone, Default, Args)]
pub struct LimitArgs {
    /// Raise (or lower) a size limit, `NAME=VALUE` (repeatable). Names: max_intervals,
    /// max_substeps, max_rk4_steps, max_variables, max_rows, max_entries (the OCP), max_samples,
    /// max_kl_samples, max_components, max_restarts (`stride learn`). An input that exceeds a limit
    /// is an error naming the field and the limit.
    #[arg(long = "limit", value_name = "NAME=VALUE")]
    pub limits: Vec<String>,
    /// Wall-clock limit of each SQP solve in seconds (default: none).
    #[arg(long, value_name = "SECONDS")]
    pub time_limit: Option<f64>,
    /// Largest number of SQP iterations of each solve (default: the formulation's, 100).
    #[arg(long, value_name = "N")]
    pub max_iter: Option<usize>,
}

/// The names `--limit` accepts, in the order of the help.
const OCP_LIMITS: [&str; 6] = [
    "max_intervals",
    "max_substeps",
    "max_rk4_steps",
    "max_variables",
    "max_rows",
    "max_entries",
];
const LEARN_LIMITS: [&str; 4] = [
    "max_samples",
    "max_kl_samples",
    "max_components",
    "max_restarts",
];

impl LimitArgs {
    /// The `NAME=VALUE` pairs, checked: known names, whole numbers.
    fn pairs(&self) -> anyhow::Result<Vec<(&str, usize)>> {
        let mut out = Vec::new();
        for l in &self.limits {
            let (name, value) = l
                .split_once('=')
                .with_context(|| format!("--limit `{l}`: expected NAME=VALUE"))?;
            let name = name.trim();
            if !OCP_LIMITS.contains(&name) && !LEARN_LIMITS.contains(&name) {
                let known: Vec<&str> = OCP_LIMITS.iter().chain(&LEARN_LIMITS).copied().collect();
                bail!(
                    "--limit `{l}`: unknown limit `{name}`{} (known: {})",
                    robotics::json::closest(name, &known)
                        .map(|c| format!(", did you mean `{c}`?"))
                        .unwrap_or_default(),
                    known.join(", ")
                );
            }
            let value: usize = value
                .trim()
                .parse()
                .with_context(|| format!("--limit `{l}`: the value must be a whole number >= 0"))?;
            out.push((name, value));
        }
        Ok(out)
    }

    /// Applies the OCP limits, the time limit and the iteration limit to the settings of a solve.
    ///
    /// # Errors
    /// On a malformed `--limit`, a learning limit given to a solve, or a bad time limit.
    pub fn apply(
        &self,
        limits: &mut ocp::ProblemLimits,
        sqp: &mut ocp::SqpSettings,
    ) -> anyhow::Result<()> {
        for (name, v) in self.pairs()? {
            match name {
                "max_intervals" => limits.max_intervals = v,
                "max_substeps" => limits.max_substeps = v,
                "max_rk4_steps" => limits.max_rk4_steps = v,
                "max_variables" => limits.max_variables = v,
                "max_rows" => limits.max_rows = v,
                "max_entries" => limits.max_entries = v,
                other => bail!("--limit {other}: a limit of `stride learn`, not of a solve"),
            }
        }
        if let Some(t) = self.time_limit {
            if t.is_nan() || t <= 0.0 {
                bail!("--time-limit {t}: must be > 0 seconds");
            }
            sqp.time_limit = t;
        }
        if let Some(n) = self.max_iter {
            sqp.max_iter = n;
        }
        Ok(())
    }

    /// Applies the learning limits.
    ///
    /// # Errors
    /// On a malformed `--limit` or an OCP limit given to `stride learn`.
    pub fn apply_learn(&self, limits: &mut robotics::occupancy::LearnLimits) -> anyhow::Result<()> {
        for (name, v) in self.pairs()? {
            match name {
                "max_samples" => limits.max_samples = v,
                "max_kl_samples" => limits.max_kl_samples = v,
                "max_components" => limits.max_components = v,
                "max_restarts" => limits.max_restarts = v,
                other => bail!("--limit {other}: a limit of the solves, not of `stride learn`"),
            }
        }
        Ok(())
    }
}
