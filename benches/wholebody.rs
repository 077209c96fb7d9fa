//! Whole-body motion benches (issue 21) on `stairs-handrail-15cm`: one control step of the three-level
//! hierarchy (forward passes, self-collision rows, task assembly, the hierarchical QP) at mid-motion,
//! the whole 36 s motion at 200 Hz (7200 steps, report included), and the self-collision pass over its
//! samples. TALOS is [`crate::robots::talos`] (`talos_reduced`, nv = 38, or the built-in class,
//! nv = 34); the bench names say which.
use std::hint::black_box;

use criterion::Criterion;
use robotics::collision::{CollisionModel, CollisionSettings};
use robotics::wholebody::report::self_collision;
use robotics::wholebody::{WholeBody, WholeBodySettings};

use crate::robots::{handrail_plan, talos};

/// Registers the whole-body benches.
pub fn bench(c: &mut Criterion) {
    let (model, name) = talos();
    let plan = handrail_plan(&model, name);
    let mut wb =
        WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).expect("whole body");
    let motion = wb.run().expect("motion");
    // The steps of 100 consecutive samples from mid-motion in turn: each step sees the motion of one
    // control period since the previous one (the self-collision pass reuses the last step's
    // distances, as in a run), not the same configuration again.
    let k0 = motion.times.len() / 2;
    let samples: Vec<(f64, Vec<f64>, Vec<f64>)> = (k0..k0 + 100)
        .map(|k| {
            (
                motion.times[k],
                motion.configurations[k].clone(),
                motion.velocities[k].clone(),
            )
        })
        .collect();
    let mut g = c.benchmark_group("wholebody");
    let mut next = 0;
    g.bench_function(format!("ik_step_{name}_nv{}", model.nv), |b| {
        b.iter(|| {
            let (t, q, v) = &samples[next];
            next = (next + 1) % samples.len();
            let e = wb
                .step(black_box(*t), black_box(q), black_box(v))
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
