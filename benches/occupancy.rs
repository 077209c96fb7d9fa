//! Occupancy benches: EM on a 20000 x 3 CoM-like cloud with K = 7, and the `-log p` cost term.
//!
//! Targets (issue 6): EM to convergence (tolerance 1e-3 on the mean log-likelihood per sample) under
//! 0.1 s; the cost with gradient and Hessian under 1 us per evaluation.
use std::hint::black_box;

use criterion::Criterion;
use nalgebra::SVector;
use num_dual::{Dual2SVec64, hessian};
use robotics::occupancy::{
    BandwidthRule, EmSettings, GmmCost, Kde, RigidTransform, SampleCloud, SamplingSettings,
    SyntheticLeg, fit_gmm, sample_com_cloud,
};

fn cloud() -> SampleCloud {
    let settings = SamplingSettings {
        samples: 20_000,
        seed: 7,
        ..SamplingSettings::default()
    };
    sample_com_cloud(&SyntheticLeg::default(), "foot", &settings, &|_| {})
        .expect("synthetic sampling")
}

/// EM, K = 7, one k-means++ initialization (as scikit-learn's default `n_init = 1`) and the default
/// three restarts.
pub fn em_k7(c: &mut Criterion) {
    let cloud = cloud();
    let data = cloud.flat();
    let one = EmSettings {
        restarts: 1,
        seed: 3,
        ..EmSettings::default()
    };
    let three = EmSettings {
        seed: 3,
        ..EmSettings::default()
    };
    let fit = fit_gmm(data, 3, 7, &one).expect("fit");
    eprintln!(
        "occupancy/em: 1 restart: {} iterations, converged {}, mean log-likelihood {:.4}",
        fit.iterations, fit.converged, fit.mean_log_likelihood
    );
    let mut g = c.benchmark_group("occupancy");
    g.sample_size(20);
    g.bench_function("em_20000x3_k7_1restart", |b| {
        b.iter(|| fit_gmm(black_box(data), 3, 7, &one).expect("fit"))
    });
    g.bench_function("em_20000x3_k7_3restarts", |b| {
        b.iter(|| fit_gmm(black_box(data), 3, 7, &three).expect("fit"))
    });
    let kde = Kde::new(data, 3, BandwidthRule::Scott).expect("kde");
    g.bench_function("kde_log_density_20000_centres", |b| {
        b.iter(|| kde.log_density(black_box(&[0.1, 0.0, 0.8])))
    });
    g.finish();
}

/// The cost term for K = 7: analytic f64 path (value, gradient, Hessian, PSD approximation), the
/// value alone, and num-dual's exact Hessian through `Dual2SVec64<3>`.
pub fn cost_k7(c: &mut Criterion) {
    let cloud = cloud();
    let fit = fit_gmm(
        cloud.flat(),
        3,
        7,
        &EmSettings {
            restarts: 1,
            seed: 3,
            ..EmSettings::default()
        },
    )
    .expect("fit");
    let (s, co) = 0.3f64.sin_cos();
    let placement = RigidTransform::new(
        [[co, -s, 0.0], [s, co, 0.0], [0.0, 0.0, 1.0]],
        [0.1, -0.2, 0.0],
    )
    .expect("rotation");
    let cost = GmmCost::new(&fit.gmm, placement).expect("cost");
    let x = [0.15, -0.1, 0.75];
    let mut g = c.benchmark_group("occupancy");
    g.bench_function("cost_k7_f64_value_grad_hess", |b| {
        b.iter(|| cost.eval(black_box(&x)))
    });
    g.bench_function("cost_k7_f64_value", |b| {
        b.iter(|| cost.value_f64(black_box(&x)))
    });
    g.bench_function("cost_k7_num_dual_hessian", |b| {
        b.iter(|| {
            hessian(
                |v: SVector<Dual2SVec64<3>, 3>| cost.value(&[v[0], v[1], v[2]]),
                &SVector::from(black_box(x)),
            )
        })
    });
    g.finish();
}
