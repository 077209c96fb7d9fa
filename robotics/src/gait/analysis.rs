//! The whole chain on one recording, as `stride com` and `stride gait` run it: kinematic CoM, signals,
//! complementary and Kalman filters, the check of each plate's centre of pressure against the feet,
//! then (gait) the cycloid fits and the segmentation table.

use super::anthropometry::{ComModel, GapSettings, KinematicCom, feet, kinematic_com};
use super::complementary::{ComplementaryFilter, FilterSettings};
use super::cycloid::{CycloidFit, CycloidForm, FitSettings, fit, fit_steps};
use super::kalman::{KalmanFilter, KalmanSettings};
use super::recording::Recording;
use super::segmentation::{ContactEvent, SegmentationRow, contact_events, segment};
use super::signals::{ComSignals, SignalSettings};
use super::simulate::{ErrorStats, error_stats};
use super::{GaitError, Vec3, dot, norm, sub};

/// Settings of the CoM estimation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ComSettings {
    /// Gap filling of the markers.
    pub gaps: GapSettings,
    /// Signal construction (mass, projection threshold).
    pub signals: SignalSettings,
    /// The complementary filter.
    pub filter: FilterSettings,
    /// The Kalman baseline (`None`: [`KalmanSettings::for_mass`] of the mass used).
    pub kalman: Option<KalmanSettings>,
}

/// How well a plate's centre of pressure sits under a foot.
#[derive(Debug, Clone, PartialEq)]
pub struct CopCheck {
    /// Plate index.
    pub plate: usize,
    /// Samples checked (vertical force over 100 N, heel and toe markers present).
    pub samples: usize,
    /// Fraction of them whose CoP lies under the nearest foot: between 5 cm behind the heel marker and
    /// 5 cm beyond the toe marker along the foot, within 8 cm of the heel-toe line.
    pub inside: f64,
    /// Median distance of the CoP from the heel-toe segment (m, horizontal).
    pub median_distance: f64,
    /// The foot the plate carried most (`'R'`, `'L'`), if any sample was checked.
    pub foot: Option<char>,
}

/// Position `s` along the heel-toe segment (0 at the heel) and distance from its line, horizontal.
fn along_foot(p: Vec3, heel: Vec3, toe: Vec3, up: Vec3) -> (f64, f64, f64) {
    let flat = |v: Vec3| sub(v, super::scale(up, dot(v, up)));
    let (h, t, q) = (flat(heel), flat(toe), flat(p));
    let axis = sub(t, h);
    let len = norm(axis).max(1e-9);
    let u = super::scale(axis, 1.0 / len);
    let d = sub(q, h);
    let s = dot(d, u);
    let lateral = norm(sub(d, super::scale(u, s)));
    (s, lateral, len)
}

/// Checks every plate's CoP against the foot markers.
pub fn cop_checks(rec: &Recording) -> Vec<CopCheck> {
    let fs = feet(&rec.markers);
    let per = rec.analog_per_frame.max(1);
    rec.plate_series
        .iter()
        .enumerate()
        .map(|(p, s)| {
            let (mut n, mut inside, mut dists, mut votes) =
                (0usize, 0usize, Vec::new(), [0usize; 2]);
            for (j, cop) in s.cop.iter().enumerate() {
                let Some(cop) = cop else { continue };
                if dot(s.force[j], rec.up) < 100.0 {
                    continue;
                }
                let k = ((j as f64 / per as f64).round() as usize)
                    .min(rec.markers.frames().saturating_sub(1));
                // The nearest foot.
                let best = fs
                    .iter()
                    .enumerate()
                    .filter_map(|(i, f)| {
                        let (h, t) = f.heel_toe(&rec.markers, k)?;
                        let (s, lat, len) = along_foot(*cop, h, t, rec.up);
                        let dist = if s < 0.0 {
                            s.hypot(lat)
                        } else if s > len {
                            (s - len).hypot(lat)
                        } else {
                            lat
                        };
                        Some((i, s, lat, len, dist))
                    })
                    .min_by(|a, b| a.4.total_cmp(&b.4));
                let Some((i, s, lat, len, dist)) = best else {
                    continue;
                };
                n += 1;
                votes[i.min(1)] += 1;
                dists.push(dist);
                if s >= -0.05 && s <= len + 0.05 && lat <= 0.08 {
                    inside += 1;
                }
            }
            dists.sort_by(f64::total_cmp);
            CopCheck {
                plate: p,
                samples: n,
                inside: if n > 0 { inside as f64 / n as f64 } else { 0.0 },
                median_distance: dists.get(dists.len() / 2).copied().unwrap_or(f64::NAN),
                foot: (n > 0).then(|| {
                    fs[if votes[1] > votes[0] {
                        1.min(fs.len() - 1)
                    } else {
                        0
                    }]
                    .side
                }),
            }
        })
        .collect()
}

/// The CoM estimation of one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ComAnalysis {
    /// The kinematic CoM (lab frame, every frame).
    pub kinematic: KinematicCom,
    /// The three signals and the plates' totals (analysis frame).
    pub signals: ComSignals,
    /// The complementary filter's estimate (analysis frame).
    pub fused: Vec<Vec3>,
    /// Contributions `[H1 c~, H2 c_ddot~, H3 c~_p]` to `fused`.
    pub contributions: [Vec<Vec3>; 3],
    /// The Kalman filter's estimate.
    pub kalman: Vec<Vec3>,
    /// `fused - kinematic` over the measured samples.
    pub fused_minus_kinematic: ErrorStats,
    /// Mean of `fused - kinematic` over the measured samples, per axis (m).
    pub mean_offset: Vec3,
    /// The plates' centre of pressure against the feet.
    pub cop: Vec<CopCheck>,
}

impl ComAnalysis {
    /// The CoM model used.
    pub fn model(&self) -> ComModel {
        self.kinematic.model
    }

    /// Runs the chain.
    ///
    /// # Errors
    /// Every error of [`kinematic_com`], [`ComSignals::from_recording`] and the filters' constructors.
    pub fn run(rec: &Recording, settings: &ComSettings) -> Result<Self, GaitError> {
        let kinematic = kinematic_com(&rec.markers, &rec.file, &settings.gaps)?;
        let signals = ComSignals::from_recording(rec, &kinematic, &settings.signals)?;
        let cf = ComplementaryFilter::new(settings.filter, signals.rate)?;
        let fused = cf.filter(
            &signals.kinematic,
            &signals.acceleration,
            &signals.projection,
        )?;
        let contributions = cf.contributions(
            &signals.kinematic,
            &signals.acceleration,
            &signals.projection,
        )?;
        let ks = settings
            .kalman
            .unwrap_or_else(|| KalmanSettings::for_mass(signals.mass));
        let kalman = KalmanFilter::new(ks, signals.rate)?.filter(
            &signals.kinematic,
            &signals.acceleration,
            &signals.projection,
        )?;
        let pick = |v: &[Vec3]| -> Vec<Vec3> {
            v.iter()
                .zip(&signals.measured)
                .filter(|(_, m)| **m)
                .map(|(x, _)| *x)
                .collect()
        };
        let (fm, km) = (pick(&fused), pick(&signals.kinematic));
        let fused_minus_kinematic = error_stats(&fm, &km, 0..fm.len());
        let mut mean_offset = [0.0; 3];
        for (f, k) in fm.iter().zip(&km) {
            for a in 0..3 {
                mean_offset[a] += (f[a] - k[a]) / fm.len().max(1) as f64;
            }
        }
        Ok(ComAnalysis {
            kinematic,
            signals,
            fused,
            contributions,
            kalman,
            fused_minus_kinematic,
            mean_offset,
            cop: cop_checks(rec),
        })
    }
}

/// The gait analysis: the CoM, both cycloid fits over the trial and per step, the plate events and the
/// segmentation table of each fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitAnalysis {
    /// The CoM estimation it builds on.
    pub com: ComAnalysis,
    /// Fits over the whole analysed span: shared `r`, then separate `r_x`, `r_z`.
    pub trial: [CycloidFit; 2],
    /// Fits per wheel turn, for both forms.
    pub steps: [Vec<CycloidFit>; 2],
    /// The plates' contact events.
    pub events: Vec<ContactEvent>,
    /// Segmentation against each trial fit.
    pub segmentation: [Vec<SegmentationRow>; 2],
}

impl GaitAnalysis {
    /// Runs the CoM estimation, then fits the fused CoM's forward and vertical coordinates.
    ///
    /// # Errors
    /// Those of [`ComAnalysis::run`] and of the fits.
    pub fn run(
        rec: &Recording,
        settings: &ComSettings,
        fit_settings: &FitSettings,
    ) -> Result<Self, GaitError> {
        let com = ComAnalysis::run(rec, settings)?;
        let t = &com.signals.time;
        let x: Vec<f64> = com.fused.iter().map(|c| c[0]).collect();
        let z: Vec<f64> = com.fused.iter().map(|c| c[2]).collect();
        let shared = fit(t, &x, &z, CycloidForm::Shared, None, fit_settings)?;
        let separate = fit(t, &x, &z, CycloidForm::Separate, None, fit_settings)?;
        let steps = [
            fit_steps(t, &x, &z, &shared, fit_settings)?,
            fit_steps(t, &x, &z, &separate, fit_settings)?,
        ];
        let events = contact_events(&rec.plate_series, rec.up, rec.contact_threshold);
        let span = (t[0], t[t.len() - 1]);
        let segmentation = [
            segment(&events, &shared.params, span),
            segment(&events, &separate.params, span),
        ];
        Ok(GaitAnalysis {
            com,
            trial: [shared, separate],
            steps,
            events,
            segmentation,
        })
    }
}
