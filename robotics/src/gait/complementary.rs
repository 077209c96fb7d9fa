//! The linear complementary filter of thesis §2.4.2 (eqs. 2.24-2.27):
//!
//! ```text
//! c^ = H1 c~ + H2 c_ddot~ + H3 c~_p,   s² H2 = (s τ1)² / (1 + s τ1)²,   H3 = 1 / (1 + s τ2)²,
//! H1 = 1 - s² H2 - H3,                  τi = 1 / (2π fi),   f1 = 4 Hz, f2 = 0.4 Hz.
//! ```
//!
//! Realization (per axis, four states): with `ω = 2π f1` and `d = c~_p - c~`,
//! `y' = v + 2ω (c~ - y)`, `v' = c_ddot~ + ω² (c~ - y)` (the `c~`, `c_ddot~` part, a critically damped
//! observer whose transfer is `(1 + 2 s τ1) / (1 + s τ1)² c~ + τ1² / (1 + s τ1)² c_ddot~`), and two
//! first-order lags at `ω2 = 2π f2` on `d` (`z1`, `z2`); `c^ = y + z2`. Expanding gives exactly the
//! three filters above. The system is discretized exactly for inputs linear between samples
//! (first-order hold, one matrix exponential at construction), so that perfect inputs sampled from a
//! smooth motion come out with an error of order `dt²`.
//!
//! The initial state is that of a uniformly accelerated motion: `y = c~_0`, `v` the slope of `c~` over
//! its first 0.2 s taken back to `t = 0` with the mean measured acceleration, `z1 = z2 = d_0` (§2.6.3 discusses why a zero state is a poor start).
//!
//! Modes: **online** (causal, one forward pass) and **offline** (§2.6.3: the mean of a forward pass and
//! of a pass over the time-reversed signals, which cancels the phase of the filters' errors; the
//! acceleration keeps its sign under time reversal, the velocity flips).
// The 3x3 and 4x4 state-space algebra reads as the equations with indices.
#![allow(clippy::needless_range_loop)]

use super::{GaitError, Vec3};
use nalgebra::SMatrix;

/// Settings of the complementary filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Cut-off of `s² H2` (high-pass on the acceleration) and of the observer (Hz).
    pub f1: f64,
    /// Cut-off of `H3` (low-pass on the projection) (Hz).
    pub f2: f64,
    /// Forward-backward mean instead of the causal pass.
    pub offline: bool,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            f1: 4.0,
            f2: 0.4,
            offline: false,
        }
    }
}

/// The filter at one sampling rate: the discretized system, computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct ComplementaryFilter {
    settings: FilterSettings,
    dt: f64,
    /// State transition (4 x 4).
    phi: [[f64; 4]; 4],
    /// Input matrices for `u_k` and `u_{k+1}`, `u = (c~, c_ddot~, d)` (4 x 3).
    g0: [[f64; 3]; 4],
    g1: [[f64; 3]; 4],
}

/// The inputs of one pass, per axis: `(c~, c_ddot~, c~_p)`.
#[derive(Clone, Copy)]
struct Inputs<'a> {
    kin: &'a [Vec3],
    acc: &'a [Vec3],
    proj: &'a [Vec3],
}

impl ComplementaryFilter {
    /// Discretizes the filter for samples at `rate` Hz.
    ///
    /// # Errors
    /// [`GaitError::InvalidSetting`] unless `0 < f2 < f1 < rate / 2` (Nyquist) and the values are
    /// finite.
    pub fn new(settings: FilterSettings, rate: f64) -> Result<Self, GaitError> {
        let bad = |field: &str, v: f64, reason: &str| GaitError::InvalidSetting {
            field: field.into(),
            value: v.to_string(),
            reason: reason.into(),
        };
        if !(rate.is_finite() && rate > 0.0) {
            return Err(bad("rate", rate, "must be positive"));
        }
        if !(settings.f2.is_finite() && settings.f2 > 0.0) {
            return Err(bad("f2", settings.f2, "must be positive"));
        }
        if !(settings.f1.is_finite() && settings.f1 > settings.f2) {
            return Err(bad("f1", settings.f1, "must exceed f2"));
        }
        if settings.f1 >= rate / 2.0 {
            return Err(bad(
                "f1",
                settings.f1,
                &format!("must be under half the sampling rate ({rate} Hz)"),
            ));
        }
        let dt = 1.0 / rate;
        let (w, w2) = (
            2.0 * std::f64::consts::PI * settings.f1,
            2.0 * std::f64::consts::PI * settings.f2,
        );
        // Augmented system (x, u, u_dot) with u linear over the step: exp(M dt).
        let mut m = SMatrix::<f64, 10, 10>::zeros();
        let a = [
            [-2.0 * w, 1.0, 0.0, 0.0],
            [-w * w, 0.0, 0.0, 0.0],
            [0.0, 0.0, -w2, 0.0],
            [0.0, 0.0, w2, -w2],
        ];
        let b = [
            [2.0 * w, 0.0, 0.0],
            [w * w, 1.0, 0.0],
            [0.0, 0.0, w2],
            [0.0, 0.0, 0.0],
        ];
        for i in 0..4 {
            for j in 0..4 {
                m[(i, j)] = a[i][j] * dt;
            }
            for j in 0..3 {
                m[(i, 4 + j)] = b[i][j] * dt;
            }
        }
        for j in 0..3 {
            m[(4 + j, 7 + j)] = dt;
        }
        let e = m.exp();
        let (mut phi, mut g0, mut g1) = ([[0.0; 4]; 4], [[0.0; 3]; 4], [[0.0; 3]; 4]);
        for i in 0..4 {
            for j in 0..4 {
                phi[i][j] = e[(i, j)];
            }
            for j in 0..3 {
                // x_{k+1} = Φ x_k + Γa u_k + Γb (u_{k+1} - u_k) / dt.
                let (ga, gb) = (e[(i, 4 + j)], e[(i, 7 + j)] / dt);
                g0[i][j] = ga - gb;
                g1[i][j] = gb;
            }
        }
        Ok(ComplementaryFilter {
            settings,
            dt,
            phi,
            g0,
            g1,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &FilterSettings {
        &self.settings
    }

    /// Filters the three signals into `out` (all of one length); allocates nothing.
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
        super::check_filter_inputs(
            "complementary filter",
            kinematic.len(),
            acceleration.len(),
            projection.len(),
            out.len(),
        )?;
        let inputs = Inputs {
            kin: kinematic,
            acc: acceleration,
            proj: projection,
        };
        if self.settings.offline {
            self.pass(inputs, true, out, false);
            self.pass(inputs, false, out, true);
            for v in out.iter_mut() {
                for x in v.iter_mut() {
                    *x *= 0.5;
                }
            }
        } else {
            self.pass(inputs, false, out, false);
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

    /// The contribution of each signal to the output (Fig. 2.7, middle): `[H1 c~, H2 c_ddot~, H3 c~_p]`,
    /// whose sum is the output (the initial state is shared out accordingly).
    ///
    /// # Errors
    /// As [`Self::run`].
    pub fn contributions(
        &self,
        kinematic: &[Vec3],
        acceleration: &[Vec3],
        projection: &[Vec3],
    ) -> Result<[Vec<Vec3>; 3], GaitError> {
        let n = kinematic.len();
        let zero = vec![[0.0; 3]; n];
        let full = self.filter(kinematic, acceleration, projection)?;
        // By linearity: H1 c~ is the pass on (c~, 0, 0) (so d = -c~), H3 c~_p the pass on (0, 0, c~_p),
        // and H2 c_ddot~ the rest.
        let h1 = self.filter(kinematic, &zero, &zero)?;
        let h3 = self.filter(&zero, &zero, projection)?;
        let h2 = (0..n)
            .map(|k| std::array::from_fn(|a| full[k][a] - h1[k][a] - h3[k][a]))
            .collect();
        Ok([h1, h2, h3])
    }

    /// One pass; `reverse` runs over the reversed signals and writes in forward order; `accumulate`
    /// adds to `out` instead of writing.
    fn pass(&self, u: Inputs<'_>, reverse: bool, out: &mut [Vec3], accumulate: bool) {
        let n = u.kin.len();
        let idx = |k: usize| if reverse { n - 1 - k } else { k };
        let input = |k: usize, a: usize| {
            let i = idx(k);
            [u.kin[i][a], u.acc[i][a], u.proj[i][a] - u.kin[i][a]]
        };
        // Initial velocity: slope of c~ over the first 0.2 s of the pass.
        let m = ((0.2 / self.dt).round() as usize).clamp(1, n - 1);
        for a in 0..3 {
            let mut slope = {
                let (mut st, mut sx, mut stt, mut stx) = (0.0, 0.0, 0.0, 0.0);
                for k in 0..=m {
                    let t = k as f64 * self.dt;
                    let x = u.kin[idx(k)][a];
                    st += t;
                    sx += x;
                    stt += t * t;
                    stx += t * x;
                }
                let c = (m + 1) as f64;
                // The least-squares slope of a uniformly accelerated motion over [0, T] is its
                // velocity at T / 2: move it back to t = 0 with the measured acceleration.
                let acc = (0..=m).map(|k| u.acc[idx(k)][a]).sum::<f64>() / c;
                (c * stx - st * sx) / (c * stt - st * st) - acc * 0.5 * m as f64 * self.dt
            };
            if !slope.is_finite() {
                slope = 0.0;
            }
            let u0 = input(0, a);
            let mut x = [u0[0], slope, u0[2], u0[2]];
            let mut write = |k: usize, x: &[f64; 4]| {
                let v = x[0] + x[3];
                let slot = &mut out[idx(k)][a];
                if accumulate { *slot += v } else { *slot = v }
            };
            write(0, &x);
            let mut prev = u0;
            for k in 1..n {
                let next = input(k, a);
                let mut y = [0.0; 4];
                for i in 0..4 {
                    let mut s = 0.0;
                    for j in 0..4 {
                        s += self.phi[i][j] * x[j];
                    }
                    for j in 0..3 {
                        s += self.g0[i][j] * prev[j] + self.g1[i][j] * next[j];
                    }
                    y[i] = s;
                }
                x = y;
                write(k, &x);
                prev = next;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth 3-D motion and its exact acceleration.
    fn motion(rate: f64, n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
        let w = 2.0 * std::f64::consts::PI * 0.9;
        let c = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                [
                    0.2 + 1.1 * t + 0.03 * (w * t).sin(),
                    0.02 * (0.5 * w * t).cos(),
                    0.9 + 0.02 * (2.0 * w * t).cos(),
                ]
            })
            .collect();
        let a = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                [
                    -0.03 * w * w * (w * t).sin(),
                    -0.02 * 0.25 * w * w * (0.5 * w * t).cos(),
                    -0.02 * 4.0 * w * w * (2.0 * w * t).cos(),
                ]
            })
            .collect();
        (c, a)
    }

    #[test]
    fn perfect_signals_pass_unchanged_in_both_modes() {
        // Complementarity: with c~ = c~_p = c and the exact acceleration the output is c up to the
        // first-order-hold discretization, O((ω dt)² |c|) with ω dt = 0.025 at 1 kHz, once the start-up
        // from the initial state has decayed (time constants τ1 = 40 ms, τ2 = 0.4 s).
        let rate = 1000.0;
        let (c, a) = motion(rate, 5000);
        for offline in [false, true] {
            let f = ComplementaryFilter::new(
                FilterSettings {
                    offline,
                    ..Default::default()
                },
                rate,
            )
            .unwrap();
            let out = f.filter(&c, &a, &c).unwrap();
            // One second at each end is the start-up of a pass.
            let err = out
                .iter()
                .zip(&c)
                .take(4000)
                .skip(1000)
                .fold(0.0f64, |m, (o, t)| {
                    m.max((0..3).map(|i| (o[i] - t[i]).abs()).fold(0.0, f64::max))
                });
            assert!(err < 2e-5, "offline {offline}: {err}");
        }
    }

    #[test]
    fn each_signal_is_kept_only_in_its_band() {
        // A constant bias on c~ is removed (H1 has no DC gain) and a bias on c~_p passes (H3 has unit DC
        // gain): the output converges to c + bias_p.
        let rate = 500.0;
        let (c, a) = motion(rate, 10000);
        let kin: Vec<Vec3> = c
            .iter()
            .map(|v| [v[0] + 0.05, v[1] - 0.03, v[2] + 0.02])
            .collect();
        let proj: Vec<Vec3> = c.iter().map(|v| [v[0] + 0.01, v[1], v[2]]).collect();
        let f = ComplementaryFilter::new(FilterSettings::default(), rate).unwrap();
        let out = f.filter(&kin, &a, &proj).unwrap();
        let last = out.len() - 1;
        assert!(
            (out[last][0] - c[last][0] - 0.01).abs() < 1e-3,
            "{:?} {:?}",
            out[last],
            c[last]
        );
        assert!((out[last][1] - c[last][1]).abs() < 1e-3);
    }

    #[test]
    fn contributions_add_up_to_the_output() {
        let rate = 200.0;
        let (c, a) = motion(rate, 600);
        let proj: Vec<Vec3> = c.iter().map(|v| [v[0] + 0.02, v[1], v[2]]).collect();
        let f = ComplementaryFilter::new(FilterSettings::default(), rate).unwrap();
        let out = f.filter(&c, &a, &proj).unwrap();
        let [h1, h2, h3] = f.contributions(&c, &a, &proj).unwrap();
        for k in 0..out.len() {
            for i in 0..3 {
                assert!((h1[k][i] + h2[k][i] + h3[k][i] - out[k][i]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn bad_settings_and_lengths_are_errors() {
        assert!(
            ComplementaryFilter::new(
                FilterSettings {
                    f1: 0.3,
                    ..Default::default()
                },
                100.0
            )
            .is_err()
        );
        assert!(ComplementaryFilter::new(FilterSettings::default(), 6.0).is_err());
        assert!(
            ComplementaryFilter::new(
                FilterSettings {
                    f2: f64::NAN,
                    ..Default::default()
                },
                100.0
            )
            .is_err()
        );
        let f = ComplementaryFilter::new(FilterSettings::default(), 100.0).unwrap();
        let e = f
            .filter(&[[0.0; 3]; 5], &[[0.0; 3]; 4], &[[0.0; 3]; 5])
            .unwrap_err();
        assert!(matches!(
            e,
            GaitError::LengthMismatch {
                expected: 5,
                got: 4,
                ..
            }
        ));
    }
}
