//! A strict hierarchy of least-squares levels under bounds on the variables, solved exactly level by
//! level (a lexicographic QP, as the hierarchical QPs of Kanoun et al. 2011 and Escande et al. 2014):
//!
//! ```text
//! level k:  min_x ||A_k x - b_k||² + mu² ||x - x_{k-1}||²
//!           s.t.  A_j x = A_j x_j   for every level j < k   (their optimal task values are kept)
//!                 lower <= x <= upper                        (at every level)
//! ```
//!
//! `x_{k-1}` is the solution of the levels above (the start `x_0` is `0` projected on the bounds), and
//! the damping `mu` keeps the accelerations finite where a task is nearly singular (a stretched leg).
//! Without damping the optimal residual vector `A_k x - b_k` of each level is unique, so keeping the
//! task values of the levels above is exactly keeping their optimal residuals.
//!
//! Each level works in the null space of the levels above, `x = x_{k-1} + Z y` with `Z` orthonormal
//! (from a rank-revealing Householder QR of `(A_k Z)ᵀ`, the levels' task directions below
//! `rank_tolerance` of the largest left free), and runs a primal active-set method on the bounds: a
//! face's optimum is a damped least-squares solve in the null space of the active bounds, a step is cut
//! at the first bound it meets (which joins the active set), and at a face optimum a bound whose
//! multiplier has the wrong sign leaves it. The problem is dense and small (tens of variables and rows),
//! so each face costs a few small QR and Cholesky factorizations (faer) in workspaces allocated by
//! [`HierarchicalQp::new`]; [`HierarchicalQp::solve`] does not allocate.
use faer::reborrow::ReborrowMut;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

use super::dense::Dense;

/// Settings of [`HierarchicalQp`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HqpSettings {
    /// Damping `mu` of every level (units of the variables per unit of task row: with accelerations,
    /// an acceleration is at most `|b| / (2 mu)` along a singular direction). `0` is allowed when
    /// every face's least squares has full rank.
    pub damping: f64,
    /// A level's task directions whose QR pivot is below this fraction of the largest are not kept
    /// for the levels below (they are numerically dependent on the others).
    pub rank_tolerance: f64,
    /// Active-set iterations per level.
    pub max_iter: usize,
    /// Relative tolerance of the active set: a multiplier above `-tolerance` (scaled by the gradient)
    /// counts as nonnegative, a step component below it as zero.
    pub tolerance: f64,
}

impl Default for HqpSettings {
    fn default() -> Self {
        Self {
            damping: 1e-3,
            rank_tolerance: 1e-9,
            max_iter: 200,
            tolerance: 1e-11,
        }
    }
}

/// How a solve ended. The solution is feasible for the bounds in every case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HqpStatus {
    /// Every level reached its optimum.
    Solved,
    /// A level hit `max_iter` active-set iterations (its iterate is kept; the levels below go on).
    IterationLimit {
        /// The level.
        level: usize,
    },
    /// A least-squares factorization failed at a level (only without damping); the levels from it
    /// on were skipped.
    Breakdown {
        /// The level.
        level: usize,
    },
}

/// What one level reached.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LevelInfo {
    /// Rows of the level.
    pub rows: usize,
    /// `||A x - b||` at the returned solution.
    pub residual: f64,
    /// Rank of the level in the null space of the levels above (0 when nothing was left; for the
    /// last level, which is not factorized, the smaller of its rows and the free dimensions).
    pub rank: usize,
    /// Bounds active at the level's optimum.
    pub active_bounds: usize,
    /// Active-set iterations.
    pub iterations: usize,
}

/// One level's task data, to be filled before [`HierarchicalQp::solve`].
pub struct LevelMut<'a> {
    /// `A` (`rows x n`, column major).
    pub a: MatMut<'a, f64>,
    /// `b` (`rows`).
    pub b: &'a mut [f64],
}

#[derive(Debug, Clone)]
struct Workspace {
    z: Mat<f64>,
    z_next: Mat<f64>,
    m: Mat<f64>,
    bn: Mat<f64>,
    basis: Mat<f64>,
    frozen: Mat<f64>,
    zw: Mat<f64>,
    dense: Dense,
    res: Vec<f64>,
    e: Vec<f64>,
    y: Vec<f64>,
    yt: Vec<f64>,
    t: Vec<f64>,
    w: Vec<f64>,
    dx: Vec<f64>,
    scratch: Vec<f64>,
    active: Vec<(usize, bool)>,
    in_active: Vec<bool>,
}

/// The solver: sized once for at most `n` variables and each level's largest row count.
#[derive(Debug, Clone)]
pub struct HierarchicalQp {
    /// Variables of the next solve (at most `capacity`).
    n: usize,
    capacity: usize,
    settings: HqpSettings,
    a: Vec<Mat<f64>>,
    b: Vec<Vec<f64>>,
    rows: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    x: Vec<f64>,
    info: Vec<LevelInfo>,
    status: HqpStatus,
    ws: Workspace,
}

impl HierarchicalQp {
    /// A hierarchy of `max_rows.len()` levels over `n` variables, level `k` holding at most
    /// `max_rows[k]` rows. Bounds start infinite and every level empty.
    pub fn new(n: usize, max_rows: &[usize], settings: HqpSettings) -> Self {
        let mm = max_rows.iter().copied().max().unwrap_or(0).max(1);
        let big = n.max(mm);
        Self {
            n,
            capacity: n,
            settings,
            a: max_rows.iter().map(|&r| Mat::zeros(r, n)).collect(),
            b: max_rows.iter().map(|&r| vec![0.0; r]).collect(),
            rows: vec![0; max_rows.len()],
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
            x: vec![0.0; n],
            info: vec![LevelInfo::default(); max_rows.len()],
            status: HqpStatus::Solved,
            ws: Workspace {
                z: Mat::zeros(n, n),
                z_next: Mat::zeros(n, n),
                m: Mat::zeros(mm, n),
                bn: Mat::zeros(mm, n),
                basis: Mat::zeros(n, n),
                frozen: Mat::zeros(n, n),
                zw: Mat::zeros(n, n),
                dense: Dense::new(big, big),
                res: vec![0.0; mm],
                e: vec![0.0; mm],
                y: vec![0.0; n],
                yt: vec![0.0; n],
                t: vec![0.0; n],
                w: vec![0.0; big],
                dx: vec![0.0; n],
                scratch: vec![0.0; big],
                active: Vec::with_capacity(n),
                in_active: vec![false; n],
            },
        }
    }

    /// Number of variables of the next solve.
    pub fn variables(&self) -> usize {
        self.n
    }

    /// Uses the first `n` variables only (at most the size given to [`Self::new`]): the levels'
    /// matrices and the bounds are read over their first `n` columns and entries.
    ///
    /// # Panics
    /// When `n` exceeds the size given to [`Self::new`].
    pub fn set_variables(&mut self, n: usize) {
        assert!(
            n <= self.capacity,
            "{n} variables, sized for {}",
            self.capacity
        );
        self.n = n;
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.rows.len()
    }

    /// The settings.
    pub fn settings(&self) -> &HqpSettings {
        &self.settings
    }

    /// Sets the number of rows of `level` and returns its `A` and `b` to fill (their previous values
    /// are kept).
    ///
    /// # Panics
    /// When `level` is out of range or `rows` exceeds the level's size given to [`Self::new`].
    pub fn level_mut(&mut self, level: usize, rows: usize) -> LevelMut<'_> {
        assert!(
            rows <= self.a[level].nrows(),
            "level {level}: {rows} rows, sized for {}",
            self.a[level].nrows()
        );
        self.rows[level] = rows;
        let n = self.n;
        LevelMut {
            a: self.a[level].as_mut().submatrix_mut(0, 0, rows, n),
            b: &mut self.b[level][..rows],
        }
    }

    /// `A` and `b` of a level as last filled.
    pub fn level(&self, level: usize) -> (MatRef<'_, f64>, &[f64]) {
        let r = self.rows[level];
        (
            self.a[level].as_ref().submatrix(0, 0, r, self.n),
            &self.b[level][..r],
        )
    }

    /// Lower and upper bounds of the variables (infinite where unbounded).
    pub fn bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        let n = self.n;
        (&mut self.lower[..n], &mut self.upper[..n])
    }

    /// The solution of the last [`Self::solve`].
    pub fn solution(&self) -> &[f64] {
        &self.x[..self.n]
    }

    /// Per-level figures of the last [`Self::solve`].
    pub fn level_info(&self) -> &[LevelInfo] {
        &self.info
    }

    /// The status of the last [`Self::solve`].
    pub fn status(&self) -> HqpStatus {
        self.status
    }

    /// Solves the hierarchy (see the module docs). Bounds with `lower > upper` (rounding) are read as
    /// the single point `upper`.
    pub fn solve(&mut self) -> HqpStatus {
        let n = self.n;
        let tol = self.settings.tolerance;
        let mu2 = self.settings.damping * self.settings.damping;
        for i in 0..n {
            if self.lower[i] > self.upper[i] {
                self.lower[i] = self.upper[i];
            }
            self.x[i] = 0.0_f64.clamp(self.lower[i], self.upper[i]);
        }
        self.status = HqpStatus::Solved;
        let ws = &mut self.ws;
        let mut r = n;
        let mut z_identity = true;
        let last_nonempty = self.rows.iter().rposition(|&m| m > 0);
        let levels = self.rows.len();
        for k in 0..levels {
            let m = self.rows[k];
            self.info[k] = LevelInfo {
                rows: m,
                ..LevelInfo::default()
            };
            if m == 0 || r == 0 || matches!(self.status, HqpStatus::Breakdown { .. }) {
                continue;
            }
            let a = self.a[k].as_ref().submatrix(0, 0, m, n);
            let b = &self.b[k][..m];
            // M = A Z and the residual of the level's start.
            if z_identity {
                ws.m.as_mut().submatrix_mut(0, 0, m, n).copy_from(a);
            } else {
                faer::linalg::matmul::matmul(
                    ws.m.as_mut().submatrix_mut(0, 0, m, r),
                    Accum::Replace,
                    a,
                    ws.z.as_ref().submatrix(0, 0, n, r),
                    1.0,
                    Par::Seq,
                );
            }
            for i in 0..m {
                ws.res[i] = b[i] - (0..n).map(|j| a[(i, j)] * self.x[j]).sum::<f64>();
            }
            ws.y[..r].fill(0.0);
            for &(i, _) in &ws.active {
                ws.in_active[i] = false;
            }
            ws.active.clear();
            let mut iterations = 0;
            let mut converged = false;
            while iterations < self.settings.max_iter {
                iterations += 1;
                // The optimum yt of the level on the face of the active bounds.
                let mv = ws.m.as_ref().submatrix(0, 0, m, r);
                let ok = if ws.active.is_empty() {
                    ws.dense
                        .damped_lstsq(mv, &ws.res[..m], mu2, &mut ws.yt[..r], &mut ws.scratch)
                } else {
                    let na = ws.active.len();
                    for (c, &(i, _)) in ws.active.iter().enumerate() {
                        for j in 0..r {
                            ws.zw[(j, c)] = if z_identity {
                                f64::from(u8::from(i == j))
                            } else {
                                ws.z[(i, j)]
                            };
                        }
                    }
                    let p = r - na;
                    ws.dense.complement(
                        ws.zw.as_ref().submatrix(0, 0, r, na),
                        false,
                        0.0,
                        ws.basis.as_mut().submatrix_mut(0, 0, r, r),
                    );
                    let basis = ws.basis.as_ref().submatrix(0, 0, r, p);
                    faer::linalg::matmul::matmul(
                        ws.bn.as_mut().submatrix_mut(0, 0, m, p),
                        Accum::Replace,
                        mv,
                        basis,
                        1.0,
                        Par::Seq,
                    );
                    // t = Nᵀ y; e = res - M y + B t; then yt = y - N t + N w.
                    for c in 0..p {
                        ws.t[c] = (0..r).map(|j| basis[(j, c)] * ws.y[j]).sum();
                    }
                    let bn = ws.bn.as_ref().submatrix(0, 0, m, p);
                    for i in 0..m {
                        let my: f64 = (0..r).map(|j| mv[(i, j)] * ws.y[j]).sum();
                        let bt: f64 = (0..p).map(|c| bn[(i, c)] * ws.t[c]).sum();
                        ws.e[i] = ws.res[i] - my + bt;
                    }
                    let ok =
                        ws.dense
                            .damped_lstsq(bn, &ws.e[..m], mu2, &mut ws.w[..p], &mut ws.scratch);
                    for j in 0..r {
                        let nt: f64 = (0..p).map(|c| basis[(j, c)] * (ws.w[c] - ws.t[c])).sum();
                        ws.yt[j] = ws.y[j] + nt;
                    }
                    ok
                };
                if !ok {
                    self.status = HqpStatus::Breakdown { level: k };
                    break;
                }
                // The step towards yt, cut at the first bound it meets.
                let mut dy_max = 0.0_f64;
                for j in 0..r {
                    ws.t[j] = ws.yt[j] - ws.y[j];
                    dy_max = dy_max.max(ws.t[j].abs());
                }
                if z_identity {
                    ws.dx[..n].copy_from_slice(&ws.t[..n]);
                } else {
                    for i in 0..n {
                        ws.dx[i] = (0..r).map(|j| ws.z[(i, j)] * ws.t[j]).sum();
                    }
                }
                let dx_max = ws.dx[..n].iter().fold(0.0_f64, |s, d| s.max(d.abs()));
                let mut alpha = 1.0;
                let mut block: Option<(usize, bool)> = None;
                if dy_max > 0.0 {
                    let tiny = tol * (1.0 + dx_max);
                    for i in 0..n {
                        let d = ws.dx[i];
                        if ws.in_active[i] || d.abs() <= tiny {
                            continue;
                        }
                        let (bound, upper) = if d > 0.0 {
                            (self.upper[i], true)
                        } else {
                            (self.lower[i], false)
                        };
                        if bound.is_finite() && (self.x[i] + d - bound) * d > 0.0 {
                            let ai = ((bound - self.x[i]) / d).max(0.0);
                            if ai < alpha {
                                alpha = ai;
                                block = Some((i, upper));
                            }
                        }
                    }
                    for j in 0..r {
                        ws.y[j] += alpha * ws.t[j];
                    }
                    for i in 0..n {
                        self.x[i] += alpha * ws.dx[i];
                    }
                }
                if let Some((i, upper)) = block {
                    self.x[i] = if upper { self.upper[i] } else { self.lower[i] };
                    ws.active.push((i, upper));
                    ws.in_active[i] = true;
                    continue;
                }
                if ws.active.is_empty() {
                    converged = true;
                    break;
                }
                // Multipliers of the active bounds: Z_Wᵀ sigma = -g with g = Mᵀ (M y - res) + mu² y.
                for i in 0..m {
                    ws.e[i] = (0..r).map(|j| mv[(i, j)] * ws.y[j]).sum::<f64>() - ws.res[i];
                }
                let mut g_max = 0.0_f64;
                for j in 0..r {
                    let g = (0..m).map(|i| mv[(i, j)] * ws.e[i]).sum::<f64>() + mu2 * ws.y[j];
                    ws.t[j] = -g;
                    g_max = g_max.max(g.abs());
                }
                let na = ws.active.len();
                for (c, &(i, _)) in ws.active.iter().enumerate() {
                    for j in 0..r {
                        ws.zw[(j, c)] = if z_identity {
                            f64::from(u8::from(i == j))
                        } else {
                            ws.z[(i, j)]
                        };
                    }
                }
                if !ws.dense.damped_lstsq(
                    ws.zw.as_ref().submatrix(0, 0, r, na),
                    &ws.t[..r],
                    0.0,
                    &mut ws.w[..na],
                    &mut ws.scratch,
                ) {
                    self.status = HqpStatus::Breakdown { level: k };
                    break;
                }
                let mut worst: Option<(usize, f64)> = None;
                for (c, &(_, upper)) in ws.active.iter().enumerate() {
                    let mult = if upper { ws.w[c] } else { -ws.w[c] };
                    if mult < -tol * (1.0 + g_max) && worst.is_none_or(|(_, v)| mult < v) {
                        worst = Some((c, mult));
                    }
                }
                match worst {
                    None => {
                        converged = true;
                        break;
                    }
                    Some((c, _)) => {
                        let (i, _) = ws.active.swap_remove(c);
                        ws.in_active[i] = false;
                    }
                }
            }
            if matches!(self.status, HqpStatus::Breakdown { .. }) {
                continue;
            }
            if !converged && self.status == HqpStatus::Solved {
                self.status = HqpStatus::IterationLimit { level: k };
            }
            self.info[k].iterations = iterations;
            self.info[k].active_bounds = ws.active.len();
            // Keep this level's task values for the levels below: move in the null space of M only.
            if Some(k) == last_nonempty {
                self.info[k].rank = r.min(m);
                break;
            }
            let rank = ws.dense.complement(
                ws.m.as_ref().submatrix(0, 0, m, r).transpose(),
                true,
                self.settings.rank_tolerance,
                ws.frozen.as_mut().submatrix_mut(0, 0, r, r),
            );
            self.info[k].rank = rank;
            let free = r - rank;
            if z_identity {
                ws.z.as_mut()
                    .submatrix_mut(0, 0, n, free)
                    .copy_from(ws.frozen.as_ref().submatrix(0, 0, n, free));
                z_identity = false;
            } else {
                faer::linalg::matmul::matmul(
                    ws.z_next.as_mut().submatrix_mut(0, 0, n, free),
                    Accum::Replace,
                    ws.z.as_ref().submatrix(0, 0, n, r),
                    ws.frozen.as_ref().submatrix(0, 0, r, free),
                    1.0,
                    Par::Seq,
                );
                std::mem::swap(&mut ws.z, &mut ws.z_next);
            }
            r = free;
        }
        // Exactly within the bounds (the steps are cut there up to rounding).
        for i in 0..n {
            self.x[i] = self.x[i].clamp(self.lower[i], self.upper[i]);
        }
        for k in 0..levels {
            let m = self.rows[k];
            let a = self.a[k].as_ref();
            let mut s = 0.0_f64;
            for i in 0..m {
                let ax: f64 = (0..n).map(|j| a[(i, j)] * self.x[j]).sum();
                s += (ax - self.b[k][i]).powi(2);
            }
            self.info[k].residual = s.sqrt();
        }
        self.status
    }
}

impl LevelMut<'_> {
    /// Sets every entry of `A` and `b` to zero.
    pub fn clear(&mut self) {
        self.a.rb_mut().fill(0.0);
        self.b.fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
        SupportedConeT::{NonnegativeConeT, ZeroConeT},
    };

    /// Deterministic numbers in [-1, 1].
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// A random hierarchy: `rows` per level over `n` variables, bounds `[-w, w]` on the first
    /// `bounded` variables (the others free), right-hand sides large enough that bounds bind.
    fn random(n: usize, rows: &[usize], bounded: usize, seed: u64) -> HierarchicalQp {
        let mut g = Lcg(seed);
        let settings = HqpSettings {
            damping: 1e-3,
            ..HqpSettings::default()
        };
        let mut h = HierarchicalQp::new(n, rows, settings);
        for (k, &m) in rows.iter().enumerate() {
            let lvl = h.level_mut(k, m);
            let (mut a, b) = (lvl.a, lvl.b);
            for i in 0..m {
                for j in 0..n {
                    a[(i, j)] = g.next();
                }
                b[i] = 3.0 * g.next();
            }
        }
        let (lo, hi) = h.bounds_mut();
        for i in 0..bounded {
            let w = 0.3 + 0.7 * g.next().abs();
            lo[i] = -w + 0.2 * g.next();
            hi[i] = w;
        }
        h
    }

    /// The lexicographic optimum by Clarabel: level by level, `min ||A_k x - b_k||² + mu² ||x -
    /// x_{k-1}||²` under the bounds and `A_j x = A_j x_j` for the levels above, from `x_0` the
    /// projection of 0 on the bounds, as the module docs define it.
    fn clarabel_reference(h: &HierarchicalQp) -> Vec<f64> {
        let n = h.variables();
        let mu2 = h.settings().damping.powi(2);
        let (lo, hi) = (&h.lower, &h.upper);
        let mut x: Vec<f64> = (0..n).map(|i| 0.0_f64.clamp(lo[i], hi[i])).collect();
        let mut frozen: Vec<(Vec<f64>, f64)> = Vec::new();
        for k in 0..h.levels() {
            let (a, b) = h.level(k);
            let m = a.nrows();
            if m == 0 {
                continue;
            }
            // P = 2 (AᵀA + mu² I), q = -2 (Aᵀ b + mu² x_prev), upper triangle.
            let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
            let mut q = vec![0.0; n];
            for c in 0..n {
                for r in 0..=c {
                    let mut v: f64 = (0..m).map(|i| a[(i, r)] * a[(i, c)]).sum();
                    if r == c {
                        v += mu2;
                    }
                    pi.push(r);
                    pj.push(c);
                    pv.push(2.0 * v);
                }
                q[c] = -2.0 * ((0..m).map(|i| a[(i, c)] * b[i]).sum::<f64>() + mu2 * x[c]);
            }
            let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
            let (mut ai, mut aj, mut av, mut rhs) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for (row, (coef, t)) in frozen.iter().enumerate() {
                for (c, &v) in coef.iter().enumerate() {
                    ai.push(row);
                    aj.push(c);
                    av.push(v);
                }
                rhs.push(*t);
            }
            let mut cones = Vec::new();
            if !frozen.is_empty() {
                cones.push(ZeroConeT(frozen.len()));
            }
            let mut nn = 0;
            for i in 0..n {
                if hi[i].is_finite() {
                    ai.push(rhs.len());
                    aj.push(i);
                    av.push(1.0);
                    rhs.push(hi[i]);
                    nn += 1;
                }
                if lo[i].is_finite() {
                    ai.push(rhs.len());
                    aj.push(i);
                    av.push(-1.0);
                    rhs.push(-lo[i]);
                    nn += 1;
                }
            }
            cones.push(NonnegativeConeT(nn));
            let am = CscMatrix::new_from_triplets(rhs.len(), n, ai, aj, av);
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .tol_gap_abs(1e-12)
                .tol_gap_rel(1e-12)
                .tol_feas(1e-12)
                .build()
                .unwrap();
            let mut solver = DefaultSolver::new(&p, &q, &am, &rhs, &cones, settings).unwrap();
            solver.solve();
            assert!(matches!(
                solver.solution.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            ));
            x.copy_from_slice(&solver.solution.x);
            for i in 0..m {
                let coef: Vec<f64> = (0..n).map(|j| a[(i, j)]).collect();
                let t = coef.iter().zip(&x).map(|(c, v)| c * v).sum();
                frozen.push((coef, t));
            }
        }
        x
    }

    #[test]
    fn matches_clarabel_on_random_hierarchies() {
        // Same optimum as Clarabel on random hierarchies whose bounds bind (checked: at least one
        // active bound over the cases), every level of full rank in the null space above: 1e-6 on
        // x (Clarabel's interior point stops ~1e-8 from the boundary; the active set sits on it).
        let mut active = 0;
        for (seed, rows, bounded) in [
            (1u64, vec![3, 2, 6], 10),
            (2, vec![4, 3, 5], 7),
            (3, vec![2, 5, 8], 10),
            (4, vec![6, 3, 4], 4),
            (5, vec![1, 1, 10], 10),
        ] {
            let mut h = random(10, &rows, bounded, seed);
            let status = h.solve();
            assert_eq!(status, HqpStatus::Solved, "seed {seed}");
            let x = h.solution().to_vec();
            let r = clarabel_reference(&h);
            for i in 0..10 {
                assert!(
                    (x[i] - r[i]).abs() < 1e-6 * (1.0 + r[i].abs()),
                    "seed {seed} x[{i}]: {} vs Clarabel {}",
                    x[i],
                    r[i]
                );
                assert!(x[i] >= h.lower[i] && x[i] <= h.upper[i]);
            }
            active += h
                .level_info()
                .iter()
                .map(|l| l.active_bounds)
                .sum::<usize>();
        }
        assert!(active > 0, "no bound was active: the cases test nothing");
    }

    #[test]
    fn lower_levels_keep_the_task_values_above() {
        // Level 2 asks the opposite of level 1 on the same rows: level 1's values must stay what
        // level 1 alone gives (1e-12), and level 2 takes the rest.
        let n = 6;
        let mut h = HierarchicalQp::new(n, &[2, 2, 6], HqpSettings::default());
        {
            let l = h.level_mut(0, 2);
            let (mut a, b) = (l.a, l.b);
            a.fill(0.0);
            a[(0, 0)] = 1.0;
            a[(0, 1)] = 1.0;
            a[(1, 2)] = 2.0;
            b[0] = 1.0;
            b[1] = -1.0;
        }
        {
            let l = h.level_mut(1, 2);
            let (mut a, b) = (l.a, l.b);
            a.fill(0.0);
            a[(0, 0)] = 1.0;
            a[(0, 1)] = 1.0;
            a[(1, 3)] = 1.0;
            b[0] = -5.0;
            b[1] = 0.7;
        }
        {
            let l = h.level_mut(2, 6);
            let (mut a, b) = (l.a, l.b);
            a.fill(0.0);
            for i in 0..6 {
                a[(i, i)] = 1.0;
                b[i] = 0.1 * i as f64;
            }
        }
        assert_eq!(h.solve(), HqpStatus::Solved);
        let x = h.solution();
        // Level 1 exact up to its damping (mu = 1e-3 on a task of norm ~1: relative 1e-6).
        assert!((x[0] + x[1] - 1.0).abs() < 1e-5, "{x:?}");
        assert!((2.0 * x[2] + 1.0).abs() < 1e-5);
        // Level 2's conflicting row gets nothing, its free row is met.
        assert!((x[3] - 0.7).abs() < 1e-5);
        // Level 3 decides what is left: x0 - x1 and x4, x5.
        assert!((x[4] - 0.4).abs() < 1e-5 && (x[5] - 0.5).abs() < 1e-5);
        assert!((x[0] - x[1] - (0.0 - 0.1)).abs() < 1e-5);
        assert!(h.level_info()[1].residual > 5.9);
    }

    #[test]
    fn a_bound_limits_the_top_level_and_the_residual_says_so() {
        // x0 = 2 wanted, x0 <= 1 allowed: the solution sits on the bound and the level reports
        // the residual 1 (exactly, up to the damping's 1e-6).
        let mut h = HierarchicalQp::new(3, &[1, 3], HqpSettings::default());
        {
            let l = h.level_mut(0, 1);
            let (mut a, b) = (l.a, l.b);
            a.fill(0.0);
            a[(0, 0)] = 1.0;
            b[0] = 2.0;
        }
        {
            let l = h.level_mut(1, 3);
            let (mut a, b) = (l.a, l.b);
            a.fill(0.0);
            for i in 0..3 {
                a[(i, i)] = 1.0;
                b[i] = 0.5;
            }
        }
        let (lo, hi) = h.bounds_mut();
        lo[0] = -1.0;
        hi[0] = 1.0;
        assert_eq!(h.solve(), HqpStatus::Solved);
        let x = h.solution();
        assert_eq!(x[0], 1.0);
        assert!((h.level_info()[0].residual - 1.0).abs() < 1e-6);
        assert_eq!(h.level_info()[0].active_bounds, 1);
        assert!((x[1] - 0.5).abs() < 1e-6 && (x[2] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn solve_does_not_allocate() {
        let mut h = random(10, &[3, 2, 6], 10, 1);
        h.solve();
        let n = crate::test_alloc::allocations(|| {
            h.solve();
        });
        assert_eq!(n, 0);
        assert!(h.level_info().iter().any(|l| l.active_bounds > 0));
    }
}
