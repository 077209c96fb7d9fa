//! Receding-horizon control with real-time iterations (`stride mpc`): balance under the push, plan
//! tracking without a push, a push far too large reported as balance lost, typed errors for bad settings.
//!
//! A two-step walk (4.8 s) and a 1 s window keep each closed loop short in the dev profile; `stride mpc
//! --scenario walk --horizon 2.5` runs the full-size case.
use stride::robotics::centroidal::ControlKind;
use stride::robotics::contact::{Foot, SupportDurations, WalkParams};
use stride::robotics::locomotion::mpc::{Mpc, MpcReport, MpcSettings, Push};
use stride::robotics::locomotion::{LocomotionError, RobotSpec, Scenario};

/// TALOS-class robot, two 0.25 m steps: DS 1.0 s, SS 1.2 s, DS 0.4 s, SS 1.2 s, DS 1.0 s.
fn short_walk() -> Scenario {
    let robot = RobotSpec::talos();
    let sequence = WalkParams {
        stride: 0.5,
        steps: 2,
        foot_spacing: 0.19,
        first_foot: Foot::Right,
        close_last_step: true,
        foot: robot.foot,
        mu: 0.7,
        durations: SupportDurations::default(),
    }
    .build()
    .unwrap();
    Scenario {
        name: "short-walk".into(),
        robot,
        sequence,
        intervals_per_second: 10.0,
        substeps: 4,
        initial_com: None,
        final_com: None,
        whole_body: Default::default(),
    }
}

fn settings(push: Option<Push>) -> MpcSettings {
    MpcSettings {
        horizon: 1.0,
        push,
        ..MpcSettings::default()
    }
}

fn print(tag: &str, r: &MpcReport) {
    eprintln!(
        "{tag}: {} steps, median {:.2} ms, worst {:.2} ms, plan deviation {:.4} m, kept {}",
        r.step_times.len(),
        r.median_step_time * 1e3,
        r.worst_step_time * 1e3,
        r.max_plan_deviation,
        r.balance.kept
    );
    for c in &r.balance.criteria {
        eprintln!("  {} = {:.3e} (limit {:.1e})", c.name, c.value, c.limit);
    }
}

#[test]
fn push_and_no_push() {
    let sc = short_walk();
    // The push (100 N along +y for 0.1 s), at t = 2 s: during the first single support.
    let push = Push::lateral(100.0, 2.0, 0.1);
    let mut mpc = Mpc::new(&sc, &settings(Some(push)), None).unwrap();
    assert_eq!(mpc.window_intervals(), 10);
    let pushed = mpc.run().unwrap();
    print("push 100 N", &pushed);
    // Every criterion holds (QP solved at every step, every applied wrench in the exact CWC, CoM in the
    // stance boxes to 1 mm, final rest within 1 cm, 1 cm/s, 0.01 m²/s, no fall).
    assert!(pushed.balance.kept, "{:?}", pushed.balance);
    assert!(pushed.balance.criteria.iter().all(|c| c.ok));
    // Duration plus 1 s of rest, one step per 0.1 s control period.
    assert_eq!(pushed.step_times.len(), 58);
    assert!(pushed.fell_at.is_none());
    // The push reached the plant: the samples in [2, 2.1) carry it.
    let during: Vec<_> = pushed
        .trajectory
        .iter()
        .filter(|s| s.push[1] != 0.0)
        .collect();
    assert_eq!(during.len(), 1);
    assert!((during[0].t - 2.0).abs() < 1e-9 && during[0].push[1] == 100.0);

    mpc.set_push(None);
    let free = mpc.run().unwrap();
    print("no push", &free);
    assert!(free.balance.kept, "{:?}", free.balance);
    // Without a disturbance the closed loop follows the open-loop optimal plan. It is not exactly the
    // plan: the window's cost trades the effort terms against the tracking terms (w_c = 1e4, w_v = w_l =
    // 1e3), and the window is 1 s instead of the whole motion. 2 mm bounds that trade-off (measured
    // 0.6-0.7 mm on walk and long-steps, 0.23 mm on the 24 s step-to stairs-10cm, with the 2.5 s
    // window); the push must move the CoM measurably farther.
    assert!(
        free.max_plan_deviation < 2e-3,
        "deviation {}",
        free.max_plan_deviation
    );
    assert!(
        pushed.max_plan_deviation > free.max_plan_deviation + 2e-3,
        "push effect {} vs {}",
        pushed.max_plan_deviation,
        free.max_plan_deviation
    );
    // The controller sees the push only at the next step: over [2, 2.1) both runs apply the same wrench
    // (same history up to t = 2), so at t = 2.1 the lateral velocities differ by exactly the impulse over
    // the mass, F T / m = 100 * 0.1 / 93 m/s (a constant acceleration: RK4 is exact; 1e-9 for rounding).
    let vy = |r: &MpcReport| {
        r.trajectory
            .iter()
            .find(|s| (s.t - 2.1).abs() < 1e-9)
            .unwrap()
            .x[4]
    };
    let dv = vy(&pushed) - vy(&free);
    assert!((dv - 100.0 * 0.1 / 93.0).abs() < 1e-9, "dv {dv}");

    // A push far too large: 5000 N for 0.1 s (5.4 m/s) is reported as balance lost, with the loop stopping
    // once the CoM is 1 m from the plan.
    mpc.set_push(Some(Push::lateral(5000.0, 2.0, 0.1)));
    let lost = mpc.run().unwrap();
    print("push 5000 N", &lost);
    assert!(!lost.balance.kept);
    // The impulse gives 5000 * 0.1 / 93 = 5.4 m/s sideways. While the push lasts the CoM moves under
    // 0.3 m (at most (5000 / 93 + 0.7 g) * 0.1² / 2), so no fall before t = 2.1 s. Friction (mu = 0.7,
    // body weight) decelerates it by at most 6.9 m/s²: 1 m from the plan within another 0.22 s, plus
    // one control period to see it: fallen by t = 2.45 s.
    let fell = lost.fell_at.expect("fell");
    assert!(fell > 2.1 - 1e-9 && fell <= 2.45 + 1e-9, "fell at {fell}");
    let value = |name: &str| {
        let c = lost
            .balance
            .criteria
            .iter()
            .find(|c| c.name.starts_with(name))
            .unwrap_or_else(|| panic!("criterion {name}"));
        assert!(!c.ok, "{name} = {} must fail", c.value);
        c.value
    };
    assert_eq!(value("fell"), 1.0);
    // The loop stopped with the CoM over 1 m from a plan that stays inside boxes under 0.7 m wide
    // sideways: more than 0.3 m outside them.
    assert!(value("kinematic-box") > 0.3);
    // The plan's CoM stays within 0.6 m of the final CoM (a 0.5 m walk and the sway), so by the
    // triangle inequality the CoM ends more than 0.4 m from it.
    assert!(value("final CoM distance") > 0.4);
    // Stopping 5.4 m/s within 1 m takes 14.5 m/s², twice what friction gives: still over 1 m/s.
    assert!(value("final CoM speed") > 1.0);
    // The run ends at the fall, not at a blow-up of the plant.
    assert!(lost.final_state.iter().all(|v| v.is_finite()));
}

#[test]
fn bad_settings_are_typed_errors() {
    let sc = short_walk();
    let bad = |s: MpcSettings, field: &str| match Mpc::new(&sc, &s, None) {
        Err(LocomotionError::InvalidSetting { field: f, .. }) => assert_eq!(f, field),
        other => panic!("expected InvalidSetting({field}), got {other:?}"),
    };
    bad(
        MpcSettings {
            horizon: 0.0,
            ..MpcSettings::default()
        },
        "horizon",
    );
    let mut s = MpcSettings::default();
    s.plan.control = ControlKind::Forces;
    bad(s, "plan.control");
    bad(
        MpcSettings {
            push: Some(Push::lateral(f64::NAN, 2.0, 0.1)),
            ..MpcSettings::default()
        },
        "push.force",
    );
    bad(
        MpcSettings {
            w_position: -1.0,
            ..MpcSettings::default()
        },
        "w_position",
    );
}

#[test]
fn window_box_keeps_the_com_in_the_boxes() {
    // On `long-steps` the plan touches its kinematic boxes, so the closed loop without the window box
    // passes them by part of its tracking error (0.64 mm measured). With the boxes enforced in the window, the measured CoM is the
    // predicted node-1 CoM up to the model mismatch (window RK4 with 1 step per 0.1 s against the plant's
    // 20, the QP's 1e-5 tolerance): the violation must drop below 1e-5 m.
    let sc = Scenario::builtin("long-steps", None).unwrap();
    let box_violation = |r: &MpcReport| {
        r.balance
            .criteria
            .iter()
            .find(|c| c.name.starts_with("kinematic-box"))
            .unwrap()
            .value
    };
    let mut mpc = Mpc::new(&sc, &settings(None), None).unwrap();
    let free = mpc.run().unwrap();
    print("long-steps, no window box", &free);
    let s = MpcSettings {
        kinematic_box: true,
        ..settings(None)
    };
    let boxed = Mpc::new(&sc, &s, None).unwrap().run().unwrap();
    print("long-steps, window box", &boxed);
    assert!(boxed.balance.kept);
    assert!(
        box_violation(&free) > 1e-5,
        "the test needs an active box: {}",
        box_violation(&free)
    );
    assert!(
        box_violation(&boxed) < 1e-5,
        "box violation {}",
        box_violation(&boxed)
    );
}
