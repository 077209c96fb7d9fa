//! The occupancy cost term `-log p(c)` of a Gaussian mixture (thesis eqs. 4.11, 4.13).
//!
//! The mixture lives in the end-effector frame `M = (R, t)` (world from end-effector); the CoM `c` is
//! given in the world: `c_local = R^T (c - t)`. The rigid map has unit Jacobian, so the density of the
//! world CoM is `p(c_local)`. With `P_k = L_k^{-1}` (`Sigma_k = L_k L_k^T`), everything is
//! precomputed per component in world coordinates:
//!
//! ```text
//! A_k = P_k R^T,  b_k = A_k t + P_k mu_k,  z_k = A_k c - b_k = P_k (c_local - mu_k)
//! l_k(c) = log w_k - d/2 log 2pi - log det L_k - |z_k|^2 / 2,   f(c) = -log sum_k exp(l_k(c))
//! ```
//!
//! Derivatives, with responsibilities `r_k = exp(l_k - logsumexp(l))`, `g_k = grad l_k = -A_k^T z_k`,
//! `Lambda_k = A_k^T A_k = R Sigma_k^{-1} R^T` (world precision), `g = sum_k r_k g_k`:
//!
//! ```text
//! grad f = -g,    hess f = sum_k r_k Lambda_k - (sum_k r_k g_k g_k^T - g g^T)
//! ```
//!
//! **PSD approximation for the SQP**: `H_psd = sum_k r_k Lambda_k`, the responsibility-weighted sum of
//! world precisions. It is a convex combination of SPD matrices, hence SPD; it drops the term
//! `-(Cov_r[g_k])`, which is negative semidefinite, so `H_psd - hess f = Cov_r[g_k] >= 0`: the
//! approximation majorizes the exact Hessian, and equals it where one component dominates (and
//! everywhere for a single Gaussian). It is the Gauss-Newton part of the log-sum-exp of quadratics.
//!
//! All log-sum-exps are streamed with the running maximum of the real parts subtracted, so the
//! value and derivatives stay finite far in the tails (hundreds of standard deviations away) where
//! `exp(l_k)` underflows to zero.

use num_dual::DualNum;
use serde::{Deserialize, Serialize};

use super::OccupancyError;
use super::gmm::GaussianMixture;

/// Tolerance of [`RigidTransform::new`] on
/// [`rotation_deviation`](crate::model::spatial::rotation_deviation): the one rotation tolerance of
/// every check ([`crate::model::spatial::ROTATION_TOLERANCE`]).
pub const ROTATION_TOLERANCE: f64 = crate::model::spatial::ROTATION_TOLERANCE;

/// A placement `(R, t)`: a point `x` of the local frame is `R x + t` in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RigidTransform {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

impl RigidTransform {
    /// The identity placement.
    pub fn identity() -> Self {
        RigidTransform {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [0.0; 3],
        }
    }

    /// A placement from a rotation matrix (rows) and a translation.
    ///
    /// # Errors
    /// [`OccupancyError::NonFinite`] on NaN/inf, [`OccupancyError::NotARotation`] if `R` is not a
    /// rotation within [`ROTATION_TOLERANCE`].
    pub fn new(rotation: [[f64; 3]; 3], translation: [f64; 3]) -> Result<Self, OccupancyError> {
        for &v in rotation.iter().flatten().chain(translation.iter()) {
            if !v.is_finite() {
                return Err(OccupancyError::NonFinite {
                    what: "placement",
                    value: v,
                });
            }
        }
        let dev = crate::model::spatial::rotation_deviation(&rotation);
        if dev.is_nan() || dev > ROTATION_TOLERANCE {
            return Err(OccupancyError::NotARotation { deviation: dev });
        }
        Ok(RigidTransform {
            rotation,
            translation,
        })
    }

    /// The rotation `R` (rows).
    pub fn rotation(&self) -> &[[f64; 3]; 3] {
        &self.rotation
    }

    /// The translation `t`.
    pub fn translation(&self) -> &[f64; 3] {
        &self.translation
    }

    /// `R^T (c - t)`: a world point in the local frame.
    pub fn to_local(&self, c: &[f64; 3]) -> [f64; 3] {
        let d = [
            c[0] - self.translation[0],
            c[1] - self.translation[1],
            c[2] - self.translation[2],
        ];
        let r = &self.rotation;
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }
}

/// Value, gradient, Hessian and PSD Hessian approximation of `-log p(c)` (world coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GmmCostEval {
    /// `-log p(c)`.
    pub value: f64,
    /// Gradient with respect to `c`.
    pub gradient: [f64; 3],
    /// Exact Hessian (symmetric).
    pub hessian: [[f64; 3]; 3],
    /// `sum_k r_k Lambda_k` (SPD; see the module docs).
    pub psd_hessian: [[f64; 3]; 3],
}

impl GmmCostEval {
    /// The zero term (neutral for [`GmmCostEval::accumulate`]).
    pub fn zero() -> Self {
        GmmCostEval {
            value: 0.0,
            gradient: [0.0; 3],
            hessian: [[0.0; 3]; 3],
            psd_hessian: [[0.0; 3]; 3],
        }
    }

    /// Adds another term: eq. 4.13 sums `-log p_i(c)` over the end-effectors in contact.
    pub fn accumulate(&mut self, other: &GmmCostEval) {
        self.value += other.value;
        for i in 0..3 {
            self.gradient[i] += other.gradient[i];
            for j in 0..3 {
                self.hessian[i][j] += other.hessian[i][j];
                self.psd_hessian[i][j] += other.psd_hessian[i][j];
            }
        }
    }
}

/// `-sum_i log p_i(c)` over the end-effectors in contact (eq. 4.13), with derivatives: the sum of
/// [`GmmCost::eval`] over `costs`. The PSD approximation of the sum is the sum of the PSD parts.
pub fn eval_contacts(costs: &[&GmmCost], c: &[f64; 3]) -> GmmCostEval {
    let mut total = GmmCostEval::zero();
    for cost in costs {
        total.accumulate(&cost.eval(c));
    }
    total
}

/// One component, precomputed in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Term {
    a: [[f64; 3]; 3],
    b: [f64; 3],
    /// `log w_k - 3/2 log 2pi - log det L_k`.
    log_norm: f64,
    /// `A_k^T A_k`.
    lambda: [[f64; 3]; 3],
}

/// `-log p(c)` of a 3-D mixture placed in the world (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct GmmCost {
    terms: Vec<Term>,
    placement: RigidTransform,
}

impl GmmCost {
    /// Precomputes the cost of `gmm` (a mixture in the end-effector frame) at `placement`.
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] unless `gmm.dim() == 3`.
    pub fn new(gmm: &GaussianMixture, placement: RigidTransform) -> Result<Self, OccupancyError> {
        let mut c = GmmCost {
            terms: Vec::with_capacity(gmm.n_components()),
            placement,
        };
        c.set(gmm, placement)?;
        Ok(c)
    }

    /// Recomputes the precomputed terms for a new mixture or placement, reusing the storage.
    ///
    /// # Errors
    /// [`OccupancyError::DimensionMismatch`] unless `gmm.dim() == 3`.
    pub fn set(
        &mut self,
        gmm: &GaussianMixture,
        placement: RigidTransform,
    ) -> Result<(), OccupancyError> {
        if gmm.dim() != 3 {
            return Err(OccupancyError::DimensionMismatch {
                what: "mixture dimension",
                expected: 3,
                got: gmm.dim(),
            });
        }
        self.placement = placement;
        self.terms.clear();
        let r = placement.rotation();
        let t = placement.translation();
        for k in 0..gmm.n_components() {
            let p = gmm.precision_cholesky(k);
            let mu = gmm.mean(k);
            // A = P R^T: A_ij = sum_m P_im R_jm.
            let mut a = [[0.0; 3]; 3];
            for (i, row) in a.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (0..3).map(|m| p[i * 3 + m] * r[j][m]).sum();
                }
            }
            let mut b = [0.0; 3];
            for (i, bi) in b.iter_mut().enumerate() {
                let at: f64 = (0..3).map(|j| a[i][j] * t[j]).sum();
                let pm: f64 = (0..3).map(|j| p[i * 3 + j] * mu[j]).sum();
                *bi = at + pm;
            }
            let mut lambda = [[0.0; 3]; 3];
            for (i, row) in lambda.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (0..3).map(|m| a[m][i] * a[m][j]).sum();
                }
            }
            self.terms.push(Term {
                a,
                b,
                log_norm: gmm.log_normalizer(k),
                lambda,
            });
        }
        Ok(())
    }

    /// The placement of the mixture.
    pub fn placement(&self) -> &RigidTransform {
        &self.placement
    }

    /// Number of components.
    pub fn n_components(&self) -> usize {
        self.terms.len()
    }

    /// `-log p(c)` for any scalar: `f64`, or num-dual types for exact gradients and Hessians.
    pub fn value<D: DualNum<Primitive = f64> + Copy>(&self, c: &[D; 3]) -> D {
        // Streaming log-sum-exp: `m` is the running max of the real parts (an f64, so subtracting it
        // shifts values without touching derivatives), `s` the D-valued sum of exp(l_k - m).
        let mut m = f64::NEG_INFINITY;
        let mut s = D::from(0.0);
        for t in &self.terms {
            let mut maha = D::from(0.0);
            for i in 0..3 {
                let z = c[0] * t.a[i][0] + c[1] * t.a[i][1] + c[2] * t.a[i][2] - t.b[i];
                maha += z * z;
            }
            let l = -maha * 0.5 + t.log_norm;
            let lr = l.re();
            if lr > m {
                s = s * (m - lr).exp() + (l - lr).exp();
                m = lr;
            } else {
                s += (l - m).exp();
            }
        }
        -(s.ln() + m)
    }

    /// `-log p(c)` in f64 (the value only).
    pub fn value_f64(&self, c: &[f64; 3]) -> f64 {
        self.value(c)
    }

    /// Value, gradient, exact Hessian and PSD approximation, analytically (see the module docs).
    /// No allocation.
    pub fn eval(&self, c: &[f64; 3]) -> GmmCostEval {
        let mut m = f64::NEG_INFINITY;
        // Sums of e_k = exp(l_k - m): s0 = sum e_k, s1 = sum e_k g_k, sgg = sum e_k g_k g_k^T,
        // sl = sum e_k Lambda_k (upper triangles).
        let mut s0 = 0.0;
        let mut s1 = [0.0; 3];
        let mut sgg = [0.0; 6];
        let mut sl = [0.0; 6];
        const IJ: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
        for t in &self.terms {
            let z: [f64; 3] = std::array::from_fn(|i| {
                t.a[i][0] * c[0] + t.a[i][1] * c[1] + t.a[i][2] * c[2] - t.b[i]
            });
            let maha = z[0] * z[0] + z[1] * z[1] + z[2] * z[2];
            let l = t.log_norm - 0.5 * maha;
            let e = if l > m {
                let scale = (m - l).exp();
                s0 *= scale;
                s1.iter_mut().for_each(|v| *v *= scale);
                sgg.iter_mut().for_each(|v| *v *= scale);
                sl.iter_mut().for_each(|v| *v *= scale);
                m = l;
                1.0
            } else {
                (l - m).exp()
            };
            // g_k = -A_k^T z_k.
            let g = [
                -(t.a[0][0] * z[0] + t.a[1][0] * z[1] + t.a[2][0] * z[2]),
                -(t.a[0][1] * z[0] + t.a[1][1] * z[1] + t.a[2][1] * z[2]),
                -(t.a[0][2] * z[0] + t.a[1][2] * z[1] + t.a[2][2] * z[2]),
            ];
            s0 += e;
            for i in 0..3 {
                s1[i] += e * g[i];
            }
            for (q, &(i, j)) in IJ.iter().enumerate() {
                sgg[q] += e * g[i] * g[j];
                sl[q] += e * t.lambda[i][j];
            }
        }
        let inv = 1.0 / s0;
        let gbar = [s1[0] * inv, s1[1] * inv, s1[2] * inv];
        let mut hessian = [[0.0; 3]; 3];
        let mut psd = [[0.0; 3]; 3];
        for (q, &(i, j)) in IJ.iter().enumerate() {
            let hp = sl[q] * inv;
            let h = hp - (sgg[q] * inv - gbar[i] * gbar[j]);
            hessian[i][j] = h;
            hessian[j][i] = h;
            psd[i][j] = hp;
            psd[j][i] = hp;
        }
        GmmCostEval {
            value: -(m + s0.ln()),
            gradient: [-gbar[0], -gbar[1], -gbar[2]],
            hessian,
            psd_hessian: psd,
        }
    }
}
