//! Gaussian mixture models with full covariances in dimension `d`.
//!
//! A mixture `q(x) = sum_k w_k N(x; mu_k, Sigma_k)` is stored with its parameters and, cached once at
//! construction, the Cholesky factors `Sigma_k = L_k L_k^T`, their inverses `P_k = L_k^{-1}` (so the
//! Mahalanobis distance is `|P_k (x - mu_k)|^2`) and the log-normalizers
//! `log w_k - d/2 log(2 pi) - sum_i log L_k,ii`. Every density is evaluated with log-sum-exp.

use rand::RngExt;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::linalg::{cholesky_in_place, lower_inverse};

/// Tolerance on `|sum_k w_k - 1|` accepted by [`GaussianMixture::new`] (weights are renormalized).
pub const WEIGHT_SUM_TOLERANCE: f64 = 1e-9;

/// Relative tolerance on the asymmetry `|S_ij - S_ji| <= tol * max(|S_ii|, |S_jj|)` of a covariance.
pub const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// The plain, serializable parameters of a mixture: what the JSON holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GaussianMixtureData {
    /// Mixture weights, one per component (nonnegative, summing to 1).
    pub weights: Vec<f64>,
    /// Means, one `d`-vector per component.
    pub means: Vec<Vec<f64>>,
    /// Covariances, one `d x d` matrix per component, as rows.
    pub covariances: Vec<Vec<Vec<f64>>>,
}

/// A validated Gaussian mixture with cached factorizations.
///
/// Serializes as [`GaussianMixtureData`]; deserialization validates (weights, SPD covariances,
/// dimensions), so an invalid mixture cannot be loaded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(try_from = "GaussianMixtureData", into = "GaussianMixtureData")]
pub struct GaussianMixture {
    dim: usize,
    weights: Vec<f64>,
    /// `K x d`, row-major.
    means: Vec<f64>,
    /// `K x d x d`, row-major.
    covariances: Vec<f64>,
    /// Cholesky factors `L_k` (lower triangular).
    chol: Vec<f64>,
    /// `P_k = L_k^{-1}` (lower triangular).
    prec_chol: Vec<f64>,
    /// `log w_k - d/2 log(2 pi) - log det L_k`.
    log_norm: Vec<f64>,
}

impl GaussianMixture {
    /// Builds a mixture from flat parameters: `weights` (K), `means` (K*d row-major) and
    /// `covariances` (K*d*d row-major). The weights must sum to 1 within [`WEIGHT_SUM_TOLERANCE`]; they
    /// are kept as given (not renormalized) so that a save/load round trip is bit-exact.
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] on inconsistent lengths, [`OccupancyError::NonFinite`]
    /// on NaN/inf entries, [`OccupancyError::InvalidWeights`] on negative weights or a wrong sum,
    /// [`OccupancyError::NotSymmetric`] / [`OccupancyError::NotPositiveDefinite`] on a bad covariance.
    pub fn new(
        dim: usize,
        weights: Vec<f64>,
        means: Vec<f64>,
        covariances: Vec<f64>,
    ) -> Result<Self, OccupancyError> {
        let k = weights.len();
        if dim == 0 {
            return Err(OccupancyError::DimensionMismatch {
                what: "mixture dimension",
                expected: 1,
                got: 0,
            });
        }
        if k == 0 {
            return Err(OccupancyError::DimensionMismatch {
                what: "number of components",
                expected: 1,
                got: 0,
            });
        }
        if means.len() != k * dim {
            return Err(OccupancyError::DimensionMismatch {
                what: "means",
                expected: k * dim,
                got: means.len(),
            });
        }
        if covariances.len() != k * dim * dim {
            return Err(OccupancyError::DimensionMismatch {
                what: "covariances",
                expected: k * dim * dim,
                got: covariances.len(),
            });
        }
        for (what, v) in [
            ("weights", &weights),
            ("means", &means),
            ("covariances", &covariances),
        ] {
            if let Some(&x) = v.iter().find(|x| !x.is_finite()) {
                return Err(OccupancyError::NonFinite { what, value: x });
            }
        }
        let sum: f64 = weights.iter().sum();
        if weights.iter().any(|&w| w < 0.0) || (sum - 1.0).abs() > WEIGHT_SUM_TOLERANCE {
            return Err(OccupancyError::InvalidWeights { sum });
        }
        for c in 0..k {
            let s = &covariances[c * dim * dim..(c + 1) * dim * dim];
            for i in 0..dim {
                for j in 0..i {
                    let scale = s[i * dim + i].abs().max(s[j * dim + j].abs());
                    if (s[i * dim + j] - s[j * dim + i]).abs() > SYMMETRY_TOLERANCE * scale {
                        return Err(OccupancyError::NotSymmetric {
                            component: c,
                            row: i,
                            col: j,
                        });
                    }
                }
            }
        }
        let mut g = GaussianMixture {
            dim,
            weights,
            means,
            covariances,
            chol: vec![0.0; k * dim * dim],
            prec_chol: vec![0.0; k * dim * dim],
            log_norm: vec![0.0; k],
        };
        g.refresh_cache()?;
        Ok(g)
    }

    /// Recomputes the cached factors from the parameters.
    fn refresh_cache(&mut self) -> Result<(), OccupancyError> {
        let d = self.dim;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for c in 0..self.weights.len() {
            let r = c * d * d..(c + 1) * d * d;
            let l = &mut self.chol[r.clone()];
            l.copy_from_slice(&self.covariances[r.clone()]);
            if !cholesky_in_place(d, l) {
                return Err(OccupancyError::NotPositiveDefinite { component: c });
            }
            lower_inverse(d, l, &mut self.prec_chol[r]);
            let log_det_l: f64 = (0..d).map(|i| l[i * d + i].ln()).sum();
            self.log_norm[c] = self.weights[c].ln() - d as f64 * half_log_2pi - log_det_l;
        }
        Ok(())
    }

    /// Dimension `d` of the space.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of components `K`.
    pub fn n_components(&self) -> usize {
        self.weights.len()
    }

    /// Mixture weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Mean of component `k` (length `d`).
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn mean(&self, k: usize) -> &[f64] {
        &self.means[k * self.dim..(k + 1) * self.dim]
    }

    /// Covariance of component `k`, row-major `d x d`.
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn covariance(&self, k: usize) -> &[f64] {
        let dd = self.dim * self.dim;
        &self.covariances[k * dd..(k + 1) * dd]
    }

    /// Lower-triangular `P_k = L_k^{-1}`, with `Sigma_k^{-1} = P_k^T P_k` (row-major).
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn precision_cholesky(&self, k: usize) -> &[f64] {
        let dd = self.dim * self.dim;
        &self.prec_chol[k * dd..(k + 1) * dd]
    }

    /// `log w_k + log N(mu_k; mu_k, Sigma_k)`: the log of the weighted peak of component `k`.
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn log_normalizer(&self, k: usize) -> f64 {
        self.log_norm[k]
    }

    /// `log(w_k N(x; mu_k, Sigma_k))` for one component.
    ///
    /// # Panics
    /// If `x.len() != dim()` or `k >= n_components()`.
    pub fn component_log_density(&self, k: usize, x: &[f64]) -> f64 {
        let d = self.dim;
        assert_eq!(x.len(), d, "point dimension");
        let mu = self.mean(k);
        let p = self.precision_cholesky(k);
        let mut maha = 0.0;
        for i in 0..d {
            let mut z = 0.0;
            for j in 0..=i {
                z += p[i * d + j] * (x[j] - mu[j]);
            }
            maha += z * z;
        }
        self.log_norm[k] - 0.5 * maha
    }

    /// `log q(x)`, with a streaming log-sum-exp over the components (no allocation).
    ///
    /// # Panics
    /// If `x.len() != dim()`.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        let mut m = f64::NEG_INFINITY;
        let mut s = 0.0;
        for k in 0..self.n_components() {
            let l = self.component_log_density(k, x);
            if l > m {
                s = s * (m - l).exp() + 1.0;
                m = l;
            } else {
                s += (l - m).exp();
            }
        }
        m + s.ln()
    }

    /// Mean log-likelihood `1/n sum_i log q(x_i)` of row-major data (`n x d`).
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] if `data.len()` is not a multiple of `d` or is empty.
    pub fn mean_log_likelihood(&self, data: &[f64]) -> Result<f64, OccupancyError> {
        let d = self.dim;
        if data.is_empty() || !data.len().is_multiple_of(d) {
            return Err(OccupancyError::DimensionMismatch {
                what: "data length (multiple of the dimension)",
                expected: d,
                got: data.len(),
            });
        }
        let n = data.len() / d;
        Ok(data
            .chunks_exact(d)
            .map(|x| self.log_density(x))
            .sum::<f64>()
            / n as f64)
    }

    /// Draws one point into `out` (length `d`): a component by weight, then `mu_k + L_k z`.
    ///
    /// # Panics
    /// If `out.len() != dim()`.
    pub fn sample_into(&self, rng: &mut OccupancyRng, out: &mut [f64]) {
        let d = self.dim;
        assert_eq!(out.len(), d, "output dimension");
        let u: f64 = rng.random();
        let mut k = self.n_components() - 1;
        let mut acc = 0.0;
        for (i, w) in self.weights.iter().enumerate() {
            acc += w;
            if u < acc {
                k = i;
                break;
            }
        }
        // Fill out with z first, then overwrite from the last row up (L is lower triangular, so
        // row i only needs z_0..z_i, which are still intact).
        for o in out.iter_mut() {
            *o = rng.sample(StandardNormal);
        }
        let l = &self.chol[k * d * d..(k + 1) * d * d];
        let mu = self.mean(k);
        for i in (0..d).rev() {
            let mut s = mu[i];
            for j in 0..=i {
                s += l[i * d + j] * out[j];
            }
            out[i] = s;
        }
    }

    /// Marginal of the mixture along coordinate `axis`: a 1-D mixture with the same weights,
    /// means `mu_k[axis]` and variances `Sigma_k[axis, axis]` (exact for Gaussians).
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] if `axis >= dim()`.
    pub fn marginal(&self, axis: usize) -> Result<GaussianMixture, OccupancyError> {
        let d = self.dim;
        if axis >= d {
            return Err(OccupancyError::DimensionMismatch {
                what: "marginal axis (< dim)",
                expected: d,
                got: axis,
            });
        }
        let k = self.n_components();
        let means = (0..k).map(|c| self.means[c * d + axis]).collect();
        let covs = (0..k)
            .map(|c| self.covariances[c * d * d + axis * d + axis])
            .collect();
        GaussianMixture::new(1, self.weights.clone(), means, covs)
    }
}

impl GaussianMixture {
    /// Marginal of the mixture over the coordinates `axes` (in that order): same weights, means
    /// `mu_k[axes]` and covariances `Sigma_k[axes, axes]` (exact for Gaussians). Used to draw 2-D
    /// level sets of a 3-D mixture (the density projected on a plane, not a slice through it).
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] if `axes` is empty, repeats an axis or names one
    /// `>= dim()`.
    pub fn marginal_axes(&self, axes: &[usize]) -> Result<GaussianMixture, OccupancyError> {
        let d = self.dim;
        let m = axes.len();
        let repeated = axes.iter().enumerate().any(|(i, a)| axes[..i].contains(a));
        if m == 0 || repeated || axes.iter().any(|&a| a >= d) {
            return Err(OccupancyError::DimensionMismatch {
                what: "marginal axes (distinct, each < dim)",
                expected: d,
                got: axes.iter().copied().max().unwrap_or(0),
            });
        }
        let k = self.n_components();
        let mut means = Vec::with_capacity(k * m);
        let mut covs = Vec::with_capacity(k * m * m);
        for c in 0..k {
            means.extend(axes.iter().map(|&a| self.means[c * d + a]));
            for &a in axes {
                covs.extend(
                    axes.iter()
                        .map(|&b| self.covariances[c * d * d + a * d + b]),
                );
            }
        }
        GaussianMixture::new(m, self.weights.clone(), means, covs)
    }

    /// The log-density level `l` whose super-level set `{x : log q(x) >= l}` holds the fraction
    /// `mass` of the mixture's probability (the highest-density region of that mass).
    ///
    /// Estimated by Monte-Carlo: `samples` draws from the mixture (generator seeded with `seed`,
    /// so the level is reproducible), `l` the `1 - mass` empirical quantile of `log q` over them.
    /// The quantile's standard error is `sqrt(mass (1 - mass) / samples)` in probability: 7e-4 for
    /// 95 % and 100000 draws.
    ///
    /// # Errors
    /// [`OccupancyError::InvalidSetting`] unless `0 < mass < 1` and `samples >= 100`.
    pub fn mass_level(&self, mass: f64, samples: usize, seed: u64) -> Result<f64, OccupancyError> {
        if !(mass > 0.0 && mass < 1.0) {
            return Err(OccupancyError::InvalidSetting {
                field: "mass",
                value: mass.to_string(),
                reason: "must lie in (0, 1)",
            });
        }
        if samples < 100 {
            return Err(OccupancyError::InvalidSetting {
                field: "samples",
                value: samples.to_string(),
                reason: "need at least 100 draws",
            });
        }
        let mut rng = <OccupancyRng as rand::SeedableRng>::seed_from_u64(seed);
        let mut x = vec![0.0; self.dim];
        let mut logs: Vec<f64> = (0..samples)
            .map(|_| {
                self.sample_into(&mut rng, &mut x);
                self.log_density(&x)
            })
            .collect();
        let i = (((1.0 - mass) * samples as f64).floor() as usize).min(samples - 1);
        let (_, v, _) = logs.select_nth_unstable_by(i, f64::total_cmp);
        Ok(*v)
    }
}

impl TryFrom<GaussianMixtureData> for GaussianMixture {
    type Error = OccupancyError;

    fn try_from(raw: GaussianMixtureData) -> Result<Self, Self::Error> {
        let k = raw.weights.len();
        let dim = raw.means.first().map_or(0, Vec::len);
        if raw.means.len() != k {
            return Err(OccupancyError::DimensionMismatch {
                what: "number of means",
                expected: k,
                got: raw.means.len(),
            });
        }
        if raw.covariances.len() != k {
            return Err(OccupancyError::DimensionMismatch {
                what: "number of covariances",
                expected: k,
                got: raw.covariances.len(),
            });
        }
        let mut means = Vec::with_capacity(k * dim);
        for m in &raw.means {
            if m.len() != dim {
                return Err(OccupancyError::DimensionMismatch {
                    what: "mean length",
                    expected: dim,
                    got: m.len(),
                });
            }
            means.extend_from_slice(m);
        }
        let mut covs = Vec::with_capacity(k * dim * dim);
        for c in &raw.covariances {
            if c.len() != dim {
                return Err(OccupancyError::DimensionMismatch {
                    what: "covariance rows",
                    expected: dim,
                    got: c.len(),
                });
            }
            for row in c {
                if row.len() != dim {
                    return Err(OccupancyError::DimensionMismatch {
                        what: "covariance row length",
                        expected: dim,
                        got: row.len(),
                    });
                }
                covs.extend_from_slice(row);
            }
        }
        GaussianMixture::new(dim, raw.weights, means, covs)
    }
}

impl From<GaussianMixture> for GaussianMixtureData {
    fn from(g: GaussianMixture) -> Self {
        let d = g.dim;
        let k = g.n_components();
        GaussianMixtureData {
            weights: g.weights.clone(),
            means: (0..k).map(|c| g.mean(c).to_vec()).collect(),
            covariances: (0..k)
                .map(|c| {
                    g.covariance(c)
                        .chunks_exact(d)
                        .map(<[f64]>::to_vec)
                        .collect()
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod mass_level_tests {
    use super::GaussianMixture;

    /// 1-D standard normal: the 95 % highest-density region is |x| <= 1.95996, so the level is
    /// log N(1.95996). The Monte-Carlo quantile of |x| has a standard error of about 6e-3 with 1e5
    /// draws (sqrt(.05 .95 / 1e5) / (2 phi(1.96))), i.e. 1.2e-2 in log-density: 0.04 is 3 se.
    #[test]
    fn standard_normal_level() {
        let g = GaussianMixture::new(1, vec![1.0], vec![0.0], vec![1.0]).unwrap();
        let l = g.mass_level(0.95, 100_000, 7).unwrap();
        let z: f64 = 1.959_963_985;
        let exact = -0.5 * (2.0 * std::f64::consts::PI).ln() - 0.5 * z * z;
        assert!((l - exact).abs() < 0.04, "{l} vs {exact}");
        // Same seed, same level.
        assert_eq!(l, g.mass_level(0.95, 100_000, 7).unwrap());
    }

    /// 3-D anisotropic Gaussian: the region is the Mahalanobis ball of radius^2 = chi2_3(0.95) =
    /// 7.814728, so the level is -3/2 log 2pi - 1/2 log det S - 7.814728 / 2. The chi2 quantile's
    /// standard error with 1e5 draws is about 0.02 (density of chi2_3 at 7.81 is 0.0154), i.e. 0.01
    /// in log-density: 0.03 is 3 se.
    #[test]
    fn gaussian_3d_level_and_marginal() {
        let s = [0.04, 0.01, 0.0, 0.01, 0.09, 0.0, 0.0, 0.0, 0.01];
        let g = GaussianMixture::new(3, vec![1.0], vec![0.1, -0.2, 0.7], s.to_vec()).unwrap();
        let det = 0.04 * 0.09 * 0.01 - 0.01 * 0.01 * 0.01;
        let exact = -1.5 * (2.0 * std::f64::consts::PI).ln() - 0.5 * f64::ln(det) - 7.814_728 / 2.0;
        let l = g.mass_level(0.95, 100_000, 3).unwrap();
        assert!((l - exact).abs() < 0.03, "{l} vs {exact}");
        let m = g.marginal_axes(&[2, 0]).unwrap();
        assert_eq!(m.dim(), 2);
        assert_eq!(m.mean(0), &[0.7, 0.1]);
        assert_eq!(m.covariance(0), &[0.01, 0.0, 0.0, 0.04]);
        assert!(g.marginal_axes(&[0, 0]).is_err());
        assert!(g.marginal_axes(&[3]).is_err());
        assert!(g.mass_level(1.0, 1000, 1).is_err());
    }
}
