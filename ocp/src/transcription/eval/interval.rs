//! The interval passes. Each integrates one shooting interval by RK4 in a scalar of its own and does
//! its own work at every stage point; [`integrate`] is the one driver they share:
//! - values (`f64`): the running cost and the continuity rows;
//! - first order (vector duals, one pass per chunk of [`W1`] local directions): the running cost's
//!   gradient, the continuity Jacobian, the least-squares residuals' Jacobians and the stage points of
//!   the Gauss-Newton block ([`FirstOrder`] holds what it writes, shared with the analytic pass of
//!   `analytic.rs`);
//! - second order (hyper-duals, one pass per pair of [`W2`] chunks): the interval's exact Hessian block.
use std::ops::Range;

use super::super::{Block, HessianMode, PhaseLayout, Transcription};
use super::node::{input_at, node_hessian};
use super::{Bufs, Slot, StageCache, Workspace, in_chunk, nonfinite};
use crate::Scalar;
use crate::autodiff::{D1, D2, Eval, FunctionObject, W1, W2, eps1_into, eps12, seed1, seed2};
use crate::error::{OcpError, Result};
use crate::integrators::{Rk4Scratch, integrate_interval};
use crate::problem::{CostForm, Phase};
use num_dual::DualNum;

/// One shooting interval as the passes see it: the phase, its layout, the interval's duration and
/// continuity rows, and the local positions of `u1`, `T` and `p` in the interval's variables
/// (`x, u0, (u1), (T), p`).
pub(super) struct IntervalAt<'a> {
    pub(super) ph: &'a Phase,
    pub(super) lay: &'a PhaseLayout,
    /// Phase and interval.
    pub(super) k: usize,
    pub(super) i: usize,
    pub(super) nx: usize,
    pub(super) nu: usize,
    pub(super) np: usize,
    pub(super) pwl: bool,
    /// The phase duration (its variable's value when free).
    pub(super) t_val: f64,
    /// `1 / intervals`.
    pub(super) inv_n: f64,
    /// The continuity block.
    pub(super) gb: &'a Block,
    pub(super) iu1: usize,
    pub(super) it: usize,
    pub(super) ip: usize,
}

impl IntervalAt<'_> {
    /// Whether the phase duration is a decision variable (the local direction `it`).
    pub(super) fn free(&self) -> bool {
        self.lay.duration.is_some()
    }

    /// The error for a non-finite `term` in this interval.
    pub(super) fn nonfinite(&self, tr: &Transcription, term: &str) -> OcpError {
        nonfinite(tr, self.k, format!("interval {}", self.i), term)
    }
}

/// Integrates the interval of `at` in scalar `D`: the local variable `j` (at `z[vars[j]]`) enters as
/// `seed(j, value)`, the step is `dt`, and `stage(x_s, u_s, p, out, w_s)` runs at every stage point
/// with its RK4 quadrature weight (`out` is scratch for a term's values). The interval's end state is
/// left in `b.x[..nx]`.
#[allow(clippy::too_many_arguments)]
fn integrate<D: Scalar>(
    at: &IntervalAt<'_>,
    z: &[f64],
    vars: &[usize],
    dt: D,
    b: &mut Bufs<D>,
    s: &mut Rk4Scratch<D>,
    seed: impl Fn(usize, f64) -> D,
    mut stage: impl FnMut(&[D], &[D], &[D], &mut [D], D),
) where
    dyn FunctionObject: Eval<D>,
{
    let (nx, nu, np) = (at.nx, at.nu, at.np);
    let Bufs { x, u0, u1, p, out } = b;
    for j in 0..nx {
        x[j] = seed(j, z[vars[j]]);
    }
    for j in 0..nu {
        u0[j] = seed(nx + j, z[vars[nx + j]]);
        if at.pwl {
            u1[j] = seed(at.iu1 + j, z[vars[at.iu1 + j]]);
        }
    }
    for j in 0..np {
        p[j] = seed(at.ip + j, z[vars[at.ip + j]]);
    }
    let (p, dynf) = (&p[..np], &*at.ph.dynamics);
    let mut rhs = |x: &[D], u: &[D], o: &mut [D]| Eval::<D>::eval(dynf, x, u, p, o);
    integrate_interval(
        &mut rhs,
        &mut x[..nx],
        &u0[..nu],
        at.pwl.then_some(&u1[..nu]),
        dt,
        at.ph.substeps,
        s,
        |xs, us, w| stage(xs, us, p, out, w),
    );
}

/// What the first-order passes (vector duals here, analytic Jacobians in `analytic.rs`) write for
/// one interval, and the bookkeeping they share. Sensitivities span the interval's active columns
/// (`Transcription::interval_active`, `nact`); the continuity rows are stored `nloc` wide.
pub(super) struct FirstOrder<'a> {
    pub(super) nact: usize,
    pub(super) nloc: usize,
    /// `nx + nu + np`: the width of a stage point.
    pub(super) nn: usize,
    /// Least-squares residual rows per stage point.
    pub(super) nr: usize,
    objective: &'a mut f64,
    constraints: &'a mut [f64],
    jtrip: &'a mut [f64],
    ls_r: &'a mut [f64],
    ls_j: &'a mut [f64],
    st_pt: &'a mut [f64],
    st_w: &'a mut [f64],
    st_s: &'a mut [f64],
    /// The running cost's gradient over the local variables.
    pub(super) gloc: &'a mut [f64],
}

/// The scratch of the first-order passes, beside [`FirstOrder`].
pub(super) struct FirstOrderScratch<'a> {
    pub(super) b1: &'a mut Bufs<D1>,
    pub(super) s1: &'a mut Rk4Scratch<D1>,
    pub(super) real: &'a mut super::Real,
    pub(super) cache: &'a mut StageCache,
    pub(super) vars: &'a [usize],
}

impl Workspace {
    /// Splits the workspace into what a first-order pass writes and its scratch.
    fn first_order(
        &mut self,
        nact: usize,
        nn: usize,
        nr: usize,
    ) -> (FirstOrder<'_>, FirstOrderScratch<'_>) {
        let nloc = self.vars.len();
        (
            FirstOrder {
                nact,
                nloc,
                nn,
                nr,
                objective: &mut self.objective,
                constraints: &mut self.constraints,
                jtrip: &mut self.jtrip,
                ls_r: &mut self.ls_r,
                ls_j: &mut self.ls_j,
                st_pt: &mut self.st_pt,
                st_w: &mut self.st_w,
                st_s: &mut self.st_s,
                gloc: &mut self.gloc,
            },
            FirstOrderScratch {
                b1: &mut self.b1,
                s1: &mut self.s1,
                real: &mut self.real,
                cache: &mut self.cache,
                vars: &self.vars,
            },
        )
    }
}

impl FirstOrder<'_> {
    /// Least-squares residual `row` at stage point `sidx`, weight `weight`: its value and its Jacobian
    /// over the active columns `cols`, to be written; `None` (both written as zeros) for a zero
    /// weight.
    pub(super) fn ls_row(
        &mut self,
        sidx: usize,
        row: usize,
        weight: f64,
        cols: Range<usize>,
    ) -> Option<(&mut f64, &mut [f64])> {
        let ri = sidx * self.nr + row;
        let jr = &mut self.ls_j[ri * self.nact + cols.start..ri * self.nact + cols.end];
        if weight == 0.0 {
            self.ls_r[ri] = 0.0;
            jr.fill(0.0);
            return None;
        }
        Some((&mut self.ls_r[ri], jr))
    }

    /// Records stage point `sidx` of the Gauss-Newton block (its quadrature weight `w` and the point
    /// `[x, u, p]`); returns its sensitivity (`nn x nact`, row-major), to be written.
    pub(super) fn stage_point(
        &mut self,
        sidx: usize,
        w: f64,
        point: impl IntoIterator<Item = f64>,
    ) -> &mut [f64] {
        let nn = self.nn;
        self.st_w[sidx] = w;
        for (o, v) in self.st_pt[sidx * nn..(sidx + 1) * nn].iter_mut().zip(point) {
            *o = v;
        }
        &mut self.st_s[sidx * nn * self.nact..(sidx + 1) * nn * self.nact]
    }

    /// Adds the interval's running cost `acc` to the objective.
    pub(super) fn add_cost(
        &mut self,
        tr: &Transcription,
        at: &IntervalAt<'_>,
        acc: f64,
    ) -> Result<()> {
        if !acc.is_finite() {
            return Err(at.nonfinite(tr, "running cost"));
        }
        *self.objective += acc;
        Ok(())
    }

    /// Continuity row `j`: `x_end - x_{i+1}`.
    pub(super) fn gap(
        &mut self,
        tr: &Transcription,
        at: &IntervalAt<'_>,
        z: &[f64],
        j: usize,
        x_end: f64,
    ) -> Result<()> {
        if !x_end.is_finite() {
            return Err(at.nonfinite(tr, "dynamics"));
        }
        self.constraints[at.gb.row0 + j] = x_end - z[at.lay.state(at.i + 1) + j];
        Ok(())
    }

    /// Continuity row `j`'s Jacobian over the active columns `cols`, written by `fill` and checked.
    pub(super) fn gap_jacobian(
        &mut self,
        tr: &Transcription,
        at: &IntervalAt<'_>,
        j: usize,
        cols: Range<usize>,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<()> {
        let at_row = at.gb.slot + j * self.nloc;
        let dst = &mut self.jtrip[at_row + cols.start..at_row + cols.end];
        fill(dst);
        if dst.iter().any(|v| !v.is_finite()) {
            return Err(at.nonfinite(tr, "dynamics derivative"));
        }
        Ok(())
    }
}

/// Adds `Sᵀ T` to the Hessian block `h` (`nloc` wide) for one row `a` of a stage point's curvature,
/// with `T = Σ_c w h_ac S_c` over its nonzero entries `(c, h_ac)`; `S` is the stage sensitivity
/// (`nact` wide) and `trow` scratch. The rows of `S` and the zeros skipped keep the work to the
/// entries that are there.
#[allow(clippy::too_many_arguments)]
fn add_curvature_row(
    h: &mut [f64],
    nloc: usize,
    nact: usize,
    sm: &[f64],
    w: f64,
    a: usize,
    entries: impl Iterator<Item = (usize, f64)>,
    trow: &mut [f64],
) {
    trow.fill(0.0);
    for (c, hv) in entries {
        if hv != 0.0 {
            let hw = w * hv;
            for (t, sv) in trow.iter_mut().zip(&sm[c * nact..(c + 1) * nact]) {
                *t += hw * sv;
            }
        }
    }
    for (c, &sac) in sm[a * nact..(a + 1) * nact].iter().enumerate() {
        if sac != 0.0 {
            for (hv, t) in h[c * nloc..c * nloc + nact].iter_mut().zip(trow.iter()) {
                *hv += sac * t;
            }
        }
    }
}

impl Transcription {
    /// The duration of phase `k` at `z` and its interval length.
    fn interval_seeds(&self, k: usize, z: &[f64]) -> (f64, f64) {
        let lay = &self.layout.phases[k];
        let t = lay
            .duration
            .map_or(self.problem.phases[k].duration.initial(), |v| z[v]);
        (t, t / lay.intervals as f64)
    }

    /// See [`IntervalAt`].
    pub(super) fn interval_at(&self, k: usize, i: usize, z: &[f64]) -> IntervalAt<'_> {
        let ph = &self.problem.phases[k];
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let pwl = lay.piecewise_linear();
        let iu1 = nx + nu;
        let it = iu1 + if pwl { nu } else { 0 };
        IntervalAt {
            ph,
            lay,
            k,
            i,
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

    /// The values pass: the running cost and the continuity rows of interval `i` of phase `k`.
    pub(super) fn interval_values(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        ws: &mut Workspace,
    ) -> Result<()> {
        let at = self.interval_at(k, i, z);
        let (_, dt) = self.interval_seeds(k, z);
        self.layout.interval_vars(k, i, &mut ws.vars);
        let mut acc = 0.0;
        integrate(
            &at,
            z,
            &ws.vars,
            dt,
            &mut ws.b64,
            &mut ws.s64,
            |_, v| v,
            |xs, us, p, out, w| {
                for t in &at.ph.running {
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
            return Err(at.nonfinite(self, "running cost"));
        }
        ws.objective += acc;
        let next = at.lay.state(i + 1);
        for (j, &xj) in ws.b64.x[..at.nx].iter().enumerate() {
            if !xj.is_finite() {
                return Err(at.nonfinite(self, "dynamics"));
            }
            ws.constraints[at.gb.row0 + j] = xj - z[next + j];
        }
        Ok(())
    }

    /// The first-order pass of interval `i` of phase `k` (analytic where every piece allows, else by
    /// dual numbers), then what both give the same way: the least-squares terms' value, gradient and
    /// (in the Gauss-Newton and mixed modes) their Gauss-Newton block, the gradient scattered, and with
    /// `ggn` the generalized Gauss-Newton block of the general running terms.
    pub(super) fn interval_first(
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
        let at = self.interval_at(k, i, z);
        ws.gloc[..nloc].fill(0.0);
        // The plain-f64 sensitivity pass when every piece has analytic derivatives, else the duals.
        let analytic = ws.analytic && {
            let (mut out, scratch) = ws.first_order(nact, nn, nr);
            self.interval_real(&at, z, &mut out, scratch, ggn)?
        };
        if analytic {
            ws.analytic_count += 1;
        } else {
            // An analytic pass given up part-way (a later term without derivatives) may have added
            // the earlier terms' gradients already.
            ws.gloc[..nloc].fill(0.0);
            let (mut out, scratch) = ws.first_order(nact, nn, nr);
            self.interval_dual(&at, z, &mut out, scratch, ggn)?;
        }
        let hb = &self.hblocks[self.interval_hblock[k][i]];
        let n_stages = 4 * ph.substeps;
        self.least_squares_terms(&at, ws, hb.offset, n_stages * nr, gn_ls)?;
        for a in 0..nact {
            ws.gradient[ws.vars[a]] += ws.gloc[a];
        }
        if ggn {
            self.generalized_gauss_newton(&at, ws, hb.offset, n_stages);
        }
        Ok(())
    }

    /// The least-squares running terms from their `rows` weighted residuals `R` and Jacobians: value
    /// `Σ R²`, gradient `2 Σ R ∇R` and, with `gn`, the Gauss-Newton block `2 Σ ∇Rᵀ ∇R` at `offset`.
    fn least_squares_terms(
        &self,
        at: &IntervalAt<'_>,
        ws: &mut Workspace,
        offset: usize,
        rows: usize,
        gn: bool,
    ) -> Result<()> {
        let (nloc, nact) = (ws.vars.len(), self.interval_active[at.k]);
        let h = &mut ws.hblk[offset..offset + nloc * nloc];
        for s in 0..rows {
            let r = ws.ls_r[s];
            let jr = &ws.ls_j[s * nact..(s + 1) * nact];
            ws.objective += r * r;
            for a in 0..nact {
                ws.gloc[a] += 2.0 * r * jr[a];
            }
            if gn {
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
        if gn && rows > 0 {
            for a in 0..nact {
                for b in 0..a {
                    h[a * nloc + b] = h[b * nloc + a];
                }
            }
        }
        if !ws.objective.is_finite() {
            return Err(at.nonfinite(self, "least-squares running cost"));
        }
        Ok(())
    }

    /// The generalized Gauss-Newton block of the general running terms, `Σ w Sᵀ ∇²l S` over the
    /// stage points recorded by the first-order pass, into the Hessian block at `offset`: from the
    /// analytic Hessians cached at each stage point where the term has them, else by hyper-duals.
    fn generalized_gauss_newton(
        &self,
        at: &IntervalAt<'_>,
        ws: &mut Workspace,
        offset: usize,
        n_stages: usize,
    ) {
        let (nx, nu) = (at.nx, at.nu);
        let nn = nx + nu + at.np;
        let (nloc, nact) = (ws.vars.len(), self.interval_active[at.k]);
        let Workspace {
            hblk,
            st_pt,
            st_w,
            st_s,
            cache,
            nhess,
            b2,
            ggn_t: tmat,
            ..
        } = ws;
        let h = &mut hblk[offset..offset + nloc * nloc];
        for s in 0..n_stages {
            let pt = &st_pt[s * nn..(s + 1) * nn];
            let sm = &st_s[s * nn * nact..(s + 1) * nn * nact];
            let w = st_w[s];
            let mut dense = false;
            let mut slot = cache.start(s);
            for t in at
                .ph
                .running
                .iter()
                .filter(|t| matches!(t.form, CostForm::General))
            {
                let declared = t.f.inputs();
                let na = declared.map_or(nn, <[usize]>::len);
                if cache.ok[slot.term] {
                    // The analytic Hessian stored when the stage was evaluated, over the term's own
                    // inputs (3 for the CoM density): w S_aᵀ H S_a with S_a those rows of S.
                    let hh = &cache.h[slot.h..slot.h + na * na];
                    let act = |i: usize| declared.map_or(i, |v| v[i]);
                    for a in 0..na {
                        let entries = (0..na).map(|c| (act(c), hh[a * na + c]));
                        add_curvature_row(
                            h,
                            nloc,
                            nact,
                            sm,
                            w,
                            act(a),
                            entries,
                            &mut tmat[a * nact..(a + 1) * nact],
                        );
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
            // Dual-number Hessians: w Sᵀ H S in two products over the rows of H that are not zero.
            for a in 0..nn {
                let hrow = &nhess[a * nn..(a + 1) * nn];
                if hrow.iter().all(|v| *v == 0.0) {
                    continue;
                }
                let entries = hrow.iter().copied().enumerate();
                add_curvature_row(
                    h,
                    nloc,
                    nact,
                    sm,
                    w,
                    a,
                    entries,
                    &mut tmat[a * nact..(a + 1) * nact],
                );
            }
        }
    }

    /// First-order sensitivities of the interval with vector duals, one RK4 pass per chunk of [`W1`]
    /// local directions, into `out` (see [`FirstOrder`]).
    fn interval_dual(
        &self,
        at: &IntervalAt<'_>,
        z: &[f64],
        out: &mut FirstOrder<'_>,
        scratch: FirstOrderScratch<'_>,
        ggn: bool,
    ) -> Result<()> {
        let FirstOrderScratch {
            b1,
            s1,
            cache,
            vars,
            ..
        } = scratch;
        let (nact, nn) = (out.nact, out.nn);
        for c0 in (0..nact).step_by(W1) {
            let wq = W1.min(nact - c0);
            let sd = |j: usize| in_chunk(j, c0, W1);
            let dt = if at.free() {
                seed1(at.t_val, sd(at.it)) * at.inv_n
            } else {
                D1::from(at.t_val * at.inv_n)
            };
            let mut acc = D1::from(0.0);
            let mut sidx = 0;
            integrate(
                at,
                z,
                vars,
                dt,
                b1,
                s1,
                |j, v| seed1(v, sd(j)),
                |xs, us, p, vals, w| {
                    let mut row = 0;
                    let mut slot = cache.start(sidx);
                    for t in &at.ph.running {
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
                        Eval::<D1>::eval(&*t.f, xs, us, p, &mut vals[..d]);
                        match &t.form {
                            CostForm::General => acc += w * vals[0],
                            CostForm::LeastSquares { weights } => {
                                for r in 0..d {
                                    if let Some((rv, jr)) =
                                        out.ls_row(sidx, row, weights[r], c0..c0 + wq)
                                    {
                                        let big_r = (w * weights[r]).sqrt() * vals[r];
                                        *rv = big_r.re;
                                        eps1_into(&big_r, jr);
                                    }
                                    row += 1;
                                }
                            }
                        }
                    }
                    if ggn {
                        let point = xs.iter().chain(us).chain(p);
                        let sm = out.stage_point(sidx, w.re, point.clone().map(|v| v.re));
                        for (a, v) in point.enumerate() {
                            eps1_into(v, &mut sm[a * nact + c0..a * nact + c0 + wq]);
                        }
                    }
                    sidx += 1;
                },
            );
            if c0 == 0 {
                out.add_cost(self, at, acc.re)?;
            }
            if let Some(e) = acc.eps.0.as_ref() {
                for (g, v) in out.gloc[c0..c0 + wq].iter_mut().zip(e.iter()) {
                    *g += v;
                }
            }
            for (j, xj) in b1.x[..at.nx].iter().enumerate() {
                if c0 == 0 {
                    out.gap(self, at, z, j, xj.re)?;
                }
                out.gap_jacobian(self, at, j, c0..c0 + wq, |dst| eps1_into(xj, dst))?;
            }
        }
        Ok(())
    }

    /// The exact Hessian block of interval `i` of phase `k` by hyper-duals, one RK4 pass per pair of
    /// [`W2`] chunks of local directions: the running costs (the least-squares ones only in the exact
    /// mode) minus the continuity rows weighted by their multipliers `lam`.
    pub(super) fn interval_second(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        lam: Option<&[f64]>,
        ws: &mut Workspace,
        mode: HessianMode,
    ) -> Result<()> {
        let at = self.interval_at(k, i, z);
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
                let dt = if at.free() {
                    let (a, b) = sd(at.it);
                    seed2(at.t_val, a, b) * at.inv_n
                } else {
                    D2::from(at.t_val * at.inv_n)
                };
                let mut acc = D2::from(0.0);
                integrate(
                    &at,
                    z,
                    vars,
                    dt,
                    b2,
                    s2,
                    |j, v| {
                        let (a, b) = sd(j);
                        seed2(v, a, b)
                    },
                    |xs, us, p, vals, w| {
                        for t in &at.ph.running {
                            let d = t.f.dim();
                            match &t.form {
                                CostForm::General => {
                                    Eval::<D2>::eval(&*t.f, xs, us, p, &mut vals[..d]);
                                    acc += w * vals[0];
                                }
                                CostForm::LeastSquares { weights } if exact_ls => {
                                    Eval::<D2>::eval(&*t.f, xs, us, p, &mut vals[..d]);
                                    for r in 0..d {
                                        acc += w * vals[r] * vals[r] * weights[r];
                                    }
                                }
                                CostForm::LeastSquares { .. } => {}
                            }
                        }
                    },
                );
                if let Some(l) = lam {
                    for (j, xj) in b2.x[..at.nx].iter().enumerate() {
                        acc -= *xj * l[at.gb.row0 + j];
                    }
                }
                for a in 0..W2.min(nloc - a0) {
                    for b in 0..W2.min(nloc - b0) {
                        let v = eps12(&acc, a, b);
                        if !v.is_finite() {
                            return Err(at.nonfinite(self, "second-order sensitivities"));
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
    let input = |j: usize| input_at(x, u, p, j);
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
