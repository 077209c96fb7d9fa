//! Scenario generators: flat walking, stairs, and stairs with a handrail.
//!
//! Conventions shared by all generators: x is the walking direction, z is up, the feet start side by side
//! at `x = 0`, `y = +-foot_spacing / 2` (left foot at `+y`), flat on the floor (`z = 0`). Each phase's
//! duration comes from [`SupportDurations`] by the number of active contacts (1 = single, 2 = double,
//! 3 or more = triple support), except the first and last phases, which use `initial` / `final` when set.
use serde::{Deserialize, Serialize};

use super::{Contact, ContactError, ContactPhase, ContactSequence};

/// Rectangular sole size (length along x, width along y), in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FootSize {
    /// Length (m).
    pub length: f64,
    /// Width (m).
    pub width: f64,
}

impl FootSize {
    /// TALOS-class sole, 0.21 x 0.13 m.
    pub const TALOS: Self = Self {
        length: 0.21,
        width: 0.13,
    };
    /// HRP-2-class sole, 0.24 x 0.14 m.
    pub const HRP2: Self = Self {
        length: 0.24,
        width: 0.14,
    };
}

impl Default for FootSize {
    fn default() -> Self {
        Self::TALOS
    }
}

/// Which foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Foot {
    /// `left_foot`, at `+y`.
    Left,
    /// `right_foot`, at `-y`.
    Right,
}

impl Foot {
    /// The end-effector name.
    pub fn effector(self) -> &'static str {
        match self {
            Self::Left => "left_foot",
            Self::Right => "right_foot",
        }
    }

    /// The other foot.
    pub fn other(self) -> Self {
        match self {
            Self::Left => Self::Right,
            Self::Right => Self::Left,
        }
    }

    /// Lateral sign (+1 left, -1 right).
    pub fn side(self) -> f64 {
        match self {
            Self::Left => 1.0,
            Self::Right => -1.0,
        }
    }
}

/// Phase durations by number of active contacts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SupportDurations {
    /// One contact (s).
    pub single: f64,
    /// Two contacts (s).
    pub double: f64,
    /// Three or more contacts (s).
    pub triple: f64,
    /// Override for the first phase (s).
    #[serde(default)]
    pub initial: Option<f64>,
    /// Override for the last phase (s).
    #[serde(default, rename = "final")]
    pub final_: Option<f64>,
    /// Relative half-width of optional duration bounds: `Some(0.3)` gives `[0.7 T, 1.3 T]` on every phase.
    #[serde(default)]
    pub bounds_fraction: Option<f64>,
}

impl Default for SupportDurations {
    fn default() -> Self {
        Self {
            single: 1.2,
            double: 0.4,
            triple: 0.4,
            initial: Some(1.0),
            final_: Some(1.0),
            bounds_fraction: None,
        }
    }
}

impl SupportDurations {
    fn validate(&self) -> Result<(), ContactError> {
        let check = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ContactError::InvalidParameter {
                    field,
                    value: v,
                    reason: "a duration must be finite and > 0",
                })
            }
        };
        check("single", self.single)?;
        check("double", self.double)?;
        check("triple", self.triple)?;
        if let Some(v) = self.initial {
            check("initial", v)?;
        }
        if let Some(v) = self.final_ {
            check("final", v)?;
        }
        if let Some(f) = self.bounds_fraction
            && !(f.is_finite() && (0.0..1.0).contains(&f))
        {
            return Err(ContactError::InvalidParameter {
                field: "bounds_fraction",
                value: f,
                reason: "must lie in [0, 1)",
            });
        }
        Ok(())
    }

    fn by_count(&self, count: usize) -> f64 {
        match count {
            0 | 1 => self.single,
            2 => self.double,
            _ => self.triple,
        }
    }

    /// Assigns durations (and bounds) to phases given as contact sets.
    fn assign(&self, sets: Vec<(Vec<Contact>, Option<f64>)>) -> Vec<ContactPhase> {
        let n = sets.len();
        sets.into_iter()
            .enumerate()
            .map(|(k, (contacts, over))| {
                let mut d = over.unwrap_or_else(|| self.by_count(contacts.len()));
                if k == 0
                    && let Some(v) = self.initial
                {
                    d = v;
                }
                if k + 1 == n
                    && let Some(v) = self.final_
                {
                    d = v;
                }
                ContactPhase {
                    contacts,
                    duration: d,
                    duration_bounds: self.bounds_fraction.map(|f| [d * (1.0 - f), d * (1.0 + f)]),
                }
            })
            .collect()
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ContactError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ContactError::InvalidParameter {
            field,
            value: v,
            reason: "must be finite and > 0",
        })
    }
}

fn finite(field: &'static str, v: f64) -> Result<(), ContactError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ContactError::InvalidParameter {
            field,
            value: v,
            reason: "must be finite",
        })
    }
}

/// Flat-ground walking.
///
/// `stride` is the distance a foot travels in a regular step; every step lands the moving foot `stride / 2`
/// ahead of the stance foot, so the first step is a half step and the feet alternate. With
/// `close_last_step` the last step instead lands the moving foot beside the stance foot. Each step is a
/// single support followed by a double support. Example (thesis Exp. 1, `long-steps`): `stride = 0.9`,
/// `steps = 4`, first foot right: right to 0.45, left to 0.90, right to 1.35, left closes at 1.35.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WalkParams {
    /// Per-foot travel of a regular step (m).
    pub stride: f64,
    /// Number of single supports (steps).
    pub steps: usize,
    /// Lateral distance between the foot centres (m).
    pub foot_spacing: f64,
    /// The foot that moves first.
    pub first_foot: Foot,
    /// Whether the last step closes (lands beside the stance foot).
    pub close_last_step: bool,
    /// Sole size.
    pub foot: FootSize,
    /// Friction coefficient of the floor.
    pub mu: f64,
    /// Phase durations.
    pub durations: SupportDurations,
}

impl Default for WalkParams {
    fn default() -> Self {
        Self {
            stride: 0.5,
            steps: 6,
            foot_spacing: 0.19,
            first_foot: Foot::Right,
            close_last_step: true,
            foot: FootSize::TALOS,
            mu: 0.7,
            durations: SupportDurations::default(),
        }
    }
}

impl WalkParams {
    /// Builds the sequence: initial double support, then `steps` x (single, double).
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] for a non-positive stride, spacing, size, mu or duration, zero steps.
    pub fn build(&self) -> Result<ContactSequence, ContactError> {
        finite("stride", self.stride)?;
        positive("foot_spacing", self.foot_spacing)?;
        positive("foot.length", self.foot.length)?;
        positive("foot.width", self.foot.width)?;
        positive("mu", self.mu)?;
        if self.steps == 0 {
            return Err(ContactError::InvalidParameter {
                field: "steps",
                value: 0.0,
                reason: "need at least one step",
            });
        }
        self.durations.validate()?;
        let foot = |f: Foot, x: f64| {
            Contact::foot(
                f.effector(),
                self.foot,
                [x, f.side() * 0.5 * self.foot_spacing, 0.0],
                0.0,
                self.mu,
            )
        };
        let mut x = [0.0_f64; 2]; // [left, right]
        let idx = |f: Foot| usize::from(f == Foot::Right);
        let mut sets = vec![(vec![foot(Foot::Left, x[0]), foot(Foot::Right, x[1])], None)];
        let mut moving = self.first_foot;
        for k in 0..self.steps {
            let stance = moving.other();
            sets.push((vec![foot(stance, x[idx(stance)])], None));
            let closing = self.close_last_step && k + 1 == self.steps;
            x[idx(moving)] = x[idx(stance)] + if closing { 0.0 } else { 0.5 * self.stride };
            sets.push((vec![foot(Foot::Left, x[0]), foot(Foot::Right, x[1])], None));
            moving = stance;
        }
        ContactSequence::new(self.durations.assign(sets))
    }
}

/// How the feet climb the stairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StairGait {
    /// One foot per stair, alternating; the last step brings the trailing foot beside the leading one.
    Alternating,
    /// Both feet on every stair (leading foot up, trailing foot beside it).
    StepTo,
}

/// A straight staircase. Stair `k` (k = 1..=steps) has its tread centre at `x = k * step_length` and
/// height `k * step_height`; the floor is stair 0 and the risers sit at `x = (k - 1/2) step_length`.
/// Feet are placed at the tread centres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StairsParams {
    /// Riser height (m); negative goes down.
    pub step_height: f64,
    /// Tread length (m).
    pub step_length: f64,
    /// Number of stairs.
    pub steps: usize,
    /// Lateral distance between the foot centres (m).
    pub foot_spacing: f64,
    /// The foot that moves first.
    pub first_foot: Foot,
    /// Gait.
    pub gait: StairGait,
    /// Sole size.
    pub foot: FootSize,
    /// Friction coefficient of the treads.
    pub mu: f64,
    /// Phase durations.
    pub durations: SupportDurations,
}

impl Default for StairsParams {
    fn default() -> Self {
        Self {
            step_height: 0.10,
            step_length: 0.30,
            steps: 6,
            foot_spacing: 0.19,
            first_foot: Foot::Right,
            gait: StairGait::Alternating,
            foot: FootSize::HRP2,
            mu: 0.7,
            durations: SupportDurations {
                single: 1.4,
                double: 0.2,
                ..SupportDurations::default()
            },
        }
    }
}

impl StairsParams {
    fn check(&self) -> Result<(), ContactError> {
        finite("step_height", self.step_height)?;
        positive("step_length", self.step_length)?;
        positive("foot_spacing", self.foot_spacing)?;
        positive("foot.length", self.foot.length)?;
        positive("foot.width", self.foot.width)?;
        positive("mu", self.mu)?;
        if self.steps == 0 {
            return Err(ContactError::InvalidParameter {
                field: "steps",
                value: 0.0,
                reason: "need at least one stair",
            });
        }
        self.durations.validate()
    }

    /// The stair each swing lands on, in order, with the moving foot.
    fn swings(&self) -> Vec<(Foot, usize)> {
        let mut out = Vec::new();
        let mut moving = self.first_foot;
        match self.gait {
            StairGait::Alternating => {
                for k in 1..=self.steps {
                    out.push((moving, k));
                    moving = moving.other();
                }
                out.push((moving, self.steps));
            }
            StairGait::StepTo => {
                for k in 1..=self.steps {
                    out.push((moving, k));
                    out.push((moving.other(), k));
                }
            }
        }
        out
    }

    fn foot_on(&self, f: Foot, stair: usize) -> Contact {
        let k = stair as f64;
        Contact::foot(
            f.effector(),
            self.foot,
            [
                k * self.step_length,
                f.side() * 0.5 * self.foot_spacing,
                k * self.step_height,
            ],
            0.0,
            self.mu,
        )
    }

    /// Builds the sequence: initial double support, then for each swing a single and a double support.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] for invalid dimensions, mu or durations, or zero stairs.
    pub fn build(&self) -> Result<ContactSequence, ContactError> {
        self.check()?;
        let mut stair = [0usize; 2];
        let idx = |f: Foot| usize::from(f == Foot::Right);
        let both = |s: &[usize; 2]| {
            vec![
                self.foot_on(Foot::Left, s[0]),
                self.foot_on(Foot::Right, s[1]),
            ]
        };
        let mut sets = vec![(both(&stair), None)];
        for (moving, k) in self.swings() {
            let stance = moving.other();
            sets.push((vec![self.foot_on(stance, stair[idx(stance)])], None));
            stair[idx(moving)] = k;
            sets.push((both(&stair), None));
        }
        ContactSequence::new(self.durations.assign(sets))
    }
}

/// Which hand(s) hold a handrail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandrailSide {
    /// `left_hand` on a rail at `+y`.
    Left,
    /// `right_hand` on a rail at `-y`.
    Right,
    /// Both hands, one rail on each side (four contacts in the double-foot phases).
    Both,
}

impl HandrailSide {
    fn hands(self) -> &'static [(&'static str, f64)] {
        match self {
            Self::Left => &[("left_hand", 1.0)],
            Self::Right => &[("right_hand", -1.0)],
            Self::Both => &[("left_hand", 1.0), ("right_hand", -1.0)],
        }
    }
}

/// Stairs with a handrail along them. The rail runs parallel to the stair slope at `height` above the
/// stair-0 tread at `x = 0` (rail height `height + x * step_height / step_length`), at `|y| = offset`.
/// A hand grasps the rail as a point contact whose cone axis is `hand_normal` (default up) with
/// friction `hand_mu`. The hand grasps at `x = mean feet x + hand_ahead` and moves again after every
/// `regrasp_every` foot swings, in a phase with the two feet only (duration `hand_move`, or the double
/// support duration). Typical sequence: triple, (foot + hand) double, triple, feet-only double, triple, ...
/// With [`StairGait::StepTo`] and a regrasp after every swing the grasp advances half a stair each time:
/// `hand_ahead` ahead of the trailing foot while the leading foot swings, `hand_ahead - step_length / 2`
/// from the leading foot while the trailing foot joins it (0.1 m and -0.05 m by default: beside the stance
/// foot either way).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandrailParams {
    /// The staircase and feet.
    pub stairs: StairsParams,
    /// Which hand(s).
    pub side: HandrailSide,
    /// Rail height above the stair nosing line (m).
    pub height: f64,
    /// Lateral offset of the rail from the mid-line (m).
    pub offset: f64,
    /// Grasp point ahead of the feet midpoint (m).
    pub hand_ahead: f64,
    /// Hand-rail friction coefficient (a closed gripper holds well: 1.0 by default).
    pub hand_mu: f64,
    /// Axis of the hand's friction cone in world frame.
    pub hand_normal: [f64; 3],
    /// Regrasp after this many swings (0: never regrasp).
    pub regrasp_every: usize,
    /// Duration of a hand-move phase (s); `None` uses the double-support duration.
    pub hand_move: Option<f64>,
}

impl Default for HandrailParams {
    fn default() -> Self {
        Self {
            stairs: StairsParams {
                step_height: 0.15,
                steps: 4,
                durations: SupportDurations {
                    single: 1.8,
                    double: 1.8,
                    triple: 0.4,
                    ..SupportDurations::default()
                },
                ..StairsParams::default()
            },
            side: HandrailSide::Right,
            height: 0.9,
            offset: 0.45,
            hand_ahead: 0.1,
            hand_mu: 1.0,
            hand_normal: [0.0, 0.0, 1.0],
            regrasp_every: 1,
            hand_move: None,
        }
    }
}

impl HandrailParams {
    /// Builds the sequence (see the type's docs for the phase pattern).
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] or [`ContactError::InvalidNormal`] for invalid inputs.
    pub fn build(&self) -> Result<ContactSequence, ContactError> {
        let s = &self.stairs;
        s.check()?;
        finite("height", self.height)?;
        positive("offset", self.offset)?;
        finite("hand_ahead", self.hand_ahead)?;
        positive("hand_mu", self.hand_mu)?;
        if let Some(v) = self.hand_move {
            positive("hand_move", v)?;
        }
        let slope = s.step_height / s.step_length;
        let hands = |feet_x: f64| -> Result<Vec<Contact>, ContactError> {
            let x = feet_x + self.hand_ahead;
            self.side
                .hands()
                .iter()
                .map(|&(name, side)| {
                    Contact::point(
                        name,
                        [x, side * self.offset, self.height + x * slope],
                        self.hand_normal,
                        self.hand_mu,
                    )
                })
                .collect()
        };
        let idx = |f: Foot| usize::from(f == Foot::Right);
        let mut stair = [0usize; 2];
        let feet =
            |st: &[usize; 2]| vec![s.foot_on(Foot::Left, st[0]), s.foot_on(Foot::Right, st[1])];
        let mid_x = |st: &[usize; 2]| 0.5 * (st[0] + st[1]) as f64 * s.step_length;
        let mut hand = hands(mid_x(&stair))?;
        let with = |mut a: Vec<Contact>, b: &[Contact]| {
            a.extend_from_slice(b);
            a
        };
        let mut sets = vec![(with(feet(&stair), &hand), None)];
        let swings = s.swings();
        let n = swings.len();
        for (j, (moving, k)) in swings.into_iter().enumerate() {
            let stance = moving.other();
            sets.push((
                with(vec![s.foot_on(stance, stair[idx(stance)])], &hand),
                None,
            ));
            stair[idx(moving)] = k;
            sets.push((with(feet(&stair), &hand), None));
            if self.regrasp_every > 0 && (j + 1) % self.regrasp_every == 0 && j + 1 < n {
                sets.push((
                    feet(&stair),
                    Some(self.hand_move.unwrap_or(s.durations.double)),
                ));
                hand = hands(mid_x(&stair))?;
                sets.push((with(feet(&stair), &hand), None));
            }
        }
        ContactSequence::new(s.durations.assign(sets))
    }
}
