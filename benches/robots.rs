//! The robot the kinematics and whole-body benches run on: TALOS from `../shared`
//! (`talos_reduced.urdf` with `talos.srdf`) when present, else the built-in TALOS class, with the
//! name the bench names carry, and the handrail plan the whole-body bench and profile follow.
use std::path::PathBuf;

use robotics::locomotion::{
    LocomotionSettings, ResolvedProblem, RobotSpec, Scenario, mixtures_from_model, solve,
};
use robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};
use robotics::occupancy::OccupancyModel;
use robotics::wholebody::CentroidalPlan;

/// TALOS and its name in the bench names: `talos_reduced` (the URDF) or `talos_builtin`.
pub fn talos() -> (RobotModel, &'static str) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/robots");
    let dir = root.join("example-robot-data/robots/talos_data");
    let loaded = RobotModel::from_urdf_file(
        dir.join("robots/talos_reduced.urdf"),
        &PackageResolver::new([root.clone()]),
        RootJoint::FreeFlyer,
    )
    .and_then(|mut m| {
        m.apply_srdf(&Srdf::from_file(dir.join("srdf/talos.srdf"))?)?;
        Ok(m)
    });
    match loaded {
        Ok(m) => (m, "talos_reduced"),
        Err(_) => (
            RobotModel::builtin(HumanoidPreset::Talos).expect("built-in talos"),
            "talos_builtin",
        ),
    }
}

/// The `stairs-handrail-15cm` centroidal plan as `stride solve` makes it for `model` (named as
/// [`talos`] names it): the URDF robot without mixtures, the built-in with its shipped ones.
pub fn handrail_plan(model: &RobotModel, name: &str) -> CentroidalPlan {
    let urdf = name == "talos_reduced";
    let spec = if urdf {
        RobotSpec::from_model(model, &RobotSpec::talos()).expect("spec")
    } else {
        RobotSpec::talos()
    };
    let sc = Scenario::builtin("stairs-handrail-15cm", Some(spec)).expect("scenario");
    let mixtures =
        (!urdf).then(|| mixtures_from_model(&OccupancyModel::builtin("talos").expect("mixtures")));
    let settings = LocomotionSettings {
        occupancy: mixtures.is_some(),
        ..LocomotionSettings::default()
    };
    let problem = ResolvedProblem::new(&sc, &settings, mixtures.as_ref()).expect("problem");
    let sol = solve(&problem, None).expect("solve");
    assert!(sol.converged(), "the handrail plan did not converge");
    CentroidalPlan::from_solution(&problem, &sol).expect("plan")
}
