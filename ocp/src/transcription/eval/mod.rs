//! In-place evaluation of the transcription: objective, gradient, constraints, Jacobian and Hessian
//! blocks. All buffers live in a [`Workspace`] sized once; evaluating does not allocate.
//!
//! - this file: the workspace, the dispatch over intervals and nodes (on one thread or two), the
//!   assembly of the Hessian from its blocks;
//! - `interval.rs`: the interval passes (values, first-order dual numbers, hyper-dual Hessian blocks),
//!   one RK4 driver generic over the scalar and what it computes at each stage point;
//! - `analytic.rs`: the first-order pass from analytic Jacobians (RK4's variational equations);
//! - `node.rs`: terminal costs, node constraints, transitions, and the dual-number node derivatives.
use super::{HessianMode, Transcription};
use crate::autodiff::{D1, D2};
use crate::error::{OcpError, Result};
use crate::helper_thread::{HelperThread, machine_is_busy};
use crate::integrators::Rk4Scratch;
use crate::problem::CostForm;
use std::panic::{self, AssertUnwindSafe};

mod analytic;
mod interval;
mod node;
#[cfg(test)]
mod tests;

use analytic::Real;
#[cfg(debug_assertions)]
use node::node_jacobian;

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
    /// `[p, T]` of a final node whose terms read a free duration (capacity `np + 1`).
    pext: Vec<f64>,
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
            // Node functions may read one more parameter: a free duration (see `node_point`).
            b64: Bufs::new(nx, nu, np + 1, nout),
            b1: Bufs::new(nx, nu, np + 1, nout),
            b2: Bufs::new(nx, nu, np + 1, nout),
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
            njac: vec![0.0; nout * (nn + 1)],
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
            pext: Vec::with_capacity(np + 1),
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
}
