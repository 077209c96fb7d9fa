//! Expectation-maximization for Gaussian mixtures with full covariances (Dempster et al. 1977).
//!
//! - **Initialization**: k-means++ seeding (Arthur & Vassilvitskii 2007) from a seeded stream, then
//!   Lloyd iterations until the assignments stop changing or the centres move by less than
//!   [`EmSettings::kmeans_tol`] (relative to the data variance; at most [`EmSettings::kmeans_max_iter`]);
//!   the hard clusters give the initial weights, means and covariances (as scikit-learn's `kmeans`
//!   initialization does).
//! - **Covariance floor**: [`EmSettings::reg_covar`] is added to the diagonal of every covariance
//!   after each M-step (absolute, in squared data units; default `1e-6`, scikit-learn's default), so
//!   that a component collapsing onto few points keeps an SPD covariance. Counts get `10 eps` added.
//! - **Convergence**: stop when the mean log-likelihood per sample changes by less than
//!   [`EmSettings::tol`] (default `1e-3`) between iterations.
//! - **Restarts**: [`EmSettings::restarts`] independent initializations; the fit with the highest final
//!   mean log-likelihood is kept. The default is 3: restarts cost time linearly (bench
//!   `occupancy/em_20000x3_k7_*`, 2-core machine under load: 29 ms for one initialization, 126 ms
//!   for three), and one fit matches scikit-learn's default `n_init = 1` (0.30 s for the same fit).
//!   Learning keeps 3 because single fits land in worse local optima often enough to make the KL
//!   curve jagged; `stride learn --restarts 1` trades that for speed (it is recorded in the JSON).
//! - **Numerics**: the E-step is a log-sum-exp over components (responsibilities below
//!   `e^-50 ≈ 2e-22` times the largest are set to zero, skipping their `exp`); the M-step statistics are accumulated
//!   relative to the previous means (shifted sums), which avoids the cancellation of
//!   `E[x x^T] - mu mu^T`. E and M are fused in one pass over the data.
//! - **Parallelism and determinism**: the data are cut into fixed chunks of [`CHUNK`] samples, each
//!   chunk accumulates its own statistics in parallel (rayon), and the chunk sums are added in chunk
//!   order. The result therefore does not depend on the number of threads, bit for bit.
//! - **No allocation in the loop**: all buffers are sized once per fit.

use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::OccupancyRng;
use super::gmm::GaussianMixture;
use super::linalg::{cholesky_in_place, exp_nonpos, lower_inverse, stream_seed};

/// Number of samples per parallel chunk. Fixed (not derived from the thread count) for determinism.
pub const CHUNK: usize = 1024;

/// Responsibilities with `log r_k - max_j log r_j < -RESP_CUTOFF` are set to zero.
const RESP_CUTOFF: f64 = 50.0;

const TAG_INIT: u64 = 0x454d_5f49_4e49_5400; // "EM_INIT"

/// Settings of [`fit_gmm`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct EmSettings {
    /// Convergence tolerance on the change of the mean log-likelihood per sample (nats).
    pub tol: f64,
    /// Maximum number of EM iterations per restart.
    pub max_iter: usize,
    /// Number of independent initializations (at least 1); the best likelihood is kept.
    pub restarts: usize,
    /// Added to the diagonal of each covariance (squared data units).
    pub reg_covar: f64,
    /// Maximum number of Lloyd iterations of the k-means initialization.
    pub kmeans_max_iter: usize,
    /// Lloyd iterations stop when the summed squared shift of the centres falls below
    /// `kmeans_tol` times the mean per-axis variance of the data (scikit-learn's rule).
    pub kmeans_tol: f64,
    /// Seed of the initializations (restart `r` uses the stream `(seed, r)`).
    pub seed: u64,
}

impl Default for EmSettings {
    fn default() -> Self {
        EmSettings {
            tol: 1e-3,
            max_iter: 300,
            restarts: 3,
            reg_covar: 1e-6,
            kmeans_max_iter: 100,
            kmeans_tol: 1e-4,
            seed: 0,
        }
    }
}

/// Result of [`fit_gmm`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmFit {
    /// The best mixture over the restarts.
    pub gmm: GaussianMixture,
    /// Its mean log-likelihood per sample on the training data.
    pub mean_log_likelihood: f64,
    /// EM iterations of the kept restart.
    pub iterations: usize,
    /// Whether the kept restart met the tolerance before `max_iter`.
    pub converged: bool,
    /// Index of the kept restart.
    pub best_restart: usize,
    /// Final mean log-likelihood of every restart, in order.
    pub restart_log_likelihoods: Vec<f64>,
}

/// Working parameters in flat arrays (row-major), refreshed in place.
struct Params {
    d: usize,
    k: usize,
    weights: Vec<f64>,
    means: Vec<f64>,
    covs: Vec<f64>,
    prec_chol: Vec<f64>,
    log_norm: Vec<f64>,
    chol: Vec<f64>,
    /// Packed copies for the 3-D kernel (filled when `d == 3`).
    packed3: Vec<Comp3>,
}

/// One component in the 3-D kernel: mean, packed lower triangle of `P_k`, log-normalizer.
#[derive(Debug, Clone, Copy, Default)]
struct Comp3 {
    mu: [f64; 3],
    p: [f64; 6],
    ln: f64,
}

impl Params {
    fn new(d: usize, k: usize) -> Self {
        Params {
            d,
            k,
            weights: vec![0.0; k],
            means: vec![0.0; k * d],
            covs: vec![0.0; k * d * d],
            prec_chol: vec![0.0; k * d * d],
            log_norm: vec![0.0; k],
            chol: vec![0.0; d * d],
            packed3: vec![Comp3::default(); if d == 3 { k } else { 0 }],
        }
    }

    /// Recomputes `P_k` and the log-normalizers from weights and covariances.
    fn refresh(&mut self) -> Result<(), OccupancyError> {
        let d = self.d;
        let dd = d * d;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for c in 0..self.k {
            self.chol.copy_from_slice(&self.covs[c * dd..(c + 1) * dd]);
            if !cholesky_in_place(d, &mut self.chol) {
                return Err(OccupancyError::NotPositiveDefinite { component: c });
            }
            lower_inverse(d, &self.chol, &mut self.prec_chol[c * dd..(c + 1) * dd]);
            let log_det: f64 = (0..d).map(|i| self.chol[i * d + i].ln()).sum();
            self.log_norm[c] = self.weights[c].ln() - d as f64 * half_log_2pi - log_det;
        }
        if d == 3 {
            for (c, pc) in self.packed3.iter_mut().enumerate() {
                let m = &self.means[c * 3..c * 3 + 3];
                let q = &self.prec_chol[c * 9..c * 9 + 9];
                *pc = Comp3 {
                    mu: [m[0], m[1], m[2]],
                    p: [q[0], q[3], q[4], q[6], q[7], q[8]],
                    ln: self.log_norm[c],
                };
            }
        }
        Ok(())
    }

    /// M-step from summed statistics `[ll, nk(K), s1(K d), s2(K d d)]` (shifted by the old means).
    fn update_from(&mut self, stats: &[f64], n: usize, reg: f64) -> Result<(), OccupancyError> {
        let (d, k) = (self.d, self.k);
        let dd = d * d;
        let nk = &stats[1..1 + k];
        let s1 = &stats[1 + k..1 + k + k * d];
        let s2 = &stats[1 + k + k * d..1 + k + k * d + k * dd];
        for c in 0..k {
            let nc = nk[c] + 10.0 * f64::EPSILON;
            self.weights[c] = nc / n as f64;
            let cov = &mut self.covs[c * dd..(c + 1) * dd];
            for i in 0..d {
                let di = s1[c * d + i] / nc;
                for j in i..d {
                    let dj = s1[c * d + j] / nc;
                    let v = s2[c * dd + i * d + j] / nc - di * dj;
                    cov[i * d + j] = v;
                    cov[j * d + i] = v;
                }
                cov[i * d + i] += reg;
            }
            for i in 0..d {
                self.means[c * d + i] += s1[c * d + i] / nc;
            }
        }
        self.refresh()
    }
}

/// Per-chunk buffers: statistics and scratch.
struct ChunkWs {
    /// `[ll, nk(K), s1(K d), s2(K d d)]`.
    stats: Vec<f64>,
    /// Log-probabilities / responsibilities (K).
    lp: Vec<f64>,
    /// Differences `x - mu_k` (K d).
    diff: Vec<f64>,
    /// The chunk's samples by columns (3-D kernel only; empty otherwise).
    soa: Vec<f64>,
    /// Per-block log-probabilities / responsibilities, `K x BLOCK3` (3-D kernel only).
    lbuf: Vec<f64>,
}

fn stats_len(d: usize, k: usize) -> usize {
    1 + k + k * d + k * d * d
}

/// Fused E+M pass over one chunk: log-likelihood and responsibility-weighted shifted sums.
/// `DC` is the dimension when known at compile time (0 for the dynamic fallback).
fn soft_pass<const DC: usize>(
    d_rt: usize,
    p: &Params,
    data: &[f64],
    ws: &mut ChunkWs,
    accumulate: bool,
) {
    let d = if DC > 0 { DC } else { d_rt };
    let k = p.k;
    let dd = d * d;
    ws.stats.fill(0.0);
    let (ll, rest) = ws.stats.split_at_mut(1);
    let (nk, rest) = rest.split_at_mut(k);
    let (s1, s2) = rest.split_at_mut(k * d);
    let lp = &mut ws.lp[..];
    let diff = &mut ws.diff[..];
    let mut ll_acc = 0.0;
    for x in data.chunks_exact(d) {
        let mut m = f64::NEG_INFINITY;
        for c in 0..k {
            let mu = &p.means[c * d..c * d + d];
            let pc = &p.prec_chol[c * dd..c * dd + dd];
            let df = &mut diff[c * d..c * d + d];
            for i in 0..d {
                df[i] = x[i] - mu[i];
            }
            let mut maha = 0.0;
            for i in 0..d {
                let mut z = 0.0;
                for j in 0..=i {
                    z += pc[i * d + j] * df[j];
                }
                maha += z * z;
            }
            let l = p.log_norm[c] - 0.5 * maha;
            lp[c] = l;
            if l > m {
                m = l;
            }
        }
        let mut s = 0.0;
        for v in lp.iter_mut() {
            let e = *v - m;
            *v = if e > -RESP_CUTOFF { exp_nonpos(e) } else { 0.0 };
            s += *v;
        }
        ll_acc += m + s.ln();
        if !accumulate {
            continue;
        }
        let inv = 1.0 / s;
        for c in 0..k {
            let r = lp[c] * inv;
            nk[c] += r;
            let df = &diff[c * d..c * d + d];
            let s1c = &mut s1[c * d..c * d + d];
            let s2c = &mut s2[c * dd..c * dd + dd];
            for i in 0..d {
                let ri = r * df[i];
                s1c[i] += ri;
                for j in i..d {
                    s2c[i * d + j] += ri * df[j];
                }
            }
        }
    }
    ll[0] = ll_acc;
}

/// Samples per block of the 3-D kernel.
const BLOCK3: usize = 32;

/// [`soft_pass`] specialized for `d = 3`: the chunk is stored by columns and processed in blocks of
/// [`BLOCK3`] samples, component by component, so the Mahalanobis distances, the maxima and the
/// exponentials run as vectorizable loops over samples. Same statistics and layout as [`soft_pass`].
fn soft_pass3(p: &Params, ws: &mut ChunkWs, accumulate: bool) {
    let k = p.k;
    let m = ws.soa.len() / 3;
    let (x0s, rest) = ws.soa.split_at(m);
    let (x1s, x2s) = rest.split_at(m);
    ws.stats.fill(0.0);
    let (ll, rest) = ws.stats.split_at_mut(1);
    let (nk, rest) = rest.split_at_mut(k);
    let (s1, s2) = rest.split_at_mut(k * 3);
    let lbuf = &mut ws.lbuf[..k * BLOCK3];
    let comps = &p.packed3[..k];
    let mut ll_acc = 0.0;
    for start in (0..m).step_by(BLOCK3) {
        let b = BLOCK3.min(m - start);
        let (x0, x1, x2) = (
            &x0s[start..start + b],
            &x1s[start..start + b],
            &x2s[start..start + b],
        );
        let mut mx = [f64::NEG_INFINITY; BLOCK3];
        for (c, lc) in comps.iter().zip(lbuf.chunks_exact_mut(BLOCK3)) {
            for j in 0..b {
                let (d0, d1, d2) = (x0[j] - c.mu[0], x1[j] - c.mu[1], x2[j] - c.mu[2]);
                let z0 = c.p[0] * d0;
                let z1 = c.p[1] * d0 + c.p[2] * d1;
                let z2 = c.p[3] * d0 + c.p[4] * d1 + c.p[5] * d2;
                let l = c.ln - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2);
                lc[j] = l;
                mx[j] = if l > mx[j] { l } else { mx[j] };
            }
        }
        let mut sum = [0.0; BLOCK3];
        for lc in lbuf.chunks_exact_mut(BLOCK3) {
            for j in 0..b {
                let e = lc[j] - mx[j];
                let r = if e > -RESP_CUTOFF { exp_nonpos(e) } else { 0.0 };
                lc[j] = r;
                sum[j] += r;
            }
        }
        for j in 0..b {
            ll_acc += mx[j] + sum[j].ln();
        }
        if !accumulate {
            continue;
        }
        let mut inv = [0.0; BLOCK3];
        for j in 0..b {
            inv[j] = 1.0 / sum[j];
        }
        for ((((c, lc), n), a), s) in comps
            .iter()
            .zip(lbuf.chunks_exact(BLOCK3))
            .zip(nk.iter_mut())
            .zip(s1.chunks_exact_mut(3))
            .zip(s2.chunks_exact_mut(9))
        {
            // Ten independent sums: enough instruction-level parallelism without lanes.
            let mut acc = [0.0; 10];
            for j in 0..b {
                let r = lc[j] * inv[j];
                let (d0, d1, d2) = (x0[j] - c.mu[0], x1[j] - c.mu[1], x2[j] - c.mu[2]);
                let (r0, r1, r2) = (r * d0, r * d1, r * d2);
                acc[0] += r;
                acc[1] += r0;
                acc[2] += r1;
                acc[3] += r2;
                acc[4] += r0 * d0;
                acc[5] += r0 * d1;
                acc[6] += r0 * d2;
                acc[7] += r1 * d1;
                acc[8] += r1 * d2;
                acc[9] += r2 * d2;
            }
            *n += acc[0];
            a[0] += acc[1];
            a[1] += acc[2];
            a[2] += acc[3];
            s[0] += acc[4];
            s[1] += acc[5];
            s[2] += acc[6];
            s[4] += acc[7];
            s[5] += acc[8];
            s[8] += acc[9];
        }
    }
    ll[0] = ll_acc;
}

/// [`hard_pass`] specialized for `d = 3` on the column layout: vectorizable nearest-centre search
/// over blocks of samples, then a serial scatter of the statistics.
fn hard_pass3(p: &Params, labels: &mut [u32], ws: &mut ChunkWs) {
    let k = p.k;
    let m = ws.soa.len() / 3;
    let (x0s, rest) = ws.soa.split_at(m);
    let (x1s, x2s) = rest.split_at(m);
    ws.stats.fill(0.0);
    let (changed, rest) = ws.stats.split_at_mut(1);
    let (nk, rest) = rest.split_at_mut(k);
    let (s1, s2) = rest.split_at_mut(k * 3);
    let mu = &p.means[..k * 3];
    for start in (0..m).step_by(BLOCK3) {
        let b = BLOCK3.min(m - start);
        let (x0, x1, x2) = (
            &x0s[start..start + b],
            &x1s[start..start + b],
            &x2s[start..start + b],
        );
        let mut best = [0u32; BLOCK3];
        let mut best_d2 = [f64::INFINITY; BLOCK3];
        for (c, mc) in mu.chunks_exact(3).enumerate() {
            for j in 0..b {
                let (d0, d1, d2) = (x0[j] - mc[0], x1[j] - mc[1], x2[j] - mc[2]);
                let v = d0 * d0 + d1 * d1 + d2 * d2;
                let better = v < best_d2[j];
                best_d2[j] = if better { v } else { best_d2[j] };
                best[j] = if better { c as u32 } else { best[j] };
            }
        }
        for j in 0..b {
            let c = best[j] as usize;
            let lab = &mut labels[start + j];
            if *lab != best[j] {
                changed[0] += 1.0;
                *lab = best[j];
            }
            nk[c] += 1.0;
            let (d0, d1, d2) = (
                x0[j] - mu[c * 3],
                x1[j] - mu[c * 3 + 1],
                x2[j] - mu[c * 3 + 2],
            );
            let a = &mut s1[c * 3..c * 3 + 3];
            a[0] += d0;
            a[1] += d1;
            a[2] += d2;
            let q = &mut s2[c * 9..c * 9 + 9];
            q[0] += d0 * d0;
            q[1] += d0 * d1;
            q[2] += d0 * d2;
            q[4] += d1 * d1;
            q[5] += d1 * d2;
            q[8] += d2 * d2;
        }
    }
}

/// Hard (k-means) pass over one chunk: nearest centre, label changes, shifted sums.
/// Stats layout as in [`soft_pass`], with `ll` holding the number of changed labels.
fn hard_pass<const DC: usize>(
    d_rt: usize,
    p: &Params,
    data: &[f64],
    labels: &mut [u32],
    ws: &mut ChunkWs,
) {
    let d = if DC > 0 { DC } else { d_rt };
    let k = p.k;
    let dd = d * d;
    ws.stats.fill(0.0);
    let (changed, rest) = ws.stats.split_at_mut(1);
    let (nk, rest) = rest.split_at_mut(k);
    let (s1, s2) = rest.split_at_mut(k * d);
    for (x, lab) in data.chunks_exact(d).zip(labels.iter_mut()) {
        let mut best = 0usize;
        let mut best_d2 = f64::INFINITY;
        for c in 0..k {
            let mu = &p.means[c * d..c * d + d];
            let mut d2 = 0.0;
            for i in 0..d {
                let t = x[i] - mu[i];
                d2 += t * t;
            }
            if d2 < best_d2 {
                best_d2 = d2;
                best = c;
            }
        }
        if *lab != best as u32 {
            changed[0] += 1.0;
            *lab = best as u32;
        }
        let c = best;
        nk[c] += 1.0;
        let mu = &p.means[c * d..c * d + d];
        for i in 0..d {
            let di = x[i] - mu[i];
            s1[c * d + i] += di;
            for j in i..d {
                s2[c * dd + i * d + j] += di * (x[j] - mu[j]);
            }
        }
    }
}

/// Row-major `m x 3` to columns `[x0.., x1.., x2..]`.
fn columns3(x: &[f64]) -> Vec<f64> {
    let m = x.len() / 3;
    let mut out = vec![0.0; 3 * m];
    for (j, r) in x.chunks_exact(3).enumerate() {
        out[j] = r[0];
        out[m + j] = r[1];
        out[2 * m + j] = r[2];
    }
    out
}

/// Runs `f` on every chunk in parallel, then sums the chunk statistics in chunk order into `total`.
fn reduce_in_order(chunks: &[ChunkWs], total: &mut [f64]) {
    total.fill(0.0);
    for ws in chunks {
        for (t, s) in total.iter_mut().zip(&ws.stats) {
            *t += s;
        }
    }
}

struct Workspace {
    d: usize,
    chunks: Vec<ChunkWs>,
    total: Vec<f64>,
    labels: Vec<u32>,
    dist2: Vec<f64>,
}

impl Workspace {
    fn new(data: &[f64], n: usize, d: usize, k: usize) -> Self {
        let nc = n.div_ceil(CHUNK);
        let chunks = (0..nc)
            .map(|ci| ChunkWs {
                soa: if d == 3 {
                    columns3(&data[ci * CHUNK * 3..((ci + 1) * CHUNK).min(n) * 3])
                } else {
                    Vec::new()
                },
                lbuf: if d == 3 {
                    vec![0.0; k * BLOCK3]
                } else {
                    Vec::new()
                },
                stats: vec![0.0; stats_len(d, k)],
                lp: vec![0.0; k],
                diff: vec![0.0; k * d],
            })
            .collect();
        Workspace {
            d,
            chunks,
            total: vec![0.0; stats_len(d, k)],
            labels: vec![u32::MAX; n],
            dist2: vec![0.0; n],
        }
    }

    fn soft(&mut self, p: &Params, data: &[f64], accumulate: bool) -> f64 {
        let d = self.d;
        self.chunks
            .par_iter_mut()
            .zip(data.par_chunks(CHUNK * d))
            .for_each(|(ws, x)| match d {
                1 => soft_pass::<1>(d, p, x, ws, accumulate),
                2 => soft_pass::<2>(d, p, x, ws, accumulate),
                3 => soft_pass3(p, ws, accumulate),
                _ => soft_pass::<0>(d, p, x, ws, accumulate),
            });
        reduce_in_order(&self.chunks, &mut self.total);
        self.total[0]
    }

    fn hard(&mut self, p: &Params, data: &[f64]) -> f64 {
        let d = self.d;
        self.chunks
            .par_iter_mut()
            .zip(data.par_chunks(CHUNK * d))
            .zip(self.labels.par_chunks_mut(CHUNK))
            .for_each(|((ws, x), lab)| match d {
                1 => hard_pass::<1>(d, p, x, lab, ws),
                2 => hard_pass::<2>(d, p, x, lab, ws),
                3 => hard_pass3(p, lab, ws),
                _ => hard_pass::<0>(d, p, x, lab, ws),
            });
        reduce_in_order(&self.chunks, &mut self.total);
        self.total[0]
    }
}

/// Checks the data and settings shared by the fitting routines.
pub(crate) fn check_data(
    data: &[f64],
    dim: usize,
    min_rows: usize,
) -> Result<usize, OccupancyError> {
    if dim == 0 {
        return Err(OccupancyError::DimensionMismatch {
            what: "data dimension",
            expected: 1,
            got: 0,
        });
    }
    if !data.len().is_multiple_of(dim) {
        return Err(OccupancyError::DimensionMismatch {
            what: "data length (multiple of the dimension)",
            expected: data.len().div_ceil(dim) * dim,
            got: data.len(),
        });
    }
    let n = data.len() / dim;
    if n < min_rows {
        return Err(OccupancyError::TooFewSamples {
            needed: min_rows,
            got: n,
        });
    }
    if let Some(&x) = data.iter().find(|x| !x.is_finite()) {
        return Err(OccupancyError::NonFinite {
            what: "data",
            value: x,
        });
    }
    Ok(n)
}

fn check_settings(s: &EmSettings) -> Result<(), OccupancyError> {
    if !(s.tol.is_finite() && s.tol > 0.0) {
        return Err(OccupancyError::InvalidSetting {
            field: "tol",
            value: s.tol.to_string(),
            reason: "must be > 0",
        });
    }
    if !(s.reg_covar.is_finite() && s.reg_covar >= 0.0) {
        return Err(OccupancyError::InvalidSetting {
            field: "reg_covar",
            value: s.reg_covar.to_string(),
            reason: "must be >= 0",
        });
    }
    if s.restarts == 0 {
        return Err(OccupancyError::InvalidSetting {
            field: "restarts",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    if s.max_iter == 0 {
        return Err(OccupancyError::InvalidSetting {
            field: "max_iter",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    Ok(())
}

/// k-means++ seeding: the first centre uniformly, each next one with probability proportional to the
/// squared distance to the nearest centre already chosen.
fn kmeans_pp(data: &[f64], d: usize, p: &mut Params, dist2: &mut [f64], rng: &mut OccupancyRng) {
    let n = data.len() / d;
    let first = rng.random_range(0..n);
    p.means[..d].copy_from_slice(&data[first * d..first * d + d]);
    for (i, x) in data.chunks_exact(d).enumerate() {
        dist2[i] = sq_dist(x, &p.means[..d]);
    }
    for c in 1..p.k {
        let total: f64 = dist2.iter().sum();
        let idx = if total > 0.0 {
            let u = rng.random::<f64>() * total;
            let mut acc = 0.0;
            let mut idx = n - 1;
            for (i, &w) in dist2.iter().enumerate() {
                acc += w;
                if u < acc {
                    idx = i;
                    break;
                }
            }
            idx
        } else {
            rng.random_range(0..n)
        };
        let (head, tail) = p.means.split_at_mut(c * d);
        let _ = head;
        tail[..d].copy_from_slice(&data[idx * d..idx * d + d]);
        let centre = &p.means[c * d..c * d + d];
        for (i, x) in data.chunks_exact(d).enumerate() {
            let v = sq_dist(x, centre);
            if v < dist2[i] {
                dist2[i] = v;
            }
        }
    }
}

/// Mean over the axes of the per-axis variance of the data.
fn mean_variance(data: &[f64], d: usize) -> f64 {
    let n = (data.len() / d) as f64;
    let mut tot = 0.0;
    for i in 0..d {
        let mean = data.iter().skip(i).step_by(d).sum::<f64>() / n;
        tot += data
            .iter()
            .skip(i)
            .step_by(d)
            .map(|v| (v - mean) * (v - mean))
            .sum::<f64>()
            / n;
    }
    tot / d as f64
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Fits a `k`-component Gaussian mixture with full covariances to row-major data (`n x dim`).
///
/// # Errors
/// [`OccupancyError::DimensionMismatch`] / [`OccupancyError::NonFinite`] on bad data,
/// [`OccupancyError::TooFewSamples`] if `n < max(k, 2)`, [`OccupancyError::InvalidSetting`] on bad
/// settings, [`OccupancyError::NotPositiveDefinite`] if a covariance degenerates (only possible
/// with `reg_covar = 0`).
pub fn fit_gmm(
    data: &[f64],
    dim: usize,
    k: usize,
    settings: &EmSettings,
) -> Result<EmFit, OccupancyError> {
    if k == 0 {
        return Err(OccupancyError::InvalidSetting {
            field: "k",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    check_settings(settings)?;
    let n = check_data(data, dim, k.max(2))?;
    let d = dim;
    let mut ws = Workspace::new(data, n, d, k);
    let data_var = mean_variance(data, d);
    let mut p = Params::new(d, k);
    let mut best: Option<(f64, Params, usize, bool, usize)> = None;
    let mut restart_lls = Vec::with_capacity(settings.restarts);
    for r in 0..settings.restarts {
        let mut rng = OccupancyRng::seed_from_u64(stream_seed(settings.seed, TAG_INIT, r as u64));
        initialize(data, &mut ws, &mut p, &mut rng, settings, data_var)?;
        let mut prev = f64::NEG_INFINITY;
        let mut converged = false;
        let mut iterations = 0;
        for _ in 0..settings.max_iter {
            iterations += 1;
            let ll = ws.soft(&p, data, true) / n as f64;
            let total = std::mem::take(&mut ws.total);
            let res = p.update_from(&total, n, settings.reg_covar);
            ws.total = total;
            res?;
            if (ll - prev).abs() < settings.tol {
                converged = true;
                break;
            }
            prev = ll;
        }
        let ll = ws.soft(&p, data, false) / n as f64;
        restart_lls.push(ll);
        // A NaN likelihood (degenerate restart) never wins over a finite one.
        let better = best
            .as_ref()
            .is_none_or(|b| ll > b.0 || (b.0.is_nan() && !ll.is_nan()));
        if better {
            let kept = std::mem::replace(&mut p, Params::new(d, k));
            best = Some((ll, kept, iterations, converged, r));
        }
    }
    let Some((ll, p, iterations, converged, best_restart)) = best else {
        return Err(OccupancyError::InvalidSetting {
            field: "restarts",
            value: "0".into(),
            reason: "must be >= 1",
        });
    };
    let gmm = GaussianMixture::new(d, p.weights, p.means, p.covs)?;
    Ok(EmFit {
        gmm,
        mean_log_likelihood: ll,
        iterations,
        converged,
        best_restart,
        restart_log_likelihoods: restart_lls,
    })
}

/// k-means++ then Lloyd iterations, then weights, means and covariances of the hard clusters.
fn initialize(
    data: &[f64],
    ws: &mut Workspace,
    p: &mut Params,
    rng: &mut OccupancyRng,
    s: &EmSettings,
    data_var: f64,
) -> Result<(), OccupancyError> {
    let (d, k) = (p.d, p.k);
    let n = data.len() / d;
    kmeans_pp(data, d, p, &mut ws.dist2, rng);
    ws.labels.fill(u32::MAX);
    let mut iter = 0;
    loop {
        let changed = ws.hard(p, data);
        // Lloyd update of the centres from the shifted sums.
        let nk = &ws.total[1..1 + k];
        let s1 = &ws.total[1 + k..1 + k + k * d];
        let shift: f64 = (0..k)
            .filter(|&c| nk[c] > 0.0)
            .map(|c| (0..d).map(|i| (s1[c * d + i] / nk[c]).powi(2)).sum::<f64>())
            .sum();
        let done = changed == 0.0 || iter >= s.kmeans_max_iter || shift <= s.kmeans_tol * data_var;
        if done {
            break;
        }
        for c in 0..k {
            if nk[c] > 0.0 {
                for i in 0..d {
                    p.means[c * d + i] += s1[c * d + i] / nk[c];
                }
            }
        }
        iter += 1;
    }
    // The last hard pass assigned each point to its nearest centre and accumulated its statistics
    // relative to those centres: one M-step with hard responsibilities gives the initial mixture.
    let total = std::mem::take(&mut ws.total);
    let res = p.update_from(&total, n, s.reg_covar);
    ws.total = total;
    res
}
