//! The algebra of the cones of the structured interior point ([`super::ipm`]): Nesterov-Todd
//! scaling, products with `W`, `W²` and their inverses, the Jordan product and division, the step to
//! the boundary, the moves into the cones' interiors (cold and warm starts), and the split of this
//! work over two threads ([`split`]).
//!
//! The iterate's rows are grouped into blocks of one kind ([`ConeBlock`]); each function here walks
//! the blocks and hands each to its cone's file (`nonnegative.rs`, `soc.rs`), which holds that
//! cone's algebra and nothing else. Adding a cone (exponential, power, PSD) is a file of its own
//! plus its arm in each walk below and in the KKT elimination of `ipm.rs`.
mod nonnegative;
mod soc;
pub(super) mod split;

pub(super) use soc::SocElimination;
pub(super) use split::{ConeSplit, cone_split};

/// The kind of a block of rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    /// Equality rows (`s = 0`): no cone work.
    Zero,
    /// Nonnegative rows, each a cone of its own.
    Nonneg,
    /// One second-order cone.
    Soc,
}

/// A block of rows of one kind: rows `start..start + dim`.
#[derive(Debug, Clone, Copy)]
pub(super) struct ConeBlock {
    pub(super) kind: Kind,
    pub(super) start: usize,
    pub(super) dim: usize,
}

impl ConeBlock {
    fn rows(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.dim
    }
}

/// Which of a scaling and its inverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Dir {
    Forward,
    Inverse,
}

/// The barrier degree: one per nonnegative row and per second-order cone.
pub(super) fn degree(cones: &[ConeBlock]) -> f64 {
    cones
        .iter()
        .map(|bl| match bl.kind {
            Kind::Zero => 0.0,
            Kind::Nonneg => bl.dim as f64,
            Kind::Soc => 1.0,
        })
        .sum()
}

/// The identity scaling (`W = I`): `w = 1` on the nonnegative rows, `w̄ = e` and `η = 1` on the
/// second-order cones.
pub(super) fn identity_scaling(cones: &[ConeBlock], w: &mut [f64], eta: &mut [f64]) {
    w.fill(1.0);
    eta.fill(1.0);
    for bl in cones.iter().filter(|bl| bl.kind == Kind::Soc) {
        soc::identity_scaling(&mut w[bl.rows()]);
    }
}

/// Nesterov-Todd scaling at `(s, z)` (`w` per nonnegative row; per cone `η` and `w̄` on its rows) and
/// `λ = W z`; false if an iterate left its cone.
pub(super) fn nt_scaling(
    cones: &[ConeBlock],
    (s, z): (&[f64], &[f64]),
    w: &mut [f64],
    eta: &mut [f64],
    lambda: &mut [f64],
) -> bool {
    for (ci, bl) in cones.iter().enumerate() {
        let rg = bl.rows();
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => {
                let lam = &mut lambda[rg.clone()];
                if !nonnegative::scale(&s[rg.clone()], &z[rg.clone()], &mut w[rg], lam) {
                    return false;
                }
            }
            Kind::Soc => match soc::scale(&s[rg.clone()], &z[rg.clone()], &mut w[rg]) {
                Some(e) => eta[ci] = e,
                None => return false,
            },
        }
    }
    // λ = W z on the second-order cones.
    for (ci, bl) in cones.iter().enumerate() {
        if bl.kind == Kind::Soc {
            let rg = bl.rows();
            soc::w_mul(
                eta[ci],
                &w[rg.clone()],
                &z[rg.clone()],
                &mut lambda[rg],
                false,
            );
        }
    }
    true
}

/// `out[r] = nonneg(r)` on the nonnegative rows and `soc(cone, rows, out[rows])` on each second-order
/// cone, over `cones` numbered from `c0`, into `out` holding the rows from `off` on (one thread's
/// half of a [`ConeSplit`], or all of them); zero rows untouched. The walk of [`wmul`] and [`wsq_at`].
#[inline(always)]
fn per_cone_at(
    cones: &[ConeBlock],
    c0: usize,
    out: &mut [f64],
    off: usize,
    nonneg: impl Fn(usize) -> f64,
    mut soc: impl FnMut(usize, std::ops::Range<usize>, &mut [f64]),
) {
    for (i, bl) in cones.iter().enumerate() {
        let rg = bl.rows();
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => {
                for r in rg {
                    out[r - off] = nonneg(r);
                }
            }
            Kind::Soc => soc(c0 + i, rg.clone(), &mut out[rg.start - off..rg.end - off]),
        }
    }
}

/// `out = W v` (Forward) or `W⁻¹ v` (Inverse) on the cone rows; zero rows untouched.
pub(super) fn wmul(
    cones: &[ConeBlock],
    w: &[f64],
    eta: &[f64],
    v: &[f64],
    dir: Dir,
    out: &mut [f64],
) {
    let inverse = dir == Dir::Inverse;
    per_cone_at(
        cones,
        0,
        out,
        0,
        |r| nonnegative::w_mul(w[r], v[r], inverse),
        |ci, rg, o| soc::w_mul(eta[ci], &w[rg.clone()], &v[rg], o, inverse),
    );
}

/// `out = W² v` (Forward) or `W⁻² v` (Inverse) on the cone rows in one pass; zero rows untouched.
pub(super) fn wsq(
    cones: &[ConeBlock],
    w: &[f64],
    eta: &[f64],
    v: &[f64],
    dir: Dir,
    out: &mut [f64],
) {
    wsq_at(cones, 0, w, eta, (v, 0), dir, (out, 0));
}

/// [`wsq`] over `cones` numbered from `c0`, with `v` and `out` holding the rows from their offsets
/// on (one thread's half of a [`ConeSplit`]).
pub(super) fn wsq_at(
    cones: &[ConeBlock],
    c0: usize,
    w: &[f64],
    eta: &[f64],
    (v, voff): (&[f64], usize),
    dir: Dir,
    (out, off): (&mut [f64], usize),
) {
    let inverse = dir == Dir::Inverse;
    per_cone_at(
        cones,
        c0,
        out,
        off,
        |r| nonnegative::w_sq(w[r], v[r - voff], inverse),
        |ci, rg, o| {
            let vr = &v[rg.start - voff..rg.end - voff];
            soc::w_sq(eta[ci], &w[rg], vr, o, inverse);
        },
    );
}

/// Moves `v` strictly inside the cones (CVXOPT's start): `v += (1 + t) e` where `t` is how far outside
/// it is, if it is not comfortably inside.
pub(super) fn shift_into_cones(cones: &[ConeBlock], v: &mut [f64]) {
    let mut far = (f64::NEG_INFINITY, 0.0f64);
    for bl in cones {
        let x = &v[bl.rows()];
        far = match bl.kind {
            Kind::Zero => far,
            Kind::Nonneg => nonnegative::distance(x, far),
            Kind::Soc => soc::distance(x, far),
        };
    }
    let (t, norm) = far;
    if t == f64::NEG_INFINITY {
        return;
    }
    if t >= -1e-8 * norm.max(1.0) {
        add_identity(cones, 1.0 + t, v);
    }
}

/// `v += a e` (`e` the identity of every cone).
pub(super) fn add_identity(cones: &[ConeBlock], a: f64, v: &mut [f64]) {
    for bl in cones {
        match bl.kind {
            Kind::Zero => {}
            Kind::Nonneg => nonnegative::add_identity(a, &mut v[bl.rows()]),
            Kind::Soc => soc::add_identity(a, &mut v[bl.rows()]),
        }
    }
}

/// Jordan product `u ∘ v` on the cone rows (zero on the zero rows).
pub(super) fn jordan_product(cones: &[ConeBlock], u: &[f64], v: &[f64], out: &mut [f64]) {
    for bl in cones {
        let rg = bl.rows();
        let (u, v, o) = (&u[rg.clone()], &v[rg.clone()], &mut out[rg]);
        match bl.kind {
            Kind::Zero => o.fill(0.0),
            Kind::Nonneg => nonnegative::product(u, v, o),
            Kind::Soc => soc::product(u, v, o),
        }
    }
}

/// `out = λ \ d` (solves `λ ∘ out = d`); false if `λ` is not strictly inside.
pub(super) fn jordan_divide(cones: &[ConeBlock], lam: &[f64], d: &[f64], out: &mut [f64]) -> bool {
    for bl in cones {
        let rg = bl.rows();
        let (l, dd, o) = (&lam[rg.clone()], &d[rg.clone()], &mut out[rg]);
        match bl.kind {
            Kind::Zero => o.fill(0.0),
            Kind::Nonneg => nonnegative::divide(l, dd, o),
            Kind::Soc => {
                if !soc::divide(l, dd, o) {
                    return false;
                }
            }
        }
    }
    true
}

/// Largest `α >= 0` with `v + α dv` in the cones (`+inf` if unbounded).
pub(super) fn max_step(cones: &[ConeBlock], v: &[f64], dv: &[f64]) -> f64 {
    let mut alpha = f64::INFINITY;
    for bl in cones {
        let rg = bl.rows();
        let (x, d) = (&v[rg.clone()], &dv[rg]);
        alpha = match bl.kind {
            Kind::Zero => alpha,
            Kind::Nonneg => nonnegative::max_step(x, d, alpha),
            Kind::Soc => soc::max_step(x, d, alpha),
        };
    }
    alpha
}

/// `sᵀ z` over the cone rows.
pub(super) fn conic_dot(cones: &[ConeBlock], s: &[f64], z: &[f64]) -> f64 {
    cones
        .iter()
        .filter(|b| b.kind != Kind::Zero)
        .map(|b| dotp(&s[b.rows()], &z[b.rows()]))
        .sum()
}

/// `aᵀ b`.
pub(super) fn dotp(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests;
