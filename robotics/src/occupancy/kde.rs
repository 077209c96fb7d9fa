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
//! The log-density is a log-sum-exp over the `n` kernels in two passes: the nearest centre first,
//! then the sum of `exp(-(|x - x_i|^2 - min)/(2 h^2))`, skipping terms whose exponent is below
//! [`KDE_CUTOFF`] (each is below `e^-50` times the largest, so `n` of them change the sum by less than
//! `n e^-50 ≈ 4e-18` relative for `n = 20000`: below rounding). Evaluation at many points runs in
//! parallel over the points (each point independently, so the result is thread-count independent).

use rand::RngExt;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::em::check_data;

/// Terms with `(|x - x_i|^2 - min_j |x - x_j|^2) / (2 h^2)` above this are skipped (see module docs).
pub const KDE_CUTOFF: f64 = 50.0;

/// Bandwidth selection rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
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
        Ok(Kde {
            dim,
            centres: data.to_vec(),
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
        let d = self.dim;
        assert_eq!(x.len(), d, "point dimension");
        match d {
            1 => self.log_density_d::<1>(x),
            2 => self.log_density_d::<2>(x),
            3 => self.log_density_d::<3>(x),
            _ => self.log_density_d::<0>(x),
        }
    }

    fn log_density_d<const DC: usize>(&self, x: &[f64]) -> f64 {
        let d = if DC > 0 { DC } else { self.dim };
        let sq = |c: &[f64]| {
            let mut s = 0.0;
            for i in 0..d {
                let t = x[i] - c[i];
                s += t * t;
            }
            s
        };
        let min = self
            .centres
            .chunks_exact(d)
            .map(sq)
            .fold(f64::INFINITY, f64::min);
        let cut = KDE_CUTOFF / self.inv_two_h2;
        let mut s = 0.0;
        for c in self.centres.chunks_exact(d) {
            let e = sq(c) - min;
            if e < cut {
                s += (-e * self.inv_two_h2).exp();
            }
        }
        self.log_norm - min * self.inv_two_h2 + s.ln()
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
        let s: f64 = self
            .centres
            .chunks_exact(self.dim)
            .map(|c| {
                let e = (t - c[axis]) * (t - c[axis]) * self.inv_two_h2;
                if e < KDE_CUTOFF { (-e).exp() } else { 0.0 }
            })
            .sum();
        norm * s
    }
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
