//! Families of scenarios drawn at random around the bundled gaits, for motion libraries: many walks
//! (step lengths, step counts, headings, friction, robots) or stair climbs (riser heights too), all
//! from one seed so that a library is reproduced exactly.
//!
//! ```
//! use robotics::locomotion::family::FamilySpec;
//! let spec: FamilySpec = "walk:3".parse().unwrap();
//! let a = spec.generate(1).unwrap();
//! assert_eq!(a.len(), 3);
//! assert_eq!(a, spec.generate(1).unwrap()); // same seed, same library
//! ```
use std::f64::consts::PI;
use std::str::FromStr;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

use super::{LocomotionError, RobotSpec, Scenario};
use crate::contact::{
    ContactSequence, Foot, Placement, StairGait, StairsParams, SupportDurations, WalkParams,
};

/// The gait a family varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FamilyKind {
    /// Flat-ground walks ([`WalkParams`]).
    Walk,
    /// Step-to stair climbs ([`StairsParams`], [`StairGait::StepTo`]).
    Stairs,
}

/// The ranges a family draws from (uniformly, both ends included).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FamilyRanges {
    /// Per-foot travel of a walking step (m); for stairs, the tread length.
    pub stride: [f64; 2],
    /// Number of single supports (walk) or of stairs (stairs).
    pub steps: [usize; 2],
    /// Riser height (m, stairs only; negative goes down).
    pub step_height: [f64; 2],
    /// Heading of the whole motion about the vertical (rad).
    pub yaw: [f64; 2],
    /// Friction coefficient of the ground.
    pub mu: [f64; 2],
    /// Built-in robot classes, drawn with equal chances ([`RobotSpec::builtin`] names).
    pub robots: Vec<String>,
    /// Shooting intervals per second of motion.
    pub intervals_per_second: f64,
}

impl Default for FamilyRanges {
    /// Around the bundled `walk` and `stairs-10cm`: strides 0.3-0.6 m, 2-6 steps, risers 5-12 cm,
    /// headings within ±45°, friction 0.5-1.0, both built-in robots, 10 intervals per second.
    fn default() -> Self {
        Self {
            stride: [0.3, 0.6],
            steps: [2, 6],
            step_height: [0.05, 0.12],
            yaw: [-PI / 4.0, PI / 4.0],
            mu: [0.5, 1.0],
            robots: vec!["talos".into(), "hrp2".into()],
            intervals_per_second: 10.0,
        }
    }
}

/// A family: its gait, how many scenarios, and the ranges. Parsed from `KIND:COUNT` (`walk:100`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilySpec {
    /// The gait.
    pub kind: FamilyKind,
    /// Number of scenarios.
    pub count: usize,
    /// The ranges drawn from.
    #[serde(default)]
    pub ranges: FamilyRanges,
}

impl FromStr for FamilySpec {
    type Err = LocomotionError;

    /// `walk:N` or `stairs:N` with the default ranges.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| LocomotionError::InvalidSetting {
            field: "family".into(),
            value: s.into(),
            reason: reason.into(),
        };
        let (kind, count) = s
            .split_once(':')
            .ok_or_else(|| bad("expected KIND:COUNT, e.g. walk:100"))?;
        let kind = match kind {
            "walk" => FamilyKind::Walk,
            "stairs" => FamilyKind::Stairs,
            _ => return Err(bad("the kind is `walk` or `stairs`")),
        };
        let count = count
            .parse()
            .map_err(|_| bad("the count is a whole number"))?;
        Ok(Self {
            kind,
            count,
            ranges: FamilyRanges::default(),
        })
    }
}

impl FamilySpec {
    /// The family's scenarios, named `KIND-NNNN` (from 0), drawn from `seed`.
    ///
    /// # Errors
    /// [`LocomotionError::InvalidSetting`] naming the range that is empty, reversed or not finite, or
    /// [`LocomotionError::UnknownRobot`]; the generators' errors for draws they reject.
    pub fn generate(&self, seed: u64) -> Result<Vec<Scenario>, LocomotionError> {
        let r = &self.ranges;
        for (field, [lo, hi]) in [
            ("stride", r.stride),
            ("step_height", r.step_height),
            ("yaw", r.yaw),
            ("mu", r.mu),
        ] {
            check_range(field, lo, hi)?;
        }
        if r.steps[0] == 0 || r.steps[0] > r.steps[1] {
            return Err(invalid(
                "steps",
                format!("{:?}", r.steps),
                "at least one step, low <= high",
            ));
        }
        if r.robots.is_empty() {
            return Err(invalid("robots", "[]".into(), "name at least one robot"));
        }
        let robots = r
            .robots
            .iter()
            .map(|n| RobotSpec::builtin(n))
            .collect::<Result<Vec<_>, _>>()?;
        let mut rng = StdRng::seed_from_u64(seed);
        let kind = match self.kind {
            FamilyKind::Walk => "walk",
            FamilyKind::Stairs => "stairs",
        };
        (0..self.count)
            .map(|i| {
                let robot = robots[rng.random_range(0..robots.len())].clone();
                let stride = rng.random_range(r.stride[0]..=r.stride[1]);
                let steps = rng.random_range(r.steps[0]..=r.steps[1]);
                let height = rng.random_range(r.step_height[0]..=r.step_height[1]);
                let yaw = rng.random_range(r.yaw[0]..=r.yaw[1]);
                let mu = rng.random_range(r.mu[0]..=r.mu[1]);
                let first_foot = if rng.random_bool(0.5) {
                    Foot::Right
                } else {
                    Foot::Left
                };
                let sequence = match self.kind {
                    FamilyKind::Walk => WalkParams {
                        stride,
                        steps,
                        first_foot,
                        foot: robot.foot,
                        mu,
                        ..WalkParams::default()
                    }
                    .build()?,
                    FamilyKind::Stairs => StairsParams {
                        step_height: height,
                        step_length: stride,
                        steps,
                        first_foot,
                        gait: StairGait::StepTo,
                        foot: robot.foot,
                        mu,
                        durations: SupportDurations {
                            single: 1.4,
                            double: 0.2,
                            ..SupportDurations::default()
                        },
                        ..StairsParams::default()
                    }
                    .build()?,
                };
                let mut s = Scenario::with(&format!("{kind}-{i:04}"), robot, sequence);
                s.intervals_per_second = r.intervals_per_second;
                rotate_about_z(&mut s.sequence, yaw);
                s.validate()?;
                Ok(s)
            })
            .collect()
    }
}

/// Turns every contact of `sequence` by `yaw` about the world's vertical axis through the origin.
pub fn rotate_about_z(sequence: &mut ContactSequence, yaw: f64) {
    let rz: Matrix3<f64> = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
    for contact in sequence.phases.iter_mut().flat_map(|p| &mut p.contacts) {
        let p = &contact.placement;
        let r = rz * p.rotation_matrix();
        let t = rz * p.translation_vector();
        contact.placement = Placement::from_matrix(&r, t.into());
    }
}

fn invalid(field: &str, value: String, reason: &str) -> LocomotionError {
    LocomotionError::InvalidSetting {
        field: format!("family.ranges.{field}"),
        value,
        reason: reason.into(),
    }
}

fn check_range(field: &str, lo: f64, hi: f64) -> Result<(), LocomotionError> {
    if lo.is_finite() && hi.is_finite() && lo <= hi {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("[{lo}, {hi}]"),
            "finite, low <= high",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_keeps_distances_between_contacts() {
        // A rigid turn of the whole motion: every contact keeps its distance to every other one
        // (to rounding, 1e-12 m) and its height.
        let s = Scenario::walk(RobotSpec::talos()).unwrap();
        let mut turned = s.sequence.clone();
        rotate_about_z(&mut turned, 0.7);
        let pos = |q: &ContactSequence| -> Vec<Vector3<f64>> {
            q.phases
                .iter()
                .flat_map(|p| &p.contacts)
                .map(|c| c.placement.translation_vector())
                .collect()
        };
        let (a, b) = (pos(&s.sequence), pos(&turned));
        for i in 0..a.len() {
            assert!((a[i].z - b[i].z).abs() < 1e-12);
            for j in 0..a.len() {
                assert!(((a[i] - a[j]).norm() - (b[i] - b[j]).norm()).abs() < 1e-12);
            }
        }
        assert!(turned.validate().is_ok());
    }

    #[test]
    fn draws_stay_in_their_ranges_and_bad_ranges_name_their_field() {
        let spec: FamilySpec = "stairs:20".parse().unwrap();
        let lib = spec.generate(3).unwrap();
        assert_eq!(lib.len(), 20);
        assert_ne!(
            lib,
            spec.generate(4).unwrap(),
            "another seed, another library"
        );
        for s in &lib {
            assert!(["talos", "hrp2"].contains(&s.robot.name.as_str()));
            for c in s.sequence.phases.iter().flat_map(|p| &p.contacts) {
                assert!((0.5..=1.0).contains(&c.mu), "mu {}", c.mu);
            }
        }
        let mut bad = spec.clone();
        bad.ranges.mu = [1.0, 0.5];
        let e = bad.generate(1).unwrap_err().to_string();
        assert!(e.contains("family.ranges.mu"), "{e}");
        assert!("run:3".parse::<FamilySpec>().is_err());
        assert!("walk:x".parse::<FamilySpec>().is_err());
    }
}
