//! Sparsity-preserving convexification of the QP Hessian (Verschueren, Zanon, Quirynen and Diehl,
//! 2017; acados' `CONVEXIFY`).
//!
//! Projecting each stage block of an indefinite Lagrangian Hessian onto the PSD cone changes the
//! curvature the QP sees along the dynamics, so the SQP converges only linearly (the cart-pole
//! swing-up from rest needed hundreds of iterations). This module instead adds a telescoping sum
//! that vanishes on the linearized dynamics `dx_{k+1} = A_k dx_k + B_k du_k + c_k`:
//!
//! `f̃(d) = f(d) + Σ_k [ψ_{k+1}(A_k dx_k + B_k du_k + c_k) - ψ_k(dx_k)] - ψ_N(dx_N)`,
//! `ψ_k(v) = ½ vᵀ P_k v`,
//!
//! with `P_k` the Riccati cost-to-go matrices of the QP. Every stage block of `f̃` is then
//! `[S R⁻¹ Sᵀ, S; Sᵀ, R]` — PSD whenever the Riccati control block `R_k` is positive definite, i.e.
//! wherever the QP is strictly convex on the dynamics — and the QP's solution is unchanged. The
//! dynamics multipliers of the original QP are recovered exactly:
//! `λ_k = λ̃_k - P_{k+1} dx_{k+1}`.
//!
//! Applies to a single phase with a fixed initial state (so `ψ_0(dx_0)` is a constant), piecewise-
//! constant controls and no free duration or parameters; [`Convexify::new`] returns `None` otherwise
//! and the SQP falls back to per-block eigenvalue projection.
use crate::transcription::{BlockKind, Transcription, Workspace};

/// One shooting interval: where its variables, dynamics Jacobian and Hessian block live.
#[derive(Debug, Clone)]
struct Stage {
    /// First state and control variable.
    x: usize,
    u: usize,
    /// First row of the continuity block and its dense Jacobian slot (row-major `nx x (nx + nu)`).
    gap_row: usize,
    gap_slot: usize,
    /// CSC slots of the upper triangle of the `(x, u)` block, row by row in local order.
    hslots: Vec<usize>,
}

/// Workspace and structure of the convexification (built once per problem).
#[derive(Debug, Clone)]
pub(crate) struct Convexify {
    nx: usize,
    nu: usize,
    stages: Vec<Stage>,
    /// Upper-triangle slots of the last node's state block.
    terminal: Vec<usize>,
    /// Slots coupling the last node's state with the last control (terminal node terms); their values
    /// must vanish for the stage structure to hold.
    coupling: Vec<usize>,
    /// First row of the initial-state block `x_0 - x0 = 0`.
    init_row: usize,
    /// Cost-to-go matrices `P_k`, `k = 0..=N`, row-major `nx x nx`.
    p: Vec<f64>,
    /// The QP gradient `q̃`.
    pub q: Vec<f64>,
    m: Vec<f64>,
    g: Vec<f64>,
    pg: Vec<f64>,
    k: Vec<f64>,
    chol: Vec<f64>,
    r: Vec<f64>,
}

/// Slot of entry `(r, c)` (upper triangle) in the Hessian pattern.
fn slot(tr: &Transcription, r: usize, c: usize) -> Option<usize> {
    let (r, c) = (r.min(c), r.max(c));
    let h = tr.hessian_pattern();
    let rows = &h.rowval[h.colptr[c]..h.colptr[c + 1]];
    rows.binary_search(&r).ok().map(|i| h.colptr[c] + i)
}

/// Cholesky factor of the `n x n` row-major `a` into `l` (lower); false if not positive definite.
fn cholesky(a: &[f64], n: usize, l: &mut [f64]) -> bool {
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for t in 0..j {
                s -= l[i * n + t] * l[j * n + t];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return false;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place.
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for t in 0..i {
            s -= l[i * n + t] * b[t];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for t in i + 1..n {
            s -= l[t * n + i] * b[t];
        }
        b[i] = s / l[i * n + i];
    }
}

impl Convexify {
    /// The structure for `tr`, or `None` when the problem is outside the supported class.
    pub(crate) fn new(tr: &Transcription) -> Option<Self> {
        let pr = tr.problem();
        if pr.phases().len() != 1 || pr.initial_state().is_none() || tr.layout().np != 0 {
            return None;
        }
        let lay = &tr.layout().phases[0];
        if lay.duration.is_some() || lay.piecewise_linear() || lay.intervals == 0 {
            return None;
        }
        let (nx, nu, nz) = (lay.nx, lay.nu, lay.nx + lay.nu);
        let mut stages = Vec::with_capacity(lay.intervals);
        for i in 0..lay.intervals {
            let b = tr
                .blocks
                .iter()
                .find(|b| b.kind == BlockKind::Gap { k: 0, i })?;
            let (x, u) = (lay.state(i), lay.control(i));
            let expect: Vec<usize> = (x..x + nx).chain(u..u + nu).collect();
            if b.vars != expect || b.rows != nx {
                return None;
            }
            let mut hslots = Vec::with_capacity(nz * (nz + 1) / 2);
            for a in 0..nz {
                for c in a..nz {
                    hslots.push(slot(tr, expect[a], expect[c])?);
                }
            }
            stages.push(Stage {
                x,
                u,
                gap_row: b.row0,
                gap_slot: b.slot,
                hslots,
            });
        }
        let xn = lay.state(lay.intervals);
        let mut terminal = Vec::new();
        for a in 0..nx {
            for c in a..nx {
                // Off-diagonal terminal entries may be absent (no terminal terms): they are zero.
                terminal.push(slot(tr, xn + a, xn + c).unwrap_or(usize::MAX));
            }
        }
        let ul = lay.control(lay.intervals - 1);
        let coupling = (0..nx)
            .flat_map(|a| (0..nu).map(move |c| (xn + a, ul + c)))
            .filter_map(|(r, c)| slot(tr, r, c))
            .collect();
        // Every Hessian entry must be inside a stage block, the terminal block or the coupling.
        let last = lay.intervals;
        let mut stage_of = vec![usize::MAX; tr.n()];
        for (k, st) in stages.iter().enumerate() {
            stage_of[st.x..st.x + nx].fill(k);
            stage_of[st.u..st.u + nu].fill(k);
        }
        stage_of[xn..xn + nx].fill(last);
        let h = tr.hessian_pattern();
        for c in 0..h.ncols {
            for &r in &h.rowval[h.colptr[c]..h.colptr[c + 1]] {
                let (sr, sc) = (stage_of[r], stage_of[c]);
                if sr == usize::MAX || sc == usize::MAX {
                    return None;
                }
                let ok = sr == sc || (sr.max(sc) == last && sr.min(sc) == last - 1);
                if !ok {
                    return None;
                }
            }
        }
        let init_row = tr
            .blocks
            .iter()
            .find(|b| b.kind == BlockKind::InitialState)?
            .row0;
        let n = tr.n();
        Some(Self {
            init_row,
            nx,
            nu,
            stages,
            terminal,
            coupling,
            p: vec![0.0; (lay.intervals + 1) * nx * nx],
            q: vec![0.0; n],
            m: vec![0.0; nz * nz],
            g: vec![0.0; nx * nz],
            pg: vec![0.0; nx * nz],
            k: vec![0.0; nu * nx],
            chol: vec![0.0; nu * nu],
            r: vec![0.0; nu * nu],
        })
    }

    /// Replaces `ws.hessian` (assembled, not regularized) by its convexification and fills
    /// [`Convexify::q`]. Returns `None`, with `ws.hessian` possibly partly rewritten (re-assemble
    /// it), when the reduced Hessian is not positive definite (a Riccati control block fails its
    /// Cholesky test), when a terminal term couples the last control and state, or on non-finite
    /// values: the caller then falls back to per-block projection.
    pub(crate) fn apply(&mut self, ws: &mut Workspace) -> Option<()> {
        if self.coupling.iter().any(|&s| ws.hessian[s] != 0.0) {
            return None;
        }
        let (nx, nu) = (self.nx, self.nu);
        let nz = nx + nu;
        let n_int = self.stages.len();
        // P_N = H_N.
        {
            let pn = &mut self.p[n_int * nx * nx..];
            let mut t = 0;
            for a in 0..nx {
                for c in a..nx {
                    let s = self.terminal[t];
                    let v = if s == usize::MAX { 0.0 } else { ws.hessian[s] };
                    pn[a * nx + c] = v;
                    pn[c * nx + a] = v;
                    t += 1;
                }
            }
        }
        self.q.copy_from_slice(&ws.gradient);
        for k in (0..n_int).rev() {
            let st = &self.stages[k];
            // G = [A B] from the dense part of the continuity block.
            self.g
                .copy_from_slice(&ws.jtrip[st.gap_slot..st.gap_slot + nx * nz]);
            let (p_lo, p_hi) = self.p.split_at_mut((k + 1) * nx * nx);
            let p_next = &p_hi[..nx * nx];
            // M = H_k + Gᵀ P_{k+1} G.
            for a in 0..nx {
                for c in 0..nz {
                    self.pg[a * nz + c] = (0..nx)
                        .map(|t| p_next[a * nx + t] * self.g[t * nz + c])
                        .sum();
                }
            }
            let mut t = 0;
            for a in 0..nz {
                for c in a..nz {
                    let h = ws.hessian[st.hslots[t]];
                    let gpg: f64 = (0..nx)
                        .map(|r| self.g[r * nz + a] * self.pg[r * nz + c])
                        .sum();
                    self.m[a * nz + c] = h + gpg;
                    self.m[c * nz + a] = h + gpg;
                    t += 1;
                }
            }
            // q̃_k += Gᵀ P_{k+1} c_k.
            for a in 0..nz {
                let v: f64 = (0..nx)
                    .map(|r| self.pg[r * nz + a] * ws.constraints[st.gap_row + r])
                    .sum();
                let var = if a < nx { st.x + a } else { st.u + a - nx };
                self.q[var] += v;
            }
            // The Riccati control block must be positive definite: the QP is then strictly convex on
            // the dynamics and its convexification exact (far from a solution it may not be).
            for a in 0..nu {
                for c in 0..nu {
                    self.r[a * nu + c] = self.m[(nx + a) * nz + nx + c];
                }
            }
            if !cholesky(&self.r, nu, &mut self.chol) {
                return None;
            }
            // K = R̃⁻¹ Sᵀ, P_k = Q - S K.
            for c in 0..nx {
                for a in 0..nu {
                    self.k[a * nx + c] = self.m[c * nz + nx + a];
                }
                let mut col = [0.0f64; 32];
                if nu > col.len() {
                    return None;
                }
                for a in 0..nu {
                    col[a] = self.k[a * nx + c];
                }
                cholesky_solve(&self.chol, nu, &mut col[..nu]);
                for a in 0..nu {
                    self.k[a * nx + c] = col[a];
                }
            }
            let pk = &mut p_lo[k * nx * nx..];
            for a in 0..nx {
                for c in 0..nx {
                    let sk: f64 = (0..nu)
                        .map(|t| self.m[a * nz + nx + t] * self.k[t * nx + c])
                        .sum();
                    pk[a * nx + c] = self.m[a * nz + c] - sk;
                }
            }
            for a in 0..nx {
                for c in 0..a {
                    let v = 0.5 * (pk[a * nx + c] + pk[c * nx + a]);
                    pk[a * nx + c] = v;
                    pk[c * nx + a] = v;
                }
            }
            // H̃_k = [S K, S; Sᵀ, R̃] (= M̃ - diag(P_k, 0)).
            let mut t = 0;
            for a in 0..nz {
                for c in a..nz {
                    let v = if a < nx && c < nx {
                        self.m[a * nz + c] - pk[a * nx + c]
                    } else {
                        self.m[a * nz + c]
                    };
                    if !v.is_finite() {
                        return None;
                    }
                    ws.hessian[st.hslots[t]] = v;
                    t += 1;
                }
            }
        }
        // H̃_N = H_N - P_N = 0.
        for &s in &self.terminal {
            if s != usize::MAX {
                ws.hessian[s] = 0.0;
            }
        }
        Some(())
    }

    /// Recovers the multipliers of the original QP from the convexified QP's solution: the
    /// continuity rows get `λ_k = λ̃_k - P_{k+1} dx_{k+1}` and the initial-state rows
    /// `λ_0 = λ̃_0 + P_0 dx_0` (the gradients of the telescoping terms; other rows are unchanged).
    pub(crate) fn recover_multipliers(
        &self,
        dz: &[f64],
        lam: &mut [f64],
        next_state: impl Fn(usize) -> usize,
    ) {
        let nx = self.nx;
        let x0 = self.stages[0].x;
        for a in 0..nx {
            let v: f64 = (0..nx).map(|c| self.p[a * nx + c] * dz[x0 + c]).sum();
            lam[self.init_row + a] += v;
        }
        for (k, st) in self.stages.iter().enumerate() {
            let p = &self.p[(k + 1) * nx * nx..(k + 2) * nx * nx];
            let x1 = next_state(k);
            for a in 0..nx {
                let v: f64 = (0..nx).map(|c| p[a * nx + c] * dz[x1 + c]).sum();
                lam[st.gap_row + a] -= v;
            }
        }
    }

    /// `q̃` for new continuity constants `c` (second-order corrections keep the Hessian and `P_k`):
    /// `q̃ = ∇f + Σ_k Gᵀ P_{k+1} c_k`.
    pub(crate) fn gradient_for(&mut self, ws: &Workspace, b: &[f64]) {
        let (nx, nu) = (self.nx, self.nu);
        let nz = nx + nu;
        self.q.copy_from_slice(&ws.gradient);
        for (k, st) in self.stages.iter().enumerate() {
            let p = &self.p[(k + 1) * nx * nx..(k + 2) * nx * nx];
            let g = &ws.jtrip[st.gap_slot..st.gap_slot + nx * nz];
            for a in 0..nz {
                // (Gᵀ P c)_a = Σ_r G[r, a] (P c)_r.
                let mut v = 0.0;
                for r in 0..nx {
                    let pc: f64 = (0..nx).map(|t| p[r * nx + t] * b[st.gap_row + t]).sum();
                    v += g[r * nz + a] * pc;
                }
                let var = if a < nx { st.x + a } else { st.u + a - nx };
                self.q[var] += v;
            }
        }
    }
}
