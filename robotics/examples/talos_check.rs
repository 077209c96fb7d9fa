use robotics::collision::*;
use robotics::kinematics::*;
use robotics::model::*;
fn main() {
    let shared = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/robots");
    let urdf = format!("{shared}/example-robot-data/robots/talos_data/robots/talos_reduced.urdf");
    let srdf = format!("{shared}/example-robot-data/robots/talos_data/srdf/talos.srdf");
    let mut m = RobotModel::from_urdf_file(&urdf, &PackageResolver::new([shared]), RootJoint::FreeFlyer).unwrap();
    m.apply_srdf(&Srdf::from_file(&srdf).unwrap()).unwrap();
    let q = m.reference_configuration("half_sitting").unwrap().to_vec();
    let mut d = RobotData::new(&m);
    println!("mass {} nq {} nv {}", m.total_mass(), m.nq, m.nv);
    println!("com {:?}", center_of_mass(&m, &mut d, &q).unwrap());
    let f = m.frame_id("left_sole_link").unwrap();
    println!("sole {:?}", frame_placement(&m, &d, f).translation);
    println!("com in sole {:?}", com_in_frame(&m, &mut d, &q, f).unwrap());
    let t = std::time::Instant::now();
    let c = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
    println!("cm built {:?} {:?}", t.elapsed(), c.counts);
    let c2 = CollisionModel::new(&m, &CollisionSettings{use_disabled_pairs: true, skip_adjacent: false}).unwrap();
    println!("{:?}", c2.counts);
    let mut cd = CollisionData::new(&m, &c);
    println!("half sitting {:?}", c.all_collisions(&m, &mut cd, &q).unwrap());
}
