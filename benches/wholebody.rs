//! Whole-body motion benches (issue 21) on `stairs-handrail-15cm`: one control step of the three-level
//! hierarchy (forward passes, task assembly, the hierarchical QP) at mid-motion, the whole 36 s motion
//! at 200 Hz (7200 steps, report included), and the self-collision pass over its samples. TALOS comes
//! from `../shared` when present (`talos_reduced`, nv = 38), else the built-in TALOS class (nv = 34);
//! the bench names say which.
use std::hint::black_box;
use std::path::PathBuf;

use criterion::Criterion;
use robotics::collision::{CollisionModel, CollisionSettings};
use robotics::locomotion::{
    LocomotionSettings, ResolvedProblem, RobotSpec, Scenario, mixtures_from_model, solve,
};
use robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};
use robotics::occupancy::OccupancyModel;
use robotics::wholebody::report::self_collision;
use robotics::wholebody::{CentroidalPlan, WholeBody, WholeBodySettings};

/// The TALOS URDF with its SRDF, or the built-in class, with its name.
fn talos() -> (RobotModel, &'static str) {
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

/// Registers the whole-body benches.
pub fn bench(c: &mut Criterion) {
    let (model, name) = talos();
    // The plan as `stride solve` makes it: the URDF robot without mixtures, the built-in with its
    // shipped ones.
    let urdf = name == "talos_reduced";
    let spec = if urdf {
        RobotSpec::from_model(&model, &RobotSpec::talos()).expect("spec")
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
    assert!(sol.converged());
    let plan = CentroidalPlan::from_solution(&problem, &sol).expect("plan");
    let mut wb =
        WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).expect("whole body");
    let motion = wb.run().expect("motion");
    let k = motion.times.len() / 2;
    let (t, q, v) = (
        motion.times[k],
        motion.configurations[k].clone(),
        motion.velocities[k].clone(),
    );
    let mut g = c.benchmark_group("wholebody");
    g.bench_function(format!("ik_step_{name}_nv{}", model.nv), |b| {
        b.iter(|| {
            let e = wb
                .step(black_box(t), black_box(&q), black_box(&v))
                .expect("step");
            black_box(e.com)
        })
    });
    g.sample_size(10);
    g.bench_function(format!("handrail_36s_200hz_{name}"), |b| {
        b.iter(|| black_box(wb.run().expect("motion").report.com_error_max))
    });
    let cm = CollisionModel::new(wb.model(), &CollisionSettings::default()).expect("collision");
    g.bench_function(format!("handrail_self_collision_{name}"), |b| {
        b.iter(|| {
            black_box(
                self_collision(wb.model(), &cm, &motion, 1)
                    .expect("check")
                    .min_distance,
            )
        })
    });
    g.finish();
}
