//! Envelope (profile) LDLᵀ of a sparse symmetric quasi-definite matrix, in a reverse Cuthill-McKee
//! order, stored and factored in panels of four rows.
//!
//! A multiple-shooting KKT system is a chain: every stage couples only with its neighbours. Ordered
//! along the chain (which reverse Cuthill-McKee finds from the graph alone, without knowing what a stage
//! is), the matrix is banded with a band about one stage wide, and its LDLᵀ factor has no fill outside
//! the *envelope* (from the first nonzero of each row to the diagonal). A few dense rows (a free phase
//! duration touches every stage) are ordered last, where their long rows cost one extra band's work.
//!
//! Panels: the row envelopes are short (a dozen entries), so a row-by-row factorization spends most
//! of its instructions on loop and bounds overhead, not on multiply-adds. Consecutive rows are therefore
//! grouped into panels of [`LANES`] rows, stored densely over the columns from the panel's smallest
//! first column to its last row, column-major (the four entries of a column are contiguous). The
//! padding (entries left of a row's own envelope, above the diagonal inside the panel, and the lanes of
//! a short panel) is exactly zero and stays zero in `L`, so the panel factorization computes the same
//! numbers as the row-wise one (up to the order of the additions). Each update of the panel by an
//! earlier column is then one `[f64; 4]` multiply-subtract that LLVM turns into vector instructions
//! (one AVX or two SSE2 instructions), for four rows at once.
//!
//! Symbolic/numeric split as in faer: [`EnvelopeSymbolic`] (ordering, panels, position lookups) is
//! computed once per sparsity pattern; [`EnvelopeSymbolic::factor`] and
//! [`EnvelopeSymbolic::solve_permuted`] work on value arrays the caller owns and do not allocate.
//!
//! No pivoting: a quasi-definite matrix (positive definite block, then negative definite block, made so
//! by a small static regularization) has an LDLᵀ factorization in every symmetric order (Vanderbei,
//! 1995). A pivot of the wrong sign or too small is replaced by `±delta` and counted (dynamic
//! regularization, as QDLDL in Clarabel does); iterative refinement against the unregularized matrix
//! recovers the accuracy.
//!
//! The kernels are compiled twice: for the baseline target and, selected at run time, with AVX
//! enabled. Both run the same sequence of IEEE operations (no fused multiply-add, no reassociation),
//! so they return bit-identical results and a run does not depend on the machine's vector width.

/// Rows per panel: one AVX `f64x4` vector.
const LANES: usize = 4;

/// One column of a panel: the entries of its [`LANES`] rows.
type Col = [f64; LANES];

/// Ordering and panel layout of a symmetric sparsity pattern.
#[derive(Debug, Clone)]
pub(crate) struct EnvelopeSymbolic {
    n: usize,
    /// `perm[new] = old`.
    perm: Vec<usize>,
    /// `iperm[old] = new`.
    iperm: Vec<usize>,
    /// First column of the envelope of row `i` (new indices; `first[i] <= i`).
    first: Vec<usize>,
    /// Panel holding row `i`.
    panel_of: Vec<usize>,
    /// Position of the diagonal entry of row `i` (new indices).
    diag: Vec<usize>,
    panels: Vec<Panel>,
    /// Length of the value arrays.
    len: usize,
}

/// Rows `row..row + rows` (`rows <= LANES`), stored over columns `first..row + rows`, column `c` at
/// `start + (c - first) * LANES`, row `r` in lane `r - row`.
#[derive(Debug, Clone, Copy)]
struct Panel {
    row: usize,
    rows: usize,
    first: usize,
    start: usize,
}

impl Panel {
    /// Number of stored columns.
    fn width(&self) -> usize {
        self.row + self.rows - self.first
    }

    /// Number of columns left of the panel's own rows.
    fn outer(&self) -> usize {
        self.row - self.first
    }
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
        let panels = panels(&first);
        let mut panel_of = vec![0; n];
        let mut diag = vec![0; n];
        for (k, p) in panels.iter().enumerate() {
            for t in 0..p.rows {
                let r = p.row + t;
                panel_of[r] = k;
                diag[r] = p.start + (r - p.first) * LANES + t;
            }
        }
        let len = panels.last().map_or(0, |p| p.start + p.width() * LANES);
        Self {
            n,
            perm,
            iperm,
            first,
            panel_of,
            diag,
            panels,
            len,
        }
    }

    /// Multiply-adds of one factorization, roughly: the sum of the squared row widths.
    #[cfg(test)]
    pub(crate) fn flops(&self) -> usize {
        (0..self.n).map(|i| (i - self.first[i] + 1).pow(2)).sum()
    }

    /// Length of the value arrays (the envelope with its panel padding).
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Position of `(r, c)`, `c <= r` in the new numbering and inside the panel's columns.
    fn slot(&self, r: usize, c: usize) -> usize {
        let p = &self.panels[self.panel_of[r]];
        p.start + (c - p.first) * LANES + (r - p.row)
    }

    /// Position of the symmetric entry `(i, j)` (original indices) in the value arrays, if the envelope
    /// holds it (it always does for pattern entries).
    pub(crate) fn position(&self, i: usize, j: usize) -> Option<usize> {
        let (a, b) = (self.iperm[i], self.iperm[j]);
        let (r, c) = if a >= b { (a, b) } else { (b, a) };
        (c >= self.first[r]).then(|| self.slot(r, c))
    }

    /// Position of the diagonal entry of original index `i`.
    pub(crate) fn diagonal(&self, i: usize) -> usize {
        self.diag[self.iperm[i]]
    }

    /// Factorizes in place: `values` holds the matrix in envelope storage on entry (positions from
    /// [`Self::position`]; the padding is ignored) and `L` (unit diagonal implied) with `D` on the
    /// diagonal on exit, zeros in the padding. `signs[i]` (original indices) is the expected sign of
    /// pivot `i`; a pivot with `sign * d <= eps` becomes `sign * max(|d|, delta)`. Returns the number
    /// of pivots so replaced, or `None` if a pivot is not finite.
    pub(crate) fn factor(
        &self,
        values: &mut [f64],
        signs: &[f64],
        eps: f64,
        delta: f64,
    ) -> Option<usize> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX, checked just above.
            return unsafe { self.factor_avx(values, signs, eps, delta) };
        }
        self.factor_kernel(values, signs, eps, delta)
    }

    /// [`Self::factor_kernel`] compiled with AVX (`[f64; 4]` arithmetic in one instruction).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn factor_avx(&self, values: &mut [f64], signs: &[f64], eps: f64, delta: f64) -> Option<usize> {
        self.factor_kernel(values, signs, eps, delta)
    }

    /// Up-looking LDLᵀ panel by panel (`W = L D` for the panel's rows `R` while they are built):
    /// 1. every earlier column `j`: `W[R, j] = A[R, j] - Σ_k W[R, k] L[j, k]`, four columns (one
    ///    earlier panel) at a time;
    /// 2. `L[R, k] = W[R, k] / d_k`, and the panel's own block loses `Σ_k W[R, k] L[R', k]ᵀ`;
    /// 3. a dense LDLᵀ of the own block, with the pivot replacement rule.
    ///
    /// This is the row-wise up-looking algorithm with its loops reordered; every entry's sum runs
    /// over `k` in increasing order as before, with extra terms that are exact zeros (padding).
    #[inline(always)]
    fn factor_kernel(
        &self,
        values: &mut [f64],
        signs: &[f64],
        eps: f64,
        delta: f64,
    ) -> Option<usize> {
        let mut replaced = 0;
        for (pi, p) in self.panels.iter().enumerate() {
            let (done, rest) = values.split_at_mut(p.start);
            let (cur, _) = rest[..p.width() * LANES].as_chunks_mut::<LANES>();
            // Padding left of each row's envelope (and whole unused lanes) must be zero: it is read.
            for t in 0..LANES {
                let lo = if t < p.rows {
                    self.first[p.row + t]
                } else {
                    p.row + p.rows
                };
                for col in &mut cur[..lo - p.first] {
                    col[t] = 0.0;
                }
            }
            // Earlier columns, one earlier panel q at a time: for q's rows J,
            // W[R, J] = A[R, J] - Σ_k W[R, k] L[J, k], first over the columns k left of q's rows (the
            // four entries L[J, k] are contiguous: a 4x4 block update per k, the 4x4 block of W held in
            // registers), then over q's own columns (its unit lower triangle). Columns of q left of
            // `p.first` are zero in W and not stored. Each sum runs over k in increasing order.
            if p.first < p.row {
                for q in &self.panels[self.panel_of[p.first]..pi] {
                    let lq = self.columns(q, done);
                    let lo = q.row.max(p.first) - q.row;
                    let k0 = p.first.max(q.first);
                    let mut acc = [[0.0; LANES]; LANES];
                    let stored = q.row + lo - p.first..q.row + q.rows - p.first;
                    copy_short(&mut acc[lo..q.rows], &cur[stored.clone()]);
                    if k0 < q.row {
                        let wk = &cur[k0 - p.first..q.row - p.first];
                        let lk = &lq[k0 - q.first..q.outer()];
                        for (w, l) in wk.iter().zip(lk) {
                            for (a, &lj) in acc.iter_mut().zip(l) {
                                for t in 0..LANES {
                                    a[t] -= w[t] * lj;
                                }
                            }
                        }
                    }
                    for (kk, l) in lq[q.outer()..].iter().enumerate() {
                        let w = acc[kk];
                        for (jj, a) in acc.iter_mut().enumerate() {
                            if jj > kk {
                                for t in 0..LANES {
                                    a[t] -= w[t] * l[jj];
                                }
                            }
                        }
                    }
                    copy_short(&mut cur[stored], &acc[lo..q.rows]);
                }
            }
            // W -> L for the earlier columns (all of W[R, k] is final now, one vector division per
            // column), and their contribution to the panel's own block, kept in registers:
            // S[:, jj] = A[R, row + jj] - Σ_k W[R, k] L[row + jj, k], whose diagonal lanes are the
            // partial pivots. The sums run over k in increasing order, as the row-wise algorithm's.
            let (outer, own) = cur.split_at_mut(p.outer());
            let mut s = [[0.0; LANES]; LANES];
            copy_short(&mut s[..p.rows], own);
            for (w, &dpos) in outer.iter_mut().zip(&self.diag[p.first..p.row]) {
                let dk = done[dpos];
                let mut l = *w;
                for v in &mut l {
                    *v /= dk;
                }
                for (sc, &lj) in s.iter_mut().zip(&l) {
                    for t in 0..LANES {
                        sc[t] -= w[t] * lj;
                    }
                }
                *w = l;
            }
            // The panel's own rows: a small dense LDLᵀ.
            for jj in 0..LANES {
                if jj == p.rows {
                    break;
                }
                let j = p.row + jj;
                let mut d = s[jj][jj];
                let sign = signs[self.perm[j]];
                if !d.is_finite() {
                    return None;
                }
                if sign * d <= eps {
                    // Flip rather than shrink: a tiny replacement turns the next pivots into huge
                    // ones of the wrong sign, and the error cascades along the band.
                    d = sign * d.abs().max(delta);
                    replaced += 1;
                }
                let w = s[jj];
                let mut l = [0.0; LANES];
                for t in jj + 1..LANES {
                    l[t] = w[t] / d;
                }
                for kk in jj + 1..LANES {
                    for t in 0..LANES {
                        s[kk][t] -= w[t] * l[kk];
                    }
                }
                l[jj] = d;
                s[jj] = l;
            }
            copy_short(own, &s[..p.rows]);
        }
        Some(replaced)
    }

    /// Solves `L D Lᵀ x = b` in place on the permuted vector `x` (see [`EnvelopeSymbolic::permute`]).
    pub(crate) fn solve_permuted(&self, factor: &[f64], x: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX, checked just above.
            return unsafe { self.solve_avx(factor, x) };
        }
        self.solve_kernel(factor, x);
    }

    /// [`Self::solve_kernel`] compiled with AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn solve_avx(&self, factor: &[f64], x: &mut [f64]) {
        self.solve_kernel(factor, x);
    }

    /// Forward substitution with `L`, scaling by `D⁻¹`, back substitution with `Lᵀ`, panel by panel.
    #[inline(always)]
    fn solve_kernel(&self, factor: &[f64], x: &mut [f64]) {
        let x = &mut x[..self.n];
        for p in &self.panels {
            let cols = self.columns(p, factor);
            let (before, xp) = x[p.first..].split_at_mut(p.outer());
            let xp = &mut xp[..p.rows];
            let mut acc = [0.0; LANES];
            copy_short(&mut acc[..p.rows], xp);
            for (l, &xk) in cols.iter().zip(before.iter()) {
                for t in 0..LANES {
                    acc[t] -= l[t] * xk;
                }
            }
            // Fixed trip counts (with a test on `p.rows`) let LLVM unroll the in-panel loops.
            for jj in 0..LANES {
                if jj < p.rows {
                    let l = &cols[p.outer() + jj];
                    let xj = acc[jj];
                    for t in 0..LANES {
                        if t > jj {
                            acc[t] -= l[t] * xj;
                        }
                    }
                }
            }
            copy_short(xp, &acc[..p.rows]);
        }
        for p in &self.panels {
            let cols = self.columns(p, factor);
            let xp = &mut x[p.row..p.row + p.rows];
            for t in 0..LANES {
                if t < p.rows {
                    xp[t] /= cols[p.outer() + t][t];
                }
            }
        }
        for p in self.panels.iter().rev() {
            let cols = self.columns(p, factor);
            let (before, xp) = x[p.first..].split_at_mut(p.outer());
            let xp = &mut xp[..p.rows];
            let mut xs = [0.0; LANES];
            for jj in (0..LANES).rev() {
                if jj < p.rows {
                    let l = &cols[p.outer() + jj];
                    let mut s = xp[jj];
                    for t in 0..LANES {
                        if t > jj {
                            s -= l[t] * xs[t];
                        }
                    }
                    xs[jj] = s;
                }
            }
            copy_short(xp, &xs[..p.rows]);
            for (l, xk) in cols.iter().zip(before.iter_mut()) {
                *xk -= (l[0] * xs[0] + l[1] * xs[1]) + (l[2] * xs[2] + l[3] * xs[3]);
            }
        }
    }

    /// The stored columns of panel `p` in `values`.
    #[inline(always)]
    fn columns<'a>(&self, p: &Panel, values: &'a [f64]) -> &'a [Col] {
        values[p.start..p.start + p.width() * LANES]
            .as_chunks::<LANES>()
            .0
    }

    /// The ordering: the original index of every new position.
    pub(crate) fn permutation(&self) -> &[usize] {
        &self.perm
    }

    /// `out[new] = v[perm[new]]`.
    #[cfg(test)]
    pub(crate) fn permute(&self, v: &[f64], out: &mut [f64]) {
        for (o, &p) in out.iter_mut().zip(&self.perm) {
            *o = v[p];
        }
    }

    /// `out[perm[new]] = v[new]`.
    #[cfg(test)]
    pub(crate) fn unpermute(&self, v: &[f64], out: &mut [f64]) {
        for (x, &p) in v.iter().zip(&self.perm) {
            out[p] = *x;
        }
    }

    /// Number of entries in the envelope proper (diagonal included, panel padding excluded).
    #[cfg(test)]
    pub(crate) fn envelope_len(&self) -> usize {
        (0..self.n).map(|i| i - self.first[i] + 1).sum()
    }

    /// `y = A x` for the symmetric matrix `A` in envelope storage, both vectors permuted.
    #[cfg(test)]
    pub(crate) fn mul_permuted(&self, a: &[f64], x: &[f64], y: &mut [f64]) {
        y.fill(0.0);
        for i in 0..self.n {
            y[i] += a[self.diag[i]] * x[i];
            for c in self.first[i]..i {
                let v = a[self.slot(i, c)];
                y[i] += v * x[c];
                y[c] += v * x[i];
            }
        }
    }
}

/// `dst = src` for slices of at most [`LANES`] elements: a fixed-size copy for a full panel, because a
/// variable-length copy becomes a `memcpy` call that costs more than the arithmetic around it.
#[inline(always)]
fn copy_short<T: Copy>(dst: &mut [T], src: &[T]) {
    if dst.len() == LANES {
        dst[..LANES].copy_from_slice(&src[..LANES]);
    } else {
        dst.copy_from_slice(src);
    }
}

/// Cuts the rows into panels of up to [`LANES`] consecutive rows. A row whose envelope starts far left
/// of the panel's (a dense row after the chain) would widen the panel for all its rows: it starts a new
/// panel when the widening costs more than half its own envelope.
fn panels(first: &[usize]) -> Vec<Panel> {
    let n = first.len();
    let mut panels = Vec::with_capacity(n.div_ceil(LANES));
    let (mut row, mut start) = (0, 0);
    while row < n {
        let mut f = first[row];
        let mut end = row + 1;
        while end < n && end < row + LANES {
            let grow = f.saturating_sub(first[end]);
            if 2 * grow > end + 1 - first[end] {
                break;
            }
            f = f.min(first[end]);
            end += 1;
        }
        let p = Panel {
            row,
            rows: end - row,
            first: f,
            start,
        };
        start += p.width() * LANES;
        panels.push(p);
        row = end;
    }
    panels
}

/// A symmetric pattern's neighbour lists (sorted, without duplicates or the diagonal), stored in
/// one array: built in two passes over the edges, with no allocation per node.
pub(crate) struct Adjacency {
    ptr: Vec<usize>,
    idx: Vec<usize>,
}

impl Adjacency {
    /// Number of nodes.
    pub(crate) fn len(&self) -> usize {
        self.ptr.len() - 1
    }

    /// The neighbour lists in node order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = &[usize]> {
        self.ptr.windows(2).map(|w| &self.idx[w[0]..w[1]])
    }
}

impl std::ops::Index<usize> for Adjacency {
    type Output = [usize];
    fn index(&self, v: usize) -> &[usize] {
        &self.idx[self.ptr[v]..self.ptr[v + 1]]
    }
}

/// Sorted neighbour lists of the symmetric pattern given by its off-diagonal `edges`.
pub(crate) fn adjacency(n: usize, edges: &[(usize, usize)]) -> Adjacency {
    let mut count = vec![0usize; n + 1];
    for &(i, j) in edges {
        if i != j {
            count[i + 1] += 1;
            count[j + 1] += 1;
        }
    }
    for v in 0..n {
        count[v + 1] += count[v];
    }
    let mut fill = count.clone();
    let mut idx = vec![0; count[n]];
    for &(i, j) in edges {
        if i != j {
            idx[fill[i]] = j;
            fill[i] += 1;
            idx[fill[j]] = i;
            fill[j] += 1;
        }
    }
    // Sort and deduplicate each list, compacting in place.
    let mut ptr = vec![0; n + 1];
    let mut out = 0;
    for v in 0..n {
        let (lo, hi) = (count[v], count[v + 1]);
        idx[lo..hi].sort_unstable();
        let mut last = usize::MAX;
        for k in lo..hi {
            let w = idx[k];
            if w != last {
                idx[out] = w;
                out += 1;
                last = w;
            }
        }
        ptr[v + 1] = out;
    }
    idx.truncate(out);
    Adjacency { ptr, idx }
}

/// Reverse Cuthill-McKee: breadth-first from a pseudo-peripheral node of each component, neighbours in
/// increasing degree, the whole order reversed; dense nodes last.
fn reverse_cuthill_mckee(adj: &Adjacency) -> Vec<usize> {
    let n = adj.len();
    let dense_limit = DENSE_DEGREE.max(n / 16);
    let dense: Vec<bool> = adj.iter().map(|a| a.len() > dense_limit).collect();
    // Degrees among the nodes that are not dense, computed once (the sorts below query them often).
    let degrees: Vec<usize> = adj
        .iter()
        .map(|a| a.iter().filter(|&&u| !dense[u]).count())
        .collect();
    let degree = |v: usize| degrees[v];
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
    adj: &Adjacency,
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
        assert_eq!(
            sym.envelope_len(),
            2 * n - 1,
            "envelope of a path is its band"
        );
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
            sym.envelope_len(),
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

/// The row-wise envelope LDLᵀ this module used before the panels (one short dot product per entry),
/// kept as the reference the panel kernels are checked against. Row `i` (new numbering) holds
/// columns `first[i]..=i` contiguously from `start[i]`, diagonal last.
#[cfg(test)]
mod reference {
    use super::EnvelopeSymbolic;

    /// Row offsets of the row-wise storage.
    pub(super) fn starts(first: &[usize]) -> Vec<usize> {
        let mut start = vec![0];
        for (i, &f) in first.iter().enumerate() {
            start.push(start[i] + i - f + 1);
        }
        start
    }

    /// The envelope of `values` (panel storage of `sym`) copied into row-wise storage.
    pub(super) fn to_rows(sym: &EnvelopeSymbolic, values: &[f64]) -> Vec<f64> {
        let mut rows = Vec::new();
        for i in 0..sym.n {
            for c in sym.first[i]..=i {
                rows.push(values[sym.slot(i, c)]);
            }
        }
        rows
    }

    /// The former `EnvelopeSymbolic::factor`, verbatim but for the storage arguments.
    pub(super) fn factor(
        sym: &EnvelopeSymbolic,
        values: &mut [f64],
        signs: &[f64],
        eps: f64,
        delta: f64,
    ) -> Option<usize> {
        let (first, start) = (&sym.first, starts(&sym.first));
        let mut replaced = 0;
        for i in 0..sym.n {
            let (fi, si) = (first[i], start[i]);
            let (done, rest) = values.split_at_mut(si);
            let row = &mut rest[..=i - fi];
            for j in fi..i {
                let (fj, sj) = (first[j], start[j]);
                let k0 = fi.max(fj);
                let lj = &done[sj + k0 - fj..sj + j - fj];
                let wi = &row[k0 - fi..j - fi];
                let t = row[j - fi] - dot(wi, lj);
                row[j - fi] = t;
            }
            let mut d = row[i - fi];
            for j in fi..i {
                let dj = done[start[j + 1] - 1];
                let w = row[j - fi];
                let l = w / dj;
                d -= w * l;
                row[j - fi] = l;
            }
            let sign = signs[sym.perm[i]];
            if !d.is_finite() {
                return None;
            }
            if sign * d <= eps {
                d = sign * d.abs().max(delta);
                replaced += 1;
            }
            row[i - fi] = d;
        }
        Some(replaced)
    }

    /// The former `EnvelopeSymbolic::solve_permuted`.
    pub(super) fn solve(sym: &EnvelopeSymbolic, factor: &[f64], x: &mut [f64]) {
        let (first, start) = (&sym.first, starts(&sym.first));
        for i in 0..sym.n {
            let (fi, si) = (first[i], start[i]);
            let s = dot(&factor[si..si + i - fi], &x[fi..i]);
            x[i] -= s;
        }
        for i in 0..sym.n {
            x[i] /= factor[start[i + 1] - 1];
        }
        for i in (0..sym.n).rev() {
            let (fi, si) = (first[i], start[i]);
            let xi = x[i];
            for (xk, l) in x[fi..i].iter_mut().zip(&factor[si..si + i - fi]) {
                *xk -= l * xi;
            }
        }
    }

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
}

#[cfg(test)]
mod panel_tests {
    use super::*;

    /// Seeded uniform numbers in [-0.5, 0.5).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
        fn below(&mut self, k: usize) -> usize {
            (((self.next() + 0.5) * k as f64) as usize).min(k - 1)
        }
    }

    /// A test matrix (dense, original numbering), its pattern and its pivot signs.
    struct Case {
        a: Vec<Vec<f64>>,
        edges: Vec<(usize, usize)>,
        signs: Vec<f64>,
    }

    /// A random symmetric quasi-definite matrix of `n` nodes: each node couples to a random subset of
    /// the previous 1..=8 nodes (ragged envelopes), the last `dense` nodes to every other node (degree
    /// above 128 when `n` > 130, so the ordering puts them last). Node signs are random; the diagonal has
    /// the node's sign and dominates its row, so both sign blocks are definite and every symmetric
    /// order has a well-conditioned LDLᵀ. Labels are scrambled so the ordering has work to do.
    /// `flip` nodes get a diagonal of the wrong sign (pivot replacement).
    fn case(n: usize, dense: usize, flip: usize, seed: u64) -> Case {
        let mut rng = Lcg(seed);
        let mut label: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            label.swap(i, rng.below(i + 1));
        }
        let mut a = vec![vec![0.0; n]; n];
        let mut edges = Vec::new();
        let mut couple = |a: &mut Vec<Vec<f64>>, i: usize, j: usize, v: f64| {
            let (li, lj) = (label[i], label[j]);
            a[li][lj] = v;
            a[lj][li] = v;
            edges.push((li, lj));
        };
        let chain = n - dense;
        for i in 1..chain {
            let bw = 1 + rng.below(8);
            for j in i.saturating_sub(bw)..i {
                if j + 1 == i || rng.next() > 0.0 {
                    couple(&mut a, i, j, rng.next());
                }
            }
        }
        for i in chain..n {
            for j in 0..i {
                couple(&mut a, i, j, 0.2 * rng.next());
            }
        }
        let signs: Vec<f64> = (0..n)
            .map(|_| if rng.next() > -0.2 { 1.0 } else { -1.0 })
            .collect();
        for i in 0..n {
            let row: f64 = a[i].iter().map(|v| v.abs()).sum();
            a[i][i] = signs[i] * (1.0 + row + rng.next());
        }
        for i in 0..flip.min(n) {
            let k = label[(i * 7 + 3) % n];
            a[k][k] = -a[k][k];
        }
        Case { a, edges, signs }
    }

    /// Panel storage of the dense symmetric `a`; the padding is filled with garbage that `factor` must
    /// ignore.
    fn load(sym: &EnvelopeSymbolic, a: &[Vec<f64>]) -> Vec<f64> {
        let mut vals = vec![7.5; sym.len()];
        for i in 0..a.len() {
            for j in 0..=i {
                if let Some(p) = sym.position(i, j) {
                    vals[p] = a[i][j];
                }
            }
        }
        vals
    }

    /// Storage slots outside the envelope proper (padding).
    fn padding(sym: &EnvelopeSymbolic) -> Vec<usize> {
        let mut used = vec![false; sym.len()];
        for i in 0..sym.n {
            for c in sym.first[i]..=i {
                used[sym.slot(i, c)] = true;
            }
        }
        (0..sym.len()).filter(|&k| !used[k]).collect()
    }

    /// Factors `c` with the panel kernel and the row-wise reference and compares: same replaced-pivot
    /// count, every `L`/`D` entry within 1e-12 relative (both compute the same sums, in different
    /// orders: the reference's dot products use four partial sums, the panels sum sequentially; on
    /// these diagonally dominant matrices the growth is O(1), so the two differ by a few hundred
    /// ulps at most, and 1e-12 is ~4500 ulps), zeros in the padding, and a solve that matches the
    /// reference to 1e-12 and the dense residual to 1e-11 (‖b‖ = O(1), condition O(10)).
    /// Returns the replaced count.
    fn check(c: &Case, delta: f64) -> usize {
        let n = c.a.len();
        let sym = EnvelopeSymbolic::new(n, &c.edges);
        let mut vals = load(&sym, &c.a);
        let mut rows = reference::to_rows(&sym, &vals);
        let got = sym
            .factor(&mut vals, &c.signs, 1e-13, delta)
            .expect("finite");
        let want = reference::factor(&sym, &mut rows, &c.signs, 1e-13, delta).expect("finite");
        assert_eq!(got, want, "n = {n}: replaced pivots");
        let fact_rows = reference::to_rows(&sym, &vals);
        for (k, (x, y)) in fact_rows.iter().zip(&rows).enumerate() {
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "n = {n}: entry {k}: panel {x} vs rows {y}"
            );
        }
        for k in padding(&sym) {
            assert_eq!(vals[k], 0.0, "n = {n}: padding slot {k}");
        }
        let b: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin()).collect();
        let mut xp = vec![0.0; n];
        sym.permute(&b, &mut xp);
        let mut xr = xp.clone();
        sym.solve_permuted(&vals, &mut xp);
        reference::solve(&sym, &rows, &mut xr);
        for (x, y) in xp.iter().zip(&xr) {
            assert!((x - y).abs() <= 1e-12 * y.abs().max(1.0), "n = {n}: solve");
        }
        if got == 0 {
            let mut x = vec![0.0; n];
            sym.unpermute(&xp, &mut x);
            for i in 0..n {
                let r: f64 = (0..n).map(|j| c.a[i][j] * x[j]).sum::<f64>() - b[i];
                assert!(r.abs() < 1e-11, "n = {n}: row {i}: residual {r}");
            }
        }
        got
    }

    /// Every size from 1 to 41 (all remainders modulo the panel height), with 0, 1 and 2 trailing
    /// coupled-to-everything rows, against the row-wise reference.
    #[test]
    fn panel_factor_matches_row_wise_on_small_sizes() {
        for n in 1..=41 {
            for dense in 0..=2.min(n - 1) {
                let replaced = check(&case(n, dense, 0, 1000 + n as u64), 1e-7);
                assert_eq!(replaced, 0, "quasi-definite: no pivot replaced");
            }
        }
    }

    /// Long chains with 1 to 3 dense rows (degree > 128, ordered last): the dense rows get a panel of
    /// their own (no chain row pays for their width), and the factorization matches the reference.
    #[test]
    fn panel_factor_matches_row_wise_with_dense_rows() {
        for (n, dense) in [(301, 1), (302, 2), (403, 3), (250, 0)] {
            let c = case(n, dense, 0, n as u64);
            let sym = EnvelopeSymbolic::new(n, &c.edges);
            if dense > 0 {
                let last = sym.panels.last().expect("panels");
                assert_eq!((last.row, last.rows), (n - dense, dense), "n = {n}");
            }
            let widest_chain = sym.panels[..sym.panels.len() - usize::from(dense > 0)]
                .iter()
                .map(Panel::width)
                .max()
                .expect("chain panels");
            assert!(
                widest_chain < n / 4,
                "n = {n}: chain panels keep the band's width"
            );
            assert_eq!(check(&c, 1e-7), 0);
        }
    }

    /// Pivots of the wrong sign are replaced exactly as the row-wise code does: same count (nonzero),
    /// same factors. (`delta` = 0.5 keeps the replaced pivots, hence the factor, well scaled, so the
    /// 1e-12 comparison stays meaningful.)
    #[test]
    fn pivot_replacement_matches_row_wise() {
        for (n, dense, flip) in [(9, 0, 2), (57, 1, 5), (160, 2, 9)] {
            let replaced = check(&case(n, dense, flip, 77 + n as u64), 0.5);
            assert!(
                replaced > 0,
                "n = {n}: the flipped diagonals trigger replacements"
            );
        }
    }

    /// The AVX and baseline builds of the kernels give bit-identical factors and solutions (same IEEE
    /// operations in the same order, no FMA). Skips on CPUs without AVX.
    #[test]
    #[cfg_attr(
        not(target_arch = "x86_64"),
        ignore = "the AVX kernels exist on x86_64 only"
    )]
    fn avx_and_baseline_kernels_agree_bitwise() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx") {
                eprintln!("skipped: no AVX on this CPU");
                return;
            }
            for (n, dense, flip) in [(37, 1, 0), (302, 2, 3)] {
                let c = case(n, dense, flip, 5 + n as u64);
                let sym = EnvelopeSymbolic::new(n, &c.edges);
                let mut v1 = load(&sym, &c.a);
                let mut v2 = v1.clone();
                // SAFETY: AVX support checked above.
                let r1 = unsafe { sym.factor_avx(&mut v1, &c.signs, 1e-13, 0.5) };
                let r2 = sym.factor_kernel(&mut v2, &c.signs, 1e-13, 0.5);
                assert_eq!(r1, r2);
                assert!(v1.iter().zip(&v2).all(|(x, y)| x.to_bits() == y.to_bits()));
                let mut x1: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
                let mut x2 = x1.clone();
                // SAFETY: AVX support checked above.
                unsafe { sym.solve_avx(&v1, &mut x1) };
                sym.solve_kernel(&v2, &mut x2);
                assert!(x1.iter().zip(&x2).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
    }
}
