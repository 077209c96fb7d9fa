use robotics::collision::*;
use robotics::model::*;
fn main() {
    let shared = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/robots");
    let urdf = format!("{shared}/example-robot-data/robots/talos_data/robots/talos_reduced.urdf");
    let srdf = format!("{shared}/example-robot-data/robots/talos_data/srdf/talos.srdf");
    let mut talos = RobotModel::from_urdf_file(&urdf, &PackageResolver::new([shared]), RootJoint::FreeFlyer).unwrap();
    talos.apply_srdf(&Srdf::from_file(&srdf).unwrap()).unwrap();
    let plain = RobotModel::from_urdf_file(&urdf, &PackageResolver::new([shared]), RootJoint::FreeFlyer).unwrap();
    let models = vec![("talos", talos), ("b-talos", RobotModel::builtin(HumanoidPreset::Talos).unwrap()), ("b-hrp2", RobotModel::builtin(HumanoidPreset::Hrp2).unwrap())];
    for (name, m) in &models {
        let cm = CollisionModel::new(m, &CollisionSettings::default()).unwrap();
        let mut cd = CollisionData::new(m, &cm);
        let hs = m.reference_configuration("half_sitting").unwrap().to_vec();
        let set = |q: &mut Vec<f64>, j: &str, v: f64| { let i = m.joint_id(j).unwrap(); q[m.joints[i].idx_q] = v; };
        for knee in [2.0, 2.6, 2.9, 3.1] {
            let mut q = hs.clone();
            set(&mut q, "leg_left_4_joint", knee);
            let c: Vec<_> = cm.all_collisions(m, &mut cd, &q).unwrap().into_iter().map(|p| (p.link_a, p.link_b)).collect();
            println!("{name} knee {knee}: {c:?}");
        }
        for (a2, a3, a4) in [(-0.3, 0.0, -1.6), (-0.6, 0.0, 0.0), (0.0, 1.5, -2.0), (0.2, -1.5, -2.0), (-0.2, 1.2, -1.8)] {
            let mut q = hs.clone();
            if name.starts_with("b-") {
                set(&mut q, "arm_left_1_joint", -1.2);
                set(&mut q, "arm_left_2_joint", a2);
                set(&mut q, "arm_left_3_joint", a3);
                set(&mut q, "arm_left_4_joint", a4);
            } else {
                set(&mut q, "arm_left_2_joint", a2);
                set(&mut q, "arm_left_3_joint", a3);
                set(&mut q, "arm_left_4_joint", a4);
            }
            let c: Vec<_> = cm.all_collisions(m, &mut cd, &q).unwrap().into_iter().map(|p| (p.link_a, p.link_b)).collect();
            println!("{name} arm {a2} {a3} {a4}: {c:?}");
        }
        let u: Vec<_> = unfiltered_collisions(m, &cm, &mut cd, &hs).unwrap().into_iter().map(|p| (p.link_a, p.link_b)).collect();
        println!("{name} unfiltered at hs: {} {:?}", u.len(), &u[..u.len().min(8)]);
    }
    let cm = CollisionModel::new(&plain, &CollisionSettings::default()).unwrap();
    let mut cd = CollisionData::new(&plain, &cm);
    let hs = models[0].1.reference_configuration("half_sitting").unwrap().to_vec();
    println!("no srdf at hs: {:?}", cm.all_collisions(&plain, &mut cd, &hs).unwrap().len());
}
