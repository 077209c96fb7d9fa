//! Checks and reports of a locomotion solution: re-integration, cones (inner and exact CWC), terminal
//! rest, kinematic boxes, occupancy log-densities; the Table 4.1 summary and the trajectory CSV.
//!
//! The occupancy report ([`occupancy_report`]) states the must-show in numbers: the mean of
//! `log p_i(c)` over nodes and stance feet, and whether at every node the CoM lies in each contact's
//! 95 %-mass region `{c : log p_i(c) >= l_i}`, the level `l_i` being the 5 % quantile of `log p_i(X)`
//! over seeded draws `X ~ p_i` (the highest-density region of that mass). On the shipped mixtures and
//! wrench control (release, `stride solve NAME --quiet`), mean log-density with / without the term and
//! the with-term verdict: `long-steps` 1.503 / 0.255, inside (without: outside at 3 node-foot pairs);
//! `stairs-10cm` (24 s, step-to) 1.623 / 0.642, inside; `walk` 1.062 / -0.187, inside;
//! `stairs-handrail-15cm` (36 s, step-to, TALOS class) 1.238 / 0.723, inside. On
//! `stairs-handrail-15cm --robot hrp2` (rail scaled to the robot, 0.795 m) 1.656 / 1.270, inside, the
//! right hand too (mean log p -0.66, min margin +0.76). With the TALOS rail height (0.9 m) the smaller
//! robot's hand left its region at 14 of 258 nodes: the cost maximises the product of the densities,
//! not each factor, and could not bring a hand 0.28 m above the CoM back inside.
// Index loops over parallel small arrays read closer to the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
use std::io::Write;

use serde::{Deserialize, Serialize};

use super::{LocomotionError, LocomotionSolution, Mixtures, ResolvedProblem, is_foot};
use crate::centroidal::{CentroidalDynamics, ControlKind, G0, NX};
use crate::cwc::{CwcError, ExactCwc, WrenchRays};
use crate::occupancy::{GmmCost, RigidTransform};

/// Independent checks of a solution (each recomputed here from the returned trajectory).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Checks {
    /// Max |x_{i+1} - RK4(x_i, u_i)| over every interval (same substeps), and the phase junctions.
    pub reintegration: f64,
    /// Largest cone violation at any node (inner CWC margin in wrench mode, Lorentz margin per point
    /// in force mode), body-weight units; 0 when every node is inside.
    pub cone_violation: f64,
    /// Wrench mode: nodes whose wrench is outside the exact CWC (0 in force mode).
    pub exact_cwc_outside: usize,
    /// Nodes checked.
    pub nodes: usize,
    /// Max |terminal rest residual| (c - c_f, c_dot, l, c_ddot, l_dot).
    pub terminal_rest: f64,
    /// Largest kinematic-box violation (m).
    pub box_violation: f64,
    /// Largest leg-reach violation (m).
    #[serde(default)]
    pub reach_violation: f64,
}

/// Visits every node `(phase, node, time, x, u)`; the last node of a phase reuses the last control.
pub fn for_each_node(
    sol: &LocomotionSolution,
    mut f: impl FnMut(usize, usize, f64, &[f64], &[f64]),
) {
    let mut t0 = 0.0;
    for (k, ph) in sol.sqp.trajectory.phases.iter().enumerate() {
        let n = ph.controls.len();
        let dt = ph.duration / n as f64;
        for (i, x) in ph.states.iter().enumerate() {
            f(k, i, t0 + i as f64 * dt, x, &ph.controls[i.min(n - 1)]);
        }
        t0 += ph.duration;
    }
}

impl Checks {
    /// Recomputes every check.
    ///
    /// # Errors
    /// [`CwcError`] if the exact-CWC membership program fails.
    pub fn compute(problem: &ResolvedProblem, sol: &LocomotionSolution) -> Result<Self, CwcError> {
        let traj = &sol.sqp.trajectory;
        // Re-integration in closed form (not the OCP's RK4 or its dynamics code): under a control held
        // over an interval, eq. 4.5 gives a constant CoM acceleration and an angular-momentum rate
        // linear in the CoM, so c is quadratic and l cubic in time. RK4 is exact on such motions, so
        // what is left is the transcription's continuity error plus rounding.
        let mut reint = 0.0_f64;
        for (k, ph) in traj.phases.iter().enumerate() {
            let n = ph.controls.len();
            let dt = ph.duration / n as f64;
            for i in 0..n {
                let w = applied_wrench(problem, k, &ph.controls[i]);
                let x = exact_motion(&ph.states[i], w, dt);
                for j in 0..NX {
                    reint = reint.max((x[j] - ph.states[i + 1][j]).abs());
                }
            }
            if k > 0 {
                let prev = &traj.phases[k - 1].states;
                for j in 0..NX {
                    reint = reint.max((prev[prev.len() - 1][j] - ph.states[0][j]).abs());
                }
            }
        }
        let mut exact: Vec<Option<ExactCwc>> = Vec::new();
        if problem.settings.control == ControlKind::Wrench {
            for ph in &problem.phases {
                let rays = WrenchRays::from_cones(
                    &ph.contacts
                        .iter()
                        .flat_map(|c| c.friction_cones())
                        .collect::<Vec<_>>(),
                    4,
                )?;
                exact.push(Some(ExactCwc::new(&rays)?));
            }
        }
        let mut cone_violation = 0.0_f64;
        let mut outside = 0;
        let mut nodes = 0;
        let mut box_violation = 0.0_f64;
        let mut reach_violation = 0.0_f64;
        let mut err = None;
        for_each_node(sol, |k, _i, _t, x, u| {
            nodes += 1;
            let ph = &problem.phases[k];
            match (&ph.cwc, problem.settings.control) {
                (Some(cone), ControlKind::Wrench) => {
                    let y = [u[0], u[1], u[2], u[3], u[4], u[5]];
                    cone_violation = cone_violation.max(-cone.margin(&y));
                    if let Some(Some(ex)) = exact.get_mut(k) {
                        match ex.contains(&y) {
                            Ok(true) => {}
                            Ok(false) => outside += 1,
                            Err(e) => err = Some(e),
                        }
                    }
                }
                _ => {
                    let forces = problem.dynamics(k);
                    let forces = forces.point_forces(u);
                    for (p, pc) in ph.points.iter().enumerate() {
                        let f = [forces[3 * p], forces[3 * p + 1], forces[3 * p + 2]];
                        let v: [f64; 3] = std::array::from_fn(|r| {
                            (0..3).map(|j| pc.cone.rows[r][j] * f[j]).sum()
                        });
                        let tail = (v[1] * v[1] + v[2] * v[2]).sqrt();
                        cone_violation = cone_violation.max(tail - v[0]);
                    }
                }
            }
            for r in &ph.reach {
                reach_violation = reach_violation.max(-r.margin(&[x[0], x[1], x[2]]));
            }
            for bx in &ph.boxes {
                let l = bx.frame.to_local(&[x[0], x[1], x[2]]);
                for j in 0..3 {
                    box_violation = box_violation
                        .max(l[j] - bx.bounds.upper[j])
                        .max(bx.bounds.lower[j] - l[j]);
                }
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        // Terminal rest: at the final CoM, at rest, and held there by the last control.
        let last = traj.phases.len() - 1;
        let lp = &traj.phases[last];
        let xf = &lp.states[lp.states.len() - 1];
        let (acc, ldot) = rates(
            xf,
            applied_wrench(problem, last, &lp.controls[lp.controls.len() - 1]),
        );
        let mut g = [0.0; 15];
        for i in 0..3 {
            g[i] = xf[i] - problem.final_com[i];
        }
        g[3..9].copy_from_slice(&xf[3..9]);
        g[9..12].copy_from_slice(&acc);
        g[12..15].copy_from_slice(&ldot);
        let terminal_rest = g.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        Ok(Self {
            reintegration: reint,
            cone_violation: cone_violation.max(0.0),
            exact_cwc_outside: outside,
            nodes,
            terminal_rest,
            box_violation: box_violation.max(0.0),
            reach_violation: reach_violation.max(0.0),
        })
    }
}

/// The net force and the torque about the world origin (body-weight units) that control `u` of phase
/// `k` applies: the wrench itself under wrench control; under force control the point forces summed
/// (not the wrench part that the OCP ties to them, so that the linking rows are checked too).
fn applied_wrench(problem: &ResolvedProblem, k: usize, u: &[f64]) -> ([f64; 3], [f64; 3]) {
    let d = problem.dynamics(k);
    let CentroidalDynamics::Forces(points) = &d else {
        return ([u[0], u[1], u[2]], [u[3], u[4], u[5]]);
    };
    let (mut f, mut tau) = ([0.0; 3], [0.0; 3]);
    for (p, fk) in points.iter().zip(d.point_forces(u).chunks_exact(3)) {
        let fk = [fk[0], fk[1], fk[2]];
        let m = cross(*p, fk);
        for j in 0..3 {
            f[j] += fk[j];
            tau[j] += m[j];
        }
    }
    (f, tau)
}

/// `a x b`.
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The rates of eq. 4.5 at state `x` under the applied wrench `(f, τ_o)`: `c_ddot = |g| f + g` and
/// `l_dot = |g| (τ_o - c x f)`.
fn rates(x: &[f64], (f, tau): ([f64; 3], [f64; 3])) -> ([f64; 3], [f64; 3]) {
    let c = [x[0], x[1], x[2]];
    let cf = cross(c, f);
    let acc = [G0 * f[0], G0 * f[1], G0 * f[2] - G0];
    (acc, std::array::from_fn(|j| G0 * (tau[j] - cf[j])))
}

/// The state `dt` after `x0` under the applied wrench `(f, τ_o)` held constant, in closed form:
/// `c(t) = c0 + v0 t + a t²/2`, `v(t) = v0 + a t`, and `l(t) = l0 + |g| (τ_o t - C(t) x f)` with
/// `C(t) = ∫ c = c0 t + v0 t²/2 + a t³/6`.
fn exact_motion(x0: &[f64], (f, tau): ([f64; 3], [f64; 3]), dt: f64) -> [f64; NX] {
    let (acc, _) = rates(x0, (f, tau));
    let mut x = [0.0; NX];
    let mut integral = [0.0; 3];
    for j in 0..3 {
        let (c0, v0, a) = (x0[j], x0[3 + j], acc[j]);
        x[j] = c0 + v0 * dt + 0.5 * a * dt * dt;
        x[3 + j] = v0 + a * dt;
        integral[j] = c0 * dt + 0.5 * v0 * dt * dt + a * dt * dt * dt / 6.0;
    }
    let cf = cross(integral, f);
    for j in 0..3 {
        x[6 + j] = x0[6 + j] + G0 * (tau[j] * dt - cf[j]);
    }
    x
}

/// Occupancy statistics of a CoM trajectory against mixtures (whether or not the OCP used them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OccupancyStats {
    /// Mean over nodes and stance feet of `log p_i(c)`.
    pub mean_log_density: f64,
    /// Smallest `log p_i(c)` over nodes and stance feet.
    pub min_log_density: f64,
    /// Number of (node, foot) pairs evaluated.
    pub samples: usize,
}

/// Evaluates `log p_i(c)` at every node for every stance effector that has a mixture.
///
/// Returns `None` when no effector in contact has a mixture.
pub fn occupancy_stats(
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    mixtures: &Mixtures,
) -> Option<OccupancyStats> {
    let mut costs: Vec<Vec<GmmCost>> = Vec::new();
    for ph in &problem.phases {
        let mut v = Vec::new();
        for c in ph.contacts.iter().filter(|c| is_foot(&c.effector)) {
            if let (Some(g), Ok(t)) = (
                mixtures.get(&c.effector),
                RigidTransform::new(c.placement.rotation, c.placement.translation),
            ) && let Ok(cost) = GmmCost::new(g, t)
            {
                v.push(cost);
            }
        }
        costs.push(v);
    }
    let (mut sum, mut min, mut n) = (0.0, f64::INFINITY, 0usize);
    for_each_node(sol, |k, _, _, x, _| {
        for c in &costs[k] {
            let l = -c.value_f64(&[x[0], x[1], x[2]]);
            sum += l;
            min = min.min(l);
            n += 1;
        }
    });
    (n > 0).then(|| OccupancyStats {
        mean_log_density: sum / n as f64,
        min_log_density: min,
        samples: n,
    })
}

/// Settings of the highest-density-region check ([`occupancy_report`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionSettings {
    /// Probability mass of the region (0.95: the region holding 95 % of the mixture's mass).
    pub mass: f64,
    /// Monte-Carlo draws per mixture for its density level.
    pub samples: usize,
    /// Seed of the draws (the level, hence the verdict, is reproducible).
    pub seed: u64,
}

impl Default for RegionSettings {
    fn default() -> Self {
        Self {
            mass: 0.95,
            samples: 100_000,
            seed: 2026,
        }
    }
}

/// The region check for one end effector, over the nodes where it is in contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectorRegion {
    /// End effector.
    pub effector: String,
    /// The log-density level enclosing `mass` of its mixture (see
    /// [`crate::occupancy::GaussianMixture::mass_level`]).
    pub level: f64,
    /// Nodes where it is in contact.
    pub nodes: usize,
    /// Of those, nodes with `log p_i(c) >= level`.
    pub inside: usize,
    /// Mean of `log p_i(c)` over those nodes.
    pub mean_log_density: f64,
    /// Smallest `log p_i(c) - level` (negative: outside at some node).
    pub min_margin: f64,
    /// Time (s) of the node with the smallest margin.
    pub min_margin_time: f64,
}

/// Occupancy of a CoM trajectory: the mean log-density in the stance-foot frames, and whether the CoM
/// stays in each contact's highest-density region at every node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyReport {
    /// Mass of the regions.
    pub mass: f64,
    /// `log p_i(c)` statistics over nodes and stance feet (the must-show mean).
    pub feet: Option<OccupancyStats>,
    /// One entry per end effector in contact somewhere that has a mixture (feet and hands).
    pub effectors: Vec<EffectorRegion>,
    /// Every (node, end effector in contact) pair lies in its region.
    pub inside_everywhere: bool,
}

impl OccupancyReport {
    /// Writes a few lines: the mean log-density and the region verdict per end effector.
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_text(&self, label: &str, w: &mut dyn Write) -> std::io::Result<()> {
        match &self.feet {
            Some(f) => writeln!(
                w,
                "occupancy [{label}]: mean log-density in the stance-foot frames {:.4} (min {:.4}, {} node-foot pairs)",
                f.mean_log_density, f.min_log_density, f.samples
            )?,
            None => writeln!(w, "occupancy [{label}]: no stance foot has a mixture")?,
        }
        for e in &self.effectors {
            writeln!(
                w,
                "  {:<11} {:.0} % region (log p >= {:.3}): inside at {}/{} nodes, min margin {:+.3} at t = {:.2} s, mean log p {:.3}",
                e.effector,
                100.0 * self.mass,
                e.level,
                e.inside,
                e.nodes,
                e.min_margin,
                e.min_margin_time,
                e.mean_log_density
            )?;
        }
        writeln!(
            w,
            "  inside the {:.0} % regions at every node: {}",
            100.0 * self.mass,
            if self.inside_everywhere { "yes" } else { "no" }
        )
    }
}

/// Evaluates the CoM of `sol` against `mixtures` (whether or not the OCP used them): at every node,
/// for every end effector `i` in contact with a mixture, `log p_i(c)` with `c` in `i`'s contact frame,
/// compared with the level of the region holding `settings.mass` of `p_i`.
///
/// # Errors
/// [`LocomotionError::Occupancy`] for a mixture that is not 3-D, a contact placement that is not a
/// rigid transform, or invalid region settings.
pub fn occupancy_report(
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    mixtures: &Mixtures,
    settings: &RegionSettings,
) -> Result<OccupancyReport, LocomotionError> {
    let occ = |effector: &str| {
        let effector = effector.to_string();
        move |source| LocomotionError::Occupancy { effector, source }
    };
    // Per phase: (index into `effectors`, cost) for each contact with a mixture.
    let mut effectors: Vec<EffectorRegion> = Vec::new();
    let mut costs: Vec<Vec<(usize, GmmCost)>> = Vec::new();
    for ph in &problem.phases {
        let mut v = Vec::new();
        for c in &ph.contacts {
            let Some(g) = mixtures.get(&c.effector) else {
                continue;
            };
            let idx = match effectors.iter().position(|e| e.effector == c.effector) {
                Some(i) => i,
                None => {
                    let level = g
                        .mass_level(settings.mass, settings.samples, settings.seed)
                        .map_err(occ(&c.effector))?;
                    effectors.push(EffectorRegion {
                        effector: c.effector.clone(),
                        level,
                        nodes: 0,
                        inside: 0,
                        mean_log_density: 0.0,
                        min_margin: f64::INFINITY,
                        min_margin_time: 0.0,
                    });
                    effectors.len() - 1
                }
            };
            let t = RigidTransform::new(c.placement.rotation, c.placement.translation)
                .map_err(occ(&c.effector))?;
            v.push((idx, GmmCost::new(g, t).map_err(occ(&c.effector))?));
        }
        costs.push(v);
    }
    for_each_node(sol, |k, _, t, x, _| {
        for (idx, cost) in &costs[k] {
            let l = -cost.value_f64(&[x[0], x[1], x[2]]);
            let e = &mut effectors[*idx];
            e.nodes += 1;
            e.mean_log_density += l;
            if l >= e.level {
                e.inside += 1;
            }
            if l - e.level < e.min_margin {
                e.min_margin = l - e.level;
                e.min_margin_time = t;
            }
        }
    });
    for e in &mut effectors {
        e.mean_log_density /= e.nodes.max(1) as f64;
    }
    let inside_everywhere = effectors.iter().all(|e| e.inside == e.nodes);
    Ok(OccupancyReport {
        mass: settings.mass,
        feet: occupancy_stats(problem, sol, mixtures),
        effectors,
        inside_everywhere,
    })
}

/// The columns of thesis Table 4.1 for one solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario.
    pub scenario: String,
    /// Control formulation.
    pub control: ControlKind,
    /// Motion duration (s).
    pub motion_duration: f64,
    /// Wall-clock solve time (s).
    pub computation_time: f64,
    /// SQP iterations.
    pub iterations: usize,
    /// Seconds per iteration.
    pub time_per_iteration: f64,
    /// Milliseconds per iteration per second of motion.
    pub ms_per_iteration_per_second: f64,
    /// Share of the time in QP solves.
    pub qp_share: f64,
    /// Share in sensitivities (derivative evaluations).
    pub sensitivity_share: f64,
    /// Final status.
    pub status: String,
    /// Objective.
    pub objective: f64,
}

impl Summary {
    /// From a solution.
    pub fn new(problem: &ResolvedProblem, sol: &LocomotionSolution) -> Self {
        let t = &sol.sqp.timing;
        let it = sol.sqp.iterations.max(1);
        let per = t.total / it as f64;
        Self {
            scenario: problem.scenario.clone(),
            control: problem.settings.control,
            motion_duration: sol.duration,
            computation_time: t.total,
            iterations: sol.sqp.iterations,
            time_per_iteration: per,
            ms_per_iteration_per_second: per * 1e3 / sol.duration.max(1e-9),
            qp_share: t.qp / t.total.max(1e-12),
            sensitivity_share: t.derivatives / t.total.max(1e-12),
            status: format!("{:?}", sol.sqp.status),
            objective: sol.sqp.objective,
        }
    }

    /// Replaces the computation time (a median over repeated solves, say) and the per-iteration
    /// figures derived from it; the shares stay those of the solve the summary was made from.
    pub fn set_computation_time(&mut self, seconds: f64) {
        let per = seconds / self.iterations.max(1) as f64;
        self.computation_time = seconds;
        self.time_per_iteration = per;
        self.ms_per_iteration_per_second = per * 1e3 / self.motion_duration.max(1e-9);
    }

    /// Writes the summary as a two-column table in the form of thesis Table 4.1.
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_table(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let ctl = match self.control {
            ControlKind::Wrench => "u_c (wrench)",
            ControlKind::Forces => "u_f (forces)",
        };
        writeln!(w, "{:<28} {}", "scenario", self.scenario)?;
        writeln!(w, "{:<28} {}", "control type", ctl)?;
        writeln!(w, "{:<28} {}", "status", self.status)?;
        writeln!(w, "{:<28} {:.2} s", "motion duration", self.motion_duration)?;
        writeln!(
            w,
            "{:<28} {:.3} s",
            "computation time", self.computation_time
        )?;
        writeln!(w, "{:<28} {}", "iterations", self.iterations)?;
        writeln!(
            w,
            "{:<28} {:.2} ms ({:.3} ms per s of motion)",
            "time / iteration",
            self.time_per_iteration * 1e3,
            self.ms_per_iteration_per_second
        )?;
        writeln!(w, "{:<28} {:.0} %", "QP", 100.0 * self.qp_share)?;
        writeln!(
            w,
            "{:<28} {:.0} %",
            "sensitivity computation",
            100.0 * self.sensitivity_share
        )?;
        writeln!(w, "{:<28} {:.6e}", "objective", self.objective)
    }
}

/// Writes `trajectory.csv`: one row per node with time, phase, c, c_dot, L (SI, `m l`), the contact wrench
/// `f_c` (N) and `tau_c` (N m, about the world origin), and in force mode the total force of each end
/// effector (N, zero when not in contact).
///
/// # Errors
/// I/O errors of the writer.
pub fn write_csv(
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    let m = problem.robot.mass;
    let weight = m * G0;
    let mut effectors: Vec<String> = Vec::new();
    for ph in &problem.phases {
        for c in &ph.contacts {
            if !effectors.contains(&c.effector) {
                effectors.push(c.effector.clone());
            }
        }
    }
    let forces = problem.settings.control == ControlKind::Forces;
    write!(
        w,
        "time,phase,node,c_x,c_y,c_z,cdot_x,cdot_y,cdot_z,L_x,L_y,L_z,f_x,f_y,f_z,tau_x,tau_y,tau_z"
    )?;
    if forces {
        for e in &effectors {
            write!(w, ",{e}_fx,{e}_fy,{e}_fz")?;
        }
    }
    writeln!(w)?;
    let mut res = Ok(());
    for_each_node(sol, |k, i, t, x, u| {
        if res.is_err() {
            return;
        }
        let d = problem.dynamics(k);
        let y = d.wrench(u);
        let mut line = format!("{t:.6},{k},{i}");
        for v in &x[..6] {
            line.push_str(&format!(",{v:.9}"));
        }
        for v in &x[6..9] {
            line.push_str(&format!(",{:.9}", v * m));
        }
        for v in &y {
            line.push_str(&format!(",{:.6}", v * weight));
        }
        if forces {
            for e in &effectors {
                let mut f = [0.0; 3];
                let uf = d.point_forces(u);
                for (p, pc) in problem.phases[k].points.iter().enumerate() {
                    if &pc.effector == e {
                        for j in 0..3 {
                            f[j] += uf[3 * p + j] * weight;
                        }
                    }
                }
                line.push_str(&format!(",{:.6},{:.6},{:.6}", f[0], f[1], f[2]));
            }
        }
        res = writeln!(w, "{line}");
    });
    res
}

/// Largest per-axis difference of the CoM between two solutions on the same node grid (thesis Fig. 4.8:
/// the two control formulations), or `None` when their node counts differ.
pub fn max_com_difference(a: &LocomotionSolution, b: &LocomotionSolution) -> Option<f64> {
    let path = |s: &LocomotionSolution| {
        let mut v = Vec::new();
        for_each_node(s, |_, _, _, x, _| v.push([x[0], x[1], x[2]]));
        v
    };
    let (pa, pb) = (path(a), path(b));
    (pa.len() == pb.len()).then(|| {
        pa.iter()
            .zip(&pb)
            .flat_map(|(p, q)| (0..3).map(move |j| (p[j] - q[j]).abs()))
            .fold(0.0_f64, f64::max)
    })
}
