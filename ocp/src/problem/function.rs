//! What a user writes: dynamics and node functions, generic over the scalar, with no derivatives.
use std::sync::Arc;

use crate::autodiff::{Eval, FunctionObject, Scalar};

/// Continuous-time dynamics `x' = f(x, u, p)`, written once for every scalar type.
///
/// The same `eval` serves plain `f64` evaluation, first derivatives (vector duals) and second
/// derivatives (hyper-duals). Write it with `D::from(c)` for constants; `D * f64` also works.
///
/// ```
/// use ocp::{Dynamics, Scalar};
/// /// A double integrator: position and velocity, driven by an acceleration.
/// struct DoubleIntegrator;
/// impl Dynamics for DoubleIntegrator {
///     fn nx(&self) -> usize { 2 }
///     fn nu(&self) -> usize { 1 }
///     fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], xdot: &mut [D]) {
///         xdot[0] = x[1];
///         xdot[1] = u[0];
///     }
/// }
/// ```
pub trait Dynamics: Send + Sync + 'static {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of controls.
    fn nu(&self) -> usize;
    /// Number of global parameters the dynamics reads (must equal the problem's).
    fn np(&self) -> usize {
        0
    }
    /// Writes `f(x, u, p)` into `xdot` (length `nx`).
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], xdot: &mut [D]);
    /// Optional analytic Jacobian at a plain point: writes `f(x, u, p)` into `xdot` and the row-major
    /// `nx x (nx + nu + np)` Jacobian `[∂f/∂x, ∂f/∂u, ∂f/∂p]` into `jac` (every entry, zeros included),
    /// and returns `true`. The default returns `false` and the dual numbers do it.
    ///
    /// When the dynamics and every running term of a phase provide analytic derivatives (this hook,
    /// [`Function::jacobian`] for least-squares residuals, [`Function::derivatives`] for general
    /// costs), the transcription propagates the RK4 sensitivities with plain `f64` matrices, one pass
    /// per interval instead of one per 16 directions. Must agree with `eval`; the derivative tests
    /// compare both paths.
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], xdot: &mut [f64], jac: &mut [f64]) -> bool {
        let _ = (x, u, p, xdot, jac);
        false
    }
    /// The inputs the vector field depends on, as increasing indices into `[x, u, p]`; `None` (the
    /// default) means all of them. A sparsity contract, like [`Function::inputs`]: when the dynamics
    /// and every running term of a phase declare their inputs, the controls none of them reads get
    /// no entry in the interval's continuity Jacobian and Hessian block. Such controls can then be
    /// tied to the ones the dynamics reads by node constraints (point forces summed into a wrench,
    /// say), and the QP stays banded with the width of the controls the dynamics reads. The states
    /// are always kept.
    fn inputs(&self) -> Option<Vec<usize>> {
        None
    }
}

/// A vector function of one node `(x, u, p)`: a least-squares residual, a general cost (dimension 1),
/// a constraint, or a phase transition.
///
/// At the final node of a phase, `u` is the control of the last interval (piecewise-constant controls)
/// or the final control node (piecewise-linear controls), so terminal terms may use it (e.g. to ask for
/// zero acceleration at the end). Transition functions receive the previous phase's final node.
pub trait Function: Send + Sync + 'static {
    /// Output dimension.
    fn dim(&self) -> usize;
    /// Writes `g(x, u, p)` into `out` (length `dim`).
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]);
    /// The inputs the function depends on, as increasing indices into the concatenation `[x, u, p]`;
    /// `None` (the default) means all of them. A contract, not a hint: the transcription then forms
    /// this function's Hessian blocks over these inputs only (one second-order pass per 8 of them
    /// instead of per 8 of all inputs), so an expensive term of a few states, such as a density of
    /// the centre of mass, costs a fraction of the full evaluation. Validated when the problem is
    /// built; the derivative tests check it against finite differences.
    fn inputs(&self) -> Option<Vec<usize>> {
        None
    }
    /// Whether `g` is affine in `(x, u, p)`. An affine constraint has a zero Hessian, so it gets no
    /// Hessian block: the QP then couples its inputs only through its rows (the default `false` is
    /// always correct, only less sparse).
    fn linear(&self) -> bool {
        false
    }
    /// Analytic value, gradient and Hessian of a scalar function (`dim() == 1`) at a plain point, for a
    /// term that is much cheaper this way than with dual numbers (a Gaussian-mixture density, say).
    /// `grad` has one entry per input of [`Function::inputs`] (all of `[x, u, p]` when undeclared) and
    /// `hess` is the row-major square of that size. Return `None` (the default) to let the dual
    /// numbers do it. Used for running costs: their first-order sensitivities follow by the chain rule
    /// through the RK4 stages, their Gauss-Newton-mode Hessians directly; exact-Hessian mode and
    /// constraints keep the dual numbers. The derivative tests compare both paths.
    fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        p: &[f64],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        let _ = (x, u, p, grad, hess);
        None
    }
    /// Optional analytic value and Jacobian at a plain point: writes `g(x, u, p)` into `out` and the
    /// row-major `dim x (nx + nu + np)` Jacobian into `jac` (every column, whatever
    /// [`Function::inputs`] declares), and returns `true`. The default returns `false` and the dual
    /// numbers do it. Used for least-squares running residuals (see [`Dynamics::jacobian`]) and for
    /// node functions (constraints, terminal terms).
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let _ = (x, u, p, out, jac);
        false
    }
}

/// Object-safe adapter for [`Dynamics`] (its declared inputs read once).
struct DynamicsAdapter<T>(T, Option<Vec<usize>>);
impl<T: Dynamics, D: Scalar> Eval<D> for DynamicsAdapter<T> {
    #[inline]
    fn eval(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        self.0.eval(x, u, p, out)
    }
}
impl<T: Dynamics> FunctionObject for DynamicsAdapter<T> {
    fn dim(&self) -> usize {
        self.0.nx()
    }
    fn inputs(&self) -> Option<&[usize]> {
        self.1.as_deref()
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        self.0.jacobian(x, u, p, out, jac)
    }
}

/// Object-safe adapter for [`Function`] (its declared inputs read once).
struct FunctionAdapter<T>(T, Option<Vec<usize>>);
impl<T: Function, D: Scalar> Eval<D> for FunctionAdapter<T> {
    #[inline]
    fn eval(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        self.0.eval(x, u, p, out)
    }
}
impl<T: Function> FunctionObject for FunctionAdapter<T> {
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn inputs(&self) -> Option<&[usize]> {
        self.1.as_deref()
    }
    fn linear(&self) -> bool {
        self.0.linear()
    }
    fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        p: &[f64],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        self.0.derivatives(x, u, p, grad, hess)
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        self.0.jacobian(x, u, p, out, jac)
    }
}

pub(crate) fn dynamics_object<T: Dynamics>(f: T) -> Arc<dyn FunctionObject> {
    let inputs = f.inputs();
    Arc::new(DynamicsAdapter(f, inputs))
}

pub(crate) fn function_object<T: Function>(f: T) -> Arc<dyn FunctionObject> {
    let inputs = f.inputs();
    Arc::new(FunctionAdapter(f, inputs))
}

/// A general-purpose [`Function`] assembled from a plain generic function pointer-like closure is not
/// possible in Rust (closures are not generic), so small affine maps are provided as a ready type:
/// `out = A [x; u; p] + b` with a dense row-major matrix.
#[derive(Debug, Clone)]
pub struct Affine {
    rows: usize,
    cols: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    /// The nonzero coefficients `(column, value)`, row by row from `row_ptr`: what `eval` sums (a
    /// friction cone's rows read 3 of a node's 50 variables).
    nonzeros: Vec<(usize, f64)>,
    row_ptr: Vec<usize>,
}

impl Affine {
    /// `out = A [x; u; p] + b`, with `A` given row-major (`rows x cols`, `cols = nx + nu + np`).
    ///
    /// # Errors
    /// When `a.len() != rows * cols`, `b.len() != rows`, or a value is not finite.
    pub fn new(rows: usize, cols: usize, a: Vec<f64>, b: Vec<f64>) -> crate::Result<Self> {
        crate::error::check_vector("Affine matrix", &a, rows * cols)?;
        crate::error::check_vector("Affine offset", &b, rows)?;
        let mut nonzeros = Vec::new();
        let mut row_ptr = vec![0];
        for r in 0..rows {
            for c in 0..cols {
                let v = a[r * cols + c];
                if v != 0.0 {
                    nonzeros.push((c, v));
                }
            }
            row_ptr.push(nonzeros.len());
        }
        Ok(Self {
            rows,
            cols,
            a,
            b,
            nonzeros,
            row_ptr,
        })
    }

    /// Selects entries of the stacked node vector `[x; u; p]`, scaled: `out_k = scale_k * z[index_k] + offset_k`.
    pub fn select(cols: usize, picks: &[(usize, f64, f64)]) -> crate::Result<Self> {
        let rows = picks.len();
        let mut a = vec![0.0; rows * cols];
        let mut b = vec![0.0; rows];
        for (k, &(index, scale, offset)) in picks.iter().enumerate() {
            if index >= cols {
                return Err(crate::OcpError::InvalidValue {
                    what: format!("Affine::select pick {k}"),
                    value: index.to_string(),
                    reason: format!("index beyond the {cols} node variables"),
                });
            }
            a[k * cols + index] = scale;
            b[k] = offset;
        }
        Self::new(rows, cols, a, b)
    }
}

impl Function for Affine {
    fn dim(&self) -> usize {
        self.rows
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        let (nx, nxu) = (x.len(), x.len() + u.len());
        for (r, o) in out.iter_mut().enumerate().take(self.rows) {
            let mut acc = D::from(self.b[r]);
            // Columns in increasing order, as a dense sum skipping zeros.
            for &(c, a) in &self.nonzeros[self.row_ptr[r]..self.row_ptr[r + 1]] {
                let v = if c < nx {
                    x[c]
                } else if c < nxu {
                    u[c - nx]
                } else if c - nxu < p.len() {
                    p[c - nxu]
                } else {
                    continue;
                };
                acc += v * a;
            }
            *o = acc;
        }
    }
    /// The constant matrix (columns beyond `cols` are zero).
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let nn = x.len() + u.len() + p.len();
        self.eval(x, u, p, out);
        jac[..self.rows * nn].fill(0.0);
        for r in 0..self.rows {
            let n = self.cols.min(nn);
            jac[r * nn..r * nn + n].copy_from_slice(&self.a[r * self.cols..r * self.cols + n]);
        }
        true
    }
    fn linear(&self) -> bool {
        true
    }
    /// The columns with a nonzero coefficient: the transcription then keeps the QP rows of an affine
    /// constraint as sparse as its matrix (a friction cone touches one point's force, not the whole
    /// node).
    fn inputs(&self) -> Option<Vec<usize>> {
        let used: Vec<usize> = (0..self.cols)
            .filter(|&c| (0..self.rows).any(|r| self.a[r * self.cols + c] != 0.0))
            .collect();
        (!used.is_empty() && used.len() < self.cols).then_some(used)
    }
}

/// A function of a phase's final node that also reads the phase duration:
/// `g(x_N, u_N, T, p)` — a terminal cost or constraint on the final time (minimum time as the
/// Mayer cost `T`, an average speed `x_N / T`, a duration tied to a parameter).
///
/// Given to [`Phase::final_cost`](crate::Phase::final_cost) or
/// [`Phase::final_constraint`](crate::Phase::final_constraint). For a free duration `T` is a
/// decision variable and the derivatives with respect to it come from the same dual numbers as
/// those with respect to `x`, `u` and `p`; for a fixed duration it is that constant. Write it with
/// [`terminal!`](crate::terminal) for one-liners.
///
/// ```
/// use ocp::{Scalar, TerminalFunction};
/// /// The mean speed over the phase, `x_N / T`.
/// struct MeanSpeed;
/// impl TerminalFunction for MeanSpeed {
///     fn dim(&self) -> usize { 1 }
///     fn eval<D: Scalar>(&self, x: &[D], _u: &[D], t: D, _p: &[D], out: &mut [D]) {
///         out[0] = x[0] / t;
///     }
/// }
/// let mut v = [0.0];
/// MeanSpeed.eval(&[3.0], &[], 2.0, &[], &mut v);
/// assert_eq!(v, [1.5]);
/// ```
pub trait TerminalFunction: Send + Sync + 'static {
    /// Output dimension.
    fn dim(&self) -> usize;
    /// Writes `g(x, u, T, p)` into `out` (length `dim`).
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], duration: D, p: &[D], out: &mut [D]);
}

/// A [`TerminalFunction`] as a node function: with the duration fixed at `Some(T)`, or (`None`)
/// read as the last entry of the parameter slice, where the transcription appends a free duration
/// at the final node of its phase (so that its column follows `p`).
struct TerminalAdapter<T> {
    f: Arc<T>,
    fixed: Option<f64>,
}
impl<T: TerminalFunction, D: Scalar> Eval<D> for TerminalAdapter<T> {
    #[inline]
    fn eval(&self, x: &[D], u: &[D], p: &[D], out: &mut [D]) {
        match self.fixed {
            Some(t) => self.f.eval(x, u, D::from(t), p, out),
            None => {
                let (t, p) = p.split_last().expect("the duration follows the parameters");
                self.f.eval(x, u, *t, p, out)
            }
        }
    }
}
impl<T: TerminalFunction> FunctionObject for TerminalAdapter<T> {
    fn dim(&self) -> usize {
        self.f.dim()
    }
}

/// Makes the node function of a terminal term once the phase's duration is known (`Some(T)` when
/// fixed, `None` when free).
pub(crate) type TerminalMaker = Arc<dyn Fn(Option<f64>) -> Arc<dyn FunctionObject> + Send + Sync>;

pub(crate) fn terminal_maker<T: TerminalFunction>(f: T) -> (usize, TerminalMaker) {
    let dim = f.dim();
    let f = Arc::new(f);
    let make = move |fixed: Option<f64>| -> Arc<dyn FunctionObject> {
        Arc::new(TerminalAdapter {
            f: Arc::clone(&f),
            fixed,
        })
    };
    (dim, Arc::new(make))
}
