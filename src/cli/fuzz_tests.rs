//! Seeded mutation fuzzing of the command-line parser: mutated command lines of every subcommand
//! must parse into arguments or end in clap's error, never panic (clap's own consistency checks
//! included), and what parses must go through the option groups' checks (limits, frames, sizes)
//! to a value or an error. The counts are printed (`cargo test --bin stride fuzz -- --nocapture`).
use std::panic::{AssertUnwindSafe, catch_unwind};

use clap::Parser;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use super::{Cli, Command};

/// Valid command lines, one or more per subcommand.
const SEEDS: [&[&str]; 11] = [
    &[
        "com",
        "t.c3d",
        "--mass",
        "72.5",
        "--offline",
        "--f1",
        "4",
        "--out",
        "o",
    ],
    &["gait", "t.c3d", "--f2", "0.4", "--out", "o"],
    &[
        "solve",
        "walk",
        "--control",
        "forces",
        "--no-compare",
        "--out",
        "o",
    ],
    &[
        "solve",
        "s.json",
        "--urdf",
        "r.urdf",
        "--left-foot",
        "l_sole",
        "--foot-size",
        "0.2,0.1",
    ],
    &[
        "solve",
        "--limit",
        "max_intervals=10",
        "--time-limit",
        "3",
        "--max-iter",
        "5",
    ],
    &[
        "mpc",
        "--scenario",
        "walk",
        "--horizon",
        "2.5",
        "--push-force",
        "100",
        "--steps",
        "10",
    ],
    &[
        "learn",
        "--robot",
        "hrp2",
        "--samples",
        "100",
        "--components",
        "auto",
        "--out",
        "x.json",
    ],
    &[
        "inspect",
        "--robot",
        "talos",
        "--frames",
        "left_foot,right_foot",
        "--base",
        "0,0,1",
    ],
    &[
        "cwc",
        "--scenario",
        "handrail",
        "--samples",
        "50",
        "--rays",
        "4",
        "--svg",
        "c.svg",
    ],
    &[
        "bench",
        "--repeat",
        "2",
        "--scenario",
        "walk",
        "--busy",
        "1",
    ],
    &["schema", "problem"],
];

/// Values that broke or could break parsers and conversions.
const EVIL: [&str; 16] = [
    "",
    "-",
    "--",
    "=",
    "nan",
    "inf",
    "-1",
    "0",
    "1e400",
    "18446744073709551615",
    "99999999999999999999",
    "max_intervals=",
    "=5",
    "0,0",
    ",,,",
    "é\u{0}",
];

fn mutate(seed: &[&str], rng: &mut StdRng) -> Vec<String> {
    let mut a: Vec<String> = seed.iter().map(|s| s.to_string()).collect();
    for _ in 0..rng.random_range(1..=3) {
        let n = a.len();
        match rng.random_range(0..5) {
            0 if n > 0 => {
                let i = rng.random_range(0..n);
                a[i] = EVIL[rng.random_range(0..EVIL.len())].to_string();
            }
            1 if n > 0 => {
                a.remove(rng.random_range(0..n));
            }
            2 if n > 0 => {
                let i = rng.random_range(0..n);
                let v = a[i].clone();
                a.insert(i, v);
            }
            3 => {
                // A flag of another subcommand.
                let other = SEEDS[rng.random_range(0..SEEDS.len())];
                let f = other[rng.random_range(0..other.len())];
                a.insert(rng.random_range(0..=n), f.to_string());
            }
            _ if n > 1 => {
                let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
                a.swap(i, j);
            }
            _ => {}
        }
    }
    a
}

/// The checks a parsed command line goes through before any work (no file is read, nothing is
/// solved): the option groups' conversions, each a value or an error.
fn convert(cli: &Cli) {
    let mut limits = ocp::ProblemLimits::default();
    let mut sqp = ocp::SqpSettings::default();
    match &cli.command {
        Some(Command::Solve(a)) => {
            let _ = a.limits.apply(&mut limits, &mut sqp);
            let _ = a.robot.contacts.foot_size();
            let _ = a.control.parse::<robotics::centroidal::ControlKind>();
        }
        Some(Command::Mpc(a)) => {
            let _ = a.limits.apply(&mut limits, &mut sqp);
        }
        Some(Command::Learn(a)) => {
            let _ = super::learn::settings(a);
        }
        _ => {}
    }
}

#[test]
fn fuzz_command_line_parser() {
    let mut rng = StdRng::seed_from_u64(22);
    let (mut parsed, mut rejected, mut panics) = (0usize, 0usize, Vec::new());
    let cases = 5000;
    for k in 0..cases {
        let args = mutate(SEEDS[k % SEEDS.len()], &mut rng);
        let r = catch_unwind(AssertUnwindSafe(|| {
            match Cli::try_parse_from(std::iter::once("stride".to_string()).chain(args.clone())) {
                Ok(cli) => {
                    convert(&cli);
                    true
                }
                Err(e) => {
                    assert!(!e.to_string().trim().is_empty());
                    false
                }
            }
        }));
        match r {
            Ok(true) => parsed += 1,
            Ok(false) => rejected += 1,
            Err(_) => panics.push(args),
        }
    }
    eprintln!(
        "fuzz command line: {cases} cases: {parsed} parsed, {rejected} rejected by the parser, {} panics",
        panics.len()
    );
    assert!(panics.is_empty(), "panicked on {:?}", panics.first());
    assert!(parsed > 0 && rejected > 0);
}
