//! Tests of the cone algebra: scalings against their defining identities, the step to the boundary
//! against bisection, the Jordan division against the product.
use super::*;

fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "{what}[{i}]: {x} vs {y}"
        );
    }
}

/// The Nesterov-Todd scaling of a second-order cone: its point has `w̄ᵀ J w̄ = 1`, it maps `z` and
/// `s` to the same `λ` (`W z = W⁻¹ s`), and `W⁻¹` inverts `W` (round-off: 1e-12).
#[test]
fn nesterov_todd_scaling_of_a_second_order_cone() {
    let s = [2.0, 0.5, -0.7];
    let z = [1.5, -0.3, 0.4];
    let mut wb = [0.0; 3];
    let eta = soc::scale(&s, &z, &mut wb).expect("interior pair");
    assert!((soc::det(&wb) - 1.0).abs() < 1e-12, "w̄ᵀ J w̄ = 1");
    let mut wz = [0.0; 3];
    let mut winv_s = [0.0; 3];
    soc::w_mul(eta, &wb, &z, &mut wz, false);
    soc::w_mul(eta, &wb, &s, &mut winv_s, true);
    for i in 0..3 {
        assert!((wz[i] - winv_s[i]).abs() < 1e-12, "{wz:?} vs {winv_s:?}");
    }
    let mut back = [0.0; 3];
    soc::w_mul(eta, &wb, &wz, &mut back, true);
    for i in 0..3 {
        assert!((back[i] - z[i]).abs() < 1e-12);
    }
    // A point on the boundary has no scaling.
    assert!(soc::scale(&[1.0, 1.0, 0.0], &z, &mut wb).is_none());
}

#[test]
fn squared_scaling_equals_two_scalings() {
    // Cones of the sizes the OCPs produce (3: a point force; 7: a CWC) and others, with the
    // Nesterov-Todd point of interior (s, z) built by `nt_scaling` itself. W z = W⁻¹ s checks
    // each size's rotation (the fixed-size path and the loop); W² and W⁻² in one pass must equal two
    // rotations. Tolerance 1e-12 relative: the data are O(1) and both forms lose a few ulps.
    let dims = [2usize, 3, 4, 7];
    let mut cones = vec![ConeBlock {
        kind: Kind::Nonneg,
        start: 0,
        dim: 2,
    }];
    let mut m = 2;
    for &dim in &dims {
        cones.push(ConeBlock {
            kind: Kind::Soc,
            start: m,
            dim,
        });
        m += dim;
    }
    let mut seed = 0.41_f64;
    let mut rnd = || {
        seed = (seed * 9301.0 + 49297.0) % 233280.0;
        seed / 233280.0 - 0.5
    };
    let mut interior = |v: &mut [f64]| {
        for bl in &cones {
            for r in bl.start..bl.start + bl.dim {
                v[r] = rnd();
            }
            if bl.kind == Kind::Soc {
                let tail: f64 = v[bl.start + 1..bl.start + bl.dim]
                    .iter()
                    .map(|x| x * x)
                    .sum();
                v[bl.start] = tail.sqrt() + 0.2;
            } else {
                for r in bl.start..bl.start + bl.dim {
                    v[r] = v[r].abs() + 0.1;
                }
            }
        }
    };
    let (mut s, mut z) = (vec![0.0; m], vec![0.0; m]);
    interior(&mut s);
    interior(&mut z);
    let probe: Vec<f64> = (0..m)
        .map(|i| 0.3 + 0.1 * i as f64 - 0.05 * (i % 3) as f64)
        .collect();
    let (mut w, mut eta, mut lambda) = (vec![0.0; m], vec![0.0; cones.len()], vec![0.0; m]);
    assert!(
        nt_scaling(&cones, (&s, &z), &mut w, &mut eta, &mut lambda),
        "interior iterates"
    );
    let (w, eta) = (&w, &eta);
    let close = |a: &[f64], b: &[f64], what: &str| {
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                "{what}: {a:?} vs {b:?}"
            );
        }
    };
    let (mut wz, mut winv_s) = (vec![0.0; m], vec![0.0; m]);
    wmul(&cones, w, eta, &z, Dir::Forward, &mut wz);
    wmul(&cones, w, eta, &s, Dir::Inverse, &mut winv_s);
    close(&wz, &winv_s, "W z = W⁻¹ s");
    for dir in [Dir::Forward, Dir::Inverse] {
        let (mut once, mut twice, mut sq) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        wmul(&cones, w, eta, &probe, dir, &mut once);
        wmul(&cones, w, eta, &once, dir, &mut twice);
        wsq(&cones, w, eta, &probe, dir, &mut sq);
        close(&sq, &twice, &format!("{dir:?}"));
    }
}

/// The step to the boundary of a second-order cone lands on the boundary.
#[test]
fn max_step_reaches_the_cone_boundary() {
    let cones = [ConeBlock {
        kind: Kind::Soc,
        start: 0,
        dim: 3,
    }];
    let x = [1.0, 0.2, 0.1];
    let d = [-0.5, 1.0, 0.3];
    let a = max_step(&cones, &x, &d);
    let y: Vec<f64> = x.iter().zip(&d).map(|(p, q)| p + a * q).collect();
    assert!(soc::det(&y).abs() < 1e-12 && y[0] > 0.0, "{y:?}");
    let inside = [0.1, 0.0, 0.0];
    assert_eq!(max_step(&cones, &x, &inside), f64::INFINITY);
}

/// Case 8a: `max_step` when the iterate is very close to the boundary and the direction leaves the
/// cone at a far root (`a < 0`, `b > 0`, small `c`). Truth: bisection on the smallest eigenvalue
/// `y0 - ||y1||` of `y = x + αd`, concave in α, so `{α >= 0: y ∈ Q}` is an interval `[0, r]`.
/// The step must find r to 1e-9 relative. Before the fix, ε = 3.6e-15 gave 31.75 for r = 21.14
/// (a step out of the cone) and ε = 1.6e-16 gave 0 (a blocked step).
#[test]
fn max_step_near_the_boundary_finds_the_far_root() {
    let cones = [ConeBlock {
        kind: Kind::Soc,
        start: 0,
        dim: 3,
    }];
    let eig = |x: &[f64; 3], d: &[f64; 3], a: f64| {
        let y: Vec<f64> = x.iter().zip(d).map(|(p, q)| p + a * q).collect();
        y[0] - y[1].hypot(y[2])
    };
    let mut seed = 3u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut far = 0;
    for trial in 0..2000 {
        let eps = 10f64.powf(-6.0 - 10.0 * (rnd() + 1.0) / 2.0);
        let (v1, v2) = (rnd(), rnd());
        let nv = v1.hypot(v2);
        let x = [1.0, (1.0 - eps) * v1 / nv, (1.0 - eps) * v2 / nv];
        let d = [rnd(), rnd(), rnd()];
        let a = max_step(&cones, &x, &d);
        let (mut lo, mut hi) = (0.0, 1.0);
        while eig(&x, &d, hi) >= 0.0 {
            hi *= 2.0;
            if hi > 1e12 {
                break;
            }
        }
        if hi > 1e12 {
            assert_eq!(a, f64::INFINITY, "trial {trial}");
            continue;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if eig(&x, &d, mid) >= 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if lo > 1e-3 {
            far += 1;
            assert!(
                (a - lo).abs() <= 1e-9 * lo,
                "trial {trial}: eps {eps}, step {a}, root {lo}"
            );
        } else {
            // A near root: the step is that small too (the root itself is then ill-determined).
            assert!(a <= 1e-3 + 1e-9, "trial {trial}: step {a}, root {lo}");
        }
    }
    assert!(far > 100, "{far} far roots sampled");
}

/// Case 8b: `jordan_divide` inverts `jordan_product` (λ strictly inside; round-off 1e-12).
#[test]
fn jordan_divide_inverts_the_product() {
    let cones = [
        ConeBlock {
            kind: Kind::Nonneg,
            start: 0,
            dim: 2,
        },
        ConeBlock {
            kind: Kind::Soc,
            start: 2,
            dim: 5,
        },
        ConeBlock {
            kind: Kind::Soc,
            start: 7,
            dim: 2,
        },
    ];
    let lam = [0.5, 2.0, 3.0, 1.0, -0.5, 0.7, 1.2, 1.0, 0.3];
    let d = [1.0, -1.0, 0.3, -2.0, 0.1, 0.4, -0.9, 0.2, 1.5];
    let mut u = [0.0; 9];
    assert!(jordan_divide(&cones, &lam, &d, &mut u));
    let mut back = [0.0; 9];
    jordan_product(&cones, &lam, &u, &mut back);
    assert_close("λ ∘ (λ \\ d)", &back, &d, 1e-12);
    // λ on the boundary: refused, no division by zero.
    let mut edge = lam;
    edge[7] = 0.3;
    assert!(!jordan_divide(&cones, &edge, &d, &mut u));
}
