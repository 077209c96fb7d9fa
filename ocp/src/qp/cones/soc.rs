//! The second-order (Lorentz) cone `Q = {(s₀, s₁): s₀ >= ‖s₁‖}` with `J = diag(1, -1, ...)`:
//! Nesterov-Todd scaling `W = η H(w̄)` (`H` the hyperbolic rotation of the scaling point `w̄`,
//! `w̄ᵀ J w̄ = 1`), the Jordan algebra (`u ∘ v = (uᵀ v, u₀ v₁ + v₀ u₁)`), and the step to the boundary.
//! The point-force friction cones of the locomotion OCP have three rows: those get fixed-size code.
use super::dotp;

/// A second-order cone's elimination data: the union of the columns its rows touch, where each row
/// entry lands in the dense local block, and where each local pair lands in the envelope.
#[derive(Debug, Clone)]
pub(in crate::qp) struct SocElimination {
    pub(in crate::qp) cone: usize,
    pub(in crate::qp) cols: Vec<usize>,
    /// (local row, local column, position in `A.nzval`).
    pub(in crate::qp) entries: Vec<(usize, usize, usize)>,
    /// Envelope position of local pair `(a, b)`, `b <= a`, row-major lower triangle.
    pub(in crate::qp) pairs: Vec<usize>,
    /// `Gᵀ J G` over the same pairs (`J = diag(1, -1, ...)`), refreshed at every solve: with it the
    /// scaled block `Gᵀ W⁻² G = (2 v vᵀ - Gᵀ J G) / η²`, `v = Gᵀ J w̄`, costs one pass over the
    /// cone's entries and three flops per pair.
    pub(in crate::qp) gjg: Vec<f64>,
}

/// `s₀² - ‖s₁‖²`.
pub(super) fn det(s: &[f64]) -> f64 {
    s[0] * s[0] - s[1..].iter().map(|v| v * v).sum::<f64>()
}

/// Nesterov-Todd scaling point `w̄` of an interior pair `(s, z)` into `wb`; returns `η`, or `None` if
/// a point is not strictly inside.
pub(super) fn scale(s: &[f64], z: &[f64], wb: &mut [f64]) -> Option<f64> {
    let sjs = det(s);
    let zjz = det(z);
    if !(sjs > 0.0 && zjz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
        return None;
    }
    let (ns, nz) = (sjs.sqrt(), zjz.sqrt());
    let sz: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() / (ns * nz);
    let gamma = (0.5 * (1.0 + sz)).sqrt();
    wb[0] = (s[0] / ns + z[0] / nz) / (2.0 * gamma);
    for i in 1..s.len() {
        wb[i] = (s[i] / ns - z[i] / nz) / (2.0 * gamma);
    }
    Some((sjs / zjz).sqrt().sqrt())
}

/// The identity scaling: `w̄ = e = (1, 0, ...)`.
pub(super) fn identity_scaling(wb: &mut [f64]) {
    wb.fill(0.0);
    wb[0] = 1.0;
}

/// `W v = η H(w̄) v` or `W⁻¹ v = J H(w̄) J v / η`, with `H(w̄) = [w̄₀ w̄₁ᵀ; w̄₁ I + w̄₁w̄₁ᵀ/(1 + w̄₀)]`.
pub(super) fn w_mul(eta: f64, wb: &[f64], v: &[f64], out: &mut [f64], inverse: bool) {
    let (sign, scale) = if inverse {
        (-1.0, 1.0 / eta)
    } else {
        (1.0, eta)
    };
    if let (Ok(wb), Ok(v), Ok(out)) = (
        <&[f64; 3]>::try_from(wb),
        <&[f64; 3]>::try_from(v),
        <&mut [f64; 3]>::try_from(&mut *out),
    ) {
        // The point-force friction cones: fixed size, no loop.
        let w1v1 = wb[1] * v[1] + wb[2] * v[2];
        let c = sign * v[0] + w1v1 / (1.0 + wb[0]);
        out[0] = scale * (wb[0] * v[0] + sign * w1v1);
        out[1] = scale * (v[1] + c * wb[1]);
        out[2] = scale * (v[2] + c * wb[2]);
        return;
    }
    let w1v1: f64 = wb[1..].iter().zip(&v[1..]).map(|(a, b)| a * b).sum();
    let c = sign * v[0] + w1v1 / (1.0 + wb[0]);
    out[0] = scale * (wb[0] * v[0] + sign * w1v1);
    for i in 1..wb.len() {
        out[i] = scale * (v[i] + c * wb[i]);
    }
}

/// `W² v = η² (2 w̄ w̄ᵀ - J) v` or `W⁻² v = (2 J w̄ w̄ᵀ J - J) v / η²` (since `H(w̄)² = 2 w̄ w̄ᵀ - J`):
/// one dot product and one update instead of two rotations, with a rounding error of the same order
/// (both O(w̄₀²) near the cone's boundary); the reduced matrix's cone blocks use the same form.
pub(super) fn w_sq(eta: f64, wb: &[f64], v: &[f64], out: &mut [f64], inverse: bool) {
    let e2 = eta * eta;
    // With `u = (w̄₀, sign w̄₁)` (`w̄`, or `J w̄` for the inverse): `out = scale (2 u (uᵀ v) - J v)`.
    let (sign, scale) = if inverse { (-1.0, 1.0 / e2) } else { (1.0, e2) };
    if let (Ok(wb), Ok(v), Ok(out)) = (
        <&[f64; 3]>::try_from(wb),
        <&[f64; 3]>::try_from(v),
        <&mut [f64; 3]>::try_from(&mut *out),
    ) {
        let d = 2.0 * (wb[0] * v[0] + sign * (wb[1] * v[1] + wb[2] * v[2]));
        out[0] = scale * (d * wb[0] - v[0]);
        out[1] = scale * (sign * d * wb[1] + v[1]);
        out[2] = scale * (sign * d * wb[2] + v[2]);
        return;
    }
    let w1v1: f64 = wb[1..].iter().zip(&v[1..]).map(|(a, b)| a * b).sum();
    let d = 2.0 * (wb[0] * v[0] + sign * w1v1);
    out[0] = scale * (d * wb[0] - v[0]);
    for ((o, &wi), &vi) in out[1..].iter_mut().zip(&wb[1..]).zip(&v[1..]) {
        *o = scale * (sign * d * wi + vi);
    }
}

/// `(t, norm)` for [`super::shift_into_cones`]: how far outside the cone `x` is (`‖x₁‖ - x₀`), and
/// its size.
pub(super) fn distance(x: &[f64], (t, norm): (f64, f64)) -> (f64, f64) {
    let n1 = x[1..].iter().map(|a| a * a).sum::<f64>().sqrt();
    (t.max(n1 - x[0]), norm.max(x[0].abs()).max(n1))
}

/// `v += a e` (`e = (1, 0, ...)`).
pub(super) fn add_identity(a: f64, v: &mut [f64]) {
    v[0] += a;
}

/// The Jordan product `u ∘ v = (uᵀ v, u₀ v₁ + v₀ u₁)`.
pub(super) fn product(u: &[f64], v: &[f64], out: &mut [f64]) {
    out[0] = dotp(u, v);
    for i in 1..u.len() {
        out[i] = u[0] * v[i] + v[0] * u[i];
    }
}

/// `λ \ d` (solves `λ ∘ out = d`); false if `λ` is not strictly inside.
pub(super) fn divide(l: &[f64], dd: &[f64], out: &mut [f64]) -> bool {
    let det = det(l);
    if !(det > 0.0 && l[0] > 0.0) {
        return false;
    }
    let l1d1: f64 = l[1..].iter().zip(&dd[1..]).map(|(a, b)| a * b).sum();
    let u0 = (l[0] * dd[0] - l1d1) / det;
    out[0] = u0;
    for i in 1..l.len() {
        out[i] = (dd[i] - u0 * l[i]) / l[0];
    }
    true
}

/// The largest `α <= alpha` with `x + α d` in the cone.
pub(super) fn max_step(x: &[f64], d: &[f64], mut alpha: f64) -> f64 {
    // q(α) = a α² + 2 b α + c, c > 0 inside; the smallest positive root bounds the step.
    let a = det(d);
    let b = x[0] * d[0] - x[1..].iter().zip(&d[1..]).map(|(p, q)| p * q).sum::<f64>();
    let c = det(x).max(0.0);
    let disc = b * b - a * c;
    if disc >= 0.0 && (a < 0.0 || b < 0.0) {
        // The root formula without cancellation: with `b > 0` (only with `a < 0`) `√disc - b`
        // cancels when c is small (an iterate near the boundary) and the step lands far from the
        // root, past it or at 0.
        let root = if b > 0.0 {
            (b + disc.sqrt()) / -a
        } else {
            let den = disc.sqrt() - b;
            if den > 0.0 { c / den } else { 0.0 }
        };
        alpha = alpha.min(root);
    }
    // Guard the first coordinate too (round-off near the apex).
    if d[0] < 0.0 {
        alpha = alpha.min(-x[0] / d[0]);
    }
    alpha
}
