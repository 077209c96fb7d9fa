//! Contacts, contact phases and contact sequences (thesis §4.2.1), with friction cones.
//!
//! A [`Contact`] is an end effector (`left_foot`, `right_hand`, or any robot frame name) touching the
//! environment through a [`ContactSurface`]: a rectangular patch (four vertices in the surface frame,
//! normal = the frame's z axis) or a single point (e.g. a gripper closed on a handrail, whose "normal" is the
//! z axis of its placement). Every vertex of a patch carries the Lorentz friction cone of the contact
//! (coefficient `mu`), as in Fig. 4.1 of the thesis.
//!
//! A [`ContactPhase`] is a constant set of active contacts with a duration (and optional bounds for the
//! OCP's phase-duration variables); a [`ContactSequence`] is the concatenation of phases. All of them are
//! serde types meant to be written by hand as JSON; [`ContactSequence::from_json`] validates on load.
//!
//! The scenario [`generators`] build flat walking, stairs and stairs-with-handrail sequences.

pub mod cone;
pub mod generators;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

pub use cone::{FrictionCone, LorentzCone3};
pub use generators::{
    Foot, FootSize, HandrailParams, HandrailSide, StairGait, StairsParams, SupportDurations,
    WalkParams,
};

/// Errors raised while building or loading contacts and sequences.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ContactError {
    /// A friction coefficient that is not strictly positive and finite.
    #[error("contact `{contact}`: friction coefficient mu = {mu} must be finite and > 0")]
    InvalidFriction {
        /// Name of the contact.
        contact: String,
        /// The offending value.
        mu: f64,
    },
    /// A placement entry that is NaN or infinite.
    #[error("contact `{contact}`: placement field `{field}` is not finite ({value})")]
    NonFinitePlacement {
        /// Name of the contact.
        contact: String,
        /// `rotation[i][j]` or `translation[i]`.
        field: String,
        /// The offending value.
        value: f64,
    },
    /// A rotation that is not orthonormal with determinant +1.
    #[error(
        "contact `{contact}`: rotation is not a proper orthonormal matrix (deviation max(|R'R - I|, |det R - 1|) = {error:.3e}, det = {det:.6})"
    )]
    NonOrthonormalRotation {
        /// Name of the contact.
        contact: String,
        /// `max(max |R^T R - I|, |det R - 1|)`.
        error: f64,
        /// Determinant of R.
        det: f64,
    },
    /// A patch vertex that is not finite.
    #[error("contact `{contact}`: vertex {index} is not finite")]
    NonFiniteVertex {
        /// Name of the contact.
        contact: String,
        /// Vertex index.
        index: usize,
    },
    /// Two contact points at the same location (a degenerate patch, or two contacts on top of each other).
    #[error("`{what}`: points {first} and {second} coincide (distance {distance:.3e} m)")]
    CoincidentPoints {
        /// Where: a contact name, or `phase K`.
        what: String,
        /// Index of the first point.
        first: usize,
        /// Index of the second point.
        second: usize,
        /// Their distance.
        distance: f64,
    },
    /// A patch whose four vertices do not span an area (collinear points).
    #[error("contact `{contact}`: patch vertices are collinear (area {area:.3e} m^2)")]
    DegeneratePatch {
        /// Name of the contact.
        contact: String,
        /// The polygon area.
        area: f64,
    },
    /// A normal vector of zero length or not finite.
    #[error("contact `{contact}`: normal {normal:?} is not a finite non-zero vector")]
    InvalidNormal {
        /// Name of the contact.
        contact: String,
        /// The offending normal.
        normal: [f64; 3],
    },
    /// An empty end-effector name.
    #[error("a contact has an empty end-effector name")]
    EmptyName,
    /// The same end effector twice in one phase.
    #[error("phase {phase}: end effector `{effector}` appears twice")]
    DuplicateEffector {
        /// Phase index.
        phase: usize,
        /// The repeated name.
        effector: String,
    },
    /// A phase with no active contact (flight phases are not modelled: the CWC would be `{0}`).
    #[error("phase {phase} has no contact")]
    EmptyPhase {
        /// Phase index.
        phase: usize,
    },
    /// A sequence with no phase.
    #[error("the contact sequence has no phase")]
    EmptySequence,
    /// A duration that is not finite and > 0, or bounds that do not bracket it.
    #[error("phase {phase}: invalid duration {duration} (bounds {bounds:?})")]
    InvalidDuration {
        /// Phase index.
        phase: usize,
        /// The duration.
        duration: f64,
        /// The bounds, if any.
        bounds: Option<[f64; 2]>,
    },
    /// A generator parameter out of range.
    #[error("generator parameter `{field}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is expected.
        reason: &'static str,
    },
    /// A phase index beyond the sequence.
    #[error("phase index {index} out of range (the sequence has {len} phases)")]
    PhaseOutOfRange {
        /// Requested index.
        index: usize,
        /// Number of phases.
        len: usize,
    },
    /// JSON that does not parse into a sequence.
    #[error("invalid scenario JSON: {0}")]
    Json(String),
}

/// Tolerance on a rotation read from a file (hand-written JSON has ~6 digits): the one rotation
/// tolerance of every check ([`crate::model::spatial::ROTATION_TOLERANCE`], on
/// [`rotation_deviation`](crate::model::spatial::rotation_deviation)).
pub const ROTATION_TOLERANCE: f64 = crate::model::spatial::ROTATION_TOLERANCE;
/// Two contact points closer than this (m) are considered coincident.
pub const COINCIDENT_DISTANCE: f64 = 1e-6;

/// A rigid placement in SE(3): `x_world = rotation * x_local + translation`.
///
/// `rotation` is stored row by row (`rotation[i][j]` = R_ij) so a JSON file reads like the matrix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Rotation matrix, rows first.
    pub rotation: [[f64; 3]; 3],
    /// Translation (m).
    pub translation: [f64; 3],
}

impl Placement {
    /// The identity rotation at `translation`.
    pub fn from_translation(translation: [f64; 3]) -> Self {
        Self {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation,
        }
    }

    /// A placement whose z axis is `normal` (normalised), at `translation`. The x axis is the projection of
    /// world x on the plane (or world y when the normal is along x), so the frame is deterministic.
    ///
    /// # Errors
    /// [`ContactError::InvalidNormal`] for a zero or non-finite normal.
    pub fn from_normal(
        contact: &str,
        translation: [f64; 3],
        normal: [f64; 3],
    ) -> Result<Self, ContactError> {
        let n = Vector3::from(normal);
        let norm = n.norm();
        if !norm.is_finite() || norm < 1e-12 {
            return Err(ContactError::InvalidNormal {
                contact: contact.to_string(),
                normal,
            });
        }
        let z = n / norm;
        let seed = if z.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let x = (seed - z * z.dot(&seed)).normalize();
        let y = z.cross(&x);
        let r = Matrix3::from_columns(&[x, y, z]);
        Ok(Self::from_matrix(&r, translation))
    }

    /// From a nalgebra rotation matrix.
    pub fn from_matrix(r: &Matrix3<f64>, translation: [f64; 3]) -> Self {
        let mut rotation = [[0.0; 3]; 3];
        for (i, row) in rotation.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = r[(i, j)];
            }
        }
        Self {
            rotation,
            translation,
        }
    }

    /// The rotation as a nalgebra matrix.
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }

    /// The translation as a nalgebra vector.
    pub fn translation_vector(&self) -> Vector3<f64> {
        Vector3::from(self.translation)
    }

    /// Maps a point of the local frame to the world frame.
    pub fn transform_point(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.rotation_matrix() * local + self.translation_vector()
    }

    /// Checks finiteness and orthonormality.
    ///
    /// # Errors
    /// [`ContactError::NonFinitePlacement`], [`ContactError::NonOrthonormalRotation`].
    pub fn validate(&self, contact: &str) -> Result<(), ContactError> {
        for (i, row) in self.rotation.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if !v.is_finite() {
                    return Err(ContactError::NonFinitePlacement {
                        contact: contact.to_string(),
                        field: format!("rotation[{i}][{j}]"),
                        value: v,
                    });
                }
            }
        }
        for (i, &v) in self.translation.iter().enumerate() {
            if !v.is_finite() {
                return Err(ContactError::NonFinitePlacement {
                    contact: contact.to_string(),
                    field: format!("translation[{i}]"),
                    value: v,
                });
            }
        }
        let r = self.rotation_matrix();
        let error = crate::model::spatial::rotation_deviation(&self.rotation);
        let det = r.determinant();
        if error.is_nan() || error > ROTATION_TOLERANCE {
            return Err(ContactError::NonOrthonormalRotation {
                contact: contact.to_string(),
                error,
                det,
            });
        }
        Ok(())
    }
}

/// The geometry of a contact in its own frame (z = outward normal of the environment surface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
#[serde(deny_unknown_fields)]
pub enum ContactSurface {
    /// A planar patch: four vertices `(x, y)` in the surface frame (z = 0), each a contact point.
    Rectangle {
        /// The vertices, in order around the patch.
        vertices: [[f64; 2]; 4],
    },
    /// A single contact point at the frame origin, with the friction cone around the frame's z axis.
    Point,
}

impl ContactSurface {
    /// A centred `length x width` rectangle (length along x).
    pub fn rectangle(length: f64, width: f64) -> Self {
        let (a, b) = (0.5 * length, 0.5 * width);
        Self::Rectangle {
            vertices: [[a, b], [-a, b], [-a, -b], [a, -b]],
        }
    }

    /// Number of contact points.
    pub fn point_count(&self) -> usize {
        match self {
            Self::Rectangle { .. } => 4,
            Self::Point => 1,
        }
    }
}

/// One active contact: an end effector on a surface with a friction coefficient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    /// End-effector name (`left_foot`, `right_foot`, `left_hand`, `right_hand` or a robot frame name).
    pub effector: String,
    /// Geometry in the surface frame.
    pub surface: ContactSurface,
    /// Placement of the surface frame in the world.
    pub placement: Placement,
    /// Coulomb friction coefficient.
    pub mu: f64,
}

impl Contact {
    /// A rectangular foot of `size` centred at `center`, flat (surface normal = world z), yawed by `yaw`.
    pub fn foot(effector: &str, size: FootSize, center: [f64; 3], yaw: f64, mu: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        Self {
            effector: effector.to_string(),
            surface: ContactSurface::rectangle(size.length, size.width),
            placement: Placement::from_matrix(&r, center),
            mu,
        }
    }

    /// A point contact at `position` with friction cone axis `normal`.
    ///
    /// # Errors
    /// [`ContactError::InvalidNormal`] for a zero or non-finite normal.
    pub fn point(
        effector: &str,
        position: [f64; 3],
        normal: [f64; 3],
        mu: f64,
    ) -> Result<Self, ContactError> {
        Ok(Self {
            effector: effector.to_string(),
            surface: ContactSurface::Point,
            placement: Placement::from_normal(effector, position, normal)?,
            mu,
        })
    }

    /// Checks name, friction, placement and geometry.
    ///
    /// # Errors
    /// Any of the geometric [`ContactError`] variants.
    pub fn validate(&self) -> Result<(), ContactError> {
        if self.effector.trim().is_empty() {
            return Err(ContactError::EmptyName);
        }
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return Err(ContactError::InvalidFriction {
                contact: self.effector.clone(),
                mu: self.mu,
            });
        }
        self.placement.validate(&self.effector)?;
        if let ContactSurface::Rectangle { vertices } = &self.surface {
            for (index, v) in vertices.iter().enumerate() {
                if !(v[0].is_finite() && v[1].is_finite()) {
                    return Err(ContactError::NonFiniteVertex {
                        contact: self.effector.clone(),
                        index,
                    });
                }
            }
            for i in 0..4 {
                for j in i + 1..4 {
                    let d = ((vertices[i][0] - vertices[j][0]).powi(2)
                        + (vertices[i][1] - vertices[j][1]).powi(2))
                    .sqrt();
                    if d < COINCIDENT_DISTANCE {
                        return Err(ContactError::CoincidentPoints {
                            what: self.effector.clone(),
                            first: i,
                            second: j,
                            distance: d,
                        });
                    }
                }
            }
            // Shoelace area: collinear vertices make the patch a segment whose wrench cone is degenerate.
            let mut area = 0.0;
            for i in 0..4 {
                let (a, b) = (vertices[i], vertices[(i + 1) % 4]);
                area += a[0] * b[1] - b[0] * a[1];
            }
            let area = 0.5 * area.abs();
            if area < COINCIDENT_DISTANCE * COINCIDENT_DISTANCE {
                return Err(ContactError::DegeneratePatch {
                    contact: self.effector.clone(),
                    area,
                });
            }
        }
        Ok(())
    }

    /// The world-frame friction cones of the contact points (one per vertex, or one for a point).
    pub fn friction_cones(&self) -> Vec<FrictionCone> {
        let r = self.placement.rotation_matrix();
        match &self.surface {
            ContactSurface::Rectangle { vertices } => vertices
                .iter()
                .map(|v| FrictionCone {
                    point: self
                        .placement
                        .transform_point(&Vector3::new(v[0], v[1], 0.0)),
                    rotation: r,
                    mu: self.mu,
                })
                .collect(),
            ContactSurface::Point => {
                vec![FrictionCone {
                    point: self.placement.translation_vector(),
                    rotation: r,
                    mu: self.mu,
                }]
            }
        }
    }

    /// The world position of the surface frame origin (patch centre or point).
    pub fn position(&self) -> Vector3<f64> {
        self.placement.translation_vector()
    }
}

/// A constant set of active contacts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactPhase {
    /// Active contacts.
    pub contacts: Vec<Contact>,
    /// Nominal duration (s).
    pub duration: f64,
    /// Optional `[min, max]` bounds on the duration when the OCP optimises it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_bounds: Option<[f64; 2]>,
}

impl ContactPhase {
    /// A phase with a fixed duration.
    pub fn new(contacts: Vec<Contact>, duration: f64) -> Self {
        Self {
            contacts,
            duration,
            duration_bounds: None,
        }
    }

    /// The contact of an end effector, if active.
    pub fn contact(&self, effector: &str) -> Option<&Contact> {
        self.contacts.iter().find(|c| c.effector == effector)
    }

    /// Every contact point's world friction cone, in contact order.
    pub fn friction_cones(&self) -> Vec<FrictionCone> {
        self.contacts
            .iter()
            .flat_map(Contact::friction_cones)
            .collect()
    }

    /// Checks the contacts (not the duration): at least one, valid, distinct names, no coincident points.
    ///
    /// # Errors
    /// [`ContactError::EmptyPhase`], [`ContactError::DuplicateEffector`], [`ContactError::CoincidentPoints`]
    /// or a contact's own error.
    pub fn validate_contacts(&self, phase: usize) -> Result<(), ContactError> {
        if self.contacts.is_empty() {
            return Err(ContactError::EmptyPhase { phase });
        }
        for (i, c) in self.contacts.iter().enumerate() {
            c.validate()?;
            if self.contacts[..i].iter().any(|o| o.effector == c.effector) {
                return Err(ContactError::DuplicateEffector {
                    phase,
                    effector: c.effector.clone(),
                });
            }
        }
        let cones = self.friction_cones();
        for i in 0..cones.len() {
            for j in i + 1..cones.len() {
                let d = (cones[i].point - cones[j].point).norm();
                if d < COINCIDENT_DISTANCE {
                    return Err(ContactError::CoincidentPoints {
                        what: format!("phase {phase}"),
                        first: i,
                        second: j,
                        distance: d,
                    });
                }
            }
        }
        Ok(())
    }

    /// Checks contacts and duration.
    ///
    /// # Errors
    /// As [`Self::validate_contacts`], plus [`ContactError::InvalidDuration`].
    pub fn validate(&self, phase: usize) -> Result<(), ContactError> {
        self.validate_contacts(phase)?;
        let bad = || ContactError::InvalidDuration {
            phase,
            duration: self.duration,
            bounds: self.duration_bounds,
        };
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(bad());
        }
        if let Some([lo, hi]) = self.duration_bounds
            && !(lo.is_finite()
                && hi.is_finite()
                && lo > 0.0
                && lo <= self.duration
                && self.duration <= hi)
        {
            return Err(bad());
        }
        Ok(())
    }
}

/// A concatenation of contact phases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactSequence {
    /// The phases in time order.
    pub phases: Vec<ContactPhase>,
}

impl ContactSequence {
    /// Builds and validates.
    ///
    /// # Errors
    /// See [`Self::validate`].
    pub fn new(phases: Vec<ContactPhase>) -> Result<Self, ContactError> {
        let s = Self { phases };
        s.validate()?;
        Ok(s)
    }

    /// Checks every phase.
    ///
    /// # Errors
    /// [`ContactError::EmptySequence`] or the first phase error.
    pub fn validate(&self) -> Result<(), ContactError> {
        if self.phases.is_empty() {
            return Err(ContactError::EmptySequence);
        }
        for (k, p) in self.phases.iter().enumerate() {
            p.validate(k)?;
        }
        Ok(())
    }

    /// Parses and validates a JSON scenario file's text.
    ///
    /// # Errors
    /// [`ContactError::Json`] for malformed JSON, otherwise the validation errors.
    pub fn from_json(text: &str) -> Result<Self, ContactError> {
        let s: Self = crate::json::from_str(text).map_err(ContactError::Json)?;
        s.validate()?;
        Ok(s)
    }

    /// Pretty JSON text.
    ///
    /// # Errors
    /// [`ContactError::Json`] if serialisation fails (non-finite numbers cannot be written as JSON).
    pub fn to_json(&self) -> Result<String, ContactError> {
        serde_json::to_string_pretty(self).map_err(|e| ContactError::Json(e.to_string()))
    }

    /// Total duration (s).
    pub fn total_duration(&self) -> f64 {
        self.phases.iter().map(|p| p.duration).sum()
    }

    /// Phase `index`.
    ///
    /// # Errors
    /// [`ContactError::PhaseOutOfRange`].
    pub fn phase(&self, index: usize) -> Result<&ContactPhase, ContactError> {
        self.phases.get(index).ok_or(ContactError::PhaseOutOfRange {
            index,
            len: self.phases.len(),
        })
    }
}
