//! The kinematic CoM `c~` from markers (thesis §2.3.2, §2.4.1 (i)).
//!
//! **Segmental model** (full-body marker sets such as Helen Hayes / Plug-in Gait): fifteen segments
//! with the masses and CoM positions of the project's De Leva table ([`crate::model::SEGMENT_TABLE`]),
//! each placed between two landmarks:
//! head (centroid of the head markers), trunk (cervicale to the mid-point of the hip joint centres;
//! its CoM is that of the table's three trunk parts laid end to end), upper arm (shoulder to elbow),
//! forearm (elbow to wrist), hand (extrapolated from the wrist along the forearm by the table's hand
//! to forearm length ratio), thigh (hip joint centre to knee), shank (knee to ankle), foot (heel to
//! toe). Hip joint centres come from the pelvis markers by the regression of Bell et al. (1990):
//! 19 % of the inter-ASIS distance posterior, 30 % inferior and 36 % lateral of the mid-ASIS point.
//! Cervicale is the `C7` marker, else the shoulders' mid-point. Markers on the skin sit a few
//! centimetres off the joint centres; that bias is what the complementary filter removes (in the
//! horizontal plane).
//!
//! **Pelvis fall-back** (marker sets without the upper body, such as the lower-body sets given): the
//! centre of the pelvis markers (mid-point of the mid-ASIS and sacrum points). The upper body carries
//! 57 % of the mass, so a partial segmental model would be worse than the pelvis; the fall-back's
//! horizontal bias is again the filter's to correct, its vertical bias stays (the CoM height is weakly
//! observable from the plates, §2.3.1).
//!
//! Gaps of a marker the model uses are filled by linear interpolation up to
//! [`GapSettings::max_gap`]; frames before a marker's first or after its last sample have no CoM.

use super::recording::{Markers, label_key};
use super::{GaitError, Vec3, add, cross, dot, lerp, norm, scale, sub};
use crate::model::SEGMENT_TABLE;
use std::path::Path;

/// Which model gave the kinematic CoM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComModel {
    /// Fifteen De Leva segments.
    Segmental,
    /// The pelvis centre (marker set without the upper body).
    Pelvis,
}

impl std::fmt::Display for ComModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ComModel::Segmental => "segmental (De Leva, 15 segments)",
            ComModel::Pelvis => "pelvis fall-back",
        })
    }
}

/// How gaps are handled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapSettings {
    /// Longest interior gap filled by interpolation (s); longer ones are errors.
    pub max_gap: f64,
}

impl Default for GapSettings {
    fn default() -> Self {
        GapSettings { max_gap: 0.1 }
    }
}

/// The kinematic CoM over the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicCom {
    /// The model used.
    pub model: ComModel,
    /// CoM per frame (lab frame, m); `None` before or after the markers it needs.
    pub com: Vec<Option<Vec3>>,
    /// Labels of the markers used.
    pub markers_used: Vec<String>,
    /// Gaps filled: `(marker, frames)`.
    pub filled: Vec<(String, usize)>,
}

/// Label patterns of one landmark; `{S}` is the side letter.
const ASIS: &[&str] = &["{S}ASI", "{S}ASIS"];
const PSIS: &[&str] = &["{S}PSI", "{S}PSIS"];
const SACRUM: &[&str] = &["SACR", "SACRUM", "VSAC", "SAC", "S1", "S2"];
const KNEE: &[&str] = &["{S}KNE", "{S}KNEE", "{S}FLE", "{S}LFE", "{S}LKNE"];
const ANKLE: &[&str] = &["{S}ANK", "{S}ANKLE", "{S}LMAL", "{S}FAL", "{S}LM"];
const HEEL: &[&str] = &["{S}HEE", "{S}HEEL", "{S}FCC", "{S}CAL"];
const TOE: &[&str] = &["{S}TO", "{S}TOE", "{S}MT2", "{S}FM2", "{S}MET2", "{S}TOE2"];
const MT1: &[&str] = &["{S}MT1", "{S}FM1", "{S}MET1"];
const MT5: &[&str] = &["{S}MT5", "{S}FM5", "{S}MET5"];
const SHOULDER: &[&str] = &["{S}SHO", "{S}SHOULDER", "{S}SAE", "{S}ACR", "{S}ACRO"];
const ELBOW: &[&str] = &["{S}ELB", "{S}ELBOW", "{S}HLE"];
const WRIST: &[&str] = &["{S}WRI", "{S}WRIST", "{S}WRJ"];
const WRIST_PAIR: [&[&str]; 2] = [&["{S}WRA", "{S}RSP"], &["{S}WRB", "{S}USP"]];
const HEAD: &[&str] = &[
    "THEA", "FHEA", "RHEA", "LHEA", "HEAD", "RFHD", "LFHD", "RBHD", "LBHD", "VERT",
];
const C7: &[&str] = &["C7", "CV7"];

/// Side-expanded patterns.
fn side(p: &[&str], s: char) -> Vec<String> {
    p.iter().map(|n| n.replace("{S}", &s.to_string())).collect()
}

/// A landmark trajectory, gap-filled.
type Track = Vec<Option<Vec3>>;

struct Picker<'a> {
    markers: &'a Markers,
    keys: Vec<String>,
    max_gap_frames: usize,
    file: &'a Path,
    used: Vec<String>,
    filled: Vec<(String, usize)>,
}

impl Picker<'_> {
    /// The best-covered marker matching one of `names` (first name first).
    fn index(&self, names: &[String]) -> Option<usize> {
        for n in names {
            let k = label_key(n);
            let best = (0..self.keys.len())
                .filter(|&i| self.keys[i] == k && self.markers.coverage(i) > 0.0)
                .max_by(|&a, &b| {
                    self.markers
                        .coverage(a)
                        .total_cmp(&self.markers.coverage(b))
                });
            if best.is_some() {
                return best;
            }
        }
        None
    }

    fn has(&self, names: &[String]) -> bool {
        self.index(names).is_some()
    }

    /// The gap-filled track of the first matching marker.
    fn track(&mut self, names: &[String]) -> Result<Option<Track>, GaitError> {
        let Some(i) = self.index(names) else {
            return Ok(None);
        };
        let label = self.markers.labels[i].clone();
        let (t, filled) = fill_gaps(&self.markers.positions[i], self.max_gap_frames).map_err(
            |(start, len)| GaitError::MarkerGap {
                file: self.file.to_path_buf(),
                marker: label.clone(),
                start: start as f64 / self.markers.rate,
                seconds: len as f64 / self.markers.rate,
                max_gap: self.max_gap_frames as f64 / self.markers.rate,
            },
        )?;
        if filled > 0 {
            self.filled.push((label.clone(), filled));
        }
        self.used.push(label);
        Ok(Some(t))
    }

    fn require(&mut self, names: &[String]) -> Result<Track, GaitError> {
        self.track(names)?.ok_or_else(|| GaitError::TooFewMarkers {
            file: self.file.to_path_buf(),
            reason: format!("no marker named {}", names.join(" or ")),
        })
    }

    /// The mid-point of two landmarks.
    fn mid(&mut self, a: &[String], b: &[String]) -> Result<Track, GaitError> {
        let (a, b) = (self.require(a)?, self.require(b)?);
        Ok(combine(&[&a, &b], |v| lerp(v[0], v[1], 0.5)))
    }
}

/// Fills interior gaps of at most `max` frames linearly; returns the track and the frames filled, or
/// the first longer gap `(start, length)`.
fn fill_gaps(p: &[Option<Vec3>], max: usize) -> Result<(Track, usize), (usize, usize)> {
    let mut out = p.to_vec();
    let mut filled = 0;
    let mut last: Option<usize> = None;
    for k in 0..p.len() {
        if p[k].is_some() {
            if let Some(j) = last
                && k > j + 1
            {
                let len = k - j - 1;
                if len > max {
                    return Err((j + 1, len));
                }
                let (a, b) = (p[j].unwrap(), p[k].unwrap());
                for (m, slot) in out.iter_mut().enumerate().take(k).skip(j + 1) {
                    *slot = Some(lerp(a, b, (m - j) as f64 / (k - j) as f64));
                }
                filled += len;
            }
            last = Some(k);
        }
    }
    Ok((out, filled))
}

/// Frame-wise combination of tracks, `None` where any input is.
fn combine(tracks: &[&Track], f: impl Fn(&[Vec3]) -> Vec3) -> Track {
    let n = tracks.first().map_or(0, |t| t.len());
    let mut buf = Vec::with_capacity(tracks.len());
    (0..n)
        .map(|k| {
            buf.clear();
            for t in tracks {
                buf.push(t[k]?);
            }
            Some(f(&buf))
        })
        .collect()
}

/// Mass fraction and CoM fraction (from the proximal end) of a table row.
fn row(name: &str) -> (f64, f64) {
    SEGMENT_TABLE
        .iter()
        .find(|r| r.segment == name)
        .map(|r| (r.mass_fraction, r.com_fraction))
        .expect("segment of the table")
}

/// Foot figures of the table (De Leva male: 1.37 %, CoM 44.15 % from the heel).
const FOOT: (f64, f64) = (0.0137, 0.4415);

/// Mass fraction and CoM fraction from cervicale of the whole trunk: the table's upper, middle and
/// lower trunk laid end to end.
fn trunk() -> (f64, f64) {
    let parts: Vec<_> = ["upper_trunk", "middle_trunk", "lower_trunk"]
        .iter()
        .map(|n| {
            SEGMENT_TABLE
                .iter()
                .find(|r| r.segment == *n)
                .expect("trunk rows")
        })
        .collect();
    let length: f64 = parts.iter().map(|r| r.length).sum();
    let mass: f64 = parts.iter().map(|r| r.mass_fraction).sum();
    let (mut off, mut moment) = (0.0, 0.0);
    for r in &parts {
        moment += r.mass_fraction * (off + r.com_fraction * r.length);
        off += r.length;
    }
    (mass, moment / (mass * length))
}

/// Hip joint centres (right, left) from the pelvis markers, Bell et al. (1990).
fn hip_centres(rasi: Vec3, lasi: Vec3, sacrum: Vec3) -> (Vec3, Vec3) {
    let o = lerp(rasi, lasi, 0.5);
    let iad = norm(sub(lasi, rasi));
    let y = scale(sub(lasi, rasi), 1.0 / iad);
    let fwd = sub(o, sacrum);
    let x0 = sub(fwd, scale(y, dot(fwd, y)));
    let x = scale(x0, 1.0 / norm(x0));
    let z = cross(x, y);
    let base = add(o, add(scale(x, -0.19 * iad), scale(z, -0.30 * iad)));
    (
        add(base, scale(y, -0.36 * iad)),
        add(base, scale(y, 0.36 * iad)),
    )
}

/// Which model the marker set allows, without computing it.
pub fn available_model(markers: &Markers) -> Option<ComModel> {
    let p = Picker {
        markers,
        keys: markers.labels.iter().map(|l| label_key(l)).collect(),
        max_gap_frames: 0,
        file: Path::new(""),
        used: Vec::new(),
        filled: Vec::new(),
    };
    let pelvis = |s| p.has(&side(ASIS, s));
    let sacrum = p.has(&side(SACRUM, 'R')) || (p.has(&side(PSIS, 'R')) && p.has(&side(PSIS, 'L')));
    if !(pelvis('R') && pelvis('L') && sacrum) {
        return None;
    }
    let limb = |s| {
        [KNEE, ANKLE, HEEL, SHOULDER, ELBOW]
            .iter()
            .all(|l| p.has(&side(l, s)))
            && (p.has(&side(TOE, s)) || (p.has(&side(MT1, s)) && p.has(&side(MT5, s))))
            && (p.has(&side(WRIST, s)) || WRIST_PAIR.iter().all(|w| p.has(&side(w, s))))
    };
    Some(if limb('R') && limb('L') && p.has(&side(HEAD, 'R')) {
        ComModel::Segmental
    } else {
        ComModel::Pelvis
    })
}

/// The kinematic CoM of a marker set: the segmental model where the set allows, else the pelvis.
///
/// # Errors
/// [`GaitError::TooFewMarkers`] without both ASIS and a sacrum (or both PSIS) marker;
/// [`GaitError::MarkerGap`] when a marker the model uses has an interior gap longer than
/// `settings.max_gap`.
pub fn kinematic_com(
    markers: &Markers,
    file: &Path,
    settings: &GapSettings,
) -> Result<KinematicCom, GaitError> {
    let model = available_model(markers).ok_or_else(|| GaitError::TooFewMarkers {
        file: file.to_path_buf(),
        reason: format!(
            "the pelvis needs both ASIS markers and a sacrum marker (or both PSIS); labels found: {}",
            markers.labels.join(", ")
        ),
    })?;
    let mut p = Picker {
        markers,
        keys: markers.labels.iter().map(|l| label_key(l)).collect(),
        max_gap_frames: (settings.max_gap * markers.rate).round() as usize,
        file,
        used: Vec::new(),
        filled: Vec::new(),
    };
    let rasi = p.require(&side(ASIS, 'R'))?;
    let lasi = p.require(&side(ASIS, 'L'))?;
    let sacrum = match p.track(&side(SACRUM, 'R'))? {
        Some(s) => s,
        None => p.mid(&side(PSIS, 'R'), &side(PSIS, 'L'))?,
    };
    let com = match model {
        ComModel::Pelvis => combine(&[&rasi, &lasi, &sacrum], |v| {
            lerp(lerp(v[0], v[1], 0.5), v[2], 0.5)
        }),
        ComModel::Segmental => segmental(&mut p, &rasi, &lasi, &sacrum)?,
    };
    Ok(KinematicCom {
        model,
        com,
        markers_used: p.used,
        filled: p.filled,
    })
}

fn segmental(
    p: &mut Picker<'_>,
    rasi: &Track,
    lasi: &Track,
    sacrum: &Track,
) -> Result<Track, GaitError> {
    let hips = combine(&[rasi, lasi, sacrum], |v| hip_centres(v[0], v[1], v[2]).0);
    let hip_l = combine(&[rasi, lasi, sacrum], |v| hip_centres(v[0], v[1], v[2]).1);
    let mut parts: Vec<(f64, Track)> = Vec::new();
    let limbs =
        |p: &mut Picker<'_>, s: char, hip: &Track| -> Result<Vec<(f64, Track)>, GaitError> {
            let knee = p.require(&side(KNEE, s))?;
            let ankle = p.require(&side(ANKLE, s))?;
            let heel = p.require(&side(HEEL, s))?;
            let toe = match p.track(&side(TOE, s))? {
                Some(t) => t,
                None => p.mid(&side(MT1, s), &side(MT5, s))?,
            };
            let sho = p.require(&side(SHOULDER, s))?;
            let elb = p.require(&side(ELBOW, s))?;
            let wri = match p.track(&side(WRIST, s))? {
                Some(t) => t,
                None => p.mid(&side(WRIST_PAIR[0], s), &side(WRIST_PAIR[1], s))?,
            };
            let seg = |a: &Track, b: &Track, (m, c): (f64, f64)| {
                (m, combine(&[a, b], |v| lerp(v[0], v[1], c)))
            };
            let forearm = SEGMENT_TABLE
                .iter()
                .find(|r| r.segment == "forearm")
                .expect("row")
                .length;
            let hand_len = SEGMENT_TABLE
                .iter()
                .find(|r| r.segment == "hand")
                .expect("row")
                .length;
            let (hm, hc) = row("hand");
            let hand = (
                hm,
                combine(&[&elb, &wri], |v| {
                    add(v[1], scale(sub(v[1], v[0]), hand_len / forearm * hc))
                }),
            );
            Ok(vec![
                seg(hip, &knee, row("thigh")),
                seg(&knee, &ankle, row("shank")),
                seg(&heel, &toe, FOOT),
                seg(&sho, &elb, row("upper_arm")),
                seg(&elb, &wri, row("forearm")),
                hand,
            ])
        };
    let right = limbs(p, 'R', &hips)?;
    let left = limbs(p, 'L', &hip_l)?;
    // Shoulder tracks for cervicale (already validated by `limbs`).
    let cerv = match p.track(&side(C7, 'R'))? {
        Some(t) => t,
        None => p.mid(&side(SHOULDER, 'R'), &side(SHOULDER, 'L'))?,
    };
    let midh = combine(&[&hips, &hip_l], |v| lerp(v[0], v[1], 0.5));
    let (tm, tc) = trunk();
    parts.push((tm, combine(&[&cerv, &midh], |v| lerp(v[0], v[1], tc))));
    // The head: the centroid of its markers.
    let names = side(HEAD, 'R');
    let mut heads = Vec::new();
    for n in &names {
        if let Some(t) = p.track(std::slice::from_ref(n))? {
            heads.push(t);
        }
    }
    let refs: Vec<&Track> = heads.iter().collect();
    let (hm, _) = row("head");
    parts.push((
        hm,
        combine(&refs, |v| {
            scale(
                v.iter().fold([0.0; 3], |a, b| add(a, *b)),
                1.0 / v.len() as f64,
            )
        }),
    ));
    parts.extend(right);
    parts.extend(left);
    let total: f64 = parts.iter().map(|(m, _)| m).sum();
    let tracks: Vec<&Track> = parts.iter().map(|(_, t)| t).collect();
    let masses: Vec<f64> = parts.iter().map(|(m, _)| m / total).collect();
    Ok(combine(&tracks, |v| {
        v.iter()
            .zip(&masses)
            .fold([0.0; 3], |a, (c, m)| add(a, scale(*c, *m)))
    }))
}

/// The markers of one foot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Foot {
    /// `'R'` or `'L'`.
    pub side: char,
    /// Heel marker index.
    pub heel: usize,
    /// Toe marker indices (one toe marker, or the first and fifth metatarsals, averaged).
    pub toe: Vec<usize>,
}

impl Foot {
    /// Every marker of the foot.
    pub fn all(&self) -> Vec<usize> {
        std::iter::once(self.heel)
            .chain(self.toe.iter().copied())
            .collect()
    }

    /// Heel and toe positions at frame `k`, when all are present.
    pub fn heel_toe(&self, markers: &Markers, k: usize) -> Option<(Vec3, Vec3)> {
        let heel = markers.positions[self.heel][k]?;
        let mut toe = [0.0; 3];
        for &i in &self.toe {
            toe = add(toe, markers.positions[i][k]?);
        }
        Some((heel, scale(toe, 1.0 / self.toe.len() as f64)))
    }
}

/// The feet the marker set names (heel and toe markers), right first.
pub fn feet(markers: &Markers) -> Vec<Foot> {
    let p = Picker {
        markers,
        keys: markers.labels.iter().map(|l| label_key(l)).collect(),
        max_gap_frames: 0,
        file: Path::new(""),
        used: Vec::new(),
        filled: Vec::new(),
    };
    ['R', 'L']
        .into_iter()
        .filter_map(|s| {
            let heel = p.index(&side(HEEL, s))?;
            let toe = match p.index(&side(TOE, s)) {
                Some(t) => vec![t],
                None => vec![p.index(&side(MT1, s))?, p.index(&side(MT5, s))?],
            };
            Some(Foot { side: s, heel, toe })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trunk_and_total_mass_fractions_follow_the_table() {
        let (m, c) = trunk();
        // De Leva male trunk: 43.46 % of the mass; its parts end to end put the CoM at 45.4 % of
        // cervicale-to-mid-hip.
        assert!((m - 0.4346).abs() < 1e-12);
        assert!((c - 0.4541).abs() < 5e-4, "{c}");
        let limbs: f64 = ["thigh", "shank", "upper_arm", "forearm", "hand"]
            .iter()
            .map(|s| row(s).0)
            .sum::<f64>()
            + FOOT.0;
        assert!((row("head").0 + m + 2.0 * limbs - 1.0).abs() < 1e-3);
    }

    #[test]
    fn hip_centres_are_symmetric_below_and_behind_the_asis() {
        // Pelvis facing +x, ASIS 0.24 m apart at z = 1, sacrum 0.15 m behind.
        let (r, l) = hip_centres([0.0, -0.12, 1.0], [0.0, 0.12, 1.0], [-0.15, 0.0, 1.0]);
        assert!((r[1] + 0.36 * 0.24).abs() < 1e-12 && (l[1] - 0.36 * 0.24).abs() < 1e-12);
        assert!((r[0] + 0.19 * 0.24).abs() < 1e-12 && (r[2] - (1.0 - 0.3 * 0.24)).abs() < 1e-12);
    }

    #[test]
    fn gaps_are_filled_up_to_the_limit_and_reported_beyond() {
        let p: Vec<Option<Vec3>> = vec![
            Some([0.0; 3]),
            None,
            None,
            Some([3.0, 0.0, 0.0]),
            None,
            None,
            None,
            Some([3.0; 3]),
        ];
        // The 3-frame gap exceeds 2 frames.
        assert_eq!(fill_gaps(&p, 2).unwrap_err(), (4, 3));
        let (t, n) = fill_gaps(&p, 3).unwrap();
        assert_eq!(n, 5);
        assert_eq!(t[2], Some([2.0, 0.0, 0.0]));
        // Leading and trailing gaps stay.
        let q = vec![None, Some([1.0; 3]), None];
        assert_eq!(fill_gaps(&q, 5).unwrap().0, q);
    }
}
