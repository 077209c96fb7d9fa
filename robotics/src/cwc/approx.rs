//! Outer and inner Lorentz approximations of the CWC (thesis §4.4.2-4.4.3, Fig. 4.6).
//!
//! A Lorentz cone of R^6 is written (eq. 4.16, centred form `b = 0`) as
//! `K = { y : || L (I - d d^T) y || <= d^T y }` with `d` a unit 6-vector (the axis, the normal of the
//! conic section `Pi = {d^T y = 1}`) and `L` a 5x6 matrix whose rows span the orthogonal complement of `d`:
//! `L = C^T U^T` where `U` (6x5) is an orthonormal basis of `d`-perp and `C C^T = Q` the shape of the
//! section ellipsoid `E = {d + U z : z^T Q z <= 1}`. The inner cone of factor `alpha` shrinks the section
//! about its centre: `|| L (I - d d^T) y || <= alpha d^T y`, one `SecondOrderConeT(6)` on
//! `(alpha d^T y, L (I - d d^T) y)`.
//!
//! The outer cone is built from the rays `lambda_i` of the linearized CWC by the four steps of §4.4.2:
//! 1. the initial direction from the QP (4.18) `min 1/2 sum ||d - lambda_i||^2, Lambda^T d >= margin`
//!    (its unconstrained minimiser, the mean ray, is returned directly when it is strictly feasible);
//! 2. the Löwner-John ellipsoid (4.19) of the rays' intersections with `{n^T y = 1}`;
//! 3. the direction `d*` on the intersection of the bisecting hyperplanes of the ellipsoid's antipodal
//!    points (the eigen-axes of Q); steps 2-3 are repeated until the Löwner-John ellipsoid is centred on the
//!    axis (`||c||_Q <= center_tol`), which makes John's theorem apply to the final section;
//! 4. the minimum-volume ellipsoid centred at `d*` enclosing the rays' intersections with `{d*^T y = 1}`.
//!
//! Guarantees: every ray is inside the outer cone, so the linearized CWC is; by John's theorem the section
//! ellipsoid shrunk by `1/5` (the section's dimension) lies in the convex hull of the projected rays, so the
//! `alpha = 1/5` cone lies in the linearized CWC, which lies in the exact CWC (rays on the Lorentz surfaces).
//! `1/sqrt(5)` would suffice for a hull symmetric about its centre.
//!
//! The exact and linearized CWC are sets independent of coordinates; the Lorentz approximation is not:
//! the QP of step (i) and the Löwner-John ellipsoid's centring are Euclidean notions in wrench space, so the
//! result depends on the torque reference point and on the relative units of force and torque (N and N m
//! here). The computation therefore runs in the cone's own frame, torques about the centroid of the contact
//! points ([`WrenchCone::origin`]): translating every contact by the same vector translates the cone and
//! nothing else (the result is translation invariant, where torques about the world origin made a phase
//! 70 m away fail), and [`WrenchCone::rows`] maps world wrenches (torques about the world origin, eq. 4.5)
//! into it. `initial_direction`, the ellipsoids, `basis` and `d` are in that frame. Both guarantees above
//! hold in any coordinates.
//!
//! If the refinement cap is hit before centring, [`LorentzApproximation::center_offset`] says by how much
//! the section is off-centre; John's 1/5 guarantee then holds only up to that offset.
//!
//! ## Scaling
//! Cones are invariant under a positive scaling of `y`: with forces and torques both in body-weight units
//! (`y~ = y / (m |g|)`, the OCP's scaling) the same rows apply to `y~` unchanged. With different factors,
//! `y = S y~`, `S = diag(s_f I_3, s_tau I_3)`, the constraint on `y~` is `R S y~ in SOC(6)` where `R` are
//! the rows of [`WrenchCone::rows`]: see [`WrenchCone::rows_scaled`] (the result is a general SOC(6) row
//! block, no longer of the `(d, L)` form unless `s_f = s_tau`).
// Index loops mirror the matrix formulas of the thesis in these small dense kernels.
#![allow(clippy::needless_range_loop)]
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::NonnegativeConeT,
};
use nalgebra::{DMatrix, Matrix6, SMatrix, Vector6};
use serde::{Deserialize, Serialize};

use super::ellipsoid::{Ellipsoid, MveeSettings, MveeSolver};
use super::{CwcError, WrenchRays};

/// Settings of the approximation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ApproxSettings {
    /// Rays per friction cone (the thesis uses 4).
    pub rays_per_cone: usize,
    /// Margin of the QP (4.18b) on unit rays: `lambda_i^T d >= margin` (the thesis's strict inequality).
    pub qp_margin: f64,
    /// MVEE algorithm settings.
    pub mvee: MveeSettings,
    /// Maximum number of (ii)-(iii) refinements after the first.
    pub max_refinements: usize,
    /// Centring tolerance: stop refining when the Löwner-John centre is within this distance of the axis,
    /// measured in the ellipsoid's own metric.
    pub center_tol: f64,
}

impl Default for ApproxSettings {
    fn default() -> Self {
        Self {
            rays_per_cone: 4,
            qp_margin: 1e-2,
            mvee: MveeSettings::default(),
            max_refinements: 30,
            center_tol: 1e-5,
        }
    }
}

/// One Lorentz cone of wrenches as plain data: `(alpha d^T y_o, L (I - d d^T) y_o) in
/// SecondOrderConeT(6)`, where `y_o = (f, tau - origin x f)` is the wrench with its torque taken about
/// `origin` (the centroid of the contact points: the cone's own frame, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WrenchCone {
    /// Unit axis `d` (wrench coordinates about `origin`).
    pub d: [f64; 6],
    /// The 5x6 matrix `L` (rows orthogonal to `d`).
    pub l: [[f64; 6]; 5],
    /// Shrink factor: 1 for the outer cone, in `[1/5, 1/sqrt(5)]` for a safe inner cone.
    pub alpha: f64,
    /// The point (world, m) the cone's torques are taken about.
    #[serde(default)]
    pub origin: [f64; 3],
}

/// `o x f`.
fn cross3(o: &[f64; 3], f: &[f64]) -> [f64; 3] {
    [
        o[1] * f[2] - o[2] * f[1],
        o[2] * f[0] - o[0] * f[2],
        o[0] * f[1] - o[1] * f[0],
    ]
}

impl WrenchCone {
    /// A world wrench (torque about the world origin) in the cone's coordinates (torque about
    /// [`Self::origin`]).
    pub fn to_local(&self, y: &[f64; 6]) -> [f64; 6] {
        let t = cross3(&self.origin, &y[..3]);
        [y[0], y[1], y[2], y[3] - t[0], y[4] - t[1], y[5] - t[2]]
    }

    /// A wrench in the cone's coordinates back to the world's (torque about the world origin).
    pub fn to_world(&self, y: &[f64; 6]) -> [f64; 6] {
        let t = cross3(&self.origin, &y[..3]);
        [y[0], y[1], y[2], y[3] + t[0], y[4] + t[1], y[5] + t[2]]
    }

    /// The 6 rows of the conic constraint on world wrenches (torque about the world origin, as the
    /// OCP's controls): row 0 = `alpha d^T T`, rows 1..6 = `L (I - d d^T) T`, with `T` the change of
    /// torque reference point `y -> (f, tau - origin x f)`.
    pub fn rows(&self) -> [[f64; 6]; 6] {
        let d = Vector6::from(self.d);
        let proj = Matrix6::identity() - d * d.transpose();
        let mut local = [[0.0; 6]; 6];
        for (j, v) in local[0].iter_mut().enumerate() {
            *v = self.alpha * self.d[j];
        }
        for r in 0..5 {
            let lr = SMatrix::<f64, 1, 6>::from_row_slice(&self.l[r]) * proj;
            for j in 0..6 {
                local[r + 1][j] = lr[j];
            }
        }
        // Row times T: the torque columns stay, the force columns gain -row_tau . [origin]_x.
        let o = &self.origin;
        let skew = [[0.0, -o[2], o[1]], [o[2], 0.0, -o[0]], [-o[1], o[0], 0.0]];
        let mut out = local;
        for (row, l) in out.iter_mut().zip(&local) {
            for j in 0..3 {
                row[j] = l[j] - (0..3).map(|k| l[3 + k] * skew[k][j]).sum::<f64>();
            }
        }
        out
    }

    /// The rows for the scaled wrench `y~` with `y = (s_f f~, s_tau tau~)`: column scaling of [`Self::rows`].
    pub fn rows_scaled(&self, force_scale: f64, torque_scale: f64) -> [[f64; 6]; 6] {
        let mut r = self.rows();
        for row in r.iter_mut() {
            for (j, v) in row.iter_mut().enumerate() {
                *v *= if j < 3 { force_scale } else { torque_scale };
            }
        }
        r
    }

    /// The same cone with another shrink factor.
    pub fn with_alpha(&self, alpha: f64) -> Self {
        Self { alpha, ..*self }
    }

    /// `alpha d^T y_o - || L y_o ||` of a world wrench `y` (`y_o` about [`Self::origin`]):
    /// non-negative inside (in the units of `y`). No allocation.
    #[inline]
    pub fn margin(&self, y: &[f64; 6]) -> f64 {
        let y = &self.to_local(y);
        let mut s0 = 0.0;
        for j in 0..6 {
            s0 += self.d[j] * y[j];
        }
        let mut n2 = 0.0;
        for row in &self.l {
            let mut v = 0.0;
            for j in 0..6 {
                v += row[j] * y[j];
            }
            n2 += v * v;
        }
        self.alpha * s0 - n2.sqrt()
    }

    /// Membership with an absolute tolerance `tol` on [`Self::margin`].
    #[inline]
    pub fn contains(&self, y: &[f64; 6], tol: f64) -> bool {
        self.margin(y) >= -tol
    }
}

/// The result of the four-step procedure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LorentzApproximation {
    /// Step (i): the initial direction `n` (unit).
    pub initial_direction: [f64; 6],
    /// Whether step (i) needed the QP (false: the mean ray was strictly feasible, hence the QP's optimum).
    pub qp_used: bool,
    /// Step (ii): the Löwner-John ellipsoid in the initial plane (5-D coordinates on its basis).
    pub initial_ellipsoid: Ellipsoid,
    /// Number of (ii)-(iii) rounds until the Löwner-John ellipsoid was centred.
    pub refinements: usize,
    /// Centre offset `||c||_Q` of the last Löwner-John ellipsoid, in the final plane.
    pub center_offset: f64,
    /// Step (iv): shape `Q*` of the centred section ellipsoid in the final plane's basis.
    pub shape: DMatrix<f64>,
    /// Orthonormal basis `U` of `d*`-perp, as 5 rows of length 6 (`U^T`).
    pub basis: [[f64; 6]; 5],
    /// The outer cone (alpha = 1).
    pub outer: WrenchCone,
    /// log(volume / unit-ball volume) of the final section ellipsoid.
    pub log_volume: f64,
    /// Total MVEE iterations.
    pub mvee_iterations: usize,
}

/// The iteration cap of the rank check's SVD (nalgebra's default, 0, is no cap).
const SVD_MAX_ITERATIONS: usize = 1000;

/// The default inner factor used in the thesis experiments.
pub const DEFAULT_ALPHA: f64 = 0.3;

impl LorentzApproximation {
    /// Runs the four steps on the rays.
    ///
    /// # Errors
    /// [`CwcError::NotPointed`] when no hyperplane cuts all rays, [`CwcError::NotFullDimensional`] when the
    /// rays do not span R^6, [`CwcError::EllipsoidNotConverged`] or [`CwcError::ConicSolve`] on solver failure.
    pub fn compute(rays: &WrenchRays, settings: &ApproxSettings) -> Result<Self, CwcError> {
        if rays.rays.iter().flatten().any(|v| !v.is_finite()) {
            return Err(CwcError::NonFinite { what: "rays" });
        }
        // The cone's frame: torques about the contact points' centroid, so that the result does not
        // depend on where the contacts are (70 m away, the world-origin torques would dwarf the
        // forces and the ellipsoid would be needle-thin).
        let np = rays.points.len().max(1) as f64;
        let mut origin = [0.0; 3];
        for p in &rays.points {
            for k in 0..3 {
                origin[k] += p[k] / np;
            }
        }
        let local = WrenchCone {
            d: [0.0; 6],
            l: [[0.0; 6]; 5],
            alpha: 1.0,
            origin,
        };
        let lam = DMatrix::from_fn(6, rays.len(), |i, j| {
            let y = local.to_local(&rays.rays[j]);
            // Scaled by the largest entry first, so that the norm of a huge ray does not overflow.
            let m = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let n = y.iter().map(|v| (v / m) * (v / m)).sum::<f64>().sqrt();
            y[i] / m / n
        });
        // A zero ray, or one whose local torques overflow, has no direction; nalgebra's SVD would
        // iterate forever on a NaN.
        if lam.iter().any(|v| !v.is_finite()) {
            return Err(CwcError::NonFinite {
                what: "normalized rays (a zero ray, or torques too large for f64)",
            });
        }
        // The rays must span R^6 for a cone with a 5-D elliptic section (one or two point contacts do not).
        // The iteration cap is a guard: on finite entries the SVD converges in a few dozen sweeps.
        let rank_ratio = match lam
            .clone()
            .try_svd(false, false, f64::EPSILON, SVD_MAX_ITERATIONS)
        {
            Some(svd) if lam.ncols() >= 6 => svd.singular_values.min() / svd.singular_values.max(),
            _ => 0.0,
        };
        if rank_ratio.is_nan() || rank_ratio <= 1e-9 {
            return Err(CwcError::NotFullDimensional { rank_ratio });
        }
        let (n0, qp_used) = initial_direction_impl(&lam, settings.qp_margin)?;
        let mut mvee = MveeSolver::new(settings.mvee);
        mvee.warm_start = true;
        let mut iterations = 0;
        let mut n = n0;
        let mut initial = None;
        let mut refinements = 0;
        let mut offset;
        loop {
            let u = complement_basis(&n);
            let z = project(&lam, &n, &u)?;
            let e = mvee.general(&z)?;
            iterations += mvee.iterations;
            offset = e.center.dot(&(&e.shape * &e.center)).max(0.0).sqrt();
            if initial.is_none() {
                initial = Some(e.clone());
            }
            if offset <= settings.center_tol || refinements >= settings.max_refinements {
                break;
            }
            n = bisector_direction(&n, &u, &e)?;
            refinements += 1;
        }
        // Step (iv): the centred ellipsoid in the final plane.
        let u = complement_basis(&n);
        let z = project(&lam, &n, &u)?;
        let mut e = mvee.centered(&z)?;
        iterations += mvee.iterations;
        // The MVEE stops at a tolerance, so a point may sit at level 1 + O(tol): scale the ellipsoid to the
        // largest level so every ray is inside the outer cone exactly (up to rounding).
        let max_level = (0..z.ncols())
            .map(|j| {
                let c = z.column(j);
                c.dot(&(&e.shape * c))
            })
            .fold(0.0_f64, f64::max);
        if max_level > 1.0 {
            e.shape /= max_level;
        }
        let chol = e
            .shape
            .clone()
            .cholesky()
            .ok_or(CwcError::NotFullDimensional { rank_ratio: 0.0 })?;
        let c = chol.l(); // Q = C C^T, so z^T Q z = ||C^T z||^2.
        let ut = u.transpose(); // 5x6
        let lmat = c.transpose() * &ut;
        let mut l = [[0.0; 6]; 5];
        let mut basis = [[0.0; 6]; 5];
        for r in 0..5 {
            for j in 0..6 {
                l[r][j] = lmat[(r, j)];
                basis[r][j] = ut[(r, j)];
            }
        }
        Ok(Self {
            initial_direction: n0.into(),
            qp_used,
            initial_ellipsoid: initial.ok_or(CwcError::NoContacts)?,
            refinements,
            center_offset: offset,
            log_volume: e.log_volume_ratio(),
            shape: e.shape,
            basis,
            outer: WrenchCone {
                d: n.into(),
                l,
                alpha: 1.0,
                origin,
            },
            mvee_iterations: iterations,
        })
    }

    /// The inner cone of factor `alpha`.
    ///
    /// # Errors
    /// [`CwcError::InvalidParameter`] unless `0 < alpha <= 1`.
    pub fn inner(&self, alpha: f64) -> Result<WrenchCone, CwcError> {
        if !(alpha.is_finite() && alpha > 0.0 && alpha <= 1.0) {
            return Err(CwcError::InvalidParameter {
                field: "alpha",
                value: alpha,
                reason: "must lie in (0, 1]; [1/5, 1/sqrt(5)] for a safe inner cone",
            });
        }
        Ok(self.outer.with_alpha(alpha))
    }
}

/// Step (i) on its own: the QP (4.18) `min 1/2 sum ||d - lambda_i||^2` s.t. `lambda_i^T d >= margin` on the
/// unit rays. Returns the optimal `d` normalised to unit length and whether Clarabel was needed (the mean
/// ray, the unconstrained minimiser, is returned directly when it is feasible).
///
/// # Errors
/// [`CwcError::NotPointed`] if the QP is infeasible, [`CwcError::ConicSolve`] on solver failure.
pub fn initial_direction(rays: &WrenchRays, margin: f64) -> Result<([f64; 6], bool), CwcError> {
    let lam = DMatrix::from_fn(6, rays.len(), |i, j| rays.rays[j][i]);
    let (d, used) = initial_direction_impl(&lam, margin)?;
    Ok((d.into(), used))
}

/// Step (i): the QP (4.18) on unit rays. Returns the unit direction and whether Clarabel was needed.
fn initial_direction_impl(
    lam: &DMatrix<f64>,
    margin: f64,
) -> Result<(Vector6<f64>, bool), CwcError> {
    let nr = lam.ncols();
    let sum: Vector6<f64> = Vector6::from_fn(|i, _| lam.row(i).sum());
    let mean = sum / nr as f64;
    let feasible = |d: &Vector6<f64>| (0..nr).all(|j| lam.column(j).dot(d) >= margin);
    if feasible(&mean) {
        return Ok((mean.normalize(), false));
    }
    let p =
        CscMatrix::new_from_triplets(6, 6, (0..6).collect(), (0..6).collect(), vec![nr as f64; 6]);
    let q: Vec<f64> = (0..6).map(|i| -sum[i]).collect();
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..nr {
        for c in 0..6 {
            ii.push(r);
            jj.push(c);
            vv.push(-lam[(c, r)]);
        }
    }
    let a = CscMatrix::new_from_triplets(nr, 6, ii, jj, vv);
    let b = vec![-margin; nr];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| CwcError::ConicSolve {
            what: "direction QP settings",
            status: format!("{e:?}"),
        })?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &[NonnegativeConeT(nr)], settings)
        .map_err(|e| CwcError::ConicSolve {
            what: "direction QP setup",
            status: format!("{e:?}"),
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let d = Vector6::from_column_slice(&solver.solution.x);
            Ok((d.normalize(), true))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Err(CwcError::NotPointed {
                detail: "the direction QP (4.18) is infeasible".into(),
            })
        }
        s => Err(CwcError::ConicSolve {
            what: "direction QP",
            status: format!("{s:?}"),
        }),
    }
}

/// An orthonormal basis of `n`-perp (6x5), from the Householder reflection mapping `e_0` to `-+n`.
fn complement_basis(n: &Vector6<f64>) -> DMatrix<f64> {
    let s = if n[0] >= 0.0 { 1.0 } else { -1.0 };
    let mut v = *n;
    v[0] += s;
    let h = Matrix6::identity() - v * v.transpose() * (2.0 / v.norm_squared());
    DMatrix::from_fn(6, 5, |i, j| h[(i, j + 1)])
}

/// Rays' intersections with `{n^T y = 1}` in the coordinates of `u`: `z_i = U^T lambda_i / (n^T lambda_i)`.
fn project(
    lam: &DMatrix<f64>,
    n: &Vector6<f64>,
    u: &DMatrix<f64>,
) -> Result<DMatrix<f64>, CwcError> {
    let mut z = u.transpose() * lam;
    for j in 0..lam.ncols() {
        let s = lam.column(j).dot(n);
        if s <= 1e-9 {
            return Err(CwcError::NotPointed {
                detail: format!("ray {j} has d.lambda = {s:.3e}"),
            });
        }
        z.column_mut(j).unscale_mut(s);
    }
    Ok(z)
}

/// Step (iii): the direction on every bisecting hyperplane of the antipodal points of `e` (plane `n`).
fn bisector_direction(
    n: &Vector6<f64>,
    u: &DMatrix<f64>,
    e: &Ellipsoid,
) -> Result<Vector6<f64>, CwcError> {
    // nalgebra's eigensolvers iterate forever on a NaN: check first.
    if e.shape
        .iter()
        .chain(e.center.iter())
        .any(|v| !v.is_finite())
    {
        return Err(CwcError::NonFinite {
            what: "Löwner-John ellipsoid",
        });
    }
    let eig = e.shape.clone().symmetric_eigen();
    let mut w = Matrix6::zeros();
    for k in 0..eig.eigenvalues.len() {
        let ev = eig.eigenvalues[k];
        if ev.is_nan() || ev <= 0.0 {
            return Err(CwcError::NotFullDimensional { rank_ratio: 0.0 });
        }
        let r = 1.0 / ev.sqrt();
        let axis = eig.eigenvectors.column(k);
        let plus = u * (&e.center + axis * r);
        let minus = u * (&e.center - axis * r);
        let ap = Vector6::from_fn(|i, _| n[i] + plus[i]);
        let am = Vector6::from_fn(|i, _| n[i] + minus[i]);
        // The bisecting hyperplane through the apex reflects one ray onto the other: normal = a+/|a+| - a-/|a-|.
        let wk = ap.normalize() - am.normalize();
        w += wk * wk.transpose();
    }
    if w.iter().any(|v| !v.is_finite()) {
        return Err(CwcError::NonFinite {
            what: "bisector normals",
        });
    }
    let eig6 = w.symmetric_eigen();
    let (imin, _) =
        eig6.eigenvalues
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |(bi, bv), (i, &v)| {
                    if v < bv { (i, v) } else { (bi, bv) }
                },
            );
    let mut d: Vector6<f64> = eig6.eigenvectors.column(imin).into_owned();
    if d.dot(n) < 0.0 {
        d = -d;
    }
    Ok(d.normalize())
}
