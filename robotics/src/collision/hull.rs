//! A convex hull's vertices in `f64` with their edge graph, for support points by hill climbing.
//!
//! GJK asks for the hull's farthest vertex along a direction a few dozen times per pair. Scanning
//! every vertex made that 80 % of a whole-body control step on TALOS (hulls of hundreds of
//! vertices, a hundred close pairs). On a convex polytope a vertex no neighbour improves on is the
//! farthest (the simplex method's argument), so climbing the edge graph from the last answer visits
//! a handful of vertices instead.
use parry3d::shape::ConvexPolyhedron;

type V = [f64; 3];

/// Vertices (in the object's frame) and, for each, its neighbours on the hull's edges.
#[derive(Clone, Debug)]
pub(crate) struct Hull {
    points: Vec<V>,
    /// Neighbours of vertex `k`: `neighbors[offsets[k]..offsets[k + 1]]`.
    offsets: Vec<usize>,
    neighbors: Vec<u32>,
}

impl Hull {
    /// The vertices and edge graph of a parry hull.
    pub(crate) fn new(poly: &ConvexPolyhedron) -> Self {
        let points: Vec<V> = poly
            .points()
            .iter()
            .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
            .collect();
        let n = points.len();
        let mut adjacent: Vec<Vec<u32>> = vec![Vec::new(); n];
        for e in poly.edges() {
            let [a, b] = e.vertices;
            if a != b && (a as usize) < n && (b as usize) < n {
                adjacent[a as usize].push(b);
                adjacent[b as usize].push(a);
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbors = Vec::new();
        offsets.push(0);
        for mut list in adjacent {
            list.sort_unstable();
            list.dedup();
            neighbors.extend(list);
            offsets.push(neighbors.len());
        }
        Self {
            points,
            offsets,
            neighbors,
        }
    }

    /// The vertices (object frame).
    pub(crate) fn points(&self) -> &[V] {
        &self.points
    }

    /// The index of a vertex farthest along `d` (object frame), climbing from vertex `start`.
    pub(crate) fn support(&self, d: &V, start: usize) -> usize {
        let score = |k: usize| {
            let p = &self.points[k];
            p[0] * d[0] + p[1] * d[1] + p[2] * d[2]
        };
        let mut best = start.min(self.points.len().saturating_sub(1));
        let mut s = score(best);
        loop {
            let mut next = best;
            for &nb in &self.neighbors[self.offsets[best]..self.offsets[best + 1]] {
                let t = score(nb as usize);
                if t > s {
                    s = t;
                    next = nb as usize;
                }
            }
            if next == best {
                return best;
            }
            best = next;
        }
    }

    /// The same by scanning every vertex (the reference of the tests).
    #[cfg(test)]
    pub(crate) fn support_scan(&self, d: &V) -> usize {
        let score = |p: &V| p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
        (0..self.points.len())
            .max_by(|&a, &b| score(&self.points[a]).total_cmp(&score(&self.points[b])))
            .unwrap_or(0)
    }
}
