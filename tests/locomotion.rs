//! Multi-contact locomotion OCP (thesis eq. 4.20): convergence in both formulations, re-integration,
//! cones (inner and exact CWC, friction cones), terminal rest, infeasible requests, occupancy, free
//! durations, scenario files.
use std::collections::BTreeMap;

use std::path::PathBuf;
use stride::ocp::SqpStatus;
use stride::robotics::centroidal::ControlKind;

use stride::robotics::locomotion::figures::OccupancyFigure;
use stride::robotics::locomotion::posture::{PostureSettings, posture_report};
use stride::robotics::locomotion::report::{
    Checks, RegionSettings, occupancy_report, occupancy_stats,
};
use stride::robotics::locomotion::*;
use stride::robotics::model::{HumanoidPreset, RobotModel};
use stride::robotics::occupancy::{GaussianMixture, OccupancyModel, ShippedMixtures};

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
    // stride's structured interior point solves every QP of the bundled scenarios itself; a hand-off
    // to Clarabel would mean it broke down (the solution would still be right, but slow).
    assert_eq!(s.sqp.qp_handoffs, 0, "{name}: {}", s.sqp.message);
    let c = Checks::compute(p, s).unwrap();
    eprintln!(
        "{name} {:?}: {} it, objective {:.6}, {c:?}",
        p.settings.control, s.sqp.iterations, s.sqp.objective
    );
    // The checker's closed-form re-integration (independent of the OCP's RK4 and dynamics code)
    // reproduces the node states up to the SQP's feasibility tolerance (1e-8 on the gaps) and
    // rounding: 1e-6 is the issue's bar.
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
    // The leg-reach cones are second-order cones of the QP: kept to rounding.
    assert!(
        c.reach_violation < 1e-7,
        "{name}: reach {}",
        c.reach_violation
    );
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
    // compare node by node. "Similar" is stated as: apart by less than a tenth of the distance the
    // CoM travels (the two OCPs differ in their controls and costs, so no sharper bound follows;
    // the thesis's figure shows the curves apart by a few centimetres on a 0.9 m stride).
    let d = report::max_com_difference(&sw, &sf).expect("same node grid");
    let path = com_path(&sw);
    let (first, last) = (path[0], path[path.len() - 1]);
    let travel = (0..3)
        .map(|i| (last[i] - first[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    eprintln!("long-steps: max CoM difference wrench vs forces {d:.4} m, travel {travel:.3} m");
    assert!(travel > 0.5, "the CoM moves along the steps: {travel} m");
    assert!(d < 0.1 * travel, "CoM difference {d} m over {travel} m");
    // Fig. 4.8 overlay: 9 panels per series.
    let mut svg = Vec::new();
    figures::write_state_svg(&[("u_c", &sw), ("u_f", &sf)], pw.robot.mass, &mut svg).unwrap();
    let svg = String::from_utf8(svg).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 18);
    assert!(svg.trim_end().ends_with("</svg>"));
    // The CoM ends where asked: above the closed feet at x = 1.35.
    let last = *com_path(&sw).last().expect("nodes");
    assert!((last[0] - 1.35).abs() < 1e-6);
}

/// A bundled scenario on its own robot class (`robot`) passes the must-show checks of
/// `assert_solution` in both formulations.
fn converges_in_both_formulations(name: &str, robot: &str) {
    let sc = Scenario::builtin(name, None).unwrap();
    assert_eq!(sc.robot.name, robot);
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let (p, s) = run(&sc, &settings(control));
        assert_solution(name, &p, &s);
    }
}

#[test]
fn walk_converges_in_both_formulations() {
    converges_in_both_formulations("walk", "talos");
}

/// The structured interior point on two threads (the default: the point-force leaves and the cone
/// work split between them) gives the same solve as on one, bit for bit: same iterates, same
/// iteration counts (exact equality). `walk` with forces has enough leaves and cones to split both;
/// `stairs-handrail-15cm` with wrench control has no leaves and splits its cones. On a one-core
/// machine both runs are sequential and the test only checks determinism.
#[test]
fn two_qp_threads_solve_exactly_like_one() {
    for (name, control) in [
        ("walk", ControlKind::Forces),
        ("stairs-handrail-15cm", ControlKind::Wrench),
    ] {
        let sc = Scenario::builtin(name, None).unwrap();
        let mut one = settings(control);
        one.sqp.qp.parallel = false;
        let two = settings(control);
        assert!(two.sqp.qp.parallel);
        let (_, a) = run(&sc, &one);
        let (_, b) = run(&sc, &two);
        assert!(a.converged() && b.converged(), "{name}");
        assert_eq!(a.sqp.iterations, b.sqp.iterations, "{name}");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.sqp.z), bits(&b.sqp.z), "{name}: primal solutions");
        assert_eq!(
            bits(&a.sqp.multipliers),
            bits(&b.sqp.multipliers),
            "{name}: multipliers"
        );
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
    // A 2 m stride for the HRP-2 class: the stance feet are 1 m apart in double support, farther than
    // the kinematic boxes (x within [-0.44, 0.12] m of a foot, derived from the legs) allow, so no CoM
    // position serves both feet. The SQP must end in `LocallyInfeasible` (its elastic steps, then the
    // phase-1 steps where the elastic QP is unbounded, stop reducing the violation), and at that
    // point the l1 violation of a double-support node is the boxes' gap along x: whatever the CoM's
    // x, the two boxes' violations sum to at least the gap, and a minimizer of the l1 violation
    // reaches it.
    let sc = Scenario::long_steps(RobotSpec::hrp2(), 2.0).unwrap();
    let b = sc.robot.kinematic_box;
    assert!(b.upper[0] - b.lower[0] < 1.0, "{b:?}");
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let (_, s) = run(&sc, &settings(control));
        eprintln!(
            "2 m stride {control:?}: {:?}: {}",
            s.sqp.status, s.sqp.message
        );
        assert_eq!(
            s.sqp.status,
            SqpStatus::LocallyInfeasible,
            "{}",
            s.sqp.message
        );
        // The geometric pre-check names the cause: the feet's kinematic boxes do not intersect along x,
        // on intervals [lo, hi] with lo > hi.
        let msg = &s.sqp.message;
        assert!(
            msg.contains("kinematic boxes") && msg.contains("along x"),
            "{msg}"
        );
        let gaps: Vec<f64> = msg
            .match_indices("overlap on [")
            .map(|(i, m)| {
                let rest = &msg[i + m.len()..];
                let (lo, rest) = rest.split_once(", ").unwrap();
                let hi = rest.split_once(']').unwrap().0;
                lo.parse::<f64>().unwrap() - hi.parse::<f64>().unwrap()
            })
            .collect();
        assert!(
            !gaps.is_empty() && gaps.iter().all(|g| *g > 0.0),
            "{gaps:?}"
        );
        // The SQP's own diagnosis: the most violated group is a box, violated by the gap (the message
        // prints 4 digits: 1e-3 relative).
        let (_, worst) = msg
            .split_once("most violated: ")
            .expect("the worst group is named");
        assert!(worst.contains("box"), "{worst}");
        let by = worst.split_once("(by ").unwrap().1;
        let v: f64 = by.split_once(')').unwrap().0.parse().unwrap();
        let gap = gaps.iter().fold(0.0f64, |a, b| a.max(*b));
        assert!((v - gap).abs() <= 1e-3 * gap, "violation {v} vs gap {gap}");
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

#[test]
fn stairs_handrail_converges_in_both_formulations() {
    // Thesis Exp. 3 as bundled (36 s, step-to, TALOS class), occupancy term off as in the other
    // convergence tests: the must-show checks of `assert_solution` in both formulations, with the hand's
    // point contact in every foot-and-hand phase.
    converges_in_both_formulations("stairs-handrail-15cm", "talos");
}

/// The heights (stair index) of the left and right foot in a phase, where present.
fn foot_stairs(ph: &stride::robotics::contact::ContactPhase, h: f64) -> [Option<i64>; 2] {
    ["left_foot", "right_foot"].map(|e| {
        ph.contact(e).map(|c| {
            let z = c.position().z;
            let k = (z / h).round();
            // Treads sit at exact multiples of the riser height (1e-12: rounding of k * h).
            assert!((z - k * h).abs() < 1e-12, "{e} off a tread at z = {z}");
            k as i64
        })
    })
}

#[test]
fn stairs_scenarios_last_as_in_table_4_1() {
    // Thesis Table 4.1: Exp. 2 (`stairs-10cm`) lasts 24 s, Exp. 3 (`stairs-handrail-15cm`) 36 s. The totals
    // are sums of a few dozen decimal durations: 1e-9 leaves room for their rounding only.
    let s10 = Scenario::builtin("stairs-10cm", None).unwrap();
    let hr = Scenario::builtin("stairs-handrail-15cm", None).unwrap();
    let hr_hrp2 = Scenario::builtin("stairs-handrail-15cm", Some(RobotSpec::hrp2())).unwrap();
    for (sc, want) in [(&s10, 24.0), (&hr, 36.0), (&hr_hrp2, 36.0)] {
        let t = sc.sequence.total_duration();
        assert!((t - want).abs() < 1e-9, "{} lasts {t} s", sc.name);
    }
    // Step-to gait (both feet on every stair): 2 swings per stair, each foot climbs exactly one stair per
    // swing, the feet are never more than one stair apart and every stair holds both feet at some phase.
    for (sc, stairs, h) in [(&s10, 6_i64, 0.10), (&hr, 4, 0.15)] {
        let phases = &sc.sequence.phases;
        let mut swings = 0;
        let mut last = [0_i64; 2];
        let mut both_on = vec![false; stairs as usize + 1];
        for ph in phases {
            let f = foot_stairs(ph, h);
            match f {
                [Some(l), Some(r)] => {
                    assert!(
                        (l - r).abs() <= 1,
                        "{}: feet on stairs {l} and {r}",
                        sc.name
                    );
                    for (j, k) in [l, r].into_iter().enumerate() {
                        assert!(
                            k == last[j] || k == last[j] + 1,
                            "{}: a foot skips a stair",
                            sc.name
                        );
                        last[j] = k;
                    }
                    if l == r {
                        both_on[l as usize] = true;
                    }
                }
                [Some(_), None] | [None, Some(_)] => swings += 1,
                [None, None] => panic!("{}: a phase without feet", sc.name),
            }
        }
        assert_eq!(swings, 2 * stairs, "{}", sc.name);
        assert!(both_on.iter().all(|&b| b), "{}: {both_on:?}", sc.name);
        assert_eq!(last, [stairs, stairs], "{}", sc.name);
    }
    // The handrail: the right hand regrasps after every swing but the last (7 feet-only phases); each grasp
    // is 0.1 m ahead of the feet's mid-point when it is taken, so the hand advances half a stair (0.15 m)
    // per regrasp; with one foot down, the hand stays within 0.1 m of that stance foot along x (a support
    // segment across the body, never a hand left far behind or reaching far ahead).
    let mut grasps: Vec<f64> = Vec::new();
    let mut regrasps = 0;
    for ph in &hr.sequence.phases {
        let (l, r) = (ph.contact("left_foot"), ph.contact("right_foot"));
        let Some(hand) = ph.contact("right_hand") else {
            regrasps += 1;
            assert!(
                l.is_some() && r.is_some(),
                "the hand moves with one foot down"
            );
            continue;
        };
        let x = hand.position().x;
        if grasps.last().is_none_or(|g| (g - x).abs() > 1e-12) {
            let (l, r) = (l.unwrap(), r.unwrap());
            let mid = 0.5 * (l.position().x + r.position().x);
            // 1e-12: rounding of the placement sums.
            assert!(
                (x - mid - 0.1).abs() < 1e-12,
                "grasp at {x}, feet mid-point {mid}"
            );
            grasps.push(x);
        }
        if let Some(stance) = match (l, r) {
            (Some(f), None) | (None, Some(f)) => Some(f),
            _ => None,
        } {
            let d = x - stance.position().x;
            assert!(d.abs() <= 0.1 + 1e-12, "hand {d} m from the stance foot");
        }
    }
    assert_eq!(regrasps, 7);
    assert_eq!(grasps.len(), 8);
    for w in grasps.windows(2) {
        assert!((w[1] - w[0] - 0.15).abs() < 1e-12, "{grasps:?}");
    }
}

/// A hand-built CoM mixture in a foot frame: two components above the sole, forward and centred.
fn foot_mixture() -> GaussianMixture {
    let cov = |sx: f64, sy: f64, sz: f64| [sx * sx, 0.0, 0.0, 0.0, sy * sy, 0.0, 0.0, 0.0, sz * sz];
    let mut c = cov(0.08, 0.08, 0.04).to_vec();
    c.extend_from_slice(&cov(0.1, 0.1, 0.05));
    GaussianMixture::new(3, vec![0.6, 0.4], vec![0.02, 0.0, 0.72, 0.08, 0.0, 0.68], c).unwrap()
}

/// The thesis's variant: the `-Σ log p_i(c)` term and no nominal-height term.
fn thesis(control: ControlKind) -> LocomotionSettings {
    LocomotionSettings {
        occupancy_cost: OccupancyCostKind::LogDensity,
        w_height: 0.0,
        ..settings(control)
    }
}

#[test]
fn occupancy_term_raises_the_log_density() {
    // The thesis's term maximizes the log-density.
    let mut mix = BTreeMap::new();
    mix.insert("left_foot".to_string(), foot_mixture());
    mix.insert("right_foot".to_string(), foot_mixture());
    let sc = Scenario::builtin("long-steps", None).unwrap();
    let off = thesis(ControlKind::Wrench);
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
fn the_barrier_keeps_the_com_in_its_region_without_pulling_it_to_the_mode() {
    // The shipped (stance-conditioned) mixtures' 80 % regions on `walk` (TALOS class), with neither
    // the nominal-height term nor the kinematic guards (boxes, leg reach), so that only the
    // occupancy term holds the CoM: without it the CoM leaves the regions; with the barrier it
    // stays inside them at every node up to the barrier's corner (log p >= l - 3 beta: the
    // softplus's slope there is e^-3 ~ 5 %, so it holds the CoM back, it does not stop it on the
    // level); the thesis's term pulls it deeper, toward the mode (higher mean log-density).
    let sc = Scenario::builtin("walk", None).unwrap();
    let mix = mixtures_from_model(&OccupancyModel::builtin(&sc.robot.name).unwrap());
    let unguarded = LocomotionSettings {
        w_height: 0.0,
        kinematic_box: false,
        ..settings(ControlKind::Wrench)
    };
    let OccupancyCostKind::Barrier { mass, width } = unguarded.occupancy_cost else {
        panic!("the default term is the barrier");
    };
    let region = RegionSettings {
        mass,
        ..RegionSettings::default()
    };
    let mut text = Vec::new();
    let mut reports = Vec::new();
    for (name, s) in [
        ("no occupancy", unguarded.clone()),
        (
            "barrier",
            LocomotionSettings {
                occupancy: true,
                ..unguarded.clone()
            },
        ),
        (
            "log-density",
            LocomotionSettings {
                occupancy: true,
                occupancy_cost: OccupancyCostKind::LogDensity,
                ..unguarded.clone()
            },
        ),
    ] {
        let p = ResolvedProblem::new(&sc, &s, Some(&mix)).unwrap();
        let sol = solve(&p, None).unwrap();
        assert!(sol.converged(), "{name}: {}", sol.sqp.message);
        let r = occupancy_report(&p, &sol, &mix, &region).unwrap();
        r.write_text(name, &mut text).unwrap();
        reports.push(r);
    }
    eprintln!("{}", String::from_utf8(text).unwrap());
    let [off, barrier, log] = &reports[..] else {
        unreachable!()
    };
    assert!(!off.inside_everywhere, "{off:?}");
    for e in &barrier.effectors {
        assert!(e.min_margin > -3.0 * width, "{e:?}");
    }
    let (fb, ft) = (barrier.feet.as_ref().unwrap(), log.feet.as_ref().unwrap());
    assert!(
        ft.mean_log_density > fb.mean_log_density,
        "{ft:?} vs {fb:?}"
    );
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
    // Fig. 4.9 needs both runs: the comparison solve ran and both occupancy reports were printed.
    assert!(dir.join("cone_margins.svg").exists());
    assert!(dir.join("occupancy.svg").exists());
    assert!(stdout.contains("comparison run without the occupancy term"));
    assert_eq!(
        stdout
            .matches("inside the 95 % regions at every node")
            .count(),
        2
    );
    let checks: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("checks.json")).unwrap()).unwrap();
    assert_eq!(checks["occupancy"].as_array().unwrap().len(), 2);
    // The per-node postures of both runs (the built-in model of the scenario's robot).
    assert_eq!(checks["postures"].as_array().unwrap().len(), 2);
    assert_eq!(stdout.matches("postures [").count(), 2, "{stdout}");
    // A missing URDF: a non-zero exit whose message names the file.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args([
            "solve",
            "walk",
            "--urdf",
            "/nonexistent/robot-xyz.urdf",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("robot-xyz.urdf"));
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

/// The mixtures, then the problem and solution without and with the occupancy term.
type WithAndWithout = (
    Mixtures,
    ResolvedProblem,
    LocomotionSolution,
    ResolvedProblem,
    LocomotionSolution,
);

/// A bundled scenario solved in wrench control without and with the occupancy term of the thesis's
/// variant (`stride solve --thesis`: the shipped HRP-2-class mixtures of uniform sampling, the
/// `-Σ log p_i(c)` term, no nominal-height term): the mixtures, then both problems and solutions.
fn with_and_without_occupancy(name: &str) -> WithAndWithout {
    with_and_without_occupancy_on(name, None)
}

/// [`with_and_without_occupancy`] on a given robot class (`None`: the scenario's own).
fn with_and_without_occupancy_on(name: &str, robot: Option<RobotSpec>) -> WithAndWithout {
    let mix = mixtures_from_model(
        &OccupancyModel::builtin_variant("hrp2", ShippedMixtures::Uniform).unwrap(),
    );
    let sc = Scenario::builtin(name, robot).unwrap();
    let off = thesis(ControlKind::Wrench);
    let on = LocomotionSettings {
        occupancy: true,
        ..off.clone()
    };
    let (p0, s0) = run(&sc, &off);
    let p1 = ResolvedProblem::new(&sc, &on, Some(&mix)).unwrap();
    let s1 = solve(&p1, None).unwrap();
    (mix, p0, s0, p1, s1)
}

/// The occupancy reports (default 95 % regions) of the runs without and with the term, printed.
fn reports(
    mix: &Mixtures,
    p0: &ResolvedProblem,
    s0: &LocomotionSolution,
    p1: &ResolvedProblem,
    s1: &LocomotionSolution,
) -> (report::OccupancyReport, report::OccupancyReport) {
    let region = RegionSettings::default();
    let a = occupancy_report(p0, s0, mix, &region).unwrap();
    let b = occupancy_report(p1, s1, mix, &region).unwrap();
    let mut text = Vec::new();
    a.write_text("without", &mut text).unwrap();
    b.write_text("with", &mut text).unwrap();
    eprintln!("{}", String::from_utf8(text).unwrap());
    (a, b)
}

#[test]
fn occupancy_must_show_on_long_steps() {
    // The shipped HRP-2-class mixtures (what `stride solve long-steps` uses), wrench control.
    let (mix, p0, s0, p1, s1) = with_and_without_occupancy("long-steps");
    assert_solution("long-steps without occupancy", &p0, &s0);
    assert_solution("long-steps with occupancy", &p1, &s1);
    let (a, b) = reports(&mix, &p0, &s0, &p1, &s1);
    let (fa, fb) = (a.feet.unwrap(), b.feet.unwrap());
    // Same node grid and contacts: the same (node, foot) pairs are evaluated in both runs.
    assert_eq!(fa.samples, fb.samples);
    assert!(fa.samples > 100);
    assert!(
        fb.mean_log_density > fa.mean_log_density,
        "mean log-density with {} <= without {}",
        fb.mean_log_density,
        fa.mean_log_density
    );
    // Both feet have mixtures and stance nodes; every one of the with-occupancy run's (node, foot)
    // pairs is in the foot's 95 % highest-density region (level by 1e5 seeded draws, see
    // `GaussianMixture::mass_level`; its Monte-Carlo error, ~1e-2 in log p, is far below the measured
    // smallest margin, so the verdict does not hinge on the sampling).
    assert_eq!(b.effectors.len(), 2);
    for e in &b.effectors {
        assert!(e.nodes > 0 && e.inside == e.nodes, "{e:?}");
        assert!(e.min_margin > 0.1, "{e:?}");
    }
    assert!(b.inside_everywhere);
    // The term cannot lower the worst margin. Both runs' worst margins sit at the rest states (t = 0
    // and 8 s, the same CoM above the same feet in both, +2.169): the run without the term has its
    // worst at the node before the last (t = 7.9 s) or at a rest state by a few digits beyond the
    // solver's tolerance (a strict `>` passed or failed with the QP's regularization), so the
    // comparison allows the SQP's tolerance of 1e-6; the mean log-density above shows the term
    // acting.
    let worst = |r: &report::OccupancyReport| {
        r.effectors
            .iter()
            .map(|e| e.min_margin)
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        worst(&b) >= worst(&a) - 1e-6,
        "{} < {}",
        worst(&b),
        worst(&a)
    );
    // Fig. 4.9: two panels, three level sets each, one polyline per right-foot stance run and series.
    let fig = OccupancyFigure::default();
    let runs_with = figures::com_in_effector_frame(&p1, &s1, "right_foot");
    let runs_without = figures::com_in_effector_frame(&p0, &s0, "right_foot");
    // long-steps: the right foot stands at x = 0, 0.45 and 1.35: three placements, three runs.
    assert_eq!(runs_with.len(), 3);
    assert_eq!(runs_without.len(), 3);
    let mut svg = Vec::new();
    figures::write_occupancy_svg(
        &[("with", &p1, &s1), ("without", &p0, &s0)],
        &mix["right_foot"],
        &fig,
        &mut svg,
    )
    .unwrap();
    let svg = String::from_utf8(svg).unwrap();
    assert_eq!(svg.matches("<path").count(), 6);
    assert_eq!(svg.matches("<polyline").count(), 2 * 2 * 3);
    assert!(svg.trim_end().ends_with("</svg>"));
    // The right-foot frame of the first stance is at the origin with identity rotation: the local CoM
    // is the world CoM there.
    let first = com_path(&s1)[0];
    assert!((runs_with[0][0][0] - first[0]).abs() < 1e-12);
}

#[test]
fn occupancy_must_show_on_stairs_10cm() {
    // Thesis Exp. 2 (where the thesis shows Fig. 4.9's effect): the same must-show with the shipped
    // HRP-2-class mixtures, wrench control.
    let (mix, p0, s0, p1, s1) = with_and_without_occupancy("stairs-10cm");
    assert!(s0.converged() && s1.converged());
    let (a, b) = reports(&mix, &p0, &s0, &p1, &s1);
    let (fa, fb) = (a.feet.unwrap(), b.feet.unwrap());
    assert!(fb.mean_log_density > fa.mean_log_density);
    assert!(b.inside_everywhere, "{b:?}");
    assert!(
        b.effectors
            .iter()
            .all(|e| e.nodes > 0 && e.min_margin > 0.1)
    );
}

#[test]
fn occupancy_must_show_on_the_hrp2_handrail() {
    // Thesis Exp. 3 on the HRP-2 class: feet and right hand (the hand's mixture is the CoM density in
    // the gripper frame). With the rail scaled to the robot the CoM stays inside every contact's 95 %
    // region at every node, and the term raises the stance-foot mean log-density.
    let (mix, p0, s0, p1, s1) =
        with_and_without_occupancy_on("stairs-handrail-15cm", Some(RobotSpec::hrp2()));
    assert_solution("hrp2 handrail, occupancy off", &p0, &s0);
    assert_solution("hrp2 handrail, occupancy on", &p1, &s1);
    let (a, b) = reports(&mix, &p0, &s0, &p1, &s1);
    assert!(b.feet.unwrap().mean_log_density > a.feet.unwrap().mean_log_density);
    assert!(b.inside_everywhere, "{b:?}");
    assert!(
        b.effectors
            .iter()
            .any(|e| e.effector == "right_hand" && e.nodes > 0),
        "the hand's region is checked"
    );
}

#[test]
fn cone_margin_figures_in_both_formulations() {
    let sc = Scenario::builtin("walk", None).unwrap();
    for (control, panels) in [(ControlKind::Wrench, 4), (ControlKind::Forces, 2)] {
        let (p, s) = run(&sc, &settings(control));
        assert!(s.converged());
        let mut svg = Vec::new();
        figures::write_cone_margins_svg(&p, &s, &mut svg).unwrap();
        let svg = String::from_utf8(svg).unwrap();
        // One framed panel per quantity, each with its dashed zero line.
        assert_eq!(
            svg.matches("stroke-dasharray").count(),
            panels,
            "{control:?}"
        );
        assert!(svg.contains("margin"));
        assert!(svg.trim_end().ends_with("</svg>"));
    }
}

#[test]
fn builtin_robot_specs_are_derived_from_their_models() {
    // `RobotSpec::hrp2()` and `talos()` are `from_model` of the built-in models (the same code path:
    // equal but for the name), at the calibrated half-sitting CoM heights (0.81 m, 0.8767 m; 1e-9).
    // Their guards are ordered as standing postures are: the box's bottom (110° knees) below the
    // half-sitting height, its top (25° knees) above it and below the straight-leg height, and the
    // leg reach shorter than the stretched leg.
    for (preset, spec, height, leg) in [
        (HumanoidPreset::Hrp2, RobotSpec::hrp2(), 0.81, 0.60),
        (HumanoidPreset::Talos, RobotSpec::talos(), 0.8767, 0.705),
    ] {
        let m = RobotModel::builtin(preset).unwrap();
        let mut r = RobotSpec::from_model(&m, &spec).unwrap();
        r.name = spec.name.clone();
        assert_eq!(r, spec);
        eprintln!("{preset:?}: {spec:?}");
        assert!((spec.com_height - height).abs() < 1e-9, "{preset:?}");
        let straight = spec.straight_leg_height.unwrap();
        let b = spec.kinematic_box;
        assert!(b.lower[2] < height && height < b.upper[2] && b.upper[2] < straight);
        assert!(b.lower[0] < 0.0 && b.upper[0] > 0.0 && b.lower[1] < 0.0 && b.upper[1] > 0.0);
        assert_eq!(spec.leg_reach.len(), 2);
        for r in &spec.leg_reach {
            assert!(r.radius < leg && r.radius > 0.9 * leg, "{r:?}");
        }
    }
}

fn shared_talos() -> Option<PathBuf> {
    crate::shared::shared_dir(
        "robots/example-robot-data/robots/talos_data",
        "robots/talos_reduced.urdf",
    )
}

#[test]
fn robot_spec_from_the_talos_urdf() {
    let Some(dir) = shared_talos() else {
        return;
    };
    let class = RobotSpec::talos();
    let r = RobotSpec::from_urdf_file(
        &dir.join("robots/talos_reduced.urdf"),
        Some(&dir.join("srdf/talos.srdf")),
        &[],
        &class,
    )
    .unwrap();
    eprintln!(
        "TALOS URDF: mass {:.6} kg, CoM height {:.6} m (RobotSpec::talos: {} kg, {} m; relative differences {:.2} %, {:.2} %)",
        r.mass,
        r.com_height,
        class.mass,
        class.com_height,
        100.0 * (r.mass - class.mass).abs() / class.mass,
        100.0 * (r.com_height - class.com_height).abs() / class.com_height
    );
    // Independent reference (../shared/robots/README.md, another rigid-body library): 90.272192 kg, the
    // CoM 0.8765394 m above `left_sole_link` at half_sitting. Mass to 1e-5 kg (the README's digits);
    // the height is the mean over both soles, which differ from the left one by the tilt and
    // offset of the legs: 1 mm.
    assert!((r.mass - 90.272192).abs() < 1e-5, "mass {}", r.mass);
    assert!(
        (r.com_height - 0.8765394).abs() < 1e-3,
        "height {}",
        r.com_height
    );
    // The built-in TALOS class is calibrated to this URDF's half-sitting CoM height (0.8767 m): within
    // 0.1 mm; its mass (93 kg) within 5 % (measured 3.0 %).
    assert!((r.mass - class.mass).abs() < 0.05 * class.mass);
    assert!((r.com_height - class.com_height).abs() < 1e-4);
    // The straight-leg height from this URDF's own legs: the reviewer's figure (another rigid-body
    // library, quoted to the millimetre) is 0.931 m.
    let straight = r.straight_leg_height.unwrap();
    assert!((straight - 0.931).abs() < 1e-3, "straight legs {straight}");
    // The box comes from these legs too (not the class's, scaled): the standing CoM inside it, its top
    // below the straight legs.
    let b = r.kinematic_box;
    assert!(r.com_height < b.upper[2] && r.com_height > b.lower[2] && b.upper[2] < straight);
}

#[test]
fn robot_spec_errors_name_the_file() {
    let missing = PathBuf::from("/nonexistent/robot-xyz.urdf");
    let e = RobotSpec::from_urdf_file(&missing, None, &[], &RobotSpec::talos()).unwrap_err();
    assert!(matches!(e, LocomotionError::Model { .. }), "{e:?}");
    assert!(e.to_string().contains("robot-xyz.urdf"), "{e}");
    let dir = std::env::temp_dir().join(format!("stride-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("broken.urdf");
    std::fs::write(&bad, "<robot name=\"x\"><link name=\"a\">").unwrap();
    let e = RobotSpec::from_urdf_file(&bad, None, &[], &RobotSpec::talos()).unwrap_err();
    assert!(e.to_string().contains("broken.urdf"), "{e}");
    // A well-formed URDF with no feet: the error says which frame is missing.
    let nofeet = dir.join("nofeet.urdf");
    std::fs::write(
        &nofeet,
        r#"<robot name="stick"><link name="base"><inertial><mass value="2"/><origin xyz="0 0 0.5"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"#,
    )
    .unwrap();
    let e = RobotSpec::from_urdf_file(&nofeet, None, &[], &RobotSpec::talos()).unwrap_err();
    assert!(
        e.to_string().contains("nofeet.urdf") && e.to_string().contains("left_foot"),
        "{e}"
    );
    let badsrdf = dir.join("broken.srdf");
    std::fs::write(&badsrdf, "<robot").unwrap();
    let e =
        RobotSpec::from_urdf_file(&nofeet, Some(&badsrdf), &[], &RobotSpec::talos()).unwrap_err();
    assert!(e.to_string().contains("broken.srdf"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn forces_with_occupancy_survives_a_clarabel_breakdown() {
    // Regression: `stride solve walk --control forces` (TALOS-class, shipped mixtures, occupancy on)
    // ended in `QpFailure { NumericalError }` at SQP iteration 4, almost at the optimum: the KKT
    // factorization of the QP broke down with friction cones at their apex. The fallback
    // (`QpSettings::retry_on_failure`: the same QP once more with iterative refinement and static
    // regularization 1e-7) must carry the solve to convergence, and the solution must pass the same
    // must-show checks (tolerances in `assert_solution`). Clarabel no longer breaks down on this QP, so
    // the breakdown is made on purpose (`ocp::fault`, test builds only): the first Clarabel solve ends
    // in `NumericalError`, is retried once, and the retry solves it.
    let sc = Scenario::builtin("walk", None).unwrap();
    let mix = mixtures_from_model(&OccupancyModel::builtin(&sc.robot.name).unwrap());
    let mut on = LocomotionSettings {
        control: ControlKind::Forces,
        ..LocomotionSettings::default()
    };
    on.sqp.qp.backend = ocp::QpBackend::Clarabel;
    assert!(on.occupancy && on.sqp.qp.retry_on_failure);
    let p = ResolvedProblem::new(&sc, &on, Some(&mix)).unwrap();
    // The first QP breaks down; its retry solves it.
    ocp::fault::break_next_clarabel_solves(1);
    let s = solve(&p, None).unwrap();
    eprintln!("walk forces + occupancy: {}", s.sqp.message);
    assert_eq!(
        ocp::fault::pending_clarabel_breakdowns(),
        0,
        "the breakdown was used"
    );
    assert_eq!(s.sqp.qp_retries, 1, "the breakdown is retried once");
    assert!(s.sqp.message.contains("retried"), "{}", s.sqp.message);
    assert_solution("walk forces + occupancy", &p, &s);
    // Without the fallback the same breakdown ends the solve, and says so.
    let mut off = on.clone();
    off.sqp.qp.retry_on_failure = false;
    let p = ResolvedProblem::new(&sc, &off, Some(&mix)).unwrap();
    ocp::fault::break_next_clarabel_solves(1);
    let s = solve(&p, None).unwrap();
    assert_eq!(
        s.sqp.status,
        ocp::SqpStatus::QpFailure {
            qp_status: "NumericalError".into()
        },
        "{}",
        s.sqp.message
    );
    assert_eq!(s.sqp.qp_retries, 0);
}

/// `Checks::compute`, the checker every must-show rests on, sees each kind of violation: each
/// perturbation of a converged walk is reported by the check that owns it, by its size where the size
/// is known in closed form.
#[test]
fn the_checker_reports_each_kind_of_violation() {
    let sc = Scenario::builtin("walk", None).unwrap();
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let (p, s) = run(&sc, &settings(control));
        assert!(s.converged(), "{}", s.sqp.message);
        let base = Checks::compute(&p, &s).unwrap();
        // The clean solution: the tolerances of `assert_solution`.
        assert!(
            base.reintegration < 1e-8 && base.terminal_rest < 1e-8,
            "{base:?}"
        );
        assert!(
            base.cone_violation < 1e-8 && base.box_violation < 1e-8,
            "{base:?}"
        );
        assert_eq!(base.exact_cwc_outside, 0);
        // A single-support phase (one kinematic box) and an interior node of it.
        let k = (0..p.phases.len())
            .find(|&k| p.phases[k].boxes.len() == 1)
            .expect("the walk has single-support phases");
        let i = 2;
        // 1. Broken continuity: the CoM height of one node moved by 1 mm. The interval arriving there
        //    then misses it by exactly that much (the one leaving it may miss by more, through l).
        let mut bad = s.clone();
        bad.sqp.trajectory.phases[k].states[i][2] += 1e-3;
        let c = Checks::compute(&p, &bad).unwrap();
        assert!(c.reintegration >= 1e-3 * (1.0 - 1e-9), "{c:?}");
        // 2. The CoM 10 cm above the corner of its box (along z in the foot frame; on the box's
        //    x and y faces): a box violation of 0.1 m.
        let bx = &p.phases[k].boxes[0];
        let (r, t) = (bx.frame.rotation(), bx.frame.translation());
        let local = [
            bx.bounds.upper[0],
            bx.bounds.upper[1],
            bx.bounds.upper[2] + 0.1,
        ];
        let world: [f64; 3] =
            std::array::from_fn(|a| t[a] + (0..3).map(|b| r[a][b] * local[b]).sum::<f64>());
        let mut bad = s.clone();
        bad.sqp.trajectory.phases[k].states[i][..3].copy_from_slice(&world);
        let c = Checks::compute(&p, &bad).unwrap();
        assert!((c.box_violation - 0.1).abs() < 1e-9, "{c:?}");
        // 3. Terminal rest: 1 cm/s of final CoM velocity.
        let mut bad = s.clone();
        let last = bad.sqp.trajectory.phases.last_mut().unwrap();
        last.states.last_mut().unwrap()[3] += 0.01;
        let c = Checks::compute(&p, &bad).unwrap();
        assert!((c.terminal_rest - 0.01).abs() < 1e-9, "{c:?}");
        // 4. The cones, at one interior node's control (used by that node only).
        let mut bad = s.clone();
        let u = &mut bad.sqp.trajectory.phases[k].controls[i];
        match control {
            ControlKind::Wrench => {
                // A pulling force: outside every friction cone, so outside the exact CWC at that
                // node only, and outside the inner approximation.
                u.copy_from_slice(&[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]);
                let c = Checks::compute(&p, &bad).unwrap();
                assert_eq!(c.exact_cwc_outside, 1, "{c:?}");
                assert!(c.cone_violation > 0.0, "{c:?}");
            }
            ControlKind::Forces => {
                // The first point's force along its surface's first tangent, unit length: no normal
                // force, so the cone (mu f_n, f_t) is violated by |f_t| = 1.
                let pc = &p.phases[k].points[0];
                let t1 = pc.cone.rows[1];
                let norm = t1.iter().map(|v| v * v).sum::<f64>().sqrt();
                for a in 0..3 {
                    u[6 + a] = t1[a] / norm;
                }
                let c = Checks::compute(&p, &bad).unwrap();
                assert!((c.cone_violation - 1.0).abs() < 1e-9, "{c:?}");
                // The applied force changed but not the wrench part tied to it: the re-integration,
                // which uses the point forces, sees the broken linking rows.
                assert!(c.reintegration > 1e-3, "{c:?}");
            }
        }
    }
}

/// The default plan of a bundled scenario on its own robot class, with the class's shipped
/// (stance-conditioned) mixtures: the problem, the solution and the per-node posture report.
fn default_plan(name: &str) -> (ResolvedProblem, LocomotionSolution, posture::PostureReport) {
    let sc = Scenario::builtin(name, None).unwrap();
    let mix = mixtures_from_model(&OccupancyModel::builtin(&sc.robot.name).unwrap());
    let p = ResolvedProblem::new(&sc, &LocomotionSettings::default(), Some(&mix)).unwrap();
    let s = solve(&p, None).unwrap();
    assert_solution(name, &p, &s);
    let preset: HumanoidPreset = sc.robot.name.parse().unwrap();
    let model = RobotModel::builtin(preset).unwrap();
    let r = posture_report(&model, &p, &s, &PostureSettings::default()).unwrap();
    let mut text = Vec::new();
    r.write_text(name, &mut text).unwrap();
    eprintln!("{}", String::from_utf8(text).unwrap());
    (p, s, r)
}

#[test]
fn default_plans_on_flat_ground_are_followable() {
    // The must-show of the plans issue on the flat-ground scenarios, with every default: a posture
    // (per-node IK) at every node, no CoM above the straight-leg height, knees neither stretched nor
    // folded (within the 25-110° the kinematic guards accept), and on `walk` the CoM within 3 cm of
    // the half-sitting height over the stance soles (measured: within 1 mm, see the README).
    // `long-steps` (thesis Exp. 1, a 0.9 m stride for a 1.54 m robot) needs its crouching gait: the
    // front foot is out of reach of a standing hip when a double support starts.
    for name in ["walk", "long-steps"] {
        let (p, _, r) = default_plan(name);
        assert!(r.reachable_everywhere(), "{name}: {r:?}");
        let straight = p.robot.straight_leg_height.unwrap();
        assert!(r.com_height[1] < straight, "{name}: {r:?}");
        assert!(
            r.knee_flexion[0] > 15f64.to_radians() && r.knee_flexion[1] < 110f64.to_radians(),
            "{name}: {r:?}"
        );
        if name == "walk" {
            let hs = p.robot.com_height;
            let dev = (hs - r.com_height[0]).max(r.com_height[1] - hs);
            assert!(dev < 0.03, "walk: {dev} m from half-sitting ({r:?})");
        }
    }
}

#[test]
fn an_over_stretched_plan_fails_the_checks() {
    // Without the occupancy term, the nominal height and the kinematic guards, minimizing ||c''||²
    // lifts the walk's CoM far above the legs' reach (the plans issue measured 1.26 m on the TALOS
    // class). Both checks must say so: the per-node IK finds no posture at some nodes, and the CoM
    // leaves the stance-conditioned mixtures' 95 % regions (whose mass ends near the straight-leg
    // height).
    let sc = Scenario::builtin("walk", None).unwrap();
    let loose = LocomotionSettings {
        occupancy: false,
        w_height: 0.0,
        kinematic_box: false,
        ..LocomotionSettings::default()
    };
    let (p, s) = run(&sc, &loose);
    assert!(s.converged(), "{}", s.sqp.message);
    let model = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
    let r = posture_report(&model, &p, &s, &PostureSettings::default()).unwrap();
    let mix = mixtures_from_model(&OccupancyModel::builtin("talos").unwrap());
    let region = occupancy_report(&p, &s, &mix, &RegionSettings::default()).unwrap();
    let mut text = Vec::new();
    r.write_text("no guards", &mut text).unwrap();
    region.write_text("no guards", &mut text).unwrap();
    eprintln!("{}", String::from_utf8(text).unwrap());
    let straight = p.robot.straight_leg_height.unwrap();
    assert!(r.com_height[1] > straight + 0.05, "{r:?}");
    assert!(!r.reachable_everywhere(), "{r:?}");
    assert!(!region.inside_everywhere, "{region:?}");
    // The default plan of the same walk passes both.
    let (pd, sd, rd) = default_plan("walk");
    assert!(rd.reachable_everywhere());
    let rg = occupancy_report(&pd, &sd, &mix, &RegionSettings::default()).unwrap();
    assert!(rg.inside_everywhere, "{rg:?}");
}

/// The kinematic boxes of the stance feet add no row another box implies (two feet side by side share
/// the forward and vertical rows): no duplicate is reported when the OCP is built, and the rows kept
/// describe the same set as all of them, checked at CoM points around and inside every phase's boxes.
#[test]
fn kinematic_boxes_add_no_duplicated_rows() {
    for name in ["walk", "stairs-10cm", "stairs-handrail-15cm"] {
        let sc = Scenario::builtin(name, None).unwrap();
        let p = ResolvedProblem::new(&sc, &settings(ControlKind::Wrench), None).unwrap();
        let problem = p.build().unwrap();
        let repeats: Vec<&String> = problem
            .notes()
            .iter()
            .filter(|n| n.contains("'box "))
            .collect();
        assert!(repeats.is_empty(), "{name}: {repeats:?}");
        let mut fewer = false;
        for ph in &p.phases {
            let kept = box_rows(&ph.boxes);
            fewer |= kept.iter().map(Vec::len).sum::<usize>() < 6 * ph.boxes.len();
            let all: Vec<([f64; 3], f64)> = ph.boxes.iter().flat_map(|b| b.rows()).collect();
            let holds = |rows: &[([f64; 3], f64)], c: &[f64; 3]| {
                rows.iter()
                    .all(|(a, b)| a[0] * c[0] + a[1] * c[1] + a[2] * c[2] + b >= 0.0)
            };
            let kept: Vec<([f64; 3], f64)> = kept.into_iter().flatten().collect();
            // A grid around the feet's mean position, 2 cm apart, wide enough to leave every box.
            let n = ph.boxes.len().max(1) as f64;
            let mid: Vec<f64> = (0..3)
                .map(|i| {
                    ph.boxes
                        .iter()
                        .map(|b| b.frame.translation()[i])
                        .sum::<f64>()
                        / n
                })
                .collect();
            let mut inside = 0;
            for ix in -30..=30 {
                for iy in -30..=30 {
                    for iz in 0..=60 {
                        let c = [
                            mid[0] + 0.02 * ix as f64,
                            mid[1] + 0.02 * iy as f64,
                            mid[2] + 0.02 * iz as f64,
                        ];
                        let (a, k) = (holds(&all, &c), holds(&kept, &c));
                        assert_eq!(a, k, "{name} phase {}: CoM {c:?}", ph.name);
                        inside += usize::from(a);
                    }
                }
            }
            assert!(
                ph.boxes.is_empty() || inside > 0,
                "{name} phase {}: the grid misses the boxes",
                ph.name
            );
        }
        assert!(
            fewer,
            "{name}: a double support shares rows between the feet"
        );
    }
}
