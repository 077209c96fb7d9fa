//! The multi-contact locomotion OCP of thesis eq. 4.20, assembled from the contact, CWC, occupancy and
//! centroidal layers, and solved by [`ocp::Sqp`].
//!
//! ```text
//! min  Σ_s ∫ w_a ||c_ddot||² + w_L ||l_dot||² - w_o Σ_{i in contact} log p_i(M_i⁻¹ c) dt      (4.20a)
//! s.t. x' = f_s(x, u)   (eq. 4.5 for wrench control, eq. 4.4 for forces; see [`crate::centroidal`])  (4.20b)
//!      u ∈ K_s: inner CWC of phase s as one SOC(6) (wrench), or each point's Lorentz cone SOC(3)      (4.20c)
//!      M_f⁻¹ c ∈ box for every stance foot f (kinematic guard, see [`KinematicBox`])
//!      |M_f⁻¹ c - o_f| <= r_f for every stance foot f (leg reach, see [`scenario::LegReach`])
//!      x(0) = (c_0, 0, 0)                                                                      (4.20d)
//!      x(T) = (c_f, 0, 0), c_ddot(T) = 0, l_dot(T) = 0                                          (4.20e)
//! ```
//!
//! Units: forces and torques in body weight (`m |g|`), `l = L / m` (see [`crate::centroidal`]); lengths in
//! metres, times in seconds. Each contact phase is one [`ocp::Phase`] with its own dynamics and control
//! size; phases chain by state continuity. Cones are native second-order cones of the QP: a point force at
//! the apex of its cone (a foot edge lifting) needs no smoothing.
//!
//! Force control carries the contact wrench as six extra controls tied to the point forces by linking
//! rows (see [`crate::centroidal::CentroidalDynamics`]): the optimum is that of eq. 4.4, and the QP keeps
//! the band of wrench control, the point forces hanging off it as small blocks the interior point
//! eliminates first. `solution.json` therefore holds `(f, tau, f_1..f_K)` per control in force mode;
//! `trajectory.csv` lists the wrench and the per-contact forces in both modes.
//!
//! Every constraint is written at every node of a phase, the last included; with piecewise-constant
//! controls the last node reuses the last interval's control, so the control cones there repeat those of
//! the last interval (harmless for the interior-point QP) and the terminal rest conditions act on it.
// Index loops over parallel small arrays read closer to the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
pub mod batch;
pub mod family;
pub mod figures;
pub mod mpc;
pub mod posture;
pub mod report;
pub mod scenario;

use std::collections::BTreeMap;
use std::io::Write;

use ocp::{
    Affine, Cone, Function, Guess, HessianMode, Phase, PhaseGuess, Problem, ProblemLimits, Scalar,
};
use ocp::{QpSettings, Sqp, SqpSettings, SqpSolution};
use serde::{Deserialize, Serialize};

use crate::centroidal::{CentroidalDynamics, ControlKind, G0, NX, cross};
use crate::contact::{Contact, ContactError, LorentzCone3};
use crate::cwc::{ApproxSettings, CwcError, LorentzApproximation, WrenchCone, WrenchRays};
use crate::occupancy::{GaussianMixture, GmmCost, OccupancyError, OccupancyModel, RigidTransform};

pub use report::{Checks, Summary};
pub use scenario::{
    BUILTIN_SCENARIOS, BoxSettings, KinematicBox, RobotSpec, Scenario, SwingWaypoints, Waypoint,
    WholeBodyInput,
};

/// Errors of the locomotion layer (bad input; solver outcomes are statuses, not errors).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LocomotionError {
    /// Invalid contact data.
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// The CWC approximation of a phase failed.
    #[error("phase {phase}: centroidal wrench cone: {source}")]
    Cwc {
        /// Phase index.
        phase: usize,
        /// The cause.
        source: CwcError,
    },
    /// An occupancy mixture that cannot be used.
    #[error("occupancy mixture of `{effector}`: {source}")]
    Occupancy {
        /// End effector.
        effector: String,
        /// The cause.
        source: OccupancyError,
    },
    /// The OCP layer rejected the assembled problem or guess.
    #[error("OCP: {0}")]
    Ocp(String),
    /// A setting out of range.
    #[error("setting `{field}` = {value} is invalid: {reason}")]
    InvalidSetting {
        /// Field name.
        field: String,
        /// Its value.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// A scenario name that is not bundled.
    #[error(
        "unknown scenario `{name}` (bundled: walk, long-steps, stairs-10cm, stairs-handrail-15cm)"
    )]
    UnknownScenario {
        /// The name given.
        name: String,
    },
    /// A robot name that is not built in.
    #[error("unknown robot `{name}` (built in: hrp2, talos)")]
    UnknownRobot {
        /// The name given.
        name: String,
    },
    /// JSON that does not parse.
    #[error("invalid scenario JSON: {0}")]
    Json(String),
    /// A robot model (URDF, SRDF) that cannot be loaded or used.
    #[error("robot model `{path}`: {message}")]
    Model {
        /// The file (or the model's name).
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Writing a figure or report failed.
    #[error("I/O: {0}")]
    Io(String),
    /// The plan (the full OCP the MPC tracks) did not converge.
    #[error("the plan did not converge ({status}): {message}")]
    PlanNotConverged {
        /// SQP status.
        status: String,
        /// SQP message.
        message: String,
    },
}

impl From<ocp::OcpError> for LocomotionError {
    fn from(e: ocp::OcpError) -> Self {
        Self::Ocp(e.to_string())
    }
}

/// Settings of the OCP (thesis §4.5.1 defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LocomotionSettings {
    /// Control formulation.
    pub control: ControlKind,
    /// Weight `w_a` of `||c_ddot||²` (10 in the thesis).
    pub w_acceleration: f64,
    /// Weight `w_L` of `||l_dot||²`, `l = L/m` (10 in the thesis).
    pub w_angular: f64,
    /// Weight of the occupancy term (1 in the thesis).
    pub w_occupancy: f64,
    /// Use the occupancy term (needs mixtures).
    pub occupancy: bool,
    /// The form of the occupancy term: the thesis's `-Σ log p_i(c)` or a barrier at a level set
    /// (see [`OccupancyCostKind`]).
    #[serde(default)]
    pub occupancy_cost: OccupancyCostKind,
    /// Weight of the nominal-height term `Σ_f (z_f(c) - com_height)²` over the stance feet `f`
    /// (`z_f` the CoM's height in the foot's frame, `com_height` the robot's standing height); 0
    /// leaves it out.
    #[serde(default)]
    pub w_height: f64,
    /// Inner CWC factor alpha (0.3 in the thesis).
    pub alpha: f64,
    /// Phase durations become decision variables within their bounds.
    pub optimize_durations: bool,
    /// Relative half-width of the duration bounds for phases that give none (`0.3`: `[0.7 T, 1.3 T]`).
    pub default_duration_fraction: f64,
    /// Add the kinematic box of each stance foot as a hard constraint.
    pub kinematic_box: bool,
    /// SQP settings (Gauss-Newton Hessian with exact general-cost Hessians).
    pub sqp: SqpSettings,
    /// Size limits of the OCP, checked against the scenario's figures (intervals, substeps) before
    /// anything is allocated.
    #[serde(default)]
    pub limits: ProblemLimits,
}

impl Default for LocomotionSettings {
    fn default() -> Self {
        let sqp = SqpSettings {
            hessian: HessianMode::GaussNewton,
            max_iter: 100,
            // Early QPs solved to 1e-2 of the outer residual up to 1e-4 (not the general 1e-7): on
            // the bundled scenarios this takes 8-16 % fewer interior-point iterations with the same
            // SQP iteration counts (walk with forces: one more), and the late QPs, which decide the
            // final accuracy, are solved exactly as tightly as before.
            qp: QpSettings {
                loose_tol: 1e-4,
                ..QpSettings::default()
            },
            ..SqpSettings::default()
        };
        Self {
            control: ControlKind::Wrench,
            w_acceleration: 10.0,
            w_angular: 10.0,
            w_occupancy: 1.0,
            occupancy: true,
            occupancy_cost: OccupancyCostKind::default(),
            w_height: DEFAULT_HEIGHT_WEIGHT,
            alpha: 0.3,
            optimize_durations: false,
            default_duration_fraction: 0.3,
            kinematic_box: true,
            sqp,
            limits: ProblemLimits::default(),
        }
    }
}

/// The default weight of the nominal-height term ([`LocomotionSettings::w_height`]), chosen from
/// the measurements of the README's "Plans a robot can follow".
pub const DEFAULT_HEIGHT_WEIGHT: f64 = 1000.0;

/// The form of the occupancy term of eq. 4.20a, per end effector `i` in contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum OccupancyCostKind {
    /// The thesis's `-log p_i(c)` (eq. 4.13): it pulls the CoM toward the densities' peaks.
    LogDensity,
    /// A barrier at the boundary of the region holding `mass` of `p_i` (§4.3.1.2: push away from the
    /// boundary of the reachable set, without pulling toward the mode):
    /// `β softplus((l_i - log p_i(c)) / β)`, with `l_i` the log-density level of that region
    /// ([`GaussianMixture::mass_level`]) and `β = width` (nats). It is 0 deep inside the region,
    /// `β ln 2` on its boundary and `l_i - log p_i(c)` (the thesis's term up to a constant) far
    /// outside.
    Barrier {
        /// Probability mass of the region (in `(0, 1)`).
        mass: f64,
        /// Smoothing width `β` of the barrier's corner (nats, > 0).
        width: f64,
    },
}

impl Default for OccupancyCostKind {
    /// The barrier at the 80 % region, 0.5 nat wide (chosen from the measurements of the README's
    /// "Plans a robot can follow").
    fn default() -> Self {
        Self::Barrier {
            mass: 0.8,
            width: 0.5,
        }
    }
}

/// Draws of a mixture for the level of its barrier region (20000: a Monte-Carlo error of about
/// 0.01 nat on the level, well below the barrier's width) and their seed.
const LEVEL_SAMPLES: usize = 20_000;
const LEVEL_SEED: u64 = 2026;

/// One mixture per end-effector name (the CoM density in that end-effector's frame).
pub type Mixtures = BTreeMap<String, GaussianMixture>;

/// The mixtures of a learned [`OccupancyModel`], keyed by end effector.
pub fn mixtures_from_model(model: &OccupancyModel) -> Mixtures {
    model
        .end_effectors
        .iter()
        .map(|(k, v)| (k.clone(), v.gmm.clone()))
        .collect()
}

/// The friction cone of one contact point, as written into `problem.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointCone {
    /// End effector owning the point.
    pub effector: String,
    /// World position (m).
    pub point: [f64; 3],
    /// Friction coefficient.
    pub mu: f64,
    /// Rows `A` with `A f~ ∈ SOC(3)` (world frame).
    pub cone: LorentzCone3,
}

/// An occupancy term of a phase: mixture and the frame it is expressed in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OccupancyTerm {
    /// End effector.
    pub effector: String,
    /// Placement of the end-effector frame (the contact's surface frame) in the world.
    pub frame: RigidTransform,
    /// The mixture (CoM density in that frame).
    pub mixture: GaussianMixture,
    /// The barrier's log-density level `l_i` ([`OccupancyCostKind::Barrier`]; `None` for the
    /// thesis's term).
    #[serde(default)]
    pub level: Option<f64>,
}

/// A kinematic box of a phase: the CoM in `frame` must lie in the box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxTerm {
    /// Stance foot.
    pub effector: String,
    /// Its frame.
    pub frame: RigidTransform,
    /// The box.
    pub bounds: KinematicBox,
}

impl BoxTerm {
    /// The box's six rows `a·c + b >= 0` on the CoM `c`: `upper - R^T (c - t) >= 0`, then
    /// `R^T (c - t) - lower >= 0`.
    pub fn rows(&self) -> [([f64; 3], f64); 6] {
        let r = self.frame.rotation();
        let t = self.frame.translation();
        let mut rows = [([0.0; 3], 0.0); 6];
        for i in 0..3 {
            let rt_t: f64 = (0..3).map(|j| r[j][i] * t[j]).sum();
            for j in 0..3 {
                rows[i].0[j] = -r[j][i];
                rows[3 + i].0[j] = r[j][i];
            }
            rows[i].1 = self.bounds.upper[i] + rt_t;
            rows[3 + i].1 = -rt_t - self.bounds.lower[i];
        }
        rows
    }
}

/// The rows of a phase's boxes ([`BoxTerm::rows`]) without those another box of the phase implies:
/// a row with the same coefficients as another and an offset at least as large (the other is as
/// tight or tighter; of two identical rows the first is kept). Two feet with the same yaw side by
/// side give the same forward and vertical rows: kept twice, the QP's rows are degenerate wherever
/// they are active. The rows kept describe the same intersection of boxes.
pub fn box_rows(boxes: &[BoxTerm]) -> Vec<Vec<([f64; 3], f64)>> {
    let all: Vec<[([f64; 3], f64); 6]> = boxes.iter().map(BoxTerm::rows).collect();
    // The coefficients are rotation entries (at most 1 in size): equal up to rounding.
    let same = |a: &[f64; 3], b: &[f64; 3]| (0..3).all(|j| (a[j] - b[j]).abs() <= 1e-12);
    let implied = |k: usize, i: usize| {
        let (a, b) = all[k][i];
        all.iter().enumerate().any(|(l, rows)| {
            rows.iter().enumerate().any(|(m, &(a2, b2))| {
                (l, m) != (k, i) && same(&a, &a2) && (b2 < b || (b2 == b && (l, m) < (k, i)))
            })
        })
    };
    (0..all.len())
        .map(|k| {
            (0..6)
                .filter(|&i| !implied(k, i))
                .map(|i| all[k][i])
                .collect()
        })
        .collect()
}

/// A leg-reach cone of a phase ([`scenario::LegReach`] placed at a stance foot): `|R^T (c - t) -
/// offset| <= radius`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReachTerm {
    /// Stance foot.
    pub effector: String,
    /// Its frame.
    pub frame: RigidTransform,
    /// Offset of the hip's estimate from the CoM, in the foot frame (m).
    pub offset: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

impl ReachTerm {
    /// `radius - |R^T (c - t) - offset|`: negative when the CoM is out of reach.
    pub fn margin(&self, c: &[f64; 3]) -> f64 {
        let l = self.frame.to_local(c);
        let d: f64 = (0..3).map(|i| (l[i] - self.offset[i]).powi(2)).sum();
        self.radius - d.sqrt()
    }
}

/// One contact phase, fully resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ResolvedPhase {
    /// Index in the sequence.
    pub index: usize,
    /// Name (effectors in contact).
    pub name: String,
    /// Nominal duration (s).
    pub duration: f64,
    /// Bounds when the duration is free.
    pub duration_bounds: Option<[f64; 2]>,
    /// Shooting intervals.
    pub intervals: usize,
    /// RK4 steps per interval.
    pub substeps: usize,
    /// The active contacts (placements, surfaces, mu).
    pub contacts: Vec<Contact>,
    /// Every contact point with its friction cone.
    pub points: Vec<PointCone>,
    /// The inner CWC (wrench control): `(alpha d'y, L (I - d d') y) ∈ SOC(6)`, `y = (f~, tau~)`.
    pub cwc: Option<WrenchCone>,
    /// Occupancy terms.
    pub occupancy: Vec<OccupancyTerm>,
    /// Kinematic boxes.
    pub boxes: Vec<BoxTerm>,
    /// Leg-reach cones of the stance feet.
    #[serde(default)]
    pub reach: Vec<ReachTerm>,
}

/// The fully resolved OCP: everything needed to rebuild and solve it elsewhere (`problem.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ResolvedProblem {
    /// The formulation in words (units, state, controls, cones, cost).
    pub formulation: String,
    /// Scenario name.
    pub scenario: String,
    /// Robot class.
    pub robot: RobotSpec,
    /// Gravity (m/s²).
    pub gravity: [f64; 3],
    /// Settings used.
    pub settings: LocomotionSettings,
    /// Initial state `(c, c_dot, l)`.
    pub initial_state: [f64; NX],
    /// Final CoM.
    pub final_com: [f64; 3],
    /// Phases.
    pub phases: Vec<ResolvedPhase>,
    /// The initial guess of the solve (`None`: [`ResolvedProblem::initial_guess`], the guess of
    /// §4.6.1). [`ResolvedProblem::new`] fills it, so that `problem.json` holds the guess it was
    /// solved from.
    #[serde(default)]
    pub guess: Option<Guess>,
}

const FORMULATION: &str = "Thesis eq. 4.20. State x = (c, c_dot, l), l = L/m (angular momentum about the CoM per \
unit mass). Controls in body-weight units (m|g|, |g| = 9.81): wrench u = (f, tau) about the world origin with \
c_ddot = |g| f + g, l_dot = |g| (tau - c x f); forces u = (f, tau, f_1..f_K): the wrench followed by one force \
per contact point p_k of the phase, with the same vector field on (f, tau) and the node equality \
(f, tau) = sum_k (f_k, p_k x f_k) (the phase's `linking` rows), so that c_ddot = |g| sum f_k + g and \
l_dot = |g| sum (p_k - c) x f_k (eq. 4.4). Piecewise-constant controls, RK4 with `substeps` \
steps per interval, running costs integrated by the same RK4. Running cost w_acceleration ||c_ddot||^2 + \
w_angular ||l_dot||^2 - w_occupancy sum_i log p_i(R_i^T (c - t_i)). Cones at every node: wrench in the \
phase's `cwc` SOC(6) (rows alpha d^T and L (I - d d^T)); forces: each point's `cone.rows` A with A f in SOC(3) \
(Clarabel convention s_0 >= ||s_1..||), columns counted in u from its first force (u index 6 + j), and the \
linking rows in the zero cone. Kinematic boxes: lower <= R^T (c - t) <= upper at every node; leg reach: \
(radius, R^T (c - t) - offset) in SOC(4) at every node. \
x(0) = initial_state; at the last node c = final_com, c_dot = 0, l = 0, c_ddot = 0, l_dot = 0.";

/// Residual `(c_ddot, l_dot)` of the running least-squares cost.
struct RatesResidual(CentroidalDynamics);
impl Function for RatesResidual {
    fn dim(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        let (a, l) = self.0.rates(x, u);
        r[..3].copy_from_slice(&a);
        r[3..].copy_from_slice(&l);
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], r: &mut [f64], jac: &mut [f64]) -> bool {
        // Analytic rows: the transcription then propagates the RK4 sensitivities in plain f64.
        self.eval(x, u, p, r);
        self.0
            .rates_jacobian(x, u, jac, x.len() + u.len() + p.len(), 0);
        true
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        // The rates read what the dynamics read: the state and the wrench part of the control.
        ocp::Dynamics::inputs(&self.0)
    }
}

/// Terminal rest (eq. 4.20e): `(c - c_f, c_dot, l, c_ddot, l_dot) = 0`.
struct TerminalRest {
    dynamics: CentroidalDynamics,
    target: [f64; 3],
}
impl Function for TerminalRest {
    fn dim(&self) -> usize {
        15
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], g: &mut [D]) {
        for i in 0..3 {
            g[i] = x[i] - self.target[i];
        }
        g[3..9].copy_from_slice(&x[3..9]);
        let (a, l) = self.dynamics.rates(x, u);
        g[9..12].copy_from_slice(&a);
        g[12..15].copy_from_slice(&l);
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        ocp::Dynamics::inputs(&self.dynamics)
    }
}

/// The occupancy running cost `w Σ_i φ_i(-log p_i(c))`: `φ_i` the identity for the thesis's term,
/// the softplus barrier at level `l_i` otherwise (see [`OccupancyCostKind`]).
struct OccupancyCost {
    costs: Vec<GmmCost>,
    /// Per cost: its level `l_i` (barrier) or `None` (thesis).
    levels: Vec<Option<f64>>,
    /// Barrier width `β` (nats).
    width: f64,
    weight: f64,
}

/// `β softplus(u / β)` and its first two derivatives in `u`, overflow-free.
fn softplus(u: f64, beta: f64) -> (f64, f64, f64) {
    let t = u / beta;
    let sig = if t >= 0.0 {
        1.0 / (1.0 + (-t).exp())
    } else {
        let e = t.exp();
        e / (1.0 + e)
    };
    let value = beta * (t.max(0.0) + (-t.abs()).exp().ln_1p());
    (value, sig, sig * (1.0 - sig) / beta)
}

impl Function for OccupancyCost {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], out: &mut [D]) {
        let c = [x[0], x[1], x[2]];
        let mut s = D::from(0.0);
        for (k, level) in self.costs.iter().zip(&self.levels) {
            let f = k.value(&c);
            s += match level {
                None => f,
                Some(l) => {
                    // β softplus(t), t = (l - log p) / β = (l + f) / β, written for dual numbers.
                    let t = (f + *l) / self.width;
                    let tail = if t.re() >= 0.0 {
                        t + (-t).exp().ln_1p()
                    } else {
                        t.exp().ln_1p()
                    };
                    tail * self.width
                }
            };
        }
        out[0] = s * self.weight;
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        // The CoM position only: its Hessian blocks are 3 x 3, one second-order pass per stage.
        Some(vec![0, 1, 2])
    }
    fn derivatives(
        &self,
        x: &[f64],
        _u: &[f64],
        _p: &[f64],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        // The mixtures' closed-form value, gradient and Hessian (no dual numbers, no allocation).
        let c = [x[0], x[1], x[2]];
        let mut value = 0.0;
        grad[..3].fill(0.0);
        hess[..9].fill(0.0);
        for (k, level) in self.costs.iter().zip(&self.levels) {
            let e = k.eval(&c);
            // φ(f) with φ' and φ'': identity, or the barrier's softplus of u = l + f.
            let (v, d1, d2) = match level {
                None => (e.value, 1.0, 0.0),
                Some(l) => softplus(l + e.value, self.width),
            };
            value += v;
            for a in 0..3 {
                grad[a] += d1 * e.gradient[a];
                for b in 0..3 {
                    hess[a * 3 + b] += d1 * e.hessian[a][b] + d2 * e.gradient[a] * e.gradient[b];
                }
            }
        }
        let w = self.weight;
        grad[..3].iter_mut().for_each(|g| *g *= w);
        hess[..9].iter_mut().for_each(|h| *h *= w);
        Some(value * w)
    }
}

/// The nominal-height residuals `z_f(c) - h`, one per stance foot `f`: the CoM's height in the
/// foot's frame, `e_z . R_f^T (c - t_f)`, minus the standing height `h`.
struct HeightResidual {
    /// Per foot: the frame's z axis in the world (`R_f e_z`) and its origin.
    feet: Vec<([f64; 3], [f64; 3])>,
    target: f64,
}
impl Function for HeightResidual {
    fn dim(&self) -> usize {
        self.feet.len()
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], r: &mut [D]) {
        for (k, (axis, origin)) in self.feet.iter().enumerate() {
            let mut z = D::from(-self.target);
            for j in 0..3 {
                z += (x[j] - origin[j]) * axis[j];
            }
            r[k] = z;
        }
    }
    fn jacobian(&self, x: &[f64], u: &[f64], p: &[f64], r: &mut [f64], jac: &mut [f64]) -> bool {
        self.eval(x, u, p, r);
        let cols = x.len() + u.len() + p.len();
        jac[..self.feet.len() * cols].fill(0.0);
        for (k, (axis, _)) in self.feet.iter().enumerate() {
            jac[k * cols..k * cols + 3].copy_from_slice(axis);
        }
        true
    }
    fn inputs(&self) -> Option<Vec<usize>> {
        Some(vec![0, 1, 2])
    }
}

fn is_foot(effector: &str) -> bool {
    effector.contains("foot")
}

fn feet_center(contacts: &[Contact]) -> [f64; 3] {
    let feet: Vec<&Contact> = contacts.iter().filter(|c| is_foot(&c.effector)).collect();
    let set: Vec<&Contact> = if feet.is_empty() {
        contacts.iter().collect()
    } else {
        feet
    };
    let mut m = [0.0; 3];
    for c in &set {
        let p = c.position();
        for j in 0..3 {
            m[j] += p[j] / set.len() as f64;
        }
    }
    m
}

fn transform_of(c: &Contact) -> Result<RigidTransform, LocomotionError> {
    RigidTransform::new(c.placement.rotation, c.placement.translation).map_err(|source| {
        LocomotionError::Occupancy {
            effector: c.effector.clone(),
            source,
        }
    })
}

/// The shooting intervals of each phase (`round(duration x intervals_per_second)`, at least one),
/// after checking the scenario's discretization against `limits`: errors name the scenario field
/// that makes the problem too large and the limit that stopped it.
fn check_discretization(
    scenario: &Scenario,
    limits: &ProblemLimits,
) -> Result<Vec<usize>, LocomotionError> {
    let too_large = |field: String, value: f64, what: &str, limit: usize, name: &str| {
        LocomotionError::InvalidSetting {
            field,
            value: format!("{value:e}"),
            reason: format!(
                "gives more than {limit} {what} (limit `{name}`; `--limit {name}=N` raises it)"
            ),
        }
    };
    if scenario.substeps > limits.max_substeps {
        return Err(too_large(
            "substeps".into(),
            scenario.substeps as f64,
            "RK4 steps per interval",
            limits.max_substeps,
            "max_substeps",
        ));
    }
    let ips = scenario.intervals_per_second;
    let mut total = 0.0;
    let mut out = Vec::with_capacity(scenario.sequence.phases.len());
    for (k, ph) in scenario.sequence.phases.iter().enumerate() {
        // In f64 first: a huge product must not saturate silently in the cast to usize.
        let n = (ph.duration * ips).round().max(1.0);
        total += n;
        if n > limits.max_intervals as f64 {
            return Err(too_large(
                format!("sequence.phases[{k}].duration x intervals_per_second"),
                n,
                "shooting intervals in one phase",
                limits.max_intervals,
                "max_intervals",
            ));
        }
        out.push(n as usize);
    }
    if total > limits.max_intervals as f64 {
        return Err(too_large(
            "total duration x intervals_per_second".into(),
            total,
            "shooting intervals",
            limits.max_intervals,
            "max_intervals",
        ));
    }
    let steps = total * scenario.substeps as f64;
    if steps > limits.max_rk4_steps as f64 {
        return Err(too_large(
            "total duration x intervals_per_second x substeps".into(),
            steps,
            "RK4 steps",
            limits.max_rk4_steps,
            "max_rk4_steps",
        ));
    }
    Ok(out)
}

impl ResolvedProblem {
    /// Resolves a scenario: discretization, cones (the CWC approximation of each phase in wrench mode),
    /// occupancy terms (when enabled and a mixture exists for an effector in contact), boxes, end states.
    ///
    /// # Errors
    /// Invalid settings or scenario, CWC failures ([`LocomotionError::Cwc`]), or occupancy mixtures that are
    /// not 3-D, or `settings.occupancy` with no mixture for any effector.
    pub fn new(
        scenario: &Scenario,
        settings: &LocomotionSettings,
        mixtures: Option<&Mixtures>,
    ) -> Result<Self, LocomotionError> {
        scenario.validate()?;
        let bad = |field: &str, value: f64, reason: &str| LocomotionError::InvalidSetting {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        };
        for (f, v) in [
            ("w_acceleration", settings.w_acceleration),
            ("w_angular", settings.w_angular),
            ("w_occupancy", settings.w_occupancy),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(f, v, "a weight must be finite and >= 0"));
            }
        }
        if !(settings.alpha > 0.0 && settings.alpha <= 1.0) {
            return Err(bad("alpha", settings.alpha, "must lie in (0, 1]"));
        }
        if !(settings.w_height.is_finite() && settings.w_height >= 0.0) {
            return Err(bad(
                "w_height",
                settings.w_height,
                "a weight must be finite and >= 0",
            ));
        }
        if let OccupancyCostKind::Barrier { mass, width } = settings.occupancy_cost {
            if !(mass > 0.0 && mass < 1.0) {
                return Err(bad("occupancy_cost.mass", mass, "must lie in (0, 1)"));
            }
            if !(width.is_finite() && width > 0.0) {
                return Err(bad("occupancy_cost.width", width, "must be finite and > 0"));
            }
        }
        let frac = settings.default_duration_fraction;
        if !(frac.is_finite() && (0.0..1.0).contains(&frac)) {
            return Err(bad("default_duration_fraction", frac, "must lie in [0, 1)"));
        }
        let seq = &scenario.sequence;
        let first = &seq.phases[0].contacts;
        let last = &seq.phases[seq.phases.len() - 1].contacts;
        let h = scenario.robot.com_height;
        let lift = |p: [f64; 3]| [p[0], p[1], p[2] + h];
        let c0 = scenario
            .initial_com
            .unwrap_or_else(|| lift(feet_center(first)));
        let cf = scenario
            .final_com
            .unwrap_or_else(|| lift(feet_center(last)));
        let mut x0 = [0.0; NX];
        x0[..3].copy_from_slice(&c0);
        let intervals_of = check_discretization(scenario, &settings.limits)?;
        let mut phases = Vec::with_capacity(seq.phases.len());
        let mut used_mixture = false;
        // The barrier's level of each mixture, computed once per end effector.
        let mut levels: BTreeMap<String, f64> = BTreeMap::new();
        let mut level_of =
            |effector: &str, g: &GaussianMixture| -> Result<Option<f64>, LocomotionError> {
                let OccupancyCostKind::Barrier { mass, .. } = settings.occupancy_cost else {
                    return Ok(None);
                };
                if let Some(l) = levels.get(effector) {
                    return Ok(Some(*l));
                }
                let l = g
                    .mass_level(mass, LEVEL_SAMPLES, LEVEL_SEED)
                    .map_err(|source| LocomotionError::Occupancy {
                        effector: effector.to_string(),
                        source,
                    })?;
                levels.insert(effector.to_string(), l);
                Ok(Some(l))
            };
        for (k, ph) in seq.phases.iter().enumerate() {
            let intervals = intervals_of[k];
            let points: Vec<PointCone> = ph
                .contacts
                .iter()
                .flat_map(|c| {
                    c.friction_cones().into_iter().map(move |fc| PointCone {
                        effector: c.effector.clone(),
                        point: fc.point.into(),
                        mu: fc.mu,
                        cone: fc.lorentz_world(),
                    })
                })
                .collect();
            let cwc = match settings.control {
                ControlKind::Wrench => {
                    let rays = WrenchRays::from_phase(ph, ApproxSettings::default().rays_per_cone)
                        .map_err(|source| LocomotionError::Cwc { phase: k, source })?;
                    let approx = LorentzApproximation::compute(&rays, &ApproxSettings::default())
                        .map_err(|source| LocomotionError::Cwc { phase: k, source })?;
                    Some(
                        approx
                            .inner(settings.alpha)
                            .map_err(|source| LocomotionError::Cwc { phase: k, source })?,
                    )
                }
                ControlKind::Forces => None,
            };
            let mut occupancy = Vec::new();
            if settings.occupancy
                && let Some(mix) = mixtures
            {
                for c in &ph.contacts {
                    if let Some(g) = mix.get(&c.effector) {
                        occupancy.push(OccupancyTerm {
                            effector: c.effector.clone(),
                            frame: transform_of(c)?,
                            mixture: g.clone(),
                            level: level_of(&c.effector, g)?,
                        });
                        used_mixture = true;
                    }
                }
            }
            let mut boxes = Vec::new();
            let mut reach = Vec::new();
            if settings.kinematic_box {
                for c in ph.contacts.iter().filter(|c| is_foot(&c.effector)) {
                    boxes.push(BoxTerm {
                        effector: c.effector.clone(),
                        frame: transform_of(c)?,
                        bounds: scenario.robot.kinematic_box,
                    });
                    if let Some(r) = scenario
                        .robot
                        .leg_reach
                        .iter()
                        .find(|r| r.effector == c.effector)
                    {
                        reach.push(ReachTerm {
                            effector: c.effector.clone(),
                            frame: transform_of(c)?,
                            offset: r.offset,
                            radius: r.radius,
                        });
                    }
                }
            }
            let duration_bounds = settings.optimize_durations.then(|| {
                ph.duration_bounds
                    .unwrap_or([ph.duration * (1.0 - frac), ph.duration * (1.0 + frac)])
            });
            let name = ph
                .contacts
                .iter()
                .map(|c| c.effector.as_str())
                .collect::<Vec<_>>()
                .join("+");
            phases.push(ResolvedPhase {
                index: k,
                name: format!("{k}:{name}"),
                duration: ph.duration,
                duration_bounds,
                intervals,
                substeps: scenario.substeps,
                contacts: ph.contacts.clone(),
                points,
                cwc,
                occupancy,
                boxes,
                reach,
            });
        }
        if settings.occupancy && !used_mixture {
            return Err(LocomotionError::InvalidSetting {
                field: "occupancy".into(),
                value: "true".into(),
                reason: "no mixture matches any end effector in contact (pass mixtures or disable the term)"
                    .into(),
            });
        }
        let mut problem = Self {
            formulation: FORMULATION.into(),
            scenario: scenario.name.clone(),
            robot: scenario.robot.clone(),
            gravity: [0.0, 0.0, -G0],
            settings: settings.clone(),
            initial_state: x0,
            final_com: cf,
            phases,
            guess: None,
        };
        problem.guess = Some(problem.initial_guess());
        Ok(problem)
    }

    /// Reads a problem written by `stride solve` (`problem.json`), strictly (unknown fields are
    /// errors), and checks that it assembles: the phases' sizes against their limits, every
    /// dimension, the guess against the problem.
    ///
    /// # Errors
    /// [`LocomotionError::Json`] for malformed JSON, [`LocomotionError::Ocp`] for a problem or guess
    /// the OCP layer rejects.
    pub fn from_json(text: &str) -> Result<Self, LocomotionError> {
        let p: Self = crate::json::from_str(text).map_err(LocomotionError::Json)?;
        let built = p.build()?;
        if let Some(g) = &p.guess {
            g.validate(&built)?;
        }
        Ok(p)
    }

    /// The guess a solve starts from: [`Self::guess`], else [`Self::initial_guess`].
    pub fn starting_guess(&self) -> Guess {
        self.guess.clone().unwrap_or_else(|| self.initial_guess())
    }

    /// The dynamics of phase `k`.
    pub fn dynamics(&self, k: usize) -> CentroidalDynamics {
        match self.settings.control {
            ControlKind::Wrench => CentroidalDynamics::Wrench,
            ControlKind::Forces => {
                CentroidalDynamics::Forces(self.phases[k].points.iter().map(|p| p.point).collect())
            }
        }
    }

    /// Phases whose kinematic boxes cannot all hold at once, as sentences (empty when none is found).
    ///
    /// Exact for feet whose frames are world-aligned up to a yaw of 0 (the generators' feet): the boxes are
    /// then axis-aligned in the world and intersect iff they intersect along every axis. Other frames are
    /// skipped (the SQP still reports the infeasibility, only without this explanation).
    pub fn kinematic_conflicts(&self) -> Vec<String> {
        let mut out = Vec::new();
        for ph in &self.phases {
            if ph.boxes.len() < 2 {
                continue;
            }
            let aligned = ph.boxes.iter().all(|b| {
                let r = b.frame.rotation();
                (0..3).all(|i| (0..3).all(|j| (r[i][j] - f64::from(u8::from(i == j))).abs() < 1e-9))
            });
            if !aligned {
                continue;
            }
            for (axis, name) in ["x", "y", "z"].iter().enumerate() {
                let lo = ph
                    .boxes
                    .iter()
                    .map(|b| b.frame.translation()[axis] + b.bounds.lower[axis])
                    .fold(f64::NEG_INFINITY, f64::max);
                let hi = ph
                    .boxes
                    .iter()
                    .map(|b| b.frame.translation()[axis] + b.bounds.upper[axis])
                    .fold(f64::INFINITY, f64::min);
                if lo > hi {
                    out.push(format!(
                        "phase {} ({}): no CoM position lies in the kinematic boxes of all stance feet along {name} (they overlap on [{lo:.3}, {hi:.3}], an empty interval): the contacts are too far apart for this robot",
                        ph.index, ph.name
                    ));
                }
            }
        }
        out
    }

    /// Total nominal duration (s).
    pub fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.duration).sum()
    }

    /// Assembles the [`ocp::Problem`].
    ///
    /// # Errors
    /// [`LocomotionError::Ocp`] if the OCP layer rejects a dimension or value, or an occupancy mixture that
    /// is not 3-D.
    pub fn build(&self) -> Result<Problem, LocomotionError> {
        let w = &self.settings;
        let mut b = Problem::builder()
            .initial_state(&self.initial_state)
            .limits(w.limits);
        let n = self.phases.len();
        for (k, ph) in self.phases.iter().enumerate() {
            let dynamics = self.dynamics(k);
            let nu = ocp::Dynamics::nu(&dynamics);
            let cols = NX + nu;
            let mut phase = Phase::new(ph.name.clone(), dynamics.clone(), ph.intervals)
                .substeps(ph.substeps)
                .running_least_squares(
                    "effort",
                    RatesResidual(dynamics.clone()),
                    &[
                        w.w_acceleration,
                        w.w_acceleration,
                        w.w_acceleration,
                        w.w_angular,
                        w.w_angular,
                        w.w_angular,
                    ],
                );
            phase = match ph.duration_bounds {
                Some([lo, hi]) => phase.free_duration(lo, hi, ph.duration),
                None => phase.duration(ph.duration),
            };
            match (&ph.cwc, self.settings.control) {
                (Some(cone), ControlKind::Wrench) => {
                    let rows = cone.rows();
                    let mut a = vec![0.0; 6 * cols];
                    for r in 0..6 {
                        for j in 0..6 {
                            a[r * cols + NX + j] = rows[r][j];
                        }
                    }
                    phase = phase.path_constraint(
                        "cwc",
                        Affine::new(6, cols, a, vec![0.0; 6])?,
                        Cone::SecondOrder(6),
                    );
                }
                _ => {
                    if let Some(a) = dynamics.linking() {
                        phase = phase.path_constraint(
                            "linking",
                            Affine::new(6, cols, a, vec![0.0; 6])?,
                            Cone::Zero(6),
                        );
                    }
                    for (i, pc) in ph.points.iter().enumerate() {
                        let mut a = vec![0.0; 3 * cols];
                        for r in 0..3 {
                            for j in 0..3 {
                                a[r * cols + NX + 6 + 3 * i + j] = pc.cone.rows[r][j];
                            }
                        }
                        phase = phase.path_constraint(
                            format!("friction {} #{i}", pc.effector),
                            Affine::new(3, cols, a, vec![0.0; 3])?,
                            Cone::SecondOrder(3),
                        );
                    }
                }
            }
            for (bx, rows) in ph.boxes.iter().zip(box_rows(&ph.boxes)) {
                if rows.is_empty() {
                    continue;
                }
                let mut a = vec![0.0; rows.len() * cols];
                let mut off = Vec::with_capacity(rows.len());
                for (i, (coef, o)) in rows.iter().enumerate() {
                    a[i * cols..i * cols + 3].copy_from_slice(coef);
                    off.push(*o);
                }
                phase = phase.path_constraint(
                    format!("box {}", bx.effector),
                    Affine::new(rows.len(), cols, a, off)?,
                    Cone::Nonnegative(rows.len()),
                );
            }
            for r in &ph.reach {
                // Rows: (radius, R^T (c - t) - offset) in SOC(4).
                let rot = r.frame.rotation();
                let t = r.frame.translation();
                let mut a = vec![0.0; 4 * cols];
                let mut off = vec![r.radius, 0.0, 0.0, 0.0];
                for i in 0..3 {
                    let rt_t: f64 = (0..3).map(|j| rot[j][i] * t[j]).sum();
                    for j in 0..3 {
                        a[(1 + i) * cols + j] = rot[j][i];
                    }
                    off[1 + i] = -rt_t - r.offset[i];
                }
                phase = phase.path_constraint(
                    format!("reach {}", r.effector),
                    Affine::new(4, cols, a, off)?,
                    Cone::SecondOrder(4),
                );
            }
            if !ph.occupancy.is_empty() {
                let costs = ph
                    .occupancy
                    .iter()
                    .map(|o| {
                        GmmCost::new(&o.mixture, o.frame).map_err(|source| {
                            LocomotionError::Occupancy {
                                effector: o.effector.clone(),
                                source,
                            }
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                let width = match w.occupancy_cost {
                    OccupancyCostKind::Barrier { width, .. } => width,
                    OccupancyCostKind::LogDensity => 1.0,
                };
                phase = phase.running_cost(
                    "occupancy",
                    OccupancyCost {
                        costs,
                        levels: ph.occupancy.iter().map(|o| o.level).collect(),
                        width,
                        weight: w.w_occupancy,
                    },
                );
            }
            if w.w_height > 0.0 && ph.contacts.iter().any(|c| is_foot(&c.effector)) {
                let feet: Vec<([f64; 3], [f64; 3])> = ph
                    .contacts
                    .iter()
                    .filter(|c| is_foot(&c.effector))
                    .map(|c| {
                        let r = c.placement.rotation;
                        ([r[0][2], r[1][2], r[2][2]], c.placement.translation)
                    })
                    .collect();
                let n = feet.len();
                phase = phase.running_least_squares(
                    "nominal height",
                    HeightResidual {
                        feet,
                        target: self.robot.com_height,
                    },
                    &vec![w.w_height; n],
                );
            }
            if k + 1 == n {
                phase = phase.terminal_constraint(
                    "terminal rest",
                    TerminalRest {
                        dynamics,
                        target: self.final_com,
                    },
                    Cone::Zero(15),
                );
            }
            b = b.phase(phase);
        }
        Ok(b.build()?)
    }

    /// The initial guess of §4.6.1: the CoM interpolated linearly in time between the initial and the final
    /// CoM, and the system at rest on every interval (zero velocity and momentum, controls compensating
    /// gravity at the node's CoM), so states are discontinuous at the nodes.
    ///
    /// In force mode the gravity-compensating forces are the least-norm solution of
    /// `sum f_k = (0, 0, 1)`, `sum (p_k - c) x f_k = 0`, after the wrench they sum to.
    pub fn initial_guess(&self) -> Guess {
        let total = self.duration();
        let c0 = [
            self.initial_state[0],
            self.initial_state[1],
            self.initial_state[2],
        ];
        let cf = self.final_com;
        let mut t0 = 0.0;
        let mut phases = Vec::with_capacity(self.phases.len());
        for (k, ph) in self.phases.iter().enumerate() {
            let dt = ph.duration / ph.intervals as f64;
            let com_at = |t: f64| {
                let s = (t / total).clamp(0.0, 1.0);
                [
                    c0[0] + s * (cf[0] - c0[0]),
                    c0[1] + s * (cf[1] - c0[1]),
                    c0[2] + s * (cf[2] - c0[2]),
                ]
            };
            let states: Vec<Vec<f64>> = (0..=ph.intervals)
                .map(|i| {
                    let mut x = vec![0.0; NX];
                    x[..3].copy_from_slice(&com_at(t0 + i as f64 * dt));
                    x
                })
                .collect();
            let dynamics = self.dynamics(k);
            let controls = (0..ph.intervals)
                .map(|i| rest_control(&dynamics, &com_at(t0 + i as f64 * dt)))
                .collect();
            phases.push(PhaseGuess {
                states,
                controls,
                duration: ph.duration,
            });
            t0 += ph.duration;
        }
        Guess {
            phases,
            parameters: Vec::new(),
        }
    }
}

/// A control holding the system at rest with the CoM at `c` (see [`ResolvedProblem::initial_guess`]).
pub fn rest_control(dynamics: &CentroidalDynamics, c: &[f64; 3]) -> Vec<f64> {
    let t = cross(*c, [0.0, 0.0, 1.0]);
    let wrench = [0.0, 0.0, 1.0, t[0], t[1], t[2]];
    match dynamics {
        CentroidalDynamics::Wrench => wrench.to_vec(),
        CentroidalDynamics::Forces(points) => {
            let k = points.len();
            let mut a = nalgebra::DMatrix::<f64>::zeros(6, 3 * k);
            for (i, p) in points.iter().enumerate() {
                let r = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                for j in 0..3 {
                    let mut e = [0.0; 3];
                    e[j] = 1.0;
                    a[(j, 3 * i + j)] = 1.0;
                    let t = cross(r, e);
                    for m in 0..3 {
                        a[(3 + m, 3 * i + j)] = t[m];
                    }
                }
            }
            let rhs = nalgebra::DVector::from_vec(vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
            // Least-norm solution through the SVD (robust to a rank-deficient single point contact).
            // The iteration cap guards against non-finite lever arms (nalgebra's default is no cap).
            let f = a
                .try_svd(true, true, f64::EPSILON, 1000)
                .and_then(|svd| svd.solve(&rhs, 1e-12).ok())
                .unwrap_or_else(|| nalgebra::DVector::zeros(3 * k));
            wrench.iter().chain(f.iter()).copied().collect()
        }
    }
}

/// The outcome of a locomotion solve: the SQP solution and the resolved problem it solved.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LocomotionSolution {
    /// The SQP result (status, message, trajectory, timing, iteration table).
    pub sqp: SqpSolution,
    /// Motion duration at the solution (s).
    pub duration: f64,
    /// Where each constraint's rows (and so its multipliers in `sqp.multipliers`) are.
    #[serde(default)]
    pub rows: Vec<ocp::RowBlock>,
}

impl LocomotionSolution {
    /// Whether the SQP converged.
    pub fn converged(&self) -> bool {
        self.sqp.status.is_converged()
    }
}

/// Builds, initializes and solves the OCP; the iteration log goes to `log` when given.
///
/// # Errors
/// [`LocomotionError::Ocp`] if the problem or guess is rejected (never for a solver outcome: a failed
/// solve is a non-converged status with its message).
pub fn solve(
    problem: &ResolvedProblem,
    log: Option<Box<dyn Write + Send>>,
) -> Result<LocomotionSolution, LocomotionError> {
    let ocp_problem = problem.build()?;
    let mut sqp = Sqp::try_new(&ocp_problem, problem.settings.sqp.clone())?;
    sqp.set_log(log);
    let mut sol = sqp.solve(&problem.starting_guess())?;
    if !sol.status.is_converged() {
        let why = problem.kinematic_conflicts();
        if !why.is_empty() {
            sol.message = format!("{} | {}", sol.message, why.join("; "));
        }
    }
    let duration = sol.trajectory.phases.iter().map(|p| p.duration).sum();
    Ok(LocomotionSolution {
        sqp: sol,
        duration,
        rows: sqp.transcription().row_blocks(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupancy::{GmmCost, RigidTransform};

    #[test]
    fn occupancy_cost_derivatives_match_central_differences() {
        // The analytic path the transcription uses for the occupancy term, against central
        // differences of the plain evaluation: step 1e-5 m, so the truncation error is ~1e-10 on the
        // gradient and ~1e-6 on the Hessian (from differences of the analytic gradient).
        let model = OccupancyModel::builtin("talos").expect("shipped mixtures");
        let mix = mixtures_from_model(&model);
        let gmm = mix.get("left_foot").expect("a foot mixture");
        let place = RigidTransform::new(
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [0.05, 0.1, 0.0],
        )
        .unwrap();
        let level = gmm.mass_level(0.8, 20_000, 1).unwrap();
        // Both forms: the thesis's -log p (no levels) and the barrier, one term of each.
        for levels in [vec![None, None], vec![Some(level), Some(level - 1.0)]] {
            let cost = OccupancyCost {
                costs: vec![
                    GmmCost::new(gmm, RigidTransform::identity()).unwrap(),
                    GmmCost::new(gmm, place).unwrap(),
                ],
                levels,
                width: 0.5,
                weight: 0.7,
            };
            let f = |c: &[f64; 3]| {
                let mut x = [0.0; 9];
                x[..3].copy_from_slice(c);
                let mut out = [0.0];
                cost.eval(&x, &[0.0; 6], &[], &mut out);
                out[0]
            };
            let grad_at = |c: &[f64; 3]| {
                let mut x = [0.0; 9];
                x[..3].copy_from_slice(c);
                let (mut g, mut h) = ([0.0; 3], [0.0; 9]);
                let v = cost
                    .derivatives(&x, &[0.0; 6], &[], &mut g, &mut h)
                    .unwrap();
                (v, g, h)
            };
            for c in [[0.02, 0.05, 0.75], [-0.05, 0.12, 0.7], [0.1, 0.0, 0.8]] {
                let (v, g, h) = grad_at(&c);
                assert!((v - f(&c)).abs() <= 1e-12 * (1.0 + v.abs()));
                let eps = 1e-5;
                for a in 0..3 {
                    let (mut cp, mut cm) = (c, c);
                    cp[a] += eps;
                    cm[a] -= eps;
                    let fd = (f(&cp) - f(&cm)) / (2.0 * eps);
                    assert!(
                        (g[a] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "grad {a}: {} vs {fd}",
                        g[a]
                    );
                    let (gp, gm) = (grad_at(&cp).1, grad_at(&cm).1);
                    for b in 0..3 {
                        let fdh = (gp[b] - gm[b]) / (2.0 * eps);
                        let hv = h[b * 3 + a];
                        assert!(
                            (hv - fdh).abs() <= 1e-4 * (1.0 + fdh.abs()),
                            "hess {b},{a}: {hv} vs {fdh}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn barrier_is_flat_inside_and_the_log_density_outside() {
        // softplus against its closed forms: beta ln 2 at 0, ~0 (below 1e-8 beta) 20 widths inside,
        // u + beta ln(1 + e^(-u/beta)) outside (the thesis's term shifted by the level), and the
        // derivatives sigma(u/beta) and sigma(1 - sigma)/beta.
        let beta = 0.5;
        let (v0, d0, h0) = softplus(0.0, beta);
        assert!((v0 - beta * std::f64::consts::LN_2).abs() < 1e-15);
        assert!((d0 - 0.5).abs() < 1e-15 && (h0 - 0.25 / beta).abs() < 1e-15);
        let (vin, din, _) = softplus(-20.0 * beta, beta);
        assert!(vin < 1e-8 * beta && din < 1e-8);
        for u in [1.0, 5.0, 40.0] {
            let (v, d, h) = softplus(u, beta);
            assert!((v - (u + beta * (-u / beta).exp().ln_1p())).abs() < 1e-12);
            let sig = 1.0 / (1.0 + (-u / beta).exp());
            assert!((d - sig).abs() < 1e-15 && (h - sig * (1.0 - sig) / beta).abs() < 1e-15);
        }
        // No overflow far outside either.
        let (v, d, h) = softplus(1e4, beta);
        assert!((v - 1e4).abs() < 1e-9 && d == 1.0 && h == 0.0);
    }

    #[test]
    fn height_residual_jacobian_matches_central_differences() {
        // A flat foot and a 0.3 rad tilted one: the residual is affine, so central differences of
        // step 1e-6 are exact up to rounding (1e-9).
        let (s, c) = (0.3f64.sin(), 0.3f64.cos());
        let res = HeightResidual {
            feet: vec![
                ([0.0, 0.0, 1.0], [0.0, 0.1, 0.0]),
                ([s, 0.0, c], [0.3, -0.1, 0.15]),
            ],
            target: 0.87,
        };
        let x = [0.1, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let u = [0.0; 6];
        let nn = x.len() + u.len();
        let (mut r, mut jac) = ([0.0; 2], vec![f64::NAN; 2 * nn]);
        assert!(res.jacobian(&x, &u, &[], &mut r, &mut jac));
        assert!((r[0] - (0.9 - 0.87)).abs() < 1e-15);
        for col in 0..nn {
            let mut v: Vec<f64> = x.iter().chain(&u).copied().collect();
            let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
            v[col] += 1e-6;
            res.eval(&v[..9], &v[9..], &[], &mut rp);
            v[col] -= 2e-6;
            res.eval(&v[..9], &v[9..], &[], &mut rm);
            for k in 0..2 {
                let fd = (rp[k] - rm[k]) / 2e-6;
                assert!((fd - jac[k * nn + col]).abs() < 1e-9, "r{k}/z{col}");
            }
        }
    }

    #[test]
    fn analytic_sensitivities_match_the_dual_path() {
        // The centroidal dynamics and the effort residual have analytic Jacobians and the occupancy
        // term analytic derivatives, so every interval takes the plain-f64 sensitivity pass; forcing the
        // dual numbers must give the same values and derivatives up to the order of floating-point
        // operations: 1e-12 relative to the largest entry. Both formulations, with free durations (the T
        // column) and at a perturbed guess (nonzero velocities and momenta).
        let model = OccupancyModel::builtin("talos").expect("shipped mixtures");
        let mix = mixtures_from_model(&model);
        let sc = crate::locomotion::Scenario::builtin("stairs-handrail-15cm", None).unwrap();
        for (control, free) in [
            (ControlKind::Wrench, false),
            (ControlKind::Wrench, true),
            (ControlKind::Forces, true),
        ] {
            let settings = LocomotionSettings {
                control,
                optimize_durations: free,
                ..LocomotionSettings::default()
            };
            let rp = ResolvedProblem::new(&sc, &settings, Some(&mix)).unwrap();
            let tr = ocp::Transcription::new(&rp.build().unwrap());
            let mut z = tr.pack(&rp.initial_guess()).unwrap();
            for (j, v) in z.iter_mut().enumerate() {
                *v += 0.02 * (j as f64 * 0.7).sin();
            }
            let req = ocp::EvalRequest::Derivatives {
                hessian: HessianMode::GaussNewton,
                multipliers: None,
            };
            let (mut wa, mut wd) = (ocp::Workspace::new(&tr), ocp::Workspace::new(&tr));
            wd.set_analytic_sensitivities(false);
            tr.evaluate(&z, &mut wa, req).unwrap();
            tr.evaluate(&z, &mut wd, req).unwrap();
            let intervals: usize = tr.problem().phases().iter().map(|p| p.intervals()).sum();
            assert_eq!(
                wa.analytic_intervals(),
                intervals,
                "{control:?}: analytic path"
            );
            assert_eq!(wd.analytic_intervals(), 0);
            let agree = |a: &[f64], b: &[f64], what: &str| {
                let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                for (i, (x, y)) in a.iter().zip(b).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-12 * scale,
                        "{control:?} free {free} {what}[{i}]: {x} vs {y}"
                    );
                }
            };
            agree(&[wa.objective], &[wd.objective], "objective");
            agree(&wa.gradient, &wd.gradient, "gradient");
            agree(&wa.constraints, &wd.constraints, "constraints");
            agree(&wa.jacobian, &wd.jacobian, "jacobian");
            agree(&wa.hessian, &wd.hessian, "hessian");
        }
    }

    #[test]
    fn rates_residual_jacobian_matches_central_differences() {
        // The effort residual's analytic Jacobian (rows of the dynamics' rates) against central
        // differences of `eval`: the rates are bilinear, so h = 1e-6 leaves rounding only (~1e-9 on
        // entries of size |g| ~ 10): tolerance 1e-7.
        let x = [0.1, -0.2, 0.8, 0.3, 0.05, -0.1, 0.02, -0.03, 0.01];
        let pts = vec![[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [0.3, -0.1, 0.1]];
        for (dy, u) in [
            (
                CentroidalDynamics::Wrench,
                vec![0.1, -0.05, 1.02, 0.2, 0.3, -0.01],
            ),
            (
                CentroidalDynamics::Forces(pts),
                vec![
                    0.1, -0.05, 1.02, 0.2, 0.3, -0.01, 0.01, 0.02, 0.3, -0.02, 0.0, 0.35, 0.0,
                    0.01, 0.33,
                ],
            ),
        ] {
            let res = RatesResidual(dy);
            let nn = NX + u.len();
            let (mut r, mut jac) = ([0.0; 6], vec![f64::NAN; 6 * nn]);
            assert!(res.jacobian(&x, &u, &[], &mut r, &mut jac));
            let h = 1e-6;
            for c in 0..nn {
                let mut v: Vec<f64> = x.iter().chain(&u).copied().collect();
                let (mut rp, mut rm) = ([0.0; 6], [0.0; 6]);
                v[c] += h;
                res.eval(&v[..NX], &v[NX..], &[], &mut rp);
                v[c] -= 2.0 * h;
                res.eval(&v[..NX], &v[NX..], &[], &mut rm);
                for i in 0..6 {
                    let fd = (rp[i] - rm[i]) / (2.0 * h);
                    let a = jac[i * nn + c];
                    assert!((fd - a).abs() < 1e-7, "d r{i}/d z{c}: {a} vs {fd}");
                }
            }
        }
    }
}
