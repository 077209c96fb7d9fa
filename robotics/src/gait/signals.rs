//! The three input signals of the complementary filter (thesis §2.4.1), at the marker rate, in the
//! analysis frame.
//!
//! - **Frame**: `z` is the lab's vertical ([`Recording::up`]), `x` the horizontal direction of
//!   progression (the kinematic CoM's displacement over the trial; the lab's own horizontal `X` when the
//!   CoM moves less than 0.2 m, as on a treadmill), `y = z x x`; the origin is the lab's.
//! - **Plates**: the outputs of every plate summed (force, and moment about the origin) and averaged
//!   over the analog samples of each marker frame (a centred box of one frame's width).
//! - **Measured support**: the frames where every foot on the ground stands on a plate, so the plates
//!   measure the whole contact wrench. A foot is on the ground when one of its markers is within 2 cm
//!   of that marker's standing height (its 5th percentile) and moves slower than 0.8 m/s; it stands on
//!   a plate when all its markers are over the plate (grown by 3 cm). Without foot markers, a frame is
//!   measured when the plates carry more than [`SignalSettings::force_threshold`].
//! - **Signals**: `c~` the kinematic CoM; `c_ddot~ = f_c / m + g` where the support is measured; `c~_p`
//!   the projection of `c~` on the central axis of the contact wrench (eq. 2.12), `c~` itself where the
//!   force is under 100 N (§2.6.2). Where the support is not measured (a foot on the floor beside the
//!   plates) the force signals are replaced by their kinematic equivalents: `c_ddot~` the second
//!   difference of `c~`, `c~_p = c~ + d`, with `d` the mean of `c~_p - c~` over the measured frames
//!   (the constant-bias model of eq. 2.21). The three signals then agree with `c~` up to that bias, and
//!   the complementarity `H1 + s² H2 + H3 = 1` makes the filter return `c~ + d` there.
//! - **Mass**: given, or estimated from the measured frames by least squares of the vertical kinematic
//!   CoM on `c0 + v0 t + (1/m) ∬ f_z dt² - g t²/2` (linear in `c0`, `v0`, `1/m`).

use super::anthropometry::{Foot, KinematicCom, feet};
use super::recording::Recording;
use super::{GaitError, Vec3, add, cross, dot, norm, scale, sub};

/// Standard gravity (m/s²), as in [`crate::centroidal::G0`].
pub const GRAVITY: f64 = crate::centroidal::G0;

/// Settings of the signal construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSettings {
    /// Body mass (kg); `None` estimates it from the plates.
    pub mass: Option<f64>,
    /// Force under which the projection falls back to the kinematic CoM (N, §2.6.2: 100 N).
    pub force_threshold: f64,
}

impl Default for SignalSettings {
    fn default() -> Self {
        SignalSettings {
            mass: None,
            force_threshold: 100.0,
        }
    }
}

/// How the mass was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MassSource {
    /// Given by the user.
    Given,
    /// Fitted on the measured frames.
    Estimated {
        /// RMS residual of the vertical fit (m).
        residual: f64,
        /// Frames used.
        frames: usize,
    },
}

/// The analysis frame: unit axes in the lab (forward, lateral, up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Forward, lateral, up.
    pub axes: [Vec3; 3],
}

impl Frame {
    /// Coordinates of a lab vector in the frame.
    pub fn apply(&self, v: Vec3) -> Vec3 {
        [
            dot(v, self.axes[0]),
            dot(v, self.axes[1]),
            dot(v, self.axes[2]),
        ]
    }

    /// The frame with vertical `up` and forward `forward` (made horizontal).
    pub fn new(up: Vec3, forward: Vec3) -> Self {
        let z = scale(up, 1.0 / norm(up));
        let mut x = sub(forward, scale(z, dot(forward, z)));
        if norm(x) < 1e-9 {
            x = sub([1.0, 0.0, 0.0], scale(z, z[0]));
            if norm(x) < 1e-9 {
                x = sub([0.0, 1.0, 0.0], scale(z, z[1]));
            }
        }
        let x = scale(x, 1.0 / norm(x));
        Frame {
            axes: [x, cross(z, x), z],
        }
    }
}

/// The signals over the analysed frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ComSignals {
    /// Sampling rate (Hz).
    pub rate: f64,
    /// Time of each sample (s from the file's first frame).
    pub time: Vec<f64>,
    /// Index of the first analysed frame in the recording.
    pub first_frame: usize,
    /// Kinematic CoM `c~` (m).
    pub kinematic: Vec<Vec3>,
    /// CoM acceleration `c_ddot~` (m/s²).
    pub acceleration: Vec<Vec3>,
    /// Projection `c~_p` on the central axis (m).
    pub projection: Vec<Vec3>,
    /// Total ground reaction force (N), frame axes.
    pub force: Vec<Vec3>,
    /// Its moment about the origin (N·m), frame axes.
    pub moment: Vec<Vec3>,
    /// Whether the plates measure the whole support at each sample.
    pub measured: Vec<bool>,
    /// Mean of `c~_p - c~` over the measured samples (m), used where the support is not measured.
    pub bias: Vec3,
    /// Body mass (kg).
    pub mass: f64,
    /// Where the mass comes from.
    pub mass_source: MassSource,
    /// The analysis frame.
    pub frame: Frame,
}

impl ComSignals {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Builds the signals of a recording from its kinematic CoM.
    ///
    /// # Errors
    /// [`GaitError::NoForcePlates`] without plates, [`GaitError::Unloaded`] when no plate is ever
    /// loaded, [`GaitError::TooShort`] when fewer than 20 frames have a kinematic CoM or (mass
    /// estimation) fewer than 0.3 s are measured, [`GaitError::InvalidSetting`] for a given mass that is
    /// not positive or an estimate outside 20-300 kg.
    pub fn from_recording(
        rec: &Recording,
        kin: &KinematicCom,
        settings: &SignalSettings,
    ) -> Result<Self, GaitError> {
        if rec.plates.is_empty() {
            return Err(GaitError::NoForcePlates {
                file: rec.file.clone(),
                reason: if rec.skipped_plates.is_empty() {
                    "FORCE_PLATFORM:USED is 0 or absent".into()
                } else {
                    format!("only plates of unsupported types: {:?}", rec.skipped_plates)
                },
            });
        }
        let max_force = rec
            .plate_series
            .iter()
            .fold(0.0f64, |a, s| a.max(s.max_vertical));
        if max_force <= rec.contact_threshold {
            return Err(GaitError::Unloaded {
                file: rec.file.clone(),
                max_force,
                threshold: rec.contact_threshold,
            });
        }
        if let Some(m) = settings.mass
            && !(m.is_finite() && m > 0.0)
        {
            return Err(GaitError::InvalidSetting {
                field: "mass".into(),
                value: m.to_string(),
                reason: "must be a positive number of kg".into(),
            });
        }
        // The longest run of frames with a kinematic CoM.
        let (lo, hi) = longest_run(&kin.com.iter().map(|c| c.is_some()).collect::<Vec<_>>());
        if hi - lo < 20 {
            return Err(GaitError::TooShort {
                what: format!("{}: frames with a kinematic CoM", rec.file.display()),
                got: hi - lo,
                needed: 20,
            });
        }
        let first = kin.com[lo].expect("run");
        let last = kin.com[hi - 1].expect("run");
        let mut travel = sub(last, first);
        travel = sub(travel, scale(rec.up, dot(travel, rec.up)));
        let frame = Frame::new(
            rec.up,
            if norm(travel) > 0.2 {
                travel
            } else {
                [1.0, 0.0, 0.0]
            },
        );
        let rate = rec.markers.rate;
        let n = hi - lo;
        let time: Vec<f64> = (lo..hi).map(|k| k as f64 / rate).collect();
        let kinematic: Vec<Vec3> = (lo..hi)
            .map(|k| frame.apply(kin.com[k].expect("run")))
            .collect();

        // Plate totals per frame: a centred box over the analog samples of one frame.
        let per = rec.analog_per_frame.max(1);
        let (mut force, mut moment) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        let nsamp = rec.plate_series.first().map_or(0, |s| s.force.len());
        for (i, k) in (lo..hi).enumerate() {
            let c = k * per;
            let a = c.saturating_sub(per / 2);
            let b = (c + per.div_ceil(2)).min(nsamp).max(a + 1).min(nsamp);
            let w = (b - a).max(1) as f64;
            for s in &rec.plate_series {
                for j in a..b {
                    force[i] = add(force[i], scale(s.force[j], 1.0 / w));
                    moment[i] = add(moment[i], scale(s.moment[j], 1.0 / w));
                }
            }
            force[i] = frame.apply(force[i]);
            moment[i] = frame.apply(moment[i]);
        }

        // Frames where the plates measure the whole support.
        let measured = measured_support(rec, &frame, lo, hi, &force, settings.force_threshold);

        // Mass.
        let (mass, mass_source) =
            match settings.mass {
                Some(m) => (m, MassSource::Given),
                None => estimate_mass(&time, &kinematic, &force, &measured).map_err(
                    |(got, needed)| GaitError::TooShort {
                        what: format!(
                            "{}: mass estimation needs measured support (give the mass instead)",
                            rec.file.display()
                        ),
                        got,
                        needed,
                    },
                )?,
            };
        if !(20.0..=300.0).contains(&mass) {
            return Err(GaitError::InvalidSetting {
                field: "mass (estimated from the plates)".into(),
                value: format!("{mass:.1} kg"),
                reason: "outside 20-300 kg: check the plates or give the mass".into(),
            });
        }

        // Acceleration and projection.
        let kin_acc = second_difference(&kinematic, rate);
        let mut acceleration = Vec::with_capacity(n);
        let mut projection = Vec::with_capacity(n);
        let (mut bias, mut nb) = ([0.0; 3], 0usize);
        for i in 0..n {
            if measured[i] {
                acceleration.push([
                    force[i][0] / mass,
                    force[i][1] / mass,
                    force[i][2] / mass - GRAVITY,
                ]);
                let p = central_axis_projection(
                    force[i],
                    moment[i],
                    kinematic[i],
                    settings.force_threshold,
                );
                if norm(force[i]) >= settings.force_threshold {
                    bias = add(bias, sub(p, kinematic[i]));
                    nb += 1;
                }
                projection.push(p);
            } else {
                acceleration.push(kin_acc[i]);
                projection.push(kinematic[i]);
            }
        }
        if nb > 0 {
            bias = scale(bias, 1.0 / nb as f64);
        }
        for i in 0..n {
            if !measured[i] {
                projection[i] = add(kinematic[i], bias);
            }
        }
        Ok(ComSignals {
            rate,
            time,
            first_frame: lo,
            kinematic,
            acceleration,
            projection,
            force,
            moment,
            measured,
            bias,
            mass,
            mass_source,
            frame,
        })
    }
}

/// The projection of `c` on the central axis of the wrench `(f, nu)` (moment about the origin),
/// eq. 2.12: `c_p = (f x nu) / (f · f) + (c · n) n`, `n = f / |f|`; `c` itself when `|f|` is under
/// `threshold` (§2.6.2).
pub fn central_axis_projection(f: Vec3, nu: Vec3, c: Vec3, threshold: f64) -> Vec3 {
    let ff = dot(f, f);
    if ff.sqrt() < threshold {
        return c;
    }
    let n = scale(f, 1.0 / ff.sqrt());
    add(scale(cross(f, nu), 1.0 / ff), scale(n, dot(c, n)))
}

/// `[lo, hi)` of the longest run of `true`.
pub(crate) fn longest_run(v: &[bool]) -> (usize, usize) {
    let (mut best, mut start) = ((0, 0), None);
    for (k, &b) in v.iter().chain(std::iter::once(&false)).enumerate() {
        match (b, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                if k - s > best.1 - best.0 {
                    best = (s, k);
                }
                start = None;
            }
            _ => {}
        }
    }
    best
}

/// Central second differences (one-sided copies at the ends).
fn second_difference(c: &[Vec3], rate: f64) -> Vec<Vec3> {
    let n = c.len();
    let mut a = vec![[0.0; 3]; n];
    for i in 1..n.saturating_sub(1) {
        a[i] = scale(add(sub(c[i + 1], scale(c[i], 2.0)), c[i - 1]), rate * rate);
    }
    if n >= 3 {
        a[0] = a[1];
        a[n - 1] = a[n - 2];
    }
    a
}

/// The per-frame flag of §"Measured support" in the module docs.
fn measured_support(
    rec: &Recording,
    frame: &Frame,
    lo: usize,
    hi: usize,
    force: &[Vec3],
    threshold: f64,
) -> Vec<bool> {
    let feet: Vec<Foot> = feet(&rec.markers);
    let loaded: Vec<bool> = force.iter().map(|f| f[2] > threshold).collect();
    if feet.is_empty() {
        return loaded;
    }
    let m = &rec.markers;
    let rate = m.rate;
    // Standing height of every foot marker: its 5th percentile height.
    let height = |i: usize, k: usize| m.positions[i][k].map(|p| dot(p, frame.axes[2]));
    let stand: Vec<Vec<f64>> = feet
        .iter()
        .map(|f| {
            f.all()
                .iter()
                .map(|&i| {
                    let mut h: Vec<f64> = (0..m.frames()).filter_map(|k| height(i, k)).collect();
                    h.sort_by(f64::total_cmp);
                    h.get(h.len() / 20).copied().unwrap_or(f64::INFINITY)
                })
                .collect()
        })
        .collect();
    let speed = |i: usize, k: usize| -> Option<f64> {
        let a = m.positions[i][k.checked_sub(1)?]?;
        let b = *m.positions[i].get(k + 1)?.as_ref()?;
        Some(norm(sub(b, a)) * rate / 2.0)
    };
    (lo..hi)
        .enumerate()
        .map(|(j, k)| {
            loaded[j]
                && feet.iter().zip(&stand).all(|(f, st)| {
                    let markers = f.all();
                    let grounded = markers.iter().zip(st).any(|(&i, &h0)| {
                        height(i, k).is_some_and(|h| h - h0 < 0.02)
                            && speed(i, k).is_some_and(|v| v < 0.8)
                    });
                    let on_plate = rec.plates.iter().any(|p| {
                        markers
                            .iter()
                            .all(|&i| m.positions[i][k].is_some_and(|q| p.contains(q, 0.03)))
                    });
                    !grounded || on_plate
                })
        })
        .collect()
}

/// Least squares of `z~(t) + g t²/2 = c0 + v0 t + k I(t)` over the longest measured run, `I = ∬ f_z`,
/// `m = 1/k`. Errors with `(got, needed)` samples when the run is shorter than 0.3 s.
fn estimate_mass(
    time: &[f64],
    kin: &[Vec3],
    force: &[Vec3],
    measured: &[bool],
) -> Result<(f64, MassSource), (usize, usize)> {
    let (lo, hi) = longest_run(measured);
    let n = hi - lo;
    let dt = if time.len() > 1 {
        time[1] - time[0]
    } else {
        1.0
    };
    let needed = (0.3 / dt).ceil() as usize;
    if n < needed.max(5) {
        return Err((n, needed.max(5)));
    }
    // Double integral of the vertical force by the trapezoid rule.
    let (mut v, mut i2) = (0.0, vec![0.0; n]);
    for j in 1..n {
        let (a, b) = (force[lo + j - 1][2], force[lo + j][2]);
        let v_new = v + 0.5 * (a + b) * dt;
        i2[j] = i2[j - 1] + 0.5 * (v + v_new) * dt;
        v = v_new;
    }
    let rows: Vec<([f64; 3], f64)> = (0..n)
        .map(|j| {
            let t = time[lo + j] - time[lo];
            ([1.0, t, i2[j]], kin[lo + j][2] + 0.5 * GRAVITY * t * t)
        })
        .collect();
    let a = nalgebra::DMatrix::from_fn(n, 3, |r, c| rows[r].0[c]);
    let b = nalgebra::DVector::from_fn(n, |r, _| rows[r].1);
    let x = a
        .clone()
        .svd(true, true)
        .solve(&b, 1e-14)
        .map_err(|_| (n, needed))?;
    let residual = super::rms((&a * &x - &b).iter().copied());
    Ok((
        1.0 / x[2],
        MassSource::Estimated {
            residual,
            frames: n,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_projection_recovers_the_com_off_the_axis_direction() {
        // A CoM at c with zero angular momentum rate: nu = c x f. The projection of any point of the
        // line c + s f onto the axis is that point; a point off the axis lands on the axis.
        let c = [0.3, -0.1, 0.9];
        let f = [40.0, -15.0, 700.0];
        let nu = cross(c, f);
        let p = central_axis_projection(f, nu, add(c, scale(f, 1e-4)), 100.0);
        assert!(norm(sub(p, add(c, scale(f, 1e-4)))) < 1e-12);
        let q = central_axis_projection(f, nu, add(c, [0.05, 0.02, 0.0]), 100.0);
        // q - c is along f.
        let d = sub(q, c);
        assert!(norm(cross(d, f)) < 1e-9 * norm(f), "{d:?}");
        // Under the threshold: the kinematic CoM itself.
        assert_eq!(central_axis_projection(scale(f, 0.1), nu, c, 100.0), c);
    }

    #[test]
    fn mass_is_recovered_from_a_consistent_vertical_motion() {
        // z(t) = 0.9 + 0.03 sin(2π 1.8 t): f_z = m (z_ddot + g).
        let m = 68.0;
        let rate = 200.0;
        let time: Vec<f64> = (0..200).map(|k| k as f64 / rate).collect();
        let w = 2.0 * std::f64::consts::PI * 1.8;
        let kin: Vec<Vec3> = time
            .iter()
            .map(|t| [0.0, 0.0, 0.9 + 0.03 * (w * t).sin()])
            .collect();
        let force: Vec<Vec3> = time
            .iter()
            .map(|t| [0.0, 0.0, m * (-0.03 * w * w * (w * t).sin() + GRAVITY)])
            .collect();
        let (est, src) = estimate_mass(&time, &kin, &force, &[true; 200]).unwrap();
        // Trapezoid double integration at 200 Hz: relative error O((w dt)²) ~ 1e-3.
        assert!((est - m).abs() < 0.05 * 1.0, "{est}");
        assert!(matches!(src, MassSource::Estimated { frames: 200, .. }));
        assert_eq!(
            estimate_mass(&time, &kin, &force, &[false; 200])
                .unwrap_err()
                .0,
            0
        );
    }

    #[test]
    fn longest_run_and_frame() {
        assert_eq!(
            longest_run(&[true, false, true, true, true, false, true]),
            (2, 5)
        );
        assert_eq!(longest_run(&[false, false]), (0, 0));
        let f = Frame::new([0.0, 0.0, 2.0], [-1.0, 0.0, 0.3]);
        assert_eq!(f.apply([-2.0, 0.0, 0.0]), [2.0, 0.0, 0.0]);
        assert!(norm(sub(f.axes[1], [0.0, -1.0, 0.0])) < 1e-12);
    }
}
