//! Human locomotion from motion capture (thesis chapters 2 and 3): C3D recordings with force plates,
//! centre-of-mass (CoM) estimation by complementary filtering with a Kalman baseline, the curtate-cycloid
//! model of the CoM path and the gait segmentation it embeds.
//!
//! The pipeline, one submodule per concept:
//! - [`recording`]: a C3D file read with `c3dio` (markers in metres, analog channels, events, rates)
//!   and [`plates`]: the force-plate outputs of types 2, 3 and 4 computed from the analog channels
//!   (type 4 with its `FORCE_PLATFORM:CAL_MATRIX`, which [`raw_params`] reads from the file because
//!   `c3dio` drops it), unloaded offsets removed, centre of pressure (CoP) per plate;
//! - [`anthropometry`]: the kinematic CoM `c~` from a De Leva segmental model (the project's table,
//!   [`crate::model::SEGMENT_TABLE`]) or, for marker sets without the upper body, a pelvis fall-back;
//! - [`signals`]: the three input signals of §2.4.1 in a frame with `z` up and `x` forward: `c~`, the
//!   CoM acceleration `f_c / m + g` from the plates and the projection `c~_p` of `c~` on the central
//!   axis of the contact wrench (eq. 2.12), the mass estimated from the plates, the stretch of the trial
//!   where the whole support is on the plates;
//! - [`complementary`]: the filter of eqs. 2.24-2.27 (online and offline), [`kalman`] the baseline of
//!   eqs. 2.28-2.31;
//! - [`simulate`]: ground truth from stride's own locomotion solutions with the error models of §2.5;
//! - [`cycloid`]: the curtate cycloid of eqs. 3.1-3.2 fitted by Levenberg-Marquardt (shared `r` and
//!   separate `r_x`, `r_z`), and [`segmentation`]: double support predicted from the `z0` crossings
//!   against the plate contact events (§3.3.3);
//! - [`analysis`]: the whole chain on one recording, as `stride com` and `stride gait` run it.
//!
//! Units: metres, seconds, newtons, newton-metres; moments are about the lab origin. The library
//! never prints or writes files: the CLI does, from the values returned here.

#[cfg(test)]
mod alloc_tests;
pub mod analysis;
pub mod anthropometry;
pub mod complementary;
pub mod cycloid;
pub mod kalman;
pub mod plates;
pub mod raw_params;
pub mod recording;
pub mod segmentation;
pub mod signals;
pub mod simulate;

pub use analysis::{ComAnalysis, ComSettings, CopCheck, GaitAnalysis};
pub use anthropometry::{ComModel, GapSettings, KinematicCom};
pub use complementary::{ComplementaryFilter, FilterSettings};
pub use cycloid::{CycloidFit, CycloidForm, CycloidParams, FitSettings};
pub use kalman::{KalmanFilter, KalmanSettings};
pub use plates::{ForcePlate, PlateKind, PlateSeries};
pub use recording::{Markers, ReadSettings, Recording};
pub use segmentation::{ContactEvent, EventKind, SegmentationRow};
pub use signals::{ComSignals, SignalSettings};
pub use simulate::{ErrorModel, ErrorStats, GroundTruth, Measurements, Validation};

use std::path::PathBuf;

/// A 3-vector (x, y, z).
pub type Vec3 = [f64; 3];

/// Errors of the gait layer: bad input, named by file, field and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GaitError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// The path.
        file: PathBuf,
        /// The system's message.
        message: String,
    },
    /// `c3dio` rejected the file.
    #[error("{file}: not a readable C3D file: {message}")]
    C3d {
        /// The path.
        file: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A parameter has a value the analysis cannot use.
    #[error("{file}: parameter {field} = {value}: {reason}")]
    InvalidParameter {
        /// The path.
        file: PathBuf,
        /// `GROUP:NAME` of the parameter.
        field: String,
        /// The value found.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// The recording has no force plate (or none of a supported type).
    #[error("{file}: no usable force plate ({reason})")]
    NoForcePlates {
        /// The path.
        file: PathBuf,
        /// Why.
        reason: String,
    },
    /// No plate is ever loaded.
    #[error(
        "{file}: no force plate carries a load (largest vertical force {max_force:.1} N, threshold {threshold:.1} N)"
    )]
    Unloaded {
        /// The path.
        file: PathBuf,
        /// The largest vertical force of any plate (N).
        max_force: f64,
        /// The contact threshold (N).
        threshold: f64,
    },
    /// The markers cannot give a CoM.
    #[error("{file}: marker set too small for a CoM: {reason}")]
    TooFewMarkers {
        /// The path.
        file: PathBuf,
        /// Which markers are missing.
        reason: String,
    },
    /// A marker needed by the CoM model is missing for too long.
    #[error(
        "{file}: marker {marker} is missing for {seconds:.3} s from t = {start:.3} s (longest gap filled: {max_gap:.3} s)"
    )]
    MarkerGap {
        /// The path.
        file: PathBuf,
        /// Marker label.
        marker: String,
        /// Gap start (s from the first frame).
        start: f64,
        /// Gap length (s).
        seconds: f64,
        /// The longest gap the analysis fills.
        max_gap: f64,
    },
    /// Too little data for the requested step.
    #[error("{what}: {got} samples, at least {needed} needed")]
    TooShort {
        /// What was being computed.
        what: String,
        /// Samples available.
        got: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A setting out of range.
    #[error("setting {field} = {value}: {reason}")]
    InvalidSetting {
        /// Field name.
        field: String,
        /// Its value.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// Inputs of different lengths.
    #[error("{what}: expected {expected} samples, got {got}")]
    LengthMismatch {
        /// Which input.
        what: String,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A simulation input (locomotion solution) that cannot be used.
    #[error("simulation: {0}")]
    Simulation(String),
}

/// `a - b`.
#[inline]
/// The checks both CoM filters make of their inputs: the three signals and the output of one length
/// `n >= 2`; returns `n`.
pub(crate) fn check_filter_inputs(
    filter: &str,
    kinematic: usize,
    acceleration: usize,
    projection: usize,
    output: usize,
) -> Result<usize, GaitError> {
    let n = kinematic;
    for (what, len) in [
        ("acceleration", acceleration),
        ("projection", projection),
        ("output", output),
    ] {
        if len != n {
            return Err(GaitError::LengthMismatch {
                what: what.into(),
                expected: n,
                got: len,
            });
        }
    }
    if n < 2 {
        return Err(GaitError::TooShort {
            what: filter.into(),
            got: n,
            needed: 2,
        });
    }
    Ok(n)
}

pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a + b`.
#[inline]
pub(crate) fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `s a`.
#[inline]
pub(crate) fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a · b`.
#[inline]
pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|a|`.
#[inline]
pub(crate) fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// `a x b`.
#[inline]
pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a + s (b - a)`.
#[inline]
pub(crate) fn lerp(a: Vec3, b: Vec3, s: f64) -> Vec3 {
    add(a, scale(sub(b, a), s))
}

/// Root mean square of a series.
pub(crate) fn rms(v: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}
