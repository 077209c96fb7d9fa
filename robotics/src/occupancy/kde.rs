//! Kernel density estimation with isotropic Gaussian kernels (Parzen 1962; thesis §4.3.2.2).
//!
//! `p(x) = 1/n sum_i N(x; x_i, h^2 I)`. The bandwidth `h` comes from a standard rule applied to the
//! pooled scale `sigma = sqrt(tr(Cov) / d)` of the data (one scale, since the kernel is isotropic):
//!
//! - [`BandwidthRule::Scott`] (default): `h = sigma n^(-1/(d+4))` (Scott 1992);
//! - [`BandwidthRule::Silverman`]: `h = sigma (4 / ((d + 2) n))^(1/(d+4))` (Silverman 1986);
//! - [`BandwidthRule::Fixed`]: a given `h`.
//!
//! For `d = 3`, `n = 20000` the two rules differ by 3% (factors 0.243 and 0.235).
//!
//! The log-density is a log-sum-exp over all `n` kernels in two passes: the nearest centre first,
//! then the sum of `exp(-(|x - x_i|^2 - min)/(2 h^2))`. The centres are stored by columns and
//! processed in blocks with a branch-free exponential, so both passes vectorize (about 4x faster
//! than a scalar loop calling the system `exp`). Evaluation at many points runs in parallel over the
//! points (each point independently, so the result does not depend on the thread count).

use rand::RngExt;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::em::check_data;
use super::linalg::exp_nonpos;

/// Centres per block of the vectorized passes.
const BLOCK: usize = 256;

/// Bandwidth selection rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub enum BandwidthRule {
    /// Scott's rule `sigma n^(-1/(d+4))`.
    #[default]
    Scott,
    /// Silverman's rule `sigma (4/((d+2) n))^(1/(d+4))`.
    Silverman,
    /// A fixed bandwidth (data units).
    Fixed(f64),
}

/// An isotropic Gaussian KDE over `n` centres in dimension `d`.
#[derive(Debug, Clone, PartialEq)]
pub struct Kde {
    dim: usize,
    centres: Vec<f64>,
    /// The centres by columns (`d` columns of `n`), for the vectorized passes.
    columns: Vec<Vec<f64>>,
    bandwidth: f64,
    /// `-ln n - d/2 ln(2 pi h^2)`.
    log_norm: f64,
    /// `1 / (2 h^2)`.
    inv_two_h2: f64,
}

impl Kde {
    /// Builds the KDE of row-major data (`n x dim`, `n >= 2`), copying the centres.
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`], [`OccupancyError::NonFinite`],
    /// [`OccupancyError::TooFewSamples`] on bad data; [`OccupancyError::InvalidSetting`] for a
    /// non-positive fixed bandwidth or data with zero spread.
    pub fn new(data: &[f64], dim: usize, rule: BandwidthRule) -> Result<Self, OccupancyError> {
        let n = check_data(data, dim, 2)?;
        let bandwidth = match rule {
            BandwidthRule::Fixed(h) => h,
            BandwidthRule::Scott | BandwidthRule::Silverman => {
                let sigma = pooled_scale(data, dim);
                let (nf, df) = (n as f64, dim as f64);
                let factor = match rule {
                    BandwidthRule::Scott => nf.powf(-1.0 / (df + 4.0)),
                    _ => (4.0 / ((df + 2.0) * nf)).powf(1.0 / (df + 4.0)),
                };
                sigma * factor
            }
        };
        if !(bandwidth.is_finite() && bandwidth > 0.0) {
            return Err(OccupancyError::InvalidSetting {
                field: "bandwidth",
                value: bandwidth.to_string(),
                reason: "must be finite and > 0 (data with zero spread?)",
            });
        }
        let h2 = bandwidth * bandwidth;
        let log_norm = -(n as f64).ln() - 0.5 * dim as f64 * (2.0 * std::f64::consts::PI * h2).ln();
        let columns = (0..dim)
            .map(|i| data.iter().skip(i).step_by(dim).copied().collect())
            .collect();
        Ok(Kde {
            dim,
            centres: data.to_vec(),
            columns,
            bandwidth,
            log_norm,
            inv_two_h2: 0.5 / h2,
        })
    }

    /// Dimension `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of centres `n`.
    pub fn len(&self) -> usize {
        self.centres.len() / self.dim
    }

    /// Always false (a KDE has at least two centres).
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    /// The bandwidth `h` (standard deviation of each kernel).
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// The centres, row-major.
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// `log p(x)`.
    ///
    /// # Panics
    /// If `x.len() != dim()`.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.dim, "point dimension");
        let n = self.len();
        let mut buf = [0.0; BLOCK];
        // Pass 1: squared distance to the nearest centre.
        let mut min = f64::INFINITY;
        for start in (0..n).step_by(BLOCK) {
            let b = &mut buf[..BLOCK.min(n - start)];
            self.block_sq_dist(x, start, b);
            min = min.min(lane_min(b));
        }
        // Pass 2: sum of the kernels relative to the nearest one (every term <= 1, the nearest = 1).
        let mut s = 0.0;
        for start in (0..n).step_by(BLOCK) {
            let b = &mut buf[..BLOCK.min(n - start)];
            self.block_sq_dist(x, start, b);
            for v in b.iter_mut() {
                *v = exp_nonpos((min - *v) * self.inv_two_h2);
            }
            s += lane_sum(b);
        }
        self.log_norm - min * self.inv_two_h2 + s.ln()
    }

    /// `out[j] = |x - c_{start+j}|^2` for a block of centres.
    #[inline]
    fn block_sq_dist(&self, x: &[f64], start: usize, out: &mut [f64]) {
        out.fill(0.0);
        for (xi, col) in x.iter().zip(&self.columns) {
            let col = &col[start..start + out.len()];
            for (o, c) in out.iter_mut().zip(col) {
                let t = xi - c;
                *o += t * t;
            }
        }
    }

    /// `log p` at many row-major points, in parallel, into `out` (one value per point).
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] if `points.len() != out.len() * dim()`.
    pub fn log_density_many(&self, points: &[f64], out: &mut [f64]) -> Result<(), OccupancyError> {
        if points.len() != out.len() * self.dim {
            return Err(OccupancyError::DimensionMismatch {
                what: "points (out.len() * dim)",
                expected: out.len() * self.dim,
                got: points.len(),
            });
        }
        out.par_iter_mut()
            .zip(points.par_chunks(self.dim))
            .for_each(|(o, x)| *o = self.log_density(x));
        Ok(())
    }

    /// Draws one point: a centre uniformly, plus `h z`, `z ~ N(0, I)`.
    ///
    /// # Panics
    /// If `out.len() != dim()`.
    pub fn sample_into(&self, rng: &mut OccupancyRng, out: &mut [f64]) {
        let d = self.dim;
        assert_eq!(out.len(), d, "output dimension");
        let i = rng.random_range(0..self.len());
        for (j, o) in out.iter_mut().enumerate() {
            let z: f64 = rng.sample(StandardNormal);
            *o = self.centres[i * d + j] + self.bandwidth * z;
        }
    }

    /// The marginal density along coordinate `axis` at `t`: a 1-D KDE of that coordinate with the
    /// same bandwidth (exact, since the kernel is isotropic Gaussian).
    ///
    /// # Panics
    /// If `axis >= dim()`.
    pub fn marginal_density(&self, axis: usize, t: f64) -> f64 {
        assert!(axis < self.dim, "axis out of range");
        let norm = 1.0 / (self.len() as f64 * self.bandwidth * (2.0 * std::f64::consts::PI).sqrt());
        let s: f64 = self.columns[axis]
            .iter()
            .map(|c| exp_nonpos(-(t - c) * (t - c) * self.inv_two_h2))
            .sum();
        norm * s
    }
}

/// Minimum with four independent lanes (a plain fold is a serial dependency chain).
#[inline]
fn lane_min(v: &[f64]) -> f64 {
    let mut m = [f64::INFINITY; 4];
    let mut it = v.chunks_exact(4);
    for c in &mut it {
        for i in 0..4 {
            m[i] = if c[i] < m[i] { c[i] } else { m[i] };
        }
    }
    let mut r = m[0].min(m[1]).min(m[2].min(m[3]));
    for &x in it.remainder() {
        r = r.min(x);
    }
    r
}

/// Sum with four independent lanes, combined in a fixed order (deterministic).
#[inline]
fn lane_sum(v: &[f64]) -> f64 {
    let mut a = [0.0; 4];
    let mut it = v.chunks_exact(4);
    for c in &mut it {
        for i in 0..4 {
            a[i] += c[i];
        }
    }
    let mut r = (a[0] + a[1]) + (a[2] + a[3]);
    for &x in it.remainder() {
        r += x;
    }
    r
}

/// `sqrt(tr(Cov) / d)`, with the covariance computed in two passes.
fn pooled_scale(data: &[f64], d: usize) -> f64 {
    let n = (data.len() / d) as f64;
    let mut mean = vec![0.0; d];
    for x in data.chunks_exact(d) {
        for (m, v) in mean.iter_mut().zip(x) {
            *m += v;
        }
    }
    for m in &mut mean {
        *m /= n;
    }
    let mut tr = 0.0;
    for x in data.chunks_exact(d) {
        for (m, v) in mean.iter().zip(x) {
            tr += (v - m) * (v - m);
        }
    }
    (tr / (n - 1.0) / d as f64).sqrt()
}
