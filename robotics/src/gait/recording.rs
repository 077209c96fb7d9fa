//! A C3D recording read with `c3dio`: markers (metres, gaps as `None`), analog channels, rates and the
//! force plates with their outputs (see [`super::plates`]).
//!
//! Missing markers are those stored at exactly (0, 0, 0) (how many systems write a gap), with a
//! negative residual (the C3D flag for an invalid point), or not finite.
//!
//! The lab's vertical is the normal of the plate surfaces, oriented so that the markers are above the
//! plates; without plates it is the lab's `Z`.

use std::path::{Path, PathBuf};

use c3dio::{C3d, ForcePlatformType};

use super::plates::{ForcePlate, PlateKind, PlateSeries};
use super::raw_params::read_parameter;
use super::{GaitError, Vec3, dot, scale, sub};

/// Marker trajectories.
#[derive(Debug, Clone, PartialEq)]
pub struct Markers {
    /// Labels as stored.
    pub labels: Vec<String>,
    /// Frame rate (Hz).
    pub rate: f64,
    /// `positions[marker][frame]` in metres, lab frame; `None` where the marker is missing.
    pub positions: Vec<Vec<Option<Vec3>>>,
}

impl Markers {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.positions.first().map_or(0, |p| p.len())
    }

    /// Index of the first marker whose label matches one of `names` (case, punctuation and a
    /// `subject:` prefix ignored), trying the names in order.
    pub fn find(&self, names: &[&str]) -> Option<usize> {
        let keys: Vec<String> = self.labels.iter().map(|l| label_key(l)).collect();
        names.iter().find_map(|n| {
            let k = label_key(n);
            keys.iter().position(|l| *l == k)
        })
    }

    /// Fraction of frames where marker `i` is present.
    pub fn coverage(&self, i: usize) -> f64 {
        let p = &self.positions[i];
        p.iter().filter(|v| v.is_some()).count() as f64 / p.len().max(1) as f64
    }
}

/// A label reduced for matching: upper case, alphanumerics only, without a `subject:` prefix.
pub(crate) fn label_key(label: &str) -> String {
    let l = label.rsplit(':').next().unwrap_or(label);
    l.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_uppercase())
        .collect()
}

/// Settings of the reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadSettings {
    /// Vertical force above which a plate is in contact (N).
    pub contact_threshold: f64,
}

impl Default for ReadSettings {
    fn default() -> Self {
        ReadSettings {
            contact_threshold: 20.0,
        }
    }
}

/// A recording: markers, plates and their outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The file it was read from.
    pub file: PathBuf,
    /// Marker trajectories.
    pub markers: Markers,
    /// Analog rate (Hz).
    pub analog_rate: f64,
    /// Analog samples per marker frame.
    pub analog_per_frame: usize,
    /// The plates this module computes (types 2, 3, 4), in file order.
    pub plates: Vec<ForcePlate>,
    /// Their outputs at the analog rate.
    pub plate_series: Vec<PlateSeries>,
    /// Plates of other types, skipped: `(index, type number)`.
    pub skipped_plates: Vec<(usize, u8)>,
    /// Unit vector of the lab's vertical (up).
    pub up: Vec3,
    /// The contact threshold used (N).
    pub contact_threshold: f64,
}

impl Recording {
    /// Reads a C3D file with the default settings.
    ///
    /// # Errors
    /// See [`Recording::from_c3d_bytes`]; [`GaitError::Io`] if the file cannot be read.
    pub fn from_c3d_file(path: impl AsRef<Path>) -> Result<Self, GaitError> {
        Self::read(path, &ReadSettings::default())
    }

    /// Reads a C3D file.
    ///
    /// # Errors
    /// See [`Recording::from_c3d_bytes`]; [`GaitError::Io`] if the file cannot be read.
    pub fn read(path: impl AsRef<Path>, settings: &ReadSettings) -> Result<Self, GaitError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| GaitError::Io {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_c3d_bytes(&bytes, path, settings)
    }

    /// Parses the bytes of a C3D file (`file` names it in errors).
    ///
    /// # Errors
    /// [`GaitError::C3d`] if `c3dio` rejects it; [`GaitError::InvalidParameter`] for units, rates,
    /// plate channels or calibration matrices that cannot be used (naming the parameter and value);
    /// [`GaitError::LengthMismatch`] if the analog data do not cover the frames.
    pub fn from_c3d_bytes(
        bytes: &[u8],
        file: &Path,
        settings: &ReadSettings,
    ) -> Result<Self, GaitError> {
        let c3d = C3d::from_bytes(bytes).map_err(|e| GaitError::C3d {
            file: file.to_path_buf(),
            message: format!("{e:?}"),
        })?;
        let bad = |field: &str, value: String, reason: &str| GaitError::InvalidParameter {
            file: file.to_path_buf(),
            field: field.into(),
            value,
            reason: reason.into(),
        };
        let units: String = c3d
            .points
            .units
            .iter()
            .collect::<String>()
            .trim()
            .to_ascii_lowercase();
        let unit = match units.as_str() {
            "mm" => 1e-3,
            "cm" => 1e-2,
            "m" => 1.0,
            _ => {
                return Err(bad(
                    "POINT:UNITS",
                    format!("{units:?}"),
                    "expected mm, cm or m",
                ));
            }
        };
        let rate = f64::from(c3d.points.frame_rate);
        if !(rate.is_finite() && rate > 0.0) {
            return Err(bad("POINT:RATE", rate.to_string(), "must be positive"));
        }
        let (frames, nmark) = c3d.points.size();
        let labels: Vec<String> = (0..nmark)
            .map(|i| {
                c3d.points
                    .labels
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("M{i}"))
            })
            .map(|l| l.trim().to_string())
            .collect();
        let positions = (0..nmark)
            .map(|m| {
                (0..frames)
                    .map(|f| {
                        let p = &c3d.points.points[(f, m)];
                        let v = [
                            f64::from(p.point[0]),
                            f64::from(p.point[1]),
                            f64::from(p.point[2]),
                        ];
                        let gap =
                            v == [0.0; 3] || p.residual < 0.0 || v.iter().any(|x| !x.is_finite());
                        (!gap).then(|| scale(v, unit))
                    })
                    .collect()
            })
            .collect();
        let markers = Markers {
            labels,
            rate,
            positions,
        };

        // Analog data and its rate.
        let per_frame = usize::from(c3d.analog.samples_per_channel_per_frame);
        let analog_rate = f64::from(c3d.analog.rate);
        let (rows, cols) = c3d.analog.size();
        let analog: Vec<Vec<f64>> = (0..rows)
            .map(|r| c3d.analog.iter_row(r).copied().collect())
            .collect();
        if cols > 0 {
            if per_frame == 0 {
                return Err(bad(
                    "header analog samples per frame",
                    "0".into(),
                    "analog data need at least one sample per frame",
                ));
            }
            if (analog_rate - rate * per_frame as f64).abs() > 1e-3 * analog_rate.max(1.0) {
                return Err(bad(
                    "ANALOG:RATE",
                    format!("{analog_rate} Hz"),
                    &format!(
                        "must be POINT:RATE ({rate} Hz) x {per_frame} analog samples per frame = {} Hz",
                        rate * per_frame as f64
                    ),
                ));
            }
            if rows != frames * per_frame {
                return Err(GaitError::LengthMismatch {
                    what: format!(
                        "{}: analog samples ({per_frame} per frame, {frames} frames)",
                        file.display()
                    ),
                    expected: frames * per_frame,
                    got: rows,
                });
            }
        }

        // Plates.
        let length_of = |v: &[f32; 3]| {
            [
                f64::from(v[0]) * unit,
                f64::from(v[1]) * unit,
                f64::from(v[2]) * unit,
            ]
        };
        let cal = read_parameter(bytes, "FORCE_PLATFORM", "CAL_MATRIX");
        let mut plates = Vec::new();
        let mut skipped = Vec::new();
        for (i, fp) in c3d.forces.iter().enumerate() {
            let kind = match fp.plate_type {
                ForcePlatformType::Type2 => PlateKind::Type2,
                ForcePlatformType::Type3 => PlateKind::Type3,
                ForcePlatformType::Type4 => PlateKind::Type4,
                ForcePlatformType::Type1 => {
                    skipped.push((i, 1));
                    continue;
                }
            };
            let nch = if kind == PlateKind::Type3 { 8 } else { 6 };
            if let Some(j) = fp.channels[..nch].iter().position(|&c| c == 0) {
                return Err(bad(
                    "FORCE_PLATFORM:CHANNEL",
                    format!("0 at channel {} of plate {}", j + 1, i + 1),
                    &format!(
                        "a type-{} plate needs {nch} analog channels",
                        if kind == PlateKind::Type3 {
                            3
                        } else if kind == PlateKind::Type2 {
                            2
                        } else {
                            4
                        }
                    ),
                ));
            }
            let channels: Vec<usize> = fp.channels[..nch]
                .iter()
                .map(|&c| usize::from(c) - 1)
                .collect();
            let calibration = if kind == PlateKind::Type4 {
                let p = cal.as_ref().ok_or_else(|| {
                    bad(
                        "FORCE_PLATFORM:CAL_MATRIX",
                        "absent".into(),
                        &format!("plate {} is of type 4", i + 1),
                    )
                })?;
                if p.dimensions.len() < 2
                    || p.dimensions[0] != 6
                    || p.dimensions[1] != 6
                    || p.values.len() < 36 * (i + 1)
                {
                    return Err(bad(
                        "FORCE_PLATFORM:CAL_MATRIX",
                        format!("dimensions {:?}", p.dimensions),
                        &format!("expected (6, 6, n) with a matrix for plate {}", i + 1),
                    ));
                }
                let mut c = [[0.0; 6]; 6];
                for (r, row) in c.iter_mut().enumerate() {
                    for (k, v) in row.iter_mut().enumerate() {
                        *v = p.values[36 * i + r + 6 * k];
                    }
                }
                if c.iter().flatten().all(|v| *v == 0.0) {
                    return Err(bad(
                        "FORCE_PLATFORM:CAL_MATRIX",
                        "all zeros".into(),
                        &format!("plate {} is of type 4", i + 1),
                    ));
                }
                Some(c)
            } else {
                None
            };
            let moment_unit = c3d
                .analog
                .units
                .get(channels[3])
                .map(|u| u.trim().to_ascii_lowercase())
                .unwrap_or_default();
            let moment_scale = match moment_unit.replace(['.', ' ', '*'], "").as_str() {
                "nmm" => 1e-3,
                "nm" => 1.0,
                _ => unit,
            };
            let corners = [
                length_of(&fp.corners[0]),
                length_of(&fp.corners[1]),
                length_of(&fp.corners[2]),
                length_of(&fp.corners[3]),
            ];
            plates.push(ForcePlate {
                index: i,
                kind,
                corners,
                origin: length_of(&fp.origin),
                channels,
                calibration,
                moment_scale,
            });
        }

        // The vertical: the plates' normal, pointing to the markers.
        let mut up = [0.0, 0.0, 1.0];
        if let Some(p) = plates.first() {
            up = p.axes()[2];
            let (mut s, mut n) = ([0.0; 3], 0usize);
            for m in &markers.positions {
                for v in m.iter().flatten() {
                    s = super::add(s, *v);
                    n += 1;
                }
            }
            if n > 0 && dot(sub(scale(s, 1.0 / n as f64), p.centre()), up) < 0.0 {
                up = scale(up, -1.0);
            }
        }
        let [z0, z1] = c3d.forces.zero;
        let zero = (z0 >= 1 && z1 >= z0).then(|| {
            (
                (usize::from(z0) - 1) * per_frame,
                usize::from(z1) * per_frame,
            )
        });
        let plate_series = plates
            .iter()
            .map(|p| {
                p.series(
                    file,
                    &analog,
                    analog_rate,
                    up,
                    settings.contact_threshold,
                    zero,
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Recording {
            file: file.to_path_buf(),
            markers,
            analog_rate,
            analog_per_frame: per_frame,
            plates,
            plate_series,
            skipped_plates: skipped,
            up,
            contact_threshold: settings.contact_threshold,
        })
    }

    /// Duration of the marker data (s).
    pub fn duration(&self) -> f64 {
        self.markers.frames() as f64 / self.markers.rate
    }
}
