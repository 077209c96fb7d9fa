//! Validation with ground truth (thesis §2.5): a walking humanoid from stride's own locomotion
//! solutions, the measurements made from it with the error models of §2.5.1, and the errors of each
//! signal and estimator.
//!
//! **Ground truth** ([`GroundTruth::from_locomotion`], reading only public results): the centroidal
//! solution has piecewise-constant controls, so the CoM acceleration `c_ddot = |g| f~ + g` is constant
//! on each interval and `c(t)` is the exact quadratic through the node state; the contact force is
//! `m |g| f~` and its moment about the origin `m |g| tau~`. The angular momentum rate about the CoM,
//! `L_dot = nu - m c x (c_ddot + g)` (eq. 2.6), is what makes the central axis miss the CoM.
//!
//! **Measurements** ([`ErrorModel`]):
//! - wrench: coloured noise in the high frequencies (white noise minus its 2nd-order low-pass at
//!   [`ErrorModel::noise_corner`]), standard deviations 10 N and 10 N·m (§2.5.1);
//! - kinematic CoM: the wrong mass model as a constant bias (standard deviation
//!   [`ErrorModel::bias_sigma`] per axis) plus a configuration-dependent part, `ε (s - c)` with `s` the
//!   centre of the active contacts (smoothed at 2 Hz) and `ε` per axis of standard deviation 20 % of the
//!   legs' mass fraction (what a 20 % error on the leg masses does to the CoM); the motion-capture
//!   error as coloured high-frequency noise of [`ErrorModel::kinematic_noise`] (1 cm: the thesis's
//!   0.05π rad on the joints seen at the CoM);
//! - projection: eq. 2.12 on the noisy wrench and kinematic CoM, so it carries the `L = 0` error.
//!
//! Everything random is drawn from one seeded generator.

use rand::{RngExt, SeedableRng, rngs::StdRng};
use rand_distr::StandardNormal;

use super::complementary::{ComplementaryFilter, FilterSettings};
use super::kalman::{KalmanFilter, KalmanSettings};
use super::signals::{GRAVITY, central_axis_projection};
use super::{GaitError, Vec3, add, cross, rms, scale, sub};
use crate::locomotion::{LocomotionSolution, ResolvedProblem};

/// The exact centroidal motion, sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Sampling rate (Hz).
    pub rate: f64,
    /// Mass (kg).
    pub mass: f64,
    /// CoM (m).
    pub com: Vec<Vec3>,
    /// CoM acceleration (m/s²).
    pub acceleration: Vec<Vec3>,
    /// Contact force (N).
    pub force: Vec<Vec3>,
    /// Its moment about the origin (N·m).
    pub moment: Vec<Vec3>,
    /// Centre of the active contacts (m).
    pub support: Vec<Vec3>,
}

impl GroundTruth {
    /// Samples a converged locomotion solution at `rate` Hz.
    ///
    /// # Errors
    /// [`GaitError::Simulation`] if the solution did not converge or does not match the problem's
    /// phases.
    pub fn from_locomotion(
        problem: &ResolvedProblem,
        sol: &LocomotionSolution,
        rate: f64,
    ) -> Result<Self, GaitError> {
        if !sol.converged() {
            return Err(GaitError::Simulation(format!(
                "the locomotion solve did not converge: {}",
                sol.sqp.message
            )));
        }
        let phases = &sol.sqp.trajectory.phases;
        if phases.len() != problem.phases.len() {
            return Err(GaitError::Simulation(format!(
                "{} solution phases for {} problem phases",
                phases.len(),
                problem.phases.len()
            )));
        }
        let mass = problem.robot.mass;
        let g = [0.0, 0.0, -GRAVITY];
        let duration: f64 = phases.iter().map(|p| p.duration).sum();
        let n = (duration * rate).floor() as usize + 1;
        let mut out = GroundTruth {
            rate,
            mass,
            com: Vec::with_capacity(n),
            acceleration: Vec::with_capacity(n),
            force: Vec::with_capacity(n),
            moment: Vec::with_capacity(n),
            support: Vec::with_capacity(n),
        };
        let (mut k, mut t0) = (0usize, 0.0);
        for s in 0..n {
            let t = s as f64 / rate;
            while k + 1 < phases.len() && t >= t0 + phases[k].duration {
                t0 += phases[k].duration;
                k += 1;
            }
            let ph = &phases[k];
            let m = ph.controls.len();
            let dt = ph.duration / m as f64;
            let i = (((t - t0) / dt).floor() as usize).min(m - 1);
            let tau = t - t0 - i as f64 * dt;
            let (x, u) = (&ph.states[i], &ph.controls[i]);
            if u.len() < 6 || x.len() < 6 {
                return Err(GaitError::Simulation(
                    "controls must start with the contact wrench (f~, tau~)".into(),
                ));
            }
            let a = add(scale([u[0], u[1], u[2]], GRAVITY), g);
            let c = add(
                add([x[0], x[1], x[2]], scale([x[3], x[4], x[5]], tau)),
                scale(a, 0.5 * tau * tau),
            );
            out.com.push(c);
            out.acceleration.push(a);
            out.force.push(scale([u[0], u[1], u[2]], mass * GRAVITY));
            out.moment.push(scale([u[3], u[4], u[5]], mass * GRAVITY));
            let contacts = &problem.phases[k].contacts;
            let mut sc = [0.0; 3];
            for ct in contacts {
                sc = add(sc, ct.placement.translation);
            }
            out.support
                .push(scale(sc, 1.0 / contacts.len().max(1) as f64));
        }
        Ok(out)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.com.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.com.is_empty()
    }

    /// `L_dot` about the CoM (eq. 2.6): `nu - m c x (c_ddot - g)` with the gravity field `g`.
    pub fn angular_momentum_rate(&self) -> Vec<Vec3> {
        (0..self.len())
            .map(|k| {
                let cg = add(self.acceleration[k], [0.0, 0.0, GRAVITY]);
                sub(self.moment[k], scale(cross(self.com[k], cg), self.mass))
            })
            .collect()
    }
}

/// The error models of §2.5.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorModel {
    /// Standard deviation of the force noise (N).
    pub force_noise: f64,
    /// Standard deviation of the moment noise (N·m).
    pub moment_noise: f64,
    /// Standard deviation of the kinematic CoM noise (m).
    pub kinematic_noise: f64,
    /// Corner of the noises' high-pass colouring (Hz).
    pub noise_corner: f64,
    /// Standard deviation of the kinematic CoM's constant bias, per axis (m).
    pub bias_sigma: f64,
    /// Relative error of the mass distribution (0.2 in the thesis).
    pub mass_model_error: f64,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for ErrorModel {
    fn default() -> Self {
        ErrorModel {
            force_noise: 10.0,
            moment_noise: 10.0,
            kinematic_noise: 0.01,
            noise_corner: 5.0,
            bias_sigma: 0.02,
            mass_model_error: 0.2,
            seed: 1,
        }
    }
}

/// The three noisy signals made from the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurements {
    /// Kinematic CoM `c~` (m).
    pub kinematic: Vec<Vec3>,
    /// CoM acceleration from the noisy force (m/s²).
    pub acceleration: Vec<Vec3>,
    /// Projection on the central axis of the noisy wrench (m).
    pub projection: Vec<Vec3>,
}

/// Second-order critically damped low-pass (two first-order lags at `fc`), in place, zero initial
/// state at the first sample's value.
fn low_pass(x: &mut [f64], fc: f64, rate: f64) {
    let alpha = 1.0 - (-2.0 * std::f64::consts::PI * fc / rate).exp();
    for _ in 0..2 {
        let mut y = x.first().copied().unwrap_or(0.0);
        for v in x.iter_mut() {
            y += alpha * (*v - y);
            *v = y;
        }
    }
}

/// Coloured high-frequency noise of standard deviation `sigma`: white minus its low-pass at `fc`.
fn coloured_noise(rng: &mut StdRng, n: usize, sigma: f64, fc: f64, rate: f64) -> Vec<f64> {
    let white: Vec<f64> = (0..n)
        .map(|_| rng.sample::<f64, _>(StandardNormal))
        .collect();
    let mut lp = white.clone();
    low_pass(&mut lp, fc, rate);
    let mut hp: Vec<f64> = white.iter().zip(&lp).map(|(w, l)| w - l).collect();
    let s = rms(hp.iter().copied());
    if s > 0.0 {
        for v in &mut hp {
            *v *= sigma / s;
        }
    }
    hp
}

/// Mass fraction of both legs in the project's table (thighs, shanks, feet).
fn legs_fraction() -> f64 {
    let t = |n: &str| {
        crate::model::SEGMENT_TABLE
            .iter()
            .find(|r| r.segment == n)
            .map_or(0.0, |r| r.mass_fraction)
    };
    2.0 * (t("thigh") + t("shank") + 0.0137)
}

impl ErrorModel {
    /// The noisy signals of `truth`.
    pub fn measure(&self, truth: &GroundTruth) -> Measurements {
        let n = truth.len();
        let mut rng = StdRng::seed_from_u64(self.seed);
        let rate = truth.rate;
        let mut noise3 = |sigma: f64| -> Vec<Vec3> {
            let a = coloured_noise(&mut rng, n, sigma, self.noise_corner, rate);
            let b = coloured_noise(&mut rng, n, sigma, self.noise_corner, rate);
            let c = coloured_noise(&mut rng, n, sigma, self.noise_corner, rate);
            (0..n).map(|k| [a[k], b[k], c[k]]).collect()
        };
        let fn_ = noise3(self.force_noise);
        let mn = noise3(self.moment_noise);
        let kn = noise3(self.kinematic_noise);
        let bias: Vec3 =
            std::array::from_fn(|_| self.bias_sigma * rng.sample::<f64, _>(StandardNormal));
        let eps: Vec3 = std::array::from_fn(|_| {
            self.mass_model_error * legs_fraction() * rng.sample::<f64, _>(StandardNormal)
        });
        // The support centre, smoothed (the legs move continuously between contacts).
        let mut sup: [Vec<f64>; 3] =
            std::array::from_fn(|a| truth.support.iter().map(|s| s[a]).collect());
        for s in &mut sup {
            low_pass(s, 2.0, rate);
        }
        let mut kinematic = Vec::with_capacity(n);
        let mut acceleration = Vec::with_capacity(n);
        let mut projection = Vec::with_capacity(n);
        for k in 0..n {
            let c = truth.com[k];
            let lean: Vec3 = std::array::from_fn(|a| eps[a] * (sup[a][k] - c[a]));
            let ck = add(add(add(c, bias), lean), kn[k]);
            let f = add(truth.force[k], fn_[k]);
            let nu = add(truth.moment[k], mn[k]);
            kinematic.push(ck);
            acceleration.push(add(scale(f, 1.0 / truth.mass), [0.0, 0.0, -GRAVITY]));
            projection.push(central_axis_projection(f, nu, ck, 100.0));
        }
        Measurements {
            kinematic,
            acceleration,
            projection,
        }
    }
}

/// RMS and maximum absolute error per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// RMS per axis.
    pub rms: Vec3,
    /// Maximum absolute error per axis.
    pub max: Vec3,
}

/// Error statistics of `estimate - truth` over the samples of `range`.
pub fn error_stats(estimate: &[Vec3], truth: &[Vec3], range: std::ops::Range<usize>) -> ErrorStats {
    let pairs = || estimate[range.clone()].iter().zip(&truth[range.clone()]);
    let rms_a = |a: usize| rms(pairs().map(|(e, t)| e[a] - t[a]));
    let max_a = |a: usize| {
        pairs()
            .map(|(e, t)| (e[a] - t[a]).abs())
            .fold(0.0, f64::max)
    };
    ErrorStats {
        rms: std::array::from_fn(rms_a),
        max: std::array::from_fn(max_a),
    }
}

/// The errors of every signal and estimator on a simulated walk (§2.5.4).
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// Kinematic CoM `c~` alone (m).
    pub kinematic: ErrorStats,
    /// Acceleration from the forces (m/s²).
    pub acceleration: ErrorStats,
    /// Projection `c~_p` alone (m).
    pub projection: ErrorStats,
    /// Complementary filter, online (m).
    pub complementary: ErrorStats,
    /// Complementary filter, offline (m).
    pub complementary_offline: ErrorStats,
    /// Kalman filter (m).
    pub kalman: ErrorStats,
    /// Samples left out at each end (the filters' start-up).
    pub skip: usize,
    /// The online complementary estimate.
    pub complementary_estimate: Vec<Vec3>,
    /// The offline complementary estimate.
    pub offline_estimate: Vec<Vec3>,
    /// The Kalman estimate.
    pub kalman_estimate: Vec<Vec3>,
}

impl Validation {
    /// Filters the measurements of `truth` with the complementary filter (`filter`, both modes) and
    /// the Kalman filter whose `R` holds the error model's variances, and scores everything against
    /// the truth, leaving out `skip_seconds` at each end.
    ///
    /// # Errors
    /// The filters' setting and length errors; [`GaitError::TooShort`] when nothing is left to score.
    pub fn run(
        truth: &GroundTruth,
        meas: &Measurements,
        model: &ErrorModel,
        filter: FilterSettings,
        skip_seconds: f64,
    ) -> Result<Self, GaitError> {
        let n = truth.len();
        let skip = (skip_seconds * truth.rate).round() as usize;
        if n <= 2 * skip + 1 {
            return Err(GaitError::TooShort {
                what: "simulated trial after the start-up".into(),
                got: n,
                needed: 2 * skip + 2,
            });
        }
        let r = skip..n - skip;
        let on = ComplementaryFilter::new(
            FilterSettings {
                offline: false,
                ..filter
            },
            truth.rate,
        )?
        .filter(&meas.kinematic, &meas.acceleration, &meas.projection)?;
        let off = ComplementaryFilter::new(
            FilterSettings {
                offline: true,
                ..filter
            },
            truth.rate,
        )?
        .filter(&meas.kinematic, &meas.acceleration, &meas.projection)?;
        let ks = KalmanSettings {
            sigma_jerk: 1.0,
            sigma_kinematic: model.kinematic_noise,
            sigma_acceleration: model.force_noise / truth.mass,
            sigma_projection: model.moment_noise / (truth.mass * GRAVITY),
        };
        let kf = KalmanFilter::new(ks, truth.rate)?.filter(
            &meas.kinematic,
            &meas.acceleration,
            &meas.projection,
        )?;
        Ok(Validation {
            kinematic: error_stats(&meas.kinematic, &truth.com, r.clone()),
            acceleration: error_stats(&meas.acceleration, &truth.acceleration, r.clone()),
            projection: error_stats(&meas.projection, &truth.com, r.clone()),
            complementary: error_stats(&on, &truth.com, r.clone()),
            complementary_offline: error_stats(&off, &truth.com, r.clone()),
            kalman: error_stats(&kf, &truth.com, r),
            skip,
            complementary_estimate: on,
            offline_estimate: off,
            kalman_estimate: kf,
        })
    }
}

/// One-sided amplitude spectrum of each axis of `estimate - truth` (Fig. 2.6): frequencies (Hz) and
/// amplitudes per axis (units of the signal).
pub fn error_spectrum(estimate: &[Vec3], truth: &[Vec3], rate: f64) -> (Vec<f64>, [Vec<f64>; 3]) {
    use rustfft::{FftPlanner, num_complex::Complex};
    let n = estimate.len().min(truth.len());
    let mut planner = FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n.max(1));
    let half = n / 2 + 1;
    let freqs = (0..half)
        .map(|k| k as f64 * rate / n.max(1) as f64)
        .collect();
    let amps = std::array::from_fn(|a| {
        let mut buf: Vec<Complex<f64>> = (0..n)
            .map(|k| Complex::new(estimate[k][a] - truth[k][a], 0.0))
            .collect();
        fft.process(&mut buf);
        buf.iter()
            .take(half)
            .enumerate()
            .map(|(k, c)| c.norm() * if k == 0 { 1.0 } else { 2.0 } / n as f64)
            .collect()
    });
    (freqs, amps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coloured_noise_has_its_deviation_and_little_low_frequency_power() {
        let mut rng = StdRng::seed_from_u64(7);
        let rate = 1000.0;
        let v = coloured_noise(&mut rng, 20000, 10.0, 5.0, rate);
        assert!((rms(v.iter().copied()) - 10.0).abs() < 1e-9);
        // Its 0.5 Hz low-pass keeps a small fraction: the colouring removed the low band.
        let mut lp = v.clone();
        low_pass(&mut lp, 0.5, rate);
        assert!(rms(lp.iter().copied()) < 0.3, "{}", rms(lp.iter().copied()));
    }

    #[test]
    fn a_sine_error_shows_at_its_frequency() {
        let rate = 100.0;
        let n = 1000;
        let e: Vec<Vec3> = (0..n)
            .map(|k| {
                [
                    0.5 * (2.0 * std::f64::consts::PI * 5.0 * k as f64 / rate).sin(),
                    0.0,
                    0.1,
                ]
            })
            .collect();
        let (f, a) = error_spectrum(&e, &vec![[0.0; 3]; n], rate);
        let k = f.iter().position(|x| (x - 5.0).abs() < 1e-9).unwrap();
        assert!((a[0][k] - 0.5).abs() < 1e-9);
        assert!((a[2][0] - 0.1).abs() < 1e-12);
    }
}
