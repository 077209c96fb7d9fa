//! stride's own primal-dual interior point for the conic QP of [`super::ConicQp`], built on the
//! envelope LDLᵀ of [`super::envelope`] (with small leaf groups eliminated first, [`super::kkt`]):
//!
//! ```text
//! min ½ xᵀ P x + qᵀ x   s.t.   A x + s = b,   s ∈ K = {0}ⁿᵉ × R₊ⁿⁿ × Q₁ × ... × Q_k
//! ```
//!
//! (Clarabel's form, so both solvers read the same data and return the same multipliers `z`.)
//! Mehrotra's predictor-corrector with Nesterov-Todd scaling, as in CVXOPT's `coneqp`. Each iteration
//! eliminates the cone rows stage by stage (`Φ = P + Gᵀ W⁻² G`, every cone row touching only its
//! stage's variables) and factors the reduced quasi-definite system
//!
//! ```text
//! [ Φ + δI   Aₑᵀ ] [Δx]
//! [ Aₑ      -δI  ] [Δy]
//! ```
//!
//! in envelope storage (after eliminating the leaves: the point forces of a force-controlled
//! locomotion OCP, say), with iterative refinement against the unregularized matrix. There is no
//! homogeneous embedding, hence no infeasibility certificate: a QP that does not converge within the
//! iteration limit, stalls or breaks down is reported as failed, and [`super::ConicQp`] then solves it
//! with Clarabel (which does certify infeasibility). This solver is the fast path for feasible,
//! OCP-structured QPs; Clarabel stays the reference.
use clarabel::solver::SupportedConeT;

use super::cones::{
    self, ConeBlock, ConeSplit, Dir, Kind, SocElimination, add_identity, cone_split, conic_dot,
    dotp, jordan_divide, jordan_product, max_step, shift_into_cones, wmul, wsq, wsq_at,
};
use super::gather::Gather;
use super::kkt::KktSymbolic;
use crate::helper_thread::{HelperThread, SharedSlice, machine_is_busy};

/// Up to two refinement steps per corrector solve, each skipped when the solve is already accurate
/// to 1e-12 (the tightest QP tolerance is 1e-10); each step costs three sparse products and a solve.
/// On the bundled locomotion QPs one step gives the same interior-point iteration counts as three,
/// but with many strictly complementary active second-order cones `W⁻²` spans ~1/μ² and one step
/// leaves errors that grow ~1000x per iteration once μ < 1e-9 (the residuals then stall above the
/// tolerance and the solve fails): the second step removes them (test
/// `many_active_and_inactive_cones_match_clarabel`).
const MAX_REFINEMENT: usize = 2;
/// Iterations over which a residual above its tolerance must halve, or the solve is given up.
const STALL_WINDOW: u32 = 15;
/// Iterates larger than this (relative to the data) are taken for a divergence.
const DIVERGENCE: f64 = 1e10;
const REFINEMENT_TOL: f64 = 1e-12;
/// A corrector direction is accurate enough once its error is below this fraction of the residual it
/// is meant to remove (floored at a tenth of the termination tolerance): a step of length α then leaves
/// a residual of about `(1 - α) r + α ε`, so a smaller error could not make the next iterate better.
/// Early iterations, whose residuals are large, so skip refinement steps that only later ones need.
/// A tenth, not a hundredth: on the bundled locomotion QPs both take the same interior-point
/// iterations, and a tenth needs 38 refinement solves instead of 60 on `long-steps` with forces.
const REFINEMENT_FRACTION: f64 = 1e-1;
/// How far a warm start moves the last solution towards the cones' centres ([`StructuredIpm::warm_start`]).
/// On the eight bundled locomotion solves, the total interior-point iterations, cold start: 666; with
/// 1e-2: 430; 1e-3: 367; 1e-4: 352. A smaller shift starts closer to the boundary, where a changed QP
/// has its optimum elsewhere, and gains nothing more.
const WARM_SHIFT: f64 = 1e-4;
/// How long the helper thread of a split elimination polls for its next share before it parks: longer
/// than the sequential work between two shares (the envelope factorization, about a millisecond on
/// the largest bundled QP), so that a hand-over within a solve costs no system call. The helper is
/// sent to rest at the end of each solve.
const HELPER_SPIN: std::time::Duration = std::time::Duration::from_millis(2);

/// The pivot rule of the factorizations ([`KktSymbolic::factor`]): a pivot whose sign is not the
/// expected one, or below this size, is replaced ...
const PIVOT_EPS: f64 = 1e-13;
/// ... by one of at least this size with the expected sign.
const PIVOT_DELTA: f64 = 2e-7;

/// Tolerances of one solve (Clarabel's meaning).
#[derive(Debug, Clone, Copy)]
pub(crate) struct IpmTolerances {
    pub(crate) gap_abs: f64,
    pub(crate) gap_rel: f64,
    pub(crate) feas: f64,
    pub(crate) max_iter: u32,
    /// The KKT regularization `δ` each solve starts from ([`StructuredIpm::solve`]).
    pub(crate) static_regularization: f64,
    /// The largest `δ` a solve raises it to when a factorization loses a pivot.
    pub(crate) max_static_regularization: f64,
}

/// Outcome of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IpmStatus {
    /// Converged to the tolerances.
    Solved,
    /// Iteration limit, stalled step or numerical breakdown: solve it another way.
    Failed,
}

/// Borrowed numeric data of one QP: the value arrays of Clarabel's CSC matrices (`P` upper triangle),
/// whose structure [`StructuredIpm::new`] analysed.
pub(crate) struct QpData<'a> {
    pub(crate) p: &'a [f64],
    pub(crate) q: &'a [f64],
    pub(crate) a: &'a [f64],
    pub(crate) b: &'a [f64],
}

/// The interior point with its symbolic analysis and all work vectors (allocated once).
pub(crate) struct StructuredIpm {
    n: usize,
    m: usize,
    cones: Vec<ConeBlock>,
    /// Barrier degree: nonnegative rows plus second-order cones.
    degree: f64,
    /// KKT node of each zero-cone row (`n + e`), `usize::MAX` for cone rows.
    eq_node: Vec<usize>,
    sym: KktSymbolic,
    signs: Vec<f64>,
    /// Envelope position of every `P` entry.
    p_pos: Vec<usize>,
    /// Row-wise `A`: for row r, entries `arows.ptr[r]..arows.ptr[r+1]` of `row_apos` (positions in
    /// `A`), their columns in `arows.idx`.
    arows: Gather,
    row_apos: Vec<usize>,
    /// Column of each row-wise entry, and its value (refreshed from `A` at every solve): products with
    /// `A` gather along rows instead of scattering along columns.
    row_val: Vec<f64>,
    /// Cone (non-zero-cone) rows, for the products of the reduced solves, which need `G` only.
    cone_rows: Vec<usize>,
    /// Zero rows and their KKT node: `(row, node)`.
    eq_rows: Vec<(usize, usize)>,
    /// `P` with both triangles in CSC (`pf_src` points into `P.nzval`), for gathered products.
    pf: Gather,
    /// `A`'s CSC structure, for the gathered `Aᵀ z`.
    acols: Gather,
    pf_src: Vec<usize>,
    pf_val: Vec<f64>,
    /// Envelope position of each zero-row entry (aligned with the row-wise arrays; unused elsewhere).
    row_env: Vec<usize>,
    /// Nonnegative rows: pair positions, `nn_ptr[r]..nn_ptr[r+1]` (row-major lower triangle of the row's
    /// entries).
    nn_ptr: Vec<usize>,
    nn_pos: Vec<usize>,
    soc: Vec<SocElimination>,
    /// The part of the reduced KKT matrix that is fixed during a solve (`P`, `Aₑ`, `±δ`), assembled once.
    base: Vec<f64>,
    /// The reduced KKT matrix in envelope storage: `base` plus the scaled cone rows, factored in place.
    fact: Vec<f64>,
    // Iterate (full-length row vectors: `s = 0` on zero rows, `z` holds their multipliers).
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    dx: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    rx: Vec<f64>,
    rr: Vec<f64>,
    // Nesterov-Todd scaling: `w` per nonnegative row; per cone `eta` and `wbar` (on its rows).
    w: Vec<f64>,
    eta: Vec<f64>,
    lambda: Vec<f64>,
    // Work.
    bx: Vec<f64>,
    br: Vec<f64>,
    bx0: Vec<f64>,
    br0: Vec<f64>,
    dx0: Vec<f64>,
    dz0: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    t3: Vec<f64>,
    px: Vec<f64>,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    local: Vec<f64>,
    /// Interior-point iterations of the last solve.
    pub(crate) iterations: u32,
    /// The last solve converged: `(x, s, z)` hold its solution, a warm start for the next.
    solved: bool,
    /// The last solve started warm.
    pub(crate) warm_started: bool,
    /// The second thread of the leaf eliminations and of the cone work, when they split (see
    /// [`KktSymbolic::factor`] and [`ConeSplit`]).
    helper: Option<HelperThread>,
    split: Option<ConeSplit>,
    /// The second thread's `local`.
    local_b: Vec<f64>,
    /// The regularization `δ` of the current solve and its ceiling (see [`Self::assemble_and_factor`]).
    delta: f64,
    max_delta: f64,
    /// Factorizations repeated with a larger `δ` in the last solve.
    pub(crate) delta_raises: u32,
}

impl StructuredIpm {
    /// Symbolic analysis of a QP structure; `None` if it holds a cone this solver does not handle.
    /// With `parallel`, on a machine with more than one core, the leaf eliminations and the cone work
    /// of the factorizations and solves run on two threads when they split (bit for bit the same
    /// results).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        parallel: bool,
        n: usize,
        p_colptr: &[usize],
        p_rowval: &[usize],
        a_colptr: &[usize],
        a_rowval: &[usize],
        m: usize,
        cones: &[SupportedConeT<f64>],
    ) -> Option<Self> {
        let mut blocks = Vec::new();
        let mut row = 0;
        for c in cones {
            let (kind, dim) = match *c {
                SupportedConeT::ZeroConeT(d) => (Kind::Zero, d),
                SupportedConeT::NonnegativeConeT(d) => (Kind::Nonneg, d),
                SupportedConeT::SecondOrderConeT(d) => (Kind::Soc, d),
                _ => return None,
            };
            if kind == Kind::Soc && dim < 2 {
                return None;
            }
            blocks.push(ConeBlock {
                kind,
                start: row,
                dim,
            });
            row += dim;
        }
        if row != m {
            return None;
        }
        let mut eq_node = vec![usize::MAX; m];
        let mut meq = 0;
        let degree = cones::degree(&blocks);
        for bl in blocks.iter().filter(|bl| bl.kind == Kind::Zero) {
            for r in bl.start..bl.start + bl.dim {
                eq_node[r] = n + meq;
                meq += 1;
            }
        }
        // Row-wise copy of A's structure.
        let mut count = vec![0usize; m + 1];
        for &r in &a_rowval[..a_colptr[n]] {
            count[r + 1] += 1;
        }
        for r in 0..m {
            count[r + 1] += count[r];
        }
        let row_ptr = count.clone();
        let nnz = a_colptr[n];
        let mut row_col = vec![0; nnz];
        let mut row_apos = vec![0; nnz];
        let mut fill = count;
        for c in 0..n {
            for k in a_colptr[c]..a_colptr[c + 1] {
                let r = a_rowval[k];
                row_col[fill[r]] = c;
                row_apos[fill[r]] = k;
                fill[r] += 1;
            }
        }
        // Pattern of the reduced KKT matrix.
        let mut edges = Vec::new();
        for c in 0..n {
            for k in p_colptr[c]..p_colptr[c + 1] {
                edges.push((p_rowval[k], c));
            }
        }
        let mut soc_cols: Vec<Vec<usize>> = Vec::new();
        for bl in &blocks {
            match bl.kind {
                Kind::Zero => {
                    for r in bl.start..bl.start + bl.dim {
                        for k in row_ptr[r]..row_ptr[r + 1] {
                            edges.push((eq_node[r], row_col[k]));
                        }
                    }
                }
                Kind::Nonneg => {
                    for r in bl.start..bl.start + bl.dim {
                        let cols = &row_col[row_ptr[r]..row_ptr[r + 1]];
                        for (i, &a) in cols.iter().enumerate() {
                            for &b in &cols[..i] {
                                edges.push((a, b));
                            }
                        }
                    }
                }
                Kind::Soc => {
                    let mut cols: Vec<usize> = (bl.start..bl.start + bl.dim)
                        .flat_map(|r| row_col[row_ptr[r]..row_ptr[r + 1]].iter().copied())
                        .collect();
                    cols.sort_unstable();
                    cols.dedup();
                    for (i, &a) in cols.iter().enumerate() {
                        for &b in &cols[..i] {
                            edges.push((a, b));
                        }
                    }
                    soc_cols.push(cols);
                }
            }
        }
        let nk = n + meq;
        let signs: Vec<f64> = (0..nk).map(|i| if i < n { 1.0 } else { -1.0 }).collect();
        let sym = KktSymbolic::new(nk, n, &edges, &signs);
        let pos = |i: usize, j: usize| sym.position(i, j).expect("pattern entry in the envelope");
        let mut p_pos = Vec::with_capacity(p_colptr[n]);
        for c in 0..n {
            for k in p_colptr[c]..p_colptr[c + 1] {
                p_pos.push(pos(p_rowval[k], c));
            }
        }
        let mut row_env = vec![0; nnz];
        let mut nn_ptr = vec![0; m + 1];
        let mut nn_pos = Vec::new();
        let mut soc = Vec::new();
        let mut soc_iter = soc_cols.into_iter();
        for (ci, bl) in blocks.iter().enumerate() {
            match bl.kind {
                Kind::Zero => {
                    for r in bl.start..bl.start + bl.dim {
                        for k in row_ptr[r]..row_ptr[r + 1] {
                            row_env[k] = pos(eq_node[r], row_col[k]);
                        }
                    }
                }
                Kind::Nonneg => {
                    for r in bl.start..bl.start + bl.dim {
                        let cols = &row_col[row_ptr[r]..row_ptr[r + 1]];
                        for (i, &a) in cols.iter().enumerate() {
                            for &b in &cols[..=i] {
                                nn_pos.push(pos(a, b));
                            }
                        }
                        nn_ptr[r + 1] = nn_pos.len();
                    }
                }
                Kind::Soc => {
                    let cols = soc_iter.next().expect("one column set per cone");
                    let mut entries = Vec::new();
                    for (lr, r) in (bl.start..bl.start + bl.dim).enumerate() {
                        for k in row_ptr[r]..row_ptr[r + 1] {
                            let lc = cols
                                .binary_search(&row_col[k])
                                .expect("column in the union");
                            entries.push((lr, lc, row_apos[k]));
                        }
                    }
                    let mut pairs = Vec::new();
                    for (i, &a) in cols.iter().enumerate() {
                        for &b in &cols[..=i] {
                            pairs.push(pos(a, b));
                        }
                    }
                    let gjg = vec![0.0; pairs.len()];
                    soc.push(SocElimination {
                        cone: ci,
                        cols,
                        entries,
                        pairs,
                        gjg,
                    });
                }
            }
            if bl.kind != Kind::Nonneg {
                for r in bl.start..bl.start + bl.dim {
                    nn_ptr[r + 1] = nn_pos.len();
                }
            }
        }
        let len = sym.len();
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let cone_rows: Vec<usize> = (0..m).filter(|&r| eq_node[r] == usize::MAX).collect();
        let arows = Gather::new(row_ptr, row_col, n)?;
        let two = parallel && cores > 1;
        let split = two
            .then(|| {
                cone_split(
                    &blocks,
                    &soc,
                    &arows,
                    (&nn_ptr, &nn_pos),
                    &cone_rows,
                    len,
                    n,
                )
            })
            .flatten();
        let helper = (two && (sym.splits() || split.is_some()))
            .then(|| HelperThread::start_spinning(HELPER_SPIN))
            .flatten();
        let local = soc
            .iter()
            .map(|e| blocks[e.cone].dim * e.cols.len())
            .max()
            .unwrap_or(0);
        let eq_rows: Vec<(usize, usize)> = (0..m)
            .filter(|&r| eq_node[r] != usize::MAX)
            .map(|r| (r, eq_node[r]))
            .collect();
        let mut pf_cols: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for c in 0..n {
            for k in p_colptr[c]..p_colptr[c + 1] {
                let r = p_rowval[k];
                pf_cols[c].push((r, k));
                if r != c {
                    pf_cols[r].push((c, k));
                }
            }
        }
        let mut pf_ptr = vec![0];
        let (mut pf_row, mut pf_src) = (Vec::new(), Vec::new());
        for col in &pf_cols {
            for &(r, k) in col {
                pf_row.push(r);
                pf_src.push(k);
            }
            pf_ptr.push(pf_row.len());
        }
        let zeros = |k| vec![0.0; k];
        Some(Self {
            n,
            m,
            degree,
            eq_node,
            signs,
            p_pos,
            arows,
            acols: Gather::new(a_colptr[..=n].to_vec(), a_rowval[..nnz].to_vec(), m)?,
            row_apos,
            row_val: zeros(nnz),
            cone_rows,
            eq_rows,
            pf_val: zeros(pf_src.len()),
            pf: Gather::new(pf_ptr, pf_row, n)?,
            pf_src,
            row_env,
            nn_ptr,
            nn_pos,
            soc,
            base: zeros(len),
            fact: zeros(len),
            x: zeros(n),
            s: zeros(m),
            z: zeros(m),
            dx: zeros(n),
            ds: zeros(m),
            dz: zeros(m),
            rx: zeros(n),
            rr: zeros(m),
            w: zeros(m),
            eta: zeros(blocks.len()),
            lambda: zeros(m),
            bx: zeros(n),
            br: zeros(m),
            bx0: zeros(n),
            br0: zeros(m),
            dx0: zeros(n),
            dz0: zeros(m),
            t1: zeros(m),
            t2: zeros(m),
            t3: zeros(m),
            px: zeros(n),
            rhs: zeros(nk),
            sol: zeros(nk),
            local: zeros(2 * local),
            iterations: 0,
            solved: false,
            warm_started: false,
            helper,
            split,
            local_b: if split.is_some() {
                zeros(2 * local)
            } else {
                Vec::new()
            },
            cones: blocks,
            sym,
            delta: 0.0,
            max_delta: 0.0,
            delta_raises: 0,
        })
    }

    /// Whether the KKT matrix `[P + δI + Gᵀ W⁻² G, Aₑᵀ; Aₑ, -δI]` factors with the expected pivot
    /// signs: one positive pivot per variable and one negative per equality row. `W` is the scaling
    /// at the last solve's solution, whose `W⁻²` is large on the rows active there and small on the
    /// others (IPOPT's barrier term `Σ = Z S⁻¹`); without a last solution the cone rows are left out.
    /// By Sylvester's law of inertia the matrix then has the inertia `(n, mₑ, 0)`: `P` is positive
    /// definite on the null space of the equality rows and of the rows active at the last solution,
    /// the second-order condition a Newton step needs. Every leading block then has the inertia of
    /// its own sign pattern, and adding a positive semidefinite term cannot change that (Weyl): the
    /// solves of a QP with the same active rows find the same signs in the same order, whatever
    /// `P`'s own eigenvalues (IPOPT's inertia test, read off the interior point's own
    /// factorization). The test is sufficient, not necessary: an indefinite `P` whose reduced
    /// Hessian is positive definite can still give a negative pivot in this elimination order (the
    /// caller's shift then goes higher than the inertia alone would need), but then this interior
    /// point could not solve the QP either. `None` if a pivot is not finite. Overwrites the KKT
    /// matrix of the last solve (each solve assembles its own) and keeps its solution for a warm
    /// start.
    pub(crate) fn convex_on_equalities(&mut self, d: &QpData<'_>, delta: f64) -> Option<bool> {
        self.assemble_base(d, delta);
        let replaced = if self.solved && self.update_scaling() {
            self.refresh_soc_products(d);
            self.assemble_and_factor_once(d)?
        } else {
            self.fact.copy_from_slice(&self.base);
            self.sym
                .factor(&mut self.fact, PIVOT_EPS, PIVOT_DELTA, None)?
        };
        Some(replaced == 0)
    }

    /// The next solve starts cold.
    pub(crate) fn forget_solution(&mut self) {
        self.solved = false;
    }

    /// Primal solution of the last successful solve.
    pub(crate) fn primal(&self) -> &[f64] {
        &self.x
    }

    /// Multipliers of the last successful solve (Clarabel's `z`, every row).
    pub(crate) fn dual(&self) -> &[f64] {
        &self.z
    }

    /// Solves one QP: from the last solve's solution when `warm` allows and there is one (see
    /// [`Self::warm_start`]), else from CVXOPT's cold start.
    pub(crate) fn solve(&mut self, d: &QpData<'_>, tol: &IpmTolerances, warm: bool) -> IpmStatus {
        let status = self.interior_point(d, tol, warm);
        // The next hand-over is a QP away: free the second core for the evaluation meanwhile.
        if let Some(h) = &self.helper {
            h.rest();
        }
        status
    }

    /// [`Self::solve`]'s iterations.
    fn interior_point(&mut self, d: &QpData<'_>, tol: &IpmTolerances, warm: bool) -> IpmStatus {
        self.iterations = 0;
        self.warm_started = warm && self.solved;
        self.solved = false;
        let (n, m) = (self.n, self.m);
        for (v, &k) in self.row_val.iter_mut().zip(&self.row_apos) {
            *v = d.a[k];
        }
        for (v, &k) in self.pf_val.iter_mut().zip(&self.pf_src) {
            *v = d.p[k];
        }
        self.refresh_soc_products(d);
        self.delta = tol.static_regularization;
        self.max_delta = tol.max_static_regularization.max(self.delta);
        self.delta_raises = 0;
        self.assemble_base(d, self.delta);
        if self.warm_started {
            self.warm_start();
        } else if !self.cold_start(d) {
            return IpmStatus::Failed;
        }

        let b_norm = inf_norm(d.b);
        let q_norm = inf_norm(d.q);
        let mut checkpoint = (f64::INFINITY, f64::INFINITY);
        for it in 0..tol.max_iter {
            // Residuals.
            self.pf.mul(&self.pf_val, &self.x, &mut self.px);
            self.acols
                .mul_both(d.a, &self.z, &mut self.rx, &self.x, &mut self.rr);
            let atz = inf_norm(&self.rx);
            for i in 0..n {
                self.rx[i] += self.px[i] + d.q[i];
            }
            for r in 0..m {
                self.rr[r] += self.s[r] - d.b[r];
            }
            let xpx = dotp(&self.x, &self.px);
            let pcost = 0.5 * xpx + dotp(d.q, &self.x);
            let dcost = -0.5 * xpx - dotp(d.b, &self.z);
            let gap = conic_dot(&self.cones, &self.s, &self.z);
            let pres = inf_norm(&self.rr);
            let dres = inf_norm(&self.rx);
            let pscale = 1.0f64.max(b_norm + inf_norm(&self.x) + inf_norm(&self.s));
            let dscale = 1.0f64.max(q_norm + inf_norm(&self.px) + atz);
            let gap_tol = tol.gap_abs + tol.gap_rel * pcost.abs().min(dcost.abs());
            if !(pres.is_finite() && dres.is_finite() && gap.is_finite()) {
                return IpmStatus::Failed;
            }
            // Iterates running off to infinity are how an infeasible or unbounded QP shows itself
            // without a homogeneous embedding: hand it to Clarabel (which certifies it) at once
            // instead of at the iteration cap.
            if inf_norm(&self.x).max(inf_norm(&self.z)) > DIVERGENCE * (1.0 + b_norm + q_norm) {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            // So does a residual that stops decreasing: every STALL_WINDOW iterations each residual
            // still above its tolerance must have halved.
            if it > 0 && it % STALL_WINDOW == 0 {
                let stalled = |now: f64, then: f64, tol: f64| now > tol && now > 0.5 * then;
                if stalled(pres, checkpoint.0, tol.feas * pscale)
                    || stalled(dres, checkpoint.1, tol.feas * dscale)
                {
                    self.iterations = it;
                    return IpmStatus::Failed;
                }
                checkpoint = (pres, dres);
            } else if it == 0 {
                checkpoint = (pres, dres);
            }
            if pres <= tol.feas * pscale
                && dres <= tol.feas * dscale
                && gap.max((pcost - dcost).abs()) <= gap_tol
            {
                self.iterations = it;
                self.solved = true;
                return IpmStatus::Solved;
            }
            if !self.update_scaling() {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            if !self.assemble_and_factor(d) {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            // Predictor: ds = -λ∘λ, whose scaled rhs is bz = -rz + s.
            for i in 0..n {
                self.bx[i] = -self.rx[i];
            }
            for r in 0..m {
                self.br[r] = -self.rr[r] + self.s[r];
            }
            // The predictor only sets the centring and the second-order term: no refinement.
            if !self.solve_kkt() {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            let (cones, w, eta) = (&self.cones, &self.w, &self.eta);
            // Δs_a = -s - W² Δz_a.
            wsq(cones, w, eta, &self.dz, Dir::Forward, &mut self.ds);
            for r in 0..m {
                self.ds[r] = if self.eq_node[r] == usize::MAX {
                    -self.s[r] - self.ds[r]
                } else {
                    0.0
                };
            }
            let alpha_a = max_step(cones, &self.s, &self.ds)
                .min(max_step(cones, &self.z, &self.dz))
                .min(1.0);
            let mu = if self.degree > 0.0 {
                gap / self.degree
            } else {
                0.0
            };
            let sigma = (1.0 - alpha_a).powi(3);
            // Corrector: d_s = -λ∘λ - (W⁻¹Δs_a)∘(WΔz_a) + σμe; t = λ \ d_s; bz = -rz - W t.
            wmul(cones, w, eta, &self.ds, Dir::Inverse, &mut self.t1);
            wmul(cones, w, eta, &self.dz, Dir::Forward, &mut self.t2);
            jordan_product(cones, &self.t1, &self.t2, &mut self.t3);
            jordan_product(cones, &self.lambda, &self.lambda, &mut self.t1);
            for r in 0..m {
                self.t3[r] = -self.t1[r] - self.t3[r];
            }
            add_identity(cones, sigma * mu, &mut self.t3);
            // t2 = t = λ \ d_s (kept for Δs below), t1 = W t.
            if !jordan_divide(cones, &self.lambda, &self.t3, &mut self.t2) {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            wmul(cones, w, eta, &self.t2, Dir::Forward, &mut self.t1);
            for i in 0..n {
                self.bx[i] = -self.rx[i];
            }
            for r in 0..m {
                self.br[r] = if self.eq_node[r] == usize::MAX {
                    -self.rr[r] - self.t1[r]
                } else {
                    -self.rr[r]
                };
            }
            let t_keep = std::mem::take(&mut self.t2);
            // Refined from the first iteration: skipping it while the gap is large (1e-4) lost the
            // brachistochrone's free-duration QPs to Clarabel.
            let needed = (
                REFINEMENT_FRACTION * dres.max(0.1 * tol.feas * dscale),
                REFINEMENT_FRACTION * pres.max(0.1 * tol.feas * pscale),
            );
            let ok = self.solve_refined(d, needed);
            self.t2 = t_keep;
            if !ok {
                self.iterations = it;
                return IpmStatus::Failed;
            }
            // Δs = W (t - W Δz).
            let (cones, w, eta) = (&self.cones, &self.w, &self.eta);
            wmul(cones, w, eta, &self.dz, Dir::Forward, &mut self.t1);
            for r in 0..m {
                self.t2[r] -= self.t1[r];
            }
            wmul(cones, w, eta, &self.t2, Dir::Forward, &mut self.ds);
            for r in 0..m {
                if self.eq_node[r] != usize::MAX {
                    self.ds[r] = 0.0;
                }
            }
            let alpha = (0.99
                * max_step(cones, &self.s, &self.ds).min(max_step(cones, &self.z, &self.dz)))
            .min(1.0);
            if alpha.is_nan() || alpha <= 1e-10 {
                self.iterations = it + 1;
                return IpmStatus::Failed;
            }
            for i in 0..n {
                self.x[i] += alpha * self.dx[i];
            }
            for r in 0..m {
                self.s[r] += alpha * self.ds[r];
                self.z[r] += alpha * self.dz[r];
            }
        }
        self.iterations = tol.max_iter;
        IpmStatus::Failed
    }

    /// CVXOPT's start: with `W = I`, solve `[P Aᵀ; A -I]` for `(x, u)`; `s = -u`, `z = u`, both pushed
    /// inside their cones. False if the solve breaks down.
    fn cold_start(&mut self, d: &QpData<'_>) -> bool {
        let (n, m) = (self.n, self.m);
        self.set_identity_scaling();
        if !self.assemble_and_factor(d) {
            return false;
        }
        for i in 0..n {
            self.bx[i] = -d.q[i];
        }
        self.br.copy_from_slice(d.b);
        if !self.solve_refined(d, (0.0, 0.0)) {
            return false;
        }
        self.x.copy_from_slice(&self.dx);
        for r in 0..m {
            let u = self.dz[r];
            self.z[r] = u;
            self.s[r] = if self.eq_node[r] == usize::MAX {
                -u
            } else {
                0.0
            };
        }
        shift_into_cones(&self.cones, &mut self.s);
        shift_into_cones(&self.cones, &mut self.z);
        true
    }

    /// The start from the last solution `(x, s, z)`, of a QP with the same structure: `x = 0` (an SQP
    /// step shrinks from one iteration to the next) and `s`, `z` moved the fraction [`WARM_SHIFT`]
    /// of the way to `(1 + ‖·‖∞) e`, a point deep inside their cones. The last solution sits on the
    /// cones' boundaries where constraints are active, so this keeps every pair strictly interior,
    /// with a complementarity of about `WARM_SHIFT` times the multipliers' size: the solve then starts
    /// near the central path, close to where a small change of data moves the optimum. Skips the cold
    /// start's KKT solve.
    fn warm_start(&mut self) {
        self.x.fill(0.0);
        let theta = WARM_SHIFT;
        let (ns, nz) = (inf_norm(&self.s), inf_norm(&self.z));
        for r in 0..self.m {
            if self.eq_node[r] == usize::MAX {
                self.s[r] *= 1.0 - theta;
                self.z[r] *= 1.0 - theta;
            }
        }
        add_identity(&self.cones, theta * (1.0 + ns), &mut self.s);
        add_identity(&self.cones, theta * (1.0 + nz), &mut self.z);
    }

    fn set_identity_scaling(&mut self) {
        cones::identity_scaling(&self.cones, &mut self.w, &mut self.eta);
    }

    /// Nesterov-Todd scaling at `(s, z)` and `λ = W z`; false if an iterate left its cone.
    fn update_scaling(&mut self) -> bool {
        cones::nt_scaling(
            &self.cones,
            (&self.s, &self.z),
            &mut self.w,
            &mut self.eta,
            &mut self.lambda,
        )
    }

    /// `Gᵀ J G` of every second-order cone for this solve's `A` (see [`SocElimination::gjg`]).
    fn refresh_soc_products(&mut self, d: &QpData<'_>) {
        for e in &mut self.soc {
            let dim = self.cones[e.cone].dim;
            let k = e.cols.len();
            // The cone's rows densely, column by column (`g` is all zeros between uses).
            let g = &mut self.local[..dim * k];
            for &(lr, lc, ap) in &e.entries {
                g[lc * dim + lr] = d.a[ap];
            }
            let mut t = 0;
            for a in 0..k {
                let ga = &g[a * dim..(a + 1) * dim];
                for b in 0..=a {
                    let gb = &g[b * dim..(b + 1) * dim];
                    e.gjg[t] = ga[0] * gb[0] - dotp(&ga[1..], &gb[1..]);
                    t += 1;
                }
            }
            for &(lr, lc, _) in &e.entries {
                g[lc * dim + lr] = 0.0;
            }
        }
    }

    /// Assembles the fixed part `[P + δI, Aₑᵀ; Aₑ, -δI]` into `base`.
    fn assemble_base(&mut self, d: &QpData<'_>, delta: f64) {
        let base = &mut self.base;
        base.fill(0.0);
        for (p, v) in self.p_pos.iter().zip(d.p) {
            base[*p] += v;
        }
        for bl in self.cones.iter().filter(|bl| bl.kind == Kind::Zero) {
            for r in bl.start..bl.start + bl.dim {
                for k in self.arows.ptr[r]..self.arows.ptr[r + 1] {
                    base[self.row_env[k]] += d.a[self.row_apos[k]];
                }
            }
        }
        for i in 0..self.sym.n() {
            base[self.sym.diagonal(i)] += self.signs[i] * delta;
        }
    }

    /// Assembles `[P + Gᵀ W⁻² G + δI, Aₑᵀ; Aₑ, -δI]` (the fixed part copied from `base`) and factors it.
    ///
    /// `δ` starts small (the settings' static regularization, 1e-8 by default): the directions are
    /// refined against the unregularized system, and refinement contracts an error by `δ / (λ + δ)`
    /// along an eigenvalue `λ` of the KKT matrix, so a large `δ` stalls it where rows are nearly
    /// dependent (a bound that an equality also fixes; at `δ = 1e-6` Bryson-Denham at N = 500 ended
    /// with a primal residual stuck at 1e-7). Where a pivot comes out with the wrong sign (round-off
    /// of `W⁻²` of order 1e10 on cones at their apex swamps a small `δ`), `δ` is raised 100-fold,
    /// up to its ceiling, and the matrix factored again: that δ is kept for the rest of the solve.
    fn assemble_and_factor(&mut self, d: &QpData<'_>) -> bool {
        loop {
            match self.assemble_and_factor_once(d) {
                None => return false,
                Some(0) => return true,
                Some(_) if self.delta >= self.max_delta => return true,
                Some(_) => {
                    let raised = (100.0 * self.delta).min(self.max_delta);
                    for i in 0..self.sym.n() {
                        self.base[self.sym.diagonal(i)] += self.signs[i] * (raised - self.delta);
                    }
                    self.delta = raised;
                    self.delta_raises += 1;
                }
            }
        }
    }

    /// One assembly and factorization with the current `δ`: the number of replaced pivots, `None`
    /// if a pivot is not finite.
    fn assemble_and_factor_once(&mut self, d: &QpData<'_>) -> Option<usize> {
        self.fact.copy_from_slice(&self.base);
        let mut fact = std::mem::take(&mut self.fact);
        let (mut la, mut lb) = (
            std::mem::take(&mut self.local),
            std::mem::take(&mut self.local_b),
        );
        let mut helper = self.helper.take();
        // On a busy machine the sequential path, which gives the same bits (see `helper_thread`).
        let split = helper.is_some() && !machine_is_busy();
        {
            let kkt = SharedSlice::new(&mut fact);
            let this = &*self;
            let (nc, ns) = (this.cones.len(), this.soc.len());
            match (helper.as_mut().filter(|_| split), this.split) {
                (Some(h), Some(sp)) => h.run(
                    &mut || this.assemble_cones(sp.cone..nc, sp.soc..ns, d, kkt, &mut lb),
                    || this.assemble_cones(0..sp.cone, 0..sp.soc, d, kkt, &mut la),
                ),
                _ => this.assemble_cones(0..nc, 0..ns, d, kkt, &mut la),
            }
        }
        self.fact = fact;
        self.local = la;
        self.local_b = lb;
        let replaced = self.sym.factor(
            &mut self.fact,
            PIVOT_EPS,
            PIVOT_DELTA,
            helper.as_mut().filter(|_| split),
        );
        self.helper = helper;
        replaced
    }

    /// Adds the scaled rows of the nonnegative `cones` and of the second-order-cone eliminations
    /// `socs` to the reduced matrix `kkt` (positions no other thread touches, see [`ConeSplit`]);
    /// `local` is this thread's scratch.
    fn assemble_cones(
        &self,
        cones: std::ops::Range<usize>,
        socs: std::ops::Range<usize>,
        d: &QpData<'_>,
        kkt: SharedSlice,
        local: &mut [f64],
    ) {
        for bl in self.cones[cones]
            .iter()
            .filter(|bl| bl.kind == Kind::Nonneg)
        {
            for r in bl.start..bl.start + bl.dim {
                let winv2 = 1.0 / (self.w[r] * self.w[r]);
                let (lo, hi) = (self.arows.ptr[r], self.arows.ptr[r + 1]);
                let mut t = self.nn_ptr[r];
                for i in lo..hi {
                    let vi = winv2 * d.a[self.row_apos[i]];
                    for j in lo..=i {
                        let at = self.nn_pos[t];
                        kkt.set(at, kkt.get(at) + vi * d.a[self.row_apos[j]]);
                        t += 1;
                    }
                }
            }
        }
        // Gᵀ W⁻² G = (2 v vᵀ - Gᵀ J G) / η² with v = Gᵀ J w̄, since W⁻² = J H(w̄)² J / η² and
        // H(w̄)² = 2 w̄ w̄ᵀ - J. Both terms are O(w̄₀²) near the cone's boundary, as are the rounding
        // errors of the product form Bᵀ B (B = W⁻¹ G) this replaces; refinement against the full
        // system removes either.
        // `v` lives in the upper half of `local`: the lower half is `refresh_soc_products`'s dense
        // block, all zeros between uses.
        let half = local.len() / 2;
        let v = &mut local[half..];
        for e in &self.soc[socs] {
            let bl = self.cones[e.cone];
            let wb = &self.w[bl.start..bl.start + bl.dim];
            let k = e.cols.len();
            let v = &mut v[..k];
            v.fill(0.0);
            for &(lr, lc, ap) in &e.entries {
                let jw = if lr == 0 { wb[0] } else { -wb[lr] };
                v[lc] += jw * d.a[ap];
            }
            let inv_eta2 = 1.0 / (self.eta[e.cone] * self.eta[e.cone]);
            let mut t = 0;
            for a in 0..k {
                let va2 = 2.0 * v[a];
                for b in 0..=a {
                    let at = e.pairs[t];
                    kkt.set(at, kkt.get(at) + inv_eta2 * (va2 * v[b] - e.gjg[t]));
                    t += 1;
                }
            }
        }
    }

    /// [`Self::solve_kkt`] with iterative refinement on the full system
    /// `[P Aₑᵀ Gᵀ; Aₑ 0 0; G 0 -W²]`: the reduced system holds `W⁻²`, whose range grows without bound
    /// near the optimum, so its solution alone loses the digits the dual residual needs.
    ///
    /// `needed` bounds the errors in the `x` rows and in the constraint rows below which the direction
    /// is accepted (0 asks for [`REFINEMENT_TOL`]).
    fn solve_refined(&mut self, d: &QpData<'_>, needed: (f64, f64)) -> bool {
        let (n, m) = (self.n, self.m);
        if !self.solve_kkt() {
            return false;
        }
        self.bx0.copy_from_slice(&self.bx);
        self.br0.copy_from_slice(&self.br);
        let scale = inf_norm(&self.bx0).max(inf_norm(&self.br0)).max(1.0);
        let mut last = f64::INFINITY;
        for _ in 0..MAX_REFINEMENT {
            // Residual of the full system at (dx, dz).
            self.pf.mul(&self.pf_val, &self.dx, &mut self.px);
            self.acols
                .mul_both(d.a, &self.dz, &mut self.bx, &self.dx, &mut self.br);
            let mut err_x = 0.0f64;
            for i in 0..n {
                self.bx[i] = self.bx0[i] - self.px[i] - self.bx[i];
                err_x = err_x.max(self.bx[i].abs());
            }
            wsq(
                &self.cones,
                &self.w,
                &self.eta,
                &self.dz,
                Dir::Forward,
                &mut self.t3,
            );
            let mut err_r = 0.0f64;
            for r in 0..m {
                let w2dz = if self.eq_node[r] == usize::MAX {
                    self.t3[r]
                } else {
                    0.0
                };
                self.br[r] = self.br0[r] - (self.br[r] - w2dz);
                err_r = err_r.max(self.br[r].abs());
            }
            let err = err_x.max(err_r);
            if !err.is_finite() {
                return false;
            }
            let floor = REFINEMENT_TOL * scale;
            let accurate = err_x <= floor.max(needed.0) && err_r <= floor.max(needed.1);
            if accurate || err > 0.5 * last {
                break;
            }
            last = err;
            self.dx0.copy_from_slice(&self.dx);
            self.dz0.copy_from_slice(&self.dz);
            if !self.solve_kkt() {
                return false;
            }
            for i in 0..n {
                self.dx[i] += self.dx0[i];
            }
            for r in 0..m {
                self.dz[r] += self.dz0[r];
            }
        }
        self.bx.copy_from_slice(&self.bx0);
        self.br.copy_from_slice(&self.br0);
        true
    }

    /// Solves the scaled KKT system for right-hand sides `bx` (n) and `br` (m: `by` on zero rows, `bz`
    /// on cone rows) into `dx`, `dz` (`Δy` on zero rows). False if the solve is not finite. The cone
    /// parts run on two threads when the cones split ([`ConeSplit`]), with the same results.
    fn solve_kkt(&mut self) -> bool {
        let n = self.n;
        // rhs_x = bx + Gᵀ W⁻² bz; rhs_y = by.
        let mut t = std::mem::take(&mut self.t3);
        let mut u = std::mem::take(&mut self.ds);
        let mut rhs = std::mem::take(&mut self.rhs);
        let mut dz = std::mem::take(&mut self.dz);
        let mut helper = self.helper.take();
        let split = helper.is_some() && !machine_is_busy();
        rhs[..n].copy_from_slice(&self.bx);
        {
            let shared = SharedSlice::new(&mut rhs);
            let this = &*self;
            let (nc, nr) = (this.cones.len(), this.cone_rows.len());
            match (helper.as_mut().filter(|_| split), this.split) {
                (Some(h), Some(sp)) => {
                    let (ta, tb) = t.split_at_mut(sp.row);
                    h.run(
                        &mut || this.cone_rhs(sp.cone..nc, sp.cone_row..nr, (tb, sp.row), shared),
                        || this.cone_rhs(0..sp.cone, 0..sp.cone_row, (ta, 0), shared),
                    );
                }
                _ => this.cone_rhs(0..nc, 0..nr, (&mut t, 0), shared),
            }
        }
        for &(r, e) in &self.eq_rows {
            rhs[e] = self.br[r];
        }
        self.sym.solve(
            &self.fact,
            &mut rhs,
            &mut self.sol,
            helper.as_mut().filter(|_| split),
        );
        self.dx.copy_from_slice(&rhs[..n]);
        // Δz = W⁻²(G Δx - bz) on cone rows; Δy on zero rows.
        {
            let this = &*self;
            let (nc, nr) = (this.cones.len(), this.cone_rows.len());
            match (helper.as_mut().filter(|_| split), this.split) {
                (Some(h), Some(sp)) => {
                    let (ua, ub) = u.split_at_mut(sp.row);
                    let (za, zb) = dz.split_at_mut(sp.row);
                    h.run(
                        &mut || this.cone_dz(sp.cone..nc, sp.cone_row..nr, (ub, zb), sp.row),
                        || this.cone_dz(0..sp.cone, 0..sp.cone_row, (ua, za), 0),
                    );
                }
                _ => this.cone_dz(0..nc, 0..nr, (&mut u, &mut dz), 0),
            }
        }
        for &(r, e) in &self.eq_rows {
            dz[r] = rhs[e];
        }
        self.t3 = t;
        self.ds = u;
        self.rhs = rhs;
        self.dz = dz;
        self.helper = helper;
        self.dx.iter().all(|v| v.is_finite()) && self.dz.iter().all(|v| v.is_finite())
    }

    /// One thread's cones of [`Self::solve_kkt`]'s right-hand side: `t = W⁻² bz` on their rows (`t`
    /// holds the rows from its offset on), then `rhs += Gᵀ t` over the `rows` of `cone_rows`, whose
    /// columns no other thread touches.
    fn cone_rhs(
        &self,
        cones: std::ops::Range<usize>,
        rows: std::ops::Range<usize>,
        (t, off): (&mut [f64], usize),
        rhs: SharedSlice,
    ) {
        let c0 = cones.start;
        wsq_at(
            &self.cones[cones],
            c0,
            &self.w,
            &self.eta,
            (&self.br, 0),
            Dir::Inverse,
            (&mut *t, off),
        );
        for &r in &self.cone_rows[rows] {
            let tr = t[r - off];
            let (lo, hi) = (self.arows.ptr[r], self.arows.ptr[r + 1]);
            for (&c, &v) in self.arows.idx[lo..hi].iter().zip(&self.row_val[lo..hi]) {
                rhs.set(c, rhs.get(c) + v * tr);
            }
        }
    }

    /// One thread's cones of [`Self::solve_kkt`]'s `Δz = W⁻²(G Δx - bz)`; `u` and `dz` hold the rows
    /// from `off` on.
    fn cone_dz(
        &self,
        cones: std::ops::Range<usize>,
        rows: std::ops::Range<usize>,
        (u, dz): (&mut [f64], &mut [f64]),
        off: usize,
    ) {
        for &r in &self.cone_rows[rows] {
            let (lo, hi) = (self.arows.ptr[r], self.arows.ptr[r + 1]);
            let gdx: f64 = self.arows.idx[lo..hi]
                .iter()
                .zip(&self.row_val[lo..hi])
                .map(|(&c, &v)| v * self.dx[c])
                .sum();
            u[r - off] = gdx - self.br[r];
        }
        let c0 = cones.start;
        wsq_at(
            &self.cones[cones],
            c0,
            &self.w,
            &self.eta,
            (&*u, off),
            Dir::Inverse,
            (dz, off),
        );
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

#[cfg(test)]
mod tests;
