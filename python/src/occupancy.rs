//! Occupancy learning from Python (`stride learn`'s library call, `robotics::occupancy::learn_robot`):
//! `learn_occupancy(robot, ...)` returns an [`Occupancy`] that scores CoM positions and that
//! `solve(..., occupancy=...)` uses.
use std::path::PathBuf;

use numpy::{PyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use robotics::collision::{CollisionModel, CollisionSettings};
use robotics::occupancy::{
    ComponentSearch, LearnSettings, OccupancyError, OccupancyModel, STANDARD_END_EFFECTORS,
    SamplingMode, SamplingSettings, SelectionSettings, StanceSettings, learn_robot,
};

use crate::{Kind, Robot, model_err, raise, read_text};

/// The Python exception of an occupancy error (`ScenarioError` with the setting's field and value
/// for bad settings; `StrideError` otherwise).
pub(crate) fn occupancy_err(e: OccupancyError) -> PyErr {
    let message = e.to_string();
    match e {
        OccupancyError::InvalidSetting {
            field,
            value,
            reason,
        } => raise(
            Kind::Scenario,
            message,
            Some(field.into()),
            Some(value),
            Some(reason.into()),
        ),
        OccupancyError::TooLarge { field, value, .. } => raise(
            Kind::Scenario,
            message,
            Some(field.into()),
            Some(value.to_string()),
            None,
        ),
        _ => raise(
            Kind::Scenario,
            message,
            Some("occupancy".into()),
            None,
            None,
        ),
    }
}

/// The learned CoM occupancy of a robot's end-effectors (thesis §4.3): one Gaussian mixture per
/// end-effector over the CoM position expressed in that end-effector's frame. Pass it to
/// `solve(..., occupancy=model)`, save it with `save(path)` (the JSON `stride learn` writes).
#[pyclass(module = "stride", frozen)]
pub(crate) struct Occupancy {
    pub(crate) model: OccupancyModel,
}

#[pymethods]
impl Occupancy {
    /// Reads a model file written by `stride learn` or `Occupancy.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = read_text(&path, "occupancy model", "occupancy")?;
        Self::from_json(&text)
    }

    /// Parses the JSON of a model.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let model = OccupancyModel::from_json_str(text).map_err(occupancy_err)?;
        Ok(Self { model })
    }

    /// The robot name the model was learned for.
    #[getter]
    fn robot(&self) -> String {
        self.model.robot.clone()
    }

    /// The end-effectors with a mixture.
    #[getter]
    fn end_effectors(&self) -> Vec<String> {
        self.model.end_effectors.keys().cloned().collect()
    }

    /// The number of mixture components chosen for `end_effector`.
    fn components(&self, end_effector: &str) -> PyResult<usize> {
        Ok(self.model.mixture(end_effector).map_err(occupancy_err)?.k)
    }

    /// `log p(x)` of CoM positions `points` (n, 3) expressed in `end_effector`'s frame
    /// (`R^T (c - p)` for the frame placement `(R, p)`), shape (n,).
    fn log_density<'py>(
        &self,
        py: Python<'py>,
        end_effector: &str,
        points: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let gmm = &self.model.mixture(end_effector).map_err(occupancy_err)?.gmm;
        let a = points.as_array();
        if a.ncols() != 3 {
            return Err(raise(
                Kind::Scenario,
                format!("points: expected shape (n, 3), got {:?}", a.shape()),
                Some("points".into()),
                Some(format!("{:?}", a.shape())),
                Some("(n, 3)".into()),
            ));
        }
        let out = a
            .rows()
            .into_iter()
            .map(|r| gmm.log_density(&[r[0], r[1], r[2]]))
            .collect();
        Ok(PyArray1::from_vec(py, out))
    }

    /// The model as JSON (the format `stride learn` writes).
    fn to_json(&self) -> PyResult<String> {
        self.model.to_json_string().map_err(occupancy_err)
    }

    /// Writes the model's JSON to `path`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = self.to_json()?;
        std::fs::write(&path, text).map_err(|e| {
            raise(
                Kind::Scenario,
                format!("writing `{}`: {e}", path.display()),
                Some("path".into()),
                Some(path.display().to_string()),
                None,
            )
        })
    }

    fn __repr__(&self) -> String {
        let parts: Vec<String> = self
            .model
            .end_effectors
            .iter()
            .map(|(e, m)| format!("{e}: {}", m.k))
            .collect();
        format!(
            "Occupancy(robot={:?}, samples={}, components={{{}}})",
            self.model.robot,
            self.model.samples,
            parts.join(", ")
        )
    }
}

/// Learns the CoM occupancy mixtures of `robot`'s end-effectors, as `stride learn` does: draws
/// `samples` feasible configurations per end-effector (`sampling="stance"`: standing on a flat
/// sole, base tilt and yaw bounded, joint limits, self-collisions and static torques rejected;
/// `"uniform"`: every joint uniform, self-collisions rejected), then fits Gaussian mixtures by EM
/// with `components` components (None: the smallest size on the KL curve up to
/// `max_components`). Deterministic for a given `seed`. The GIL is released meanwhile.
///
/// `end_effectors` defaults to `left_foot, right_foot, left_hand, right_hand`. Bad settings raise
/// `ScenarioError` naming the setting; an unknown frame raises `RobotError`.
// The arguments are the Python function's keyword arguments.
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (robot, end_effectors=None, samples=20000, components=None, max_components=16, sampling="stance", seed=0))]
pub(crate) fn learn_occupancy(
    py: Python<'_>,
    robot: &Robot,
    end_effectors: Option<Vec<String>>,
    samples: usize,
    components: Option<usize>,
    max_components: usize,
    sampling: &str,
    seed: u64,
) -> PyResult<Occupancy> {
    let search = match components {
        Some(k) => ComponentSearch::Fixed(k),
        None => ComponentSearch::Scan {
            ks: (1..=max_components).collect(),
        },
    };
    let mode = match sampling {
        "stance" => SamplingMode::Stance(StanceSettings::default()),
        "uniform" => SamplingMode::Uniform,
        other => {
            return Err(raise(
                Kind::Scenario,
                format!("sampling: expected `stance` or `uniform`, got `{other}`"),
                Some("sampling".into()),
                Some(other.into()),
                Some("stance or uniform".into()),
            ));
        }
    };
    let settings = LearnSettings {
        seed,
        sampling: SamplingSettings {
            samples,
            seed,
            ..SamplingSettings::default()
        },
        mode,
        selection: SelectionSettings {
            search,
            kl_samples: samples,
            ..SelectionSettings::default()
        },
        ..LearnSettings::default()
    };
    let ees: Vec<String> = end_effectors.unwrap_or_else(|| {
        STANDARD_END_EFFECTORS
            .iter()
            .map(|s| s.to_string())
            .collect()
    });
    for e in &ees {
        robot.model.frame_id(e).map_err(|_| {
            raise(
                Kind::Robot,
                format!(
                    "end_effectors: `{e}` is not a frame of {}",
                    robot.model.name
                ),
                Some("end_effectors".into()),
                Some(e.clone()),
                None,
            )
        })?;
    }
    // Built-ins are keyed by their class name (as `stride learn --robot` and the shipped models).
    let name = if robot.builtin {
        robot.spec.name.to_ascii_lowercase()
    } else {
        robot.model.name.clone()
    };
    let collision =
        CollisionModel::new(&robot.model, &CollisionSettings::default()).map_err(model_err)?;
    let refs: Vec<&str> = ees.iter().map(String::as_str).collect();
    let (model, _) = py
        .detach(|| learn_robot(&name, &robot.model, &collision, &refs, &settings, &|_| {}))
        .map_err(occupancy_err)?;
    Ok(Occupancy { model })
}
