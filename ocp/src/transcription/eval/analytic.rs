//! The first-order interval pass from analytic Jacobians: RK4 propagated together with its
//! variational equations in plain `f64`, for phases whose dynamics and running terms all give theirs.
use super::super::Transcription;
use super::interval::{FirstOrder, FirstOrderScratch, IntervalAt};
use crate::error::Result;
use crate::problem::CostForm;

/// Plain-`f64` scratch of the analytic sensitivity pass ([`Transcription::interval_real`]).
#[derive(Debug, Clone)]
pub(super) struct Real {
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
    pub(super) fn new(nx: usize, nu: usize, nn: usize, nloc: usize, nout: usize) -> Self {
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

impl Transcription {
    /// First-order sensitivities of the interval in plain `f64` into `out` (the same results as the
    /// dual-number pass), from the analytic Jacobians of the dynamics and the running terms: RK4
    /// propagated together with its variational equations, `S' = f_x S + f_u S_u + f_p S_p` stage by
    /// stage (the stage weights' dependence on a free duration included), in one pass for all local
    /// directions. Returns `Ok(false)`, having committed nothing but scratch, as soon as a piece lacks
    /// analytic derivatives.
    pub(super) fn interval_real(
        &self,
        at: &IntervalAt<'_>,
        z: &[f64],
        out: &mut FirstOrder<'_>,
        scratch: FirstOrderScratch<'_>,
        ggn: bool,
    ) -> Result<bool> {
        let (ph, lay, nx, nu, np, pwl) = (at.ph, at.lay, at.nx, at.nu, at.np, at.pwl);
        let (t_val, inv_n, iu1, it, ip) = (at.t_val, at.inv_n, at.iu1, at.it, at.ip);
        let FirstOrderScratch {
            real, vars, cache, ..
        } = scratch;
        // Sensitivities are kept over the active columns only (see `Transcription::interval_active`).
        let (nact, nn) = (out.nact, out.nn);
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
                            for (o, r) in out.gloc[..nact].iter_mut().zip(&rowbuf[..nact]) {
                                *o += w * r;
                            }
                            if free {
                                out.gloc[it] += dw * v;
                            }
                            slot.advance(na);
                        }
                        CostForm::LeastSquares { weights } => {
                            if !t.f.jacobian(xs, us, p, &mut fv[..d], &mut fj[..d * nn]) {
                                return Ok(false);
                            }
                            for r in 0..d {
                                if let Some((rv, lj)) = out.ls_row(sidx, row, weights[r], 0..nact) {
                                    // R = sqrt(w q) r: dR = sqrt(w q) dr + r q dw / (2 sqrt(w q)).
                                    let sw = (w * weights[r]).sqrt();
                                    *rv = sw * fv[r];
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
                    let point = xs.iter().chain(us).chain(p).copied();
                    let sm = out.stage_point(sidx, w, point);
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
        out.add_cost(self, at, acc)?;
        for j in 0..nx {
            out.gap(self, at, z, j, x[j])?;
            let row = &s[j * nact..(j + 1) * nact];
            out.gap_jacobian(self, at, j, 0..nact, |dst| dst.copy_from_slice(row))?;
        }
        Ok(true)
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
