//! Robot models: an immutable [`RobotModel`] (tree, joint placements, inertias, limits, frames,
//! collision geometry, reference configurations) and a working [`RobotData`] created once from it,
//! following Pinocchio's Model/Data split. Algorithms are free functions in [`crate::kinematics`].
//!
//! # Conventions
//! - One body per moving joint; links attached by `fixed` joints are merged into their parent body
//!   (inertias combined) and kept as [`Frame`]s. Every URDF link is a frame, named as the link.
//! - Configuration `q` (length `nq`) and velocity `v` (length `nv`). A free-floating base comes first:
//!   `q[0..7] = [x y z qx qy qz qw]` (position of the base origin in the world, unit quaternion of the
//!   base orientation), `v[0..6] = [v_lin, omega]`, the base twist expressed in the **base (local) frame**,
//!   as in Pinocchio: `v_lin` is the velocity of the base origin in base coordinates. Then one entry per
//!   revolute, continuous (an angle, `nq = 1`) or prismatic joint, in depth-first order of the tree.
//! - Jacobians have rows `[linear; angular]`, as Pinocchio.
//! - URDF `mimic` tags are not modelled: a mimicking revolute joint is an independent coordinate,
//!   with a [`ModelWarning`] naming it (TALOS' mimicking finger joints are `fixed`, so they merge). A continuous joint is one angle (`nq = 1`),
//!   not Pinocchio's `(cos, sin)` pair.
mod builtin;
mod description;
pub mod spatial;
mod srdf;
mod urdf;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use builtin::{
    AnthropometricParams, HalfSitting, HumanoidPreset, JointEfforts, SEGMENT_TABLE, SegmentRow,
};
pub use description::{
    CollisionDesc, DescJointType, GeometryShape, InertialDesc, JointDesc, LinkDesc,
    RobotDescription,
};
pub use spatial::{M3, Placement, V3};
pub use srdf::Srdf;
pub use urdf::{MAX_FILE_BYTES, MAX_MAGNITUDE, MAX_XML_DEPTH, MeshLookup, PackageResolver};

use spatial::Scalar;

/// Errors of the model layer (loading, lookups, dimensions).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A file does not exist.
    #[error("{file}: file not found")]
    MissingFile {
        /// The path.
        file: PathBuf,
    },
    /// A file could not be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// The path.
        file: PathBuf,
        /// The system's message.
        message: String,
    },
    /// Malformed XML.
    #[error("{file}: malformed XML at line {line}, column {column}: {message}")]
    Xml {
        /// The file (or `<string>`).
        file: String,
        /// Line (1-based).
        line: u32,
        /// Column (1-based).
        column: u32,
        /// The parser's message.
        message: String,
    },
    /// A URDF element is invalid (message from the URDF parser or from validation).
    #[error("{file}: element <{element}>: {problem}")]
    InvalidElement {
        /// The file.
        file: String,
        /// The element, e.g. `joint name="knee"`.
        element: String,
        /// What is wrong.
        problem: String,
    },
    /// A joint type this library does not handle (or misspelt).
    #[error("{file}: joint `{joint}` has unknown or unsupported type `{joint_type}`")]
    UnknownJointType {
        /// The file.
        file: String,
        /// The joint name.
        joint: String,
        /// The type attribute as written.
        joint_type: String,
    },
    /// A link that needs an `<inertial>` has none.
    #[error("{file}: link `{link}` has no <inertial> but is moved by joint `{joint}`")]
    MissingInertial {
        /// The file.
        file: String,
        /// The link.
        link: String,
        /// The joint moving it.
        joint: String,
    },
    /// An attribute of a URDF element is invalid (not a number, not finite, out of its domain).
    #[error("{file}:{line}: <{element}> attribute `{attribute}` = \"{value}\": {problem}")]
    InvalidAttribute {
        /// The file.
        file: String,
        /// Line of the element (1-based).
        line: u32,
        /// The element, with its ancestors: `link name="thigh"/inertial/mass`.
        element: String,
        /// The attribute.
        attribute: &'static str,
        /// Its value as written (at most 80 characters).
        value: String,
        /// What is wrong.
        problem: String,
    },
    /// A mesh file could not be parsed or gives no convex hull.
    #[error("{file}: mesh unusable: {problem}")]
    BadMesh {
        /// The mesh file.
        file: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A reference configuration gives the wrong number of values for a joint.
    #[error(
        "{file}: group_state `{config}`, joint `{joint}`: expected {expected} value(s), got `{value}`"
    )]
    BadJointValue {
        /// The SRDF file.
        file: String,
        /// The configuration.
        config: String,
        /// The joint name.
        joint: String,
        /// The number of values expected.
        expected: usize,
        /// The value attribute as written.
        value: String,
    },
    /// The kinematic tree is malformed.
    #[error("{file}: bad kinematic tree: {problem}")]
    BadTree {
        /// The file.
        file: String,
        /// What is wrong.
        problem: String,
    },
    /// No frame of this name.
    #[error("unknown frame `{name}`")]
    UnknownFrame {
        /// The name asked for.
        name: String,
    },
    /// No reference configuration of this name.
    #[error("unknown reference configuration `{name}` (known: {known:?})")]
    UnknownConfiguration {
        /// The name asked for.
        name: String,
        /// The known names.
        known: Vec<String>,
    },
    /// A vector has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A parameter is out of its domain.
    #[error("{what}: invalid value {value}")]
    InvalidValue {
        /// Which parameter.
        what: &'static str,
        /// The value.
        value: f64,
    },
}

/// Something a robot file says that stride uses differently or leaves out, reported while the model
/// still loads (the command-line program prints them): a missing collision mesh, SRDF entries for
/// joints the URDF lacks, a `<mimic>` joint moved independently...
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelWarning {
    /// The file concerned.
    pub file: String,
    /// What happened.
    pub message: String,
}

impl std::fmt::Display for ModelWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file, self.message)
    }
}

/// How the root link is attached to the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RootJoint {
    /// A free-floating base (`nq = 7`, `nv = 6`), named `root_joint`.
    #[default]
    FreeFlyer,
    /// The root link is fixed to the world.
    Fixed,
}

/// The kind of a joint (the motion of a body relative to its parent body).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum JointKind {
    /// Free-floating base: `nq = 7`, `nv = 6` (see the module conventions).
    FreeFlyer,
    /// Root anchored to the world: `nq = nv = 0`.
    Anchor,
    /// Rotation about a unit axis of the joint frame. `continuous` joints have infinite limits.
    Revolute {
        /// Unit axis in the joint (child body) frame.
        axis: V3<f64>,
        /// Unbounded (URDF `continuous`).
        continuous: bool,
    },
    /// Translation along a unit axis of the joint frame.
    Prismatic {
        /// Unit axis in the joint (child body) frame.
        axis: V3<f64>,
    },
}

impl JointKind {
    /// Configuration size.
    pub fn nq(&self) -> usize {
        match self {
            JointKind::FreeFlyer => 7,
            JointKind::Anchor => 0,
            _ => 1,
        }
    }
    /// Velocity size.
    pub fn nv(&self) -> usize {
        match self {
            JointKind::FreeFlyer => 6,
            JointKind::Anchor => 0,
            _ => 1,
        }
    }
}

/// A joint: it places body `i` (same index) relative to its parent body.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Joint {
    /// Joint name (URDF name; `root_joint` for the base).
    pub name: String,
    /// Kind and axis.
    pub kind: JointKind,
    /// Parent body (`None` for the root).
    pub parent: Option<usize>,
    /// Placement of the joint frame in the parent body frame (world for the root).
    pub placement: Placement,
    /// First index in `q`.
    pub idx_q: usize,
    /// First index in `v`.
    pub idx_v: usize,
    /// When the axis is `±e_k`: `(k, ±1)`, so kinematics uses an elementary rotation.
    pub(crate) elementary: Option<(usize, f64)>,
    /// Whether `placement.rotation` is the identity.
    pub(crate) identity_rotation: bool,
}

/// Mass, centre of mass and rotational inertia about the centre of mass, in the body frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inertia {
    /// Mass in kg.
    pub mass: f64,
    /// Centre of mass in the body frame.
    pub com: V3<f64>,
    /// Rotational inertia about the centre of mass, body axes.
    pub rotational: M3<f64>,
}

impl Inertia {
    /// No mass.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            com: [0.0; 3],
            rotational: [[0.0; 3]; 3],
        }
    }
    /// This inertia seen from a parent frame in which its frame sits at `m`.
    pub fn transformed(&self, m: &Placement) -> Self {
        let r = &m.rotation;
        Self {
            mass: self.mass,
            com: m.act(&self.com),
            rotational: spatial::mm(&spatial::mm(r, &self.rotational), &spatial::transpose(r)),
        }
    }
    /// Sum of two inertias expressed in the same frame (parallel-axis theorem).
    pub fn combined(&self, other: &Self) -> Self {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            let mut rot = self.rotational;
            for (i, row) in rot.iter_mut().enumerate() {
                for (j, x) in row.iter_mut().enumerate() {
                    *x += other.rotational[i][j];
                }
            }
            return Self {
                mass: 0.0,
                com: [0.0; 3],
                rotational: rot,
            };
        }
        let com = [
            (self.mass * self.com[0] + other.mass * other.com[0]) / m,
            (self.mass * self.com[1] + other.mass * other.com[1]) / m,
            (self.mass * self.com[2] + other.mass * other.com[2]) / m,
        ];
        let mut rot = [[0.0; 3]; 3];
        for part in [self, other] {
            let d = spatial::sub(&part.com, &com);
            let d2 = spatial::dot(&d, &d);
            for i in 0..3 {
                for j in 0..3 {
                    let delta = if i == j { d2 } else { 0.0 };
                    rot[i][j] += part.rotational[i][j] + part.mass * (delta - d[i] * d[j]);
                }
            }
        }
        Self {
            mass: m,
            com,
            rotational: rot,
        }
    }
}

/// A rigid body (after fixed-joint merging), moved by the joint of the same index.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Body {
    /// Name of the URDF link whose frame is the body frame.
    pub name: String,
    /// Combined inertia of the merged links, in the body frame.
    pub inertia: Inertia,
}

/// A named frame attached to a body (every URDF link is one).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Frame {
    /// Name (the link name).
    pub name: String,
    /// The body carrying it.
    pub body: usize,
    /// Placement in the body frame.
    pub placement: Placement,
}

/// Collision geometry of one `<collision>` element, attached to a body.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CollisionGeometry {
    /// The URDF link it belongs to (names used by SRDF disabled pairs).
    pub link: String,
    /// The body carrying it.
    pub body: usize,
    /// Placement of the geometry in the body frame.
    pub placement: Placement,
    /// The shape.
    pub shape: GeometryShape,
}

/// The immutable robot model.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RobotModel {
    /// Robot name.
    pub name: String,
    /// Joints; `joints[i]` moves `bodies[i]`; parents come before children.
    pub joints: Vec<Joint>,
    /// Bodies.
    pub bodies: Vec<Body>,
    /// Frames (URDF links and any added frames).
    pub frames: Vec<Frame>,
    /// Configuration size.
    pub nq: usize,
    /// Velocity size.
    pub nv: usize,
    /// Lower position limits (length `nq`; `-inf` for the base translation, `-1` for the quaternion).
    pub lower_limits: Vec<f64>,
    /// Upper position limits (length `nq`).
    pub upper_limits: Vec<f64>,
    /// Velocity limits (length `nv`, `inf` for the base).
    pub velocity_limits: Vec<f64>,
    /// Effort limits (length `nv`, `inf` for the base).
    pub effort_limits: Vec<f64>,
    /// Collision geometry.
    pub geometries: Vec<CollisionGeometry>,
    /// Link pairs whose collisions are not checked (from an SRDF).
    pub disabled_collisions: Vec<(String, String)>,
    /// Named reference configurations (from an SRDF or built in).
    pub reference_configurations: BTreeMap<String, Vec<f64>>,
    /// What loading the robot's files left out or simplified (see [`ModelWarning`]).
    #[serde(default)]
    pub warnings: Vec<ModelWarning>,
    frame_index: BTreeMap<String, usize>,
}

impl RobotModel {
    /// Total mass.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.mass).sum()
    }

    /// Index of a frame by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] when no frame has this name.
    pub fn frame_id(&self, name: &str) -> Result<usize, ModelError> {
        self.frame_index
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_string(),
            })
    }

    /// Index of a joint by name.
    pub fn joint_id(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Whether the root is a free-floating base.
    pub fn has_free_flyer(&self) -> bool {
        self.joints
            .first()
            .is_some_and(|j| j.kind == JointKind::FreeFlyer)
    }

    /// The neutral configuration: base at the origin with identity rotation, joints at zero
    /// (clamped into their limits).
    pub fn neutral(&self) -> Vec<f64> {
        let mut q = vec![0.0; self.nq];
        for j in &self.joints {
            match j.kind {
                JointKind::FreeFlyer => q[j.idx_q + 6] = 1.0,
                JointKind::Anchor => {}
                _ => {
                    q[j.idx_q] =
                        0.0_f64.clamp(self.lower_limits[j.idx_q], self.upper_limits[j.idx_q])
                }
            }
        }
        q
    }

    /// A named reference configuration (e.g. `half_sitting`).
    ///
    /// # Errors
    /// [`ModelError::UnknownConfiguration`] when absent.
    pub fn reference_configuration(&self, name: &str) -> Result<&[f64], ModelError> {
        self.reference_configurations
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| ModelError::UnknownConfiguration {
                name: name.to_string(),
                known: self.reference_configurations.keys().cloned().collect(),
            })
    }

    /// Adds a frame fixed to the body carrying `parent_frame`, at `placement` relative to that frame.
    /// Create [`RobotData`] after adding frames (its frame placements are sized at creation).
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] for an unknown parent; [`ModelError::InvalidElement`] when the
    /// name is taken.
    pub fn add_frame(
        &mut self,
        name: &str,
        parent_frame: &str,
        placement: Placement,
    ) -> Result<usize, ModelError> {
        let pid = self.frame_id(parent_frame)?;
        if self.frame_index.contains_key(name) {
            return Err(ModelError::InvalidElement {
                file: self.name.clone(),
                element: format!("frame name=\"{name}\""),
                problem: "a frame of this name exists".into(),
            });
        }
        let parent = &self.frames[pid];
        let frame = Frame {
            name: name.to_string(),
            body: parent.body,
            placement: parent.placement.compose(&placement),
        };
        self.frames.push(frame);
        let id = self.frames.len() - 1;
        self.frame_index.insert(name.to_string(), id);
        Ok(id)
    }

    /// Checks the length of a configuration.
    pub(crate) fn check_q<D>(&self, q: &[D]) -> Result<(), ModelError> {
        if q.len() != self.nq {
            return Err(ModelError::DimensionMismatch {
                what: "q",
                expected: self.nq,
                got: q.len(),
            });
        }
        Ok(())
    }

    /// Bodies that are parent and child through a joint (the pairs skipped by collision checking).
    pub fn adjacent_bodies(&self, a: usize, b: usize) -> bool {
        self.joints[a].parent == Some(b) || self.joints[b].parent == Some(a)
    }

    /// The body carrying a link (URDF link name), if any.
    pub fn link_body(&self, link: &str) -> Option<usize> {
        self.frame_index.get(link).map(|&f| self.frames[f].body)
    }

    pub(crate) fn rebuild_index(&mut self) {
        self.frame_index = self
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.name.clone(), i))
            .collect();
    }
}

/// Working values of the algorithms, created once per model and refilled at each call (no
/// allocation after [`RobotData::new`]).
#[derive(Clone, Debug)]
pub struct RobotData {
    /// Body placements in the world (`oMi`).
    pub body_placements: Vec<Placement>,
    /// Frame placements in the world (`oMf`), filled by `update_frame_placements`.
    pub frame_placements: Vec<Placement>,
    /// World joint axes (revolute/prismatic), filled by forward kinematics.
    pub joint_axes: Vec<V3<f64>>,
    /// World centres of mass of the bodies.
    pub body_coms: Vec<V3<f64>>,
    /// Centre of mass of the robot.
    pub com: V3<f64>,
    /// Total mass.
    pub mass: f64,
    /// CoM Jacobian, 3 x nv.
    pub com_jacobian: nalgebra::Matrix3xX<f64>,
    /// Frame Jacobian scratch, 6 x nv.
    pub frame_jacobian: nalgebra::Matrix6xX<f64>,
    /// Centroidal momentum matrix `A_g`, 6 x nv (rows: linear, angular about the CoM).
    pub ag: nalgebra::Matrix6xX<f64>,
    /// Centroidal momentum `h_g = A_g v`.
    pub hg: nalgebra::Vector6<f64>,
    /// Spatial velocity of each body, `[v_O; ω]` in world axes with `v_O` the velocity of the body point
    /// at the world origin (Featherstone's convention), filled by [`crate::kinematics::update_velocities`].
    pub body_velocities: Vec<[f64; 6]>,
    /// Spatial acceleration of each body when every joint acceleration is zero (the velocity-product
    /// terms, `J̇ v` in spatial form), same convention, filled by
    /// [`crate::kinematics::update_velocities`].
    pub body_bias_accelerations: Vec<[f64; 6]>,
    pub(crate) sub_mass: Vec<f64>,
    pub(crate) sub_first: Vec<V3<f64>>,
    pub(crate) sub_inertia: Vec<M3<f64>>,
}

impl RobotData {
    /// Allocates every working value for `model`.
    pub fn new(model: &RobotModel) -> Self {
        let nb = model.bodies.len();
        Self {
            body_placements: vec![Placement::identity(); nb],
            frame_placements: vec![Placement::identity(); model.frames.len()],
            joint_axes: vec![[0.0; 3]; nb],
            body_coms: vec![[0.0; 3]; nb],
            com: [0.0; 3],
            mass: model.total_mass(),
            com_jacobian: nalgebra::Matrix3xX::zeros(model.nv),
            frame_jacobian: nalgebra::Matrix6xX::zeros(model.nv),
            ag: nalgebra::Matrix6xX::zeros(model.nv),
            hg: nalgebra::Vector6::zeros(),
            body_velocities: vec![[0.0; 6]; nb],
            body_bias_accelerations: vec![[0.0; 6]; nb],
            sub_mass: vec![0.0; nb],
            sub_first: vec![[0.0; 3]; nb],
            sub_inertia: vec![[[0.0; 3]; 3]; nb],
        }
    }
}

/// Lifts a configuration to a generic scalar (for dual-number evaluation).
pub fn lift_configuration<D: Scalar>(q: &[f64]) -> Vec<D> {
    q.iter().map(|&x| D::from(x)).collect()
}
