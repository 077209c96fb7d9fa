//! Centroidal wrench cone and its approximations.
use stride::robotics::cwc::validation::*;
use stride::robotics::cwc::*;

#[test]
fn explore() {
    for name in BUILTIN_NAMES {
        let cfg = builtin(name).unwrap();
        let phase = &cfg.sequence.phases[cfg.phase];
        let rays = WrenchRays::from_phase(phase, 4).unwrap();
        let t = std::time::Instant::now();
        let ap = LorentzApproximation::compute(&rays, &ApproxSettings::default()).unwrap();
        eprintln!(
            "{name}: {} contacts, refinements {} offset {:.2e} iters {} qp {} time {:?}",
            phase.contacts.len(),
            ap.refinements,
            ap.center_offset,
            ap.mvee_iterations,
            ap.qp_used,
            t.elapsed()
        );
        let bx = SampleBox::standing(phase, 90.0, 0.9);
        let t = std::time::Instant::now();
        let (rep, _) = containment(&rays, &ap, &bx, 500, 1, &[0.2, 0.3, 0.5]).unwrap();
        eprintln!("{:?} {:?}", rep, t.elapsed());
    }
}
