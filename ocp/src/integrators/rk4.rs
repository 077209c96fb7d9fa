//! The classical fourth-order Runge-Kutta scheme, generic over the scalar type so that one code path
//! gives values, first-order sensitivities (vector duals) and second-order ones (hyper-duals).
//!
//! **Running costs are integrated by the same RK4 as an extra quadrature state** `q' = l(x, u, p)`:
//! because `l` does not depend on `q`, the RK4 update of `q` is exactly the weighted sum of `l` at the
//! four stage points `(x, t)`, `(x + h/2 k1, t + h/2)`, `(x + h/2 k2, t + h/2)`, `(x + h k3, t + h)` with
//! weights `h/6, h/3, h/3, h/6`. The integrator reports each stage point and its weight to a callback,
//! which accumulates the costs; this *defines* the transcribed objective exactly.
use crate::autodiff::Scalar;
use crate::problem::Dynamics;

/// Working vectors of one RK4 interval, allocated once per scalar type.
#[derive(Debug, Clone)]
pub struct Rk4Scratch<D> {
    k: [Vec<D>; 4],
    xs: Vec<D>,
    us: Vec<D>,
}

impl<D: Scalar> Rk4Scratch<D> {
    /// Scratch for `nx` states and `nu` controls.
    pub fn new(nx: usize, nu: usize) -> Self {
        let z = D::from(0.0);
        Self {
            k: std::array::from_fn(|_| vec![z; nx]),
            xs: vec![z; nx],
            us: vec![z; nu],
        }
    }

    /// Grows the scratch if a phase needs more room (never shrinks; no allocation when large enough).
    pub fn ensure(&mut self, nx: usize, nu: usize) {
        let z = D::from(0.0);
        for k in &mut self.k {
            if k.len() < nx {
                k.resize(nx, z);
            }
        }
        if self.xs.len() < nx {
            self.xs.resize(nx, z);
        }
        if self.us.len() < nu {
            self.us.resize(nu, z);
        }
    }
}

/// Integrates `x' = rhs(x, u(t))` over one interval of length `dt` with `substeps` RK4 steps, in place.
///
/// `u0` is the control at the start of the interval; with `u1 = Some(..)` the control is interpolated
/// linearly to `u1` at the end (piecewise-linear controls), otherwise held constant. At every stage
/// point `stage(x_s, u_s, w_s)` is called with the RK4 quadrature weight `w_s` (see the module docs).
#[allow(clippy::too_many_arguments)]
pub fn integrate_interval<D: Scalar>(
    rhs: &mut impl FnMut(&[D], &[D], &mut [D]),
    x: &mut [D],
    u0: &[D],
    u1: Option<&[D]>,
    dt: D,
    substeps: usize,
    s: &mut Rk4Scratch<D>,
    mut stage: impl FnMut(&[D], &[D], D),
) {
    let nx = x.len();
    let nu = u0.len();
    s.ensure(nx, nu);
    let h = dt * (1.0 / substeps as f64);
    let half = h * 0.5;
    let (w_end, w_mid) = (h * (1.0 / 6.0), h * (1.0 / 3.0));
    let Rk4Scratch { k, xs, us } = s;
    let (xs, us) = (&mut xs[..nx], &mut us[..nu]);
    let control_at = |tau: f64, us: &mut [D]| match u1 {
        None => us.copy_from_slice(u0),
        Some(u1) => {
            for j in 0..nu {
                us[j] = u0[j] + (u1[j] - u0[j]) * tau;
            }
        }
    };
    for step in 0..substeps {
        let t0 = step as f64 / substeps as f64;
        let tm = (step as f64 + 0.5) / substeps as f64;
        let t1 = (step as f64 + 1.0) / substeps as f64;
        // Stage 1 at (x, t0).
        control_at(t0, us);
        rhs(x, us, &mut k[0][..nx]);
        stage(x, us, w_end);
        // Stage 2 at (x + h/2 k1, t0 + h/2).
        for j in 0..nx {
            xs[j] = x[j] + half * k[0][j];
        }
        control_at(tm, us);
        rhs(xs, us, &mut k[1][..nx]);
        stage(xs, us, w_mid);
        // Stage 3 at (x + h/2 k2, t0 + h/2).
        for j in 0..nx {
            xs[j] = x[j] + half * k[1][j];
        }
        rhs(xs, us, &mut k[2][..nx]);
        stage(xs, us, w_mid);
        // Stage 4 at (x + h k3, t0 + h).
        for j in 0..nx {
            xs[j] = x[j] + h * k[2][j];
        }
        control_at(t1, us);
        rhs(xs, us, &mut k[3][..nx]);
        stage(xs, us, w_end);
        for j in 0..nx {
            x[j] += w_end * (k[0][j] + k[3][j]) + w_mid * (k[1][j] + k[2][j]);
        }
    }
}

/// Simulates user dynamics from `x0` under a constant control for `duration` with `steps` RK4 steps
/// (plain `f64`; a convenience for tests, plants in closed-loop examples and re-integration checks).
pub fn simulate<T: Dynamics>(
    dynamics: &T,
    x0: &[f64],
    u: &[f64],
    p: &[f64],
    duration: f64,
    steps: usize,
) -> Vec<f64> {
    let mut x = x0.to_vec();
    let mut s = Rk4Scratch::new(x0.len(), u.len());
    let mut rhs = |x: &[f64], u: &[f64], out: &mut [f64]| dynamics.eval(x, u, p, out);
    integrate_interval(
        &mut rhs,
        &mut x,
        u,
        None,
        duration,
        steps.max(1),
        &mut s,
        |_, _, _| {},
    );
    x
}
