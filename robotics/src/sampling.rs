//! Configuration sampling: joints uniform within their limits (seeded), base fixed at the identity
//! (`[0 0 0 0 0 0 1]`, self-collision does not depend on it), with rejection by self-collision.
//!
//! Sample `i` of a run draws from its own generator seeded by `(seed, i)`, so results do not depend on
//! the number of threads. Continuous joints (infinite limits) are drawn in `[-pi, pi]`.
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::collision::{CollisionData, CollisionModel};
use crate::model::{JointKind, ModelError, RobotModel};

/// Settings of a sampling run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SamplingSettings {
    /// Number of collision-free configurations wanted.
    pub count: usize,
    /// Seed.
    pub seed: u64,
    /// Draws allowed per accepted sample before giving up on it.
    pub max_attempts_per_sample: usize,
}

impl Default for SamplingSettings {
    fn default() -> Self {
        Self {
            count: 1000,
            seed: 0,
            max_attempts_per_sample: 1000,
        }
    }
}

/// Result of a sampling run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SampleSet {
    /// Collision-free configurations (length `nq` each).
    pub configurations: Vec<Vec<f64>>,
    /// Total draws.
    pub draws: usize,
    /// Samples that hit `max_attempts_per_sample` (not included in `configurations`).
    pub failed: usize,
}

impl SampleSet {
    /// Fraction of draws that were collision-free.
    pub fn acceptance_rate(&self) -> f64 {
        self.configurations.len() as f64 / self.draws.max(1) as f64
    }
}

/// The generator of sample `index` of a run seeded with `seed` (SplitMix-style mixing).
pub fn sample_rng(seed: u64, index: u64) -> Xoshiro256PlusPlus {
    let mut z = seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Xoshiro256PlusPlus::seed_from_u64(z ^ (z >> 31))
}

/// Draws one configuration uniformly within the joint limits, base at the identity, into `q`.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] when `q.len() != model.nq`.
pub fn sample_uniform<R: rand::Rng>(
    model: &RobotModel,
    rng: &mut R,
    q: &mut [f64],
) -> Result<(), ModelError> {
    model.check_q(q)?;
    for j in &model.joints {
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                q[j.idx_q..j.idx_q + 7].copy_from_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            }
            _ => {
                let (lo, hi) = (model.lower_limits[j.idx_q], model.upper_limits[j.idx_q]);
                let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                q[j.idx_q] = if hi > lo {
                    rng.random_range(lo..hi)
                } else {
                    lo
                };
            }
        }
    }
    Ok(())
}

/// One sample's outcome: the configuration (if found) and the draws it took.
type Draw = (Option<Vec<f64>>, usize);

/// Draws `settings.count` collision-free configurations in parallel (rayon).
///
/// # Errors
/// Propagates kinematic errors (none for a consistent model and collision model).
pub fn sample_collision_free(
    model: &RobotModel,
    cmodel: &CollisionModel,
    settings: &SamplingSettings,
) -> Result<SampleSet, ModelError> {
    let results: Vec<Result<Draw, ModelError>> = (0..settings.count)
        .into_par_iter()
        .map_init(
            || CollisionData::new(model, cmodel),
            |data, i| {
                let mut rng = sample_rng(settings.seed, i as u64);
                let mut q = vec![0.0; model.nq];
                for attempt in 1..=settings.max_attempts_per_sample.max(1) {
                    sample_uniform(model, &mut rng, &mut q)?;
                    if !cmodel.in_collision(model, data, &q)? {
                        return Ok((Some(q), attempt));
                    }
                }
                Ok((None, settings.max_attempts_per_sample.max(1)))
            },
        )
        .collect();
    let mut out = SampleSet {
        configurations: Vec::with_capacity(settings.count),
        draws: 0,
        failed: 0,
    };
    for r in results {
        let (q, draws) = r?;
        out.draws += draws;
        match q {
            Some(q) => out.configurations.push(q),
            None => out.failed += 1,
        }
    }
    Ok(out)
}

/// Fraction of `n` uniform draws (seeded) that are collision-free, in parallel.
///
/// # Errors
/// Propagates kinematic errors.
pub fn collision_free_rate(
    model: &RobotModel,
    cmodel: &CollisionModel,
    n: usize,
    seed: u64,
) -> Result<f64, ModelError> {
    let free: Result<Vec<bool>, ModelError> = (0..n)
        .into_par_iter()
        .map_init(
            || (CollisionData::new(model, cmodel), vec![0.0; model.nq]),
            |(data, q), i| {
                let mut rng = sample_rng(seed, i as u64);
                sample_uniform(model, &mut rng, q)?;
                Ok(!cmodel.in_collision(model, data, q)?)
            },
        )
        .collect();
    let free = free?;
    Ok(free.iter().filter(|&&b| b).count() as f64 / n.max(1) as f64)
}
