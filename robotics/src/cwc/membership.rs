//! Membership in the exact CWC (SOCP feasibility) and in the linearized CWC (LP on ray weights).
//!
//! Each checker builds its Clarabel problem once (the constraint matrix depends only on the contacts);
//! a query only rewrites `b` (the wrench, normalised to unit length since cones are scale invariant) with
//! `update_b` and re-solves. Presolve is disabled so the data update is allowed. Membership is decided by
//! a depth program (always feasible and bounded) rather than a feasibility problem: see `DepthProgram`.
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

/// The depth program shared by both checkers, built once:
/// `min t  s.t.  W x = y / |y| + t e,  x in K,  t >= -1`, with `e` a unit wrench interior to the cone.
/// It is always feasible and bounded, so the interior-point method ends at an optimum (pure feasibility
/// problems stall near the boundary); `y` is inside iff `t* <= 0`, and `-t*` is a depth.
struct DepthProgram {
    solver: DefaultSolver<f64>,
    b: Vec<f64>,
    t_index: usize,
    what: &'static str,
}

impl DepthProgram {
    #[allow(clippy::too_many_arguments)]
    fn new(
        nx: usize,
        mut ii: Vec<usize>,
        mut jj: Vec<usize>,
        mut vv: Vec<f64>,
        mut cones: Vec<SupportedConeT<f64>>,
        rows: usize,
        interior: &[f64; 6],
        what: &'static str,
    ) -> Result<Self, CwcError> {
        let en = interior.iter().map(|v| v * v).sum::<f64>().sqrt();
        for (i, &v) in interior.iter().enumerate() {
            ii.push(i);
            jj.push(nx);
            vv.push(-v / en);
        }
        ii.push(rows);
        jj.push(nx);
        vv.push(-1.0);
        cones.push(NonnegativeConeT(1));
        let nv = nx + 1;
        let a = CscMatrix::new_from_triplets(rows + 1, nv, ii, jj, vv);
        let p = CscMatrix::zeros((nv, nv));
        let mut q = vec![0.0; nv];
        q[nx] = 1.0;
        let mut b = vec![0.0; rows + 1];
        b[rows] = 1.0;
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings()?).map_err(|e| {
            CwcError::ConicSolve {
                what,
                status: format!("{e:?}"),
            }
        })?;
        Ok(Self {
            solver,
            b,
            t_index: nx,
            what,
        })
    }

    /// `t*` for the unit-normalised wrench (`-1` for `y = 0`).
    fn depth(&mut self, y: &[f64; 6]) -> Result<f64, CwcError> {
        let norm = check_wrench(y)?;
        if norm == 0.0 {
            return Ok(-1.0);
        }
        for (i, v) in y.iter().enumerate() {
            self.b[i] = v / norm;
        }
        self.solver
            .update_b(&self.b)
            .map_err(|e| CwcError::ConicSolve {
                what: self.what,
                status: format!("{e:?}"),
            })?;
        self.solver.solve();
        match self.solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok(self.solver.solution.x[self.t_index])
            }
            s => Err(CwcError::ConicSolve {
                what: self.what,
                status: format!("{s:?}"),
            }),
        }
    }
}

/// Tolerance on `t*` for membership: a unit wrench at depth below `1e-9` counts as inside (solver accuracy).
pub const DEPTH_TOLERANCE: f64 = 1e-9;

/// Membership in the exact CWC: does `y = sum_k (f_k, p_k x f_k)` have a solution with every `f_k` in its
/// Lorentz friction cone?
pub struct ExactCwc {
    rays: WrenchRays,
    program: DepthProgram,
}

impl ExactCwc {
    /// Builds the SOCP structure for the contact points of `rays` (the ray directions are not used).
    ///
    /// # Errors
    /// [`CwcError::ConicSolve`] if Clarabel rejects the data.
    pub fn new(rays: &WrenchRays) -> Result<Self, CwcError> {
        let k = rays.points.len();
        let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        wrench_rows(rays, 0, &mut ii, &mut jj, &mut vv);
        let mut cones = vec![ZeroConeT(6)];
        cone_rows(rays, 6, 0, &mut ii, &mut jj, &mut vv, &mut cones);
        // Interior wrench: unit normal forces at every point (each strictly inside its cone).
        let mut e = [0.0; 6];
        for (p, f) in rays.points.iter().zip(&rays.frames) {
            let w =
                super::rays::wrench(&nalgebra::Vector3::from(*p), &nalgebra::Vector3::from(f[2]));
            for i in 0..6 {
                e[i] += w[i];
            }
        }
        let program = DepthProgram::new(
            3 * k,
            ii,
            jj,
            vv,
            cones,
            6 + 3 * k,
            &e,
            "exact CWC membership",
        )?;
        Ok(Self {
            rays: rays.clone(),
            program,
        })
    }

    /// The depth `t*` of the unit-normalised wrench (`<= 0` inside; see [`DEPTH_TOLERANCE`]).
    ///
    /// # Errors
    /// [`CwcError::NonFinite`] for a NaN wrench, [`CwcError::ConicSolve`] if Clarabel fails.
    pub fn depth(&mut self, y: &[f64; 6]) -> Result<f64, CwcError> {
        self.program.depth(y)
    }

    /// Whether `y` lies in the exact CWC.
    ///
    /// # Errors
    /// As [`Self::depth`].
    pub fn contains(&mut self, y: &[f64; 6]) -> Result<bool, CwcError> {
        Ok(self.program.depth(y)? <= DEPTH_TOLERANCE)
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
    program: DepthProgram,
}

impl LinearCwc {
    /// Builds the LP structure on the rays.
    ///
    /// # Errors
    /// [`CwcError::ConicSolve`] if Clarabel rejects the data.
    pub fn new(rays: &WrenchRays) -> Result<Self, CwcError> {
        let nr = rays.len();
        let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        let mut e = [0.0; 6];
        for (j, r) in rays.rays.iter().enumerate() {
            for (i, &v) in r.iter().enumerate() {
                ii.push(i);
                jj.push(j);
                vv.push(v);
                e[i] += v;
            }
            ii.push(6 + j);
            jj.push(j);
            vv.push(-1.0);
        }
        // Interior wrench: the sum of the rays (interior when they span R^6).
        let cones = vec![ZeroConeT(6), NonnegativeConeT(nr)];
        let program =
            DepthProgram::new(nr, ii, jj, vv, cones, 6 + nr, &e, "linear CWC membership")?;
        Ok(Self {
            rays: rays.clone(),
            program,
        })
    }

    /// The depth `t*` of the unit-normalised wrench (`<= 0` inside).
    ///
    /// # Errors
    /// As [`ExactCwc::depth`].
    pub fn depth(&mut self, y: &[f64; 6]) -> Result<f64, CwcError> {
        self.program.depth(y)
    }

    /// Whether `y` is a non-negative combination of the rays.
    ///
    /// # Errors
    /// As [`ExactCwc::depth`].
    pub fn contains(&mut self, y: &[f64; 6]) -> Result<bool, CwcError> {
        Ok(self.program.depth(y)? <= DEPTH_TOLERANCE)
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
