//! The standard problems, each written with the public API only, as short as it goes.
use std::f64::consts::PI;

use super::{Optimum, SuiteProblem};
use crate::{Cone, Guess, Phase, Problem, dynamics, function, terminal};

const INF: f64 = f64::INFINITY;

/// A guess with node states on the straight line from `start` to `end` and constant controls `u`
/// (each clipped into its bounds by [`Guess::new`] first, then overwritten).
fn line_guess(problem: &Problem, start: &[f64], end: &[f64], u: &[f64]) -> Guess {
    let mut guess = Guess::new(problem);
    for g in &mut guess.phases {
        let n = g.states.len() - 1;
        for (i, x) in g.states.iter_mut().enumerate() {
            let s = i as f64 / n as f64;
            for j in 0..x.len() {
                x[j] = start[j] + s * (end[j] - start[j]);
            }
        }
        for c in &mut g.controls {
            c.copy_from_slice(u);
        }
    }
    guess
}

/// Bryson-Denham: the double integrator from (0, 1) to (0, -1) in 1 s with `x <= 1/9`, least
/// `½∫u²`. A state constraint with a touching arc.
pub fn bryson_denham(n: usize) -> SuiteProblem {
    let problem = Problem::builder()
        .phase(
            Phase::new("arc", dynamics!(2, 1, |x, u, _p| [x[1], u[0]]), n)
                .state_names(&["x", "v"])
                .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[0.5])
                .bound("x", -INF, 1.0 / 9.0)
                .final_state(&[0.0, -1.0]),
        )
        .initial_state(&[0.0, 1.0])
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("bryson-denham/N={n}"),
        source: "A. E. Bryson, Y.-C. Ho, Applied Optimal Control (1975), sec. 3.11, example 1",
        features: "state constraint with a touching arc",
        problem,
        guess,
        // J = 4 / (9 l) for l = 1/9 <= 1/6. The discretization error, measured with IPOPT on the
        // same transcription, is second order: 2.2 / N² relative (8.6e-4 at N = 50, 2.2e-6 at
        // N = 1000); the tolerance 5 / N² covers it by 2x.
        optimum: Optimum::closed_form(4.0, 5.0 / (n * n) as f64),
    }
}

/// Bryson-Denham in two linked phases of 0.5 s each (state continuity at the junction): the same
/// discrete problem as [`bryson_denham`] with `n` intervals, so the same optimum.
pub fn bryson_denham_two_phases(n: usize) -> SuiteProblem {
    let half = |name: &str| {
        Phase::new(name, dynamics!(2, 1, |x, u, _p| [x[1], u[0]]), n / 2)
            .duration(0.5)
            .state_names(&["x", "v"])
            .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[0.5])
            .bound("x", -INF, 1.0 / 9.0)
    };
    let problem = Problem::builder()
        .phase(half("first half"))
        .phase(half("second half").final_state(&[0.0, -1.0]))
        .initial_state(&[0.0, 1.0])
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("bryson-denham-2-phases/N={n}"),
        source: "Bryson and Ho (1975) sec. 3.11, split at t = 0.5 into two linked phases",
        features: "multi-phase (continuity), state constraint",
        problem,
        guess,
        optimum: Optimum::closed_form(4.0, 5.0 / (n * n) as f64),
    }
}

/// The brachistochrone: slide from rest at the origin to `(1, -0.6)` in least time (free final time),
/// `x' = v sin θ`, `y' = -v cos θ`, `v' = g cos θ`.
pub fn brachistochrone(n: usize) -> SuiteProblem {
    let (xf, yf, g) = (1.0, -0.6, 9.81);
    let slide = dynamics!(3, 1, |x, u, _p| {
        let (s, c) = u[0].sin_cos();
        [x[2] * s, -x[2] * c, c * g]
    }, { g: f64 = g });
    let problem = Problem::builder()
        .phase(
            Phase::new("slide", slide, n)
                .piecewise_linear_controls()
                .free_duration(0.01, INF, 1.0)
                .final_cost("time", terminal!(1, |_x, _u, t, _p| [t]))
                .state_names(&["x", "y", "v"])
                .control_names(&["theta"])
                .final_value("x", xf)
                .final_value("y", yf)
                .bound("theta", 0.0, PI),
        )
        .initial_state(&[0.0, 0.0, 0.0])
        .build()
        .expect("a valid problem");
    let guess = line_guess(&problem, &[0.0, 0.0, 0.0], &[xf, yf, 1.0], &[1.0]);
    // The cycloid x = R(φ - sin φ), y = -R(1 - cos φ) through the target, T = φ sqrt(R / g).
    let ratio = xf / -yf;
    let (mut lo, mut hi) = (1e-9, 2.0 * PI - 1e-9);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (mid - mid.sin()) / (1.0 - mid.cos()) < ratio {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let phi = 0.5 * (lo + hi);
    let time = phi * (-yf / (1.0 - phi.cos()) / g).sqrt();
    SuiteProblem {
        name: format!("brachistochrone/N={n}"),
        source: "Johann Bernoulli (1696); the cycloid, e.g. Bryson and Ho (1975) sec. 2.7",
        features: "free final time, minimum time",
        problem,
        guess,
        // Piecewise-linear controls and RK4: the discrete optimum is within 1e-4 at N >= 20.
        optimum: Optimum::closed_form(time, 1e-4),
    }
}

/// Zermelo's navigation problem in a uniform current: a boat of speed 1 in a current of 0.5 along x
/// reaches `(1, 1)` in least time (free final time).
pub fn zermelo(n: usize) -> SuiteProblem {
    let (v, w, target) = (1.0, 0.5, [1.0, 1.0]);
    let boat = dynamics!(2, 1, |_x, u, _p| {
        let (s, c) = u[0].sin_cos();
        [c * v + w, s * v]
    }, { v: f64 = v, w: f64 = w });
    let problem = Problem::builder()
        .phase(
            Phase::new("crossing", boat, n)
                .free_duration(0.01, INF, 2.0)
                .minimize_time()
                .final_state(&target),
        )
        .initial_state(&[0.0, 0.0])
        .build()
        .expect("a valid problem");
    let guess = line_guess(&problem, &[0.0, 0.0], &target, &[0.5]);
    // The heading is constant: |d - w T| = v T, so (v² - w²) T² + 2 (w·d) T - |d|² = 0.
    let (wd, d2) = (w * target[0], target[0] * target[0] + target[1] * target[1]);
    let a = v * v - w * w;
    let time = (-wd + (wd * wd + a * d2).sqrt()) / a;
    SuiteProblem {
        name: format!("zermelo/N={n}"),
        source: "E. Zermelo (1931); Bryson and Ho (1975) sec. 2.7 (uniform current)",
        features: "free final time, minimum time, nonlinear control",
        problem,
        guess,
        // The optimal control is constant, which RK4 integrates exactly: rounding only.
        optimum: Optimum::closed_form(time, 1e-8),
    }
}

/// Meditch's moon lander without mass loss: `h' = v`, `v' = -1.5 + u`, `u ∈ [0, 3]`, from
/// `(10, -2)` to a soft landing `(0, 0)` at a free final time with the least fuel `∫u dt`, `h >= 0`.
pub fn moon_lander(n: usize) -> SuiteProblem {
    let problem = Problem::builder()
        .phase(
            Phase::new("descent", dynamics!(2, 1, |x, u, _p| [x[1], u[0] - 1.5]), n)
                .free_duration(0.1, INF, 4.0)
                .state_names(&["h", "v"])
                .control_names(&["thrust"])
                .running_cost("fuel", function!(1, |_x, u, _p| [u[0]]))
                .bound("h", 0.0, INF)
                .bound("thrust", 0.0, 3.0)
                .final_state(&[0.0, 0.0]),
        )
        .initial_state(&[10.0, -2.0])
        .build()
        .expect("a valid problem");
    let guess = line_guess(&problem, &[10.0, -2.0], &[0.0, 0.0], &[1.5]);
    SuiteProblem {
        name: format!("moon-lander/N={n}"),
        source: "J. S. Meditch, On the problem of optimal thrust programming for a lunar soft \
                 landing, IEEE TAC 9 (1964); free fall then full thrust",
        features: "bang-bang control, free final time, bound equal to a terminal equality",
        problem,
        guess,
        // Free fall for t1 = (-4 + sqrt(68)) / 3, full thrust for t2 = (2 + 1.5 t1) / 1.5: the fuel
        // 3 t2 = sqrt(68). The switch falls inside an interval: an error of at most first order,
        // measured with IPOPT on the same transcription at 1.7e-4 (N = 40) and 1.1e-6 (N = 100)
        // relative; the tolerance 0.02 / N is the first-order bound through the first figure.
        optimum: Optimum::closed_form(68f64.sqrt(), 0.02 / n as f64),
    }
}

/// Rao and Mease's hypersensitive problem: `x' = -x³ + u`, `x(0) = 1`, `x(T) = 1.5`, least
/// `½∫(x² + u²)`, on `T = 20` (two boundary layers around a long rest at 0), piecewise-linear
/// controls.
pub fn hypersensitive(n: usize) -> SuiteProblem {
    let problem = Problem::builder()
        .phase(
            Phase::new(
                "horizon",
                dynamics!(1, 1, |x, u, _p| [u[0] - x[0].powi(3)]),
                n,
            )
            .duration(20.0)
            .substeps(2)
            .piecewise_linear_controls()
            .running_least_squares("x, u", function!(2, |x, u, _p| [x[0], u[0]]), &[0.5; 2])
            .final_state(&[1.5]),
        )
        .initial_state(&[1.0])
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("hypersensitive/N={n}"),
        source: "A. V. Rao, K. D. Mease, Eigenvector approximate dichotomic basis method for \
                 solving hyper-sensitive optimal control problems, OCAM 21 (2000); J = 3.3620563 \
                 for T = 10000 (GPOPS-II)",
        features: "hypersensitive (stiff boundary layers), bad scaling over a long horizon",
        problem,
        guess,
        // The boundary layers decay like e^{-t}: on T = 20 they interact by about e^{-20}, far
        // below the discretization error, so J(20) = J(10000). That error, measured with IPOPT on
        // the same transcription, is 8.2e-3, 7.1e-4, 4.9e-5, 3.6e-6 at N = 100, 200, 400, 800
        // (order 3.5): the tolerance 2e4 / N³ covers it by 2.4x or more.
        optimum: Optimum::closed_form(3.3620563, (2e4 / (n as f64).powi(3)).max(1e-6)),
    }
}

/// Orbit raising (Bryson and Ho): the largest circular orbit reachable in 3.32 time units with a
/// constant thrust 0.1405 of steered direction, the mass decreasing at 0.0749. States `(r, θ, u, v,
/// m)` (radius, angle, radial and tangential speeds, mass), control the thrust angle φ.
pub fn orbit_raising(n: usize) -> SuiteProblem {
    let orbit = dynamics!(5, 1, |x, u, _p| {
        let (r, vr, vt, m) = (x[0], x[2], x[3], x[4]);
        let (s, c) = u[0].sin_cos();
        [
            vr,
            vt / r,
            vt * vt / r - r.powi(2).rdiv(1.0) + s * thrust / m,
            -(vr * vt) / r + c * thrust / m,
            D::from(-rate),
        ]
    }, { thrust: f64 = 0.1405, rate: f64 = 0.0749 });
    // Circular at the end: u = 0, v = sqrt(1 / r).
    let circular = function!(2, |x, _u, _p| [x[2], x[3] - x[0].sqrt().rdiv(1.0)]);
    let problem = Problem::builder()
        .phase(
            Phase::new("transfer", orbit, n)
                .duration(3.32)
                .substeps(2)
                .state_names(&["r", "theta", "u", "v", "m"])
                .terminal_cost("-r", function!(1, |x, _u, _p| [-x[0]]))
                .terminal_constraint("circular", circular, Cone::Zero(2))
                .bound("r", 0.5, INF),
        )
        .initial_state(&[1.0, 0.0, 0.0, 1.0, 1.0])
        .build()
        .expect("a valid problem");
    let mut guess = Guess::new(&problem);
    for (i, u) in guess.phases[0].controls.iter_mut().enumerate() {
        // Thrust along the velocity, then turning outward-backward (a smooth guess, no solution).
        u[0] = if i < n / 2 { 0.5 } else { 2.5 };
    }
    SuiteProblem {
        name: format!("orbit-raising/N={n}"),
        source: "A. E. Bryson, Y.-C. Ho, Applied Optimal Control (1975), sec. 2.5; r(T) = 1.5254 \
                 (PSOPT and GPOPS-II report 1.5254 to 1.5255)",
        features: "nonlinear terminal equality, Mayer cost, fixed time",
        problem,
        guess,
        // The literature's 4 digits (1e-4) plus the discretization error, measured with IPOPT on
        // the same transcription at 1.8e-4 (N = 40) and 1e-4 (N = 100) relative to 1.5254.
        optimum: Optimum::closed_form(-1.5254, 5e-4),
    }
}

/// Minimum-time rest-to-rest motion of a double integrator over a distance 1 with `|u| <= 1`, the
/// final time as a global parameter `p` on a unit-time phase (`x' = p v`, `v' = p u`), cost `p`.
pub fn min_time_parameter(n: usize) -> SuiteProblem {
    let scaled = dynamics!(2, 1, np = 1, |x, u, p| [p[0] * x[1], p[0] * u[0]]);
    let problem = Problem::builder()
        .phase(
            Phase::new("move", scaled, n)
                .terminal_cost("T", function!(1, |_x, _u, p| [p[0]]))
                .control_bounds(&[-1.0], &[1.0])
                .final_state(&[1.0, 0.0]),
        )
        .parameters(&[0.1], &[INF], &[3.0])
        .initial_state(&[0.0, 0.0])
        .build()
        .expect("a valid problem");
    let guess = line_guess(&problem, &[0.0, 0.0], &[1.0, 0.0], &[0.0]);
    SuiteProblem {
        name: format!("min-time-parameter/N={n}"),
        source: "bang-bang double integrator, e.g. D. E. Kirk, Optimal Control Theory (1970) sec. \
                 5.3; time as a global parameter",
        features: "global parameter, bang-bang control",
        problem,
        guess,
        // T = 2 sqrt(d / u_max) = 2; with N even the switch falls on a node and the discrete
        // problem has the same optimum.
        optimum: Optimum::closed_form(2.0, 1e-6),
    }
}

/// Van der Pol oscillator regulated to the origin over 10 s: `x1' = (1 - x2²) x1 - x2 + u`,
/// `x2' = x1`, `|u| <= 1`, `x1 >= -0.25`, least `∫(x1² + x2² + u²)`.
pub fn van_der_pol(n: usize) -> SuiteProblem {
    let vdp = dynamics!(2, 1, |x, u, _p| [
        x[0] * x[1].powi(2).rsub(1.0) - x[1] + u[0],
        x[0]
    ]);
    let problem = Problem::builder()
        .phase(
            Phase::new("regulate", vdp, n)
                .duration(10.0)
                .running_least_squares(
                    "state and effort",
                    function!(3, |x, u, _p| [x[0], x[1], u[0]]),
                    &[1.0; 3],
                )
                .state_bounds(&[-0.25, -INF], &[INF, INF])
                .control_bounds(&[-1.0], &[1.0]),
        )
        .initial_state(&[0.0, 1.0])
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("van-der-pol/N={n}"),
        source: "the CasADi direct multiple shooting example (vdp_multiple_shooting.py)",
        features: "state and control bounds, nonlinear dynamics",
        problem,
        guess,
        optimum: Optimum::reference(n, VAN_DER_POL),
    }
}

/// Cart-pole swing-up: from hanging at rest to upright at rest, cart back at the origin, in 2.5 s,
/// `|F| <= 15`, `|x| <= 1`, least `∫F²` (cart 1 kg, pole 0.3 kg, 0.5 m to its centre of mass).
pub fn cart_pole(n: usize) -> SuiteProblem {
    let cart = dynamics!(4, 1, |x, u, _p| {
        let (s, c) = x[1].sin_cos();
        let w2 = x[3] * x[3];
        let den = s * s * mp + mc;
        [
            x[2],
            x[3],
            (u[0] + s * mp * (w2 * l + c * g)) / den,
            -(u[0] * c + w2 * c * s * (mp * l) + s * ((mc + mp) * g)) / (den * l),
        ]
    }, { mc: f64 = 1.0, mp: f64 = 0.3, l: f64 = 0.5, g: f64 = 9.81 });
    let problem = Problem::builder()
        .phase(
            Phase::new("swing-up", cart, n)
                .duration(2.5)
                .substeps(2)
                .state_names(&["x", "theta", "dx", "dtheta"])
                .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[1.0])
                .bound("x", -1.0, 1.0)
                .control_bounds(&[-15.0], &[15.0])
                .final_state(&[0.0, PI, 0.0, 0.0]),
        )
        .initial_state(&[0.0; 4])
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("cart-pole/N={n}"),
        source: "M. Kelly, An introduction to trajectory optimization, SIAM Review 59 (2017), \
                 sec. 6 (parameters of stride's examples/cartpole.rs)",
        features: "swing-up, control and state bounds, trivial guess",
        problem,
        guess,
        optimum: Optimum::reference(n, CART_POLE),
    }
}

/// CasADi + IPOPT optima of the same discretizations (`scripts/suite_casadi.py`, tolerance 1e-10):
/// `(N, objective)`.
const VAN_DER_POL: &[(usize, f64)] = &[(40, 3.6369573357), (100, 3.6187982615)];
/// See [`VAN_DER_POL`].
const CART_POLE: &[(usize, f64)] = &[(40, 41.2989751871), (100, 40.8603734876)];

/// Betts's Alp rider: four stable linear states driven by two controls must ride over four
/// Gaussian "peaks" of `|y|²` on `[0, 20]`; least `∫ 100 |y|² + 0.01 |u|²`. The peaks depend on
/// time, so time is a fifth state (`t' = 1`).
pub fn alp_rider(n: usize) -> SuiteProblem {
    let alp = dynamics!(5, 2, |y, u, _p| [
        y[0] * -10.0 + u[0] + u[1],
        y[1] * -2.0 + u[0] + u[1] * 2.0,
        y[2] * -3.0 + y[3] * 5.0 + u[0] - u[1],
        y[2] * 5.0 - y[3] * 3.0 + u[0] + u[1] * 3.0,
        D::from(1.0),
    ]);
    let peaks = function!(1, |y, _u, _p| {
        let t = y[4];
        let p = |a: f64, b: f64| ((t - a).powi(2) * -b).exp();
        let ride = y[0].powi(2) + y[1].powi(2) + y[2].powi(2) + y[3].powi(2);
        [ride
            - p(3.0, 12.0) * 3.0
            - p(6.0, 10.0) * 3.0
            - p(10.0, 6.0) * 3.0
            - p(15.0, 4.0) * 8.0
            - 0.01]
    });
    let problem = Problem::builder()
        .phase(
            Phase::new("ride", alp, n)
                .duration(20.0)
                .substeps(2)
                .running_least_squares(
                    "ride and effort",
                    function!(6, |y, u, _p| [y[0], y[1], y[2], y[3], u[0], u[1]]),
                    &[100.0, 100.0, 100.0, 100.0, 0.01, 0.01],
                )
                .path_constraint("over the peaks", peaks, Cone::Nonnegative(1))
                .final_state(&[2.0, 3.0, 1.0, -2.0, 20.0]),
        )
        .initial_state(&[2.0, 1.0, 2.0, 1.0, 0.0])
        .build()
        .expect("a valid problem");
    let guess = line_guess(
        &problem,
        &[2.0, 1.0, 2.0, 1.0, 0.0],
        &[2.0, 3.0, 1.0, -2.0, 20.0],
        &[0.0, 0.0],
    );
    SuiteProblem {
        name: format!("alp-rider/N={n}"),
        source: "J. T. Betts, Practical Methods for Optimal Control and Estimation Using Nonlinear \
                 Programming, 2nd ed. (SIAM 2010), sec. 4.3 (Alp rider): J = 2030.85609",
        features: "path constraint with narrow time-varying peaks, stiff linear dynamics",
        problem,
        guess,
        optimum: Optimum::reference(n, ALP_RIDER),
    }
}

/// A planar quadrotor (mass 1 kg, inertia 0.05 kg m², arms 0.2 m, two thrusts in `[0, 10]` N) flies
/// from rest at the origin to rest at `(1, 1)` in 2 s with the least squared deviation from hover.
pub fn quadrotor(n: usize) -> SuiteProblem {
    let g = 9.81;
    let quad = dynamics!(6, 2, |x, u, _p| {
        let (s, c) = x[2].sin_cos();
        let f = u[0] + u[1];
        [x[3], x[4], x[5], -(f * s), f * c - g, (u[1] - u[0]) * (0.2 / 0.05)]
    }, { g: f64 = g });
    let hover = g / 2.0;
    let problem = Problem::builder()
        .phase(
            Phase::new("flight", quad, n)
                .duration(2.0)
                .substeps(2)
                .state_names(&["x", "y", "theta", "vx", "vy", "omega"])
                .running_least_squares(
                    "off hover",
                    function!(2, |_x, u, _p| [u[0] - hover, u[1] - hover], { hover: f64 = hover }),
                    &[1.0, 1.0],
                )
                .control_bounds(&[0.0, 0.0], &[10.0, 10.0])
                .bound("theta", -1.0, 1.0)
                .final_state(&[1.0, 1.0, 0.0, 0.0, 0.0, 0.0]),
        )
        .initial_state(&[0.0; 6])
        .build()
        .expect("a valid problem");
    let guess = line_guess(
        &problem,
        &[0.0; 6],
        &[1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        &[hover, hover],
    );
    SuiteProblem {
        name: format!("quadrotor/N={n}"),
        source: "planar quadrotor point-to-point, as in R. Tedrake, Underactuated Robotics (MIT \
                 course notes), ch. 3",
        features: "underactuated, control bounds, state bound on the attitude",
        problem,
        guess,
        optimum: Optimum::reference(n, QUADROTOR),
    }
}

/// The acrobot (two uniform rods of 1 kg and 1 m, actuated at the elbow, `|τ| <= 10` N m) swings up
/// from hanging at rest to upright at rest in 4 s with the least `∫τ²`.
pub fn acrobot(n: usize) -> SuiteProblem {
    let acro = dynamics!(4, 1, |q, u, _p| {
        // M q̈ = τ_g + B τ - C q̇ with rods of mass 1, length 1, centres at 0.5, inertia 1/3 about
        // their pivots (Spong's equations, e.g. Tedrake's Underactuated Robotics ch. 3).
        let (s1, s2, c2) = (q[0].sin(), q[1].sin(), q[1].cos());
        let s12 = (q[0] + q[1]).sin();
        let (i1, i2, lc, g) = (1.0 / 3.0, 1.0 / 3.0, 0.5, 9.81);
        let m11 = c2 * lc * 2.0 + (i1 + i2 + 1.0);
        let m12 = c2 * lc + i2;
        let m22 = D::from(i2);
        let h1 = -(s2 * q[3] * (q[2] * 2.0 + q[3])) * lc;
        let h2 = s2 * q[2] * q[2] * lc;
        let t1 = -(s1 * (lc * g)) - (s1 + s12 * lc) * g - h1;
        let t2 = -(s12 * (lc * g)) + u[0] - h2;
        let det = m11 * m22 - m12 * m12;
        [
            q[2],
            q[3],
            (m22 * t1 - m12 * t2) / det,
            (m11 * t2 - m12 * t1) / det,
        ]
    });
    let problem = Problem::builder()
        .phase(
            Phase::new("swing-up", acro, n)
                .duration(4.0)
                .substeps(2)
                .running_least_squares("effort", function!(1, |_x, u, _p| [u[0]]), &[1.0])
                .control_bounds(&[-10.0], &[10.0])
                .final_state(&[PI, 0.0, 0.0, 0.0]),
        )
        .initial_state(&[0.0; 4])
        .build()
        .expect("a valid problem");
    let guess = line_guess(&problem, &[0.0; 4], &[PI, 0.0, 0.0, 0.0], &[0.0]);
    SuiteProblem {
        name: format!("acrobot/N={n}"),
        source: "M. W. Spong, The swing up control problem for the acrobot, IEEE Control Systems 15 \
                 (1995); the trajectory-optimization form of Tedrake's Underactuated Robotics ch. 3",
        features: "underactuated swing-up, control bounds, strongly nonlinear",
        problem,
        guess,
        optimum: Optimum::reference(n, ACROBOT),
    }
}

/// See [`VAN_DER_POL`].
/// Betts's 2030.85609 is the continuous optimum; on a uniform grid the peaks are enforced at the
/// nodes only, so the discrete optima differ (N = 100: 1670.97, IPOPT in 274 iterations).
const ALP_RIDER: &[(usize, f64)] = &[(40, 50917.9592503257), (100, 1670.9707866812)];
/// See [`VAN_DER_POL`].
const QUADROTOR: &[(usize, f64)] = &[(40, 1.0103659968), (100, 1.0080326049)];
/// See [`VAN_DER_POL`].
const ACROBOT: &[(usize, f64)] = &[(40, 74.4219270511), (100, 73.8872033248)];

/// The hang glider (COPS 3.0 problem 11, after Bulirsch et al.): glide as far as possible through
/// a thermal updraft `u_a(x) = 2.5 (1 - X) e^{-X}`, `X = (x/100 - 2.5)²`, from a fixed state at
/// 1000 m to 900 m with the same speed, at a free final time; the control is the lift
/// coefficient `c_L ∈ [0, 1.4]`. States `(x, y, vx, vy)`, drag `c_D = 0.034 + 0.069662 c_L²`.
pub fn hang_glider(n: usize) -> SuiteProblem {
    let glider = dynamics!(4, 1, |x, u, _p| {
        let a = (x[0] * 0.01 - 2.5).powi(2);
        let updraft = a.rsub(1.0) * (-a).exp() * 2.5;
        let vy = x[3] - updraft;
        // ½ ρ S |v_r| / m: lift and drag act along and across the relative velocity.
        let w = (x[2] * x[2] + vy * vy).sqrt() * (0.5 * 1.13 * 14.0 / 100.0);
        let cd = u[0] * u[0] * 0.069662 + 0.034;
        [
            x[2],
            x[3],
            -(w * (u[0] * vy + cd * x[2])),
            w * (u[0] * x[2] - cd * vy) - 9.80665,
        ]
    });
    let (v0, w0) = (13.2275675, -1.28750052);
    let problem = Problem::builder()
        .phase(
            Phase::new("glide", glider, n)
                .free_duration(1.0, INF, 100.0)
                .state_names(&["x", "y", "vx", "vy"])
                .control_names(&["cL"])
                .terminal_cost("-x", function!(1, |x, _u, _p| [-x[0]]))
                .bound("x", 0.0, INF)
                .bound("vx", 0.0, INF)
                .bound("cL", 0.0, 1.4)
                .final_value("y", 900.0)
                .final_value("vx", v0)
                .final_value("vy", w0),
        )
        .initial_state(&[0.0, 1000.0, v0, w0])
        .build()
        .expect("a valid problem");
    // COPS's starting point: x and y on the straight line to (1250, 900), the speeds constant,
    // c_L at half its range.
    let guess = line_guess(
        &problem,
        &[0.0, 1000.0, v0, w0],
        &[1250.0, 900.0, v0, w0],
        &[0.7],
    );
    SuiteProblem {
        name: format!("hang-glider/N={n}"),
        source: "E. D. Dolan, J. J. Moré, T. S. Munson, Benchmarking optimization software with \
                 COPS 3.0, ANL/MCS-TM-273 (2004), problem 11: x(T) = 1248.03 at nh = 100 (their \
                 trapezoidal discretization)",
        features: "free final time, Mayer cost, thermal updraft (strongly nonlinear), control bounds",
        problem,
        guess,
        optimum: Optimum::reference(n, HANG_GLIDER),
    }
}

/// Space-shuttle reentry for the largest crossrange (Betts, Practical Methods, 2nd ed., example
/// 6.1, the unconstrained-heating case): from 260000 ft at 25600 ft/s to the terminal area (80000
/// ft, 2500 ft/s, flight path -5°) at a free final time, steering the angle of attack `α` and the
/// bank angle `β`, maximize the final latitude. States `(h, φ, θ, v, γ, ψ)` in Betts's units (ft,
/// rad, ft/s): deliberately badly scaled, altitude and speed near 1e5 beside angles near 1.
pub fn shuttle_reentry(n: usize) -> SuiteProblem {
    let deg = PI / 180.0;
    let shuttle = dynamics!(6, 2, |x, u, _p| {
        let (h, lat, v, gamma, psi) = (x[0], x[2], x[3], x[4], x[5]);
        let r = h + 20_902_900.0;
        let g = r.powi(2).rdiv(0.140_765_39e17);
        let rho = (h * (-1.0 / 23_800.0)).exp() * 0.002_378;
        // Lift and drag coefficients of α in degrees; dynamic pressure times area over mass.
        let a = u[0] * (180.0 / PI);
        let cl = a * 0.029_244 - 0.207_04;
        let cd = a * a * 0.621_408e-3 - a * 0.615_92e-2 + 0.078_54;
        let q = rho * v * v * (0.5 * 2690.0 * 32.174 / 203_000.0);
        let (sg, cg) = gamma.sin_cos();
        let (sp, cp) = psi.sin_cos();
        let (st, ct) = lat.sin_cos();
        let (sb, cb) = u[1].sin_cos();
        [
            v * sg,
            v * cg * sp / (r * ct),
            v * cg * cp / r,
            -(q * cd) - g * sg,
            q * cl * cb / v + cg * (v / r - g / v),
            q * cl * sb / (v * cg) + v * cg * sp * st / (r * ct),
        ]
    });
    let start = [260_000.0, 0.0, 0.0, 25_600.0, -deg, 90.0 * deg];
    let problem = Problem::builder()
        .phase(
            Phase::new("reentry", shuttle, n)
                .free_duration(1000.0, 4000.0, 2000.0)
                .state_names(&["h", "phi", "theta", "v", "gamma", "psi"])
                .control_names(&["alpha", "beta"])
                .terminal_cost(
                    "-theta (deg)",
                    function!(1, |x, _u, _p| [x[2] * (-180.0 / PI)]),
                )
                .bound("h", 0.0, INF)
                .bound("theta", -89.0 * deg, 89.0 * deg)
                .bound("v", 1.0, INF)
                .bound("gamma", -89.0 * deg, 89.0 * deg)
                .bound("psi", -PI, PI)
                .bound("alpha", -90.0 * deg, 90.0 * deg)
                .bound("beta", -89.0 * deg, deg)
                .final_value("h", 80_000.0)
                .final_value("v", 2_500.0)
                .final_value("gamma", -5.0 * deg),
        )
        .initial_state(&start)
        .build()
        .expect("a valid problem");
    // States on the straight line to a plausible end (Betts's guess is a linear interpolation of
    // the boundary values), α = 17°, β = -75°.
    let end = [
        80_000.0,
        80.0 * deg,
        35.0 * deg,
        2_500.0,
        -5.0 * deg,
        10.0 * deg,
    ];
    let guess = line_guess(&problem, &start, &end, &[17.0 * deg, -75.0 * deg]);
    SuiteProblem {
        name: format!("shuttle-reentry/N={n}"),
        source: "J. T. Betts, Practical Methods for Optimal Control and Estimation Using Nonlinear \
                 Programming, 2nd ed. (SIAM 2010), example 6.1: final latitude 34.1412 deg, T = \
                 2008.59 s",
        features: "bad scaling (ft and ft/s beside radians), free final time, Mayer cost, \
                   exponential atmosphere",
        problem,
        guess,
        optimum: Optimum::reference(n, SHUTTLE),
    }
}

/// A car (a point mass) drives in least time from rest at the origin to rest at `(10, 0)` past two
/// round obstacles, its speed and its acceleration (the friction circle) limited as second-order
/// cones, `|v| <= 2`, `|a| <= 1`; the obstacles as distance inequalities `|p - c|² >= r²` (the
/// outside of a disc is not convex). The time is a Mayer cost of the free duration.
pub fn car_obstacles(n: usize) -> SuiteProblem {
    let car = dynamics!(4, 2, |x, u, _p| [x[2], x[3], u[0], u[1]]);
    let problem = Problem::builder()
        .phase(
            Phase::new("drive", car, n)
                .free_duration(0.5, INF, 8.0)
                .final_cost("time", terminal!(1, |_x, _u, t, _p| [t]))
                .state_names(&["px", "py", "vx", "vy"])
                .path_constraint(
                    "speed |v| <= 2",
                    function!(3, |x, _u, _p| [D::from(2.0), x[2], x[3]]),
                    Cone::SecondOrder(3),
                )
                .path_constraint(
                    "friction circle |a| <= 1",
                    function!(3, |_x, u, _p| [D::from(1.0), u[0], u[1]]),
                    Cone::SecondOrder(3),
                )
                .path_constraint(
                    "obstacles",
                    function!(2, |x, _u, _p| [
                        (x[0] - 3.0).powi(2) + (x[1] - 0.2).powi(2) - 1.0,
                        (x[0] - 7.0).powi(2) + (x[1] + 0.3).powi(2) - 1.0
                    ]),
                    Cone::Nonnegative(2),
                )
                .final_state(&[10.0, 0.0, 0.0, 0.0]),
        )
        .initial_state(&[0.0; 4])
        .build()
        .expect("a valid problem");
    // Straight through the obstacles at rest, a guess that violates them: the solver must pick a
    // side of each.
    let mut guess = line_guess(&problem, &[0.0; 4], &[10.0, 0.0, 0.0, 0.0], &[0.0, 0.0]);
    for (i, x) in guess.phases[0].states.iter_mut().enumerate() {
        // Below the first obstacle (centre above the line), above the second.
        let s = i as f64 / n as f64;
        x[1] = -0.8 * (PI * 2.0 * s).sin();
    }
    SuiteProblem {
        name: format!("car-obstacles/N={n}"),
        source: "minimum-time point-mass car with a friction circle, as in the trajectory \
                 planning literature (e.g. D. Verscheure et al., IEEE TAC 54 (2009) for the \
                 second-order cones of a time-optimal path); optimum by IPOPT on the same \
                 transcription",
        features: "second-order cones on states and controls, nonconvex obstacles, free final \
                   time as a Mayer cost of T",
        problem,
        guess,
        optimum: Optimum::reference(n, CAR_OBSTACLES),
    }
}

/// The chain of masses of the acados / qpOASES NMPC papers ([`crate::benchmarks::chain_problem`]
/// at `n` intervals over its 10 s horizon): four masses on springs, one end fixed, the other
/// driven by its velocity, brought back to rest on a line from a displaced start, a wall
/// `y >= -0.1` on every mass.
pub fn chain_of_masses(n: usize) -> SuiteProblem {
    use crate::benchmarks::{Chain, Tracking, chain_line};
    let chain = Chain::benchmark();
    let nx = crate::Dynamics::nx(&chain);
    let free = chain.masses - 2;
    let reference = chain_line(&chain, [1.0, 0.0, 0.0]);
    let mut weights = vec![25.0; nx];
    weights.extend([1.0; 3]);
    // The y coordinate of every free mass and of the driven end.
    let mut picks: Vec<(usize, f64, f64)> = (0..free).map(|j| (3 * j + 1, 1.0, 0.1)).collect();
    picks.push((6 * free + 1, 1.0, 0.1));
    let wall = crate::Affine::select(nx + 3, &picks).expect("indices in range");
    let x0 = chain_line(&chain, [0.8, 0.4, -0.3]);
    let problem = Problem::builder()
        .phase(
            Phase::new("chain", chain, n)
                .substeps(2)
                .duration(10.0)
                .running_least_squares(
                    "tracking",
                    Tracking {
                        reference: reference.clone(),
                        nu: 3,
                    },
                    &weights,
                )
                .terminal_least_squares("terminal", Tracking { reference, nu: 0 }, &vec![25.0; nx])
                .path_constraint("wall y >= -0.1", wall, Cone::Nonnegative(free + 1))
                .control_bounds(&[-1.0; 3], &[1.0; 3]),
        )
        .initial_state(&x0)
        .build()
        .expect("a valid problem");
    let guess = Guess::new(&problem);
    SuiteProblem {
        name: format!("chain-of-masses/N={n}"),
        source: "L. Wirsching, H. G. Bock, M. Diehl, Fast NMPC of a chain of mass points connected \
                 by springs, IEEE CCA (2006); the acados benchmark's figures",
        features: "15 states, stiff springs, tracking least squares, state inequality (wall)",
        problem,
        guess,
        optimum: Optimum::reference(n, CHAIN),
    }
}

/// See [`VAN_DER_POL`]. RK4 multiple shooting at N = 100 gives x(T) = 1247.7397, 2.3e-4 below
/// COPS's 1248.03 for the trapezoidal rule at nh = 100: the two discretizations differ by that much
/// at this size, so the literature value is no test of this transcription. At N = 40 IPOPT stops
/// in its restoration phase (no reference).
const HANG_GLIDER: &[(usize, f64)] = &[(100, -1247.7396809063)];
/// See [`VAN_DER_POL`]. IPOPT's final latitude at N = 40 is 34.13742 deg, 1.1e-4 relative below
/// Betts's 34.1412 (his refined mesh): the discretization error of 40 intervals of 50 s. At
/// N = 100 IPOPT stops in its restoration phase after 1302 iterations (no reference).
const SHUTTLE: &[(usize, f64)] = &[(40, -34.1374175488)];
/// See [`VAN_DER_POL`].
const CAR_OBSTACLES: &[(usize, f64)] = &[(40, 7.3289727433), (100, 7.3391246309)];
/// See [`VAN_DER_POL`].
const CHAIN: &[(usize, f64)] = &[(40, 92.2915837167), (100, 90.6754783689)];
