//! Robot models: loading (URDF/SRDF, errors), reference figures, derivatives against finite
//! differences, self-collision and sampling, built-in humanoids.
// Index loops over q mirror the limit arrays they read.
#![allow(clippy::needless_range_loop)]

use std::path::PathBuf;

use num_dual::Dual64;
use robotics::collision::{
    CollisionData, CollisionModel, CollisionSettings, unfiltered_collisions,
};
use robotics::kinematics::{
    ReferenceFrame, center_of_mass, center_of_mass_generic, centroidal_momentum,
    centroidal_momentum_matrix, com_in_frame, com_in_frame_generic, com_jacobian,
    forward_kinematics, forward_kinematics_generic, frame_jacobian, frame_placement, integrate,
};
use robotics::model::{
    AnthropometricParams, HumanoidPreset, ModelError, PackageResolver, RobotData, RobotModel,
    RootJoint, Srdf,
};
use robotics::sampling::{SamplingSettings, collision_free_rate, sample_collision_free};

fn shared_robots() -> Option<PathBuf> {
    crate::shared::shared_dir(
        "robots",
        "example-robot-data/robots/talos_data/robots/talos_reduced.urdf",
    )
}

fn talos(with_srdf: bool) -> Option<RobotModel> {
    let root = shared_robots()?;
    let dir = root.join("example-robot-data/robots/talos_data");
    let mut m = RobotModel::from_urdf_file(
        dir.join("robots/talos_reduced.urdf"),
        &PackageResolver::new([root.clone()]),
        RootJoint::FreeFlyer,
    )
    .expect("TALOS loads");
    if with_srdf {
        m.apply_srdf(&Srdf::from_file(dir.join("srdf/talos.srdf")).expect("SRDF parses"))
            .expect("SRDF applies");
    }
    Some(m)
}

fn talos_half_sitting_srdf() -> Option<(RobotModel, Vec<f64>)> {
    let m = talos(true)?;
    let q = m
        .reference_configuration("half_sitting")
        .expect("half_sitting")
        .to_vec();
    Some((m, q))
}

/// SplitMix64: a few deterministic random numbers without a dependency.
struct Rng(u64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// Joints uniform in their limits; base at a random pose (translation in [-1, 1]^3, random unit
/// quaternion) so the base columns are exercised away from the identity.
fn random_configuration(m: &RobotModel, rng: &mut Rng) -> Vec<f64> {
    let mut q = m.neutral();
    for i in 0..m.nq {
        let (lo, hi) = (m.lower_limits[i], m.upper_limits[i]);
        q[i] = if lo.is_finite() && hi.is_finite() {
            rng.range(lo, hi)
        } else {
            rng.range(-1.0, 1.0)
        };
    }
    if m.has_free_flyer() {
        let n = q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        q[3..7].iter_mut().for_each(|x| *x /= n);
    }
    q
}

fn random_velocity(m: &RobotModel, rng: &mut Rng) -> Vec<f64> {
    (0..m.nv).map(|_| rng.range(-1.0, 1.0)).collect()
}

fn step(m: &RobotModel, q: &[f64], v: &[f64], h: f64) -> Vec<f64> {
    let mut out = vec![0.0; m.nq];
    integrate(m, q, v, h, &mut out).expect("integrate");
    out
}

fn unit(m: &RobotModel, k: usize) -> Vec<f64> {
    let mut v = vec![0.0; m.nv];
    v[k] = 1.0;
    v
}

/// `vee((R+ - R-) / 2h * R^T)`: world angular velocity from rotations at +-h.
fn angular_fd(rp: &[[f64; 3]; 3], rm: &[[f64; 3]; 3], r: &[[f64; 3]; 3], h: f64) -> [f64; 3] {
    let mut w = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            w[i][j] = (0..3)
                .map(|k| (rp[i][k] - rm[i][k]) / (2.0 * h) * r[j][k])
                .sum();
        }
    }
    [
        0.5 * (w[2][1] - w[1][2]),
        0.5 * (w[0][2] - w[2][0]),
        0.5 * (w[1][0] - w[0][1]),
    ]
}

/// Relative error `max|A - B| / max(1, max|A|)`.
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(1.0_f64, |s, x| s.max(x.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

// Central differences with h = 1e-5: truncation ~h^2 = 1e-10, rounding ~1e-16/h = 1e-11, far below
// the 1e-6 relative tolerance the issue asks for, while any wrong column is off by O(1).
const H: f64 = 1e-5;
const FD_TOL: f64 = 1e-6;

fn check_derivatives(m: &RobotModel, frames: &[&str], seed: u64, trials: usize) {
    let mut rng = Rng(seed);
    let mut data = RobotData::new(m);
    for _ in 0..trials {
        let q = random_configuration(m, &mut rng);
        // Frame Jacobians.
        for f in frames {
            let fid = m.frame_id(f).expect("frame");
            for reference in [ReferenceFrame::WorldAligned, ReferenceFrame::Local] {
                let jac: Vec<f64> = frame_jacobian(m, &mut data, &q, fid, reference)
                    .expect("J")
                    .iter()
                    .copied()
                    .collect();
                forward_kinematics(m, &mut data, &q).expect("fk");
                let r0 = frame_placement(m, &data, fid).rotation;
                let mut fd = Vec::with_capacity(6 * m.nv);
                for k in 0..m.nv {
                    let e = unit(m, k);
                    forward_kinematics(m, &mut data, &step(m, &q, &e, H)).expect("fk");
                    let p = frame_placement(m, &data, fid);
                    forward_kinematics(m, &mut data, &step(m, &q, &e, -H)).expect("fk");
                    let mm = frame_placement(m, &data, fid);
                    let mut lin: Vec<f64> = (0..3)
                        .map(|i| (p.translation[i] - mm.translation[i]) / (2.0 * H))
                        .collect();
                    let mut ang = angular_fd(&p.rotation, &mm.rotation, &r0, H).to_vec();
                    if reference == ReferenceFrame::Local {
                        let rot = |x: &[f64]| -> Vec<f64> {
                            (0..3)
                                .map(|j| (0..3).map(|i| r0[i][j] * x[i]).sum())
                                .collect()
                        };
                        lin = rot(&lin);
                        ang = rot(&ang);
                    }
                    fd.extend(lin);
                    fd.extend(ang);
                }
                let e = rel_err(&jac, &fd);
                assert!(
                    e <= FD_TOL,
                    "{} frame {f} {reference:?}: relative error {e:e}",
                    m.name
                );
            }
        }
        // CoM Jacobian.
        let jc: Vec<f64> = com_jacobian(m, &mut data, &q)
            .expect("Jcom")
            .iter()
            .copied()
            .collect();
        let mut fd = Vec::new();
        for k in 0..m.nv {
            let e = unit(m, k);
            let cp = center_of_mass(m, &mut data, &step(m, &q, &e, H)).expect("com");
            let cm = center_of_mass(m, &mut data, &step(m, &q, &e, -H)).expect("com");
            fd.extend((0..3).map(|i| (cp[i] - cm[i]) / (2.0 * H)));
        }
        let e = rel_err(&jc, &fd);
        assert!(e <= FD_TOL, "{} CoM Jacobian: relative error {e:e}", m.name);

        // A_g: h = A_g v against momenta summed from finite-difference body twists.
        let v = random_velocity(m, &mut rng);
        let h = centroidal_momentum(m, &mut data, &q, &v).expect("h");
        let c = data.com;
        let mass = m.total_mass();
        let (qp, qm) = (step(m, &q, &v, H), step(m, &q, &v, -H));
        let mut dp = RobotData::new(m);
        let mut dm = RobotData::new(m);
        center_of_mass(m, &mut dp, &qp).expect("com");
        center_of_mass(m, &mut dm, &qm).expect("com");
        center_of_mass(m, &mut data, &q).expect("com");
        let mut lin = [0.0; 3];
        let mut ang = [0.0; 3];
        for (i, b) in m.bodies.iter().enumerate() {
            let mi = b.inertia.mass;
            let vi: Vec<f64> = (0..3)
                .map(|k| (dp.body_coms[i][k] - dm.body_coms[i][k]) / (2.0 * H))
                .collect();
            let r = data.body_placements[i].rotation;
            let w = angular_fd(
                &dp.body_placements[i].rotation,
                &dm.body_placements[i].rotation,
                &r,
                H,
            );
            // World rotational inertia R I R^T.
            let ib = b.inertia.rotational;
            let mut iw = [[0.0; 3]; 3];
            for a in 0..3 {
                for d in 0..3 {
                    iw[a][d] = (0..3)
                        .map(|x| (0..3).map(|y| r[a][x] * ib[x][y] * r[d][y]).sum::<f64>())
                        .sum();
                }
            }
            let rel: Vec<f64> = (0..3).map(|k| data.body_coms[i][k] - c[k]).collect();
            for k in 0..3 {
                lin[k] += mi * vi[k];
                let cr = rel[(k + 1) % 3] * vi[(k + 2) % 3] - rel[(k + 2) % 3] * vi[(k + 1) % 3];
                ang[k] += mi * cr + (0..3).map(|d| iw[k][d] * w[d]).sum::<f64>();
            }
        }
        let reference: Vec<f64> = lin.iter().chain(ang.iter()).copied().collect();
        let hv: Vec<f64> = h.iter().copied().collect();
        let e = rel_err(&reference, &hv);
        assert!(
            e <= FD_TOL,
            "{} h = A_g v vs body momenta: relative error {e:e}",
            m.name
        );
        // Linear rows equal M * J_com v (same quantity, independent construction).
        let ag_lin_ok = {
            centroidal_momentum_matrix(m, &mut data, &q).expect("Ag");
            let ag = data.ag.clone();
            let jc = com_jacobian(m, &mut data, &q).expect("Jcom").clone();
            ((ag.rows(0, 3) - jc * mass).abs().max()) < 1e-9 * mass
        };
        assert!(ag_lin_ok, "{}: A_g linear rows differ from M J_com", m.name);
    }
}

#[test]
fn talos_reference_figures() {
    let Some((m, q)) = talos_half_sitting_srdf() else {
        return;
    };
    // Reference figures are given to 7 significant digits; the issue asks for 1e-6.
    assert_eq!((m.nq, m.nv), (39, 38));
    assert_eq!(&q[..7], &[0.0, 0.0, 1.01927, 0.0, 0.0, 0.0, 1.0]);
    assert!(
        (m.total_mass() - 90.272192).abs() < 1e-6,
        "mass {}",
        m.total_mass()
    );
    let mut data = RobotData::new(&m);
    let c = center_of_mass(&m, &mut data, &q).expect("com");
    for (x, r) in c.iter().zip([-0.0031639, 0.0012374, 0.8766814]) {
        assert!((x - r).abs() < 1e-6, "CoM {c:?}");
    }
    let left = m.frame_id("left_sole_link").expect("frame");
    let right = m.frame_id("right_sole_link").expect("frame");
    let pl = frame_placement(&m, &data, left).translation;
    for (x, r) in pl.iter().zip([-0.0088470, 0.0848172, -0.0000020]) {
        assert!((x - r).abs() < 1e-6, "left sole {pl:?}");
    }
    let pr = frame_placement(&m, &data, right).translation;
    for (x, r) in pr.iter().zip([-0.0088470, -0.0851828, -0.0000020]) {
        assert!((x - r).abs() < 1e-6, "right sole {pr:?}");
    }
    let cf = com_in_frame(&m, &mut data, &q, left).expect("com in frame");
    for (x, r) in cf.iter().zip([0.0056831, -0.0850771, 0.8765394]) {
        assert!((x - r).abs() < 1e-6, "CoM in left sole {cf:?}");
    }
}

#[test]
fn talos_frame_aliases() {
    let Some(mut m) = talos(false) else { return };
    let added = m.add_standard_frame_aliases();
    assert_eq!(added.len(), 4, "{added:?}");
    let q = m.neutral();
    let mut d = RobotData::new(&m);
    forward_kinematics(&m, &mut d, &q).expect("fk");
    for (alias, target) in [
        ("left_foot", "left_sole_link"),
        ("right_hand", "gripper_right_base_link"),
    ] {
        let a = frame_placement(&m, &d, m.frame_id(alias).expect("alias"));
        let t = frame_placement(&m, &d, m.frame_id(target).expect("target"));
        assert_eq!(a, t);
    }
}

#[test]
fn talos_derivatives_vs_finite_differences() {
    let Some(m) = talos(false) else { return };
    check_derivatives(
        &m,
        &[
            "left_sole_link",
            "gripper_right_base_link",
            "head_2_link",
            "base_link",
        ],
        7,
        2,
    );
}

#[test]
fn builtin_derivatives_vs_finite_differences() {
    for p in [HumanoidPreset::Hrp2, HumanoidPreset::Talos] {
        let m = RobotModel::builtin(p).expect("builtin");
        check_derivatives(&m, &["left_foot", "right_hand", "torso_2_link"], 11, 3);
    }
    // A fixed-base variant too (no free-flyer columns).
    let desc = AnthropometricParams::preset(HumanoidPreset::Hrp2).description();
    let m =
        RobotModel::from_description(&desc, RootJoint::Fixed, "hrp2-fixed").expect("fixed base");
    assert_eq!((m.nq, m.nv), (28, 28));
    check_derivatives(&m, &["left_hand"], 5, 2);
}

#[test]
fn dual_numbers_pass_through_com_and_frames() {
    let m = RobotModel::builtin(HumanoidPreset::Talos).expect("builtin");
    let mut rng = Rng(3);
    let q = random_configuration(&m, &mut rng);
    let mut data = RobotData::new(&m);
    let jc = com_jacobian(&m, &mut data, &q).expect("Jcom").clone();
    let foot = m.frame_id("left_foot").expect("frame");
    let com0 = data.com;
    // Generic and f64 paths share one core: identical values.
    let omi = forward_kinematics_generic::<f64>(&m, &q).expect("fk");
    assert_eq!(omi, data.body_placements);
    for j in m.joints.iter().skip(1).take(12) {
        let qd: Vec<Dual64> = q
            .iter()
            .enumerate()
            .map(|(i, &x)| Dual64::new(x, if i == j.idx_q { 1.0 } else { 0.0 }))
            .collect();
        let c = center_of_mass_generic(&m, &qd).expect("com");
        // The dual part is exact; the Jacobian column is exact: agreement to rounding (1e-12).
        for r in 0..3 {
            assert!(
                (c[r].eps - jc[(r, j.idx_v)]).abs() < 1e-12,
                "joint {}",
                j.name
            );
            assert!((c[r].re - com0[r]).abs() < 1e-15);
        }
        // CoM in a frame: dual derivative against central differences (tolerance 1e-7: FD error).
        let cf = com_in_frame_generic(&m, &qd, foot).expect("com in frame");
        let e = unit(&m, j.idx_v);
        let cp = com_in_frame(&m, &mut data, &step(&m, &q, &e, H), foot).expect("cf");
        let cm = com_in_frame(&m, &mut data, &step(&m, &q, &e, -H), foot).expect("cf");
        for r in 0..3 {
            assert!(
                (cf[r].eps - (cp[r] - cm[r]) / (2.0 * H)).abs() < 1e-7,
                "joint {}",
                j.name
            );
        }
    }
}

#[test]
fn talos_half_sitting_collision_free_and_constructed_collisions() {
    let Some((m, q)) = talos_half_sitting_srdf() else {
        return;
    };
    let cm = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision model");
    let mut cd = CollisionData::new(&m, &cm);
    assert_eq!(cm.first_collision(&m, &mut cd, &q).expect("check"), None);
    let set = |q: &mut Vec<f64>, j: &str, v: f64| {
        let i = m.joint_id(j).expect("joint");
        q[m.joints[i].idx_q] = v;
    };
    // Knee folded (3.1 rad, past its 2.62 limit) so the ankle goes through the thigh.
    let mut knee = q.clone();
    set(&mut knee, "leg_left_4_joint", 3.1);
    let pairs = cm.all_collisions(&m, &mut cd, &knee).expect("check");
    assert!(
        pairs
            .iter()
            .any(|p| (p.link_a.as_str(), p.link_b.as_str())
                == ("leg_left_3_link", "leg_left_6_link")),
        "{pairs:?}"
    );
    // Left hand swept across the chest.
    let mut arm = q.clone();
    set(&mut arm, "arm_left_2_joint", 0.2);
    set(&mut arm, "arm_left_3_joint", -1.5);
    set(&mut arm, "arm_left_4_joint", -2.0);
    let pair = cm
        .first_collision(&m, &mut cd, &arm)
        .expect("check")
        .expect("in collision");
    let pairs = cm.all_collisions(&m, &mut cd, &arm).expect("check");
    assert!(
        pairs
            .iter()
            .any(|p| p.link_a == "torso_2_link" && p.link_b == "gripper_left_base_link"),
        "{pairs:?}"
    );
    assert!(pairs.contains(&pair));
}

#[test]
fn talos_pair_counts_and_disabled_pairs_skipped() {
    let Some((m, q)) = talos_half_sitting_srdf() else {
        return;
    };
    // Reference counting (pairs on different bodies, minus SRDF pairs): 887 of 1235.
    let no_adj = CollisionSettings {
        use_disabled_pairs: true,
        skip_adjacent: false,
    };
    let c = CollisionModel::new(&m, &no_adj).expect("cm");
    assert_eq!(
        (
            c.counts.different_bodies,
            c.counts.after_disabled,
            c.counts.tested
        ),
        (1235, 887, 887)
    );
    // Skipping adjacent bodies as well removes 4 gripper pairs the SRDF does not list.
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
    assert_eq!(
        (
            c.counts.different_bodies,
            c.counts.after_disabled,
            c.counts.tested
        ),
        (1235, 887, 883)
    );
    let mut cd = CollisionData::new(&m, &c);
    // At half-sitting some geometries do overlap, all of them on disabled or adjacent pairs...
    let overlapping = unfiltered_collisions(&m, &c, &mut cd, &q).expect("check");
    let disabled = |a: &str, b: &str| {
        m.disabled_collisions
            .iter()
            .any(|(x, y)| (x == a && y == b) || (x == b && y == a))
    };
    let not_adjacent: Vec<_> = overlapping
        .iter()
        .filter(|p| !m.adjacent_bodies(c.objects[p.objects.0].body, c.objects[p.objects.1].body))
        .collect();
    assert!(!not_adjacent.is_empty());
    assert!(not_adjacent.iter().all(|p| disabled(&p.link_a, &p.link_b)));
    // ...so they are not reported with the SRDF, and reported without it.
    assert!(!c.in_collision(&m, &mut cd, &q).expect("check"));
    let plain = talos(false).expect("talos");
    let c2 = CollisionModel::new(&plain, &CollisionSettings::default()).expect("cm");
    let mut cd2 = CollisionData::new(&plain, &c2);
    let reported = c2.all_collisions(&plain, &mut cd2, &q).expect("check");
    assert_eq!(reported.len(), not_adjacent.len());
    assert!(reported.iter().all(|p| disabled(&p.link_a, &p.link_b)));
    let ignore = CollisionSettings {
        use_disabled_pairs: false,
        skip_adjacent: true,
    };
    let c3 = CollisionModel::new(&m, &ignore).expect("cm");
    assert!(
        c3.in_collision(&m, &mut CollisionData::new(&m, &c3), &q)
            .expect("check")
    );
}

#[test]
fn talos_collision_free_rate() {
    let Some(m) = talos(true) else { return };
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
    let rate = collision_free_rate(&m, &c, 500, 42).expect("rate");
    eprintln!(
        "TALOS collision-free rate over 500 uniform samples: {:.1} %",
        100.0 * rate
    );
    // The draws are seeded, so the count is deterministic: 168 of 500. A change of the sampler, the
    // hulls or the collision test changes it; re-derive it then, and check it against the reference:
    // 35.1 % collision-free over 8000 draws (seeds 7 and 8, 4000 each; the meshes themselves, smaller
    // than their convex hulls, collide a little less). A 500-draw rate has a binomial sd of
    // 2.1 points (2.2 with the reference's own), so a sound count lies within 4 sd: [0.263, 0.439].
    assert_eq!((rate * 500.0).round() as usize, 168, "rate {rate}");
    assert!((rate - 0.351).abs() <= 4.0 * 0.022, "rate {rate}");
}

#[test]
fn sampling_is_seeded_within_limits_and_collision_free() {
    let m = RobotModel::builtin(HumanoidPreset::Talos).expect("builtin");
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
    let settings = SamplingSettings {
        count: 200,
        seed: 9,
        max_attempts_per_sample: 200,
    };
    let a = sample_collision_free(&m, &c, &settings).expect("samples");
    let b = sample_collision_free(&m, &c, &settings).expect("samples");
    assert_eq!(a.configurations, b.configurations);
    assert_eq!(a.configurations.len(), 200);
    assert!(a.draws > 200, "some draws must have been rejected");
    let mut cd = CollisionData::new(&m, &c);
    for q in &a.configurations {
        assert_eq!(&q[..7], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        for i in 7..m.nq {
            assert!(q[i] >= m.lower_limits[i] && q[i] <= m.upper_limits[i]);
        }
        assert!(!c.in_collision(&m, &mut cd, q).expect("check"));
    }
}

#[test]
fn builtin_collision_rates_in_band() {
    for p in [HumanoidPreset::Hrp2, HumanoidPreset::Talos] {
        let m = RobotModel::builtin(p).expect("builtin");
        let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
        let rate = collision_free_rate(&m, &c, 500, 1).expect("rate");
        eprintln!("{p:?} built-in collision-free rate: {:.1} %", 100.0 * rate);
        // Measured 55 % (hrp2) and 62 % (talos) over 2000 draws; wide band: the geometry must both
        // reject and accept a real share of draws.
        assert!((0.4..=0.8).contains(&rate), "{p:?} rate {rate}");
    }
}

#[test]
fn builtin_half_sitting_feet_flat_and_collision_free() {
    for p in [HumanoidPreset::Hrp2, HumanoidPreset::Talos] {
        let m = RobotModel::builtin(p).expect("builtin");
        let q = m
            .reference_configuration("half_sitting")
            .expect("hs")
            .to_vec();
        let mut d = RobotData::new(&m);
        forward_kinematics(&m, &mut d, &q).expect("fk");
        for f in ["left_foot", "right_foot"] {
            let pl = frame_placement(&m, &d, m.frame_id(f).expect("frame"));
            // Exact construction (hip + knee + ankle pitch = 0); rounding only: 1e-12.
            assert!(
                pl.translation[2].abs() < 1e-12,
                "{p:?} {f} z {}",
                pl.translation[2]
            );
            for i in 0..3 {
                for j in 0..3 {
                    let id = if i == j { 1.0 } else { 0.0 };
                    assert!((pl.rotation[i][j] - id).abs() < 1e-12);
                }
            }
        }
        assert!(m.frame_id("left_hand").is_ok() && m.frame_id("right_hand").is_ok());
        let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
        let mut cd = CollisionData::new(&m, &c);
        assert_eq!(
            c.first_collision(&m, &mut cd, &q).expect("check"),
            None,
            "{p:?}"
        );
        // The CoM projects inside the feet's support (between the soles, within the foot length).
        let com = center_of_mass(&m, &mut d, &q).expect("com");
        let a = AnthropometricParams::preset(p);
        assert!(
            com[0].abs() < a.foot_length / 2.0 && com[1].abs() < a.hip_half_width,
            "{p:?} {com:?}"
        );

        let set = |q: &mut Vec<f64>, j: &str, v: f64| {
            let i = m.joint_id(j).expect("joint");
            q[m.joints[i].idx_q] = v;
        };
        // Knee folded past its limit: foot through the thigh or pelvis.
        let mut knee = q.clone();
        set(&mut knee, "leg_left_4_joint", 3.1);
        let pairs = c.all_collisions(&m, &mut cd, &knee).expect("check");
        assert!(
            pairs.iter().any(|p| p.link_b == "leg_left_6_link"),
            "{p:?} {pairs:?}"
        );
        // Forearms turned inwards across the abdomen.
        let mut arms = q.clone();
        for (s, sg) in [("left", 1.0), ("right", -1.0)] {
            set(&mut arms, &format!("arm_{s}_2_joint"), 0.0);
            set(&mut arms, &format!("arm_{s}_3_joint"), -1.5 * sg);
            set(&mut arms, &format!("arm_{s}_4_joint"), -1.57);
        }
        let pairs = c.all_collisions(&m, &mut cd, &arms).expect("check");
        assert!(
            pairs
                .iter()
                .any(|p| p.link_a.starts_with("torso") && p.link_b.starts_with("arm_left")),
            "{p:?} {pairs:?}"
        );
    }
}

#[test]
fn builtin_urdf_text_loads_back_to_the_same_model() {
    for p in [HumanoidPreset::Hrp2, HumanoidPreset::Talos] {
        let params = AnthropometricParams::preset(p);
        let m = params.model().expect("model");
        let mut back = RobotModel::from_urdf_str(
            &params.urdf(),
            "generated",
            None,
            &PackageResolver::default(),
            RootJoint::FreeFlyer,
        )
        .expect("generated URDF loads");
        back.apply_srdf(
            &Srdf::from_str(&params.srdf().expect("srdf"), "generated.srdf").expect("srdf"),
        )
        .expect("apply");
        assert_eq!((back.nq, back.nv), (m.nq, m.nv));
        assert_eq!(
            (m.nq, m.nv),
            (35, 34),
            "6+6 leg, 2 torso, 7+7 arm joints + base"
        );
        // Floats are written in shortest round-trip form: equality up to rpy/matrix rounding (1e-12).
        assert!((back.total_mass() - m.total_mass()).abs() < 1e-12);
        for (a, b) in m.joints.iter().zip(&back.joints) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.kind, b.kind);
            assert_eq!((a.idx_q, a.parent), (b.idx_q, b.parent));
        }
        assert_eq!(m.lower_limits, back.lower_limits);
        assert_eq!(m.upper_limits, back.upper_limits);
        for (a, b) in m.bodies.iter().zip(&back.bodies) {
            assert_eq!(a.name, b.name);
            assert!((a.inertia.mass - b.inertia.mass).abs() < 1e-12);
            for i in 0..3 {
                assert!((a.inertia.com[i] - b.inertia.com[i]).abs() < 1e-12);
                for j in 0..3 {
                    assert!(
                        (a.inertia.rotational[i][j] - b.inertia.rotational[i][j]).abs() < 1e-12
                    );
                }
            }
        }
        assert_eq!(m.frames.len(), back.frames.len());
        assert_eq!(m.geometries.len(), back.geometries.len());
        let mut rng = Rng(5);
        let (mut d1, mut d2) = (RobotData::new(&m), RobotData::new(&back));
        for _ in 0..5 {
            let q = random_configuration(&m, &mut rng);
            forward_kinematics(&m, &mut d1, &q).expect("fk");
            forward_kinematics(&back, &mut d2, &q).expect("fk");
            for (f, _) in m.frames.iter().enumerate() {
                let (a, b) = (frame_placement(&m, &d1, f), frame_placement(&back, &d2, f));
                for i in 0..3 {
                    assert!((a.translation[i] - b.translation[i]).abs() < 1e-12);
                }
            }
        }
        assert_eq!(
            back.reference_configuration("half_sitting").expect("hs"),
            m.reference_configuration("half_sitting").expect("hs")
        );
        assert_eq!(back.disabled_collisions, m.disabled_collisions);
    }
}

#[test]
fn anthropometric_scaling_follows_the_table() {
    let a = AnthropometricParams::from_height_mass(1.741, 73.0).expect("params");
    // At the table's own stature, lengths are the table's (De Leva male thigh 422.2 mm).
    assert!((a.thigh - 0.4222).abs() < 1e-12);
    let m = a.model().expect("model");
    // Mass fractions sum to 100 %: the model's mass is the input mass (to rounding).
    assert!((m.total_mass() - 73.0).abs() < 1e-9, "{}", m.total_mass());
    let thigh = &m.bodies[m.joint_id("leg_left_3_joint").expect("joint")];
    assert!((thigh.inertia.mass - 0.1416 * 73.0).abs() < 1e-12);
    assert!(AnthropometricParams::from_height_mass(-1.0, 70.0).is_err());
    assert!(matches!(
        AnthropometricParams::from_height_mass(1.7, f64::NAN),
        Err(ModelError::InvalidValue { what: "mass", .. })
    ));
}

fn tiny_urdf(joint_type: &str, child_inertial: bool, collision: &str) -> String {
    let inertial = if child_inertial {
        r#"<inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#
    } else {
        ""
    };
    format!(
        r#"<?xml version="1.0"?>
<robot name="tiny">
  <link name="a"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="b">{inertial}{collision}</link>
  <joint name="j" type="{joint_type}">
    <parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>"#
    )
}

fn load_str(text: &str) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_str(
        text,
        "tiny.urdf",
        None,
        &PackageResolver::default(),
        RootJoint::FreeFlyer,
    )
}

#[test]
fn loading_errors_are_typed() {
    assert!(load_str(&tiny_urdf("revolute", true, "")).is_ok());
    assert!(
        load_str(&tiny_urdf("fixed", false, "")).is_ok(),
        "fixed children need no inertial"
    );
    // Malformed XML: the position is reported.
    let bad = tiny_urdf("revolute", true, "").replace("<child link=\"b\"/>", "<child link=\"b\">");
    match load_str(&bad) {
        Err(ModelError::Xml { file, line, .. }) => {
            assert_eq!((file.as_str(), line), ("tiny.urdf", 9))
        } // </joint> closes the unclosed <child>
        other => panic!("expected Xml, got {other:?}"),
    }
    // Unknown and unsupported joint types.
    match load_str(&tiny_urdf("revolving", true, "")) {
        Err(ModelError::UnknownJointType {
            joint, joint_type, ..
        }) => {
            assert_eq!((joint.as_str(), joint_type.as_str()), ("j", "revolving"))
        }
        other => panic!("expected UnknownJointType, got {other:?}"),
    }
    assert!(matches!(
        load_str(&tiny_urdf("floating", true, "")),
        Err(ModelError::UnknownJointType { .. })
    ));
    // A moving child link with no inertial.
    assert!(
        matches!(load_str(&tiny_urdf("revolute", false, "")), Err(ModelError::MissingInertial { link, .. }) if link == "b")
    );
    // A missing collision mesh is a warning naming the link and the URI: the kinematic model loads,
    // without that geometry.
    let mesh = r#"<collision><geometry><mesh filename="package://nopkg/meshes/b.stl"/></geometry></collision>"#;
    let m = load_str(&tiny_urdf("revolute", true, mesh)).expect("loads without the mesh");
    assert!(m.geometries.is_empty());
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    let w = &m.warnings[0].message;
    assert!(
        w.contains("links b") && w.contains("package://nopkg/meshes/b.stl"),
        "{w}"
    );
    // Missing file.
    let missing = RobotModel::from_urdf_file(
        "/nonexistent/robot.urdf",
        &PackageResolver::default(),
        RootJoint::Fixed,
    );
    assert!(matches!(missing, Err(ModelError::MissingFile { .. })));
    assert!(matches!(
        Srdf::from_file("/nonexistent/robot.srdf"),
        Err(ModelError::MissingFile { .. })
    ));
    // Two roots.
    let two = tiny_urdf("revolute", true, "")
        .replace("<link name=\"a\">", "<link name=\"z\"/><link name=\"a\">");
    assert!(matches!(load_str(&two), Err(ModelError::BadTree { .. })));
    // Reference configuration naming an unknown joint, and a bad value.
    let mut m = load_str(&tiny_urdf("revolute", true, "")).expect("loads");
    let srdf = r#"<robot name="tiny"><group_state name="s" group="all"><joint name="elbow" value="0.1"/></group_state></robot>"#;
    let s = Srdf::from_str(srdf, "tiny.srdf").expect("parses");
    // An unknown joint is skipped with one warning listing every such entry.
    m.apply_srdf(&s).expect("unknown joints are skipped");
    assert_eq!(m.reference_configuration("s").expect("kept"), m.neutral());
    let w = m.warnings.last().expect("a warning");
    assert_eq!(w.file, "tiny.srdf");
    assert!(w.message.contains("s/elbow"), "{}", w.message);
    let s = Srdf::from_str(
        &srdf.replace("elbow", "j").replace("0.1", "0.1 0.2"),
        "tiny.srdf",
    )
    .expect("parses");
    assert!(matches!(
        m.apply_srdf(&s),
        Err(ModelError::BadJointValue { expected: 1, .. })
    ));
    assert!(matches!(
        Srdf::from_str("<robot><group_state", "x.srdf"),
        Err(ModelError::Xml { .. })
    ));
    // Lookups and dimensions.
    assert!(matches!(m.frame_id("nope"), Err(ModelError::UnknownFrame { name }) if name == "nope"));
    assert!(matches!(
        m.reference_configuration("nope"),
        Err(ModelError::UnknownConfiguration { .. })
    ));
    let mut d = RobotData::new(&m);
    assert!(matches!(
        center_of_mass(&m, &mut d, &[0.0; 3]),
        Err(ModelError::DimensionMismatch {
            expected: 8,
            got: 3,
            ..
        })
    ));
}

#[test]
fn meshes_resolve_and_bad_meshes_are_typed() {
    // A unit tetrahedron as binary STL in a package folder; a garbage file next to it.
    let dir = std::env::temp_dir().join(format!("stride-model-test-{}", std::process::id()));
    let pkg = dir.join("mypkg/meshes");
    std::fs::create_dir_all(&pkg).expect("tmp");
    let tri = |a: [f32; 3], b: [f32; 3], c: [f32; 3]| {
        let mut v = vec![0u8; 12];
        for p in [a, b, c] {
            for x in p {
                v.extend_from_slice(&x.to_le_bytes());
            }
        }
        v.extend_from_slice(&[0, 0]);
        v
    };
    let (o, x, y, z) = ([0.0; 3], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]);
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&4u32.to_le_bytes());
    for t in [tri(o, y, x), tri(o, x, z), tri(o, z, y), tri(x, y, z)] {
        stl.extend(t);
    }
    std::fs::write(pkg.join("b.stl"), &stl).expect("write");
    std::fs::write(pkg.join("junk.stl"), b"not a mesh").expect("write");
    let resolver = PackageResolver::new([dir.clone()]);
    let mesh = |f: &str| {
        format!(
            r#"<collision><geometry><mesh filename="package://mypkg/meshes/{f}"/></geometry></collision>"#
        )
    };
    let text = tiny_urdf("revolute", true, &mesh("b.stl"));
    let m = RobotModel::from_urdf_str(&text, "tiny.urdf", None, &resolver, RootJoint::Fixed)
        .expect("mesh resolves");
    assert_eq!(m.geometries.len(), 1);
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("hull");
    assert_eq!(c.objects.len(), 1);
    let text = tiny_urdf("revolute", true, &mesh("junk.stl"));
    let m = RobotModel::from_urdf_str(&text, "tiny.urdf", None, &resolver, RootJoint::Fixed)
        .expect("file exists");
    assert!(matches!(
        CollisionModel::new(&m, &CollisionSettings::default()),
        Err(ModelError::BadMesh { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn models_are_send_and_sync_for_rayon() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<RobotModel>();
    assert_send_sync::<CollisionModel>();
    assert_send_sync::<RobotData>();
}

fn run_inspect(args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .arg("inspect")
        .args(args)
        .output()
        .expect("stride runs");
    assert!(
        out.status.success(),
        "stride inspect failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn cli_inspect_builtin_and_talos() {
    let j = run_inspect(&["--robot", "talos"]);
    assert_eq!(j["nq"], 35);
    assert!((j["total_mass"].as_f64().expect("mass") - 93.0).abs() < 1e-9);
    let frames = j["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), 4);
    // Feet flat at z = 0 in half-sitting, and the CoM seen from the left foot is the CoM minus the
    // foot position (identity rotation): rounding-level agreement.
    let com: Vec<f64> = (0..3).map(|i| j["com"][i].as_f64().expect("com")).collect();
    let f = &frames[0];
    assert_eq!(f["name"], "left_foot");
    for i in 0..3 {
        let t = f["translation"][i].as_f64().expect("t");
        let c = f["com_in_frame"][i].as_f64().expect("c");
        assert!((com[i] - t - c).abs() < 1e-12);
    }
    // Errors are reported, not panics: non-zero exit and a message.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["inspect", "--robot", "hrp2", "--frames", "nope"])
        .output()
        .expect("stride runs");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown frame `nope`"));

    let Some(root) = shared_robots() else {
        return;
    };
    let dir = root.join("example-robot-data/robots/talos_data");
    let (urdf, srdf) = (
        dir.join("robots/talos_reduced.urdf"),
        dir.join("srdf/talos.srdf"),
    );
    let j = run_inspect(&[
        "--urdf",
        urdf.to_str().expect("path"),
        "--srdf",
        srdf.to_str().expect("path"),
        "--config",
        "half_sitting",
        "--package-root",
        root.to_str().expect("path"),
        "--frames",
        "left_sole_link",
        "--base",
        "0,0,1.01927",
    ]);
    // Same reference figures as `talos_reference_figures`, through the CLI (1e-6).
    assert!((j["total_mass"].as_f64().expect("mass") - 90.272192).abs() < 1e-6);
    for (i, r) in [-0.0031639, 0.0012374, 0.8766814].iter().enumerate() {
        assert!((j["com"][i].as_f64().expect("com") - r).abs() < 1e-6);
    }
    for (i, r) in [0.0056831, -0.0850771, 0.8765394].iter().enumerate() {
        assert!((j["frames"][0]["com_in_frame"][i].as_f64().expect("c") - r).abs() < 1e-6);
    }
}

/// The built-in presets are calibrated to their robots: the half-sitting CoM height above the soles
/// is the published one (TALOS URDF 0.8767 m, HRP-2 0.81 m; exact up to rounding, 1e-9 m, since the
/// payload is solved in closed form), the top of the head with straight legs is at the stature
/// (1e-12: a sum of lengths), the total mass is kept (the payload is moved, not added), HRP-2's hips
/// sit 0.6487 m above its soles at half-sitting (HRP-2's known waist height, an independent check of
/// its leg lengths and angles, to 0.1 mm), and the TALOS class carries the TALOS URDF's leg and waist
/// efforts (compared joint by joint when ../shared is present).
#[test]
fn builtin_presets_are_calibrated() {
    for (p, stature, mass, com) in [
        (HumanoidPreset::Hrp2, 1.539, 58.0, 0.81),
        (HumanoidPreset::Talos, 1.75, 93.0, 0.8767),
    ] {
        let a = AnthropometricParams::preset(p);
        let m = a.model().expect("model");
        eprintln!("{p:?}: payload {:.4} of the mass", a.payload);
        assert!(a.payload.abs() < 0.1, "{p:?} payload {}", a.payload);
        assert!((m.total_mass() - mass).abs() < 1e-9, "{p:?} mass");
        let q = m
            .reference_configuration("half_sitting")
            .expect("hs")
            .to_vec();
        let mut d = RobotData::new(&m);
        let c = center_of_mass(&m, &mut d, &q).expect("com");
        assert!((c[2] - com).abs() < 1e-9, "{p:?} CoM height {}", c[2]);
        if p == HumanoidPreset::Hrp2 {
            let hip = d.body_placements[m.joint_id("leg_left_1_joint").expect("hip")].translation;
            assert!((hip[2] - 0.6487).abs() < 1e-4, "hip height {}", hip[2]);
        }
        // Straight legs, soles on the ground: the head's top at the stature.
        let mut straight = m.neutral();
        forward_kinematics(&m, &mut d, &straight).expect("fk");
        let sole = frame_placement(&m, &d, m.frame_id("left_foot").expect("sole"));
        straight[2] = -sole.translation[2];
        forward_kinematics(&m, &mut d, &straight).expect("fk");
        let head = frame_placement(&m, &d, m.frame_id("head_link").expect("head"));
        assert!(
            (head.translation[2] + a.head - stature).abs() < 1e-12,
            "{p:?} stature {}",
            head.translation[2] + a.head
        );
    }
    let Some(urdf) = talos(false) else {
        return;
    };
    let builtin = RobotModel::builtin(HumanoidPreset::Talos).expect("builtin");
    let mut compared = 0;
    for j in &builtin.joints {
        if !(j.name.starts_with("leg_") || j.name.starts_with("torso_")) {
            continue;
        }
        let k = urdf.joint_id(&j.name).expect("same joint names");
        assert_eq!(
            builtin.effort_limits[j.idx_v], urdf.effort_limits[urdf.joints[k].idx_v],
            "{}",
            j.name
        );
        compared += 1;
    }
    assert_eq!(compared, 14);
}
