//! Distance between two convex point clouds (convex hulls) by GJK in `f64`, with the closest point
//! of each simplex found over all its faces (the brute-force form of Johnson's sub-algorithm, robust
//! in double precision).
//!
//! Used for pairs of convex hulls: on TALOS's collision meshes, parry's `f32` GJK gave 0 (overlap) and
//! its contact query 11.5 mm for hulls 2.5 mm apart (distance of the hulls checked by a convex QP);
//! this one agrees with that QP (see the tests).

type V = [f64; 3];

#[inline]
fn sub(a: &V, b: &V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: &V, b: &V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A vertex of the Minkowski difference with the two points it comes from.
#[derive(Clone, Copy, Debug)]
struct Vertex {
    w: V,
    a: V,
    b: V,
}

/// The point of `conv(simplex)` closest to the origin: its barycentric coordinates (the vertices
/// with positive weight are kept in `simplex`), by trying every face that holds the vertex just
/// added (the last) and keeping the nearest whose affine closest point lies inside it. The faces
/// without it are faces of the previous simplex, no closer than its closest point (the previous
/// estimate): GJK stops when no face with the new vertex improves on that.
#[allow(clippy::needless_range_loop)]
fn closest(simplex: &mut [Vertex; 4], n: &mut usize) -> (V, [f64; 4]) {
    let mut best: Option<(f64, u8, [f64; 4])> = None;
    let newest = 1u8 << (*n - 1);
    for mask in (1u8..(1 << *n)).filter(|m| m & newest != 0) {
        let idx: [usize; 4] = {
            let mut v = [0; 4];
            let mut k = 0;
            for i in 0..*n {
                if mask & (1 << i) != 0 {
                    v[k] = i;
                    k += 1;
                }
            }
            v
        };
        let k = mask.count_ones() as usize;
        let p0 = simplex[idx[0]].w;
        // Normal equations of min |p0 + sum t_i (p_i - p0)|².
        let mut e = [[0.0; 3]; 3];
        for i in 1..k {
            e[i - 1] = sub(&simplex[idx[i]].w, &p0);
        }
        let m = k - 1;
        let mut g = [[0.0; 3]; 3];
        let mut r = [0.0; 3];
        for i in 0..m {
            for j in 0..m {
                g[i][j] = dot(&e[i], &e[j]);
            }
            r[i] = -dot(&e[i], &p0);
        }
        let t = match solve(&g, &r, m) {
            Some(t) => t,
            None => continue,
        };
        let mut lam = [0.0; 4];
        lam[0] = 1.0 - t[..m].iter().sum::<f64>();
        lam[1..k].copy_from_slice(&t[..m]);
        if lam[..k].iter().any(|&l| l < -1e-12) {
            continue;
        }
        let mut p = p0;
        for i in 0..m {
            for d in 0..3 {
                p[d] += t[i] * e[i][d];
            }
        }
        let dist = dot(&p, &p);
        if best.is_none_or(|(b, _, _)| dist < b) {
            let mut full = [0.0; 4];
            for i in 0..k {
                full[idx[i]] = lam[i].max(0.0);
            }
            best = Some((dist, mask, full));
        }
    }
    let (_, mask, lam) = best.unwrap_or((0.0, 1, [1.0, 0.0, 0.0, 0.0]));
    // Keep the supporting vertices.
    let mut kept = [simplex[0]; 4];
    let mut w = [0.0; 4];
    let mut k = 0;
    for i in 0..*n {
        if mask & (1 << i) != 0 {
            kept[k] = simplex[i];
            w[k] = lam[i];
            k += 1;
        }
    }
    *simplex = kept;
    *n = k;
    let mut v = [0.0; 3];
    for i in 0..k {
        for d in 0..3 {
            v[d] += w[i] * simplex[i].w[d];
        }
    }
    (v, w)
}

/// Solves the `m x m` system (m <= 3) by Gaussian elimination with partial pivoting; `None` when
/// (nearly) singular (a degenerate face).
#[allow(clippy::needless_range_loop)]
fn solve(g: &[[f64; 3]; 3], r: &[f64; 3], m: usize) -> Option<[f64; 3]> {
    let mut a = *g;
    let mut b = *r;
    let scale = (0..m).map(|i| a[i][i].abs()).fold(0.0_f64, f64::max);
    for c in 0..m {
        let p = (c..m).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() <= 1e-14 * scale.max(1e-300) {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for i in c + 1..m {
            let f = a[i][c] / a[c][c];
            for j in c..m {
                a[i][j] -= f * a[c][j];
            }
            b[i] -= f * b[c];
        }
    }
    let mut x = [0.0; 3];
    for c in (0..m).rev() {
        let s: f64 = (c + 1..m).map(|j| a[c][j] * x[j]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    Some(x)
}

/// Distance between `conv(support_a)` and `conv(support_b)` given by their support functions
/// (`support(d)` = the point of the set farthest along `d`), with the closest points, starting from
/// the direction `start` (e.g. between the centres). `0` with the last estimate as points when the
/// sets overlap.
pub(crate) fn distance(
    support_a: impl Fn(&V) -> V,
    support_b: impl Fn(&V) -> V,
    start: V,
) -> (f64, V, V) {
    let mk = |d: &V| {
        let nd = [-d[0], -d[1], -d[2]];
        let a = support_a(&nd);
        let b = support_b(d);
        Vertex {
            w: sub(&a, &b),
            a,
            b,
        }
    };
    let d0 = if dot(&start, &start) > 0.0 {
        start
    } else {
        [1.0, 0.0, 0.0]
    };
    let mut simplex = [mk(&d0); 4];
    let mut n = 1;
    let mut v = simplex[0].w;
    let mut lam = [1.0, 0.0, 0.0, 0.0];
    for _ in 0..128 {
        let vv = dot(&v, &v);
        if vv <= 1e-24 {
            break;
        }
        let w = mk(&v);
        // Converged: the new support point is no closer along v (relative 1e-12 of |v|²).
        if vv - dot(&v, &w.w) <= 1e-12 * vv || simplex[..n].iter().any(|s| s.w == w.w) {
            break;
        }
        let previous = (simplex, n);
        simplex[n] = w;
        n += 1;
        let (nv, nl) = closest(&mut simplex, &mut n);
        if dot(&nv, &nv) >= vv {
            // No progress (rounding): keep the previous estimate and its simplex (the closest
            // points are its weights on its vertices).
            (simplex, n) = previous;
            break;
        }
        v = nv;
        lam = nl;
        if n == 4 {
            // The origin is inside the tetrahedron.
            v = [0.0; 3];
            break;
        }
    }
    let mut pa = [0.0; 3];
    let mut pb = [0.0; 3];
    let total: f64 = lam[..n].iter().sum::<f64>().max(1e-300);
    for i in 0..n {
        for d in 0..3 {
            pa[d] += lam[i] / total * simplex[i].a[d];
            pb[d] += lam[i] / total * simplex[i].b[d];
        }
    }
    (dot(&v, &v).sqrt(), pa, pb)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver,
        SupportedConeT::{NonnegativeConeT, ZeroConeT},
    };

    /// The distance of two point clouds' hulls by the convex QP `min |A l - B m|²` over convex
    /// weights `l`, `m` (Clarabel): the independent reference.
    pub(crate) fn qp_distance(a: &[V], b: &[V]) -> f64 {
        let (na, nb) = (a.len(), b.len());
        let n = na + nb + 3;
        let p = CscMatrix::new_from_triplets(
            n,
            n,
            vec![na + nb, na + nb + 1, na + nb + 2],
            vec![na + nb, na + nb + 1, na + nb + 2],
            vec![2.0; 3],
        );
        let q = vec![0.0; n];
        let (mut ii, mut jj, mut vv, mut rhs) = (vec![], vec![], vec![], vec![]);
        for r in 0..3 {
            for (c, v) in a.iter().enumerate() {
                ii.push(r);
                jj.push(c);
                vv.push(v[r]);
            }
            for (c, v) in b.iter().enumerate() {
                ii.push(r);
                jj.push(na + c);
                vv.push(-v[r]);
            }
            ii.push(r);
            jj.push(na + nb + r);
            vv.push(-1.0);
            rhs.push(0.0);
        }
        for c in 0..na {
            ii.push(3);
            jj.push(c);
            vv.push(1.0);
        }
        rhs.push(1.0);
        for c in 0..nb {
            ii.push(4);
            jj.push(na + c);
            vv.push(1.0);
        }
        rhs.push(1.0);
        for c in 0..na + nb {
            ii.push(5 + c);
            jj.push(c);
            vv.push(-1.0);
            rhs.push(0.0);
        }
        let am = CscMatrix::new_from_triplets(5 + na + nb, n, ii, jj, vv);
        let cones = [ZeroConeT(5), NonnegativeConeT(na + nb)];
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-14)
            .tol_gap_rel(1e-12)
            .build()
            .unwrap();
        let mut s = DefaultSolver::new(&p, &q, &am, &rhs, &cones, settings).unwrap();
        s.solve();
        let e = &s.solution.x[na + nb..];
        dot(&[e[0], e[1], e[2]], &[e[0], e[1], e[2]]).sqrt()
    }

    pub(crate) fn support(points: &[V]) -> impl Fn(&V) -> V + '_ {
        move |d: &V| {
            *points
                .iter()
                .max_by(|x, y| dot(x, d).total_cmp(&dot(y, d)))
                .expect("points")
        }
    }

    #[test]
    fn matches_the_convex_qp_on_random_hulls() {
        // Random clouds of 8-60 points at distances from overlapping to 0.3 m: the GJK distance
        // agrees with the QP's to 1e-6 m (the QP's own accuracy at these tolerances), and the
        // witness points are that far apart.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for case in 0..40 {
            let (na, nb) = (8 + case % 7 * 8, 10 + case % 5 * 10);
            let sep = 0.02 * case as f64 - 0.1;
            let a: Vec<V> = (0..na)
                .map(|_| [0.1 * rnd(), 0.05 * rnd(), 0.2 * rnd()])
                .collect();
            let b: Vec<V> = (0..nb)
                .map(|_| [0.1 + sep + 0.08 * rnd(), 0.02 + 0.1 * rnd(), 0.15 * rnd()])
                .collect();
            let (d, pa, pb) = distance(support(&a), support(&b), [0.1, 0.0, 0.0]);
            let r = qp_distance(&a, &b);
            assert!((d - r).abs() < 1e-6, "case {case}: gjk {d} vs qp {r}");
            if d > 0.0 {
                let e = sub(&pb, &pa);
                assert!((dot(&e, &e).sqrt() - d).abs() < 1e-9);
            }
        }
    }
}
