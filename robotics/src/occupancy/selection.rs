//! Choice of the number of mixture components from the KL curve (thesis §4.3.2.3, Fig. 4.3).
//!
//! The ground truth is the KDE of the cloud. `M` samples are drawn from it once and `log p_KDE` is
//! evaluated at them once; every candidate mixture is then scored on the same samples (common random
//! numbers, so differences between candidates are much more precise than each standard error).
//!
//! **Rule**: with `KL*` the smallest estimate among the sizes tried, the chosen size is the smallest
//! `K` with `KL(K) <= KL* + max(kl_tolerance, 2 se(K))` (default `kl_tolerance = 0.01` nats): the
//! point where the curve has flattened to within the tolerance or the Monte-Carlo noise.
//!
//! **Search**: [`ComponentSearch::Scan`] fits every listed size (the full curve, as in Fig. 4.3);
//! [`ComponentSearch::Bisection`] is the thesis's dichotomy: it fits `max`, then bisects on
//! `[min, max]` for the smallest `K` meeting the rule against `KL(max)`, assuming the curve is
//! non-increasing (about `log2(max - min)` fits); [`ComponentSearch::Fixed`] fits one size.
//!
//! Each size `K` gets its own EM seed derived from `(seed, K)`, so a size's fit does not depend on
//! which other sizes are tried.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::em::{EmSettings, fit_gmm};
use super::gmm::GaussianMixture;
use super::kde::{BandwidthRule, Kde};
use super::kl::{draw_samples, kl_monte_carlo_from_samples};
use super::linalg::stream_seed;

const TAG_EM: u64 = 0x5345_4c5f_454d_0000; // "SEL_EM"
const TAG_MC: u64 = 0x5345_4c5f_4d43_0000; // "SEL_MC"

/// How the sizes are searched.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ComponentSearch {
    /// Fit every listed size.
    Scan {
        /// Sizes to fit (any order; duplicates ignored).
        ks: Vec<usize>,
    },
    /// Dichotomy on `[min, max]`.
    Bisection {
        /// Smallest size.
        min: usize,
        /// Largest size.
        max: usize,
    },
    /// One given size (its KL is still reported).
    Fixed(usize),
}

impl Default for ComponentSearch {
    fn default() -> Self {
        ComponentSearch::Scan {
            ks: (1..=16).collect(),
        }
    }
}

/// Settings of [`select_components`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct SelectionSettings {
    /// Which sizes to fit.
    pub search: ComponentSearch,
    /// EM settings (its `seed` is replaced by one derived from [`SelectionSettings::seed`] and `K`).
    pub em: EmSettings,
    /// Monte-Carlo samples of the KDE for the KL estimates.
    pub kl_samples: usize,
    /// Absolute tolerance of the rule (nats).
    pub kl_tolerance: f64,
    /// KDE bandwidth rule.
    pub bandwidth: BandwidthRule,
    /// Seed of the EM initializations and of the Monte-Carlo samples.
    pub seed: u64,
}

impl Default for SelectionSettings {
    fn default() -> Self {
        SelectionSettings {
            search: ComponentSearch::default(),
            em: EmSettings::default(),
            kl_samples: 20_000,
            kl_tolerance: 0.01,
            bandwidth: BandwidthRule::Scott,
            seed: 0,
        }
    }
}

/// One point of the KL curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KlPoint {
    /// Number of components.
    pub k: usize,
    /// Monte-Carlo `KL(KDE || GMM_K)` (nats).
    pub kl: f64,
    /// Its standard error (nats).
    pub std_error: f64,
    /// Mean log-likelihood per sample of the fit on the training cloud.
    pub mean_log_likelihood: f64,
    /// EM iterations of the kept restart.
    pub iterations: usize,
    /// Whether EM met its tolerance.
    pub converged: bool,
}

/// Progress of [`select_components`], reported after each fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Size just fitted.
    pub k: usize,
    /// Fits done.
    pub done: usize,
    /// Fits expected (exact for scans, an upper estimate for bisection).
    pub expected: usize,
}

/// Result of [`select_components`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Chosen number of components.
    pub chosen_k: usize,
    /// The chosen mixture.
    pub gmm: GaussianMixture,
    /// The KL curve over the sizes tried, sorted by `K`.
    pub curve: Vec<KlPoint>,
    /// KDE bandwidth used as ground truth.
    pub kde_bandwidth: f64,
    /// Wall-clock seconds of each fit, aligned with `curve` (informative; not reproducible).
    pub fit_seconds: Vec<f64>,
}

fn check(s: &SelectionSettings) -> Result<Vec<usize>, OccupancyError> {
    if s.kl_samples < 2 {
        return Err(OccupancyError::InvalidSetting {
            field: "kl_samples",
            value: s.kl_samples.to_string(),
            reason: "must be >= 2",
        });
    }
    if !(s.kl_tolerance.is_finite() && s.kl_tolerance >= 0.0) {
        return Err(OccupancyError::InvalidSetting {
            field: "kl_tolerance",
            value: s.kl_tolerance.to_string(),
            reason: "must be finite and >= 0",
        });
    }
    let bad = |v: String| OccupancyError::InvalidSetting {
        field: "search",
        value: v,
        reason: "sizes must be >= 1",
    };
    match &s.search {
        ComponentSearch::Scan { ks } => {
            if ks.is_empty() || ks.contains(&0) {
                return Err(bad(format!("{ks:?}")));
            }
            let mut v = ks.clone();
            v.sort_unstable();
            v.dedup();
            Ok(v)
        }
        ComponentSearch::Bisection { min, max } => {
            if *min == 0 || min > max {
                return Err(OccupancyError::InvalidSetting {
                    field: "search",
                    value: format!("bisection [{min}, {max}]"),
                    reason: "need 1 <= min <= max",
                });
            }
            Ok(vec![*min, *max])
        }
        ComponentSearch::Fixed(k) => {
            if *k == 0 {
                return Err(bad("0".into()));
            }
            Ok(vec![*k])
        }
    }
}

/// The rule of the module docs over the tried points; returns the index into `curve` (sorted by K).
pub fn choose(curve: &[KlPoint], kl_tolerance: f64) -> Option<usize> {
    let best = curve.iter().map(|p| p.kl).fold(f64::INFINITY, f64::min);
    curve
        .iter()
        .position(|p| p.kl <= best + kl_tolerance.max(2.0 * p.std_error))
}

/// Fits mixtures of several sizes to row-major data (`n x dim`), scores each by KL(KDE || GMM) and
/// chooses the size by the rule of the module docs. `progress` is called after each fit.
///
/// # Errors
/// Bad settings ([`OccupancyError::InvalidSetting`]), bad data, or a failed fit (see [`fit_gmm`]).
pub fn select_components(
    data: &[f64],
    dim: usize,
    settings: &SelectionSettings,
    progress: &(dyn Fn(FitProgress) + Sync),
) -> Result<Selection, OccupancyError> {
    let initial = check(settings)?;
    let kde = Kde::new(data, dim, settings.bandwidth)?;
    let m = settings.kl_samples;
    let samples = draw_samples(&kde, m, stream_seed(settings.seed, TAG_MC, 0));
    let mut log_p = vec![0.0; m];
    kde.log_density_many(&samples, &mut log_p)?;

    let mut tried: Vec<(KlPoint, GaussianMixture, f64)> = Vec::new();
    let expected = match &settings.search {
        ComponentSearch::Bisection { min, max } => {
            2 + (usize::BITS - (max - min).leading_zeros()) as usize
        }
        _ => initial.len(),
    };
    let fit = |k: usize,
               tried: &mut Vec<(KlPoint, GaussianMixture, f64)>|
     -> Result<f64, OccupancyError> {
        if let Some(t) = tried.iter().find(|t| t.0.k == k) {
            return Ok(t.0.kl);
        }
        let em = EmSettings {
            seed: stream_seed(settings.seed, TAG_EM, k as u64),
            ..settings.em.clone()
        };
        let t0 = Instant::now();
        let f = fit_gmm(data, dim, k, &em)?;
        let secs = t0.elapsed().as_secs_f64();
        let kl = kl_monte_carlo_from_samples(&samples, &log_p, &f.gmm)?;
        let point = KlPoint {
            k,
            kl: kl.value,
            std_error: kl.std_error,
            mean_log_likelihood: f.mean_log_likelihood,
            iterations: f.iterations,
            converged: f.converged,
        };
        tried.push((point, f.gmm, secs));
        progress(FitProgress {
            k,
            done: tried.len(),
            expected: expected.max(tried.len()),
        });
        Ok(kl.value)
    };
    match &settings.search {
        ComponentSearch::Scan { .. } | ComponentSearch::Fixed(_) => {
            for &k in &initial {
                fit(k, &mut tried)?;
            }
        }
        ComponentSearch::Bisection { min, max } => {
            let kl_max = fit(*max, &mut tried)?;
            let se_max = tried.last().map_or(0.0, |t| t.0.std_error);
            let (mut lo, mut hi) = (*min, *max);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                let kl = fit(mid, &mut tried)?;
                let se = tried
                    .iter()
                    .find(|t| t.0.k == mid)
                    .map_or(0.0, |t| t.0.std_error);
                if kl <= kl_max + settings.kl_tolerance.max(2.0 * se.max(se_max)) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            fit(lo, &mut tried)?;
        }
    }
    tried.sort_by_key(|t| t.0.k);
    let curve: Vec<KlPoint> = tried.iter().map(|t| t.0).collect();
    let idx = choose(&curve, settings.kl_tolerance).unwrap_or(0);
    let fit_seconds = tried.iter().map(|t| t.2).collect();
    let gmm = tried.swap_remove(idx).1;
    Ok(Selection {
        chosen_k: curve[idx].k,
        gmm,
        curve,
        kde_bandwidth: kde.bandwidth(),
        fit_seconds,
    })
}
