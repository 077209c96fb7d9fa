//! Force plates: geometry from the `FORCE_PLATFORM` parameters and outputs computed from the analog
//! channels, for the C3D plate types 2, 3 and 4.
//!
//! Each type gives a wrench in the plate frame (axes from the corners: `X = c1 - c2`, `Y = c1 - c4`,
//! `Z = X x Y`, the C3D corner numbering):
//! - type 2: the six channels are `(Fx, Fy, Fz, Mx, My, Mz)` at the transducer origin;
//! - type 4: the same after the 6 x 6 calibration matrix (`outputs = C · channels`, `C(i, j)` stored at
//!   `i + 6 j`, first index fastest as every C3D array);
//! - type 3 (Kistler, 8 channels `fx12, fx34, fy14, fy23, fz1..fz4`): Kistler's formulas with the
//!   sensor offsets `a`, `b` and the depth `az0` of the sensor plane below the top surface.
//!
//! For types 2 and 4, `FORCE_PLATFORM:ORIGIN` is the surface centre seen from the transducer origin;
//! for type 3 it holds `(a, b, az0)`. Kistler's `a` and `b` are distances (positive by definition)
//! and the surface lies above the sensors, so this module takes `(|a|, |b|, -|az0|)`: files that store
//! the origin with a positive `z` (the Qualisys files given) then keep their centre of pressure under
//! the foot, where reading the whole triple as sign-flipped mirrors it by up to `2 a` and `2 b`
//! (0.24 m and 0.4 m). [`type3_wrench`] is public so that claim can be tested against the markers.
//!
//! The unloaded offset of every output is removed (see [`OffsetSource`]). The sign of the outputs is
//! set so that the force is the ground reaction on the body (upwards when loaded): plates that report
//! the action on the plate are flipped, and [`PlateSeries::flipped`] says so.

use super::{GaitError, Vec3, add, cross, dot, norm, scale, sub};
use std::path::Path;

/// The plate types this module computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlateKind {
    /// Six channels: forces and moments at the transducer origin.
    Type2,
    /// Eight channels of a four-sensor (Kistler) plate.
    Type3,
    /// Six channels through a calibration matrix.
    Type4,
}

/// One plate's geometry and channels.
#[derive(Debug, Clone, PartialEq)]
pub struct ForcePlate {
    /// Index in the file (0-based).
    pub index: usize,
    /// Type.
    pub kind: PlateKind,
    /// Corners in the lab frame (m), C3D order.
    pub corners: [Vec3; 4],
    /// `FORCE_PLATFORM:ORIGIN` as stored, in metres.
    pub origin: Vec3,
    /// Analog columns (0-based) of the plate's channels, 6 or 8.
    pub channels: Vec<usize>,
    /// Calibration matrix of a type-4 plate, row-major: `outputs[i] = Σ_j C[i][j] channels[j]`.
    pub calibration: Option<[[f64; 6]; 6]>,
    /// Scale from the file's moment unit to N·m (1e-3 for N·mm).
    pub moment_scale: f64,
}

/// Where the unloaded offset was measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffsetSource {
    /// The frames of `FORCE_PLATFORM:ZERO`.
    ZeroParameter,
    /// The first 0.1 s (the `ZERO` range was absent, empty or loaded).
    FirstSamples,
    /// The last 0.1 s.
    LastSamples,
    /// No unloaded stretch was found: the outputs are left as computed.
    None,
}

/// A plate's outputs over the trial, at the analog rate.
#[derive(Debug, Clone, PartialEq)]
pub struct PlateSeries {
    /// Sampling rate (Hz).
    pub rate: f64,
    /// Ground reaction force on the body, lab frame (N).
    pub force: Vec<Vec3>,
    /// Its moment about the lab origin (N·m).
    pub moment: Vec<Vec3>,
    /// Centre of pressure on the plate surface (lab frame, m), `None` while unloaded.
    pub cop: Vec<Option<Vec3>>,
    /// Where the offset was measured.
    pub offset_source: OffsetSource,
    /// The offset removed, plate frame `(F, M)` at the transducer (N, N·m).
    pub offset: [f64; 6],
    /// Whether the outputs were negated to give the reaction on the body.
    pub flipped: bool,
    /// Largest vertical force (N).
    pub max_vertical: f64,
}

impl ForcePlate {
    /// Unit axes of the plate frame in the lab (columns `X`, `Y`, `Z`).
    pub fn axes(&self) -> [Vec3; 3] {
        let c = &self.corners;
        let x = sub(c[0], c[1]);
        let y0 = sub(c[0], c[3]);
        let z = cross(x, y0);
        let y = cross(z, x);
        [
            scale(x, 1.0 / norm(x)),
            scale(y, 1.0 / norm(y)),
            scale(z, 1.0 / norm(z)),
        ]
    }

    /// Centre of the working surface (mean of the corners), lab frame.
    pub fn centre(&self) -> Vec3 {
        let c = &self.corners;
        scale(add(add(c[0], c[1]), add(c[2], c[3])), 0.25)
    }

    /// Whether a lab point's projection on the plate surface lies within the plate grown by `margin`.
    pub fn contains(&self, p: Vec3, margin: f64) -> bool {
        let [ax, ay, _] = self.axes();
        let d = sub(p, self.centre());
        let (hx, hy) = self.half_size();
        dot(d, ax).abs() <= hx + margin && dot(d, ay).abs() <= hy + margin
    }

    /// Half lengths along the plate's X and Y axes (m).
    pub fn half_size(&self) -> (f64, f64) {
        let [ax, ay, _] = self.axes();
        let ctr = self.centre();
        let mut hx: f64 = 0.0;
        let mut hy: f64 = 0.0;
        for c in &self.corners {
            hx = hx.max(dot(sub(*c, ctr), ax).abs());
            hy = hy.max(dot(sub(*c, ctr), ay).abs());
        }
        (hx, hy)
    }

    /// The plate-frame wrench `(F, M)` at the transducer origin from one sample of its channels
    /// (file units: N and the file's moment unit; type 3 moments in N·m).
    fn transducer_wrench(&self, ch: &[f64]) -> [f64; 6] {
        match self.kind {
            PlateKind::Type2 => [ch[0], ch[1], ch[2], ch[3], ch[4], ch[5]],
            PlateKind::Type4 => {
                let c = self
                    .calibration
                    .as_ref()
                    .expect("type 4 has a calibration matrix");
                let mut w = [0.0; 6];
                for i in 0..6 {
                    w[i] = (0..6).map(|j| c[i][j] * ch[j]).sum();
                }
                w
            }
            PlateKind::Type3 => {
                let [a, b, _] = self.origin;
                // At the plate centre in the sensor plane; the depth is applied in `surface_wrench`.
                let (f, m) = type3_wrench(ch, a.abs(), b.abs(), 0.0);
                [f[0], f[1], f[2], m[0], m[1], m[2]]
            }
        }
    }

    /// The wrench moved from the transducer to the surface centre, plate frame, in N and N·m.
    fn surface_wrench(&self, w: [f64; 6]) -> (Vec3, Vec3) {
        let f = [w[0], w[1], w[2]];
        let (m, r) = match self.kind {
            PlateKind::Type3 => ([w[3], w[4], w[5]], [0.0, 0.0, -self.origin[2].abs()]),
            _ => (scale([w[3], w[4], w[5]], self.moment_scale), self.origin),
        };
        // The moment about the surface centre, which sits at `r` from the transducer origin.
        (f, sub(m, cross(r, f)))
    }

    /// Computes the outputs over the trial from the analog samples (`analog[k][column]`), with the
    /// lab's upward direction `up`, the contact threshold `threshold` (N) and the analog samples
    /// `zero` of the unloaded range.
    ///
    /// # Errors
    /// [`GaitError::InvalidParameter`] if a channel column is outside the analog data.
    pub fn series(
        &self,
        file: &Path,
        analog: &[Vec<f64>],
        rate: f64,
        up: Vec3,
        threshold: f64,
        zero: Option<(usize, usize)>,
    ) -> Result<PlateSeries, GaitError> {
        let ncol = analog.first().map_or(0, |r| r.len());
        if let Some(&c) = self.channels.iter().find(|&&c| c >= ncol) {
            return Err(GaitError::InvalidParameter {
                file: file.to_path_buf(),
                field: "FORCE_PLATFORM:CHANNEL".into(),
                value: format!("{} (plate {})", c + 1, self.index + 1),
                reason: format!("the file has {ncol} analog channels"),
            });
        }
        let mut ch = vec![0.0; self.channels.len()];
        let raw: Vec<[f64; 6]> = analog
            .iter()
            .map(|row| {
                for (v, &c) in ch.iter_mut().zip(&self.channels) {
                    *v = row[c];
                }
                self.transducer_wrench(&ch)
            })
            .collect();
        let (offset, offset_source) = unloaded_offset(&raw, rate, zero);
        let axes = self.axes();
        let to_lab = |v: Vec3| {
            add(
                add(scale(axes[0], v[0]), scale(axes[1], v[1])),
                scale(axes[2], v[2]),
            )
        };
        let centre = self.centre();
        let n = raw.len();
        let (mut force, mut moment, mut cop) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for w in &raw {
            let mut w0 = *w;
            for i in 0..6 {
                w0[i] -= offset[i];
            }
            let (f, m) = self.surface_wrench(w0);
            let (fl, ml) = (to_lab(f), to_lab(m));
            force.push(fl);
            moment.push(add(ml, cross(centre, fl)));
            // CoP on the surface (plate frame z = 0): M = p x F + Tz e_z.
            cop.push(
                (f[2].abs() > 1e-9).then(|| add(centre, to_lab([-m[1] / f[2], m[0] / f[2], 0.0]))),
            );
        }
        // The reaction on the body points up when loaded: decide the sign on the loaded samples.
        let mut vertical: Vec<f64> = force.iter().map(|f| dot(*f, up)).collect();
        let loaded: Vec<f64> = vertical
            .iter()
            .copied()
            .filter(|v| v.abs() > threshold)
            .collect();
        let flipped = !loaded.is_empty() && loaded.iter().sum::<f64>() < 0.0;
        if flipped {
            for (f, m) in force.iter_mut().zip(moment.iter_mut()) {
                *f = scale(*f, -1.0);
                *m = scale(*m, -1.0);
            }
            for v in &mut vertical {
                *v = -*v;
            }
        }
        for (c, v) in cop.iter_mut().zip(&vertical) {
            if *v <= threshold {
                *c = None;
            }
        }
        let max_vertical = vertical.iter().fold(0.0f64, |a, &b| a.max(b));
        Ok(PlateSeries {
            rate,
            force,
            moment,
            cop,
            offset_source,
            offset,
            flipped,
            max_vertical,
        })
    }
}

/// The offset of each output over an unloaded stretch: the `ZERO` range when it is quiet, else the
/// quieter of the first and last 0.1 s. A stretch is unloaded when its vertical force varies by less
/// than 20 N and its mean is under 5 % of the largest vertical force of the trial.
fn unloaded_offset(
    raw: &[[f64; 6]],
    rate: f64,
    zero: Option<(usize, usize)>,
) -> ([f64; 6], OffsetSource) {
    let n = raw.len();
    let peak = raw.iter().fold(0.0f64, |a, w| a.max(w[2].abs()));
    let quiet = |lo: usize, hi: usize| -> Option<[f64; 6]> {
        if hi <= lo || hi > n {
            return None;
        }
        let s = &raw[lo..hi];
        let mut mean = [0.0; 6];
        for w in s {
            for i in 0..6 {
                mean[i] += w[i] / s.len() as f64;
            }
        }
        let spread = s.iter().fold(0.0f64, |a, w| a.max((w[2] - mean[2]).abs()));
        (spread < 20.0 && mean[2].abs() < 0.05 * peak.max(1.0)).then_some(mean)
    };
    if let Some(m) = zero.and_then(|(lo, hi)| quiet(lo, hi)) {
        return (m, OffsetSource::ZeroParameter);
    }
    let w = ((0.1 * rate).round() as usize).clamp(1, n.max(1));
    let first = quiet(0, w);
    let last = quiet(n.saturating_sub(w), n);
    match (first, last) {
        (Some(a), Some(b)) if b[2].abs() < a[2].abs() => (b, OffsetSource::LastSamples),
        (Some(a), _) => (a, OffsetSource::FirstSamples),
        (None, Some(b)) => (b, OffsetSource::LastSamples),
        (None, None) => ([0.0; 6], OffsetSource::None),
    }
}

/// Kistler's formulas for a four-sensor plate: channels `(fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4)`,
/// sensor offsets `a` (along X) and `b` (along Y), top surface at depth `az0` (negative: above the
/// sensors in the plate's downward Z). Returns the force and the moment about the surface centre, plate
/// frame, in the channels' force unit times the length unit of `a`, `b`, `az0`.
pub fn type3_wrench(ch: &[f64], a: f64, b: f64, az0: f64) -> (Vec3, Vec3) {
    let (fx12, fx34, fy14, fy23) = (ch[0], ch[1], ch[2], ch[3]);
    let (fz1, fz2, fz3, fz4) = (ch[4], ch[5], ch[6], ch[7]);
    let f = [fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4];
    let mx = b * (fz1 + fz2 - fz3 - fz4);
    let my = a * (-fz1 + fz2 + fz3 - fz4);
    let mz = b * (-fx12 + fx34) + a * (fy14 - fy23);
    (f, [mx + f[1] * az0, my - f[0] * az0, mz])
}

/// Centre of pressure in the plate frame of a surface wrench `(F, M)`: `(-My / Fz, Mx / Fz)`.
pub fn cop_in_plate(f: Vec3, m: Vec3) -> Option<[f64; 2]> {
    (f[2].abs() > 1e-9).then(|| [-m[1] / f[2], m[0] / f[2]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate(kind: PlateKind) -> ForcePlate {
        // A 0.6 x 0.4 m plate centred at (1, 2, 0) whose X axis is the lab's -Y and Z points down
        // (corner 1 at +X +Y of the plate frame).
        let (cx, cy) = (1.0, 2.0);
        ForcePlate {
            index: 0,
            kind,
            corners: [
                [cx - 0.2, cy - 0.3, 0.0],
                [cx - 0.2, cy + 0.3, 0.0],
                [cx + 0.2, cy + 0.3, 0.0],
                [cx + 0.2, cy - 0.3, 0.0],
            ],
            origin: [0.0, 0.0, -0.04],
            channels: (0..if kind == PlateKind::Type3 { 8 } else { 6 }).collect(),
            calibration: (kind == PlateKind::Type4).then(|| {
                let mut c = [[0.0; 6]; 6];
                for (i, row) in c.iter_mut().enumerate() {
                    row[i] = 2.0;
                }
                c[3][4] = 0.5;
                c
            }),
            moment_scale: 1.0,
        }
    }

    /// Channels of a type-2 plate (transducer 0.04 m below the surface) for a foot pushing `push`
    /// (plate frame, N) at plate-frame point `p` of the surface, with a free moment `tz`.
    fn type2_channels(push: Vec3, p: [f64; 2], tz: f64) -> Vec<f64> {
        // Point of application relative to the transducer: the surface is 0.04 m above it, and Z
        // points down.
        let r = [p[0], p[1], -0.04];
        let m = add(cross(r, push), [0.0, 0.0, tz]);
        vec![push[0], push[1], push[2], m[0], m[1], m[2]]
    }

    #[test]
    fn type2_cop_and_reaction_in_the_lab() {
        let pl = plate(PlateKind::Type2);
        let [ax, ay, az] = pl.axes();
        // Plate frame: X = lab -Y, Y = lab -X, Z = lab -Z.
        assert!(norm(sub(ax, [0.0, -1.0, 0.0])) < 1e-12);
        assert!(norm(sub(ay, [-1.0, 0.0, 0.0])) < 1e-12);
        assert!(norm(sub(az, [0.0, 0.0, -1.0])) < 1e-12);
        // A 700 N push down (+Z plate) with a shear, at (0.1, -0.05) in the plate frame.
        let mut rows = vec![vec![0.0; 6]; 20];
        rows.extend(std::iter::repeat_n(
            type2_channels([30.0, -20.0, 700.0], [0.1, -0.05], 1.5),
            30,
        ));
        let s = pl
            .series(
                Path::new("t"),
                &rows,
                100.0,
                [0.0, 0.0, 1.0],
                20.0,
                Some((0, 10)),
            )
            .unwrap();
        assert!(s.flipped, "the channels give the action on the plate");
        assert_eq!(s.offset_source, OffsetSource::ZeroParameter);
        let k = 40;
        // The push in the lab is 30 (-Y) - 20 (-X) + 700 (-Z); the reaction is its opposite.
        let f = s.force[k];
        assert!(norm(sub(f, [-20.0, 30.0, 700.0])) < 1e-9, "{f:?}");
        // CoP: plate (0.1, -0.05) -> lab centre + 0.1 (-Y) - 0.05 (-X).
        let cop = s.cop[k].unwrap();
        assert!(
            norm(sub(cop, [1.0 + 0.05, 2.0 - 0.1, 0.0])) < 1e-9,
            "{cop:?}"
        );
        // The moment about the lab origin is that of the reaction at the CoP plus the free moment.
        let free = scale(az, -1.5);
        let expect = add(cross(cop, f), free);
        assert!(
            norm(sub(s.moment[k], expect)) < 1e-9,
            "{:?} vs {expect:?}",
            s.moment[k]
        );
        assert!(s.cop[5].is_none());
    }

    #[test]
    fn type4_applies_the_calibration_matrix() {
        let p4 = plate(PlateKind::Type4);
        let p2 = plate(PlateKind::Type2);
        let ch2 = type2_channels([10.0, 5.0, 600.0], [-0.12, 0.2], 0.0);
        // Invert the test matrix: diag 2 with C[3][4] = 0.5.
        let mut ch4 = ch2.iter().map(|v| v / 2.0).collect::<Vec<_>>();
        ch4[3] = (ch2[3] - 0.5 * ch4[4]) / 2.0;
        let a = p4
            .series(Path::new("t"), &[ch4], 100.0, [0.0, 0.0, 1.0], 20.0, None)
            .unwrap();
        let b = p2
            .series(Path::new("t"), &[ch2], 100.0, [0.0, 0.0, 1.0], 20.0, None)
            .unwrap();
        assert!(norm(sub(a.force[0], b.force[0])) < 1e-9);
        assert!(norm(sub(a.cop[0].unwrap(), b.cop[0].unwrap())) < 1e-9);
    }

    #[test]
    fn type3_sensor_formulas_match_a_point_load() {
        // Four sensors at (±a, ±b) in the sensor plane, surface 0.05 above (az0 = -0.05): a vertical
        // load F at (x, y) splits over the sensors by the lever rule; sensor 1 at (+a, +b), 2 at
        // (-a, +b), 3 at (-a, -b), 4 at (+a, -b) (Kistler numbering).
        let (a, b, fz) = (0.12, 0.2, 800.0);
        let (x, y) = (0.03, -0.07);
        let wx = [(1.0 + x / a) / 2.0, (1.0 - x / a) / 2.0];
        let wy = [(1.0 + y / b) / 2.0, (1.0 - y / b) / 2.0];
        let fz1 = fz * wx[0] * wy[0];
        let fz2 = fz * wx[1] * wy[0];
        let fz3 = fz * wx[1] * wy[1];
        let fz4 = fz * wx[0] * wy[1];
        let ch = [0.0, 0.0, 0.0, 0.0, fz1, fz2, fz3, fz4];
        let (f, m) = type3_wrench(&ch, a, b, -0.05);
        let cop = cop_in_plate(f, m).unwrap();
        assert!(
            (cop[0] - x).abs() < 1e-12 && (cop[1] - y).abs() < 1e-12,
            "{cop:?}"
        );
        // With a shear, the surface moment accounts for the depth: CoP stays at the load point.
        let ch = [40.0, 40.0, -10.0, -10.0, fz1, fz2, fz3, fz4];
        let (f, m) = type3_wrench(&ch, a, b, -0.05);
        // Shear applied at the surface, 0.05 above the sensor plane, adds -0.05 Fx to My at the sensors.
        let (_, m0) = type3_wrench(&ch, a, b, 0.0);
        assert!((m[1] - (m0[1] + 0.05 * f[0])).abs() < 1e-12);
    }

    #[test]
    fn a_positive_origin_z_of_a_type3_plate_is_read_as_a_depth() {
        let mut p = plate(PlateKind::Type3);
        p.origin = [0.12, 0.2, 0.048];
        let mut q = p.clone();
        q.origin = [0.12, 0.2, -0.048];
        let row = vec![30.0, 30.0, 5.0, 5.0, 200.0, 150.0, 180.0, 170.0];
        let a = p
            .series(
                Path::new("t"),
                std::slice::from_ref(&row),
                100.0,
                [0.0, 0.0, 1.0],
                20.0,
                None,
            )
            .unwrap();
        let b = q
            .series(Path::new("t"), &[row], 100.0, [0.0, 0.0, 1.0], 20.0, None)
            .unwrap();
        assert_eq!(a.cop[0], b.cop[0]);
        assert_eq!(a.moment[0], b.moment[0]);
    }

    #[test]
    fn offsets_fall_back_to_a_quiet_end_when_zero_is_loaded() {
        let pl = plate(PlateKind::Type2);
        let bias = [1.0, -2.0, 15.0, 0.3, -0.2, 0.1];
        let mut rows: Vec<Vec<f64>> = Vec::new();
        // Loaded from the start (the ZERO range is loaded), quiet at the end.
        for k in 0..100 {
            let load = if k < 60 {
                type2_channels([0.0, 0.0, 500.0], [0.0, 0.0], 0.0)
            } else {
                vec![0.0; 6]
            };
            rows.push(load.iter().zip(bias).map(|(v, b)| v + b).collect());
        }
        let s = pl
            .series(
                Path::new("t"),
                &rows,
                100.0,
                [0.0, 0.0, 1.0],
                20.0,
                Some((0, 10)),
            )
            .unwrap();
        assert_eq!(s.offset_source, OffsetSource::LastSamples);
        assert!((s.force[20][2] - 500.0).abs() < 1e-9, "{:?}", s.force[20]);
        assert!(s.force[90][2].abs() < 1e-9);
    }

    #[test]
    fn a_channel_outside_the_data_is_an_error_naming_the_field() {
        let mut pl = plate(PlateKind::Type2);
        pl.channels[5] = 9;
        let e = pl
            .series(
                Path::new("x.c3d"),
                &[vec![0.0; 6]],
                100.0,
                [0.0, 0.0, 1.0],
                20.0,
                None,
            )
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("FORCE_PLATFORM:CHANNEL") && msg.contains("x.c3d") && msg.contains("10"),
            "{msg}"
        );
    }
}
