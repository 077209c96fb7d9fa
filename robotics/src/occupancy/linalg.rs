//! Small dense kernels on row-major `d x d` slices, written out so the hot loops never allocate.

/// In-place Cholesky factorization `A = L L^T` of a symmetric matrix (row-major, `d x d`).
/// Only the lower triangle is read; on success the lower triangle holds `L` and the strict upper
/// triangle is zeroed. Returns `false` when a pivot is not strictly positive (or not finite).
pub(crate) fn cholesky_in_place(d: usize, a: &mut [f64]) -> bool {
    debug_assert_eq!(a.len(), d * d);
    for j in 0..d {
        let mut diag = a[j * d + j];
        for k in 0..j {
            diag -= a[j * d + k] * a[j * d + k];
        }
        if !(diag > 0.0 && diag.is_finite()) {
            return false;
        }
        let ljj = diag.sqrt();
        a[j * d + j] = ljj;
        for i in (j + 1)..d {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= a[i * d + k] * a[j * d + k];
            }
            a[i * d + j] = s / ljj;
        }
        for k in (j + 1)..d {
            a[j * d + k] = 0.0;
        }
    }
    true
}

/// Inverse of a lower-triangular matrix `L` (row-major), written into `out` (lower triangular).
pub(crate) fn lower_inverse(d: usize, l: &[f64], out: &mut [f64]) {
    debug_assert_eq!(l.len(), d * d);
    debug_assert_eq!(out.len(), d * d);
    out.fill(0.0);
    for i in 0..d {
        out[i * d + i] = 1.0 / l[i * d + i];
        for j in 0..i {
            // Row i of L times column j of L^{-1} must vanish below the diagonal.
            let mut s = 0.0;
            for k in j..i {
                s += l[i * d + k] * out[k * d + j];
            }
            out[i * d + j] = -s / l[i * d + i];
        }
    }
}

/// SplitMix64 finalizer: a bijective mixer used to derive independent stream seeds.
pub(crate) fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seed of an independent stream `(seed, tag, index)`; the tag distinguishes purposes.
pub(crate) fn stream_seed(seed: u64, tag: u64, index: u64) -> u64 {
    splitmix64(splitmix64(splitmix64(seed) ^ tag) ^ index)
}

/// FNV-1a hash of a name: stable across platforms and Rust versions (unlike `DefaultHasher`).
pub(crate) fn fnv1a(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_inverse_reconstruct() {
        let d = 3;
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let mut l = a0;
        assert!(cholesky_in_place(d, &mut l));
        // L L^T reproduces A to rounding (1e-14 absolute for entries of order 1).
        for i in 0..d {
            for j in 0..d {
                let s: f64 = (0..d).map(|k| l[i * d + k] * l[j * d + k]).sum();
                assert!((s - a0[i * d + j]).abs() < 1e-14);
            }
        }
        let mut inv = [0.0; 9];
        lower_inverse(d, &l, &mut inv);
        for i in 0..d {
            for j in 0..d {
                let s: f64 = (0..d).map(|k| inv[i * d + k] * l[k * d + j]).sum();
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((s - e).abs() < 1e-14);
            }
        }
        let mut bad = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_in_place(2, &mut bad));
    }
}
