//! The node terms of an evaluation: terminal costs, node constraints and transitions, with their
//! derivatives by dual numbers (or the functions' analytic Jacobians).
use super::super::{Block, BlockKind, HessianMode, Transcription};
use super::{Bufs, Workspace, in_chunk, nonfinite};
use crate::autodiff::{D1, D2, Eval, FunctionObject, W1, W2, eps1, eps12, seed1, seed2};
use crate::error::Result;
use crate::problem::{CostForm, Placement};

impl Transcription {
    /// The point `(x, u, p)` of node `i` of phase `k`; at node `N + 1` (the final node of the terms
    /// that read a free duration) `p` is `[p, T]`, written into `pext` (whose capacity the
    /// workspace reserved, so this does not allocate).
    fn node_point<'a>(
        &self,
        k: usize,
        i: usize,
        z: &'a [f64],
        pext: &'a mut Vec<f64>,
    ) -> (&'a [f64], &'a [f64], &'a [f64]) {
        let lay = &self.layout.phases[k];
        let n = i.min(lay.intervals);
        let c = lay.node_control(n);
        let x = &z[lay.state(n)..lay.state(n) + lay.nx];
        let u = &z[c..c + lay.nu];
        let p = &z[self.layout.parameters..];
        if i <= lay.intervals {
            return (x, u, p);
        }
        pext.clear();
        pext.extend_from_slice(p);
        pext.push(
            z[lay
                .duration
                .expect("node N + 1 exists for a free duration only")],
        );
        (x, u, pext)
    }

    pub(super) fn terminal_costs(
        &self,
        k: usize,
        z: &[f64],
        ws: &mut Workspace,
        deriv: bool,
        mode: HessianMode,
    ) -> Result<()> {
        if self.problem.phases[k].terminal.is_empty() {
            return Ok(());
        }
        let mut pext = std::mem::take(&mut ws.pext);
        let n = self.problem.phases[k].intervals;
        let mut result = Ok(());
        for i in [n, n + 1] {
            result = self.terminal_costs_at(k, i, z, &mut pext, ws, deriv, mode);
            if result.is_err() {
                break;
            }
        }
        ws.pext = pext;
        result
    }

    /// The terminal costs of phase `k` held by node `i` (`N`, or `N + 1` for those that read a free
    /// duration).
    #[allow(clippy::too_many_arguments)]
    fn terminal_costs_at(
        &self,
        k: usize,
        i: usize,
        z: &[f64],
        pext: &mut Vec<f64>,
        ws: &mut Workspace,
        deriv: bool,
        mode: HessianMode,
    ) -> Result<()> {
        let ph = &self.problem.phases[k];
        let mut terms = ph
            .terminal
            .iter()
            .filter(|t| super::super::terminal_node(ph, t.reads_duration) == i)
            .peekable();
        if terms.peek().is_none() {
            return Ok(());
        }
        let (x, u, p) = self.node_point(k, i, z, pext);
        let nn = x.len() + u.len() + p.len();
        for t in terms {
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
                    format!("node {}", i.min(ph.intervals)),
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
    pub(super) fn eval_block(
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
                    let mut none = Vec::new();
                    let (x, u, p) = self.node_point(k - 1, prev.intervals, z, &mut none);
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
                        self.add_multiplier_hessian(&**f, (x, u, p), b, h, l, ws);
                    }
                }
            }
            BlockKind::Node { k, i, term } => {
                let c = &self.problem.phases[k].constraints[term];
                let mut pext = std::mem::take(&mut ws.pext);
                let pt = self.node_point(k, i, z, &mut pext);
                let done = self.node_function(&*c.f, pt, b, ws, deriv);
                // Affine constraints have no curvature (and no share in the node's block).
                if done.is_ok()
                    && deriv
                    && mode != HessianMode::GaussNewton
                    && !c.f.linear()
                    && let (Some(l), Some(h)) = (lam, self.node_hblock[k][i])
                {
                    let lr = &l[b.row0..b.row0 + b.rows];
                    if lr.iter().any(|v| *v != 0.0) {
                        self.add_multiplier_hessian(&*c.f, pt, b, h, l, ws);
                    }
                }
                ws.pext = pext;
                done.map_err(|_| {
                    let what = match c.placement {
                        Placement::Path => format!("node {i}"),
                        Placement::Initial => "initial node".into(),
                        Placement::Terminal => "terminal node".into(),
                    };
                    nonfinite(self, k, what, &format!("constraint '{}'", c.name))
                })?;
            }
        }
        Ok(())
    }

    /// Adds the Hessian of `-λᵀ f(x, u, p)` (the rows of block `b`, multipliers `l`) to the node's
    /// Hessian block `h`.
    fn add_multiplier_hessian(
        &self,
        f: &dyn FunctionObject,
        (x, u, p): (&[f64], &[f64], &[f64]),
        b: &Block,
        h: usize,
        l: &[f64],
        ws: &mut Workspace,
    ) {
        let hb = &self.hblocks[h];
        let n = hb.full;
        let lr = &l[b.row0..b.row0 + b.rows];
        node_hessian(
            f,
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

    /// Values (and dense Jacobian part) of a node function into its row block. Err(()) on non-finite.
    fn node_function(
        &self,
        f: &dyn FunctionObject,
        (x, u, p): (&[f64], &[f64], &[f64]),
        b: &Block,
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
pub(super) fn node_jacobian(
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

/// Input `j` of a function of `[x, u, p]`.
#[inline]
pub(super) fn input_at<T: Copy>(x: &[T], u: &[T], p: &[T], j: usize) -> T {
    let (nx, nu) = (x.len(), u.len());
    if j < nx {
        x[j]
    } else if j < nx + nu {
        u[j - nx]
    } else {
        p[j - nx - nu]
    }
}

/// Adds the Hessian (full, row-major `nn x nn`) of `combine(f(x, u, p))` to `h`, in W2 x W2 blocks.
pub(super) fn node_hessian(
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
    let value = |j: usize| input_at(x, u, p, j);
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
