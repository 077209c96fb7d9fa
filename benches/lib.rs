//! The one criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod cwc;
mod gait;
mod kinematics;
mod locomotion;
mod occupancy;
mod ocp;
mod robots;
mod wholebody;

criterion_group!(
    benches,
    ocp::benches,
    cwc::bench,
    gait::filters,
    gait::cycloid,
    kinematics::bench,
    locomotion::bench,
    locomotion::mpc_step,
    occupancy::em_k7,
    occupancy::cost_k7,
    wholebody::bench
);
criterion_main!(benches);
