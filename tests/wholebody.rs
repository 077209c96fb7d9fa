//! Whole-body motion from the centroidal plan (issue 21): the plan between nodes, the kinematic
//! derivatives the tasks use, the manifold integration, the swing trajectories, the must-shows on the
//! four bundled scenarios (built-in TALOS class and the TALOS URDF of `../shared`), the replay, and the
//! report of plans the kinematics cannot follow.
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use stride::robotics::centroidal::{G0, WrenchDynamics};
use stride::robotics::collision::{CollisionModel, CollisionSettings};
use stride::robotics::contact::{ContactSequence, StairsParams, WalkParams};
use stride::robotics::kinematics::{
    ReferenceFrame, centroidal_momentum, centroidal_momentum_motion, com_motion,
    forward_kinematics, frame_motion, frame_placement, integrate_exponential, update_com_jacobian,
    update_frame_jacobian, update_velocities,
};
use stride::robotics::locomotion::{
    LocomotionSettings, LocomotionSolution, ResolvedProblem, RobotSpec, Scenario,
    mixtures_from_model, solve,
};
use stride::robotics::model::{
    HumanoidPreset, PackageResolver, RobotData, RobotModel, RootJoint, Srdf,
};
use stride::robotics::occupancy::OccupancyModel;
use stride::robotics::wholebody::report::{replay, self_collision};
use stride::robotics::wholebody::swing::build_trajectories;
use stride::robotics::wholebody::{
    CentroidalPlan, EffectorTrajectory, PlanInterval, SwingSettings, SwingWaypoints, Waypoint,
    WholeBody, WholeBodyError, WholeBodyInput, WholeBodyMotion, WholeBodySettings,
};

/// `../shared/robots` when the TALOS files are there (a printed skip otherwise, a failure when CI
/// requires them: `crate::shared`).
fn shared_robots() -> Option<PathBuf> {
    crate::shared::shared_dir(
        "robots",
        "example-robot-data/robots/talos_data/robots/talos_reduced.urdf",
    )
}

/// TALOS from `../shared` (`talos_reduced.urdf` + `talos.srdf`), or `None` with a printed reason.
fn talos_urdf() -> Option<RobotModel> {
    let root = shared_robots()?;
    let dir = root.join("example-robot-data/robots/talos_data");
    let mut m = RobotModel::from_urdf_file(
        dir.join("robots/talos_reduced.urdf"),
        &PackageResolver::new([root.clone()]),
        RootJoint::FreeFlyer,
    )
    .expect("TALOS URDF");
    m.apply_srdf(&Srdf::from_file(dir.join("srdf/talos.srdf")).expect("SRDF"))
        .expect("apply SRDF");
    Some(m)
}

fn talos_builtin() -> RobotModel {
    RobotModel::builtin(HumanoidPreset::Talos).expect("built-in talos")
}

/// Which robot a plan is for.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Robot {
    /// The built-in TALOS class with its shipped occupancy mixtures (what `stride solve --robot
    /// talos` uses).
    Builtin,
    /// The TALOS URDF (no mixtures: `stride solve --urdf` solves without the occupancy term).
    Urdf,
}

type Plan = Arc<(ResolvedProblem, LocomotionSolution)>;

/// The solved plans by scenario and robot, each solved once (concurrent tests wait on its cell).
type PlanCache = Mutex<BTreeMap<(String, Robot), Arc<OnceLock<Plan>>>>;

/// The OCP of a bundled scenario on a TALOS robot with `stride solve`'s defaults, solved once per
/// test binary (several tests share it).
fn plan(name: &str, robot: Robot) -> Option<Plan> {
    static CACHE: OnceLock<PlanCache> = OnceLock::new();
    let model = match robot {
        Robot::Builtin => None,
        Robot::Urdf => Some(talos_urdf()?),
    };
    let cell = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .entry((name.to_string(), robot))
        .or_default()
        .clone();
    Some(
        cell.get_or_init(|| {
            let spec = match &model {
                None => RobotSpec::talos(),
                Some(m) => RobotSpec::from_model(m, &RobotSpec::talos()).expect("spec"),
            };
            let sc = Scenario::builtin(name, Some(spec)).expect("scenario");
            let mixtures = match robot {
                Robot::Builtin => Some(mixtures_from_model(
                    &OccupancyModel::builtin("talos").expect("shipped mixtures"),
                )),
                Robot::Urdf => None,
            };
            let settings = LocomotionSettings {
                occupancy: mixtures.is_some(),
                ..LocomotionSettings::default()
            };
            let p = ResolvedProblem::new(&sc, &settings, mixtures.as_ref()).expect("problem");
            let s = solve(&p, None).expect("solve");
            assert!(
                s.converged(),
                "{name}: {:?} {}",
                s.sqp.status,
                s.sqp.message
            );
            Arc::new((p, s))
        })
        .clone(),
    )
}

/// The centroidal plan of a bundled scenario's solution ([`plan`]).
fn centroidal_plan(name: &str, robot: Robot) -> Option<CentroidalPlan> {
    let p = plan(name, robot)?;
    Some(CentroidalPlan::from_solution(&p.0, &p.1).expect("plan"))
}

fn model_of(robot: Robot) -> Option<RobotModel> {
    match robot {
        Robot::Builtin => Some(talos_builtin()),
        Robot::Urdf => talos_urdf(),
    }
}

/// The whole-body motion of a bundled scenario with the default settings, self-collision checked at
/// every `stride`-th sample.
fn motion(name: &str, robot: Robot, stride: usize) -> Option<(RobotModel, WholeBodyMotion)> {
    let model = model_of(robot)?;
    let plan = centroidal_plan(name, robot)?;
    let mut wb = WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).expect("setup");
    let mut m = wb.run().expect("run");
    if stride > 0 {
        let cm = CollisionModel::new(wb.model(), &CollisionSettings::default()).expect("collision");
        m.report.self_collision = Some(self_collision(wb.model(), &cm, &m, stride).expect("check"));
    }
    Some((wb.model().clone(), m))
}

#[test]
fn plan_follows_the_ocp_dynamics_between_nodes() {
    // Between nodes the plan is the OCP's own RK4 under the interval's constant wrench: against
    // `ocp::integrators::rk4::simulate` of eq. 4.5 at fractions of every 7th interval (1e-10: RK4 is
    // exact on these polynomial dynamics, so only rounding differs), and each interval's end meets
    // the next node to the SQP's continuity tolerance (1e-6, the locomotion tests' bar).
    let plan = centroidal_plan("walk", Robot::Builtin).expect("plan");
    assert!((plan.duration() - 11.2).abs() < 1e-9);
    let mut worst_gap = 0.0_f64;
    for (i, iv) in plan.intervals.iter().enumerate() {
        let end = plan.sample(iv.start + iv.duration - 1e-12);
        if let Some(next) = plan.intervals.get(i + 1) {
            for j in 0..3 {
                worst_gap = worst_gap.max((end.com[j] - next.state[j]).abs());
                worst_gap = worst_gap.max((end.com_velocity[j] - next.state[3 + j]).abs());
                worst_gap = worst_gap.max((end.angular_momentum[j] - next.state[6 + j]).abs());
            }
        }
        if i % 7 != 0 {
            continue;
        }
        for frac in [0.13, 0.5, 0.91] {
            let s = frac * iv.duration;
            let x = stride::ocp::integrators::rk4::simulate(
                &WrenchDynamics,
                &iv.state,
                &iv.wrench,
                &[],
                s,
                3,
            );
            let got = plan.sample(iv.start + s);
            for j in 0..3 {
                assert!((got.com[j] - x[j]).abs() < 1e-10);
                assert!((got.com_velocity[j] - x[3 + j]).abs() < 1e-10);
                assert!((got.angular_momentum[j] - x[6 + j]).abs() < 1e-10);
            }
            // The acceleration is eq. 4.5's: |g| f + g.
            assert!((got.com_acceleration[2] - (G0 * iv.wrench[2] - G0)).abs() < 1e-12);
        }
    }
    eprintln!("walk plan: largest node gap {worst_gap:.2e}");
    assert!(worst_gap < 1e-6, "node gap {worst_gap}");
    // Not a linear interpolation: mid-interval CoM differs from the nodes' mean where it accelerates.
    let iv = plan.intervals[plan.intervals.len() / 2];
    let mid = plan.sample(iv.start + 0.5 * iv.duration).com;
    let quad = 0.125 * (G0 * iv.wrench[0]) * iv.duration * iv.duration;
    let lin = iv.state[0] + 0.5 * iv.duration * iv.state[3];
    assert!((mid[0] - lin - quad).abs() < 1e-12);
}

/// `q ⊕ (v t + a t²/2)` for a random-ish `(q, v, a)` near half-sitting.
fn curve(m: &RobotModel, seed: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut q = m.reference_configuration("half_sitting").unwrap().to_vec();
    let v: Vec<f64> = (0..m.nv)
        .map(|i| 0.8 * (seed + 1.7 * i as f64).sin())
        .collect();
    let a: Vec<f64> = (0..m.nv)
        .map(|i| 2.0 * (seed * 0.3 + 0.9 * i as f64).cos())
        .collect();
    let d: Vec<f64> = (0..m.nv).map(|i| 0.1 * (seed + i as f64).cos()).collect();
    let q0 = q.clone();
    integrate_exponential(m, &q0, &d, &mut q).unwrap();
    (q, v, a)
}

fn at(m: &RobotModel, q: &[f64], v: &[f64], a: &[f64], t: f64) -> Vec<f64> {
    let d: Vec<f64> = (0..m.nv).map(|i| v[i] * t + 0.5 * a[i] * t * t).collect();
    let mut out = q.to_vec();
    integrate_exponential(m, q, &d, &mut out).unwrap();
    out
}

#[test]
fn bias_accelerations_match_finite_differences() {
    // Along q(t) = q ⊕ (v t + a t²/2) the classical acceleration of a frame, the CoM acceleration
    // and the centroidal momentum rate at t = 0 are J a + J̇ v: the analytic `J a + bias` against
    // central second differences of the position (h = 1e-4 s: truncation ~h² |x''''| ~1e-7,
    // rounding ~1e-16/h² ~1e-8) and first differences of the momentum (h = 1e-5: 1e-8); tolerance
    // 1e-5 relative to the quantity's size (accelerations of O(10) here). On the built-in TALOS and
    // the URDF when present (free-flyer with rotation: the base's own twist is exercised).
    let mut models = vec![talos_builtin()];
    models.extend(talos_urdf());
    for mut m in models {
        m.add_standard_frame_aliases();
        let mut d = RobotData::new(&m);
        for seed in [0.3, 1.9] {
            let (q, v, a) = curve(&m, seed);
            forward_kinematics(&m, &mut d, &q).unwrap();
            update_velocities(&m, &mut d, &v).unwrap();
            for name in ["left_foot", "right_hand"] {
                let f = m.frame_id(name).unwrap();
                let mo = frame_motion(&m, &d, f).unwrap();
                update_frame_jacobian(&m, &mut d, f, ReferenceFrame::WorldAligned).unwrap();
                let j = d.frame_jacobian.clone();
                let h = 1e-4;
                let pos = |t: f64| {
                    let mut dd = RobotData::new(&m);
                    forward_kinematics(&m, &mut dd, &at(&m, &q, &v, &a, t)).unwrap();
                    frame_placement(&m, &dd, f).translation
                };
                let (p0, pp, pm) = (pos(0.0), pos(h), pos(-h));
                for r in 0..3 {
                    let fd = (pp[r] - 2.0 * p0[r] + pm[r]) / (h * h);
                    let ja: f64 = (0..m.nv).map(|c| j[(r, c)] * a[c]).sum();
                    let an = ja + mo.bias_acceleration[r];
                    assert!(
                        (an - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{} {name} acc[{r}]: {an} vs {fd}",
                        m.name
                    );
                    // The velocity too: J v against the first difference.
                    let fv = (pp[r] - pm[r]) / (2.0 * h);
                    let jv: f64 = (0..m.nv).map(|c| j[(r, c)] * v[c]).sum();
                    assert!((mo.velocity[r] - jv).abs() < 1e-12 * (1.0 + jv.abs()));
                    assert!((jv - fv).abs() < 1e-5 * (1.0 + fv.abs()));
                }
            }
            // CoM.
            let (vc, ac) = com_motion(&m, &d);
            update_com_jacobian(&m, &mut d);
            let jc = d.com_jacobian.clone();
            let com = |t: f64| {
                let mut dd = RobotData::new(&m);
                stride::robotics::kinematics::center_of_mass(&m, &mut dd, &at(&m, &q, &v, &a, t))
                    .unwrap()
            };
            let h = 1e-4;
            let (c0, cp, cm) = (com(0.0), com(h), com(-h));
            for r in 0..3 {
                let fd = (cp[r] - 2.0 * c0[r] + cm[r]) / (h * h);
                let an: f64 = (0..m.nv).map(|c| jc[(r, c)] * a[c]).sum::<f64>() + ac[r];
                assert!(
                    (an - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                    "com acc[{r}]: {an} vs {fd}"
                );
                let jv: f64 = (0..m.nv).map(|c| jc[(r, c)] * v[c]).sum();
                assert!((vc[r] - jv).abs() < 1e-12 * (1.0 + jv.abs()));
            }
            // Centroidal momentum: h = A_g v, and d/dt h = A_g a + Ȧ_g v along v + a t.
            let (hm, hb) = centroidal_momentum_motion(&m, &d);
            let h_at = |t: f64| {
                let mut dd = RobotData::new(&m);
                let vt: Vec<f64> = (0..m.nv).map(|i| v[i] + a[i] * t).collect();
                centroidal_momentum(&m, &mut dd, &at(&m, &q, &v, &a, t), &vt).unwrap()
            };
            let hq = centroidal_momentum(&m, &mut d, &q, &v).unwrap();
            let ag = d.ag.clone();
            let eps = 1e-5;
            let (hp, hn) = (h_at(eps), h_at(-eps));
            for r in 0..6 {
                assert!(
                    (hm[r] - hq[r]).abs() < 1e-10 * (1.0 + hq[r].abs()),
                    "h[{r}]"
                );
                let fd = (hp[r] - hn[r]) / (2.0 * eps);
                let an: f64 = (0..m.nv).map(|c| ag[(r, c)] * a[c]).sum::<f64>() + hb[r];
                assert!(
                    (an - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{} hdot[{r}]: {an} vs {fd}",
                    m.name
                );
            }
        }
    }
}

#[test]
fn exponential_integration_is_exact_for_constant_twists() {
    // A constant base twist held 1 s: 200 steps of q ⊕ ξ/200 land where one step q ⊕ ξ does
    // (the exponential's group property, 1e-12), and that is the closed-form screw motion: a twist
    // (v, w) with v ⊥ w turns about an axis through p + R (w x v)/|w|² (here a circle of radius
    // |v|/|w| = 0.5 m in the horizontal plane). The quaternion stays unit (1e-15).
    let m = talos_builtin();
    let mut q = m.reference_configuration("half_sitting").unwrap().to_vec();
    let q_start = q.clone();
    let mut xi = vec![0.0; m.nv];
    xi[0] = 0.5; // forward
    xi[5] = 1.0; // yaw rate: a quarter turn and a bit in 1 s
    let n = 200;
    let small: Vec<f64> = xi.iter().map(|x| x / n as f64).collect();
    let mut next = q.clone();
    for _ in 0..n {
        integrate_exponential(&m, &q, &small, &mut next).unwrap();
        std::mem::swap(&mut q, &mut next);
    }
    let mut once = q_start.clone();
    integrate_exponential(&m, &q_start, &xi, &mut once).unwrap();
    for i in 0..m.nq {
        assert!(
            (q[i] - once[i]).abs() < 1e-12,
            "q[{i}]: {} vs {}",
            q[i],
            once[i]
        );
    }
    // Circle of radius 0.5 about (x0, y0 + 0.5): after 1 rad the base is at (0.5 sin 1, 0.5 (1 - cos 1)).
    assert!((q[0] - q_start[0] - 0.5 * 1f64.sin()).abs() < 1e-12);
    assert!((q[1] - q_start[1] - 0.5 * (1.0 - 1f64.cos())).abs() < 1e-12);
    assert!((q[2] - q_start[2]).abs() < 1e-15);
    let norm: f64 = q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-15);
    // Yaw of 1 rad: quaternion (0, 0, sin 0.5, cos 0.5).
    assert!((q[5] - 0.5f64.sin()).abs() < 1e-12 && (q[6] - 0.5f64.cos()).abs() < 1e-12);
}

/// The start time of each phase of `seq`, then its end.
fn phase_times(seq: &ContactSequence) -> Vec<f64> {
    let mut times = vec![0.0];
    for p in &seq.phases {
        times.push(times.last().unwrap() + p.duration);
    }
    times
}

/// The end-effector trajectories of `plan`'s contacts with the default swing settings and `waypoints`.
fn trajectories(
    plan: &CentroidalPlan,
    waypoints: &[SwingWaypoints],
) -> Result<Vec<EffectorTrajectory>, WholeBodyError> {
    build_trajectories(
        &plan.contacts,
        &plan.phase_times,
        &SwingSettings::default(),
        waypoints,
        &BTreeMap::new(),
    )
}

fn walk_sequence_plan(stride_len: f64) -> CentroidalPlan {
    // A hand-made plan on a generated walk: the CoM held still above the first feet (zero wrench
    // but gravity compensation), enough for trajectory and reporting tests that need no OCP.
    let seq = WalkParams {
        stride: stride_len,
        steps: 2,
        ..WalkParams::default()
    }
    .build()
    .unwrap();
    let times = phase_times(&seq);
    let total = *times.last().unwrap();
    let c = [0.0, 0.0, 0.841];
    let n = (total / 0.1).round() as usize;
    let intervals = (0..n)
        .map(|i| {
            let mut state = [0.0; 9];
            state[..3].copy_from_slice(&c);
            PlanInterval {
                start: i as f64 * 0.1,
                duration: 0.1,
                state,
                // Pure gravity compensation with the torque of the weight about the origin: c x f.
                wrench: [0.0, 0.0, 1.0, c[1], -c[0], 0.0],
            }
        })
        .collect();
    CentroidalPlan {
        mass: 93.0,
        intervals,
        contacts: seq,
        phase_times: times,
    }
}

#[test]
fn swings_start_and_end_at_rest_and_turn_on_so3() {
    // Every swing of a generated walk: at take-off and landing the reference is the contact's
    // placement with zero velocity and acceleration (exactly: the quintic's derivatives vanish), the
    // velocity is the derivative of the position (central differences, h = 1e-6 s, 1e-6) and the
    // acceleration that of the velocity. A swing that also turns (yaw 0.6 rad) passes the geodesic
    // midpoint on SO(3) halfway through its horizontal motion.
    let mut plan = walk_sequence_plan(0.5);
    // Turn the second landing of the right foot by 0.6 rad of yaw.
    let yaw = 0.6_f64;
    let (s, c) = yaw.sin_cos();
    for ph in plan.contacts.phases.iter_mut().skip(2) {
        for ct in ph
            .contacts
            .iter_mut()
            .filter(|c| c.effector == "right_foot")
        {
            ct.placement.rotation = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        }
    }
    let trajs = trajectories(&plan, &[]).unwrap();
    let mut swings = 0;
    for tr in &trajs {
        for (t0, t1) in tr.swings() {
            swings += 1;
            for t in [t0, t1] {
                let r = tr.reference(t).unwrap();
                assert!(
                    r.velocity.iter().all(|v| v.abs() < 1e-12),
                    "{t}: {:?}",
                    r.velocity
                );
                assert!(r.acceleration.iter().all(|v| v.abs() < 1e-12));
            }
            let before = tr.reference(t0 - 1e-9).unwrap();
            let start = tr.reference(t0 + 1e-9).unwrap();
            assert!(before.contact && !start.contact);
            for k in 0..3 {
                assert!(
                    (before.placement.translation[k] - start.placement.translation[k]).abs() < 1e-9
                );
            }
            let h = 1e-6;
            for frac in [0.1, 0.35, 0.5, 0.77] {
                let t = t0 + frac * (t1 - t0);
                let (r, rp, rm) = (
                    tr.reference(t).unwrap(),
                    tr.reference(t + h).unwrap(),
                    tr.reference(t - h).unwrap(),
                );
                for k in 0..3 {
                    let fv =
                        (rp.placement.translation[k] - rm.placement.translation[k]) / (2.0 * h);
                    assert!(
                        (r.velocity[k] - fv).abs() < 1e-6 * (1.0 + fv.abs()),
                        "v[{k}]"
                    );
                    let fa = (rp.velocity[k] - rm.velocity[k]) / (2.0 * h);
                    assert!(
                        (r.acceleration[k] - fa).abs() < 1e-5 * (1.0 + fa.abs()),
                        "a[{k}]"
                    );
                    let fw = (rp.velocity[3 + k] - rm.velocity[3 + k]) / (2.0 * h);
                    assert!((r.acceleration[3 + k] - fw).abs() < 1e-5 * (1.0 + fw.abs()));
                }
            }
        }
    }
    assert_eq!(swings, 2);
    // The turning swing: the right foot's.
    let right = trajs.iter().find(|t| t.effector == "right_foot").unwrap();
    let (t0, t1) = right.swings()[0];
    // Halfway through the horizontal motion (symmetric window), the yaw is half the turn.
    let mid = right.reference(0.5 * (t0 + t1)).unwrap();
    let r = mid.placement.rotation;
    assert!((r[1][0].atan2(r[0][0]) - 0.3).abs() < 1e-9);
    assert!((r[2][2] - 1.0).abs() < 1e-12, "stays level");
    // Turning about world z only, at its fastest halfway.
    assert!(mid.velocity[3].abs() < 1e-12 && mid.velocity[4].abs() < 1e-12);
    assert!(mid.velocity[5] > 0.0);
}

#[test]
fn stair_swings_clear_the_step_edges() {
    // The stairs themselves, rebuilt from the generator's parameters (tread k spans
    // x in [(k - 1/2) L, (k + 1/2) L] at height k H), against the swing foot's sole (its length
    // along x at the frame origin, level): at 2000 instants of every swing the sole never dips into a
    // tread it is over, and whenever it straddles a riser (over two treads) it is at least the edge
    // margin (2 cm) above the higher one; the apex is the clearance (5 cm) above the higher tread.
    // Both bundled staircases (10 cm and 15 cm risers, 30 cm treads).
    for (h, l) in [(0.10, 0.30), (0.15, 0.30)] {
        let params = StairsParams {
            step_height: h,
            step_length: l,
            steps: 4,
            gait: stride::robotics::contact::StairGait::StepTo,
            ..StairsParams::default()
        };
        let seq = params.build().unwrap();
        let times = phase_times(&seq);
        let settings = SwingSettings::default();
        let trajs = build_trajectories(&seq, &times, &settings, &[], &BTreeMap::new()).unwrap();
        let half_len = 0.5 * params.foot.length;
        let (mut checked, mut straddles) = (0, 0);
        for tr in &trajs {
            for (t0, t1) in tr.swings() {
                let mut apex = f64::NEG_INFINITY;
                let (z0, z1) = (
                    tr.reference(t0).unwrap().placement.translation[2],
                    tr.reference(t1).unwrap().placement.translation[2],
                );
                for i in 0..=2000 {
                    let t = t0 + (t1 - t0) * i as f64 / 2000.0;
                    let p = tr.reference(t).unwrap().placement.translation;
                    apex = apex.max(p[2]);
                    let under: Vec<f64> = (0..=params.steps)
                        .filter(|&k| {
                            let (xa, xb) = ((k as f64 - 0.5) * l, (k as f64 + 0.5) * l);
                            p[0] + half_len > xa + 1e-9 && p[0] - half_len < xb - 1e-9
                        })
                        .map(|k| k as f64 * h)
                        .collect();
                    let top = under.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    assert!(
                        p[2] >= top - 1e-9,
                        "h {h}: sole at {:.4} below tread {top} at t {t:.3}",
                        p[2]
                    );
                    if under.len() > 1 {
                        straddles += 1;
                        assert!(
                            p[2] >= top + settings.edge_margin - 1e-9,
                            "h {h}: sole at {:.4} over a riser below {top} + margin at t {t:.3}",
                            p[2]
                        );
                    }
                    checked += 1;
                }
                assert!((apex - (z0.max(z1) + settings.surface_clearance)).abs() < 1e-9);
            }
        }
        assert!(
            checked >= 8 * 2001 && straddles > 0,
            "{checked} {straddles}"
        );
    }
}

#[test]
fn user_waypoints_shape_the_swing_and_bad_ones_are_named() {
    let plan = walk_sequence_plan(0.5);
    let w = vec![SwingWaypoints {
        effector: "right_foot".into(),
        swing: 0,
        waypoints: vec![
            Waypoint {
                at: 0.3,
                position: [0.05, -0.095, 0.12],
            },
            Waypoint {
                at: 0.7,
                position: [0.2, -0.095, 0.08],
            },
        ],
    }];
    let trajs = trajectories(&plan, &w).unwrap();
    let right = trajs.iter().find(|t| t.effector == "right_foot").unwrap();
    let (t0, t1) = right.swings()[0];
    // Through the waypoints at their fractions (the spline interpolates: 1e-12)...
    for wp in &w[0].waypoints {
        let p = right
            .reference(t0 + wp.at * (t1 - t0))
            .unwrap()
            .placement
            .translation;
        for k in 0..3 {
            assert!((p[k] - wp.position[k]).abs() < 1e-12, "{p:?}");
        }
    }
    // ...at rest at both ends, and C2 across the inner knots (velocity and acceleration continuous:
    // left and right limits within 1e-6 of each other at 1e-9 s apart).
    for t in [t0, t1] {
        let r = right.reference(t).unwrap();
        assert!(
            r.velocity[..3]
                .iter()
                .chain(&r.acceleration[..3])
                .all(|v| v.abs() < 1e-9)
        );
    }
    for wp in &w[0].waypoints {
        let t = t0 + wp.at * (t1 - t0);
        let (a, b) = (
            right.reference(t - 1e-9).unwrap(),
            right.reference(t + 1e-9).unwrap(),
        );
        for k in 0..3 {
            assert!((a.velocity[k] - b.velocity[k]).abs() < 1e-6);
            assert!((a.acceleration[k] - b.acceleration[k]).abs() < 1e-5);
        }
    }
    // The other swing keeps the default generator (apex 5 cm above the floor).
    let left = trajs.iter().find(|t| t.effector == "left_foot").unwrap();
    let (l0, l1) = left.swings()[0];
    let top = left
        .reference(0.5 * (l0 + l1))
        .unwrap()
        .placement
        .translation[2];
    assert!((top - 0.05).abs() < 1e-12);
    // Bad input is named: field and value.
    let mut bad = w.clone();
    bad[0].waypoints[1].at = 0.2;
    let e = trajectories(&plan, &bad).unwrap_err();
    assert!(
        matches!(&e, WholeBodyError::InvalidWaypoint { field, value, .. }
            if field == "whole_body.swings[0].waypoints[1].at" && value == "0.2"),
        "{e}"
    );
    let mut bad = w.clone();
    bad[0].swing = 5;
    let e = trajectories(&plan, &bad).unwrap_err();
    assert!(e.to_string().contains("whole_body.swings[0].swing"), "{e}");
    // From a scenario file's text: the "whole_body" object, unknown keys refused.
    let text = r#"{"name": "x", "whole_body": {"swings": [{"effector": "right_foot", "swing": 0,
        "waypoints": [{"at": 0.5, "position": [0.1, -0.095, 0.1]}]}]}}"#;
    let input = WholeBodyInput::from_scenario_json(text).unwrap();
    assert_eq!(input.swings.len(), 1);
    let e = WholeBodyInput::from_scenario_json(r#"{"whole_body": {"swing": []}}"#).unwrap_err();
    assert!(e.to_string().contains("swing"), "{e}");
    assert_eq!(
        WholeBodyInput::from_scenario_json("{}").unwrap(),
        WholeBodyInput::default()
    );
}

/// The must-shows of one motion, with the numbers printed (they go into the closing note).
fn assert_must_shows(name: &str, robot: Robot, model: &RobotModel, m: &WholeBodyMotion) {
    let r = &m.report;
    let mut text = Vec::new();
    r.write_text(&mut text).unwrap();
    eprintln!("{name} {robot:?}:\n{}", String::from_utf8_lossy(&text));
    for j in &r.joint_limits {
        if j.lower_margin.min(j.upper_margin) < 0.02 || j.velocity_margin < 0.5 {
            eprintln!("  near a limit: {j:?}");
        }
    }
    // The issue's bars: CoM RMS < 2 mm and max < 5 mm (the CoM of the kinematics at the stored q
    // against the plan); stance drift < 0.5 mm and 0.5 mrad; limits never exceeded by more than
    // 1e-9; no self-collision (distance > 0) at any sample.
    assert!(
        r.initial.reached,
        "{name}: initial configuration {:?}",
        r.initial
    );
    assert!(
        r.com_error_rms < 2e-3,
        "{name}: CoM rms {}",
        r.com_error_rms
    );
    assert!(
        r.com_error_max < 5e-3,
        "{name}: CoM max {}",
        r.com_error_max
    );
    assert!(
        r.stance_position_drift_max < 5e-4,
        "{name}: drift {}",
        r.stance_position_drift_max
    );
    assert!(
        r.stance_orientation_drift_max < 5e-4,
        "{name}: drift {}",
        r.stance_orientation_drift_max
    );
    assert!(
        r.position_limit_violation <= 1e-9,
        "{name}: {}",
        r.position_limit_violation
    );
    assert!(
        r.velocity_limit_violation <= 1e-9,
        "{name}: {}",
        r.velocity_limit_violation
    );
    // Recomputed from the stored samples, not trusted from the report.
    for (q, v) in m.configurations.iter().zip(&m.velocities) {
        for j in 7..model.nq {
            assert!(q[j] >= model.lower_limits[j] - 1e-9 && q[j] <= model.upper_limits[j] + 1e-9);
        }
        for j in 6..model.nv {
            assert!(v[j].abs() <= model.velocity_limits[j] + 1e-9);
        }
    }
    let c = r.self_collision.as_ref().expect("checked");
    assert_eq!(
        c.samples,
        m.configurations.len(),
        "{name}: every sample checked"
    );
    assert!(
        c.min_distance > 0.0,
        "{name}: self-collision {:?}",
        (c.min_distance, c.time, &c.links)
    );
    assert!(r.failures.is_empty(), "{name}: {:?}", r.failures);
}

fn must_show(name: &str, robot: Robot) {
    let Some((model, m)) = motion(name, robot, 1) else {
        return;
    };
    assert_must_shows(name, robot, &model, &m);
}

#[test]
fn walk_whole_body_builtin_talos() {
    must_show("walk", Robot::Builtin);
}

#[test]
fn long_steps_whole_body_builtin_talos() {
    must_show("long-steps", Robot::Builtin);
}

#[test]
fn stairs_10cm_whole_body_builtin_talos() {
    must_show("stairs-10cm", Robot::Builtin);
}

#[test]
fn stairs_handrail_whole_body_builtin_talos() {
    must_show("stairs-handrail-15cm", Robot::Builtin);
}

#[test]
fn walk_whole_body_talos_urdf() {
    must_show("walk", Robot::Urdf);
}

// The must-show on the TALOS URDF. Before the plans' boxes came from the legs (issue 26), the plan's
// CoM rose to 0.949-1.001 m above the stance sole, above the straight-leg 0.931 m, and this failed.
#[test]
fn long_steps_whole_body_talos_urdf() {
    must_show("long-steps", Robot::Urdf);
}

#[test]
fn stairs_10cm_whole_body_talos_urdf() {
    must_show("stairs-10cm", Robot::Urdf);
}

// The right hand's grip on the rail at t = 0 put the elbow into the base (base_link /
// arm_right_4_link at distance 0 from the first sample on, 60 samples): the initial configuration was
// solved without the self-collision level, and the motion's dampers dropped pairs that already
// touched. Both are fixed (issue 21): the initial solve keeps the pairs apart, and touching pairs
// keep a damper row along parry's penetration normal; the motion keeps 4.98 mm (the safety distance
// is 5 mm). With the elbow out of the base the initial right-hand grip ends 5.5e-7 m off the rail,
// within the initial solve's tolerance of 1e-6 m (a micrometre; the stance-drift bar is 0.5 mm).
#[test]
fn stairs_handrail_whole_body_talos_urdf() {
    must_show("stairs-handrail-15cm", Robot::Urdf);
}

#[test]
fn stored_accelerations_replay() {
    // Integrating the stored accelerations again from the stored start gives the stored
    // configurations: from `wholebody.json` as written and read back (numbers in shortest
    // round-trip form; 1e-12 allows the last-digit rounding of the JSON parser), over the whole walk.
    let Some((model, m)) = motion("walk", Robot::Builtin, 0) else {
        return;
    };
    let mut buf = Vec::new();
    m.write_json(&model, &mut buf).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
    let read = |key: &str| -> Vec<Vec<f64>> {
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    let (qs, vs, acc) = (
        read("configurations"),
        read("velocities"),
        read("accelerations"),
    );
    let dt = v["dt"].as_f64().unwrap();
    assert_eq!(qs.len(), m.times.len());
    let again = replay(&model, &qs[0], &vs[0], &acc, dt).unwrap();
    assert_eq!(again.len(), qs.len());
    let worst = again
        .iter()
        .zip(&qs)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0_f64, f64::max);
    eprintln!(
        "replay: largest difference {worst:.2e} over {} samples",
        qs.len()
    );
    assert!(worst < 1e-12, "replay differs by {worst}");
    // The JSON names the joints with their limits, and the CSV has one column per coordinate.
    assert_eq!(v["joints"].as_array().unwrap().len(), model.nq - 7);
    assert_eq!(v["joints"][0]["name"], model.joints[1].name.as_str());
    let mut csv = Vec::new();
    m.write_csv(&model, &mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header.len(), 1 + model.nq);
    assert_eq!(
        &header[..8],
        [
            "time", "base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw"
        ]
    );
    assert_eq!(csv.lines().count(), 1 + m.times.len());
}

#[test]
fn a_com_above_the_reachable_height_is_reported() {
    // The walk plan with its CoM lifted 20 cm (above what straight legs reach: the built-in TALOS's
    // half-sitting CoM is 0.84 m over the soles, stretched legs add about 0.1 m): the report names
    // the CoM task (level 2) from the start, with an error of the order of the unreachable height,
    // and the initial configuration's CoM (level 0). The error stays below the lift: the initial
    // solve ends at the best pose it met (it reported 0.300 m, more than the lift, when it kept its
    // last iterate after 200 unbounded damped Gauss-Newton steps at the stretched-leg singularity).
    let mut plan = centroidal_plan("walk", Robot::Builtin).expect("plan");
    for iv in &mut plan.intervals {
        iv.state[2] += 0.2;
        // Keep the wrench's torque consistent with the raised CoM: tau = c x f for the same l_dot.
        let (f, c) = ([iv.wrench[0], iv.wrench[1], iv.wrench[2]], [0.0, 0.0, 0.2]);
        iv.wrench[3] += c[1] * f[2] - c[2] * f[1];
        iv.wrench[4] += c[2] * f[0] - c[0] * f[2];
    }
    let model = talos_builtin();
    let mut wb = WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).unwrap();
    let m = wb.run().unwrap();
    let r = &m.report;
    assert!(!r.tracked());
    let com = r
        .failures
        .iter()
        .find(|f| f.task == "com")
        .expect("the CoM failure is reported");
    eprintln!("lifted CoM: {com:?}, initial {:?}", r.initial);
    assert_eq!(com.time, 0.0, "unreachable from the first sample");
    assert!(com.error > 0.05 && com.error < 0.2, "{}", com.error);
    assert!(com.max_error > 0.05);
    assert!(!r.initial.reached && r.initial.task == "com");
    assert!(
        r.failures
            .iter()
            .any(|f| f.task == "initial configuration: com" && f.level == 0)
    );
    // Straight legs hold the contacts only as far as the knee limits let them: a drift past its
    // threshold is reported too, never silent.
    let contact_reported = r.failures.iter().any(|f| f.task.starts_with("contact"));
    assert_eq!(r.stance_position_drift_max > 5e-4, contact_reported);
}

#[test]
fn a_step_longer_than_the_legs_is_reported() {
    // A 2 m step (stride 4 m) under a CoM held between the first feet: the swing foot cannot land
    // where asked. The report names its swing task (level 1) at a time inside that swing, with its
    // error and the level's residual (not a silent drift).
    let plan = walk_sequence_plan(4.0);
    let model = talos_builtin();
    let mut wb = WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).unwrap();
    let (t0, t1) = wb
        .trajectories()
        .find(|(_, t)| t.effector == "right_foot")
        .unwrap()
        .1
        .swings()[0];
    let m = wb.run().unwrap();
    let f = m
        .report
        .failures
        .iter()
        .find(|f| f.task == "swing right_foot position")
        .expect("the swing failure is reported");
    eprintln!("long step: {f:?}");
    assert!(f.time > t0 && f.time < t1, "{} not in ({t0}, {t1})", f.time);
    assert_eq!(f.level, 1);
    assert!(f.error > 1e-2 && f.max_error > 0.2, "{f:?}");
    assert!(f.level_residual > 0.0);
}

#[test]
fn angular_momentum_task_follows_the_plan_closer() {
    // The A_g task (level 2, with the CoM and the base) brings the robot's angular momentum closer
    // to the plan's. A_g and its drift agree with Pinocchio's computeCentroidalMap and
    // computeCentroidalMomentumTimeVariation on the TALOS URDF (4e-14; checked while developing),
    // and with finite differences (`bias_accelerations_match_finite_differences`).
    let model = talos_builtin();
    let task = |weight: f64| WholeBodySettings {
        angular_momentum: Some(stride::robotics::wholebody::MomentumTask {
            weight,
            damping: 10.0,
        }),
        ..WholeBodySettings::default()
    };
    let run = |plan: &CentroidalPlan, s: &WholeBodySettings| {
        WholeBody::new(&model, plan, s, &[])
            .unwrap()
            .run()
            .unwrap()
            .report
    };
    // A plan the robot can follow: the CoM held still (zero momentum) while the feet step; the
    // swinging legs make momentum, which the task cancels with the rest of the body.
    let still = walk_sequence_plan(0.5);
    let (off, on) = (
        run(&still, &WholeBodySettings::default()),
        run(&still, &task(1.0)),
    );
    eprintln!(
        "zero-momentum plan: rms {:.4} (off) -> {:.4} (on) kg m^2/s, max {:.4} -> {:.4}; CoM max {:.2e} -> {:.2e} m",
        off.angular_momentum_difference_rms,
        on.angular_momentum_difference_rms,
        off.angular_momentum_difference_max,
        on.angular_momentum_difference_max,
        off.com_error_max,
        on.com_error_max
    );
    assert!(on.angular_momentum_difference_rms < 0.5 * off.angular_momentum_difference_rms);
    assert!(on.com_error_max < 5e-3);
    // The OCP's walk: its angular momentum (up to 8.5 kg m^2/s about y, 5.5 about x) is more than the
    // robot makes with its base upright and its feet on their trajectories; at weight 1 (rows per
    // unit mass, of the CoM rows' size) the task trades the CoM (24 mm rms) and the base (0.3 rad) for
    // it. With a weight that leaves the CoM and the base their priority the difference still drops.
    let walk = centroidal_plan("walk", Robot::Builtin).expect("plan");
    let (off, on) = (
        run(&walk, &WholeBodySettings::default()),
        run(&walk, &task(0.01)),
    );
    eprintln!(
        "walk plan: rms {:.3} (off) -> {:.3} (on, weight 0.01) kg m^2/s, max {:.3} -> {:.3}; CoM max {:.2e} m",
        off.angular_momentum_difference_rms,
        on.angular_momentum_difference_rms,
        off.angular_momentum_difference_max,
        on.angular_momentum_difference_max,
        on.com_error_max
    );
    assert!(on.angular_momentum_difference_rms < off.angular_momentum_difference_rms);
    assert!(on.com_error_max < 5e-3);
}

#[test]
fn cli_solve_whole_body_writes_its_files() {
    let dir = std::env::temp_dir().join(format!("stride-wholebody-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args([
            "solve",
            "walk",
            "--quiet",
            "--no-compare",
            "--whole-body",
            "--collision-stride",
            "10",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("whole body on talos"), "{stdout}");
    assert!(stdout.contains("CoM error rms"));
    let csv = std::fs::read_to_string(dir.join("wholebody.csv")).unwrap();
    // 11.2 s at 200 Hz: 2240 steps, 2241 samples, and the header.
    assert_eq!(csv.lines().count(), 1 + 2241);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("wholebody.json")).unwrap())
            .unwrap();
    assert_eq!(json["report"]["failures"].as_array().unwrap().len(), 0);
    assert!(
        json["report"]["self_collision"]["min_distance"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    let svg = std::fs::read_to_string(dir.join("wholebody.svg")).unwrap();
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<polyline").count(), 7);
    // A bad waypoint in a scenario file: a non-zero exit naming the file and the field.
    let sc = Scenario::builtin("walk", None).unwrap();
    let mut v = serde_json::to_value(&sc).unwrap();
    v["whole_body"] = serde_json::json!({"swings": [{"effector": "right_foot", "swing": 0,
        "waypoints": [{"at": 1.5, "position": [0.1, -0.095, 0.1]}]}]});
    let file = dir.join("walk-waypoints.json");
    std::fs::write(&file, serde_json::to_string(&v).unwrap()).unwrap();
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["solve"])
        .arg(&file)
        .args([
            "--quiet",
            "--no-compare",
            "--whole-body",
            "--collision-stride",
            "0",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "bad input is exit code 2");
    assert!(
        err.contains("walk-waypoints.json")
            && err.contains("waypoints[0].at")
            && err.contains("1.5"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
