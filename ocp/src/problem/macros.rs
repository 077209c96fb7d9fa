//! One-line functions and dynamics without a struct and an impl.
//!
//! A Rust closure cannot be generic over the scalar, and the same expression must be evaluated with
//! `f64`, first-order and hyper-dual numbers. These macros take closure syntax and write the struct,
//! the generic `eval` and the dimension for it; the body returns an array whose length the compiler
//! checks against the declared dimension. Values from the surrounding code enter as typed captures
//! (`{ name: type = value }`, `Copy` types such as `f64` or `[f64; 3]`), since the generated `eval`
//! cannot borrow the caller's variables.

/// A [`Function`](crate::Function) from closure syntax: `function!(dim, |x, u, p| [expr, ...])`.
///
/// ```
/// use ocp::{function, Function};
/// let target = 1.5;
/// // g = (x0 - target, x1): rest at `target`.
/// let at_rest = function!(2, |x, _u, _p| [x[0] - target, x[1]], { target: f64 = target });
/// let effort = function!(1, |_x, u, _p| [u[0]]);
/// let mut g = [0.0; 2];
/// at_rest.eval(&[2.0, 0.5], &[0.0], &[], &mut g);
/// assert_eq!(g, [0.5, 0.5]);
/// assert_eq!(effort.dim(), 1);
/// ```
#[macro_export]
macro_rules! function {
    ($dim:expr, |$x:pat_param, $u:pat_param, $p:pat_param| $body:expr
        $(, { $($c:ident : $t:ty = $v:expr),* $(,)? })? $(,)?) => {{
        #[allow(non_camel_case_types)]
        struct __OcpFunction { $($($c: $t),*)? }
        impl $crate::Function for __OcpFunction {
            fn dim(&self) -> usize {
                $dim
            }
            #[allow(unused_variables)]
            fn eval<D: $crate::Scalar>(&self, $x: &[D], $u: &[D], $p: &[D], out: &mut [D]) {
                $($(let $c: $t = self.$c;)*)?
                let value: [D; $dim] = $body;
                out.copy_from_slice(&value);
            }
        }
        __OcpFunction { $($($c: $v),*)? }
    }};
}

/// [`Dynamics`](crate::Dynamics) from closure syntax: `dynamics!(nx, nu, |x, u, p| [ẋ0, ...])`, or
/// `dynamics!(nx, nu, np = k, ...)` when the dynamics reads `k` global parameters.
///
/// ```
/// use ocp::{dynamics, Dynamics, Scalar};
/// // A pendulum with its gravity-over-length ratio as a capture: θ'' = -ω² sin θ + u.
/// let pendulum = dynamics!(2, 1, |x, u, _p| [x[1], -x[0].sin() * w2 + u[0]], { w2: f64 = 9.81 });
/// let mut dx = [0.0; 2];
/// pendulum.eval(&[0.0, 1.0], &[0.5], &[], &mut dx);
/// assert_eq!(dx, [1.0, 0.5]);
/// assert_eq!((pendulum.nx(), pendulum.nu(), pendulum.np()), (2, 1, 0));
/// ```
#[macro_export]
macro_rules! dynamics {
    ($nx:expr, $nu:expr, np = $np:expr, |$x:pat_param, $u:pat_param, $p:pat_param| $body:expr
        $(, { $($c:ident : $t:ty = $v:expr),* $(,)? })? $(,)?) => {{
        #[allow(non_camel_case_types)]
        struct __OcpDynamics { $($($c: $t),*)? }
        impl $crate::Dynamics for __OcpDynamics {
            fn nx(&self) -> usize {
                $nx
            }
            fn nu(&self) -> usize {
                $nu
            }
            fn np(&self) -> usize {
                $np
            }
            #[allow(unused_variables)]
            fn eval<D: $crate::Scalar>(&self, $x: &[D], $u: &[D], $p: &[D], xdot: &mut [D]) {
                $($(let $c: $t = self.$c;)*)?
                let value: [D; $nx] = $body;
                xdot.copy_from_slice(&value);
            }
        }
        __OcpDynamics { $($($c: $v),*)? }
    }};
    ($nx:expr, $nu:expr, |$x:pat_param, $u:pat_param, $p:pat_param| $body:expr
        $(, { $($c:ident : $t:ty = $v:expr),* $(,)? })? $(,)?) => {
        $crate::dynamics!($nx, $nu, np = 0, |$x, $u, $p| $body $(, { $($c: $t = $v),* })?)
    };
}

/// A [`TerminalFunction`](crate::TerminalFunction) from closure syntax:
/// `terminal!(dim, |x, u, t, p| [expr, ...])`, `t` being the phase duration (a scalar like the
/// others, so its derivatives come with the rest). Captures as in [`function!`].
///
/// ```
/// use ocp::{terminal, TerminalFunction};
/// // Minimum time as a Mayer cost, and an average speed of at least `v`.
/// let time = terminal!(1, |_x, _u, t, _p| [t]);
/// let fast = terminal!(1, |x, _u, t, _p| [x[0] - t * v], { v: f64 = 0.5 });
/// let mut out = [0.0];
/// fast.eval(&[2.0], &[], 3.0, &[], &mut out);
/// assert_eq!(out, [0.5]);
/// assert_eq!(time.dim(), 1);
/// ```
#[macro_export]
macro_rules! terminal {
    ($dim:expr, |$x:pat_param, $u:pat_param, $t:pat_param, $p:pat_param| $body:expr
        $(, { $($c:ident : $ty:ty = $v:expr),* $(,)? })? $(,)?) => {{
        #[allow(non_camel_case_types)]
        struct __OcpTerminal { $($($c: $ty),*)? }
        impl $crate::TerminalFunction for __OcpTerminal {
            fn dim(&self) -> usize {
                $dim
            }
            #[allow(unused_variables)]
            fn eval<D: $crate::Scalar>(
                &self,
                $x: &[D],
                $u: &[D],
                $t: D,
                $p: &[D],
                out: &mut [D],
            ) {
                $($(let $c: $ty = self.$c;)*)?
                let value: [D; $dim] = $body;
                out.copy_from_slice(&value);
            }
        }
        __OcpTerminal { $($($c: $v),*)? }
    }};
}
