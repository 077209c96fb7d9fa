//! [`ComSampler`] for a real robot model (thesis §4.3.2.2).
//!
//! A draw puts the free-floating base (if any) at the identity, since the CoM expressed in an
//! end-effector frame does not depend on the base placement, draws every actuated joint uniformly
//! within its limits ([`crate::sampling::sample_uniform`]: continuous joints in `[-pi, pi]`), runs
//! forward kinematics once, rejects the configuration if the [`CollisionModel`] reports a
//! self-collision (its pair list already honours the SRDF's disabled pairs and skips adjacent bodies,
//! see [`crate::collision`]), and returns `R_ee^T (c - p_ee)`.
//!
//! The workspace (kinematic and collision data, the configuration vector) is created once per chunk
//! of draws, so a draw does not allocate.

use crate::collision::{CollisionData, CollisionModel};
use crate::kinematics::{fill_com, frame_placement};
use crate::model::{ModelError, RobotModel};
use crate::sampling::sample_uniform;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::persist::{LearnReport, OccupancyModel, learn_end_effector};
use super::sampling::{ComSampler, Progress, SampleOutcome, SamplingSettings};
use super::selection::{ComponentSearch, FitProgress, SelectionSettings};
use super::stance::{SamplingMode, StanceComSampler};
use super::{OccupancyError, OccupancyRng};

/// Samples the CoM of `model` in the frame of one end-effector, rejecting self-collisions.
#[derive(Debug, Clone, Copy)]
pub struct RobotComSampler<'a> {
    model: &'a RobotModel,
    collision: &'a CollisionModel,
    frame: usize,
}

/// Per-thread working memory of [`RobotComSampler`].
#[derive(Debug, Clone)]
pub struct RobotComWorkspace {
    data: CollisionData,
    q: Vec<f64>,
}

impl<'a> RobotComSampler<'a> {
    /// A sampler for the end-effector frame named `frame`. `collision` must have been built from
    /// `model` (with [`CollisionModel::new`]).
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] when `model` has no frame of that name;
    /// [`ModelError::DimensionMismatch`] when `collision` refers to bodies `model` does not have.
    pub fn new(
        model: &'a RobotModel,
        collision: &'a CollisionModel,
        frame: &str,
    ) -> Result<Self, ModelError> {
        let frame = model.frame_id(frame)?;
        if let Some(o) = collision
            .objects
            .iter()
            .find(|o| o.body >= model.bodies.len())
        {
            return Err(ModelError::DimensionMismatch {
                what: "collision object body index (bodies in the model)",
                expected: model.bodies.len(),
                got: o.body + 1,
            });
        }
        Ok(Self {
            model,
            collision,
            frame,
        })
    }

    /// The end-effector frame index.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        self.model
    }
}

impl ComSampler for RobotComSampler<'_> {
    type Workspace = RobotComWorkspace;

    fn workspace(&self) -> RobotComWorkspace {
        RobotComWorkspace {
            data: CollisionData::new(self.model, self.collision),
            q: self.model.neutral(),
        }
    }

    fn sample(&self, ws: &mut RobotComWorkspace, rng: &mut OccupancyRng) -> SampleOutcome {
        let (m, c) = (self.model, self.collision);
        // The only error of these calls is a wrong `q` length, impossible for a workspace made by
        // `workspace()`; a failure is counted as a rejection rather than a panic.
        if sample_uniform(m, rng, &mut ws.q).is_err() {
            return SampleOutcome::Rejected;
        }
        match c.in_collision(m, &mut ws.data, &ws.q) {
            Ok(false) => {}
            _ => return SampleOutcome::Rejected,
        }
        // `in_collision` ran forward kinematics: reuse the body placements.
        let robot = &mut ws.data.robot;
        fill_com(m, robot);
        SampleOutcome::Accepted(frame_placement(m, robot, self.frame).act_inv(&robot.com))
    }
}

/// Progress of [`learn_robot`], tagged with the end-effector it concerns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LearnProgress<'a> {
    /// Sampling the cloud of `end_effector`.
    Sampling {
        /// End-effector (and frame) name.
        end_effector: &'a str,
        /// Sampling progress.
        progress: Progress,
    },
    /// Fitting mixtures to the cloud of `end_effector`.
    Fitting {
        /// End-effector (and frame) name.
        end_effector: &'a str,
        /// Fitting progress.
        progress: FitProgress,
    },
}

/// Settings of [`learn_robot`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct LearnSettings {
    /// Master seed (replaces `sampling.seed`; the fitting seeds derive from it).
    pub seed: u64,
    /// Sampling settings.
    pub sampling: SamplingSettings,
    /// How configurations are drawn (default: standing on a flat sole, [`SamplingMode::Stance`]).
    pub mode: SamplingMode,
    /// Selection settings.
    pub selection: SelectionSettings,
    /// Size limits, checked before sampling.
    pub limits: LearnLimits,
}

/// Upper bounds on the sizes [`learn_robot`] allocates (the cloud, the KDE's Monte-Carlo samples,
/// the EM responsibilities `samples x K`), checked before anything is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct LearnLimits {
    /// Accepted samples per end-effector.
    pub max_samples: usize,
    /// Monte-Carlo samples of the KL estimates.
    pub max_kl_samples: usize,
    /// Components of a mixture.
    pub max_components: usize,
    /// EM restarts per size.
    pub max_restarts: usize,
}

impl Default for LearnLimits {
    fn default() -> Self {
        Self {
            max_samples: 2_000_000,
            max_kl_samples: 2_000_000,
            max_components: 64,
            max_restarts: 1_000,
        }
    }
}

impl LearnLimits {
    /// Checks the sizes of `settings` against the limits.
    ///
    /// # Errors
    /// [`OccupancyError::TooLarge`] naming the setting.
    pub fn check(
        &self,
        sampling: &SamplingSettings,
        selection: &SelectionSettings,
    ) -> Result<(), OccupancyError> {
        let largest_k = match &selection.search {
            ComponentSearch::Fixed(k) => *k,
            ComponentSearch::Scan { ks } => ks.iter().copied().max().unwrap_or(0),
            ComponentSearch::Bisection { max, .. } => *max,
        };
        let checks = [
            ("samples", sampling.samples, self.max_samples, "max_samples"),
            (
                "kl_samples",
                selection.kl_samples,
                self.max_kl_samples,
                "max_kl_samples",
            ),
            (
                "components",
                largest_k,
                self.max_components,
                "max_components",
            ),
            (
                "restarts",
                selection.em.restarts,
                self.max_restarts,
                "max_restarts",
            ),
        ];
        for (field, value, limit, limit_name) in checks {
            if value > limit {
                return Err(OccupancyError::TooLarge {
                    field,
                    value: value as u128,
                    limit,
                    limit_name,
                });
            }
        }
        Ok(())
    }
}

/// The default end-effectors: the frames added by
/// [`RobotModel::add_standard_frame_aliases`](crate::model::RobotModel::add_standard_frame_aliases).
pub const STANDARD_END_EFFECTORS: [&str; 4] =
    ["left_foot", "right_foot", "left_hand", "right_hand"];

/// Learns the occupancy of every listed end-effector of a robot (each name is a frame of `model`,
/// used as the end-effector's key): one sampler ([`StanceComSampler`] or [`RobotComSampler`] by
/// `settings.mode`) and one [`learn_end_effector`] per name, in the order given (the result does not
/// depend on it: each end-effector's streams derive from the master seed and its name). This is the
/// code path of `stride learn` and of the shipped built-in mixtures.
///
/// # Errors
/// [`OccupancyError::TooLarge`] when a size exceeds `settings.limits`;
/// [`OccupancyError::UnknownEndEffector`] for a name that is not a frame of `model`;
/// [`OccupancyError::RobotModel`] when stance sampling is asked of a model without two legs of six
/// or more revolute joints (`left_foot`, `right_foot`); [`OccupancyError::InvalidSetting`] for
/// invalid stance settings; those of [`learn_end_effector`].
pub fn learn_robot(
    robot: &str,
    model: &RobotModel,
    collision: &CollisionModel,
    end_effectors: &[&str],
    settings: &LearnSettings,
    progress: &(dyn Fn(LearnProgress<'_>) + Sync),
) -> Result<(OccupancyModel, BTreeMap<String, LearnReport>), OccupancyError> {
    settings
        .limits
        .check(&settings.sampling, &settings.selection)?;
    let mut out = OccupancyModel::new(
        robot,
        settings.seed,
        settings.sampling.clone(),
        settings.mode,
        settings.selection.clone(),
    );
    if let SamplingMode::Stance(s) = &settings.mode {
        s.validate()?;
    }
    let mut reports = BTreeMap::new();
    for &ee in end_effectors {
        if model.frame_id(ee).is_err() {
            return Err(OccupancyError::UnknownEndEffector {
                name: ee.to_string(),
            });
        }
        let sampling = |p| {
            progress(LearnProgress::Sampling {
                end_effector: ee,
                progress: p,
            })
        };
        let fitting = |p| {
            progress(LearnProgress::Fitting {
                end_effector: ee,
                progress: p,
            })
        };
        let report = match settings.mode {
            SamplingMode::Uniform => {
                let sampler = RobotComSampler::new(model, collision, ee).map_err(|e| {
                    OccupancyError::RobotModel {
                        end_effector: ee.to_string(),
                        message: e.to_string(),
                    }
                })?;
                learn_end_effector(&mut out, &sampler, ee, ee, &sampling, &fitting)?
            }
            SamplingMode::Stance(s) => {
                let sampler = StanceComSampler::new(model, collision, ee, s).map_err(|e| {
                    OccupancyError::RobotModel {
                        end_effector: ee.to_string(),
                        message: format!("stance sampling: {e}"),
                    }
                })?;
                learn_end_effector(&mut out, &sampler, ee, ee, &sampling, &fitting)?
            }
        };
        reports.insert(ee.to_string(), report);
    }
    Ok((out, reports))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::CollisionSettings;
    use crate::kinematics::com_in_frame;
    use crate::model::{HumanoidPreset, RobotData};
    use crate::occupancy::{OccupancyError, OccupancyModel};
    use crate::occupancy::{SamplingSettings, sample_com_cloud};
    use rand::SeedableRng;

    fn talos() -> (RobotModel, CollisionModel) {
        let mut m = RobotModel::builtin(HumanoidPreset::Talos).expect("built-in talos");
        m.add_standard_frame_aliases();
        let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
        (m, c)
    }

    #[test]
    fn unknown_frame_is_a_typed_error() {
        let (m, c) = talos();
        assert!(matches!(
            RobotComSampler::new(&m, &c, "no_such_frame"),
            Err(ModelError::UnknownFrame { .. })
        ));
    }

    /// Each accepted draw equals an independent recomputation: regenerate the configuration from
    /// the same generator state, check it collision-free, and compute the CoM in the frame with
    /// `com_in_frame` (its own forward kinematics). Same arithmetic, so exact up to 1e-12 m.
    #[test]
    fn accepted_draws_match_independent_recomputation() {
        let (m, c) = talos();
        let s = RobotComSampler::new(&m, &c, "left_foot").expect("frame");
        let mut ws = s.workspace();
        let mut rng = OccupancyRng::seed_from_u64(7);
        let mut data = RobotData::new(&m);
        let mut cdata = CollisionData::new(&m, &c);
        let mut q = m.neutral();
        let (mut acc, mut rej) = (0, 0);
        for _ in 0..200 {
            let mut twin = rng.clone();
            let out = s.sample(&mut ws, &mut rng);
            sample_uniform(&m, &mut twin, &mut q).expect("q");
            // Base at the identity.
            assert_eq!(&q[..7], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
            let free = !c.in_collision(&m, &mut cdata, &q).expect("q");
            match out {
                SampleOutcome::Accepted(p) => {
                    assert!(free);
                    let r = com_in_frame(&m, &mut data, &q, s.frame()).expect("com");
                    for k in 0..3 {
                        assert!((p[k] - r[k]).abs() < 1e-12, "{p:?} vs {r:?}");
                    }
                    acc += 1;
                }
                SampleOutcome::Rejected => {
                    assert!(!free);
                    rej += 1;
                }
            }
        }
        assert!(acc > 0 && rej > 0, "accepted {acc}, rejected {rej}");
    }

    /// Built-in talos, left foot: acceptance in a plausible band (the collision docs measure 62 %
    /// collision-free over 2000 draws; 500 samples give a standard error of about 2 %, so the band
    /// [0.45, 0.8] cannot fail by chance), CoM above the sole and within the leg plus trunk reach
    /// (thigh 0.38 + shank 0.325 + ankle 0.107 m, plus less than 0.5 m of pelvis-to-CoM offset), and
    /// the same cloud bit for bit with 1 and 2 threads.
    #[test]
    fn talos_foot_cloud_band_and_thread_determinism() {
        let (m, c) = talos();
        let s = RobotComSampler::new(&m, &c, "left_foot").expect("frame");
        let settings = SamplingSettings {
            samples: 500,
            seed: 11,
            chunk_draws: 64,
            ..SamplingSettings::default()
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| sample_com_cloud(&s, "left_foot", &settings, &|_| {}))
                .expect("cloud")
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one, two);
        let rate = one.acceptance_rate();
        assert!((0.45..=0.8).contains(&rate), "acceptance {rate}");
        let leg = 0.38 + 0.325 + 0.107;
        for p in &one.points {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!(r < leg + 0.5, "CoM out of reach: {p:?}");
        }
        // Uniform joint draws ignore the ground, so a strongly pitched ankle can put the CoM below
        // the sole plane; most of the cloud is above it, and its mean is about a leg length up.
        let below = one.points.iter().filter(|p| p[2] <= 0.0).count() as f64 / 500.0;
        let mean_z = one.points.iter().map(|p| p[2]).sum::<f64>() / 500.0;
        eprintln!(
            "built-in talos left_foot: acceptance {rate:.3}, z <= 0 in {below:.3}, mean z {mean_z:.3} m"
        );
        assert!(below < 0.2, "fraction below the sole {below}");
        assert!((0.3..leg).contains(&mean_z), "mean z {mean_z}");
        // Not a degenerate cloud: the CoM moves by decimetres.
        let zs: Vec<f64> = one.points.iter().map(|p| p[2]).collect();
        let (lo, hi) = zs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                (a.min(z), b.max(z))
            });
        assert!(hi - lo > 0.2, "z range {lo}..{hi}");
    }

    fn builtin_model(robot: &str) -> (RobotModel, CollisionModel) {
        let preset: HumanoidPreset = robot.parse().expect("built-in name");
        let mut m = RobotModel::builtin(preset).expect("built-in");
        m.add_standard_frame_aliases();
        let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
        (m, c)
    }

    /// The shipped reduced-count models regenerate bit for bit, both variants: read the recorded
    /// seed, settings and sampling mode, rerun `learn_robot` (the code path of `stride learn`), and
    /// compare the JSON text exactly. The full-count files share every setting but the sample
    /// counts.
    #[test]
    fn shipped_mixtures_regenerate_bit_for_bit() {
        use crate::occupancy::{SamplingMode, ShippedMixtures};
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/occupancy");
        for robot in crate::occupancy::BUILTIN_OCCUPANCY_ROBOTS {
            let (m, c) = builtin_model(robot);
            for variant in [ShippedMixtures::Stance, ShippedMixtures::Uniform] {
                let file = format!("{robot}{}_reduced.json", variant.suffix());
                let text = std::fs::read_to_string(dir.join(&file)).expect("shipped reduced model");
                let shipped = OccupancyModel::from_json_str(&text).expect("valid");
                let names: Vec<&str> = shipped.end_effectors.keys().map(String::as_str).collect();
                assert_eq!(names.len(), 4);
                let settings = LearnSettings {
                    seed: shipped.seed,
                    sampling: shipped.sampling.clone(),
                    mode: shipped.sampler,
                    selection: shipped.selection.clone(),
                    limits: LearnLimits::default(),
                };
                let (again, _) =
                    learn_robot(&shipped.robot, &m, &c, &names, &settings, &|_| {}).expect("learn");
                assert_eq!(again.to_json_string().expect("json"), text, "{file}");

                let full = OccupancyModel::builtin_variant(robot, variant).expect("shipped");
                assert_eq!(full.seed, shipped.seed);
                assert_eq!(full.samples, 20_000);
                assert_eq!(full.sampler, shipped.sampler);
                assert_eq!(full.selection.search, shipped.selection.search);
                assert_eq!(full.selection.em, shipped.selection.em);
                assert_eq!(full.sampling.chunk_draws, shipped.sampling.chunk_draws);
                let stance = matches!(full.sampler, SamplingMode::Stance(_));
                assert_eq!(stance, variant == ShippedMixtures::Stance, "{file}");
            }
        }
    }

    /// What the barrier of the locomotion OCP relies on, on the shipped stance-conditioned mixtures
    /// of both built-ins: the half-sitting CoM (in each sole's frame, from the model) lies inside the
    /// region holding 80 % of the foot's mixture, by a margin above the Monte-Carlo error of the level
    /// (about 0.01 nat with 20000 draws); the thesis's uniform mixtures put less density there than
    /// the stance ones' (their mass sits low, on folded postures).
    #[test]
    fn half_sitting_lies_inside_the_stance_regions() {
        use crate::kinematics::center_of_mass;
        use crate::occupancy::ShippedMixtures;
        for robot in crate::occupancy::BUILTIN_OCCUPANCY_ROBOTS {
            let (m, _) = builtin_model(robot);
            let q = m
                .reference_configuration("half_sitting")
                .expect("hs")
                .to_vec();
            let mut data = RobotData::new(&m);
            let com = center_of_mass(&m, &mut data, &q).expect("com");
            let stance = OccupancyModel::builtin(robot).expect("stance");
            let uniform =
                OccupancyModel::builtin_variant(robot, ShippedMixtures::Uniform).expect("uniform");
            for foot in ["left_foot", "right_foot"] {
                let f = m.frame_id(foot).expect("frame");
                let local = crate::kinematics::frame_placement(&m, &data, f).act_inv(&com);
                let g = &stance.mixture(foot).expect("foot").gmm;
                let level = g.mass_level(0.8, 20_000, 1).expect("level");
                let lp = g.log_density(&local);
                let lu = uniform.mixture(foot).expect("foot").gmm.log_density(&local);
                eprintln!(
                    "{robot} {foot}: half-sitting log p {lp:.3} (80 % level {level:.3}), uniform mixture {lu:.3}"
                );
                assert!(lp > level + 0.1, "{robot} {foot}: {lp} vs level {level}");
                assert!(lp > lu, "{robot} {foot}: stance {lp} <= uniform {lu}");
            }
        }
    }

    /// The shipped full models load, hold the four standard end-effectors, and put their mass
    /// where a CoM can be: the mixture mean of a foot is above the sole by less than a leg plus
    /// trunk (bounds as in `talos_foot_cloud_band_and_thread_determinism`).
    #[test]
    fn builtin_models_load_and_are_plausible() {
        for robot in crate::occupancy::BUILTIN_OCCUPANCY_ROBOTS {
            let occ = OccupancyModel::builtin(robot).expect("loads");
            assert_eq!(occ.robot, robot);
            for ee in STANDARD_END_EFFECTORS {
                let mix = occ.mixture(ee).expect("end-effector present");
                assert_eq!(mix.frame, ee);
                assert_eq!(mix.samples, 20_000);
                let g = &mix.gmm;
                let mut mean = [0.0; 3];
                for (k, w) in g.weights().iter().enumerate() {
                    for (i, m) in mean.iter_mut().enumerate() {
                        *m += w * g.mean(k)[i];
                    }
                }
                if ee.ends_with("foot") {
                    assert!((0.3..1.3).contains(&mean[2]), "{robot} {ee}: mean {mean:?}");
                }
            }
        }
        assert!(matches!(
            OccupancyModel::builtin("atlas"),
            Err(OccupancyError::UnknownRobot { .. })
        ));
    }

    /// TALOS from `../shared` (skipped when absent), URDF + SRDF: acceptance over 400 samples per
    /// end-effector in [0.28, 0.42] (the collision docs measure 34 % collision-free with the default
    /// pair list; 400 samples give a standard error of about 2.4 %, so the band is over 2.5 se wide on
    /// each side), the foot cloud's CoM above the sole on average, and the hand clouds distinct from
    /// the foot clouds (different frames).
    #[test]
    fn shared_talos_acceptance_and_clouds() {
        use crate::model::{PackageResolver, RootJoint, Srdf};
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots");
        let dir = root.join("example-robot-data/robots/talos_data");
        let urdf = dir.join("robots/talos_reduced.urdf");
        if !urdf.is_file() {
            // CI expects ../shared (tests/shared.rs): a skip there is a failure.
            assert!(
                std::env::var_os("STRIDE_REQUIRE_SHARED").is_none_or(|v| v.is_empty() || v == "0"),
                "{} is absent, but STRIDE_REQUIRE_SHARED is set",
                urdf.display()
            );
            eprintln!("skipped: {} is absent", urdf.display());
            return;
        }
        let mut m = RobotModel::from_urdf_file(
            &urdf,
            &PackageResolver::new([root.clone()]),
            RootJoint::FreeFlyer,
        )
        .expect("TALOS loads");
        m.apply_srdf(&Srdf::from_file(dir.join("srdf/talos.srdf")).expect("SRDF"))
            .expect("SRDF applies");
        m.add_standard_frame_aliases();
        let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
        let settings = SamplingSettings {
            samples: 400,
            seed: 3,
            chunk_draws: 64,
            ..SamplingSettings::default()
        };
        let mut mean_z = BTreeMap::new();
        for ee in ["left_foot", "left_hand"] {
            let s = RobotComSampler::new(&m, &c, ee).expect("frame");
            let cloud = sample_com_cloud(&s, ee, &settings, &|_| {}).expect("cloud");
            let rate = cloud.acceptance_rate();
            let z = cloud.points.iter().map(|p| p[2]).sum::<f64>() / 400.0;
            eprintln!("TALOS (shared) {ee}: acceptance {rate:.3}, mean z {z:.3} m");
            assert!((0.28..=0.42).contains(&rate), "{ee}: acceptance {rate}");
            mean_z.insert(ee, z);
        }
        assert!(mean_z["left_foot"] > 0.3, "{mean_z:?}");
        assert!(
            (mean_z["left_foot"] - mean_z["left_hand"]).abs() > 0.1,
            "{mean_z:?}"
        );
    }
}
