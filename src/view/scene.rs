//! The scene of a locomotion result: what the motion page draws, as plain data (serialized into the
//! page as JSON).
//!
//! The plan (CoM, its velocity, the angular momentum, the wrench or the contact forces at every node)
//! and the contact surfaces come from `problem.json` and `solution.json`; the robot (its collision
//! shapes and the placement of every body at each drawn frame) and the swing paths come from the
//! whole-body motion and the robot's model, when there is one. Forward kinematics is done here, once,
//! so the page only places rigid shapes.
use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use robotics::centroidal::{ControlKind, G0};
use robotics::contact::ContactSurface;
use robotics::kinematics::{forward_kinematics, frame_placement, update_frame_placements};
use robotics::locomotion::report::for_each_node;
use robotics::locomotion::{LocomotionSolution, ResolvedProblem};
use robotics::model::{GeometryShape, Placement, RobotData, RobotModel};
use robotics::wholebody::report::TrackingReport;
use serde::Serialize;

/// The format name written into the scene (`format` field).
pub const SCENE_FORMAT: &str = "stride motion scene 1";

/// How the scene is sampled and how large it may grow.
#[derive(Debug, Clone)]
pub struct SceneSettings {
    /// Frames per second of the robot's animation at most (the whole-body motion is sampled down
    /// to this; its own rate is kept when lower).
    pub frame_rate: f64,
    /// Triangles of all the robot's meshes together at most: beyond it the meshes are simplified by
    /// vertex clustering until they fit (TALOS's collision meshes fit as they are).
    pub triangle_budget: usize,
}

impl Default for SceneSettings {
    fn default() -> Self {
        Self {
            frame_rate: 25.0,
            triangle_budget: 200_000,
        }
    }
}

/// The whole-body motion to draw: the robot's model and its configurations over time.
#[derive(Debug, Clone, Copy)]
pub struct RobotMotion<'a> {
    /// The model the configurations are of.
    pub model: &'a RobotModel,
    /// Sample times (s).
    pub times: &'a [f64],
    /// Configurations (`model.nq` each), one per time.
    pub configurations: &'a [Vec<f64>],
    /// The tracking report of the motion, when known: the page says whether it followed the plan.
    pub report: Option<&'a TrackingReport>,
}

/// Everything the page draws.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    /// [`SCENE_FORMAT`].
    pub format: &'static str,
    /// Scenario name.
    pub scenario: String,
    /// Robot class of the plan.
    pub robot: String,
    /// `wrench` (the total wrench at the CoM is drawn) or `forces` (one arrow per contact point).
    pub control: String,
    /// The plan's solver status, in words.
    pub status: String,
    /// Robot mass (kg): the page scales force arrows by the weight.
    pub mass: f64,
    /// Duration of the motion (s).
    pub duration: f64,
    /// The plan at its nodes.
    pub plan: PlanSeries,
    /// The contact phases.
    pub phases: Vec<PhaseView>,
    /// The contact surfaces (one per distinct contact placement).
    pub surfaces: Vec<Surface>,
    /// The robot and its frames (`None`: no whole-body motion).
    pub body: Option<RobotView>,
    /// The end effectors' paths (empty without a whole-body motion).
    pub swings: Vec<Swing>,
    /// Whether the whole-body motion followed the plan, in words (`None`: no motion, or no report).
    pub whole_body_verdict: Option<String>,
    /// What the page cannot show and why (e.g. no whole-body motion in the folder).
    pub notes: Vec<String>,
}

/// The plan at its nodes (SI units; node times repeat at phase boundaries).
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlanSeries {
    /// Node times (s).
    pub times: Vec<f64>,
    /// CoM `c` (m).
    pub com: Vec<[f64; 3]>,
    /// CoM velocity `c_dot` (m/s).
    pub com_velocity: Vec<[f64; 3]>,
    /// Angular momentum about the CoM `L` (kg m²/s).
    pub angular_momentum: Vec<[f64; 3]>,
    /// Total contact force (N).
    pub force: Vec<[f64; 3]>,
    /// Total contact torque about the CoM (N m).
    pub torque: Vec<[f64; 3]>,
    /// Force formulation: per node, each contact point's `[px, py, pz, fx, fy, fz]` (m, N); empty
    /// for the wrench formulation.
    pub point_forces: Vec<Vec<[f64; 6]>>,
}

/// A contact phase.
#[derive(Debug, Clone, Serialize)]
pub struct PhaseView {
    /// Name (effectors in contact).
    pub name: String,
    /// Start time (s).
    pub start: f64,
    /// End time (s).
    pub end: f64,
}

/// A contact surface: a foot patch or a hand's grasp point.
#[derive(Debug, Clone, Serialize)]
pub struct Surface {
    /// End effector in contact there.
    pub effector: String,
    /// `patch` (a polygon) or `point` (a grasp, e.g. on a handrail).
    pub kind: &'static str,
    /// World vertices of a patch (one for a point).
    pub vertices: Vec<[f64; 3]>,
    /// Surface normal (world).
    pub normal: [f64; 3],
    /// The phases in which the contact is active (indices into `phases`).
    pub phases: Vec<usize>,
}

/// The robot: its shapes in body frames and the body placements at each frame.
#[derive(Debug, Clone, Serialize)]
pub struct RobotView {
    /// Model name.
    pub name: String,
    /// Actuated joints (those with one coordinate).
    pub joint_count: usize,
    /// Bodies that carry a shape.
    pub bodies: Vec<String>,
    /// The shapes.
    pub shapes: Vec<Shape>,
    /// Triangle meshes referred to by the shapes.
    pub meshes: Vec<MeshData>,
    /// Frame times (s).
    pub times: Vec<f64>,
    /// Per frame, `[x, y, z, qx, qy, qz, qw]` of each body in `bodies`, concatenated.
    pub poses: Vec<Vec<f64>>,
}

/// A rigid shape on a body.
#[derive(Debug, Clone, Serialize)]
pub struct Shape {
    /// Index into [`RobotView::bodies`].
    pub body: usize,
    /// Placement in the body frame, `[x, y, z, qx, qy, qz, qw]`.
    pub pose: [f64; 7],
    /// `box` (size = sides), `cylinder` (radius, length along z), `capsule` (radius, length),
    /// `sphere` (radius) or `mesh` (scale).
    pub kind: &'static str,
    /// The dimensions, as `kind` says.
    pub size: [f64; 3],
    /// Index into [`RobotView::meshes`] for a mesh.
    pub mesh: Option<usize>,
}

/// An indexed triangle mesh.
#[derive(Debug, Clone, Serialize)]
pub struct MeshData {
    /// Vertex positions, `x y z` flat (m, in the mesh file's frame, before scaling).
    pub positions: Vec<f32>,
    /// Triangles, three vertex indices each.
    pub indices: Vec<u32>,
}

/// The path of an end effector's frame over the motion.
#[derive(Debug, Clone, Serialize)]
pub struct Swing {
    /// End effector.
    pub effector: String,
    /// Positions at the robot's frame times (m).
    pub points: Vec<[f64; 3]>,
}

/// Rounds to 0.1 mm (positions) or 1e-4 (quaternions, unit vectors): far below what a screen shows,
/// and it keeps the page small.
fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn r4v(v: [f64; 3]) -> [f64; 3] {
    v.map(r4)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `[x, y, z, qx, qy, qz, qw]` of a placement.
fn pose_of(p: &Placement) -> [f64; 7] {
    let r = &p.rotation;
    let m = Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    );
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    let t = p.translation;
    [
        r4(t[0]),
        r4(t[1]),
        r4(t[2]),
        r4(q.i),
        r4(q.j),
        r4(q.k),
        r4(q.w),
    ]
}

impl Scene {
    /// The scene of a plan, with the robot when `motion` is given.
    ///
    /// # Errors
    /// When the solution does not match the problem (phase counts) or a configuration does not fit
    /// the model. A mesh file that cannot be read is a note (naming it), and its link is drawn
    /// without it.
    pub fn new(
        problem: &ResolvedProblem,
        solution: &LocomotionSolution,
        motion: Option<RobotMotion<'_>>,
        settings: &SceneSettings,
    ) -> anyhow::Result<Self> {
        let traj = &solution.sqp.trajectory;
        anyhow::ensure!(
            traj.phases.len() == problem.phases.len(),
            "the solution has {} phases but the problem {}: they are not of one solve",
            traj.phases.len(),
            problem.phases.len()
        );
        let mut notes = Vec::new();
        let (plan, phases) = plan_series(problem, solution);
        let surfaces = surfaces(problem);
        let (body, swings) = match motion {
            Some(m) => {
                let (view, swings) = robot_view(problem, m, settings, &mut notes)?;
                (Some(view), swings)
            }
            None => {
                notes.push(
                    "no whole-body motion: the robot and the swing paths are not shown (run `stride solve --whole-body`)"
                        .into(),
                );
                (None, Vec::new())
            }
        };
        Ok(Self {
            format: SCENE_FORMAT,
            scenario: problem.scenario.clone(),
            robot: problem.robot.name.clone(),
            control: match problem.settings.control {
                ControlKind::Wrench => "wrench",
                ControlKind::Forces => "forces",
            }
            .into(),
            status: format!("{:?}", solution.sqp.status),
            mass: problem.robot.mass,
            duration: solution.duration,
            plan,
            phases,
            surfaces,
            body,
            swings,
            whole_body_verdict: motion.and_then(|m| m.report).map(verdict),
            notes,
        })
    }

    /// Number of frames the page animates: the robot's frames, or the plan's nodes without a robot.
    pub fn frame_count(&self) -> usize {
        self.body
            .as_ref()
            .map_or(self.plan.times.len(), |b| b.times.len())
    }
}

/// Whether the motion followed the plan: its first task failure, else its self-collision, else
/// `every task followed` (the verdict `stride solve --whole-body` prints).
fn verdict(report: &TrackingReport) -> String {
    if let Some(f) = report.failures.first() {
        return format!(
            "does not follow the plan: `{}` from t = {:.3} s (error {:.3e} > {:.1e}){}",
            f.task,
            f.time,
            f.error,
            f.threshold,
            if report.failures.len() > 1 {
                format!(", and {} more task(s)", report.failures.len() - 1)
            } else {
                String::new()
            }
        );
    }
    match report
        .self_collision
        .as_ref()
        .filter(|c| c.colliding_samples > 0)
    {
        Some(c) => format!(
            "self-collides at {} sample(s), closest at t = {:.3} s ({} - {})",
            c.colliding_samples, c.time, c.links.0, c.links.1
        ),
        None => "every task followed".into(),
    }
}

/// The plan's node series and its phases.
fn plan_series(
    problem: &ResolvedProblem,
    solution: &LocomotionSolution,
) -> (PlanSeries, Vec<PhaseView>) {
    let m = problem.robot.mass;
    let weight = m * G0;
    let forces = problem.settings.control == ControlKind::Forces;
    let mut s = PlanSeries::default();
    for_each_node(solution, |k, _, t, x, u| {
        let d = problem.dynamics(k);
        let y = d.wrench(u);
        let c = [x[0], x[1], x[2]];
        let f = [y[0] * weight, y[1] * weight, y[2] * weight];
        // The control's torque is about the world origin: about the CoM it is tau - c x f.
        let cf = cross(c, f);
        let tau = [
            y[3] * weight - cf[0],
            y[4] * weight - cf[1],
            y[5] * weight - cf[2],
        ];
        s.times.push(r4(t));
        s.com.push(r4v(c));
        s.com_velocity.push(r4v([x[3], x[4], x[5]]));
        s.angular_momentum.push(r4v([x[6] * m, x[7] * m, x[8] * m]));
        s.force.push(r4v(f));
        s.torque.push(r4v(tau));
        if forces {
            let uf = d.point_forces(u);
            let node: Vec<[f64; 6]> = problem.phases[k]
                .points
                .iter()
                .enumerate()
                .map(|(p, pc)| {
                    let q = pc.point;
                    [
                        q[0],
                        q[1],
                        q[2],
                        uf[3 * p] * weight,
                        uf[3 * p + 1] * weight,
                        uf[3 * p + 2] * weight,
                    ]
                    .map(r4)
                })
                .collect();
            s.point_forces.push(node);
        }
    });
    let mut t0 = 0.0;
    let phases = problem
        .phases
        .iter()
        .zip(&solution.sqp.trajectory.phases)
        .map(|(p, tp)| {
            let v = PhaseView {
                name: p.name.clone(),
                start: r4(t0),
                end: r4(t0 + tp.duration),
            };
            t0 += tp.duration;
            v
        })
        .collect();
    (s, phases)
}

/// The distinct contacts of the problem (same effector and placement: one surface).
fn surfaces(problem: &ResolvedProblem) -> Vec<Surface> {
    let mut out: Vec<Surface> = Vec::new();
    for (k, ph) in problem.phases.iter().enumerate() {
        for c in &ph.contacts {
            let p = &c.placement;
            let r = &p.rotation;
            let normal = r4v([r[0][2], r[1][2], r[2][2]]);
            let (kind, vertices) = match &c.surface {
                ContactSurface::Rectangle { vertices } => (
                    "patch",
                    vertices
                        .iter()
                        .map(|v| {
                            // The patch point (v, 0) in the world: R (v, 0) + t.
                            let t = p.translation;
                            r4v([0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + t[i]))
                        })
                        .collect(),
                ),
                ContactSurface::Point => ("point", vec![r4v(p.translation)]),
            };
            match out
                .iter_mut()
                .find(|s| s.effector == c.effector && s.vertices == vertices)
            {
                Some(s) => s.phases.push(k),
                None => out.push(Surface {
                    effector: c.effector.clone(),
                    kind,
                    vertices,
                    normal,
                    phases: vec![k],
                }),
            }
        }
    }
    out
}

/// The robot's shapes, its body placements at the drawn frames and the effectors' paths.
fn robot_view(
    problem: &ResolvedProblem,
    motion: RobotMotion<'_>,
    settings: &SceneSettings,
    notes: &mut Vec<String>,
) -> anyhow::Result<(RobotView, Vec<Swing>)> {
    // The effectors' frames by their standard names (`left_foot`...), as the whole-body stage
    // finds them.
    let mut aliased = motion.model.clone();
    aliased.add_standard_frame_aliases();
    let model = &aliased;
    anyhow::ensure!(
        motion.times.len() == motion.configurations.len(),
        "the whole-body motion has {} times but {} configurations",
        motion.times.len(),
        motion.configurations.len()
    );
    anyhow::ensure!(
        !motion.times.is_empty(),
        "the whole-body motion has no samples"
    );
    // Bodies with a shape, in model order.
    let mut body_index: HashMap<usize, usize> = HashMap::new();
    let mut bodies = Vec::new();
    let mut shapes = Vec::new();
    let mut meshes: Vec<MeshData> = Vec::new();
    let mut mesh_of_path: HashMap<&Path, usize> = HashMap::new();
    for g in &model.geometries {
        let b = *body_index.entry(g.body).or_insert_with(|| {
            bodies.push(model.bodies[g.body].name.clone());
            bodies.len() - 1
        });
        let (kind, size, mesh) = match &g.shape {
            GeometryShape::Box { size } => ("box", *size, None),
            GeometryShape::Cylinder { radius, length } => {
                ("cylinder", [*radius, *length, 0.0], None)
            }
            GeometryShape::Capsule { radius, length } => ("capsule", [*radius, *length, 0.0], None),
            GeometryShape::Sphere { radius } => ("sphere", [*radius, 0.0, 0.0], None),
            GeometryShape::Mesh { path, scale, .. } => {
                let i = match mesh_of_path.get(path.as_path()) {
                    Some(i) => *i,
                    None => match read_mesh(path) {
                        Ok(m) => {
                            meshes.push(m);
                            mesh_of_path.insert(path.as_path(), meshes.len() - 1);
                            meshes.len() - 1
                        }
                        // The page still shows the rest: a motion to look at is worth more than
                        // one mesh.
                        Err(e) => {
                            notes.push(format!("{e:#}: link `{}` is drawn without it", g.link));
                            continue;
                        }
                    },
                };
                ("mesh", *scale, Some(i))
            }
        };
        shapes.push(Shape {
            body: b,
            pose: pose_of(&g.placement),
            kind,
            size: size.map(r4),
            mesh,
        });
    }
    if shapes.is_empty() {
        notes.push(format!(
            "the model `{}` has no collision geometry: the robot is not drawn",
            model.name
        ));
    }
    let triangles: usize = meshes.iter().map(|m| m.indices.len() / 3).sum();
    if triangles > settings.triangle_budget {
        // Cell size chosen per mesh from its extent, halved in count until the total fits.
        let mut cells = 64usize;
        let originals = meshes.clone();
        loop {
            meshes = originals.iter().map(|m| cluster(m, cells)).collect();
            let n: usize = meshes.iter().map(|m| m.indices.len() / 3).sum();
            if n <= settings.triangle_budget || cells <= 4 {
                notes.push(format!(
                    "meshes simplified by vertex clustering ({cells} cells per side): {triangles} -> {n} triangles"
                ));
                break;
            }
            cells /= 2;
        }
    }
    // The frames: every `step`-th sample and the last one.
    let dt = if motion.times.len() > 1 {
        (motion.times[motion.times.len() - 1] - motion.times[0]) / (motion.times.len() - 1) as f64
    } else {
        1.0
    };
    // (1e-9: a ratio of 8.000000000000002 is 8 samples, not 9.)
    let step = ((1.0 / settings.frame_rate) / dt - 1e-9).ceil().max(1.0) as usize;
    let mut samples: Vec<usize> = (0..motion.times.len()).step_by(step).collect();
    if samples.last() != Some(&(motion.times.len() - 1)) {
        samples.push(motion.times.len() - 1);
    }
    // Effectors of the plan that the model has a frame for.
    let mut effectors: Vec<(String, usize)> = Vec::new();
    for ph in &problem.phases {
        for c in &ph.contacts {
            if effectors.iter().any(|(e, _)| *e == c.effector) {
                continue;
            }
            match model.frame_id(&c.effector) {
                Ok(f) => effectors.push((c.effector.clone(), f)),
                Err(_) => {
                    let note = format!(
                        "the model `{}` has no frame `{}`: its path is not shown",
                        model.name, c.effector
                    );
                    if !notes.contains(&note) {
                        notes.push(note);
                    }
                }
            }
        }
    }
    let mut data = RobotData::new(model);
    let mut times = Vec::with_capacity(samples.len());
    let mut poses = Vec::with_capacity(samples.len());
    let mut swings: Vec<Swing> = effectors
        .iter()
        .map(|(e, _)| Swing {
            effector: e.clone(),
            points: Vec::with_capacity(samples.len()),
        })
        .collect();
    let body_ids: Vec<usize> = {
        let mut v: Vec<(usize, usize)> = body_index.iter().map(|(m, b)| (*b, *m)).collect();
        v.sort_unstable();
        v.into_iter().map(|(_, m)| m).collect()
    };
    for &i in &samples {
        let q = &motion.configurations[i];
        forward_kinematics(model, &mut data, q)
            .with_context(|| format!("configuration at t = {:.3} s", motion.times[i]))?;
        update_frame_placements(model, &mut data);
        times.push(r4(motion.times[i]));
        let mut frame = Vec::with_capacity(7 * body_ids.len());
        for &b in &body_ids {
            frame.extend_from_slice(&pose_of(&data.body_placements[b]));
        }
        poses.push(frame);
        for (s, (_, f)) in swings.iter_mut().zip(&effectors) {
            s.points
                .push(r4v(frame_placement(model, &data, *f).translation));
        }
    }
    let joint_count = model.joints.iter().filter(|j| j.kind.nq() == 1).count();
    Ok((
        RobotView {
            name: model.name.clone(),
            joint_count,
            bodies,
            shapes,
            meshes,
            times,
            poses,
        },
        swings,
    ))
}

/// Reads a mesh file (STL, Collada, OBJ) into one indexed mesh, merging duplicate vertices (STL
/// repeats each vertex in every triangle).
fn read_mesh(path: &Path) -> anyhow::Result<MeshData> {
    let scene = mesh_loader::Loader::default()
        .load(path)
        .with_context(|| format!("reading the mesh `{}`", path.display()))?;
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    let mut seen: HashMap<[u32; 3], u32> = HashMap::new();
    for m in &scene.meshes {
        for face in &m.faces {
            for &v in face {
                let p = m.vertices[v as usize].map(|x| ((x as f64 * 1e4).round() / 1e4) as f32);
                let key = p.map(f32::to_bits);
                let i = *seen.entry(key).or_insert_with(|| {
                    positions.extend_from_slice(&p);
                    (positions.len() / 3 - 1) as u32
                });
                indices.push(i);
            }
        }
    }
    anyhow::ensure!(
        !indices.is_empty(),
        "the mesh `{}` has no triangles",
        path.display()
    );
    Ok(MeshData { positions, indices })
}

/// Vertex clustering: vertices in one cell of a `cells`-per-side grid over the mesh's bounding box
/// become their mean, and triangles that collapse are dropped.
fn cluster(mesh: &MeshData, cells: usize) -> MeshData {
    let n = mesh.positions.len() / 3;
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in mesh.positions.chunks_exact(3) {
        for j in 0..3 {
            lo[j] = lo[j].min(v[j]);
            hi[j] = hi[j].max(v[j]);
        }
    }
    let side = (0..3).map(|j| hi[j] - lo[j]).fold(0.0f32, f32::max) / cells as f32;
    let side = if side > 0.0 { side } else { 1.0 };
    let mut cell_of: HashMap<[i32; 3], u32> = HashMap::new();
    let mut sums: Vec<[f32; 4]> = Vec::new();
    let mut remap = Vec::with_capacity(n);
    for v in mesh.positions.chunks_exact(3) {
        // The far faces of the box belong to the last cell.
        let key = [0, 1, 2].map(|j| (((v[j] - lo[j]) / side).floor() as i32).min(cells as i32 - 1));
        let c = *cell_of.entry(key).or_insert_with(|| {
            sums.push([0.0; 4]);
            (sums.len() - 1) as u32
        });
        let s = &mut sums[c as usize];
        s[0] += v[0];
        s[1] += v[1];
        s[2] += v[2];
        s[3] += 1.0;
        remap.push(c);
    }
    let positions = sums
        .iter()
        .flat_map(|s| [s[0] / s[3], s[1] / s[3], s[2] / s[3]])
        .collect();
    let indices = mesh
        .indices
        .chunks_exact(3)
        .map(|t| {
            [
                remap[t[0] as usize],
                remap[t[1] as usize],
                remap[t[2] as usize],
            ]
        })
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .flatten()
        .collect();
    MeshData { positions, indices }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clustering_keeps_a_coarse_cube_and_drops_collapsed_triangles() {
        // A unit cube's 12 triangles on a 1-cell grid all collapse (one cell holds every vertex);
        // on a 2-cell grid each corner has its own cell and nothing is lost.
        let positions: Vec<f32> = (0..8)
            .flat_map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        let faces: [[u32; 3]; 12] = [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ];
        let mesh = MeshData {
            positions,
            indices: faces.iter().flatten().copied().collect(),
        };
        assert_eq!(cluster(&mesh, 2).indices.len(), 36);
        assert!(cluster(&mesh, 1).indices.is_empty());
    }

    #[test]
    fn an_unreadable_mesh_is_a_note_and_the_rest_is_drawn() {
        use robotics::locomotion::{LocomotionSettings, RobotSpec, Scenario};
        use robotics::model::HumanoidPreset;
        let problem = ResolvedProblem::new(
            &Scenario::walk(RobotSpec::talos()).unwrap(),
            &LocomotionSettings {
                occupancy: false,
                ..LocomotionSettings::default()
            },
            None,
        )
        .unwrap();
        let mut model = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
        let shapes = model.geometries.len();
        let bad = std::env::temp_dir().join(format!("stride-view-bad-{}.stl", std::process::id()));
        std::fs::write(&bad, b"not a mesh").unwrap();
        model.geometries[0].shape = GeometryShape::Mesh {
            uri: "bad.stl".into(),
            path: bad.clone(),
            scale: [1.0; 3],
        };
        let q = model.neutral();
        let motion = RobotMotion {
            model: &model,
            times: &[0.0, 0.1],
            configurations: &[q.clone(), q],
            report: None,
        };
        let mut notes = Vec::new();
        let (view, swings) =
            robot_view(&problem, motion, &SceneSettings::default(), &mut notes).unwrap();
        let _ = std::fs::remove_file(&bad);
        assert_eq!(view.shapes.len(), shapes - 1);
        assert!(view.meshes.is_empty());
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].contains("stride-view-bad"), "{notes:?}");
        // Both feet and the frames are there.
        assert_eq!(view.times.len(), 2);
        assert!(swings.iter().any(|s| s.effector == "left_foot"));
    }

    #[test]
    fn poses_are_unit_quaternions_of_the_rotation() {
        // 90° about z: q = (0, 0, sin 45°, cos 45°).
        let p = Placement {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [1.0, 2.0, 3.0],
        };
        let q = pose_of(&p);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert_eq!(&q[..3], &[1.0, 2.0, 3.0]);
        // Rounded to 1e-4 (r4).
        for (a, b) in q[3..].iter().zip([0.0, 0.0, s, s]) {
            assert!((a - b).abs() <= 5e-5, "{q:?}");
        }
    }
}
