use robotics::collision::*;
use robotics::kinematics::*;
use robotics::model::*;
fn main() {
    for p in [HumanoidPreset::Hrp2, HumanoidPreset::Talos] {
        let m = RobotModel::builtin(p).unwrap();
        let q = m.reference_configuration("half_sitting").unwrap().to_vec();
        let mut d = RobotData::new(&m);
        let c = center_of_mass(&m, &mut d, &q).unwrap();
        println!("{:?} mass {} nq {} com {:?} base {:?}", p, m.total_mass(), m.nq, c, &q[..3]);
        update_frame_placements(&m, &mut d);
        for f in ["left_foot", "right_foot", "left_hand", "right_hand"] {
            let pl = d.frame_placements[m.frame_id(f).unwrap()];
            println!("  {f} {:?} {:?}", pl.translation, pl.rotation);
        }
        let cm = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
        let mut cd = CollisionData::new(&m, &cm);
        println!("  counts {:?} hs {:?}", cm.counts, cm.all_collisions(&m, &mut cd, &q).unwrap());
        println!("  unfiltered {:?}", unfiltered_collisions(&m, &cm, &mut cd, &q).unwrap().iter().map(|p| (p.link_a.clone(), p.link_b.clone())).collect::<Vec<_>>());
        let t = std::time::Instant::now();
        println!("  rate {} ({:?})", robotics::sampling::collision_free_rate(&m, &cm, 2000, 1).unwrap(), t.elapsed());
    }
    let shared = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/robots");
    let urdf = format!("{shared}/example-robot-data/robots/talos_data/robots/talos_reduced.urdf");
    let srdf = format!("{shared}/example-robot-data/robots/talos_data/srdf/talos.srdf");
    let mut m = RobotModel::from_urdf_file(&urdf, &PackageResolver::new([shared]), RootJoint::FreeFlyer).unwrap();
    m.apply_srdf(&Srdf::from_file(&srdf).unwrap()).unwrap();
    let cm = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
    let t = std::time::Instant::now();
    println!("talos rate {} ({:?})", robotics::sampling::collision_free_rate(&m, &cm, 2000, 1).unwrap(), t.elapsed());
    let cm = CollisionModel::new(&m, &CollisionSettings{use_disabled_pairs: true, skip_adjacent: false}).unwrap();
    println!("talos rate no-adj-skip {}", robotics::sampling::collision_free_rate(&m, &cm, 2000, 1).unwrap());
}
