//! The one criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod ocp;

criterion_group!(benches, ocp::benches);
criterion_main!(benches);
