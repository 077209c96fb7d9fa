//! Direct multiple shooting (thesis §4.5.2): the decision vector holds the node states, the controls,
//! the free durations and the parameters ([`Layout`]); continuity ("gap") constraints
//! `Φ(x_i, u_i, T, p) - x_{i+1} = 0` tie the intervals together, so the states of a guess may be
//! discontinuous. Each phase is integrated on normalized time with its vector field scaled by its
//! duration: an interval lasts `T_k / N_k`.
//!
//! Every constraint reads `g(z) ∈ K` with `K` a product of cones ordered zero, nonnegative, then
//! second-order (Clarabel's convention). The Jacobian of `g` and the upper triangle of the Hessian of
//! the Lagrangian `f(z) - λᵀ g(z)` have sparsity patterns computed once in [`Transcription::new`];
//! [`Transcription::evaluate`] refills values in place in a [`Workspace`] and does not allocate.
//!
//! Sensitivities are exact (no finite differences). When the dynamics and every running term of a
//! phase give analytic Jacobians (`jacobian` hooks of [`crate::problem::Dynamics`] and
//! [`crate::problem::Function`]), an interval's first-order sensitivities come from RK4 run together
//! with its variational equations in plain `f64`, in one pass. Otherwise forward-mode dual numbers
//! are propagated through RK4: first-order vector duals in chunks of [`W1`](crate::autodiff::W1)
//! directions for Jacobians and gradients, hyper-duals in `W2 x W2` blocks for second derivatives.
//! Tests hold both paths to the same values (1e-12).
mod eval;
mod layout;
mod sparse;

use serde::{Deserialize, Serialize};

pub use eval::{EvalRequest, Workspace};
pub use layout::{Layout, PhaseLayout};

pub use sparse::CscPattern;

use crate::problem::{Cone, CostForm, Placement, Problem, ProblemLimits, mul};

/// How the Hessian of the Lagrangian is formed.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub enum HessianMode {
    /// Gauss-Newton: least-squares terms contribute `2 Jᵀ W J` with `J` the exact residual Jacobian
    /// through the integrator; general cost terms contribute their exact Hessian with respect to the
    /// node variables, projected by the first-order stage sensitivities (`Sᵀ ∇²l S`, the curvature of
    /// the trajectory itself being neglected); constraint and dynamics curvature is ignored. Cheapest.
    #[default]
    GaussNewton,
    /// Least squares by Gauss-Newton, everything else exact (general costs, dynamics and constraints
    /// weighted by their multipliers, by second-order duals through the integrator).
    Mixed,
    /// The exact Hessian of the Lagrangian, least-squares terms included.
    Exact,
}

/// What a row block of the constraint vector is.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum BlockKind {
    /// Continuity of interval `i` of phase `k`.
    Gap { k: usize, i: usize },
    /// A user constraint term `term` of phase `k` at node `i`.
    Node { k: usize, i: usize, term: usize },
    /// Start of phase `k` from the end of phase `k - 1` (identity when `map` is false).
    Transition { k: usize, map: bool },
    /// `x_0 - x0 = 0` for the fixed initial state.
    InitialState,
    /// `sign * (z[var] - value) >= 0` (or `= 0` for equal bounds).
    Bound { var: usize, sign: f64, value: f64 },
}

/// A block of consecutive constraint rows, as [`Transcription::row_blocks`] describes it: where the
/// multipliers of a constraint (or a gap, a bound...) sit in the row vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RowBlock {
    /// First row.
    pub first_row: usize,
    /// Number of rows.
    pub rows: usize,
    /// Its cone.
    pub cone: Cone,
    /// The constraint group (as [`Transcription::group_names`]).
    pub group: String,
    /// The phase, for blocks tied to one.
    pub phase: Option<usize>,
    /// The node (a node constraint) or interval (a continuity gap) in that phase.
    pub node: Option<usize>,
}

/// A block of consecutive constraint rows sharing one cone.
#[derive(Debug, Clone)]
pub(crate) struct Block {
    pub kind: BlockKind,
    pub row0: usize,
    pub rows: usize,
    pub cone: Cone,
    pub group: usize,
    /// Columns of the dense part of the Jacobian (row-major slots from `slot`).
    pub vars: Vec<usize>,
    /// The positions in `vars` that are in the Jacobian pattern, when not all of them are (a
    /// continuity block whose dynamics do not read every control): the dense part is still
    /// evaluated in full, and the others are structural zeros left out of the QP.
    pub keep: Option<Vec<usize>>,
    /// Constant entries `(row offset, column, value)` after the dense part.
    pub linear: Vec<(usize, usize, f64)>,
    /// First Jacobian triplet slot of this block.
    pub slot: usize,
}

/// A dense Hessian contribution (an interval, a node or a transition) over a list of columns.
///
/// The evaluation fills a `full x full` row-major block over all the local variables (an interval's
/// `[x, u0, (u1), (T), p]`, a node's `[x, u, p]`); only the rows and columns `keep` of it can be
/// nonzero and enter the Hessian (see [`crate::Dynamics::inputs`] and [`crate::Function::linear`]).
#[derive(Debug, Clone)]
pub(crate) struct HessBlock {
    /// Global columns of the kept local variables, in local order.
    pub vars: Vec<usize>,
    /// Number of local variables (the stride of the dense block).
    pub full: usize,
    /// Kept local variables, when not all of them are.
    pub keep: Option<Vec<usize>>,
    /// Offset in the workspace's dense block storage.
    pub offset: usize,
    /// For every kept upper-triangle entry `(a, b)`, `a <= b` in kept order: its CSC slot.
    pub slots: Vec<usize>,
    /// Leading local variables whose entries an evaluation can make nonzero (`full`, except for
    /// intervals that skip trailing controls: [`Transcription::interval_active`]).
    pub active: usize,
}

impl HessBlock {
    /// The ranges of the dense block storage an evaluation writes: the whole block, or the leading
    /// `active x active` corner row by row (the rest stays zero).
    pub fn active_ranges(&self) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let (f, w) = (self.full, self.active);
        let rows = if w == f { 1 } else { w };
        let width = if w == f { f * f } else { w };
        (0..rows).map(move |a| self.offset + a * f..self.offset + a * f + width)
    }
}

/// Local interval variables (`[x, u0, (u1), (T), p]`) that the continuity map and the running costs
/// may depend on, or `None` when that is all of them: controls that neither the dynamics nor any
/// running term declares as an input are left out.
fn interval_keep(ph: &crate::problem::Phase, lay: &PhaseLayout, np: usize) -> Option<Vec<usize>> {
    let (nx, nu) = (ph.nx, ph.nu);
    let mut used = vec![false; nu];
    let declared =
        std::iter::once(ph.dynamics.inputs()).chain(ph.running.iter().map(|t| t.f.inputs()));
    for ins in declared {
        for &j in ins? {
            if (nx..nx + nu).contains(&j) {
                used[j - nx] = true;
            }
        }
    }
    if used.iter().all(|&u| u) {
        return None;
    }
    let mut keep: Vec<usize> = (0..nx).collect();
    keep.extend((0..nu).filter(|&j| used[j]).map(|j| nx + j));
    let mut next = nx + nu;
    if lay.piecewise_linear() {
        keep.extend((0..nu).filter(|&j| used[j]).map(|j| next + j));
        next += nu;
    }
    keep.extend(next..next + usize::from(lay.duration.is_some()) + np);
    Some(keep)
}

/// Local node variables (`[x, u, p]`, `nn` of them) the Hessian of node `i`'s terms can involve: the
/// declared inputs of its nonlinear constraints and of its terminal costs. `None` when the node has
/// no such term (affine constraints have no curvature), `Some(None)` when they cover every variable.
///
/// Node `N + 1` holds the terminal terms that read a free duration (see [`Layout::node_vars`]).
fn node_keep(ph: &crate::problem::Phase, i: usize, nn: usize) -> Option<Option<Vec<usize>>> {
    let mut terms: Vec<Option<&[usize]>> = ph
        .constraints
        .iter()
        .filter(|c| constraint_nodes(ph, c).contains(&i))
        .filter(|c| !c.f.linear())
        .map(|c| c.f.inputs())
        .collect();
    terms.extend(
        ph.terminal
            .iter()
            .filter(|t| terminal_node(ph, t.reads_duration) == i)
            .map(|t| t.f.inputs()),
    );
    if terms.is_empty() {
        return None;
    }
    let mut used = vec![false; nn];
    for ins in terms {
        let Some(ins) = ins else {
            return Some(None);
        };
        for &j in ins {
            used[j] = true;
        }
    }
    if used.iter().all(|&u| u) {
        return Some(None);
    }
    Some(Some((0..nn).filter(|&j| used[j]).collect()))
}

/// The node of a terminal term: `N`, or `N + 1` for a term that reads a free duration.
pub(crate) fn terminal_node(ph: &crate::problem::Phase, reads_duration: bool) -> usize {
    ph.intervals + usize::from(reads_duration)
}

/// The nodes where a constraint term applies.
pub(crate) fn constraint_nodes(
    ph: &crate::problem::Phase,
    c: &crate::problem::ConstraintTerm,
) -> std::ops::RangeInclusive<usize> {
    match c.placement {
        Placement::Path => 0..=ph.intervals,
        Placement::Initial => 0..=0,
        Placement::Terminal => {
            let n = terminal_node(ph, c.reads_duration);
            n..=n
        }
    }
}

/// The transcribed NLP of a [`Problem`]: variable layout, constraint rows and cones, fixed sparsity
/// patterns. Immutable once built, apart from the fixed initial state (which real-time iterations
/// update through [`Transcription::set_initial_state`]).
#[derive(Debug, Clone)]
pub struct Transcription {
    pub(crate) problem: Problem,
    pub(crate) layout: Layout,
    pub(crate) blocks: Vec<Block>,
    pub(crate) groups: Vec<String>,
    pub(crate) m: usize,
    pub(crate) cones: Vec<Cone>,
    pub(crate) jac: CscPattern,
    /// Number of Jacobian triplets (the dense parts evaluated in full, then the constant entries).
    pub(crate) jtrip_len: usize,
    /// `(triplet, value slot)` for every triplet in the pattern (duplicates add up).
    pub(crate) jac_scatter: Vec<(usize, usize)>,
    pub(crate) hess: CscPattern,
    pub(crate) hblocks: Vec<HessBlock>,
    pub(crate) hblock_len: usize,
    pub(crate) x0: Vec<f64>,
    pub(crate) node_hblock: Vec<Vec<Option<usize>>>,
    pub(crate) interval_hblock: Vec<Vec<usize>>,
    /// Per phase: the interval's leading local variables that can have nonzero sensitivities (all
    /// of them unless trailing controls are read by no dynamics and no running term, as the point
    /// forces of a force-controlled locomotion OCP). The interval passes work on these columns only;
    /// the others keep the zeros they were allocated with.
    pub(crate) interval_active: Vec<usize>,
    pub(crate) transition_hblock: Vec<Option<usize>>,
    pub(crate) gap_index: Vec<Vec<usize>>,
}

/// Upper bounds of a transcription's sizes, counted from the problem alone (no allocation), in
/// `u128` so that no product overflows: constraint rows, and the stored Jacobian and Hessian entries
/// (the dense block storage of every interval, and of every node as if each had a Hessian block).
fn size_bounds(problem: &Problem) -> (u128, u128) {
    let np = problem.np();
    let (mut rows, mut entries) = (0u128, 0u128);
    for (k, ph) in problem.phases.iter().enumerate() {
        let (n, nx, nu) = (ph.intervals, ph.nx, ph.nu);
        let nodes = n as u128 + 1;
        let pwl = ph.controls == crate::ControlParametrization::PiecewiseLinear;
        let interval_vars = nx + nu * (1 + usize::from(pwl)) + 1 + np;
        let node_vars = nx + nu + np + 1;
        // Continuity rows: one dense block over the interval's variables, plus -I on x_{i+1}.
        rows += mul(n, nx);
        entries += mul(n, nx) * (interval_vars as u128 + 1);
        if k > 0 {
            rows += nx as u128;
            entries += mul(nx, node_vars + 2);
        }
        for c in &ph.constraints {
            let count = match c.placement {
                Placement::Path => nodes,
                _ => 1,
            };
            rows += count * c.cone.dim() as u128;
            entries += count * mul(c.cone.dim(), node_vars);
        }
        let bound_rows = 2 * (nodes * nx as u128 + ph.control_nodes() as u128 * nu as u128) + 2;
        rows += bound_rows;
        entries += bound_rows;
        // Hessian blocks: every interval, every node, a mapped transition.
        entries += n as u128 * mul(interval_vars, interval_vars);
        entries += (nodes + 2) * mul(node_vars, node_vars);
    }
    rows += 2 * np as u128
        + problem
            .initial_state
            .as_ref()
            .map_or(0, |x| x.len() as u128);
    entries += rows + 2 * np as u128;
    (rows, entries)
}

impl Transcription {
    /// Transcribes a problem: layout, rows, cones and both sparsity patterns, computed once.
    ///
    /// # Panics
    /// When the transcription would exceed the problem's [`ProblemLimits`] (see [`Self::try_new`],
    /// which returns that as an error instead).
    pub fn new(problem: &Problem) -> Self {
        match Self::try_new(problem) {
            Ok(tr) => tr,
            Err(e) => panic!("Transcription::new: {e}"),
        }
    }

    /// [`Self::new`], after checking the transcription's sizes (rows, Jacobian and Hessian entries)
    /// against the problem's [`ProblemLimits`] before anything of that size is allocated.
    ///
    /// # Errors
    /// [`crate::OcpError::TooLarge`] naming the quantity and the limit.
    pub fn try_new(problem: &Problem) -> crate::Result<Self> {
        let limits = problem.limits();
        let (rows, entries) = size_bounds(problem);
        ProblemLimits::check("constraint rows", rows, limits.max_rows, "max_rows")?;
        ProblemLimits::check(
            "Jacobian and Hessian entries (upper bound)",
            entries,
            limits.max_entries,
            "max_entries",
        )?;
        Ok(Self::build(problem))
    }

    fn build(problem: &Problem) -> Self {
        let layout = Layout::new(problem);
        // Per phase: the interval variables the continuity rows and interval Hessian blocks keep.
        let interval_keeps: Vec<Option<Vec<usize>>> = problem
            .phases
            .iter()
            .zip(&layout.phases)
            .map(|(ph, lay)| interval_keep(ph, lay, layout.np))
            .collect();
        let interval_active: Vec<usize> = interval_keeps
            .iter()
            .zip(&layout.phases)
            .map(|(keep, lay)| {
                let full = lay.nx
                    + lay.nu * (1 + usize::from(lay.piecewise_linear()))
                    + usize::from(lay.duration.is_some())
                    + layout.np;
                keep.as_ref()
                    .and_then(|k| k.last())
                    .map_or(full, |&last| last + 1)
            })
            .collect();
        let mut groups: Vec<String> = Vec::new();
        let mut group_of = |name: String| -> usize {
            if let Some(g) = groups.iter().position(|n| *n == name) {
                g
            } else {
                groups.push(name);
                groups.len() - 1
            }
        };
        let mut blocks: Vec<Block> = Vec::new();
        let mut vars = Vec::new();
        let push = |blocks: &mut Vec<Block>, kind, rows, cone, group, vars: Vec<usize>, linear| {
            blocks.push(Block {
                kind,
                row0: 0,
                rows,
                cone,
                group,
                vars,
                keep: None,
                linear,
                slot: 0,
            })
        };
        let fixed_x0 = problem.initial_state.is_some();
        // Box bounds as rows: equal bounds become one zero-cone row; infinite sides give no row.
        let bound = |blocks: &mut Vec<Block>, g: usize, var: usize, lo: f64, hi: f64| {
            if lo == hi {
                push(
                    blocks,
                    BlockKind::Bound {
                        var,
                        sign: 1.0,
                        value: lo,
                    },
                    1,
                    Cone::Zero(1),
                    g,
                    Vec::new(),
                    vec![(0, var, 1.0)],
                );
                return;
            }
            if lo.is_finite() {
                push(
                    blocks,
                    BlockKind::Bound {
                        var,
                        sign: 1.0,
                        value: lo,
                    },
                    1,
                    Cone::Nonnegative(1),
                    g,
                    Vec::new(),
                    vec![(0, var, 1.0)],
                );
            }
            if hi.is_finite() {
                push(
                    blocks,
                    BlockKind::Bound {
                        var,
                        sign: -1.0,
                        value: hi,
                    },
                    1,
                    Cone::Nonnegative(1),
                    g,
                    Vec::new(),
                    vec![(0, var, -1.0)],
                );
            }
        };
        for (k, ph) in problem.phases.iter().enumerate() {
            let lay = &layout.phases[k];
            let g = group_of(format!("dynamics continuity (phase {k} '{}')", ph.name));
            let keep = &interval_keeps[k];
            for i in 0..ph.intervals {
                layout.interval_vars(k, i, &mut vars);
                let next = lay.state(i + 1);
                let linear = (0..ph.nx).map(|j| (j, next + j, -1.0)).collect();
                push(
                    &mut blocks,
                    BlockKind::Gap { k, i },
                    ph.nx,
                    Cone::Zero(ph.nx),
                    g,
                    vars.clone(),
                    linear,
                );
                if let Some(b) = blocks.last_mut() {
                    b.keep.clone_from(keep);
                }
            }
            if k > 0 {
                let g = group_of(format!("transition into phase {k} '{}'", ph.name));
                let prev = &layout.phases[k - 1];
                let first = lay.state(0);
                let mut linear: Vec<(usize, usize, f64)> =
                    (0..ph.nx).map(|j| (j, first + j, -1.0)).collect();
                if ph.transition.is_some() {
                    layout.node_vars(k - 1, prev.intervals, &mut vars);
                    push(
                        &mut blocks,
                        BlockKind::Transition { k, map: true },
                        ph.nx,
                        Cone::Zero(ph.nx),
                        g,
                        vars.clone(),
                        linear,
                    );
                } else {
                    let last = prev.state(prev.intervals);
                    linear.extend((0..ph.nx).map(|j| (j, last + j, 1.0)));
                    push(
                        &mut blocks,
                        BlockKind::Transition { k, map: false },
                        ph.nx,
                        Cone::Zero(ph.nx),
                        g,
                        Vec::new(),
                        linear,
                    );
                }
            }
            for (t, c) in ph.constraints.iter().enumerate() {
                let g = group_of(format!("constraint '{}' (phase {k} '{}')", c.name, ph.name));
                for i in constraint_nodes(ph, c) {
                    layout.node_vars(k, i, &mut vars);
                    // Declared inputs are a sparsity contract: the Jacobian pattern keeps only their
                    // columns, which keeps the QP's cone rows as sparse as the physics.
                    let cols = match c.f.inputs() {
                        Some(idx) => idx.iter().map(|&j| vars[j]).collect(),
                        None => vars.clone(),
                    };
                    push(
                        &mut blocks,
                        BlockKind::Node { k, i, term: t },
                        c.cone.dim(),
                        c.cone,
                        g,
                        cols,
                        Vec::new(),
                    );
                }
            }
            // Box bounds, skipping nodes already pinned by an equality (fixed x0, identity transition):
            // duplicated active rows would make the QP degenerate.
            if let Some((lo, hi)) = &ph.state_bounds {
                let g = group_of(format!("state bounds (phase {k} '{}')", ph.name));
                let pinned = (k == 0 && fixed_x0) || (k > 0 && ph.transition.is_none());
                for i in usize::from(pinned)..=ph.intervals {
                    for j in 0..ph.nx {
                        if i == ph.intervals && ph.final_bound_exempt.contains(&j) {
                            continue; // pinned to this bound by a terminal equality
                        }
                        bound(&mut blocks, g, lay.state(i) + j, lo[j], hi[j]);
                    }
                }
            }
            if let Some((lo, hi)) = &ph.control_bounds {
                let g = group_of(format!("control bounds (phase {k} '{}')", ph.name));
                for i in 0..lay.control_nodes {
                    for j in 0..ph.nu {
                        bound(&mut blocks, g, lay.control(i) + j, lo[j], hi[j]);
                    }
                }
            }
            if let (Some(v), crate::problem::Duration::Free { lower, upper, .. }) =
                (lay.duration, ph.duration)
            {
                let g = group_of(format!("duration bounds (phase {k} '{}')", ph.name));
                bound(&mut blocks, g, v, lower, upper);
            }
        }
        for j in 0..layout.np {
            let g = group_of("parameter bounds".to_string());
            let (lo, hi) = (problem.params.lower[j], problem.params.upper[j]);
            bound(&mut blocks, g, layout.parameters + j, lo, hi);
        }
        if let Some(x0) = &problem.initial_state {
            let g = group_of("initial state".to_string());
            let first = layout.phases[0].state(0);
            let linear = (0..x0.len()).map(|j| (j, first + j, 1.0)).collect();
            push(
                &mut blocks,
                BlockKind::InitialState,
                x0.len(),
                Cone::Zero(x0.len()),
                g,
                Vec::new(),
                linear,
            );
        }
        // Rows ordered by cone kind (stable: stage order is kept inside each kind).
        blocks.sort_by_key(|b| b.cone.rank());
        let mut row = 0;
        let mut slot = 0;
        let mut entries = Vec::new();
        let mut triplets = Vec::new();
        for b in &mut blocks {
            b.row0 = row;
            b.slot = slot;
            let nv = b.vars.len();
            for r in 0..b.rows {
                match &b.keep {
                    None => {
                        for (q, &c) in b.vars.iter().enumerate() {
                            entries.push((row + r, c));
                            triplets.push(slot + r * nv + q);
                        }
                    }
                    Some(keep) => {
                        for &q in keep {
                            entries.push((row + r, b.vars[q]));
                            triplets.push(slot + r * nv + q);
                        }
                    }
                }
            }
            let base = slot + b.rows * nv;
            for (t, &(r, c, _)) in b.linear.iter().enumerate() {
                entries.push((row + r, c));
                triplets.push(base + t);
            }
            slot += b.rows * nv + b.linear.len();
            row += b.rows;
        }
        let m = row;
        let jtrip_len = slot;
        let (jac, jac_map) = CscPattern::from_entries(m, layout.n, &entries);
        let jac_scatter: Vec<(usize, usize)> = triplets.into_iter().zip(jac_map).collect();
        let mut cones: Vec<Cone> = Vec::new();
        for b in &blocks {
            match (cones.last_mut(), b.cone) {
                (Some(Cone::Zero(n)), Cone::Zero(d)) => *n += d,
                (Some(Cone::Nonnegative(n)), Cone::Nonnegative(d)) => *n += d,
                (_, c) => cones.push(c),
            }
        }
        // Hessian blocks: every interval; every node holding a cost or constraint term; mapped transitions.
        let mut hblocks = Vec::new();
        let mut offset = 0;
        let mut interval_hblock = Vec::new();
        let mut node_hblock = Vec::new();
        let mut transition_hblock = vec![None; problem.phases.len()];
        let mut add = |hblocks: &mut Vec<HessBlock>,
                       vars: &[usize],
                       keep: Option<Vec<usize>>,
                       active: Option<usize>| {
            let full = vars.len();
            hblocks.push(HessBlock {
                active: active.unwrap_or(full),
                vars: keep
                    .as_ref()
                    .map_or_else(|| vars.to_vec(), |q| q.iter().map(|&a| vars[a]).collect()),
                full,
                keep,
                offset,
                slots: Vec::new(),
            });
            offset += full * full;
            hblocks.len() - 1
        };
        for (k, ph) in problem.phases.iter().enumerate() {
            let keep = &interval_keeps[k];
            let mut iv = Vec::new();
            for i in 0..ph.intervals {
                layout.interval_vars(k, i, &mut vars);
                iv.push(add(
                    &mut hblocks,
                    &vars,
                    keep.clone(),
                    Some(interval_active[k]),
                ));
            }
            interval_hblock.push(iv);
            let mut nv = vec![None; ph.intervals + 2];
            for (i, slot) in nv.iter_mut().enumerate() {
                layout.node_vars(k, i, &mut vars);
                if let Some(keep) = node_keep(ph, i, vars.len()) {
                    *slot = Some(add(&mut hblocks, &vars, keep, None));
                }
            }
            node_hblock.push(nv);
            if k > 0 && ph.transition.is_some() {
                layout.node_vars(k - 1, layout.phases[k - 1].intervals, &mut vars);
                transition_hblock[k] = Some(add(&mut hblocks, &vars, None, None));
            }
        }
        let mut hentries = Vec::new();
        for hb in &hblocks {
            let n = hb.vars.len();
            for a in 0..n {
                for b in a..n {
                    let (r, c) = (hb.vars[a], hb.vars[b]);
                    hentries.push((r.min(c), r.max(c)));
                }
            }
        }
        // The full diagonal is always in the pattern: regularization shifts need it.
        hentries.extend((0..layout.n).map(|j| (j, j)));
        let (hess, hmap) = CscPattern::from_entries(layout.n, layout.n, &hentries);
        let mut t = 0;
        for hb in &mut hblocks {
            let n = hb.vars.len();
            hb.slots = hmap[t..t + n * (n + 1) / 2].to_vec();
            t += n * (n + 1) / 2;
        }
        let x0 = problem.initial_state.clone().unwrap_or_default();
        let mut gap_index: Vec<Vec<usize>> = problem
            .phases
            .iter()
            .map(|p| vec![0; p.intervals])
            .collect();
        for (bi, b) in blocks.iter().enumerate() {
            if let BlockKind::Gap { k, i } = b.kind {
                gap_index[k][i] = bi;
            }
        }
        Self {
            problem: problem.clone(),
            layout,
            blocks,
            groups,
            m,
            cones,
            jac,
            jtrip_len,
            jac_scatter,
            hess,
            hblocks,
            hblock_len: offset,
            x0,
            node_hblock,
            interval_hblock,
            interval_active,
            transition_hblock,
            gap_index,
        }
    }

    /// Shooting intervals over all phases.
    pub(crate) fn interval_count(&self) -> usize {
        self.problem.phases.iter().map(|p| p.intervals).sum()
    }

    /// The transcribed problem.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }
    /// The variable layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.layout.n
    }
    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.m
    }
    /// The cones of the constraint rows, in row order (consecutive zero/nonnegative cones merged).
    pub fn cones(&self) -> &[Cone] {
        &self.cones
    }
    /// The pattern of the constraint Jacobian (`m x n`).
    pub fn jacobian_pattern(&self) -> &CscPattern {
        &self.jac
    }
    /// The pattern of the upper triangle of the Hessian of the Lagrangian (`n x n`).
    pub fn hessian_pattern(&self) -> &CscPattern {
        &self.hess
    }
    /// Names of the constraint groups (dynamics continuity, each constraint term, bounds...).
    pub fn group_names(&self) -> &[String] {
        &self.groups
    }
    /// For every constraint row, the index of its group in [`Transcription::group_names`].
    pub fn row_groups(&self) -> Vec<usize> {
        let mut g = vec![0; self.m];
        for b in &self.blocks {
            g[b.row0..b.row0 + b.rows].fill(b.group);
        }
        g
    }
    /// Every row block in row order: its rows, cone, group and (where it has one) phase and node.
    pub fn row_blocks(&self) -> Vec<RowBlock> {
        self.blocks
            .iter()
            .map(|b| {
                let (phase, node) = match b.kind {
                    BlockKind::Gap { k, i } => (Some(k), Some(i)),
                    BlockKind::Node { k, i, .. } => {
                        (Some(k), Some(i.min(self.layout.phases[k].intervals)))
                    }
                    BlockKind::Transition { k, .. } => (Some(k), Some(0)),
                    BlockKind::InitialState | BlockKind::Bound { .. } => (None, None),
                };
                RowBlock {
                    first_row: b.row0,
                    rows: b.rows,
                    cone: b.cone,
                    group: self.groups[b.group].clone(),
                    phase,
                    node,
                }
            })
            .collect()
    }

    /// The cone of every row block as `(first row, cone)`, unmerged, in row order.
    pub fn row_cones(&self) -> Vec<(usize, Cone)> {
        self.blocks.iter().map(|b| (b.row0, b.cone)).collect()
    }

    /// The current fixed initial state (empty when the initial state is free).
    pub fn initial_state(&self) -> &[f64] {
        &self.x0
    }

    /// Changes the fixed initial state (for receding-horizon and real-time iterations).
    ///
    /// # Errors
    /// When the problem has no fixed initial state or the vector has the wrong size or is not finite.
    pub fn set_initial_state(&mut self, x0: &[f64]) -> crate::Result<()> {
        if self.problem.initial_state.is_none() {
            return Err(crate::OcpError::Structure(
                "set_initial_state on a problem whose initial state is free".into(),
            ));
        }
        crate::error::check_vector("initial state", x0, self.x0.len())?;
        self.x0.copy_from_slice(x0);
        Ok(())
    }

    /// Packs a guess into a decision vector.
    ///
    /// # Errors
    /// When the guess does not match the problem (see [`crate::Guess::validate`]).
    pub fn pack(&self, guess: &crate::Guess) -> crate::Result<Vec<f64>> {
        guess.validate(&self.problem)?;
        let mut z = vec![0.0; self.layout.n];
        for (k, (g, lay)) in guess.phases.iter().zip(&self.layout.phases).enumerate() {
            if let Some(v) = lay.duration {
                z[v] = g.duration;
            }
            for (i, x) in g.states.iter().enumerate() {
                z[lay.state(i)..lay.state(i) + lay.nx].copy_from_slice(x);
            }
            for (i, u) in g.controls.iter().enumerate() {
                z[lay.control(i)..lay.control(i) + lay.nu].copy_from_slice(u);
            }
            let _ = k;
        }
        z[self.layout.parameters..].copy_from_slice(&guess.parameters);
        Ok(z)
    }

    /// Unpacks a decision vector into per-phase states, controls, durations and parameters.
    pub fn unpack(&self, z: &[f64]) -> crate::Guess {
        let phases = self
            .layout
            .phases
            .iter()
            .zip(&self.problem.phases)
            .map(|(lay, ph)| crate::PhaseGuess {
                states: (0..=lay.intervals)
                    .map(|i| z[lay.state(i)..lay.state(i) + lay.nx].to_vec())
                    .collect(),
                controls: (0..lay.control_nodes)
                    .map(|i| z[lay.control(i)..lay.control(i) + lay.nu].to_vec())
                    .collect(),
                duration: lay.duration.map_or(ph.duration.initial(), |v| z[v]),
            })
            .collect();
        crate::Guess {
            phases,
            parameters: z[self.layout.parameters..].to_vec(),
        }
    }

    /// Duration of phase `k` at the point `z`.
    pub fn phase_duration(&self, k: usize, z: &[f64]) -> f64 {
        self.layout.phases[k]
            .duration
            .map_or(self.problem.phases[k].duration.initial(), |v| z[v])
    }

    /// Whether any cost term is of the given form (used to pick defaults).
    pub fn has_general_costs(&self) -> bool {
        self.problem.phases.iter().any(|p| {
            p.running
                .iter()
                .chain(&p.terminal)
                .any(|t| matches!(t.form, CostForm::General))
        })
    }
}
