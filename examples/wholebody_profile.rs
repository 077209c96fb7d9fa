//! Where one whole-body control step's time goes (issue 21's speed bars), on TALOS along
//! `stairs-handrail-15cm`: forward passes, the task kinematics (frame Jacobians and motions, CoM
//! Jacobian and motion, centroidal momentum), the self-collision proximities, the hierarchical QP
//! (cumulatively by level), the rest of the step (task assembly), the integration, and the whole
//! 36 s motion at 200 Hz.
//!
//! Every figure is a mean over 200 consecutive mid-motion samples of each sample's fastest time over
//! several sweeps (the hierarchical QP of each sample: the fastest of several solves in a row): the
//! minimum is what the code costs when nothing else runs, the figure to compare between versions on
//! a shared machine (criterion's medians are in `cargo bench --bench lib --
//! wholebody`).
//!
//! Run with `cargo run --release --example wholebody_profile`.
use std::hint::black_box;
use std::time::Instant;

use robotics::collision::{CollisionData, CollisionModel, CollisionSettings};
use robotics::kinematics::{
    ReferenceFrame, centroidal_momentum_motion, com_motion, forward_kinematics, frame_motion,
    integrate_exponential, update_com_jacobian, update_frame_jacobian, update_velocities,
};
use robotics::model::RobotData;
use robotics::wholebody::{HierarchicalQp, WholeBody, WholeBodySettings};

#[path = "../benches/robots.rs"]
mod robots;

/// Sweeps over the samples.
const SWEEPS: usize = 15;
/// Consecutive samples per sweep.
const SAMPLES: usize = 200;

/// [`SWEEPS`] runs of `f` over the sample indices in turn: the mean over the samples of each
/// sample's fastest time (µs). Timed one sample at a time, so that a sweep the scheduler interrupts
/// costs only the samples it interrupted.
fn per_sample(mut f: impl FnMut(usize)) -> f64 {
    let mut best = [f64::INFINITY; SAMPLES];
    for _ in 0..SWEEPS {
        for (k, b) in best.iter_mut().enumerate() {
            let t = Instant::now();
            f(k);
            *b = b.min(t.elapsed().as_secs_f64());
        }
    }
    best.iter().sum::<f64>() / SAMPLES as f64 * 1e6
}

/// Per sample, the fastest of [`SWEEPS`] solves in a row of its hierarchy (µs): with the solver's
/// memory in cache, as in a run (200 solvers in turn would not fit).
fn per_solve(hqps: &mut [HierarchicalQp]) -> f64 {
    let mut total = 0.0;
    for h in hqps.iter_mut() {
        let mut best = f64::INFINITY;
        for _ in 0..SWEEPS {
            let t = Instant::now();
            black_box(h.solve());
            best = best.min(t.elapsed().as_secs_f64());
        }
        total += best;
    }
    total / hqps.len() as f64 * 1e6
}

fn main() {
    let (model, name) = robots::talos();
    let plan = robots::handrail_plan(&model, name);
    let ws = WholeBodySettings::default();
    let mut wb = WholeBody::new(&model, &plan, &ws, &[]).expect("whole body");
    let motion = wb.run().expect("motion");
    let k0 = motion.times.len() / 2;
    let t = &motion.times[k0..k0 + SAMPLES];
    let q = &motion.configurations[k0..k0 + SAMPLES];
    let v = &motion.velocities[k0..k0 + SAMPLES];
    let m = wb.model().clone();
    let frames: Vec<usize> = wb.trajectories().map(|(f, _)| f).collect();
    println!(
        "TALOS {name} (nv = {}), stairs-handrail-15cm, samples {k0}..{} of {}, fastest of {SWEEPS} sweeps, per sample:",
        m.nv,
        k0 + SAMPLES,
        motion.times.len()
    );

    let mut data = RobotData::new(&m);
    let fk = per_sample(|k| {
        forward_kinematics(&m, &mut data, &q[k]).unwrap();
        update_velocities(&m, &mut data, &v[k]).unwrap();
    });
    let tasks = per_sample(|k| {
        forward_kinematics(&m, &mut data, &q[k]).unwrap();
        update_velocities(&m, &mut data, &v[k]).unwrap();
        for &f in &frames {
            black_box(frame_motion(&m, &data, f).unwrap());
            black_box(
                update_frame_jacobian(&m, &mut data, f, ReferenceFrame::WorldAligned).unwrap(),
            );
        }
        black_box(centroidal_momentum_motion(&m, &data));
        black_box(com_motion(&m, &data));
        black_box(update_com_jacobian(&m, &mut data));
    }) - fk;
    let activation = ws.collision_avoidance.map_or(0.02, |c| c.activation);
    let cm = CollisionModel::new(&m, &CollisionSettings::default()).expect("collision");
    let mut near = Vec::with_capacity(cm.pairs.len());
    let mut pairs = 0;
    let collisions = {
        let mut cd = CollisionData::new(&m, &cm);
        per_sample(|k| {
            forward_kinematics(&m, &mut data, &q[k]).unwrap();
            cm.place(&data.body_placements, &mut cd);
            cm.proximities(&mut cd, activation, &mut near);
            pairs += near.len();
        }) - fk
    };
    let step = per_sample(|k| {
        black_box(wb.step(t[k], &q[k], &v[k]).unwrap());
    });
    // The hierarchy of each sample's step, solved again; cumulatively by level (the levels below
    // emptied).
    let mut hqps = Vec::with_capacity(SAMPLES);
    for k in 0..SAMPLES {
        wb.step(t[k], &q[k], &v[k]).unwrap();
        hqps.push(wb.hqp().clone());
    }
    let levels = hqps[0].levels();
    let mut cumulative = Vec::with_capacity(levels);
    for upto in 0..levels {
        let mut cut: Vec<_> = hqps.clone();
        for h in &mut cut {
            for l in upto + 1..levels {
                h.level_mut(l, 0);
            }
        }
        cumulative.push(per_solve(&mut cut));
    }
    let hqp = cumulative[levels - 1];
    let mut next = q[0].clone();
    let delta = vec![1e-3; m.nv];
    let integration = per_sample(|k| {
        integrate_exponential(&m, &q[k], &delta, &mut next).unwrap();
        black_box(&next);
    });
    println!("  forward kinematics and velocities  {fk:8.1} µs");
    println!("  task kinematics (J, J̇v, CoM, A_g)  {tasks:8.1} µs");
    println!(
        "  self-collision proximities         {collisions:8.1} µs  ({:.1} pairs within {activation} m)",
        pairs as f64 / (SAMPLES * SWEEPS) as f64
    );
    let mut prev = 0.0;
    for (l, c) in cumulative.iter().enumerate() {
        println!("  hierarchical QP level {l}            {:8.1} µs", c - prev);
        prev = *c;
    }
    println!("  hierarchical QP, all levels        {hqp:8.1} µs");
    println!(
        "  rest of the step (task assembly)   {:8.1} µs",
        step - fk - tasks - collisions - hqp
    );
    println!("  control step (wb.step)             {step:8.1} µs");
    println!("  integration on the manifold        {integration:8.1} µs");
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t0 = Instant::now();
        black_box(wb.run().expect("motion"));
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!(
        "  whole motion ({} samples, report)  {best:8.3} s",
        motion.times.len()
    );
}
