//! The one criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod cwc;
mod kinematics;
mod ocp;

criterion_group!(benches, ocp::benches, cwc::bench, kinematics::bench);
criterion_main!(benches);
