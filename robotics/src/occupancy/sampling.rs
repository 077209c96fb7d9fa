//! Sampling the CoM in an end-effector frame (thesis §4.3.2.2).
//!
//! A [`ComSampler`] draws one configuration uniformly within the joint limits and returns the CoM in
//! the frame of its end-effector, or a rejection (self-collision, limits). [`sample_com_cloud`] draws
//! until `samples` are accepted, in parallel:
//!
//! - draws are grouped in fixed chunks of [`SamplingSettings::chunk_draws`] draws; chunk `j` uses its
//!   own generator seeded from `(seed, end-effector name, j)`;
//! - chunks run in parallel in waves sized from the acceptance rate seen so far, and their accepted
//!   samples are concatenated in chunk order, then truncated to exactly `samples`.
//!
//! The cloud is thus a function of `(seed, end-effector, chunk_draws, samples)` only: bit-identical for
//! any number of threads and any wave sizing. `drawn` counts draws up to and including the last
//! accepted sample kept.
//!
//! For a robot, the sampler holds the immutable model and the end-effector's frame id; its
//! workspace holds the kinematic data; `sample` draws each actuated joint uniformly in its limits
//! with the given generator (only that generator, so the stream stays reproducible), runs forward
//! kinematics, rejects self-collisions, and returns `R_ee^T (c - p_ee)`. [`SyntheticLeg`] is a
//! complete small example.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::linalg::{fnv1a, stream_seed};

/// Outcome of one draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleOutcome {
    /// The CoM in the end-effector frame of a valid configuration.
    Accepted([f64; 3]),
    /// The configuration was rejected (self-collision, limits).
    Rejected,
}

/// Draws configurations and returns the CoM in one end-effector's frame.
///
/// Implementations keep their model immutable (`&self`, `Sync`) and their working memory in a
/// [`ComSampler::Workspace`], created once per chunk of draws (so forward kinematics does not allocate
/// per draw).
pub trait ComSampler: Sync {
    /// Per-thread working memory (e.g. the robot's kinematic data).
    type Workspace: Send;

    /// Creates a workspace.
    fn workspace(&self) -> Self::Workspace;

    /// One draw: sample a configuration with `rng`, check it, and return the CoM in the frame.
    fn sample(&self, workspace: &mut Self::Workspace, rng: &mut OccupancyRng) -> SampleOutcome;
}

/// Settings of [`sample_com_cloud`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct SamplingSettings {
    /// Accepted samples wanted (the thesis uses 20000).
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// Draws per chunk (changing it changes the cloud).
    pub chunk_draws: usize,
    /// Give up after this many draws.
    pub max_draws: u64,
}

impl Default for SamplingSettings {
    fn default() -> Self {
        SamplingSettings {
            samples: 20_000,
            seed: 0,
            chunk_draws: 512,
            max_draws: 100_000_000,
        }
    }
}

/// Progress of [`sample_com_cloud`] (may be reported from worker threads, in any order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Accepted so far (capped at `target`).
    pub accepted: usize,
    /// Draws so far.
    pub drawn: u64,
    /// Samples wanted.
    pub target: usize,
}

/// The sampled cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleCloud {
    /// The accepted CoM positions in the end-effector frame, in draw order.
    pub points: Vec<[f64; 3]>,
    /// Draws up to the last kept sample.
    pub drawn: u64,
    /// Rejections among those draws (`drawn - points.len()`).
    pub rejected: u64,
}

impl SampleCloud {
    /// The points as a flat row-major slice (`n x 3`).
    pub fn flat(&self) -> &[f64] {
        self.points.as_flattened()
    }

    /// Accepted fraction of the draws.
    pub fn acceptance_rate(&self) -> f64 {
        if self.drawn == 0 {
            0.0
        } else {
            self.points.len() as f64 / self.drawn as f64
        }
    }
}

/// Result of one chunk: accepted points with their draw index inside the chunk.
struct ChunkResult {
    points: Vec<([f64; 3], u32)>,
}

/// Draws until `settings.samples` accepted CoM samples (see the module docs).
///
/// # Errors
/// [`OccupancyError::InvalidSetting`] for `samples == 0`, `chunk_draws == 0`, or a chunk size not
/// fitting in `u32`; [`OccupancyError::SamplingExhausted`] when `max_draws` is reached first;
/// [`OccupancyError::NonFinite`] if the sampler returns a NaN/inf CoM.
pub fn sample_com_cloud<S: ComSampler>(
    sampler: &S,
    end_effector: &str,
    settings: &SamplingSettings,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<SampleCloud, OccupancyError> {
    let target = settings.samples;
    let cd = settings.chunk_draws;
    if target == 0 {
        return Err(OccupancyError::InvalidSetting {
            field: "samples",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    if cd == 0 || u32::try_from(cd).is_err() {
        return Err(OccupancyError::InvalidSetting {
            field: "chunk_draws",
            value: cd.to_string(),
            reason: "must be in 1..=u32::MAX",
        });
    }
    let tag = fnv1a(end_effector);
    let max_chunks = settings.max_draws.div_ceil(cd as u64);
    let accepted_total = AtomicUsize::new(0);
    let drawn_total = AtomicU64::new(0);
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(target);
    let mut next_chunk: u64 = 0;
    let mut drawn: u64 = 0;
    let threads = rayon::current_num_threads().max(1) as u64;
    while points.len() < target {
        if next_chunk >= max_chunks {
            return Err(OccupancyError::SamplingExhausted {
                end_effector: end_effector.to_string(),
                accepted: points.len(),
                drawn,
                target,
            });
        }
        // Wave size: enough chunks for the remaining samples at the rate seen so far (+25%), at
        // least one per thread. Only affects speed, never the result.
        let remaining = (target - points.len()) as f64;
        let rate = if drawn == 0 {
            0.5
        } else {
            (points.len() as f64 / drawn as f64).max(1e-3)
        };
        let want = ((remaining / rate * 1.25) / cd as f64).ceil() as u64;
        let wave = want
            .clamp(threads, 64 * threads)
            .min(max_chunks - next_chunk);
        let results: Vec<ChunkResult> = (next_chunk..next_chunk + wave)
            .into_par_iter()
            .map(|j| {
                let mut rng = OccupancyRng::seed_from_u64(stream_seed(settings.seed, tag, j));
                let mut ws = sampler.workspace();
                let mut pts = Vec::new();
                for i in 0..cd as u32 {
                    if let SampleOutcome::Accepted(c) = sampler.sample(&mut ws, &mut rng) {
                        pts.push((c, i));
                    }
                }
                let acc = accepted_total.fetch_add(pts.len(), Ordering::Relaxed) + pts.len();
                let dr = drawn_total.fetch_add(cd as u64, Ordering::Relaxed) + cd as u64;
                progress(Progress {
                    accepted: acc.min(target),
                    drawn: dr,
                    target,
                });
                ChunkResult { points: pts }
            })
            .collect();
        next_chunk += wave;
        for r in results {
            let need = target - points.len();
            if r.points.len() >= need {
                let last = r.points[need - 1].1 as u64;
                points.extend(r.points[..need].iter().map(|p| p.0));
                drawn += last + 1;
                break;
            }
            points.extend(r.points.iter().map(|p| p.0));
            drawn += cd as u64;
        }
    }
    if let Some(&v) = points.iter().flatten().find(|v| !v.is_finite()) {
        return Err(OccupancyError::NonFinite {
            what: "sampled CoM",
            value: v,
        });
    }
    progress(Progress {
        accepted: target,
        drawn,
        target,
    });
    Ok(SampleCloud {
        rejected: drawn - target as u64,
        drawn,
        points,
    })
}

/// A synthetic sampler for tests, benches and examples (not a robot model): a planar three-link
/// chain (shank, thigh, trunk) standing on a foot, rolled sideways about the foot's x axis.
///
/// Joint angles are drawn uniformly in `limits` (ankle pitch, knee, hip, ankle roll). The CoM of the
/// three point masses (at the link midpoints) is returned in the foot frame; a configuration is
/// rejected when a joint above the ankle comes within `clearance` of the ground plane `z = 0`
/// (a stand-in for a collision check). The cloud is banana-shaped in the sagittal plane, like the
/// foot clouds of thesis Fig. 4.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticLeg {
    /// Link lengths (shank, thigh, trunk), m.
    pub lengths: [f64; 3],
    /// Link masses, kg.
    pub masses: [f64; 3],
    /// Joint ranges `[lo, hi]`: ankle pitch, knee, hip, ankle roll (rad).
    pub limits: [[f64; 2]; 4],
    /// Height of the ankle above the sole, m.
    pub ankle_height: f64,
    /// Minimum height of the knee and hip joints, m.
    pub clearance: f64,
}

impl Default for SyntheticLeg {
    fn default() -> Self {
        SyntheticLeg {
            lengths: [0.4, 0.4, 0.5],
            masses: [3.0, 7.0, 30.0],
            limits: [[-0.8, 0.8], [-2.2, 0.0], [-0.6, 1.6], [-0.35, 0.35]],
            ankle_height: 0.1,
            clearance: 0.3,
        }
    }
}

impl ComSampler for SyntheticLeg {
    type Workspace = ();

    fn workspace(&self) {}

    fn sample(&self, _ws: &mut (), rng: &mut OccupancyRng) -> SampleOutcome {
        use rand::RngExt;
        let mut q = [0.0; 4];
        for (qi, lim) in q.iter_mut().zip(&self.limits) {
            *qi = lim[0] + (lim[1] - lim[0]) * rng.random::<f64>();
        }
        // Sagittal chain: absolute angles from the vertical.
        let mut angle = 0.0;
        let (mut x, mut z) = (0.0, self.ankle_height);
        let (mut cx, mut cz, mut m) = (0.0, 0.0, 0.0);
        for (i, ((qi, len), mass)) in q.iter().zip(&self.lengths).zip(&self.masses).enumerate() {
            angle += qi;
            let (s, c) = angle.sin_cos();
            let (nx, nz) = (x + len * s, z + len * c);
            cx += mass * 0.5 * (x + nx);
            cz += mass * 0.5 * (z + nz);
            m += mass;
            (x, z) = (nx, nz);
            if i < 2 && z < self.clearance {
                return SampleOutcome::Rejected;
            }
        }
        let (cx, cz) = (cx / m, cz / m);
        // Roll about the foot's x axis.
        let (s, c) = q[3].sin_cos();
        SampleOutcome::Accepted([cx, -s * cz, c * cz])
    }
}
