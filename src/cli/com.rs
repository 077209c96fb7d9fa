//! `stride com`: the centre of mass of a C3D walking trial by complementary filtering (thesis ch. 2):
//! the three signals, the fused CoM and the Kalman baseline as CSV, the figure as SVG, and a summary
//! (mass, plates, centre-of-pressure check, fused minus kinematic CoM).
use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use robotics::gait::signals::MassSource;
use robotics::gait::{ComAnalysis, ComSettings, FilterSettings, Recording, SignalSettings};
use robotics::plot::gait::write_com_svg;

use super::options::OutArgs;
use super::output::{Inputs, Outputs};

/// The options `com` and `gait` share.
#[derive(Debug, Clone, Args)]
pub struct ComArgs {
    /// The C3D file (markers in any length unit, force plates of type 2, 3 or 4).
    pub file: PathBuf,
    /// Body mass (kg); estimated from the plates when absent.
    #[arg(long)]
    pub mass: Option<f64>,
    /// Offline (forward-backward, zero-phase) filtering instead of the causal filter.
    #[arg(long)]
    pub offline: bool,
    /// Cut-off of the acceleration's high-pass (Hz).
    #[arg(long, default_value_t = 4.0)]
    pub f1: f64,
    /// Cut-off of the projection's low-pass (Hz).
    #[arg(long, default_value_t = 0.4)]
    pub f2: f64,
}

impl ComArgs {
    /// The settings of the estimation.
    pub fn settings(&self) -> ComSettings {
        ComSettings {
            signals: SignalSettings {
                mass: self.mass,
                ..SignalSettings::default()
            },
            filter: FilterSettings {
                f1: self.f1,
                f2: self.f2,
                offline: self.offline,
            },
            ..ComSettings::default()
        }
    }

    /// Reads the recording.
    pub fn recording(&self) -> anyhow::Result<Recording> {
        Ok(Recording::from_c3d_file(&self.file)?)
    }

    /// The file's stem, for output names.
    pub fn stem(&self) -> String {
        self.file
            .file_stem()
            .map_or_else(|| "trial".into(), |s| s.to_string_lossy().into_owned())
    }
}

/// Arguments of `stride com`.
#[derive(Debug, Args)]
pub struct ComCommandArgs {
    #[command(flatten)]
    pub com: ComArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// Prints what the estimation found.
pub fn print_summary(out: &mut dyn Write, rec: &Recording, a: &ComAnalysis) -> anyhow::Result<()> {
    let s = &a.signals;
    writeln!(
        out,
        "file: {} ({:.2} s of markers at {} Hz, analog at {} Hz)",
        rec.file.display(),
        rec.duration(),
        rec.markers.rate,
        rec.analog_rate
    )?;
    writeln!(
        out,
        "kinematic CoM: {} from {} markers{}",
        a.model(),
        a.kinematic.markers_used.len(),
        if a.kinematic.filled.is_empty() {
            String::new()
        } else {
            format!(
                ", gaps filled: {}",
                a.kinematic
                    .filled
                    .iter()
                    .map(|(m, n)| format!("{m} ({n} frames)"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    )?;
    match s.mass_source {
        MassSource::Given => writeln!(out, "mass: {:.1} kg (given)", s.mass)?,
        MassSource::Estimated { residual, frames } => writeln!(
            out,
            "mass: {:.1} kg (estimated from the plates over {frames} frames, fit residual {:.1} mm)",
            s.mass,
            1e3 * residual
        )?,
    }
    for (p, ser) in rec.plates.iter().zip(&rec.plate_series) {
        let cop = a
            .cop
            .iter()
            .find(|c| c.plate == p.index.min(a.cop.len().saturating_sub(1)));
        writeln!(
            out,
            "plate {}: {:?}, offset from {:?}{}, peak {:.0} N{}",
            p.index + 1,
            p.kind,
            ser.offset_source,
            if ser.flipped { ", outputs negated (action on the plate)" } else { "" },
            ser.max_vertical,
            cop.map_or(String::new(), |c| format!(", CoP under the {} foot in {:.0} % of {} samples (median {:.1} cm from the heel-toe line)", c.foot.map_or("?".into(), |f| f.to_string()), 100.0 * c.inside, c.samples, 100.0 * c.median_distance))
        )?;
    }
    let measured = s.measured.iter().filter(|m| **m).count();
    writeln!(
        out,
        "analysed: {:.3}-{:.3} s, {} samples, support on the plates in {measured} ({:.2} s)",
        s.time[0],
        s.time[s.len() - 1],
        s.len(),
        measured as f64 / s.rate
    )?;
    let d = &a.fused_minus_kinematic;
    writeln!(
        out,
        "fused - kinematic CoM on those samples (mm): mean {:.1} {:.1} {:.1}, RMS {:.1} {:.1} {:.1}, max {:.1} {:.1} {:.1}",
        1e3 * a.mean_offset[0],
        1e3 * a.mean_offset[1],
        1e3 * a.mean_offset[2],
        1e3 * d.rms[0],
        1e3 * d.rms[1],
        1e3 * d.rms[2],
        1e3 * d.max[0],
        1e3 * d.max[1],
        1e3 * d.max[2]
    )?;
    Ok(())
}

/// Runs the subcommand.
pub fn run(args: ComCommandArgs) -> anyhow::Result<()> {
    let stem = args.com.stem();
    let (csv_name, svg_name) = (format!("{stem}_com.csv"), format!("{stem}_com.svg"));
    let inputs = Inputs::new([args.com.file.as_path()]);
    let mut outputs = Outputs::new(&args.out.out, &[&csv_name, &svg_name], &inputs)?;
    let rec = args.com.recording()?;
    let a = ComAnalysis::run(&rec, &args.com.settings())?;
    let mut out = std::io::stdout().lock();
    print_summary(&mut out, &rec, &a)?;
    let mut csv = String::from(
        "t,measured,kin_x,kin_y,kin_z,acc_x,acc_y,acc_z,proj_x,proj_y,proj_z,fused_x,fused_y,fused_z,kalman_x,kalman_y,kalman_z,force_x,force_y,force_z\n",
    );
    let s = &a.signals;
    for k in 0..s.len() {
        csv.push_str(&format!("{:.6},{}", s.time[k], u8::from(s.measured[k])));
        for v in [
            s.kinematic[k],
            s.acceleration[k],
            s.projection[k],
            a.fused[k],
            a.kalman[k],
            s.force[k],
        ] {
            for x in v {
                csv.push_str(&format!(",{x:.6}"));
            }
        }
        csv.push('\n');
    }
    outputs.stage(&csv_name, csv.as_bytes())?;
    let mut svg = Vec::new();
    write_com_svg(
        &a,
        &format!(
            "{} - CoM ({})",
            stem,
            if args.com.offline {
                "offline"
            } else {
                "online"
            }
        ),
        &mut svg,
    )?;
    outputs.stage(&svg_name, &svg)?;
    let dir = outputs.dir().to_path_buf();
    let written = outputs.commit()?;
    writeln!(out, "wrote {} to {}", written.join(", "), dir.display())?;
    Ok(())
}
