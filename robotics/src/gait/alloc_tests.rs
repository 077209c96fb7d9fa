//! The filters' hot paths do not allocate (the counting allocator is `crate::test_alloc`).
use super::{ComplementaryFilter, FilterSettings, KalmanFilter, KalmanSettings, Vec3};
use crate::test_alloc::allocations;

#[test]
fn the_filters_run_without_allocating() {
    let n = 2000;
    let c: Vec<Vec3> = (0..n).map(|k| [k as f64 * 1e-3, 0.0, 0.9]).collect();
    let a = vec![[0.0; 3]; n];
    let mut out = vec![[0.0; 3]; n];
    let kf = KalmanFilter::new(KalmanSettings::for_mass(70.0), 1000.0).unwrap();
    for offline in [false, true] {
        let cf = ComplementaryFilter::new(
            FilterSettings {
                offline,
                ..Default::default()
            },
            1000.0,
        )
        .unwrap();
        assert_eq!(
            allocations(|| cf.run(&c, &a, &c, &mut out).unwrap()),
            0,
            "complementary, offline {offline}"
        );
    }
    assert_eq!(
        allocations(|| kf.run(&c, &a, &c, &mut out).unwrap()),
        0,
        "Kalman"
    );
}
