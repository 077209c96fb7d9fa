//! End-effector trajectories: where each end effector must be at each instant (thesis §4.6.1: "splines
//! with zero acceleration and velocity at take off and landing").
//!
//! From the contact sequence and the phase times, each end effector gets, in time order:
//! - a **hold** while it is in contact: the contact's placement (6-D for a surface contact, 3-D for a
//!   point contact such as a grip on a rail, whose orientation is left free);
//! - a **swing** between a contact it breaks and the next one it makes (a foot step, a regrasp):
//!   from take-off to landing with zero velocity and acceleration at both ends;
//! - nothing (a free end effector, left to the posture task) before its first contact when that is
//!   at `t = 0`, and after its last contact. A first contact made later is approached by a swing from
//!   the end effector's pose in the initial configuration.
//!
//! The default swing lifts the end effector over what lies between the two contacts, assumed no
//! higher than the higher of the two surfaces (a stair's tread, a rail): world `z` rises from the
//! take-off height to `clearance` above the higher surface by a quintic (`10u³ - 15u⁴ + 6u⁵`) over the
//! first `rise_fraction` of the swing, holds, and comes down to the landing height over the last
//! `rise_fraction`. The horizontal position and the orientation (interpolated on SO(3),
//! `R0 exp(s log(R0ᵀ R1))`) move by the same quintic `s`, but only while the frame is at least
//! `edge_margin` above the higher surface: a stair's edge between the two footprints is then passed
//! with at least that margin whatever its position. Heights are those of the frame origin (the sole
//! centre for feet).
//!
//! A user may give a swing its own waypoints (see [`SwingWaypoints`]): its position is then the
//! C⁴ quintic spline through take-off, the waypoints and landing with zero velocity and acceleration at
//! both ends (the natural generalisation of the minimum-jerk quintic, which is the spline without
//! waypoints); the orientation follows the minimum-jerk timing of the whole swing.
use std::collections::BTreeMap;

use nalgebra::{DMatrix, Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::WholeBodyError;
use crate::contact::{Contact, ContactSequence, ContactSurface};
use crate::locomotion::{SwingWaypoints, Waypoint};
use crate::model::spatial::Placement;

/// Settings of the default swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SwingSettings {
    /// Height above the higher surface of a swing between surface contacts (feet), m.
    pub surface_clearance: f64,
    /// Height above the higher point of a swing to or from a point contact (a grip), m.
    pub point_clearance: f64,
    /// The horizontal motion happens only while the frame is this much above the higher surface
    /// (capped at the clearance), m.
    pub edge_margin: f64,
    /// Fraction of the swing spent rising (and, the same, coming down), in `(0, 0.5)`.
    pub rise_fraction: f64,
}

impl Default for SwingSettings {
    fn default() -> Self {
        Self {
            surface_clearance: 0.05,
            point_clearance: 0.05,
            edge_margin: 0.02,
            rise_fraction: 0.3,
        }
    }
}

/// The reference of an end effector at one instant: placement, velocity and acceleration of its frame
/// (`[linear; angular]`, world axes), and how many task rows it takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectorReference {
    /// Placement of the frame.
    pub placement: Placement,
    /// Velocity of the origin and angular velocity.
    pub velocity: [f64; 6],
    /// Acceleration of the origin and angular acceleration.
    pub acceleration: [f64; 6],
    /// `true` in contact (hold), `false` in a swing.
    pub contact: bool,
    /// 6 (position and orientation) or 3 (position).
    pub dims: usize,
}

/// The minimum-jerk quintic `10u³ - 15u⁴ + 6u⁵` on `[0, 1]` (clamped outside) with its first two
/// derivatives.
fn quintic(u: f64) -> [f64; 3] {
    if u <= 0.0 {
        return [0.0; 3];
    }
    if u >= 1.0 {
        return [1.0, 0.0, 0.0];
    }
    let (u2, u3) = (u * u, u * u * u);
    [
        u3 * (10.0 - 15.0 * u + 6.0 * u2),
        30.0 * u2 * (1.0 - u) * (1.0 - u),
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    ]
}

/// `u` with `quintic(u) = v` (the quintic is increasing on `[0, 1]`), by bisection to 1e-15.
fn quintic_inverse(v: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    let v = v.clamp(0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if quintic(mid)[0] < v {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A quintic spline of `[0, 1]` through knots, C⁴ inside, zero first and second derivatives at both
/// ends; three coordinates.
#[derive(Debug, Clone, PartialEq)]
struct QuinticSpline {
    knots: Vec<f64>,
    /// Per segment, per coordinate, the coefficients of `s^0 .. s^5` in `s = tau - knot`.
    coefficients: Vec<[[f64; 6]; 3]>,
}

impl QuinticSpline {
    /// Through `points[i]` at `knots[i]` (`knots[0] = 0`, last `= 1`, increasing).
    fn new(knots: &[f64], points: &[[f64; 3]]) -> Option<Self> {
        let n = knots.len() - 1;
        let dim = 6 * n;
        let mut a = DMatrix::<f64>::zeros(dim, dim);
        let mut rhs = DMatrix::<f64>::zeros(dim, 3);
        // d^k/ds^k of s^i at s = h: i!/(i-k)! h^(i-k).
        let deriv = |i: usize, k: usize, h: f64| -> f64 {
            if k > i {
                return 0.0;
            }
            let mut c = 1.0;
            for j in 0..k {
                c *= (i - j) as f64;
            }
            c * h.powi((i - k) as i32)
        };
        let mut row = 0;
        for j in 0..n {
            let h = knots[j + 1] - knots[j];
            for i in 0..6 {
                a[(row, 6 * j + i)] = deriv(i, 0, 0.0);
                a[(row + 1, 6 * j + i)] = deriv(i, 0, h);
            }
            for d in 0..3 {
                rhs[(row, d)] = points[j][d];
                rhs[(row + 1, d)] = points[j + 1][d];
            }
            row += 2;
        }
        // Zero velocity and acceleration at both ends.
        let h_last = knots[n] - knots[n - 1];
        for k in 1..3 {
            for i in 0..6 {
                a[(row, i)] = deriv(i, k, 0.0);
                a[(row + 1, 6 * (n - 1) + i)] = deriv(i, k, h_last);
            }
            row += 2;
        }
        // Derivatives 1..4 continuous at the inner knots.
        for j in 0..n.saturating_sub(1) {
            let h = knots[j + 1] - knots[j];
            for k in 1..5 {
                for i in 0..6 {
                    a[(row, 6 * j + i)] = deriv(i, k, h);
                    a[(row, 6 * (j + 1) + i)] = -deriv(i, k, 0.0);
                }
                row += 1;
            }
        }
        debug_assert_eq!(row, dim);
        let sol = a.lu().solve(&rhs)?;
        let coefficients = (0..n)
            .map(|j| {
                let mut c = [[0.0; 6]; 3];
                for (d, cd) in c.iter_mut().enumerate() {
                    for (i, ci) in cd.iter_mut().enumerate() {
                        *ci = sol[(6 * j + i, d)];
                    }
                }
                c
            })
            .collect();
        Some(Self {
            knots: knots.to_vec(),
            coefficients,
        })
    }

    /// Position and its first two derivatives in `tau`.
    #[allow(clippy::needless_range_loop)]
    fn eval(&self, tau: f64) -> [[f64; 3]; 3] {
        let tau = tau.clamp(0.0, 1.0);
        let j =
            (self.knots.partition_point(|&k| k <= tau).max(1) - 1).min(self.coefficients.len() - 1);
        let s = tau - self.knots[j];
        let mut out = [[0.0; 3]; 3];
        for d in 0..3 {
            let c = &self.coefficients[j][d];
            let mut p = [0.0; 3];
            // Horner for the value and the two derivatives.
            for i in (0..6).rev() {
                p[2] = p[2] * s + 2.0 * p[1];
                p[1] = p[1] * s + p[0];
                p[0] = p[0] * s + c[i];
            }
            out[0][d] = p[0];
            out[1][d] = p[1];
            out[2][d] = p[2];
        }
        out
    }
}

/// How a swing's position moves.
#[derive(Debug, Clone, PartialEq)]
enum SwingPath {
    /// The default lift (module docs): heights and the horizontal window in fractions of the swing.
    Lifted {
        top: f64,
        rise: f64,
        window: [f64; 2],
    },
    /// A user spline through waypoints.
    Spline(QuinticSpline),
}

/// A swing from one placement to another over `[start, end]`.
#[derive(Debug, Clone, PartialEq)]
struct Swing {
    start: f64,
    end: f64,
    from: Placement,
    to: Placement,
    /// `log(R0ᵀ R1)`: the rotation from take-off to landing, in the take-off frame.
    turn: [f64; 3],
    path: SwingPath,
    dims: usize,
}

/// One time piece of an end effector's trajectory.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    Hold {
        start: f64,
        end: f64,
        placement: Placement,
        dims: usize,
    },
    Swing(Swing),
}

impl Piece {
    fn span(&self) -> (f64, f64) {
        match self {
            Piece::Hold { start, end, .. } => (*start, *end),
            Piece::Swing(s) => (s.start, s.end),
        }
    }
}

/// One end effector's trajectory over the motion.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectorTrajectory {
    /// End-effector (frame) name.
    pub effector: String,
    pieces: Vec<Piece>,
}

fn placement_of(c: &Contact) -> Placement {
    Placement {
        rotation: c.placement.rotation,
        translation: c.placement.translation,
    }
}

fn same_contact(a: &Contact, b: &Contact) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9;
    a.surface == b.surface
        && (0..3).all(|i| close(a.placement.translation[i], b.placement.translation[i]))
        && (0..3)
            .all(|i| (0..3).all(|j| close(a.placement.rotation[i][j], b.placement.rotation[i][j])))
}

fn dims_of(c: &Contact) -> usize {
    match c.surface {
        ContactSurface::Rectangle { .. } => 6,
        ContactSurface::Point => 3,
    }
}

fn matrix(r: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    )
}

fn array(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// `log(R)` as a rotation vector, robust to rounding in `R` (angle from `atan2(|skew|, (tr - 1)/2)`,
/// the axis from the symmetric part near a half turn).
pub(crate) fn log3(r: &[[f64; 3]; 3]) -> [f64; 3] {
    let w = [
        0.5 * (r[2][1] - r[1][2]),
        0.5 * (r[0][2] - r[2][0]),
        0.5 * (r[1][0] - r[0][1]),
    ];
    let s = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    let c = (0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0)).clamp(-1.0, 1.0);
    let th = s.atan2(c);
    if th < 1e-6 {
        // theta / sin(theta) = 1 + theta²/6 + ...
        let k = 1.0 + th * th / 6.0;
        return [w[0] * k, w[1] * k, w[2] * k];
    }
    if std::f64::consts::PI - th > 1e-6 {
        let k = th / s;
        return [w[0] * k, w[1] * k, w[2] * k];
    }
    // Near a half turn: R + I = 2 a aᵀ; take the largest diagonal for the axis, the sign from w.
    let k = (0..3)
        .max_by(|&i, &j| r[i][i].total_cmp(&r[j][j]))
        .unwrap_or(0);
    let ak = (0.5 * (r[k][k] + 1.0)).max(0.0).sqrt();
    let mut a = [0.0; 3];
    for j in 0..3 {
        a[j] = if j == k {
            ak
        } else {
            0.25 * (r[k][j] + r[j][k]) / ak
        };
    }
    let sign = if a[0] * w[0] + a[1] * w[1] + a[2] * w[2] < 0.0 {
        -1.0
    } else {
        1.0
    };
    [sign * th * a[0], sign * th * a[1], sign * th * a[2]]
}

impl Swing {
    #[allow(clippy::too_many_arguments)]
    fn new(
        start: f64,
        end: f64,
        from: Placement,
        to: Placement,
        dims: usize,
        clearance: f64,
        settings: &SwingSettings,
        waypoints: Option<&[Waypoint]>,
    ) -> Self {
        let rel = matrix(&from.rotation).transpose() * matrix(&to.rotation);
        let turn = log3(&array(&rel));
        let path = match waypoints {
            Some(w) if !w.is_empty() => {
                let mut knots = vec![0.0];
                let mut points = vec![from.translation];
                for p in w {
                    knots.push(p.at);
                    points.push(p.position);
                }
                knots.push(1.0);
                points.push(to.translation);
                match QuinticSpline::new(&knots, &points) {
                    Some(s) => SwingPath::Spline(s),
                    None => Self::lifted(&from, &to, clearance, settings),
                }
            }
            _ => Self::lifted(&from, &to, clearance, settings),
        };
        Self {
            start,
            end,
            from,
            to,
            turn,
            path,
            dims,
        }
    }

    fn lifted(from: &Placement, to: &Placement, clearance: f64, s: &SwingSettings) -> SwingPath {
        let (z0, z1) = (from.translation[2], to.translation[2]);
        let high = z0.max(z1);
        let top = high + clearance;
        let rise = s.rise_fraction;
        let edge = high + s.edge_margin.min(clearance);
        let up = rise * quintic_inverse((edge - z0) / (top - z0));
        let down = 1.0 - rise + rise * quintic_inverse((top - edge) / (top - z1));
        SwingPath::Lifted {
            top,
            rise,
            window: [up, down],
        }
    }

    /// Position, velocity, acceleration in `tau` (per unit of `tau`), and the orientation timing.
    fn eval(&self, tau: f64) -> ([[f64; 3]; 3], [f64; 3]) {
        let (p0, p1) = (self.from.translation, self.to.translation);
        match &self.path {
            SwingPath::Lifted { top, rise, window } => {
                let w = window[1] - window[0];
                let s = quintic((tau - window[0]) / w);
                let sh = [s[0], s[1] / w, s[2] / (w * w)];
                let mut out = [[0.0; 3]; 3];
                for d in 0..2 {
                    let dp = p1[d] - p0[d];
                    out[0][d] = p0[d] + dp * sh[0];
                    out[1][d] = dp * sh[1];
                    out[2][d] = dp * sh[2];
                }
                let (z, zd, zdd) = if tau <= *rise {
                    let u = quintic(tau / rise);
                    let h = top - p0[2];
                    (p0[2] + h * u[0], h * u[1] / rise, h * u[2] / (rise * rise))
                } else if tau >= 1.0 - rise {
                    let u = quintic((tau - 1.0 + rise) / rise);
                    let h = p1[2] - top;
                    (top + h * u[0], h * u[1] / rise, h * u[2] / (rise * rise))
                } else {
                    (*top, 0.0, 0.0)
                };
                out[0][2] = z;
                out[1][2] = zd;
                out[2][2] = zdd;
                (out, sh)
            }
            SwingPath::Spline(sp) => (sp.eval(tau), quintic(tau)),
        }
    }

    fn reference(&self, t: f64) -> EffectorReference {
        let dur = self.end - self.start;
        let tau = ((t - self.start) / dur).clamp(0.0, 1.0);
        let (p, s) = self.eval(tau);
        let r0 = matrix(&self.from.rotation);
        let axis = Vector3::from(self.turn);
        let rot = r0 * Rotation3::from_scaled_axis(axis * s[0]).into_inner();
        // The angular velocity of R0 exp(s φ) is R0 φ s' in world axes (φ is fixed by exp(s φ)).
        let wdir = r0 * axis;
        let mut velocity = [0.0; 6];
        let mut acceleration = [0.0; 6];
        for d in 0..3 {
            velocity[d] = p[1][d] / dur;
            acceleration[d] = p[2][d] / (dur * dur);
            velocity[3 + d] = wdir[d] * s[1] / dur;
            acceleration[3 + d] = wdir[d] * s[2] / (dur * dur);
        }
        EffectorReference {
            placement: Placement {
                rotation: array(&rot),
                translation: p[0],
            },
            velocity,
            acceleration,
            contact: false,
            dims: self.dims,
        }
    }
}

impl EffectorTrajectory {
    /// The reference at `t`, `None` where the end effector is free.
    pub fn reference(&self, t: f64) -> Option<EffectorReference> {
        // Pieces are contiguous or separated by free time; at a shared boundary the later wins.
        let k = self.pieces.partition_point(|p| p.span().0 <= t);
        let piece = self.pieces.get(k.checked_sub(1)?)?;
        let (start, end) = piece.span();
        if t < start || t > end + 1e-12 {
            return None;
        }
        Some(match piece {
            Piece::Hold {
                placement, dims, ..
            } => EffectorReference {
                placement: *placement,
                velocity: [0.0; 6],
                acceleration: [0.0; 6],
                contact: true,
                dims: *dims,
            },
            Piece::Swing(s) => s.reference(t),
        })
    }

    /// Whether the end effector is in contact at `t` (holds only).
    pub fn in_contact(&self, t: f64) -> bool {
        self.reference(t).is_some_and(|r| r.contact)
    }

    /// The swings, as `(start, end)` times.
    pub fn swings(&self) -> Vec<(f64, f64)> {
        self.pieces
            .iter()
            .filter_map(|p| match p {
                Piece::Swing(s) => Some((s.start, s.end)),
                Piece::Hold { .. } => None,
            })
            .collect()
    }

    /// The most task rows this trajectory asks for at any time.
    pub fn max_dims(&self) -> usize {
        self.pieces
            .iter()
            .map(|p| match p {
                Piece::Hold { dims, .. } => *dims,
                Piece::Swing(s) => s.dims,
            })
            .max()
            .unwrap_or(0)
    }
}

/// The contact runs of one end effector: `(first phase, last phase, contact)`.
fn runs(
    sequence: &ContactSequence,
    effector: &str,
) -> Result<Vec<(usize, usize, Contact)>, WholeBodyError> {
    let mut out: Vec<(usize, usize, Contact)> = Vec::new();
    for (k, ph) in sequence.phases.iter().enumerate() {
        let Some(c) = ph.contact(effector) else {
            continue;
        };
        match out.last_mut() {
            Some((_, last, prev)) if *last + 1 == k => {
                if !same_contact(prev, c) {
                    return Err(WholeBodyError::ContactMoved {
                        effector: effector.to_string(),
                        phase: k,
                    });
                }
                *last = k;
            }
            _ => out.push((k, k, c.clone())),
        }
    }
    Ok(out)
}

/// The end effectors of a contact sequence, in order of first appearance.
pub fn effectors(sequence: &ContactSequence) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for ph in &sequence.phases {
        for c in &ph.contacts {
            if !names.contains(&c.effector) {
                names.push(c.effector.clone());
            }
        }
    }
    names
}

/// Checks user waypoints against a contact sequence before anything is solved (the same checks
/// [`build_trajectories`] makes).
///
/// # Errors
/// As [`validate_waypoints`], and [`WholeBodyError::ContactMoved`].
pub fn validate_waypoints_for(
    sequence: &ContactSequence,
    waypoints: &[SwingWaypoints],
) -> Result<(), WholeBodyError> {
    let mut counts = BTreeMap::new();
    for name in effectors(sequence) {
        let r = runs(sequence, &name)?;
        counts.insert(name, r.len() - 1 + usize::from(r[0].0 > 0));
    }
    validate_waypoints(waypoints, &counts, "whole_body.swings")
}

/// Checks user waypoints against a sequence: known end effectors, existing swings, `at` strictly
/// increasing inside `(0, 1)`, finite positions. `field` prefixes the field names in errors (e.g.
/// `whole_body.swings`).
///
/// # Errors
/// [`WholeBodyError::InvalidWaypoint`] naming the field and value.
pub fn validate_waypoints(
    waypoints: &[SwingWaypoints],
    swing_counts: &BTreeMap<String, usize>,
    field: &str,
) -> Result<(), WholeBodyError> {
    for (i, w) in waypoints.iter().enumerate() {
        let bad = |f: String, value: String, reason: &str| WholeBodyError::InvalidWaypoint {
            field: f,
            value,
            reason: reason.to_string(),
        };
        let Some(&count) = swing_counts.get(&w.effector) else {
            return Err(bad(
                format!("{field}[{i}].effector"),
                w.effector.clone(),
                "no end effector of this name is in contact in the sequence",
            ));
        };
        if w.swing >= count {
            return Err(bad(
                format!("{field}[{i}].swing"),
                w.swing.to_string(),
                &format!("`{}` has {count} swing(s)", w.effector),
            ));
        }
        let mut prev = 0.0;
        for (j, p) in w.waypoints.iter().enumerate() {
            if !(p.at.is_finite() && p.at > prev && p.at < 1.0) {
                return Err(bad(
                    format!("{field}[{i}].waypoints[{j}].at"),
                    p.at.to_string(),
                    "must lie strictly inside (0, 1) and increase",
                ));
            }
            prev = p.at;
            if let Some(v) = p.position.iter().find(|v| !v.is_finite()) {
                return Err(bad(
                    format!("{field}[{i}].waypoints[{j}].position"),
                    v.to_string(),
                    "must be finite",
                ));
            }
        }
    }
    Ok(())
}

/// Builds every end effector's trajectory.
///
/// `phase_times` are the phase start times then the end (`phases + 1` entries); `initial` gives the
/// pose at `t = 0` of end effectors whose first contact comes later (they are approached from it; an
/// end effector missing there stays free until that contact begins). Swings start where a phase
/// without the contact begins and end where the next contact's phase begins.
///
/// # Errors
/// [`WholeBodyError::ContactMoved`] when a contact changes place without a break, and the errors of
/// [`validate_waypoints`].
pub fn build_trajectories(
    sequence: &ContactSequence,
    phase_times: &[f64],
    settings: &SwingSettings,
    waypoints: &[SwingWaypoints],
    initial: &BTreeMap<String, Placement>,
) -> Result<Vec<EffectorTrajectory>, WholeBodyError> {
    let names = effectors(sequence);
    let mut out = Vec::with_capacity(names.len());
    let mut counts = BTreeMap::new();
    let mut all_runs = Vec::with_capacity(names.len());
    for name in &names {
        let r = runs(sequence, name)?;
        counts.insert(name.clone(), r.len() - 1 + usize::from(r[0].0 > 0));
        all_runs.push(r);
    }
    validate_waypoints(waypoints, &counts, "whole_body.swings")?;
    for (name, runs) in names.iter().zip(all_runs) {
        let mut pieces = Vec::new();
        let mut swing_index = 0;
        let user = |k: usize| {
            waypoints
                .iter()
                .find(|w| &w.effector == name && w.swing == k)
                .map(|w| w.waypoints.as_slice())
        };
        let clearance = |a: &Contact, b: Option<&Contact>| {
            let point = matches!(a.surface, ContactSurface::Point)
                || b.is_some_and(|b| matches!(b.surface, ContactSurface::Point));
            if point {
                settings.point_clearance
            } else {
                settings.surface_clearance
            }
        };
        if runs[0].0 > 0 {
            // The approach to a first contact made after t = 0 counts as swing 0 even when the
            // initial pose is not known (yet), so waypoint indices do not shift.
            if let Some(pose) = initial.get(name) {
                let c = &runs[0].2;
                pieces.push(Piece::Swing(Swing::new(
                    0.0,
                    phase_times[runs[0].0],
                    *pose,
                    placement_of(c),
                    dims_of(c),
                    clearance(c, None),
                    settings,
                    user(swing_index),
                )));
            }
            swing_index += 1;
        }
        for (j, (first, last, c)) in runs.iter().enumerate() {
            pieces.push(Piece::Hold {
                start: phase_times[*first],
                end: phase_times[last + 1],
                placement: placement_of(c),
                dims: dims_of(c),
            });
            if let Some((next_first, _, next)) = runs.get(j + 1) {
                pieces.push(Piece::Swing(Swing::new(
                    phase_times[last + 1],
                    phase_times[*next_first],
                    placement_of(c),
                    placement_of(next),
                    dims_of(c).min(dims_of(next)),
                    clearance(c, Some(next)),
                    settings,
                    user(swing_index),
                )));
                swing_index += 1;
            }
        }
        out.push(EffectorTrajectory {
            effector: name.clone(),
            pieces,
        });
    }
    Ok(out)
}

/// Checks swing settings.
///
/// # Errors
/// [`WholeBodyError::InvalidSetting`] naming the field.
pub fn validate_settings(s: &SwingSettings) -> Result<(), WholeBodyError> {
    let bad = |field: &str, value: f64, reason: &str| {
        Err(WholeBodyError::InvalidSetting {
            field: format!("swing.{field}"),
            value: value.to_string(),
            reason: reason.to_string(),
        })
    };
    for (f, v) in [
        ("surface_clearance", s.surface_clearance),
        ("point_clearance", s.point_clearance),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return bad(f, v, "must be finite and > 0");
        }
    }
    if !(s.edge_margin.is_finite() && s.edge_margin >= 0.0) {
        return bad("edge_margin", s.edge_margin, "must be finite and >= 0");
    }
    if !(s.rise_fraction > 0.0 && s.rise_fraction < 0.5) {
        return bad("rise_fraction", s.rise_fraction, "must lie in (0, 0.5)");
    }
    Ok(())
}

/// A C⁴ quintic spline's values for tests: position, velocity, acceleration in `tau`.
#[cfg(test)]
pub(crate) fn spline_eval(knots: &[f64], points: &[[f64; 3]], tau: f64) -> [[f64; 3]; 3] {
    QuinticSpline::new(knots, points).expect("spline").eval(tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log3_inverts_the_exponential() {
        // Rotation vectors of angles from 0 to just below pi, and rounding-perturbed identities:
        // exp(log R) = R and log(exp w) = w (1e-12), never NaN.
        for w in [
            [0.0, 0.0, 0.0],
            [1e-9, -2e-9, 0.0],
            [0.3, -0.2, 0.1],
            [0.0, 0.0, 3.1],
            [1.2, 1.5, -1.9],
            [0.0, std::f64::consts::PI - 3e-6, 0.0],
        ] {
            let r = array(&Rotation3::from_scaled_axis(Vector3::from(w)).into_inner());
            let back = log3(&r);
            for k in 0..3 {
                assert!((back[k] - w[k]).abs() < 1e-9, "{w:?} -> {back:?}");
            }
        }
        let mut r = [
            [1.0, 1e-17, 0.0],
            [-1e-17, 1.0, 0.0],
            [0.0, 0.0, 1.0 + 2e-16],
        ];
        r[0][0] += 3e-16;
        assert!(log3(&r).iter().all(|v| v.is_finite() && v.abs() < 1e-15));
    }

    #[test]
    fn the_spline_without_waypoints_is_the_minimum_jerk_quintic() {
        // Two knots: the C4 quintic spline with rest at both ends is 10u³ - 15u⁴ + 6u⁵ (1e-12).
        let (p0, p1) = ([0.0, 1.0, -2.0], [3.0, -1.0, 0.5]);
        for tau in [0.0, 0.2, 0.5, 0.81, 1.0] {
            let s = spline_eval(&[0.0, 1.0], &[p0, p1], tau);
            let q = quintic(tau);
            for d in 0..3 {
                let dp = p1[d] - p0[d];
                assert!((s[0][d] - (p0[d] + dp * q[0])).abs() < 1e-12);
                assert!((s[1][d] - dp * q[1]).abs() < 1e-11);
                assert!((s[2][d] - dp * q[2]).abs() < 1e-10);
            }
        }
        assert!((quintic_inverse(quintic(0.37)[0]) - 0.37).abs() < 1e-14);
    }
}
