//! Hot paths do not allocate (the counting allocator is `crate::test_alloc`).

use num_dual::{Dual2SVec64, hessian};

use super::{EmSettings, GaussianMixture, GmmCost, RigidTransform, fit_gmm};

use crate::test_alloc::allocs;

fn mixture() -> GaussianMixture {
    let covs = [
        0.04, 0.01, 0.0, 0.01, 0.03, 0.0, 0.0, 0.0, 0.05, 0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0,
        0.02,
    ];
    GaussianMixture::new(
        3,
        vec![0.6, 0.4],
        vec![0.0, 0.0, 0.8, 0.2, 0.1, 0.7],
        covs.to_vec(),
    )
    .expect("valid")
}

#[test]
fn cost_evaluation_does_not_allocate() {
    let cost = GmmCost::new(&mixture(), RigidTransform::identity()).expect("cost");
    let x = [0.1, 0.0, 0.75];
    let before = allocs();
    let mut acc = 0.0;
    for i in 0..100 {
        let c = [x[0] + 1e-3 * f64::from(i), x[1], x[2]];
        acc += cost.eval(&c).value + cost.value_f64(&c);
        let (v, _, h) = hessian(
            |v: nalgebra::SVector<Dual2SVec64<3>, 3>| cost.value(&[v[0], v[1], v[2]]),
            &c.into(),
        );
        acc += v + h[(0, 0)];
    }
    assert_eq!(allocs() - before, 0, "allocations in the cost paths");
    assert!(acc.is_finite());
}

#[test]
fn em_iterations_do_not_allocate() {
    // Allocations of a whole fit (on a one-thread pool, so all work runs on one counted thread)
    // must not depend on the number of iterations: workspaces are set up once per fit.
    let g = mixture();
    let mut rng = <super::OccupancyRng as rand::SeedableRng>::seed_from_u64(1);
    let mut data = vec![0.0; 3 * 3000];
    for x in data.chunks_exact_mut(3) {
        g.sample_into(&mut rng, x);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let count = |iters: usize| {
        pool.install(|| {
            let s = EmSettings {
                tol: 1e-300,
                max_iter: iters,
                restarts: 1,
                ..EmSettings::default()
            };
            let before = allocs();
            let f = fit_gmm(&data, 3, 4, &s).expect("fit");
            assert_eq!(f.iterations, iters);
            allocs() - before
        })
    };
    let (a, b) = (count(2), count(40));
    assert_eq!(a, b, "allocations grow with the iterations: {a} vs {b}");
}

#[test]
fn robot_com_draws_do_not_allocate() {
    // Built-in talos, left foot: after the workspace is made, 200 draws (accepted and rejected,
    // with forward kinematics, collision tests and the CoM) allocate nothing.
    use crate::collision::{CollisionModel, CollisionSettings};
    use crate::model::{HumanoidPreset, RobotModel};
    use crate::occupancy::{ComSampler, RobotComSampler, SampleOutcome};
    let mut m = RobotModel::builtin(HumanoidPreset::Talos).expect("built-in");
    m.add_standard_frame_aliases();
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
    let s = RobotComSampler::new(&m, &c, "left_foot").expect("frame");
    let mut ws = s.workspace();
    let mut rng = <super::OccupancyRng as rand::SeedableRng>::seed_from_u64(5);
    let (mut acc, mut rej) = (0, 0);
    let before = allocs();
    for _ in 0..200 {
        match s.sample(&mut ws, &mut rng) {
            SampleOutcome::Accepted(_) => acc += 1,
            SampleOutcome::Rejected => rej += 1,
        }
    }
    assert_eq!(allocs() - before, 0, "allocations in the sampler draws");
    assert!(acc > 0 && rej > 0, "accepted {acc}, rejected {rej}");
}
