//! Envelope (profile) LDLᵀ of a sparse symmetric quasi-definite matrix, in a reverse Cuthill-McKee
//! order.
//!
//! A multiple-shooting KKT system is a chain: every stage couples only with its neighbours. Ordered
//! along the chain (which reverse Cuthill-McKee finds from the graph alone, without knowing what a stage
//! is), the matrix is banded with a band about one stage wide, and its LDLᵀ factor has no fill outside
//! the *envelope* (from the first nonzero of each row to the diagonal). Storing each row's envelope
//! contiguously turns the factorization into short dense dot products, which is several times cheaper
//! than a general sparse LDLᵀ that scatters through index arrays. A few dense rows (a free phase
//! duration touches every stage) are ordered last, where their long rows cost one extra band's work.
//!
//! Symbolic/numeric split as in faer: [`EnvelopeSymbolic`] (ordering, row extents, position lookups)
//! is computed once per sparsity pattern; [`EnvelopeSymbolic::factor`] and [`EnvelopeSymbolic::solve`]
//! work on value arrays the caller owns and do not allocate.
//!
//! No pivoting: a quasi-definite matrix (positive definite block, then negative definite block, made so
//! by a small static regularization) has an LDLᵀ factorization in every symmetric order (Vanderbei,
//! 1995). A pivot of the wrong sign or too small is replaced by `±delta` and counted (dynamic
//! regularization, as QDLDL in Clarabel does); iterative refinement against the unregularized matrix
//! recovers the accuracy.

/// Ordering and envelope layout of a symmetric sparsity pattern.
#[derive(Debug, Clone)]
pub(crate) struct EnvelopeSymbolic {
    n: usize,
    /// `perm[new] = old`.
    perm: Vec<usize>,
    /// `iperm[old] = new`.
    iperm: Vec<usize>,
    /// First column of the envelope of row `i` (new indices; `first[i] <= i`).
    first: Vec<usize>,
    /// Offset of row `i` in the value arrays; row `i` holds columns `first[i]..=i`, diagonal last.
    start: Vec<usize>,
}

/// Nodes with more neighbours than this (or than `n / 16`) are ordered last: a row coupled to every
/// stage would otherwise widen the band of the whole chain.
const DENSE_DEGREE: usize = 128;

impl EnvelopeSymbolic {
    /// The ordering and envelope of an `n x n` symmetric pattern given by its off-diagonal `edges`
    /// (either triangle, duplicates allowed); the diagonal is always part of the pattern.
    pub(crate) fn new(n: usize, edges: &[(usize, usize)]) -> Self {
        let adj = adjacency(n, edges);
        let perm = reverse_cuthill_mckee(&adj);
        let mut iperm = vec![0; n];
        for (new, &old) in perm.iter().enumerate() {
            iperm[old] = new;
        }
        let mut first: Vec<usize> = (0..n).collect();
        for (old, nb) in adj.iter().enumerate() {
            let i = iperm[old];
            for &o in nb {
                let j = iperm[o];
                if j < i {
                    first[i] = first[i].min(j);
                }
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut off = 0;
        for (i, &f) in first.iter().enumerate() {
            start.push(off);
            off += i - f + 1;
        }
        start.push(off);
        Self {
            n,
            perm,
            iperm,
            first,
            start,
        }
    }

    /// Matrix dimension.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// Length of the value arrays (the envelope size, diagonal included).
    pub(crate) fn len(&self) -> usize {
        self.start[self.n]
    }

    /// Position of the symmetric entry `(i, j)` (original indices) in the value arrays, if the envelope
    /// holds it (it always does for pattern entries).
    pub(crate) fn position(&self, i: usize, j: usize) -> Option<usize> {
        let (a, b) = (self.iperm[i], self.iperm[j]);
        let (r, c) = if a >= b { (a, b) } else { (b, a) };
        (c >= self.first[r]).then(|| self.start[r] + c - self.first[r])
    }

    /// Position of the diagonal entry of original index `i`.
    pub(crate) fn diagonal(&self, i: usize) -> usize {
        let r = self.iperm[i];
        self.start[r + 1] - 1
    }

    /// Factorizes in place: `values` holds the matrix in envelope storage on entry and `L` (unit
    /// diagonal implied) with `D` on the diagonal on exit. `signs[i]` (original indices) is the expected
    /// sign of pivot `i`; a pivot with `sign * d <= eps` becomes `sign * max(|d|, delta)`. Returns the number of
    /// pivots so replaced, or `None` if a pivot is not finite.
    pub(crate) fn factor(
        &self,
        values: &mut [f64],
        signs: &[f64],
        eps: f64,
        delta: f64,
    ) -> Option<usize> {
        let mut replaced = 0;
        for i in 0..self.n {
            let (fi, si) = (self.first[i], self.start[i]);
            let (done, rest) = values.split_at_mut(si);
            let row = &mut rest[..=i - fi];
            // row[j - fi] becomes w_j = L_ij D_j for j < i.
            for j in fi..i {
                let (fj, sj) = (self.first[j], self.start[j]);
                let k0 = fi.max(fj);
                let lj = &done[sj + k0 - fj..sj + j - fj];
                let wi = &row[k0 - fi..j - fi];
                let t = row[j - fi] - dot(wi, lj);
                row[j - fi] = t;
            }
            let mut d = row[i - fi];
            for j in fi..i {
                let dj = done[self.start[j + 1] - 1];
                let w = row[j - fi];
                let l = w / dj;
                d -= w * l;
                row[j - fi] = l;
            }
            let sign = signs[self.perm[i]];
            if !d.is_finite() {
                return None;
            }
            if sign * d <= eps {
                // Flip rather than shrink: a tiny replacement turns the next pivots into huge ones of
                // the wrong sign, and the error cascades along the band.
                d = sign * d.abs().max(delta);
                replaced += 1;
            }
            row[i - fi] = d;
        }
        Some(replaced)
    }

    /// Solves `L D Lᵀ x = b` in place on the permuted vector `x` (see [`EnvelopeSymbolic::permute`]).
    pub(crate) fn solve_permuted(&self, factor: &[f64], x: &mut [f64]) {
        for i in 0..self.n {
            let (fi, si) = (self.first[i], self.start[i]);
            let s = dot(&factor[si..si + i - fi], &x[fi..i]);
            x[i] -= s;
        }
        for i in 0..self.n {
            x[i] /= factor[self.start[i + 1] - 1];
        }
        for i in (0..self.n).rev() {
            let (fi, si) = (self.first[i], self.start[i]);
            let xi = x[i];
            for (xk, l) in x[fi..i].iter_mut().zip(&factor[si..si + i - fi]) {
                *xk -= l * xi;
            }
        }
    }

    /// `out[new] = v[perm[new]]`.
    pub(crate) fn permute(&self, v: &[f64], out: &mut [f64]) {
        for (o, &p) in out.iter_mut().zip(&self.perm) {
            *o = v[p];
        }
    }

    /// `out[perm[new]] = v[new]`.
    pub(crate) fn unpermute(&self, v: &[f64], out: &mut [f64]) {
        for (x, &p) in v.iter().zip(&self.perm) {
            out[p] = *x;
        }
    }

    /// `y = A x` for the symmetric matrix `A` in envelope storage, both vectors permuted.
    #[cfg(test)]
    pub(crate) fn mul_permuted(&self, a: &[f64], x: &[f64], y: &mut [f64]) {
        y.fill(0.0);
        for i in 0..self.n {
            let (fi, si) = (self.first[i], self.start[i]);
            let row = &a[si..si + i - fi];
            let mut acc = a[si + i - fi] * x[i];
            acc += dot(row, &x[fi..i]);
            let xi = x[i];
            for (yk, v) in y[fi..i].iter_mut().zip(row) {
                *yk += v * xi;
            }
            y[i] += acc;
        }
    }
}

/// Dot product with four independent accumulators, so the compiler can keep them in vector lanes
/// (floating-point addition is not reassociated otherwise).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += x * y;
    }
    s
}

fn adjacency(n: usize, edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(i, j) in edges {
        if i != j {
            adj[i].push(j);
            adj[j].push(i);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    adj
}

/// Reverse Cuthill-McKee: breadth-first from a pseudo-peripheral node of each component, neighbours in
/// increasing degree, the whole order reversed; dense nodes last.
fn reverse_cuthill_mckee(adj: &[Vec<usize>]) -> Vec<usize> {
    let n = adj.len();
    let dense_limit = DENSE_DEGREE.max(n / 16);
    let dense: Vec<bool> = adj.iter().map(|a| a.len() > dense_limit).collect();
    let degree = |v: usize| adj[v].iter().filter(|&&u| !dense[u]).count();
    let mut visited = dense.clone();
    let mut order = Vec::with_capacity(n);
    let mut level = vec![usize::MAX; n];
    let mut nodes: Vec<usize> = (0..n).filter(|&v| !dense[v]).collect();
    nodes.sort_by_key(|&v| degree(v));
    let mut nb = Vec::new();
    for &seed in &nodes {
        if visited[seed] {
            continue;
        }
        // Pseudo-peripheral start: repeat BFS from the lowest-degree node of the last level while the
        // eccentricity grows (George-Liu).
        let mut start = seed;
        let mut ecc = 0;
        for _ in 0..4 {
            let (last, depth) = bfs_last_level(adj, &dense, &visited, start, &mut level, &degree);
            if depth <= ecc && ecc > 0 {
                break;
            }
            ecc = depth;
            if last == start {
                break;
            }
            start = last;
        }
        let head = order.len();
        order.push(start);
        visited[start] = true;
        let mut q = head;
        while q < order.len() {
            let v = order[q];
            q += 1;
            nb.clear();
            nb.extend(adj[v].iter().copied().filter(|&u| !visited[u]));
            nb.sort_by_key(|&u| degree(u));
            for &u in &nb {
                visited[u] = true;
                order.push(u);
            }
        }
    }
    order.reverse();
    let mut last: Vec<usize> = (0..n).filter(|&v| dense[v]).collect();
    last.sort_by_key(|&v| adj[v].len());
    order.extend(last);
    order
}

/// Breadth-first search over the unvisited component of `start`; returns the lowest-degree node of the
/// deepest level and that depth. `level` is scratch (reset for the nodes it touches).
fn bfs_last_level(
    adj: &[Vec<usize>],
    dense: &[bool],
    visited: &[bool],
    start: usize,
    level: &mut [usize],
    degree: &dyn Fn(usize) -> usize,
) -> (usize, usize) {
    let mut queue = vec![start];
    level[start] = 0;
    let mut q = 0;
    while q < queue.len() {
        let v = queue[q];
        q += 1;
        for &u in &adj[v] {
            if !dense[u] && !visited[u] && level[u] == usize::MAX {
                level[u] = level[v] + 1;
                queue.push(u);
            }
        }
    }
    let depth = queue.iter().map(|&v| level[v]).max().unwrap_or(0);
    let best = queue
        .iter()
        .copied()
        .filter(|&v| level[v] == depth)
        .min_by_key(|&v| degree(v))
        .unwrap_or(start);
    for &v in &queue {
        level[v] = usize::MAX;
    }
    (best, depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Loads the dense symmetric `a` into `sym`'s envelope, factors it with the given pivot signs
    /// (asserting no pivot is replaced: the test matrices are quasi-definite) and solves `a x = b`
    /// to a 1e-10 residual; returns the envelope values before the factorization and `x`.
    fn factor_and_solve(
        sym: &EnvelopeSymbolic,
        a: &[Vec<f64>],
        signs: &[f64],
        b: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let n = a.len();
        let mut vals = vec![0.0; sym.len()];
        for i in 0..n {
            for j in 0..=i {
                if a[i][j] != 0.0 {
                    vals[sym.position(i, j).expect("pattern entry in the envelope")] = a[i][j];
                }
            }
        }
        let original = vals.clone();
        let replaced = sym.factor(&mut vals, signs, 1e-13, 1e-7).expect("finite");
        assert_eq!(replaced, 0, "quasi-definite: no pivot replaced");
        let mut bp = vec![0.0; n];
        sym.permute(b, &mut bp);
        sym.solve_permuted(&vals, &mut bp);
        let mut x = vec![0.0; n];
        sym.unpermute(&bp, &mut x);
        for i in 0..n {
            let r: f64 = (0..n).map(|j| a[i][j] * x[j]).sum::<f64>() - b[i];
            assert!(r.abs() < 1e-10, "row {i}: residual {r}");
        }
        (original, x)
    }

    /// A random sparse symmetric quasi-definite matrix (dense-ish bands plus a dense row), factored and
    /// solved; the residual must be at round-off (1e-10 relative: the matrix is well conditioned).
    #[test]
    fn envelope_ldl_solves_a_quasi_definite_system() {
        let (nv, ne) = (40, 12);
        let n = nv + ne;
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut dense = vec![vec![0.0; n]; n];
        let mut edges = Vec::new();
        for i in 0..nv {
            dense[i][i] = 4.0 + rnd();
            for j in i + 1..(i + 4).min(nv) {
                let v = rnd();
                dense[i][j] = v;
                dense[j][i] = v;
                edges.push((i, j));
            }
        }
        for e in 0..ne {
            let r = nv + e;
            dense[r][r] = -1e-3;
            for c in [3 * e, 3 * e + 1, nv - 1 - e] {
                let v = 1.0 + rnd();
                dense[r][c] = v;
                dense[c][r] = v;
                edges.push((r, c));
            }
        }
        let sym = EnvelopeSymbolic::new(n, &edges);
        let signs: Vec<f64> = (0..n).map(|i| if i < nv { 1.0 } else { -1.0 }).collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let (a, x) = factor_and_solve(&sym, &dense, &signs, &b);
        // The envelope product agrees with the dense one.
        let mut xp = vec![0.0; n];
        sym.permute(&x, &mut xp);
        let mut yp = vec![0.0; n];
        sym.mul_permuted(&a, &xp, &mut yp);
        let mut y = vec![0.0; n];
        sym.unpermute(&yp, &mut y);
        for i in 0..n {
            assert!((y[i] - b[i]).abs() < 1e-10);
        }
    }

    /// On a chain (tridiagonal pattern given in a scrambled numbering) the ordering recovers bandwidth 1.
    #[test]
    fn reverse_cuthill_mckee_recovers_a_chain() {
        let n = 30;
        let label = |i: usize| (i * 7) % n; // 7 is coprime with 30
        let edges: Vec<(usize, usize)> = (0..n - 1).map(|i| (label(i), label(i + 1))).collect();
        let sym = EnvelopeSymbolic::new(n, &edges);
        assert_eq!(sym.len(), 2 * n - 1, "envelope of a path is its band");
    }

    /// Dense rows: a chain of 300 nodes plus a free phase duration `T` (positive pivot) and a dense
    /// constraint-like node (negative pivot), both coupled to every chain node, so both have a
    /// degree above the dense threshold of 128. The ordering puts the two dense nodes last and keeps
    /// the chain's band (envelope = chain band + two full rows), and the factorization solves to
    /// 1e-10 residual (well conditioned: diagonally dominant chain, dense couplings of size 0.05).
    #[test]
    fn dense_rows_are_ordered_last_and_solved() {
        let nc = 300;
        let n = nc + 2;
        let (t, c) = (nc, nc + 1);
        let mut a = vec![vec![0.0; n]; n];
        let mut edges = Vec::new();
        // Chain numbered in a scrambled order, so the ordering has work to do.
        let label = |i: usize| (i * 7) % nc;
        for i in 0..nc {
            let li = label(i);
            a[li][li] = 4.0 + (i as f64 * 0.3).sin();
            if i + 1 < nc {
                let lj = label(i + 1);
                let v = 1.0 + 0.5 * (i as f64).cos();
                a[li][lj] = v;
                a[lj][li] = v;
                edges.push((li, lj));
            }
            for (d, v) in [
                (t, 0.05 * (i as f64).cos()),
                (c, 0.05 + 0.01 * (i % 5) as f64),
            ] {
                a[li][d] = v;
                a[d][li] = v;
                edges.push((d, li));
            }
        }
        a[t][t] = 2.0;
        a[c][c] = -1.0;
        a[t][c] = 0.3;
        a[c][t] = 0.3;
        edges.push((t, c));
        let sym = EnvelopeSymbolic::new(n, &edges);
        let mut last = [sym.perm[n - 2], sym.perm[n - 1]];
        last.sort_unstable();
        assert_eq!(last, [t, c], "dense nodes ordered last");
        let full_rows = (n - 1) + n;
        assert_eq!(
            sym.len(),
            (2 * nc - 1) + full_rows,
            "chain band plus two full rows"
        );
        let signs: Vec<f64> = (0..n).map(|i| if i == c { -1.0 } else { 1.0 }).collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
        factor_and_solve(&sym, &a, &signs, &b);
    }

    /// A non-finite entry makes `factor` return `None` (the IPM then reports Failed), no panic.
    #[test]
    fn non_finite_entries_are_reported() {
        let edges = [(0, 1), (1, 2)];
        let sym = EnvelopeSymbolic::new(3, &edges);
        for bad in [f64::NAN, f64::INFINITY] {
            for (i, j) in [(0, 0), (1, 0), (2, 1), (2, 2)] {
                let mut vals = vec![0.0; sym.len()];
                for k in 0..3 {
                    vals[sym.diagonal(k)] = 2.0;
                }
                vals[sym.position(1, 0).expect("entry")] = 0.5;
                vals[sym.position(2, 1).expect("entry")] = 0.5;
                vals[sym.position(i, j).expect("entry")] = bad;
                let r = sym.factor(&mut vals, &[1.0; 3], 1e-13, 1e-7);
                assert_eq!(r, None, "({i}, {j}) = {bad}");
            }
        }
    }
}
