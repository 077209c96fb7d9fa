//! In-place evaluation of the transcription: objective, gradient, constraints, Jacobian and Hessian
//! blocks. All buffers live in a [`Workspace`] sized once; evaluating does not allocate.
use super::{BlockKind, HessianMode, Transcription};
use crate::autodiff::{D1, D2, Eval, FunctionObject, W1, W2, eps1, eps12, seed1, seed2};
use crate::error::{OcpError, Result};
use crate::integrators::{Rk4Scratch, integrate_interval};
use crate::problem::{CostForm, Placement};
use num_dual::DualNum;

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
    /// Point, gradient and Hessian of analytic derivatives ([`crate::Function::derivatives`]).
    an_pt: Vec<f64>,
    an_g: Vec<f64>,
    an_h: Vec<f64>,
    /// `∇²l S` rows of the generalized Gauss-Newton block (`nn x nloc`).
    ggn_t: Vec<f64>,
}

impl Workspace {
    /// Allocates every buffer an evaluation of `tr` needs.
    pub fn new(tr: &Transcription) -> Self {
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
        let jtrip_len = tr.jac_map.len();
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
            an_pt: vec![0.0; nn],
            an_g: vec![0.0; nn],
            an_h: vec![0.0; nn * nn],
            ggn_t: vec![0.0; nn * nloc],
        };
        // Constant Jacobian entries are written once.
        for b in &tr.blocks {
            let base = b.slot + b.rows * b.vars.len();
            for (t, &(_, _, v)) in b.linear.iter().enumerate() {
                ws.jtrip[base + t] = v;
            }
        }
        ws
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
        if deriv {
            ws.gradient.fill(0.0);
        }
        if deriv && hessian {
            ws.hblk.fill(0.0);
        }
        for k in 0..self.problem.phases.len() {
            for i in 0..self.problem.phases[k].intervals {
                if deriv {
                    self.interval_first(k, i, z, ws, mode, hessian)?;
                    if hessian && mode != HessianMode::GaussNewton {
                        self.interval_second(k, i, z, lam, ws, mode)?;
                    }
                } else {
                    self.interval_values(k, i, z, ws)?;
                }
            }
            self.terminal_costs(k, z, ws, deriv, mode)?;
        }
        for bi in 0..self.blocks.len() {
            self.eval_block(bi, z, ws, deriv, mode, lam)?;
        }
        if deriv {
            ws.jacobian.fill(0.0);
            for (t, &slot) in self.jac_map.iter().enumerate() {
                ws.jacobian[slot] += ws.jtrip[t];
            }
            if hessian {
                self.assemble_hessian(ws, |_, _| 0.0);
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
            let n = hb.vars.len();
            let blk = &mut ws.hblk[hb.offset..hb.offset + n * n];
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
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let pwl = lay.piecewise_linear();
        let (t_val, _) = self.interval_seeds(k, z);
        let inv_n = 1.0 / lay.intervals as f64;
        let gb = &self.blocks[self.gap_block(k, i)];
        let Workspace {
            b1,
            s1,
            constraints,
            objective,
            gradient,
            jtrip,
            hblk,
            vars,
            ls_r,
            ls_j,
            st_pt,
            st_w,
            st_s,
            gloc,
            an_pt,
            an_g,
            an_h,
            ..
        } = ws;
        self.layout.interval_vars(k, i, vars);
        let nloc = vars.len();
        // Local positions: x, u0, (u1), (T), p.
        let iu1 = nx + nu;
        let it = iu1 + if pwl { nu } else { 0 };
        let ip = it + usize::from(lay.duration.is_some());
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
        gloc[..nloc].fill(0.0);
        let mut n_stages = 0;
        for c0 in (0..nloc).step_by(W1) {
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
                    for t in &ph.running {
                        let d = t.f.dim();
                        if matches!(t.form, CostForm::General)
                            && let Some(l) = analytic_first(&*t.f, xs, us, p, an_pt, an_g, an_h)
                        {
                            acc += w * l;
                            continue;
                        }
                        Eval::<D1>::eval(&*t.f, xs, us, p, &mut out[..d]);
                        match &t.form {
                            CostForm::General => acc += w * out[0],
                            CostForm::LeastSquares { weights } => {
                                for r in 0..d {
                                    let rr = (sidx * nr + row) * nloc;
                                    if weights[r] == 0.0 {
                                        ls_r[sidx * nr + row] = 0.0;
                                        ls_j[rr + c0..rr + (c0 + W1).min(nloc)].fill(0.0);
                                    } else {
                                        let big_r = (w * weights[r]).sqrt() * out[r];
                                        ls_r[sidx * nr + row] = big_r.re;
                                        for q in 0..W1.min(nloc - c0) {
                                            ls_j[rr + c0 + q] = eps1(&big_r, q);
                                        }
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
                            let base = (sidx * nn + a) * nloc;
                            for q in 0..W1.min(nloc - c0) {
                                st_s[base + c0 + q] = eps1(v, q);
                            }
                        }
                    }
                    sidx += 1;
                },
            );
            n_stages = sidx;
            if c0 == 0 {
                if !acc.re.is_finite() {
                    return Err(nonfinite(self, k, format!("interval {i}"), "running cost"));
                }
                *objective += acc.re;
            }
            for q in 0..W1.min(nloc - c0) {
                gloc[c0 + q] += eps1(&acc, q);
            }
            let next = lay.state(i + 1);
            for j in 0..nx {
                if c0 == 0 {
                    if !x[j].re.is_finite() {
                        return Err(nonfinite(self, k, format!("interval {i}"), "dynamics"));
                    }
                    constraints[gb.row0 + j] = x[j].re - z[next + j];
                }
                for q in 0..W1.min(nloc - c0) {
                    let v = eps1(&x[j], q);
                    if !v.is_finite() {
                        return Err(nonfinite(
                            self,
                            k,
                            format!("interval {i}"),
                            "dynamics derivative",
                        ));
                    }
                    jtrip[gb.slot + j * nloc + c0 + q] = v;
                }
            }
        }
        let hb = &self.hblocks[self.interval_hblock[k][i]];
        let h = &mut hblk[hb.offset..hb.offset + nloc * nloc];
        // Least squares: value, exact gradient and (in GN/Mixed) the Gauss-Newton Hessian.
        for s in 0..n_stages * nr {
            let r = ls_r[s];
            let jr = &ls_j[s * nloc..(s + 1) * nloc];
            *objective += r * r;
            for a in 0..nloc {
                gloc[a] += 2.0 * r * jr[a];
            }
            if gn_ls {
                // Upper triangle only (mirrored below); rows of structurally zero sensitivities skipped.
                for a in 0..nloc {
                    let ja = 2.0 * jr[a];
                    if ja == 0.0 {
                        continue;
                    }
                    let row = &mut h[a * nloc + a..(a + 1) * nloc];
                    for (hv, jb) in row.iter_mut().zip(&jr[a..]) {
                        *hv += ja * jb;
                    }
                }
            }
        }
        if gn_ls && n_stages * nr > 0 {
            for a in 0..nloc {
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
        for a in 0..nloc {
            gradient[vars[a]] += gloc[a];
        }
        if ggn {
            // Generalized Gauss-Newton for general running terms: w Sᵀ ∇²l S at each stage point.
            let (nhess, b2) = (&mut ws.nhess, &mut ws.b2);
            let (an_g, an_h, tmat) = (&mut ws.an_g, &mut ws.an_h, &mut ws.ggn_t);
            for s in 0..n_stages {
                let pt = &st_pt[s * nn..(s + 1) * nn];
                nhess[..nn * nn].fill(0.0);
                for t in ph
                    .running
                    .iter()
                    .filter(|t| matches!(t.form, CostForm::General))
                {
                    let (xp, up, pp) = (&pt[..nx], &pt[nx..nx + nu], &pt[nx + nu..]);
                    let declared = t.f.inputs();
                    let na = declared.map_or(nn, <[usize]>::len);
                    if t.f
                        .derivatives(xp, up, pp, &mut an_g[..na], &mut an_h[..na * na])
                        .is_some()
                    {
                        let act = |i: usize| declared.map_or(i, |v| v[i]);
                        for a in 0..na {
                            for c in 0..na {
                                nhess[act(a) * nn + act(c)] += an_h[a * na + c];
                            }
                        }
                        continue;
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
                let sm = &st_s[s * nn * nloc..(s + 1) * nn * nloc];
                let w = st_w[s];
                // w Sᵀ H S in two products, T = w H S then Sᵀ T, over the rows of H that are not zero
                // (a term of a few inputs, like the CoM density, touches 3 of them).
                for a in 0..nn {
                    let hrow = &nhess[a * nn..(a + 1) * nn];
                    if hrow.iter().all(|v| *v == 0.0) {
                        continue;
                    }
                    let trow = &mut tmat[a * nloc..(a + 1) * nloc];
                    trow.fill(0.0);
                    for (b, &hab) in hrow.iter().enumerate() {
                        if hab != 0.0 {
                            let hw = w * hab;
                            for (t, sv) in trow.iter_mut().zip(&sm[b * nloc..(b + 1) * nloc]) {
                                *t += hw * sv;
                            }
                        }
                    }
                    for c in 0..nloc {
                        let sac = sm[a * nloc + c];
                        if sac != 0.0 {
                            for (hv, t) in h[c * nloc..(c + 1) * nloc].iter_mut().zip(trow.iter()) {
                                *hv += sac * t;
                            }
                        }
                    }
                }
            }
        }
        Ok(())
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
        let ph = &self.problem.phases[k];
        let lay = &self.layout.phases[k];
        let (nx, nu, np) = (ph.nx, ph.nu, self.layout.np);
        let pwl = lay.piecewise_linear();
        let (t_val, _) = self.interval_seeds(k, z);
        let inv_n = 1.0 / lay.intervals as f64;
        let gb = &self.blocks[self.gap_block(k, i)];
        let exact_ls = mode == HessianMode::Exact;
        let Workspace {
            b2, s2, hblk, vars, ..
        } = ws;
        self.layout.interval_vars(k, i, vars);
        let nloc = vars.len();
        let iu1 = nx + nu;
        let it = iu1 + if pwl { nu } else { 0 };
        let ip = it + usize::from(lay.duration.is_some());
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
                        let n = hb.vars.len();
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
                if deriv
                    && mode != HessianMode::GaussNewton
                    && let (Some(l), Some(h)) = (lam, self.node_hblock[k][i])
                {
                    let hb = &self.hblocks[h];
                    let n = hb.vars.len();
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
        if deriv {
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

/// Adds the Hessian (full, row-major `nn x nn`) of `combine(f(x, u, p))` to `h`, in W2 x W2 blocks.
/// A general term's value as a first-order dual from its analytic derivatives
/// ([`crate::Function::derivatives`]): `l(v) + Σ_i ∂l/∂v_i (v_i - v_i.re)` over the declared inputs,
/// which carries the chain rule through whatever the inputs depend on. `None` when the function has
/// no analytic derivatives.
fn analytic_first(
    f: &dyn FunctionObject,
    x: &[D1],
    u: &[D1],
    p: &[D1],
    pt: &mut [f64],
    g: &mut [f64],
    h: &mut [f64],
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
    for (j, v) in pt[..nn].iter_mut().enumerate() {
        *v = input(j).re;
    }
    let declared = f.inputs();
    let na = declared.map_or(nn, <[usize]>::len);
    let v = f.derivatives(
        &pt[..nx],
        &pt[nx..nx + nu],
        &pt[nx + nu..nn],
        &mut g[..na],
        &mut h[..na * na],
    )?;
    let mut l = D1::from(v);
    for (i, gi) in g[..na].iter().enumerate() {
        let d = input(declared.map_or(i, |v| v[i]));
        l += (d - d.re) * *gi;
    }
    Some(l)
}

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
