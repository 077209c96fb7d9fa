//! CWC approximation and membership timings.
use criterion::Criterion;
use std::hint::black_box;
use stride::robotics::contact::{ContactPhase, WalkParams};
use stride::robotics::cwc::validation::SampleBox;
use stride::robotics::cwc::{
    ApproxSettings, ExactCwc, LinearCwc, LorentzApproximation, WrenchRays,
};

fn two_feet() -> ContactPhase {
    // Flat double support, TALOS-class feet: 2 x 4 points x 4 rays = 32 rays.
    WalkParams::default().build().expect("walk").phases[0].clone()
}

/// Registers the CWC benches.
pub fn bench(c: &mut Criterion) {
    let phase = two_feet();
    let settings = ApproxSettings::default();
    c.bench_function("cwc/outer_inner_two_feet", |b| {
        b.iter(|| {
            let rays = WrenchRays::from_phase(black_box(&phase), 4).expect("rays");
            let ap = LorentzApproximation::compute(&rays, &settings).expect("approx");
            black_box(ap.inner(0.3).expect("alpha").rows())
        })
    });
    for name in stride::robotics::cwc::validation::BUILTIN_NAMES {
        let cfg = stride::robotics::cwc::validation::builtin(name).expect("builtin");
        let ph = cfg.sequence.phases[cfg.phase].clone();
        c.bench_function(&format!("cwc/outer_inner_{name}"), |b| {
            b.iter(|| {
                let rays = WrenchRays::from_phase(black_box(&ph), 4).expect("rays");
                let ap = LorentzApproximation::compute(&rays, &settings).expect("approx");
                black_box(ap.inner(0.3).expect("alpha").rows())
            })
        });
    }
    let rays = WrenchRays::from_phase(&phase, 4).expect("rays");
    let ap = LorentzApproximation::compute(&rays, &settings).expect("approx");
    let inner = ap.inner(0.3).expect("alpha");
    let y = SampleBox::standing(&phase, 90.0, 0.9).center();
    c.bench_function("cwc/inner_membership", |b| {
        b.iter(|| black_box(inner.contains(black_box(&y), 0.0)))
    });
    let mut exact = ExactCwc::new(&rays).expect("exact");
    c.bench_function("cwc/exact_membership", |b| {
        b.iter(|| black_box(exact.contains(black_box(&y)).expect("solve")))
    });
    let mut linear = LinearCwc::new(&rays).expect("linear");
    c.bench_function("cwc/linear_membership", |b| {
        b.iter(|| black_box(linear.contains(black_box(&y)).expect("solve")))
    });
}
