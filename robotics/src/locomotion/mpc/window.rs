//! The window OCP of the controller: the plan's timeline as the window sees it (reference, contact
//! phase and kinematic boxes as functions of the clock state `τ`), and the window's dynamics, costs
//! and constraints.
use super::*;

/// The scenario data the window's node functions look up by absolute time (immutable but for the
/// window's end time).
#[derive(Debug)]
pub(super) struct Timeline {
    pub(super) dt: f64,
    /// Start times of the contact phases.
    pub(super) starts: Vec<f64>,
    /// Inner CWC rows of each contact phase.
    pub(super) cones: Vec<[[f64; 6]; 6]>,
    /// World-aligned CoM box of each contact phase (`lower`, `upper`).
    pub(super) boxes: Vec<([f64; 3], [f64; 3])>,
    /// Plan node times (strictly increasing) and states.
    pub(super) plan_t: Vec<f64>,
    pub(super) plan_x: Vec<[f64; NX]>,
    /// Plan controls: start time of each interval and its control.
    pub(super) plan_ut: Vec<f64>,
    pub(super) plan_u: Vec<[f64; NU]>,
    /// Rest control at the final CoM (held after the end).
    pub(super) rest_u: [f64; NU],
    /// `f64` bits of the current window's start time.
    pub(super) window_start: AtomicU64,
    /// `f64` bits of the current window's end time.
    pub(super) window_end: AtomicU64,
}

impl Timeline {
    pub(super) fn phase_at(&self, t: f64) -> usize {
        self.starts
            .partition_point(|&s| s <= t)
            .saturating_sub(1)
            .min(self.cones.len() - 1)
    }

    /// Whether `tau` is the window's last node.
    pub(super) fn is_last(&self, tau: f64) -> bool {
        tau >= f64::from_bits(self.window_end.load(Ordering::Relaxed)) - 0.25 * self.dt
    }

    /// Whether `tau` is the window's first node.
    pub(super) fn is_first(&self, tau: f64) -> bool {
        (tau - f64::from_bits(self.window_start.load(Ordering::Relaxed))).abs() < 0.25 * self.dt
    }

    pub(super) fn set_window(&self, start: f64, end: f64) {
        self.window_start.store(start.to_bits(), Ordering::Relaxed);
        self.window_end.store(end.to_bits(), Ordering::Relaxed);
    }

    /// The time whose contact set governs the control of the node at `tau`: the middle of the node's
    /// control interval (the last node reuses the last interval's control).
    pub(super) fn data_time(&self, tau: f64) -> f64 {
        if self.is_last(tau) {
            tau - 0.5 * self.dt
        } else {
            tau + 0.5 * self.dt
        }
    }

    /// The plan state at `tau`, linear between nodes (differentiable in `tau`), held outside the plan.
    pub(super) fn reference<D: Scalar>(&self, tau: D, out: &mut [D]) {
        let t = tau.re();
        let n = self.plan_t.len();
        if t <= self.plan_t[0] || t >= self.plan_t[n - 1] || n < 2 {
            let x = if t <= self.plan_t[0] {
                &self.plan_x[0]
            } else {
                &self.plan_x[n - 1]
            };
            for i in 0..NX {
                out[i] = D::from(x[i]);
            }
            return;
        }
        let j = self.plan_t.partition_point(|&s| s <= t) - 1;
        let (a, b) = (&self.plan_x[j], &self.plan_x[j + 1]);
        let h = self.plan_t[j + 1] - self.plan_t[j];
        let s = tau - self.plan_t[j];
        for i in 0..NX {
            out[i] = s * ((b[i] - a[i]) / h) + a[i];
        }
    }

    pub(super) fn reference_f64(&self, t: f64) -> [f64; NX] {
        let mut x = [0.0; NX];
        self.reference(t, &mut x);
        x
    }

    pub(super) fn plan_control(&self, t: f64) -> [f64; NU] {
        if t >= *self.plan_t.last().unwrap_or(&0.0) {
            return self.rest_u;
        }
        let j = self.plan_ut.partition_point(|&s| s <= t).saturating_sub(1);
        self.plan_u[j]
    }

    /// Box violation of the CoM `c` at time `t` (a control instant): against the boxes of the intervals
    /// before and after `t`, so that at a contact switch both stance sets count (as in the plan, whose
    /// junction nodes carry the boxes of both phases).
    pub(super) fn box_violation(&self, t: f64, c: &[f64]) -> f64 {
        [t - 0.5 * self.dt, t + 0.5 * self.dt]
            .iter()
            .map(|&s| {
                let (lo, hi) = &self.boxes[self.phase_at(s)];
                (0..3)
                    .map(|i| (lo[i] - c[i]).max(c[i] - hi[i]).max(0.0))
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    }
}

/// Window dynamics: eq. 4.5 and the clock `τ' = 1`.
pub(super) struct WindowDynamics;
impl Dynamics for WindowDynamics {
    fn nx(&self) -> usize {
        NXC
    }
    fn nu(&self) -> usize {
        NU
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (a, l) = wrench_rates(x, u);
        dx[..3].copy_from_slice(&x[3..6]);
        dx[3..6].copy_from_slice(&a);
        dx[6..9].copy_from_slice(&l);
        dx[9] = D::from(1.0);
    }
}

/// Running residual: `(c_ddot, l_dot, x - x*(τ))`.
pub(super) struct WindowResidual(pub(super) Arc<Timeline>);
impl Function for WindowResidual {
    fn dim(&self) -> usize {
        6 + NX
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        let (a, l) = wrench_rates(x, u);
        r[..3].copy_from_slice(&a);
        r[3..6].copy_from_slice(&l);
        self.0.reference(x[NX], &mut r[6..]);
        for i in 0..NX {
            r[6 + i] = x[i] - r[6 + i];
        }
    }
}

/// Terminal residual `x - x*(τ)`.
pub(super) struct WindowTerminal(pub(super) Arc<Timeline>);
impl Function for WindowTerminal {
    fn dim(&self) -> usize {
        NX
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], r: &mut [D]) {
        self.0.reference(x[NX], r);
        for i in 0..NX {
            r[i] = x[i] - r[i];
        }
    }
}

/// Inner CWC of the contact phase of the node's control interval: `rows u ∈ SOC(6)`.
///
/// The last node's control is the last interval's, already constrained at the node before: there the
/// rows are the constant `(1, 0, ..., 0)`, strictly inside the cone (a duplicated cone would only make
/// the QP degenerate).
pub(super) struct WindowCone(pub(super) Arc<Timeline>);
impl Function for WindowCone {
    fn dim(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], g: &mut [D]) {
        let tl = &self.0;
        let tau = x[NX].re();
        if tl.is_last(tau) {
            g[0] = D::from(1.0);
            for r in 1..6 {
                g[r] = D::from(0.0);
            }
            return;
        }
        let rows = &tl.cones[tl.phase_at(tl.data_time(x[NX].re()))];
        for r in 0..6 {
            let mut acc = D::from(0.0);
            for j in 0..6 {
                acc += u[j] * rows[r][j];
            }
            g[r] = acc;
        }
    }
}

/// Kinematic box: `upper - c >= 0`, `c - lower >= 0`.
///
/// At the first node the CoM is the measured one, which no decision can move: there the rows are the
/// constant 1 (a measured CoM outside the box would make every QP infeasible; the balance verdict reports
/// it instead).
pub(super) struct WindowBox(pub(super) Arc<Timeline>);
impl Function for WindowBox {
    fn dim(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        let tl = &self.0;
        let tau = x[NX].re();
        if tl.is_first(tau) {
            for v in g.iter_mut() {
                *v = D::from(1.0);
            }
            return;
        }
        // The boxes of the intervals on both sides of the node (both stance sets at a contact switch, as
        // in the plan and the verdict); their intersection is again a box.
        let (a, b) = (
            &tl.boxes[tl.phase_at(tau - 0.5 * tl.dt)],
            &tl.boxes[tl.phase_at(tau + 0.5 * tl.dt)],
        );
        for i in 0..3 {
            g[i] = -x[i] + a.1[i].min(b.1[i]);
            g[3 + i] = x[i] - a.0[i].max(b.0[i]);
        }
    }
}

/// The plan over the window starting at `t0` as a guess: node states with the clock, plan controls.
pub(super) fn window_guess(tl: &Timeline, n: usize, dt: f64, t0: f64) -> Guess {
    let states = (0..=n)
        .map(|i| {
            let t = t0 + i as f64 * dt;
            let mut x = tl.reference_f64(t).to_vec();
            x.push(t);
            x
        })
        .collect();
    let controls = (0..n)
        .map(|i| tl.plan_control(t0 + (i as f64 + 0.5) * dt).to_vec())
        .collect();
    Guess {
        phases: vec![PhaseGuess {
            states,
            controls,
            duration: n as f64 * dt,
        }],
        parameters: Vec::new(),
    }
}
