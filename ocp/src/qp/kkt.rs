//! The reduced KKT matrix's symbolic structure: small "leaf" groups of variables eliminated first,
//! then an envelope factorization of the rest ([`EnvelopeSymbolic`]).
//!
//! An envelope (profile) method cannot exploit a branch hanging off the stage chain: wherever the
//! branch's rows are placed, some rows of the chain must reach across them. The point forces of the
//! locomotion OCP are such branches: each point's 3 forces couple only among themselves (their
//! friction cone) and to the 6 rows that link them to the contact wrench. Eliminating every such
//! group first, with a dense `g x g` LDLᵀ and its Schur complement on the rows it touches (a clique
//! among its border, added to the envelope's pattern), leaves the chain as narrow as under wrench
//! control.
//!
//! A (level-1) leaf is a connected group of at most [`MAX_LEAF`] primal variables whose other
//! neighbours are all constraint rows (at most [`MAX_BORDER`] of them). A level-2 leaf is a set of at
//! most [`MAX_LEAF_ROWS`] rows that is exactly the border of the level-1 leaves it touches and whose
//! other neighbours are few variables: the 6 rows linking a node's point forces to its wrench, which
//! after level 1 hang off the wrench as one dense block. Leaves of one level never touch each other,
//! so they are eliminated independently, level 1 first. Without leaves, the factorization and the
//! solves are the envelope's own, operation for operation.
use super::envelope::{EnvelopeSymbolic, adjacency};
use crate::helper_thread::{HelperThread, SharedSlice as Shared};

/// Largest leaf group.
const MAX_LEAF: usize = 4;
/// Largest border of a leaf (its fill is a dense `border x border` Schur update).
const MAX_BORDER: usize = 16;
/// Largest level-2 leaf (a set of rows bordering level-1 leaves).
const MAX_LEAF_ROWS: usize = 8;
/// Fewer leaves than this are eliminated on one thread: a hand-over costs about a microsecond, a leaf
/// a fraction of one.
const MIN_SPLIT_LEAVES: usize = 256;
/// How far from the middle the split between the two threads' leaves is searched for.
const SPLIT_SEARCH: usize = 64;

/// One eliminated group: its variables and border (original indices, the border sorted) and where its
/// values live after the envelope's in the value array.
#[derive(Debug, Clone)]
struct Leaf {
    vars: Vec<usize>,
    border: Vec<usize>,
    /// `g x g` row-major block (lower triangle used): the matrix on entry, `L` and `D⁻¹` (on the
    /// diagonal) on exit.
    block: usize,
    /// `g x s` row-major coupling `C` (row `a`, border entry `t`) on entry, `D⁻¹ L⁻¹ C` on exit.
    coupling: usize,
    /// Envelope positions of the border's lower-triangle pairs `(t1 >= t2)`, row by row.
    schur: Vec<usize>,
}

/// Leaf elimination plus envelope: ordering, positions, factorization and solves.
#[derive(Debug, Clone)]
pub(crate) struct KktSymbolic {
    n: usize,
    env: EnvelopeSymbolic,
    /// Original index of each permuted envelope position.
    rest_perm: Vec<usize>,
    /// Envelope index (envelope numbering before its permutation) of each original index, or
    /// `usize::MAX` for a leaf variable.
    env_of: Vec<usize>,
    /// `(leaf, local index)` of each original index in a leaf, `(usize::MAX, 0)` otherwise.
    leaf_of: Vec<(usize, usize)>,
    leaves: Vec<Leaf>,
    env_signs: Vec<f64>,
    signs: Vec<f64>,
    len: usize,
    /// The leaves of each of two threads, in elimination order, when they can be split (see
    /// [`Self::split_leaves`]).
    halves: Option<[Vec<usize>; 2]>,
}

impl KktSymbolic {
    /// The structure of the `n x n` symmetric pattern given by its off-diagonal `edges`, whose first
    /// `primal` indices are variables (candidates for leaves) and the others constraint rows; `signs`
    /// are the expected pivot signs (original indices).
    pub(crate) fn new(n: usize, primal: usize, edges: &[(usize, usize)], signs: &[f64]) -> Self {
        let adj = adjacency(n, edges);
        // Level 1: connected components of the primal subgraph, small, bordered by rows only.
        let mut leaf_of = vec![(usize::MAX, 0); n];
        let mut seen = vec![false; n];
        let mut groups: Vec<(Vec<usize>, Vec<usize>)> = Vec::new();
        for v in 0..primal {
            if seen[v] {
                continue;
            }
            let mut comp = vec![v];
            seen[v] = true;
            let mut k = 0;
            while k < comp.len() {
                for &w in &adj[comp[k]] {
                    if w < primal && !seen[w] {
                        seen[w] = true;
                        comp.push(w);
                    }
                }
                k += 1;
            }
            if comp.len() > MAX_LEAF {
                continue;
            }
            comp.sort_unstable();
            let mut border: Vec<usize> = comp
                .iter()
                .flat_map(|&c| adj[c].iter().copied())
                .filter(|&w| w >= primal)
                .collect();
            border.sort_unstable();
            border.dedup();
            if border.len() <= MAX_BORDER {
                groups.push((comp, border));
            }
        }
        for (g, (vars, _)) in groups.iter().enumerate() {
            for (a, &v) in vars.iter().enumerate() {
                leaf_of[v] = (g, a);
            }
        }
        // Level 2: a set of rows that is exactly the border of the level-1 leaves it touches (the rows
        // linking point forces to a wrench), small, whose other neighbours are few variables. After
        // level 1 these rows are a dense block hanging off those variables: a leaf again.
        let mut borders: Vec<&Vec<usize>> = groups.iter().map(|(_, b)| b).collect();
        borders.sort_unstable();
        borders.dedup();
        let mut second = Vec::new();
        let mut taken = vec![false; n];
        for rows in borders {
            if rows.is_empty() || rows.len() > MAX_LEAF_ROWS || rows.iter().any(|&r| r < primal) {
                continue;
            }
            let mut outside = Vec::new();
            let mut closed = !rows.iter().any(|&r| taken[r]);
            for &r in rows {
                for &w in &adj[r] {
                    if rows.binary_search(&w).is_ok() {
                        continue;
                    }
                    match leaf_of[w].0 {
                        usize::MAX => outside.push(w),
                        l => closed &= groups[l].1 == *rows,
                    }
                }
            }
            outside.sort_unstable();
            outside.dedup();
            // Few outside neighbours relative to the rows: the fill (a clique on them) stays small.
            let narrow = outside.len() <= MAX_BORDER.min(2 * rows.len());
            if closed && narrow && outside.iter().all(|&w| w < primal) {
                for &r in rows {
                    taken[r] = true;
                }
                second.push((rows.clone(), outside));
            }
        }
        let level1 = groups.len();
        for (vars, border) in second {
            for (a, &v) in vars.iter().enumerate() {
                leaf_of[v] = (groups.len(), a);
            }
            groups.push((vars, border));
        }
        let mut env_of = vec![usize::MAX; n];
        let mut rest = Vec::with_capacity(n);
        for i in 0..n {
            if leaf_of[i].0 == usize::MAX {
                env_of[i] = rest.len();
                rest.push(i);
            }
        }
        let mut env_edges: Vec<(usize, usize)> = edges
            .iter()
            .filter(|&&(i, j)| env_of[i] != usize::MAX && env_of[j] != usize::MAX)
            .map(|&(i, j)| (env_of[i], env_of[j]))
            .collect();
        // A leaf's Schur complement fills its border: in the envelope, unless the border is itself
        // a (level-2) leaf.
        for (_, border) in &groups {
            if border.iter().all(|&b| env_of[b] != usize::MAX) {
                for (t, &a) in border.iter().enumerate() {
                    for &b in &border[..t] {
                        env_edges.push((env_of[a], env_of[b]));
                    }
                }
            }
        }
        let env = EnvelopeSymbolic::new(rest.len(), &env_edges);
        let rest_perm = env.permutation().iter().map(|&e| rest[e]).collect();
        let mut len = env.len();
        let leaves = groups
            .into_iter()
            .map(|(vars, border)| {
                let (g, s) = (vars.len(), border.len());
                let leaf = Leaf {
                    vars,
                    border,
                    block: len,
                    coupling: len + g * g,
                    schur: Vec::new(),
                };
                len += g * g + g * s;
                leaf
            })
            .collect();
        let env_signs = rest.iter().map(|&i| signs[i]).collect();
        let mut sym = Self {
            n,
            env,
            rest_perm,
            env_of,
            leaf_of,
            leaves,
            env_signs,
            signs: signs.to_vec(),
            len,
            halves: None,
        };
        let schur: Vec<Vec<usize>> = sym
            .leaves
            .iter()
            .map(|l| {
                let b = &l.border;
                (0..b.len())
                    .flat_map(|t1| (0..=t1).map(move |t2| (b[t1], b[t2])))
                    .map(|(i, j)| sym.position(i, j).expect("border clique in the pattern"))
                    .collect()
            })
            .collect();
        for (l, s) in sym.leaves.iter_mut().zip(schur) {
            l.schur = s;
        }
        sym.halves = sym.split_leaves(level1);
        sym
    }

    /// Two lists of leaves that two threads can eliminate at once, with the same arithmetic as one
    /// thread: the level-1 leaves before and after a split index near the middle, and each level-2
    /// leaf with the level-1 leaves it borders. Valid when no value position (of the factor) and no
    /// index (of the solves) is touched by leaves of both lists; then every entry sees the same
    /// updates in the same order as in the sequential elimination, and the results agree bit for bit.
    /// `None` for few leaves or when no split index near the middle is valid.
    fn split_leaves(&self, level1: usize) -> Option<[Vec<usize>; 2]> {
        if self.leaves.len() < MIN_SPLIT_LEAVES || level1 < 2 {
            return None;
        }
        let mid = level1 / 2;
        (0..SPLIT_SEARCH.min(mid))
            .flat_map(|d| [mid + d, mid - d])
            .filter(|&k| k > 0 && k < level1)
            .find_map(|k| self.try_split(level1, k))
    }

    /// [`Self::split_leaves`] at level-1 index `k`.
    fn try_split(&self, level1: usize, k: usize) -> Option<[Vec<usize>; 2]> {
        // Owner bits (1, 2) of every value position and every index touched so far, 0 for none.
        let mut pos_owner = vec![0u8; self.len];
        let mut idx_owner = vec![0u8; self.n];
        // Marks what `leaf` touches (its block and coupling, its Schur targets; its variables and
        // border) as `side`'s; false if the other side touched any of it.
        fn claim(leaf: &Leaf, side: u8, pos_owner: &mut [u8], idx_owner: &mut [u8]) -> bool {
            let (g, s) = (leaf.vars.len(), leaf.border.len());
            let own = leaf.block..leaf.block + g * g + g * s;
            for p in own.chain(leaf.schur.iter().copied()) {
                if pos_owner[p] & !side != 0 {
                    return false;
                }
                pos_owner[p] |= side;
            }
            for &i in leaf.vars.iter().chain(&leaf.border) {
                if idx_owner[i] & !side != 0 {
                    return false;
                }
                idx_owner[i] |= side;
            }
            true
        }
        let mut halves = [Vec::new(), Vec::new()];
        for (l, leaf) in self.leaves[..level1].iter().enumerate() {
            let side = if l < k { 1 } else { 2 };
            if !claim(leaf, side, &mut pos_owner, &mut idx_owner) {
                return None;
            }
            halves[usize::from(side - 1)].push(l);
        }
        for (l, leaf) in self.leaves.iter().enumerate().skip(level1) {
            // The side of the level-1 leaves it borders (their Schur complements land in its block).
            let own = leaf.block..leaf.block + leaf.vars.len() * leaf.vars.len();
            let seen = own.fold(0u8, |acc, p| acc | pos_owner[p]);
            let side = match seen {
                0 | 1 => 1,
                2 => 2,
                _ => return None,
            };
            if !claim(leaf, side, &mut pos_owner, &mut idx_owner) {
                return None;
            }
            halves[usize::from(side - 1)].push(l);
        }
        Some(halves)
    }

    /// Whether the leaves are eliminated on two threads when a helper is given.
    pub(crate) fn splits(&self) -> bool {
        self.halves.is_some()
    }

    /// Matrix dimension.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// Length of the value arrays.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Number of leaf groups eliminated before the envelope.
    #[cfg(test)]
    pub(crate) fn leaves(&self) -> usize {
        self.leaves.len()
    }

    /// Multiply-adds of one factorization, roughly.
    #[cfg(test)]
    pub(crate) fn flops(&self) -> usize {
        self.env.flops()
            + self
                .leaves
                .iter()
                .map(|l| {
                    let (g, s) = (l.vars.len(), l.border.len());
                    g * g * g + g * g * s + g * s * s
                })
                .sum::<usize>()
    }

    /// Position of the symmetric entry `(i, j)` (original indices) in the value arrays, if the
    /// structure holds it (it always does for pattern entries).
    pub(crate) fn position(&self, i: usize, j: usize) -> Option<usize> {
        let (ei, ej) = (self.env_of[i], self.env_of[j]);
        if ei != usize::MAX && ej != usize::MAX {
            return self.env.position(ei, ej);
        }
        // A leaf variable and another of the same leaf or of its border (which may be a later leaf).
        let within = |v: usize, other: usize| -> Option<usize> {
            let (l, a) = self.leaf_of[v];
            let leaf = self.leaves.get(l)?;
            let g = leaf.vars.len();
            let (lo, lb) = self.leaf_of[other];
            if lo == l {
                return Some(leaf.block + a.max(lb) * g + a.min(lb));
            }
            let t = leaf.border.binary_search(&other).ok()?;
            Some(leaf.coupling + a * leaf.border.len() + t)
        };
        within(i, j).or_else(|| within(j, i))
    }

    /// Position of the diagonal entry of original index `i`.
    pub(crate) fn diagonal(&self, i: usize) -> usize {
        match self.env_of[i] {
            usize::MAX => {
                let (l, a) = self.leaf_of[i];
                let leaf = &self.leaves[l];
                leaf.block + a * leaf.vars.len() + a
            }
            e => self.env.diagonal(e),
        }
    }

    /// Factorizes in place (see [`EnvelopeSymbolic::factor`] for the pivot rule, applied to the leaves'
    /// pivots too): each leaf's LDLᵀ, its Schur complement into the envelope, then the envelope.
    /// With a `helper` and a split ([`Self::splits`]) the leaves are eliminated on two threads, with the
    /// same results. Returns the number of replaced pivots, or `None` if a pivot is not finite.
    pub(crate) fn factor(
        &self,
        values: &mut [f64],
        eps: f64,
        delta: f64,
        helper: Option<&mut HelperThread>,
    ) -> Option<usize> {
        let shared = Shared::new(values);
        let replaced = match (helper, &self.halves) {
            (Some(h), Some([a, b])) => {
                let mut theirs = None;
                let mine = h.run(
                    &mut || theirs = self.factor_leaves(b, shared, eps, delta),
                    || self.factor_leaves(a, shared, eps, delta),
                );
                mine? + theirs?
            }
            _ => self.factor_leaves(0..self.leaves.len(), shared, eps, delta)?,
        };
        let env_len = self.env.len();
        Some(
            replaced
                + self
                    .env
                    .factor(&mut values[..env_len], &self.env_signs, eps, delta)?,
        )
    }

    /// Eliminates the `leaves` in order (see [`Shared`] for the sharing of `values`).
    fn factor_leaves(
        &self,
        leaves: impl IntoIterator<Item = impl std::borrow::Borrow<usize>>,
        values: Shared,
        eps: f64,
        delta: f64,
    ) -> Option<usize> {
        let mut replaced = 0;
        for l in leaves {
            let leaf = &self.leaves[*l.borrow()];
            let (g, s) = (leaf.vars.len(), leaf.border.len());
            // SAFETY: the leaf's own block and coupling: no other leaf's, and no Schur target.
            let cur = unsafe { values.slice(leaf.block, g * g + g * s) };
            let (blk, y) = cur.split_at_mut(g * g);
            // Dense LDLᵀ of the block (lower triangle), row by row.
            for j in 0..g {
                for k in 0..j {
                    let mut v = blk[j * g + k];
                    for t in 0..k {
                        v -= blk[j * g + t] * blk[k * g + t] * blk[t * g + t];
                    }
                    blk[j * g + k] = v / blk[k * g + k];
                }
                let mut d = blk[j * g + j];
                for t in 0..j {
                    d -= blk[j * g + t] * blk[j * g + t] * blk[t * g + t];
                }
                if !d.is_finite() {
                    return None;
                }
                let sign = self.signs[leaf.vars[j]];
                if sign * d <= eps {
                    d = sign * d.abs().max(delta);
                    replaced += 1;
                }
                blk[j * g + j] = d;
            }
            // Y = L⁻¹ C.
            for a in 1..g {
                let (done, rest) = y.split_at_mut(a * s);
                let ya = &mut rest[..s];
                for k in 0..a {
                    let l = blk[a * g + k];
                    for (v, w) in ya.iter_mut().zip(&done[k * s..(k + 1) * s]) {
                        *v -= l * w;
                    }
                }
            }
            // From here on the diagonal holds D⁻¹ and the coupling Yd = D⁻¹ Y (what the solves use).
            for a in 0..g {
                blk[a * g + a] = 1.0 / blk[a * g + a];
            }
            // The border block loses Yᵀ D⁻¹ Y, accumulated locally then scattered (into the envelope
            // or a later level-2 leaf's block).
            let mut acc = [0.0f64; MAX_BORDER * (MAX_BORDER + 1) / 2];
            for a in 0..g {
                let ya = &y[a * s..(a + 1) * s];
                let di = blk[a * g + a];
                let mut p = 0;
                for t1 in 0..s {
                    let v1 = ya[t1] * di;
                    for (q, &y2) in acc[p..=p + t1].iter_mut().zip(&ya[..=t1]) {
                        *q += v1 * y2;
                    }
                    p += t1 + 1;
                }
            }
            for (&at, &v) in leaf.schur.iter().zip(&acc) {
                values.set(at, values.get(at) - v);
            }
            for a in 0..g {
                let di = blk[a * g + a];
                for v in &mut y[a * s..(a + 1) * s] {
                    *v *= di;
                }
            }
        }
        Some(replaced)
    }

    /// Solves with the factor of [`Self::factor`]: `x` holds the right-hand side (original indices) on
    /// entry and the solution on exit; `scratch` has at least `n` entries. With a `helper` and a
    /// split, the leaves' passes run on two threads, with the same results.
    pub(crate) fn solve(
        &self,
        factor: &[f64],
        x: &mut [f64],
        scratch: &mut [f64],
        mut helper: Option<&mut HelperThread>,
    ) {
        let (env_vals, _) = factor.split_at(self.env.len());
        let halves = self.halves.as_ref().filter(|_| helper.is_some());
        {
            let xs = Shared::new(x);
            match (helper.as_deref_mut(), halves) {
                (Some(h), Some([a, b])) => h
                    .run(&mut || self.leaf_pass(b, factor, xs, false), || {
                        self.leaf_pass(a, factor, xs, false)
                    }),
                _ => self.leaf_pass(0..self.leaves.len(), factor, xs, false),
            }
        }
        let sol = &mut scratch[..self.rest_perm.len()];
        for (o, &i) in sol.iter_mut().zip(&self.rest_perm) {
            *o = x[i];
        }
        self.env.solve_permuted(env_vals, sol);
        for (v, &i) in sol.iter().zip(&self.rest_perm) {
            x[i] = *v;
        }
        let xs = Shared::new(x);
        match (helper, halves) {
            (Some(h), Some([a, b])) => h.run(
                &mut || self.leaf_pass(b.iter().rev(), factor, xs, true),
                || self.leaf_pass(a.iter().rev(), factor, xs, true),
            ),
            _ => self.leaf_pass((0..self.leaves.len()).rev(), factor, xs, true),
        }
    }

    /// One pass of the solves over the `leaves`, in the order given: forward, z = L⁻¹ r_E, then
    /// r_S -= Ydᵀ z (the coupling holds Yd = D⁻¹ Y); backward, x_E = L⁻ᵀ (D⁻¹ z - Yd x_S).
    fn leaf_pass(
        &self,
        leaves: impl IntoIterator<Item = impl std::borrow::Borrow<usize>>,
        factor: &[f64],
        x: Shared,
        backward: bool,
    ) {
        for l in leaves {
            let leaf = &self.leaves[*l.borrow()];
            let (g, s) = (leaf.vars.len(), leaf.border.len());
            let blk = &factor[leaf.block..leaf.block + g * g];
            let y = &factor[leaf.coupling..leaf.coupling + g * s];
            if !backward {
                for a in 0..g {
                    let mut v = x.get(leaf.vars[a]);
                    for k in 0..a {
                        v -= blk[a * g + k] * x.get(leaf.vars[k]);
                    }
                    x.set(leaf.vars[a], v);
                }
                for a in 0..g {
                    let za = x.get(leaf.vars[a]);
                    for (&b, &yd) in leaf.border.iter().zip(&y[a * s..(a + 1) * s]) {
                        x.set(b, x.get(b) - yd * za);
                    }
                }
                continue;
            }
            for a in 0..g {
                let mut v = x.get(leaf.vars[a]) * blk[a * g + a];
                for (&b, &yd) in leaf.border.iter().zip(&y[a * s..(a + 1) * s]) {
                    v -= yd * x.get(b);
                }
                x.set(leaf.vars[a], v);
            }
            for a in (0..g).rev() {
                let mut v = x.get(leaf.vars[a]);
                for k in a + 1..g {
                    v -= blk[k * g + a] * x.get(leaf.vars[k]);
                }
                x.set(leaf.vars[a], v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quasi-definite test matrix: a chain of 5-variable stages tied by 2-row constraints, each
    /// stage with two 2-variable leaves bordered by 3 rows of their own; dense `n x n` plus edges.
    /// `(n, primal, dense matrix, edges)`.
    type TestKkt = (usize, usize, Vec<Vec<f64>>, Vec<(usize, usize)>);

    fn chain_with_leaves(stages: usize) -> TestKkt {
        let per = 5 + 4; // stage variables (more than a leaf may hold), then the two leaves
        let primal = stages * per;
        let rows_per = 2 + 3;
        let n = primal + stages * rows_per;
        let mut a = vec![vec![0.0; n]; n];
        let mut edges = Vec::new();
        let mut seed = 0.3_f64;
        let mut rnd = || {
            seed = (seed * 9301.0 + 49297.0) % 233280.0;
            seed / 233280.0 - 0.5
        };
        let mut set = |a: &mut Vec<Vec<f64>>, i: usize, j: usize, v: f64| {
            a[i][j] += v;
            if i != j {
                a[j][i] += v;
                edges.push((i, j));
            }
        };
        for k in 0..stages {
            let v0 = k * per;
            let r0 = primal + k * rows_per;
            for i in 0..5 {
                set(&mut a, v0 + i, v0 + i, 4.0);
                for j in 0..i {
                    set(&mut a, v0 + i, v0 + j, rnd());
                }
            }
            for leaf in 0..2 {
                let l0 = v0 + 5 + 2 * leaf;
                set(&mut a, l0, l0, 2.0 + rnd());
                set(&mut a, l0 + 1, l0 + 1, 2.0 + rnd());
                set(&mut a, l0, l0 + 1, rnd());
                // Border: the stage's 3 own rows (linking rows).
                for r in 0..3 {
                    set(&mut a, r0 + 2 + r, l0, rnd());
                    set(&mut a, r0 + 2 + r, l0 + 1, rnd());
                }
            }
            for r in 0..3 {
                set(&mut a, r0 + 2 + r, v0 + r, 1.0);
                set(&mut a, r0 + 2 + r, r0 + 2 + r, -1e-3);
            }
            // Chain rows: stage k and k + 1.
            for r in 0..2 {
                set(&mut a, r0 + r, r0 + r, -1e-3);
                set(&mut a, r0 + r, v0 + r, 1.0);
                if k + 1 < stages {
                    set(&mut a, r0 + r, v0 + per + r, -1.0);
                }
            }
        }
        (n, primal, a, edges)
    }

    #[test]
    fn leaf_elimination_solves_the_quasi_definite_system() {
        // Against the dense matrix: the residual of the solve is rounding-level (1e-11 on O(1) data
        // with pivots >= 1e-3).
        let (n, primal, a, edges) = chain_with_leaves(5);
        let signs: Vec<f64> = (0..n)
            .map(|i| if i < primal { 1.0 } else { -1.0 })
            .collect();
        let sym = KktSymbolic::new(n, primal, &edges, &signs);
        // Two variable leaves per stage, then the stage's three linking rows they border.
        assert_eq!(sym.leaves(), 15, "two leaves and one row leaf per stage");
        let mut values = vec![0.0; sym.len()];
        for i in 0..n {
            for j in 0..=i {
                if a[i][j] != 0.0 {
                    values[sym.position(i, j).expect("pattern entry")] += a[i][j];
                }
            }
        }
        // Eliminating the leaves first costs less than the envelope of the whole matrix.
        let whole = EnvelopeSymbolic::new(n, &edges);
        assert!(
            sym.flops() < whole.flops(),
            "{} vs {}",
            sym.flops(),
            whole.flops()
        );
        assert_eq!(sym.factor(&mut values, 1e-13, 2e-7, None), Some(0));
        let b: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin()).collect();
        let mut x = b.clone();
        let mut scratch = vec![0.0; n];
        sym.solve(&values, &mut x, &mut scratch, None);
        for i in 0..n {
            let r: f64 = (0..n).map(|j| a[i][j] * x[j]).sum::<f64>() - b[i];
            assert!(r.abs() < 1e-11, "row {i}: residual {r}");
        }
    }

    /// On two threads the leaves see the same updates in the same order: the factor and the solution
    /// equal one thread's bit for bit (exact equality, no tolerance).
    #[test]
    fn two_threads_eliminate_the_leaves_bit_for_bit_like_one() {
        let (n, primal, a, edges) = chain_with_leaves(200);
        let signs: Vec<f64> = (0..n)
            .map(|i| if i < primal { 1.0 } else { -1.0 })
            .collect();
        let sym = KktSymbolic::new(n, primal, &edges, &signs);
        assert!(
            sym.splits(),
            "{} leaves split over two threads",
            sym.leaves()
        );
        let mut one = vec![0.0; sym.len()];
        for i in 0..n {
            for j in 0..=i {
                if a[i][j] != 0.0 {
                    one[sym.position(i, j).expect("pattern entry")] += a[i][j];
                }
            }
        }
        let mut two = one.clone();
        let mut helper =
            HelperThread::start_spinning(std::time::Duration::from_micros(100)).expect("a thread");
        let r1 = sym.factor(&mut one, 1e-13, 2e-7, None);
        let r2 = sym.factor(&mut two, 1e-13, 2e-7, Some(&mut helper));
        assert_eq!(r1, Some(0));
        assert_eq!(r1, r2);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&one), bits(&two), "factors");
        let b: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin()).collect();
        let (mut x1, mut x2) = (b.clone(), b);
        let mut scratch = vec![0.0; n];
        sym.solve(&one, &mut x1, &mut scratch, None);
        sym.solve(&two, &mut x2, &mut scratch, Some(&mut helper));
        assert_eq!(bits(&x1), bits(&x2), "solutions");
    }
}
