//! Tests of the interior point: against Clarabel and known solutions, degenerate and failing QPs, warm starts, allocation.
use super::*;

/// A random chain-structured conic QP (stage variables coupled to the next stage by equalities,
/// nonnegative and second-order cone rows per stage, PSD banded `P`), made feasible and bounded by
/// construction, solved by this interior point and by Clarabel (the reference). Both run at 1e-10,
/// so primal solutions and multipliers agree to 1e-6 (strictly convex: the solution is unique;
/// strict complementarity of the random instance keeps the multipliers unique too).
#[test]
fn structured_ipm_matches_clarabel_on_random_chain_qps() {
    let mut seed = 11u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for trial in 0..5 {
        let (stages, nz) = (12, 5);
        let mut qp = TestQp::new(stages * nz);
        for k in 0..stages {
            let o = k * nz;
            let g: Vec<f64> = (0..nz * nz).map(|_| rnd()).collect();
            for i in 0..nz {
                for j in 0..nz {
                    qp.p[o + i][o + j] +=
                        (0..nz).map(|t| g[i * nz + t] * g[j * nz + t]).sum::<f64>();
                }
                qp.p[o + i][o + i] += 0.1;
            }
        }
        qp.q = (0..stages * nz).map(|_| rnd()).collect();
        // b = A x_f + s_f with s_f inside the cones: feasible by construction.
        let xf: Vec<f64> = (0..stages * nz).map(|_| rnd()).collect();
        let at = |row: &[(usize, f64)]| row.iter().map(|&(c, v)| v * xf[c]).sum::<f64>();
        let mut eq = Vec::new();
        for k in 0..stages - 1 {
            for r in 0..2 {
                let mut row: Vec<(usize, f64)> = (0..nz).map(|j| (k * nz + j, rnd())).collect();
                row.push(((k + 1) * nz + r, -1.0));
                let b = at(&row);
                eq.push((row, b));
            }
        }
        qp.push(SupportedConeT::ZeroConeT(eq.len()), eq);
        let mut nn = Vec::new();
        for k in 0..stages {
            for _ in 0..2 {
                let row: Vec<(usize, f64)> = (0..nz).map(|j| (k * nz + j, rnd())).collect();
                let b = at(&row) + 0.5 + rnd().abs();
                nn.push((row, b));
            }
        }
        qp.push(SupportedConeT::NonnegativeConeT(nn.len()), nn);
        for k in 0..stages {
            let rows = (0..3)
                .map(|r| {
                    let row: Vec<(usize, f64)> = (0..3).map(|j| (k * nz + 2 + j, rnd())).collect();
                    let s = if r == 0 { 2.0 } else { rnd() };
                    let b = at(&row) + s;
                    (row, b)
                })
                .collect();
            qp.push(SupportedConeT::SecondOrderConeT(3), rows);
        }
        matches_clarabel(&qp, 1e-6, &format!("trial {trial}"));
    }
}

// ---- Edge cases (review). Shared helpers: a QP as dense P plus row lists, converted to CSC
// exactly like the random chain test, solved by this IPM and by Clarabel's DefaultSolver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};

/// A QP in test form: `P` dense symmetric (upper triangle taken), `A` by rows.
struct TestQp {
    n: usize,
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    rows: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

struct Csc {
    pc: Vec<usize>,
    pr: Vec<usize>,
    pv: Vec<f64>,
    ac: Vec<usize>,
    ar: Vec<usize>,
    av: Vec<f64>,
}

impl TestQp {
    fn new(n: usize) -> Self {
        Self {
            n,
            p: vec![vec![0.0; n]; n],
            q: vec![0.0; n],
            rows: Vec::new(),
            b: Vec::new(),
            cones: Vec::new(),
        }
    }

    /// Appends a cone with its rows `(entries, b)`.
    fn push(&mut self, cone: SupportedConeT<f64>, rows: Vec<(Vec<(usize, f64)>, f64)>) {
        for (r, b) in rows {
            self.rows.push(r);
            self.b.push(b);
        }
        self.cones.push(cone);
    }

    fn m(&self) -> usize {
        self.rows.len()
    }

    fn csc(&self) -> Csc {
        let n = self.n;
        let (mut pc, mut pr, mut pv) = (vec![0], Vec::new(), Vec::new());
        for c in 0..n {
            for r in 0..=c {
                if self.p[r][c] != 0.0 {
                    pr.push(r);
                    pv.push(self.p[r][c]);
                }
            }
            pc.push(pr.len());
        }
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for (ri, row) in self.rows.iter().enumerate() {
            for &(c, v) in row {
                cols[c].push((ri, v));
            }
        }
        let (mut ac, mut ar, mut av) = (vec![0], Vec::new(), Vec::new());
        for col in &cols {
            for &(ri, v) in col {
                ar.push(ri);
                av.push(v);
            }
            ac.push(ar.len());
        }
        Csc {
            pc,
            pr,
            pv,
            ac,
            ar,
            av,
        }
    }

    /// This IPM at 1e-10 tolerances (the tightest the SQP uses): status, x, z, iterations.
    fn ipm(&self) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
        let c = self.csc();
        self.ipm_with(&c, &self.q, &self.b)
    }

    fn ipm_with(&self, c: &Csc, q: &[f64], b: &[f64]) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
        solve_with(&mut self.structure(c), c, q, b)
    }

    fn structure(&self, c: &Csc) -> StructuredIpm {
        StructuredIpm::new(
            false,
            self.n,
            &c.pc,
            &c.pr,
            &c.ac,
            &c.ar,
            self.m(),
            &self.cones,
        )
        .expect("supported cones")
    }

    fn clarabel(&self) -> (SolverStatus, Vec<f64>, Vec<f64>) {
        let c = self.csc();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .build()
            .expect("settings");
        let pm = CscMatrix::new(self.n, self.n, c.pc, c.pr, c.pv);
        let am = CscMatrix::new(self.m(), self.n, c.ac, c.ar, c.av);
        let mut cl =
            DefaultSolver::new(&pm, &self.q, &am, &self.b, &self.cones, settings).expect("qp");
        cl.solve();
        (
            cl.solution.status,
            cl.solution.x.clone(),
            cl.solution.z.clone(),
        )
    }
}

/// One solve of `(c, q, b)` with an analysed structure: status, x, z, iterations.
fn solve_with(
    ipm: &mut StructuredIpm,
    c: &Csc,
    q: &[f64],
    b: &[f64],
) -> (IpmStatus, Vec<f64>, Vec<f64>, u32) {
    let data = QpData {
        p: &c.pv,
        q,
        a: &c.av,
        b,
    };
    let st = ipm.solve(&data, &TOL, false);
    (
        st,
        ipm.primal().to_vec(),
        ipm.dual().to_vec(),
        ipm.iterations,
    )
}

/// `||(x[i], x[i + 1])|| <= radius` as a 3-dimensional second-order cone.
fn push_disc(qp: &mut TestQp, i: usize, radius: f64) {
    qp.push(
        SupportedConeT::SecondOrderConeT(3),
        vec![
            (vec![], radius),
            (vec![(i, -1.0)], 0.0),
            (vec![(i + 1, -1.0)], 0.0),
        ],
    );
}

/// Rows of one cone block: `(entries, b)` per row.
type Block = (SupportedConeT<f64>, Vec<(Vec<(usize, f64)>, f64)>);

/// A test QP with `P = p_diag I`, linear term `q` (zeros if empty) and the given cone blocks.
fn qp_case(n: usize, p_diag: f64, q: &[f64], blocks: Vec<Block>) -> TestQp {
    let mut qp = TestQp::new(n);
    for i in 0..n {
        qp.p[i][i] = p_diag;
    }
    if !q.is_empty() {
        qp.q = q.to_vec();
    }
    for (cone, rows) in blocks {
        qp.push(cone, rows);
    }
    qp
}

const TOL: IpmTolerances = IpmTolerances {
    gap_abs: 1e-10,
    gap_rel: 1e-10,
    feas: 1e-10,
    max_iter: 60,
    static_regularization: 1e-8,
    max_static_regularization: 1e-6,
};

fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol,
            "{what}[{i}]: {x} vs {y} (tol {tol})\n{a:?}\n{b:?}"
        );
    }
}

/// Solves with both; both must be Solved, and x, z agree to `tol`. Returns the IPM's (x, z).
fn matches_clarabel(qp: &TestQp, tol: f64, what: &str) -> (Vec<f64>, Vec<f64>) {
    let (st, x, z, it) = qp.ipm();
    assert_eq!(
        st,
        IpmStatus::Solved,
        "{what}: IPM status after {it} iterations"
    );
    let (cst, cx, cz) = qp.clarabel();
    assert_eq!(cst, SolverStatus::Solved, "{what}: Clarabel");
    assert_close(&format!("{what} x"), &x, &cx, tol);
    assert_close(&format!("{what} z"), &z, &cz, tol);
    (x, z)
}

/// Case 1: An LP (`P = 0`): `min x0 + 2x1 + 3x2 + x3/2` s.t. `x >= 0`, `Σx = 1`, `x0 - x1 = 0.2`. The
/// optimum is the nondegenerate vertex x = (0.2, 0, 0, 0.8) with unique multipliers, so both
/// solvers at 1e-10 agree to 1e-7 (an LP's interior point error is O(μ), μ ~ 1e-11 here) and match
/// the vertex to 1e-7.
#[test]
fn lp_with_nonnegative_rows_and_equalities_matches_clarabel() {
    let mut qp = TestQp::new(4);
    qp.q = vec![1.0, 2.0, 3.0, 0.5];
    qp.push(
        SupportedConeT::ZeroConeT(2),
        vec![
            ((0..4).map(|j| (j, 1.0)).collect(), 1.0),
            (vec![(0, 1.0), (1, -1.0)], 0.2),
        ],
    );
    qp.push(
        SupportedConeT::NonnegativeConeT(4),
        (0..4).map(|j| (vec![(j, -1.0)], 0.0)).collect(),
    );
    let (x, z) = matches_clarabel(&qp, 1e-7, "LP");
    assert_close("LP vertex", &x, &[0.2, 0.0, 0.0, 0.8], 1e-7);
    // Dual feasibility by hand: q + Aᵀz = 0 with z on x1, x2 strictly positive (active bounds).
    assert!(z[3] > 0.1 && z[4] > 0.1, "{z:?}");
}

/// Case 2: Equality rows only (barrier degree 0, no cone at all): the solution is the KKT system's,
/// solved here densely as the independent truth. 1e-8: the IPM's static regularization (1e-6) is
/// removed by refinement to O(δ²) and the KKT matrix is well conditioned.
#[test]
fn equality_only_qp_matches_clarabel_and_the_kkt_solution() {
    let n = 6;
    let mut qp = TestQp::new(n);
    for i in 0..n {
        qp.p[i][i] = 2.0 + i as f64 * 0.3;
        if i + 1 < n {
            qp.p[i][i + 1] = 0.5;
            qp.p[i + 1][i] = 0.5;
        }
        qp.q[i] = (i as f64 * 1.3).sin();
    }
    let rows = vec![
        (vec![(0, 1.0), (1, 1.0), (2, 1.0)], 1.0),
        (vec![(2, 1.0), (3, -2.0)], -0.5),
        (vec![(4, 1.0), (5, 3.0), (0, -1.0)], 2.0),
    ];
    qp.push(SupportedConeT::ZeroConeT(3), rows);
    let (x, z) = matches_clarabel(&qp, 1e-8, "equality QP");
    // Dense KKT [P Aᵀ; A 0] [x; z] = [-q; b] by Gaussian elimination with partial pivoting.
    let m = qp.m();
    let k = n + m;
    let mut mat = vec![vec![0.0; k + 1]; k];
    for i in 0..n {
        mat[i][..n].copy_from_slice(&qp.p[i]);
        mat[i][k] = -qp.q[i];
    }
    for (r, row) in qp.rows.iter().enumerate() {
        for &(c, v) in row {
            mat[n + r][c] = v;
            mat[c][n + r] = v;
        }
        mat[n + r][k] = qp.b[r];
    }
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&a, &b| mat[a][col].abs().total_cmp(&mat[b][col].abs()))
            .expect("rows");
        mat.swap(col, piv);
        for r in 0..k {
            if r != col {
                let f = mat[r][col] / mat[col][col];
                for c in col..=k {
                    mat[r][c] -= f * mat[col][c];
                }
            }
        }
    }
    let sol: Vec<f64> = (0..k).map(|i| mat[i][k] / mat[i][i]).collect();
    assert_close("x vs KKT", &x, &sol[..n], 1e-8);
    assert_close("z vs KKT", &z, &sol[n..], 1e-8);
}

/// Case 2b: no rows at all (`m = 0`): x = -P⁻¹q for a diagonal P, to 1e-9 (refinement removes
/// the 1e-6 static regularization to O(δ²)).
#[test]
fn unconstrained_qp_without_rows() {
    let mut qp = TestQp::new(3);
    for i in 0..3 {
        qp.p[i][i] = 1.0 + i as f64;
        qp.q[i] = 1.0 - i as f64;
    }
    let (st, x, z, _) = qp.ipm();
    assert_eq!(st, IpmStatus::Solved);
    assert!(z.is_empty());
    assert_close("x", &x, &[-1.0, 0.0, 1.0 / 3.0], 1e-9);
}

/// Case 3a: A two-dimensional second-order cone (`|x| <= 2`, written as `(2, x) ∈ Q²`, its first row
/// has no entry in `A`): `min ½(x - 3)²` sits at x = 2 with z = (1, -1) (from `x - 3 - z1 = 0`
/// and `z ⊥ s = (2, 2)` on the boundary). 1e-7: strictly complementary, O(μ) error.
#[test]
fn second_order_cone_of_dimension_two() {
    let mut qp = TestQp::new(1);
    qp.p[0][0] = 1.0;
    qp.q[0] = -3.0;
    qp.push(
        SupportedConeT::SecondOrderConeT(2),
        vec![(vec![], 2.0), (vec![(0, -1.0)], 0.0)],
    );
    let (x, z) = matches_clarabel(&qp, 1e-7, "Q2");
    assert_close("Q2 x", &x, &[2.0], 1e-7);
    assert_close("Q2 z", &z, &[1.0, -1.0], 1e-7);
}

/// Case 3b: A seven-dimensional cone: `min ½||x - c||²` over the unit ball of R⁶ with `||c|| = 3`:
/// x = c/3, z = (2, -2c/3) (the multiplier of `(1, x) ∈ Q⁷`). 1e-7 as above.
#[test]
fn second_order_cone_of_dimension_seven() {
    let n = 6;
    let mut qp = TestQp::new(n);
    let c = [1.0, -2.0, 0.5, 1.5, -1.0, 0.0];
    let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
    let c: Vec<f64> = c.iter().map(|v| 3.0 * v / norm).collect();
    for i in 0..n {
        qp.p[i][i] = 1.0;
        qp.q[i] = -c[i];
    }
    let mut rows = vec![(vec![], 1.0)];
    rows.extend((0..n).map(|i| (vec![(i, -1.0)], 0.0)));
    qp.push(SupportedConeT::SecondOrderConeT(7), rows);
    let (x, z) = matches_clarabel(&qp, 1e-7, "Q7");
    let xs: Vec<f64> = c.iter().map(|v| v / 3.0).collect();
    assert_close("Q7 x", &x, &xs, 1e-7);
    let mut zs = vec![2.0];
    zs.extend(c.iter().map(|v| -2.0 * v / 3.0));
    assert_close("Q7 z", &z, &zs, 1e-7);
}

/// Discs on overlapping variable pairs of 8 variables (`P = I`), some active, and a nonnegative row.
fn discs_qp() -> TestQp {
    let n = 8;
    let q: Vec<f64> = (0..n).map(|i| 1.5 * (1.0 + i as f64).sin()).collect();
    let mut qp = qp_case(n, 1.0, &q, vec![]);
    qp.push(
        SupportedConeT::NonnegativeConeT(1),
        vec![(vec![(0, 1.0), (3, 1.0)], 0.5)],
    );
    for (i, r) in [(0, 0.4), (2, 2.0), (3, 0.3), (5, 0.7)] {
        push_disc(&mut qp, i, r);
    }
    qp
}

/// A structure is analysed once and solved many times (once per SQP iteration): a second solve of
/// the same data must repeat the first exactly (same iterations, bit-identical solution), so no
/// scratch state of one solve leaks into the next. Discs on overlapping variable pairs, some
/// active, with a nonnegative row, and a solve of other data in between.
#[test]
fn a_reused_interior_point_repeats_its_solve() {
    let qp = discs_qp();
    let c = qp.csc();
    let mut ipm = qp.structure(&c);
    let mut run = |q: &[f64]| solve_with(&mut ipm, &c, q, &qp.b);
    let first = run(&qp.q);
    assert_eq!(first.0, IpmStatus::Solved);
    let other: Vec<f64> = qp.q.iter().map(|v| -0.5 * v).collect();
    assert_eq!(run(&other).0, IpmStatus::Solved);
    let again = run(&qp.q);
    assert_eq!(first.3, again.3, "iterations");
    assert_eq!(first.1, again.1, "primal");
    assert_eq!(first.2, again.2, "dual");
    // Against Clarabel to 1e-5: both objectives agree to 1e-10, and with P = I a gap of ε leaves
    // the solution accurate to about √ε.
    matches_clarabel(&qp, 1e-5, "reused discs");
}

/// A warm start from the solution of a nearby QP (the linear term moved by 2 %, as between two late
/// SQP iterations) reaches the cold start's solution, in fewer iterations. 1e-5: both solves stop
/// at a gap of 1e-10 with P = I, which leaves each solution accurate to about √1e-10 = 1e-5 (the
/// same bound as against Clarabel in `a_reused_interior_point_repeats_its_solve`).
#[test]
fn a_warm_start_from_a_nearby_qp_solves_it_in_fewer_iterations() {
    let qp = discs_qp();
    let c = qp.csc();
    let moved: Vec<f64> =
        qp.q.iter()
            .enumerate()
            .map(|(i, v)| v + 0.02 * (2.0 + i as f64).cos())
            .collect();
    let mut warm = qp.structure(&c);
    assert_eq!(solve_with(&mut warm, &c, &qp.q, &qp.b).0, IpmStatus::Solved);
    let data = QpData {
        p: &c.pv,
        q: &moved,
        a: &c.av,
        b: &qp.b,
    };
    assert_eq!(warm.solve(&data, &TOL, true), IpmStatus::Solved);
    assert!(warm.warm_started);
    let mut cold = qp.structure(&c);
    let reference = solve_with(&mut cold, &c, &moved, &qp.b);
    assert_eq!(reference.0, IpmStatus::Solved);
    assert!(!cold.warm_started);
    assert_close("warm primal", warm.primal(), &reference.1, 1e-5);
    assert_close("warm dual", warm.dual(), &reference.2, 1e-5);
    assert!(
        warm.iterations < reference.3,
        "warm {} iterations, cold {}",
        warm.iterations,
        reference.3
    );
}

/// Case 3c: The optimum at the apex: `(t, x) ∈ Q⁴` with `min ½(t² + ||x||²) + 2t - cᵀx`, `||c|| < 2`.
/// At 0 the gradient `(2, -c)` lies strictly inside the cone, so (t, x) = 0 and z = (2, -c): s at
/// the apex, z interior (strictly complementary). 1e-7: O(μ) error.
#[test]
fn second_order_cone_optimum_at_the_apex() {
    let mut qp = TestQp::new(4);
    let c = [0.5, -0.3, 0.4];
    for i in 0..4 {
        qp.p[i][i] = 1.0;
    }
    qp.q = vec![2.0, -c[0], -c[1], -c[2]];
    qp.push(
        SupportedConeT::SecondOrderConeT(4),
        (0..4).map(|i| (vec![(i, -1.0)], 0.0)).collect(),
    );
    let (x, z) = matches_clarabel(&qp, 1e-7, "apex");
    assert_close("apex x", &x, &[0.0; 4], 1e-7);
    assert_close("apex z", &z, &[2.0, -c[0], -c[1], -c[2]], 1e-7);
}

/// Case 4a: Many cones, a third active and the rest inactive, strictly complementary by construction:
/// blocks `x_k ∈ R³` with `||x_k|| <= r_k` (Q⁴) and `x_k[0] <= u_k`, targets `c_k` well inside
/// or well outside. Unique primal and dual (strictly convex, strictly complementary, linearly
/// independent active constraints). 1e-5 against Clarabel: the stopping test bounds the gap at
/// ~2e-9 here, and with `λmin(P) = 1` that allows `||x - x*|| <= √(2 gap)` ~ 6e-5 in principle;
/// observed 1.2e-6 on z (and 1e-6 on x when all cones are active; the exact weighted projection
/// gives 0.94742647 for x[0], IPM 0.94742741, Clarabel 0.94742634). Before the second refinement
/// step this returned Failed after 12 iterations (primal residual 5e-13 at it. 8, 3e-3 at 12).
#[test]
fn many_active_and_inactive_cones_match_clarabel() {
    // `deep`: the halfspace 0.3 below the target (multiplier 0.3); otherwise at -0.2 (the
    // instance that failed with one refinement step; its halfspace multipliers are small).
    // `all_active`: every ball active.
    for (deep, all_active) in [(true, false), (false, false), (false, true)] {
        let what = format!("many cones (deep {deep}, all active {all_active})");
        let blocks = 20;
        let n = 3 * blocks;
        let mut qp = TestQp::new(n);
        let mut soc_rows = Vec::new();
        let mut nn_rows = Vec::new();
        for k in 0..blocks {
            let o = 3 * k;
            let dir = [(k as f64).cos(), (k as f64 * 0.7).sin(), 0.3];
            let nd = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
            // Every third block far outside the ball, every third well inside, the rest cut by
            // the halfspace only.
            let mode = if all_active { 0 } else { k % 3 };
            let (len, r, u) = match mode {
                0 => (3.0, 1.0, 10.0),
                1 => (0.3, 1.0, 10.0),
                _ if deep => (0.5, 5.0, 0.5 * dir[0] / nd - 0.3),
                _ => (0.5, 5.0, -0.2),
            };
            for i in 0..3 {
                qp.p[o + i][o + i] = 1.0 + 0.1 * i as f64;
                qp.q[o + i] = -qp.p[o + i][o + i] * len * dir[i] / nd;
            }
            let mut rows = vec![(vec![], r)];
            rows.extend((0..3).map(|i| (vec![(o + i, -1.0)], 0.0)));
            soc_rows.push(rows);
            nn_rows.push((vec![(o, 1.0)], u));
        }
        qp.push(SupportedConeT::NonnegativeConeT(blocks), nn_rows);
        for rows in soc_rows {
            qp.push(SupportedConeT::SecondOrderConeT(4), rows);
        }
        let (_, z) = matches_clarabel(&qp, 1e-5, &what);
        if !deep || all_active {
            continue;
        }
        // The pattern is the intended one: multipliers of active balls clearly nonzero, of
        // inactive ones at zero; the halfspace cuts its target 0.3 deep, so its multiplier is
        // P₀₀ · 0.3 = 0.3, or 0 where inactive.
        for k in 0..blocks {
            let zs = z[blocks + 4 * k];
            match k % 3 {
                0 => assert!(zs > 0.1, "block {k}: {zs}"),
                _ => assert!(zs.abs() < 1e-6, "block {k}: {zs}"),
            }
            let zn = z[k];
            if k % 3 == 2 {
                assert!(
                    (zn - 0.3).abs() < 1e-5,
                    "block {k}: halfspace multiplier {zn}"
                );
            } else {
                assert!(zn.abs() < 1e-6, "block {k}: halfspace multiplier {zn}");
            }
        }
    }
}

/// Case 4b: Degenerate optima (an active constraint with a zero multiplier, and duplicated rows that
/// make the multipliers non-unique). The IPM may fail (Clarabel then solves); if it claims
/// Solved, x must match Clarabel to 1e-4 (degenerate: the interior point's error is O(√μ), not
/// O(μ), and μ ~ 1e-11) and the objective to 1e-7.
#[test]
fn degenerate_qps_never_solved_wrong() {
    let mut cases = Vec::new();
    // min ½(x0 - 1)² + ½(x1 + 1)² s.t. x0 <= 1 (active, multiplier 0), x1 >= -1 (same).
    let mut qp = TestQp::new(2);
    qp.p[0][0] = 1.0;
    qp.p[1][1] = 1.0;
    qp.q = vec![-1.0, 1.0];
    qp.push(
        SupportedConeT::NonnegativeConeT(2),
        vec![(vec![(0, 1.0)], 1.0), (vec![(1, -1.0)], 1.0)],
    );
    cases.push(("zero multiplier", qp));
    // min ½||x - c||² with ||x|| <= 1, ||c|| = 1: on the boundary with a zero multiplier.
    let mut qp = TestQp::new(3);
    let c = [0.6, 0.0, 0.8];
    for i in 0..3 {
        qp.p[i][i] = 1.0;
        qp.q[i] = -c[i];
    }
    let mut rows = vec![(vec![], 1.0)];
    rows.extend((0..3).map(|i| (vec![(i, -1.0)], 0.0)));
    qp.push(SupportedConeT::SecondOrderConeT(4), rows);
    cases.push(("SOC zero multiplier", qp));
    // LP with the same active row three times and a duplicated equality (rank-deficient Aₑ).
    let mut qp = TestQp::new(2);
    qp.q = vec![1.0, 1.0];
    qp.push(
        SupportedConeT::ZeroConeT(2),
        vec![
            (vec![(0, 1.0), (1, -1.0)], 0.0),
            (vec![(0, 1.0), (1, -1.0)], 0.0),
        ],
    );
    qp.push(
        SupportedConeT::NonnegativeConeT(3),
        vec![
            (vec![(0, -1.0)], -1.0),
            (vec![(0, -1.0)], -1.0),
            (vec![(0, -2.0)], -2.0),
        ],
    );
    cases.push(("duplicated rows", qp));
    for (what, qp) in &cases {
        let (cst, cx, _) = qp.clarabel();
        assert_eq!(cst, SolverStatus::Solved, "{what}: Clarabel");
        let (st, x, _, it) = qp.ipm();
        // The divergence and stall tests hand such QPs on well before the cap.
        assert!(it <= 2 * STALL_WINDOW, "{what}: {it} iterations");
        eprintln!("{what}: failed after {it} iterations");
        if st == IpmStatus::Solved {
            assert_close(what, &x, &cx, 1e-4);
            let obj = |x: &[f64]| {
                let mut f = 0.0;
                for i in 0..qp.n {
                    f += qp.q[i] * x[i];
                    for j in 0..qp.n {
                        f += 0.5 * x[i] * qp.p[i][j] * x[j];
                    }
                }
                f
            };
            assert!((obj(&x) - obj(&cx)).abs() < 1e-7, "{what}: objective");
        }
    }
}

/// Case 5: Infeasible (contradicting equalities; an empty intersection of halfspaces; a ball and a
/// halfspace apart) and unbounded (`P = 0`, q along a free direction; a ray inside a cone) QPs:
/// Clarabel certifies each, and the IPM must report Failed within its iteration cap.
#[test]
fn infeasible_and_unbounded_qps_fail() {
    use SolverStatus::{DualInfeasible, PrimalInfeasible};
    use SupportedConeT::{NonnegativeConeT as Nn, SecondOrderConeT as Soc, ZeroConeT as Zero};
    let cases = [
        (
            "contradicting equalities",
            qp_case(
                2,
                1.0,
                &[],
                vec![(Zero(2), vec![(vec![(0, 1.0)], 1.0), (vec![(0, 1.0)], 2.0)])],
            ),
            PrimalInfeasible,
        ),
        (
            "x >= 1 and x <= 0",
            qp_case(
                1,
                1.0,
                &[],
                vec![(Nn(2), vec![(vec![(0, -1.0)], -1.0), (vec![(0, 1.0)], 0.0)])],
            ),
            PrimalInfeasible,
        ),
        (
            "ball and halfspace apart",
            qp_case(
                2,
                1.0,
                &[],
                vec![
                    (
                        Soc(3),
                        vec![
                            (vec![], 1.0),
                            (vec![(0, -1.0)], 0.0),
                            (vec![(1, -1.0)], 0.0),
                        ],
                    ),
                    (Nn(1), vec![(vec![(0, -1.0)], -2.0)]),
                ],
            ),
            PrimalInfeasible,
        ),
        // Infeasible with a direction (1, 1) along which x can drift unboundedly (P = 0, q = 0):
        // the relative residual scale grows with ||x||, which must not fake convergence.
        (
            "infeasible with a free drift",
            qp_case(
                2,
                0.0,
                &[],
                vec![(
                    Nn(2),
                    vec![
                        (vec![(0, -1.0), (1, 1.0)], -1.0),
                        (vec![(0, 1.0), (1, -1.0)], 0.0),
                    ],
                )],
            ),
            PrimalInfeasible,
        ),
        // Infeasible and unbounded at once: x0 >= 1, x0 <= 0, min -x1 with x1 >= 0.
        (
            "infeasible and unbounded",
            qp_case(
                2,
                0.0,
                &[0.0, -1.0],
                vec![(
                    Nn(3),
                    vec![
                        (vec![(0, -1.0)], -1.0),
                        (vec![(0, 1.0)], 0.0),
                        (vec![(1, -1.0)], 0.0),
                    ],
                )],
            ),
            PrimalInfeasible,
        ),
        (
            "free direction",
            qp_case(
                2,
                0.0,
                &[1.0, -1.0],
                vec![(Nn(1), vec![(vec![(0, -1.0)], 0.0)])],
            ),
            DualInfeasible,
        ),
        (
            "ray in a cone",
            qp_case(
                3,
                0.0,
                &[-1.0, 0.0, 0.5],
                vec![(Soc(3), (0..3).map(|i| (vec![(i, -1.0)], 0.0)).collect())],
            ),
            DualInfeasible,
        ),
    ];
    for (what, qp, expect) in &cases {
        let (cst, _, _) = qp.clarabel();
        assert_eq!(cst, *expect, "{what}: Clarabel's certificate");
        let (st, x, _, it) = qp.ipm();
        assert_eq!(st, IpmStatus::Failed, "{what}: x = {x:?}");
        // The divergence and stall tests hand such QPs on well before the cap.
        assert!(it <= 2 * STALL_WINDOW, "{what}: {it} iterations");
        eprintln!("{what}: failed after {it} iterations");
    }
}

/// Case 5b: cone rows without any `A` entry (the constant `s = b` must lie in the cone): with b
/// inside, the QP solves to Clarabel's answer (1e-7) and the constant rows' multipliers vanish
/// (inactive); with b outside (infeasible), Failed within the cap, no panic.
#[test]
fn constant_cone_rows() {
    for (b0, feasible) in [(2.0, true), (0.5, false)] {
        let mut qp = TestQp::new(2);
        qp.p[0][0] = 1.0;
        qp.p[1][1] = 2.0;
        qp.q = vec![-1.0, 0.5];
        qp.push(
            SupportedConeT::NonnegativeConeT(2),
            vec![(vec![(0, 1.0)], 0.5), (vec![], b0 - 1.0)],
        );
        qp.push(
            SupportedConeT::SecondOrderConeT(3),
            vec![(vec![], b0), (vec![], 1.0), (vec![], 0.0)],
        );
        let (cst, cx, cz) = qp.clarabel();
        let (st, x, z, it) = qp.ipm();
        assert!(it <= TOL.max_iter);
        if feasible {
            assert_eq!(cst, SolverStatus::Solved);
            assert_eq!(st, IpmStatus::Solved, "{it} iterations");
            assert_close("x", &x, &cx, 1e-7);
            assert_close("z", &z, &cz, 1e-7);
            assert_close("constant rows' z", &z[1..], &[0.0; 4], 1e-7);
        } else {
            assert_eq!(cst, SolverStatus::PrimalInfeasible);
            assert_eq!(st, IpmStatus::Failed);
        }
    }
}

/// Case 6: A NaN or an infinity in any of q, b, P or A: Failed, no panic.
#[test]
fn non_finite_data_fails_without_panicking() {
    let mut qp = TestQp::new(3);
    for i in 0..3 {
        qp.p[i][i] = 1.0;
        qp.q[i] = 0.5 - i as f64;
    }
    qp.p[0][1] = 0.2;
    qp.p[1][0] = 0.2;
    qp.push(
        SupportedConeT::ZeroConeT(1),
        vec![(vec![(0, 1.0), (2, 1.0)], 1.0)],
    );
    qp.push(
        SupportedConeT::NonnegativeConeT(1),
        vec![(vec![(1, -1.0)], 0.0)],
    );
    let mut rows = vec![(vec![], 2.0)];
    rows.extend((0..3).map(|i| (vec![(i, -1.0)], 0.0)));
    qp.push(SupportedConeT::SecondOrderConeT(4), rows);
    assert_eq!(qp.ipm().0, IpmStatus::Solved, "the clean QP solves");
    let c0 = qp.csc();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for i in 0..3 {
            let mut q = qp.q.clone();
            q[i] = bad;
            assert_eq!(
                qp.ipm_with(&c0, &q, &qp.b).0,
                IpmStatus::Failed,
                "q[{i}] = {bad}"
            );
        }
        for r in 0..qp.m() {
            let mut b = qp.b.clone();
            b[r] = bad;
            assert_eq!(
                qp.ipm_with(&c0, &qp.q, &b).0,
                IpmStatus::Failed,
                "b[{r}] = {bad}"
            );
        }
        for k in 0..c0.pv.len() {
            let mut c = qp.csc();
            c.pv[k] = bad;
            let st = qp.ipm_with(&c, &qp.q, &qp.b).0;
            assert_eq!(st, IpmStatus::Failed, "P entry {k} = {bad}");
        }
        for k in 0..c0.av.len() {
            let mut c = qp.csc();
            c.av[k] = bad;
            let st = qp.ipm_with(&c, &qp.q, &qp.b).0;
            assert_eq!(st, IpmStatus::Failed, "A entry {k} = {bad}");
        }
    }
}

/// Case 7: A dense column: a free "phase duration" T enters every stage's dynamics equality and a
/// bound per stage, so its KKT node has degree > 128 and is ordered last by the envelope. The
/// IPM must still match Clarabel (strictly convex, 1e-6 as the random chain test).
#[test]
fn dense_coupling_variable_matches_clarabel() {
    let (stages, nz) = (50, 4);
    let n = stages * nz + 1;
    let t = n - 1;
    let mut qp = TestQp::new(n);
    for i in 0..stages * nz {
        qp.p[i][i] = 1.0 + 0.1 * (i % nz) as f64;
        qp.q[i] = 0.3 * (i as f64 * 0.37).sin();
    }
    qp.p[t][t] = 0.5;
    qp.q[t] = -1.0;
    let mut eq = Vec::new();
    for k in 0..stages - 1 {
        let (o, o1) = (k * nz, (k + 1) * nz);
        // x_{k+1} = x_k + T·(a_k + u_k): linearized dynamics with a duration.
        eq.push((
            vec![
                (o1, 1.0),
                (o, -1.0),
                (o + 2, -0.1),
                (t, -0.05 * (k as f64).cos()),
            ],
            0.0,
        ));
        eq.push((
            vec![(o1 + 1, 1.0), (o + 1, -1.0), (o + 3, -0.1), (t, 0.02)],
            0.0,
        ));
    }
    eq.push((vec![(0, 1.0)], 1.0));
    eq.push((vec![(1, 1.0)], -0.5));
    let ne = eq.len();
    qp.push(SupportedConeT::ZeroConeT(ne), eq);
    let mut nn: Vec<(Vec<(usize, f64)>, f64)> = (0..stages)
        .map(|k| (vec![(k * nz + 2, 1.0), (t, -0.3)], 0.2))
        .collect();
    nn.push((vec![(t, -1.0)], -0.1));
    nn.push((vec![(t, 1.0)], 3.0));
    let nnn = nn.len();
    qp.push(SupportedConeT::NonnegativeConeT(nnn), nn);
    for k in 0..stages {
        let o = k * nz;
        push_disc(&mut qp, o + 2, 0.8);
    }
    matches_clarabel(&qp, 1e-6, "dense T");
}

// A counting allocator for the whole `ocp` lib test binary (the only one there: move it to a
// shared test module if another test needs it). Counts per thread, so parallel tests do not
// disturb each other.
struct Counting;

thread_local! {
    static ALLOCS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Case 8c: a whole `solve` (start, iterations, refinement, every cone kind and the dense-column
/// structure) allocates nothing: all buffers come from `new`. Also a failing solve (NaN in q).
#[test]
fn solve_does_not_allocate() {
    let (stages, nz) = (8, 4);
    let n = stages * nz + 1;
    let t = n - 1;
    let mut qp = TestQp::new(n);
    for i in 0..n {
        qp.p[i][i] = 1.0;
        qp.q[i] = 0.2 * (i as f64).cos();
    }
    let mut eq = Vec::new();
    for k in 0..stages - 1 {
        let (o, o1) = (k * nz, (k + 1) * nz);
        eq.push((vec![(o1, 1.0), (o, -1.0), (o + 2, -0.1), (t, -0.05)], 0.0));
    }
    qp.push(SupportedConeT::ZeroConeT(stages - 1), eq);
    let nn: Vec<_> = (0..stages)
        .map(|k| (vec![(k * nz + 1, 1.0), (t, -0.3)], 0.5))
        .collect();
    qp.push(SupportedConeT::NonnegativeConeT(stages), nn);
    for k in 0..stages {
        let o = k * nz;
        push_disc(&mut qp, o + 2, 0.8);
    }
    let c = qp.csc();
    let before = ALLOCS.with(std::cell::Cell::get);
    let mut ipm = StructuredIpm::new(false, n, &c.pc, &c.pr, &c.ac, &c.ar, qp.m(), &qp.cones)
        .expect("supported");
    // The counter works: the symbolic analysis does allocate.
    assert!(ALLOCS.with(std::cell::Cell::get) > before);
    let mut q_nan = qp.q.clone();
    q_nan[3] = f64::NAN;
    // Cold, then warm from that solution, then a failure (warm-started).
    for (q, expect) in [
        (&qp.q, IpmStatus::Solved),
        (&qp.q, IpmStatus::Solved),
        (&q_nan, IpmStatus::Failed),
    ] {
        let data = QpData {
            p: &c.pv,
            q,
            a: &c.av,
            b: &qp.b,
        };
        let before = ALLOCS.with(std::cell::Cell::get);
        let st = ipm.solve(&data, &TOL, true);
        let after = ALLOCS.with(std::cell::Cell::get);
        assert_eq!(st, expect);
        assert_eq!(
            after - before,
            0,
            "solve allocated {} times",
            after - before
        );
    }
}

/// Degenerate QPs the interior point must solve itself (issue 20), not hand to Clarabel: a
/// duplicated equality (rank-deficient `Aₑ`), a bound that coincides with an equality at the
/// optimum (LICQ fails: the multipliers are not unique), and a chain whose last stage is pinned
/// by an equality and an active bound on the same variable. Each must be Solved with the objective
/// of Clarabel's solution to 1e-8 (the solution set of `x` is unique: P is positive definite) and
/// `x` to 1e-5 (degenerate: the error is O(√μ)); the multipliers stay bounded (an unbounded dual
/// sequence would show as 1e5+ on O(1) data). The constraint rows are satisfied to 1e-9.
#[test]
fn degenerate_qps_are_solved_by_the_structured_ipm() {
    let mut cases = Vec::new();
    // min ½|x|² - x0 - x1  s.t. x0 + x1 = 1 twice: x = (½, ½).
    let mut qp = TestQp::new(2);
    qp.p[0][0] = 1.0;
    qp.p[1][1] = 1.0;
    qp.q = vec![-1.0, -1.0];
    qp.push(
        SupportedConeT::ZeroConeT(2),
        vec![
            (vec![(0, 1.0), (1, 1.0)], 1.0),
            (vec![(0, 1.0), (1, 1.0)], 1.0),
        ],
    );
    cases.push(("duplicated equality", qp));
    // min ½|x - (2, 0)|²  s.t. x0 = 1 and x0 <= 1: the bound is active and parallel to the equality.
    let mut qp = TestQp::new(2);
    qp.p[0][0] = 1.0;
    qp.p[1][1] = 1.0;
    qp.q = vec![-2.0, 0.0];
    qp.push(SupportedConeT::ZeroConeT(1), vec![(vec![(0, 1.0)], 1.0)]);
    qp.push(
        SupportedConeT::NonnegativeConeT(1),
        vec![(vec![(0, 1.0)], 1.0)],
    );
    cases.push(("bound equal to an equality", qp));
    // A chain x_{k+1} = x_k + u_k of 30 stages from x_0 = 0, min Σ ½u² - Σ x, with x_30 = 1 and
    // x_k <= 1 at every node: the last node's bound duplicates its terminal equality.
    let stages = 30;
    let n = 2 * stages + 1;
    let (x, u) = (|k: usize| 2 * k, |k: usize| 2 * k + 1);
    let mut qp = TestQp::new(n);
    for k in 0..stages {
        qp.p[u(k)][u(k)] = 1.0;
        qp.p[x(k)][x(k)] = 1e-3;
        qp.q[x(k + 1)] = -1.0;
    }
    qp.p[x(stages)][x(stages)] = 1e-3;
    let mut eq = vec![(vec![(x(0), 1.0)], 0.0)];
    for k in 0..stages {
        eq.push((vec![(x(k + 1), 1.0), (x(k), -1.0), (u(k), -1.0)], 0.0));
    }
    eq.push((vec![(x(stages), 1.0)], 1.0));
    qp.push(SupportedConeT::ZeroConeT(eq.len()), eq);
    qp.push(
        SupportedConeT::NonnegativeConeT(stages + 1),
        (0..=stages).map(|k| (vec![(x(k), 1.0)], 1.0)).collect(),
    );
    cases.push(("chain pinned by an equality and a bound", qp));
    for (what, qp) in &cases {
        let (cst, cx, _) = qp.clarabel();
        assert_eq!(cst, SolverStatus::Solved, "{what}: Clarabel");
        let (st, x, z, it) = qp.ipm();
        assert_eq!(
            st,
            IpmStatus::Solved,
            "{what}: failed after {it} iterations"
        );
        let obj = |x: &[f64]| {
            let mut f = 0.0;
            for i in 0..qp.n {
                f += qp.q[i] * x[i];
                for j in 0..qp.n {
                    f += 0.5 * x[i] * qp.p[i][j] * x[j];
                }
            }
            f
        };
        assert!(
            (obj(&x) - obj(&cx)).abs() <= 1e-8 * (1.0 + obj(&cx).abs()),
            "{what}: objective {} vs Clarabel's {}",
            obj(&x),
            obj(&cx)
        );
        assert_close(what, &x, &cx, 1e-5);
        let zmax = z.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(zmax < 1e5, "{what}: largest multiplier {zmax:.3e}");
        // Equality rows hold, inequality rows are satisfied (Clarabel's form: A x + s = b).
        let mut row = 0;
        for cone in &qp.cones {
            let (zero, dim) = match *cone {
                SupportedConeT::ZeroConeT(d) => (true, d),
                SupportedConeT::NonnegativeConeT(d) => (false, d),
                _ => unreachable!("only zero and nonnegative cones here"),
            };
            for r in row..row + dim {
                let ax: f64 = qp.rows[r].iter().map(|&(c, v)| v * x[c]).sum();
                let s = qp.b[r] - ax;
                let ok = if zero { s.abs() <= 1e-9 } else { s >= -1e-9 };
                assert!(ok, "{what}: row {r} slack {s:e}");
            }
            row += dim;
        }
    }
}

/// The inertia test of the SQP's `Regularization::InertiaCorrection` against closed forms, on the
/// equality `x0 = x1` (null space `(1, 1)`, reduced curvature `p00 + p11`). The test reads the
/// pivot signs of the interior point's own elimination order, so it is sufficient, not necessary:
/// it must never pass where the reduced curvature is negative (whichever variable carries it), and
/// must pass where `P` is positive definite; an indefinite `P` with a positive reduced curvature
/// passes or not depending on the order (the SQP's search then shifts it until it does).
#[test]
fn inertia_test_reads_the_reduced_hessian() {
    let case = |p00: f64, p11: f64, bound: bool| {
        let mut qp = TestQp::new(2);
        qp.p[0][0] = p00;
        qp.p[1][1] = p11;
        qp.push(
            SupportedConeT::ZeroConeT(1),
            vec![(vec![(0, 1.0), (1, -1.0)], 0.0)],
        );
        if bound {
            qp.push(
                SupportedConeT::NonnegativeConeT(1),
                vec![(vec![(0, 1.0)], 1.0)],
            );
        }
        let c = qp.csc();
        let mut ipm = qp.structure(&c);
        let data = QpData {
            p: &c.pv,
            q: &qp.q,
            a: &c.av,
            b: &qp.b,
        };
        ipm.convex_on_equalities(&data, 1e-8)
            .expect("a finite factorization")
    };
    assert!(case(1.0, 3.0, false));
    assert!(case(2.0, 1e-3, false));
    // Reduced curvature -2 < 0, whichever variable is negative, and -1e-3.
    assert!(!case(-3.0, 1.0, false));
    assert!(!case(1.0, -3.0, false));
    assert!(!case(-1.0, 1.0 - 1e-3, false));
    // Without a last solution the bound row is left out: still -2.
    assert!(!case(-3.0, 1.0, true));
    // After a solve whose optimum has the bound x0 <= 1 active (min ½|x|² - 5 x0 - 5 x1 on x0 = x1:
    // x = (1, 1)), its row pins the only direction the equality leaves: convex on the active face.
    let mut qp = TestQp::new(2);
    qp.p[0][0] = 1.0;
    qp.p[1][1] = 1.0;
    qp.q = vec![-5.0, -5.0];
    qp.push(
        SupportedConeT::ZeroConeT(1),
        vec![(vec![(0, 1.0), (1, -1.0)], 0.0)],
    );
    qp.push(
        SupportedConeT::NonnegativeConeT(1),
        vec![(vec![(0, 1.0)], 1.0)],
    );
    let c = qp.csc();
    let mut ipm = qp.structure(&c);
    let (st, x, _, _) = solve_with(&mut ipm, &c, &qp.q, &qp.b);
    assert_eq!(st, IpmStatus::Solved);
    assert_close("active bound", &x, &[1.0, 1.0], 1e-6);
    let mut pv = c.pv.clone();
    pv[0] = -3.0;
    let data = QpData {
        p: &pv,
        q: &qp.q,
        a: &c.av,
        b: &qp.b,
    };
    assert_eq!(ipm.convex_on_equalities(&data, 1e-8), Some(true));
}
