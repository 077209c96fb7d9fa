//! The nonnegative orthant `R₊ⁿ`: each row is a cone of its own, so every operation is row by row.
//! Nesterov-Todd scaling `w = √(s / z)`, `λ = √(s z)`; the Jordan product is the elementwise one.

/// Nesterov-Todd scaling of the rows `(s, z)` into `w` and `λ = W z = √(s z)`; false if a pair is not
/// strictly inside.
pub(super) fn scale(s: &[f64], z: &[f64], w: &mut [f64], lambda: &mut [f64]) -> bool {
    for r in 0..s.len() {
        let (s, z) = (s[r], z[r]);
        if !(s > 0.0 && z > 0.0) {
            return false;
        }
        w[r] = (s / z).sqrt();
        lambda[r] = (s * z).sqrt();
    }
    true
}

/// `W v` (or `W⁻¹ v`) of one row.
#[inline(always)]
pub(super) fn w_mul(w: f64, v: f64, inverse: bool) -> f64 {
    if inverse { v / w } else { w * v }
}

/// `W² v` (or `W⁻² v`) of one row.
#[inline(always)]
pub(super) fn w_sq(w: f64, v: f64, inverse: bool) -> f64 {
    let w2 = w * w;
    if inverse { v / w2 } else { w2 * v }
}

/// `(t, norm)` of the rows for [`super::shift_into_cones`]: how far outside the cone the farthest
/// row is (`-v`), and the largest magnitude.
pub(super) fn distance(v: &[f64], (mut t, mut norm): (f64, f64)) -> (f64, f64) {
    for &x in v {
        t = t.max(-x);
        norm = norm.max(x.abs());
    }
    (t, norm)
}

/// `v += a e` (`e = 1` on every row).
pub(super) fn add_identity(a: f64, v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x += a);
}

/// The Jordan product `u ∘ v`: elementwise.
pub(super) fn product(u: &[f64], v: &[f64], out: &mut [f64]) {
    for ((o, a), b) in out.iter_mut().zip(u).zip(v) {
        *o = a * b;
    }
}

/// `λ \ d` (solves `λ ∘ out = d`): elementwise.
pub(super) fn divide(lam: &[f64], d: &[f64], out: &mut [f64]) {
    for ((o, l), dd) in out.iter_mut().zip(lam).zip(d) {
        *o = dd / l;
    }
}

/// The largest `α <= alpha` with `v + α dv >= 0`.
pub(super) fn max_step(v: &[f64], dv: &[f64], mut alpha: f64) -> f64 {
    for (x, d) in v.iter().zip(dv) {
        if *d < 0.0 {
            alpha = alpha.min(-x / d);
        }
    }
    alpha
}
