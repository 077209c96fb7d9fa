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

/// Tolerances of one solve (Clarabel's meaning).
#[derive(Debug, Clone, Copy)]
pub(crate) struct IpmTolerances {
    pub(crate) gap_abs: f64,
    pub(crate) gap_rel: f64,
    pub(crate) feas: f64,
    pub(crate) max_iter: u32,
    pub(crate) static_regularization: f64,
}

/// Outcome of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IpmStatus {
    /// Converged to the tolerances.
    Solved,
    /// Iteration limit, stalled step or numerical breakdown: solve it another way.
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Zero,
    Nonneg,
    Soc,
}

#[derive(Debug, Clone, Copy)]
struct ConeBlock {
    kind: Kind,
    start: usize,
    dim: usize,
}

/// A second-order cone's elimination data: the union of the columns its rows touch, where each row
/// entry lands in the dense local block, and where each local pair lands in the envelope.
#[derive(Debug, Clone)]
struct SocElimination {
    cone: usize,
    cols: Vec<usize>,
    /// (local row, local column, position in `A.nzval`).
    entries: Vec<(usize, usize, usize)>,
    /// Envelope position of local pair `(a, b)`, `b <= a`, row-major lower triangle.
    pairs: Vec<usize>,
    /// `Gᵀ J G` over the same pairs (`J = diag(1, -1, ...)`), refreshed at every solve: with it the
    /// scaled block `Gᵀ W⁻² G = (2 v vᵀ - Gᵀ J G) / η²`, `v = Gᵀ J w̄`, costs one pass over the
    /// cone's entries and three flops per pair.
    gjg: Vec<f64>,
}

/// The cone rows split between two threads: the first thread takes the cones before `cone` (rows
/// before `row`), the second the others, about half of the cone rows each. Valid when the two
/// halves' cone blocks of the reduced matrix land on disjoint positions and their rows on disjoint
/// columns ([`cone_split`]): the assembly and the cone parts of the solves then give the sequential
/// results bit for bit.
#[derive(Debug, Clone, Copy)]
struct ConeSplit {
    cone: usize,
    row: usize,
    /// First second-order-cone elimination (`soc`) of the second half.
    soc: usize,
    /// First entry of `cone_rows` of the second half.
    cone_row: usize,
}

/// Fewer cones than this stay on one thread (a hand-over costs about a microsecond).
const MIN_SPLIT_CONES: usize = 256;

/// A valid split of the cones near half of the cone rows (see [`ConeSplit`]), or `None`.
fn cone_split(
    cones: &[ConeBlock],
    soc: &[SocElimination],
    arows: &Gather,
    nn: (&[usize], &[usize]),
    cone_rows: &[usize],
    len: usize,
    n: usize,
) -> Option<ConeSplit> {
    if cones.len() < MIN_SPLIT_CONES {
        return None;
    }
    // Cone rows before each cone (zero rows have no cone work): split near half of them. The cones
    // come grouped by kind (all zero rows, then the nonnegative ones, then the second-order
    // cones), so the split falls inside the second-order cones.
    let mut before = Vec::with_capacity(cones.len());
    let mut count = 0;
    for c in cones {
        before.push(count);
        if c.kind != Kind::Zero {
            count += c.dim;
        }
    }
    let mut order: Vec<usize> = (1..cones.len()).collect();
    order.sort_by_key(|&c| before[c].abs_diff(count / 2));
    // Stamp of the candidate that last marked a position (first half) or a column.
    let mut pos_mark = vec![usize::MAX; len];
    let mut col_mark = vec![usize::MAX; n];
    let (nn_ptr, nn_pos) = nn;
    let positions = |c: usize, rows: std::ops::Range<usize>| {
        rows.filter(move |_| cones[c].kind == Kind::Nonneg)
            .flat_map(move |r| nn_pos[nn_ptr[r]..nn_ptr[r + 1]].iter().copied())
    };
    for (stamp, &c) in order.iter().take(64).enumerate() {
        let row = cones[c].start;
        let first_soc = soc.partition_point(|e| e.cone < c);
        let first_row = cone_rows.partition_point(|&r| r < row);
        for (ci, bl) in cones[..c].iter().enumerate() {
            for p in positions(ci, bl.start..bl.start + bl.dim) {
                pos_mark[p] = stamp;
            }
        }
        for e in &soc[..first_soc] {
            for &p in &e.pairs {
                pos_mark[p] = stamp;
            }
        }
        for &r in &cone_rows[..first_row] {
            for &col in &arows.idx[arows.ptr[r]..arows.ptr[r + 1]] {
                col_mark[col] = stamp;
            }
        }
        let clash_nn = cones[c..].iter().enumerate().any(|(i, bl)| {
            positions(c + i, bl.start..bl.start + bl.dim).any(|p| pos_mark[p] == stamp)
        });
        let clash_soc = soc[first_soc..]
            .iter()
            .any(|e| e.pairs.iter().any(|&p| pos_mark[p] == stamp));
        let clash_cols = cone_rows[first_row..].iter().any(|&r| {
            arows.idx[arows.ptr[r]..arows.ptr[r + 1]]
                .iter()
                .any(|&col| col_mark[col] == stamp)
        });
        if !(clash_nn || clash_soc || clash_cols) {
            return Some(ConeSplit {
                cone: c,
                row,
                soc: first_soc,
                cone_row: first_row,
            });
        }
    }
    None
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
        let mut degree = 0.0;
        for bl in &blocks {
            match bl.kind {
                Kind::Zero => {
                    for r in bl.start..bl.start + bl.dim {
                        eq_node[r] = n + meq;
                        meq += 1;
                    }
                }
                Kind::Nonneg => degree += bl.dim as f64,
                Kind::Soc => degree += 1.0,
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
        })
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
        self.assemble_base(d, tol.static_regularization);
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
        self.w.fill(1.0);
        self.eta.fill(1.0);
        for bl in &self.cones {
            if bl.kind == Kind::Soc {
                self.w[bl.start..bl.start + bl.dim].fill(0.0);
                self.w[bl.start] = 1.0;
            }
        }
    }

    /// Nesterov-Todd scaling at `(s, z)` and `λ = W z`; false if an iterate left its cone.
    fn update_scaling(&mut self) -> bool {
        for (ci, bl) in self.cones.iter().enumerate() {
            let rg = bl.start..bl.start + bl.dim;
            match bl.kind {
                Kind::Zero => {}
                Kind::Nonneg => {
                    for r in rg {
                        let (s, z) = (self.s[r], self.z[r]);
                        if !(s > 0.0 && z > 0.0) {
                            return false;
                        }
                        self.w[r] = (s / z).sqrt();
                        self.lambda[r] = (s * z).sqrt();
                    }
                }
                Kind::Soc => {
                    let (s, z) = (&self.s[rg.clone()], &self.z[rg.clone()]);
                    let sjs = soc_det(s);
                    let zjz = soc_det(z);
                    if !(sjs > 0.0 && zjz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
                        return false;
                    }
                    let (ns, nz) = (sjs.sqrt(), zjz.sqrt());
                    let sz: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() / (ns * nz);
                    let gamma = (0.5 * (1.0 + sz)).sqrt();
                    let wb = &mut self.w[rg.clone()];
                    wb[0] = (s[0] / ns + z[0] / nz) / (2.0 * gamma);
                    for i in 1..bl.dim {
                        wb[i] = (s[i] / ns - z[i] / nz) / (2.0 * gamma);
                    }
                    self.eta[ci] = (sjs / zjz).sqrt().sqrt();
                }
            }
        }
        // λ = W z on the second-order cones.
        let z = std::mem::take(&mut self.z);
        let mut lam = std::mem::take(&mut self.lambda);
        for (ci, bl) in self.cones.iter().enumerate() {
            if bl.kind == Kind::Soc {
                let rg = bl.start..bl.start + bl.dim;
                soc_w(
                    self.eta[ci],
                    &self.w[rg.clone()],
                    &z[rg.clone()],
                    &mut lam[rg],
                    false,
                );
            }
        }
        self.z = z;
        self.lambda = lam;
        true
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
    fn assemble_and_factor(&mut self, d: &QpData<'_>) -> bool {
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
            1e-13,
            2e-7,
            helper.as_mut().filter(|_| split),
        );
        self.helper = helper;
        replaced.is_some()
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

/// `out[r] = nonneg(r)` on the nonnegative rows and `soc(cone, rows, out[rows])` on each
/// second-order cone; zero rows untouched. The walk over the cones shared by [`wmul`] and [`wsq`].
#[inline(always)]
fn per_cone(
    cones: &[ConeBlock],
    out: &mut [f64],
    nonneg: impl Fn(usize) -> f64,
    soc: impl FnMut(usize, std::ops::Range<usize>, &mut [f64]),
) {
    per_cone_at(cones, 0, out, 0, nonneg, soc);
}

/// [`per_cone`] over `cones` numbered from `c0`, into `out` holding the rows from `off` on (one
/// thread's half of a [`ConeSplit`]).
#[inline(always)]
fn per_cone_at(
    cones: &[ConeBlock],
    c0: usize,
    out: &mut [f64],
    off: usize,
    nonneg: impl Fn(usize) -> f64,
    mut soc: impl FnMut(usize, std::ops::Range<usize>, &mut [f64]),
) {
    for (i, bl) in cones.iter().enumerate() {
        let rg = bl.start..bl.start + bl.dim;
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => {
                for r in rg {
                    out[r - off] = nonneg(r);
                }
            }
            Kind::Soc => soc(c0 + i, rg.clone(), &mut out[rg.start - off..rg.end - off]),
        }
    }
}

/// `out = W v` (Forward) or `W⁻¹ v` (Inverse) on the cone rows; zero rows untouched.
fn wmul(cones: &[ConeBlock], w: &[f64], eta: &[f64], v: &[f64], dir: Dir, out: &mut [f64]) {
    let inverse = dir == Dir::Inverse;
    per_cone(
        cones,
        out,
        |r| if inverse { v[r] / w[r] } else { w[r] * v[r] },
        |ci, rg, o| soc_w(eta[ci], &w[rg.clone()], &v[rg], o, inverse),
    );
}

/// `out = W² v` (Forward) or `W⁻² v` (Inverse) on the cone rows in one pass; zero rows untouched.
///
/// On a second-order cone `W² = η² (2 w̄ w̄ᵀ - J)` and `W⁻² = (2 J w̄ w̄ᵀ J - J) / η²`, since
/// `H(w̄)² = 2 w̄ w̄ᵀ - J`: one dot product and one update instead of two hyperbolic rotations. The
/// rounding error is of the same order as two rotations' (both O(w̄₀²) near the cone's boundary),
/// and the reduced matrix's cone blocks use the same form.
fn wsq(cones: &[ConeBlock], w: &[f64], eta: &[f64], v: &[f64], dir: Dir, out: &mut [f64]) {
    wsq_at(cones, 0, w, eta, (v, 0), dir, (out, 0));
}

/// [`wsq`] over `cones` numbered from `c0`, with `v` and `out` holding the rows from their offsets
/// on (one thread's half of a [`ConeSplit`]).
fn wsq_at(
    cones: &[ConeBlock],
    c0: usize,
    w: &[f64],
    eta: &[f64],
    (v, voff): (&[f64], usize),
    dir: Dir,
    (out, off): (&mut [f64], usize),
) {
    let inverse = dir == Dir::Inverse;
    per_cone_at(
        cones,
        c0,
        out,
        off,
        |r| {
            let w2 = w[r] * w[r];
            if inverse {
                v[r - voff] / w2
            } else {
                w2 * v[r - voff]
            }
        },
        |ci, rg, o| {
            let e2 = eta[ci] * eta[ci];
            let (sign, scale) = if inverse { (-1.0, 1.0 / e2) } else { (1.0, e2) };
            soc_wsq(
                sign,
                scale,
                &w[rg.clone()],
                &v[rg.start - voff..rg.end - voff],
                o,
            );
        },
    );
}

/// One cone of [`wsq`]: with `u = (w̄₀, sign w̄₁)` (`w̄`, or `J w̄` for the inverse),
/// `out = scale (2 u (uᵀ v) - J v)`.
fn soc_wsq(sign: f64, scale: f64, wb: &[f64], v: &[f64], out: &mut [f64]) {
    if let (Ok(wb), Ok(v), Ok(out)) = (
        <&[f64; 3]>::try_from(wb),
        <&[f64; 3]>::try_from(v),
        <&mut [f64; 3]>::try_from(&mut *out),
    ) {
        // The point-force friction cones: fixed size, no loop.
        let d = 2.0 * (wb[0] * v[0] + sign * (wb[1] * v[1] + wb[2] * v[2]));
        out[0] = scale * (d * wb[0] - v[0]);
        out[1] = scale * (sign * d * wb[1] + v[1]);
        out[2] = scale * (sign * d * wb[2] + v[2]);
        return;
    }
    let w1v1: f64 = wb[1..].iter().zip(&v[1..]).map(|(a, b)| a * b).sum();
    let d = 2.0 * (wb[0] * v[0] + sign * w1v1);
    out[0] = scale * (d * wb[0] - v[0]);
    for ((o, &wi), &vi) in out[1..].iter_mut().zip(&wb[1..]).zip(&v[1..]) {
        *o = scale * (sign * d * wi + vi);
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dir {
    Forward,
    Inverse,
}

/// `s0² - ||s1||²`.
fn soc_det(s: &[f64]) -> f64 {
    s[0] * s[0] - s[1..].iter().map(|v| v * v).sum::<f64>()
}

/// `W v = η H(w̄) v` or `W⁻¹ v = J H(w̄) J v / η`, with `H(w̄) = [w̄₀ w̄₁ᵀ; w̄₁ I + w̄₁w̄₁ᵀ/(1 + w̄₀)]` the
/// hyperbolic rotation of the Nesterov-Todd point (`w̄ᵀ J w̄ = 1`, `J = diag(1, -1, ...)`).
fn soc_w(eta: f64, wb: &[f64], v: &[f64], out: &mut [f64], inverse: bool) {
    let (sign, scale) = if inverse {
        (-1.0, 1.0 / eta)
    } else {
        (1.0, eta)
    };
    if let (Ok(wb), Ok(v), Ok(out)) = (
        <&[f64; 3]>::try_from(wb),
        <&[f64; 3]>::try_from(v),
        <&mut [f64; 3]>::try_from(&mut *out),
    ) {
        // The point-force friction cones: fixed size, no loop.
        let w1v1 = wb[1] * v[1] + wb[2] * v[2];
        let c = sign * v[0] + w1v1 / (1.0 + wb[0]);
        out[0] = scale * (wb[0] * v[0] + sign * w1v1);
        out[1] = scale * (v[1] + c * wb[1]);
        out[2] = scale * (v[2] + c * wb[2]);
        return;
    }
    let w1v1: f64 = wb[1..].iter().zip(&v[1..]).map(|(a, b)| a * b).sum();
    let c = sign * v[0] + w1v1 / (1.0 + wb[0]);
    out[0] = scale * (wb[0] * v[0] + sign * w1v1);
    for i in 1..wb.len() {
        out[i] = scale * (v[i] + c * wb[i]);
    }
}

/// Moves `v` strictly inside the cones (CVXOPT's start): `v += (1 + t) e` where `t` is how far outside
/// it is, if it is not comfortably inside.
fn shift_into_cones(cones: &[ConeBlock], v: &mut [f64]) {
    let mut t = f64::NEG_INFINITY;
    let mut norm = 0.0f64;
    for bl in cones {
        let rg = bl.start..bl.start + bl.dim;
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => {
                for r in rg {
                    t = t.max(-v[r]);
                    norm = norm.max(v[r].abs());
                }
            }
            Kind::Soc => {
                let x = &v[rg];
                let n1 = x[1..].iter().map(|a| a * a).sum::<f64>().sqrt();
                t = t.max(n1 - x[0]);
                norm = norm.max(x[0].abs()).max(n1);
            }
        }
    }
    if t == f64::NEG_INFINITY {
        return;
    }
    if t >= -1e-8 * norm.max(1.0) {
        add_identity(cones, 1.0 + t, v);
    }
}

/// `v += a e` (`e` the identity of every cone).
fn add_identity(cones: &[ConeBlock], a: f64, v: &mut [f64]) {
    for bl in cones {
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => v[bl.start..bl.start + bl.dim]
                .iter_mut()
                .for_each(|x| *x += a),
            Kind::Soc => v[bl.start] += a,
        }
    }
}

/// Jordan product `u ∘ v` on the cone rows.
fn jordan_product(cones: &[ConeBlock], u: &[f64], v: &[f64], out: &mut [f64]) {
    for bl in cones {
        let rg = bl.start..bl.start + bl.dim;
        match bl.kind {
            Kind::Zero => out[rg].fill(0.0),
            Kind::Nonneg => {
                for r in rg {
                    out[r] = u[r] * v[r];
                }
            }
            Kind::Soc => {
                let (u, v) = (&u[rg.clone()], &v[rg.clone()]);
                let o = &mut out[rg];
                o[0] = dotp(u, v);
                for i in 1..u.len() {
                    o[i] = u[0] * v[i] + v[0] * u[i];
                }
            }
        }
    }
}

/// `out = λ \ d` (solves `λ ∘ out = d`); false if `λ` is not strictly inside.
fn jordan_divide(cones: &[ConeBlock], lam: &[f64], d: &[f64], out: &mut [f64]) -> bool {
    for bl in cones {
        let rg = bl.start..bl.start + bl.dim;
        match bl.kind {
            Kind::Zero => out[rg].fill(0.0),
            Kind::Nonneg => {
                for r in rg {
                    out[r] = d[r] / lam[r];
                }
            }
            Kind::Soc => {
                let (l, dd) = (&lam[rg.clone()], &d[rg.clone()]);
                let det = soc_det(l);
                if !(det > 0.0 && l[0] > 0.0) {
                    return false;
                }
                let o = &mut out[rg];
                let l1d1: f64 = l[1..].iter().zip(&dd[1..]).map(|(a, b)| a * b).sum();
                let u0 = (l[0] * dd[0] - l1d1) / det;
                o[0] = u0;
                for i in 1..l.len() {
                    o[i] = (dd[i] - u0 * l[i]) / l[0];
                }
            }
        }
    }
    true
}

/// Largest `α >= 0` with `v + α dv` in the cones (`+inf` if unbounded).
fn max_step(cones: &[ConeBlock], v: &[f64], dv: &[f64]) -> f64 {
    let mut alpha = f64::INFINITY;
    for bl in cones {
        let rg = bl.start..bl.start + bl.dim;
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => {
                for r in rg {
                    if dv[r] < 0.0 {
                        alpha = alpha.min(-v[r] / dv[r]);
                    }
                }
            }
            Kind::Soc => {
                let (x, d) = (&v[rg.clone()], &dv[rg]);
                // q(α) = a α² + 2 b α + c, c > 0 inside; the smallest positive root bounds the step.
                let a = soc_det(d);
                let b = x[0] * d[0] - x[1..].iter().zip(&d[1..]).map(|(p, q)| p * q).sum::<f64>();
                let c = soc_det(x).max(0.0);
                let disc = b * b - a * c;
                if disc >= 0.0 && (a < 0.0 || b < 0.0) {
                    // The root formula without cancellation: with `b > 0` (only with `a < 0`)
                    // `√disc - b` cancels when c is small (an iterate near the boundary) and the step
                    // lands far from the root, past it or at 0.
                    let root = if b > 0.0 {
                        (b + disc.sqrt()) / -a
                    } else {
                        let den = disc.sqrt() - b;
                        if den > 0.0 { c / den } else { 0.0 }
                    };
                    alpha = alpha.min(root);
                }
                // Guard the first coordinate too (round-off near the apex).
                if d[0] < 0.0 {
                    alpha = alpha.min(-x[0] / d[0]);
                }
            }
        }
    }
    alpha
}

/// `sᵀ z` over the cone rows.
fn conic_dot(cones: &[ConeBlock], s: &[f64], z: &[f64]) -> f64 {
    cones
        .iter()
        .filter(|b| b.kind != Kind::Zero)
        .map(|b| dotp(&s[b.start..b.start + b.dim], &z[b.start..b.start + b.dim]))
        .sum()
}

fn dotp(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The structure of a sparse matrix for gathered products: `y = M x` with `M` stored by rows, or
/// `y = Mᵀ x` with `M` stored by columns (one dot product per output entry). The indices are checked
/// once, here, so that the products can skip the per-entry bounds checks: these products are the
/// largest single cost of an interior-point iteration.
#[derive(Debug, Clone)]
struct Gather {
    ptr: Vec<usize>,
    idx: Vec<usize>,
    /// The length `x` must have: every index is below it.
    width: usize,
}

impl Gather {
    /// `None` unless `ptr` starts at 0, never decreases and ends within `idx`, and every index used is
    /// below `width`.
    fn new(ptr: Vec<usize>, idx: Vec<usize>, width: usize) -> Option<Self> {
        let (&first, &last) = (ptr.first()?, ptr.last()?);
        let ok = first == 0
            && ptr.windows(2).all(|w| w[0] <= w[1])
            && last <= idx.len()
            && idx[..last].iter().all(|&j| j < width);
        ok.then_some(Self { ptr, idx, width })
    }

    /// For a column-wise matrix `A` (this structure's rows are `A`'s columns): `aty = Aᵀ z` (the
    /// gathered product of [`Self::mul`], over all columns) and `ax = A x` in the same pass over `A`,
    /// which then is read once for both.
    ///
    /// Each `ax[r]` is summed over its entries in column order, starting from zero: the same sum, in
    /// the same order, as a row-wise gather over `A` sorted by column (so the result is bit for bit
    /// that of [`Self::mul`] on the transposed structure).
    fn mul_both(&self, val: &[f64], z: &[f64], aty: &mut [f64], x: &[f64], ax: &mut [f64]) {
        let cols = self.ptr.len() - 1;
        let nnz = self.ptr[cols];
        assert!(
            aty.len() == cols
                && val.len() >= nnz
                && z.len() >= self.width
                && ax.len() >= self.width
                && x.len() >= cols,
            "fused product: Aᵀz of length {} for {cols} columns, {} values for {nnz} entries, z of \
             length {}, Ax of length {} for width {}, x of length {}",
            aty.len(),
            val.len(),
            z.len(),
            ax.len(),
            self.width,
            x.len()
        );
        ax[..self.width].fill(0.0);
        let (ptr, idx) = (&self.ptr, &self.idx);
        for j in 0..cols {
            let xj = x[j];
            let mut acc = 0.0;
            for k in ptr[j]..ptr[j + 1] {
                // SAFETY: k < ptr[cols] <= idx.len() (checked in `new`) and <= val.len() (asserted
                // above); idx[k] < width <= z.len(), ax.len() (asserted above).
                unsafe {
                    let r = *idx.get_unchecked(k);
                    let v = *val.get_unchecked(k);
                    acc += v * z.get_unchecked(r);
                    *ax.get_unchecked_mut(r) += v * xj;
                }
            }
            aty[j] = acc;
        }
    }

    /// `y[r] = Σ val[k] x[idx[k]]` over the entries `k` of row `r`, for the first `y.len()` rows.
    ///
    /// Each row is summed in order, so the result does not depend on how rows are grouped; two rows
    /// run side by side because one row's sum is a chain of dependent additions, bound by their
    /// latency.
    fn mul(&self, val: &[f64], x: &[f64], y: &mut [f64]) {
        let rows = y.len().min(self.ptr.len() - 1);
        let nnz = self.ptr[rows];
        assert!(
            val.len() >= nnz && x.len() >= self.width,
            "gathered product: {} values for {nnz} entries, x of length {} for width {}",
            val.len(),
            x.len(),
            self.width
        );
        let (ptr, idx) = (&self.ptr, &self.idx);
        // SAFETY: for k < ptr[rows] <= idx.len() (checked in `new`) <= val.len() (asserted above),
        // idx[k] < width <= x.len().
        let term =
            |k: usize| unsafe { val.get_unchecked(k) * x.get_unchecked(*idx.get_unchecked(k)) };
        let mut r = 0;
        while r + 1 < rows {
            let (a0, a1, b1) = (ptr[r], ptr[r + 1], ptr[r + 2]);
            let k = (a1 - a0).min(b1 - a1);
            let (mut a, mut b) = (0.0, 0.0);
            for t in 0..k {
                a += term(a0 + t);
                b += term(a1 + t);
            }
            for t in a0 + k..a1 {
                a += term(t);
            }
            for t in a1 + k..b1 {
                b += term(t);
            }
            y[r] = a;
            y[r + 1] = b;
            r += 2;
        }
        if r < rows {
            y[r] = (ptr[r]..ptr[r + 1]).fold(0.0, |acc, t| acc + term(t));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Nesterov-Todd scaling of a second-order cone maps `z` and `s` to the same `λ`
    /// (`W z = W⁻¹ s`), and `W⁻¹` inverts `W` (round-off: 1e-12).
    #[test]
    fn nesterov_todd_scaling_of_a_second_order_cone() {
        let cones = [ConeBlock {
            kind: Kind::Soc,
            start: 0,
            dim: 3,
        }];
        let mut ipm_w = vec![0.0; 3];
        let mut eta = [0.0];
        let s = [2.0, 0.5, -0.7];
        let z = [1.5, -0.3, 0.4];
        // Same formulas as update_scaling.
        let (ns, nz) = (soc_det(&s).sqrt(), soc_det(&z).sqrt());
        let gamma = (0.5 * (1.0 + dotp(&s, &z) / (ns * nz))).sqrt();
        ipm_w[0] = (s[0] / ns + z[0] / nz) / (2.0 * gamma);
        for i in 1..3 {
            ipm_w[i] = (s[i] / ns - z[i] / nz) / (2.0 * gamma);
        }
        eta[0] = (soc_det(&s) / soc_det(&z)).sqrt().sqrt();
        assert!((soc_det(&ipm_w) - 1.0).abs() < 1e-12, "w̄ᵀ J w̄ = 1");
        let mut wz = [0.0; 3];
        let mut winv_s = [0.0; 3];
        soc_w(eta[0], &ipm_w, &z, &mut wz, false);
        soc_w(eta[0], &ipm_w, &s, &mut winv_s, true);
        for i in 0..3 {
            assert!((wz[i] - winv_s[i]).abs() < 1e-12, "{wz:?} vs {winv_s:?}");
        }
        let mut back = [0.0; 3];
        soc_w(eta[0], &ipm_w, &wz, &mut back, true);
        for i in 0..3 {
            assert!((back[i] - z[i]).abs() < 1e-12);
        }
        let _ = cones;
    }

    #[test]
    fn fused_products_equal_the_gathered_ones_bit_for_bit() {
        // A 4 x 3 matrix by columns (rows 0..4), with an empty column and an empty row (row 2).
        let colptr = vec![0, 3, 3, 6];
        let rowval = vec![0, 1, 3, 0, 1, 3];
        let val = [0.3, -1.7, 2.9, 1e-3, 4.1, -0.6];
        let cols = Gather::new(colptr.clone(), rowval.clone(), 4).expect("valid structure");
        // The same matrix by rows, entries in column order, for the row-wise gather.
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); 4];
        for j in 0..3 {
            for k in colptr[j]..colptr[j + 1] {
                rows[rowval[k]].push((j, val[k]));
            }
        }
        let mut ptr = vec![0];
        let (mut idx, mut rval) = (Vec::new(), Vec::new());
        for r in &rows {
            idx.extend(r.iter().map(|e| e.0));
            rval.extend(r.iter().map(|e| e.1));
            ptr.push(idx.len());
        }
        let by_rows = Gather::new(ptr, idx, 3).expect("valid structure");
        let z = [0.7, -0.2, 5.0, 1.0 / 3.0];
        let x = [1.0 / 7.0, 9.0, -2.5];
        let (mut aty, mut ax) = ([0.0; 3], [f64::NAN; 4]);
        cols.mul_both(&val, &z, &mut aty, &x, &mut ax);
        let (mut aty_ref, mut ax_ref) = ([0.0; 3], [0.0; 4]);
        cols.mul(&val, &z, &mut aty_ref);
        by_rows.mul(&rval, &x, &mut ax_ref);
        assert_eq!(aty.map(f64::to_bits), aty_ref.map(f64::to_bits));
        assert_eq!(ax.map(f64::to_bits), ax_ref.map(f64::to_bits));
        assert_eq!(ax[2], 0.0, "an empty row is cleared");
    }

    #[test]
    fn squared_scaling_equals_two_scalings() {
        // Cones of the sizes the OCPs produce (3: a point force; 7: a CWC) and others, with the
        // Nesterov-Todd point of interior (s, z) built by update_scaling itself. W z = W⁻¹ s checks
        // each size's rotation (the fixed-size path and the loop); W² and W⁻² in one pass must equal two
        // rotations. Tolerance 1e-12 relative: the data are O(1) and both forms lose a few ulps.
        let dims = [2usize, 3, 4, 7];
        let mut cones = vec![ConeBlock {
            kind: Kind::Nonneg,
            start: 0,
            dim: 2,
        }];
        let mut m = 2;
        for &dim in &dims {
            cones.push(ConeBlock {
                kind: Kind::Soc,
                start: m,
                dim,
            });
            m += dim;
        }
        let mut seed = 0.41_f64;
        let mut rnd = || {
            seed = (seed * 9301.0 + 49297.0) % 233280.0;
            seed / 233280.0 - 0.5
        };
        let mut interior = |v: &mut [f64]| {
            for bl in &cones {
                for r in bl.start..bl.start + bl.dim {
                    v[r] = rnd();
                }
                if bl.kind == Kind::Soc {
                    let tail: f64 = v[bl.start + 1..bl.start + bl.dim]
                        .iter()
                        .map(|x| x * x)
                        .sum();
                    v[bl.start] = tail.sqrt() + 0.2;
                } else {
                    for r in bl.start..bl.start + bl.dim {
                        v[r] = v[r].abs() + 0.1;
                    }
                }
            }
        };
        let (mut s, mut z) = (vec![0.0; m], vec![0.0; m]);
        interior(&mut s);
        interior(&mut z);
        let probe: Vec<f64> = (0..m)
            .map(|i| 0.3 + 0.1 * i as f64 - 0.05 * (i % 3) as f64)
            .collect();
        let mut qp = TestQp::new(1);
        for bl in &cones {
            let rows = vec![(vec![(0, 1.0)], 0.0); bl.dim];
            match bl.kind {
                Kind::Nonneg => qp.push(SupportedConeT::NonnegativeConeT(bl.dim), rows),
                _ => qp.push(SupportedConeT::SecondOrderConeT(bl.dim), rows),
            }
        }
        let c = qp.csc();
        let mut ipm = qp.structure(&c);
        ipm.s.copy_from_slice(&s);
        ipm.z.copy_from_slice(&z);
        assert!(ipm.update_scaling(), "interior iterates");
        let (w, eta) = (&ipm.w, &ipm.eta);
        let close = |a: &[f64], b: &[f64], what: &str| {
            for (x, y) in a.iter().zip(b) {
                assert!(
                    (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                    "{what}: {a:?} vs {b:?}"
                );
            }
        };
        let (mut wz, mut winv_s) = (vec![0.0; m], vec![0.0; m]);
        wmul(&ipm.cones, w, eta, &z, Dir::Forward, &mut wz);
        wmul(&ipm.cones, w, eta, &s, Dir::Inverse, &mut winv_s);
        close(&wz, &winv_s, "W z = W⁻¹ s");
        for dir in [Dir::Forward, Dir::Inverse] {
            let (mut once, mut twice, mut sq) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
            wmul(&ipm.cones, w, eta, &probe, dir, &mut once);
            wmul(&ipm.cones, w, eta, &once, dir, &mut twice);
            wsq(&ipm.cones, w, eta, &probe, dir, &mut sq);
            close(&sq, &twice, &format!("{dir:?}"));
        }
    }

    /// A random chain-structured conic QP (stage variables coupled to the next stage by equalities,
    /// nonnegative and second-order cone rows per stage, PSD banded `P`), made feasible and bounded by
    /// construction, solved by this interior point and by Clarabel (the reference). Both run at 1e-10,
    /// so primal solutions and multipliers agree to 1e-6 (strictly convex: the solution is unique;
    /// strict complementarity of the random instance keeps the multipliers unique too).
    #[test]
    fn structured_ipm_matches_clarabel_on_random_chain_qps() {
        let mut seed = 11u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for trial in 0..5 {
            let (stages, nz) = (12, 5);
            let mut qp = TestQp::new(stages * nz);
            for k in 0..stages {
                let o = k * nz;
                let g: Vec<f64> = (0..nz * nz).map(|_| rnd()).collect();
                for i in 0..nz {
                    for j in 0..nz {
                        qp.p[o + i][o + j] +=
                            (0..nz).map(|t| g[i * nz + t] * g[j * nz + t]).sum::<f64>();
                    }
                    qp.p[o + i][o + i] += 0.1;
                }
            }
            qp.q = (0..stages * nz).map(|_| rnd()).collect();
            // b = A x_f + s_f with s_f inside the cones: feasible by construction.
            let xf: Vec<f64> = (0..stages * nz).map(|_| rnd()).collect();
            let at = |row: &[(usize, f64)]| row.iter().map(|&(c, v)| v * xf[c]).sum::<f64>();
            let mut eq = Vec::new();
            for k in 0..stages - 1 {
                for r in 0..2 {
                    let mut row: Vec<(usize, f64)> = (0..nz).map(|j| (k * nz + j, rnd())).collect();
                    row.push(((k + 1) * nz + r, -1.0));
                    let b = at(&row);
                    eq.push((row, b));
                }
            }
            qp.push(SupportedConeT::ZeroConeT(eq.len()), eq);
            let mut nn = Vec::new();
            for k in 0..stages {
                for _ in 0..2 {
                    let row: Vec<(usize, f64)> = (0..nz).map(|j| (k * nz + j, rnd())).collect();
                    let b = at(&row) + 0.5 + rnd().abs();
                    nn.push((row, b));
                }
            }
            qp.push(SupportedConeT::NonnegativeConeT(nn.len()), nn);
            for k in 0..stages {
                let rows = (0..3)
                    .map(|r| {
                        let row: Vec<(usize, f64)> =
                            (0..3).map(|j| (k * nz + 2 + j, rnd())).collect();
                        let s = if r == 0 { 2.0 } else { rnd() };
                        let b = at(&row) + s;
                        (row, b)
                    })
                    .collect();
                qp.push(SupportedConeT::SecondOrderConeT(3), rows);
            }
            matches_clarabel(&qp, 1e-6, &format!("trial {trial}"));
        }
    }

    /// The step to the boundary of a second-order cone lands on the boundary.
    #[test]
    fn max_step_reaches_the_cone_boundary() {
        let cones = [ConeBlock {
            kind: Kind::Soc,
            start: 0,
            dim: 3,
        }];
        let x = [1.0, 0.2, 0.1];
        let d = [-0.5, 1.0, 0.3];
        let a = max_step(&cones, &x, &d);
        let y: Vec<f64> = x.iter().zip(&d).map(|(p, q)| p + a * q).collect();
        assert!(soc_det(&y).abs() < 1e-12 && y[0] > 0.0, "{y:?}");
        let inside = [0.1, 0.0, 0.0];
        assert_eq!(max_step(&cones, &x, &inside), f64::INFINITY);
    }

    // ---- Edge cases (review). Shared helpers: a QP as dense P plus row lists, converted to CSC
    // exactly like the random chain test, solved by this IPM and by Clarabel's DefaultSolver.

    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};

    /// A QP in test form: `P` dense symmetric (upper triangle taken), `A` by rows.
    struct TestQp {
        n: usize,
        p: Vec<Vec<f64>>,
        q: Vec<f64>,
        rows: Vec<Vec<(usize, f64)>>,
        b: Vec<f64>,
        cones: Vec<SupportedConeT<f64>>,
    }

    struct Csc {
        pc: Vec<usize>,
        pr: Vec<usize>,
        pv: Vec<f64>,
        ac: Vec<usize>,
        ar: Vec<usize>,
        av: Vec<f64>,
    }

    impl TestQp {
        fn new(n: usize) -> Self {
            Self {
                n,
                p: vec![vec![0.0; n]; n],
                q: vec![0.0; n],
                rows: Vec::new(),
                b: Vec::new(),
                cones: Vec::new(),
            }
        }

        /// Appends a cone with its rows `(entries, b)`.
        fn push(&mut self, cone: SupportedConeT<f64>, rows: Vec<(Vec<(usize, f64)>, f64)>) {
            for (r, b) in rows {
                self.rows.push(r);
                self.b.push(b);
            }
            self.cones.push(cone);
        }

        fn m(&self) -> usize {
            self.rows.len()
        }

        fn csc(&self) -> Csc {
            let n = self.n;
            let (mut pc, mut pr, mut pv) = (vec![0], Vec::new(), Vec::new());
            for c in 0..n {
                for r in 0..=c {
                    if self.p[r][c] != 0.0 {
                        pr.push(r);
                        pv.push(self.p[r][c]);
                    }
                }
                pc.push(pr.len());
            }
            let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
            for (ri, row) in self.rows.iter().enumerate() {
                for &(c, v) in row {
                    cols[c].push((ri, v));
                }
            }
            let (mut ac, mut ar, mut av) = (vec![0], Vec::new(), Vec::new());
            for col in &cols {
                for &(ri, v) in col {
                    ar.push(ri);
                    av.push(v);
                }
                ac.push(ar.len());
            }
            Csc {
                pc,
                pr,
                pv,
                ac,
                ar,
                av,
            }
        }

        /// This IPM at 1e-10 tolerances (the tightest the SQP uses): status, x, z, iterations.
        fn ipm(&self) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
            let c = self.csc();
            self.ipm_with(&c, &self.q, &self.b)
        }

        fn ipm_with(&self, c: &Csc, q: &[f64], b: &[f64]) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
            solve_with(&mut self.structure(c), c, q, b)
        }

        fn structure(&self, c: &Csc) -> StructuredIpm {
            StructuredIpm::new(
                false,
                self.n,
                &c.pc,
                &c.pr,
                &c.ac,
                &c.ar,
                self.m(),
                &self.cones,
            )
            .expect("supported cones")
        }

        fn clarabel(&self) -> (SolverStatus, Vec<f64>, Vec<f64>) {
            let c = self.csc();
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .tol_gap_abs(1e-10)
                .tol_gap_rel(1e-10)
                .tol_feas(1e-10)
                .build()
                .expect("settings");
            let pm = CscMatrix::new(self.n, self.n, c.pc, c.pr, c.pv);
            let am = CscMatrix::new(self.m(), self.n, c.ac, c.ar, c.av);
            let mut cl =
                DefaultSolver::new(&pm, &self.q, &am, &self.b, &self.cones, settings).expect("qp");
            cl.solve();
            (
                cl.solution.status,
                cl.solution.x.clone(),
                cl.solution.z.clone(),
            )
        }
    }

    /// One solve of `(c, q, b)` with an analysed structure: status, x, z, iterations.
    fn solve_with(
        ipm: &mut StructuredIpm,
        c: &Csc,
        q: &[f64],
        b: &[f64],
    ) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
        let data = QpData {
            p: &c.pv,
            q,
            a: &c.av,
            b,
        };
        let st = ipm.solve(&data, &TOL, false);
        (
            st,
            ipm.primal().to_vec(),
            ipm.dual().to_vec(),
            ipm.iterations,
        )
    }

    /// `||(x[i], x[i + 1])|| <= radius` as a 3-dimensional second-order cone.
    fn push_disc(qp: &mut TestQp, i: usize, radius: f64) {
        qp.push(
            SupportedConeT::SecondOrderConeT(3),
            vec![
                (vec![], radius),
                (vec![(i, -1.0)], 0.0),
                (vec![(i + 1, -1.0)], 0.0),
            ],
        );
    }

    /// Rows of one cone block: `(entries, b)` per row.
    type Block = (SupportedConeT<f64>, Vec<(Vec<(usize, f64)>, f64)>);

    /// A test QP with `P = p_diag I`, linear term `q` (zeros if empty) and the given cone blocks.
    fn qp_case(n: usize, p_diag: f64, q: &[f64], blocks: Vec<Block>) -> TestQp {
        let mut qp = TestQp::new(n);
        for i in 0..n {
            qp.p[i][i] = p_diag;
        }
        if !q.is_empty() {
            qp.q = q.to_vec();
        }
        for (cone, rows) in blocks {
            qp.push(cone, rows);
        }
        qp
    }

    const TOL: IpmTolerances = IpmTolerances {
        gap_abs: 1e-10,
        gap_rel: 1e-10,
        feas: 1e-10,
        max_iter: 60,
        static_regularization: 1e-6,
    };

    fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol,
                "{what}[{i}]: {x} vs {y} (tol {tol})\n{a:?}\n{b:?}"
            );
        }
    }

    /// Solves with both; both must be Solved, and x, z agree to `tol`. Returns the IPM's (x, z).
    fn matches_clarabel(qp: &TestQp, tol: f64, what: &str) -> (Vec<f64>, Vec<f64>) {
        let (st, x, z, it) = qp.ipm();
        assert_eq!(
            st,
            IpmStatus::Solved,
            "{what}: IPM status after {it} iterations"
        );
        let (cst, cx, cz) = qp.clarabel();
        assert_eq!(cst, SolverStatus::Solved, "{what}: Clarabel");
        assert_close(&format!("{what} x"), &x, &cx, tol);
        assert_close(&format!("{what} z"), &z, &cz, tol);
        (x, z)
    }

    /// Case 1: An LP (`P = 0`): `min x0 + 2x1 + 3x2 + x3/2` s.t. `x >= 0`, `Σx = 1`, `x0 - x1 = 0.2`. The
    /// optimum is the nondegenerate vertex x = (0.2, 0, 0, 0.8) with unique multipliers, so both
    /// solvers at 1e-10 agree to 1e-7 (an LP's interior point error is O(μ), μ ~ 1e-11 here) and match
    /// the vertex to 1e-7.
    #[test]
    fn lp_with_nonnegative_rows_and_equalities_matches_clarabel() {
        let mut qp = TestQp::new(4);
        qp.q = vec![1.0, 2.0, 3.0, 0.5];
        qp.push(
            SupportedConeT::ZeroConeT(2),
            vec![
                ((0..4).map(|j| (j, 1.0)).collect(), 1.0),
                (vec![(0, 1.0), (1, -1.0)], 0.2),
            ],
        );
        qp.push(
            SupportedConeT::NonnegativeConeT(4),
            (0..4).map(|j| (vec![(j, -1.0)], 0.0)).collect(),
        );
        let (x, z) = matches_clarabel(&qp, 1e-7, "LP");
        assert_close("LP vertex", &x, &[0.2, 0.0, 0.0, 0.8], 1e-7);
        // Dual feasibility by hand: q + Aᵀz = 0 with z on x1, x2 strictly positive (active bounds).
        assert!(z[3] > 0.1 && z[4] > 0.1, "{z:?}");
    }

    /// Case 2: Equality rows only (barrier degree 0, no cone at all): the solution is the KKT system's,
    /// solved here densely as the independent truth. 1e-8: the IPM's static regularization (1e-6) is
    /// removed by refinement to O(δ²) and the KKT matrix is well conditioned.
    #[test]
    fn equality_only_qp_matches_clarabel_and_the_kkt_solution() {
        let n = 6;
        let mut qp = TestQp::new(n);
        for i in 0..n {
            qp.p[i][i] = 2.0 + i as f64 * 0.3;
            if i + 1 < n {
                qp.p[i][i + 1] = 0.5;
                qp.p[i + 1][i] = 0.5;
            }
            qp.q[i] = (i as f64 * 1.3).sin();
        }
        let rows = vec![
            (vec![(0, 1.0), (1, 1.0), (2, 1.0)], 1.0),
            (vec![(2, 1.0), (3, -2.0)], -0.5),
            (vec![(4, 1.0), (5, 3.0), (0, -1.0)], 2.0),
        ];
        qp.push(SupportedConeT::ZeroConeT(3), rows);
        let (x, z) = matches_clarabel(&qp, 1e-8, "equality QP");
        // Dense KKT [P Aᵀ; A 0] [x; z] = [-q; b] by Gaussian elimination with partial pivoting.
        let m = qp.m();
        let k = n + m;
        let mut mat = vec![vec![0.0; k + 1]; k];
        for i in 0..n {
            mat[i][..n].copy_from_slice(&qp.p[i]);
            mat[i][k] = -qp.q[i];
        }
        for (r, row) in qp.rows.iter().enumerate() {
            for &(c, v) in row {
                mat[n + r][c] = v;
                mat[c][n + r] = v;
            }
            mat[n + r][k] = qp.b[r];
        }
        for col in 0..k {
            let piv = (col..k)
                .max_by(|&a, &b| mat[a][col].abs().total_cmp(&mat[b][col].abs()))
                .expect("rows");
            mat.swap(col, piv);
            for r in 0..k {
                if r != col {
                    let f = mat[r][col] / mat[col][col];
                    for c in col..=k {
                        mat[r][c] -= f * mat[col][c];
                    }
                }
            }
        }
        let sol: Vec<f64> = (0..k).map(|i| mat[i][k] / mat[i][i]).collect();
        assert_close("x vs KKT", &x, &sol[..n], 1e-8);
        assert_close("z vs KKT", &z, &sol[n..], 1e-8);
    }

    /// Case 2b: no rows at all (`m = 0`): x = -P⁻¹q for a diagonal P, to 1e-9 (refinement removes
    /// the 1e-6 static regularization to O(δ²)).
    #[test]
    fn unconstrained_qp_without_rows() {
        let mut qp = TestQp::new(3);
        for i in 0..3 {
            qp.p[i][i] = 1.0 + i as f64;
            qp.q[i] = 1.0 - i as f64;
        }
        let (st, x, z, _) = qp.ipm();
        assert_eq!(st, IpmStatus::Solved);
        assert!(z.is_empty());
        assert_close("x", &x, &[-1.0, 0.0, 1.0 / 3.0], 1e-9);
    }

    /// Case 3a: A two-dimensional second-order cone (`|x| <= 2`, written as `(2, x) ∈ Q²`, its first row
    /// has no entry in `A`): `min ½(x - 3)²` sits at x = 2 with z = (1, -1) (from `x - 3 - z1 = 0`
    /// and `z ⊥ s = (2, 2)` on the boundary). 1e-7: strictly complementary, O(μ) error.
    #[test]
    fn second_order_cone_of_dimension_two() {
        let mut qp = TestQp::new(1);
        qp.p[0][0] = 1.0;
        qp.q[0] = -3.0;
        qp.push(
            SupportedConeT::SecondOrderConeT(2),
            vec![(vec![], 2.0), (vec![(0, -1.0)], 0.0)],
        );
        let (x, z) = matches_clarabel(&qp, 1e-7, "Q2");
        assert_close("Q2 x", &x, &[2.0], 1e-7);
        assert_close("Q2 z", &z, &[1.0, -1.0], 1e-7);
    }

    /// Case 3b: A seven-dimensional cone: `min ½||x - c||²` over the unit ball of R⁶ with `||c|| = 3`:
    /// x = c/3, z = (2, -2c/3) (the multiplier of `(1, x) ∈ Q⁷`). 1e-7 as above.
    #[test]
    fn second_order_cone_of_dimension_seven() {
        let n = 6;
        let mut qp = TestQp::new(n);
        let c = [1.0, -2.0, 0.5, 1.5, -1.0, 0.0];
        let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
        let c: Vec<f64> = c.iter().map(|v| 3.0 * v / norm).collect();
        for i in 0..n {
            qp.p[i][i] = 1.0;
            qp.q[i] = -c[i];
        }
        let mut rows = vec![(vec![], 1.0)];
        rows.extend((0..n).map(|i| (vec![(i, -1.0)], 0.0)));
        qp.push(SupportedConeT::SecondOrderConeT(7), rows);
        let (x, z) = matches_clarabel(&qp, 1e-7, "Q7");
        let xs: Vec<f64> = c.iter().map(|v| v / 3.0).collect();
        assert_close("Q7 x", &x, &xs, 1e-7);
        let mut zs = vec![2.0];
        zs.extend(c.iter().map(|v| -2.0 * v / 3.0));
        assert_close("Q7 z", &z, &zs, 1e-7);
    }

    /// Discs on overlapping variable pairs of 8 variables (`P = I`), some active, and a nonnegative row.
    fn discs_qp() -> TestQp {
        let n = 8;
        let q: Vec<f64> = (0..n).map(|i| 1.5 * (1.0 + i as f64).sin()).collect();
        let mut qp = qp_case(n, 1.0, &q, vec![]);
        qp.push(
            SupportedConeT::NonnegativeConeT(1),
            vec![(vec![(0, 1.0), (3, 1.0)], 0.5)],
        );
        for (i, r) in [(0, 0.4), (2, 2.0), (3, 0.3), (5, 0.7)] {
            push_disc(&mut qp, i, r);
        }
        qp
    }

    /// A structure is analysed once and solved many times (once per SQP iteration): a second solve of
    /// the same data must repeat the first exactly (same iterations, bit-identical solution), so no
    /// scratch state of one solve leaks into the next. Discs on overlapping variable pairs, some
    /// active, with a nonnegative row, and a solve of other data in between.
    #[test]
    fn a_reused_interior_point_repeats_its_solve() {
        let qp = discs_qp();
        let c = qp.csc();
        let mut ipm = qp.structure(&c);
        let mut run = |q: &[f64]| solve_with(&mut ipm, &c, q, &qp.b);
        let first = run(&qp.q);
        assert_eq!(first.0, IpmStatus::Solved);
        let other: Vec<f64> = qp.q.iter().map(|v| -0.5 * v).collect();
        assert_eq!(run(&other).0, IpmStatus::Solved);
        let again = run(&qp.q);
        assert_eq!(first.3, again.3, "iterations");
        assert_eq!(first.1, again.1, "primal");
        assert_eq!(first.2, again.2, "dual");
        // Against Clarabel to 1e-5: both objectives agree to 1e-10, and with P = I a gap of ε leaves
        // the solution accurate to about √ε.
        matches_clarabel(&qp, 1e-5, "reused discs");
    }

    /// A warm start from the solution of a nearby QP (the linear term moved by 2 %, as between two late
    /// SQP iterations) reaches the cold start's solution, in fewer iterations. 1e-5: both solves stop
    /// at a gap of 1e-10 with P = I, which leaves each solution accurate to about √1e-10 = 1e-5 (the
    /// same bound as against Clarabel in `a_reused_interior_point_repeats_its_solve`).
    #[test]
    fn a_warm_start_from_a_nearby_qp_solves_it_in_fewer_iterations() {
        let qp = discs_qp();
        let c = qp.csc();
        let moved: Vec<f64> =
            qp.q.iter()
                .enumerate()
                .map(|(i, v)| v + 0.02 * (2.0 + i as f64).cos())
                .collect();
        let mut warm = qp.structure(&c);
        assert_eq!(solve_with(&mut warm, &c, &qp.q, &qp.b).0, IpmStatus::Solved);
        let data = QpData {
            p: &c.pv,
            q: &moved,
            a: &c.av,
            b: &qp.b,
        };
        assert_eq!(warm.solve(&data, &TOL, true), IpmStatus::Solved);
        assert!(warm.warm_started);
        let mut cold = qp.structure(&c);
        let reference = solve_with(&mut cold, &c, &moved, &qp.b);
        assert_eq!(reference.0, IpmStatus::Solved);
        assert!(!cold.warm_started);
        assert_close("warm primal", warm.primal(), &reference.1, 1e-5);
        assert_close("warm dual", warm.dual(), &reference.2, 1e-5);
        assert!(
            warm.iterations < reference.3,
            "warm {} iterations, cold {}",
            warm.iterations,
            reference.3
        );
    }

    /// Case 3c: The optimum at the apex: `(t, x) ∈ Q⁴` with `min ½(t² + ||x||²) + 2t - cᵀx`, `||c|| < 2`.
    /// At 0 the gradient `(2, -c)` lies strictly inside the cone, so (t, x) = 0 and z = (2, -c): s at
    /// the apex, z interior (strictly complementary). 1e-7: O(μ) error.
    #[test]
    fn second_order_cone_optimum_at_the_apex() {
        let mut qp = TestQp::new(4);
        let c = [0.5, -0.3, 0.4];
        for i in 0..4 {
            qp.p[i][i] = 1.0;
        }
        qp.q = vec![2.0, -c[0], -c[1], -c[2]];
        qp.push(
            SupportedConeT::SecondOrderConeT(4),
            (0..4).map(|i| (vec![(i, -1.0)], 0.0)).collect(),
        );
        let (x, z) = matches_clarabel(&qp, 1e-7, "apex");
        assert_close("apex x", &x, &[0.0; 4], 1e-7);
        assert_close("apex z", &z, &[2.0, -c[0], -c[1], -c[2]], 1e-7);
    }

    /// Case 4a: Many cones, a third active and the rest inactive, strictly complementary by construction:
    /// blocks `x_k ∈ R³` with `||x_k|| <= r_k` (Q⁴) and `x_k[0] <= u_k`, targets `c_k` well inside
    /// or well outside. Unique primal and dual (strictly convex, strictly complementary, linearly
    /// independent active constraints). 1e-5 against Clarabel: the stopping test bounds the gap at
    /// ~2e-9 here, and with `λmin(P) = 1` that allows `||x - x*|| <= √(2 gap)` ~ 6e-5 in principle;
    /// observed 1.2e-6 on z (and 1e-6 on x when all cones are active; the exact weighted projection
    /// gives 0.94742647 for x[0], IPM 0.94742741, Clarabel 0.94742634). Before the second refinement
    /// step this returned Failed after 12 iterations (primal residual 5e-13 at it. 8, 3e-3 at 12).
    #[test]
    fn many_active_and_inactive_cones_match_clarabel() {
        // `deep`: the halfspace 0.3 below the target (multiplier 0.3); otherwise at -0.2 (the
        // instance that failed with one refinement step; its halfspace multipliers are small).
        // `all_active`: every ball active.
        for (deep, all_active) in [(true, false), (false, false), (false, true)] {
            let what = format!("many cones (deep {deep}, all active {all_active})");
            let blocks = 20;
            let n = 3 * blocks;
            let mut qp = TestQp::new(n);
            let mut soc_rows = Vec::new();
            let mut nn_rows = Vec::new();
            for k in 0..blocks {
                let o = 3 * k;
                let dir = [(k as f64).cos(), (k as f64 * 0.7).sin(), 0.3];
                let nd = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
                // Every third block far outside the ball, every third well inside, the rest cut by
                // the halfspace only.
                let mode = if all_active { 0 } else { k % 3 };
                let (len, r, u) = match mode {
                    0 => (3.0, 1.0, 10.0),
                    1 => (0.3, 1.0, 10.0),
                    _ if deep => (0.5, 5.0, 0.5 * dir[0] / nd - 0.3),
                    _ => (0.5, 5.0, -0.2),
                };
                for i in 0..3 {
                    qp.p[o + i][o + i] = 1.0 + 0.1 * i as f64;
                    qp.q[o + i] = -qp.p[o + i][o + i] * len * dir[i] / nd;
                }
                let mut rows = vec![(vec![], r)];
                rows.extend((0..3).map(|i| (vec![(o + i, -1.0)], 0.0)));
                soc_rows.push(rows);
                nn_rows.push((vec![(o, 1.0)], u));
            }
            qp.push(SupportedConeT::NonnegativeConeT(blocks), nn_rows);
            for rows in soc_rows {
                qp.push(SupportedConeT::SecondOrderConeT(4), rows);
            }
            let (_, z) = matches_clarabel(&qp, 1e-5, &what);
            if !deep || all_active {
                continue;
            }
            // The pattern is the intended one: multipliers of active balls clearly nonzero, of
            // inactive ones at zero; the halfspace cuts its target 0.3 deep, so its multiplier is
            // P₀₀ · 0.3 = 0.3, or 0 where inactive.
            for k in 0..blocks {
                let zs = z[blocks + 4 * k];
                match k % 3 {
                    0 => assert!(zs > 0.1, "block {k}: {zs}"),
                    _ => assert!(zs.abs() < 1e-6, "block {k}: {zs}"),
                }
                let zn = z[k];
                if k % 3 == 2 {
                    assert!(
                        (zn - 0.3).abs() < 1e-5,
                        "block {k}: halfspace multiplier {zn}"
                    );
                } else {
                    assert!(zn.abs() < 1e-6, "block {k}: halfspace multiplier {zn}");
                }
            }
        }
    }

    /// Case 4b: Degenerate optima (an active constraint with a zero multiplier, and duplicated rows that
    /// make the multipliers non-unique). The IPM may fail (Clarabel then solves); if it claims
    /// Solved, x must match Clarabel to 1e-4 (degenerate: the interior point's error is O(√μ), not
    /// O(μ), and μ ~ 1e-11) and the objective to 1e-7.
    #[test]
    fn degenerate_qps_never_solved_wrong() {
        let mut cases = Vec::new();
        // min ½(x0 - 1)² + ½(x1 + 1)² s.t. x0 <= 1 (active, multiplier 0), x1 >= -1 (same).
        let mut qp = TestQp::new(2);
        qp.p[0][0] = 1.0;
        qp.p[1][1] = 1.0;
        qp.q = vec![-1.0, 1.0];
        qp.push(
            SupportedConeT::NonnegativeConeT(2),
            vec![(vec![(0, 1.0)], 1.0), (vec![(1, -1.0)], 1.0)],
        );
        cases.push(("zero multiplier", qp));
        // min ½||x - c||² with ||x|| <= 1, ||c|| = 1: on the boundary with a zero multiplier.
        let mut qp = TestQp::new(3);
        let c = [0.6, 0.0, 0.8];
        for i in 0..3 {
            qp.p[i][i] = 1.0;
            qp.q[i] = -c[i];
        }
        let mut rows = vec![(vec![], 1.0)];
        rows.extend((0..3).map(|i| (vec![(i, -1.0)], 0.0)));
        qp.push(SupportedConeT::SecondOrderConeT(4), rows);
        cases.push(("SOC zero multiplier", qp));
        // LP with the same active row three times and a duplicated equality (rank-deficient Aₑ).
        let mut qp = TestQp::new(2);
        qp.q = vec![1.0, 1.0];
        qp.push(
            SupportedConeT::ZeroConeT(2),
            vec![
                (vec![(0, 1.0), (1, -1.0)], 0.0),
                (vec![(0, 1.0), (1, -1.0)], 0.0),
            ],
        );
        qp.push(
            SupportedConeT::NonnegativeConeT(3),
            vec![
                (vec![(0, -1.0)], -1.0),
                (vec![(0, -1.0)], -1.0),
                (vec![(0, -2.0)], -2.0),
            ],
        );
        cases.push(("duplicated rows", qp));
        for (what, qp) in &cases {
            let (cst, cx, _) = qp.clarabel();
            assert_eq!(cst, SolverStatus::Solved, "{what}: Clarabel");
            let (st, x, _, it) = qp.ipm();
            // The divergence and stall tests hand such QPs on well before the cap.
            assert!(it <= 2 * STALL_WINDOW, "{what}: {it} iterations");
            eprintln!("{what}: failed after {it} iterations");
            if st == IpmStatus::Solved {
                assert_close(what, &x, &cx, 1e-4);
                let obj = |x: &[f64]| {
                    let mut f = 0.0;
                    for i in 0..qp.n {
                        f += qp.q[i] * x[i];
                        for j in 0..qp.n {
                            f += 0.5 * x[i] * qp.p[i][j] * x[j];
                        }
                    }
                    f
                };
                assert!((obj(&x) - obj(&cx)).abs() < 1e-7, "{what}: objective");
            }
        }
    }

    /// Case 5: Infeasible (contradicting equalities; an empty intersection of halfspaces; a ball and a
    /// halfspace apart) and unbounded (`P = 0`, q along a free direction; a ray inside a cone) QPs:
    /// Clarabel certifies each, and the IPM must report Failed within its iteration cap.
    #[test]
    fn infeasible_and_unbounded_qps_fail() {
        use SolverStatus::{DualInfeasible, PrimalInfeasible};
        use SupportedConeT::{NonnegativeConeT as Nn, SecondOrderConeT as Soc, ZeroConeT as Zero};
        let cases = [
            (
                "contradicting equalities",
                qp_case(
                    2,
                    1.0,
                    &[],
                    vec![(Zero(2), vec![(vec![(0, 1.0)], 1.0), (vec![(0, 1.0)], 2.0)])],
                ),
                PrimalInfeasible,
            ),
            (
                "x >= 1 and x <= 0",
                qp_case(
                    1,
                    1.0,
                    &[],
                    vec![(Nn(2), vec![(vec![(0, -1.0)], -1.0), (vec![(0, 1.0)], 0.0)])],
                ),
                PrimalInfeasible,
            ),
            (
                "ball and halfspace apart",
                qp_case(
                    2,
                    1.0,
                    &[],
                    vec![
                        (
                            Soc(3),
                            vec![
                                (vec![], 1.0),
                                (vec![(0, -1.0)], 0.0),
                                (vec![(1, -1.0)], 0.0),
                            ],
                        ),
                        (Nn(1), vec![(vec![(0, -1.0)], -2.0)]),
                    ],
                ),
                PrimalInfeasible,
            ),
            // Infeasible with a direction (1, 1) along which x can drift unboundedly (P = 0, q = 0):
            // the relative residual scale grows with ||x||, which must not fake convergence.
            (
                "infeasible with a free drift",
                qp_case(
                    2,
                    0.0,
                    &[],
                    vec![(
                        Nn(2),
                        vec![
                            (vec![(0, -1.0), (1, 1.0)], -1.0),
                            (vec![(0, 1.0), (1, -1.0)], 0.0),
                        ],
                    )],
                ),
                PrimalInfeasible,
            ),
            // Infeasible and unbounded at once: x0 >= 1, x0 <= 0, min -x1 with x1 >= 0.
            (
                "infeasible and unbounded",
                qp_case(
                    2,
                    0.0,
                    &[0.0, -1.0],
                    vec![(
                        Nn(3),
                        vec![
                            (vec![(0, -1.0)], -1.0),
                            (vec![(0, 1.0)], 0.0),
                            (vec![(1, -1.0)], 0.0),
                        ],
                    )],
                ),
                PrimalInfeasible,
            ),
            (
                "free direction",
                qp_case(
                    2,
                    0.0,
                    &[1.0, -1.0],
                    vec![(Nn(1), vec![(vec![(0, -1.0)], 0.0)])],
                ),
                DualInfeasible,
            ),
            (
                "ray in a cone",
                qp_case(
                    3,
                    0.0,
                    &[-1.0, 0.0, 0.5],
                    vec![(Soc(3), (0..3).map(|i| (vec![(i, -1.0)], 0.0)).collect())],
                ),
                DualInfeasible,
            ),
        ];
        for (what, qp, expect) in &cases {
            let (cst, _, _) = qp.clarabel();
            assert_eq!(cst, *expect, "{what}: Clarabel's certificate");
            let (st, x, _, it) = qp.ipm();
            assert_eq!(st, IpmStatus::Failed, "{what}: x = {x:?}");
            // The divergence and stall tests hand such QPs on well before the cap.
            assert!(it <= 2 * STALL_WINDOW, "{what}: {it} iterations");
            eprintln!("{what}: failed after {it} iterations");
        }
    }

    /// Case 5b: cone rows without any `A` entry (the constant `s = b` must lie in the cone): with b
    /// inside, the QP solves to Clarabel's answer (1e-7) and the constant rows' multipliers vanish
    /// (inactive); with b outside (infeasible), Failed within the cap, no panic.
    #[test]
    fn constant_cone_rows() {
        for (b0, feasible) in [(2.0, true), (0.5, false)] {
            let mut qp = TestQp::new(2);
            qp.p[0][0] = 1.0;
            qp.p[1][1] = 2.0;
            qp.q = vec![-1.0, 0.5];
            qp.push(
                SupportedConeT::NonnegativeConeT(2),
                vec![(vec![(0, 1.0)], 0.5), (vec![], b0 - 1.0)],
            );
            qp.push(
                SupportedConeT::SecondOrderConeT(3),
                vec![(vec![], b0), (vec![], 1.0), (vec![], 0.0)],
            );
            let (cst, cx, cz) = qp.clarabel();
            let (st, x, z, it) = qp.ipm();
            assert!(it <= TOL.max_iter);
            if feasible {
                assert_eq!(cst, SolverStatus::Solved);
                assert_eq!(st, IpmStatus::Solved, "{it} iterations");
                assert_close("x", &x, &cx, 1e-7);
                assert_close("z", &z, &cz, 1e-7);
                assert_close("constant rows' z", &z[1..], &[0.0; 4], 1e-7);
            } else {
                assert_eq!(cst, SolverStatus::PrimalInfeasible);
                assert_eq!(st, IpmStatus::Failed);
            }
        }
    }

    /// Case 6: A NaN or an infinity in any of q, b, P or A: Failed, no panic.
    #[test]
    fn non_finite_data_fails_without_panicking() {
        let mut qp = TestQp::new(3);
        for i in 0..3 {
            qp.p[i][i] = 1.0;
            qp.q[i] = 0.5 - i as f64;
        }
        qp.p[0][1] = 0.2;
        qp.p[1][0] = 0.2;
        qp.push(
            SupportedConeT::ZeroConeT(1),
            vec![(vec![(0, 1.0), (2, 1.0)], 1.0)],
        );
        qp.push(
            SupportedConeT::NonnegativeConeT(1),
            vec![(vec![(1, -1.0)], 0.0)],
        );
        let mut rows = vec![(vec![], 2.0)];
        rows.extend((0..3).map(|i| (vec![(i, -1.0)], 0.0)));
        qp.push(SupportedConeT::SecondOrderConeT(4), rows);
        assert_eq!(qp.ipm().0, IpmStatus::Solved, "the clean QP solves");
        let c0 = qp.csc();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for i in 0..3 {
                let mut q = qp.q.clone();
                q[i] = bad;
                assert_eq!(
                    qp.ipm_with(&c0, &q, &qp.b).0,
                    IpmStatus::Failed,
                    "q[{i}] = {bad}"
                );
            }
            for r in 0..qp.m() {
                let mut b = qp.b.clone();
                b[r] = bad;
                assert_eq!(
                    qp.ipm_with(&c0, &qp.q, &b).0,
                    IpmStatus::Failed,
                    "b[{r}] = {bad}"
                );
            }
            for k in 0..c0.pv.len() {
                let mut c = qp.csc();
                c.pv[k] = bad;
                let st = qp.ipm_with(&c, &qp.q, &qp.b).0;
                assert_eq!(st, IpmStatus::Failed, "P entry {k} = {bad}");
            }
            for k in 0..c0.av.len() {
                let mut c = qp.csc();
                c.av[k] = bad;
                let st = qp.ipm_with(&c, &qp.q, &qp.b).0;
                assert_eq!(st, IpmStatus::Failed, "A entry {k} = {bad}");
            }
        }
    }

    /// Case 7: A dense column: a free "phase duration" T enters every stage's dynamics equality and a
    /// bound per stage, so its KKT node has degree > 128 and is ordered last by the envelope. The
    /// IPM must still match Clarabel (strictly convex, 1e-6 as the random chain test).
    #[test]
    fn dense_coupling_variable_matches_clarabel() {
        let (stages, nz) = (50, 4);
        let n = stages * nz + 1;
        let t = n - 1;
        let mut qp = TestQp::new(n);
        for i in 0..stages * nz {
            qp.p[i][i] = 1.0 + 0.1 * (i % nz) as f64;
            qp.q[i] = 0.3 * (i as f64 * 0.37).sin();
        }
        qp.p[t][t] = 0.5;
        qp.q[t] = -1.0;
        let mut eq = Vec::new();
        for k in 0..stages - 1 {
            let (o, o1) = (k * nz, (k + 1) * nz);
            // x_{k+1} = x_k + T·(a_k + u_k): linearized dynamics with a duration.
            eq.push((
                vec![
                    (o1, 1.0),
                    (o, -1.0),
                    (o + 2, -0.1),
                    (t, -0.05 * (k as f64).cos()),
                ],
                0.0,
            ));
            eq.push((
                vec![(o1 + 1, 1.0), (o + 1, -1.0), (o + 3, -0.1), (t, 0.02)],
                0.0,
            ));
        }
        eq.push((vec![(0, 1.0)], 1.0));
        eq.push((vec![(1, 1.0)], -0.5));
        let ne = eq.len();
        qp.push(SupportedConeT::ZeroConeT(ne), eq);
        let mut nn: Vec<(Vec<(usize, f64)>, f64)> = (0..stages)
            .map(|k| (vec![(k * nz + 2, 1.0), (t, -0.3)], 0.2))
            .collect();
        nn.push((vec![(t, -1.0)], -0.1));
        nn.push((vec![(t, 1.0)], 3.0));
        let nnn = nn.len();
        qp.push(SupportedConeT::NonnegativeConeT(nnn), nn);
        for k in 0..stages {
            let o = k * nz;
            push_disc(&mut qp, o + 2, 0.8);
        }
        matches_clarabel(&qp, 1e-6, "dense T");
    }

    /// Case 8a: `max_step` when the iterate is very close to the boundary and the direction leaves the
    /// cone at a far root (`a < 0`, `b > 0`, small `c`). Truth: bisection on the smallest eigenvalue
    /// `y0 - ||y1||` of `y = x + αd`, concave in α, so `{α >= 0: y ∈ Q}` is an interval `[0, r]`.
    /// The step must find r to 1e-9 relative. Before the fix, ε = 3.6e-15 gave 31.75 for r = 21.14
    /// (a step out of the cone) and ε = 1.6e-16 gave 0 (a blocked step).
    #[test]
    fn max_step_near_the_boundary_finds_the_far_root() {
        let cones = [ConeBlock {
            kind: Kind::Soc,
            start: 0,
            dim: 3,
        }];
        let eig = |x: &[f64; 3], d: &[f64; 3], a: f64| {
            let y: Vec<f64> = x.iter().zip(d).map(|(p, q)| p + a * q).collect();
            y[0] - y[1].hypot(y[2])
        };
        let mut seed = 3u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut far = 0;
        for trial in 0..2000 {
            let eps = 10f64.powf(-6.0 - 10.0 * (rnd() + 1.0) / 2.0);
            let (v1, v2) = (rnd(), rnd());
            let nv = v1.hypot(v2);
            let x = [1.0, (1.0 - eps) * v1 / nv, (1.0 - eps) * v2 / nv];
            let d = [rnd(), rnd(), rnd()];
            let a = max_step(&cones, &x, &d);
            let (mut lo, mut hi) = (0.0, 1.0);
            while eig(&x, &d, hi) >= 0.0 {
                hi *= 2.0;
                if hi > 1e12 {
                    break;
                }
            }
            if hi > 1e12 {
                assert_eq!(a, f64::INFINITY, "trial {trial}");
                continue;
            }
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if eig(&x, &d, mid) >= 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            if lo > 1e-3 {
                far += 1;
                assert!(
                    (a - lo).abs() <= 1e-9 * lo,
                    "trial {trial}: eps {eps}, step {a}, root {lo}"
                );
            } else {
                // A near root: the step is that small too (the root itself is then ill-determined).
                assert!(a <= 1e-3 + 1e-9, "trial {trial}: step {a}, root {lo}");
            }
        }
        assert!(far > 100, "{far} far roots sampled");
    }

    /// Case 8b: `jordan_divide` inverts `jordan_product` (λ strictly inside; round-off 1e-12).
    #[test]
    fn jordan_divide_inverts_the_product() {
        let cones = [
            ConeBlock {
                kind: Kind::Nonneg,
                start: 0,
                dim: 2,
            },
            ConeBlock {
                kind: Kind::Soc,
                start: 2,
                dim: 5,
            },
            ConeBlock {
                kind: Kind::Soc,
                start: 7,
                dim: 2,
            },
        ];
        let lam = [0.5, 2.0, 3.0, 1.0, -0.5, 0.7, 1.2, 1.0, 0.3];
        let d = [1.0, -1.0, 0.3, -2.0, 0.1, 0.4, -0.9, 0.2, 1.5];
        let mut u = [0.0; 9];
        assert!(jordan_divide(&cones, &lam, &d, &mut u));
        let mut back = [0.0; 9];
        jordan_product(&cones, &lam, &u, &mut back);
        assert_close("λ ∘ (λ \\ d)", &back, &d, 1e-12);
        // λ on the boundary: refused, no division by zero.
        let mut edge = lam;
        edge[7] = 0.3;
        assert!(!jordan_divide(&cones, &edge, &d, &mut u));
    }

    // A counting allocator for the whole `ocp` lib test binary (the only one there: move it to a
    // shared test module if another test needs it). Counts per thread, so parallel tests do not
    // disturb each other.
    struct Counting;

    thread_local! {
        static ALLOCS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    // SAFETY: forwards to the system allocator; only counts.
    unsafe impl std::alloc::GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
            let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { std::alloc::System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
            // SAFETY: same contract as the caller's.
            unsafe { std::alloc::System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(
            &self,
            ptr: *mut u8,
            layout: std::alloc::Layout,
            new_size: usize,
        ) -> *mut u8 {
            let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    /// Case 8c: a whole `solve` (start, iterations, refinement, every cone kind and the dense-column
    /// structure) allocates nothing: all buffers come from `new`. Also a failing solve (NaN in q).
    #[test]
    fn solve_does_not_allocate() {
        let (stages, nz) = (8, 4);
        let n = stages * nz + 1;
        let t = n - 1;
        let mut qp = TestQp::new(n);
        for i in 0..n {
            qp.p[i][i] = 1.0;
            qp.q[i] = 0.2 * (i as f64).cos();
        }
        let mut eq = Vec::new();
        for k in 0..stages - 1 {
            let (o, o1) = (k * nz, (k + 1) * nz);
            eq.push((vec![(o1, 1.0), (o, -1.0), (o + 2, -0.1), (t, -0.05)], 0.0));
        }
        qp.push(SupportedConeT::ZeroConeT(stages - 1), eq);
        let nn: Vec<_> = (0..stages)
            .map(|k| (vec![(k * nz + 1, 1.0), (t, -0.3)], 0.5))
            .collect();
        qp.push(SupportedConeT::NonnegativeConeT(stages), nn);
        for k in 0..stages {
            let o = k * nz;
            push_disc(&mut qp, o + 2, 0.8);
        }
        let c = qp.csc();
        let before = ALLOCS.with(std::cell::Cell::get);
        let mut ipm = StructuredIpm::new(false, n, &c.pc, &c.pr, &c.ac, &c.ar, qp.m(), &qp.cones)
            .expect("supported");
        // The counter works: the symbolic analysis does allocate.
        assert!(ALLOCS.with(std::cell::Cell::get) > before);
        let mut q_nan = qp.q.clone();
        q_nan[3] = f64::NAN;
        // Cold, then warm from that solution, then a failure (warm-started).
        for (q, expect) in [
            (&qp.q, IpmStatus::Solved),
            (&qp.q, IpmStatus::Solved),
            (&q_nan, IpmStatus::Failed),
        ] {
            let data = QpData {
                p: &c.pv,
                q,
                a: &c.av,
                b: &qp.b,
            };
            let before = ALLOCS.with(std::cell::Cell::get);
            let st = ipm.solve(&data, &TOL, true);
            let after = ALLOCS.with(std::cell::Cell::get);
            assert_eq!(st, expect);
            assert_eq!(
                after - before,
                0,
                "solve allocated {} times",
                after - before
            );
        }
    }
}
