//! Learned mixtures as JSON, keyed by robot and end-effector, and the learning pipeline that makes
//! them ([`learn_end_effector`]).
//!
//! The JSON records everything needed to regenerate it bit for bit: the master seed, the sampling and
//! selection settings, and for each end-effector the cloud statistics, the KL curve and the chosen
//! mixture. Floating-point values are written in shortest round-trip form (serde_json), so a
//! save/load cycle is exact. Loading validates (format version, weights summing to one, SPD
//! covariances, dimension 3, `k` consistent with the mixture) and reports typed errors.

use std::collections::BTreeMap;
use std::io::{Read, Write};

use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::cost::{GmmCost, RigidTransform};
use super::gmm::{GaussianMixture, GaussianMixtureData};
use super::linalg::{fnv1a, stream_seed};
use super::sampling::{ComSampler, Progress, SampleCloud, SamplingSettings, sample_com_cloud};
use super::selection::{FitProgress, KlPoint, Selection, SelectionSettings, select_components};
use super::stance::SamplingMode;

/// Version of the JSON layout written by this code (2 records the sampling mode; version 1 files,
/// which predate it, were sampled uniformly and still load).
pub const FORMAT_VERSION: u32 = 2;

const TAG_SELECT: u64 = 0x4c45_4152_4e00_0000; // "LEARN"

/// The learned occupancy of one end-effector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearnedMixture {
    /// Name of the frame the mixture is expressed in (the end-effector's frame in the robot model).
    pub frame: String,
    /// Number of components chosen.
    pub k: usize,
    /// The mixture (in `frame`, 3-D).
    pub gmm: GaussianMixture,
    /// KL(KDE || GMM) against the number of components tried.
    pub kl_curve: Vec<KlPoint>,
    /// Bandwidth of the KDE used as ground truth.
    pub kde_bandwidth: f64,
    /// Accepted samples.
    pub samples: usize,
    /// Draws made.
    pub drawn: u64,
    /// Draws rejected.
    pub rejected: u64,
}

/// The occupancy models of a robot: one mixture per end-effector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OccupancyModel {
    /// Layout version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Robot name.
    pub robot: String,
    /// Master seed (sampling and fitting seeds are derived from it and the end-effector name).
    pub seed: u64,
    /// Accepted samples per end-effector.
    pub samples: usize,
    /// Sampling settings used (their `seed` is the master seed).
    pub sampling: SamplingSettings,
    /// How the configurations were drawn.
    pub sampler: SamplingMode,
    /// Selection settings used (their `seed` is replaced per end-effector, see [`learn_end_effector`]).
    pub selection: SelectionSettings,
    /// Learned mixtures, by end-effector name.
    pub end_effectors: BTreeMap<String, LearnedMixture>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLearned {
    frame: String,
    k: usize,
    gmm: GaussianMixtureData,
    kl_curve: Vec<KlPoint>,
    kde_bandwidth: f64,
    samples: usize,
    drawn: u64,
    rejected: u64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModel {
    format_version: u32,
    robot: String,
    seed: u64,
    samples: usize,
    sampling: SamplingSettings,
    #[serde(default = "SamplingMode::legacy")]
    sampler: SamplingMode,
    selection: SelectionSettings,
    end_effectors: BTreeMap<String, RawLearned>,
}

impl LearnedMixture {
    /// Packs a sampled cloud and a selection.
    pub fn new(frame: &str, cloud: &SampleCloud, selection: Selection) -> Self {
        LearnedMixture {
            frame: frame.to_string(),
            k: selection.chosen_k,
            gmm: selection.gmm,
            kl_curve: selection.curve,
            kde_bandwidth: selection.kde_bandwidth,
            samples: cloud.points.len(),
            drawn: cloud.drawn,
            rejected: cloud.rejected,
        }
    }

    /// Checks the entry: 3-D mixture, `k` equal to its number of components, means and covariances
    /// within [`crate::model::MAX_MAGNITUDE`] (m, m^2), a positive bandwidth,
    /// the chosen `k` on the KL curve, counts consistent.
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] or [`OccupancyError::InvalidSetting`] when a check fails.
    pub fn validate(&self) -> Result<(), OccupancyError> {
        if self.gmm.dim() != 3 {
            return Err(OccupancyError::DimensionMismatch {
                what: "mixture dimension",
                expected: 3,
                got: self.gmm.dim(),
            });
        }
        if self.gmm.n_components() != self.k {
            return Err(OccupancyError::DimensionMismatch {
                what: "k (number of components)",
                expected: self.k,
                got: self.gmm.n_components(),
            });
        }
        // Positions in metres and covariances in square metres no robot exceeds: larger finite
        // numbers overflow the cost (`A (c - mean)` is infinite, its gradient NaN).
        let bound = crate::model::MAX_MAGNITUDE;
        for c in 0..self.k {
            for (field, v, b) in [
                ("means (m)", self.gmm.mean(c), bound),
                ("covariances (m^2)", self.gmm.covariance(c), bound * bound),
            ] {
                if let Some(x) = v.iter().find(|x| x.abs() > b) {
                    return Err(OccupancyError::InvalidSetting {
                        field,
                        value: format!("{x:e} (component {c})"),
                        reason: "larger in magnitude than any robot's workspace (1e6 m)",
                    });
                }
            }
        }
        if !(self.kde_bandwidth.is_finite() && self.kde_bandwidth > 0.0) {
            return Err(OccupancyError::InvalidSetting {
                field: "kde_bandwidth",
                value: self.kde_bandwidth.to_string(),
                reason: "must be finite and > 0",
            });
        }
        if !self.kl_curve.iter().any(|p| p.k == self.k) {
            return Err(OccupancyError::InvalidSetting {
                field: "kl_curve",
                value: format!("{} points", self.kl_curve.len()),
                reason: "must contain the chosen k",
            });
        }
        if self.drawn != self.samples as u64 + self.rejected {
            return Err(OccupancyError::DimensionMismatch {
                what: "drawn (= samples + rejected)",
                expected: (self.samples as u64 + self.rejected) as usize,
                got: self.drawn as usize,
            });
        }
        Ok(())
    }
}

/// Robots whose occupancy models ship with the crate (`robotics/data/occupancy/*.json`).
pub const BUILTIN_OCCUPANCY_ROBOTS: [&str; 2] = ["hrp2", "talos"];

/// Which of a built-in robot's shipped mixtures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ShippedMixtures {
    /// Stance-conditioned sampling ([`SamplingMode::Stance`], the default): `NAME.json`.
    #[default]
    Stance,
    /// The thesis's uniform sampling ([`SamplingMode::Uniform`]): `NAME_uniform.json`.
    Uniform,
}

impl ShippedMixtures {
    /// The file name's suffix (`""` or `"_uniform"`).
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Stance => "",
            Self::Uniform => "_uniform",
        }
    }
}

impl OccupancyModel {
    /// The shipped stance-conditioned model of a built-in robot (`hrp2` or `talos`, any case),
    /// parsed and validated: [`OccupancyModel::builtin_variant`] with [`ShippedMixtures::Stance`].
    ///
    /// # Errors
    /// As [`OccupancyModel::builtin_variant`].
    pub fn builtin(robot: &str) -> Result<Self, OccupancyError> {
        Self::builtin_variant(robot, ShippedMixtures::Stance)
    }

    /// A shipped model of a built-in robot, parsed and validated.
    ///
    /// The files were made by `stride learn --robot NAME --seed 2026 --out
    /// robotics/data/occupancy/NAME.json` (stance-conditioned sampling) and `... --sampling uniform
    /// --out robotics/data/occupancy/NAME_uniform.json` (the thesis's), 20000 samples per
    /// end-effector, four end-effectors; the seed and every setting are recorded in the file. A test
    /// regenerates the reduced-count twins `NAME_reduced.json` and `NAME_uniform_reduced.json`
    /// (`--samples 1000 --kl-samples 1000`) bit for bit with the same code path.
    ///
    /// # Errors
    /// [`OccupancyError::UnknownRobot`] for another name; the errors of
    /// [`OccupancyModel::from_json_str`] if a shipped file were corrupt.
    pub fn builtin_variant(robot: &str, variant: ShippedMixtures) -> Result<Self, OccupancyError> {
        use ShippedMixtures::{Stance, Uniform};
        let text = match (robot.to_ascii_lowercase().as_str(), variant) {
            ("hrp2" | "hrp-2", Stance) => include_str!("../../data/occupancy/hrp2.json"),
            ("hrp2" | "hrp-2", Uniform) => include_str!("../../data/occupancy/hrp2_uniform.json"),
            ("talos", Stance) => include_str!("../../data/occupancy/talos.json"),
            ("talos", Uniform) => include_str!("../../data/occupancy/talos_uniform.json"),
            _ => {
                return Err(OccupancyError::UnknownRobot {
                    name: robot.to_string(),
                    known: BUILTIN_OCCUPANCY_ROBOTS.map(String::from).to_vec(),
                });
            }
        };
        Self::from_json_str(text)
    }

    /// An empty model for `robot`.
    pub fn new(
        robot: &str,
        seed: u64,
        sampling: SamplingSettings,
        sampler: SamplingMode,
        selection: SelectionSettings,
    ) -> Self {
        OccupancyModel {
            format_version: FORMAT_VERSION,
            robot: robot.to_string(),
            seed,
            samples: sampling.samples,
            sampling: SamplingSettings { seed, ..sampling },
            sampler,
            selection,
            end_effectors: BTreeMap::new(),
        }
    }

    /// Validates every entry.
    ///
    /// # Errors
    /// [`OccupancyError::UnsupportedVersion`], or [`OccupancyError::InvalidModel`] naming the entry.
    pub fn validate(&self) -> Result<(), OccupancyError> {
        if !(1..=FORMAT_VERSION).contains(&self.format_version) {
            return Err(OccupancyError::UnsupportedVersion {
                found: self.format_version,
                supported: FORMAT_VERSION,
            });
        }
        for (name, m) in &self.end_effectors {
            m.validate().map_err(|e| OccupancyError::InvalidModel {
                end_effector: name.clone(),
                source: Box::new(e),
            })?;
        }
        Ok(())
    }

    /// The entry of `end_effector`.
    ///
    /// # Errors
    /// [`OccupancyError::UnknownEndEffector`].
    pub fn mixture(&self, end_effector: &str) -> Result<&LearnedMixture, OccupancyError> {
        self.end_effectors
            .get(end_effector)
            .ok_or_else(|| OccupancyError::UnknownEndEffector {
                name: end_effector.to_string(),
            })
    }

    /// The `-log p` cost of `end_effector` placed at `placement`.
    ///
    /// # Errors
    /// [`OccupancyError::UnknownEndEffector`].
    pub fn cost(
        &self,
        end_effector: &str,
        placement: RigidTransform,
    ) -> Result<GmmCost, OccupancyError> {
        GmmCost::new(&self.mixture(end_effector)?.gmm, placement)
    }

    /// Pretty-printed JSON.
    ///
    /// # Errors
    /// [`OccupancyError::Json`] (not expected for valid models).
    pub fn to_json_string(&self) -> Result<String, OccupancyError> {
        serde_json::to_string_pretty(self).map_err(|e| OccupancyError::Json {
            message: e.to_string(),
        })
    }

    /// Writes pretty-printed JSON to `w`.
    ///
    /// # Errors
    /// [`OccupancyError::Io`] on a write failure.
    pub fn write_json(&self, w: &mut dyn Write) -> Result<(), OccupancyError> {
        let s = self.to_json_string()?;
        w.write_all(s.as_bytes()).map_err(|e| OccupancyError::Io {
            message: e.to_string(),
        })
    }

    /// Parses and validates a model.
    ///
    /// # Errors
    /// [`OccupancyError::Json`] on malformed JSON, [`OccupancyError::UnsupportedVersion`], or
    /// [`OccupancyError::InvalidModel`] naming the end-effector whose mixture is invalid.
    pub fn from_json_str(s: &str) -> Result<Self, OccupancyError> {
        let raw: RawModel =
            crate::json::from_str(s).map_err(|message| OccupancyError::Json { message })?;
        if !(1..=FORMAT_VERSION).contains(&raw.format_version) {
            return Err(OccupancyError::UnsupportedVersion {
                found: raw.format_version,
                supported: FORMAT_VERSION,
            });
        }
        let mut end_effectors = BTreeMap::new();
        for (name, r) in raw.end_effectors {
            let wrap = |e| OccupancyError::InvalidModel {
                end_effector: name.clone(),
                source: Box::new(e),
            };
            let gmm = GaussianMixture::try_from(r.gmm).map_err(wrap)?;
            let m = LearnedMixture {
                frame: r.frame,
                k: r.k,
                gmm,
                kl_curve: r.kl_curve,
                kde_bandwidth: r.kde_bandwidth,
                samples: r.samples,
                drawn: r.drawn,
                rejected: r.rejected,
            };
            m.validate().map_err(wrap)?;
            end_effectors.insert(name, m);
        }
        Ok(OccupancyModel {
            format_version: raw.format_version,
            robot: raw.robot,
            seed: raw.seed,
            samples: raw.samples,
            sampling: raw.sampling,
            sampler: raw.sampler,
            selection: raw.selection,
            end_effectors,
        })
    }

    /// Reads, parses and validates a model from `r`.
    ///
    /// # Errors
    /// [`OccupancyError::Io`] on a read failure, otherwise as [`OccupancyModel::from_json_str`].
    pub fn read_json(r: &mut dyn Read) -> Result<Self, OccupancyError> {
        let mut s = String::new();
        r.read_to_string(&mut s).map_err(|e| OccupancyError::Io {
            message: e.to_string(),
        })?;
        Self::from_json_str(&s)
    }
}

/// Timings and cloud of one [`learn_end_effector`] run (not persisted: timings are not reproducible).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnReport {
    /// The sampled cloud.
    pub cloud: SampleCloud,
    /// Wall-clock seconds of each fit, aligned with the KL curve.
    pub fit_seconds: Vec<f64>,
}

/// The full pipeline for one end-effector: sample the cloud with `model.sampling` (seeded by the
/// master seed and the name), then select and fit with `model.selection` (seed derived from the
/// master seed and the name), and insert the result into `model`.
///
/// # Errors
/// Those of [`sample_com_cloud`] and [`select_components`].
pub fn learn_end_effector<S: ComSampler>(
    model: &mut OccupancyModel,
    sampler: &S,
    end_effector: &str,
    frame: &str,
    sampling_progress: &(dyn Fn(Progress) + Sync),
    fit_progress: &(dyn Fn(FitProgress) + Sync),
) -> Result<LearnReport, OccupancyError> {
    let sampling = SamplingSettings {
        seed: model.seed,
        ..model.sampling.clone()
    };
    let cloud = sample_com_cloud(sampler, end_effector, &sampling, sampling_progress)?;
    let selection = SelectionSettings {
        seed: stream_seed(model.seed, TAG_SELECT, fnv1a(end_effector)),
        ..model.selection.clone()
    };
    let sel = select_components(cloud.flat(), 3, &selection, fit_progress)?;
    let fit_seconds = sel.fit_seconds.clone();
    model.end_effectors.insert(
        end_effector.to_string(),
        LearnedMixture::new(frame, &cloud, sel),
    );
    Ok(LearnReport { cloud, fit_seconds })
}

/// A fixed-width text table of a model, one block per end-effector: draws, rejections, acceptance
/// rate, chosen `K`, total fit time (when `fit_seconds` has the entry), then the KL curve
/// (`K: KL ± se`, the chosen size starred). For the CLI to print.
pub fn summary_table(model: &OccupancyModel, fit_seconds: &BTreeMap<String, Vec<f64>>) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robot {} (seed {}, {} samples per end-effector, {} sampling)",
        model.robot,
        model.seed,
        model.samples,
        match model.sampler {
            SamplingMode::Uniform => "uniform",
            SamplingMode::Stance(_) => "stance-conditioned",
        }
    );
    let _ = writeln!(
        s,
        "{:<20} {:>10} {:>10} {:>8} {:>4} {:>10}",
        "end-effector", "drawn", "rejected", "accept", "K", "fit (s)"
    );
    for (name, m) in &model.end_effectors {
        let rate = if m.drawn == 0 {
            0.0
        } else {
            m.samples as f64 / m.drawn as f64
        };
        let secs = fit_seconds
            .get(name)
            .map_or("-".to_string(), |v| format!("{:.2}", v.iter().sum::<f64>()));
        let _ = writeln!(
            s,
            "{:<20} {:>10} {:>10} {:>8.3} {:>4} {:>10}",
            name, m.drawn, m.rejected, rate, m.k, secs
        );
        let mut line = String::from("    KL:");
        for p in &m.kl_curve {
            let star = if p.k == m.k { "*" } else { "" };
            let _ = write!(line, " {}{}: {:.4}±{:.4}", p.k, star, p.kl, p.std_error);
        }
        let _ = writeln!(s, "{line}");
    }
    s
}
