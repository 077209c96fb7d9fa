//! The simulated validation of the CoM estimators (thesis §2.5): solve a bundled walking scenario,
//! sample its exact CoM and contact wrench, make the noisy signals with the error models of §2.5.1,
//! and print the RMS and maximum errors of each signal, of the complementary filter (online and
//! offline) and of the Kalman filter, per axis, with the error spectra in three bands (Fig. 2.6).
//!
//! `cargo run --release --example gait_simulation [SCENARIO] [SEED] [F2] [SVG]` (default: walk, seed 1,
//! f2 = 0.4 Hz); with a fourth argument, the spectra figure is written there.
use stride::robotics::gait::simulate::{ErrorModel, GroundTruth, Validation, error_spectrum};
use stride::robotics::gait::{ErrorStats, FilterSettings};
use stride::robotics::locomotion::{LocomotionSettings, ResolvedProblem, Scenario, solve};

fn row(name: &str, unit: &str, s: &ErrorStats, scale: f64) {
    println!(
        "{name:<24} {unit:<5} {:>9.3} {:>9.3} {:>9.3} | {:>9.3} {:>9.3} {:>9.3}",
        scale * s.rms[0],
        scale * s.rms[1],
        scale * s.rms[2],
        scale * s.max[0],
        scale * s.max[1],
        scale * s.max[2]
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("walk", String::as_str);
    let seed = args.get(2).map_or(Ok(1), |s| s.parse::<u64>())?;
    let f2 = args.get(3).map_or(Ok(0.4), |s| s.parse::<f64>())?;
    let sc = Scenario::builtin(name, None)?;
    let settings = LocomotionSettings {
        occupancy: false,
        ..LocomotionSettings::default()
    };
    let problem = ResolvedProblem::new(&sc, &settings, None)?;
    let sol = solve(&problem, None)?;
    let truth = GroundTruth::from_locomotion(&problem, &sol, 1000.0)?;
    let model = ErrorModel {
        seed,
        ..ErrorModel::default()
    };
    let meas = model.measure(&truth);
    let v = Validation::run(
        &truth,
        &meas,
        &model,
        FilterSettings {
            f2,
            ..FilterSettings::default()
        },
        1.0,
    )?;
    println!(
        "scenario {name}: {:.2} s at 1 kHz, mass {:.1} kg, seed {seed}, f2 {f2} Hz; errors over the samples 1 s after the start and before the end",
        truth.len() as f64 / truth.rate,
        truth.mass
    );
    println!(
        "{:<24} {:<5} {:>9} {:>9} {:>9} | {:>9} {:>9} {:>9}",
        "signal / estimator", "unit", "RMS x", "RMS y", "RMS z", "max x", "max y", "max z"
    );
    row("kinematic CoM c~", "mm", &v.kinematic, 1e3);
    row("acceleration (forces)", "m/s2", &v.acceleration, 1.0);
    row("projection c~_p", "mm", &v.projection, 1e3);
    row("complementary, online", "mm", &v.complementary, 1e3);
    row(
        "complementary, offline",
        "mm",
        &v.complementary_offline,
        1e3,
    );
    row("Kalman", "mm", &v.kalman, 1e3);
    // Spectra in three bands: below f2, between f2 and f1, above f1 (mean amplitude per bin).
    let bands = [(0.0, 0.4), (0.4, 4.0), (4.0, 50.0)];
    println!(
        "\nerror spectra, mean amplitude per bin (mm, or mm/s2 for the acceleration): bands {bands:?} Hz"
    );
    let mut figs = Vec::new();
    for (label, est, tr, scale) in [
        ("kinematic c~ - c", &meas.kinematic, &truth.com, 1e3),
        (
            "acceleration - c_ddot",
            &meas.acceleration,
            &truth.acceleration,
            1e3,
        ),
        ("projection c~_p - c", &meas.projection, &truth.com, 1e3),
        (
            "complementary (online) - c",
            &v.complementary_estimate,
            &truth.com,
            1e3,
        ),
        ("Kalman - c", &v.kalman_estimate, &truth.com, 1e3),
    ] {
        let (f, a) = error_spectrum(est, tr, truth.rate);
        let band = |ax: usize, (lo, hi): (f64, f64)| {
            let v: Vec<f64> = f
                .iter()
                .zip(&a[ax])
                .filter(|(x, _)| **x > lo && **x <= hi)
                .map(|(_, y)| *y)
                .collect();
            scale * v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        print!("{label:<28}");
        for b in bands {
            print!(
                " | {:>8.4} {:>8.4} {:>8.4}",
                band(0, b),
                band(1, b),
                band(2, b)
            );
        }
        println!();
        figs.push((label, f, a));
    }
    if let Some(path) = args.get(4) {
        let mut file = std::fs::File::create(path)?;
        let spectra: Vec<(&str, [Vec<f64>; 3])> =
            figs.iter().map(|(l, _, a)| (*l, a.clone())).collect();
        stride::robotics::plot::gait::write_spectra_svg(
            &figs[0].1, &spectra, 20.0, &model, &mut file,
        )?;
        println!("wrote {path}");
    }
    Ok(())
}
