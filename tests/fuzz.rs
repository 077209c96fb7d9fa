//! Seeded mutation fuzzing of every input format (scenario JSON, URDF, SRDF, occupancy JSON) for a
//! fixed budget of cases: each case mutates a valid file (evil numbers, deleted or duplicated
//! spans, stray delimiters, misspelt names, truncation) and must end in a value or an error with a
//! message, never a panic; what loads must hold its invariants (a finite CoM, finite costs). The
//! command-line parser has its own fuzz test beside it (`src/cli/fuzz_tests.rs`). Each test prints
//! its counts (`cargo test fuzz -- --nocapture`).
use std::collections::BTreeSet;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use stride::robotics::collision::{CollisionModel, CollisionSettings};
use stride::robotics::kinematics::center_of_mass;
use stride::robotics::locomotion::{LocomotionSettings, ResolvedProblem, Scenario};
use stride::robotics::model::{PackageResolver, RobotData, RobotModel, RootJoint, Srdf};
use stride::robotics::occupancy::{OccupancyModel, RigidTransform};

/// Numbers that broke or could break readers.
const EVIL_NUMBERS: [&str; 14] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e308",
    "-1",
    "0",
    "-0",
    "1e-320",
    "18446744073709551615",
    "99999999999999999999999",
    "0.5",
];

/// Characters that break structure.
const STRAY: [&str; 12] = [
    "{", "}", "[", "]", ",", "\"", ":", "<", ">", "/>", "</a>", "&amp;",
];

/// One mutation of `text`.
fn mutate_once(text: &str, rng: &mut StdRng) -> String {
    let b: Vec<char> = text.chars().collect();
    if b.is_empty() {
        return STRAY[rng.random_range(0..STRAY.len())].to_string();
    }
    let at = rng.random_range(0..b.len());
    let span = rng.random_range(1..=32.min(b.len() - at).max(1));
    let s = |r: std::ops::Range<usize>| b[r].iter().collect::<String>();
    match rng.random_range(0..7) {
        // Replace the number under (or after) `at` with an evil one.
        0 => {
            let start = (at..b.len()).find(|&i| b[i].is_ascii_digit());
            match start {
                Some(i) => {
                    let end = (i..b.len())
                        .find(|&j| !(b[j].is_ascii_digit() || b[j] == '.' || b[j] == 'e'))
                        .unwrap_or(b.len());
                    let evil = EVIL_NUMBERS[rng.random_range(0..EVIL_NUMBERS.len())];
                    format!("{}{evil}{}", s(0..i), s(end..b.len()))
                }
                None => text.to_string(),
            }
        }
        // Delete a span.
        1 => format!("{}{}", s(0..at), s(at + span..b.len())),
        // Duplicate a span.
        2 => format!(
            "{}{}{}",
            s(0..at + span),
            s(at..at + span),
            s(at + span..b.len())
        ),
        // Insert a stray delimiter.
        3 => format!(
            "{}{}{}",
            s(0..at),
            STRAY[rng.random_range(0..STRAY.len())],
            s(at..b.len())
        ),
        // Misspell: drop one letter of a word.
        4 => {
            let i = (at..b.len()).find(|&i| b[i].is_ascii_alphabetic());
            match i {
                Some(i) => format!("{}{}", s(0..i), s(i + 1..b.len())),
                None => text.to_string(),
            }
        }
        // Truncate.
        5 => s(0..at),
        // Swap two lines.
        _ => {
            let mut lines: Vec<&str> = text.lines().collect();
            if lines.len() > 1 {
                let (i, j) = (
                    rng.random_range(0..lines.len()),
                    rng.random_range(0..lines.len()),
                );
                lines.swap(i, j);
            }
            lines.join("\n")
        }
    }
}

/// `1..=3` mutations of `seed`.
fn mutate(seed: &str, rng: &mut StdRng) -> String {
    let mut t = seed.to_string();
    for _ in 0..rng.random_range(1..=3) {
        t = mutate_once(&t, rng);
    }
    t
}

/// Counts of a fuzz run.
#[derive(Default)]
struct Tally {
    cases: usize,
    accepted: usize,
    rejected: usize,
    messages: BTreeSet<String>,
}

/// Runs `cases` mutated inputs (or fewer if `budget` runs out first) through `check`, which returns
/// `Ok` for an accepted input (after checking its invariants) or `Err(message)`; panics are failures.
fn fuzz(
    name: &str,
    seeds: &[String],
    cases: usize,
    budget: Duration,
    seed: u64,
    check: impl Fn(&str) -> Result<(), String>,
) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut tally = Tally::default();
    let t0 = Instant::now();
    let mut panics = Vec::new();
    while tally.cases < cases && t0.elapsed() < budget {
        let s = &seeds[tally.cases % seeds.len()];
        let text = mutate(s, &mut rng);
        tally.cases += 1;
        match catch_unwind(AssertUnwindSafe(|| check(&text))) {
            Ok(Ok(())) => tally.accepted += 1,
            Ok(Err(m)) => {
                assert!(!m.trim().is_empty(), "{name}: an error without a message");
                tally.rejected += 1;
                // The first words of a message: its kind, for the count of distinct errors.
                tally
                    .messages
                    .insert(m.split_whitespace().take(4).collect::<Vec<_>>().join(" "));
            }
            Err(_) => panics.push(text),
        }
    }
    eprintln!(
        "fuzz {name}: {} cases in {:.2} s: {} accepted, {} rejected ({} kinds of error), {} panics",
        tally.cases,
        t0.elapsed().as_secs_f64(),
        tally.accepted,
        tally.rejected,
        tally.messages.len(),
        panics.len()
    );
    assert!(
        panics.is_empty(),
        "{name}: {} input(s) panicked; the first:\n{}",
        panics.len(),
        panics[0]
    );
    assert!(
        tally.rejected > 0,
        "{name}: the mutations should break some inputs"
    );
}

const BUDGET: Duration = Duration::from_secs(4);

#[test]
fn fuzz_scenario_json() {
    let seeds = vec![crate::robustness::example_scenario()];
    let settings = LocomotionSettings {
        occupancy: false,
        ..LocomotionSettings::default()
    };
    fuzz("scenario JSON", &seeds, 12000, BUDGET, 18, |text| {
        let s = Scenario::from_json(text).map_err(|e| e.to_string())?;
        let p = ResolvedProblem::new(&s, &settings, None).map_err(|e| e.to_string())?;
        // What resolves builds within its limits, with a finite initial state.
        p.build().map_err(|e| e.to_string())?;
        assert!(p.initial_state.iter().all(|v| v.is_finite()));
        Ok(())
    })
}

fn urdf_seeds() -> Vec<String> {
    ["missing_meshes/biped.urdf", "collada/robot.urdf"]
        .iter()
        .map(|f| std::fs::read_to_string(crate::robustness::data_path(f)).expect("fixture"))
        .collect()
}

#[test]
fn fuzz_urdf() {
    let dir = crate::robustness::data_path("collada");
    let resolver = PackageResolver::default();
    fuzz("URDF", &urdf_seeds(), 10000, BUDGET, 19, |text| {
        let m = RobotModel::from_urdf_str(
            text,
            "fuzz.urdf",
            Some(&dir),
            &resolver,
            RootJoint::FreeFlyer,
        )
        .map_err(|e| e.to_string())?;
        // A model that loads has a finite CoM at its neutral posture and a collision model
        // (or a typed error for a bad mesh).
        let mut d = RobotData::new(&m);
        let c = center_of_mass(&m, &mut d, &m.neutral()).map_err(|e| e.to_string())?;
        assert!(c.iter().all(|v| v.is_finite()), "non-finite CoM {c:?}");
        let _ = CollisionModel::new(&m, &CollisionSettings::default());
        Ok(())
    })
}

#[test]
fn fuzz_srdf() {
    let urdf = &urdf_seeds()[0];
    let model = RobotModel::from_urdf_str(
        urdf,
        "biped.urdf",
        None,
        &PackageResolver::default(),
        RootJoint::FreeFlyer,
    )
    .expect("seed model");
    let seed = r#"<?xml version="1.0"?>
<robot name="biped">
  <group_state name="half_sitting" group="all_joints">
    <joint name="root_joint" value="0 0 0.85 0 0 0 1"/>
    <joint name="l_hip" value="-0.3"/>
    <joint name="l_knee" value="0.6"/>
    <joint name="l_ankle" value="-0.3"/>
    <joint name="r_hip" value="-0.3"/>
    <joint name="r_knee" value="0.6"/>
    <joint name="r_ankle" value="-0.3"/>
    <joint name="no_such_joint" value="1"/>
  </group_state>
  <disable_collisions link1="pelvis" link2="torso" reason="Adjacent"/>
  <disable_collisions link1="l_thigh" link2="l_shin" reason="Adjacent"/>
</robot>"#;
    fuzz("SRDF", &[seed.to_string()], 20000, BUDGET, 20, |text| {
        let s = Srdf::from_str(text, "fuzz.srdf").map_err(|e| e.to_string())?;
        let mut m = model.clone();
        m.apply_srdf(&s).map_err(|e| e.to_string())?;
        for q in m.reference_configurations.values() {
            assert!(
                q.iter().all(|v| v.is_finite()),
                "non-finite configuration {q:?}"
            );
            let mut d = RobotData::new(&m);
            let c = center_of_mass(&m, &mut d, q).map_err(|e| e.to_string())?;
            assert!(c.iter().all(|v| v.is_finite()));
        }
        Ok(())
    })
}

#[test]
fn fuzz_occupancy_json() {
    let seed = std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("robotics/data/occupancy/hrp2_reduced.json"),
    )
    .expect("shipped model");
    fuzz("occupancy JSON", &[seed], 3000, BUDGET, 21, |text| {
        let m = OccupancyModel::from_json_str(text).map_err(|e| e.to_string())?;
        // A model that loads gives finite costs.
        for name in m.end_effectors.keys() {
            let cost = m
                .cost(name, RigidTransform::identity())
                .map_err(|e| e.to_string())?;
            let v = cost.value_f64(&[0.0, 0.1, 0.7]);
            assert!(v.is_finite(), "{name}: -log p = {v}");
        }
        Ok(())
    })
}
