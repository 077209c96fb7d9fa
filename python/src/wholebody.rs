//! The whole-body stage from Python: `Solution.whole_body(...)` returns a [`WholeBodyMotion`]
//! (configurations as NumPy arrays, joint names, the tracking report), computed by
//! `robotics::wholebody::follow_plan` as `stride solve --whole-body` does.
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use robotics::model::RobotModel;
use robotics::wholebody::{WholeBodyError, WholeBodyMotion as RsMotion};

use crate::{Kind, from_json, matrix, raise};

/// The Python exception of a whole-body error (`SolveError`; `ScenarioError` for bad settings or
/// waypoints, with their field and value).
pub(crate) fn wholebody_err(e: WholeBodyError) -> PyErr {
    let message = e.to_string();
    match e {
        WholeBodyError::InvalidSetting {
            field,
            value,
            reason,
        }
        | WholeBodyError::InvalidWaypoint {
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
        WholeBodyError::UnknownEffector { effector, .. } => raise(
            Kind::Robot,
            message,
            Some("effector".into()),
            Some(effector),
            None,
        ),
        WholeBodyError::NoFreeFlyer { robot } => raise(
            Kind::Robot,
            message,
            Some("robot".into()),
            Some(robot),
            Some("a free-flyer root joint".into()),
        ),
        _ => raise(Kind::Solve, message, None, None, None),
    }
}

/// A whole-body motion following a centroidal plan (second-order hierarchical inverse
/// kinematics): the configurations at the control rate and the tracking report.
///
/// `configurations` has `nq` columns (base position, base quaternion `x y z w`, then the joints in
/// model order, as `wholebody.csv`); `joint_names` names the joint columns after the 7 base ones.
#[pyclass(module = "stride", frozen)]
pub(crate) struct WholeBodyMotion {
    pub(crate) model: RobotModel,
    pub(crate) motion: RsMotion,
}

#[pymethods]
impl WholeBodyMotion {
    /// The robot's name.
    #[getter]
    fn robot(&self) -> String {
        self.motion.robot.clone()
    }

    /// Control period (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.motion.dt
    }

    /// Sample times (s), shape (n,).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.motion.times.clone())
    }

    /// Configurations, shape (n, nq).
    #[getter]
    fn configurations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.motion.configurations.len();
        let data = self.motion.configurations.concat();
        matrix(py, n, self.model.nq, data)
    }

    /// Velocities, shape (n, nv) (base twist in the base frame, then the joints).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.motion.velocities.len();
        let data = self.motion.velocities.concat();
        matrix(py, n, self.model.nv, data)
    }

    /// Names of the one-degree-of-freedom joints, in the order of the configuration columns after
    /// the 7 base ones.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model
            .joints
            .iter()
            .filter(|j| j.kind.nq() == 1)
            .map(|j| j.name.clone())
            .collect()
    }

    /// Whether every task was followed within its threshold (the report's `failures` is empty).
    #[getter]
    fn followed(&self) -> bool {
        self.motion.report.failures.is_empty()
    }

    /// RMS CoM error against the plan (m).
    #[getter]
    fn com_error_rms(&self) -> f64 {
        self.motion.report.com_error_rms
    }

    /// Largest CoM error against the plan (m).
    #[getter]
    fn com_error_max(&self) -> f64 {
        self.motion.report.com_error_max
    }

    /// The whole tracking report as a dict (the `report` of `wholebody.json`: errors, per-effector
    /// statistics, joint margins, self-collision summary, `failures`).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.motion.report)
            .map_err(|e| crate::StrideError::new_err(e.to_string()))?;
        from_json(py, &text)
    }

    /// `wholebody.csv`: time, the base and the joints, one row per sample.
    fn to_csv(&self) -> PyResult<String> {
        let mut buf = Vec::new();
        self.motion
            .write_csv(&self.model, &mut buf)
            .map_err(|e| crate::StrideError::new_err(e.to_string()))?;
        String::from_utf8(buf).map_err(|e| crate::StrideError::new_err(e.to_string()))
    }

    /// `wholebody.json` (the format `stride view` reads).
    fn to_json(&self) -> PyResult<String> {
        let mut buf = Vec::new();
        self.motion
            .write_json(&self.model, &mut buf)
            .map_err(|e| crate::StrideError::new_err(e.to_string()))?;
        String::from_utf8(buf).map_err(|e| crate::StrideError::new_err(e.to_string()))
    }

    fn __repr__(&self) -> String {
        format!(
            "WholeBodyMotion(robot={:?}, samples={}, dt={}, followed={}, com_error_max={:.3e})",
            self.motion.robot,
            self.motion.times.len(),
            self.motion.dt,
            self.motion.report.failures.is_empty(),
            self.motion.report.com_error_max
        )
    }
}
