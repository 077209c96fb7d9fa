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

/// `exp(x)` for `x <= 0`, branch-free so that loops over it vectorize, and pure arithmetic so that it
/// gives the same bits on every platform (unlike the system `exp`). Range reduction
/// `x = k ln 2 + r`, `|r| <= ln 2 / 2` (Cody-Waite split of `ln 2`), degree-13 Taylor polynomial
/// (truncation below `1e-17` relative), scaling by `2^k` through the exponent bits. Relative error
/// below `1e-15` on `[-700, 0]`; inputs below `-700` return 0 (the true value is below `1e-304`).
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // fdlibm's split of ln 2: the high part has 32 trailing zero bits, so `k * LN2_HI` is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // Adding 1.5 * 2^52 rounds to an integer held in the low mantissa bits.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let xc = if x < -700.0 { -700.0 } else { x };
    let t = xc * LOG2E + MAGIC;
    let kf = t - MAGIC;
    let k = t.to_bits().wrapping_sub(MAGIC.to_bits());
    let r = (xc - kf * LN2_HI) - kf * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let scale = f64::from_bits(k.wrapping_add(1023) << 52);
    if x < -700.0 { 0.0 } else { p * scale }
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
    fn exp_nonpos_matches_std() {
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let x = -700.0 * f64::from(i) / 200_000.0;
            let (a, b) = (exp_nonpos(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        // Polynomial truncation < 1e-17 plus a few roundings: 1e-15 relative.
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_nonpos(0.0), 1.0);
        assert_eq!(exp_nonpos(-800.0), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
    }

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
