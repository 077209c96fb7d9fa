//! The single criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod occupancy;

criterion_group!(benches, occupancy::em_k7, occupancy::cost_k7);
criterion_main!(benches);
