//! The one criterion target: one module per area.
use criterion::{criterion_group, criterion_main};

mod cwc;

criterion_group!(benches, cwc::bench);
criterion_main!(benches);
