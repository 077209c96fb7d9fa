//! Kinematics benches: CoM of TALOS (forward kinematics included), CoM Jacobian, centroidal momentum
//! matrix, one self-collision check, on [`crate::robots::talos`] (the bench names say which TALOS).
use std::hint::black_box;

use criterion::Criterion;
use robotics::collision::{CollisionData, CollisionModel, CollisionSettings};
use robotics::kinematics::{center_of_mass, centroidal_momentum_matrix, com_jacobian};
use robotics::model::RobotData;

use crate::robots::talos;

/// Registers the kinematics benches.
pub fn bench(c: &mut Criterion) {
    let (m, name) = talos();
    let q = m
        .reference_configuration("half_sitting")
        .expect("half_sitting")
        .to_vec();
    let mut data = RobotData::new(&m);
    let mut g = c.benchmark_group("kinematics");
    g.bench_function(format!("com_{name}"), |b| {
        b.iter(|| black_box(center_of_mass(&m, &mut data, black_box(&q)).expect("com")))
    });
    g.bench_function(format!("com_jacobian_{name}"), |b| {
        b.iter(|| black_box(com_jacobian(&m, &mut data, black_box(&q)).expect("Jcom")[(0, 0)]))
    });
    g.bench_function(format!("centroidal_momentum_matrix_{name}"), |b| {
        b.iter(|| {
            black_box(centroidal_momentum_matrix(&m, &mut data, black_box(&q)).expect("Ag")[(0, 0)])
        })
    });
    let cm = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
    let mut cd = CollisionData::new(&m, &cm);
    g.bench_function(format!("self_collision_half_sitting_{name}"), |b| {
        b.iter(|| black_box(cm.in_collision(&m, &mut cd, black_box(&q)).expect("check")))
    });
    g.finish();
}
