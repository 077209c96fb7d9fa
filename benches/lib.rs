//! The single criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod kinematics;

criterion_group!(benches, kinematics::bench);
criterion_main!(benches);
