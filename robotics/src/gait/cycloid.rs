//! The curtate cycloid of the CoM in the sagittal plane (thesis §3.2.5, eqs. 3.1-3.2, 3.4):
//!
//! ```text
//! x = x0 + R θ - r_x sin θ,   z = z0 - r_z cos θ,   θ = θ0 + ω (t - t_start)
//! ```
//!
//! [`CycloidForm::Shared`] is the thesis's curve (`r_x = r_z = r`); [`CycloidForm::Separate`] lets the
//! two amplitudes differ (a negative `r_x` puts the forward speed's maximum at the lowest point instead
//! of the highest). `x0` is added because the lab's origin is arbitrary; `t_start` is the first sample
//! of the fitted window, so `θ0` is the wheel angle there.
//!
//! The fit (§3.2.7, eq. 3.3) is a nonlinear least squares on the forward and vertical coordinates
//! together, solved by Levenberg-Marquardt with the analytic Jacobian and Marquardt's diagonal scaling.
//! `ω` is kept in [`FitSettings::frequency_range`] (a projected step): over a short window a huge, slow
//! wheel can otherwise mimic the data, which the shared form does when it cannot fit them.
//! It starts from a grid search of the frequency on the vertical signal (linear least squares of
//! `z0 - a cos ωt - b sin ωt` at each candidate `ω`), then a linear least squares of `x` for `x0`, `R`,
//! `r_x` at that `θ(t)`.

use super::GaitError;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::f64::consts::PI;

/// Which curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CycloidForm {
    /// `r_x = r_z` (eqs. 3.1-3.2).
    Shared,
    /// Separate `r_x`, `r_z`.
    Separate,
}

impl std::fmt::Display for CycloidForm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CycloidForm::Shared => "shared r",
            CycloidForm::Separate => "separate r_x, r_z",
        })
    }
}

/// Parameters of a cycloid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycloidParams {
    /// Forward offset (m).
    pub x0: f64,
    /// Wheel radius `R` (m).
    pub big_r: f64,
    /// Forward amplitude `r_x` (m).
    pub r_x: f64,
    /// Vertical amplitude `r_z` (m).
    pub r_z: f64,
    /// Height of the wheel centre `z0` (m).
    pub z0: f64,
    /// Wheel angle at `t_start` (rad).
    pub theta0: f64,
    /// Angular velocity `ω` (rad/s).
    pub omega: f64,
    /// Time origin of `θ` (s).
    pub t_start: f64,
}

impl CycloidParams {
    /// Wheel angle at `t`.
    pub fn theta(&self, t: f64) -> f64 {
        self.theta0 + self.omega * (t - self.t_start)
    }

    /// `(x, z)` at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let th = self.theta(t);
        (
            self.x0 + self.big_r * th - self.r_x * th.sin(),
            self.z0 - self.r_z * th.cos(),
        )
    }

    /// Times in `[t0, t1]` where `θ = phase + k π` for integer `k`.
    pub fn times_of_phase(&self, phase: f64, step: f64, t0: f64, t1: f64) -> Vec<f64> {
        if self.omega.abs() < 1e-9 {
            return Vec::new();
        }
        let (a, b) = (self.theta(t0), self.theta(t1));
        let (lo, hi) = (a.min(b), a.max(b));
        let k0 = ((lo - phase) / step).ceil() as i64;
        let k1 = ((hi - phase) / step).floor() as i64;
        (k0..=k1)
            .map(|k| self.t_start + (phase + k as f64 * step - self.theta0) / self.omega)
            .filter(|t| *t >= t0 && *t <= t1)
            .collect()
    }

    /// Times in `[t0, t1]` where `z` crosses `z0` downwards and upwards, and where `z` is lowest.
    pub fn crossings(&self, t0: f64, t1: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let all = self.times_of_phase(PI / 2.0, PI, t0, t1);
        let (mut down, mut up) = (Vec::new(), Vec::new());
        for t in all {
            // dz/dt = r_z ω sin θ.
            if self.r_z * self.omega * self.theta(t).sin() < 0.0 {
                down.push(t);
            } else {
                up.push(t);
            }
        }
        let lowest = if self.r_z >= 0.0 { 0.0 } else { PI };
        (down, up, self.times_of_phase(lowest, 2.0 * PI, t0, t1))
    }
}

/// Settings of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when a step changes the cost by less than this fraction (and the step is small).
    pub tolerance: f64,
    /// Range of the wheel's frequency `ω / 2π` (Hz, one turn per step), for the start and the fit.
    pub frequency_range: (f64, f64),
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            max_iterations: 200,
            tolerance: 1e-15,
            frequency_range: (0.5, 4.0),
        }
    }
}

/// A fitted cycloid and its errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycloidFit {
    /// The curve.
    pub form: CycloidForm,
    /// Its parameters.
    pub params: CycloidParams,
    /// RMS error of `x` (m).
    pub rms_x: f64,
    /// RMS error of `z` (m).
    pub rms_z: f64,
    /// RMS distance in the sagittal plane (m).
    pub rms: f64,
    /// Largest distance (m).
    pub max_error: f64,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// Whether the stopping test was met within the iteration limit.
    pub converged: bool,
    /// Whether `ω` ended on a bound of [`FitSettings::frequency_range`]: the form found no wheel of
    /// a step's frequency, and its parameters describe a window-filling arc rather than a gait.
    pub omega_at_bound: bool,
    /// Samples fitted.
    pub samples: usize,
    /// First and last time fitted (s).
    pub span: (f64, f64),
}

/// Unknowns of a form: `(x0, R, r_x, [r_z,] z0, θ0, ω)`.
fn unpack(form: CycloidForm, p: &[f64], t_start: f64) -> CycloidParams {
    let (rx, rz, rest) = match form {
        CycloidForm::Shared => (p[2], p[2], &p[3..]),
        CycloidForm::Separate => (p[2], p[3], &p[4..]),
    };
    CycloidParams {
        x0: p[0],
        big_r: p[1],
        r_x: rx,
        r_z: rz,
        z0: rest[0],
        theta0: rest[1],
        omega: rest[2],
        t_start,
    }
}

fn pack(form: CycloidForm, c: &CycloidParams) -> Vec<f64> {
    match form {
        CycloidForm::Shared => vec![
            c.x0,
            c.big_r,
            0.5 * (c.r_x + c.r_z),
            c.z0,
            c.theta0,
            c.omega,
        ],
        CycloidForm::Separate => vec![c.x0, c.big_r, c.r_x, c.r_z, c.z0, c.theta0, c.omega],
    }
}

/// Residuals `(x_model - x, z_model - z)` stacked, and optionally the Jacobian.
fn residuals(
    form: CycloidForm,
    p: &[f64],
    t: &[f64],
    x: &[f64],
    z: &[f64],
    t_start: f64,
    jac: Option<&mut DMatrix<f64>>,
) -> DVector<f64> {
    let c = unpack(form, p, t_start);
    let n = t.len();
    let mut r = DVector::zeros(2 * n);
    let mut jac = jac;
    for k in 0..n {
        let tau = t[k] - t_start;
        let th = c.theta0 + c.omega * tau;
        let (s, co) = th.sin_cos();
        r[k] = c.x0 + c.big_r * th - c.r_x * s - x[k];
        r[n + k] = c.z0 - c.r_z * co - z[k];
        if let Some(j) = jac.as_deref_mut() {
            let dxdth = c.big_r - c.r_x * co;
            let dzdth = c.r_z * s;
            let (ith0, iom) = (p.len() - 2, p.len() - 1);
            j[(k, 0)] = 1.0;
            j[(k, 1)] = th;
            j[(k, 2)] = -s;
            j[(k, ith0)] = dxdth;
            j[(k, iom)] = dxdth * tau;
            let (iz0, irz) = match form {
                CycloidForm::Shared => (3, 2),
                CycloidForm::Separate => (4, 3),
            };
            j[(n + k, iz0)] = 1.0;
            j[(n + k, irz)] = -co;
            j[(n + k, ith0)] = dzdth;
            j[(n + k, iom)] = dzdth * tau;
        }
    }
    r
}

/// The starting point: frequency grid on `z`, then linear least squares.
fn initial(t: &[f64], x: &[f64], z: &[f64], settings: &FitSettings) -> CycloidParams {
    let t_start = t[0];
    let n = t.len();
    let (f0, f1) = settings.frequency_range;
    let mut best = (
        f64::INFINITY,
        CycloidParams {
            x0: 0.0,
            big_r: 0.0,
            r_x: 0.0,
            r_z: 0.0,
            z0: 0.0,
            theta0: 0.0,
            omega: 2.0 * PI * f0,
            t_start,
        },
    );
    // Per frequency, the least squares on (1, cos ωτ, sin ωτ) by its 3x3 normal equations (well
    // conditioned: over a window of a turn or more the columns are near orthogonal), then the
    // residual summed directly rather than by the cancelling `b·b - x·Aᵀb`.
    let grid = 400;
    let (mut cos, mut sin) = (vec![0.0; n], vec![0.0; n]);
    for g in 0..=grid {
        let w = 2.0 * PI * (f0 + (f1 - f0) * g as f64 / grid as f64);
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for k in 0..n {
            let (s, c) = (w * (t[k] - t_start)).sin_cos();
            (cos[k], sin[k]) = (c, s);
            let row = Vector3::new(1.0, c, s);
            ata += row * row.transpose();
            atb += row * z[k];
        }
        let Some(sol) = ata.cholesky().map(|ch| ch.solve(&atb)) else {
            continue;
        };
        let res: f64 = (0..n)
            .map(|k| (sol[0] + sol[1] * cos[k] + sol[2] * sin[k] - z[k]).powi(2))
            .sum();
        if res < best.0 {
            let (c, ca, sb) = (sol[0], sol[1], sol[2]);
            let r = (ca * ca + sb * sb).sqrt();
            best = (
                res,
                CycloidParams {
                    z0: c,
                    r_z: r,
                    theta0: sb.atan2(-ca),
                    omega: w,
                    ..best.1
                },
            );
        }
    }
    let mut c = best.1;
    // x = x0 + R θ - r_x sin θ, linear in (x0, R, r_x).
    let a = DMatrix::from_fn(n, 3, |k, j| {
        let th = c.theta(t[k]);
        [1.0, th, -th.sin()][j]
    });
    if let Ok(sol) = a
        .svd(true, true)
        .solve(&DVector::from_column_slice(x), 1e-12)
    {
        c.x0 = sol[0];
        c.big_r = sol[1];
        c.r_x = sol[2];
    }
    c
}

/// Fits a cycloid to samples `(t, x, z)`, starting from `start` when given.
///
/// # Errors
/// [`GaitError::LengthMismatch`] for series of different lengths, [`GaitError::TooShort`] for fewer
/// samples than twice the unknowns.
pub fn fit(
    t: &[f64],
    x: &[f64],
    z: &[f64],
    form: CycloidForm,
    start: Option<&CycloidParams>,
    settings: &FitSettings,
) -> Result<CycloidFit, GaitError> {
    let n = t.len();
    for (what, len) in [("x", x.len()), ("z", z.len())] {
        if len != n {
            return Err(GaitError::LengthMismatch {
                what: format!("cycloid fit: {what}"),
                expected: n,
                got: len,
            });
        }
    }
    let np = if form == CycloidForm::Shared { 6 } else { 7 };
    if n < np {
        return Err(GaitError::TooShort {
            what: "cycloid fit".into(),
            got: n,
            needed: np,
        });
    }
    let t_start = t[0];
    let c0 = match start {
        Some(s) => CycloidParams {
            theta0: s.theta(t_start),
            t_start,
            ..*s
        },
        None => initial(t, x, z, settings),
    };
    let mut p = pack(form, &c0);
    let mut jac = DMatrix::zeros(2 * n, np);
    let mut r = residuals(form, &p, t, x, z, t_start, Some(&mut jac));
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let (w_lo, w_hi) = (
        2.0 * PI * settings.frequency_range.0,
        2.0 * PI * settings.frequency_range.1,
    );
    let (mut iterations, mut converged) = (0, false);
    while iterations < settings.max_iterations {
        iterations += 1;
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for i in 0..np {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = ch.solve(&(-&g));
            let mut trial: Vec<f64> = p.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            // ω stays in the search range: outside it the wheel is no longer a step's (a very slow,
            // huge wheel can mimic a short window).
            let last = trial.len() - 1;
            trial[last] = trial[last].clamp(w_lo, w_hi);
            let rt = residuals(form, &trial, t, x, z, t_start, None);
            let ct = rt.norm_squared();
            if ct <= cost {
                let small = step.norm() <= 1e-12 * (1.0 + DVector::from_column_slice(&p).norm());
                let flat = cost - ct <= settings.tolerance * cost.max(1e-300);
                p = trial;
                r = residuals(form, &p, t, x, z, t_start, Some(&mut jac));
                cost = r.norm_squared();
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if small || flat {
                    converged = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if converged || !improved {
            // No descent left at any damping: a stationary point to rounding.
            converged = true;
            break;
        }
    }
    let params = unpack(form, &p, t_start);
    let omega_at_bound = params.omega <= w_lo * (1.0 + 1e-9) || params.omega >= w_hi * (1.0 - 1e-9);
    let (ex, ez) = (r.rows(0, n), r.rows(n, n));
    let rms_x = (ex.norm_squared() / n as f64).sqrt();
    let rms_z = (ez.norm_squared() / n as f64).sqrt();
    let max_error = (0..n).map(|k| ex[k].hypot(ez[k])).fold(0.0, f64::max);
    Ok(CycloidFit {
        form,
        params,
        rms_x,
        rms_z,
        rms: (rms_x * rms_x + rms_z * rms_z).sqrt(),
        max_error,
        iterations,
        converged,
        omega_at_bound,
        samples: n,
        span: (t[0], t[n - 1]),
    })
}

/// Fits each full wheel turn of `whole` (from one highest point to the next) separately.
///
/// # Errors
/// As [`fit`].
pub fn fit_steps(
    t: &[f64],
    x: &[f64],
    z: &[f64],
    whole: &CycloidFit,
    settings: &FitSettings,
) -> Result<Vec<CycloidFit>, GaitError> {
    let highest = if whole.params.r_z >= 0.0 { PI } else { 0.0 };
    let tops = whole
        .params
        .times_of_phase(highest, 2.0 * PI, t[0], t[t.len() - 1]);
    let mut out = Vec::new();
    for w in tops.windows(2) {
        let idx: Vec<usize> = (0..t.len())
            .filter(|&k| t[k] >= w[0] && t[k] <= w[1])
            .collect();
        if idx.len() < 12 {
            continue;
        }
        let pick = |v: &[f64]| idx.iter().map(|&k| v[k]).collect::<Vec<_>>();
        out.push(fit(
            &pick(t),
            &pick(x),
            &pick(z),
            whole.form,
            Some(&whole.params),
            settings,
        )?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(c: &CycloidParams, rate: f64, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..n).map(|k| c.t_start + k as f64 / rate).collect();
        let (x, z) = t.iter().map(|&t| c.eval(t)).unzip();
        (t, x, z)
    }

    #[test]
    fn recovers_the_parameters_of_noiseless_curves() {
        // Both forms from their own generated data: the optimum is exact, so the parameters are
        // recovered to 1e-6 (the issue's bar) from the automatic start.
        for (form, rx) in [
            (CycloidForm::Shared, 0.021),
            (CycloidForm::Separate, -0.011),
        ] {
            let truth = CycloidParams {
                x0: -0.4,
                big_r: 0.12,
                r_x: rx,
                r_z: 0.021,
                z0: 0.93,
                theta0: 1.1,
                omega: 2.0 * PI * 1.85,
                t_start: 0.3,
            };
            let (t, x, z) = samples(&truth, 100.0, 150);
            let f = fit(&t, &x, &z, form, None, &FitSettings::default()).unwrap();
            let p = f.params;
            let d = [
                p.x0 - truth.x0,
                p.big_r - truth.big_r,
                p.r_x - truth.r_x,
                p.r_z - truth.r_z,
                p.z0 - truth.z0,
                p.omega - truth.omega,
            ];
            let dth = (p.theta0 - truth.theta0 + PI).rem_euclid(2.0 * PI) - PI;
            assert!(
                d.iter().all(|v| v.abs() < 1e-6) && dth.abs() < 1e-6,
                "{form}: {d:?} {dth} ({} it)",
                f.iterations
            );
            assert!(f.converged && f.rms < 1e-9 && !f.omega_at_bound, "{f:?}");
            // With the true frequency (1.85 Hz) just above the search range, inside the main lobe
            // of the 1.5 s window's spectrum (half-width 1/1.5 s), the cost falls towards 1.85 Hz
            // all across the range: LM ends on its upper bound, and the fit says so.
            let narrow = FitSettings {
                frequency_range: (1.5, 1.7),
                ..FitSettings::default()
            };
            let f = fit(&t, &x, &z, form, None, &narrow).unwrap();
            assert!(f.omega_at_bound, "{f:?}");
            assert!((f.params.omega - 2.0 * PI * 1.7).abs() < 1e-9, "{f:?}");
        }
    }

    #[test]
    fn the_jacobian_matches_central_differences() {
        let c = CycloidParams {
            x0: 0.1,
            big_r: 0.13,
            r_x: -0.01,
            r_z: 0.02,
            z0: 0.9,
            theta0: 0.4,
            omega: 11.0,
            t_start: 0.0,
        };
        let (t, x, z) = samples(&c, 50.0, 20);
        for form in [CycloidForm::Shared, CycloidForm::Separate] {
            let p: Vec<f64> = pack(form, &c).iter().map(|v| v * 1.01 + 0.001).collect();
            let mut j = DMatrix::zeros(40, p.len());
            residuals(form, &p, &t, &x, &z, 0.0, Some(&mut j));
            for i in 0..p.len() {
                let h = 1e-6;
                let (mut a, mut b) = (p.clone(), p.clone());
                a[i] += h;
                b[i] -= h;
                let fd = (residuals(form, &a, &t, &x, &z, 0.0, None)
                    - residuals(form, &b, &t, &x, &z, 0.0, None))
                    / (2.0 * h);
                // Central differences with h = 1e-6 on O(1) smooth residuals: truncation ~1e-12,
                // rounding ~1e-10.
                assert!((fd - j.column(i)).amax() < 1e-7, "{form} column {i}");
            }
        }
    }

    #[test]
    fn crossings_and_minima_follow_the_phase() {
        let c = CycloidParams {
            x0: 0.0,
            big_r: 0.1,
            r_x: 0.02,
            r_z: 0.02,
            z0: 0.9,
            theta0: 0.0,
            omega: 2.0 * PI,
            t_start: 0.0,
        };
        let (down, up, low) = c.crossings(0.0, 2.0);
        // θ = 2π t: up at t = 1/4 (θ = π/2), down at 3/4, lowest at 0, 1, 2.
        assert_eq!(up.len(), 2);
        assert!((up[0] - 0.25).abs() < 1e-12 && (down[0] - 0.75).abs() < 1e-12);
        assert_eq!(low.len(), 3);
        let f = fit(
            &[0.0; 3],
            &[0.0; 3],
            &[0.0; 3],
            CycloidForm::Shared,
            None,
            &FitSettings::default(),
        );
        assert!(matches!(f, Err(GaitError::TooShort { .. })));
    }
}
