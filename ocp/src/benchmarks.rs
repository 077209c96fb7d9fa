//! Benchmark problems used by the criterion benches, the `--release` reports and the tests: the
//! centroidal-like model of thesis eq. 4.5 and the chain of masses of the acados/qpOASES NMPC papers.
use crate::{Affine, Cone, Dynamics, Function, Phase, Problem, Scalar};

/// Centroidal-like dynamics (thesis eq. 4.5) with unit mass: state `(c, ċ, L)`, control `(f, τ)`,
/// `c̈ = f + g`, `L̇ = τ - c × f`.
#[derive(Debug, Clone, Copy)]
pub struct CentroidalLike;

impl Dynamics for CentroidalLike {
    fn nx(&self) -> usize {
        9
    }
    fn nu(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let (c, f) = (&x[0..3], &u[0..3]);
        dx[0] = x[3];
        dx[1] = x[4];
        dx[2] = x[5];
        dx[3] = f[0];
        dx[4] = f[1];
        dx[5] = f[2] - 9.81;
        dx[6] = u[3] - (c[1] * f[2] - c[2] * f[1]);
        dx[7] = u[4] - (c[2] * f[0] - c[0] * f[2]);
        dx[8] = u[5] - (c[0] * f[1] - c[1] * f[0]);
    }
}

/// Residual `(c̈, L̇)` of the centroidal-like model (the thesis's regularization terms).
#[derive(Debug, Clone, Copy)]
pub struct AccelerationRates;

impl Function for AccelerationRates {
    fn dim(&self) -> usize {
        6
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], out: &mut [D]) {
        // c̈ = f + g and L̇ = τ - c × f, written directly (no full dynamics evaluation).
        let (c, f) = (&x[0..3], &u[0..3]);
        out[0] = f[0];
        out[1] = f[1];
        out[2] = f[2] - 9.81;
        out[3] = u[3] - (c[1] * f[2] - c[2] * f[1]);
        out[4] = u[4] - (c[2] * f[0] - c[0] * f[2]);
        out[5] = u[5] - (c[0] * f[1] - c[1] * f[0]);
    }
}

/// A 6-D Lorentz cone on the control, shaped like an inner CWC approximation:
/// `(0.3 (f_z + 0.5 (f_x + f_y)), f_x, f_y, τ / 0.2) ∈ SOC(6)`.
pub fn wrench_cone() -> Affine {
    let cols = 15;
    let mut a = vec![0.0; 6 * cols];
    a[9] = 0.15;
    a[10] = 0.15;
    a[11] = 0.3;
    a[cols + 9] = 1.0;
    a[2 * cols + 10] = 1.0;
    a[3 * cols + 12] = 5.0;
    a[4 * cols + 13] = 5.0;
    a[5 * cols + 14] = 5.0;
    Affine::new(6, cols, a, vec![0.0; 6]).expect("consistent sizes")
}

/// Rest at a CoM position: `(c - c_f, ċ, L)`.
#[derive(Debug, Clone, Copy)]
pub struct RestAt(pub [f64; 3]);

impl Function for RestAt {
    fn dim(&self) -> usize {
        9
    }
    fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
        for i in 0..3 {
            g[i] = x[i] - self.0[i];
        }
        g[3..9].copy_from_slice(&x[3..9]);
    }
}

/// The centroidal-like benchmark: move the CoM 0.5 m forward in `intervals / 10` seconds, from rest to
/// rest, with 4 RK4 substeps, least-squares costs on `(c̈, L̇)` and one 6-D SOC per node.
pub fn centroidal_problem(intervals: usize) -> Problem {
    let x0 = [0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    Problem::builder()
        .phase(
            Phase::new("move", CentroidalLike, intervals)
                .substeps(4)
                .duration(intervals as f64 / 10.0)
                .running_least_squares("accelerations", AccelerationRates, &[10.0; 6])
                .path_constraint("wrench cone", wrench_cone(), Cone::SecondOrder(6))
                .terminal_constraint("rest", RestAt([0.5, 0.0, 0.9]), Cone::Zero(9)),
        )
        .initial_state(&x0)
        .build()
        .expect("a valid benchmark problem")
}

/// The chain of masses: one end fixed at the origin, `masses - 2` free masses (position and
/// velocity), the last mass's position driven by its velocity (the 3 controls).
#[derive(Debug, Clone, Copy)]
pub struct Chain {
    /// Number of masses, both ends included (at least 3).
    pub masses: usize,
    /// Rest length of each link (m).
    pub rest_length: f64,
    /// Spring constant (N/m).
    pub stiffness: f64,
    /// Mass of each point (kg).
    pub mass: f64,
}

impl Chain {
    /// The benchmark's figures: 4 masses, rest length 0.033, stiffness 1.0, mass 0.03.
    pub fn benchmark() -> Self {
        Self {
            masses: 4,
            rest_length: 0.033,
            stiffness: 1.0,
            mass: 0.03,
        }
    }
    fn free(&self) -> usize {
        self.masses - 2
    }
}

impl Dynamics for Chain {
    fn nx(&self) -> usize {
        6 * self.free() + 3
    }
    fn nu(&self) -> usize {
        3
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        let nf = self.free();
        let pos = |j: usize, k: usize| -> D {
            // Mass 0 is the fixed end, 1..=nf the free masses, nf + 1 the controlled end.
            if j == 0 {
                D::from(0.0)
            } else if j <= nf {
                x[3 * (j - 1) + k]
            } else {
                x[6 * nf + k]
            }
        };
        // Spring force on mass j from the link (j, j + 1): D (1 - L / |d|) d.
        let link = |j: usize| -> [D; 3] {
            let d = [
                pos(j + 1, 0) - pos(j, 0),
                pos(j + 1, 1) - pos(j, 1),
                pos(j + 1, 2) - pos(j, 2),
            ];
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let s = (-(len.recip() * self.rest_length) + 1.0) * self.stiffness;
            [d[0] * s, d[1] * s, d[2] * s]
        };
        for j in 1..=nf {
            let (fa, fb) = (link(j - 1), link(j));
            for k in 0..3 {
                dx[3 * (j - 1) + k] = x[3 * nf + 3 * (j - 1) + k];
                let g = if k == 2 { -9.81 } else { 0.0 };
                dx[3 * nf + 3 * (j - 1) + k] = (fb[k] - fa[k]) * (1.0 / self.mass) + g;
            }
        }
        for k in 0..3 {
            dx[6 * nf + k] = u[k];
        }
    }
}

/// Residual `(x - x_ref, u)` for tracking.
#[derive(Debug, Clone)]
pub struct Tracking {
    /// Reference state.
    pub reference: Vec<f64>,
    /// Number of controls.
    pub nu: usize,
}

impl Function for Tracking {
    fn dim(&self) -> usize {
        self.reference.len() + self.nu
    }
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        let nx = self.reference.len();
        for i in 0..nx {
            r[i] = x[i] - self.reference[i];
        }
        r[nx..].copy_from_slice(&u[..self.nu]);
    }
}

/// The chain state with every mass on the segment from the origin to `end`, at rest.
pub fn chain_line(chain: &Chain, end: [f64; 3]) -> Vec<f64> {
    let nf = chain.free();
    let mut x = vec![0.0; chain.nx()];
    for j in 1..=nf {
        for k in 0..3 {
            x[3 * (j - 1) + k] = end[k] * j as f64 / (nf + 1) as f64;
        }
    }
    x[6 * nf..6 * nf + 3].copy_from_slice(&end);
    x
}

/// The chain-of-masses NMPC problem: N = 50 intervals of 0.2 s, RK4 with 2 substeps, tracking of the
/// straight chain ending at (1, 0, 0) from `x0`, the wall `y >= -0.1` on every mass, `|u| <= 1`.
pub fn chain_problem(x0: &[f64]) -> Problem {
    let chain = Chain::benchmark();
    let nx = chain.nx();
    let nf = chain.free();
    let reference = chain_line(&chain, [1.0, 0.0, 0.0]);
    let mut w = vec![25.0; nx];
    w.extend([1.0; 3]);
    // y coordinates of every mass: entries 1, 4, ... of the positions, and of the controlled end.
    let cols = nx + 3;
    let mut picks: Vec<(usize, f64, f64)> = (0..nf).map(|j| (3 * j + 1, 1.0, 0.1)).collect();
    picks.push((6 * nf + 1, 1.0, 0.1));
    let wall = Affine::select(cols, &picks).expect("indices in range");
    Problem::builder()
        .phase(
            Phase::new("chain", chain, 50)
                .substeps(2)
                .duration(50.0 * 0.2)
                .running_least_squares(
                    "tracking",
                    Tracking {
                        reference: reference.clone(),
                        nu: 3,
                    },
                    &w,
                )
                .terminal_least_squares("terminal", Tracking { reference, nu: 0 }, &vec![25.0; nx])
                .path_constraint("wall y >= -0.1", wall, Cone::Nonnegative(nf + 1))
                .control_bounds(&[-1.0; 3], &[1.0; 3]),
        )
        .initial_state(x0)
        .build()
        .expect("a valid benchmark problem")
}
