//! Minimum-volume enclosing ellipsoids (Löwner-John, thesis eq. 4.19).
//!
//! [`MveeSolver`] solves the dual `max log det sum_i u_i q_i q_i^T` over the simplex with the
//! Todd-Yildirim (Khachiyan with away steps) coordinate algorithm. Rank-one Sherman-Morrison updates keep
//! each iteration at `O(n^2 + N n)` flops. Near the optimum, Newton steps on the current support (gradient
//! `kappa_i = q_i^T M^-1 q_i`, Hessian `-(q_i^T M^-1 q_j)^2`, safeguarded by a log-det increase test)
//! replace the slow linear tail of the coordinate method; the stopping test stays the coordinate one.
//! - centred problem (ellipsoid centred at 0, step iv): the ellipsoid is `{x: x^T (n M)^{-1} x <= 1}`;
//! - general problem (step ii): lift `q_i = (z_i, 1)`; then `c = sum u_i z_i` and
//!   `A = ((sum u_i z_i z_i^T - c c^T) d)^{-1}`, the ellipsoid being `{z: (z - c)^T A (z - c) <= 1}`.
//!
//! [`mvee_conic`] is the independent check: the same problem as a conic program for Clarabel, with the
//! ellipsoid written `{z: ||R z - g|| <= 1}`, `R` upper triangular with positive diagonal (a Cholesky
//! factor, so every ellipsoid has exactly one such `R`), `max sum_j log R_jj` through exponential cones
//! `(t_j, 1, R_jj) in K_exp` and the containment through `(1, R z_i - g) in SOC(d + 1)`.
// Index loops mirror the matrix formulas in these small dense kernels.
#![allow(clippy::needless_range_loop)]
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{ExponentialConeT, SecondOrderConeT},
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::CwcError;

/// An ellipsoid `{z: (z - center)^T shape (z - center) <= 1}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ellipsoid {
    /// Centre.
    pub center: DVector<f64>,
    /// Symmetric positive definite shape matrix.
    pub shape: DMatrix<f64>,
}

impl Ellipsoid {
    /// `log` of the volume divided by the unit-ball volume: `-1/2 log det shape`.
    ///
    /// Returns NaN if the shape is not positive definite.
    pub fn log_volume_ratio(&self) -> f64 {
        match self.shape.clone().cholesky() {
            Some(ch) => -ch.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
            None => f64::NAN,
        }
    }

    /// `(z - c)^T A (z - c)`: at most 1 inside.
    pub fn level(&self, z: &DVector<f64>) -> f64 {
        let e = z - &self.center;
        e.dot(&(&self.shape * &e))
    }
}

/// Settings of the MVEE algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MveeSettings {
    /// Stop when `max kappa <= n (1 + tol)` and `min_{u_i > 0} kappa >= n (1 - tol)`. The log-volume is then
    /// within `n log(1 + tol)` of the optimum.
    pub tol: f64,
    /// Iteration cap.
    pub max_iter: usize,
}

impl Default for MveeSettings {
    fn default() -> Self {
        Self {
            tol: 1e-6,
            max_iter: 100_000,
        }
    }
}

/// The MVEE algorithm with its settings; records the iteration count of the last solve.
///
/// Each solve allocates a few small matrices (points x dimension); it runs once per contact phase, not in
/// the membership hot path.
#[derive(Debug, Clone, Default)]
pub struct MveeSolver {
    /// Iterations used by the last solve.
    pub iterations: usize,
    /// Weights `u` of the last solve's dual (the contact weights of the optimal ellipsoid).
    pub last_weights: Option<DVector<f64>>,
    /// Start the next solve from [`Self::last_weights`] when the point count matches (the CWC procedure
    /// solves a sequence of nearby problems on the same rays).
    pub warm_start: bool,
    /// Settings.
    pub settings: MveeSettings,
}

impl MveeSolver {
    /// A solver with the given settings.
    pub fn new(settings: MveeSettings) -> Self {
        Self {
            iterations: 0,
            settings,
            last_weights: None,
            warm_start: false,
        }
    }

    /// The minimum-volume ellipsoid centred at the origin containing the columns of `z`.
    ///
    /// # Errors
    /// [`CwcError::NotFullDimensional`] if the points do not span the space,
    /// [`CwcError::DimensionMismatch`] if `z` does not fit the workspace,
    /// [`CwcError::EllipsoidNotConverged`] at the iteration cap.
    pub fn centered(&mut self, z: &DMatrix<f64>) -> Result<Ellipsoid, CwcError> {
        let d = z.nrows();
        Self::check(z)?;
        let (m, u) = self.run(z.clone())?;
        self.last_weights = Some(u);
        let shape = m
            .try_inverse()
            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?
            / d as f64;
        Ok(Ellipsoid {
            center: DVector::zeros(d),
            shape,
        })
    }

    /// The minimum-volume ellipsoid (any centre) containing the columns of `z`.
    ///
    /// # Errors
    /// As [`Self::centered`].
    pub fn general(&mut self, z: &DMatrix<f64>) -> Result<Ellipsoid, CwcError> {
        let d = z.nrows();
        Self::check(z)?;
        let np = z.ncols();
        let mut q = DMatrix::from_element(d + 1, np, 1.0);
        q.view_mut((0, 0), (d, np)).copy_from(z);
        let (_, u) = self.run(q)?;
        self.last_weights = Some(u.clone());
        let zz = z;
        let center: DVector<f64> = zz * &u;
        let mut cov = DMatrix::zeros(d, d);
        for j in 0..np {
            if u[j] > 0.0 {
                let c = zz.column(j);
                cov.ger(u[j], &c, &c, 1.0);
            }
        }
        cov.ger(-1.0, &center, &center, 1.0);
        let shape = cov
            .try_inverse()
            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?
            / d as f64;
        Ok(Ellipsoid { center, shape })
    }

    fn check(z: &DMatrix<f64>) -> Result<(), CwcError> {
        if z.ncols() <= z.nrows() {
            return Err(CwcError::DimensionMismatch {
                what: "MVEE points (need more points than dimensions)",
                expected: z.nrows() + 1,
                got: z.ncols(),
            });
        }
        if z.iter().any(|v| !v.is_finite()) {
            return Err(CwcError::NonFinite {
                what: "MVEE points",
            });
        }
        Ok(())
    }

    /// Runs the algorithm on the columns of `q`; returns `M(u) = sum u q q^T` and `u`.
    fn run(&mut self, q: DMatrix<f64>) -> Result<(DMatrix<f64>, DVector<f64>), CwcError> {
        let (n, np) = q.shape();
        let uniform = DVector::from_element(np, 1.0 / np as f64);
        let spread = |u: &DVector<f64>| {
            let m = scatter(&q, u);
            let eig = m.clone().symmetric_eigen();
            let (lo, hi) = eig
                .eigenvalues
                .iter()
                .fold((f64::INFINITY, 0.0_f64), |(a, b), &v| (a.min(v), b.max(v)));
            (m, lo, hi)
        };
        let (mut m, lo, hi) = spread(&uniform);
        if lo.is_nan() || lo <= 1e-12 * hi {
            return Err(CwcError::NotFullDimensional {
                rank_ratio: lo / hi,
            });
        }
        let mut u = uniform;
        if self.warm_start
            && let Some(w) = self.last_weights.as_ref().filter(|w| w.len() == np)
        {
            // A warm start keeps its support; it must still give a well-conditioned M.
            let (mw, lo, hi) = spread(w);
            if lo > 1e-9 * hi {
                u = w.clone();
                m = mw;
            }
        }
        let mut minv = m
            .try_inverse()
            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?;
        let nf = n as f64;
        let tol = self.settings.tol;
        let mut kappa = DVector::zeros(np);
        let refresh = |minv: &DMatrix<f64>, kappa: &mut DVector<f64>| {
            for j in 0..np {
                let c = q.column(j);
                kappa[j] = c.dot(&(minv * c));
            }
        };
        refresh(&minv, &mut kappa);
        let mut w = vec![0.0; n];
        let mut g = vec![0.0; np];
        let mut it = 0;
        let mut next_newton = 0;
        loop {
            let (mut jmax, mut kmax) = (0, f64::NEG_INFINITY);
            let (mut jmin, mut kmin) = (usize::MAX, f64::INFINITY);
            for j in 0..np {
                if kappa[j] > kmax {
                    kmax = kappa[j];
                    jmax = j;
                }
                if u[j] > 0.0 && kappa[j] < kmin {
                    kmin = kappa[j];
                    jmin = j;
                }
            }
            let up_gap = kmax / nf - 1.0;
            let away_gap = 1.0 - kmin / nf;
            if up_gap <= tol && away_gap <= tol {
                break;
            }
            if it >= self.settings.max_iter {
                return Err(CwcError::EllipsoidNotConverged {
                    iterations: it,
                    gap: up_gap.max(away_gap),
                });
            }
            it += 1;
            // Exact line search on log det along e_j - u: lambda = (kappa_j / n - 1) / (kappa_j - 1).
            let (j, lambda) = if up_gap >= away_gap {
                (jmax, (kmax / nf - 1.0) / (kmax - 1.0))
            } else {
                // Away step, never driving u_j below zero. With kappa_j <= 1 (possible for points near the
                // centre of a centred problem) log det grows all the way to the bound: drop the point.
                let drop = -u[jmin] / (1.0 - u[jmin]);
                let l = if kmin <= 1.0 {
                    drop
                } else {
                    ((kmin / nf - 1.0) / (kmin - 1.0)).max(drop)
                };
                (jmin, l)
            };
            let kj = kappa[j];
            let t = lambda / (1.0 - lambda);
            let denom = 1.0 + t * kj;
            let s = 1.0 / (1.0 - lambda);
            // Plain slice loops: nalgebra's dynamic gemv/ger overheads dominate at these tiny sizes.
            {
                let qs = q.as_slice();
                let qj = &qs[j * n..(j + 1) * n];
                let mi = minv.as_mut_slice();
                for (r, wr) in w.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for c in 0..n {
                        acc += mi[c * n + r] * qj[c];
                    }
                    *wr = acc;
                }
                for (i, gi) in g.iter_mut().enumerate() {
                    let qi = &qs[i * n..(i + 1) * n];
                    let mut acc = 0.0;
                    for c in 0..n {
                        acc += qi[c] * w[c];
                    }
                    *gi = acc;
                }
                let coef = t / denom;
                for c in 0..n {
                    for r in 0..n {
                        mi[c * n + r] = s * (mi[c * n + r] - coef * w[r] * w[c]);
                    }
                }
                for i in 0..np {
                    kappa[i] = s * (kappa[i] - coef * g[i] * g[i]);
                }
                let keep = 1.0 - lambda;
                for ui in u.iter_mut() {
                    *ui *= keep;
                }
            }
            u[j] += lambda;
            if u[j] < 1e-14 {
                u[j] = 0.0;
            }
            // Near the optimum, a Newton step on the current support converges quadratically where the
            // coordinate steps crawl; it is kept only if it increases log det.
            // A failed attempt (singular Hessian, wrong support) backs off 25 iterations.
            if it >= next_newton && up_gap.max(away_gap) < 1e-2 {
                match newton_polish(&q, &u) {
                    Some(un) => {
                        next_newton = it + 1;
                        u = un;
                        let m = scatter(&q, &u);
                        minv = m
                            .try_inverse()
                            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?;
                        refresh(&minv, &mut kappa);
                        continue;
                    }
                    None => next_newton = it + 25,
                }
            }
            // Re-factorise now and then so rounding in the rank-one updates cannot accumulate.
            if it % 200 == 0 {
                let m = scatter(&q, &u);
                minv = m
                    .try_inverse()
                    .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?;
                refresh(&minv, &mut kappa);
            }
        }
        self.iterations = it;
        let m = scatter(&q, &u);
        Ok((m, u))
    }
}

/// One Newton step on `max log det M(u)` restricted to the support `S` of `u` and `sum u = 1`:
/// gradient `kappa_i = q_i^T M^-1 q_i`, Hessian `-(q_i^T M^-1 q_j)^2`. The step is cut to keep `u >= 0`
/// (a weight that reaches 0 leaves the support) and returned only if it increases log det.
fn newton_polish(q: &DMatrix<f64>, u: &DVector<f64>) -> Option<DVector<f64>> {
    let support: Vec<usize> = (0..u.len()).filter(|&j| u[j] > 0.0).collect();
    let m = support.len();
    let n = q.nrows();
    if m < 2 || m > n * (n + 1) / 2 {
        // More support points than the dimension of symmetric matrices: the Hessian is singular.
        return None;
    }
    let logdet = |u: &DVector<f64>| {
        scatter(q, u)
            .cholesky()
            .map(|c| 2.0 * c.l().diagonal().map(f64::ln).sum())
    };
    let f0 = logdet(u)?;
    let minv = scatter(q, u).try_inverse()?;
    let qs = DMatrix::from_fn(n, m, |r, c| q[(r, support[c])]);
    let g = qs.transpose() * &minv * &qs;
    let h = g.map(|v| v * v);
    let kappa = DVector::from_fn(m, |i, _| g[(i, i)]);
    let chol = h.cholesky()?;
    let hk = chol.solve(&kappa);
    let h1 = chol.solve(&DVector::from_element(m, 1.0));
    let nu = hk.sum() / h1.sum();
    let delta = hk - h1 * nu;
    let mut step: f64 = 1.0;
    for (i, &j) in support.iter().enumerate() {
        if delta[i] < 0.0 {
            step = step.min(-u[j] / delta[i]);
        }
    }
    for _ in 0..20 {
        let mut un = u.clone();
        for (i, &j) in support.iter().enumerate() {
            un[j] = (u[j] + step * delta[i]).max(0.0);
            if un[j] < 1e-14 {
                un[j] = 0.0;
            }
        }
        let total = un.sum();
        un /= total;
        if let Some(f) = logdet(&un)
            && f > f0
        {
            return Some(un);
        }
        step *= 0.5;
    }
    None
}

/// `sum_j u_j q_j q_j^T` over the support of `u`.
fn scatter(q: &DMatrix<f64>, u: &DVector<f64>) -> DMatrix<f64> {
    let n = q.nrows();
    let mut m = DMatrix::zeros(n, n);
    for (j, &uj) in u.iter().enumerate() {
        if uj > 0.0 {
            let c = q.column(j);
            m.ger(uj, &c, &c, 1.0);
        }
    }
    m
}

/// The minimum-volume enclosing ellipsoid as a conic program solved by Clarabel (independent of
/// [`MveeSolver`]); `centered` fixes the centre at the origin.
///
/// # Errors
/// [`CwcError::ConicSolve`] if Clarabel does not report `Solved`.
pub fn mvee_conic(z: &DMatrix<f64>, centered: bool) -> Result<Ellipsoid, CwcError> {
    let d = z.nrows();
    let np = z.ncols();
    // Variables: R (upper triangle, column by column), then g (unless centred), then t.
    let mut ridx = vec![vec![usize::MAX; d]; d];
    let mut nv = 0;
    for (c, _) in (0..d).enumerate() {
        for row in ridx.iter_mut().take(c + 1) {
            row[c] = nv;
            nv += 1;
        }
    }
    let g0 = nv;
    if !centered {
        nv += d;
    }
    let t0 = nv;
    nv += d;
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    let mut row = 0;
    for p in 0..np {
        // s = (1, R z_p - g) in SOC(d + 1).
        b.push(1.0);
        row += 1;
        for r in 0..d {
            for c in r..d {
                ii.push(row);
                jj.push(ridx[r][c]);
                vv.push(-z[(c, p)]);
            }
            if !centered {
                ii.push(row);
                jj.push(g0 + r);
                vv.push(1.0);
            }
            b.push(0.0);
            row += 1;
        }
        cones.push(SecondOrderConeT(d + 1));
    }
    for j in 0..d {
        // s = (t_j, 1, R_jj) in K_exp  <=>  t_j <= log R_jj.
        ii.push(row);
        jj.push(t0 + j);
        vv.push(-1.0);
        b.push(0.0);
        b.push(1.0);
        ii.push(row + 2);
        jj.push(ridx[j][j]);
        vv.push(-1.0);
        b.push(0.0);
        row += 3;
        cones.push(ExponentialConeT());
    }
    let a = CscMatrix::new_from_triplets(row, nv, ii, jj, vv);
    let p = CscMatrix::zeros((nv, nv));
    let mut q = vec![0.0; nv];
    for v in q.iter_mut().skip(t0) {
        *v = -1.0;
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .build()
        .map_err(|e| CwcError::ConicSolve {
            what: "MVEE settings",
            status: format!("{e:?}"),
        })?;
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| CwcError::ConicSolve {
            what: "MVEE setup",
            status: format!("{e:?}"),
        })?;
    solver.solve();
    let sol = &solver.solution;
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(CwcError::ConicSolve {
            what: "MVEE",
            status: format!("{:?}", sol.status),
        });
    }
    let mut r = DMatrix::zeros(d, d);
    for rr in 0..d {
        for c in rr..d {
            r[(rr, c)] = sol.x[ridx[rr][c]];
        }
    }
    let center = if centered {
        DVector::zeros(d)
    } else {
        let g = DVector::from_iterator(d, (0..d).map(|k| sol.x[g0 + k]));
        r.clone()
            .try_inverse()
            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?
            * g
    };
    Ok(Ellipsoid {
        center,
        shape: r.transpose() * r,
    })
}
