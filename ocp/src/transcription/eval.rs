//! In-place evaluation of the transcription: objective, gradient, constraints, Jacobian and Hessian
//! blocks. All buffers live in a [`Workspace`] sized once; evaluating does not allocate.
use super::{Block, BlockKind, HessianMode, PhaseLayout, Transcription};
use crate::autodiff::{D1, D2, Eval, FunctionObject, W1, W2, eps1, eps1_into, eps12, seed1, seed2};
use crate::error::{OcpError, Result};
use crate::helper_thread::{HelperThread, machine_is_busy};
use crate::integrators::{Rk4Scratch, integrate_interval};
use crate::problem::{CostForm, Phase, Placement};
use num_dual::DualNum;
use std::panic::{self, AssertUnwindSafe};

/// What to evaluate.
#[derive(Debug, Clone, Copy)]
pub enum EvalRequest<'a> {
    /// Objective and constraint values only (what a line search needs).
    Values,
    /// Values, gradient and constraint Jacobian (no Hessian): for first-order or quasi-Newton solvers.
    FirstOrder,
    /// Values, gradient, constraint Jacobian and Hessian of the Lagrangian `f - λᵀg` in the given mode.
    /// `multipliers` (one per constraint row) are needed by [`HessianMode::Mixed`] and
    /// [`HessianMode::Exact`]; `None` means zero multipliers.
    Derivatives {
        /// How the Hessian is formed.
        hessian: HessianMode,
        /// Constraint multipliers, Clarabel's sign convention (`∇f - Jᵀλ = 0` at a KKT point).
        multipliers: Option<&'a [f64]>,
    },
}

/// What one evaluation computes, as the interval passes need it.
#[derive(Clone, Copy)]
struct Pass<'a> {
    deriv: bool,
    hessian: bool,
    mode: HessianMode,
    lam: Option<&'a [f64]>,
}

/// Dual-number input/output buffers for one scalar type.
#[derive(Debug, Clone)]
struct Bufs<D> {
    x: Vec<D>,
    u0: Vec<D>,
    u1: Vec<D>,
    p: Vec<D>,
    out: Vec<D>,
}

impl<D: crate::Scalar> Bufs<D> {
    fn new(nx: usize, nu: usize, np: usize, nout: usize) -> Self {
        let z = D::from(0.0);
        Self {
            x: vec![z; nx],
            u0: vec![z; nu],
            u1: vec![z; nu],
            p: vec![z; np],
            out: vec![z; nout],
        }
    }
}

/// Plain-`f64` scratch of the analytic sensitivity pass ([`Transcription::interval_real`]).
#[derive(Debug, Clone)]
struct Real {
    x: Vec<f64>,
    /// `d x / d z_loc` (`nx x nloc`, row-major).
    s: Vec<f64>,
    xs: Vec<f64>,
    /// Sensitivity of the current stage state.
    sxs: Vec<f64>,
    u0: Vec<f64>,
    u1: Vec<f64>,
    us: Vec<f64>,
    /// The four stage slopes `k_1..k_4` (`4 x nx`).
    kv: Vec<f64>,
    /// Their sensitivities (`4 x nx x nloc`).
    dk: Vec<f64>,
    /// A Jacobian over `[x, u, p]` (dynamics or residual).
    fj: Vec<f64>,
    fv: Vec<f64>,
    grow: Vec<f64>,
    row: Vec<f64>,
}

impl Real {
    fn new(nx: usize, nu: usize, nn: usize, nloc: usize, nout: usize) -> Self {
        Self {
            x: vec![0.0; nx],
            s: vec![0.0; nx * nloc],
            xs: vec![0.0; nx],
            sxs: vec![0.0; nx * nloc],
            u0: vec![0.0; nu],
            u1: vec![0.0; nu],
            us: vec![0.0; nu],
            kv: vec![0.0; 4 * nx],
            dk: vec![0.0; 4 * nx * nloc],
            fj: vec![0.0; nout * nn],
            fv: vec![0.0; nout],
            grow: vec![0.0; nn],
            row: vec![0.0; nloc],
        }
    }
}

/// Analytic derivatives of the general running terms at every stage point of the current interval
/// (value, gradient and Hessian over the declared inputs), computed once per stage and reused by the
/// later dual chunks and the Gauss-Newton block.
#[derive(Debug, Clone)]
struct StageCache {
    /// Terms, gradient and Hessian entries per stage.
    nt: usize,
    gsz: usize,
    hsz: usize,
    v: Vec<f64>,
    ok: Vec<bool>,
    g: Vec<f64>,
    h: Vec<f64>,
    pt: Vec<f64>,
}

/// Where one term's entries sit in the [`StageCache`].
#[derive(Debug, Clone, Copy)]
struct Slot {
    term: usize,
    g: usize,
    h: usize,
}

impl Slot {
    fn advance(&mut self, na: usize) {
        self.term += 1;
        self.g += na;
        self.h += na * na;
    }
}

impl StageCache {
    fn start(&self, stage: usize) -> Slot {
        Slot {
            term: stage * self.nt,
            g: stage * self.gsz,
            h: stage * self.hsz,
        }
    }
}

/// Values and derivatives of the transcription at one point, plus all working memory.
///
/// The public fields hold the results of the last [`Transcription::evaluate`]: `jacobian` and
/// `hessian` are value arrays for [`Transcription::jacobian_pattern`] and
/// [`Transcription::hessian_pattern`] (upper triangle).
#[derive(Debug, Clone)]
pub struct Workspace {
    /// Objective value.
    pub objective: f64,
    /// Objective gradient (length `n`).
    pub gradient: Vec<f64>,
    /// Constraint values `g(z)` (length `m`), to lie in the transcription's cones.
    pub constraints: Vec<f64>,
    /// Jacobian values in CSC order.
    pub jacobian: Vec<f64>,
    /// Hessian values (upper triangle) in CSC order.
    pub hessian: Vec<f64>,
    pub(crate) jtrip: Vec<f64>,
    pub(crate) hblk: Vec<f64>,
    vars: Vec<usize>,
    b64: Bufs<f64>,
    b1: Bufs<D1>,
    b2: Bufs<D2>,
    s64: Rk4Scratch<f64>,
    s1: Rk4Scratch<D1>,
    s2: Rk4Scratch<D2>,
    ls_r: Vec<f64>,
    ls_j: Vec<f64>,
    st_pt: Vec<f64>,
    st_w: Vec<f64>,
    st_s: Vec<f64>,
    gloc: Vec<f64>,
    nval: Vec<f64>,
    njac: Vec<f64>,
    nhess: Vec<f64>,
    real: Real,
    cache: StageCache,
    analytic: bool,
    analytic_count: usize,
    /// The Jacobians of the affine node functions ([`crate::Function::linear`]) are in `jtrip`: a
    /// derivative evaluation completed, and they are constant.
    affine_jacobians: bool,
    /// `∇²l S` rows of the generalized Gauss-Newton block (`nn x nloc`).
    ggn_t: Vec<f64>,
    /// The kept part of a Hessian block whose local variables are not all kept.
    hkept: Vec<f64>,
    /// The first interval (in phase order, counted over all phases) of the second group of
    /// intervals, whose objective and gradient are summed apart and added at the end: where half of
    /// the RK4 substeps lie on either side, for transcriptions of [`SPLIT_MIN_INTERVALS`] or more.
    /// The helper thread of [`Workspace::set_parallel`] evaluates that group; one thread sums the
    /// same groups, so that the results are the same bits on one thread or two.
    group_from: Option<usize>,
    /// The second group's gradient when one thread evaluates it.
    gradient_b: Vec<f64>,
    /// The helper that evaluates the later intervals in parallel (see [`Workspace::set_parallel`]).
    split: SplitSlot,
}

/// Intervals below which an evaluation stays on one thread: waking the helper costs some 20-100 µs
/// (measured on a 2-core virtual machine), and an interval some 5-50 µs of work.
const SPLIT_MIN_INTERVALS: usize = 16;

/// [`Workspace::group_from`] of a transcription: the interval after which half of the RK4 substeps
/// lie, or `None` below [`SPLIT_MIN_INTERVALS`] intervals (or where one group would be empty).
fn second_group(tr: &Transcription) -> Option<usize> {
    if tr.interval_count() < SPLIT_MIN_INTERVALS {
        return None;
    }
    let weights: Vec<usize> = tr
        .problem
        .phases
        .iter()
        .flat_map(|p| std::iter::repeat_n(p.substeps, p.intervals))
        .collect();
    let total: usize = weights.iter().sum();
    let mut acc = 0;
    let from = weights
        .iter()
        .position(|w| {
            acc += w;
            2 * acc >= total
        })
        .map_or(weights.len(), |p| p + 1);
    (from > 0 && from < weights.len()).then_some(from)
}

/// The split evaluation: a second workspace and its thread, for the intervals from
/// `Workspace::group_from` on.
#[derive(Debug)]
struct Split {
    ws: Workspace,
    thread: HelperThread,
}

/// `None` on one thread. Cloning a workspace starts a new helper thread for the clone.
#[derive(Debug, Default)]
struct SplitSlot(Option<Box<Split>>);

impl Clone for SplitSlot {
    fn clone(&self) -> Self {
        Self(self.0.as_ref().and_then(|sp| {
            Some(Box::new(Split {
                ws: sp.ws.clone(),
                thread: HelperThread::start()?,
            }))
        }))
    }
}

impl Workspace {
    /// Allocates every buffer an evaluation of `tr` needs, and starts the helper thread of
    /// [`Workspace::set_parallel`] where it pays.
    pub fn new(tr: &Transcription) -> Self {
        let mut ws = Self::new_serial(tr);
        ws.set_parallel(tr, true);
        ws
    }

    /// The buffers of one thread.
    fn new_serial(tr: &Transcription) -> Self {
        let ph = &tr.problem.phases;
        let nx = ph.iter().map(|p| p.nx).max().unwrap_or(0);
        let nu = ph.iter().map(|p| p.nu).max().unwrap_or(0);
        let np = tr.layout.np;
        let fdims = ph.iter().flat_map(|p| {
            p.running
                .iter()
                .chain(&p.terminal)
                .map(|t| t.f.dim())
                .chain(p.constraints.iter().map(|c| c.f.dim()))
                .chain(std::iter::once(p.nx))
        });
        let nout = fdims.max().unwrap_or(1).max(1);
        let nloc = 2 * nx + 2 * nu + 1 + np;
        let nn = nx + nu + np;
        let stages = ph.iter().map(|p| 4 * p.substeps).max().unwrap_or(4);
        let nr = ph
            .iter()
            .map(|p| {
                p.running
                    .iter()
                    .filter(|t| matches!(t.form, CostForm::LeastSquares { .. }))
                    .map(|t| t.f.dim())
                    .sum::<usize>()
            })
            .max()
            .unwrap_or(0);
        let jtrip_len = tr.jtrip_len;
        let kept = tr
            .hblocks
            .iter()
            .filter(|hb| hb.keep.is_some())
            .map(|hb| hb.vars.len() * hb.vars.len())
            .max()
            .unwrap_or(0);
        // Analytic-derivative cache sizes: general running terms, their inputs and Hessians.
        let general = |p: &crate::problem::Phase| {
            p.running
                .iter()
                .filter(|t| matches!(t.form, CostForm::General))
                .map(|t| t.f.inputs().map_or(p.nx + p.nu + np, <[usize]>::len))
                .collect::<Vec<_>>()
        };
        let nt = ph.iter().map(|p| general(p).len()).max().unwrap_or(0);
        let gsz = ph
            .iter()
            .map(|p| general(p).iter().sum())
            .max()
            .unwrap_or(0);
        let hsz = ph
            .iter()
            .map(|p| general(p).iter().map(|n| n * n).sum())
            .max()
            .unwrap_or(0);
        let mut ws = Self {
            objective: 0.0,
            gradient: vec![0.0; tr.layout.n],
            constraints: vec![0.0; tr.m],
            jacobian: vec![0.0; tr.jac.nnz()],
            hessian: vec![0.0; tr.hess.nnz()],
            jtrip: vec![0.0; jtrip_len],
            hblk: vec![0.0; tr.hblock_len],
            vars: Vec::with_capacity(nloc),
            b64: Bufs::new(nx, nu, np, nout),
            b1: Bufs::new(nx, nu, np, nout),
            b2: Bufs::new(nx, nu, np, nout),
            s64: Rk4Scratch::new(nx, nu),
            s1: Rk4Scratch::new(nx, nu),
            s2: Rk4Scratch::new(nx, nu),
            ls_r: vec![0.0; stages * nr],
            ls_j: vec![0.0; stages * nr * nloc],
            st_pt: vec![0.0; stages * nn],
            st_w: vec![0.0; stages],
            st_s: vec![0.0; stages * nn * nloc],
            gloc: vec![0.0; nloc.max(nn)],
            nval: vec![0.0; nout],
            njac: vec![0.0; nout * nn],
            nhess: vec![0.0; nn * nn],
            real: Real::new(nx, nu, nn, nloc, nout),
            cache: StageCache {
                nt,
                gsz,
                hsz,
                v: vec![0.0; stages * nt],
                ok: vec![false; stages * nt],
                g: vec![0.0; stages * gsz],
                h: vec![0.0; stages * hsz],
                pt: vec![0.0; nn],
            },
            analytic: true,
            analytic_count: 0,
            affine_jacobians: false,
            ggn_t: vec![0.0; nn * nloc],
            hkept: vec![0.0; kept],
            group_from: second_group(tr),
            gradient_b: Vec::new(),
            split: SplitSlot(None),
        };
        if ws.group_from.is_some() {
            ws.gradient_b = vec![0.0; tr.layout.n];
        }
        // Constant Jacobian entries are written once.
        for b in &tr.blocks {
            let base = b.slot + b.rows * b.vars.len();
            for (t, &(_, _, v)) in b.linear.iter().enumerate() {
                ws.jtrip[base + t] = v;
            }
        }
        ws
    }

    /// Evaluates the intervals on two threads (`true`, the default) or on the calling thread only.
    /// Two threads are used only for transcriptions of at least 16 intervals on a machine with more
    /// than one core, and cost a second set of buffers and one parked thread per workspace; while the
    /// machine is busy with other work the calling thread evaluates alone (see `helper_thread`). The
    /// results are the same bits either way. Turning it on starts the thread (and allocates); it
    /// stays off if the system refuses a thread.
    pub fn set_parallel(&mut self, tr: &Transcription, on: bool) {
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        if !on || self.group_from.is_none() || cores < 2 {
            self.split = SplitSlot(None);
            return;
        }
        if self.split.0.is_some() {
            return;
        }
        let mut helper = Workspace::new_serial(tr);
        helper.analytic = self.analytic;
        if let Some(thread) = HelperThread::start() {
            self.split = SplitSlot(Some(Box::new(Split { ws: helper, thread })));
        }
    }

    /// Whether evaluations are split over two threads (see [`Workspace::set_parallel`]).
    pub fn parallel(&self) -> bool {
        self.split.0.is_some()
    }

    /// Chooses how first-order sensitivities are computed (default `true`): with `true`, an interval
    /// whose dynamics and running terms all provide analytic derivatives
    /// ([`crate::Dynamics::jacobian`], [`crate::Function::jacobian`], [`crate::Function::derivatives`])
    /// is propagated in plain `f64`; with `false` every interval uses the dual numbers. The results
    /// agree to rounding; the switch exists to compare both paths and to measure them.
    pub fn set_analytic_sensitivities(&mut self, on: bool) {
        self.analytic = on;
        if let Some(sp) = &mut self.split.0 {
            sp.ws.analytic = on;
        }
    }

    /// How many intervals the last [`Transcription::evaluate`] propagated with the analytic path
    /// (see [`Workspace::set_analytic_sensitivities`]).
    pub fn analytic_intervals(&self) -> usize {
        self.analytic_count
    }
}

/// See [`Transcription::interval_at`].
struct IntervalAt<'a> {
    ph: &'a Phase,
    lay: &'a PhaseLayout,
    nx: usize,
    nu: usize,
    np: usize,
    pwl: bool,
    t_val: f64,
    inv_n: f64,
    gb: &'a Block,
    iu1: usize,
    it: usize,
    ip: usize,
}

fn nonfinite(tr: &Transcription, k: usize, location: String, term: &str) -> OcpError {
    OcpError::NonFiniteEvaluation {
        phase: k,
        phase_name: tr.problem.phases[k].name.clone(),
        location,
        term: term.to_string(),
    }
}

/// Chunk-local index of direction `j` for the chunk starting at `c0` of width `w`.
#[inline]
fn in_chunk(j: usize, c0: usize, w: usize) -> Option<usize> {
    (j >= c0 && j < c0 + w).then(|| j - c0)
}

impl Transcription {
    /// Evaluates the NLP at `z` into `ws`.
    ///
    /// # Errors
    /// [`OcpError::DimensionMismatch`]/[`OcpError::NotFinite`] for a bad `z` or multipliers, and
    /// [`OcpError::NonFiniteEvaluation`] naming the phase, interval or node and the function when a
    /// user function returns NaN or infinity.
    pub fn evaluate(&self, z: &[f64], ws: &mut Workspace, req: EvalRequest<'_>) -> Result<()> {
        crate::error::check_vector("decision vector", z, self.layout.n)?;
        let (deriv, mode, lam) = match req {
            EvalRequest::Values => (false, HessianMode::GaussNewton, None),
            EvalRequest::FirstOrder => (true, HessianMode::GaussNewton, None),
            EvalRequest::Derivatives {
                hessian,
                multipliers,
            } => {
                if let Some(l) = multipliers {
                    crate::error::check_vector("multipliers", l, self.m)?;
                }
                (true, hessian, multipliers)
            }
        };
        let hessian = !matches!(req, EvalRequest::FirstOrder);
        ws.objective = 0.0;
        ws.analytic_count = 0;
        if deriv {
            ws.gradient.fill(0.0);
        }
        if deriv && hessian {
            // Only what an evaluation writes (see `HessBlock::active_ranges`).
            for hb in &self.hblocks {
                for r in hb.active_ranges() {
                    ws.hblk[r].fill(0.0);
                }
            }
        }
        let pass = Pass {
            deriv,
            hessian,
            mode,
            lam,
        };
        let split = ws.split.0.take();
        match (split, ws.group_from) {
            (Some(mut sp), Some(from)) if !machine_is_busy() => {
                // A panic in a user function, on either thread, is re-raised once the split is back
                // in place, so the workspace keeps its two threads. Every evaluation rewrites what
                // it reads of the helper's workspace, so nothing a half-done evaluation left there
                // is used.
                let done = panic::catch_unwind(AssertUnwindSafe(|| {
                    self.split_evaluation(&mut sp, from, z, ws, pass)
                }));
                ws.split.0 = Some(sp);
                match done {
                    Ok(result) => result?,
                    Err(payload) => panic::resume_unwind(payload),
                }
            }
            (split, Some(from)) => {
                ws.split.0 = split;
                self.grouped_evaluation(from, z, ws, pass)?;
            }
            (split, None) => {
                ws.split.0 = split;
                self.interval_range(0, self.interval_count(), z, ws, pass)?;
                self.node_terms(z, ws, pass)?;
            }
        }
        if deriv {
            ws.affine_jacobians = true;
            ws.jacobian.fill(0.0);
            for &(t, slot) in &self.jac_scatter {
                ws.jacobian[slot] += ws.jtrip[t];
            }
            #[cfg(debug_assertions)]
            self.check_structural_zeros(ws);
            if hessian {
                self.assemble_hessian(ws, |_, _| 0.0);
            }
        }
        Ok(())
    }

    /// The terminal costs of every phase, then every node block (constraints and transitions).
    fn node_terms(&self, z: &[f64], ws: &mut Workspace, pass: Pass<'_>) -> Result<()> {
        for k in 0..self.problem.phases.len() {
            self.terminal_costs(k, z, ws, pass.deriv, pass.mode)?;
        }
        for bi in 0..self.blocks.len() {
            self.eval_block(bi, z, ws, pass.deriv, pass.mode, pass.lam)?;
        }
        Ok(())
    }

    /// Evaluates the intervals `lo..hi` (counted over all phases, in phase order) into `ws`.
    fn interval_range(
        &self,
        lo: usize,
        hi: usize,
        z: &[f64],
        ws: &mut Workspace,
        pass: Pass<'_>,
    ) -> Result<()> {
        let mut from = 0;
        for (k, ph) in self.problem.phases.iter().enumerate() {
            let (a, b) = (lo.max(from), hi.min(from + ph.intervals));
            for i in a.saturating_sub(from)..b.saturating_sub(from) {
                if pass.deriv {
                    self.interval_first(k, i, z, ws, pass.mode, pass.hessian)?;
                    if pass.hessian && pass.mode != HessianMode::GaussNewton {
                        self.interval_second(k, i, z, pass.lam, ws, pass.mode)?;
                    }
                } else {
                    self.interval_values(k, i, z, ws)?;
                }
            }
            from += ph.intervals;
        }
        Ok(())
    }

    /// `(phase, interval)` of every interval from the `from`-th on (counted over all phases).
    fn intervals_from(&self, from: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.problem
            .phases
            .iter()
            .enumerate()
            .flat_map(|(k, ph)| (0..ph.intervals).map(move |i| (k, i)))
            .skip(from)
    }

    /// The evaluation on two threads: this one evaluates the intervals before `sp.from` and then
    /// the node terms into `ws`, the helper the other intervals into its own workspace; then the
    /// helper's objective and gradient are added and its continuity rows, their Jacobian triplets and
    /// its interval Hessian blocks copied over.
    fn split_evaluation(
        &self,
        sp: &mut Split,
        from: usize,
        z: &[f64],
        ws: &mut Workspace,
        pass: Pass<'_>,
    ) -> Result<()> {
        let total = self.interval_count();
        let Split { ws: hw, thread } = sp;
        hw.objective = 0.0;
        hw.analytic_count = 0;
        if pass.deriv {
            hw.gradient.fill(0.0);
        }
        if pass.deriv && pass.hessian {
            for (k, i) in self.intervals_from(from) {
                for r in self.hblocks[self.interval_hblock[k][i]].active_ranges() {
                    hw.hblk[r].fill(0.0);
                }
            }
        }
        let mut theirs = Ok(());
        let (mine, nodes) = thread.run(
            &mut || theirs = self.interval_range(from, total, z, hw, pass),
            || match self.interval_range(0, from, z, ws, pass) {
                Ok(()) => (Ok(()), self.node_terms(z, ws, pass)),
                failed => (failed, Ok(())),
            },
        );
        // The first failing interval in phase order is the one reported, as on one thread.
        mine?;
        theirs?;
        nodes?;
        ws.objective += hw.objective;
        ws.analytic_count += hw.analytic_count;
        if pass.deriv {
            for (g, h) in ws.gradient.iter_mut().zip(&hw.gradient) {
                *g += h;
            }
        }
        for (k, i) in self.intervals_from(from) {
            let gb = &self.blocks[self.gap_block(k, i)];
            let rows = gb.row0..gb.row0 + gb.rows;
            ws.constraints[rows.clone()].copy_from_slice(&hw.constraints[rows]);
            if pass.deriv {
                let trip = gb.slot..gb.slot + gb.rows * gb.vars.len();
                ws.jtrip[trip.clone()].copy_from_slice(&hw.jtrip[trip]);
            }
            if pass.deriv && pass.hessian {
                for r in self.hblocks[self.interval_hblock[k][i]].active_ranges() {
                    ws.hblk[r.clone()].copy_from_slice(&hw.hblk[r]);
                }
            }
        }
        Ok(())
    }

    /// [`Self::split_evaluation`] on this thread alone: the same sums in the same groups (the
    /// intervals before `from` and the node terms, then the intervals from `from` on, summed apart
    /// and added), so the same bits, without a second workspace to copy from.
    fn grouped_evaluation(
        &self,
        from: usize,
        z: &[f64],
        ws: &mut Workspace,
        pass: Pass<'_>,
    ) -> Result<()> {
        self.interval_range(0, from, z, ws, pass)?;
        let nodes = self.node_terms(z, ws, pass);
        let objective = std::mem::replace(&mut ws.objective, 0.0);
        if pass.deriv {
            ws.gradient_b.fill(0.0);
            std::mem::swap(&mut ws.gradient, &mut ws.gradient_b);
        }
        let theirs = self.interval_range(from, self.interval_count(), z, ws, pass);
        if pass.deriv {
            std::mem::swap(&mut ws.gradient, &mut ws.gradient_b);
        }
        theirs?;
        nodes?;
        // (Addition commutes: the same bits as the split's `ws.objective += hw.objective`.)
        ws.objective += objective;
        if pass.deriv {
            for (g, h) in ws.gradient.iter_mut().zip(&ws.gradient_b) {
                *g += h;
            }
        }
        Ok(())
    }

    /// Sums the dense Hessian blocks of the last evaluation (one that asked for a Hessian:
    /// [`EvalRequest::Derivatives`]) into `ws.hessian`, after passing each block
    /// (full symmetric, row-major, `n x n`) through `transform`, which may modify it (for example to make
    /// it positive semidefinite) and returns a measure of what it added. Returns the largest measure.
    pub fn assemble_hessian(
        &self,
        ws: &mut Workspace,
        mut transform: impl FnMut(&mut [f64], usize) -> f64,
    ) -> f64 {
        ws.hessian.fill(0.0);
        let mut added: f64 = 0.0;
        for hb in &self.hblocks {
            let (full, n) = (hb.full, hb.vars.len());
            let blk = match &hb.keep {
                None => &mut ws.hblk[hb.offset..hb.offset + n * n],
                Some(keep) => {
                    // Gather the kept rows and columns; the others are structural zeros.
                    let src = &ws.hblk[hb.offset..hb.offset + full * full];
                    let dst = &mut ws.hkept[..n * n];
                    for (a, &la) in keep.iter().enumerate() {
                        for (b, &lb) in keep.iter().enumerate() {
                            dst[a * n + b] = src[la * full + lb];
                        }
                    }
                    dst
                }
            };
            added = added.max(transform(blk, n));
            let mut t = 0;
            for a in 0..n {
                for b in a..n {
                    ws.hessian[hb.slots[t]] += if a == b {
                        blk[a * n + b]
                    } else {
                        0.5 * (blk[a * n + b] + blk[b * n + a])
                    };
                    t += 1;
                }
            }
        }
        added
    }

    /// Debug builds check the sparsity contract of declared inputs: the Jacobian entries and
    /// Hessian-block entries left out of the patterns must have evaluated to exactly zero.
    #[cfg(debug_assertions)]
    fn check_structural_zeros(&self, ws: &Workspace) {
        for b in &self.blocks {
            if let Some(keep) = &b.keep {
                let nv = b.vars.len();
                for r in 0..b.rows {
                    for q in (0..nv).filter(|q| !keep.contains(q)) {
                        let v = ws.jtrip[b.slot + r * nv + q];
                        assert!(
                            v == 0.0,
                            "{:?}: d(row {r})/d(local variable {q}) = {v}, but the declared inputs of the dynamics and running terms leave that variable out",
                            b.kind
                        );
                    }
                }
            }
        }
        for hb in &self.hblocks {
            if let Some(keep) = &hb.keep {
                let f = hb.full;
                for a in 0..f {
                    for c in 0..f {
                        let v = ws.hblk[hb.offset + a * f + c];
                        assert!(
                            v == 0.0 || (keep.contains(&a) && keep.contains(&c)),
                            "Hessian block entry ({a}, {c}) = {v} outside the declared inputs"
                        );
                    }
                }
            }
        }
    }

    /// Debug builds: the interval passes leave out the controls that neither the dynamics nor a
    /// running term declares (`Transcription::interval_active`), so [`Self::check_structural_zeros`]
    /// cannot see their derivatives. Check instead, at the interval's first point, that those
    /// functions do not depend on them.
    #[cfg(debug_assertions)]
    fn check_undeclared_controls(&self, k: usize, i: usize, z: &[f64], ws: &mut Workspace) {
        let ph = &self.problem.phases[k];
        let hb = &self.hblocks[self.interval_hblock[k][i]];
        let Some(keep) = &hb.keep else {
            return;
        };
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let nn = nx + nu + np;
        let x = &z[lay.state(i)..lay.state(i) + nx];
        let u = &z[lay.control(i)..lay.control(i) + nu];
        let p = &z[self.layout.parameters..self.layout.parameters + np];
        let functions = std::iter::once(("dynamics", &*ph.dynamics))
            .chain(ph.running.iter().map(|t| ("running term", &*t.f)));
        for (what, f) in functions {
            let d = f.dim();
            node_jacobian(
                f,
                x,
                u,
                p,
                &mut ws.b1,
                &mut ws.nval[..d],
                &mut ws.njac[..d * nn],
            );
            for j in (0..nu).filter(|j| !keep.contains(&(nx + j))) {
                for r in 0..d {
                    let v = ws.njac[r * nn + nx + j];
                    assert!(
                        v == 0.0,
                        "phase {k}, interval {i}: d({what} row {r})/d(control {j}) = {v}, but the declared inputs of the dynamics and running terms leave that control out"
                    );
                }
            }
        }
    }

    fn interval_seeds(&self, k: usize, z: &[f64]) -> (f64, f64) {
        let lay = &self.layout.phases[k];
        let t = lay
            .duration
            .map_or(self.problem.phases[k].duration.initial(), |v| z[v]);
        (t, t / lay.intervals as f64)
    }

    fn interval_values(&self, k: usize, i: usize, z: &[f64], ws: &mut Workspace) -> Result<()> {
        let ph = &self.problem.phases[k];
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let (_, dt) = self.interval_seeds(k, z);
        let Workspace {
            b64,
            s64,
            constraints,
            objective,
            ..
        } = ws;
        let Bufs { x, u0, u1, p, out } = b64;
        x[..nx].copy_from_slice(&z[lay.state(i)..lay.state(i) + nx]);
        u0[..nu].copy_from_slice(&z[lay.control(i)..lay.control(i) + nu]);
        let pwl = lay.piecewise_linear();
        if pwl {
            u1[..nu].copy_from_slice(&z[lay.control(i + 1)..lay.control(i + 1) + nu]);
        }
        p[..np].copy_from_slice(&z[self.layout.parameters..]);
        let (p, dynf) = (&p[..np], &*ph.dynamics);
        let mut rhs = |x: &[f64], u: &[f64], o: &mut [f64]| Eval::<f64>::eval(dynf, x, u, p, o);
        let mut acc = 0.0;
        integrate_interval(
            &mut rhs,
            &mut x[..nx],
            &u0[..nu],
            pwl.then_some(&u1[..nu]),
            dt,
            ph.substeps,
            s64,
            |xs, us, w| {
                for t in &ph.running {
                    let d = t.f.dim();
                    Eval::<f64>::eval(&*t.f, xs, us, p, &mut out[..d]);
                    match &t.form {
                        CostForm::General => acc += w * out[0],
                        CostForm::LeastSquares { weights } => {
                            acc += w * out[..d]
                                .iter()
                                .zip(weights)
                                .map(|(r, wk)| wk * r * r)
                                .sum::<f64>()
                        }
                    }
                }
            },
        );
        if !acc.is_finite() {
            return Err(nonfinite(self, k, format!("interval {i}"), "running cost"));
        }
        *objective += acc;
        let b = &self.blocks[self.gap_block(k, i)];
        let next = lay.state(i + 1);
        for j in 0..nx {
            if !x[j].is_finite() {
                return Err(nonfinite(self, k, format!("interval {i}"), "dynamics"));
            }
            constraints[b.row0 + j] = x[j] - z[next + j];
        }
        Ok(())
    }

    /// What the three interval passes share: the phase, its layout, the interval's duration and
    /// continuity rows, and the local positions of `u1`, `T` and `p` in the interval's variables
    /// (`x, u0, (u1), (T), p`).
    fn interval_at(&self, k: usize, i: usize, z: &[f64]) -> IntervalAt<'_> {
        let ph = &self.problem.phases[k];
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let pwl = lay.piecewise_linear();
        let iu1 = nx + nu;
        let it = iu1 + if pwl { nu } else { 0 };
        IntervalAt {
            ph,
            lay,
            nx,
            nu,
            np,
            pwl,
            t_val: self.interval_seeds(k, z).0,
            inv_n: 1.0 / lay.intervals as f64,
            gb: &self.blocks[self.gap_block(k, i)],
            iu1,
            it,
            ip: it + usize::from(lay.duration.is_some()),
        }
    }

    pub(crate) fn gap_block(&self, k: usize, i: usize) -> usize {
        self.gap_index[k][i]
    }

    fn interval_first(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        ws: &mut Workspace,
        mode: HessianMode,
        hessian: bool,
    ) -> Result<()> {
        let ph = &self.problem.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        self.layout.interval_vars(k, i, &mut ws.vars);
        let nloc = ws.vars.len();
        // The sensitivities span the active columns (`Transcription::interval_active`); the Hessian
        // block is stored `nloc` wide.
        let nact = self.interval_active[k];
        #[cfg(debug_assertions)]
        if nact < nloc {
            self.check_undeclared_controls(k, i, z, ws);
        }
        let nn = nx + nu + np;
        let nr: usize = ph
            .running
            .iter()
            .filter(|t| matches!(t.form, CostForm::LeastSquares { .. }))
            .map(|t| t.f.dim())
            .sum();
        let has_general = ph
            .running
            .iter()
            .any(|t| matches!(t.form, CostForm::General));
        let ggn = hessian && mode == HessianMode::GaussNewton && has_general;
        let gn_ls = hessian && mode != HessianMode::Exact;
        ws.gloc[..nloc].fill(0.0);
        // The plain-f64 sensitivity pass when every piece has analytic derivatives, else the duals.
        if ws.analytic && self.interval_real(k, i, z, ws, ggn, nr)? {
            ws.analytic_count += 1;
        } else {
            // An analytic pass given up part-way (a later term without derivatives) may have added
            // the earlier terms' gradients already.
            ws.gloc[..nloc].fill(0.0);
            self.interval_dual(k, i, z, ws, ggn, nr)?;
        }
        let n_stages = 4 * ph.substeps;
        let Workspace {
            objective,
            gradient,
            hblk,
            vars,
            ls_r,
            ls_j,
            st_pt,
            st_w,
            st_s,
            gloc,
            cache,
            nhess,
            b2,
            ggn_t: tmat,
            ..
        } = ws;
        let hb = &self.hblocks[self.interval_hblock[k][i]];
        let h = &mut hblk[hb.offset..hb.offset + nloc * nloc];
        // Least squares: value, exact gradient and (in GN/Mixed) the Gauss-Newton Hessian.
        for s in 0..n_stages * nr {
            let r = ls_r[s];
            let jr = &ls_j[s * nact..(s + 1) * nact];
            *objective += r * r;
            for a in 0..nact {
                gloc[a] += 2.0 * r * jr[a];
            }
            if gn_ls {
                // Upper triangle only (mirrored below); rows of structurally zero sensitivities skipped.
                for a in 0..nact {
                    let ja = 2.0 * jr[a];
                    if ja == 0.0 {
                        continue;
                    }
                    let row = &mut h[a * nloc + a..a * nloc + nact];
                    for (hv, jb) in row.iter_mut().zip(&jr[a..]) {
                        *hv += ja * jb;
                    }
                }
            }
        }
        if gn_ls && n_stages * nr > 0 {
            for a in 0..nact {
                for b in 0..a {
                    h[a * nloc + b] = h[b * nloc + a];
                }
            }
        }
        if !objective.is_finite() {
            return Err(nonfinite(
                self,
                k,
                format!("interval {i}"),
                "least-squares running cost",
            ));
        }
        for a in 0..nact {
            gradient[vars[a]] += gloc[a];
        }
        if ggn {
            // Generalized Gauss-Newton for general running terms: w Sᵀ ∇²l S at each stage point.
            for s in 0..n_stages {
                let pt = &st_pt[s * nn..(s + 1) * nn];
                let sm = &st_s[s * nn * nact..(s + 1) * nn * nact];
                let w = st_w[s];
                let mut dense = false;
                let mut slot = cache.start(s);
                for t in ph
                    .running
                    .iter()
                    .filter(|t| matches!(t.form, CostForm::General))
                {
                    let declared = t.f.inputs();
                    let na = declared.map_or(nn, <[usize]>::len);
                    if cache.ok[slot.term] {
                        // The analytic Hessian stored when the stage was evaluated, over the term's
                        // own inputs (3 for the CoM density): w S_aᵀ H S_a with S_a those rows of S.
                        let hh = &cache.h[slot.h..slot.h + na * na];
                        let act = |i: usize| declared.map_or(i, |v| v[i]);
                        for a in 0..na {
                            let trow = &mut tmat[a * nact..(a + 1) * nact];
                            trow.fill(0.0);
                            for c in 0..na {
                                let hv = hh[a * na + c];
                                if hv != 0.0 {
                                    let hw = w * hv;
                                    let srow = &sm[act(c) * nact..(act(c) + 1) * nact];
                                    for (t, sv) in trow.iter_mut().zip(srow) {
                                        *t += hw * sv;
                                    }
                                }
                            }
                            let arow = &sm[act(a) * nact..(act(a) + 1) * nact];
                            for (c, &sac) in arow.iter().enumerate() {
                                if sac != 0.0 {
                                    for (hv, t) in
                                        h[c * nloc..c * nloc + nact].iter_mut().zip(trow.iter())
                                    {
                                        *hv += sac * t;
                                    }
                                }
                            }
                        }
                    } else {
                        if !dense {
                            nhess[..nn * nn].fill(0.0);
                            dense = true;
                        }
                        node_hessian(
                            &*t.f,
                            &pt[..nx],
                            &pt[nx..nx + nu],
                            &pt[nx + nu..],
                            b2,
                            &mut nhess[..nn * nn],
                            |o| o[0],
                        );
                    }
                    slot.advance(na);
                }
                if !dense {
                    continue;
                }
                // Dual-number Hessians: w Sᵀ H S in two products, T = w H S then Sᵀ T, over the rows
                // of H that are not zero.
                for a in 0..nn {
                    let hrow = &nhess[a * nn..(a + 1) * nn];
                    if hrow.iter().all(|v| *v == 0.0) {
                        continue;
                    }
                    let trow = &mut tmat[a * nact..(a + 1) * nact];
                    trow.fill(0.0);
                    for (b, &hab) in hrow.iter().enumerate() {
                        if hab != 0.0 {
                            let hw = w * hab;
                            for (t, sv) in trow.iter_mut().zip(&sm[b * nact..(b + 1) * nact]) {
                                *t += hw * sv;
                            }
                        }
                    }
                    for c in 0..nact {
                        let sac = sm[a * nact + c];
                        if sac != 0.0 {
                            for (hv, t) in h[c * nloc..c * nloc + nact].iter_mut().zip(trow.iter())
                            {
                                *hv += sac * t;
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// First-order sensitivities of interval `i` with vector duals, one RK4 pass per chunk of [`W1`]
    /// local directions: the running-cost value and gradient (`gloc`), the least-squares residuals and
    /// their Jacobians, the stage points and sensitivities for the generalized Gauss-Newton block, the
    /// gap values and Jacobian.
    fn interval_dual(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        ws: &mut Workspace,
        ggn: bool,
        nr: usize,
    ) -> Result<()> {
        let IntervalAt {
            ph,
            lay,
            nx,
            nu,
            np,
            pwl,
            t_val,
            inv_n,
            gb,
            iu1,
            it,
            ip,
        } = self.interval_at(k, i, z);
        let Workspace {
            b1,
            s1,
            constraints,
            objective,
            jtrip,
            vars,
            ls_r,
            ls_j,
            st_pt,
            st_w,
            st_s,
            gloc,
            cache,
            ..
        } = ws;
        // Directions over the active columns only (see `Transcription::interval_active`); the gap
        // rows are stored `nloc` wide.
        let nloc = vars.len();
        let nact = self.interval_active[k];
        let nn = nx + nu + np;
        for c0 in (0..nact).step_by(W1) {
            let wq = W1.min(nact - c0);
            let sd = |j: usize| in_chunk(j, c0, W1);
            let Bufs { x, u0, u1, p, out } = b1;
            for j in 0..nx {
                x[j] = seed1(z[vars[j]], sd(j));
            }
            for j in 0..nu {
                u0[j] = seed1(z[vars[nx + j]], sd(nx + j));
                if pwl {
                    u1[j] = seed1(z[vars[iu1 + j]], sd(iu1 + j));
                }
            }
            for j in 0..np {
                p[j] = seed1(z[vars[ip + j]], sd(ip + j));
            }
            let dt = if lay.duration.is_some() {
                seed1(t_val, sd(it)) * inv_n
            } else {
                D1::from(t_val * inv_n)
            };
            let (p, dynf) = (&p[..np], &*ph.dynamics);
            let mut rhs = |x: &[D1], u: &[D1], o: &mut [D1]| Eval::<D1>::eval(dynf, x, u, p, o);
            let mut acc = D1::from(0.0);
            let mut sidx = 0;
            integrate_interval(
                &mut rhs,
                &mut x[..nx],
                &u0[..nu],
                pwl.then_some(&u1[..nu]),
                dt,
                ph.substeps,
                s1,
                |xs, us, w| {
                    let mut row = 0;
                    let mut slot = cache.start(sidx);
                    for t in &ph.running {
                        let d = t.f.dim();
                        if matches!(t.form, CostForm::General) {
                            let na = t.f.inputs().map_or(nn, <[usize]>::len);
                            let l = cached_first(&*t.f, xs, us, p, cache, slot, c0 == 0);
                            slot.advance(na);
                            if let Some(l) = l {
                                acc += w * l;
                                continue;
                            }
                        }
                        Eval::<D1>::eval(&*t.f, xs, us, p, &mut out[..d]);
                        match &t.form {
                            CostForm::General => acc += w * out[0],
                            CostForm::LeastSquares { weights } => {
                                for r in 0..d {
                                    let rr = (sidx * nr + row) * nact + c0;
                                    if weights[r] == 0.0 {
                                        ls_r[sidx * nr + row] = 0.0;
                                        ls_j[rr..rr + wq].fill(0.0);
                                    } else {
                                        let big_r = (w * weights[r]).sqrt() * out[r];
                                        ls_r[sidx * nr + row] = big_r.re;
                                        eps1_into(&big_r, &mut ls_j[rr..rr + wq]);
                                    }
                                    row += 1;
                                }
                            }
                        }
                    }
                    if ggn {
                        let pt = &mut st_pt[sidx * nn..(sidx + 1) * nn];
                        st_w[sidx] = w.re;
                        for (a, v) in xs.iter().chain(us.iter()).chain(p.iter()).enumerate() {
                            pt[a] = v.re;
                            let base = (sidx * nn + a) * nact + c0;
                            eps1_into(v, &mut st_s[base..base + wq]);
                        }
                    }
                    sidx += 1;
                },
            );
            if c0 == 0 {
                if !acc.re.is_finite() {
                    return Err(nonfinite(self, k, format!("interval {i}"), "running cost"));
                }
                *objective += acc.re;
            }
            if let Some(e) = acc.eps.0.as_ref() {
                for (g, v) in gloc[c0..c0 + wq].iter_mut().zip(e.iter()) {
                    *g += v;
                }
            }
            let next = lay.state(i + 1);
            for j in 0..nx {
                if c0 == 0 {
                    if !x[j].re.is_finite() {
                        return Err(nonfinite(self, k, format!("interval {i}"), "dynamics"));
                    }
                    constraints[gb.row0 + j] = x[j].re - z[next + j];
                }
                let dst = &mut jtrip[gb.slot + j * nloc + c0..gb.slot + j * nloc + c0 + wq];
                eps1_into(&x[j], dst);
                if dst.iter().any(|v| !v.is_finite()) {
                    return Err(nonfinite(
                        self,
                        k,
                        format!("interval {i}"),
                        "dynamics derivative",
                    ));
                }
            }
        }
        Ok(())
    }

    /// First-order sensitivities of interval `i` in plain `f64` (same outputs as
    /// [`Transcription::interval_dual`]), from the analytic Jacobians of the dynamics and the running
    /// terms: RK4 propagated together with its variational equations, `S' = f_x S + f_u S_u + f_p S_p`
    /// stage by stage (the stage weights' dependence on a free duration included), in one pass for all
    /// local directions. Returns `Ok(false)`, having committed nothing but scratch, as soon as a
    /// piece lacks analytic derivatives.
    fn interval_real(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        ws: &mut Workspace,
        ggn: bool,
        nr: usize,
    ) -> Result<bool> {
        let IntervalAt {
            ph,
            lay,
            nx,
            nu,
            np,
            pwl,
            t_val,
            inv_n,
            gb,
            iu1,
            it,
            ip,
        } = self.interval_at(k, i, z);
        let Workspace {
            real,
            constraints,
            objective,
            jtrip,
            vars,
            ls_r,
            ls_j,
            st_pt,
            st_w,
            st_s,
            gloc,
            cache,
            ..
        } = ws;
        // Sensitivities are kept over the active columns only (see `Transcription::interval_active`):
        // the gap rows are stored `nloc` wide, the rest of them stays zero.
        let nloc = vars.len();
        let nact = self.interval_active[k];
        let nn = nx + nu + np;
        let free = lay.duration.is_some();
        let cols = Cols {
            nx,
            nu,
            np,
            nloc: nact,
            u1: pwl.then_some(iu1),
            ip,
        };
        let p = &z[self.layout.parameters..self.layout.parameters + np];
        let Real {
            x,
            s,
            xs,
            sxs,
            u0,
            u1,
            us,
            kv,
            dk,
            fj,
            fv,
            grow,
            row: rowbuf,
        } = real;
        for j in 0..nx {
            x[j] = z[vars[j]];
        }
        for j in 0..nu {
            u0[j] = z[vars[nx + j]];
            if pwl {
                u1[j] = z[vars[iu1 + j]];
            }
        }
        let s = &mut s[..nx * nact];
        s.fill(0.0);
        for j in 0..nx {
            s[j * nact + j] = 1.0;
        }
        let dynf = &*ph.dynamics;
        let substeps = ph.substeps;
        // Whether a general term reads controls or parameters (their stage-sensitivity rows).
        let need_up = ph
            .running
            .iter()
            .filter(|t| matches!(t.form, CostForm::General))
            .any(|t| t.f.inputs().is_none_or(|v| v.iter().any(|&a| a >= nx)));
        // The same step arithmetic as `integrate_interval`; `d*` are derivatives with respect to T.
        let dt = t_val * inv_n;
        let h = dt * (1.0 / substeps as f64);
        let dh = if free {
            inv_n * (1.0 / substeps as f64)
        } else {
            0.0
        };
        let (half, dhalf) = (h * 0.5, dh * 0.5);
        let (w_end, w_mid) = (h * (1.0 / 6.0), h * (1.0 / 3.0));
        let (dw_end, dw_mid) = (dh * (1.0 / 6.0), dh * (1.0 / 3.0));
        let mut acc = 0.0;
        let mut sidx = 0;
        for step in 0..substeps {
            let t0 = step as f64 / substeps as f64;
            let tm = (step as f64 + 0.5) / substeps as f64;
            let t1 = (step as f64 + 1.0) / substeps as f64;
            for stage in 0..4 {
                let (tau, w, dw) = match stage {
                    0 => (t0, w_end, dw_end),
                    1 | 2 => (tm, w_mid, dw_mid),
                    _ => (t1, w_end, dw_end),
                };
                // Stage point and its sensitivity: x + c k_prev, S + c dk_prev (+ dc k_prev on T).
                if stage == 0 {
                    xs[..nx].copy_from_slice(&x[..nx]);
                    sxs[..nx * nact].copy_from_slice(s);
                } else {
                    let (c, dc) = if stage == 3 { (h, dh) } else { (half, dhalf) };
                    let kp = &kv[(stage - 1) * nx..stage * nx];
                    let dkp = &dk[(stage - 1) * nx * nact..stage * nx * nact];
                    for j in 0..nx {
                        xs[j] = x[j] + c * kp[j];
                        let (sr, dr) = (
                            &mut sxs[j * nact..(j + 1) * nact],
                            &dkp[j * nact..(j + 1) * nact],
                        );
                        for ((o, a), b) in sr.iter_mut().zip(&s[j * nact..(j + 1) * nact]).zip(dr) {
                            *o = a + c * b;
                        }
                        if free {
                            sr[it] += dc * kp[j];
                        }
                    }
                }
                for j in 0..nu {
                    us[j] = if pwl {
                        u0[j] + (u1[j] - u0[j]) * tau
                    } else {
                        u0[j]
                    };
                }
                let (xs, us) = (&xs[..nx], &us[..nu]);
                let sxs = &sxs[..nx * nact];
                let ks = &mut kv[stage * nx..(stage + 1) * nx];
                if !dynf.jacobian(xs, us, p, ks, &mut fj[..nx * nn]) {
                    return Ok(false);
                }
                let dks = &mut dk[stage * nx * nact..(stage + 1) * nx * nact];
                for j in 0..nx {
                    cols.chain(
                        tau,
                        &fj[j * nn..(j + 1) * nn],
                        sxs,
                        &mut dks[j * nact..(j + 1) * nact],
                    );
                }
                // The running terms at the stage point.
                let mut row = 0;
                let mut slot = cache.start(sidx);
                for t in &ph.running {
                    let d = t.f.dim();
                    match &t.form {
                        CostForm::General => {
                            let declared = t.f.inputs();
                            let na = declared.map_or(nn, <[usize]>::len);
                            let g = &mut cache.g[slot.g..slot.g + na];
                            let Some(v) = t.f.derivatives(
                                xs,
                                us,
                                p,
                                g,
                                &mut cache.h[slot.h..slot.h + na * na],
                            ) else {
                                return Ok(false);
                            };
                            cache.v[slot.term] = v;
                            cache.ok[slot.term] = true;
                            acc += w * v;
                            grow[..nn].fill(0.0);
                            for (a, ga) in g.iter().enumerate() {
                                grow[declared.map_or(a, |v| v[a])] = *ga;
                            }
                            cols.chain(tau, &grow[..nn], sxs, &mut rowbuf[..nact]);
                            for (o, r) in gloc[..nact].iter_mut().zip(&rowbuf[..nact]) {
                                *o += w * r;
                            }
                            if free {
                                gloc[it] += dw * v;
                            }
                            slot.advance(na);
                        }
                        CostForm::LeastSquares { weights } => {
                            if !t.f.jacobian(xs, us, p, &mut fv[..d], &mut fj[..d * nn]) {
                                return Ok(false);
                            }
                            for r in 0..d {
                                let ri = sidx * nr + row;
                                let lj = &mut ls_j[ri * nact..(ri + 1) * nact];
                                if weights[r] == 0.0 {
                                    ls_r[ri] = 0.0;
                                    lj.fill(0.0);
                                } else {
                                    // R = sqrt(w q) r: dR = sqrt(w q) dr + r q dw / (2 sqrt(w q)).
                                    let sw = (w * weights[r]).sqrt();
                                    ls_r[ri] = sw * fv[r];
                                    cols.chain(tau, &fj[r * nn..(r + 1) * nn], sxs, lj);
                                    lj.iter_mut().for_each(|v| *v *= sw);
                                    if free {
                                        lj[it] += fv[r] * (weights[r] * dw / (2.0 * sw));
                                    }
                                }
                                row += 1;
                            }
                        }
                    }
                }
                if ggn {
                    let pt = &mut st_pt[sidx * nn..(sidx + 1) * nn];
                    st_w[sidx] = w;
                    pt[..nx].copy_from_slice(xs);
                    pt[nx..nx + nu].copy_from_slice(us);
                    pt[nx + nu..].copy_from_slice(p);
                    let sm = &mut st_s[sidx * nn * nact..(sidx + 1) * nn * nact];
                    sm[..nx * nact].copy_from_slice(sxs);
                    // Only the rows of the terms' inputs are read (every term is analytic here).
                    if need_up {
                        sm[nx * nact..].fill(0.0);
                        for m in 0..nu {
                            cols.control_row(tau, m, &mut sm[(nx + m) * nact..(nx + m + 1) * nact]);
                        }
                        for q in 0..np {
                            sm[(nx + nu + q) * nact + cols.ip + q] = 1.0;
                        }
                    }
                }
                sidx += 1;
            }
            // x += w_end (k1 + k4) + w_mid (k2 + k3), and likewise for S (plus the weights' T part).
            let (k0, rest) = kv.split_at(nx);
            let (k1, rest) = rest.split_at(nx);
            let (k2, k3) = rest.split_at(nx);
            let nb = nx * nact;
            for j in 0..nx {
                x[j] += w_end * (k0[j] + k3[j]) + w_mid * (k1[j] + k2[j]);
                let r = j * nact..(j + 1) * nact;
                let sr = &mut s[r.clone()];
                let (d0, d1) = (&dk[r.start..r.end], &dk[nb + r.start..nb + r.end]);
                let (d2, d3) = (
                    &dk[2 * nb + r.start..2 * nb + r.end],
                    &dk[3 * nb + r.start..3 * nb + r.end],
                );
                for c in 0..nact {
                    sr[c] += w_end * (d0[c] + d3[c]) + w_mid * (d1[c] + d2[c]);
                }
                if free {
                    sr[it] += dw_end * (k0[j] + k3[j]) + dw_mid * (k1[j] + k2[j]);
                }
            }
        }
        if !acc.is_finite() {
            return Err(nonfinite(self, k, format!("interval {i}"), "running cost"));
        }
        *objective += acc;
        let next = lay.state(i + 1);
        for j in 0..nx {
            if !x[j].is_finite() {
                return Err(nonfinite(self, k, format!("interval {i}"), "dynamics"));
            }
            constraints[gb.row0 + j] = x[j] - z[next + j];
            let row = &s[j * nact..(j + 1) * nact];
            if row.iter().any(|v| !v.is_finite()) {
                return Err(nonfinite(
                    self,
                    k,
                    format!("interval {i}"),
                    "dynamics derivative",
                ));
            }
            jtrip[gb.slot + j * nloc..gb.slot + j * nloc + nact].copy_from_slice(row);
        }
        Ok(true)
    }

    fn interval_second(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        lam: Option<&[f64]>,
        ws: &mut Workspace,
        mode: HessianMode,
    ) -> Result<()> {
        let IntervalAt {
            ph,
            lay,
            nx,
            nu,
            np,
            pwl,
            t_val,
            inv_n,
            gb,
            iu1,
            it,
            ip,
        } = self.interval_at(k, i, z);
        let exact_ls = mode == HessianMode::Exact;
        let Workspace {
            b2, s2, hblk, vars, ..
        } = ws;
        self.layout.interval_vars(k, i, vars);
        let nloc = vars.len();
        let hb = &self.hblocks[self.interval_hblock[k][i]];
        let h = &mut hblk[hb.offset..hb.offset + nloc * nloc];
        let nc = nloc.div_ceil(W2);
        for ca in 0..nc {
            for cb in ca..nc {
                let (a0, b0) = (ca * W2, cb * W2);
                let sd = |j: usize| (in_chunk(j, a0, W2), in_chunk(j, b0, W2));
                let Bufs { x, u0, u1, p, out } = b2;
                for j in 0..nx {
                    let (a, b) = sd(j);
                    x[j] = seed2(z[vars[j]], a, b);
                }
                for j in 0..nu {
                    let (a, b) = sd(nx + j);
                    u0[j] = seed2(z[vars[nx + j]], a, b);
                    if pwl {
                        let (a, b) = sd(iu1 + j);
                        u1[j] = seed2(z[vars[iu1 + j]], a, b);
                    }
                }
                for j in 0..np {
                    let (a, b) = sd(ip + j);
                    p[j] = seed2(z[vars[ip + j]], a, b);
                }
                let dt = if lay.duration.is_some() {
                    let (a, b) = sd(it);
                    seed2(t_val, a, b) * inv_n
                } else {
                    D2::from(t_val * inv_n)
                };
                let (p, dynf) = (&p[..np], &*ph.dynamics);
                let mut rhs = |x: &[D2], u: &[D2], o: &mut [D2]| Eval::<D2>::eval(dynf, x, u, p, o);
                let mut acc = D2::from(0.0);
                integrate_interval(
                    &mut rhs,
                    &mut x[..nx],
                    &u0[..nu],
                    pwl.then_some(&u1[..nu]),
                    dt,
                    ph.substeps,
                    s2,
                    |xs, us, w| {
                        for t in &ph.running {
                            let d = t.f.dim();
                            match &t.form {
                                CostForm::General => {
                                    Eval::<D2>::eval(&*t.f, xs, us, p, &mut out[..d]);
                                    acc += w * out[0];
                                }
                                CostForm::LeastSquares { weights } if exact_ls => {
                                    Eval::<D2>::eval(&*t.f, xs, us, p, &mut out[..d]);
                                    for r in 0..d {
                                        acc += w * out[r] * out[r] * weights[r];
                                    }
                                }
                                CostForm::LeastSquares { .. } => {}
                            }
                        }
                    },
                );
                if let Some(l) = lam {
                    for j in 0..nx {
                        acc -= x[j] * l[gb.row0 + j];
                    }
                }
                for a in 0..W2.min(nloc - a0) {
                    for b in 0..W2.min(nloc - b0) {
                        let v = eps12(&acc, a, b);
                        if !v.is_finite() {
                            return Err(nonfinite(
                                self,
                                k,
                                format!("interval {i}"),
                                "second-order sensitivities",
                            ));
                        }
                        h[(a0 + a) * nloc + b0 + b] += v;
                        if ca != cb {
                            h[(b0 + b) * nloc + a0 + a] += v;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn node_point<'a>(
        &self,
        k: usize,
        i: usize,
        z: &'a [f64],
    ) -> (&'a [f64], &'a [f64], &'a [f64]) {
        let lay = &self.layout.phases[k];
        let c = lay.node_control(i);
        (
            &z[lay.state(i)..lay.state(i) + lay.nx],
            &z[c..c + lay.nu],
            &z[self.layout.parameters..],
        )
    }

    fn terminal_costs(
        &self,
        k: usize,
        z: &[f64],
        ws: &mut Workspace,
        deriv: bool,
        mode: HessianMode,
    ) -> Result<()> {
        let ph = &self.problem.phases[k];
        if ph.terminal.is_empty() {
            return Ok(());
        }
        let i = ph.intervals;
        let (x, u, p) = self.node_point(k, i, z);
        let nn = x.len() + u.len() + p.len();
        for t in &ph.terminal {
            let d = t.f.dim();
            let Workspace {
                b1,
                b2,
                b64,
                nval,
                njac,
                hblk,
                gradient,
                objective,
                vars,
                ..
            } = ws;
            if !deriv {
                Eval::<f64>::eval(&*t.f, x, u, p, &mut b64.out[..d]);
                nval[..d].copy_from_slice(&b64.out[..d]);
            } else {
                node_jacobian(&*t.f, x, u, p, b1, &mut nval[..d], &mut njac[..d * nn]);
            }
            let value = match &t.form {
                CostForm::General => nval[0],
                CostForm::LeastSquares { weights } => {
                    nval[..d].iter().zip(weights).map(|(r, w)| w * r * r).sum()
                }
            };
            if !value.is_finite() {
                return Err(nonfinite(
                    self,
                    k,
                    format!("node {i}"),
                    &format!("terminal cost '{}'", t.name),
                ));
            }
            *objective += value;
            if !deriv {
                continue;
            }
            self.layout.node_vars(k, i, vars);
            let hb = &self.hblocks
                [self.node_hblock[k][i].expect("node block exists for terminal costs")];
            let h = &mut hblk[hb.offset..hb.offset + nn * nn];
            match &t.form {
                CostForm::General => {
                    for a in 0..nn {
                        gradient[vars[a]] += njac[a];
                    }
                    node_hessian(&*t.f, x, u, p, b2, h, |o| o[0]);
                }
                CostForm::LeastSquares { weights } => {
                    for r in 0..d {
                        for a in 0..nn {
                            gradient[vars[a]] += 2.0 * weights[r] * nval[r] * njac[r * nn + a];
                        }
                    }
                    if mode == HessianMode::Exact {
                        node_hessian(&*t.f, x, u, p, b2, h, |o| {
                            let mut s = o[0] * o[0] * weights[0];
                            for r in 1..d {
                                s += o[r] * o[r] * weights[r];
                            }
                            s
                        });
                    } else {
                        for r in 0..d {
                            for a in 0..nn {
                                for b in 0..nn {
                                    h[a * nn + b] +=
                                        2.0 * weights[r] * njac[r * nn + a] * njac[r * nn + b];
                                }
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn eval_block(
        &self,
        bi: usize,
        z: &[f64],
        ws: &mut Workspace,
        deriv: bool,
        mode: HessianMode,
        lam: Option<&[f64]>,
    ) -> Result<()> {
        let b = &self.blocks[bi];
        let g = &mut ws.constraints[b.row0..b.row0 + b.rows];
        match b.kind {
            BlockKind::Gap { .. } => {}
            BlockKind::Bound { var, sign, value } => g[0] = sign * (z[var] - value),
            BlockKind::InitialState => {
                let first = self.layout.phases[0].state(0);
                for j in 0..b.rows {
                    g[j] = z[first + j] - self.x0[j];
                }
            }
            BlockKind::Transition { k, map } => {
                let first = self.layout.phases[k].state(0);
                let prev = &self.layout.phases[k - 1];
                if !map {
                    let last = prev.state(prev.intervals);
                    for j in 0..b.rows {
                        g[j] = z[last + j] - z[first + j];
                    }
                } else {
                    let f = self.problem.phases[k]
                        .transition
                        .as_ref()
                        .expect("mapped transition");
                    let (x, u, p) = self.node_point(k - 1, prev.intervals, z);
                    self.node_function(&**f, (x, u, p), b, ws, deriv)
                        .map_err(|_| nonfinite(self, k, "transition".into(), "transition map"))?;
                    let g = &mut ws.constraints[b.row0..b.row0 + b.rows];
                    for j in 0..b.rows {
                        g[j] -= z[first + j];
                    }
                    if deriv
                        && mode != HessianMode::GaussNewton
                        && let (Some(l), Some(h)) = (lam, self.transition_hblock[k])
                    {
                        let hb = &self.hblocks[h];
                        let n = hb.full;
                        let lr = &l[b.row0..b.row0 + b.rows];
                        node_hessian(
                            &**f,
                            x,
                            u,
                            p,
                            &mut ws.b2,
                            &mut ws.hblk[hb.offset..hb.offset + n * n],
                            |o| {
                                let mut s = o[0] * (-lr[0]);
                                for r in 1..o.len() {
                                    s -= o[r] * lr[r];
                                }
                                s
                            },
                        );
                    }
                }
            }
            BlockKind::Node { k, i, term } => {
                let c = &self.problem.phases[k].constraints[term];
                let pt = self.node_point(k, i, z);
                self.node_function(&*c.f, pt, b, ws, deriv).map_err(|_| {
                    let what = match c.placement {
                        Placement::Path => format!("node {i}"),
                        Placement::Initial => "initial node".into(),
                        Placement::Terminal => "terminal node".into(),
                    };
                    nonfinite(self, k, what, &format!("constraint '{}'", c.name))
                })?;
                // Affine constraints have no curvature (and no share in the node's block).
                if deriv
                    && mode != HessianMode::GaussNewton
                    && !c.f.linear()
                    && let (Some(l), Some(h)) = (lam, self.node_hblock[k][i])
                {
                    let hb = &self.hblocks[h];
                    let n = hb.full;
                    let lr = &l[b.row0..b.row0 + b.rows];
                    if lr.iter().any(|v| *v != 0.0) {
                        let (x, u, p) = pt;
                        node_hessian(
                            &*c.f,
                            x,
                            u,
                            p,
                            &mut ws.b2,
                            &mut ws.hblk[hb.offset..hb.offset + n * n],
                            |o| {
                                let mut s = o[0] * (-lr[0]);
                                for r in 1..o.len() {
                                    s -= o[r] * lr[r];
                                }
                                s
                            },
                        );
                    }
                }
            }
        }
        Ok(())
    }

    /// Values (and dense Jacobian part) of a node function into its row block. Err(()) on non-finite.
    fn node_function(
        &self,
        f: &dyn FunctionObject,
        (x, u, p): (&[f64], &[f64], &[f64]),
        b: &super::Block,
        ws: &mut Workspace,
        deriv: bool,
    ) -> std::result::Result<(), ()> {
        let d = b.rows;
        let nn = x.len() + u.len() + p.len();
        // An affine function's Jacobian is constant: written at the first derivative evaluation,
        // kept in `jtrip` after that (debug builds check that it did not change).
        let constant = deriv && f.linear() && ws.affine_jacobians;
        #[cfg(debug_assertions)]
        if constant {
            node_jacobian(
                f,
                x,
                u,
                p,
                &mut ws.b1,
                &mut ws.nval[..d],
                &mut ws.njac[..d * nn],
            );
            let nd = f.inputs().map_or(nn, <[usize]>::len);
            for r in 0..d {
                for q in 0..nd {
                    let j = f.inputs().map_or(q, |v| v[q]);
                    let stored = ws.jtrip[b.slot + r * nd + q];
                    assert!(
                        stored == ws.njac[r * nn + j],
                        "a function declared linear has a Jacobian that changed: d(row {r})/d(input {j}) = {} after {stored}",
                        ws.njac[r * nn + j]
                    );
                }
            }
        }
        if deriv && !constant {
            node_jacobian(
                f,
                x,
                u,
                p,
                &mut ws.b1,
                &mut ws.nval[..d],
                &mut ws.njac[..d * nn],
            );
            if ws.njac[..d * nn].iter().any(|v| !v.is_finite()) {
                return Err(());
            }
            match f.inputs() {
                None => ws.jtrip[b.slot..b.slot + d * nn].copy_from_slice(&ws.njac[..d * nn]),
                Some(idx) => {
                    // The pattern holds the declared columns only (see `Transcription::new`).
                    let nd = idx.len();
                    for r in 0..d {
                        for (q, &j) in idx.iter().enumerate() {
                            ws.jtrip[b.slot + r * nd + q] = ws.njac[r * nn + j];
                        }
                    }
                }
            }
        } else {
            Eval::<f64>::eval(f, x, u, p, &mut ws.b64.out[..d]);
            ws.nval[..d].copy_from_slice(&ws.b64.out[..d]);
        }
        if ws.nval[..d].iter().any(|v| !v.is_finite()) {
            return Err(());
        }
        ws.constraints[b.row0..b.row0 + d].copy_from_slice(&ws.nval[..d]);
        Ok(())
    }
}

/// Value and Jacobian (row-major `dim x nn`, `nn = nx + nu + np`) of a node function, in W1 chunks.
fn node_jacobian(
    f: &dyn FunctionObject,
    x: &[f64],
    u: &[f64],
    p: &[f64],
    b: &mut Bufs<D1>,
    val: &mut [f64],
    jac: &mut [f64],
) {
    let (nx, nu, np) = (x.len(), u.len(), p.len());
    let nn = nx + nu + np;
    let d = val.len();
    if f.jacobian(x, u, p, val, &mut jac[..d * nn]) {
        return;
    }
    for c0 in (0..nn.max(1)).step_by(W1) {
        let sd = |j: usize| in_chunk(j, c0, W1);
        for j in 0..nx {
            b.x[j] = seed1(x[j], sd(j));
        }
        for j in 0..nu {
            b.u0[j] = seed1(u[j], sd(nx + j));
        }
        for j in 0..np {
            b.p[j] = seed1(p[j], sd(nx + nu + j));
        }
        Eval::<D1>::eval(f, &b.x[..nx], &b.u0[..nu], &b.p[..np], &mut b.out[..d]);
        for r in 0..d {
            if c0 == 0 {
                val[r] = b.out[r].re;
            }
            for q in 0..W1.min(nn.saturating_sub(c0)) {
                jac[r * nn + c0 + q] = eps1(&b.out[r], q);
            }
        }
    }
}

/// Where the local directions of an interval sit (`x`, `u0`, `u1` when piecewise linear, `T` when
/// free, `p`), for chaining a stage Jacobian through the stage sensitivity; `nloc` is the active
/// width (`Transcription::interval_active`), past which controls have no direction.
#[derive(Debug, Clone, Copy)]
struct Cols {
    nx: usize,
    nu: usize,
    np: usize,
    nloc: usize,
    u1: Option<usize>,
    ip: usize,
}

impl Cols {
    /// `out = jrow · S_stage`: `jrow` is one row of a Jacobian over `[x, u, p]` at a stage point,
    /// `sxs` the stage state's sensitivity (`nx x nloc`); the stage control is `u0` (or
    /// `u0 + (u1 - u0) tau`) and the parameters are local directions themselves.
    #[inline]
    fn chain(&self, tau: f64, jrow: &[f64], sxs: &[f64], out: &mut [f64]) {
        let (nx, nloc) = (self.nx, self.nloc);
        out[..nloc].fill(0.0);
        // Structural zeros of the Jacobian (most of them, for centroidal dynamics) cost a test only.
        for (b, &f) in jrow[..nx].iter().enumerate() {
            if f != 0.0 {
                for (o, s) in out[..nloc].iter_mut().zip(&sxs[b * nloc..(b + 1) * nloc]) {
                    *o += f * s;
                }
            }
        }
        // Controls beyond the active width are read by nothing (their entries of `jrow` are zero).
        let ju = &jrow[nx..nx + self.nu];
        match self.u1 {
            None => {
                for (o, f) in out[nx..nloc.min(nx + self.nu)].iter_mut().zip(ju) {
                    *o += f;
                }
            }
            Some(i1) => {
                for (m, &f) in ju.iter().enumerate() {
                    out[nx + m] += f * (1.0 - tau);
                    if i1 + m < nloc {
                        out[i1 + m] += f * tau;
                    }
                }
            }
        }
        for q in 0..self.np {
            out[self.ip + q] += jrow[nx + self.nu + q];
        }
    }

    /// Sets the nonzero entries of the sensitivity of stage control `m` (a zeroed row of `nloc`).
    #[inline]
    fn control_row(&self, tau: f64, m: usize, out: &mut [f64]) {
        if self.nx + m >= self.nloc {
            return;
        }
        match self.u1 {
            None => out[self.nx + m] = 1.0,
            Some(i1) => {
                out[self.nx + m] = 1.0 - tau;
                if i1 + m < self.nloc {
                    out[i1 + m] = tau;
                }
            }
        }
    }
}

/// A general term's value as a first-order dual from its analytic derivatives
/// ([`crate::Function::derivatives`]): `l(v) + Σ_i ∂l/∂v_i (v_i - v_i.re)` over the declared inputs,
/// which carries the chain rule through whatever the inputs depend on. With `compute` the derivatives
/// are evaluated at the plain point and stored in `slot` (Hessian included, for the Gauss-Newton
/// block); otherwise the stored ones are reused (the point is the same in every chunk). `None` when
/// the function has no analytic derivatives.
fn cached_first(
    f: &dyn FunctionObject,
    x: &[D1],
    u: &[D1],
    p: &[D1],
    cache: &mut StageCache,
    slot: Slot,
    compute: bool,
) -> Option<D1> {
    let (nx, nu) = (x.len(), u.len());
    let nn = nx + nu + p.len();
    let input = |j: usize| {
        if j < nx {
            x[j]
        } else if j < nx + nu {
            u[j - nx]
        } else {
            p[j - nx - nu]
        }
    };
    let declared = f.inputs();
    let na = declared.map_or(nn, <[usize]>::len);
    let StageCache {
        v, ok, g, h, pt, ..
    } = cache;
    if compute {
        for (j, v) in pt[..nn].iter_mut().enumerate() {
            *v = input(j).re;
        }
        let r = f.derivatives(
            &pt[..nx],
            &pt[nx..nx + nu],
            &pt[nx + nu..nn],
            &mut g[slot.g..slot.g + na],
            &mut h[slot.h..slot.h + na * na],
        );
        ok[slot.term] = r.is_some();
        v[slot.term] = r.unwrap_or(0.0);
    }
    if !ok[slot.term] {
        return None;
    }
    let mut l = D1::from(v[slot.term]);
    for (i, gi) in g[slot.g..slot.g + na].iter().enumerate() {
        let d = input(declared.map_or(i, |v| v[i]));
        l += (d - d.re) * *gi;
    }
    Some(l)
}

/// Adds the Hessian (full, row-major `nn x nn`) of `combine(f(x, u, p))` to `h`, in W2 x W2 blocks.
fn node_hessian(
    f: &dyn FunctionObject,
    x: &[f64],
    u: &[f64],
    p: &[f64],
    b: &mut Bufs<D2>,
    h: &mut [f64],
    combine: impl Fn(&[D2]) -> D2,
) {
    let (nx, nu, np) = (x.len(), u.len(), p.len());
    let nn = nx + nu + np;
    let d = f.dim();
    // Second-order passes run over the declared inputs only (all by default): `act(i)` is the input
    // index of active position `i`.
    let declared = f.inputs();
    let na = declared.map_or(nn, <[usize]>::len);
    let act = |i: usize| declared.map_or(i, |v| v[i]);
    let nc = na.div_ceil(W2);
    for j in 0..nx {
        b.x[j] = seed2(x[j], None, None);
    }
    for j in 0..nu {
        b.u0[j] = seed2(u[j], None, None);
    }
    for j in 0..np {
        b.p[j] = seed2(p[j], None, None);
    }
    let input = |b: &mut Bufs<D2>, j: usize, v: D2| {
        if j < nx {
            b.x[j] = v;
        } else if j < nx + nu {
            b.u0[j - nx] = v;
        } else {
            b.p[j - nx - nu] = v;
        }
    };
    let value = |j: usize| {
        if j < nx {
            x[j]
        } else if j < nx + nu {
            u[j - nx]
        } else {
            p[j - nx - nu]
        }
    };
    for ca in 0..nc {
        for cb in ca..nc {
            let (a0, b0) = (ca * W2, cb * W2);
            for i in 0..na {
                let (sa, sb) = (in_chunk(i, a0, W2), in_chunk(i, b0, W2));
                input(b, act(i), seed2(value(act(i)), sa, sb));
            }
            Eval::<D2>::eval(f, &b.x[..nx], &b.u0[..nu], &b.p[..np], &mut b.out[..d]);
            let s = combine(&b.out[..d]);
            for a in 0..W2.min(na - a0) {
                for c in 0..W2.min(na - b0) {
                    let v = eps12(&s, a, c);
                    let (ia, ic) = (act(a0 + a), act(b0 + c));
                    h[ia * nn + ic] += v;
                    if ca != cb {
                        h[ic * nn + ia] += v;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dynamics, Function, Phase, Problem, Scalar};

    /// Nonlinear dynamics with a parameter: `x0' = x1`, `x1' = -p0 sin x0 + u0 x2`,
    /// `x2' = u1 - x1 x2`, with its hand-written Jacobian when `analytic`.
    struct Nl {
        analytic: bool,
        np: usize,
    }
    impl Dynamics for Nl {
        fn nx(&self) -> usize {
            3
        }
        fn nu(&self) -> usize {
            2
        }
        fn np(&self) -> usize {
            self.np
        }
        fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], dx: &mut [D]) {
            dx[0] = x[1];
            dx[1] = -(p[0] * x[0].sin()) + u[0] * x[2];
            dx[2] = u[1] - x[1] * x[2];
        }
        fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], dx: &mut [f64], j: &mut [f64]) -> bool {
            if !self.analytic {
                return false;
            }
            self.eval(x, u, p, dx);
            let nn = x.len() + u.len() + p.len();
            j[..3 * nn].fill(0.0);
            j[1] = 1.0;
            j[nn] = -p[0] * x[0].cos();
            j[nn + 2] = u[0];
            j[nn + 3] = x[2];
            j[nn + 5] = -x[0].sin();
            j[2 * nn + 1] = -x[2];
            j[2 * nn + 2] = -x[1];
            j[2 * nn + 4] = 1.0;
            true
        }
    }

    /// Residual `(x0 x1, u0 + sin x2, u1 p0)`, with its Jacobian when `analytic`.
    struct Res {
        analytic: bool,
    }
    impl Function for Res {
        fn dim(&self) -> usize {
            3
        }
        fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], r: &mut [D]) {
            r[0] = x[0] * x[1];
            r[1] = u[0] + x[2].sin();
            r[2] = u[1] * p[0];
        }
        fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], r: &mut [f64], j: &mut [f64]) -> bool {
            if !self.analytic {
                return false;
            }
            self.eval(x, u, p, r);
            let nn = x.len() + u.len() + p.len();
            j[..3 * nn].fill(0.0);
            j[0] = x[1];
            j[1] = x[0];
            j[nn + 2] = x[2].cos();
            j[nn + 3] = 1.0;
            j[2 * nn + 4] = p[0];
            j[2 * nn + 5] = u[1];
            true
        }
    }

    /// General cost `exp(0.3 x1) + 0.5 x2² u0` over the declared inputs `[x1, x2, u0]`, analytic.
    struct Gen;
    impl Function for Gen {
        fn dim(&self) -> usize {
            1
        }
        fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], o: &mut [D]) {
            o[0] = (x[1] * 0.3).exp() + x[2] * x[2] * u[0] * 0.5;
        }
        fn inputs(&self) -> Option<Vec<usize>> {
            Some(vec![1, 2, 3])
        }
        fn derivatives(
            &self,
            x: &[f64],
            u: &[f64],
            _p: &[f64],
            g: &mut [f64],
            h: &mut [f64],
        ) -> Option<f64> {
            let e = (0.3 * x[1]).exp();
            g[..3].copy_from_slice(&[0.3 * e, x[2] * u[0], 0.5 * x[2] * x[2]]);
            h[..9].copy_from_slice(&[0.09 * e, 0.0, 0.0, 0.0, u[0], x[2], 0.0, x[2], 0.0]);
            Some(e + 0.5 * x[2] * x[2] * u[0])
        }
    }

    /// One phase of `Nl` with both running terms; `extra` unused parameters widen the interval past one
    /// dual chunk (16 directions).
    fn problem(analytic: (bool, bool), free: bool, pwl: bool, extra: usize) -> Problem {
        let mut ph = Phase::new(
            "p",
            Nl {
                analytic: analytic.0,
                np: 1 + extra,
            },
            4,
        )
        .substeps(2)
        .running_least_squares(
            "res",
            Res {
                analytic: analytic.1,
            },
            &[1.0, 0.0, 2.5],
        )
        .running_cost("gen", Gen);
        ph = if free {
            ph.free_duration(0.5, 2.0, 1.0)
        } else {
            ph.duration(0.9)
        };
        if pwl {
            ph = ph.piecewise_linear_controls();
        }
        let np = 1 + extra;
        Problem::builder()
            .phase(ph)
            .parameters(&vec![-10.0; np], &vec![10.0; np], &vec![1.0; np])
            .build()
            .expect("valid test problem")
    }

    fn point(tr: &Transcription) -> Vec<f64> {
        let mut seed = 11u64;
        let mut z: Vec<f64> = (0..tr.n())
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            })
            .collect();
        if let Some(v) = tr.layout.phases[0].duration {
            z[v] = 1.1;
        }
        z[tr.layout.parameters] = 1.3;
        z
    }

    /// `max |a - b| <= tol * max(1, max |b|)`.
    fn agree(a: &[f64], b: &[f64], tol: f64, what: &str) {
        let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((x - y).abs() <= tol * scale, "{what}[{i}]: {x} vs {y}");
        }
    }

    #[test]
    fn analytic_sensitivities_match_the_dual_path() {
        // Both paths compute the same exact derivatives (RK4 and its variational equations); they
        // differ only in the order of floating-point operations, so 1e-12 relative to the largest
        // entry is round-off with margin. Every combination of free duration (T column), piecewise
        // linear controls (u1 columns) and one or two dual chunks, in every Hessian mode.
        for free in [false, true] {
            for pwl in [false, true] {
                for extra in [0, 12] {
                    let tr = Transcription::new(&problem((true, true), free, pwl, extra));
                    let z = point(&tr);
                    let lam: Vec<f64> = (0..tr.m()).map(|r| 0.1 * r as f64 - 0.3).collect();
                    for hessian in [
                        HessianMode::GaussNewton,
                        HessianMode::Mixed,
                        HessianMode::Exact,
                    ] {
                        let req = EvalRequest::Derivatives {
                            hessian,
                            multipliers: Some(&lam),
                        };
                        let (mut wa, mut wd) = (Workspace::new(&tr), Workspace::new(&tr));
                        wd.set_analytic_sensitivities(false);
                        tr.evaluate(&z, &mut wa, req).unwrap();
                        tr.evaluate(&z, &mut wd, req).unwrap();
                        assert_eq!(wa.analytic_intervals(), 4, "analytic path taken");
                        assert_eq!(wd.analytic_intervals(), 0, "dual path forced");
                        let what = format!("free {free} pwl {pwl} extra {extra} {hessian:?}");
                        agree(&[wa.objective], &[wd.objective], 1e-12, &what);
                        agree(&wa.gradient, &wd.gradient, 1e-12, &what);
                        agree(&wa.constraints, &wd.constraints, 1e-12, &what);
                        agree(&wa.jacobian, &wd.jacobian, 1e-12, &what);
                        agree(&wa.hessian, &wd.hessian, 1e-12, &what);
                    }
                }
            }
        }
    }

    #[test]
    fn dual_path_is_taken_without_every_analytic_derivative() {
        // A phase whose dynamics or least-squares residual lacks the hook falls back to the dual
        // numbers (no interval counted analytic) and gives the same results as the analytic problem.
        let full = Transcription::new(&problem((true, true), true, true, 12));
        let z = point(&full);
        let req = EvalRequest::Derivatives {
            hessian: HessianMode::GaussNewton,
            multipliers: None,
        };
        let mut wf = Workspace::new(&full);
        full.evaluate(&z, &mut wf, req).unwrap();
        assert_eq!(wf.analytic_intervals(), 4);
        for missing in [(false, true), (true, false), (false, false)] {
            let tr = Transcription::new(&problem(missing, true, true, 12));
            let mut ws = Workspace::new(&tr);
            tr.evaluate(&z, &mut ws, req).unwrap();
            assert_eq!(ws.analytic_intervals(), 0, "{missing:?} falls back");
            // Same tolerance and reason as above.
            agree(&ws.gradient, &wf.gradient, 1e-12, "gradient");
            agree(&ws.jacobian, &wf.jacobian, 1e-12, "jacobian");
            agree(&ws.hessian, &wf.hessian, 1e-12, "hessian");
        }
    }

    #[test]
    fn analytic_hooks_match_central_differences() {
        // The test models' hand-written Jacobians against central differences of `eval`, h = 1e-6:
        // truncation ~h² |f'''| ~1e-12 and rounding ~1e-10 on O(1) values, so 1e-8 is safe.
        let (x, u, p) = ([0.3, -0.7, 0.4], [0.9, -0.2], [1.3, 0.0]);
        let nn = 7;
        type Map<'a> = &'a dyn Fn(&[f64], &[f64], &[f64], &mut [f64]);
        let fd = |f: Map<'_>, d: usize, jac: &[f64]| {
            let h = 1e-6;
            for c in 0..nn {
                let mut v: Vec<f64> = x.iter().chain(&u).chain(&p).copied().collect();
                let (mut fp, mut fm) = (vec![0.0; d], vec![0.0; d]);
                v[c] += h;
                f(&v[..3], &v[3..5], &v[5..], &mut fp);
                v[c] -= 2.0 * h;
                f(&v[..3], &v[3..5], &v[5..], &mut fm);
                for r in 0..d {
                    let q = (fp[r] - fm[r]) / (2.0 * h);
                    assert!(
                        (q - jac[r * nn + c]).abs() < 1e-8,
                        "{r},{c}: {q} vs {}",
                        jac[r * nn + c]
                    );
                }
            }
        };
        let (mut v, mut j) = ([0.0; 3], [0.0; 21]);
        let dy = Nl {
            analytic: true,
            np: 2,
        };
        assert!(dy.jacobian(&x, &u, &p, &mut v, &mut j));
        fd(&|x, u, p, o| Dynamics::eval(&dy, x, u, p, o), 3, &j);
        let r = Res { analytic: true };
        assert!(r.jacobian(&x, &u, &p, &mut v, &mut j));
        fd(&|x, u, p, o| Function::eval(&r, x, u, p, o), 3, &j);
    }
}
