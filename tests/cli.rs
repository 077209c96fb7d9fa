//! The `stride` command line as a user meets it: the bare default, `mpc`, `cwc` and `bench`, and the exit
//! codes (0 success, 1 a result that is a failure, 2 a command that could not run). `solve`, `inspect`
//! and `learn` have their own tests beside their areas.
use crate::command::{json, scratch, stride, text};

#[test]
fn bare_stride_runs_the_main_job_into_out() {
    // `stride` with no arguments: the handrail stairs, TALOS class, wrench control, shipped mixtures,
    // and the comparison run for Fig. 4.9, all written to ./out.
    let dir = scratch("bare");
    let out = stride(&dir, &[]);
    let all = text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The IPOPT-style iteration table and the Table 4.1 summary.
    assert!(
        stdout.contains("iter") && stdout.contains("objective"),
        "{all}"
    );
    assert!(stdout.contains("computation time"), "{all}");
    assert!(
        stdout.contains("comparison run without the occupancy term"),
        "{all}"
    );
    let o = dir.join("out");
    for f in [
        "solution.json",
        "problem.json",
        "checks.json",
        "trajectory.csv",
        "state.svg",
        "occupancy.svg",
        "cone_margins.svg",
    ] {
        assert!(o.join(f).is_file(), "missing out/{f}\n{all}");
    }
    let sol = json(&o.join("solution.json"));
    assert_eq!(sol["sqp"]["status"], "Converged");
    let problem = json(&o.join("problem.json"));
    // The default scenario: the handrail stairs, one OCP phase per contact phase.
    let handrail = stride::robotics::locomotion::Scenario::builtin("stairs-handrail-15cm", None)
        .expect("built-in");
    assert_eq!(
        problem["phases"].as_array().map(Vec::len),
        Some(handrail.sequence.phases.len())
    );
    assert!(
        std::fs::read_to_string(o.join("state.svg"))
            .expect("svg")
            .starts_with("<svg")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mpc_exits_1_when_balance_is_lost_and_writes_its_report_either_way() {
    let dir = scratch("mpc");
    // The push (100 N for 0.1 s at t = 2 s) on the walk: balance kept, exit 0.
    let out = stride(&dir, &["mpc", "walk", "--horizon", "1", "--out", "kept"]);
    let all = text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("balance kept"),
        "{all}"
    );
    let report = json(&dir.join("kept/mpc.json"));
    assert_eq!(report["balance"]["kept"], true, "{all}");
    let csv = std::fs::read_to_string(dir.join("kept/mpc.csv")).expect("csv");
    // One row per control step: 11.2 s of motion plus 1 s at rest, 0.1 s each, and the header.
    assert_eq!(csv.lines().count(), 1 + 122, "{all}");

    // 5000 N: balance lost. The outputs are still written (for inspection) and the exit code is 1, with
    // the failed criteria named on stderr.
    let out = stride(
        &dir,
        &[
            "mpc",
            "--scenario",
            "walk",
            "--horizon",
            "1",
            "--push-force",
            "5000",
            "--out",
            "lost",
        ],
    );
    let all = text(&out);
    assert_eq!(out.status.code(), Some(1), "{all}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("balance LOST"),
        "{all}"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("balance lost") && stderr.contains("fell"),
        "{all}"
    );
    let report = json(&dir.join("lost/mpc.json"));
    assert_eq!(report["balance"]["kept"], false);
    assert!(report["fell_at"].is_number(), "{all}");

    // Settings it cannot run with: exit 2 and the option named.
    let out = stride(&dir, &["mpc", "walk", "--horizon=0", "--out", "bad"]);
    let all = text(&out);
    assert_eq!(out.status.code(), Some(2), "{all}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("horizon"),
        "{all}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn solve_exit_codes_tell_a_failed_result_from_a_bad_input() {
    let dir = scratch("solve");
    // A 1.5 m stride for the HRP-2 class is infeasible (tests/locomotion.rs): the solve runs, writes
    // its diagnostics and exits 1.
    let sc = stride::robotics::locomotion::Scenario::long_steps(
        stride::robotics::locomotion::RobotSpec::hrp2(),
        1.5,
    )
    .expect("scenario");
    std::fs::write(
        dir.join("wide.json"),
        serde_json::to_string_pretty(&sc).expect("json"),
    )
    .expect("write");
    let out = stride(
        &dir,
        &[
            "solve",
            "wide.json",
            "--no-compare",
            "--quiet",
            "--out",
            "o",
        ],
    );
    let all = text(&out);
    assert_eq!(out.status.code(), Some(1), "{all}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("did not converge") && stderr.contains("LocallyInfeasible"),
        "{all}"
    );
    // A file that is not there, an unknown option, an unknown scenario: exit 2.
    for args in [
        &["solve", "missing.json", "--out", "o"][..],
        &["solve", "--no-such-option"],
        &["solve", "moonwalk", "--out", "o"],
    ] {
        let out = stride(&dir, args);
        assert_eq!(out.status.code(), Some(2), "{args:?}\n{}", text(&out));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cwc_prints_the_containment_table_and_writes_the_section() {
    let dir = scratch("cwc");
    let out = stride(&dir, &["cwc", "--samples", "400", "--svg", "section.svg"]);
    let all = text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The default configuration, its inner-cone rows and the containment table's row.
    assert!(stdout.contains("scenario: handrail"), "{all}");
    assert!(stdout.contains("SecondOrderConeT(6)"), "{all}");
    let row = stdout
        .lines()
        .find(|l| l.starts_with("handrail ") && l.contains("400"))
        .unwrap_or_else(|| panic!("no table row\n{all}"));
    // The shares are percentages; the linearized samples outside the outer cone are 0 by construction.
    let cells: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cells[6], "0", "{row}");
    let svg = std::fs::read_to_string(dir.join("section.svg")).expect("svg");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // An unknown configuration: exit 2, named.
    let out = stride(&dir, &["cwc", "--scenario", "tripod"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tripod"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_solves_the_chosen_scenario_in_both_formulations() {
    let dir = scratch("bench");
    let out = stride(&dir, &["bench", "--scenario", "long-steps", "--out", "b"]);
    let all = text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("long-steps ") && l.contains("Converged"))
        .collect();
    assert_eq!(rows.len(), 2, "one converged row per formulation\n{all}");
    assert!(
        rows[0].contains("wrench") && rows[1].contains("forces"),
        "{all}"
    );
    // Only the chosen scenario ran.
    assert!(!stdout.contains("stairs-10cm "), "{all}");
    assert!(stdout.contains("performance targets"), "{all}");
    let _ = std::fs::remove_dir_all(&dir);
}
