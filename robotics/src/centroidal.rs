//! Centroidal dynamics (thesis §4.2.4, eqs. 4.4 and 4.5), generic over the scalar.
//!
//! State `x = (c, c_dot, l)` (9 entries): CoM position, CoM velocity and the angular momentum about the
//! CoM **per unit mass**, `l = L_c / m` (m²/s). Gravity is `g = (0, 0, -9.81)`.
//!
//! Controls are in **body-weight units** (`m |g|`), so they are O(1) whatever the robot's mass:
//! - wrench control `u_c = (f~, tau~)` with `f_c = m |g| f~`, `tau_c = m |g| tau~` (torque about the
//!   world origin, as in [`crate::cwc`]); eq. 4.5 becomes
//!   `c_ddot = |g| f~ + g`, `l_dot = |g| (tau~ - c x f~)`;
//! - force control `u_f = (f~_1, ..., f~_K)`, one 3-vector per contact point `p_k` (world frame);
//!   eq. 4.4 becomes `c_ddot = |g| sum f~_k + g`, `l_dot = |g| sum (p_k - c) x f~_k`.
//!   [`ForceDynamics`] is that model; the locomotion OCP writes it as [`CentroidalDynamics::Forces`], the
//!   wrench followed by the point forces and tied to them by linking rows, so that its dynamics read 6
//!   controls only.
//!
//! Both are affine in the control (eq. 4.8) and bilinear in `(c, u)`. Dividing eq. 4.4b by `m` removes
//! the mass from the model: the same OCP serves every robot up to its contact geometry, and the cones
//! are unchanged (they are invariant under positive scaling, see [`crate::cwc::approx`]).
// Index loops over parallel small arrays read closer to the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
use ocp::{Dynamics, Scalar};
use serde::{Deserialize, Serialize};

/// Standard gravity `|g|` (m/s²).
pub const G0: f64 = 9.81;
/// Number of centroidal states.
pub const NX: usize = 9;

/// `a x b` for any scalar.
#[inline]
pub fn cross<D: Scalar>(a: [D; 3], b: [D; 3]) -> [D; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `(∂(a x b)/∂a, ∂(a x b)/∂b)`, row-major 3 x 3 each.
#[inline]
fn cross_jacobians(a: [f64; 3], b: [f64; 3]) -> ([[f64; 3]; 3], [[f64; 3]; 3]) {
    (
        [[0.0, b[2], -b[1]], [-b[2], 0.0, b[0]], [b[1], -b[0], 0.0]],
        [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]],
    )
}

/// Writes the Jacobian of the rates `(c_ddot, l_dot)` with respect to `[x, u, p]` (`nn` columns) into
/// rows `row0..row0 + 6` of the row-major `jac` (zeros included). Both rates are bilinear in `(c, u)`:
/// `c_ddot` depends on the forces only, `l_dot` on the CoM position and the controls.
fn rates_jacobian(
    points: Option<&[[f64; 3]]>,
    x: &[f64],
    u: &[f64],
    jac: &mut [f64],
    nn: usize,
    row0: usize,
) {
    jac[row0 * nn..(row0 + 6) * nn].fill(0.0);
    let c = [x[0], x[1], x[2]];
    let mut set = |r: usize, col: usize, v: f64| jac[(row0 + r) * nn + col] = v;
    match points {
        None => {
            // c_ddot = |g| f~ + g, l_dot = |g| (tau~ - c x f~).
            let f = [u[0], u[1], u[2]];
            let (dc, df) = cross_jacobians(c, f);
            for i in 0..3 {
                set(i, NX + i, G0);
                set(3 + i, NX + 3 + i, G0);
                for j in 0..3 {
                    set(3 + i, j, -G0 * dc[i][j]);
                    set(3 + i, NX + j, -G0 * df[i][j]);
                }
            }
        }
        Some(points) => {
            // c_ddot = |g| sum f~_k + g, l_dot = |g| sum (p_k - c) x f~_k.
            let mut fsum = [0.0; 3];
            for (k, p) in points.iter().enumerate() {
                let f = [u[3 * k], u[3 * k + 1], u[3 * k + 2]];
                let r = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
                let (_, df) = cross_jacobians(r, f);
                for i in 0..3 {
                    fsum[i] += f[i];
                    set(i, NX + 3 * k + i, G0);
                    for j in 0..3 {
                        set(3 + i, NX + 3 * k + j, G0 * df[i][j]);
                    }
                }
            }
            // ∂/∂c of sum (p_k - c) x f_k = -∂(r x F)/∂r with F = sum f_k.
            let (dr, _) = cross_jacobians(c, fsum);
            for i in 0..3 {
                for j in 0..3 {
                    set(3 + i, j, -G0 * dr[i][j]);
                }
            }
        }
    }
}

/// The full Jacobian `[∂f/∂x, ∂f/∂u, ∂f/∂p]` (`NX x nn`, row-major) of the centroidal dynamics.
fn dynamics_jacobian(
    points: Option<&[[f64; 3]]>,
    x: &[f64],
    u: &[f64],
    jac: &mut [f64],
    nn: usize,
) {
    jac[..3 * nn].fill(0.0);
    for i in 0..3 {
        jac[i * nn + 3 + i] = 1.0;
    }
    rates_jacobian(points, x, u, jac, nn, 3);
}

/// Which control input drives the centroidal dynamics.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
#[serde(deny_unknown_fields)]
pub enum ControlKind {
    /// `u_c = (f~, tau~)` with the phase's inner CWC (eq. 4.5).
    #[default]
    Wrench,
    /// `u_f`: one force per contact point with its exact friction cone (eq. 4.4).
    Forces,
}

impl std::str::FromStr for ControlKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "wrench" | "u_c" => Ok(Self::Wrench),
            "forces" | "force" | "u_f" => Ok(Self::Forces),
            other => Err(format!(
                "unknown control `{other}` (expected wrench or forces)"
            )),
        }
    }
}

/// CoM acceleration and angular-momentum rate (per unit mass) under wrench control, eq. 4.5.
#[inline]
pub fn wrench_rates<D: Scalar>(x: &[D], u: &[D]) -> ([D; 3], [D; 3]) {
    let c = [x[0], x[1], x[2]];
    let f = [u[0], u[1], u[2]];
    let cf = cross(c, f);
    let acc = [f[0] * G0, f[1] * G0, f[2] * G0 - G0];
    let ldot = [
        (u[3] - cf[0]) * G0,
        (u[4] - cf[1]) * G0,
        (u[5] - cf[2]) * G0,
    ];
    (acc, ldot)
}

/// CoM acceleration and angular-momentum rate (per unit mass) under point forces, eq. 4.4.
#[inline]
pub fn force_rates<D: Scalar>(points: &[[f64; 3]], x: &[D], u: &[D]) -> ([D; 3], [D; 3]) {
    let z = D::from(0.0);
    let mut fs = [z; 3];
    let mut ls = [z; 3];
    for (k, p) in points.iter().enumerate() {
        let f = [u[3 * k], u[3 * k + 1], u[3 * k + 2]];
        let r = [-x[0] + p[0], -x[1] + p[1], -x[2] + p[2]];
        let t = cross(r, f);
        for j in 0..3 {
            fs[j] += f[j];
            ls[j] += t[j];
        }
    }
    (
        [fs[0] * G0, fs[1] * G0, fs[2] * G0 - G0],
        [ls[0] * G0, ls[1] * G0, ls[2] * G0],
    )
}

/// Centroidal dynamics driven by the contact wrench `u_c` (eq. 4.5), 9 states, 6 controls.
#[derive(Debug, Clone, Copy, Default)]
pub struct WrenchDynamics;

impl Dynamics for WrenchDynamics {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (a, l) = wrench_rates(x, u);
        dx[..3].copy_from_slice(&x[3..6]);
        dx[3..6].copy_from_slice(&a);
        dx[6..9].copy_from_slice(&l);
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], dx: &mut [f64], jac: &mut [f64]) -> bool {
        self.eval(x, u, p, dx);
        dynamics_jacobian(None, x, u, jac, x.len() + u.len() + p.len());
        true
    }
}

/// Centroidal dynamics driven by the point forces `u_f` (eq. 4.4), 9 states, `3 K` controls.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceDynamics {
    /// World positions of the contact points of the phase.
    pub points: Vec<[f64; 3]>,
}

impl Dynamics for ForceDynamics {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        3 * self.points.len()
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (a, l) = force_rates(&self.points, x, u);
        dx[..3].copy_from_slice(&x[3..6]);
        dx[3..6].copy_from_slice(&a);
        dx[6..9].copy_from_slice(&l);
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], dx: &mut [f64], jac: &mut [f64]) -> bool {
        self.eval(x, u, p, dx);
        dynamics_jacobian(Some(&self.points), x, u, jac, x.len() + u.len() + p.len());
        true
    }
}

/// Either formulation of the locomotion OCP, chosen at run time (so one code path serves both).
///
/// - `Wrench`: `u = (f~, tau~)`, eq. 4.5.
/// - `Forces(points)`: `u = (f~, tau~, f~_1, ..., f~_K)`, the contact wrench followed by one force per
///   contact point. The vector field is eq. 4.5 on the wrench part, and the OCP ties the wrench to the
///   point forces by the node equality `(f~, tau~) = sum_k (f~_k, p_k x f~_k)` ([`Self::linking`]),
///   which turns it into eq. 4.4 exactly (see [`force_rates`]). The dynamics thus read 6 controls
///   whatever the number of points ([`Dynamics::inputs`]), so the shooting sensitivities and the QP's
///   band are those of wrench control, the point forces entering only through their cones and the
///   6 linking rows.
#[derive(Debug, Clone, PartialEq)]
pub enum CentroidalDynamics {
    /// Eq. 4.5.
    Wrench,
    /// Eq. 4.4 with these contact points, through the linked wrench.
    Forces(Vec<[f64; 3]>),
}

impl CentroidalDynamics {
    /// `(c_ddot, l_dot)` at `(x, u)`.
    #[inline]
    pub fn rates<D: Scalar>(&self, x: &[D], u: &[D]) -> ([D; 3], [D; 3]) {
        wrench_rates(x, u)
    }

    /// Writes the Jacobian of [`CentroidalDynamics::rates`] with respect to `[x, u, p]` (`nn` columns,
    /// `nn >= NX + nu`) into rows `row0..row0 + 6` of the row-major `jac`, zeros included.
    pub fn rates_jacobian(&self, x: &[f64], u: &[f64], jac: &mut [f64], nn: usize, row0: usize) {
        rates_jacobian(None, x, u, jac, nn, row0);
    }

    /// The wrench `(f~, tau~)` (body-weight units, torque about the world origin) of a control: its
    /// first six entries in both formulations.
    pub fn wrench(&self, u: &[f64]) -> [f64; 6] {
        [u[0], u[1], u[2], u[3], u[4], u[5]]
    }

    /// The point forces of a control (`3 K` entries after the wrench; empty under wrench control).
    pub fn point_forces<'a>(&self, u: &'a [f64]) -> &'a [f64] {
        match self {
            Self::Wrench => &[],
            Self::Forces(_) => &u[6..],
        }
    }

    /// The wrench of the point forces, `sum_k (f~_k, p_k x f~_k)`, that the wrench part of a force
    /// control must equal (zero under wrench control).
    pub fn wrench_of_forces(&self, u: &[f64]) -> [f64; 6] {
        let mut w = [0.0; 6];
        if let Self::Forces(points) = self {
            let f = self.point_forces(u);
            for (k, p) in points.iter().enumerate() {
                let fk = [f[3 * k], f[3 * k + 1], f[3 * k + 2]];
                let t = cross(*p, fk);
                for j in 0..3 {
                    w[j] += fk[j];
                    w[3 + j] += t[j];
                }
            }
        }
        w
    }

    /// The linking rows of force control as a row-major `6 x (NX + nu)` matrix `A` over `[x, u]`:
    /// `A [x; u] = (f~, tau~) - sum_k (f~_k, p_k x f~_k)`, to be held at zero at every node. `None`
    /// under wrench control.
    pub fn linking(&self) -> Option<Vec<f64>> {
        let Self::Forces(points) = self else {
            return None;
        };
        let cols = NX + self.nu();
        let mut a = vec![0.0; 6 * cols];
        for r in 0..6 {
            a[r * cols + NX + r] = 1.0;
        }
        for (k, p) in points.iter().enumerate() {
            // d(p x f)/df = [p]x.
            let (_, dp) = cross_jacobians(*p, [0.0; 3]);
            for i in 0..3 {
                let col = NX + 6 + 3 * k;
                a[i * cols + col + i] = -1.0;
                for j in 0..3 {
                    a[(3 + i) * cols + col + j] = -dp[i][j];
                }
            }
        }
        Some(a)
    }
}

impl Dynamics for CentroidalDynamics {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        match self {
            Self::Wrench => 6,
            Self::Forces(p) => 6 + 3 * p.len(),
        }
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (a, l) = self.rates(x, u);
        dx[..3].copy_from_slice(&x[3..6]);
        dx[3..6].copy_from_slice(&a);
        dx[6..9].copy_from_slice(&l);
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], dx: &mut [f64], jac: &mut [f64]) -> bool {
        self.eval(x, u, p, dx);
        dynamics_jacobian(None, x, u, jac, x.len() + u.len() + p.len());
        true
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        // The state and the wrench: the point forces reach the dynamics only through the linking rows.
        match self {
            Self::Wrench => None,
            Self::Forces(_) => Some((0..NX + 6).collect()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;

    fn fd_check<T: Dynamics>(dy: &T, x: &[f64], u: &[f64]) {
        // Central differences with h = 1e-6 on O(1) bilinear data: truncation is zero for a bilinear map
        // (second derivative in one variable vanishes), so the error is rounding, ~1e-10.
        let n = x.len() + u.len();
        for j in 0..n {
            let mut xd: Vec<Dual64> = x.iter().map(|&v| Dual64::from(v)).collect();
            let mut ud: Vec<Dual64> = u.iter().map(|&v| Dual64::from(v)).collect();
            if j < x.len() {
                xd[j].eps = 1.0;
            } else {
                ud[j - x.len()].eps = 1.0;
            }
            let mut out = vec![Dual64::from(0.0); NX];
            dy.eval(&xd, &ud, &[], &mut out);
            let h = 1e-6;
            let (mut xp, mut xm, mut up, mut um) = (x.to_vec(), x.to_vec(), u.to_vec(), u.to_vec());
            if j < x.len() {
                xp[j] += h;
                xm[j] -= h;
            } else {
                up[j - x.len()] += h;
                um[j - x.len()] -= h;
            }
            let (mut fp, mut fm) = (vec![0.0; NX], vec![0.0; NX]);
            dy.eval(&xp, &up, &[], &mut fp);
            dy.eval(&xm, &um, &[], &mut fm);
            for i in 0..NX {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!(
                    (fd - out[i].eps).abs() < 1e-6,
                    "d f{i}/d z{j}: dual {} fd {fd}",
                    out[i].eps
                );
                assert!(
                    (out[i].re - {
                        let mut f = vec![0.0; NX];
                        dy.eval(x, u, &[], &mut f);
                        f[i]
                    })
                    .abs()
                        < 1e-14
                );
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let x = [0.1, -0.2, 0.8, 0.3, 0.05, -0.1, 0.02, -0.03, 0.01];
        fd_check(&WrenchDynamics, &x, &[0.1, -0.05, 1.02, 0.2, 0.3, -0.01]);
        let pts = vec![[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [0.3, -0.1, 0.1]];
        let u = [0.01, 0.02, 0.3, -0.02, 0.0, 0.35, 0.0, 0.01, 0.33];
        fd_check(
            &ForceDynamics {
                points: pts.clone(),
            },
            &x,
            &u,
        );
        let uwf: Vec<f64> = [0.1, -0.05, 1.02, 0.2, 0.3, -0.01]
            .iter()
            .chain(&u)
            .copied()
            .collect();
        fd_check(&CentroidalDynamics::Forces(pts), &x, &uwf);
    }

    /// The analytic Jacobian hook against central differences of `eval`, with one extra parameter
    /// column (must stay zero). The maps are bilinear, so central differences have no truncation error
    /// and h = 1e-6 leaves rounding ~1e-10 on O(1)-O(10) entries: tolerance 1e-7.
    fn analytic_check<T: Dynamics>(dy: &T, x: &[f64], u: &[f64]) {
        let p = [0.3];
        let nn = x.len() + u.len() + 1;
        let (mut f, mut jac) = (vec![0.0; NX], vec![f64::NAN; NX * nn]);
        assert!(dy.jacobian(x, u, &p, &mut f, &mut jac));
        let mut f0 = vec![0.0; NX];
        dy.eval(x, u, &p, &mut f0);
        assert_eq!(f, f0, "value of the hook equals eval");
        let h = 1e-6;
        for j in 0..nn {
            let (mut xp, mut xm, mut up, mut um, mut pp, mut pm) = (
                x.to_vec(),
                x.to_vec(),
                u.to_vec(),
                u.to_vec(),
                p.to_vec(),
                p.to_vec(),
            );
            if j < x.len() {
                xp[j] += h;
                xm[j] -= h;
            } else if j < x.len() + u.len() {
                up[j - x.len()] += h;
                um[j - x.len()] -= h;
            } else {
                pp[0] += h;
                pm[0] -= h;
            }
            let (mut fp, mut fm) = (vec![0.0; NX], vec![0.0; NX]);
            dy.eval(&xp, &up, &pp, &mut fp);
            dy.eval(&xm, &um, &pm, &mut fm);
            for i in 0..NX {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let a = jac[i * nn + j];
                assert!((fd - a).abs() < 1e-7, "d f{i}/d z{j}: analytic {a} fd {fd}");
            }
        }
    }

    #[test]
    fn analytic_jacobians_match_finite_differences() {
        let x = [0.1, -0.2, 0.8, 0.3, 0.05, -0.1, 0.02, -0.03, 0.01];
        let uw = [0.1, -0.05, 1.02, 0.2, 0.3, -0.01];
        analytic_check(&WrenchDynamics, &x, &uw);
        analytic_check(&CentroidalDynamics::Wrench, &x, &uw);
        let pts = vec![[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [0.3, -0.1, 0.1]];
        let u = [0.01, 0.02, 0.3, -0.02, 0.0, 0.35, 0.0, 0.01, 0.33];
        analytic_check(
            &ForceDynamics {
                points: pts.clone(),
            },
            &x,
            &u,
        );
        let uwf: Vec<f64> = uw.iter().chain(&u).copied().collect();
        analytic_check(&CentroidalDynamics::Forces(pts), &x, &uwf);
    }

    #[test]
    fn linked_wrench_gives_the_point_force_dynamics() {
        // With the wrench part equal to the wrench of the point forces (eq. 4.7), the force formulation's
        // vector field is eq. 4.4 on the forces: exact up to rounding (1e-12 on O(1) data).
        let pts = vec![[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [0.3, -0.1, 0.1]];
        let x = [0.1, -0.2, 0.8, 0.3, 0.05, -0.1, 0.02, -0.03, 0.01];
        let f = [0.01, 0.02, 0.3, -0.02, 0.0, 0.35, 0.0, 0.01, 0.33];
        let d = CentroidalDynamics::Forces(pts.clone());
        let mut u = vec![0.0; 15];
        u[6..].copy_from_slice(&f);
        let w = d.wrench_of_forces(&u);
        u[..6].copy_from_slice(&w);
        assert_eq!(d.wrench(&u), w);
        assert_eq!(d.point_forces(&u), &f);
        let (mut a, mut b) = ([0.0; NX], [0.0; NX]);
        d.eval(&x, &u, &[], &mut a);
        ForceDynamics { points: pts }.eval(&x, &f, &[], &mut b);
        for i in 0..NX {
            assert!((a[i] - b[i]).abs() < 1e-12, "{i}: {} vs {}", a[i], b[i]);
        }
        // The linking rows measure the mismatch of an arbitrary wrench part.
        let a_link = d.linking().expect("force control has linking rows");
        let cols = NX + 15;
        u[..6].copy_from_slice(&[0.3, -0.1, 0.9, 0.05, 0.2, -0.4]);
        let z: Vec<f64> = x.iter().chain(&u).copied().collect();
        for r in 0..6 {
            let v: f64 = (0..cols).map(|c| a_link[r * cols + c] * z[c]).sum();
            assert!(
                (v - (u[r] - w[r])).abs() < 1e-12,
                "row {r}: {v} vs {}",
                u[r] - w[r]
            );
        }
        assert!(CentroidalDynamics::Wrench.linking().is_none());
    }

    #[test]
    fn static_equilibrium() {
        // One unit vertical force through the CoM: c_ddot = 0 and l_dot = 0 exactly.
        let x = [0.2, 0.1, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let c = [x[0], x[1], x[2]];
        let t = cross(c, [0.0, 0.0, 1.0]);
        let mut dx = [1.0_f64; NX];
        WrenchDynamics.eval(&x, &[0.0, 0.0, 1.0, t[0], t[1], t[2]], &[], &mut dx);
        assert!(dx.iter().all(|v| v.abs() < 1e-15), "{dx:?}");
    }
}
