//! Friction cones at a contact point: the exact Lorentz cone and its inscribed linear pyramid.
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The Coulomb cone of one contact point, `||f_t|| <= mu f_n`, with the surface frame's z axis as normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionCone {
    /// World position of the point (m).
    pub point: Vector3<f64>,
    /// Surface frame in world: columns are the tangents t1, t2 and the normal n.
    pub rotation: Matrix3<f64>,
    /// Friction coefficient.
    pub mu: f64,
}

/// Plain-data Lorentz cone on a 3-D force: `A f` lies in Clarabel's `SecondOrderConeT(3)`,
/// i.e. `(A f)[0] >= ||(A f)[1..3]||`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LorentzCone3 {
    /// Rows of `A`: row 0 gives `mu f_n`, rows 1 and 2 the tangential components.
    pub rows: [[f64; 3]; 3],
}

impl LorentzCone3 {
    /// Whether `f` satisfies the cone up to `tol` (in the units of `A f`).
    pub fn contains(&self, f: &[f64; 3], tol: f64) -> bool {
        let v: [f64; 3] =
            std::array::from_fn(|i| self.rows[i].iter().zip(f).map(|(a, b)| a * b).sum());
        v[0] + tol >= (v[1] * v[1] + v[2] * v[2]).sqrt()
    }
}

impl FrictionCone {
    /// The unit normal in world frame.
    pub fn normal(&self) -> Vector3<f64> {
        self.rotation.column(2).into_owned()
    }

    /// The cone on the force expressed in the surface frame, Clarabel order `(mu f_n, f_t1, f_t2)`.
    pub fn lorentz_surface(&self) -> LorentzCone3 {
        LorentzCone3 {
            rows: [[0.0, 0.0, self.mu], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        }
    }

    /// The same cone on the force expressed in world frame: `A_world = A_surface R^T`.
    pub fn lorentz_world(&self) -> LorentzCone3 {
        let r = &self.rotation;
        let (t1, t2, n) = (r.column(0), r.column(1), r.column(2));
        LorentzCone3 {
            rows: [
                [self.mu * n[0], self.mu * n[1], self.mu * n[2]],
                [t1[0], t1[1], t1[2]],
                [t2[0], t2[1], t2[2]],
            ],
        }
    }

    /// `n` rays of the inscribed pyramid, in world frame: `n_hat + mu (cos th t1 + sin th t2)` for
    /// `th = 2 pi k / n`. They lie on the Lorentz cone's surface, so the pyramid they span is inside it.
    pub fn pyramid_rays(&self, n: usize) -> Vec<Vector3<f64>> {
        let r = &self.rotation;
        let (t1, t2, nn) = (r.column(0), r.column(1), r.column(2));
        (0..n)
            .map(|k| {
                let th = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                (nn + (t1 * th.cos() + t2 * th.sin()) * self.mu).into_owned()
            })
            .collect()
    }

    /// Inward facet normals of the inscribed pyramid (H-representation: `a_k . f >= 0` for all k), one per
    /// pair of consecutive rays.
    pub fn pyramid_facets(&self, n: usize) -> Vec<Vector3<f64>> {
        let rays = self.pyramid_rays(n);
        (0..n).map(|k| rays[k].cross(&rays[(k + 1) % n])).collect()
    }
}
