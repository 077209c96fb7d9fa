//! The plant of the closed loop: the centroidal model integrated by RK4, plus an external push at
//! the CoM.
use serde::{Deserialize, Serialize};

use super::*;

/// An external force applied at the CoM over a time window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Push {
    /// Force in the world frame (N).
    pub force: [f64; 3],
    /// Start time (s).
    pub start: f64,
    /// Duration (s).
    pub duration: f64,
}

impl Push {
    /// The push: 100 N along +y (lateral) for 0.1 s at t = 2 s.
    pub fn lateral(newtons: f64, start: f64, duration: f64) -> Self {
        Self {
            force: [0.0, newtons, 0.0],
            start,
            duration,
        }
    }

    pub(super) fn active(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }
}

/// The plant: eq. 4.5 plus an external acceleration of the CoM (a force at the CoM over the mass).
pub(super) struct Plant {
    pub(super) accel: [f64; 3],
}
impl Dynamics for Plant {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        NU
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (a, l) = wrench_rates(x, u);
        dx[..3].copy_from_slice(&x[3..6]);
        for i in 0..3 {
            dx[3 + i] = a[i] + self.accel[i];
        }
        dx[6..9].copy_from_slice(&l);
    }
}

/// Integrates the plant over `[t, t + dt]` under the wrench `u` and the push (split exactly at the push's
/// start and end).
pub fn plant_step(
    x: &[f64; NX],
    u: &[f64; NU],
    t: f64,
    dt: f64,
    push: Option<&Push>,
    mass: f64,
    substeps: usize,
) -> [f64; NX] {
    let mut cuts = vec![t, t + dt];
    if let Some(p) = push {
        for s in [p.start, p.start + p.duration] {
            if s > t && s < t + dt {
                cuts.push(s);
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    let mut state = x.to_vec();
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let mid = 0.5 * (a + b);
        let accel = match push {
            Some(p) if p.active(mid) => [p.force[0] / mass, p.force[1] / mass, p.force[2] / mass],
            _ => [0.0; 3],
        };
        let steps = ((substeps as f64 * (b - a) / dt).ceil() as usize).max(1);
        state = ocp::integrators::simulate(&Plant { accel }, &state, u, &[], b - a, steps);
    }
    let mut out = [0.0; NX];
    out.copy_from_slice(&state);
    out
}
