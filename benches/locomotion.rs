//! Locomotion OCP (thesis eq. 4.20) solves: the Table 4.1 figures as criterion medians.
use criterion::Criterion;
use std::hint::black_box;
use stride::robotics::centroidal::ControlKind;
use stride::robotics::locomotion::{LocomotionSettings, ResolvedProblem, Scenario, solve};

/// Registers the locomotion benches: every bundled scenario in both formulations, no occupancy term
/// (the shipped mixtures are not a dependency of this crate area), whole solve including assembly.
pub fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("locomotion");
    g.sample_size(10);
    for name in stride::robotics::locomotion::BUILTIN_SCENARIOS {
        let sc = Scenario::builtin(name, None).expect("bundled scenario");
        for (tag, control) in [
            ("wrench", ControlKind::Wrench),
            ("forces", ControlKind::Forces),
        ] {
            let settings = LocomotionSettings {
                control,
                occupancy: false,
                ..LocomotionSettings::default()
            };
            let p = ResolvedProblem::new(&sc, &settings, None).expect("resolved");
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
