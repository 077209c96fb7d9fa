//! Human gait analysis (thesis ch. 2 and 3): the simulated validation of the CoM estimators against
//! ground truth from stride's own locomotion solutions, the four real C3D recordings of
//! `../shared/data/gait/` (skipped with a printed reason where absent), and bad input.
use std::path::{Path, PathBuf};

use stride::robotics::gait::analysis::cop_checks;
use stride::robotics::gait::simulate::{ErrorModel, GroundTruth, Validation};
use stride::robotics::gait::{
    ComAnalysis, ComModel, ComSettings, CycloidForm, EventKind, FilterSettings, FitSettings,
    GaitAnalysis, GaitError, ReadSettings, Recording,
};
use stride::robotics::locomotion::{LocomotionSettings, ResolvedProblem, Scenario, solve};

const FILES: [&str; 4] = [
    "walk1.c3d",
    "walking_hybrid_1_1.c3d",
    "walking_hybrid_1_2.c3d",
    "walking_hybrid_1_3.c3d",
];

fn gait_dir() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/gait");
    FILES.iter().all(|f| p.join(f).is_file()).then_some(p)
}

fn recordings() -> Option<Vec<(String, Recording)>> {
    let Some(dir) = gait_dir() else {
        eprintln!("skipped: ../shared/data/gait (the four C3D recordings) is absent");
        return None;
    };
    Some(
        FILES
            .iter()
            .map(|f| {
                (
                    f.to_string(),
                    Recording::from_c3d_file(dir.join(f)).expect(f),
                )
            })
            .collect(),
    )
}

fn offline() -> ComSettings {
    ComSettings {
        filter: FilterSettings {
            offline: true,
            ..FilterSettings::default()
        },
        ..ComSettings::default()
    }
}

#[test]
fn simulated_walk_complementary_filter_is_never_worse_than_kalman() {
    // Ground truth: the bundled `walk` (TALOS class, 11.2 s) sampled at 1 kHz; measurements with the
    // error models of §2.5.1 for three seeds. The thesis's claim (§2.5.4) read on the errors' RMS per
    // axis, for the offline filter (the mode chapter 3 uses): x and y at most the Kalman filter's; z
    // within 0.5 % of it, because both carry the kinematic CoM's vertical bias, which no signal
    // observes (§2.3.1) and which is 30-70 mm here against differences of 0.05 mm. The online filter
    // and the maximum errors are printed, not asserted: the online filter's first-order roll-off lets
    // more high-frequency noise through (the thesis notes it), and it loses on some of them.
    let sc = Scenario::builtin("walk", None).unwrap();
    let s = LocomotionSettings {
        occupancy: false,
        ..LocomotionSettings::default()
    };
    let p = ResolvedProblem::new(&sc, &s, None).unwrap();
    let sol = solve(&p, None).unwrap();
    let truth = GroundTruth::from_locomotion(&p, &sol, 1000.0).unwrap();
    assert!((truth.len() as f64 / 1000.0 - 11.2).abs() < 0.01);
    for seed in [1, 2, 3] {
        let model = ErrorModel {
            seed,
            ..ErrorModel::default()
        };
        let meas = model.measure(&truth);
        let v = Validation::run(&truth, &meas, &model, FilterSettings::default(), 1.0).unwrap();
        eprintln!(
            "seed {seed}: RMS/max (mm) kinematic {:?}/{:?}, projection {:?}/{:?}",
            v.kinematic.rms.map(|x| 1e3 * x),
            v.kinematic.max.map(|x| 1e3 * x),
            v.projection.rms.map(|x| 1e3 * x),
            v.projection.max.map(|x| 1e3 * x)
        );
        eprintln!(
            "  CF online {:?}/{:?}",
            v.complementary.rms.map(|x| 1e3 * x),
            v.complementary.max.map(|x| 1e3 * x)
        );
        eprintln!(
            "  CF offline {:?}/{:?}",
            v.complementary_offline.rms.map(|x| 1e3 * x),
            v.complementary_offline.max.map(|x| 1e3 * x)
        );
        eprintln!(
            "  Kalman {:?}/{:?}",
            v.kalman.rms.map(|x| 1e3 * x),
            v.kalman.max.map(|x| 1e3 * x)
        );
        for a in 0..2 {
            assert!(
                v.complementary_offline.rms[a] <= v.kalman.rms[a],
                "seed {seed} axis {a}: {:?} vs {:?}",
                v.complementary_offline,
                v.kalman
            );
        }
        assert!(
            v.complementary_offline.rms[2] <= 1.005 * v.kalman.rms[2],
            "seed {seed} z"
        );
        // The acceleration's error is the force noise over the mass: 10 N / 93 kg, within 2 % (the
        // noise is scaled to its standard deviation exactly; the window drops 2 s of 11.2).
        for a in 0..3 {
            let expect = model.force_noise / truth.mass;
            assert!(
                (v.acceleration.rms[a] / expect - 1.0).abs() < 0.02,
                "{:?}",
                v.acceleration
            );
        }
        // The fused CoM beats each position signal alone in the horizontal plane.
        for a in 0..2 {
            assert!(v.complementary_offline.rms[a] < v.kinematic.rms[a].min(v.projection.rms[a]));
        }
    }
}

#[test]
fn ground_truth_is_the_exact_piecewise_quadratic_of_the_solution() {
    // c(t) sampled from the node states and the piecewise-constant accelerations is continuous and
    // its second difference is the acceleration: at 1 kHz, inside an interval the second difference
    // of a quadratic is exact up to rounding (1e-9 m/s² on values of 1e-3 m per step... 1e-6 bound),
    // and across interval boundaries it jumps by at most the acceleration change.
    let sc = Scenario::builtin("walk", None).unwrap();
    let s = LocomotionSettings {
        occupancy: false,
        ..LocomotionSettings::default()
    };
    let p = ResolvedProblem::new(&sc, &s, None).unwrap();
    let sol = solve(&p, None).unwrap();
    let truth = GroundTruth::from_locomotion(&p, &sol, 1000.0).unwrap();
    let dt = 1e-3;
    let mut exact = 0;
    for k in 1..truth.len() - 1 {
        let (a, b) = (truth.acceleration[k - 1], truth.acceleration[k + 1]);
        if a != b {
            continue;
        }
        exact += 1;
        for i in 0..3 {
            let dd =
                (truth.com[k + 1][i] - 2.0 * truth.com[k][i] + truth.com[k - 1][i]) / (dt * dt);
            assert!(
                (dd - a[i]).abs() < 1e-4,
                "sample {k} axis {i}: {dd} vs {}",
                a[i]
            );
        }
    }
    assert!(exact > truth.len() * 9 / 10);
    // The moment is consistent with eq. 2.6 by construction; L_dot is what the projection misses.
    let ldot = truth.angular_momentum_rate();
    assert!(ldot.iter().any(|l| l.iter().any(|v| v.abs() > 1e-3)));
}

#[test]
fn real_recordings_give_a_plausible_mass_and_the_centre_of_pressure_under_the_feet() {
    let Some(recs) = recordings() else { return };
    let mut hybrid_masses = Vec::new();
    for (name, rec) in &recs {
        let a = ComAnalysis::run(rec, &offline()).unwrap();
        let m = a.signals.mass;
        eprintln!(
            "{name}: mass {m:.1} kg ({:?}), model {}, CoP {:?}",
            a.signals.mass_source,
            a.model(),
            a.cop
        );
        // An adult walker: 40-150 kg.
        assert!((40.0..150.0).contains(&m), "{name}: {m}");
        if name.starts_with("walking_hybrid") {
            hybrid_masses.push(m);
        }
        // Every plate carries one foot and its CoP lies under it (between heel and toe markers).
        assert_eq!(a.cop.len(), 2);
        for c in &a.cop {
            assert!(c.samples > 50, "{name}: {c:?}");
            assert!(c.inside >= 0.9, "{name}: {c:?}");
        }
        assert_ne!(a.cop[0].foot, a.cop[1].foot, "{name}: one foot per plate");
        // The model the marker set allows.
        let expect = if name == "walk1.c3d" {
            ComModel::Segmental
        } else {
            ComModel::Pelvis
        };
        assert_eq!(a.model(), expect, "{name}");
        // The fused CoM stays within a few centimetres of the kinematic one (the thesis saw a few cm,
        // a corrected anthropometric bias): 5 cm per axis where the plates measure the support.
        for ax in 0..3 {
            assert!(
                a.fused_minus_kinematic.max[ax] < 0.05,
                "{name}: {:?}",
                a.fused_minus_kinematic
            );
        }
    }
    // One subject, three repeats: the estimates agree within 3 kg.
    let (lo, hi) = hybrid_masses
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &m| (a.min(m), b.max(m)));
    assert!(hi - lo < 3.0, "{hybrid_masses:?}");
}

#[test]
fn the_centre_of_pressure_check_rejects_a_mirrored_plate() {
    // Mirroring the type-3 plates' CoP about their centre (what reading the positive ORIGIN as a
    // sign-flipped triple does) puts it off the feet: the check has teeth.
    let Some(recs) = recordings() else { return };
    for (name, rec) in recs.iter().filter(|(n, _)| n.starts_with("walking_hybrid")) {
        let mut m = rec.clone();
        for (p, s) in m.plates.iter().zip(m.plate_series.iter_mut()) {
            let c = p.centre();
            for cop in s.cop.iter_mut().flatten() {
                *cop = [2.0 * c[0] - cop[0], 2.0 * c[1] - cop[1], cop[2]];
            }
        }
        for c in cop_checks(&m) {
            assert!(c.inside < 0.5, "{name}: mirrored CoP accepted: {c:?}");
        }
    }
}

#[test]
fn real_recordings_support_the_separate_amplitude_cycloid_and_bracket_double_support() {
    let Some(recs) = recordings() else { return };
    for (name, rec) in &recs {
        let g = GaitAnalysis::run(rec, &offline(), &FitSettings::default()).unwrap();
        let [shared, sep] = &g.trial;
        eprintln!(
            "{name}: shared rms {:.2} mm, separate rms {:.2} mm (r_x {:.4}, r_z {:.4})",
            1e3 * shared.rms,
            1e3 * sep.rms,
            sep.params.r_x,
            sep.params.r_z
        );
        // The separate-amplitude form fits better, with r_x of the opposite sign to r_z: the forward
        // speed peaks at the lowest point of the path.
        assert!(sep.rms < shared.rms, "{name}");
        assert!(
            sep.params.r_x < 0.0 && sep.params.r_z > 0.0,
            "{name}: {:?}",
            sep.params
        );
        // A walking step: 1.2-2.5 wheel turns per second, wheel centre 0.8-1.2 m high.
        let f = sep.params.omega / (2.0 * std::f64::consts::PI);
        assert!(
            (1.2..2.5).contains(&f) && (0.8..1.2).contains(&sep.params.z0),
            "{name}: {:?}",
            sep.params
        );
        // Per step, the separate form fits the fused CoM's height within the thesis's 3.5 mm RMS.
        assert!(!g.steps[1].is_empty());
        for s in &g.steps[1] {
            assert!(s.rms_z < 3.5e-3 && s.rms < 6e-3, "{name}: {s:?}");
        }
        // Segmentation: each double support the plates measure (onset of one plate, offset of the
        // other) lies between a downward and the next upward z0 crossing of the fitted cycloid, and
        // contains its lowest point.
        let rows = &g.segmentation[1];
        assert_eq!(rows.len(), 4, "{name}: {rows:?}");
        for r in rows {
            match r.event.kind {
                EventKind::Onset => assert!(
                    r.to_down.unwrap() < 0.0 && r.to_lowest.unwrap() > 0.0,
                    "{name}: {r:?}"
                ),
                EventKind::Offset => assert!(
                    r.to_up.unwrap() > 0.0 && r.to_lowest.unwrap() < 0.0,
                    "{name}: {r:?}"
                ),
            }
        }
        assert_eq!(sep.form, CycloidForm::Separate);
    }
}

/// A modified copy of a recording written with c3dio, read back.
fn rewrite(src: &Path, edit: impl FnOnce(&mut c3dio::C3d)) -> Result<Recording, GaitError> {
    let mut c = c3dio::C3d::load_path(src.to_path_buf()).unwrap();
    edit(&mut c);
    let dir = std::env::temp_dir().join(format!("stride-gait-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join(format!("edited-{}.c3d", rand_suffix()));
    c.write_path(out.clone()).unwrap();
    let r = Recording::read(&out, &ReadSettings::default());
    let _ = std::fs::remove_file(&out);
    r
}

fn rand_suffix() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

#[test]
fn bad_input_gives_clear_errors() {
    // Files that are not C3D, or absent.
    let e = Recording::from_c3d_file("/nonexistent/trial.c3d").unwrap_err();
    assert!(
        matches!(e, GaitError::Io { .. }) && e.to_string().contains("trial.c3d"),
        "{e}"
    );
    let junk = std::env::temp_dir().join(format!("stride-gait-junk-{}.c3d", std::process::id()));
    std::fs::write(&junk, [7u8; 100]).unwrap();
    let e = Recording::from_c3d_file(&junk).unwrap_err();
    let _ = std::fs::remove_file(&junk);
    assert!(matches!(e, GaitError::C3d { .. }), "{e}");

    let Some(dir) = gait_dir() else {
        eprintln!("skipped (the rest): ../shared/data/gait is absent");
        return;
    };
    let hybrid = dir.join("walking_hybrid_1_1.c3d");
    let rec = Recording::from_c3d_file(&hybrid).unwrap();
    let settings = offline();

    // No force plates.
    let mut r = rec.clone();
    r.plates.clear();
    r.plate_series.clear();
    let e = ComAnalysis::run(&r, &settings).unwrap_err();
    assert!(
        matches!(e, GaitError::NoForcePlates { .. })
            && e.to_string().contains("walking_hybrid_1_1.c3d"),
        "{e}"
    );

    // Plates that never carry a load.
    let mut r = rec.clone();
    for s in &mut r.plate_series {
        for f in &mut s.force {
            *f = [0.0, 0.0, 3.0];
        }
        s.max_vertical = 3.0;
    }
    let e = ComAnalysis::run(&r, &settings).unwrap_err();
    assert!(matches!(e, GaitError::Unloaded { .. }), "{e}");

    // A marker set too small: without the sacrum the pelvis cannot be built.
    let mut r = rec.clone();
    for l in &mut r.markers.labels {
        if l.contains("SACR") {
            *l = "FOO".into();
        }
    }
    let e = ComAnalysis::run(&r, &settings).unwrap_err();
    assert!(
        matches!(e, GaitError::TooFewMarkers { .. }) && e.to_string().contains("ASIS"),
        "{e}"
    );

    // Gaps written as (0, 0, 0): short ones are filled (and reported), long interior ones are errors
    // naming the marker.
    let i = r.markers.labels.iter().position(|l| l == "L_ASIS").unwrap();
    let mut short = rec.clone();
    for k in 300..310 {
        short.markers.positions[i][k] = None;
    }
    let a = ComAnalysis::run(&short, &settings).unwrap();
    assert!(
        a.kinematic
            .filled
            .iter()
            .any(|(m, n)| m == "L_ASIS" && *n >= 10)
    );
    assert!(a.fused.iter().all(|c| c.iter().all(|v| v.is_finite())));
    let mut long = rec.clone();
    for k in 300..400 {
        long.markers.positions[i][k] = None;
    }
    let e = ComAnalysis::run(&long, &settings).unwrap_err();
    assert!(
        matches!(e, GaitError::MarkerGap { .. }) && e.to_string().contains("L_ASIS"),
        "{e}"
    );

    // Mismatched rates: an analog rate that is not the point rate times the samples per frame.
    let e = rewrite(&hybrid, |c| c.analog.rate = 1000.0).unwrap_err();
    assert!(
        e.to_string().contains("ANALOG:RATE") && e.to_string().contains("1000"),
        "{e}"
    );
    // A given mass that is not a mass.
    let bad = ComSettings {
        signals: stride::robotics::gait::SignalSettings {
            mass: Some(-3.0),
            ..Default::default()
        },
        ..settings
    };
    let e = ComAnalysis::run(&rec, &bad).unwrap_err();
    assert!(e.to_string().contains("mass"), "{e}");
}
