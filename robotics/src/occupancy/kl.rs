//! Monte-Carlo Kullback-Leibler divergence (Hershey & Olsen 2007) and the Gaussian closed form.
//!
//! `KL(p || q) = E_p[log p(X) - log q(X)] ≈ 1/M sum_i (log p(x_i) - log q(x_i))`, `x_i ~ p`, with the
//! standard error `s / sqrt(M)` (`s` the sample standard deviation of the differences). Samples are
//! drawn in fixed chunks from independent streams `(seed, chunk)` in parallel, and concatenated in
//! chunk order, so the estimate does not depend on the number of threads.

use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::gmm::GaussianMixture;
use super::kde::Kde;
use super::linalg::{cholesky_in_place, lower_inverse, stream_seed};

const TAG_KL: u64 = 0x4b4c_5f53_414d_5000; // "KL_SAMP"
const SAMPLE_CHUNK: usize = 4096;

/// A density that can be evaluated in log form.
pub trait Density: Sync {
    /// Dimension of the space.
    fn dim(&self) -> usize;
    /// `log p(x)`; `x.len() == dim()`.
    fn log_density(&self, x: &[f64]) -> f64;
}

/// A density that can also be sampled.
pub trait SampleDensity: Density {
    /// Draws one point into `out` (`out.len() == dim()`).
    fn sample_into(&self, rng: &mut OccupancyRng, out: &mut [f64]);
}

impl Density for GaussianMixture {
    fn dim(&self) -> usize {
        GaussianMixture::dim(self)
    }
    fn log_density(&self, x: &[f64]) -> f64 {
        GaussianMixture::log_density(self, x)
    }
}

impl SampleDensity for GaussianMixture {
    fn sample_into(&self, rng: &mut OccupancyRng, out: &mut [f64]) {
        GaussianMixture::sample_into(self, rng, out);
    }
}

impl Density for Kde {
    fn dim(&self) -> usize {
        Kde::dim(self)
    }
    fn log_density(&self, x: &[f64]) -> f64 {
        Kde::log_density(self, x)
    }
}

impl SampleDensity for Kde {
    fn sample_into(&self, rng: &mut OccupancyRng, out: &mut [f64]) {
        Kde::sample_into(self, rng, out);
    }
}

/// A Monte-Carlo estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KlEstimate {
    /// The estimate of `KL(p || q)` (nats).
    pub value: f64,
    /// Its standard error (nats).
    pub std_error: f64,
    /// Number of samples `M`.
    pub samples: usize,
}

/// Draws `m` samples of `p` (row-major `m x d`), deterministically for `seed`.
pub fn draw_samples<P: SampleDensity + ?Sized>(p: &P, m: usize, seed: u64) -> Vec<f64> {
    let d = p.dim();
    let mut out = vec![0.0; m * d];
    out.par_chunks_mut(SAMPLE_CHUNK * d)
        .enumerate()
        .for_each(|(ci, chunk)| {
            let mut rng = OccupancyRng::seed_from_u64(stream_seed(seed, TAG_KL, ci as u64));
            for x in chunk.chunks_exact_mut(d) {
                p.sample_into(&mut rng, x);
            }
        });
    out
}

/// `KL(p || q)` by Monte Carlo with `m >= 2` samples of `p`.
///
/// # Errors
/// [`OccupancyError::DimensionMismatch`] if the dimensions differ, [`OccupancyError::TooFewSamples`]
/// if `m < 2`.
pub fn kl_monte_carlo<P: SampleDensity + ?Sized, Q: Density + ?Sized>(
    p: &P,
    q: &Q,
    m: usize,
    seed: u64,
) -> Result<KlEstimate, OccupancyError> {
    if p.dim() != q.dim() {
        return Err(OccupancyError::DimensionMismatch {
            what: "dimension of q",
            expected: p.dim(),
            got: q.dim(),
        });
    }
    if m < 2 {
        return Err(OccupancyError::TooFewSamples { needed: 2, got: m });
    }
    let x = draw_samples(p, m, seed);
    let mut log_p = vec![0.0; m];
    log_p
        .par_iter_mut()
        .zip(x.par_chunks(p.dim()))
        .for_each(|(o, xi)| *o = p.log_density(xi));
    kl_monte_carlo_from_samples(&x, &log_p, q)
}

/// `KL(p || q)` from given samples `x_i ~ p` (row-major) and their `log p(x_i)`: lets the expensive
/// `log p` (a KDE) be computed once and reused against several `q` (common random numbers).
///
/// # Errors
/// [`OccupancyError::DimensionMismatch`] if `samples.len() != log_p.len() * q.dim()`,
/// [`OccupancyError::TooFewSamples`] if fewer than 2 samples.
pub fn kl_monte_carlo_from_samples<Q: Density + ?Sized>(
    samples: &[f64],
    log_p: &[f64],
    q: &Q,
) -> Result<KlEstimate, OccupancyError> {
    let d = q.dim();
    let m = log_p.len();
    if samples.len() != m * d {
        return Err(OccupancyError::DimensionMismatch {
            what: "samples (log_p.len() * dim)",
            expected: m * d,
            got: samples.len(),
        });
    }
    if m < 2 {
        return Err(OccupancyError::TooFewSamples { needed: 2, got: m });
    }
    let mut diff = vec![0.0; m];
    diff.par_iter_mut()
        .zip(samples.par_chunks(d))
        .zip(log_p.par_iter())
        .for_each(|((o, x), lp)| *o = lp - q.log_density(x));
    // Sequential sums in sample order: deterministic.
    let mean = diff.iter().sum::<f64>() / m as f64;
    let var = diff.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (m as f64 - 1.0);
    Ok(KlEstimate {
        value: mean,
        std_error: (var / m as f64).sqrt(),
        samples: m,
    })
}

/// Closed form `KL(N(mu0, S0) || N(mu1, S1)) = 1/2 [tr(S1^-1 S0) + (mu1-mu0)^T S1^-1 (mu1-mu0) - d
/// + ln det S1 - ln det S0]`; covariances row-major `d x d`.
///
/// # Errors
/// [`OccupancyError::DimensionMismatch`] on inconsistent sizes, [`OccupancyError::NotPositiveDefinite`]
/// (component 0 or 1) if a covariance is not SPD.
pub fn kl_gaussians(
    mu0: &[f64],
    s0: &[f64],
    mu1: &[f64],
    s1: &[f64],
) -> Result<f64, OccupancyError> {
    let d = mu0.len();
    for (what, got, expected) in [
        ("mu1", mu1.len(), d),
        ("covariance 0", s0.len(), d * d),
        ("covariance 1", s1.len(), d * d),
    ] {
        if got != expected {
            return Err(OccupancyError::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    let mut l0 = s0.to_vec();
    let mut l1 = s1.to_vec();
    if !cholesky_in_place(d, &mut l0) {
        return Err(OccupancyError::NotPositiveDefinite { component: 0 });
    }
    if !cholesky_in_place(d, &mut l1) {
        return Err(OccupancyError::NotPositiveDefinite { component: 1 });
    }
    let mut p1 = vec![0.0; d * d];
    lower_inverse(d, &l1, &mut p1);
    // tr(S1^-1 S0) = |P1 L0|_F^2, Mahalanobis = |P1 (mu1 - mu0)|^2.
    let mut tr = 0.0;
    for i in 0..d {
        for j in 0..d {
            let v: f64 = (0..d).map(|k| p1[i * d + k] * l0[k * d + j]).sum();
            tr += v * v;
        }
    }
    let mut maha = 0.0;
    for i in 0..d {
        let z: f64 = (0..d).map(|k| p1[i * d + k] * (mu1[k] - mu0[k])).sum();
        maha += z * z;
    }
    let logdet = |l: &[f64]| (0..d).map(|i| 2.0 * l[i * d + i].ln()).sum::<f64>();
    Ok(0.5 * (tr + maha - d as f64 + logdet(&l1) - logdet(&l0)))
}
