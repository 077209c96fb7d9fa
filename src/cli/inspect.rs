//! `stride inspect`: load a robot (URDF [+ SRDF] or a built-in) and print its mass, sizes, CoM and
//! named frames as JSON.
//!
//! The configuration is `--config NAME` from the SRDF (or the built-in's `half_sitting`); without
//! `--config`, `half_sitting` when the model has it, else the neutral configuration. The SRDF's
//! `root_joint` entry places the free-floating base (TALOS' `half_sitting` puts it at
//! (0, 0, 1.01927), identity rotation); `--base x,y,z` overrides the base translation.

use std::io::Write;

use anyhow::{Context, bail};
use clap::Args;

use super::options::RobotArgs;
use robotics::kinematics::{center_of_mass, frame_placement};
use robotics::model::{RobotData, RootJoint};
use serde::Serialize;

/// Arguments of `stride inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The robot: `--robot hrp2|talos` or `--urdf FILE [--srdf FILE]`.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Reference configuration to use.
    #[arg(long)]
    pub config: Option<String>,
    /// Frames to report, comma separated (default: left_foot,right_foot,left_hand,right_hand).
    #[arg(long, value_delimiter = ',')]
    pub frames: Vec<String>,
    /// Base translation `x,y,z` (overrides the configuration's).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub base: Option<Vec<f64>>,
    /// Attach the root link to the world instead of a free-floating base.
    #[arg(long)]
    pub fixed_base: bool,
}

#[derive(Serialize)]
struct FrameReport {
    name: String,
    translation: [f64; 3],
    com_in_frame: [f64; 3],
}

#[derive(Serialize)]
struct Report {
    robot: String,
    total_mass: f64,
    nq: usize,
    nv: usize,
    configuration: String,
    q: Vec<f64>,
    com: [f64; 3],
    frames: Vec<FrameReport>,
}

/// Runs the subcommand.
pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let root = if args.fixed_base {
        RootJoint::Fixed
    } else {
        RootJoint::FreeFlyer
    };
    let model = args.robot.model(root)?;
    let (name, mut q) = match &args.config {
        Some(c) => (c.clone(), model.reference_configuration(c)?.to_vec()),
        None => match model.reference_configuration("half_sitting") {
            Ok(q) => ("half_sitting".to_string(), q.to_vec()),
            Err(_) => ("neutral".to_string(), model.neutral()),
        },
    };
    if let Some(b) = &args.base {
        if b.len() != 3 {
            bail!("--base wants x,y,z, got {} values", b.len());
        }
        if !model.has_free_flyer() {
            bail!("--base needs a free-floating base");
        }
        q[..3].copy_from_slice(b);
    }
    let frames = if args.frames.is_empty() {
        ["left_foot", "right_foot", "left_hand", "right_hand"]
            .iter()
            .filter(|f| model.frame_id(f).is_ok())
            .map(|f| f.to_string())
            .collect()
    } else {
        args.frames.clone()
    };
    let mut data = RobotData::new(&model);
    let com = center_of_mass(&model, &mut data, &q)?;
    let mut out = Vec::new();
    for f in &frames {
        let id = model.frame_id(f).with_context(|| format!("--frames {f}"))?;
        let pl = frame_placement(&model, &data, id);
        out.push(FrameReport {
            name: f.clone(),
            translation: pl.translation,
            com_in_frame: pl.act_inv(&com),
        });
    }
    let report = Report {
        robot: model.name.clone(),
        total_mass: model.total_mass(),
        nq: model.nq,
        nv: model.nv,
        configuration: name,
        q,
        com,
        frames: out,
    };
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(())
}
