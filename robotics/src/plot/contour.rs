//! Level curves of a function sampled on a regular grid (marching squares), for level-set figures.

/// A segment of a level curve, endpoints in grid coordinates (`(i, j)` fractional: column, row).
pub type Segment = [(f64, f64); 2];

/// The segments of the level curve `f = level` of `values`, a row-major `ny x nx` grid
/// (`values[j * nx + i]` at column `i`, row `j`). Each cell crossed by the curve gives one or two
/// segments, their ends placed on the cell edges by linear interpolation, so for a smooth `f` the ends
/// lie on the true curve up to `O(h^2)` in the grid spacing `h`. Saddle cells are resolved by the value
/// at the cell centre (the mean of the corners). Non-finite values count as below every level.
///
/// Returns no segment when `nx < 2`, `ny < 2` or `values` is shorter than `nx * ny`.
pub fn contour_segments(values: &[f64], nx: usize, ny: usize, level: f64) -> Vec<Segment> {
    let mut out = Vec::new();
    if nx < 2 || ny < 2 || values.len() < nx * ny {
        return out;
    }
    let v = |i: usize, j: usize| {
        let x = values[j * nx + i];
        if x.is_finite() { x } else { f64::NEG_INFINITY }
    };
    // Point on the edge from corner a (value fa) to corner b (value fb) where f = level.
    let lerp = |a: (f64, f64), fa: f64, b: (f64, f64), fb: f64| {
        let t = if fa.is_finite() && fb.is_finite() && fb != fa {
            ((level - fa) / (fb - fa)).clamp(0.0, 1.0)
        } else if fa.is_finite() {
            0.0
        } else {
            1.0
        };
        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
    };
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            // Corners counter-clockwise from (i, j).
            let p = [
                (i as f64, j as f64),
                (i as f64 + 1.0, j as f64),
                (i as f64 + 1.0, j as f64 + 1.0),
                (i as f64, j as f64 + 1.0),
            ];
            let f = [v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)];
            let above: Vec<bool> = f.iter().map(|&x| x >= level).collect();
            // Crossing points on edges k = (corner k, corner k+1).
            let cross = |k: usize| {
                let l = (k + 1) % 4;
                (above[k] != above[l]).then(|| lerp(p[k], f[k], p[l], f[l]))
            };
            let e: Vec<Option<(f64, f64)>> = (0..4).map(cross).collect();
            let hits: Vec<(f64, f64)> = e.iter().flatten().copied().collect();
            match hits.len() {
                2 => out.push([hits[0], hits[1]]),
                4 => {
                    // Saddle: opposite corners 0 and 2 share a side. If the centre is on their side,
                    // the curve separates corners 1 and 3 from the centre; else corners 0 and 2.
                    let centre = f.iter().sum::<f64>() / 4.0;
                    let joined_02 = (centre >= level) == above[0];
                    let (e0, e1, e2, e3) = (
                        e[0].unwrap_or_default(),
                        e[1].unwrap_or_default(),
                        e[2].unwrap_or_default(),
                        e[3].unwrap_or_default(),
                    );
                    if joined_02 {
                        // Cut off corner 1 (edges 0, 1) and corner 3 (edges 2, 3).
                        out.push([e0, e1]);
                        out.push([e2, e3]);
                    } else {
                        // Cut off corner 0 (edges 3, 0) and corner 2 (edges 1, 2).
                        out.push([e3, e0]);
                        out.push([e1, e2]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::contour_segments;

    /// The circle x^2 + y^2 = r^2 sampled on a grid of spacing h: every segment end lies on the circle
    /// to within the interpolation error of a quadratic, h^2 / (8 r) per edge; 0.5 h^2 is a safe bound.
    /// The segments close up: their total length is the circumference to within 1 %.
    #[test]
    fn circle() {
        let (n, lo, hi, r) = (81usize, -1.0, 1.0, 0.6);
        let h = (hi - lo) / (n - 1) as f64;
        let at = |i: f64| lo + i * h;
        let mut vals = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                vals[j * n + i] = at(i as f64).powi(2) + at(j as f64).powi(2);
            }
        }
        let segs = contour_segments(&vals, n, n, r * r);
        assert!(segs.len() > 50);
        let mut len = 0.0;
        for s in &segs {
            for &(i, j) in s {
                let rad = (at(i).powi(2) + at(j).powi(2)).sqrt();
                assert!((rad - r).abs() < 0.5 * h * h, "end at radius {rad}");
            }
            len += (h * (s[1].0 - s[0].0)).hypot(h * (s[1].1 - s[0].1));
        }
        let c = 2.0 * std::f64::consts::PI * r;
        assert!((len - c).abs() < 0.01 * c, "length {len} vs {c}");
        assert!(contour_segments(&vals, n, n, 10.0).is_empty());
        assert!(contour_segments(&vals, 1, n, 0.1).is_empty());
    }
}
