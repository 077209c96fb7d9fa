//! Gait benches (issue 23): filtering a 10 s trial at 1 kHz (complementary online and offline, Kalman),
//! and the cycloid fit of a trial (2.5 s at 240 Hz, both forms). Targets: under 10 ms each.
//!
//! The inputs are synthetic and deterministic (a walking-like CoM with an offset projection), so the
//! bench runs on a fresh clone.
use std::f64::consts::PI;
use std::hint::black_box;

use criterion::Criterion;
use robotics::gait::cycloid::{CycloidForm, FitSettings, fit};
use robotics::gait::{ComplementaryFilter, FilterSettings, KalmanFilter, KalmanSettings, Vec3};

/// A walking-like CoM at `rate` for `seconds`: 1.2 m/s, 1.8 steps/s, 2 cm bounce, with a cheap
/// deterministic jitter on the kinematic signal.
fn trial(rate: f64, seconds: f64) -> (Vec<f64>, Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
    let n = (rate * seconds) as usize;
    let w = 2.0 * PI * 1.8;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / rate).collect();
    let c: Vec<Vec3> = t
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let j = 1e-3 * ((k * 7919 % 1000) as f64 / 500.0 - 1.0);
            [
                1.2 * t + 0.01 * (w * t).sin() + j,
                0.03 * (0.5 * w * t).sin(),
                0.95 - 0.02 * (w * t).cos() + j,
            ]
        })
        .collect();
    let a = t
        .iter()
        .map(|&t| {
            [
                -0.01 * w * w * (w * t).sin(),
                -0.03 * 0.25 * w * w * (0.5 * w * t).sin(),
                0.02 * w * w * (w * t).cos(),
            ]
        })
        .collect();
    let p = c.iter().map(|v| [v[0] + 0.02, v[1] - 0.01, v[2]]).collect();
    (t, c, a, p)
}

/// Complementary (online, offline) and Kalman filters on 10 s at 1 kHz.
pub fn filters(c: &mut Criterion) {
    let (_, kin, acc, proj) = trial(1000.0, 10.0);
    let mut out = vec![[0.0; 3]; kin.len()];
    let mut g = c.benchmark_group("gait_filter_10s_1khz");
    for offline in [false, true] {
        let f = ComplementaryFilter::new(
            FilterSettings {
                offline,
                ..FilterSettings::default()
            },
            1000.0,
        )
        .expect("filter");
        g.bench_function(
            if offline {
                "complementary_offline"
            } else {
                "complementary_online"
            },
            |b| {
                b.iter(|| {
                    f.run(black_box(&kin), black_box(&acc), black_box(&proj), &mut out)
                        .expect("run")
                })
            },
        );
    }
    let k = KalmanFilter::new(KalmanSettings::for_mass(70.0), 1000.0).expect("filter");
    g.bench_function("kalman", |b| {
        b.iter(|| {
            k.run(black_box(&kin), black_box(&acc), black_box(&proj), &mut out)
                .expect("run")
        })
    });
    g.finish();
}

/// The cycloid fit of a 2.5 s trial at 240 Hz (600 samples), both forms, from the automatic start.
pub fn cycloid(c: &mut Criterion) {
    let (t, kin, _, _) = trial(240.0, 2.5);
    let x: Vec<f64> = kin.iter().map(|v| v[0]).collect();
    let z: Vec<f64> = kin.iter().map(|v| v[2]).collect();
    let mut g = c.benchmark_group("gait_cycloid_fit_2.5s_240hz");
    for form in [CycloidForm::Shared, CycloidForm::Separate] {
        g.bench_function(
            if form == CycloidForm::Shared {
                "shared"
            } else {
                "separate"
            },
            |b| {
                b.iter(|| {
                    fit(
                        black_box(&t),
                        black_box(&x),
                        black_box(&z),
                        form,
                        None,
                        &FitSettings::default(),
                    )
                    .expect("fit")
                })
            },
        );
    }
    g.finish();
}
