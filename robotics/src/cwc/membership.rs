//! Membership in the exact CWC (SOCP feasibility) and in the linearized CWC (LP on ray weights).
//!
//! Each checker builds its Clarabel problem once (the constraint matrix depends only on the contacts);
//! a query only rewrites `b` (the wrench, normalised to unit length since cones are scale invariant) with
//! `update_b` and re-solves. Presolve is disabled so the data update is allowed.
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT, ZeroConeT},
};

use super::{CwcError, WrenchRays};

fn settings() -> Result<DefaultSettings<f64>, CwcError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .map_err(|e| CwcError::ConicSolve {
            what: "membership settings",
            status: format!("{e:?}"),
        })
}

fn check_wrench(y: &[f64; 6]) -> Result<f64, CwcError> {
    if y.iter().any(|v| !v.is_finite()) {
        return Err(CwcError::NonFinite { what: "wrench" });
    }
    Ok(y.iter().map(|v| v * v).sum::<f64>().sqrt())
}

fn feasible(status: SolverStatus, what: &'static str) -> Result<bool, CwcError> {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(true),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(false),
        s => Err(CwcError::ConicSolve {
            what,
            status: format!("{s:?}"),
        }),
    }
}

/// Triplets of the 6 wrench rows `sum_k (f_k, p_k x f_k)` for the force variables starting at `col0`.
fn wrench_rows(
    rays: &WrenchRays,
    col0: usize,
    ii: &mut Vec<usize>,
    jj: &mut Vec<usize>,
    vv: &mut Vec<f64>,
) {
    for (k, p) in rays.points.iter().enumerate() {
        let c = col0 + 3 * k;
        // f rows: identity.
        for a in 0..3 {
            ii.push(a);
            jj.push(c + a);
            vv.push(1.0);
        }
        // tau rows: [p]_x.
        let skew = [[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]];
        for (a, row) in skew.iter().enumerate() {
            for (bcol, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    ii.push(3 + a);
                    jj.push(c + bcol);
                    vv.push(v);
                }
            }
        }
    }
}

/// Triplets of the friction cones `s = C_k f_k in SOC(3)`, rows from `row0`, force columns from `col0`.
fn cone_rows(
    rays: &WrenchRays,
    row0: usize,
    col0: usize,
    ii: &mut Vec<usize>,
    jj: &mut Vec<usize>,
    vv: &mut Vec<f64>,
    cones: &mut Vec<SupportedConeT<f64>>,
) {
    for (k, cone) in rays.cones().iter().enumerate() {
        let rows = cone.lorentz_world().rows;
        for (a, row) in rows.iter().enumerate() {
            for (bcol, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    ii.push(row0 + 3 * k + a);
                    jj.push(col0 + 3 * k + bcol);
                    vv.push(-v);
                }
            }
        }
        cones.push(SecondOrderConeT(3));
    }
}

/// Membership in the exact CWC: does `y = sum_k (f_k, p_k x f_k)` have a solution with every `f_k` in its
/// Lorentz friction cone?
pub struct ExactCwc {
    rays: WrenchRays,
    solver: DefaultSolver<f64>,
    b: Vec<f64>,
}

impl ExactCwc {
    /// Builds the SOCP structure for the contact points of `rays` (the ray directions are not used).
    ///
    /// # Errors
    /// [`CwcError::ConicSolve`] if Clarabel rejects the data.
    pub fn new(rays: &WrenchRays) -> Result<Self, CwcError> {
        let k = rays.points.len();
        let nv = 3 * k;
        let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        wrench_rows(rays, 0, &mut ii, &mut jj, &mut vv);
        let mut cones = vec![ZeroConeT(6)];
        cone_rows(rays, 6, 0, &mut ii, &mut jj, &mut vv, &mut cones);
        let m = 6 + 3 * k;
        let a = CscMatrix::new_from_triplets(m, nv, ii, jj, vv);
        let p = CscMatrix::zeros((nv, nv));
        let mut b = vec![0.0; m];
        b[2] = 1.0;
        let solver =
            DefaultSolver::new(&p, &vec![0.0; nv], &a, &b, &cones, settings()?).map_err(|e| {
                CwcError::ConicSolve {
                    what: "exact CWC setup",
                    status: format!("{e:?}"),
                }
            })?;
        Ok(Self {
            rays: rays.clone(),
            solver,
            b,
        })
    }

    /// Whether `y` lies in the exact CWC (to Clarabel's feasibility tolerance, on the unit-normalised wrench).
    ///
    /// # Errors
    /// [`CwcError::NonFinite`] for a NaN wrench, [`CwcError::ConicSolve`] if Clarabel neither solves nor
    /// certifies infeasibility.
    pub fn contains(&mut self, y: &[f64; 6]) -> Result<bool, CwcError> {
        let norm = check_wrench(y)?;
        if norm == 0.0 {
            return Ok(true);
        }
        for (i, v) in y.iter().enumerate() {
            self.b[i] = v / norm;
        }
        self.solver
            .update_b(&self.b)
            .map_err(|e| CwcError::ConicSolve {
                what: "exact CWC update",
                status: format!("{e:?}"),
            })?;
        self.solver.solve();
        feasible(self.solver.solution.status, "exact CWC membership")
    }

    /// The largest `r` in `[0, r_max]` with `base + r dir` in the exact CWC (`base` must be inside).
    ///
    /// # Errors
    /// [`CwcError::NonFinite`], or [`CwcError::ConicSolve`] (also when `base` is outside).
    pub fn max_scale(&self, base: &[f64; 6], dir: &[f64; 6], r_max: f64) -> Result<f64, CwcError> {
        max_scale(&self.rays, true, base, dir, r_max)
    }
}

/// Membership in the linearized CWC: `y = Lambda w` with `w >= 0`.
pub struct LinearCwc {
    rays: WrenchRays,
    solver: DefaultSolver<f64>,
    b: Vec<f64>,
}

impl LinearCwc {
    /// Builds the LP structure on the rays.
    ///
    /// # Errors
    /// [`CwcError::ConicSolve`] if Clarabel rejects the data.
    pub fn new(rays: &WrenchRays) -> Result<Self, CwcError> {
        let nr = rays.len();
        let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        for (j, r) in rays.rays.iter().enumerate() {
            for (i, &v) in r.iter().enumerate() {
                ii.push(i);
                jj.push(j);
                vv.push(v);
            }
            ii.push(6 + j);
            jj.push(j);
            vv.push(-1.0);
        }
        let a = CscMatrix::new_from_triplets(6 + nr, nr, ii, jj, vv);
        let p = CscMatrix::zeros((nr, nr));
        let mut b = vec![0.0; 6 + nr];
        b[2] = 1.0;
        let cones = [ZeroConeT(6), NonnegativeConeT(nr)];
        let solver =
            DefaultSolver::new(&p, &vec![0.0; nr], &a, &b, &cones, settings()?).map_err(|e| {
                CwcError::ConicSolve {
                    what: "linear CWC setup",
                    status: format!("{e:?}"),
                }
            })?;
        Ok(Self {
            rays: rays.clone(),
            solver,
            b,
        })
    }

    /// Whether `y` is a non-negative combination of the rays.
    ///
    /// # Errors
    /// As [`ExactCwc::contains`].
    pub fn contains(&mut self, y: &[f64; 6]) -> Result<bool, CwcError> {
        let norm = check_wrench(y)?;
        if norm == 0.0 {
            return Ok(true);
        }
        for (i, v) in y.iter().enumerate() {
            self.b[i] = v / norm;
        }
        self.solver
            .update_b(&self.b)
            .map_err(|e| CwcError::ConicSolve {
                what: "linear CWC update",
                status: format!("{e:?}"),
            })?;
        self.solver.solve();
        feasible(self.solver.solution.status, "linear CWC membership")
    }

    /// The largest `r` in `[0, r_max]` with `base + r dir` in the linearized CWC.
    ///
    /// # Errors
    /// As [`ExactCwc::max_scale`].
    pub fn max_scale(&self, base: &[f64; 6], dir: &[f64; 6], r_max: f64) -> Result<f64, CwcError> {
        max_scale(&self.rays, false, base, dir, r_max)
    }
}

/// `max r` s.t. `base + r dir` in the (exact or linear) CWC, `0 <= r <= r_max`: one conic program.
fn max_scale(
    rays: &WrenchRays,
    exact: bool,
    base: &[f64; 6],
    dir: &[f64; 6],
    r_max: f64,
) -> Result<f64, CwcError> {
    let nb = check_wrench(base)?;
    check_wrench(dir)?;
    if !(r_max.is_finite() && r_max > 0.0) {
        return Err(CwcError::InvalidParameter {
            field: "r_max",
            value: r_max,
            reason: "must be finite and > 0",
        });
    }
    let s = if nb > 0.0 { 1.0 / nb } else { 1.0 };
    let nf = if exact {
        3 * rays.points.len()
    } else {
        rays.len()
    };
    let nv = nf + 1;
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    let mut cones = vec![ZeroConeT(6)];
    let mut m = 6;
    if exact {
        wrench_rows(rays, 0, &mut ii, &mut jj, &mut vv);
        cone_rows(rays, 6, 0, &mut ii, &mut jj, &mut vv, &mut cones);
        m += nf;
    } else {
        for (j, r) in rays.rays.iter().enumerate() {
            for (i, &v) in r.iter().enumerate() {
                ii.push(i);
                jj.push(j);
                vv.push(v);
            }
            ii.push(6 + j);
            jj.push(j);
            vv.push(-1.0);
        }
        cones.push(NonnegativeConeT(nf));
        m += nf;
    }
    // Wrench rows: sum(...) - r dir = base.
    for (i, &v) in dir.iter().enumerate() {
        ii.push(i);
        jj.push(nf);
        vv.push(-v * s);
    }
    // 0 <= r <= r_max as two non-negative rows.
    ii.push(m);
    jj.push(nf);
    vv.push(-1.0);
    ii.push(m + 1);
    jj.push(nf);
    vv.push(1.0);
    cones.push(NonnegativeConeT(2));
    let mut b = vec![0.0; m + 2];
    for i in 0..6 {
        b[i] = base[i] * s;
    }
    b[m + 1] = r_max;
    let a = CscMatrix::new_from_triplets(m + 2, nv, ii, jj, vv);
    let p = CscMatrix::zeros((nv, nv));
    let mut q = vec![0.0; nv];
    q[nf] = -1.0;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings()?).map_err(|e| {
        CwcError::ConicSolve {
            what: "CWC ray scale setup",
            status: format!("{e:?}"),
        }
    })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Ok(solver.solution.x[nf].clamp(0.0, r_max))
        }
        st => Err(CwcError::ConicSolve {
            what: "CWC ray scale",
            status: format!("{st:?}"),
        }),
    }
}
