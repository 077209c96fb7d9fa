//! The contact wrench cone tools from Python (as `stride cwc`): the exact cone of a contact phase,
//! its linearization and its inner Lorentz approximation (thesis §4.4), and membership of wrenches.
use pyo3::prelude::*;
use robotics::contact::{ContactPhase, ContactSequence};
use robotics::cwc::validation::{self, SampleBox};
use robotics::cwc::{
    ApproxSettings, CwcError, ExactCwc, LinearCwc, LorentzApproximation, WrenchCone, WrenchRays,
};

use crate::{Kind, raise, scenario_of};

/// The Python exception of a CWC error (`ScenarioError`, with the parameter's field and value
/// where there is one).
fn cwc_err(e: CwcError) -> PyErr {
    let message = e.to_string();
    match e {
        CwcError::InvalidParameter { field, value, .. } => raise(
            Kind::Scenario,
            message,
            Some(field.into()),
            Some(value.to_string()),
            None,
        ),
        _ => raise(Kind::Scenario, message, None, None, None),
    }
}

/// A wrench `(f, tau)` (6,) from a sequence of 6 numbers.
fn wrench_of(w: Vec<f64>) -> PyResult<[f64; 6]> {
    let n = w.len();
    w.try_into().map_err(|_| {
        raise(
            Kind::Scenario,
            format!("wrench: expected 6 numbers (f, tau), got {n}"),
            Some("wrench".into()),
            Some(n.to_string()),
            Some("6 numbers".into()),
        )
    })
}

/// The centroidal wrench cone of one contact phase: every contact wrench
/// `y = sum_k (f_k, p_k x f_k)` (world frame, torques about the world origin, N and N m) with each
/// contact force in its friction cone. `contains` tests the exact cone (a second-order cone
/// program), `contains_linear` its linearization with `rays_per_cone` rays per friction cone, and
/// `inner_margin` the inner Lorentz approximation (factor `alpha`) the OCP's wrench control uses.
#[pyclass(module = "stride", unsendable)]
pub(crate) struct ContactWrenchCone {
    phase: ContactPhase,
    exact: ExactCwc,
    linear: LinearCwc,
    approx: LorentzApproximation,
    inner: WrenchCone,
    rays: usize,
}

impl ContactWrenchCone {
    fn build(sequence: &ContactSequence, phase: usize, rays: usize, alpha: f64) -> PyResult<Self> {
        let phase = sequence
            .phase(phase)
            .map_err(|e| cwc_err(CwcError::Contact(e)))?
            .clone();
        let wrays = WrenchRays::from_phase(&phase, rays).map_err(cwc_err)?;
        let settings = ApproxSettings {
            rays_per_cone: rays,
            ..ApproxSettings::default()
        };
        let approx = LorentzApproximation::compute(&wrays, &settings).map_err(cwc_err)?;
        let inner = approx.inner(alpha).map_err(cwc_err)?;
        Ok(Self {
            exact: ExactCwc::new(&wrays).map_err(cwc_err)?,
            linear: LinearCwc::new(&wrays).map_err(cwc_err)?,
            phase,
            approx,
            inner,
            rays: wrays.len(),
        })
    }
}

#[pymethods]
impl ContactWrenchCone {
    /// The cone of phase `phase` of `scenario` (a `Scenario`, bundled name, JSON path or dict).
    #[new]
    #[pyo3(signature = (scenario, phase=0, rays_per_cone=4, alpha=0.3))]
    fn new(
        scenario: &Bound<'_, PyAny>,
        phase: usize,
        rays_per_cone: usize,
        alpha: f64,
    ) -> PyResult<Self> {
        let sc = scenario_of(scenario)?;
        Self::build(&sc.sequence, phase, rays_per_cone, alpha)
    }

    /// The cone of a contact configuration of `stride cwc` (`stairs-two-feet`, `handrail`,
    /// `four-contacts`), at its phase.
    #[staticmethod]
    #[pyo3(signature = (name, rays_per_cone=4, alpha=0.3))]
    fn builtin(name: &str, rays_per_cone: usize, alpha: f64) -> PyResult<Self> {
        if !validation::BUILTIN_NAMES.contains(&name) {
            return Err(raise(
                Kind::Scenario,
                format!(
                    "unknown contact configuration `{name}` (built-in: {})",
                    validation::BUILTIN_NAMES.join(", ")
                ),
                Some("name".into()),
                Some(name.into()),
                None,
            ));
        }
        let c = validation::builtin(name).map_err(cwc_err)?;
        Self::build(&c.sequence, c.phase, rays_per_cone, alpha)
    }

    /// The contacts' end-effector names.
    #[getter]
    fn contacts(&self) -> Vec<String> {
        self.phase
            .contacts
            .iter()
            .map(|c| c.effector.clone())
            .collect()
    }

    /// The number of wrench rays of the linearization.
    #[getter]
    fn rays(&self) -> usize {
        self.rays
    }

    /// The axis `d` (6,) of the outer Lorentz approximation.
    #[getter]
    fn axis(&self) -> Vec<f64> {
        self.approx.outer.d.to_vec()
    }

    /// Whether `wrench` (6,) lies in the exact cone.
    fn contains(&mut self, wrench: Vec<f64>) -> PyResult<bool> {
        self.exact.contains(&wrench_of(wrench)?).map_err(cwc_err)
    }

    /// The depth of the unit-normalised `wrench` in the exact cone (`<= 0` inside, up to 1e-9).
    fn depth(&mut self, wrench: Vec<f64>) -> PyResult<f64> {
        self.exact.depth(&wrench_of(wrench)?).map_err(cwc_err)
    }

    /// Whether `wrench` lies in the linearized cone (nonnegative combinations of the rays).
    fn contains_linear(&mut self, wrench: Vec<f64>) -> PyResult<bool> {
        self.linear.contains(&wrench_of(wrench)?).map_err(cwc_err)
    }

    /// `alpha d^T y - ||L y||` of the inner Lorentz approximation (N; `>= 0` inside).
    fn inner_margin(&self, wrench: Vec<f64>) -> PyResult<f64> {
        Ok(self.inner.margin(&wrench_of(wrench)?))
    }

    /// The contact wrench holding a robot of `mass` kg at rest with its CoM `com_height` m above
    /// the contacts' centroid: `f = (0, 0, m g)`, `tau = c x f`.
    fn standing_wrench(&self, mass: f64, com_height: f64) -> Vec<f64> {
        SampleBox::standing(&self.phase, mass, com_height)
            .center()
            .to_vec()
    }

    fn __repr__(&self) -> String {
        format!(
            "ContactWrenchCone(contacts={:?}, rays={})",
            self.contacts(),
            self.rays
        )
    }
}
