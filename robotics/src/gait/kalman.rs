//! The Kalman filter baseline of thesis §2.5.3 (eqs. 2.28-2.31).
//!
//! Per axis, state `x = (c, c_dot, c_ddot)` driven by a white jerk: `x_{k+1} = A_d x_k + B_d w_k`,
//! `A_d = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]` (the thesis prints the same matrix with its
//! diagonal dropped), `B_d = (dt³/6, dt²/2, dt)`, `w ~ N(0, σ_jerk²)`, `σ_jerk = 1`. Measurements
//! `y = (c~, c_ddot~, c~_p) = C_d x + μ` with `C_d = [[1, 0, 0], [0, 0, 1], [1, 0, 0]]` and `R` diagonal
//! with the variances of the measurement noise. The axes share `Q` and `R`, so one covariance
//! recursion serves all three. The filter is causal; it starts from `c~_0`, the slope of `c~` over the
//! first 0.2 s (taken back to `t = 0` with the mean acceleration) and `c_ddot~_0`, with a covariance of `R`'s size.
// The 3x3 and 4x4 state-space algebra reads as the equations with indices.
#![allow(clippy::needless_range_loop)]

use super::{GaitError, Vec3};

/// Settings (standard deviations of the white noises the filter assumes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanSettings {
    /// Jerk (m/s³), `Q = σ_jerk² I` (thesis: 1).
    pub sigma_jerk: f64,
    /// Kinematic CoM (m).
    pub sigma_kinematic: f64,
    /// CoM acceleration (m/s²).
    pub sigma_acceleration: f64,
    /// Projection on the central axis (m).
    pub sigma_projection: f64,
}

impl KalmanSettings {
    /// The thesis's values for a body of mass `mass`: force noise 10 N gives `σ_a = 10 / m`, moment
    /// noise 10 N·m over the body weight gives `σ_p = 10 / (m g)`; the kinematic CoM noise is 1 cm.
    pub fn for_mass(mass: f64) -> Self {
        KalmanSettings {
            sigma_jerk: 1.0,
            sigma_kinematic: 0.01,
            sigma_acceleration: 10.0 / mass,
            sigma_projection: 10.0 / (mass * super::signals::GRAVITY),
        }
    }
}

/// The filter at one sampling rate.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanFilter {
    settings: KalmanSettings,
    dt: f64,
}

type M3 = [[f64; 3]; 3];

fn mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn transpose(a: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// Inverse of a symmetric positive definite 3 x 3 matrix (adjugate).
fn inverse(a: &M3) -> Option<M3> {
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        a[r0][c0] * a[r1][c1] - a[r0][c1] * a[r1][c0]
    };
    let det = a[0][0] * c(0, 0) + a[0][1] * c(0, 1) + a[0][2] * c(0, 2);
    if det.is_nan() || det == 0.0 {
        return None;
    }
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| c(j, i) / det)
    }))
}

impl KalmanFilter {
    /// The filter for samples at `rate` Hz.
    ///
    /// # Errors
    /// [`GaitError::InvalidSetting`] for a non-positive rate or standard deviation.
    pub fn new(settings: KalmanSettings, rate: f64) -> Result<Self, GaitError> {
        for (field, v) in [
            ("rate", rate),
            ("sigma_jerk", settings.sigma_jerk),
            ("sigma_kinematic", settings.sigma_kinematic),
            ("sigma_acceleration", settings.sigma_acceleration),
            ("sigma_projection", settings.sigma_projection),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GaitError::InvalidSetting {
                    field: field.into(),
                    value: v.to_string(),
                    reason: "must be positive".into(),
                });
            }
        }
        Ok(KalmanFilter {
            settings,
            dt: 1.0 / rate,
        })
    }

    /// Filters the three signals into `out`; allocates nothing.
    ///
    /// # Errors
    /// [`GaitError::LengthMismatch`] for inputs of different lengths, [`GaitError::TooShort`] for
    /// fewer than 2 samples.
    pub fn run(
        &self,
        kinematic: &[Vec3],
        acceleration: &[Vec3],
        projection: &[Vec3],
        out: &mut [Vec3],
    ) -> Result<(), GaitError> {
        let n = super::check_filter_inputs(
            "Kalman filter",
            kinematic.len(),
            acceleration.len(),
            projection.len(),
            out.len(),
        )?;
        let s = &self.settings;
        let dt = self.dt;
        let a: M3 = [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]];
        let at = transpose(&a);
        let b = [dt * dt * dt / 6.0, 0.5 * dt * dt, dt];
        let q: M3 = std::array::from_fn(|i| {
            std::array::from_fn(|j| s.sigma_jerk * s.sigma_jerk * b[i] * b[j])
        });
        let r = [
            s.sigma_kinematic.powi(2),
            s.sigma_acceleration.powi(2),
            s.sigma_projection.powi(2),
        ];
        // Initial state per axis and covariance.
        let m = ((0.2 / dt).round() as usize).clamp(1, n - 1);
        let mut x = [[0.0; 3]; 3];
        for (ax, xa) in x.iter_mut().enumerate() {
            let acc = (0..=m).map(|k| acceleration[k][ax]).sum::<f64>() / (m + 1) as f64;
            let slope =
                (kinematic[m][ax] - kinematic[0][ax]) / (m as f64 * dt) - 0.5 * acc * m as f64 * dt;
            *xa = [
                kinematic[0][ax],
                if slope.is_finite() { slope } else { 0.0 },
                acceleration[0][ax],
            ];
        }
        let mut p: M3 = [[r[0], 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, r[1]]];
        for k in 0..n {
            if k > 0 {
                // Predict.
                for xa in x.iter_mut() {
                    *xa = std::array::from_fn(|i| (0..3).map(|j| a[i][j] * xa[j]).sum());
                }
                let ap = mul(&a, &p);
                let apa = mul(&ap, &at);
                p = std::array::from_fn(|i| std::array::from_fn(|j| apa[i][j] + q[i][j]));
            }
            // Update with y = C x + μ, C rows: (1, 0, 0), (0, 0, 1), (1, 0, 0).
            // S = C P Cᵀ + R, K = P Cᵀ S⁻¹.
            let pc: M3 = std::array::from_fn(|i| [p[i][0], p[i][2], p[i][0]]);
            let sm: M3 = [
                [p[0][0] + r[0], p[0][2], p[0][0]],
                [p[2][0], p[2][2] + r[1], p[2][0]],
                [p[0][0], p[0][2], p[0][0] + r[2]],
            ];
            let Some(si) = inverse(&sm) else { continue };
            let kg = mul(&pc, &si);
            for (ax, xa) in x.iter_mut().enumerate() {
                let y = [kinematic[k][ax], acceleration[k][ax], projection[k][ax]];
                let innov = [y[0] - xa[0], y[1] - xa[2], y[2] - xa[0]];
                for i in 0..3 {
                    xa[i] += (0..3).map(|j| kg[i][j] * innov[j]).sum::<f64>();
                }
                out[k][ax] = xa[0];
            }
            // P = (I - K C) P.
            let kc: M3 = std::array::from_fn(|i| [kg[i][0] + kg[i][2], 0.0, kg[i][1]]);
            let ikc: M3 = std::array::from_fn(|i| {
                std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 } - kc[i][j])
            });
            p = mul(&ikc, &p);
            // Keep P symmetric against rounding.
            for i in 0..3 {
                for j in 0..i {
                    let v = 0.5 * (p[i][j] + p[j][i]);
                    p[i][j] = v;
                    p[j][i] = v;
                }
            }
        }
        Ok(())
    }

    /// Convenience: [`Self::run`] into a new vector.
    ///
    /// # Errors
    /// As [`Self::run`].
    pub fn filter(
        &self,
        kinematic: &[Vec3],
        acceleration: &[Vec3],
        projection: &[Vec3],
    ) -> Result<Vec<Vec3>, GaitError> {
        let mut out = vec![[0.0; 3]; kinematic.len()];
        self.run(kinematic, acceleration, projection, &mut out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_noiseless_constant_acceleration_motion() {
        // c = c0 + v t + a t²/2 is in the filter's model (zero jerk): exact measurements keep the
        // estimate on the motion to rounding after the start-up.
        let rate = 100.0;
        let n = 500;
        let c: Vec<Vec3> = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                [1.0 + 0.8 * t + 0.1 * t * t, -0.2 * t, 0.9 - 0.05 * t * t]
            })
            .collect();
        let a: Vec<Vec3> = vec![[0.2, 0.0, -0.1]; n];
        let f = KalmanFilter::new(KalmanSettings::for_mass(70.0), rate).unwrap();
        let out = f.filter(&c, &a, &c).unwrap();
        let err = out.iter().zip(&c).skip(100).fold(0.0f64, |m, (o, t)| {
            m.max((0..3).map(|i| (o[i] - t[i]).abs()).fold(0.0, f64::max))
        });
        assert!(err < 1e-6, "{err}");
    }

    #[test]
    fn the_inverse_is_an_inverse() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let ai = inverse(&a).unwrap();
        let id = mul(&a, &ai);
        for i in 0..3 {
            for j in 0..3 {
                assert!((id[i][j] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!(inverse(&[[0.0; 3]; 3]).is_none());
        assert!(
            KalmanFilter::new(
                KalmanSettings {
                    sigma_jerk: 0.0,
                    ..KalmanSettings::for_mass(70.0)
                },
                100.0
            )
            .is_err()
        );
    }
}
