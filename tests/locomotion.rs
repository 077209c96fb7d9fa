//! Multi-contact locomotion OCP (thesis eq. 4.20): convergence in both formulations, re-integration,
//! cones (inner and exact CWC, friction cones), terminal rest, infeasible requests, occupancy, free
//! durations, scenario files.
use std::collections::BTreeMap;

use stride::robotics::centroidal::ControlKind;
use stride::robotics::locomotion::report::{Checks, occupancy_stats};
use stride::robotics::locomotion::*;
use stride::robotics::occupancy::GaussianMixture;

fn settings(control: ControlKind) -> LocomotionSettings {
    LocomotionSettings {
        control,
        occupancy: false,
        ..LocomotionSettings::default()
    }
}

fn run(scenario: &Scenario, s: &LocomotionSettings) -> (ResolvedProblem, LocomotionSolution) {
    let p = ResolvedProblem::new(scenario, s, None).unwrap();
    let sol = solve(&p, None).unwrap();
    (p, sol)
}

/// The must-show checks of a converged solution.
fn assert_solution(name: &str, p: &ResolvedProblem, s: &LocomotionSolution) {
    assert!(
        s.converged(),
        "{name}: {:?} {}",
        s.sqp.status,
        s.sqp.message
    );
    let c = Checks::compute(p, s).unwrap();
    eprintln!(
        "{name} {:?}: {} it, objective {:.6}, {c:?}",
        p.settings.control, s.sqp.iterations, s.sqp.objective
    );
    // RK4 re-integration with the same substeps reproduces the node states up to the SQP's feasibility
    // tolerance (1e-8 on the gaps) and rounding: 1e-6 is the bar.
    assert!(
        c.reintegration < 1e-6,
        "{name}: re-integration {}",
        c.reintegration
    );
    // Cones hold to 1e-7 (body-weight units): the interior-point QP keeps iterates inside its cones and
    // the linear cone rows are exact in the SQP, so only rounding remains.
    assert!(c.cone_violation < 1e-7, "{name}: cone {}", c.cone_violation);
    // The inner cone (alpha = 0.3) is inside the exact CWC: every node's wrench must pass the exact test.
    assert_eq!(
        c.exact_cwc_outside, 0,
        "{name}: wrench outside the exact CWC"
    );
    // Terminal rest is an equality constraint: satisfied to the SQP's feasibility tolerance.
    assert!(
        c.terminal_rest < 1e-6,
        "{name}: terminal rest {}",
        c.terminal_rest
    );
    assert!(c.box_violation < 1e-7, "{name}: box {}", c.box_violation);
}

fn com_path(s: &LocomotionSolution) -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    report::for_each_node(s, |_, _, _, x, _| v.push([x[0], x[1], x[2]]));
    v
}

#[test]
fn long_steps_converges_in_both_formulations() {
    let sc = Scenario::builtin("long-steps", None).unwrap();
    assert!((sc.sequence.total_duration() - 8.0).abs() < 1e-12);
    let (pw, sw) = run(&sc, &settings(ControlKind::Wrench));
    assert_solution("long-steps", &pw, &sw);
    let (pf, sf) = run(&sc, &settings(ControlKind::Forces));
    assert_solution("long-steps", &pf, &sf);
    // Both formulations reach CoM trajectories of similar shape (thesis Fig. 4.8): same node grid, so
    // compare node by node. 0.1 m bounds the difference; the measured value is printed.
    let (a, b) = (com_path(&sw), com_path(&sf));
    assert_eq!(a.len(), b.len());
    let d = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| (0..3).map(move |j| (p[j] - q[j]).abs()))
        .fold(0.0_f64, f64::max);
    eprintln!("long-steps: max CoM difference wrench vs forces {d:.4} m");
    assert!(d < 0.1, "CoM difference {d}");
    // Fig. 4.8 overlay: 9 panels per series.
    let mut svg = Vec::new();
    figures::write_state_svg(&[("u_c", &sw), ("u_f", &sf)], pw.robot.mass, &mut svg).unwrap();
    let svg = String::from_utf8(svg).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 18);
    assert!(svg.trim_end().ends_with("</svg>"));
    // The CoM ends where asked: above the closed feet at x = 1.35.
    let last = a[a.len() - 1];
    assert!((last[0] - 1.35).abs() < 1e-6);
}

#[test]
fn walk_converges_in_both_formulations() {
    let sc = Scenario::builtin("walk", None).unwrap();
    assert_eq!(sc.robot.name, "talos");
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let (p, s) = run(&sc, &settings(control));
        assert_solution("walk", &p, &s);
    }
}

#[test]
fn initial_guess_is_at_rest_on_every_interval() {
    // §4.6.1: every interval of the guess integrates to its own start (rest), in both formulations.
    let sc = Scenario::builtin("long-steps", None).unwrap();
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let p = ResolvedProblem::new(&sc, &settings(control), None).unwrap();
        let g = p.initial_guess();
        let mut worst = 0.0_f64;
        for (k, ph) in g.phases.iter().enumerate() {
            let d = p.dynamics(k);
            let dt = ph.duration / ph.controls.len() as f64;
            for (x, u) in ph.states.iter().zip(&ph.controls) {
                let y = ocp::integrators::simulate(&d, x, u, &[], dt, 4);
                for j in 0..9 {
                    worst = worst.max((y[j] - x[j]).abs());
                }
            }
        }
        // Least-norm rest forces solve a 6x3K system exactly: drift is rounding (1e-10 over 0.1 s).
        assert!(worst < 1e-10, "{control:?}: guess drifts by {worst}");
    }
}

#[test]
fn infeasible_stride_is_reported() {
    // A 1.5 m stride for the HRP-2 class: the stance feet are 0.75 m apart in double support, farther than
    // the kinematic boxes (±0.30 m) allow, so no CoM position serves both feet.
    let sc = Scenario::long_steps(RobotSpec::hrp2(), 1.5).unwrap();
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let (_, s) = run(&sc, &settings(control));
        eprintln!(
            "1.5 m stride {control:?}: {:?}: {}",
            s.sqp.status, s.sqp.message
        );
        assert!(!s.converged());
        // The message names the cause: the feet's kinematic boxes do not intersect along x.
        assert!(
            s.sqp.message.contains("kinematic boxes"),
            "{}",
            s.sqp.message
        );
        assert!(s.sqp.message.contains("along x"), "{}", s.sqp.message);
    }
}

#[test]
fn low_friction_stairs_stay_inside_the_tight_cones() {
    // mu = 0.05 on the 10 cm stairs. The issue expected this to be infeasible; for the centroidal model it
    // is not (measured: converged). The CoM can climb with horizontal forces under 5 % of the weight,
    // the ZMP at the inner sole edges carrying the lateral transfer. What must hold is that every node
    // respects the 20x narrower cones: the exact-CWC test (mu = 0.05) is then a sharp check.
    let sc = Scenario::stairs_10cm(RobotSpec::hrp2(), 0.05).unwrap();
    let (p, s) = run(&sc, &settings(ControlKind::Wrench));
    eprintln!("mu = 0.05 stairs: {:?}: {}", s.sqp.status, s.sqp.message);
    assert_solution("stairs-10cm mu 0.05", &p, &s);
    // Horizontal over vertical contact force at every node below mu.
    report::for_each_node(&s, |_, _, _, _, u| {
        let h = (u[0] * u[0] + u[1] * u[1]).sqrt();
        assert!(h <= 0.05 * u[2] + 1e-9, "ratio {}", h / u[2]);
    });
}

/// A hand-built CoM mixture in a foot frame: two components above the sole, forward and centred.
fn foot_mixture() -> GaussianMixture {
    let cov = |sx: f64, sy: f64, sz: f64| [sx * sx, 0.0, 0.0, 0.0, sy * sy, 0.0, 0.0, 0.0, sz * sz];
    let mut c = cov(0.08, 0.08, 0.04).to_vec();
    c.extend_from_slice(&cov(0.1, 0.1, 0.05));
    GaussianMixture::new(3, vec![0.6, 0.4], vec![0.02, 0.0, 0.72, 0.08, 0.0, 0.68], c).unwrap()
}

#[test]
fn occupancy_term_raises_the_log_density() {
    let mut mix = BTreeMap::new();
    mix.insert("left_foot".to_string(), foot_mixture());
    mix.insert("right_foot".to_string(), foot_mixture());
    let sc = Scenario::builtin("long-steps", None).unwrap();
    let off = settings(ControlKind::Wrench);
    let on = LocomotionSettings {
        occupancy: true,
        ..off.clone()
    };
    let (p0, s0) = run(&sc, &off);
    let p1 = ResolvedProblem::new(&sc, &on, Some(&mix)).unwrap();
    assert!(p1.phases.iter().all(|p| !p.occupancy.is_empty()));
    let s1 = solve(&p1, None).unwrap();
    assert_solution("long-steps + occupancy", &p1, &s1);
    let a = occupancy_stats(&p0, &s0, &mix).unwrap();
    let b = occupancy_stats(&p1, &s1, &mix).unwrap();
    eprintln!("mean log-density without {a:?}, with {b:?}");
    assert!(
        b.mean_log_density > a.mean_log_density,
        "{} <= {}",
        b.mean_log_density,
        a.mean_log_density
    );
    // The general cost (exact Hessian through hyper-duals) also works with the force formulation.
    let on_f = LocomotionSettings {
        control: ControlKind::Forces,
        ..on
    };
    let pf = ResolvedProblem::new(&sc, &on_f, Some(&mix)).unwrap();
    let sf = solve(&pf, None).unwrap();
    assert_solution("long-steps forces + occupancy", &pf, &sf);
    let c = occupancy_stats(&pf, &sf, &mix).unwrap();
    eprintln!("forces: mean log-density with the term {c:?}");
    assert!(c.mean_log_density > a.mean_log_density);
}

#[test]
fn free_durations_do_not_raise_the_objective() {
    // Fixed durations are feasible for the free problem, so a local solver started there can only go down
    // (1e-9 relative slack for the convergence tolerance).
    let sc = Scenario::builtin("long-steps", None).unwrap();
    let fixed = settings(ControlKind::Wrench);
    let free = LocomotionSettings {
        optimize_durations: true,
        ..fixed.clone()
    };
    let (_, a) = run(&sc, &fixed);
    let (pf, b) = run(&sc, &free);
    assert!(pf.phases.iter().all(|p| p.duration_bounds.is_some()));
    assert!(b.converged(), "{:?} {}", b.sqp.status, b.sqp.message);
    eprintln!(
        "objective fixed {:.6}, free {:.6} (duration {:.3} s)",
        a.sqp.objective, b.sqp.objective, b.duration
    );
    assert!(b.sqp.objective <= a.sqp.objective * (1.0 + 1e-9));
    for (ph, g) in pf.phases.iter().zip(&b.sqp.trajectory.phases) {
        let [lo, hi] = ph.duration_bounds.unwrap();
        assert!(g.duration >= lo - 1e-9 && g.duration <= hi + 1e-9);
    }
}

#[test]
fn scenario_json_round_trip_and_validation() {
    let sc = Scenario::builtin("stairs-handrail-15cm", None).unwrap();
    let text = serde_json::to_string(&sc).unwrap();
    let back = Scenario::from_json(&text).unwrap();
    assert_eq!(back, sc);
    let mut bad = sc.clone();
    bad.intervals_per_second = 0.0;
    let e = Scenario::from_json(&serde_json::to_string(&bad).unwrap()).unwrap_err();
    assert!(
        matches!(e, LocomotionError::InvalidSetting { ref field, .. } if field == "intervals_per_second")
    );
    assert!(matches!(
        Scenario::builtin("moonwalk", None),
        Err(LocomotionError::UnknownScenario { .. })
    ));
    // Occupancy asked for with no matching mixture: a typed error, not a silent drop.
    let on = LocomotionSettings::default();
    assert!(matches!(
        ResolvedProblem::new(&sc, &on, Some(&BTreeMap::new())),
        Err(LocomotionError::InvalidSetting { .. })
    ));
}

#[test]
fn cli_solve_writes_its_outputs() {
    let dir = std::env::temp_dir().join(format!("stride-solve-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["solve", "long-steps", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for row in [
        "motion duration",
        "computation time",
        "iterations",
        "time / iteration",
        "QP",
        "sensitivity",
    ] {
        assert!(stdout.contains(row), "missing `{row}` in\n{stdout}");
    }
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    // 9 phases: 80 intervals + one end node per phase.
    assert_eq!(csv.lines().count(), 1 + 89);
    let problem: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("problem.json")).unwrap()).unwrap();
    assert_eq!(problem["phases"].as_array().unwrap().len(), 9);
    assert!(problem["phases"][0]["cwc"]["d"].is_array());
    let sol: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("solution.json")).unwrap()).unwrap();
    assert_eq!(sol["sqp"]["status"], "Converged");
    assert!(dir.join("state.svg").exists());
    // Bad input: a typed error and a non-zero exit, no panic.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["solve", "long-steps", "--control", "torques", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown control"));
    let _ = std::fs::remove_dir_all(&dir);
}
