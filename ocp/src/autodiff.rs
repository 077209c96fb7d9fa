//! The bridge to num-dual: user functions are written once, generic over [`Scalar`], and evaluated here
//! with plain `f64`, first-order vector duals (Jacobians) and hyper-dual numbers (Hessian blocks).
//!
//! A trait with generic methods is not object-safe, so problems store user functions behind the
//! object-safe [`Eval`] adapters below, instantiated for the three concrete scalar types the crate uses.
//! Directions are processed in chunks of fixed width (as ForwardDiff.jl does): [`W1`] directions per
//! first-order pass, [`W2`] x [`W2`] directions per second-order block.
use num_dual::{DualNum, DualSVec64, HyperDualSVec64};

/// The scalar every user function is generic over: `f64` or any num-dual number built on `f64`.
///
/// Everything a user writes in `f64` works with the scalar on the left: `x * 2.0`, `x - 1.0`,
/// `x / h`, `x.powi(3)`, `x.sqrt()`, `x.exp()`, `x.sin_cos()`, `x.atan2(y)`, ... (num-dual's
/// [`DualNum`]). A constant on the *left* of a generic scalar cannot be supported by operators: Rust's
/// orphan rule forbids `impl<D> Sub<D> for f64`, and a bound such as `where f64: Sub<Self>` on this
/// trait would not be implied at the user's `D: Scalar`. So the constant-first forms are methods,
/// named as Python names its reflected operators:
///
/// ```
/// use ocp::Scalar;
/// fn f<D: Scalar>(rho: D, h: D) -> D {
///     rho.rsub(5.0) + h.powi(2).rdiv(3.0) + D::from(2.0) * h // 5 - ρ + 3 / h² + 2 h
/// }
/// let v: f64 = f(1.0, 2.0);
/// assert!((v - (4.0 + 0.75 + 4.0)).abs() < 1e-15);
/// ```
/// `D::from(c)` turns a constant into a scalar wherever an expression needs one (`D::from(1.0)`).
pub trait Scalar: DualNum<Primitive = f64> + Copy + Send + Sync {
    /// `c - self` (what `c - x` means in `f64`).
    #[inline]
    fn rsub(self, c: f64) -> Self {
        -self + c
    }
    /// `c / self` (what `c / x` means in `f64`).
    #[inline]
    fn rdiv(self, c: f64) -> Self {
        self.recip() * c
    }
}
impl<T: DualNum<Primitive = f64> + Copy + Send + Sync> Scalar for T {}

/// Width of a first-order chunk (directions per pass).
pub const W1: usize = 16;
/// Width of a second-order block (each side).
pub const W2: usize = 8;
/// First-order vector dual used for Jacobians.
pub type D1 = DualSVec64<W1>;
/// Hyper-dual used for Hessian blocks: `eps1` seeds one chunk of directions, `eps2` another.
pub type D2 = HyperDualSVec64<W2, W2>;

/// A function evaluable at one concrete scalar type (object-safe).
pub trait Eval<D>: Send + Sync {
    /// Evaluates `out = f(x, u, p)`.
    fn eval(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]);
}

/// A user function behind a trait object: evaluable with every scalar type the crate needs.
pub trait FunctionObject: Eval<f64> + Eval<D1> + Eval<D2> {
    /// Output dimension.
    fn dim(&self) -> usize;
    /// The inputs (indices into `[x, u, p]`) the function depends on; `None` for all.
    fn inputs(&self) -> Option<&[usize]> {
        None
    }
    /// Whether the function is affine (zero Hessian; see [`crate::Function::linear`]).
    fn linear(&self) -> bool {
        false
    }
    /// Analytic value, gradient and Hessian over the inputs, if the function provides them
    /// (see [`crate::Function::derivatives`]).
    fn derivatives(
        &self,
        _x: &[f64],
        _u: &[f64],
        _p: &[f64],
        _grad: &mut [f64],
        _hess: &mut [f64],
    ) -> Option<f64> {
        None
    }
    /// Analytic value and Jacobian at a plain point, if the function provides them (see
    /// [`crate::Function::jacobian`] and [`crate::Dynamics::jacobian`]): `out` gets the value (length
    /// `dim`), `jac` the row-major `dim x (nx + nu + np)` Jacobian. `false` when not provided.
    fn jacobian(
        &self,
        _x: &[f64],
        _u: &[f64],
        _p: &[f64],
        _out: &mut [f64],
        _jac: &mut [f64],
    ) -> bool {
        false
    }
}

/// A dual with the derivative in direction `k` of the chunk set to 1 (or no derivative if `k` is None).
#[inline]
pub(crate) fn seed1(re: f64, k: Option<usize>) -> D1 {
    let d = D1::from_re(re);
    match k {
        Some(k) => d.derivative(k),
        None => d,
    }
}

/// A hyper-dual seeded in direction `a` of the first chunk and `b` of the second.
#[inline]
pub(crate) fn seed2(re: f64, a: Option<usize>, b: Option<usize>) -> D2 {
    let mut d = D2::from_re(re);
    if let Some(a) = a {
        d = d.derivative1(a);
    }
    if let Some(b) = b {
        d = d.derivative2(b);
    }
    d
}

/// Derivative of a first-order dual in chunk direction `k` (0 where none was propagated).
#[inline]
pub(crate) fn eps1(d: &D1, k: usize) -> f64 {
    d.eps.0.as_ref().map_or(0.0, |v| v[k])
}

/// Copies the derivatives of a first-order dual in the first `dst.len()` chunk directions into `dst`
/// (zeros where none was propagated): one slice copy instead of a lookup per direction.
#[inline]
pub(crate) fn eps1_into(d: &D1, dst: &mut [f64]) {
    match d.eps.0.as_ref() {
        Some(v) => dst.copy_from_slice(&v.as_slice()[..dst.len()]),
        None => dst.fill(0.0),
    }
}

/// Mixed second derivative of a hyper-dual for directions (`a`, `b`).
#[inline]
pub(crate) fn eps12(d: &D2, a: usize, b: usize) -> f64 {
    d.eps1eps2.0.as_ref().map_or(0.0, |m| m[(a, b)])
}
