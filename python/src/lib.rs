//! `stride._stride`: the native half of the `stride` Python package (PyO3, abi3). The package's
//! `__init__.py` re-exports it; `stride/_stride.pyi` is its typed reference.
//!
//! Everything here is a thin conversion layer over `stride-robotics`: robots, scenarios and their
//! generators, the locomotion solve (with the GIL released), the receding-horizon controller step by
//! step, and the batch records. Errors become Python exceptions that carry stride's typed error
//! (`field`, `value`, `reason`).
use std::path::{Path, PathBuf};

use numpy::ndarray::{Array1, Array2};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use robotics::centroidal::{ControlKind, G0};
use robotics::contact::ContactError;
use robotics::kinematics::{ReferenceFrame, center_of_mass, com_jacobian, frame_jacobian};
use robotics::kinematics::{forward_kinematics, frame_placement};
use robotics::locomotion::batch::{CaseRecord, solve_scenario};
use robotics::locomotion::family::FamilySpec;
use robotics::locomotion::mpc::{Mpc as RsMpc, MpcSettings, plant_step};
use robotics::locomotion::report::for_each_node;
use robotics::locomotion::{
    LocomotionError, LocomotionSettings, LocomotionSolution, ResolvedProblem, RobotSpec,
    Scenario as RsScenario, mixtures_from_model, solve as rs_solve,
};
use robotics::model::{
    HumanoidPreset, ModelError, PackageResolver, RobotData, RobotModel, RootJoint, Srdf,
};
use robotics::occupancy::{OccupancyModel, ShippedMixtures};
use robotics::wholebody::{MomentumTask, WholeBodySettings, follow_plan};

mod cwc;
mod occupancy;
mod wholebody;

create_exception!(
    _stride,
    StrideError,
    PyException,
    "Base of stride's errors. Attributes: `field` (the input field at fault, or None), `value` (its value as text, or None), `reason` (what is expected, or None)."
);
create_exception!(
    _stride,
    ScenarioError,
    StrideError,
    "A scenario, contact sequence or setting that is invalid."
);
create_exception!(
    _stride,
    RobotError,
    StrideError,
    "A robot model (URDF, SRDF, built-in name, frame) that cannot be loaded or used."
);
create_exception!(
    _stride,
    SolveError,
    StrideError,
    "A problem the solver rejected before solving (a solve that runs and does not converge is a status, not an error)."
);

/// Which exception a stride error becomes.
#[derive(Clone, Copy)]
enum Kind {
    Scenario,
    Robot,
    Solve,
}

/// A stride exception with its `field`, `value` and `reason` attributes.
fn raise(
    kind: Kind,
    message: String,
    field: Option<String>,
    value: Option<String>,
    reason: Option<String>,
) -> PyErr {
    let err = match kind {
        Kind::Scenario => ScenarioError::new_err(message),
        Kind::Robot => RobotError::new_err(message),
        Kind::Solve => SolveError::new_err(message),
    };
    Python::attach(|py| {
        let v = err.value(py);
        // Setting attributes on a fresh exception cannot fail short of memory exhaustion.
        let _ = v.setattr("field", field);
        let _ = v.setattr("value", value);
        let _ = v.setattr("reason", reason);
    });
    err
}

/// The Python exception of a locomotion error.
fn loco_err(e: LocomotionError) -> PyErr {
    let message = e.to_string();
    match e {
        LocomotionError::InvalidSetting {
            field,
            value,
            reason,
        } => raise(
            Kind::Scenario,
            message,
            Some(field),
            Some(value),
            Some(reason),
        ),
        LocomotionError::Contact(ContactError::InvalidParameter {
            field,
            value,
            reason,
        }) => raise(
            Kind::Scenario,
            message,
            Some(field.into()),
            Some(value.to_string()),
            Some(reason.into()),
        ),
        LocomotionError::UnknownScenario { name } => raise(
            Kind::Scenario,
            message,
            Some("scenario".into()),
            Some(name),
            None,
        ),
        LocomotionError::UnknownRobot { name } => {
            raise(Kind::Robot, message, Some("robot".into()), Some(name), None)
        }
        LocomotionError::Model { path, .. } => {
            raise(Kind::Robot, message, Some("path".into()), Some(path), None)
        }
        LocomotionError::Ocp(_) | LocomotionError::PlanNotConverged { .. } => {
            raise(Kind::Solve, message, None, None, None)
        }
        _ => raise(Kind::Scenario, message, None, None, None),
    }
}

/// The Python exception of a robot-model error.
fn model_err(e: ModelError) -> PyErr {
    raise(Kind::Robot, e.to_string(), None, None, None)
}

/// A `(rows, cols)` NumPy array of row-major `data`.
fn matrix<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = Array2::from_shape_vec((rows, cols), data)
        .map_err(|e| StrideError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, a))
}

/// `json.loads(text)`.
fn from_json<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `json.dumps(obj)`.
fn to_json(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    obj.py()
        .import("json")?
        .call_method1("dumps", (obj,))?
        .extract()
}

/// A frame placement as NumPy arrays: rotation (3, 3) and translation (3,).
type Placement<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// A robot: its kinematic model (for kinematics and the whole-body figures) and its centroidal
/// description (mass, standing CoM height, soles, kinematic box: what the locomotion OCP uses).
#[pyclass(module = "stride", frozen)]
struct Robot {
    model: RobotModel,
    spec: RobotSpec,
    /// Whether this is a built-in robot (whose class has shipped occupancy mixtures).
    builtin: bool,
}

impl Robot {
    /// The reference configuration: `q` when given (checked), else `half_sitting`, else neutral.
    fn config(&self, q: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Vec<f64>> {
        let q = match q {
            Some(q) => q.as_slice()?.to_vec(),
            None => self
                .model
                .reference_configuration("half_sitting")
                .map(<[f64]>::to_vec)
                .unwrap_or_else(|_| self.model.neutral()),
        };
        if q.len() != self.model.nq {
            return Err(raise(
                Kind::Robot,
                format!("q has {} values, the model {} (nq)", q.len(), self.model.nq),
                Some("q".into()),
                Some(q.len().to_string()),
                Some(format!("{} values", self.model.nq)),
            ));
        }
        Ok(q)
    }

    fn frame(&self, name: &str) -> PyResult<usize> {
        self.model.frame_id(name).map_err(|e| {
            raise(
                Kind::Robot,
                e.to_string(),
                Some("frame".into()),
                Some(name.into()),
                None,
            )
        })
    }
}

#[pymethods]
impl Robot {
    /// A built-in robot: `"hrp2"` or `"talos"` (anthropometric models of those classes).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        let spec = RobotSpec::builtin(name).map_err(loco_err)?;
        let preset: HumanoidPreset = name.parse().map_err(|_| {
            raise(
                Kind::Robot,
                format!("unknown robot `{name}` (built in: hrp2, talos)"),
                Some("robot".into()),
                Some(name.into()),
                None,
            )
        })?;
        let mut model = RobotModel::builtin(preset).map_err(model_err)?;
        model.add_standard_frame_aliases();
        Ok(Self {
            model,
            spec,
            builtin: true,
        })
    }

    /// A robot from a URDF file, with its SRDF (reference configurations) when given.
    ///
    /// `package_root` is the folder `package://` URIs resolve against; `robot_class` ("talos" or
    /// "hrp2") gives the soles and the kinematic box the OCP uses around the model's own mass and
    /// standing CoM height.
    #[staticmethod]
    #[pyo3(signature = (path, srdf=None, package_root=None, robot_class="talos"))]
    fn from_urdf(
        path: PathBuf,
        srdf: Option<PathBuf>,
        package_root: Option<PathBuf>,
        robot_class: &str,
    ) -> PyResult<Self> {
        let resolver = PackageResolver::new(package_root);
        let mut model = RobotModel::from_urdf_file(&path, &resolver, RootJoint::FreeFlyer)
            .map_err(model_err)?;
        if let Some(s) = srdf {
            model
                .apply_srdf(&Srdf::from_file(&s).map_err(model_err)?)
                .map_err(model_err)?;
        }
        model.add_standard_frame_aliases();
        let class = RobotSpec::builtin(robot_class).map_err(loco_err)?;
        let spec = RobotSpec::from_model(&model, &class).map_err(loco_err)?;
        Ok(Self {
            model,
            spec,
            builtin: false,
        })
    }

    /// The model's name.
    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    /// The centroidal class name the OCP uses (`talos`, `hrp2`, or the URDF's).
    #[getter]
    fn class_name(&self) -> String {
        self.spec.name.clone()
    }

    /// Total mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.model.total_mass()
    }

    /// Standing CoM height above the soles (m), as the OCP uses it.
    #[getter]
    fn com_height(&self) -> f64 {
        self.spec.com_height
    }

    /// Configuration size.
    #[getter]
    fn nq(&self) -> usize {
        self.model.nq
    }

    /// Velocity size.
    #[getter]
    fn nv(&self) -> usize {
        self.model.nv
    }

    /// Names of the model's frames.
    #[getter]
    fn frames(&self) -> Vec<String> {
        self.model.frames.iter().map(|f| f.name.clone()).collect()
    }

    /// The neutral configuration (nq,).
    fn neutral<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.neutral())
    }

    /// A named reference configuration of the SRDF (or the built-in's `half_sitting`), (nq,).
    fn configuration<'py>(
        &self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self
            .model
            .reference_configuration(name)
            .map_err(model_err)?;
        Ok(PyArray1::from_vec(py, q.to_vec()))
    }

    /// Centre of mass in the world (3,) at `q` (default: `half_sitting`, else neutral).
    #[pyo3(signature = (q=None))]
    fn com<'py>(
        &self,
        py: Python<'py>,
        q: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.config(q)?;
        let mut data = RobotData::new(&self.model);
        let c = center_of_mass(&self.model, &mut data, &q).map_err(model_err)?;
        Ok(PyArray1::from_vec(py, c.to_vec()))
    }

    /// CoM Jacobian (3, nv) at `q`: `dc/dt = J v`.
    #[pyo3(signature = (q=None))]
    fn com_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.config(q)?;
        let mut data = RobotData::new(&self.model);
        let j = com_jacobian(&self.model, &mut data, &q).map_err(model_err)?;
        let data: Vec<f64> = (0..3)
            .flat_map(|r| (0..j.ncols()).map(move |c| j[(r, c)]))
            .collect();
        matrix(py, 3, self.model.nv, data)
    }

    /// Placement of a frame at `q`: `(R (3, 3), t (3,))` in the world.
    #[pyo3(signature = (frame, q=None))]
    fn frame_placement<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        q: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Placement<'py>> {
        let id = self.frame(frame)?;
        let q = self.config(q)?;
        let mut data = RobotData::new(&self.model);
        forward_kinematics(&self.model, &mut data, &q).map_err(model_err)?;
        let p = frame_placement(&self.model, &data, id);
        let r = p.rotation.iter().flatten().copied().collect();
        Ok((
            matrix(py, 3, 3, r)?,
            PyArray1::from_vec(py, p.translation.to_vec()),
        ))
    }

    /// Jacobian of a frame (6, nv), rows `[linear; angular]`, in world-aligned axes (or the frame's
    /// own with `local=True`).
    #[pyo3(signature = (frame, q=None, local=false))]
    fn frame_jacobian<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        q: Option<PyReadonlyArray1<'_, f64>>,
        local: bool,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let id = self.frame(frame)?;
        let q = self.config(q)?;
        let mut data = RobotData::new(&self.model);
        let reference = if local {
            ReferenceFrame::Local
        } else {
            ReferenceFrame::WorldAligned
        };
        let j = frame_jacobian(&self.model, &mut data, &q, id, reference).map_err(model_err)?;
        let data: Vec<f64> = (0..6)
            .flat_map(|r| (0..j.ncols()).map(move |c| j[(r, c)]))
            .collect();
        matrix(py, 6, self.model.nv, data)
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}, mass={:.2} kg, nq={}, nv={})",
            self.model.name,
            self.model.total_mass(),
            self.model.nq,
            self.model.nv
        )
    }
}

/// A locomotion scenario: the robot class, the contact sequence and the discretization.
#[pyclass(module = "stride", frozen)]
#[derive(Clone)]
struct Scenario {
    inner: RsScenario,
}

#[pymethods]
impl Scenario {
    /// A bundled scenario (`walk`, `long-steps`, `stairs-10cm`, `stairs-handrail-15cm`), on `robot`
    /// when given, with friction `mu` (stairs only; default 0.7).
    #[staticmethod]
    #[pyo3(signature = (name, robot=None, mu=None))]
    fn builtin(name: &str, robot: Option<&Robot>, mu: Option<f64>) -> PyResult<Self> {
        let inner = RsScenario::builtin_with_friction(name, robot.map(|r| r.spec.clone()), mu)
            .map_err(loco_err)?;
        Ok(Self { inner })
    }

    /// A scenario from JSON text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: RsScenario::from_json(text).map_err(loco_err)?,
        })
    }

    /// A scenario from a JSON file (the format of `stride schema scenario`).
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        let text = read_text(&path, "scenario", "path")?;
        RsScenario::from_json(&text)
            .map(|inner| Self { inner })
            .map_err(|e| {
                let err = loco_err(e);
                Python::attach(|py| {
                    let msg = format!("scenario `{}`: {}", path.display(), err.value(py));
                    let new = raise(Kind::Scenario, msg, None, None, None);
                    for a in ["field", "value", "reason"] {
                        if let Ok(v) = err.value(py).getattr(a) {
                            let _ = new.value(py).setattr(a, v);
                        }
                    }
                    new
                })
            })
    }

    /// A scenario from a dict (the JSON format as Python objects).
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::from_json(&to_json(d)?)
    }

    /// The scenario as JSON text.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(|e| StrideError::new_err(e.to_string()))
    }

    /// The scenario as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &self.to_json()?)
    }

    /// The same scenario on another robot.
    fn with_robot(&self, robot: &Robot) -> Self {
        let mut inner = self.inner.clone();
        inner.robot = robot.spec.clone();
        Self { inner }
    }

    /// The same scenario with another number of shooting intervals per second.
    fn with_intervals_per_second(&self, n: f64) -> PyResult<Self> {
        let mut inner = self.inner.clone();
        inner.intervals_per_second = n;
        inner.validate().map_err(loco_err)?;
        Ok(Self { inner })
    }

    /// Name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Robot class name.
    #[getter]
    fn robot(&self) -> String {
        self.inner.robot.name.clone()
    }

    /// Number of contact phases.
    #[getter]
    fn phases(&self) -> usize {
        self.inner.sequence.phases.len()
    }

    /// Motion duration as scheduled (s).
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.sequence.total_duration()
    }

    /// Shooting intervals per second of motion.
    #[getter]
    fn intervals_per_second(&self) -> f64 {
        self.inner.intervals_per_second
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, robot={:?}, {} phases, {:.1} s)",
            self.inner.name,
            self.inner.robot.name,
            self.inner.sequence.phases.len(),
            self.inner.sequence.total_duration()
        )
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}

/// A family of random scenarios, `"walk:N"` or `"stairs:N"`, from `seed`; `ranges` overrides the
/// default ranges (a dict of `stride`, `steps`, `step_height`, `yaw`, `mu` as `[low, high]`,
/// `robots` as a list of names, `intervals_per_second`).
#[pyfunction]
#[pyo3(signature = (family, seed=1, ranges=None))]
fn generate(
    family: &str,
    seed: u64,
    ranges: Option<&Bound<'_, PyDict>>,
) -> PyResult<Vec<Scenario>> {
    let mut spec: FamilySpec = family.parse().map_err(loco_err)?;
    if let Some(r) = ranges {
        let mut value =
            serde_json::to_value(&spec.ranges).map_err(|e| StrideError::new_err(e.to_string()))?;
        merge(&mut value, &parse_json(&to_json(r.as_any())?)?);
        spec.ranges = robotics::json::from_str(&value.to_string()).map_err(|e| {
            raise(
                Kind::Scenario,
                format!("ranges: {e}"),
                Some("ranges".into()),
                None,
                None,
            )
        })?;
    }
    let lib = spec.generate(seed).map_err(loco_err)?;
    Ok(lib.into_iter().map(|inner| Scenario { inner }).collect())
}

fn parse_json(text: &str) -> PyResult<serde_json::Value> {
    serde_json::from_str(text).map_err(|e| StrideError::new_err(e.to_string()))
}

/// Writes the fields of `patch` into `base`, recursively for objects.
fn merge(base: &mut serde_json::Value, patch: &serde_json::Value) {
    match (base, patch) {
        (serde_json::Value::Object(b), serde_json::Value::Object(p)) => {
            for (k, v) in p {
                merge(b.entry(k.clone()).or_insert(serde_json::Value::Null), v);
            }
        }
        (b, p) => *b = p.clone(),
    }
}

/// `base` with the fields of the user's settings dict written over it (strictly parsed: an unknown
/// or mistyped field raises `ScenarioError` naming `settings`).
fn patched<T>(base: &T, patch: &Bound<'_, PyDict>) -> PyResult<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut value = serde_json::to_value(base).map_err(|e| StrideError::new_err(e.to_string()))?;
    merge(&mut value, &parse_json(&to_json(patch.as_any())?)?);
    robotics::json::from_str(&value.to_string()).map_err(|e| {
        raise(
            Kind::Scenario,
            format!("settings: {e}"),
            Some("settings".into()),
            None,
            None,
        )
    })
}

/// A scenario from what the user gave: a `Scenario`, a bundled name, a JSON file path, or a dict.
fn scenario_of(obj: &Bound<'_, PyAny>) -> PyResult<RsScenario> {
    if let Ok(s) = obj.extract::<PyRef<'_, Scenario>>() {
        return Ok(s.inner.clone());
    }
    if let Ok(name) = obj.extract::<String>() {
        if robotics::locomotion::BUILTIN_SCENARIOS.contains(&name.as_str()) {
            return Scenario::builtin(&name, None, None).map(|s| s.inner);
        }
        return Scenario::from_file(name.into()).map(|s| s.inner);
    }
    if obj.cast::<PyDict>().is_ok() {
        return Scenario::from_dict(obj).map(|s| s.inner);
    }
    Err(raise(
        Kind::Scenario,
        "scenario: expected a Scenario, a bundled name, a JSON file path or a dict".into(),
        Some("scenario".into()),
        Some(obj.repr().map_or_else(|_| "?".into(), |r| r.to_string())),
        None,
    ))
}

/// The settings of a solve: the defaults, then `control`, then the `settings` dict (fields of
/// `LocomotionSettings`, nested as in `problem.json`'s `settings`).
fn settings_of(
    control: &str,
    settings: Option<&Bound<'_, PyDict>>,
    single_thread: bool,
) -> PyResult<LocomotionSettings> {
    let control: ControlKind = control.parse().map_err(|e: String| {
        raise(
            Kind::Scenario,
            e,
            Some("control".into()),
            Some(control.into()),
            Some("wrench or forces".into()),
        )
    })?;
    let mut s = LocomotionSettings {
        control,
        ..LocomotionSettings::default()
    };
    if let Some(d) = settings {
        s = patched(&s, d)?;
    }
    if single_thread {
        s.sqp.parallel_evaluation = false;
        s.sqp.qp.parallel = false;
    }
    Ok(s)
}

/// The result of a solve: status, iteration log, timings and the trajectories at the nodes.
///
/// The node arrays list every node of every phase, a phase's last node and the next phase's first
/// (the same instant) both included, as `trajectory.csv` does.
#[pyclass(module = "stride", frozen)]
struct Solution {
    problem: ResolvedProblem,
    sol: LocomotionSolution,
}

impl Solution {
    /// Per-node rows: (time, phase, x, wrench in N and N m).
    fn nodes(&self) -> Vec<(f64, usize, Vec<f64>, [f64; 6])> {
        let mut rows = Vec::new();
        let weight = self.problem.robot.mass * G0;
        for_each_node(&self.sol, |k, _, t, x, u| {
            let y = self.problem.dynamics(k).wrench(u);
            rows.push((t, k, x.to_vec(), y.map(|v| v * weight)));
        });
        rows
    }

    fn state_block<'py>(
        &self,
        py: Python<'py>,
        from: usize,
        scale: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows = self.nodes();
        let data = rows
            .iter()
            .flat_map(|r| r.2[from..from + 3].iter().map(move |v| v * scale))
            .collect();
        matrix(py, rows.len(), 3, data)
    }
}

#[pymethods]
impl Solution {
    /// The whole-body motion following this plan (as `stride solve --whole-body`): second-order
    /// hierarchical inverse kinematics at `rate` Hz, foot swings `clearance` m above the higher of
    /// their surfaces, the plan's angular momentum tracked with weight `angular_momentum` when given,
    /// and the self-collision distance checked at every `collision_stride`-th sample (0: not at all).
    ///
    /// `robot` is the kinematic model to move (default: the built-in of the plan's robot class).
    /// Swing waypoints of the scenario file (its `"whole_body"` object) are not used here. The GIL is
    /// released meanwhile. A plan that is not followed is reported (`followed`, `report`), not raised;
    /// a plan that did not converge raises `SolveError`.
    #[pyo3(signature = (robot=None, rate=200.0, clearance=0.05, angular_momentum=None, collision_stride=0))]
    fn whole_body(
        &self,
        py: Python<'_>,
        robot: Option<&Robot>,
        rate: f64,
        clearance: f64,
        angular_momentum: Option<f64>,
        collision_stride: usize,
    ) -> PyResult<wholebody::WholeBodyMotion> {
        if !self.sol.converged() {
            return Err(raise(
                Kind::Solve,
                format!(
                    "whole body: the plan did not converge ({:?}): {}",
                    self.sol.sqp.status, self.sol.sqp.message
                ),
                Some("status".into()),
                Some(format!("{:?}", self.sol.sqp.status)),
                Some("a converged plan".into()),
            ));
        }
        let class = &self.problem.robot.name;
        let builtin;
        let model = match robot {
            Some(r) => &r.model,
            None => {
                let preset = class.parse::<HumanoidPreset>().map_err(|_| {
                    raise(
                        Kind::Robot,
                        format!("the plan's robot `{class}` has no built-in kinematic model: give robot=Robot.from_urdf(...)"),
                        Some("robot".into()),
                        Some(class.clone()),
                        None,
                    )
                })?;
                builtin = RobotModel::builtin(preset).map_err(model_err)?;
                &builtin
            }
        };
        let mut settings = WholeBodySettings {
            rate,
            angular_momentum: angular_momentum.map(|weight| MomentumTask {
                weight,
                damping: 10.0,
            }),
            ..WholeBodySettings::default()
        };
        settings.swings.surface_clearance = clearance;
        let followed = py
            .detach(|| {
                follow_plan(
                    model,
                    &self.problem,
                    &self.sol,
                    &settings,
                    &[],
                    collision_stride,
                )
            })
            .map_err(wholebody::wholebody_err)?;
        Ok(wholebody::WholeBodyMotion {
            model: followed.model,
            motion: followed.motion,
        })
    }

    /// SQP status (`Converged`, `MaxIterations`, `TimeLimit`, ...).
    #[getter]
    fn status(&self) -> String {
        format!("{:?}", self.sol.sqp.status)
    }

    /// Whether the SQP converged.
    #[getter]
    fn converged(&self) -> bool {
        self.sol.converged()
    }

    /// The solver's message.
    #[getter]
    fn message(&self) -> String {
        self.sol.sqp.message.clone()
    }

    /// SQP iterations.
    #[getter]
    fn iterations(&self) -> usize {
        self.sol.sqp.iterations
    }

    /// Objective at the last iterate.
    #[getter]
    fn objective(&self) -> f64 {
        self.sol.sqp.objective
    }

    /// Motion duration at the solution (s).
    #[getter]
    fn duration(&self) -> f64 {
        self.sol.duration
    }

    /// Scenario name.
    #[getter]
    fn scenario(&self) -> String {
        self.problem.scenario.clone()
    }

    /// Robot mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.problem.robot.mass
    }

    /// Wall times (s): `total`, `qp`, `derivatives`, `line_search`, `other`.
    #[getter]
    fn timing<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.sol.sqp.timing;
        let d = PyDict::new(py);
        d.set_item("total", t.total)?;
        d.set_item("qp", t.qp)?;
        d.set_item("derivatives", t.derivatives)?;
        d.set_item("line_search", t.line_search)?;
        d.set_item("other", t.other())?;
        Ok(d)
    }

    /// The iteration log: one dict per SQP iteration (the columns of the printed table).
    #[getter]
    fn log<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.sol.sqp.info)
            .map_err(|e| StrideError::new_err(e.to_string()))?;
        from_json(py, &text)
    }

    /// Node times (n,) in s.
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.nodes().iter().map(|r| r.0).collect())
    }

    /// Phase index of each node (n,).
    #[getter]
    fn phase<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_owned_array(
            py,
            Array1::from_iter(self.nodes().iter().map(|r| r.1 as i64)),
        )
    }

    /// CoM positions (n, 3) in m.
    #[getter]
    fn c<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.state_block(py, 0, 1.0)
    }

    /// CoM velocities (n, 3) in m/s.
    #[getter]
    fn c_dot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.state_block(py, 3, 1.0)
    }

    /// Angular momentum about the CoM (n, 3) in kg m²/s.
    #[getter]
    #[allow(non_snake_case)]
    fn L<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.state_block(py, 6, self.problem.robot.mass)
    }

    /// The contact wrench at each node (n, 6): force (N) and torque about the world origin (N m);
    /// a phase's last node repeats its last interval's control.
    #[getter]
    fn controls<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows = self.nodes();
        let data = rows.iter().flat_map(|r| r.3).collect();
        matrix(py, rows.len(), 6, data)
    }

    /// The solution as the JSON of `solution.json`.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.sol).map_err(|e| StrideError::new_err(e.to_string()))
    }

    /// The resolved problem as the JSON of `problem.json`.
    fn problem_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.problem).map_err(|e| StrideError::new_err(e.to_string()))
    }

    /// The nodes as the CSV text of `trajectory.csv`.
    fn to_csv(&self) -> PyResult<String> {
        let mut out = Vec::new();
        robotics::locomotion::report::write_csv(&self.problem, &self.sol, &mut out)
            .map_err(|e| StrideError::new_err(e.to_string()))?;
        String::from_utf8(out).map_err(|e| StrideError::new_err(e.to_string()))
    }

    /// The batch record (one table row): id, scenario, robot, status, converged, iterations,
    /// objective, solve_seconds, duration, message.
    #[pyo3(signature = (id=None))]
    fn record<'py>(&self, py: Python<'py>, id: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
        let r = CaseRecord::solved(
            id.unwrap_or(&self.problem.scenario),
            &self.problem,
            &self.sol,
        );
        let text = serde_json::to_string(&r).map_err(|e| StrideError::new_err(e.to_string()))?;
        from_json(py, &text)
    }

    fn __repr__(&self) -> String {
        format!(
            "Solution({:?}, status={:?}, iterations={}, objective={:.6e}, {:.3} s)",
            self.problem.scenario,
            self.sol.sqp.status,
            self.sol.sqp.iterations,
            self.sol.sqp.objective,
            self.sol.sqp.timing.total
        )
    }
}

/// Solves the multi-contact centroidal OCP (thesis eq. 4.20) of a scenario.
///
/// `scenario` is a `Scenario`, a bundled name, a scenario JSON file path or a dict; `robot` replaces
/// its robot class; `control` is `"wrench"` (inner CWC) or `"forces"` (exact friction cones);
/// `occupancy` is `True` (the built-in robots' shipped mixtures; off for other robots), `False`, or
/// an `Occupancy` (`learn_occupancy`) or the path of an occupancy model JSON (`stride learn` output); `settings` is a dict of
/// `LocomotionSettings` fields (e.g. `{"sqp": {"max_iter": 30}, "alpha": 0.3}`); `single_thread`
/// keeps the solve on the calling thread.
///
/// The GIL is released while solving, so Python threads run solves side by side. A solve that runs
/// and does not converge is returned with its status; bad input raises `ScenarioError`,
/// `RobotError` or `SolveError`.
#[pyfunction]
#[pyo3(signature = (scenario, robot=None, control="wrench", occupancy=None, settings=None, single_thread=false))]
fn solve(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    robot: Option<&Robot>,
    control: &str,
    occupancy: Option<&Bound<'_, PyAny>>,
    settings: Option<&Bound<'_, PyDict>>,
    single_thread: bool,
) -> PyResult<Solution> {
    let mut scenario = scenario_of(scenario)?;
    if let Some(r) = robot {
        scenario.robot = r.spec.clone();
    }
    let mut settings = settings_of(control, settings, single_thread)?;
    // A URDF robot is not the built-in of the same name: it has no shipped mixtures (as `stride
    // solve --urdf`); give `occupancy=PATH` for its own.
    let asked = settings.occupancy;
    if robot.is_some_and(|r| !r.builtin) {
        settings.occupancy = false;
    }
    let given = match occupancy {
        None => None,
        Some(o) => {
            if let Ok(m) = o.extract::<PyRef<'_, occupancy::Occupancy>>() {
                Some(mixtures_from_model(&m.model))
            } else if let Ok(on) = o.extract::<bool>() {
                settings.occupancy = settings.occupancy && on;
                None
            } else {
                Some(read_occupancy(&o.extract::<PathBuf>()?)?)
            }
        }
    };
    let (problem, sol) = match given {
        None => py
            .detach(|| solve_scenario(&scenario, &settings, ShippedMixtures::Stance))
            .map_err(loco_err)?,
        Some(mixtures) => {
            settings.occupancy = asked;
            py.detach(|| {
                let problem = ResolvedProblem::new(&scenario, &settings, Some(&mixtures))?;
                let sol = rs_solve(&problem, None)?;
                Ok((problem, sol))
            })
            .map_err(loco_err)?
        }
    };
    Ok(Solution { problem, sol })
}

/// The text of the file at `path`, or a `ScenarioError` "reading WHAT `path`: ..." naming `field`
/// and the path.
pub(crate) fn read_text(path: &Path, what: &str, field: &str) -> PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| {
        raise(
            Kind::Scenario,
            format!("reading {what} `{}`: {e}", path.display()),
            Some(field.into()),
            Some(path.display().to_string()),
            None,
        )
    })
}

fn read_occupancy(path: &Path) -> PyResult<robotics::locomotion::Mixtures> {
    let text = read_text(path, "occupancy model", "occupancy")?;
    let model = OccupancyModel::from_json_str(&text).map_err(|e| {
        raise(
            Kind::Scenario,
            format!("occupancy model `{}`: {e}", path.display()),
            Some("occupancy".into()),
            Some(path.display().to_string()),
            None,
        )
    })?;
    Ok(mixtures_from_model(&model))
}

/// The receding-horizon controller (real-time iterations) of the centroidal model, stepped from
/// Python: build it on a scenario (it solves the plan and the first window), then call
/// `step(state)` once per control period with the measured state `(c, c_dot, L/m)` (9,) and apply
/// the returned wrench (6,) to your plant (`plant_step` integrates the model's own).
#[pyclass(module = "stride", unsendable)]
struct Mpc {
    inner: RsMpc,
}

#[pymethods]
impl Mpc {
    /// `horizon` is the window length (s); `settings` a dict of `MpcSettings` fields (the push is
    /// off unless given there).
    #[new]
    #[pyo3(signature = (scenario, horizon=2.5, settings=None))]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        horizon: f64,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let scenario = scenario_of(scenario)?;
        let mut s = MpcSettings {
            horizon,
            push: None,
            ..MpcSettings::default()
        };
        if let Some(d) = settings {
            s = patched(&s, d)?;
        }
        let inner = py
            .detach(|| RsMpc::new(&scenario, &s, None))
            .map_err(loco_err)?;
        Ok(Self { inner })
    }

    /// The plan's initial state (9,): `(c, c_dot, L/m)`.
    fn initial_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.initial_state().to_vec())
    }

    /// The plan's state at time `t` (9,).
    fn plan_state<'py>(&self, py: Python<'py>, t: f64) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.plan_state(t).to_vec())
    }

    /// One control step from the measured `state` (9,): returns `(wrench (6,), info)` with `info`
    /// a dict of `time` (s), `qp_solved`, `qp_iterations`. The wrench is in body-weight units,
    /// torque about the world origin, as `plant_step` takes it.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        state: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let s = state.as_slice()?;
        let x: [f64; 9] = s.try_into().map_err(|_| {
            raise(
                Kind::Scenario,
                format!("state has {} values, expected 9 (c, c_dot, L/m)", s.len()),
                Some("state".into()),
                Some(s.len().to_string()),
                Some("9 values".into()),
            )
        })?;
        let out = self.inner.step(&x).map_err(loco_err)?;
        let info = PyDict::new(py);
        info.set_item("time", out.time)?;
        info.set_item("qp_solved", out.qp_solved)?;
        info.set_item("qp_iterations", out.qp_iterations)?;
        Ok((PyArray1::from_vec(py, out.control.to_vec()), info))
    }

    /// Control period (s).
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.control_period()
    }

    /// Time of the next step (s).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The robot's mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.inner.problem().robot.mass
    }
}

/// Integrates the centroidal model over `[t, t + dt]` under the wrench `control` (6,), in
/// `substeps` RK4 steps, with no push: the plant of `stride mpc`.
#[pyfunction]
#[pyo3(signature = (state, control, t, dt, mass, substeps=20))]
fn plant_step_py<'py>(
    py: Python<'py>,
    state: PyReadonlyArray1<'_, f64>,
    control: PyReadonlyArray1<'_, f64>,
    t: f64,
    dt: f64,
    mass: f64,
    substeps: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x: [f64; 9] = state
        .as_slice()?
        .try_into()
        .map_err(|_| ScenarioError::new_err("state: expected 9 values"))?;
    let u: [f64; 6] = control
        .as_slice()?
        .try_into()
        .map_err(|_| ScenarioError::new_err("control: expected 6 values"))?;
    Ok(PyArray1::from_vec(
        py,
        plant_step(&x, &u, t, dt, None, mass, substeps.max(1)).to_vec(),
    ))
}

/// The names of the bundled scenarios.
#[pyfunction]
fn builtin_scenarios() -> Vec<&'static str> {
    robotics::locomotion::BUILTIN_SCENARIOS.to_vec()
}

/// The batch summary of records (dicts as `Solution.record()` gives): status counts, time
/// quantiles, the slowest and failed cases, as a dict; `table` gives the printed table too.
#[pyfunction]
fn summarize<'py>(py: Python<'py>, records: &Bound<'py, PyList>) -> PyResult<Bound<'py, PyAny>> {
    let recs: Vec<CaseRecord> = serde_json::from_str(&to_json(records.as_any())?)
        .map_err(|e| StrideError::new_err(format!("records: {e}")))?;
    let s = robotics::locomotion::batch::BatchSummary::new(&recs);
    let mut table = Vec::new();
    s.write_table(&mut table)
        .map_err(|e| StrideError::new_err(e.to_string()))?;
    let mut v = serde_json::to_value(&s).map_err(|e| StrideError::new_err(e.to_string()))?;
    v["table"] = String::from_utf8_lossy(&table).into_owned().into();
    from_json(py, &v.to_string())
}

/// The native module.
#[pymodule]
fn _stride(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("StrideError", py.get_type::<StrideError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("RobotError", py.get_type::<RobotError>())?;
    m.add("SolveError", py.get_type::<SolveError>())?;
    m.add_class::<Robot>()?;
    m.add_class::<Scenario>()?;
    m.add_class::<Solution>()?;
    m.add_class::<Mpc>()?;
    m.add_class::<wholebody::WholeBodyMotion>()?;
    m.add_class::<occupancy::Occupancy>()?;
    m.add_class::<cwc::ContactWrenchCone>()?;
    m.add_function(wrap_pyfunction!(occupancy::learn_occupancy, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(summarize, m)?)?;
    let f = wrap_pyfunction!(plant_step_py, m)?;
    m.add("plant_step", f)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
