//! Locomotion OCP (thesis eq. 4.20) solves: the Table 4.1 figures as criterion medians.
use criterion::Criterion;
use std::hint::black_box;
use stride::robotics::centroidal::ControlKind;
use stride::robotics::locomotion::mpc::{Mpc, MpcSettings, plant_step};
use stride::robotics::locomotion::{
    LocomotionSettings, ResolvedProblem, Scenario, mixtures_from_model, solve,
};
use stride::robotics::occupancy::OccupancyModel;

/// Registers the locomotion benches: every bundled scenario in both formulations with the occupancy
/// term of the shipped mixtures (as `stride solve` and `stride bench`), whole solve including assembly.
pub fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("locomotion");
    g.sample_size(10);
    for name in stride::robotics::locomotion::BUILTIN_SCENARIOS {
        let sc = Scenario::builtin(name, None).expect("bundled scenario");
        let model = OccupancyModel::builtin(&sc.robot.name).expect("shipped mixtures");
        let mixtures = mixtures_from_model(&model);
        for (tag, control) in [
            ("wrench", ControlKind::Wrench),
            ("forces", ControlKind::Forces),
        ] {
            let settings = LocomotionSettings {
                control,
                occupancy: true,
                ..LocomotionSettings::default()
            };
            let p = ResolvedProblem::new(&sc, &settings, Some(&mixtures)).expect("resolved");
            g.bench_function(format!("{name}/{tag}"), |b| {
                b.iter(|| {
                    let s = solve(black_box(&p), None).expect("solve");
                    assert!(s.converged());
                    black_box(s.sqp.objective)
                })
            });
        }
    }
    g.finish();
}

/// One control step of `stride mpc --scenario walk --horizon 2.5` (shift, measured state, one RTI:
/// linearization + one QP, control read-out), measured along the closed loop with the issue's
/// push: each sample steps the controller from the plant state, the plant integration and the restart at
/// the end of the run are outside the timing.
pub fn mpc_step(c: &mut Criterion) {
    let sc = Scenario::builtin("walk", None).expect("bundled scenario");
    let settings = MpcSettings::default();
    let mut mpc = Mpc::new(&sc, &settings, None).expect("mpc");
    let steps =
        ((mpc.problem().duration() + settings.settle) / mpc.control_period()).round() as usize;
    let mass = sc.robot.mass;
    let mut x = mpc.initial_state();
    let mut g = c.benchmark_group("mpc");
    g.bench_function("walk/horizon-2.5/rti-step", |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for _ in 0..iters {
                if mpc.time() >= steps as f64 * mpc.control_period() - 1e-9 {
                    mpc.reset().expect("reset");
                    x = mpc.initial_state();
                }
                let t = mpc.time();
                let t0 = std::time::Instant::now();
                let out = mpc.step(black_box(&x)).expect("step");
                total += t0.elapsed();
                x = plant_step(
                    &x,
                    &out.control,
                    t,
                    mpc.control_period(),
                    settings.push.as_ref(),
                    mass,
                    settings.plant_substeps,
                );
            }
            total
        })
    });
    g.finish();
}
