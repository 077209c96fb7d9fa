//! The robot the kinematics and whole-body benches run on: TALOS from `../shared`
//! (`talos_reduced.urdf` with `talos.srdf`) when present, else the built-in TALOS class, with the
//! name the bench names carry.
use std::path::PathBuf;

use robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};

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
